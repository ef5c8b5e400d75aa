"""The bundled workpieces (geometry checked against independent numbers), the catalog, and load_workpiece."""

from __future__ import annotations

import logging
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml
from scipy.spatial.transform import Rotation

from vpdrake.util.errors import VpdrakeError
from vpdrake.mesh import (
    Workpiece,
    default_workpiece_name,
    list_workpieces,
    load_mesh,
    load_workpiece,
    workpiece_summary,
)
from vpdrake.mesh.authoring import FLANGE
from vpdrake.util.folders import REPO_ROOT, SEED_MESHES_DIR, WORKPIECES_DIR

# The seed's meshes live beside the repository (<repo>/../shared/reference/workpieces); a checkout
# without them fails here on purpose, naming the folder, rather than skipping.
REFERENCE_STL = SEED_MESHES_DIR / "workpiece_1.STL"


def reference_stl() -> Path:
    """The seed's workpiece_1.STL; fails (does not skip) when the shared folder is missing."""
    assert REFERENCE_STL.is_file(), (f"{REFERENCE_STL} is missing: put the shared reference meshes at "
                                     f"{SEED_MESHES_DIR} (beside the repository)")
    return REFERENCE_STL
NAMES = ["bracket", "ribbed_housing", "welded_frame", "flange"]
# Through holes (handles) each part must have: genus = (2 - V + E - F) / 2 on the closed surface.
GENUS = {
    "bracket": 4 + 1 + 2 + 1 + 1,  # base holes, pocket bore, leg holes, leg bore, slot
    "ribbed_housing": 4 + 1,  # flange holes, cable port (the cavity and blind bore add none)
    "welded_frame": 2 + 3 + 2 + 4 + 4,  # two frame loops, 3 vented members, 2 open rails, feet, plate
    "flange": 1 + 8,  # bore, bolt holes
}
TABLE_Z = 1.02


