"""Ray scale-out (#20): the same matrix, views, programs and runs as on one machine, a killed worker included.

One local Ray instance for the module, on the loopback address, 2 CPUs, no dashboard. Parts are small
boxes (a few thousand samples, a few hundred candidates) so that each plan takes seconds.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from raycast import raycast_coverage

from vpdrake.util.errors import VpdrakeError


@pytest.fixture(scope="module")
def ray_local():
    """A private Ray instance on 127.0.0.1 (2 CPUs, no dashboard); yields its GCS address."""
    from vpdrake.util.cluster import WORKER_ENV, _LOOPBACK_ONLY

    saved = {k: os.environ.get(k) for k in (*_LOOPBACK_ONLY, "RAY_ADDRESS")}
    os.environ.update(_LOOPBACK_ONLY)
    os.environ.pop("RAY_ADDRESS", None)
    import ray

    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": WORKER_ENV})
    address = ray.get_runtime_context().gcs_address
    assert address.startswith("127.0.0.1:"), address
    yield address
    ray.shutdown()
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="module")
def parts(tmp_path_factory) -> dict[str, Path]:
    """Two small boxes (sizes of their own, so no other test shares their cache entries) and a broken mesh."""
    d = tmp_path_factory.mktemp("parts")
    trimesh.creation.box((0.121, 0.101, 0.061)).export(d / "box.stl")
    trimesh.creation.box((0.083, 0.083, 0.052)).export(d / "cube.stl")
    (d / "broken.stl").write_text("solid broken\n  this is not a facet\nendsolid\n")
    return {p.stem: p for p in d.iterdir()}


def _raycast_plan(folder: Path, mesh: Path) -> tuple[float, float]:
    """(the plan's total_area coverage, the same views scored by the independent trimesh ray caster): poses.csv's
    views against the mesh alone at plan.json's pose (no robot, which can only hide), as fractions of the whole
    mesh area."""
    from scipy.spatial.transform import Rotation

    from vpdrake.mesh.workpieces import load_workpiece

    doc = json.loads((folder / "plan.json").read_text())
    views = []
    for x, y, z, qx, qy, qz, qw in np.loadtxt(folder / "poses.csv", delimiter=",", skiprows=1, ndmin=2):
        X = np.eye(4)
        X[:3, :3], X[:3, 3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), [x, y, z]
        views.append(X)
    assert len(views) == len(doc["views"])
    wp = load_workpiece(mesh, pose=tuple(doc["workpiece"]["pose_xyzrpy"]))
    return doc["coverage"]["total_area"], raycast_coverage(wp.mesh_in_world(), views, doc["sensor"])


def _entry(f: Path) -> dict[str, np.ndarray]:
    """A visibility cache entry's arrays."""
    with np.load(f) as z:
        return {k: z[k] for k in ("indices", "indptr", "shape")}


def test_determinism_ray_and_local_plans_have_the_same_matrix_and_views(ray_local, parts, tmp_path):
    """A determinism check (Ray and one machine run the same measurer, so they must agree bit for bit), and the
    plan's coverage against the independent trimesh ray caster."""
    from vpdrake.cli.main import main
    from vpdrake.util.folders import cache_dir

    args = ["plan", str(parts["box"]), "--views", "2", "--planner", "greedy"]
    # Locally in a subprocess (which must never load ray) with an empty cache; on Ray here, where the
    # session's cache has never seen this box (the batch test below finds the entry written here).
    code = ("import json, sys\nfrom vpdrake.cli.main import main\n"
            f"rc = main({args + ['--out', str(tmp_path / 'local')]!r})\n"
            "print(json.dumps({'rc': rc, 'ray': sorted(m for m in sys.modules if m.split('.')[0] == 'ray')}))\n")
    env = {**os.environ, "VPDRAKE_CACHE": str(tmp_path / "cache_local")}
    local = subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    assert main(args + ["--out", str(tmp_path / "ray"), "--ray"]) == 0
    out, err = local.communicate(timeout=600)
    assert local.returncode == 0, err[-2000:]
    result = json.loads(out.strip().splitlines()[-1])
    assert result == {"rc": 0, "ray": []}
    # The planner's matrices, the pool's and that of the views around the first plan's (the local area basis
    # is cached as unions, "union-*": a Ray build takes whole columns).
    local_files = [p for p in (tmp_path / "cache_local" / "visibility").glob("*.npz") if not p.name.startswith("union-")]
    assert len(local_files) == 2
    for local_file in local_files:
        ray_file = cache_dir() / "visibility" / local_file.name  # the same cache key
        assert ray_file.is_file()
        m_local, m_ray = _entry(local_file), _entry(ray_file)
        for k in m_local:
            assert np.array_equal(m_local[k], m_ray[k]), k
    assert max(_entry(p)["shape"][1] for p in local_files) > 100  # enough views for both backends to split the build
    a, b = (json.loads((tmp_path / d / "plan.json").read_text()) for d in ("local", "ray"))
    assert [(v["position"], v["joints"]) for v in a["views"]] == [(v["position"], v["joints"]) for v in b["views"]]
    assert all(a["coverage"][k] == b["coverage"][k] for k in ("reachable", "inspectable", "total_area"))
    # What both agree on is right: the plan's coverage against the independent ray caster, within the suite's
    # tolerance for it.
    assert len(b["views"]) == 2
    reported, independent = _raycast_plan(tmp_path / "ray", parts["box"])
    assert reported == pytest.approx(independent, abs=0.015) and independent > 0.2


def _actor_pids() -> set[int]:
    """Processes of visibility actors (Ray titles them after the actor class)."""
    import psutil

    pids = set()
    for p in psutil.process_iter(["pid", "cmdline"]):
        cmd = p.info["cmdline"] or []
        if cmd and cmd[0].startswith("ray::_CellWorker"):
            pids.add(p.info["pid"])
    return pids


def test_a_worker_killed_mid_build_leaves_the_matrix_as_one_machine_builds_it(ray_local, parts):
    """A visibility actor killed mid-build: Ray restarts it, its chunks are measured again, and the matrix is the
    one-process build's, each chunk's result taken once (progress: 0, then every chunk once, ending at n)."""
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.coverage.engine import CoverageEngine
    from vpdrake.coverage.matrix import build_visibility_matrix
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.planning.pipeline import make_candidates

    engine = CoverageEngine(CellConfig(noise=False), load_workpiece(parts["cube"]), load_sensor_spec())
    poses = make_candidates("surface", engine).poses[:96]
    expected = build_visibility_matrix(engine, poses, workers=1, use_cache=False).matrix
    before = _actor_pids()  # actors of earlier builds still winding down are not this build's
    killed: list[int] = []
    seen: set[int] = set()

    reports: list[tuple[int, int]] = []

    def kill_one(done: int, n: int) -> None:
        reports.append((done, n))
        mine = _actor_pids() - before
        seen.update(mine)
        if not killed and mine and 0 < done < n // 2:
            victim = min(mine)
            os.kill(victim, signal.SIGKILL)
            killed.append(victim)

    got = build_visibility_matrix(engine, poses, use_cache=False, chunk=8, backend="ray", progress=kill_one).matrix
    assert killed, f"the build finished before a worker could be killed (actors seen {seen}, before {before})"
    assert killed[0] not in _actor_pids()
    # The other actor and the one Ray restarted in the victim's place.
    assert len(seen - set(killed)) >= 2, (killed, seen)
    assert np.array_equal(got.indptr, expected.indptr) and np.array_equal(got.indices, expected.indices)
    assert expected.nnz > 0
    assert [d for d, _ in reports] == list(range(0, 97, 8)) and {n for _, n in reports} == {96}
    # Column by column against the tests' own ray caster (tests/independent_checks.py: the cube and the cell's
    # table as trimesh boxes, the sensor file's pinhole and incidence), for the views whose cameras are both
    # above the table top: a camera inside the table is a pose no arm takes (the engine, which ignores what
    # lies within the clipping distance of a camera, sees the part through the table from 0.5 mm below it).
    from independent_checks import camera_centres, raycast_seen

    t = engine.config.table
    table = trimesh.creation.box((*t.size_xy, t.thickness))
    table.apply_translation([*t.center_xy, t.top_z - t.thickness / 2])
    s, sensor = engine.samples, engine.spec.to_dict()
    above = np.array([min(c[2] for c in camera_centres(X, sensor, engine.camera_model)) > t.top_z for X in poses])
    assert above.sum() >= 60
    ref = raycast_seen(trimesh.util.concatenate([engine.workpiece.mesh_in_world(), table]), s.points, s.normals,
                       poses[above], sensor, engine.camera_model)
    differ = 0
    for j, expected in zip(np.flatnonzero(above), ref):
        col = np.zeros(len(s), dtype=bool)
        col[got.indices[got.indptr[j]:got.indptr[j + 1]]] = True
        n = int((col ^ expected).sum())
        assert n <= 3 + 0.02 * expected.sum(), (j, n, int(expected.sum()))
        differ += n
    assert ref.sum() > 60 * 200 and differ <= 0.005 * ref.sum()


def test_a_cluster_address_that_answers_nothing_is_one_line(tmp_path):
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    (tmp_path / "parts.yaml").write_text("- flange\n")
    r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", "batch", str(tmp_path / "parts.yaml"), "--out",
                        str(tmp_path / "o"), "--ray"], env={**os.environ, "RAY_ADDRESS": f"127.0.0.1:{port}"},
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and f"RAY_ADDRESS=127.0.0.1:{port}" in r.stderr
    assert not (tmp_path / "o" / "summary.json").exists()


