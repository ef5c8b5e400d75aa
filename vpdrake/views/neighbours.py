"""Views around given ones: the candidates a plan refines its chosen views with (`vpdrake plan --refine-views`).

The candidate set is a grid over directions and positions; a plan's views sit on it, and the view the
part needs may lie between its nodes. Around each view X_WS: its optical axis tilted about the point it
looks at (the stand-off ahead of it) by each of TILTS_DEG in TILT_DIRECTIONS directions, the view moved
across its axis by each of SHIFTS_M (along +-x and +-y of the image), and moved along its axis by each of
STANDOFF_STEPS_M. Rolls are left to the roll search, which takes the best reachable one.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.views.candidates import CandidateSet

TILTS_DEG = (4.0, 8.0)
TILT_DIRECTIONS = 8
SHIFTS_M = (0.03, 0.06)
STANDOFF_STEPS_M = (-0.05, 0.05)   # negative: closer to the part
PER_VIEW = len(TILTS_DEG) * TILT_DIRECTIONS + 4 * len(SHIFTS_M) + len(STANDOFF_STEPS_M)


def neighbour_views(poses: np.ndarray, standoff: float, labels: tuple[str, ...] = ()) -> CandidateSet:
    """PER_VIEW views around each of `poses` (n, 4, 4) X_WS, view by view in the order of the module's doc.

    `standoff` (m): how far ahead of each view the point lies that its tilts keep in the middle of the image.
    `labels`: one per pose, carried into the neighbours' labels ("near ...").
    """
    X = np.asarray(poses, dtype=float).reshape(-1, 4, 4)
    R, p = X[:, :3, :3], X[:, :3, 3]
    x, y, z = R[:, :, 0], R[:, :, 1], R[:, :, 2]
    look = p + standoff * z
    out = []
    for tilt in np.radians(TILTS_DEG):
        for k in range(TILT_DIRECTIONS):
            a = 2 * np.pi * k / TILT_DIRECTIONS
            axis = np.cos(a) * x + np.sin(a) * y   # across the optical axis: the tilt keeps `look` ahead
            Rn = Rotation.from_rotvec(tilt * axis).as_matrix() @ R
            out.append(_poses(Rn, look - standoff * Rn[:, :, 2]))
    for d in SHIFTS_M:
        for e in (x, -x, y, -y):
            out.append(_poses(R, p + d * e))
    for s in STANDOFF_STEPS_M:
        out.append(_poses(R, p - s * z))
    near = np.stack(out, axis=1).reshape(-1, 4, 4) if len(X) else np.zeros((0, 4, 4))
    names = tuple(f"near {lab}" for lab in labels for _ in range(PER_VIEW)) if labels else ()
    return CandidateSet("neighbours", near, names)


def _poses(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(n, 4, 4) transforms from rotations (n, 3, 3) and positions (n, 3)."""
    X = np.tile(np.eye(4), (len(R), 1, 1))
    X[:, :3, :3], X[:, :3, 3] = R, p
    return X
