"""`vpdrake train` and `vpdrake evaluate`: RL experiments from config files."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from vpdrake.cli.json_out import add_json_argument, json_output

# Why --trust-model exists (docs/rl.md, model files).
TRUST_HELP = ("an SB3 zip is a pickle: loading it runs its code; only for models from a source you trust; "
              "VPDRAKE_TRUST_MODELS=1 does the same for every command")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train an agent from a config (bundled name, e.g. seed-run01, or a YAML file)")
    p.add_argument("config", metavar="CONFIG")
    p.add_argument("--workpiece", default=None, metavar="FILE", help="mesh file instead of the config's")
    p.add_argument("--steps", type=int, default=None, metavar="N", help="environment steps (default: the config's)")
    p.add_argument("--out", default=None, metavar="DIR", help="run folder (default runs/<config name>)")
    p.add_argument("--envs", type=int, default=None, metavar="N",
                   help="vectorised environments, one subprocess each (default: the config's; 0 = one per core)")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="STEPS",
                   help="steps between checkpoints in DIR/checkpoints (default: the config's)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its newest checkpoint")
    p.add_argument("--trust-model", action="store_true",
                   help="--resume from a checkpoint whose sha256 vpdrake did not record beside it (" + TRUST_HELP + ")")
    p.set_defaults(func=run_train)
    e = sub.add_parser("evaluate", help="deterministic rollouts of a trained model; coverage statistics")
    e.add_argument("model", metavar="runs/NAME/model.zip")
    e.add_argument("--episodes", type=int, default=10)
    e.add_argument("--workpiece", default=None, metavar="FILE", help="mesh file instead of the config's")
    add_json_argument(e, "the rollouts' statistics")
    e.add_argument("--plan", default=None, metavar="FILE",
                   help="where the best rollout's views go (default: plan.json beside the model)")
    # The generalist (MODEL = generalist or its model.zip) plans any part: these place it and set the budget.
    e.add_argument("--units", choices=("m", "mm"), default="m", help="generalist: units of the mesh file")
    e.add_argument("--pose", nargs=6, type=float, default=None, metavar=("X", "Y", "Z", "ROLL", "PITCH", "YAW"),
                   help="generalist: where the mesh origin goes (m, rad; default: on the table, or the catalog's)")
    e.add_argument("--views", type=int, default=None, metavar="K", help="generalist: the view budget K")
    e.add_argument("--trust-model", action="store_true",
                   help="load a model whose sha256 vpdrake did not record beside it (" + TRUST_HELP + ")")
    e.set_defaults(func=run_evaluate)


def run_train(args: argparse.Namespace) -> int:
    from vpdrake.cli.progress import stage_progress
    from vpdrake.util.errors import VpdrakeError
    from vpdrake.rl.experiments import build_setup, load_experiment
    from vpdrake.rl.training import train

    from vpdrake.cli import generalist_cmd
    from vpdrake.rl.generalist.kind import is_generalist

    if is_generalist(args.config):
        return generalist_cmd.run_train(args)
    cfg = load_experiment(args.config)
    if args.steps is not None and args.steps < 1:
        raise VpdrakeError("--steps must be positive")
    if args.envs is not None and args.envs < 0:
        raise VpdrakeError("--envs must be 0 (one per core) or more")
    if args.checkpoint_every is not None and args.checkpoint_every < 1:
        raise VpdrakeError("--checkpoint-every must be positive")
    n_envs = (os.cpu_count() or 1) if args.envs == 0 else args.envs
    setup = build_setup(cfg, args.workpiece)
    out = Path(args.out) if args.out else Path("runs") / cfg.name
    report, close = stage_progress()  # a bar on a terminal, one line when training ends
    report("train", 0, args.steps or cfg.episodes * cfg.budget)  # the stage's time counts from here
    try:
        info = train(setup, out, args.steps, lambda done, total: report("train", done, total), n_envs=n_envs,
                     resume=args.resume, checkpoint_every=args.checkpoint_every, trust_model=args.trust_model)
    finally:
        close()
    actions = (f"{info['reachable_actions']} of {info['num_actions']} actions reachable" if info["num_actions"]
               else "continuous actions")
    resumed = (f", resumed at {info['resumed_from']} (+{info['earlier_seconds']:.1f} s before)"
               if info["resumed_from"] else "")
    print(f"{cfg.name}: {cfg.algorithm}, {info['steps']} steps{resumed} in {info['seconds']:.1f} s "
          f"({info['n_envs']} env{'s' if info['n_envs'] > 1 else ''}), {actions}; "
          f"wrote {out / 'model.zip'}")
    b = info.get("best_checkpoint")
    if b:
        print(f"best checkpoint: {b['steps']} steps, coverage {b['coverage']:.4f} of a deterministic rollout; "
              f"wrote {out / 'best_model.zip'}")
    return 0


def run_evaluate(args: argparse.Namespace) -> int:
    from vpdrake.util.atomic import write_json_atomic
    from vpdrake.util.errors import VpdrakeError
    from vpdrake.rl.evaluation import evaluate, rollout_document
    from vpdrake.rl.experiments import build_setup, load_experiment
    from vpdrake.rl.model_safety import read_model

    from vpdrake.cli import generalist_cmd
    from vpdrake.rl.generalist.kind import is_generalist

    if is_generalist(args.model):
        return generalist_cmd.run_evaluate(args)
    model = Path(args.model)
    config_file = model.with_name("config.yaml")
    if not config_file.is_file():
        raise VpdrakeError(f"{config_file} not found; evaluate needs the config.yaml that `vpdrake train` wrote")
    if not model.is_file():
        raise VpdrakeError(f"model {model} not found; train one with `vpdrake train CONFIG`")
    # Read once and checked before the setup is built (an SB3 zip is a pickle); evaluated from these bytes.
    checked = read_model(model, trust=args.trust_model)
    with json_output(args.json) as sink:
        cfg = load_experiment(str(config_file))
        setup = build_setup(cfg, args.workpiece)
        result, best = evaluate(setup, checked, args.episodes)
        c, g = result["coverage"], result["greedy_same_budget"]
        print(f"{cfg.name}: {args.episodes} deterministic rollouts of {cfg.budget} views")
        print(f"coverage of inspectable {c['inspectable']['mean']:.4f} +- {c['inspectable']['std']:.4f} "
              f"(max {c['inspectable']['max']:.4f}); of the whole mesh {c['total_area']['mean']:.4f}; "
              f"greedy at the same budget {g['inspectable']:.4f} / {g['total_area']:.4f}")
        i = result.get("ilp_same_budget")
        if i:
            print(f"ILP at the same budget {i['inspectable']:.4f} / {i['total_area']:.4f} "
                  f"(no {cfg.budget} of these views can exceed {i['upper_bound']:.4f} of the {i['normalisation']} area)")
        result["best_rollout"] = best
        plan = Path(args.plan) if args.plan else model.with_name("plan.json")
        write_json_atomic(plan, rollout_document(setup, model, best, result))
        print(f"wrote {plan} (the best rollout's views)")
        sink.write(result)
    return 0
