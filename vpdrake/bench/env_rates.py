"""`vpdrake bench`'s env stage: each environment's step rate beside a bare baseline measured in the same run.

The absolute rate moves with the machine and whatever runs beside it (20 % between two runs here), so each
env is reported as a ratio to a baseline that shares its fixed costs: the discrete env to a bare
`DrakeGymEnv` over a trivial Drake system with the same ports and spaces (what Drake's adapter costs by
itself), the continuous env to bare renders of the same cell's cameras (what rendering costs by itself).
The two sides run in alternating rounds; each side's rate is its best round and the ratio is theirs (the
median of the rounds' ratios is printed beside it: under load, a Python-heavy step suffers more than a bare
one). Only the env's own calls are timed, not the agent's choice.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

SEED_STEPS_PER_S = 3.0  # the seed paper's published training rate
ROUNDS = 7


def bare_drake_gym_env(num_obs: int, num_actions: int):
    """A `DrakeGymEnv` over a trivial system with the discrete env's ports and spaces: one periodic update
    stores the action; the observation and reward are constants."""
    import gymnasium
    from pydrake.gym import DrakeGymEnv
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder, LeafSystem

    class Trivial(LeafSystem):
        def __init__(self) -> None:
            super().__init__()
            self._action = self.DeclareVectorInputPort("action", 1)
            self.DeclarePeriodicDiscreteUpdateEvent(1.0, 0.0, self._update)
            xd = self.DeclareDiscreteState(1)
            self.DeclareVectorOutputPort("observations", num_obs, lambda c, o: o.SetZero(), {self.xd_ticket()})
            self.DeclareVectorOutputPort("reward", 1, lambda c, o: o.SetAtIndex(
                0, c.get_discrete_state(xd).GetAtIndex(0) * 0.0), {self.xd_ticket()})

        def _update(self, context, state) -> None:
            state.get_mutable_vector(0).SetFromVector(self._action.Eval(context))

    builder = DiagramBuilder()
    system = builder.AddSystem(Trivial())
    builder.ExportInput(system.get_input_port(0), "actions")
    builder.ExportOutput(system.GetOutputPort("observations"), "observations")
    builder.ExportOutput(system.GetOutputPort("reward"), "reward")
    return DrakeGymEnv(Simulator(builder.Build()), time_step=1.0,
                       action_space=gymnasium.spaces.Box(0.0, float(num_actions - 1), shape=(1,), dtype=np.float64),
                       observation_space=gymnasium.spaces.Box(-1.0, 1.0, shape=(num_obs,), dtype=np.float32),
                       reward="reward", action_port_id="actions", observation_port_id="observations")


def step_rate(env, act: Callable, seconds: float, budget: int) -> float:
    """Steps per second of `env.step` alone (the agent's `act` untimed), resetting after `budget` steps."""
    env.reset(seed=0)
    n, k, spent, t0 = 0, 0, 0.0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        action = act(env)
        t1 = time.perf_counter()
        _, _, term, trunc, _ = env.step(action)
        spent += time.perf_counter() - t1
        n, k = n + 1, k + 1
        if term or trunc or k >= budget:
            env.reset()
            k = 0
    return n / spent


def paired(rate_a: Callable[[float], float], rate_b: Callable[[float], float], seconds: float) -> dict:
    """Alternating rounds of two rate measurements: each side's best round (timeit's practice: the fastest round
    is the one load disturbed least), their ratio b / a, and the median of the rounds' ratios beside it."""
    a, b = [], []
    for _ in range(ROUNDS):
        a.append(rate_a(seconds / ROUNDS))
        b.append(rate_b(seconds / ROUNDS))
    return {"a": max(a), "b": max(b), "ratio_b_to_a": max(b) / max(a),
            "median_ratio_b_to_a": float(np.median(np.array(b) / np.array(a)))}


def bare_render_rate(env, seconds: float) -> float:
    """Renders per second of the continuous env's cell alone: the same cameras, the robot (or the sensor) moved
    to the reference grid's views in turn, every camera's depth image evaluated."""
    from vpdrake.cell.diagram import Cell

    engine = env.engine
    occ = engine.occlusion_spec
    mode = "robot" if env.setting == "robot" else "sensor"
    cell = Cell(engine.config, engine.workpiece, occ, mode=mode, camera_model=engine.camera_model, noise=False,
                depth_range=(occ.depth_min, occ.depth_max))
    _, poses, joints = env.grid_views()
    context = cell.new_context()
    ports = [cell.diagram.GetOutputPort(f"depth_image_{i}") for i in range(cell.num_cameras)]
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        if mode == "robot":
            cell.set_joints(context, joints[n % len(joints)])
        else:
            cell.set_sensor_pose(context, poses[n % len(poses)])
        for port in ports:
            port.Eval(context)
        n += 1
    return n / (time.perf_counter() - t0)


def env_figures(seconds: float) -> dict:
    """Discrete (cached matrix, run 16's grid on the flange) and continuous (rendered) env rates, each beside
    its bare baseline in the same run."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.rl.candidate_pool import prepare_candidates
    from vpdrake.rl.envs.continuous import ContinuousViewEnv
    from vpdrake.rl.envs.factory import discrete_env_from_prepared
    from vpdrake.rl.experiments import candidate_set

    wp, spec, config = load_workpiece("flange"), load_sensor_spec(), CellConfig()
    rng = np.random.default_rng(0)
    cands = candidate_set({"set": "seed-triangle", "step_x": 0.06, "step_y": 0.06, "eps": 0.05},
                          wp.mesh_in_world().bounds)
    budget = 10
    env = discrete_env_from_prepared(prepare_candidates(config, wp, spec, cands), budget=budget)
    m = int(env.action_space.n)
    bare = bare_drake_gym_env(env.observation_space.shape[0], m)
    pick = lambda e: int(rng.choice(np.flatnonzero(e.action_masks())))  # noqa: E731
    any_view = lambda e: np.array([float(rng.integers(m))])  # noqa: E731
    d = paired(lambda s: step_rate(env, pick, s, budget), lambda s: step_rate(bare, any_view, s, budget), seconds)
    out = {"env_discrete_actions": m, "env_discrete_steps_per_s": d["a"], "env_bare_drake_gym_steps_per_s": d["b"],
           "env_discrete_vs_bare_drake_gym": d["ratio_b_to_a"],
           "env_discrete_vs_bare_drake_gym_median": d["median_ratio_b_to_a"]}
    for key, width in (("full_res", spec.width), ("seed_res", 256)):
        cenv = ContinuousViewEnv(config, wp, spec, budget=5, occlusion_width=width)
        move = lambda e: rng.uniform(-1, 1, 2).astype(np.float32)  # noqa: E731
        c = paired(lambda s: step_rate(cenv, move, s, 5), lambda s: bare_render_rate(cenv, s), seconds)
        out[f"env_continuous_steps_per_s_{key}"] = c["a"]
        out[f"env_bare_render_per_s_{key}"] = c["b"]
        out[f"env_continuous_vs_bare_render_{key}"] = c["ratio_b_to_a"]
        out[f"env_continuous_vs_bare_render_{key}_median"] = c["median_ratio_b_to_a"]
    for k in ("env_discrete_steps_per_s", "env_continuous_steps_per_s_full_res", "env_continuous_steps_per_s_seed_res"):
        out[k.replace("steps_per_s", "ratio_to_seed")] = out[k] / SEED_STEPS_PER_S
    return out
