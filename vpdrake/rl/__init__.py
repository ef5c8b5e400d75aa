"""The reinforcement-learning wing: environments, agents, experiment configs, training and evaluation.

The classical plan path never imports it; `vpdrake plan --planner MODEL.zip` enters through
`policy_views` alone.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from vpdrake.util.errors import VpdrakeError


@dataclass(frozen=True)
class PolicyViews:
    """A trained policy's views and the part and pose it was trained on (where to plan them)."""

    candidates: object              # vpdrake.views.candidates.CandidateSet, in the order the policy took them
    workpiece: str                  # mesh path or bundled name
    pose_xyzrpy: list[float] | None


def policy_views(model: str | Path, workpiece_override: str | None = None) -> PolicyViews:
    """The best deterministic rollout of a trained model.zip on the part and pose of its config."""
    from vpdrake.rl.evaluation import load_policy, rollout, rollout_views
    from vpdrake.rl.experiments import build_setup, load_experiment, workpiece_path

    model = Path(model)
    config_file = model.with_name("config.yaml")
    if not model.is_file() or not config_file.is_file():
        raise VpdrakeError(f"--planner {model}: needs a model.zip and the config.yaml `vpdrake train` wrote beside it")
    cfg = load_experiment(str(config_file))
    setup = build_setup(cfg, workpiece_override)
    best, _ = rollout(setup.env, load_policy(model, setup.env), seed=0)
    return PolicyViews(rollout_views(setup, best), workpiece_path(cfg, workpiece_override),
                       list(cfg.pose_xyzrpy) if cfg.pose_xyzrpy is not None else None)


@dataclass(frozen=True)
class GeneralistViews:
    """The generalist's views on a part (in the order it took them) and the model that chose them."""

    candidates: object              # vpdrake.views.candidates.CandidateSet
    model: Path
    sha256: str
    seconds: float                  # action set, reachability and the rollout (renders of the chosen views)


def generalist_views(model: str | Path, config, workpiece, spec, views: int) -> GeneralistViews:
    """Roll out a generalist model ("generalist": the shipped one, or a model.zip) for `views` views on any part."""
    from vpdrake.rl.generalist.planning import action_directions, load_model, model_file, prepare_lazy, roll_out, sha256_of
    from vpdrake.views.candidates import CandidateSet

    path = model_file(model)
    policy = load_model(path)
    # Only the views the policy picks are collision-checked (and rolled); the plan pipeline checks them again.
    prepared = prepare_lazy(config, workpiece, spec, action_directions(policy))
    if not prepared.mask.any():
        raise VpdrakeError(f"the robot reaches none of the generalist's {len(prepared.mask)} views of the part; "
                           "move the part closer to the robot (--pose) or check its units (--units mm)")
    run = roll_out(policy, prepared, views)
    poses = prepared.poses[run.actions]
    return GeneralistViews(CandidateSet("generalist", poses, tuple(f"generalist action {a}" for a in run.actions)),
                           path, sha256_of(path), prepared.seconds + run.seconds)
