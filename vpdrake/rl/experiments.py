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
from typing import Any

import numpy as np
import yaml

from vpdrake.views.candidates import CandidateSet, SeedGridParams, seed_grid, seed_random
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import REPO_ROOT, package_folder

CONFIG_DIR = package_folder("rl", "configs")  # package data, in a checkout and in a wheel alike
ALGORITHMS = ("qlearning", "dqn", "maskable_ppo", "ppo", "sac")
# Algorithms for the continuous box (the others take a discrete candidate set).
CONTINUOUS_ALGORITHMS = ("ppo", "sac")
# Off-policy: their replay buffer is checkpointed with the model so a resumed run learns as before.
OFF_POLICY = ("dqn", "sac")
# "robot": the robot is rendered and unreachable views are masked (what the cell can execute);
# "seed": the seed paper's training setting, the sensor put straight at each pose, one viewpoint, 256 px.
SETTINGS = ("robot", "seed")


@dataclass
class ExperimentConfig:
    name: str
    algorithm: str
    workpiece: str
    budget: int
    episodes: int
    candidates: dict[str, Any]
    pose_xyzrpy: list[float] | None = None
    reward: str = "inspectable"          # or "total_area", the seed's normalisation
    hyperparameters: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    seed_result: dict[str, float] | None = None
    seed: int = 0
    env: str = "discrete"                 # or "continuous" (the seed's A4 box, rendered each step)
    free: list[str] = field(default_factory=lambda: ["x", "y"])   # continuous: the components the agent sets
    fixed: dict[str, float] = field(default_factory=dict)         # continuous: values of the others (deg for angles)
    occlusion_width: int | None = None    # continuous: occlusion image width (the seed's ray caster: 256)
    regions: int | None = None            # continuous: surface regions in the observed coverage state (default 16)
    reward_growth: float = 1.0            # continuous: view t's training reward is its gain times reward_growth**t
    seeable_regions: bool = False         # continuous: regions over what the reference grid's views see
    relative_reward: bool = False         # continuous: reward = the view's share of the seeable area left
    observe_left: bool = False            # continuous: observe each region's share of the area left
    n_envs: int = 1                       # vectorised environments (subprocesses when > 1)
    coverage_target: float | None = None  # end an episode once coverage reaches it (budget = truncation)
    setting: str = "robot"                # "robot" (rendered, unreachable masked) or "seed" (sensor alone)
    checkpoint_every: int = 10_000        # environment steps between checkpoints


def bundled_configs() -> list[str]:
    """Names of the configs shipped with vpdrake."""
    # generalist-* configs are another schema (vpdrake.rl.generalist.training), not experiments.
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml") if not p.stem.startswith("generalist-"))


def load_experiment(name_or_path: str) -> ExperimentConfig:
    """A bundled config by name or a YAML file."""
    path = Path(name_or_path)
    if not path.is_file():
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise VpdrakeError(f"no config {name_or_path!r}; use a file or one of: {', '.join(bundled_configs())}")
    raw = yaml.safe_load(path.read_text()) or {}
    if not isinstance(raw, dict):
        raise VpdrakeError(f"config {path}: expected a mapping of keys, got {type(raw).__name__}")
    if "extends" in raw:
        # Same mesh, pose, action space and budget as the parent; the keys given here override.
        parent = raw.pop("extends")
        if Path(str(parent)).stem == path.stem:
            raise VpdrakeError(f"config {path} extends itself")
        base = asdict(load_experiment(str(parent)))
        base.pop("seed_result", None)
        raw = {**base, **raw}
    known = {f.name for f in fields(ExperimentConfig)}
    if set(raw) - known:
        raise VpdrakeError(f"config {path}: unknown keys {sorted(set(raw) - known)}; known: {sorted(known)}")
    try:
        cfg = ExperimentConfig(**raw)
    except TypeError as e:
        raise VpdrakeError(f"config {path}: {e}") from None
    if cfg.setting not in SETTINGS:
        raise VpdrakeError(f"config {path}: setting {cfg.setting!r} is not one of {', '.join(SETTINGS)}")
    if cfg.regions is not None and (not isinstance(cfg.regions, int) or cfg.regions < 1):
        raise VpdrakeError(f"config {path}: regions {cfg.regions!r} must be a positive whole number")
    if not (isinstance(cfg.reward_growth, (int, float)) and 0 < cfg.reward_growth < float("inf")):
        raise VpdrakeError(f"config {path}: reward_growth {cfg.reward_growth!r} must be a positive number")
    for key in ("seeable_regions", "relative_reward", "observe_left"):
        if not isinstance(getattr(cfg, key), bool):
            raise VpdrakeError(f"config {path}: {key} {getattr(cfg, key)!r} must be true or false")
    if cfg.env != "continuous" and (cfg.reward_growth != 1 or cfg.regions is not None or cfg.seeable_regions
                                    or cfg.relative_reward or cfg.observe_left):
        raise VpdrakeError(f"config {path}: regions, reward_growth, seeable_regions, relative_reward and "
                           "observe_left apply to env: continuous only")
    if cfg.algorithm not in ALGORITHMS:
        raise VpdrakeError(f"config {path}: algorithm {cfg.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    return cfg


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
