"""`vpdrake bench`: speed, scale and plan-quality figures, printed and as JSON."""

from __future__ import annotations

import argparse

from vpdrake.cli.json_out import add_json_argument, json_output


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure speed, scale and plan quality (README figures)")
    p.add_argument("--quick", action="store_true", help="a smoke run of about two minutes")
    add_json_argument(p, "the figures")
    p.add_argument("--only", default=None, metavar="STAGE,...",
                   help="run only these stages of env, coverage, visibility, plan, quality, dqn, scaling (the default: all of them), and robots, setups (only when named: tens of cold plans)")
    p.add_argument("--model", action="append", default=[], metavar="runs/NAME/model.zip",
                   help="add a trained model's coverage to the quality table (repeatable)")
    p.set_defaults(func=run)


def _flat(prefix: str, value, rows: list) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flat(f"{prefix}.{k}" if prefix else k, v, rows)
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _flat(f"{prefix}[{i}]", v, rows)
    else:
        rows.append((prefix, value))


def run(args: argparse.Namespace) -> int:
    import sys
    from pathlib import Path

    from vpdrake.bench.suite import EXTRA_STAGES, STAGES
    from vpdrake.bench.suite import run as run_bench
    from vpdrake.util.errors import VpdrakeError

    only = tuple(s.strip() for s in args.only.split(",") if s.strip()) if args.only else STAGES
    if not only or set(only) - set(STAGES) - set(EXTRA_STAGES):
        raise VpdrakeError(f"--only {args.only!r}: choose stages among {', '.join(STAGES + EXTRA_STAGES)}")
    with json_output(args.json) as sink:
        res = run_bench(args.quick, progress=lambda stage: print(f"... {stage}", file=sys.stderr, flush=True),
                        models=[Path(m) for m in args.model], only=only)
        tables = {k: res[k].pop("table") for k in ("robots", "setups")
                  if isinstance(res.get(k), dict) and "table" in res[k]}
        rows: list = []
        _flat("", res, rows)
        for k, v in rows:
            print(f"{k:<60} {v:.4g}" if isinstance(v, float) else f"{k:<60} {v}")
        if "robots" in tables:
            print(f"\nEvery bundled robot on {res['robots']['part']} (docs/robots.md):\n{tables['robots']}")
        if "setups" in tables:
            print(f"\nMulti-setup plans, --setups auto (docs/setups.md):\n{tables['setups']}")
        sink.write(res)
    return 0
