"""`vpdrake sweep`: train a config over seeds and overrides (locally or as Ray tasks); a table of evaluations."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help="train and evaluate a config over a grid of seeds and --set values")
    p.add_argument("config", metavar="CONFIG", help="a bundled config name or a YAML file")
    p.add_argument("--seeds", default="0", metavar="0-4", help="seeds: a range, a list or both (default 0)")
    p.add_argument("--set", action="append", default=[], metavar="key=v1,v2", dest="overrides",
                   help="a config key (or hyperparameters.NAME) and its values; repeat for a grid")
    p.add_argument("--steps", type=int, default=None, metavar="N", help="environment steps per run "
                   "(default: the config's)")
    p.add_argument("--episodes", type=int, default=10, metavar="N", help="deterministic rollouts per evaluation")
    p.add_argument("--workpiece", default=None, metavar="FILE", help="mesh file instead of the config's")
    p.add_argument("--out", default=None, metavar="DIR", help="sweep folder (default runs/sweep-<config name>)")
    p.add_argument("--ray", action="store_true",
                   help="one Ray task per run (the cluster at RAY_ADDRESS, else a local instance)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from vpdrake.rl.experiments import load_experiment
    from vpdrake.rl.sweep import parse_overrides, parse_seeds, run_sweep, sweep_grid
    from vpdrake.util.cluster import backend_for
    from vpdrake.util.errors import VpdrakeError

    if args.steps is not None and args.steps < 1 or args.episodes < 1:
        raise VpdrakeError("--steps and --episodes must be positive")
    cfg = load_experiment(args.config)
    runs = sweep_grid(cfg, parse_seeds(args.seeds), parse_overrides(args.overrides, cfg))
    out = Path(args.out) if args.out else Path("runs") / f"sweep-{cfg.name}"
    print(f"{cfg.name}: {len(runs)} runs into {out}", flush=True)

    def run_done(r: dict) -> None:
        if r["ok"]:
            print(f"{r['run']}: {r['steps']} steps in {r['train_s']:.1f} s, coverage {r['agent_mean']:.4f} "
                  f"(greedy {r['greedy']:.4f})", flush=True)
        else:
            print(f"{r['run']}: failed: {r['error']}", flush=True)

    with backend_for(args.ray) as backend:
        rows = run_sweep(runs, out, steps=args.steps, episodes=args.episodes, workpiece=args.workpiece,
                         backend=backend, run_done=run_done)
    print((out / "table.md").read_text(), end="")
    print(f"wrote {out / 'sweep.json'} and {out / 'table.md'}")
    return 1 if any(not r["ok"] for r in rows) else 0
