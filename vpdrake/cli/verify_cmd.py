"""`vpdrake verify`: replay an exported program in the Drake cell and check it.

Exit status 0: verified; 1: a check failed; 2: the input is not a program and plan that `vpdrake plan`
wrote (refused before any work).

The program is read as bytes, as the controller reads it: a character outside the program text's
grammar (printable ASCII, lines ending at \\n or \\r\\n) fails the "program text" check (exit 1) with
its line, before anything else is read or rebuilt; a file that is not UTF-8 at all is not a program (exit 2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from vpdrake.cli.common import unit_fraction
from vpdrake.cli.escape import printable
from vpdrake.cli.json_out import JsonSink, add_json_argument, json_output
from vpdrake.schemas import check_plan_version
from vpdrake.util.errors import VpdrakeError

# What verification reads from plan.json: (path of keys, the type the value must have).
PLAN_KEYS: tuple[tuple[tuple[str, ...], type | tuple[type, ...]], ...] = (
    (("cell",), dict), (("workpiece",), dict), (("workpiece", "source"), str), (("workpiece", "sha256"), str),
    (("workpiece", "pose_xyzrpy"), list), (("candidates",), dict), (("candidates", "set"), str),
    (("coverage",), dict), (("coverage", "reachable"), (int, float)),
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("verify", help="replay a plan's program in the cell: coverage, clearance, joint limits "
                                      "(exit 1: a check failed, 2: bad input)")
    p.add_argument("program", metavar="PROGRAM", help="programs/<name>/program.script, .src (KRL) or .mod (RAPID), "
                                                   "with plan.json and any other program file beside it")
    add_json_argument(p, "the checks and the replay's figures")
    p.add_argument("--coverage", type=unit_fraction, default=None, metavar="C",
                   help="the coverage of the reachable area the plan must reach (default: plan.json's target, else 0.95 "
                        "for a plan of the fewest views): a target from outside the folder")
    p.add_argument("--cell", default=None, metavar="FILE",
                   help="your cell file: plan.json's cell must be this one (default: not checked, and verify says so)")
    p.set_defaults(func=run)


def check_program_files(program: Path) -> bytes:
    """The program's bytes; refuse (VpdrakeError) a program that is not UTF-8 text, or a plan.json beside it that
    lacks what verify reads.

    A NUL or any other character outside the program grammar in UTF-8 text is an edit, not bad input:
    run() fails it as a check (exit 1) naming its line.
    """
    fix = "pass the program file that `vpdrake plan` wrote, with its plan.json"
    if not program.is_file():
        raise VpdrakeError(f"program {program} not found; {fix}")
    try:
        data = program.read_bytes()
    except OSError as e:
        raise VpdrakeError(f"program {program} cannot be read ({e.strerror}); {fix}") from None
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        raise VpdrakeError(f"{program} is not a program text file (binary content); {fix}") from None
    plan_path = program.with_name("plan.json")
    if not plan_path.is_file():
        raise VpdrakeError(f"{plan_path} not found; {fix}")
    try:
        doc = json.loads(plan_path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as e:
        raise VpdrakeError(f"{plan_path} is not JSON ({type(e).__name__}); re-run `vpdrake plan`") from None
    check_plan_version(doc, plan_path)  # before its keys: a format this vpdrake does not know is said as such
    for keys, kind in PLAN_KEYS:
        value = doc
        for k in keys:
            value = value.get(k) if isinstance(value, dict) else None
        if value is None or not isinstance(value, kind) or isinstance(value, bool):
            found = "missing" if value is None else f"a {type(value).__name__}"
            raise VpdrakeError(f"{plan_path}: {'.'.join(keys)} is {found}, not a complete vpdrake plan; "
                               "re-run `vpdrake plan`")
    return data


def run(args: argparse.Namespace) -> int:
    from vpdrake.cli.progress import stage_progress
    from vpdrake.planning.verification import verify_program
    from vpdrake.schemas import VERIFY_SCHEMA_VERSION

    program = Path(args.program)
    from vpdrake.setups.verify import multi_plan_of

    multi = multi_plan_of(program)
    if multi is not None:
        check_plan_version(multi[1], multi[0] / "plan.json")
        with json_output(args.json) as sink:
            return _run_setups(args, *multi, sink)
    check_program_files(program)
    with json_output(args.json) as sink:
        progress, close = stage_progress()
        try:
            result, doc = verify_program(args.program, progress, coverage_target=args.coverage, cell=_cell(args))
        finally:
            close()
        for check in result.checks:
            print(_line(check))
        if result.replayed:
            c = result.coverage
            print(f"coverage {c['reachable']:.4f} of reachable (plan: {doc['coverage']['reachable']:.4f}), "
                  f"{c['inspectable']:.4f} of inspectable, {c['total_area']:.4f} of the whole mesh")
            print(f"cycle {result.cycle_s:.2f} s, min clearance {result.min_clearance_m * 1000:.1f} mm, "
                  f"joint-limit margin {result.joint_limit_margin_rad:.3f} rad")
        else:
            print("not replayed: the program is not the one vpdrake writes for its plan.json")
        print("ok" if result.ok else "verification failed")
        sink.write({"schema_version": VERIFY_SCHEMA_VERSION, **result.to_json()})
    return 0 if result.ok else 1


def _run_setups(args: argparse.Namespace, folder: Path, doc: dict, sink: JsonSink) -> int:
    """verify of a multi-setup folder: each setup's checks, then the union's; exit 1 if any fails."""
    from vpdrake.cli.progress import stage_progress
    from vpdrake.schemas import VERIFY_SCHEMA_VERSION
    from vpdrake.setups.verify import verify_setups

    progress, close = stage_progress()
    try:
        results, union = verify_setups(folder, doc, progress, coverage_target=args.coverage, cell=_cell(args))
    finally:
        close()
    for k, result in results:
        for check in result.checks:
            print(f"setup {k}: {_line(check)}")
    print(f"{'ok' if union.ok else 'FAILED'}: {union.name}: {printable(union.detail)}")
    ok = union.ok and all(r.ok for _, r in results)
    print("ok" if ok else "verification failed")
    sink.write({"schema_version": VERIFY_SCHEMA_VERSION, "ok": ok,
                "setups": [{"index": k, **r.to_json()} for k, r in results],
                "whole_surface": {"ok": union.ok, "detail": union.detail}})
    return 0 if ok else 1


def _cell(args: argparse.Namespace):
    """The user's cell file (--cell), checked, or None."""
    from vpdrake.cell.config import load_cell_config

    return load_cell_config(args.cell) if args.cell else None


def _line(check) -> str:
    """'ok: NAME: detail', 'FAILED: NAME: detail' or 'not checked: NAME: why'."""
    from vpdrake.controllers.base import NOT_CHECKED, is_not_checked

    if is_not_checked(check):
        return f"not checked: {check.name}: {printable(check.detail.removeprefix(NOT_CHECKED))}"
    return f"{'ok' if check.ok else 'FAILED'}: {check.name}: {printable(check.detail)}"
