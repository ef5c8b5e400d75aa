"""Experiments as files: a config names the mesh, action space, budget and algorithm; train it.

Bundled configs live in vpdrake/configs/ (`seed-run01` ... after the seed paper's run numbers, and
`ours-...`, which may `extends:` a seed run and change only the agent); a config file path works too.
A run folder holds the resolved config, the model, TensorBoard logs and periodic checkpoints
(`checkpoints/`), from which `resume` continues. Evaluation lives in vpdrake.evaluation.
"""

from __future__ import annotations

import json
import re
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vpdrake.atomic import atomic_path, write_json_atomic, write_text_atomic
from vpdrake.candidates import CandidateSet, SeedGridParams, seed_grid, seed_random
from vpdrake.errors import VpdrakeError
from vpdrake.paths import REPO_ROOT

CONFIG_DIR = Path(__file__).parent / "configs"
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
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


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

    from vpdrake.cell_config import CellConfig
    from vpdrake.envs.factory import discrete_env_factory
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import prepare_candidates, prepare_seed_setting
    from vpdrake.sensor import load_sensor_spec

    config = CellConfig(noise=False)
    wp = load_workpiece(workpiece_path(cfg, workpiece_override), pose=cfg.pose_xyzrpy, table_z=config.table.top_z)
    spec = load_sensor_spec()
    if cfg.env == "continuous":
        from vpdrake.coverage.engine import DEFAULT_OCCLUSION_WIDTH
        from vpdrake.coverage.samples import DEFAULT_REGIONS
        from vpdrake.envs.continuous import ContinuousViewEnv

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


def _check_resumable(cfg: ExperimentConfig, out: Path) -> None:
    saved = out / "config.yaml"
    if not saved.is_file():
        raise VpdrakeError(f"--resume: {saved} not found; there is no run to resume in {out}")
    # Through the loader, so keys added to configs since that run compare at their defaults; the
    # description does not change what is trained.
    ignore = {"description"}
    before, now = asdict(load_experiment(str(saved))), asdict(cfg)
    if {k: v for k, v in before.items() if k not in ignore} != {k: v for k, v in now.items() if k not in ignore}:
        raise VpdrakeError(f"--resume: the config differs from the one {out} was trained with ({saved}); "
                           "resume with that config or train into a new --out folder")


def train(setup: ExperimentSetup, out: Path, steps: int | None = None,
          progress: Callable[[int, int], None] | None = None, *, n_envs: int | None = None,
          resume: bool = False, checkpoint_every: int | None = None) -> dict:
    """Train the config's agent; writes out/model.zip, out/best_model.zip (the best checkpoint),
    out/config.yaml, out/train.json, out/checkpoints/.

    `resume` continues from the newest checkpoint in `out` to the same total of steps. Ctrl-C writes a
    checkpoint and says how to resume.
    """
    cfg = setup.config
    out.mkdir(parents=True, exist_ok=True)
    total = steps if steps is not None else cfg.episodes * cfg.budget
    n_envs = int(n_envs or cfg.n_envs)
    every = int(checkpoint_every or cfg.checkpoint_every)
    if n_envs < 1 or every < 1:
        raise VpdrakeError("the number of environments and the checkpoint interval must be positive")
    start = None
    if resume:
        _check_resumable(cfg, out)
        start = latest_checkpoint(out)
        if start is None:
            raise VpdrakeError(f"--resume: no checkpoint in {out / 'checkpoints'}; train without --resume")
    write_text_atomic(out / "config.yaml", yaml.safe_dump(asdict(cfg), sort_keys=False))
    # A resumed run's train time counts the seconds its earlier part took (as its train.json says).
    earlier = _earlier_seconds(out) if start else 0.0
    t0 = time.perf_counter()
    discrete = cfg.env == "discrete"
    env = setup.env
    info = {"config": cfg.name, "algorithm": cfg.algorithm, "steps": total, "steps_done": start[1] if start else 0,
            "finished": False, "seconds": 0.0, "earlier_seconds": earlier, "resumed_from": start[1] if start else 0,
            "n_envs": 1 if cfg.algorithm == "qlearning" else n_envs,
            "num_actions": int(env.action_space.n) if discrete else None,
            "reachable_actions": int(env.reachable.sum()) if discrete else None, "command": " ".join(sys.argv)}

    def checkpointed(steps_done: int) -> None:
        # A run killed between checkpoints still says how far it got and how long that took.
        write_json_atomic(out / "train.json", {**info, "steps_done": steps_done, "seconds": time.perf_counter() - t0})

    if cfg.algorithm == "qlearning":
        history = _train_qlearning(setup, out, total, every, start, progress, checkpointed)
    else:
        history = _train_sb3(setup, out, total, n_envs, every, start, progress, checkpointed)
    from vpdrake.evaluation import best_checkpoint

    best = best_checkpoint(setup, out)
    info.update(steps_done=total, finished=True, seconds=time.perf_counter() - t0, episode_coverage=history,
                best_checkpoint=best)
    write_json_atomic(out / "train.json", info)
    return info


def _earlier_seconds(out: Path) -> float:
    """Seconds of training before this run resumed: its train.json's, and those before them."""
    try:
        prev = json.loads((out / "train.json").read_text())
        return float(prev.get("seconds", 0.0)) + float(prev.get("earlier_seconds", 0.0))
    except (OSError, ValueError, TypeError, AttributeError):
        return 0.0


