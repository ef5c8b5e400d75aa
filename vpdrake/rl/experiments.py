"""Experiments as files: a config names the mesh, action space, budget and algorithm; its setup builds the env.

Bundled configs live in vpdrake/rl/configs/ (`seed-run01` ... after the seed paper's run numbers, and
`ours-...`, which may `extends:` a seed run and change only the agent); a config file path works too.
A run folder holds the resolved config, the model and periodic checkpoints (`checkpoints/`).
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np

from vpdrake.rl.generalist.kind import CONFIG_PREFIX as GENERALIST_PREFIX
from vpdrake.views.candidates import CandidateSet, SeedGridParams, seed_grid, seed_random
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import REPO_ROOT, package_folder
from vpdrake.util.typed_yaml import Must, Range, from_data, one_line, read_yaml, refusal

CONFIG_DIR = package_folder("rl", "configs")  # package data, in a checkout and in a wheel alike
Algorithm = Literal["qlearning", "dqn", "maskable_ppo", "ppo", "sac"]
ALGORITHMS: tuple[str, ...] = get_args(Algorithm)
# Algorithms for the continuous box (the others take a discrete candidate set).
CONTINUOUS_ALGORITHMS = ("ppo", "sac")
# Off-policy: their replay buffer is checkpointed with the model so a resumed run learns as before.
OFF_POLICY = ("dqn", "sac")
# "robot": the robot is rendered and unreachable views are masked (what the cell can execute);
# "seed": the seed paper's training setting, the sensor put straight at each pose, one viewpoint, 256 px.
Setting = Literal["robot", "seed"]
SETTINGS: tuple[str, ...] = get_args(Setting)
# The continuous box's pose components (vpdrake.rl.envs.continuous.COMPONENTS, which imports Drake).
Component = Literal["x", "y", "z", "roll", "pitch", "yaw"]

# --- the config file's schema (vpdrake.util.typed_yaml reads it: one line per refusal, naming the key) ---
_Name = Annotated[str, one_line()]
_Path = Annotated[str, one_line(1000)]
_Count = Annotated[int, Range(1, 1_000_000_000)]
_Seed = Annotated[int, Range(0, 2**32 - 1)]
_Metres = Annotated[float, Range(-100.0, 100.0, unit="m")]
_Degrees = Annotated[float, Range(-720.0, 720.0, unit="deg")]
_Step = Annotated[float, Range(0.0, 10.0, lo_open=True, unit="m")]


def _some(unit: str, lo: float, hi: float) -> Any:
    """A list of at least one number in [lo, hi] (the seed grid's heights and angles)."""
    return Annotated[list[float], Range(lo, hi, unit=unit),
                     Must(bool, f"a list of at least one number, each in [{lo:g}, {hi:g}] {unit}")]


_Heights = _some("m", -10.0, 10.0)
_Angles = _some("deg", -720.0, 720.0)


@dataclass
class ExperimentConfig:
    """An experiment (YAML: vpdrake/rl/configs/seed-*.yaml, ours-*.yaml); the annotations are the file's schema."""

    name: _Name
    algorithm: Algorithm
    workpiece: _Path                      # a bundled name or a mesh file (relative to the repository root)
    budget: Annotated[int, Range(1, 10_000)]
    episodes: _Count
    candidates: dict[str, Any]            # discrete: the keys of _Candidates that the file gives
    pose_xyzrpy: Annotated[list[float], Range(-100.0, 100.0), Must(
        lambda v: len(v) == 6, "6 numbers x, y, z (m), roll, pitch, yaw (rad), each in [-100, 100]")] | None = None
    reward: Literal["inspectable", "total_area"] = "inspectable"   # total_area: the seed's normalisation
    hyperparameters: dict[str, Any] = field(default_factory=dict)  # passed to the agent, which checks them
    description: str = ""
    seed_result: dict[str, float] | None = None
    seed: _Seed = 0
    env: Literal["discrete", "continuous"] = "discrete"   # continuous: the seed's A4 box, rendered each step
    # continuous: the components the agent sets
    free: Annotated[list[Component], Must(lambda v: 0 < len(v) == len(set(v)), "a list of one or more of x, y, "
                                          "z, roll, pitch, yaw, each once")] = field(default_factory=lambda: ["x", "y"])
    fixed: dict[str, float] = field(default_factory=dict)  # continuous: the others' values (the keys of _Fixed given)
    occlusion_width: Annotated[int, Range(8, 8192)] | None = None   # continuous: occlusion image width (seed: 256)
    # continuous: surface regions in the observed coverage state (default 16)
    regions: Annotated[int, Range(1, 100_000)] | None = None
    # continuous: view t's training reward is its gain times reward_growth**t
    reward_growth: Annotated[float, Range(0.0, None, lo_open=True)] = 1.0
    seeable_regions: bool = False         # continuous: regions over what the reference grid's views see
    relative_reward: bool = False         # continuous: reward = the view's share of the seeable area left
    observe_left: bool = False            # continuous: observe each region's share of the area left
    n_envs: Annotated[int, Range(1, 1024)] = 1    # vectorised environments (subprocesses when > 1)
    # end an episode once coverage reaches it (budget = truncation)
    coverage_target: Annotated[float, Range(0.0, 1.0, lo_open=True)] | None = None
    setting: Setting = "robot"            # "robot" (rendered, unreachable masked) or "seed" (sensor alone)
    checkpoint_every: _Count = 10_000     # environment steps between checkpoints


@dataclass(frozen=True)
class _Candidates:
    """The discrete action set (candidate_set reads it); the defaults are SeedGridParams' and seed_random's."""

    set: Literal["seed-square", "seed-triangle", "seed-random"] = "seed-square"
    n: Annotated[int, Range(1, 100_000)] = 70   # seed-random: how many poses
    step_x: _Step = 0.2
    step_y: _Step = 0.2
    eps: Annotated[float, Range(-10.0, 10.0, unit="m")] = 0.1   # margin around the part's box
    z_offsets: _Heights = field(default_factory=lambda: [0.3])   # above the box centre
    rolls_deg: _Angles = field(default_factory=lambda: [0.0])
    pitches_deg: _Angles = field(default_factory=lambda: [255.0])
    yaws_deg: _Angles = field(default_factory=lambda: [45.0, 135.0, 225.0, 315.0])


@dataclass(frozen=True)
class _Fixed:
    """The continuous box's components the agent does not set (m, angles in degrees). Only the keys written
    reach the env (which takes the box centre, looking straight down, for the others): the defaults are unused."""

    x: _Metres = 0.0
    y: _Metres = 0.0
    z: _Metres = 0.0
    roll: _Degrees = 0.0
    pitch: _Degrees = 0.0
    yaw: _Degrees = 0.0


@dataclass
class _ExperimentFile(ExperimentConfig):
    """The file as read: candidates and fixed as sections whose every key is typed, and extends (resolved before)."""

    candidates: _Candidates
    fixed: _Fixed = field(default_factory=_Fixed)
    extends: _Name | None = None   # listed so that a misspelt key's message names it


# Keys that change only the continuous env; a discrete config giving one is refused.
_CONTINUOUS_ONLY = {"regions": None, "reward_growth": 1.0, "seeable_regions": False, "relative_reward": False,
                    "observe_left": False}


def bundled_configs() -> list[str]:
    """Names of the configs shipped with vpdrake."""
    # generalist-* configs are another schema (vpdrake.rl.generalist.training), not experiments.
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml") if not p.stem.startswith(GENERALIST_PREFIX))


def load_experiment(name_or_path: str) -> ExperimentConfig:
    """A bundled config by name or a YAML file, every key checked (one-line VpdrakeError naming it otherwise)."""
    return _load(_config_path(name_or_path), ())


def _config_path(name_or_path: str, where: str = "") -> Path:
    """The file a config argument (or an `extends:`) names: a YAML file, else a bundled config's."""
    path = Path(name_or_path)
    if not path.is_file():
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise VpdrakeError(f"{where}no config {name_or_path!r}; use a file or one of: {', '.join(bundled_configs())}")
    return path


def _load(path: Path, chain: tuple[Path, ...]) -> ExperimentConfig:
    """The config at `path`; `chain`: the configs that extend it, so that a loop of extends is refused."""
    where = f"experiment config {path}"
    raw = read_yaml(path, where)
    if raw is None:
        raise VpdrakeError(f"{where} is empty; give at least name, algorithm, workpiece, budget, episodes and "
                           "candidates, or extends: a config and the keys that differ")
    if not isinstance(raw, dict):
        from_data(raw, _ExperimentFile, where)   # refuses it: not a mapping, in typed_yaml's words
    if "planner" in raw:   # a generalist config (vpdrake.rl.generalist.kind decides by this key) with a typo
        raise refusal(where, "planner", "'generalist' (a generalist config); an experiment config has no planner",
                      raw["planner"])
    if "extends" in raw:
        # Same mesh, pose, action space and budget as the parent; the keys given here override.
        parent = raw.pop("extends")
        if not isinstance(parent, str) or not parent.strip():
            raise refusal(where, "extends", "a bundled config's name or a YAML file", parent)
        parent_path = _config_path(parent, f"{where}: extends: ")
        loop = [*chain, path.resolve()]
        if parent_path.resolve() in loop:
            raise VpdrakeError(f"{where}: extends {parent!r} leads back to it ({' -> '.join(p.stem for p in loop)} -> "
                               f"{parent_path.stem}); extend a config that does not extend this one")
        base = asdict(_load(parent_path, tuple(loop)))
        base.pop("seed_result", None)
        raw = {**base, **raw}
    file = from_data(raw, _ExperimentFile, where)
    if file.env != "continuous":
        for key, default in _CONTINUOUS_ONLY.items():
            if getattr(file, key) != default:
                raise VpdrakeError(f"{where}: {key} applies to env: continuous only (this config's env is "
                                   f"{file.env}); remove it or set env: continuous")
    else:
        both = sorted(set(raw.get("fixed") or {}) & set(file.free))
        if both:   # the env would ignore the fixed value
            raise VpdrakeError(f"{where}: fixed.{both[0]} fixes {both[0]}, which free lets the agent set; remove it "
                               "from fixed or from free")
    values = {f.name: getattr(file, f.name) for f in fields(ExperimentConfig)}
    # candidates and fixed stay the mappings written (their keys given, checked): what run folders save and compare.
    for key in ("candidates", "fixed"):
        values[key] = {k: getattr(values[key], k) for k in (raw.get(key) or {})}
    return ExperimentConfig(**values)


def workpiece_path(cfg: ExperimentConfig, override: str | None) -> str:
    """The mesh a config names (a bundled name, or a path relative to the repository root), or the override."""
    if override:
        return override
    p = Path(cfg.workpiece)
    if p.suffix and not p.is_absolute():
        p = REPO_ROOT / p
        if not p.is_file():
            raise VpdrakeError(f"config {cfg.name}: mesh {cfg.workpiece} not found (relative to {REPO_ROOT}); "
                               "pass --workpiece FILE")
        return str(p)
    return cfg.workpiece


def candidate_set(spec: dict[str, Any], bounds_W: np.ndarray, seed: int = 0) -> CandidateSet:
    """The discrete action set a config describes (the seed's grids or random poses)."""
    kind = spec.get("set", "seed-square")
    params = SeedGridParams(**{k: tuple(v) if isinstance(v, list) else v for k, v in spec.items()
                               if k in {f.name for f in fields(SeedGridParams)}})
    if kind in ("seed-square", "seed-triangle"):
        return seed_grid(bounds_W, params, triangular=kind == "seed-triangle")
    if kind == "seed-random":
        return seed_random(bounds_W, n=int(spec.get("n", 70)), params=params, seed=seed)
    raise VpdrakeError(f"candidate set {kind!r}: use seed-square, seed-triangle or seed-random")


@dataclass
class ExperimentSetup:
    """A config made concrete: one environment, a picklable factory of more, and (discrete) the prepared matrix."""

    config: ExperimentConfig
    env: Any
    prepared: Any
    make_env: Callable[[], Any]


def build_setup(cfg: ExperimentConfig, workpiece_override: str | None = None) -> ExperimentSetup:
    """The environment of an experiment: its cell, mesh, candidate set and cached visibility matrix."""
    import functools

    from vpdrake.cell.config import CellConfig
    from vpdrake.rl.envs.factory import discrete_env_factory
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.rl.candidate_pool import prepare_candidates, prepare_seed_setting
    from vpdrake.cell.sensor import load_sensor_spec

    config = CellConfig(noise=False)
    wp = load_workpiece(workpiece_path(cfg, workpiece_override), pose=cfg.pose_xyzrpy, table_z=config.table.top_z)
    spec = load_sensor_spec()
    if cfg.env == "continuous":
        from vpdrake.coverage.engine import DEFAULT_OCCLUSION_WIDTH
        from vpdrake.coverage.samples import DEFAULT_REGIONS
        from vpdrake.rl.envs.continuous import ContinuousViewEnv

        if cfg.algorithm not in CONTINUOUS_ALGORITHMS:
            raise VpdrakeError(f"config {cfg.name}: the continuous environment trains with "
                               f"{' or '.join(CONTINUOUS_ALGORITHMS)}, not {cfg.algorithm}")
        make = functools.partial(ContinuousViewEnv, config, wp, spec, free=tuple(cfg.free), fixed=cfg.fixed,
                                 budget=cfg.budget, occlusion_width=cfg.occlusion_width or DEFAULT_OCCLUSION_WIDTH,
                                 coverage_target=cfg.coverage_target, regions=cfg.regions or DEFAULT_REGIONS,
                                 reward_growth=cfg.reward_growth, seeable_regions=cfg.seeable_regions,
                                 relative_reward=cfg.relative_reward, observe_left=cfg.observe_left,
                                 setting=cfg.setting)
        return ExperimentSetup(cfg, make(), None, make)
    if cfg.algorithm in CONTINUOUS_ALGORITHMS:
        raise VpdrakeError(f"config {cfg.name}: {cfg.algorithm} needs env: continuous; "
                           "use maskable_ppo or dqn for discrete actions")
    cands = candidate_set(cfg.candidates, wp.mesh_in_world().bounds, cfg.seed)
    prep = (prepare_seed_setting if cfg.setting == "seed" else prepare_candidates)(config, wp, spec, cands)
    make = discrete_env_factory(prep, budget=cfg.budget, normalisation=cfg.reward, coverage_target=cfg.coverage_target)
    return ExperimentSetup(cfg, make(), prep, make)


CHECKPOINT = re.compile(r"model_(\d+)_steps\.(zip|npz)$")


def checkpoints(out: Path) -> list[tuple[int, Path]]:
    """A run folder's checkpoints as (steps, path), oldest first (replay buffers excluded)."""
    return sorted((int(m.group(1)), p) for p in (Path(out) / "checkpoints").glob("model_*_steps.*")
                  if (m := CHECKPOINT.search(p.name)))


def latest_checkpoint(out: Path) -> tuple[Path, int] | None:
    """The newest checkpoint of a run folder and its step count, or None."""
    found = checkpoints(out)
    if not found:
        return None
    steps, path = found[-1]
    return path, steps


def earlier_seconds(out: Path) -> float:
    """Seconds of training before this run resumed: its train.json's, and those before them."""
    try:
        prev = json.loads((out / "train.json").read_text())
        return float(prev.get("seconds", 0.0)) + float(prev.get("earlier_seconds", 0.0))
    except (OSError, ValueError, TypeError, AttributeError):
        return 0.0
