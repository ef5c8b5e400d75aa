"""The `vpdrake` command as a user runs it: subprocesses into temporary folders."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from vpdrake.mesh.workpieces import list_workpieces


def vpdrake(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "vpdrake.cli.main", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


def test_help_lists_the_commands():
    r = vpdrake("--help")
    assert r.returncode == 0
    for cmd in ("workpieces", "cell"):
        assert cmd in r.stdout


def test_workpieces_table():
    r = vpdrake("workpieces")
    assert r.returncode == 0
    for wp in list_workpieces():
        assert wp.name in r.stdout


def _bad_files(tmp: Path) -> dict[str, Path]:
    files = {}
    files["missing"] = tmp / "missing.stl"
    (tmp / "notamesh.stl").write_text("hello, this is not a mesh\n")
    files["not a mesh"] = tmp / "notamesh.stl"
    (tmp / "empty.obj").write_text("# nothing\n")
    files["empty"] = tmp / "empty.obj"
    (tmp / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    files["nan"] = tmp / "nan.obj"
    (tmp / "degenerate.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n")
    files["degenerate"] = tmp / "degenerate.obj"
    big = trimesh.creation.box((5.0, 1.0, 1.0))
    big.export(tmp / "huge.stl")
    files["too large"] = tmp / "huge.stl"
    return files


@pytest.mark.parametrize("case", ["missing", "not a mesh", "empty", "nan", "degenerate", "too large"])
def test_bad_mesh_gives_one_line_and_status_2(tmp_path, case):
    path = _bad_files(tmp_path)[case]
    r = vpdrake("cell", "--workpiece", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("vpdrake: error")]
    assert len(lines) == 1, r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()
    if case == "too large":
        assert "--units mm" in r.stderr


def test_bad_numbers_are_refused(tmp_path):
    r = vpdrake("cell", "--view", "1", "2", "nan", "0", "0", "0", "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_cell_view_writes_images_and_point_cloud(tmp_path):
    wp = list_workpieces()[0]
    top = wp.mesh_in_world().bounds[1, 2]
    out = tmp_path / "out"
    # Straight down (roll pi) above the part's centre, 0.36 m above its top.
    r = vpdrake("cell", "--workpiece", wp.name, "--view", "1.25", "-0.6", f"{top + 0.36}", str(np.pi), "0", "0",
                "--out", str(out), "--no-noise")
    assert r.returncode == 0, r.stderr
    for name in ("depth_0.png", "depth_1.png", "color_0.png", "color_1.png", "measurement.ply", "view.json"):
        assert (out / name).is_file(), name
    view = json.loads((out / "view.json").read_text())
    assert view["points"] > 1000
    assert np.allclose(np.array(view["X_WS"])[:3, 3], [1.25, -0.6, top + 0.36], atol=1e-9)
    import open3d as o3d

    pts = np.asarray(o3d.io.read_point_cloud(str(out / "measurement.ply")).points)
    assert len(pts) == view["points"]
    # Every measured point lies on the part (within noise-free rendering error), not the table.
    mesh_W = wp.mesh_in_world()
    _, dist, _ = trimesh.proximity.closest_point(mesh_W, pts[:: max(1, len(pts) // 500)])
    assert np.percentile(dist, 99) < 0.002


def test_score_reports_every_pose_and_normalisation(tmp_path):
    from vpdrake.views.poses_csv import write_poses_csv
    from vpdrake.mesh.workpieces import load_workpiece
    from vpdrake.views.reachability import default_view_of_part
    from vpdrake.cell.sensor import load_sensor_spec

    wp = load_workpiece("flange")
    X = default_view_of_part(wp, load_sensor_spec())
    far = X.copy()
    far[:3, 3] += [2.0, 0.0, 0.0]  # 2 m away: out of reach, and sees nothing
    csv = tmp_path / "poses.csv"
    write_poses_csv(csv, np.array([X, far]))
    out = tmp_path / "score.json"
    r = vpdrake("score", "--workpiece", "flange", "--poses", str(csv), "--json", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(out.read_text())
    assert [p["reason"] for p in doc["poses"]] == ["ok", "out_of_reach"]
    assert doc["poses"][1]["gain"] == 0.0
    cov = doc["coverage"]
    assert set(cov) == {"reachable", "measurable", "inspectable", "total_area", "seed_voxel"}
    assert cov["inspectable"] == pytest.approx(sum(p["gain"] for p in doc["poses"]))
    assert cov["total_area"] == pytest.approx(cov["inspectable"] * doc["inspectable_area_m2"] / doc["area_m2"])
    assert 0 < doc["reachable_area_m2"] <= doc["measurable_area_m2"] <= doc["inspectable_area_m2"] < doc["area_m2"]
    assert 0 < cov["seed_voxel"] < 1
