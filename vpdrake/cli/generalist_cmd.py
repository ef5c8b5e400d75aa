"""`vpdrake train generalist-*` and `vpdrake evaluate generalist|MODEL --workpiece FILE --views K`."""

from __future__ import annotations

import argparse
from pathlib import Path

from vpdrake.util.errors import VpdrakeError


def run_train(args: argparse.Namespace) -> int:
    from vpdrake.cli.progress import stage_progress
    from vpdrake.rl.generalist.training import load_config, train_generalist

    if args.workpiece is not None:
        raise VpdrakeError("--workpiece does not apply to a generalist config: it trains on its dataset's parts")
    if args.steps is not None and args.steps < 1:
        raise VpdrakeError("--steps must be positive")
    if args.envs is not None and args.envs < 1:
        raise VpdrakeError("--envs must be at least 1 for a generalist config (its envs share one process)")
    cfg = load_config(args.config)
    out = Path(args.out) if args.out else Path("runs") / cfg.name
    report, close = stage_progress()
    try:
        info = train_generalist(cfg, out, args.steps, resume=args.resume, n_envs=args.envs,
                                progress=lambda d, n: report("train", d, n),
                                imitation_progress=lambda d, n: report("imitation", d, n),
                                trust_model=getattr(args, "trust_model", False))
    finally:
        close()
    cov = info.get("last_100_episode_coverage")
    dagger = f"{len(info['imitation']['rounds'])} DAgger rounds from greedy, then " if "imitation" in info else ""
    print(f"{cfg.name}: {dagger}maskable_ppo, {info['steps_done']} steps on {info['parts']} parts in {info['seconds']:.1f} s "
          f"({info['n_envs']} envs)" + (f"; last 100 training episodes' coverage {cov:.3f}" if cov is not None else "")
          + f"; wrote {out / 'model.zip'}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from vpdrake.cli.common import load_setup
    from vpdrake.rl.generalist.evaluation import evaluate_on_part
    from vpdrake.rl.generalist.planning import (action_directions, load_model_sha256, model_file, prepare_actions,
                                                prepare_lazy)
    from vpdrake.cli.json_out import json_output

    if args.views is None or args.views < 1:
        raise VpdrakeError("the generalist needs --views K (K >= 1), the budget all planners are compared at")
    if args.workpiece is None:
        raise VpdrakeError("the generalist needs --workpiece NAME|FILE: the part to plan (it was not trained on it)")
    path = model_file(args.model)
    # Only the shipped model or one whose sha256 vpdrake recorded beside it, unless trusted (an SB3 zip is a pickle).
    policy, digest = load_model_sha256(path, trust=getattr(args, "trust_model", False))
    setup_args = argparse.Namespace(workpiece=args.workpiece, units=args.units, pose=args.pose, cell=None,
                                    camera=None, no_noise=True, seed=0, sensor=None, on_table=False)
    with json_output(args.json) as sink:
        config, workpiece, spec = load_setup(setup_args)
        n = action_directions(policy)
        prepared = prepare_actions(config, workpiece, spec, n)
        if not prepared.mask.any():
            raise VpdrakeError(f"the robot reaches none of the {len(prepared.mask)} views of {workpiece.name}; move the "
                               "part closer to the robot (--pose) or check its units (--units mm)")
        lazy = lambda: prepare_lazy(config, workpiece, spec, n)  # noqa: E731
        result = evaluate_on_part(policy, prepared, [args.views], lazy=lazy)[args.views]
        result.update(model=str(path), model_sha256=digest, workpiece=workpiece.name,
                      pose_xyzrpy=list(workpiece.pose_xyzrpy))
        p, g, u, r = result["policy"], result["greedy"], result["uniform"], result["random"]
        print(f"{workpiece.name}, K = {args.views}, {result['reachable_actions']} of {result['actions']} actions reachable "
              f"(coverage of the inspectable area; seconds of planning, reachability included)")
        print(f"policy {p['coverage']:.4f} in {p['seconds']:.1f} s; greedy {g['coverage']:.4f} in {g['seconds']:.1f} s; "
              f"uniform {u['coverage']:.4f}; random {r['coverage']:.4f} +- {r['std']:.4f}")
        sink.write(result)
    return 0