def parse_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (N,3), normals (K,3), face position and normal indices (M,3), 0-based; our own parser."""
    v, vn, fv, fn = [], [], [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if parts[:1] == ["v"]:
            v.append([float(x) for x in parts[1:4]])
        elif parts[:1] == ["vn"]:
            vn.append([float(x) for x in parts[1:4]])
        elif parts[:1] == ["f"]:
            corners = [c.split("/") for c in parts[1:]]
            fv.append([int(c[0]) - 1 for c in corners])
            fn.append([int(c[2]) - 1 for c in corners])
    return np.array(v), np.array(vn), np.array(fv), np.array(fn)


@pytest.fixture(scope="module")
def parts() -> dict[str, Workpiece]:
    return {wp.name: wp for wp in list_workpieces()}


@pytest.fixture(scope="module")
def catalog() -> dict:
    return yaml.safe_load((WORKPIECES_DIR / "catalog.yaml").read_text())


def test_catalog(catalog):
    text = (WORKPIECES_DIR / "catalog.yaml").read_text()
    assert text.startswith("#") and "python -m vpdrake.mesh.authoring" in text.splitlines()[0]
    entries = catalog["workpieces"]
    assert [e["name"] for e in entries] == NAMES
    assert [e["name"] for e in entries if e.get("default")] == ["bracket"]
    assert default_workpiece_name() == "bracket"
    for e in entries:
        assert (WORKPIECES_DIR / e["file"]).is_file() and e["file"].endswith(".obj")
        assert e["description"]
        assert e["pose_xyzrpy"] == [1.25, -0.6, TABLE_Z, 0.0, 0.0, 0.0]


@pytest.mark.parametrize("name", NAMES)
def test_bundled_part_geometry(parts, name):
    wp = parts[name]
    mesh = wp.mesh
    assert wp.source == WORKPIECES_DIR / f"{name}.obj"
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert 1_000 <= len(mesh.faces) <= 20_000
    assert 0.2 <= mesh.extents.max() <= 0.8 and mesh.extents.min() > 0.04
    lo, hi = mesh.bounds
    # Part frame: bounding box centred in x-y, bottom face at z = 0.
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-9)

    v, vn, fv, fn = parse_obj(wp.source)
    tri = v[fv]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert mesh.area == pytest.approx(0.5 * np.linalg.norm(cross, axis=1).sum(), rel=1e-9)
    # Divergence theorem on the raw file: signed tetra volumes sum to the enclosed volume.
    assert mesh.volume == pytest.approx(np.einsum("ij,ij->i", tri[:, 0], cross).sum() / 6, rel=1e-9)
    # Topology from the raw file: one closed shell with exactly the designed number of holes.
    edges = np.sort(np.concatenate([fv[:, [0, 1]], fv[:, [1, 2]], fv[:, [2, 0]]]), axis=1)
    _, edge_uses = np.unique(edges, axis=0, return_counts=True)
    assert (edge_uses == 2).all()
    euler = len(np.unique(fv)) - len(edge_uses) + len(fv)
    assert (2 - euler) // 2 == GENUS[name]
    assert workpiece_summary(wp)["bodies"] == 1

    # Every corner has a unit normal on the outer side of its face (outward winding, sane shading).
    np.testing.assert_allclose(np.linalg.norm(vn, axis=1), 1.0, atol=1e-5)
    face_n = cross / np.linalg.norm(cross, axis=1, keepdims=True)
    assert (np.einsum("ijk,ik->ij", vn[fn], face_n) > 0.5).all()


def flange_area_volume() -> tuple[float, float]:
    """Exact-circle area (m^2) and volume (m^3) of the flange from its dimensions."""
    d = FLANGE
    R, t, rh, H, rb, rbolt, n = (d["outer_radius"], d["thickness"], d["hub_radius"], d["height"],
                                 d["bore_radius"], d["bolt_radius"], d["bolts"])
    pi = math.pi
    holes = n * pi * rbolt**2
    area = (
        (pi * (R**2 - rb**2) - holes)  # bottom face
        + (pi * (R**2 - rh**2) - holes)  # top of the disc around the hub
        + pi * (rh**2 - rb**2)  # top of the hub
        + 2 * pi * R * t + 2 * pi * rh * (H - t)  # outer rims of disc and hub
        + 2 * pi * rb * H + n * 2 * pi * rbolt * t  # bore and bolt-hole walls
    )
    volume = pi * (R**2 - rb**2) * t + pi * (rh**2 - rb**2) * (H - t) - holes * t
    return area, volume


def test_flange_matches_analytic(parts):
    mesh = parts["flange"].mesh
    area, volume = flange_area_volume()
    # Inscribed 48/24-gons lose < 0.5% of a circle's area, so 1% bounds the tessellation error.
    assert mesh.area == pytest.approx(area, rel=0.01)
    assert mesh.volume == pytest.approx(volume, rel=0.01)
    assert mesh.area < area  # inscribed polygons are always smaller
    np.testing.assert_allclose(mesh.extents, [0.3, 0.3, 0.09], atol=1e-6)


def test_bracket_dimensions(parts):
    mesh = parts["bracket"].mesh
    np.testing.assert_allclose(mesh.extents, [0.40, 0.25, 0.22], atol=1e-6)
    # The base is 20 mm thick except in the 8 mm pocket: a vertical ray there hits at z = 12 mm.
    hit = trimesh.ray.ray_triangle.RayMeshIntersector(mesh).intersects_location(
        [[0.0, -0.07, 1.0]], [[0.0, 0.0, -1.0]])[0]
    assert hit[:, 2].max() == pytest.approx(0.012, abs=1e-9)


def test_authoring_reproduces_committed_files(tmp_path):
    result = subprocess.run([sys.executable, "-m", "vpdrake.mesh.authoring", "--out", str(tmp_path)],
                            cwd=REPO_ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""  # reports go to the log, not stdout
    assert yaml.safe_load((tmp_path / "catalog.yaml").read_text()) == yaml.safe_load(
        (WORKPIECES_DIR / "catalog.yaml").read_text())
    for name in NAMES:
        new, old = load_mesh(tmp_path / f"{name}.obj"), load_mesh(WORKPIECES_DIR / f"{name}.obj")
        assert len(new.vertices) == len(old.vertices) and len(new.faces) == len(old.faces)
        assert new.area == pytest.approx(old.area, rel=1e-9)
        np.testing.assert_allclose(new.bounds, old.bounds, atol=1e-9)


def test_load_default_and_by_name():
    wp = load_workpiece()
    assert wp.name == "bracket" and wp.pose_xyzrpy == (1.25, -0.6, TABLE_Z, 0.0, 0.0, 0.0)
    assert wp.obj_path() == WORKPIECES_DIR / "bracket.obj"
    flange = load_workpiece("flange")
    lo, hi = flange.mesh_in_world().bounds
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], [1.25, -0.6, TABLE_Z], atol=1e-9)
    raised = load_workpiece("flange", table_z=0.9)
    assert raised.mesh_in_world().bounds[0, 2] == pytest.approx(0.9)


def test_explicit_pose_and_X_WP():
    rpy = (0.3, -0.7, 1.9)
    wp = load_workpiece("bracket", pose=(1.0, 2.0, 3.0, *rpy))
    X = wp.X_WP()
    # Drake's RollPitchYaw: fixed-axis X then Y then Z, i.e. scipy's extrinsic "xyz".
    np.testing.assert_allclose(X[:3, :3], Rotation.from_euler("xyz", rpy).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(X[:3, 3], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(X[3], [0, 0, 0, 1])
    world = wp.mesh_in_world()
    np.testing.assert_allclose(world.vertices, wp.mesh.vertices @ X[:3, :3].T + X[:3, 3], atol=1e-12)
    assert world.area == pytest.approx(wp.mesh.area)
    quarter = load_workpiece("bracket", pose=(0, 0, 0, 0, 0, math.pi / 2)).X_WP()
    np.testing.assert_allclose(quarter[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)  # yaw turns x into y


@pytest.mark.parametrize("pose", [(1, 2, 3), (0, 0, 0, 0, 0, 0, 0), (0, 0, float("nan"), 0, 0, 0),
                                  (0, 0, 0, 0, float("inf"), 0), "1 2 3 4 5 6", (0, 0, "z", 0, 0, 0)])
def test_bad_pose(pose):
    with pytest.raises(VpdrakeError) as exc:
        load_workpiece("bracket", pose=pose)
    assert "\n" not in str(exc.value) and "pose" in str(exc.value)


def test_unknown_name_lists_bundled():
    with pytest.raises(VpdrakeError) as exc:
        load_workpiece("gearbox")
    msg = str(exc.value)
    assert "\n" not in msg and "gearbox" in msg and all(n in msg for n in NAMES)


def test_units_rejected_for_bundled_part():
    with pytest.raises(VpdrakeError, match="--units mm"):
        load_workpiece("flange", units="mm")


def write_box_stl(path: Path, size, offset) -> Path:
    """Binary STL of a box (size, min corner offset) in the file's own units."""
    mesh = trimesh.creation.box(extents=size)
    mesh.apply_translation(np.asarray(offset, dtype=float) + np.asarray(size) / 2)
    path.write_bytes(trimesh.exchange.stl.export_stl(mesh))
    return path


