"""`vpdrake plan`: from a mesh to a verified, ordered robot program with its log and report."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from vpdrake.cli.common import (add_cell_args, add_workpiece_args, load_setup, non_negative_int, positive_int,
                                positive_seconds, unit_fraction, with_build_estimate)
from vpdrake.cli.escape import printable
from vpdrake.cli.json_out import JsonSink, add_json_argument, json_output
from vpdrake.planning.time_budget import DEFAULT_TIME_LIMIT_S, TimeBudget
from vpdrake.util.errors import VpdrakeError

if TYPE_CHECKING:
    from vpdrake.exports.report_png import ReportJob

GENERALIST_VIEWS = 10  # --planner generalist without --views


def register(sub: argparse._SubParsersAction) -> None:
    from vpdrake.coverage.matrix import METHODS
    from vpdrake.planning.pipeline import CANDIDATE_SETS
    from vpdrake.planning.refinement import REFINE_ROUNDS

    p = sub.add_parser("plan", help="plan, order and verify the views; write URScript, plan.json, poses.csv, MCAP, report")
    add_workpiece_args(p, positional=True)
    add_cell_args(p)
    g = p.add_mutually_exclusive_group()
    g.add_argument("--views", type=positive_int, default=None, metavar="K", help="most coverage with K views")
    g.add_argument("--coverage", type=unit_fraction, default=None, metavar="C",
                   help="fewest views covering C of the reachable area (default 0.95)")
    p.add_argument("--planner", default="ilp", metavar="greedy|ilp|generalist|MODEL",
                   help="greedy, ilp (HiGHS from the greedy start; default), generalist (the shipped learned "
                        "planner, --views K, any part) or a trained runs/NAME/model.zip whose views become the program")
    p.add_argument("--candidates", choices=CANDIDATE_SETS, default="surface", help="candidate view set")
    p.add_argument("--trust-model", action="store_true",
                   help="load a --planner MODEL whose sha256 vpdrake did not record beside it (an SB3 zip is a pickle: "
                        "loading it runs its code; VPDRAKE_TRUST_MODELS=1 does the same everywhere)")
    p.add_argument("--time-limit", type=positive_seconds, default=DEFAULT_TIME_LIMIT_S, metavar="S",
                   help=f"the planning time (s, default {DEFAULT_TIME_LIMIT_S:g}): {TimeBudget().describe()}; a plan not "
                        "proven optimal gets a second pass with the views around its own (--refine-views)")
    p.add_argument("--refine-views", type=non_negative_int, default=REFINE_ROUNDS, metavar="N",
                   help=f"for a plan not proven optimal, candidate views around its views, round by round, until N "
                        f"rounds in a row find no plan of fewer views (default {REFINE_ROUNDS}; 0: off)")
    p.add_argument("--setups", default=None, metavar="auto|N|FILE",
                   help="measure the whole part over several setups (placements): auto (the fewest of its stable "
                        "resting poses reaching the coverage of the whole surface), N (exactly N), or a setups.yaml "
                        "(pose:, matrix: or flip: per setup); default: one setup, the part as given")
    p.add_argument("--turntable", action="store_true",
                   help="the part sits on the cell's turntable (cell.yaml turntable:) and is measured at each of its "
                        "angles, the program turning the table between them; with --setups, each setup is a fixture "
                        "on it; alone, the part as given")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default programs/<workpiece>)")
    p.add_argument("--meshcat", action="store_true", help="show the planned views in Meshcat")
    add_json_argument(p, "plan.json (a multi-setup plan: its top plan.json)", bare=True)
    p.add_argument("--occlusion", choices=METHODS, default="rays",
                   help="how the visibility matrix decides occlusion: rays from each camera to each sample "
                        "(default), or Drake's rendered depth images (slower); the views are verified by rendering")
    p.add_argument("--ray", action="store_true",
                   help="build the visibility matrix on Ray (the cluster at RAY_ADDRESS, else a local instance)")
    p.add_argument("--workers", type=positive_int, default=None, metavar="N",
                   help="processes building the visibility matrix here (default: one per core; on Ray: its actors)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from vpdrake.exports.report_png import ReportJob

    # Started first: it imports matplotlib while this process imports the rest and plans.
    report = ReportJob.start()
    try:
        with json_output(args.json) as sink:
            return _plan(args, report, sink)
    finally:
        if report is not None:
            report.close()


def _plan(args: argparse.Namespace, report: ReportJob | None, sink: JsonSink) -> int:
    """`run` with report.png's drawing process started (None: report.png is drawn here); plan.json to `sink`."""
    from vpdrake.cli.progress import stage_progress
    from vpdrake.util.cluster import backend_for
    from vpdrake.util.names import sanitize_name
    from vpdrake.util.folders import PROGRAMS_DIR
    from vpdrake.jobs.plan_job import PlanRequest, coverage_target, plan_part, write_part

    policy, planner_info = None, None
    generalist = _is_generalist(args.planner)
    if generalist and args.coverage is not None:
        raise VpdrakeError("--coverage does not apply to the generalist: give --views K "
                           f"(default {GENERALIST_VIEWS})")
    if args.planner not in ("greedy", "ilp") and not generalist:
        if not args.planner.endswith(".zip") and not Path(args.planner).exists():
            import difflib

            close = difflib.get_close_matches(args.planner.lower(), ("greedy", "ilp", "generalist"), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise VpdrakeError(f"--planner {args.planner!r}: {hint}use greedy, ilp, generalist or a trained "
                               "runs/NAME/model.zip")
        if args.views or args.coverage is not None:
            raise VpdrakeError("--views and --coverage do not apply to a policy: it plans its own budget of views")
        policy = _policy_views(args)
    from vpdrake.cli.checks import check_output_folder

    from vpdrake.util.machine import cap_workers

    args.workers = cap_workers(args.workers, remote=args.ray)
    if args.out:
        check_output_folder(Path(args.out))  # before the setup is loaded or a policy rolled out
    coverage = coverage_target(args.views, args.coverage)
    config, workpiece, spec = load_setup(args)
    if generalist:
        from vpdrake.rl import generalist_views

        found = generalist_views(args.planner, config, workpiece, spec, args.views or GENERALIST_VIEWS,
                                 trust=args.trust_model)
        policy, coverage = found.candidates, None
        planner_info = {"model": str(found.model), "model_sha256": found.sha256, "rollout_seconds": found.seconds}
    out = check_output_folder(Path(args.out) if args.out else PROGRAMS_DIR / sanitize_name(workpiece.name))
    if args.setups is not None or args.turntable:
        from vpdrake.cli.setups_plan import plan_over_setups

        status = plan_over_setups(args, config, workpiece, spec, out, coverage, policy)
        sink.write_file(out / "plan.json")
        return status
    request = PlanRequest(views=args.views, coverage=coverage, planner=args.planner,
                          candidates=policy or args.candidates, time_limit=args.time_limit,
                          refine_views=args.refine_views, occlusion=args.occlusion, workers=args.workers,
                          planner_info=planner_info)
    progress, close = stage_progress()
    # On Ray the build's processes are its actors; here, this one and its helpers.
    progress = with_build_estimate(progress, len(workpiece.mesh.faces), args.occlusion,
                                   workers=1 if args.ray else args.workers)
    try:
        with backend_for(args.ray) as backend:
            plan = plan_part(config, workpiece, spec, request, progress=progress, visibility_backend=backend)
        if policy:
            dropped = len(policy) - len(plan.views)
            print(f"policy {printable(args.planner)}: {len(policy)} views; {len(plan.views)} reachable and adding "
                  "coverage" + (f", {dropped} dropped (unreachable or seeing nothing new)" if dropped else ""))
        written = write_part(out, plan, config, workpiece, spec, request, progress=progress, report=report,
                             retry="--pose or --candidates")
    finally:
        close()
    if args.meshcat:
        _show(plan, workpiece, spec, config, out)
    a = plan.prepared.basis.areas_m2()
    c = plan.coverage
    print(f"workpiece {printable(workpiece.name)}: area {a['total_area']:.4f} m2, inspectable {a['inspectable']:.4f}, "
          f"measurable {a['measurable']:.4f}, reachable {a['reachable']:.4f} "
          f"({a['reachable'] / a['inspectable']:.1%} of the inspectable surface is reachable at all)")
    r = plan.prepared.candidate_reasons
    own = plan.prepared.neighbours
    near = f" ({own} of them the plan's own, from around its first plan)" if own else ""
    print(f"candidates ({policy.name if policy else args.candidates}): {len(plan.prepared.candidates)}{near}, "
          f"reachable {r['ok']}, out of reach {r['out_of_reach']}, joint limits {r['joint_limits']}, "
          f"collision {r['collision']}")
    cover = plan.cover  # the bound as proven, and how (plan.json planner.bound / method)
    bound = f">= {cover.bound:.0f} views" if cover.objective == "set_cover" else f"<= {cover.bound:.4g} m2"
    gap = ("the policy's views" if policy else
           f"proven gap {cover.gap:.2%}, {bound} by {cover.bound_method}" if not cover.optimal
           else f"proven optimal, {bound} by {cover.bound_method}")
    print(f"views: {len(plan.views)} ({args.planner}, {gap}); coverage {c['reachable']:.4f} of reachable, "
          f"{c['inspectable']:.4f} of inspectable, {c['total_area']:.4f} of the whole mesh (seed's normalisation), "
          f"seed voxel method {written.seed_voxel:.4f}")
    print(f"one setup: {1 - c['total_area']:.1%} of the part's whole surface is not measured (it faces the table, "
          f"points away or lies out of reach in this placement); --setups auto plans more placements to measure it")
    from vpdrake.controllers import controller_of

    cyc, params = plan.path.timeline.cycle, plan.path.timeline.params
    language = controller_of(config).language
    timing = (f"{language} synchronised PTP at joint speeds up to {max(params.joint_speed):.2f} rad/s and "
              f"{max(params.joint_accel):.2f} rad/s2" if params.synchronised else
              f"{language} movej a={params.accel:g} rad/s2, v={params.speed:g} rad/s")
    print(f"cycle: {cyc['total_s']:.1f} s ({cyc['motion_s']:.1f} s motion, {cyc['settle_s']:.1f} s settle, "
          f"{cyc['capture_s']:.1f} s capture; {config.robot_model().label}, {timing})")
    print(f"path: min clearance {plan.path.min_clearance * 1000:.1f} mm, "
          f"{sum(w.kind == 'via' for w in plan.path.waypoints)} via-points; verified reachable and collision free")
    for f in written.files:
        print(f"wrote {printable(f)}")
    sink.write_file(out / "plan.json")
    return 0


def _is_generalist(planner: str) -> bool:
    """--planner names the generalist: "generalist" (the shipped model) or a model zip of a generalist run."""
    if planner == "generalist":
        return True
    if not planner.endswith(".zip"):
        return False  # a classical plan loads nothing of vpdrake.rl (tests/test_layout.py)
    from vpdrake.rl import is_generalist

    return is_generalist(planner)


def _policy_views(args: argparse.Namespace):
    """The policy's views; plans on the same part at the same pose the policy saw."""
    from vpdrake.rl import policy_views

    if args.pose is not None:
        raise VpdrakeError("--pose does not apply to a policy: it was trained with the part at its config's pose")
    found = policy_views(args.planner, args.workpiece, trust=args.trust_model)
    args.workpiece, args.pose = found.workpiece, found.pose_xyzrpy
    return found.candidates


def _show(plan, workpiece, spec, config, out: Path) -> None:
    """Play the program in a live Meshcat; wait for Enter only on a terminal (never block a pipe or a job)."""
    import sys

    from vpdrake.exports.review_html import show_plan

    meshcat = show_plan(plan, workpiece, spec, config)
    if sys.stdin is not None and sys.stdin.isatty():
        input(f"Meshcat: {meshcat.web_url()}  (the program plays there; Enter closes it) ")
    else:
        print(f"Meshcat: {meshcat.web_url()} closes now (stdin is not a terminal); "
              f"{out / 'review.html'} holds the same recording")
