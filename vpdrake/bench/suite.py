"""`vpdrake bench`: speed, scale and plan quality side by side with the seed's methods.

Every figure is measured in this run on this machine (`machine`); ratios against the seed compare with
its published 3 steps/s. `quick` keeps the whole run under about two minutes (smoke test).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vpdrake.bench.tables import bench_parts

def visibility_figures(n_views: int) -> dict:
    """Candidate views evaluated per second (robot rendered, all cores, no cache) on the default part."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.coverage.matrix import build_visibility_matrix
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import make_candidates
    from vpdrake.views.reachability import ReachabilityChecker
    from vpdrake.cell.sensor import load_sensor_spec

    wp, spec, config = load_workpiece(None), load_sensor_spec(), CellConfig(noise=False)
    engine = CoverageEngine(config, wp, spec)
    checker = ReachabilityChecker(config, wp, spec)
    cands = make_candidates("surface", engine)
    reaches = checker.check_many(cands.poses[: 4 * n_views])
    ok = [i for i, r in enumerate(reaches) if r.reachable][:n_views]
    out: dict = {"visibility_views": len(ok)}
    # Both occlusion methods on the same views, side by side: rendered depth images and rays.
    for method, key in (("render", "visibility_views_per_s"), ("rays", "visibility_views_per_s_rays")):
        t0 = time.perf_counter()
        build_visibility_matrix(engine, cands.poses[ok], np.array([reaches[i].q for i in ok]), use_cache=False,
                                method=method)
        out[key] = len(ok) / (time.perf_counter() - t0)
    out["visibility_rays_speedup"] = out["visibility_views_per_s_rays"] / out["visibility_views_per_s"]
    return out


LARGE_PART = "abc_mesh_1_scale_4"  # the seed's mesh, at its pose (#16)
HUGE_TRIANGLES = 1_300_000  # the size of #17's case: the default part subdivided to 1.39 M triangles


