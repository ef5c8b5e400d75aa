"""Scoring a given pose list: per-pose gain and cumulative coverage, with reachability beside it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.metrics import AreaBasis
from vpdrake.coverage.seed_voxel import SeedVoxelCoverage, SurfaceDistance

SEED_RAYCAST_WIDTH = 256  # the seed simulated the N35 with 256 x 205 rays


@dataclass
class PoseScore:
    index: int
    reachable: bool
    reason: str
    gain: float                 # newly covered inspectable area / inspectable area
    gain_m2: float
    coverage: dict[str, float]  # cumulative, all normalisations


@dataclass
class ScoreResult:
    poses: list[PoseScore]
    coverage: dict[str, float]
    areas: dict[str, float]
    covered: np.ndarray = field(repr=False)

    def to_json(self) -> dict:
        """The `vpdrake score --json` document."""
        return {
            "poses": [{"index": p.index, "reachable": p.reachable, "reason": p.reason, "gain": p.gain,
                       "gain_m2": p.gain_m2, "coverage": p.coverage} for p in self.poses],
            "coverage": self.coverage,
            "reachable_area_m2": self.areas["reachable"], "measurable_area_m2": self.areas["measurable"],
            "inspectable_area_m2": self.areas["inspectable"], "area_m2": self.areas["total_area"],
        }


def seed_voxel_coverage(engine: CoverageEngine, poses: np.ndarray, seed: int = 0,
                        progress: Callable[[int, int], None] | None = None) -> float:
    """The seed's measure of a pose list: noisy 256-px clouds, points on the part, MLS, 2 mm voxels, over the mesh area."""
    from vpdrake.coverage.measurement import measured_points
    from vpdrake.cell.diagram import Cell

    spec = engine.spec.scaled(SEED_RAYCAST_WIDTH)
    cell = Cell(engine.config, engine.workpiece, spec, mode="sensor", camera_model=engine.camera_model, noise=True)
    context = cell.new_context()
    mesh_W = engine.workpiece.mesh_in_world()
    voxels = SeedVoxelCoverage(surface=SurfaceDistance(mesh_W.vertices, mesh_W.faces))
    for k, X in enumerate(poses):
        cell.set_sensor_pose(context, X)
        cell.set_noise_seed(context, seed + k)
        pts = measured_points(cell.depth_images(context), [cell.X_WC(i) for i in range(cell.num_cameras)], spec)
        voxels.add(pts)
        if progress:
            progress(k + 1, len(poses))
    return voxels.area / engine.samples.total_area


def score_poses(engine: CoverageEngine, basis: AreaBasis, poses: np.ndarray, reaches: list,
                progress: Callable[[str, int, int], None] | None = None) -> ScoreResult:
    """Measure each pose with the sensor alone, in order, accumulating coverage; progress(stage, done, total)."""
    samples = engine.samples
    covered = np.zeros(len(samples), dtype=bool)
    insp_area = samples.inspectable_area
    out = []
    for i, (X, r) in enumerate(zip(poses, reaches)):
        m = engine.measure(X)
        new = m & ~covered & samples.inspectable
        covered |= m
        gain_m2 = float(samples.areas[new].sum())
        out.append(PoseScore(i, r.reachable, r.reason, gain_m2 / insp_area if insp_area else 0.0, gain_m2,
                             basis.coverage(covered)))
        if progress:
            progress("score", i + 1, len(poses))
    cov = basis.coverage(covered)
    voxel_progress = (lambda d, n: progress("seed voxel", d, n)) if progress else None
    cov["seed_voxel"] = seed_voxel_coverage(engine, poses, progress=voxel_progress) if len(poses) else 0.0
    return ScoreResult(out, cov, basis.areas_m2(), covered)
