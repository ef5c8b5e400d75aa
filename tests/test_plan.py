"""`vpdrake plan` end to end on a small part, then `vpdrake verify`, the program, the log, bad placements."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

import plan_folder
from drake_collisions import CellCollisions
from plan_folder import run_vpdrake as vpdrake


@pytest.fixture(scope="module")
def planned(flange_plan):
    """conftest's flange plan: the flange copied under a file name that tries to inject code into the program."""
    return flange_plan


@pytest.fixture(scope="module")
def drake_cell(planned):
    """The plan folder's cell built in Drake from the arm's URDF and the folder's files (tests/drake_collisions.py)."""
    return CellCollisions.of_plan_folder(planned[0])


def test_plan_writes_every_file_with_consistent_numbers(planned, drake_cell):
    out, r = planned
    for name in ("plan.json", "program.script", "poses.csv", "log.mcap", "report.png"):
        assert (out / name).is_file(), name
    doc = json.loads((out / "plan.json").read_text())
    assert len(doc["views"]) == 4
    cov = [v["coverage"]["reachable"] for v in doc["views"]]
    assert np.all(np.diff(cov) >= 0) and cov[-1] == pytest.approx(doc["coverage"]["reachable"])
    assert sum(v["gain"] for v in doc["views"]) == pytest.approx(doc["coverage"]["reachable"])
    assert set(doc["coverage"]) == {"reachable", "measurable", "inspectable", "total_area", "seed_voxel"}
    assert doc["coverage"]["reachable"] > 0.6
    # Each view's pose is Drake's FK of the URDF at its joints times the program's TCP, as plan.json and poses.csv
    # state it.
    from scipy.spatial.transform import Rotation

    for v, X_csv in zip(doc["views"], plan_folder.sensor_poses(out), strict=True):
        X = drake_cell.sensor_pose(v["joints"])
        assert np.allclose(X[:3, 3], v["position"], atol=1e-9) and np.allclose(X, X_csv, atol=1e-6)
        qw, qx, qy, qz = v["quaternion_wxyz"]
        assert np.allclose(Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), X[:3, :3], atol=1e-9)
    # The cycle: the program's movej targets, a, v and sleeps read by the tests' own movej reader.
    independent = plan_folder.program_cycle(out)
    for key in ("motion_s", "settle_s", "capture_s", "total_s"):
        assert doc["cycle"][key] == pytest.approx(independent[key], rel=1e-9, abs=1e-12), key
    assert independent["motion_s"] > 1.0 and independent["settle_s"] == pytest.approx(4 * 0.3)
    assert "reachable" in r.stdout and "wrote" in r.stdout


def test_the_verified_flags_hold_by_drakes_own_queries_on_the_urdf(planned, drake_cell):
    """plan.json's verified {reachable, collision_free} and path clearance, checked on a plant of the URDF, table,
    part hull and sensor boxes built by the tests: every view inside the URDF's joint limits and putting the sensor
    at its pose (above), the joint-space path between the program's movej targets free of contact and outside the
    cell's margin at every 0.01 rad of the leading joint, the smallest distance the one plan.json reports."""
    from movej_reader import read_program

    out, _ = planned
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verified"] == {"reachable": True, "collision_free": True}
    targets = [m.q for m in read_program((out / "program.script").read_text()).moves]
    assert len(targets) == 6 and np.allclose(targets[1:-1], [v["joints"] for v in doc["views"]], atol=1e-11)
    for q in targets:
        assert drake_cell.limit_margin(q) > 0 and not drake_cell.collides(q)
    every, env, n = drake_cell.path_clearances(targets, step=0.01)
    margin = doc["cell"]["collision_margin_m"]
    assert n > 200 and every >= margin and env >= margin
    # The package samples every 0.05 rad, the tests every 0.01 rad: the same smallest distance within a millimetre.
    assert doc["path"]["min_clearance_m"] == pytest.approx(every, abs=1e-3)


def test_program_parses_back_to_the_planned_joints_and_names_are_sanitised(planned):
    from vpdrake.controllers.urscript.writer import parse_urscript

    out, _ = planned
    text = (out / "program.script").read_text()
    doc = json.loads((out / "plan.json").read_text())
    steps = parse_urscript(text)
    views = np.array([q for kind, q in steps if kind == "view"])
    assert np.allclose(views, [v["joints"] for v in doc["views"]], atol=1e-9)
    assert steps[0][0] == "home" and steps[-1][0] == "home"
    assert text.count("movej(") == len(steps)
    assert not any(line.startswith("movej([0,0,0") for line in text.splitlines())
    header = [line for line in text.splitlines() if line.startswith("# workpiece")]
    assert len(header) == 1 and "\n" not in header[0] and "(" not in header[0]