def _plan_case(part: str | None, pose: tuple | None) -> dict:
    """One `vpdrake plan` (the library call the CLI makes) with an empty cache in this process: its time,
    stage timings, plan quality and the peak memory of the process tree."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.planning.pipeline import plan_inspection
    from vpdrake.planning.time_budget import TimeBudget

    watch = _PeakWatch()
    with tempfile.TemporaryDirectory() as cache:
        os.environ["VPDRAKE_CACHE"] = cache  # this process is the case's own: no need to restore it
        t0 = time.perf_counter()
        plan = plan_inspection(CellConfig(), load_workpiece(part, pose=pose), load_sensor_spec(),
                               budget=TimeBudget())  # `vpdrake plan`'s default
        seconds = time.perf_counter() - t0
    cover = plan.cover
    # The program's cycle by the controller's movej profile at the cell's speed and acceleration (#15).
    return {"seconds": seconds, "peak_rss_mb": watch.stop(), "triangles": len(plan.prepared.engine.workpiece.mesh.faces),
            "views": len(plan.views), "bound": cover.bound,
            "gap": cover.gap, "bound_method": cover.bound_method, "coverage": plan.coverage,
            "reachable_share": plan.prepared.basis.areas_m2()["reachable"] / plan.prepared.engine.samples.inspectable_area,
            "timings_s": plan.timings, "cycle": plan.path.timeline.cycle}


def run_plan_case(part: str | None, pose: tuple | None) -> dict:
    """A cold `vpdrake plan` of one part in a fresh process (its cold start and peak memory its own): _plan_case's figures."""
    args = [sys.executable, "-m", "vpdrake.bench.suite", "--plan-case", part or "", *map(str, pose or ())]
    r = subprocess.run(args, capture_output=True, text=True, timeout=7200)
    if r.returncode != 0:
        raise RuntimeError(f"plan case {part or 'default'} failed: {r.stderr.strip().splitlines()[-1:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def plan_figure(large: bool = True) -> dict:
    """`vpdrake plan` with an empty cache on the default part and (where present, `large`) the seed's
    abc_mesh_1_scale_4 at its pose: seconds, peak memory, views and their proven bound."""
    from vpdrake.mesh.workpieces import seed_mesh

    d = run_plan_case(None, None)
    out = {"plan_seconds_default": d["seconds"], "plan_peak_rss_mb_default": d["peak_rss_mb"],
           "plan_views_default": d["views"], "plan_bound_default": d["bound"],
           "plan_coverage_default": d["coverage"], "cycle_seconds_default": d["cycle"]["total_s"],
           "cycle_default": d["cycle"], "plan_default": d}
    mesh, pose = seed_mesh(LARGE_PART)
    if large and Path(mesh).is_file():
        g = run_plan_case(mesh, pose)
        out.update({"plan_seconds_large": g["seconds"], "plan_peak_rss_mb_large": g["peak_rss_mb"],
                    "plan_views_large": g["views"], "plan_bound_large": g["bound"],
                    "plan_large": g})
    if large:
        # The size limit's case (#17): the default part subdivided to 1.39 M triangles (the same surface).
        with tempfile.TemporaryDirectory() as tmp:
            path = _subdivided_default(HUGE_TRIANGLES, Path(tmp))
            h = run_plan_case(str(path), _default_pose())
        out.update({"plan_seconds_huge": h["seconds"], "plan_peak_rss_mb_huge": h["peak_rss_mb"],
                    "plan_triangles_huge": h.get("triangles"), "plan_huge": h})
    return out


def _default_pose() -> tuple:
    from vpdrake.mesh.workpieces import load_workpiece

    return tuple(load_workpiece(None).pose_xyzrpy)


def _subdivided_default(triangles: int, folder: Path) -> Path:
    """The default part's mesh subdivided (4 triangles per triangle, the same surface) to ~`triangles`, as an OBJ."""
    import trimesh

    from vpdrake.mesh.workpieces import load_workpiece

    mesh = load_workpiece(None).mesh
    while len(mesh.faces) * 4 <= triangles * 1.5:
        mesh = mesh.subdivide()
    path = folder / "part.obj"
    trimesh.Trimesh(mesh.vertices, mesh.faces).export(path)
    return path


def quality_figures(parts: list[tuple[str, tuple | None]], ks: tuple[int, ...], time_limit: float) -> dict:
    """Per part: greedy and ILP coverage at each K, views for 95 % / 99 % of the inspectable area, and the cold
    `vpdrake plan` as typed (the README's plan-quality row: views, bound, gap, reachable share, seconds, cycle)."""
    from vpdrake.bench.plans import plan_row
    from vpdrake.cell.config import CellConfig
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import prepare
    from vpdrake.planning.selection import plan_views
    from vpdrake.cell.sensor import load_sensor_spec

    out = {}
    for name, pose in parts:
        wp = load_workpiece(name, pose=pose)
        prep = prepare(CellConfig(), wp, load_sensor_spec())
        s = prep.engine.samples
        w = s.areas * s.inspectable
        A = prep.pool_matrix
        coverable = float(w[np.asarray(A.sum(axis=1)).ravel() > 0].sum())
        row: dict = {"inspectable_area_m2": s.inspectable_area, "total_area_m2": s.total_area,
                     "reachable_fraction_of_inspectable": prep.basis.areas_m2()["reachable"] / s.inspectable_area}
        for k in ks:
            g = plan_views(A, w, k=k, planner="greedy")
            i = plan_views(A, w, k=k, planner="ilp", time_limit=time_limit)
            row[f"k{k}"] = {"greedy": {"inspectable": g.covered_area / s.inspectable_area,
                                       "total_area": g.covered_area / s.total_area},
                            "ilp": {"inspectable": i.covered_area / s.inspectable_area,
                                    "total_area": i.covered_area / s.total_area, "gap": i.gap}}
        for target in (0.95, 0.99):
            # Of the inspectable area (None where the cell cannot reach that much), and of what it can reach.
            t = target * s.inspectable_area
            row[f"views_for_{int(target * 100)}_inspectable"] = (
                len(plan_views(A, w, target_fraction=t / coverable, planner="ilp", time_limit=time_limit).views)
                if t <= coverable else None)
            cover = plan_views(A, w, target_fraction=target, planner="ilp", time_limit=time_limit)
            row[f"views_for_{int(target * 100)}_reachable"] = len(cover.views)
            # The proven lower bound on that count, its gap and how it was proven (#16).
            row[f"cover_{int(target * 100)}_reachable"] = {"views": len(cover.views), "bound": cover.bound,
                                                           "gap": cover.gap, "bound_method": cover.bound_method,
                                                           "seconds": cover.seconds}
        # The first pass on the pool above; the command's plan goes on with the views around it (#16).
        row["plan"] = plan_row(str(name), pose)
        out[Path(str(name)).stem] = row
    return out


def dqn_figure(steps: int) -> dict:
    """Wall time of a DQN training run of a seed configuration (run 16; the bracket if its mesh is absent)."""
    from vpdrake.util.folders import SEED_MESHES_DIR
    from vpdrake.rl.experiments import build_setup, load_experiment
    from vpdrake.rl.training import train

    name = "seed-run16" if (SEED_MESHES_DIR / "workpiece_1.STL").is_file() else "ours-bracket-dqn"
    setup = build_setup(load_experiment(name))
    with tempfile.TemporaryDirectory() as out:
        info = train(setup, Path(out), steps=steps)
    # Only a run of the target's length is the figure; a shorter one (--quick) says it is scaled.
    key = "dqn_seconds_per_20k_steps" if steps == 20_000 else "dqn_seconds_per_20k_steps_extrapolated"
    return {"dqn_config": name, "dqn_steps": steps, "dqn_seconds": info["seconds"],
            key: info["seconds"] * 20_000 / steps}


def rl_figures(models: list[Path], episodes: int = 10) -> dict:
    """Per trained model: its deterministic rollouts' coverage beside greedy on the same actions and budget."""
    from vpdrake.util.errors import VpdrakeError
    from vpdrake.rl.evaluation import evaluate
    from vpdrake.rl.experiments import build_setup, load_experiment

    out: dict = {}
    for model in models:
        config_file = Path(model).with_name("config.yaml")
        if not config_file.is_file():
            raise VpdrakeError(f"{config_file} not found; --model takes a model.zip written by `vpdrake train`")
        cfg = load_experiment(str(config_file))
        result, _ = evaluate(build_setup(cfg), Path(model), episodes)
        part = Path(str(cfg.workpiece)).stem
        out.setdefault(part, {})[cfg.name] = {
            "algorithm": cfg.algorithm, "budget": cfg.budget, "agent": result["coverage"],
            "greedy_same_budget": result["greedy_same_budget"]}
    return out


def _hwm_mb(pid: int | str = "self") -> float:
    """Peak resident memory of a process since it started its program (VmHWM; unlike ru_maxrss, not
    inherited from the parent across fork + exec), MB; 0 if it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return 0.0


class _PeakWatch:
    """Samples the peak memory of this process and of each of its children (the visibility workers)."""

    def __init__(self, period_s: float = 0.2) -> None:
        import threading

        self.children: dict[int, float] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(period_s,), daemon=True)
        self._thread.start()

    def _run(self, period_s: float) -> None:
        import psutil

        me = psutil.Process()
        while not self._stop.wait(period_s):
            for child in me.children(recursive=True):
                self.children[child.pid] = max(self.children.get(child.pid, 0.0), _hwm_mb(child.pid))

    def stop(self) -> float:
        """An upper bound of the tree's peak: this process's peak plus every worker's own peak, MB."""
        self._stop.set()
        self._thread.join()
        return _hwm_mb() + sum(self.children.values())


def _scaling_setup(triangles: int, candidates: int):
    """The default part subdivided to ~`triangles`, its engine (sensor alone) and `candidates` surface views."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import make_candidates

    wp = load_workpiece(None)
    big = load_workpiece(_subdivided_default(triangles, Path(tempfile.mkdtemp())), pose=wp.pose_xyzrpy)
    engine = CoverageEngine(CellConfig(noise=False), big, load_sensor_spec())
    poses = make_candidates("surface", engine).poses
    return int(len(big.mesh.faces)), engine, poses[np.resize(np.arange(len(poses)), candidates)]


def _scaling_case(triangles: int, candidates: int, workers: int) -> dict:
    """One visibility build (sensor alone) on the default part subdivided to ~`triangles`; peak RSS of the tree."""
    from vpdrake.coverage.matrix import build_visibility_matrix

    watch = _PeakWatch()
    n_tri, engine, poses = _scaling_setup(triangles, candidates)
    t0 = time.perf_counter()
    M = build_visibility_matrix(engine, poses, None, workers=workers, use_cache=False).matrix
    seconds = time.perf_counter() - t0
    peak = watch.stop()
    return {"triangles": n_tri, "candidates": candidates, "samples": len(engine.samples),
            "workers": workers, "backend": "local", "seconds": seconds, "ms_per_view": 1000 * seconds / candidates,
            "views_per_s": candidates / seconds,
            "matrix_mb": (M.data.nbytes + M.indices.nbytes + M.indptr.nbytes) / 2**20,
            "peak_rss_mb": peak, "peak_worker_mb": max(watch.children.values(), default=peak)}


def _ray_scaling_case(triangles: int, candidates: int, workers: int) -> dict:
    """The same build on `workers` Ray actors of a local instance: views/s, overhead per task, peak memory per worker."""
    from vpdrake.coverage import matrix
    from vpdrake.coverage.cluster_build import measure_columns
    from vpdrake.util.cluster import ray_cluster

    os.environ.pop("RAY_ADDRESS", None)  # always a local instance of `workers` CPUs, never the user's cluster
    n_tri, engine, poses = _scaling_setup(triangles, candidates)
    t0 = time.perf_counter()
    with ray_cluster(num_cpus=workers):
        started = time.perf_counter() - t0
        _, rep = measure_columns(poses, None, init=matrix._init_worker, init_args=matrix.worker_args(engine),
                                 measure_chunk=matrix._measure_chunk, chunk=24, workers=workers)
    return {"triangles": n_tri, "candidates": candidates, "samples": len(engine.samples), "workers": rep.actors,
            "backend": "ray", "seconds": rep.wall_s, "ms_per_view": 1000 * rep.wall_s / candidates,
            "views_per_s": candidates / rep.wall_s, "tasks": rep.tasks,
            "overhead_per_task_ms": 1000 * rep.overhead_per_task_s, "actor_start_s": rep.startup_s / rep.actors,
            "ray_start_s": started, "peak_worker_mb": rep.peak_worker_mb}


def scaling_figures(cases: list[tuple]) -> dict:
    """Each case (triangles, candidates, workers[, "ray"]) in its own process, so its peak memory is its own;
    growth exponents between the local cases."""
    out = []
    for tri, cand, workers, *backend in cases:
        flag = "--ray-case" if backend == ["ray"] else "--case"
        r = subprocess.run([sys.executable, "-m", "vpdrake.bench.suite", flag, str(tri), str(cand),
                            str(workers)], capture_output=True, text=True, timeout=7200)
        if r.returncode != 0:
            raise RuntimeError(f"scaling case {tri} x {cand} failed: {r.stderr.strip().splitlines()[-1:]}")
        out.append(json.loads(r.stdout.strip().splitlines()[-1]))
    return {"cases": out, "growth": _growth([c for c in out if c["backend"] == "local"])}


def _growth(cases: list[dict]) -> dict:
    """Log-log slopes of time per view against triangles (100 views) and of total time against candidates."""
    def slope(rows: list[dict], x: str, y: str) -> float | None:
        if len(rows) < 2:
            return None
        xs, ys = np.log([r[x] for r in rows]), np.log([r[y] for r in rows])
        return float(np.polyfit(xs, ys, 1)[0])

    base_cand = min(r["candidates"] for r in cases)
    by_tri = [r for r in cases if r["candidates"] == base_cand]
    small_tri = min(r["triangles"] for r in cases)
    by_cand = [r for r in cases if r["triangles"] == small_tri and r["workers"] == 1]
    out = {"seconds_per_view_vs_triangles_exponent": slope(by_tri, "triangles", "ms_per_view"),
           "seconds_vs_candidates_exponent": slope(by_cand, "candidates", "seconds"),
           "peak_rss_vs_triangles_exponent": slope(by_tri, "triangles", "peak_rss_mb")}
    return {k: v for k, v in out.items() if v is not None}


STAGES = ("env", "coverage", "visibility", "plan", "quality", "dqn", "scaling")
# Run when named (--only): every bundled arm, and multi-setup plans of the bench parts (tens of cold plans).
EXTRA_STAGES = ("robots", "setups")


def run(quick: bool = False, progress: Callable[[str], None] | None = None, models: list[Path] | None = None,
        only: tuple[str, ...] = STAGES) -> dict:
    """The benchmark figures of the chosen stages as a dict (the `vpdrake bench --json` document)."""
    from vpdrake.bench import coverage as coverage_bench

    say = progress or (lambda _: None)
    res: dict = {"machine": coverage_bench.machine(), "quick": quick, "stages": list(only)}
    if "env" in only:
        from vpdrake.bench.env_rates import env_figures

        say("environments beside bare DrakeGymEnv and bare renders")
        res.update(env_figures(2.0 if quick else 10.0))
    if "coverage" in only:
        say("coverage update vs the seed's voxel method")
        cov = coverage_bench.run(repeats=3 if quick else 10)
        res["coverage_update_speedup_vs_seed_method"] = cov["coverage_update_speedup_vs_seed_method"]
        cov.pop("machine")
        res["coverage_engine"] = cov
    if "visibility" in only:
        say("visibility matrix")
        res.update(visibility_figures(60 if quick else 600))
    if "plan" in only:
        say("plan, default part and the large seed mesh, cold cache")
        res.update(plan_figure(large=not quick))
    if "quality" in only:
        say("plan quality")
        res["quality"] = quality_figures(bench_parts(quick), (3, 5) if quick else (3, 5, 10, 20, 30),
                                         2.0 if quick else 20.0)
    if "robots" in only:
        from vpdrake.bench.robots import robot_figures

        say("every bundled robot on the default part")
        res["robots"] = robot_figures()
    if "setups" in only:
        from vpdrake.bench.setups import setup_figures

        say("multi-setup plans (--setups auto) beside one setup")
        res["setups"] = setup_figures(bench_parts(quick))
        for r in res["setups"]["rows"]:
            if r["part"] in ("workpiece_1", "abc_mesh_1_scale_4") and "setups" in r:
                res[f"whole_surface_coverage_{r['part']}"] = r["whole_surface"]
                res[f"setups_{r['part']}"] = r["setups"]
    if models:
        say("trained models")
        for part, rows in rl_figures(models).items():
            res.setdefault("quality", {}).setdefault(part, {})["rl"] = rows
    if "dqn" in only:
        say("DQN training run")
        res.update(dqn_figure(2_000 if quick else 20_000))
    if "scaling" in only:
        say("scaling")
        # The largest case runs on every core (one process would take about an hour here).
        cores = os.cpu_count() or 1
        cases = [(10_000, 100, 1)] if quick else [(10_000, 100, 1), (100_000, 100, 1), (1_000_000, 100, 1),
                                                 (10_000, 1000, 1), (10_000, 10_000, 1),
                                                 (1_000_000, 10_000, cores),
                                                 # the local pool beside Ray actors on the same build
                                                 (10_000, 1000, 2), (10_000, 1000, 1, "ray"), (10_000, 1000, 2, "ray")]
        res["scaling"] = scaling_figures(cases)
    return res


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "--plan-case":
        pose_arg = tuple(float(v) for v in sys.argv[3:]) or None
        print(json.dumps(_plan_case(sys.argv[2] or None, pose_arg), default=float))
    if len(sys.argv) == 5 and sys.argv[1] in ("--case", "--ray-case"):
        case = _ray_scaling_case if sys.argv[1] == "--ray-case" else _scaling_case
        print(json.dumps(case(int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4]))))
