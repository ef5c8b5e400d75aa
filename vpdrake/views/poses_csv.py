"""Pose list CSV ("x,y,z,qx,qy,qz,qw", one view per row): the seed project's exchange format for views."""

from __future__ import annotations

import csv
import io
import math
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vpdrake.util.atomic import write_text_atomic
from vpdrake.util.errors import VpdrakeError
from vpdrake.views.candidates import R_ES  # the seed's lens frame E -> our optical frame S

HEADER = ("x", "y", "z", "qx", "qy", "qz", "qw")
CONVENTIONS = ("optical", "seed")


_ORTHO_TOL = 1e-6
# A quaternion written with 4 decimals is off unit norm by at most ~1e-4: accept that, refuse what
# is no rotation at all, like (2, 0, 0, 0) or a zero row.
QUAT_NORM_TOL = 1e-3


def write_poses_csv(path: str | Path, X_WS: np.ndarray) -> None:
    """Write (k,4,4) optical-frame poses in the world (m, +z optical axis) as x,y,z,qx,qy,qz,qw rows; atomic."""
    X = np.asarray(X_WS, dtype=float)
    if X.ndim != 3 or X.shape[1:] != (4, 4) or X.shape[0] == 0:
        raise ValueError(f"X_WS must have shape (k,4,4) with k >= 1, got {X.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X_WS contains NaN or inf")
    R = X[:, :3, :3]
    err = np.abs(np.einsum("kji,kjl->kil", R, R) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = np.flatnonzero((err > _ORTHO_TOL) | (det < 0.0))
    if bad.size:
        raise ValueError(f"X_WS[{bad[0]}] has no proper rotation (orthonormality error {err[bad[0]]:.2e})")
    # canonical: qw >= 0, so the same pose always gives the same row.
    quats = Rotation.from_matrix(R).as_quat(canonical=True)
    buf = io.StringIO()
    buf.write(",".join(HEADER) + "\n")
    for p, q in zip(X[:, :3, 3], quats):
        # repr is the shortest string that reads back to the same double.
        buf.write(",".join(repr(float(v)) for v in (*p, *q)) + "\n")
    write_text_atomic(path, buf.getvalue())


def _is_number_row(row: list[str]) -> bool:
    """Whether every field of the row parses as a float (then the row is data, not a header)."""
    try:
        [float(v) for v in row]
    except ValueError:
        return False
    return True


def read_poses_csv(path: str | Path, convention: str = "optical") -> np.ndarray:
    """Read (k,4,4) sensor optical-frame poses X_WS (m); convention "seed" converts a +x-out-of-lens frame."""
    if convention not in CONVENTIONS:
        raise VpdrakeError(f"unknown pose convention {convention!r}; use one of {', '.join(CONVENTIONS)}")
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")  # -sig: tolerate the BOM that spreadsheets write
    except FileNotFoundError:
        raise VpdrakeError(f"pose file not found: {path}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise VpdrakeError(f"cannot read pose file {path}: {type(exc).__name__}") from None

    rows = [(n, [f.strip() for f in r]) for n, r in enumerate(csv.reader(io.StringIO(text)), start=1)
            if any(f.strip() for f in r)]
    if rows and not _is_number_row(rows[0][1]):
        n, header = rows.pop(0)
        if [h.lower() for h in header] != list(HEADER):
            raise VpdrakeError(f"{path} line {n}: header must be {','.join(HEADER)}, got {','.join(header)[:80]}")
    if not rows:
        raise VpdrakeError(f"{path} contains no poses; expected rows of {','.join(HEADER)}")

    values = np.empty((len(rows), 7))
    for i, (n, row) in enumerate(rows):
        if len(row) != 7:
            raise VpdrakeError(f"{path} line {n}: expected 7 columns ({','.join(HEADER)}), got {len(row)}")
        for j, field in enumerate(row):
            try:
                v = float(field)
            except ValueError:
                raise VpdrakeError(f"{path} line {n}: {HEADER[j]} is not a number: {field[:40]!r}") from None
            if not math.isfinite(v):
                raise VpdrakeError(f"{path} line {n}: {HEADER[j]} must be finite, got {field[:40]!r}")
            values[i, j] = v
        norm = float(np.linalg.norm(values[i, 3:]))
        if norm < 1e-9:
            raise VpdrakeError(f"{path} line {n}: quaternion (qx,qy,qz,qw) has zero norm; write unit quaternions")
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise VpdrakeError(f"{path} line {n}: quaternion (qx,qy,qz,qw) has norm {norm:.6g}, not 1 "
                               f"(within {QUAT_NORM_TOL:g}); write unit quaternions")
        values[i, 3:] /= norm  # rounded files (norm within the tolerance) are accepted and normalised

    X = np.tile(np.eye(4), (len(rows), 1, 1))
    X[:, :3, :3] = Rotation.from_quat(values[:, 3:]).as_matrix()
    X[:, :3, 3] = values[:, :3]
    if convention == "seed":
        X[:, :3, :3] = X[:, :3, :3] @ R_ES
    return X