def test_user_file_default_pose_on_table(tmp_path, monkeypatch):
    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "cache"))
    path = write_box_stl(tmp_path / "block.stl", (0.3, 0.2, 0.1), (2.0, -3.0, -0.5))
    wp = load_workpiece(path)
    assert wp.name == "block" and wp.source == path
    # pose = (1.25 - cx, -0.6 - cy, table_z - z_min, 0, 0, 0) with c = (2.15, -2.9), z_min = -0.5
    np.testing.assert_allclose(wp.pose_xyzrpy, (1.25 - 2.15, -0.6 + 2.9, TABLE_Z + 0.5, 0, 0, 0), atol=1e-9)
    lo, hi = wp.mesh_in_world().bounds
    np.testing.assert_allclose((lo + hi)[:2] / 2, (1.25, -0.6), atol=1e-9)
    assert lo[2] == pytest.approx(TABLE_Z)
    summary = workpiece_summary(wp)
    assert summary["triangles"] == 12 and summary["watertight"] and summary["bodies"] == 1
    assert summary["area_m2"] == pytest.approx(0.22)
    np.testing.assert_allclose(summary["extents"], (0.3, 0.2, 0.1), atol=1e-6)  # binary STL is float32

    obj = wp.obj_path()
    assert obj == tmp_path / "cache" / "meshes" / f"{wp.sha256}.obj"
    assert "\nvn " in obj.read_text()
    again = load_mesh(obj)
    assert len(again.faces) == 12 and again.area == pytest.approx(0.22)
    assert wp.obj_path() == obj  # cached: same file, not rewritten

    on_low_table = load_workpiece(path, table_z=0.8, pose=None)
    assert on_low_table.mesh_in_world().bounds[0, 2] == pytest.approx(0.8)
    posed = load_workpiece(str(path), pose=[0, 0, 0, 0, 0, 0])
    assert posed.pose_xyzrpy == (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


def test_user_file_in_mm(tmp_path, monkeypatch):
    monkeypatch.setenv("VPDRAKE_CACHE", str(tmp_path / "cache"))
    path = write_box_stl(tmp_path / "block_mm.stl", (300.0, 200.0, 100.0), (0.0, 0.0, 0.0))
    with pytest.raises(VpdrakeError, match="--units mm"):
        load_workpiece(path)
    wp = load_workpiece(path, units="mm")
    np.testing.assert_allclose(wp.mesh.extents, (0.3, 0.2, 0.1), atol=1e-6)
    assert wp.obj_path().name == f"{wp.sha256}-mm.obj"  # not confused with the same file read as metres


def test_reference_workpiece(caplog):
    with caplog.at_level(logging.WARNING):
        wp = load_workpiece(reference_stl())
    messages = " | ".join(r.getMessage() for r in caplog.records)
    assert "10 separate bodies" in messages and "not watertight" in messages
    summary = workpiece_summary(wp)
    assert summary["bodies"] == 10 and not summary["watertight"] and summary["triangles"] == 788
    lo, hi = wp.mesh_in_world().bounds
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], [1.25, -0.6, TABLE_Z], atol=1e-9)
