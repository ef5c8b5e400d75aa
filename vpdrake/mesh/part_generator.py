"""Seeded random industrial-looking parts (a training distribution for the learned view planner).

Five families built with the same manifold3d primitives as the bundled parts (vpdrake.mesh.authoring):
L-brackets, ribbed housings, flanges, welded frames and plates with holes and bosses. The largest
extent is drawn in [0.1, 0.6] m; each part gets a random yaw and a random spot on the table in front
of the robot. The same (seed, index) always gives the same part. None of the bundled parts or the
seed meshes is ever generated: they stay held out.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import manifold3d as mf
import numpy as np
import trimesh

from vpdrake.mesh.authoring import EPS, HOLE_SEGMENTS, box, box_c, cyl_z, rounded_rect, subtract, to_trimesh, union

SIZE_RANGE_M = (0.1, 0.6)  # largest extent of a generated part
# Where part centres go: a ring sector in front of the robot base (m from the base axis, rad off +x).
# Nearer than 0.55 m the arm folds onto its own base; beyond 0.95 m a tall part's far side is out of reach.
PLACE_RADIUS_M = (0.6, 0.95)
PLACE_BEARING_RAD = (-0.6, 0.6)
MIN_WALL_M = 0.004  # walls thinner than this read as noise to the N35 and break booleans


def _holes(rng: np.random.Generator, xs: np.ndarray, ys: np.ndarray, r: float, z0: float, z1: float) -> list:
    """Through-hole cutters of radius r (m) at the grid points xs x ys, from z0 to z1."""
    return [cyl_z(r, z0, z1, (float(x), float(y)), HOLE_SEGMENTS) for x in xs for y in ys]


def bracket(rng: np.random.Generator, size: float) -> mf.Manifold:
    """L-bracket: base plate with holes, upright leg, optional gussets."""
    lx, ly = size, size * rng.uniform(0.4, 0.8)
    h, t = size * rng.uniform(0.35, 0.8), max(MIN_WALL_M, size * rng.uniform(0.03, 0.07))
    base = box((lx, ly, t), (-lx / 2, -ly / 2, 0.0))
    leg = box((lx, t, h), (-lx / 2, ly / 2 - t, 0.0))
    parts = [base, leg]
    if rng.random() < 0.7:
        g = min(ly, h) * 0.6
        for x in (-0.35 * lx, 0.35 * lx):
            parts.append(box((t, g, g * 0.4), (x - t / 2, ly / 2 - t - g + EPS, t - EPS)))
    r = max(0.004, 0.04 * size)
    cutters = _holes(rng, np.array([-0.35, 0.35]) * lx, np.array([-0.25 * ly]), r, -0.01, t + 0.01)
    return subtract(union(parts), cutters)


def housing(rng: np.random.Generator, size: float) -> mf.Manifold:
    """Open-top box housing with a cavity, outer ribs and a bottom flange."""
    lx, ly, h = size, size * rng.uniform(0.5, 0.9), size * rng.uniform(0.3, 0.6)
    wall = max(MIN_WALL_M, size * rng.uniform(0.03, 0.06))
    lip = size * 0.06
    body = rounded_rect(lx - 2 * lip, ly - 2 * lip, 0.1 * ly, (0.0, 0.0), 0.0, h)
    flange = rounded_rect(lx, ly, 0.1 * ly, (0.0, 0.0), 0.0, max(MIN_WALL_M, 0.05 * h))
    ribs = []
    for x in np.linspace(-0.3, 0.3, int(rng.integers(2, 5))) * lx:
        for sign in (-1.0, 1.0):
            ribs.append(box_c((wall, lip + EPS, 0.8 * h), (float(x), sign * (ly / 2 - lip / 2)), 0.0))
    solid = union([body, flange, *ribs])
    cavity = rounded_rect(lx - 2 * lip - 2 * wall, ly - 2 * lip - 2 * wall, 0.08 * ly, (0.0, 0.0), wall, h + 0.01)
    return subtract(solid, [cavity])


def flange(rng: np.random.Generator, size: float) -> mf.Manifold:
    """Round flange: disc, hub, bore and bolt holes on a circle."""
    r = size / 2
    t, hub_r = max(MIN_WALL_M, r * rng.uniform(0.1, 0.2)), r * rng.uniform(0.35, 0.55)
    height = r * rng.uniform(0.4, 1.0)
    solid = union([cyl_z(r, 0.0, t), cyl_z(hub_r, 0.0, height)])
    cutters = [cyl_z(hub_r * rng.uniform(0.4, 0.75), -0.01, height + 0.01)]
    bolts, bolt_r = int(rng.integers(4, 10)), max(0.004, 0.06 * r)
    circle = 0.5 * (r + hub_r)
    for k in range(bolts):
        a = 2 * math.pi * k / bolts
        cutters.append(cyl_z(bolt_r, -0.01, t + 0.01, (circle * math.cos(a), circle * math.sin(a)), HOLE_SEGMENTS))
    return subtract(solid, cutters)


def frame(rng: np.random.Generator, size: float) -> mf.Manifold:
    """Rectangular frame of square bars with cross members, optionally on feet."""
    lx, ly = size, size * rng.uniform(0.4, 0.9)
    bar = max(0.01, size * rng.uniform(0.05, 0.1))
    z0 = bar * 0.3 if rng.random() < 0.5 else 0.0
    parts = [box((lx, bar, bar), (-lx / 2, s * (ly / 2 - bar / 2) - bar / 2, z0)) for s in (-1.0, 1.0)]
    for x in np.linspace(-0.5, 0.5, int(rng.integers(2, 5))) * (lx - bar):
        parts.append(box((bar, ly - 2 * bar + 2 * EPS, bar), (float(x) - bar / 2, -ly / 2 + bar - EPS, z0)))
    if z0 > 0:
        parts += [box((1.5 * bar, 1.5 * bar, z0 + EPS), (sx * (lx / 2 - 0.75 * bar) - 0.75 * bar,
                                                         sy * (ly / 2 - 0.75 * bar) - 0.75 * bar, 0.0))
                  for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
    return union(parts)


def plate(rng: np.random.Generator, size: float) -> mf.Manifold:
    """Plate with through holes and cylindrical bosses standing on it."""
    lx, ly = size, size * rng.uniform(0.5, 1.0)
    t = max(MIN_WALL_M, size * rng.uniform(0.03, 0.08))
    solid = box((lx, ly, t), (-lx / 2, -ly / 2, 0.0))
    bosses = []
    for _ in range(int(rng.integers(1, 5))):
        br = size * rng.uniform(0.04, 0.1)
        x, y = rng.uniform(-0.5, 0.5) * (lx - 2 * br), rng.uniform(-0.5, 0.5) * (ly - 2 * br)
        bosses.append(cyl_z(br, t - EPS, t + size * rng.uniform(0.05, 0.3), (x, y)))
    solid = union([solid, *bosses])
    hr = max(0.004, 0.03 * size)
    n = int(rng.integers(2, 4))
    cutters = _holes(rng, np.linspace(-0.4, 0.4, n) * lx, np.array([-0.4, 0.4]) * ly, hr, -0.01, t + 0.01)
    return subtract(solid, cutters)


FAMILIES: dict[str, Callable[[np.random.Generator, float], mf.Manifold]] = {
    "bracket": bracket, "housing": housing, "flange": flange, "frame": frame, "plate": plate,
}


@dataclass(frozen=True)
class GeneratedPart:
    """A generated part: its mesh (m, part frame: bbox centred in x-y, bottom at z = 0) and world pose."""

    name: str
    family: str
    mesh: trimesh.Trimesh
    pose_xyzrpy: tuple[float, float, float, float, float, float]


def random_placement(rng: np.random.Generator, base_xy: tuple[float, float],
                     table_z: float) -> tuple[float, float, float, float, float, float]:
    """A pose (m, rad) on the table in front of the robot base with a random yaw; the caller checks it."""
    radius, bearing = rng.uniform(*PLACE_RADIUS_M), rng.uniform(*PLACE_BEARING_RAD)
    x, y = base_xy[0] + radius * math.cos(bearing), base_xy[1] + radius * math.sin(bearing)
    return (float(x), float(y), float(table_z), 0.0, 0.0, float(rng.uniform(0.0, 2 * math.pi)))


def generate_part(seed: int, index: int, base_xy: tuple[float, float] = (0.5, -0.6),
                  table_z: float = 1.02, attempt: int = 0) -> GeneratedPart:
    """Part `index` of the dataset drawn with `seed` (attempt > 0: a fresh draw after a refused placement)."""
    rng = np.random.default_rng([seed, index, attempt])
    family = list(FAMILIES)[int(rng.integers(len(FAMILIES)))]
    size = float(rng.uniform(*SIZE_RANGE_M))
    mesh = to_trimesh(FAMILIES[family](rng, size))
    return GeneratedPart(f"gen{seed}-{index:04d}-{family}", family, mesh, random_placement(rng, base_xy, table_z))
