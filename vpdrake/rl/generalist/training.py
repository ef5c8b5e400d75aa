"""Train the generalist: MaskablePPO over the dataset's parts in vectorised envs, checkpoints and resume.

A config may start the policy by imitating greedy on the training parts first (imitation_rounds,
vpdrake.rl.generalist.imitation); PPO then fine-tunes the same network on the reward.

MaskablePPO because the action set is discrete with a per-part mask (unreachable and taken views): the
mask keeps the policy's probability off them instead of teaching it by penalties, and an on-policy
method needs no replay buffer of 20k-float voxel observations.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml

from vpdrake.rl.experiments import earlier_seconds
from vpdrake.rl.generalist.kind import CONFIG_DIR, PLANNER_KIND, bundled_generalist_configs
from vpdrake.util.atomic import atomic_path, write_json_atomic, write_text_atomic
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.typed_yaml import Must, Range, check_fields, from_data, one_line, read_yaml

# The config file's schema is GeneralistConfig's annotations (vpdrake.util.typed_yaml reads them); a config
# made in code is checked the same way, in __post_init__.
_Count = Annotated[int, Range(1, 1_000_000_000)]
_Seed = Annotated[int, Range(0, 2**32 - 1)]
_Width = Annotated[int, Range(1, 4096)]
# The 16^3 voxel grid takes a 4^3-patch layer and at most two 2^3-patch layers (vpdrake.rl.generalist.features).
_Channels = Annotated[tuple[_Width, ...], Must(lambda v: 1 <= len(v) <= 3, "a list of 1 to 3 whole numbers, each in "
                                               "[1, 4096] (the voxel grid's conv layers)")]
_Layers = Annotated[tuple[_Width, ...], Range(1, 4096)]   # may be empty: no hidden layer


@dataclass(frozen=True)
class GeneralistConfig:
    """A generalist training run (YAML: vpdrake/rl/configs/generalist-*.yaml)."""

    name: Annotated[str, one_line()]
    description: str = ""
    planner: Literal["generalist"] = PLANNER_KIND   # marks the config (and its run folder) as the generalist's
    dataset: Annotated[str, one_line(1000)] = "runs/generalist-data"   # folder written by `vpdrake dataset build`
    dataset_parts: Annotated[int, Range(1, 1_000_000)] = 64
    dataset_seed: _Seed = 0
    # an episode's budget is drawn from these
    budgets: Annotated[tuple[int, ...], Range(1, 10_000), Must(
        bool, "a list of at least one whole number, each in [1, 10000]")] = (5, 10, 20)
    steps: _Count = 100_000
    n_envs: Annotated[int, Range(1, 1024)] = 8   # in this process: a step is a lookup, subprocesses would cost more
    seed: _Seed = 0
    checkpoint_every: _Count = 10_000
    cnn_channels: _Channels = (32, 64)
    features_dim: _Width = 256
    net_arch: _Layers = (256,)
    # "mlp": SB3's output layer; "per_action": one scorer shared by all actions
    head: Literal["mlp", "per_action"] = "mlp"
    # DAgger rounds from greedy before PPO (vpdrake.rl.generalist.imitation)
    imitation_rounds: Annotated[int, Range(0, 1000)] = 0
    imitation_epochs: Annotated[int, Range(1, 100_000)] = 8
    imitation_lr: Annotated[float, Range(0.0, 1.0, lo_open=True)] = 1e-3
    hyperparameters: dict[str, Any] = field(default_factory=dict)   # passed to MaskablePPO, which checks them

    def __post_init__(self) -> None:
        check_fields(self, "generalist config")


def load_config(name_or_path: str) -> GeneralistConfig:
    """A bundled generalist config by name (generalist-*) or a YAML file, every key checked (one line otherwise)."""
    path = Path(name_or_path)
    if not path.is_file():
        path = CONFIG_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        raise VpdrakeError(f"no generalist config {name_or_path!r}; use a file or one of: {', '.join(bundled_generalist_configs())}")
    where = f"generalist config {path}"
    raw = read_yaml(path, where)
    if raw is None:
        raise VpdrakeError(f"{where} is empty; give at least its name and planner: generalist")
    return from_data(raw, GeneralistConfig, where)


def make_env(cfg: GeneralistConfig, parts: list, n_envs: int):
    """`n_envs` GeneralistEnvs over the same parts (in this process), episode statistics recorded."""
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.rl.generalist.env import GeneralistEnv

    base_xy = CellConfig().robot_base_xyzrpy[:2]
    spec = load_sensor_spec()
    grids: dict = {}  # one observation grid per part for all the envs
    makers = [(lambda k=k: GeneralistEnv(parts, base_xy, spec, cfg.budgets, seed=cfg.seed * 1000 + k,
                                         grids=grids)) for k in range(n_envs)]
    return VecMonitor(DummyVecEnv(makers))


def new_model(cfg: GeneralistConfig, env):
    """An untrained MaskablePPO with the voxel CNN."""
    from sb3_contrib import MaskablePPO

    from vpdrake.rl.generalist.features import VoxelCNN, VoxelCNNWithVector

    per_action = cfg.head == "per_action"
    kwargs = {"features_extractor_class": VoxelCNNWithVector if per_action else VoxelCNN,
              "features_extractor_kwargs": {"channels": cfg.cnn_channels, "features_dim": cfg.features_dim},
              "net_arch": {"pi": [], "vf": list(cfg.net_arch)} if per_action else list(cfg.net_arch)}
    policy: object = "MultiInputPolicy"
    if per_action:
        from vpdrake.rl.generalist.policy import PerActionPolicy

        policy = PerActionPolicy
    return MaskablePPO(policy, env, policy_kwargs=kwargs, seed=cfg.seed, verbose=0, device="cpu",
                       **cfg.hyperparameters)


def train_generalist(cfg: GeneralistConfig, out: Path, steps: int | None = None, *, resume: bool = False,
                     n_envs: int | None = None, parts: list | None = None,
                     progress: Callable[[int, int], None] | None = None,
                     imitation_progress: Callable[[int, int], None] | None = None, trust_model: bool = False) -> dict:
    """Train into `out` (model.zip, config.yaml, train.json, checkpoints/); `resume` continues the newest checkpoint.

    `parts` (PartData) replaces the config's dataset folder (tests); progress(steps done, total) during PPO,
    imitation_progress(rounds done, rounds) during the config's DAgger rounds. Each model file's sha256
    goes into the models.sha256.json beside it; a checkpoint to resume whose sha256 is not there loads
    only with `trust_model` (an SB3 zip is a pickle: vpdrake.rl.model_safety).
    """
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.callbacks import BaseCallback, CallbackList

    from vpdrake.rl.dataset import dataset_files, load_part
    from vpdrake.rl.experiments import latest_checkpoint
    from vpdrake.rl.model_safety import read_model, record_model, recording_checkpoints

    torch.set_num_threads(1)  # a small network next to the envs: one thread is faster on few cores
    out = Path(out)
    total = int(steps or cfg.steps)
    n_envs = int(n_envs or cfg.n_envs)
    if parts is None:
        files = dataset_files(Path(cfg.dataset))
        if len(files) < cfg.dataset_parts:
            raise VpdrakeError(f"{cfg.dataset} holds {len(files)} parts, the config needs {cfg.dataset_parts}; run "
                               f"`vpdrake dataset build --parts {cfg.dataset_parts} --seed {cfg.dataset_seed} "
                               f"--out {cfg.dataset}`")
        parts = [load_part(f) for f in files[:cfg.dataset_parts]]
    start = latest_checkpoint(out) if resume else None
    if resume:
        saved = out / "config.yaml"
        if not saved.is_file() or load_config(str(saved)) != cfg:
            raise VpdrakeError(f"--resume: {saved} is missing or differs from this config; train into a new --out")
        if start is None:
            raise VpdrakeError(f"--resume: no checkpoint in {out / 'checkpoints'}; train without --resume")
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / "config.yaml", yaml.safe_dump(_plain(asdict(cfg)), sort_keys=False))
    checked = read_model(start[0], trust_model) if start else None  # read once, checked, loaded from these bytes
    env = make_env(cfg, parts, n_envs)
    model = MaskablePPO.load(checked.stream(), env=env, device="cpu") if checked else new_model(cfg, env)
    info = {"config": cfg.name, "steps": total, "parts": len(parts), "n_envs": n_envs, "command": " ".join(sys.argv),
            "resumed_from": start[1] if start else 0, "earlier_seconds": earlier_seconds(out) if start else 0.0}
    t0 = time.perf_counter()
    every = max(1, cfg.checkpoint_every // n_envs)

    finals: list[float] = []  # coverage at the end of each training episode

    class _Report(BaseCallback):
        def _on_step(self) -> bool:
            for done, inf in zip(self.locals["dones"], self.locals["infos"]):
                if done:
                    finals.append(float(inf["coverage"]))
            if progress and self.num_timesteps <= total:  # the last rollout may run past the total
                progress(self.num_timesteps, total)
            if self.n_calls % every == 0:
                write_json_atomic(out / "train.json", {**info, "steps_done": self.num_timesteps,
                                                       "seconds": time.perf_counter() - t0, "finished": False})
            return True

    if cfg.imitation_rounds and start is None:
        from vpdrake.rl.generalist.imitation import imitate_greedy

        t_im = time.perf_counter()
        if imitation_progress:
            imitation_progress(0, cfg.imitation_rounds)
        info["imitation"] = imitate_greedy(model, env.unwrapped.envs[0], cfg.budgets, cfg.imitation_rounds,
                                           cfg.imitation_epochs, lr=cfg.imitation_lr, progress=imitation_progress)
        info["imitation"]["seconds"] = time.perf_counter() - t_im
        (out / "checkpoints").mkdir(exist_ok=True)
        model.save(out / "checkpoints" / "model_0_steps.zip")
        record_model(out / "checkpoints" / "model_0_steps.zip")

    saver = recording_checkpoints(save_freq=every, save_path=str(out / "checkpoints"), name_prefix="model")
    try:
        if total > model.num_timesteps:
            model.learn(total - model.num_timesteps, callback=CallbackList([saver, _Report()]),
                        reset_num_timesteps=start is None)
    except KeyboardInterrupt:
        model.save(out / "checkpoints" / f"model_{model.num_timesteps}_steps.zip")
        record_model(out / "checkpoints" / f"model_{model.num_timesteps}_steps.zip")
        raise VpdrakeError(f"interrupted at {model.num_timesteps} steps; continue with `vpdrake train CONFIG "
                           f"--out {out} --resume`") from None
    with atomic_path(out / "model.zip") as tmp:
        model.save(tmp)
    record_model(out / "model.zip")
    model.save(out / "checkpoints" / f"model_{model.num_timesteps}_steps.zip")
    record_model(out / "checkpoints" / f"model_{model.num_timesteps}_steps.zip")
    info.update(steps_done=int(model.num_timesteps), finished=True, seconds=time.perf_counter() - t0,
                episodes=len(finals), last_100_episode_coverage=float(np.mean(finals[-100:])) if finals else None)
    write_json_atomic(out / "train.json", info)
    return info


def _plain(value):
    """Tuples as lists, so the saved config.yaml is plain YAML."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