def test_workers_with_other_visibility_code_are_refused(ray_local, parts):
    from vpdrake.coverage import matrix
    from vpdrake.coverage.cluster_build import measure_columns

    # A "version" that differs in every process stands for a node with another vpdrake installed.
    with pytest.raises(VpdrakeError, match="runs other visibility code"):
        measure_columns(np.tile(np.eye(4), (4, 1, 1)), None, init=matrix._init_worker, init_args=(),
                        measure_chunk=matrix._measure_chunk, chunk=4, workers=1,
                        code_version=lambda: str(os.getpid()))


def test_a_three_part_batch_with_a_bad_mesh(ray_local, parts, tmp_path):
    from vpdrake.cli.main import main

    catalogue = tmp_path / "parts.yaml"
    catalogue.write_text(yaml.safe_dump([
        {"workpiece": parts["box"].name, "options": {"views": 2, "planner": "greedy"}},
        {"workpiece": str(parts["broken"])},
        {"workpiece": str(parts["cube"]), "pose": [1.2, -0.55, 1.047, 0, 0, 0.3],
         "options": {"views": 2, "planner": "greedy"}}]))
    (tmp_path / parts["box"].name).write_bytes(parts["box"].read_bytes())  # relative to the catalogue's folder
    out = tmp_path / "out"
    # On the module's instance through RAY_ADDRESS, as a user would reach a cluster.
    r = subprocess.run([sys.executable, "-m", "vpdrake.cli.main", "batch", str(catalogue), "--out", str(out), "--ray"],
                       env={**os.environ, "RAY_ADDRESS": ray_local}, capture_output=True, text=True, timeout=600)
    assert r.returncode == 1, r.stderr[-2000:]  # one part failed
    summary = json.loads((out / "summary.json").read_text())
    assert [s["folder"] for s in summary] == ["box", "broken", "cube"]
    assert [s["ok"] for s in summary] == [True, False, True]
    bad = summary[1]
    assert "\n" not in bad["error"] and "broken.stl" in bad["error"], bad["error"]
    assert bad["views"] is None and not (out / "broken").exists()
    for s in (summary[0], summary[2]):
        doc = json.loads((out / s["folder"] / "plan.json").read_text())
        assert (out / s["folder"] / "program.script").is_file()
        assert s["views"] == len(doc["views"]) == 2 and s["coverage"] == doc["coverage"]
        assert s["cycle_time_s"] > 0 and s["seconds"] > 0 and s["error"] is None
    assert json.loads((out / "cube" / "plan.json").read_text())["workpiece"]["pose_xyzrpy"][5] == pytest.approx(0.3)
    # The coverage each part reports, against the independent ray caster (the cube turned 0.3 rad at its pose).
    for folder, mesh in (("box", parts["box"]), ("cube", parts["cube"])):
        reported, independent = _raycast_plan(out / folder, mesh)
        assert reported == pytest.approx(independent, abs=0.015) and independent > 0.2, folder
    # Interrupted after two parts (no summary left) and re-run here: nothing done is planned again.
    stamp = (out / "box" / "program.script").stat().st_mtime_ns
    (out / "summary.json").unlink()
    assert main(["batch", str(catalogue), "--out", str(out)]) == 1
    again = json.loads((out / "summary.json").read_text())
    assert [s["reused"] for s in again] == [True, False, True]
    assert (out / "box" / "program.script").stat().st_mtime_ns == stamp
    assert again[1]["error"] == bad["error"]
    # Changed inputs are not "done": the box with three views is planned again.
    catalogue.write_text(catalogue.read_text().replace("views: 2", "views: 3", 1))
    from vpdrake.jobs.batch import inputs_digest, load_catalogue

    entries = load_catalogue(catalogue)
    assert inputs_digest(entries[0]) != summary[0]["inputs_sha256"]
    assert inputs_digest(entries[2]) == summary[2]["inputs_sha256"]


