"""Plan a part with the generalist: its action set and reachability, then a rollout that renders only the views it takes."""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import package_folder

SHIPPED_NAME = "generalist"
SHIPPED_MODEL = package_folder("rl", "models") / "generalist.zip"  # its sha256: vpdrake.rl.model_safety.SHIPPED_SHA256


@dataclass(frozen=True)
class PreparedActions:
    """A part's action set after the roll search, its reachability and the engine that renders it."""

    engine: object            # vpdrake.coverage.engine.CoverageEngine (the sensor's default sample spacing)
    poses: np.ndarray         # (A, 4, 4) X_WS at the roll kept
    mask: np.ndarray          # (A,) reachable
    joints: np.ndarray        # (A, 6), NaN where unreachable
    directions: np.ndarray    # (A, 3) unit direction from the part towards the sensor
    base_xy: np.ndarray
    seconds: float            # action set + reachability (IK, collisions, roll search)
    checked: np.ndarray       # (A,) the mask entry is final (roll search and collisions done)
    checker: object = None    # vpdrake.views.reachability.ReachabilityChecker, for lazy checks
    nominal: np.ndarray | None = None  # (A, 4, 4) the actions at their nominal roll, for lazy checks


@dataclass(frozen=True)
class Rollout:
    """The views a policy took, what each measured, and the time it took (observation, inference, renders)."""

    actions: list[int]
    masks: list[np.ndarray]
    coverage: float           # of the inspectable area
    seconds: float


def model_file(model: str | Path) -> Path:
    """The model.zip a --planner / MODEL argument names ("generalist": the shipped one)."""
    path = SHIPPED_MODEL if str(model) == SHIPPED_NAME else Path(model)
    if not path.is_file():
        raise VpdrakeError(f"generalist model {path} not found; pass a model.zip `vpdrake train generalist-...` wrote"
                           + (" (or reinstall vpdrake, whose wheel ships it)" if str(model) == SHIPPED_NAME else ""))
    return path


def sha256_of(path: Path) -> str:
    """Hex sha256 of a file."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def load_model(model: str | Path, trust: bool = False):
    """MaskablePPO from a model.zip (or the shipped one), on the CPU with one torch thread.

    Only the shipped model or one whose sha256 is recorded beside it loads, unless `trust` or
    VPDRAKE_TRUST_MODELS=1: an SB3 zip is a pickle (vpdrake.rl.model_safety)."""
    return load_model_sha256(model, trust)[0]


class InferenceOnlyOptimizer:
    """What a loaded policy holds as its optimizer: no state, no steps (SB3 restores the saved state into it)."""

    def __init__(self, params, **kwargs) -> None:
        self.param_groups: list = []

    def load_state_dict(self, state: dict, **kwargs) -> None:
        pass

    def state_dict(self) -> dict:
        return {}

    def zero_grad(self, set_to_none: bool = True) -> None:
        pass

    def step(self, closure=None) -> None:
        raise RuntimeError("this policy was loaded for rollouts: load it with MaskablePPO.load to train it")


def load_model_sha256(model: str | Path, trust: bool = False):
    """load_model's policy and the sha256 of the very bytes it was loaded from."""
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.save_util import load_from_zip_file

    from vpdrake.rl.model_safety import read_model

    checked = read_model(model_file(model), trust)
    torch.set_num_threads(1)
    try:
        data, _, _ = load_from_zip_file(checked.stream(), device="cpu", load_data=True)
        # A rollout never steps the optimizer; torch's Optimizer imports torch._dynamo on first use (seconds).
        kwargs = {**(data.get("policy_kwargs") or {}), "optimizer_class": InferenceOnlyOptimizer}
        policy = MaskablePPO.load(checked.stream(), device="cpu", custom_objects={"policy_kwargs": kwargs})
    except Exception as e:  # SB3 raises many types for a corrupt or foreign archive
        raise VpdrakeError(f"{checked.path} could not be loaded as a generalist (MaskablePPO) model "
                           f"({type(e).__name__}); pass a model.zip `vpdrake train generalist-...` wrote") from None
    return policy, checked.sha256


def action_directions(policy) -> int:
    """How many view directions the policy's action set has (its actions are directions x stand-offs)."""
    from vpdrake.rl.generalist.actions import STANDOFF_FRACTIONS

    return int(policy.action_space.n) // len(STANDOFF_FRACTIONS)


def _actions_setup(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, n_directions: int | None):
    """What both preparations start from: the cell checked, the engine, the checker, the part-relative actions,
    and the time the (timed) preparation began."""
    from vpdrake.cell.sanity import check_cell
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.rl.generalist.actions import N_DIRECTIONS, build_actions
    from vpdrake.views.reachability import ReachabilityChecker

    check_cell(config, workpiece, spec)
    engine = CoverageEngine(replace(config, noise=False), workpiece, spec)
    t0 = time.perf_counter()  # the plan time counts reachability and the actions, not the engine's samples
    checker = ReachabilityChecker(config, workpiece, spec)
    actions = build_actions(engine.samples.points, workpiece.mesh_in_world().bounds, spec,
                            n_directions or N_DIRECTIONS)
    return engine, checker, actions, t0


