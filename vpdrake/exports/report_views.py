"""The part's surface samples seen from named directions, for report.png: an orthographic z-buffer of discs.

A matplotlib 3-D scatter draws every sample with no occlusion and a point size unrelated to the sample
spacing, so the far side shows through and a missed patch reads as a few dots. Here every sample is a disc
a little wider than the sample spacing, projected orthographically; per pixel the sample nearest the
viewer keeps its colour, shaded by how squarely its surface faces the viewer. numpy only: the report's
drawing process imports nothing else (vpdrake.exports.report_png).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# (name, the direction the viewer stands in from the part, world frame). Front, right and top face the
# part along the world axes; the fourth, from the back-left above, shows the two sides the first two miss.
VIEWPOINTS: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("front (from -y)", (0.0, -1.0, 0.0)),
    ("right (from +x)", (1.0, 0.0, 0.0)),
    ("top (from +z)", (0.0, 0.0, 1.0)),
    ("back-left, above (from -x +y +z)", (-1.0, 1.0, 1.0)),
)
# A disc's radius as a share of the sample spacing: neighbours' discs overlap (the sampling's gaps reach ~1.3
# spacings), so a surface has no holes but its own.
DISC_RADIUS = 1.4
# Pixels per sample spacing (the image's resolution is the sampling's); at most MAX_PIXELS along a side.
PIXELS_PER_SPACING = 3.0
MAX_PIXELS = 480
# Shade = AMBIENT + (1 - AMBIENT) * |cos| of the angle between the normal and the direction to the viewer.
AMBIENT = 0.45


@dataclass(frozen=True)
class ViewImage:
    """One view: rgba (h, w, 4) float in [0, 1] (alpha 0 where no sample), row 0 at the top, and the
    image's extent (left, right, bottom, top) in metres along the view's right and up axes."""

    rgba: np.ndarray
    extent: tuple[float, float, float, float]
    right: np.ndarray  # (3,) world direction of the image's +u (to the right)
    up: np.ndarray     # (3,) world direction of the image's +v (up)


def view_axes(toward_viewer) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(right, up, toward) unit vectors of a view whose viewer stands along `toward_viewer`: world +z is up,
    except looking along z, where world +y is up (a top view reads like a map)."""
    t = np.asarray(toward_viewer, dtype=float)
    t = t / np.linalg.norm(t)
    world_up = np.array([0.0, 1.0, 0.0]) if abs(t[2]) > 0.999 else np.array([0.0, 0.0, 1.0])
    right = np.cross(-t, world_up)
    right /= np.linalg.norm(right)
    return right, np.cross(right, -t), t


def render_view(points: np.ndarray, normals: np.ndarray, rgb: np.ndarray, spacing: float,
                toward_viewer) -> ViewImage:
    """The samples (points (n,3) m, unit normals (n,3), colours rgb (n,3) in [0,1], `spacing` m apart) seen
    orthographically by a viewer standing along `toward_viewer`; samples facing away are left out."""
    right, up, toward = view_axes(toward_viewer)
    p = np.asarray(points, dtype=float)
    cos = np.asarray(normals, dtype=float) @ toward
    front = cos > 0.0  # a back-facing sample is behind its own surface: it could only poke through the gaps
    u, v, depth = p[front] @ right, p[front] @ up, p[front] @ toward
    colours = np.asarray(rgb, dtype=float)[front] * (AMBIENT + (1.0 - AMBIENT) * cos[front])[:, None]
    span = max(float(np.ptp(p @ right)), float(np.ptp(p @ up)), spacing)
    pixel = max(spacing / PIXELS_PER_SPACING, span / MAX_PIXELS)
    radius = DISC_RADIUS * spacing / pixel
    margin = radius + 1.0
    u0, v0 = float((p @ right).min()) - margin * pixel, float((p @ up).min()) - margin * pixel
    w = int(np.ceil(float(np.ptp(p @ right)) / pixel + 2 * margin)) + 1
    h = int(np.ceil(float(np.ptp(p @ up)) / pixel + 2 * margin)) + 1
    rgba = np.zeros((h, w, 4))
    if len(u):
        r = int(np.ceil(radius))
        dx, dy = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
        disc = dx * dx + dy * dy <= radius * radius
        dx, dy = dx[disc], dy[disc]
        col = np.floor((u - u0) / pixel).astype(np.int64)[:, None] + dx[None, :]
        row = (h - 1 - np.floor((v - v0) / pixel).astype(np.int64))[:, None] - dy[None, :]
        pix = (row * w + col).ravel()
        owner = np.repeat(np.arange(len(u)), len(dx))
        # Per pixel the nearest sample (largest depth along `toward`): sort by pixel, then nearest first.
        order = np.lexsort((-depth[owner], pix))
        pix, owner = pix[order], owner[order]
        first = np.concatenate([[True], pix[1:] != pix[:-1]])
        flat = rgba.reshape(-1, 4)
        flat[pix[first], :3] = colours[owner[first]]
        flat[pix[first], 3] = 1.0
    extent = (u0, u0 + w * pixel, v0, v0 + h * pixel)
    return ViewImage(rgba=rgba, extent=extent, right=right, up=up)
