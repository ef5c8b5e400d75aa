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


def is_generalist(model: str | Path) -> bool:
    """MODEL names the generalist (the shipped one or a generalist run's zip), by content; loads no torch."""
    from vpdrake.rl.generalist.kind import is_generalist as by_content

    return by_content(model)


def policy_views(model: str | Path, workpiece_override: str | None = None, trust: bool = False) -> PolicyViews:
    """The best deterministic rollout of a trained model.zip on the part and pose of its config.

    An SB3 model loads only if its sha256 is recorded beside it (vpdrake wrote it there), unless `trust`
    or VPDRAKE_TRUST_MODELS=1: an SB3 zip is a pickle (vpdrake.rl.model_safety)."""
    from vpdrake.rl.evaluation import load_policy, rollout, rollout_views
    from vpdrake.rl.experiments import build_setup, load_experiment, workpiece_path
    from vpdrake.rl.model_safety import read_model

    model = Path(model)
    config_file = model.with_name("config.yaml")
    if not model.is_file() or not config_file.is_file():
        raise VpdrakeError(f"--planner {model}: needs a model.zip and the config.yaml `vpdrake train` wrote beside it")
    checked = read_model(model, trust)  # before the setup is built: a refused model costs nothing
    cfg = load_experiment(str(config_file))
    setup = build_setup(cfg, workpiece_override)
    best, _ = rollout(setup.env, load_policy(checked, setup.env), seed=0)
    return PolicyViews(rollout_views(setup, best), workpiece_path(cfg, workpiece_override),
                       list(cfg.pose_xyzrpy) if cfg.pose_xyzrpy is not None else None)


@dataclass(frozen=True)
class GeneralistViews:
    """The generalist's views on a part (in the order it took them) and the model that chose them."""

    candidates: object              # vpdrake.views.candidates.CandidateSet
    model: Path
    sha256: str
    seconds: float                  # action set, reachability and the rollout (renders of the chosen views)


def generalist_views(model: str | Path, config, workpiece, spec, views: int, trust: bool = False) -> GeneralistViews:
    """Roll out a generalist model ("generalist": the shipped one, or a model.zip) for `views` views on any part.

    The model loads only if it is the shipped one or its sha256 is recorded beside it, unless `trust` or
    VPDRAKE_TRUST_MODELS=1 (vpdrake.rl.model_safety)."""
    from vpdrake.rl.generalist.planning import action_directions, load_model_sha256, model_file, prepare_lazy, roll_out
    from vpdrake.views.candidates import CandidateSet

    path = model_file(model)
    policy, digest = load_model_sha256(path, trust)
    # Only the views the policy picks are collision-checked (and rolled); the plan pipeline checks them again.
    prepared = prepare_lazy(config, workpiece, spec, action_directions(policy))
    if not prepared.mask.any():
        raise VpdrakeError(f"the robot reaches none of the generalist's {len(prepared.mask)} views of the part; "
                           "move the part closer to the robot (--pose) or check its units (--units mm)")
    run = roll_out(policy, prepared, views)
    poses = prepared.poses[run.actions]
    return GeneralistViews(CandidateSet("generalist", poses, tuple(f"generalist action {a}" for a in run.actions)),
                           path, digest, prepared.seconds + run.seconds)
