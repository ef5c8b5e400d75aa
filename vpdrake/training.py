"""Experiments as files: a config names the mesh, action space, budget and algorithm; train and evaluate it.

Bundled configs live in vpdrake/configs/ (`seed-run01` ... after the seed paper's run numbers, and
`ours-...`); a config file path works too. Each run folder gets the resolved config beside the model.
"""

from __future__ import annotations

import json
import sys
import time
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vpdrake.candidates import CandidateSet, SeedGridParams, seed_grid, seed_random
from vpdrake.errors import VpdrakeError
from vpdrake.paths import REPO_ROOT

CONFIG_DIR = Path(__file__).parent / "configs"
ALGORITHMS = ("qlearning", "dqn", "maskable_ppo", "ppo")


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
    known = {f.name for f in fields(ExperimentConfig)}
    if set(raw) - known:
        raise VpdrakeError(f"config {path}: unknown keys {sorted(set(raw) - known)}; known: {sorted(known)}")
    try:
        cfg = ExperimentConfig(**raw)
    except TypeError as e:
        raise VpdrakeError(f"config {path}: {e}") from None
    if cfg.algorithm not in ALGORITHMS:
        raise VpdrakeError(f"config {path}: algorithm {cfg.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    return cfg


def _workpiece_path(cfg: ExperimentConfig, override: str | None) -> str:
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
    config: ExperimentConfig
    env: Any
    prepared: Any


def build_setup(cfg: ExperimentConfig, workpiece_override: str | None = None) -> ExperimentSetup:
    """The environment of an experiment: its cell, mesh, candidate set and cached visibility matrix."""
    from vpdrake.cell_config import CellConfig
    from vpdrake.envs.factory import discrete_env_from_prepared
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import prepare_candidates
    from vpdrake.sensor import load_sensor_spec

    config = CellConfig(noise=False)
    wp = load_workpiece(_workpiece_path(cfg, workpiece_override), pose=cfg.pose_xyzrpy, table_z=config.table.top_z)
    spec = load_sensor_spec()
    if cfg.env == "continuous":
        from vpdrake.envs.continuous import ContinuousViewEnv

        if cfg.algorithm != "ppo":
            raise VpdrakeError(f"config {cfg.name}: the continuous environment trains with ppo, not {cfg.algorithm}")
        env = ContinuousViewEnv(config, wp, spec, free=tuple(cfg.free), fixed=cfg.fixed, budget=cfg.budget)
        return ExperimentSetup(cfg, env, None)
    if cfg.algorithm == "ppo":
        raise VpdrakeError(f"config {cfg.name}: ppo needs env: continuous; use maskable_ppo for discrete actions")
    cands = candidate_set(cfg.candidates, wp.mesh_in_world().bounds, cfg.seed)
    prep = prepare_candidates(config, wp, spec, cands)
    env = discrete_env_from_prepared(prep, budget=cfg.budget, normalisation=cfg.reward)
    return ExperimentSetup(cfg, env, prep)


def train(setup: ExperimentSetup, out: Path, steps: int | None = None,
          progress: Callable[[int, int], None] | None = None) -> dict:
    """Train the config's agent; writes out/model.zip, out/config.yaml, out/train.json."""
    cfg, env = setup.config, setup.env
    out.mkdir(parents=True, exist_ok=True)
    total = steps if steps is not None else cfg.episodes * cfg.budget
    t0 = time.perf_counter()
    hp = dict(cfg.hyperparameters)
    if cfg.algorithm == "qlearning":
        from vpdrake.agents.qlearning import QLearningAgent, QLearningParams

        agent = QLearningAgent(env.action_space.n, QLearningParams(**hp), seed=cfg.seed)
        episodes = max(1, total // cfg.budget)
        curve = agent.train(env, episodes, progress=(lambda k, n: progress(k * cfg.budget, n * cfg.budget))
                            if progress else None)
        with open(out / "model.zip", "wb") as f:
            np.savez(f, q=agent.q, kind=np.array("qlearning"), num_actions=np.array(env.action_space.n))
        history = curve.tolist()
    else:
        from stable_baselines3.common.callbacks import BaseCallback

        class _Progress(BaseCallback):
            def _on_step(self) -> bool:
                if progress:
                    progress(self.num_timesteps, total)
                return True

        net = hp.pop("net_arch", [64, 64])
        if cfg.algorithm == "ppo":
            from stable_baselines3 import PPO

            model = PPO("MlpPolicy", env, policy_kwargs={"net_arch": net}, seed=cfg.seed, verbose=0,
                        tensorboard_log=str(out / "tb"), **hp)
        elif cfg.algorithm == "dqn":
            from vpdrake.agents.masked_dqn import MaskedDQN

            model = MaskedDQN("MlpPolicy", env, policy_kwargs={"net_arch": net}, seed=cfg.seed, verbose=0,
                              learning_starts=min(1000, total // 10), tensorboard_log=str(out / "tb"), **hp)
        else:
            from sb3_contrib import MaskablePPO

            model = MaskablePPO("MlpPolicy", env, policy_kwargs={"net_arch": net}, seed=cfg.seed, verbose=0,
                                tensorboard_log=str(out / "tb"), **hp)
        model.learn(total_timesteps=total, callback=_Progress())
        model.save(out / "model.zip")
        history = []
    discrete = cfg.env == "discrete"
    info = {"config": cfg.name, "algorithm": cfg.algorithm, "steps": total, "seconds": time.perf_counter() - t0,
            "num_actions": int(env.action_space.n) if discrete else None,
            "reachable_actions": int(env.reachable.sum()) if discrete else None,
            "episode_coverage": history, "command": " ".join(sys.argv)}
    (out / "config.yaml").write_text(yaml.safe_dump(asdict(cfg), sort_keys=False))
    (out / "train.json").write_text(json.dumps(info, indent=2) + "\n")
    return info


def load_policy(model_path: Path, env) -> Callable[[np.ndarray, np.ndarray, int], int]:
    """A deterministic policy (obs, mask, last action) -> action from a model.zip; clear errors otherwise."""
    model_path = Path(model_path)
    if not model_path.is_file():
        raise VpdrakeError(f"model {model_path} not found; train one with `vpdrake train CONFIG`")
    try:
        with zipfile.ZipFile(model_path) as z:
            names = set(z.namelist())
            meta = json.loads(z.read("data")) if "data" in names else {}
    except zipfile.BadZipFile:
        raise VpdrakeError(f"{model_path} is not a vpdrake/SB3 model (not a zip file); re-train it") from None
    if isinstance(env.action_space, __import__("gymnasium").spaces.Box):
        from stable_baselines3 import PPO

        try:
            model = PPO.load(model_path, device="cpu")
        except Exception as e:  # SB3 raises many types for a corrupt or foreign archive
            raise VpdrakeError(f"{model_path} could not be loaded as a PPO model ({type(e).__name__}); re-train it") from None
        if model.action_space.shape != env.action_space.shape or model.observation_space.shape != env.observation_space.shape:
            raise VpdrakeError(f"{model_path} expects actions {model.action_space.shape} and observations "
                               f"{model.observation_space.shape}; this environment has {env.action_space.shape} and "
                               f"{env.observation_space.shape} (use the config it was trained with)")
        return lambda obs, mask, last: model.predict(obs, deterministic=True)[0]
    n = env.action_space.n
    if "q.npy" in names:
        data = np.load(model_path)
        q = data["q"]
        if q.shape != (n + 1, n):
            raise VpdrakeError(f"{model_path} is a Q-table for {q.shape[1]} actions; this environment has {n} "
                               f"(use the config it was trained with)")
        return lambda obs, mask, last: int(np.flatnonzero(mask)[np.argmax(q[last + 1, mask])])
    if "data" not in names:
        raise VpdrakeError(f"{model_path} is neither an SB3 model nor a vpdrake Q-table; re-train it")
    algo = "dqn" if "exploration_rate" in meta else "maskable_ppo"
    try:
        if algo == "dqn":
            from vpdrake.agents.masked_dqn import MaskedDQN

            model = MaskedDQN.load(model_path, device="cpu")
        else:
            from sb3_contrib import MaskablePPO

            model = MaskablePPO.load(model_path, device="cpu")
    except Exception as e:  # SB3 raises many types for a corrupt archive
        raise VpdrakeError(f"{model_path} could not be loaded ({type(e).__name__}); re-train it") from None
    if getattr(model.action_space, "n", None) != n or model.observation_space.shape != env.observation_space.shape:
        raise VpdrakeError(f"{model_path} expects {getattr(model.action_space, 'n', '?')} actions and observations of "
                           f"shape {model.observation_space.shape}; this environment has {n} and "
                           f"{env.observation_space.shape} (use the config it was trained with)")
    return lambda obs, mask, last: int(model.predict(obs, deterministic=True, action_masks=mask)[0])


def rollout(env, policy, seed: int) -> tuple[list, float]:
    """One deterministic episode: the actions taken and the env's final coverage."""
    obs, _ = env.reset(seed=seed)
    actions, done, last, info = [], False, -1, {"coverage": 0.0}
    masks = getattr(env, "action_masks", lambda: None)
    while not done:
        a = policy(obs, masks(), last)
        obs, _, term, trunc, info = env.step(a)
        actions.append(a)
        last, done = a, term or trunc
    return actions, float(info["coverage"])


def coverage_of(prep, actions: list[int]) -> dict[str, float]:
    """Inspectable and whole-mesh coverage of a set of candidate indices (from the cached matrix)."""
    s = prep.engine.samples
    pos = {int(c): j for j, c in enumerate(prep.pool_index)}
    covered = np.zeros(len(s), dtype=bool)
    M = prep.pool_matrix
    for a in actions:
        if a in pos:
            j = pos[a]
            covered[M.indices[M.indptr[j]:M.indptr[j + 1]]] = True
    return {"inspectable": float(s.areas[covered & s.inspectable].sum() / s.inspectable_area),
            "total_area": float(s.areas[covered].sum() / s.total_area)}


def evaluate(setup: ExperimentSetup, model_path: Path, episodes: int = 10) -> tuple[dict, list[int]]:
    """Coverage statistics of deterministic rollouts, the greedy planner at the same budget, the best rollout."""
    from vpdrake.planning.set_cover import greedy_max_coverage

    policy = load_policy(model_path, setup.env)
    rolled = [rollout(setup.env, policy, seed=k) for k in range(episodes)]
    runs = [r for r, _ in rolled]
    if setup.prepared is None:
        return _evaluate_continuous(setup, runs, [c for _, c in rolled])
    covs = [coverage_of(setup.prepared, r) for r in runs]
    stats = {key: {"mean": float(np.mean([c[key] for c in covs])), "std": float(np.std([c[key] for c in covs])),
                   "max": float(np.max([c[key] for c in covs]))} for key in ("inspectable", "total_area")}
    s = setup.prepared.engine.samples
    weights = s.areas * (s.inspectable if setup.config.reward == "inspectable" else np.ones(len(s), bool))
    g = greedy_max_coverage(setup.prepared.pool_matrix, weights, k=setup.config.budget)
    greedy = coverage_of(setup.prepared, [int(setup.prepared.pool_index[j]) for j in g.views])
    best = runs[int(np.argmax([c["inspectable"] for c in covs]))]
    return {"episodes": episodes, "coverage": stats, "greedy_same_budget": greedy,
            "seed_result": setup.config.seed_result}, best


def _evaluate_continuous(setup: ExperimentSetup, runs: list, inspectable: list[float], grid: int = 8) -> tuple[dict, list]:
    """Continuous runs: rollout statistics, and greedy at the same budget over a grid of the free components."""
    import itertools

    from vpdrake.coverage.matrix import build_visibility_matrix
    from vpdrake.planning.set_cover import greedy_max_coverage

    env = setup.env
    s = env.engine.samples
    to_total = s.inspectable_area / s.total_area
    covs = [{"inspectable": c, "total_area": c * to_total} for c in inspectable]
    stats = {key: {"mean": float(np.mean([c[key] for c in covs])), "std": float(np.std([c[key] for c in covs])),
                   "max": float(np.max([c[key] for c in covs]))} for key in ("inspectable", "total_area")}
    k = env.action_space.shape[0]
    axis = np.linspace(-1, 1, grid)
    actions = [np.array(a) for a in itertools.product(axis, repeat=k)] if k <= 3 else []
    reach = [(a, env.checker.check(env.pose_of(a))) for a in actions]
    ok = [(a, r) for a, r in reach if r.reachable]
    greedy = {"inspectable": 0.0, "total_area": 0.0}
    if ok:
        M = build_visibility_matrix(env.engine, np.array([env.pose_of(a) for a, _ in ok]),
                                    np.array([r.q for _, r in ok]), workers=1).matrix
        g = greedy_max_coverage(M, s.areas * s.inspectable, k=setup.config.budget)
        greedy = {"inspectable": g.covered_area / s.inspectable_area, "total_area": g.covered_area / s.total_area}
    best = runs[int(np.argmax(inspectable))]
    return {"episodes": len(runs), "coverage": stats, "greedy_same_budget": greedy,
            "greedy_grid": f"{grid}^{k} actions", "seed_result": setup.config.seed_result}, \
        [np.asarray(a).tolist() for a in best]