@pytest.mark.parametrize("raw, message", [
    ([{"units": "mm"}], "workpiece"),
    ([{"workpiece": "bracket", "units": "cm"}], "units"),
    ([{"workpiece": "bracket", "options": {"views": 3, "coverage": 0.9}}], "not both"),
    ([{"workpiece": "bracket", "options": {"planner": "magic"}}], "planner"),
    ([{"workpiece": "bracket", "pose": [1, 2, 3]}], "six numbers"),
    ({"workpiece": "bracket"}, "list"),
])
def test_a_bad_catalogue_is_refused_with_the_entry_and_the_fix(tmp_path, raw, message):
    from vpdrake.jobs.batch import load_catalogue

    f = tmp_path / "parts.yaml"
    f.write_text(yaml.safe_dump(raw))
    with pytest.raises(VpdrakeError, match=message):
        load_catalogue(f)


def test_a_part_listed_twice_gets_two_folders(tmp_path):
    from vpdrake.jobs.batch import load_catalogue

    f = tmp_path / "parts.yaml"
    f.write_text(yaml.safe_dump(["flange", {"workpiece": "flange", "options": {"views": 3}}, "bracket"]))
    assert [e.folder for e in load_catalogue(f)] == ["flange", "flange-2", "bracket"]


def _tiny_config(tmp_path: Path, mesh: Path) -> Path:
    cfg = tmp_path / "tiny.yaml"
    cfg.write_text(yaml.safe_dump({
        "name": "tiny", "algorithm": "qlearning", "workpiece": str(mesh), "budget": 2, "episodes": 40,
        "candidates": {"set": "seed-square", "step_x": 0.06, "step_y": 0.06, "z_offsets": [0.38],
                       "yaws_deg": [45.0, 225.0]}, "hyperparameters": {"epsilon_decay": 0.95}}))
    return cfg