def test_verify_fails_on_a_tampered_program(planned, tmp_path):
    out, _ = planned
    bad = tmp_path / "bad"
    shutil.copytree(out, bad)
    text = (bad / "program.script").read_text()
    lines = text.splitlines()
    # Drop the first view: coverage can no longer match the plan.
    i = next(k for k, line in enumerate(lines) if line.rstrip().endswith("# view 0"))
    del lines[i:i + 3]
    (bad / "program.script").write_text("\n".join(lines) + "\n")
    r = vpdrake("verify", str(bad / "program.script"))
    assert r.returncode == 1 and "FAILED" in r.stdout


def test_mcap_log_has_the_foxglove_channels(planned):
    from mcap.reader import make_reader

    out, _ = planned
    with open(out / "log.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
        counts = {summary.channels[cid].topic: n for cid, n in summary.statistics.channel_message_counts.items()}
    assert topics["/cell"] == "foxglove.SceneUpdate"
    assert topics["/tf"] == "foxglove.FrameTransforms"
    assert topics["/views/points"] == "foxglove.PointCloud"
    assert topics["/coverage"] == "foxglove.PointCloud"
    assert "/robot/joints" in topics
    assert counts["/views/points"] == 4 and counts["/robot/joints"] > 10


def test_a_part_out_of_reach_is_refused_before_any_work(tmp_path):
    # 3.0 m from the base, on a table long enough to hold it there: beyond what the arm (1.3 m), the mount
    # and the sensor's range can span.
    cell = tmp_path / "cell.yaml"
    cell.write_text("table: {center_xy: [2.0, -0.6], size_xy: [5.0, 2.2]}\n")
    r = vpdrake("plan", "flange", "--cell", str(cell), "--pose", "3.5", "-0.6", "1.02", "0", "0", "0",
                "--out", str(tmp_path / "o"))
    assert r.returncode == 2
    assert "from the robot's shoulder" in r.stderr and "move the part closer to the robot" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o").exists()


def test_a_trained_policy_becomes_a_verified_program(tiny_policy, tmp_path):
    """`vpdrake plan --planner model.zip`: the policy's views (those adding coverage), ordered and verified; their
    coverage by the ray caster is the rollout's views', and the program's path is free by Drake's own queries."""
    run = tiny_policy
    ev = tmp_path / "eval.json"
    r = vpdrake("evaluate", str(run / "model.zip"), "--episodes", "1", "--json", str(ev))
    assert r.returncode == 0, r.stderr
    rollout = json.loads((run / "plan.json").read_text())
    assert rollout["planner"]["name"] == "policy" and len(rollout["views"]) == 3
    assert all(v["joints"] is not None for v in rollout["views"])  # masked: only reachable views
    out = tmp_path / "program"
    r = vpdrake("plan", "flange", "--planner", str(run / "model.zip"), "--out", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads((out / "plan.json").read_text())
    assert doc["verified"] == {"reachable": True, "collision_free": True}
    assert doc["candidates"]["set"] == "policy:policy" and 1 <= len(doc["views"]) <= 3
    # The program's views are the rollout's (positions), and the rollout's others add nothing the ray caster sees.
    from scipy.spatial.transform import Rotation

    rolled = [np.array(v["position"]) for v in rollout["views"]]
    for v in doc["views"]:
        assert min(np.linalg.norm(p - v["position"]) for p in rolled) < 1e-9
    rollout_views = []
    for v in rollout["views"]:
        X = np.eye(4)
        qw, qx, qy, qz = v["quaternion_wxyz"]
        X[:3, :3], X[:3, 3] = Rotation.from_quat([qx, qy, qz, qw]).as_matrix(), v["position"]
        rollout_views.append(X)
    independent = plan_folder.raycast(out)
    if len(doc["views"]) < len(rollout_views):  # the same views otherwise
        assert independent == pytest.approx(plan_folder.raycast_of_views(out, rollout_views), abs=5e-3)
    assert doc["coverage"]["total_area"] == pytest.approx(independent, abs=0.015)
    cell = CellCollisions.of_plan_folder(out)
    targets = [w["joints"] for w in doc["program"]["waypoints"]]
    assert all(cell.limit_margin(q) > 0 for q in targets)
    assert cell.path_clearances(targets, step=0.02)[0] >= doc["cell"]["collision_margin_m"]
    r = vpdrake("plan", "flange", "--planner", str(tmp_path / "missing" / "model.zip"))
    assert r.returncode == 2 and "config.yaml" in r.stderr and "Traceback" not in r.stderr


def test_written_plan_coverage_matches_an_independent_ray_caster(planned):
    """poses.csv's views, scored by ray casting against the folder's mesh alone, agree with plan.json's coverage."""
    out, _ = planned
    doc = json.loads((out / "plan.json").read_text())
    # The plan's figure is of the whole mesh area with the robot rendered (it can only hide, never add):
    # ray casting without the arm may see a little more, sampling differs by ~1/sqrt(n).
    assert doc["coverage"]["total_area"] == pytest.approx(plan_folder.raycast(out), abs=0.015)
