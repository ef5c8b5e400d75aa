"""The README's reinforcement-learning table: train and evaluate configs, print a Markdown table and JSON.

    python -m vpdrake.bench.rl_table [CONFIG ...] [--steps-cap N] [--envs N] [--reuse] [--best] [--json OUT]

Each config trains into runs/<name> (`--reuse` evaluates an existing model instead), then 10
deterministic rollouts of its last model (`--best`: of the best checkpoint, best_model.zip) are
compared with greedy and HiGHS on the same action set and budget.
Coverage is of the whole mesh (the seed's normalisation) measured by vpdrake's engine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vpdrake.util.markdown import markdown_table

DEFAULT_CONFIGS = (
    "seed-run01", "seed-run03", "seed-run04", "seed-run05", "seed-run06",
    "seed-run10", "ours-run10-maskableppo", "seed-run11", "ours-run11-maskableppo",
    "seed-run12", "ours-run12-maskableppo", "seed-run16", "ours-run16-dqn", "ours-run16-maskableppo",
    "seed-run14", "ours-run14-ppo", "seed-run15", "ours-run15-ppo", "ours-run15-sac", "seed-run17",
    "ours-run17-sac", "seed-run18", "ours-run18-sac",
)


def row(name: str, steps_cap: int | None, n_envs: int | None, reuse: bool, runs: Path,
        setting: str | None = None, best: bool = False) -> dict:
    """Train (or reuse) and evaluate one config (in another `setting` if given); the table row as a dict."""
    from dataclasses import replace

    from vpdrake.rl.evaluation import BEST_MODEL, best_checkpoint, evaluate, sensor_alone_bound
    from vpdrake.rl.experiments import build_setup, load_experiment
    from vpdrake.rl.training import train

    cfg = load_experiment(name)
    if setting and setting != cfg.setting:
        cfg = replace(cfg, name=f"{cfg.name}-{setting}-setting", setting=setting)
    setup = build_setup(cfg)
    out = runs / cfg.name
    full = cfg.episodes * cfg.budget
    steps = min(full, steps_cap) if steps_cap else full
    # A stopped run (train.json written at its checkpoints, no model.zip) is reusable for its best checkpoint.
    if reuse and (out / "train.json").is_file() and ((out / "model.zip").is_file() or best):
        info = json.loads((out / "train.json").read_text())
    else:
        info = train(setup, out, steps, n_envs=n_envs)
    chosen = info.get("best_checkpoint")
    if best and not (chosen and (out / BEST_MODEL).is_file()):
        chosen = best_checkpoint(setup, out)   # a run trained before best_model.zip was kept
    result, _ = evaluate(setup, out / (BEST_MODEL if best else "model.zip"), episodes=10)
    discrete = setup.prepared is not None
    alone = sensor_alone_bound(setup)
    return {"config": cfg.name, "algorithm": cfg.algorithm, "setting": cfg.setting,
            "actions": f"{info['num_actions']} ({info['reachable_actions']} reachable)" if discrete
            else f"continuous {'-'.join(cfg.free)}",
            "views": cfg.budget, "steps": info.get("steps_done", info["steps"]),
            "best_steps": chosen["steps"] if best else None,
            "seed_steps": full, "train_s": info["seconds"] + info.get("earlier_seconds", 0.0),
            "n_envs": info.get("n_envs", 1), "agent": result["coverage"]["total_area"]["mean"],
            "agent_inspectable": result["coverage"]["inspectable"]["mean"],
            "greedy": result["greedy_same_budget"]["total_area"],
            "greedy_inspectable": result["greedy_same_budget"]["inspectable"],
            "bound_normalisation": cfg.reward,
            "ilp": (result.get("ilp_same_budget") or {}).get("total_area"),
            "ilp_bound": (result.get("ilp_same_budget") or {}).get("upper_bound"),
            "sensor_alone_bound": alone["upper_bound"] if alone else None,
            "sensor_alone_union": (alone or {}).get("union"),
            "seed_final_mean": (cfg.seed_result or {}).get("final_mean_coverage"),
            "random": (result.get("random_same_budget") or {}).get("total_area"),
            "greedy_note": result.get("greedy_grid", "")}


def _f(v, digits=3) -> str:
    return "" if v is None else f"{v:.{digits}f}"


def _steps(r: dict) -> str:
    steps = f"{r['steps']:,}" + (f" ({r['seed_steps']:,})" if r["steps"] != r["seed_steps"] else "")
    return steps + (f", best at {r['best_steps']:,}" if r.get("best_steps") is not None else "")


def markdown(rows: list[dict]) -> str:
    """The rows as the README's Markdown tables: discrete rows, then continuous rows (their own columns)."""
    discrete = [r for r in rows if not r["actions"].startswith("continuous")]
    continuous = [r for r in rows if r["actions"].startswith("continuous")]
    return "\n\n".join(t for t in (_discrete_table(discrete) if discrete else "",
                                    _continuous_table(continuous) if continuous else "") if t)