def test_a_two_run_sweep_on_ray_matches_the_same_runs_here(ray_local, parts, tmp_path):
    from vpdrake.cli.main import main
    from vpdrake.rl.experiments import load_experiment
    from vpdrake.rl.sweep import sweep_grid, train_and_evaluate

    cfg = _tiny_config(tmp_path, parts["cube"])
    out = tmp_path / "sweep"
    assert main(["sweep", str(cfg), "--seeds", "0-1", "--steps", "160", "--episodes", "2", "--ray",
                 "--out", str(out)]) == 0
    rows = json.loads((out / "sweep.json").read_text())
    assert [(r["seed"], r["ok"]) for r in rows] == [(0, True), (1, True)]
    table = (out / "table.md").read_text().splitlines()
    assert len(table) == 4 and all(r["run"] in "\n".join(table) for r in rows)
    for r in rows:
        run = out / r["run"]
        assert (run / "model.zip").is_file() and load_experiment(str(run / "config.yaml")).seed == r["seed"]
        ev = json.loads((run / "eval.json").read_text())
        assert r["agent_mean"] == ev["coverage"]["inspectable"]["mean"]
        # No 2 of these views cover more than HiGHS's proven bound.
        assert r["agent_max"] <= ev["ilp_same_budget"]["upper_bound"] + 1e-9
    # Q-learning is deterministic in its seed: seed 1 trained here gives the Ray worker's row.
    (run1,) = [r for r in sweep_grid(load_experiment(str(cfg)), [1], {})]
    here = train_and_evaluate(run1, tmp_path / "here", 160, 2)
    assert here["agent_mean"] == rows[1]["agent_mean"] and here["greedy"] == rows[1]["greedy"]


