"""A fixed candidate set made ready for an environment: reachability and the visibility matrix over it.

The plan path has its own `vpdrake.planning.pipeline.prepare` (reference views, the area basis);
this one serves the discrete environments and the evaluation of their policies only.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from vpdrake.cell.config import CellConfig
from vpdrake.cell.sensor import SensorSpec
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.matrix import build_visibility_matrix
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.views.candidates import CandidateSet
from vpdrake.views.reachability import Reach, ReachabilityChecker, count_reasons

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class CandidatePool:
    """A candidate set, which of its views the robot reaches, and what each reachable one measures."""

    engine: CoverageEngine
    checker: ReachabilityChecker
    candidates: CandidateSet
    pool_index: np.ndarray          # candidate indices in the matrix's columns
    pool_reach: list[Reach]
    pool_matrix: sp.csc_matrix      # samples x pool views
    candidate_reasons: dict[str, int]


def _build(engine: CoverageEngine, checker: ReachabilityChecker, cand: CandidateSet, robot: bool,
           progress: Progress | None) -> CandidatePool:
    reaches = checker.check_many(cand.poses)
    if robot:
        idx = np.array([i for i, r in enumerate(reaches) if r.reachable], dtype=int)
        qs = np.array([reaches[i].q for i in idx]).reshape(-1, 6)
    else:
        idx, qs = np.arange(len(cand)), None
    cb = (lambda d, n: progress("visibility", d, n)) if progress else None
    M = build_visibility_matrix(engine, cand.poses[idx], qs, progress=cb).matrix
    pool_reach = [reaches[i] for i in idx] if robot else reaches
    return CandidatePool(engine, checker, cand, idx, pool_reach, M.tocsc(), count_reasons(reaches))


def prepare_candidates(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, cand: CandidateSet,
                       progress: Progress | None = None) -> CandidatePool:
    """The robot setting: reachable views only, rendered with the robot at their IK solution."""
    engine = CoverageEngine(replace(config, noise=False), workpiece, spec)
    return _build(engine, ReachabilityChecker(config, workpiece, spec), cand, True, progress)


def seed_setting_engine(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, samples=None) -> CoverageEngine:
    """The seed's simulated sensor: no noise, one viewpoint, its ray caster's 256 x 205 rays."""
    from vpdrake.coverage.scoring import SEED_RAYCAST_WIDTH

    return CoverageEngine(replace(config, noise=False), workpiece, spec, samples=samples,
                          occlusion_width=SEED_RAYCAST_WIDTH, camera_model="single")


def prepare_seed_setting(config: CellConfig, workpiece: Workpiece, spec: SensorSpec, cand: CandidateSet,
                         progress: Progress | None = None) -> CandidatePool:
    """The seed's training setting: the sensor put straight at every pose (no robot, nothing masked for
    reachability), one viewpoint, 256 x 205 rays. Reachability is still reported."""
    engine = seed_setting_engine(config, workpiece, spec)
    return _build(engine, ReachabilityChecker(config, workpiece, spec), cand, False, progress)
