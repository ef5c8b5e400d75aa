"""What a plan and its verification share once the cell is prepared: the pool of reachable views and its matrix."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.metrics import AreaBasis
from vpdrake.views.candidates import CandidateSet
from vpdrake.views.reachability import Reach, ReachabilityChecker

Progress = Callable[[str, int, int], None]


@dataclass(frozen=True)
class Prepared:
    """Everything a plan and its verification share: engine, checker, area basis, the reachable pool."""

    engine: CoverageEngine
    checker: ReachabilityChecker
    basis: AreaBasis
    candidates: CandidateSet
    candidate_reasons: dict[str, int]
    pool_index: np.ndarray          # candidate indices that are reachable
    pool_reach: list[Reach]
    pool_matrix: object             # csc (samples x pool views), robot rendered
    timings: dict[str, float] = field(default_factory=dict)
    pool_pending: tuple = ()        # per pool view, IK branches the roll search left unchecked (may be empty)
    occlusion: str = "rays"         # how the matrix decided occlusion (vpdrake.coverage.matrix.METHODS)
    neighbours: int = 0             # candidates added around a plan's views (planning.refinement), the last ones
