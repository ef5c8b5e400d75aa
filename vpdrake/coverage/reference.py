"""The dense reference view set that defines "measurable" and "reachable" surface."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from vpdrake.candidates import (
    CandidateSet,
    SeedGridParams,
    SurfaceCandidateParams,
    seed_grid,
    surface_views,
)
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.matrix import build_visibility_matrix
from vpdrake.coverage.metrics import AreaBasis

REFERENCE_ANCHOR_SPACING_M = 0.03


def reference_views(engine: CoverageEngine, anchor_spacing: float = REFERENCE_ANCHOR_SPACING_M) -> CandidateSet:
    """Views along the samples' own normals at three stand-offs across the range, plus the seed's grids."""
    spec = engine.spec
    lo, hi = spec.depth_min, spec.depth_max
    margin = 0.1 * (hi - lo)
    poses = []
    for standoff in (lo + margin, 0.5 * (lo + hi), hi - margin):
        params = SurfaceCandidateParams(anchor_spacing=anchor_spacing, standoff=standoff, rolls_deg=(0.0,),
                                        tilts_deg=(), side_elevations_deg=())
        poses.append(surface_views(engine.samples, (lo, hi), params).poses)
    bounds = engine.workpiece.mesh_in_world().bounds
    for tri in (False, True):
        poses.append(seed_grid(bounds, SeedGridParams(), triangular=tri).poses)
    return CandidateSet("reference", np.concatenate(poses))


def compute_area_basis(engine: CoverageEngine, checker, extra: tuple[np.ndarray, np.ndarray] | None = None,
                       progress: Callable[[str, int, int], None] | None = None) -> tuple[AreaBasis, dict]:
    """Measurable (reference set, sensor alone) and reachable (its reachable poses, robot rendered) masks.

    `extra` = (view poses, joints) of already reachable candidates whose robot-rendered visibility also
    counts as reachable (a plan's candidate set). Returns the basis and reachability counts by reason.
    """
    from vpdrake.reachability import count_reasons

    ref = reference_views(engine)
    cb = (lambda d, n: progress("measurable", d, n)) if progress else None
    V = build_visibility_matrix(engine, ref.poses, None, progress=cb).matrix
    measurable = np.asarray(V.sum(axis=1)).ravel() > 0
    reaches = checker.check_many(ref.poses)
    ok = [i for i, r in enumerate(reaches) if r.reachable]
    poses = ref.poses[ok]
    qs = np.array([reaches[i].q for i in ok]).reshape(-1, 6)
    cb = (lambda d, n: progress("reachable", d, n)) if progress else None
    R = build_visibility_matrix(engine, poses, qs, progress=cb).matrix
    reachable = np.asarray(R.sum(axis=1)).ravel() > 0
    if extra is not None and len(extra[0]):
        E = build_visibility_matrix(engine, extra[0], extra[1]).matrix
        reachable |= np.asarray(E.sum(axis=1)).ravel() > 0
    measurable |= reachable  # a reachable pose is a pose of the sensor too
    insp = engine.samples.inspectable
    return AreaBasis(engine.samples, measurable & insp, reachable & insp), count_reasons(reaches)