def prepare_actions(config: CellConfig, workpiece: Workpiece, spec: SensorSpec,
                    n_directions: int | None = None) -> PreparedActions:
    """Engine, checker, the part-relative actions (n_directions per stand-off) and their best reachable roll (timed)."""
    from vpdrake.views.roll_search import search_rolls

    engine, checker, actions, t0 = _actions_setup(config, workpiece, spec, n_directions)
    found = search_rolls(checker, actions.candidates())
    mask = np.array([r.reachable for r in found.reaches])
    joints = np.full((len(mask), 6), np.nan)
    for a in np.flatnonzero(mask):
        joints[a] = found.reaches[a].q
    return PreparedActions(engine, found.candidates.poses, mask, joints, actions.directions,
                           np.asarray(config.robot_base_xyzrpy[:2], dtype=float), time.perf_counter() - t0,
                           np.ones(len(mask), dtype=bool), checker, actions.poses)


def prepare_lazy(config: CellConfig, workpiece: Workpiece, spec: SensorSpec,
                 n_directions: int | None = None) -> PreparedActions:
    """The actions with an IK-only mask (some roll has an IK solution within the joint limits); collisions and
    the roll search run later, for the actions the policy picks (verify_action): a plan checks K views, not all."""
    from vpdrake.views.reachability import flange_target, rotate_about_optical_axis
    from vpdrake.views.roll_search import ROLL_OFFSETS_DEG

    engine, checker, actions, t0 = _actions_setup(config, workpiece, spec, n_directions)
    rolled = np.stack([rotate_about_optical_axis(actions.poses, np.radians(o)) for o in ROLL_OFFSETS_DEG], axis=1)
    sols = checker.robot.ik_solutions(flange_target(rolled.reshape(-1, 4, 4), checker.X_WB, checker.X_FS),
                                      q_ref=checker.robot.home)
    mask = np.array([len(b) > 0 for b in sols]).reshape(len(actions), -1).any(axis=1)
    return PreparedActions(engine, actions.poses.copy(), mask, np.full((len(mask), 6), np.nan), actions.directions,
                           np.asarray(config.robot_base_xyzrpy[:2], dtype=float), time.perf_counter() - t0,
                           np.zeros(len(mask), dtype=bool), checker, actions.poses)


def verify_action(prepared: PreparedActions, a: int) -> bool:
    """The roll search of one action (the same result as the full search gives it); updates its pose, joints and
    mask entry; True if reachable."""
    from vpdrake.views.candidates import CandidateSet
    from vpdrake.views.roll_search import search_rolls

    found = search_rolls(prepared.checker, CandidateSet("generalist", prepared.nominal[a:a + 1]))
    reach = found.reaches[0]
    prepared.checked[a] = True
    prepared.mask[a] = reach.reachable
    if reach.reachable:
        prepared.poses[a] = found.candidates.poses[0]
        prepared.joints[a] = reach.q
    return reach.reachable


def roll_out(policy, prepared: PreparedActions, budget: int) -> Rollout:
    """The policy's deterministic rollout of `budget` views; each chosen view is checked (if not yet) and rendered
    with the robot."""
    from vpdrake.rl.dataset import TRAIN_SPACING_M
    from vpdrake.rl.generalist.actions import STANDOFF_FRACTIONS
    from vpdrake.rl.generalist.observation import EpisodeState, PartGrid, unoccluded_views

    t0 = time.perf_counter()
    e = prepared.engine
    s = e.samples
    # The unoccluded estimate at the training data's sample density (it is a share of area, as trained).
    stride = max(1, int(round((TRAIN_SPACING_M / s.spacing) ** 2)))
    grid = PartGrid(s.points, s.normals, s.areas * s.inspectable, e.workpiece.mesh_in_world().bounds,
                    prepared.base_xy, prepared.directions[:len(prepared.mask) // len(STANDOFF_FRACTIONS)],
                    e.spec.max_incidence_deg, unoccluded_views(s.points, s.normals, prepared.poses, e.spec,
                                                               e.camera_offsets(), prepared.mask, stride), stride)
    state = EpisodeState(grid, prepared.mask, budget)
    actions, masks = [], []
    while not state.done:
        obs = state.observation()
        a, _ = policy.predict(obs, action_masks=state.action_mask(), deterministic=True)
        a = int(a)
        if not prepared.checked[a] and not verify_action(prepared, a):
            state.forbid(a)  # in collision at every roll: not a step, ask again
            continue
        m = prepared.engine.measure(prepared.poses[a], prepared.joints[a])
        state.take(a, m)
        actions.append(a)
        masks.append(m)
    return Rollout(actions, masks, state.coverage, time.perf_counter() - t0)