def _continuous_table(rows: list[dict]) -> str:
    columns = ["config", "agent", "actions", "views", "steps (seed's)", "train time", "agent", "greedy (grid)",
               "agent / greedy", "random views", "sensor alone: grid ILP (all the grid sees)", "seed's final mean"]
    cells = []
    for r in rows:
        alone = f"{_f(r.get('sensor_alone_bound'))} ({_f(r.get('sensor_alone_union'))})" \
            if r.get("sensor_alone_bound") is not None else ""
        cells.append([r["config"], r["algorithm"], r["actions"], r["views"], _steps(r), f"{r['train_s']:.0f} s",
                      _f(r["agent"]), f"{_f(r['greedy'])} ({r['greedy_note']})", _ratio(r), _f(r.get("random")),
                      alone, _f(r["seed_final_mean"])])
    return markdown_table(columns, cells)


def _discrete_table(rows: list[dict]) -> str:
    columns = ["config", "agent", "actions", "views", "steps (seed's)", "train time", "agent", "greedy",
               "ILP (bound)", "agent / greedy", "bound, sensor alone", "seed's final mean"]
    cells = []
    for r in rows:
        ilp = f"{_f(r['ilp'])} ({_f(r['ilp_bound'])})" if r["ilp"] is not None else ""
        cells.append([r["config"], r["algorithm"], r["actions"], r["views"], _steps(r), f"{r['train_s']:.0f} s",
                      _f(r["agent"]), _f(r["greedy"]), ilp, _ratio(r), _f(r.get("sensor_alone_bound")),
                      _f(r["seed_final_mean"])])
    return markdown_table(columns, cells)


def _ratio(r: dict) -> str:
    return f"{100 * r['agent'] / r['greedy']:.0f} %" if r["greedy"] else ""


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m vpdrake.bench.rl_table", description=__doc__.splitlines()[0])
    p.add_argument("configs", nargs="*", default=list(DEFAULT_CONFIGS))
    p.add_argument("--steps-cap", type=int, default=None, metavar="N", help="train at most N steps per config")
    p.add_argument("--envs", type=int, default=None, metavar="N", help="vectorised environments (default: config's)")
    p.add_argument("--setting", choices=("robot", "seed"), default=None,
                   help="train every discrete config in this setting (seed: the sensor alone, as the seed trained)")
    p.add_argument("--reuse", action="store_true", help="evaluate runs/<name>/model.zip where it exists")
    p.add_argument("--best", action="store_true", help="evaluate each run's best checkpoint (best_model.zip)")
    p.add_argument("--runs", default="runs", metavar="DIR")
    p.add_argument("--json", default=None, metavar="OUT")
    args = p.parse_args(argv)
    rows = []
    for name in args.configs:
        print(f"... {name}", file=sys.stderr, flush=True)
        rows.append(row(name, args.steps_cap, args.envs, args.reuse, Path(args.runs), args.setting, args.best))
        if args.json:
            from vpdrake.util.atomic import write_json_atomic

            write_json_atomic(args.json, rows)
    print(markdown(rows))
    return 0


if __name__ == "__main__":
    from vpdrake.util.errors import VpdrakeError

    try:
        sys.exit(main())
    except VpdrakeError as e:
        print(f"vpdrake: error: {e}", file=sys.stderr)
        sys.exit(2)
