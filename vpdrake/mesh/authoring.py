"""Build the bundled workpieces with manifold3d booleans and write them to workpieces/.

`python -m vpdrake.mesh.authoring [--out DIR]` rebuilds every part as `<name>.obj` (metres, with
vertex normals) plus `catalog.yaml`. Each part is in its own frame: origin at the centre of its
bottom face (bounding box centred in x-y, z_min = 0). The output is deterministic.
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import manifold3d as mf
import numpy as np
import trimesh
import yaml

from vpdrake.mesh.loading import write_obj_with_normals
from vpdrake.mesh.workpieces import CATALOG_PATH, default_user_pose
from vpdrake.util.atomic import write_text_atomic
from vpdrake.util.folders import WORKPIECES_DIR

log = logging.getLogger(__name__)

SEGMENTS = 48  # large circles: keeps each part to a few thousand triangles
HOLE_SEGMENTS = 24  # bolt holes (< 20 mm): 24 sides already read as round to the N35
CATALOG_NAME = CATALOG_PATH.name
EPS = 1e-3  # overlap between unioned members so no two faces are exactly coplanar at a joint


def box(size: Sequence[float], lo: Sequence[float]) -> mf.Manifold:
    """Axis-aligned box of size (sx, sy, sz) m with its minimum corner at lo."""
    return mf.Manifold.cube(tuple(size)).translate(tuple(lo))


def box_c(size: Sequence[float], center_xy: Sequence[float], z0: float) -> mf.Manifold:
    """Box of size (sx, sy, sz) m, centred at center_xy, from z0 up."""
    return box(size, (center_xy[0] - size[0] / 2, center_xy[1] - size[1] / 2, z0))


def cyl_z(radius: float, z0: float, z1: float, xy: Sequence[float] = (0.0, 0.0),
          segments: int = SEGMENTS) -> mf.Manifold:
    """Cylinder along z from z0 to z1 (m) centred at xy."""
    return mf.Manifold.cylinder(z1 - z0, radius, radius, segments).translate((xy[0], xy[1], z0))


def cyl_y(radius: float, y0: float, y1: float, xz: Sequence[float], segments: int = SEGMENTS) -> mf.Manifold:
    """Cylinder along y from y0 to y1 (m) centred at xz = (x, z)."""
    # rotate +90 deg about x maps +z to -y, so the cylinder spans y in [-(y1-y0), 0] before translating.
    return mf.Manifold.cylinder(y1 - y0, radius, radius, segments).rotate((90.0, 0.0, 0.0)).translate(
        (xz[0], y1, xz[1]))


def cyl_x(radius: float, x0: float, x1: float, yz: Sequence[float], segments: int = SEGMENTS) -> mf.Manifold:
    """Cylinder along x from x0 to x1 (m) centred at yz = (y, z)."""
    return mf.Manifold.cylinder(x1 - x0, radius, radius, segments).rotate((0.0, 90.0, 0.0)).translate(
        (x0, yz[0], yz[1]))


def rounded_rect(sx: float, sy: float, r: float, center_xy: Sequence[float], z0: float, z1: float,
                 segments: int = SEGMENTS) -> mf.Manifold:
    """Rectangular prism sx x sy (m) with vertical edges rounded to radius r, from z0 to z1."""
    core = mf.CrossSection.square((sx - 2 * r, sy - 2 * r), center=True)
    shape = core.offset(r, mf.JoinType.Round, 2.0, segments)
    return shape.extrude(z1 - z0).translate((center_xy[0], center_xy[1], z0))


def prism_yz(polygon_yz: Sequence[Sequence[float]], x0: float, x1: float) -> mf.Manifold:
    """Prism of a y-z polygon (counter-clockwise in y-z, m) extruded along x from x0 to x1."""
    # Extrude the polygon drawn in x-y along z, then map (x, y, z) -> (z, x, y) so x-y becomes y-z.
    section = mf.CrossSection([np.asarray(polygon_yz, dtype=np.float64)])
    solid = section.extrude(x1 - x0)
    return solid.transform(np.array([[0.0, 0.0, 1.0, x0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]))


def union(parts: Sequence[mf.Manifold]) -> mf.Manifold:
    """Boolean union of solids."""
    return mf.Manifold.batch_boolean(list(parts), mf.OpType.Add)


def subtract(solid: mf.Manifold, cutters: Sequence[mf.Manifold]) -> mf.Manifold:
    """solid minus every cutter."""
    return mf.Manifold.batch_boolean([solid, *cutters], mf.OpType.Subtract)


def bracket() -> mf.Manifold:
    """L-bracket 400 x 250 x 220 mm: 20 mm base with 4 through holes and a milled pocket, leg with holes, 2 gussets."""
    base = box((0.40, 0.25, 0.020), (-0.20, -0.125, 0.0))
    leg = box((0.40, 0.020, 0.220), (-0.20, 0.105, 0.0))
    # Gussets overlap base and leg by EPS so the welds are proper volume unions.
    gusset_yz = [(-0.040, 0.020 - EPS), (0.105 + EPS, 0.020 - EPS), (0.105 + EPS, 0.170)]
    gussets = [prism_yz(gusset_yz, x - 0.006, x + 0.006) for x in (-0.12, 0.12)]
    solid = union([base, leg, *gussets])
    cutters = [cyl_z(0.007, -0.01, 0.03, (x, y), HOLE_SEGMENTS) for x in (-0.165, 0.165) for y in (-0.09, 0.05)]
    # Pocket 160 x 100 mm, 8 mm deep, 10 mm corner radius (an end mill leaves round corners).
    cutters.append(rounded_rect(0.16, 0.10, 0.010, (0.0, -0.035), 0.012, 0.03))
    cutters.append(cyl_z(0.015, -0.01, 0.03, (0.0, -0.035)))  # through bore in the pocket floor
    cutters += [cyl_y(0.008, 0.09, 0.14, (x, 0.17), HOLE_SEGMENTS) for x in (-0.16, 0.16)]
    cutters.append(cyl_y(0.020, 0.09, 0.14, (0.0, 0.15)))
    # Slot in the leg: a rounded stadium 60 x 16 mm.
    slot = union([box((0.044, 0.05, 0.016), (-0.022, 0.09, 0.062)),
                  cyl_y(0.008, 0.09, 0.14, (-0.022, 0.070), HOLE_SEGMENTS),
                  cyl_y(0.008, 0.09, 0.14, (0.022, 0.070), HOLE_SEGMENTS)])
    cutters.append(slot)
    return subtract(solid, cutters)


def ribbed_housing() -> mf.Manifold:
    """Box housing 440 x 320 x 180 mm: open-top cavity, outer ribs, bottom flange with 4 holes, inner boss, side port."""
    flange = rounded_rect(0.44, 0.32, 0.02, (0.0, 0.0), 0.0, 0.015)
    body = rounded_rect(0.36, 0.24, 0.02, (0.0, 0.0), 0.0, 0.18)
    ribs = []
    for x in (-0.12, -0.04, 0.04, 0.12):  # long sides: 10 mm ribs standing out 20 mm
        for sign in (-1.0, 1.0):
            ribs.append(box_c((0.010, 0.020 + EPS, 0.150), (x, sign * (0.13 - EPS / 2)), 0.015 - EPS))
    for y in (-0.05, 0.05):  # short sides
        for sign in (-1.0, 1.0):
            ribs.append(box_c((0.020 + EPS, 0.010, 0.150), (sign * (0.19 - EPS / 2), y), 0.015 - EPS))
    solid = union([flange, body, *ribs])
    # Boss on the cavity floor (added after the cavity is cut so it stands inside it).
    cavity = rounded_rect(0.33, 0.21, 0.012, (0.0, 0.0), 0.025, 0.19)
    solid = subtract(solid, [cavity])
    boss = cyl_z(0.025, 0.025 - EPS, 0.075, (0.0, 0.0))
    solid = union([solid, boss])
    cutters = [cyl_z(0.007, -0.01, 0.03, (x, y), HOLE_SEGMENTS) for x in (-0.195, 0.195) for y in (-0.135, 0.135)]
    cutters.append(cyl_z(0.008, 0.035, 0.09, (0.0, 0.0), HOLE_SEGMENTS))  # blind tapped-hole bore in the boss
    cutters.append(cyl_x(0.015, 0.15, 0.22, (0.0, 0.10)))  # cable port through the +x wall
    return subtract(solid, cutters)


def welded_frame() -> mf.Manifold:
    """Welded frame 600 x 400 x 58 mm of 40x40x3 mm hollow sections: two open-ended rails, two end rails,
    a cross member with a bolted mounting plate, and four drilled foot plates."""
    wall = 0.003
    z0, h = 0.010, 0.040  # profiles sit on 10 mm foot plates
    rails = [box((0.60, 0.04, h), (-0.30, sign * 0.18 - 0.02, z0)) for sign in (-1.0, 1.0)]
    # End rails and cross member butt against the rails' outer walls, overlapping them by EPS (< wall).
    cross = [box((0.04, 0.32 + 2 * EPS, h), (x - 0.02, -0.16 - EPS, z0)) for x in (-0.28, 0.0, 0.28)]
    feet = [box((0.10, 0.08, z0 + EPS), (sx * 0.25 - 0.05, sy * 0.16 - 0.04, 0.0))
            for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    plate = box((0.12, 0.12, 0.008 + EPS), (-0.06, -0.06, z0 + h - EPS))
    solid = union([*rails, *cross, *feet, plate])
    inner = 0.04 - 2 * wall
    # Rail bores run out of both ends (open sections); the others stop 2 mm short of the rail walls.
    cutters = [box((0.62, inner, inner), (-0.31, sign * 0.18 - inner / 2, z0 + wall)) for sign in (-1.0, 1.0)]
    cutters += [box((inner, 0.316, inner), (x - inner / 2, -0.158, z0 + wall)) for x in (-0.28, 0.0, 0.28)]
    # Vent holes (needed for galvanising) open each closed member's bore, so the part stays one shell.
    cutters += [cyl_z(0.006, z0 + h - 2 * wall, z0 + h + 0.02, (x, y), HOLE_SEGMENTS)
                for x in (-0.28, 0.28) for y in (-0.12, 0.12)]
    cutters += [cyl_z(0.006, z0 + h - 2 * wall, z0 + h + 0.02, (0.0, y), HOLE_SEGMENTS) for y in (-0.12, 0.12)]
    cutters += [cyl_z(0.007, -0.01, z0 + 0.01, (sx * 0.225, sy * 0.135), HOLE_SEGMENTS)
                for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    cutters += [cyl_z(0.0055, z0 + h - 0.01, z0 + h + 0.02, (sx * 0.045, sy * 0.045), HOLE_SEGMENTS)
                for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    return subtract(solid, cutters)


# Flange dimensions (m); tests recompute its area analytically from these.
FLANGE = {
    "outer_radius": 0.15, "thickness": 0.025, "hub_radius": 0.07, "height": 0.09,
    "bore_radius": 0.045, "bolt_circle_radius": 0.115, "bolt_radius": 0.009, "bolts": 8,
}


def flange() -> mf.Manifold:
    """Weld-neck style flange: 300 mm disc 25 mm thick, 140 mm hub 90 mm tall, 90 mm bore, 8 x 18 mm bolt holes."""
    d = FLANGE
    disc = cyl_z(d["outer_radius"], 0.0, d["thickness"])
    hub = cyl_z(d["hub_radius"], 0.0, d["height"])
    cutters = [cyl_z(d["bore_radius"], -0.01, d["height"] + 0.01)]
    for k in range(d["bolts"]):
        a = 2 * math.pi * (k + 0.5) / d["bolts"]  # half-pitch offset: bolts straddle the x and y axes
        xy = (d["bolt_circle_radius"] * math.cos(a), d["bolt_circle_radius"] * math.sin(a))
        cutters.append(cyl_z(d["bolt_radius"], -0.01, d["thickness"] + 0.01, xy, HOLE_SEGMENTS))
    return subtract(union([disc, hub]), cutters)


@dataclass(frozen=True)
class PartSpec:
    """One bundled part: how to build it and how the catalog describes it."""

    name: str
    build: Callable[[], mf.Manifold]
    description: str


PARTS: tuple[PartSpec, ...] = (
    PartSpec("bracket", bracket,
             "L-bracket 400x250x220 mm: base plate with 4 through holes, milled pocket and bore, "
             "upright leg with holes and a slot, two gussets"),
    PartSpec("ribbed_housing", ribbed_housing,
             "Cast housing 440x320x180 mm: open-top cavity with a boss, 12 outer ribs, "
             "bottom flange with 4 holes, side cable port"),
    PartSpec("welded_frame", welded_frame,
             "Welded frame 600x400x58 mm of 40x40x3 mm hollow sections with a cross member, "
             "mounting plate and 4 foot plates"),
    PartSpec("flange", flange,
             "Round flange 300 mm across, 90 mm tall: hub, 90 mm bore and 8 bolt holes on a 230 mm circle"),
)
DEFAULT_PART = "bracket"


def to_trimesh(solid: mf.Manifold) -> trimesh.Trimesh:
    """Manifold -> trimesh (m), moved into the part frame: x-y bbox centred, z_min = 0."""
    if solid.is_empty():
        raise RuntimeError(f"boolean produced an empty solid ({solid.status()})")
    # Double precision where available (manifold3d >= 3): float32 would put 400 mm at 400.000006 mm.
    out = solid.to_mesh64() if hasattr(solid, "to_mesh64") else solid.to_mesh()
    vertices = np.asarray(out.vert_properties, dtype=np.float64)[:, :3]
    faces = np.asarray(out.tri_verts, dtype=np.int64)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = vertices - np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return trimesh.Trimesh(vertices, faces, process=False)


def build_part(name: str) -> trimesh.Trimesh:
    """Build one bundled part by name, as a watertight mesh in its own frame (m)."""
    spec = {p.name: p for p in PARTS}[name]
    return to_trimesh(spec.build())


def default_pose(mesh: trimesh.Trimesh) -> list[float]:
    """Catalog pose [x, y, z, roll, pitch, yaw] (m, rad): bbox centre at (1.25, -0.6), resting on the table."""
    # Rounded so the catalog reads cleanly; the frame convention makes these exactly (1.25, -0.6, 1.02).
    return [round(v, 6) + 0.0 for v in default_user_pose(mesh)]


def catalog_text(entries: Sequence[dict]) -> str:
    """catalog.yaml text: a generated-file header, then the workpieces list."""
    header = (
        "# Generated by `python -m vpdrake.mesh.authoring`; do not edit by hand (rerun it instead).\n"
        "# Bundled workpieces. Each mesh is in metres in its own frame: origin at the centre of its\n"
        "# bottom face. pose_xyzrpy = [x, y, z, roll, pitch, yaw] (m, rad) places that frame in the\n"
        "# world; the default poses rest each part on the table (top z = 1.02 m) in front of the robot.\n"
    )
    body = yaml.safe_dump({"workpieces": list(entries)}, sort_keys=False, default_flow_style=None, width=100)
    return header + body


def build_all(out_dir: Path = WORKPIECES_DIR) -> list[dict]:
    """Write <name>.obj for each part and catalog.yaml into out_dir; returns the catalog entries."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    entries = []
    for spec in PARTS:
        mesh = build_part(spec.name)
        path = write_obj_with_normals(mesh, out_dir / f"{spec.name}.obj",
                                      header=f"{spec.name}: generated by `python -m vpdrake.mesh.authoring`")
        log.info("%s: %d triangles, extents %s m, area %.4f m^2, watertight %s -> %s", spec.name,
                 len(mesh.faces), np.round(mesh.extents, 4).tolist(), mesh.area, mesh.is_watertight, path)
        entry = {"name": spec.name, "file": path.name, "description": spec.description,
                 "pose_xyzrpy": default_pose(mesh)}
        if spec.name == DEFAULT_PART:
            entry["default"] = True
        entries.append(entry)
    # Written atomically too: a half-written catalog would break every later run.
    write_text_atomic(out_dir / CATALOG_NAME, catalog_text(entries))
    return entries


def main(argv: Sequence[str] | None = None) -> int:
    """CLI: rebuild the bundled workpieces (default into workpieces/)."""
    parser = argparse.ArgumentParser(prog="python -m vpdrake.mesh.authoring", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=WORKPIECES_DIR, help="output folder (default: %(default)s)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    build_all(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
