"""load_mesh on real files in every supported format, its error messages, and the OBJ-with-normals writer."""

from __future__ import annotations

import hashlib
import logging
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from vpdrake.util.errors import VpdrakeError
from vpdrake.mesh import loading
from vpdrake.mesh.loading import body_count, load_mesh, mesh_sha256, write_obj_with_normals
from vpdrake.util import atomic
from vpdrake.util.folders import SEED_MESHES_DIR

# The seed's meshes live beside the repository (<repo>/../shared/reference/workpieces); a checkout
# without them fails here on purpose, naming the folder, rather than skipping.
REFERENCE_STL = SEED_MESHES_DIR / "workpiece_1.STL"


def reference_stl() -> Path:
    """The seed's workpiece_1.STL; fails (does not skip) when the shared folder is missing."""
    assert REFERENCE_STL.is_file(), (f"{REFERENCE_STL} is missing: put the shared reference meshes at "
                                     f"{SEED_MESHES_DIR} (beside the repository)")
    return REFERENCE_STL
BOX = (0.3, 0.2, 0.1)  # m
BOX_AREA = 2 * (0.3 * 0.2 + 0.2 * 0.1 + 0.1 * 0.3)  # 0.22 m^2


def box_arrays(size=BOX, offset=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (8,3) and outward-wound faces (12,3) of an axis-aligned box with its min corner at offset."""
    sx, sy, sz = size
    v = np.array([[x, y, z] for x in (0, sx) for y in (0, sy) for z in (0, sz)], dtype=float) + offset
    # Corner index = 4*ix + 2*iy + iz; each quad listed counter-clockwise seen from outside.
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = [(a, b, c) for a, b, c, d in quads] + [(a, c, d) for a, b, c, d in quads]
    return v, np.array(f)


def write_ascii_stl(path: Path, v: np.ndarray, f: np.ndarray) -> Path:
    """Hand-written ASCII STL (independent of trimesh's exporter)."""
    lines = ["solid test"]
    for tri in v[f]:
        n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
        lines += [f"facet normal {n[0]} {n[1]} {n[2]}", "outer loop"]
        lines += ["vertex " + " ".join(repr(float(c)) for c in p) for p in tri]
        lines += ["endloop", "endfacet"]
    lines.append("endsolid test")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_obj(path: Path, v: np.ndarray, f: np.ndarray) -> Path:
    """Hand-written OBJ without normals."""
    text = ["v " + " ".join(repr(float(c)) for c in p) for p in v] + [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in f]
    path.write_text("\n".join(text) + "\n")
    return path


def write_ascii_ply(path: Path, v: np.ndarray, f: np.ndarray) -> Path:
    """Hand-written ASCII PLY."""
    head = ["ply", "format ascii 1.0", f"element vertex {len(v)}", "property float x", "property float y",
            "property float z", f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    body = [" ".join(repr(float(c)) for c in p) for p in v] + [f"3 {a} {b} {c}" for a, b, c in f]
    path.write_text("\n".join(head + body) + "\n")
    return path


def cross_area(mesh: trimesh.Trimesh) -> float:
    """Surface area (m^2) as half the summed cross-product norms, computed here rather than by trimesh."""
    t = np.asarray(mesh.vertices)[np.asarray(mesh.faces)]
    return float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def assert_is_box(mesh: trimesh.Trimesh, size=BOX) -> None:
    """The loaded mesh is the closed box: 8 shared vertices, 12 faces, right area and extents."""
    assert len(mesh.faces) == 12 and len(mesh.vertices) == 8
    assert cross_area(mesh) == pytest.approx(2 * (size[0] * size[1] + size[1] * size[2] + size[2] * size[0]), rel=1e-6)
    np.testing.assert_allclose(mesh.extents, size, rtol=1e-6)
    assert mesh.is_watertight and body_count(mesh) == 1 and mesh.volume > 0


def one_line_error(exc: pytest.ExceptionInfo, *fragments: str) -> str:
    """The message of a raised VpdrakeError, checked to be one line containing every fragment."""
    msg = str(exc.value)
    assert "\n" not in msg, msg
    for frag in fragments:
        assert frag in msg, msg
    return msg


@pytest.fixture
def box():
    return box_arrays()


def test_binary_stl(tmp_path, box, caplog):
    path = tmp_path / "box.stl"
    path.write_bytes(trimesh.exchange.stl.export_stl(trimesh.Trimesh(*box, process=False)))
    assert path.read_bytes()[:5] != b"solid"  # really binary
    with caplog.at_level(logging.WARNING):
        assert_is_box(load_mesh(path))
    assert not caplog.records  # a clean closed box loads silently


def test_ascii_stl(tmp_path, box):
    assert_is_box(load_mesh(write_ascii_stl(tmp_path / "box.STL", *box)))  # upper-case suffix too


def test_obj(tmp_path, box):
    assert_is_box(load_mesh(write_obj(tmp_path / "box.obj", *box)))


def test_ascii_and_binary_ply(tmp_path, box):
    assert_is_box(load_mesh(write_ascii_ply(tmp_path / "box.ply", *box)))
    binary = tmp_path / "box_bin.ply"
    binary.write_bytes(trimesh.exchange.ply.export_ply(trimesh.Trimesh(*box, process=False), encoding="binary"))
    assert_is_box(load_mesh(binary))


def test_units_mm_scales(tmp_path):
    v, f = box_arrays(size=(300.0, 200.0, 100.0))
    mesh = load_mesh(write_ascii_stl(tmp_path / "box_mm.stl", v, f), units="mm")
    assert_is_box(mesh)
    assert mesh.area == pytest.approx(BOX_AREA, rel=1e-9)


def test_bad_units(tmp_path, box):
    path = write_obj(tmp_path / "box.obj", *box)
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(path, units="inch")
    one_line_error(exc, "'inch'", "'mm'")


def test_missing_file(tmp_path):
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(tmp_path / "nope.stl")
    one_line_error(exc, "nope.stl", "not found")


def test_directory_and_unsupported_extension(tmp_path):
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(tmp_path)
    one_line_error(exc, "not a file")
    step = tmp_path / "part.step"
    step.write_text("ISO-10303-21;\n")
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(step)
    one_line_error(exc, "part.step", "unsupported", "STL, OBJ or PLY")


@pytest.mark.parametrize("suffix", [".stl", ".obj", ".ply"])
def test_text_file_is_not_a_mesh(tmp_path, suffix):
    path = tmp_path / f"notes{suffix}"
    path.write_text("meeting notes\nthis is not a mesh\n")
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(path)
    one_line_error(exc, path.name, "STL, OBJ or PLY")


@pytest.mark.parametrize("name,text", [
    ("empty.stl", ""),
    ("empty_solid.stl", "solid empty\nendsolid empty\n"),
    ("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n"),
])
def test_empty_mesh(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(path)
    msg = one_line_error(exc, name)
    assert "empty" in msg or "no triangles" in msg


def test_empty_binary_stl(tmp_path):
    path = tmp_path / "zero.stl"
    path.write_bytes(b"\0" * 80 + (0).to_bytes(4, "little"))
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(path)
    one_line_error(exc, "zero.stl", "no triangles")


@pytest.mark.parametrize("name, writer, index, value, words", [
    ("nan.stl", write_ascii_stl, (3, 1), np.nan, "NaN"),
    ("inf.obj", write_obj, (0, 0), np.inf, "infinite"),
])
def test_non_finite_vertex(tmp_path, box, name, writer, index, value, words):
    v, f = box
    v = v.copy()
    v[index] = value
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(writer(tmp_path / name, v, f))
    one_line_error(exc, name, words)


def test_all_faces_degenerate(tmp_path):
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [0, 1, 0]], dtype=float)
    f = np.array([[0, 1, 2], [0, 0, 3], [3, 3, 3]])  # collinear, repeated index, single point
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(write_obj(tmp_path / "flat.obj", v, f))
    one_line_error(exc, "flat.obj", "degenerate")


def test_degenerate_faces_dropped(tmp_path, box, caplog):
    v, f = box
    v = np.vstack([v, [[0.15, 0.0, 0.0], [0.5, 0.5, 0.5]]])  # 8: on the edge 0-4; 9: only used by a sliver
    f = np.vstack([f, [[0, 4, 8], [9, 9, 2]]])  # a zero-area triangle and one with a repeated vertex
    with caplog.at_level(logging.WARNING, logger="vpdrake.mesh.loading"):
        mesh = load_mesh(write_obj(tmp_path / "slivers.obj", v, f))
    assert_is_box(mesh)  # unreferenced vertices 8 and 9 are gone as well
    assert any("dropped 2 degenerate" in r.getMessage() for r in caplog.records)


def test_too_large_part_hints_mm(tmp_path):
    v, f = box_arrays(size=(5.0, 1.0, 1.0))
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(write_ascii_stl(tmp_path / "big.stl", v, f))
    one_line_error(exc, "big.stl", "5 m", "--units mm")


def test_too_many_triangles(tmp_path, box, monkeypatch):
    # A real 2M-triangle file is 100 MB; the limit is a module constant, so lower it instead.
    monkeypatch.setattr(loading, "MAX_TRIANGLES", 10)
    with pytest.raises(VpdrakeError) as exc:
        load_mesh(write_obj(tmp_path / "dense.obj", *box))
    one_line_error(exc, "dense.obj", "12 triangles", "decimate")


def test_two_bodies_warn(tmp_path, caplog):
    v1, f1 = box_arrays()
    v2, f2 = box_arrays(offset=(0.5, 0.0, 0.0))
    path = write_ascii_stl(tmp_path / "two.stl", np.vstack([v1, v2]), np.vstack([f1, f2 + 8]))
    with caplog.at_level(logging.WARNING, logger="vpdrake.mesh.loading"):
        mesh = load_mesh(path)
    assert len(mesh.faces) == 24 and body_count(mesh) == 2
    assert mesh.area == pytest.approx(2 * BOX_AREA)
    assert any("2 separate bodies" in r.getMessage() for r in caplog.records)


def test_open_mesh_warns(tmp_path, box, caplog):
    v, f = box
    with caplog.at_level(logging.WARNING, logger="vpdrake.mesh.loading"):
        mesh = load_mesh(write_obj(tmp_path / "open.obj", v, f[1:]))
    assert len(mesh.faces) == 11 and not mesh.is_watertight
    assert any("not watertight" in r.getMessage() for r in caplog.records)


def test_inside_out_mesh_is_flipped(tmp_path, box, caplog):
    v, f = box
    with caplog.at_level(logging.WARNING, logger="vpdrake.mesh.loading"):
        mesh = load_mesh(write_obj(tmp_path / "inverted.obj", v, f[:, ::-1]))
    assert mesh.volume == pytest.approx(0.3 * 0.2 * 0.1)
    assert any("inside out" in r.getMessage() for r in caplog.records)


def test_tiny_part_is_refused_with_the_units_hint(tmp_path, box):
    path = write_obj(tmp_path / "box_m.obj", *box)
    with pytest.raises(VpdrakeError, match=r"only 0\.0003 m across.*do not pass --units mm"):
        load_mesh(path, units="mm")
    assert load_mesh(path).extents.max() == pytest.approx(0.3)


def parse_obj(path: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Positions (N,3), normals (K,3), face position indices (M,3) and face normal indices (M,3), 0-based."""
    v, vn, fv, fn = [], [], [], []
    for line in path.read_text().splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            v.append([float(x) for x in parts[1:4]])
        elif parts[0] == "vn":
            vn.append([float(x) for x in parts[1:4]])
        elif parts[0] == "f":
            corners = [c.split("/") for c in parts[1:]]
            assert len(corners) == 3 and all(len(c) == 3 and c[1] == "" for c in corners), line
            fv.append([int(c[0]) - 1 for c in corners])
            fn.append([int(c[2]) - 1 for c in corners])
    return np.array(v), np.array(vn), np.array(fv), np.array(fn)


def test_write_obj_with_normals_box(tmp_path, box):
    mesh = trimesh.Trimesh(*box, process=False)
    out = write_obj_with_normals(mesh, tmp_path / "sub" / "box.obj")
    assert sorted(p.name for p in out.parent.iterdir()) == ["box.obj"]  # no temp file left behind
    v, vn, fv, fn = parse_obj(out)
    assert len(v) == 8 and len(fv) == 12
    np.testing.assert_allclose(np.linalg.norm(vn, axis=1), 1.0, atol=1e-5)
    # 90-degree edges are sharp: every corner normal equals its face's normal (flat shading).
    tri = v[fv]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_n /= np.linalg.norm(face_n, axis=1, keepdims=True)
    np.testing.assert_allclose(vn[fn], np.repeat(face_n[:, None], 3, axis=1), atol=1e-6)
    assert_is_box(load_mesh(out))


def test_write_obj_with_normals_cylinder_is_smooth(tmp_path):
    cyl = trimesh.creation.cylinder(radius=0.1, height=0.2, sections=32)
    v, vn, fv, fn = parse_obj(write_obj_with_normals(cyl, tmp_path / "cyl.obj"))
    side = np.abs(vn[fn][..., 2]) < 0.5  # corners on the curved wall
    xy = v[fv][side][:, :2]
    # Curved wall: normals are radial (smoothed across the 11.25-degree edges), not the facet normals.
    np.testing.assert_allclose(vn[fn][side][:, :2], xy / np.linalg.norm(xy, axis=1, keepdims=True), atol=1e-5)
    caps = ~side
    np.testing.assert_allclose(np.abs(vn[fn][caps][:, 2]), 1.0, atol=1e-6)
    reloaded = load_mesh(tmp_path / "cyl.obj")
    assert len(reloaded.vertices) == len(cyl.vertices)
    assert reloaded.area == pytest.approx(cyl.area, rel=1e-7)


def test_write_is_atomic_over_existing(tmp_path, box, monkeypatch):
    path = write_obj(tmp_path / "box.obj", *box)
    before = path.read_bytes()

    def boom(*_args, **_kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(atomic.os, "replace", boom)
    with pytest.raises(OSError):
        write_obj_with_normals(trimesh.Trimesh(*box, process=False), path)
    assert path.read_bytes() == before  # the old file is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["box.obj"]  # and the temp file was removed


def test_written_files_get_ordinary_permissions(tmp_path, box):
    # mkstemp's temporaries are private (0600); the file that replaces the target must not be.
    import os

    mask = os.umask(0o022)
    try:
        path = write_obj_with_normals(trimesh.Trimesh(*box, process=False), tmp_path / "box.obj")
    finally:
        os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o644


def test_mesh_sha256(tmp_path, box):
    path = write_obj(tmp_path / "box.obj", *box)
    assert mesh_sha256(path) == hashlib.sha256(path.read_bytes()).hexdigest()


def test_reference_workpiece_loads_with_warnings(caplog):
    with caplog.at_level(logging.WARNING, logger="vpdrake.mesh.loading"):
        mesh = load_mesh(reference_stl())
    np.testing.assert_allclose(mesh.extents, (0.62, 0.82, 0.094), atol=1e-6)
    assert len(mesh.faces) == 788
    assert not mesh.is_watertight and body_count(mesh) == 10
    messages = " | ".join(r.getMessage() for r in caplog.records)
    assert "10 separate bodies" in messages and "not watertight" in messages
    assert mesh.area == pytest.approx(cross_area(mesh)) and math.isfinite(mesh.area)