def _interrupted(out: Path, done: int, total: int) -> VpdrakeError:
    return VpdrakeError(f"interrupted; the checkpoint at {done} of {total} steps is in {out / 'checkpoints'}; "
                        f"continue with `vpdrake train CONFIG --out {out} --resume`")


def _train_qlearning(setup: ExperimentSetup, out: Path, total: int, every: int, start, progress,
                     checkpointed: Callable[[int], None]) -> list[float]:
    from vpdrake.agents.qlearning import QLearningAgent, QLearningParams

    cfg, env = setup.config, setup.env
    agent = QLearningAgent(env.action_space.n, QLearningParams(**cfg.hyperparameters), seed=cfg.seed)
    history = agent.load(start[0]) if start else []
    episodes = max(1, total // cfg.budget)
    ckpt = out / "checkpoints"
    ckpt.mkdir(exist_ok=True)

    def save_checkpoint(h: list[float]) -> None:
        agent.save(ckpt / f"model_{len(h) * cfg.budget}_steps.npz", h)
        checkpointed(len(h) * cfg.budget)

    try:
        curve = agent.train(env, episodes, history=history, checkpoint=save_checkpoint,
                            checkpoint_every=max(1, every // cfg.budget),
                            progress=(lambda k, n: progress(k * cfg.budget, n * cfg.budget)) if progress else None)
    except KeyboardInterrupt:
        # Mid-episode the table is half updated: resume from the last whole checkpoint instead.
        last = latest_checkpoint(out)
        raise _interrupted(out, last[1] if last else 0, total) from None
    with atomic_path(out / "model.zip") as tmp:
        agent.save(tmp, curve.tolist())
    # The finished table is a checkpoint too (for --resume with more --steps and the best-model choice).
    save_checkpoint(curve.tolist())
    return curve.tolist()


def _algorithm_class(algorithm: str):
    if algorithm == "ppo":
        from stable_baselines3 import PPO

        return PPO
    if algorithm == "sac":
        from stable_baselines3 import SAC

        return SAC
    if algorithm == "dqn":
        from vpdrake.agents.masked_dqn import MaskedDQN

        return MaskedDQN
    from sb3_contrib import MaskablePPO

    return MaskablePPO


def make_vec_env(setup: ExperimentSetup, n_envs: int):
    """`n_envs` copies of the environment: in this process for one, else one subprocess each; episode stats logged."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    if n_envs == 1:
        return VecMonitor(DummyVecEnv([lambda: setup.env]))
    # forkserver: children start clean instead of inheriting this process's Drake and VTK state.
    return VecMonitor(SubprocVecEnv([setup.make_env] * n_envs, start_method="forkserver"))


def _train_sb3(setup: ExperimentSetup, out: Path, total: int, n_envs: int, every: int, start, progress,
               checkpointed: Callable[[int], None]) -> list:
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback

    import torch

    cfg = setup.config
    # The policies are small MLPs: one intra-op thread is faster than several fighting the envs for cores.
    torch.set_num_threads(1)
    cls = _algorithm_class(cfg.algorithm)
    vec = make_vec_env(setup, n_envs)
    ckpt = out / "checkpoints"
    off_policy = cfg.algorithm in OFF_POLICY
    try:
        if start:
            model = cls.load(start[0], env=vec, device="cpu", tensorboard_log=str(out / "tb"))
            buffer = ckpt / f"model_replay_buffer_{start[1]}_steps.pkl"
            if off_policy and buffer.is_file():
                model.load_replay_buffer(buffer)
        else:
            hp = dict(cfg.hyperparameters)
            net = hp.pop("net_arch", [64, 64])
            if off_policy:
                hp.setdefault("learning_starts", min(1000, total // 10))
                # A buffer as long as the run: SB3's default million rows would make each checkpoint ~0.2 GB.
                hp.setdefault("buffer_size", max(1000, min(total, 100_000)))
            model = cls("MlpPolicy", vec, policy_kwargs={"net_arch": net}, seed=cfg.seed, verbose=0, device="cpu",
                        tensorboard_log=str(out / "tb"), **hp)

        save_freq = max(1, every // n_envs)

        class _Progress(BaseCallback):
            def _on_step(self) -> bool:
                if progress:
                    progress(self.num_timesteps, total)
                # Runs after the CheckpointCallback in the list, on the calls it saves at.
                if self.n_calls % save_freq == 0:
                    checkpointed(self.num_timesteps)
                return True

        saver = CheckpointCallback(save_freq=save_freq, save_path=str(ckpt), name_prefix="model",
                                   save_replay_buffer=off_policy)
        remaining = total - model.num_timesteps
        try:
            if remaining > 0:
                model.learn(total_timesteps=remaining, callback=CallbackList([saver, _Progress()]),
                            reset_num_timesteps=start is None, tb_log_name=cfg.algorithm)
        except KeyboardInterrupt:
            model.save(ckpt / f"model_{model.num_timesteps}_steps.zip")
            if off_policy:
                model.save_replay_buffer(ckpt / f"model_replay_buffer_{model.num_timesteps}_steps.pkl")
            checkpointed(model.num_timesteps)
            raise _interrupted(out, model.num_timesteps, total) from None
        with atomic_path(out / "model.zip") as tmp:
            model.save(tmp)
        # The finished model is a checkpoint too: --resume with more --steps extends the run.
        model.save(ckpt / f"model_{model.num_timesteps}_steps.zip")
        if off_policy:
            model.save_replay_buffer(ckpt / f"model_replay_buffer_{model.num_timesteps}_steps.pkl")
    finally:
        vec.close()
    return []