def test_sweep_values_are_checked_against_the_config_schema(tmp_path, parts):
    from vpdrake.rl.experiments import load_experiment
    from vpdrake.rl.sweep import parse_overrides, parse_seeds, sweep_grid

    cfg = load_experiment(str(_tiny_config(tmp_path, parts["cube"])))
    assert parse_seeds("0-2,5,1") == [0, 1, 2, 5]
    with pytest.raises(VpdrakeError, match="--seeds"):
        parse_seeds("4-2")
    sets = parse_overrides(["budget=2,3", "hyperparameters.alpha=0.1,0.5", "free=[x, y],[x]"], cfg)
    assert sets == {"budget": [2, 3], "hyperparameters.alpha": [0.1, 0.5], "free": [["x", "y"], ["x"]]}
    runs = sweep_grid(cfg, [0, 1], {k: sets[k] for k in ("budget", "hyperparameters.alpha")})
    assert len(runs) == 8 and len({r.name for r in runs}) == 8
    assert {(r.config.budget, r.config.hyperparameters["alpha"], r.config.seed) for r in runs} == \
        {(b, a, s) for b in (2, 3) for a in (0.1, 0.5) for s in (0, 1)}
    for bad, message in ((["colour=red"], "not a key"), (["seed=3"], "--seeds"),
                         (["hyperparameters.learning_rate=0.1"], "qlearning takes no"), (["budget"], "key=value")):
        with pytest.raises(VpdrakeError, match=message):
            parse_overrides(bad, cfg)
    with pytest.raises(VpdrakeError, match="algorithm"):
        sweep_grid(cfg, [0], {"algorithm": ["magic"]})


def test_a_dataset_built_on_ray_has_the_local_build_s_parts(ray_local, tmp_path):
    from vpdrake.cell.config import CellConfig
    from vpdrake.cell.sensor import load_sensor_spec
    from vpdrake.rl.dataset import build_dataset
    from vpdrake.rl.dataset_ray import build_dataset_ray

    config, spec = CellConfig(), load_sensor_spec()
    local = build_dataset(tmp_path / "local", 1, 0, config, spec)  # part 0 here
    ray_index = build_dataset_ray(tmp_path / "ray", 2, 0, config, spec)  # parts 0 and 1 as Ray tasks
    assert ray_index["parts"][:1] == local["parts"] and len(ray_index["parts"]) == 2
    for name in local["parts"]:
        with np.load(tmp_path / "local" / "parts" / name) as a, np.load(tmp_path / "ray" / "parts" / name) as b:
            assert sorted(a.files) == sorted(b.files)
            for k in a.files:  # unreachable actions' joints are NaN in both
                assert np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f"), k
            mesh = str(a["mesh"])
        assert (tmp_path / "ray" / "meshes" / mesh).read_bytes() == (tmp_path / "local" / "meshes" / mesh).read_bytes()


def test_the_ray_bench_case_accounts_for_its_time(ray_local):
    from vpdrake.bench.suite import _ray_scaling_case

    r = _ray_scaling_case(1_000, 48, 2)  # the default part as it is, 2 chunks of 24 views
    assert r["backend"] == "ray" and r["workers"] == 2 and r["tasks"] == 2
    assert r["views_per_s"] == pytest.approx(48 / r["seconds"])
    # Each actor's start and work lie inside the build's wall time: nothing is counted twice.
    assert 0 < r["actor_start_s"] < r["seconds"] and r["overhead_per_task_ms"] >= 0
    assert r["peak_worker_mb"] > 100  # a worker holding a Drake cell
    assert r["overhead_per_task_ms"] < 1000 * r["seconds"]
