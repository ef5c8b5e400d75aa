"""Measuring a pose in the Drake cell: render the occlusion images, then test every sample."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.samples import DEFAULT_SPACING_M, SurfaceSamples, sample_surface
from vpdrake.coverage.visibility import camera_poses, measured_mask
from vpdrake.mesh.workpieces import Workpiece
from vpdrake.cell.sensor import SensorSpec

# Chosen by measurement (tests/test_coverage_resolution.py, README): at 320 px wide the occlusion
# image changes coverage by far less than 0.5 % against the full 1280 px, and renders ~15x faster.
DEFAULT_OCCLUSION_WIDTH = 320


class CoverageEngine:
    """What the N35 measures from a pose, for one cell and workpiece.

    Poses are sensor optical frames in the world (4x4, +z along the optical axis). With joint
    positions the robot is rendered too (it may occlude); without, the sensor alone.
    """

    def __init__(self, config: CellConfig, workpiece: Workpiece, spec: SensorSpec, *,
                 samples: SurfaceSamples | None = None, spacing: float = DEFAULT_SPACING_M,
                 occlusion_width: int = DEFAULT_OCCLUSION_WIDTH, camera_model: str | None = None) -> None:
        self.config = config
        self.workpiece = workpiece
        self.spec = spec
        self.camera_model = camera_model or config.camera_model
        self.samples = samples if samples is not None else sample_surface(
            workpiece.mesh_in_world(), spacing=spacing, table_z=config.table.top_z)
        occ = spec.scaled(occlusion_width) if occlusion_width != spec.width else spec
        # A wide depth range: the occlusion image must show occluders closer than the sensor's range too.
        self.occlusion_spec = replace(occ, depth_min=occ.clipping_near * 1.05, depth_max=occ.clipping_far * 0.95)
        self._cells: dict[str, tuple] = {}
        self._rays = None

    def _cell(self, mode: str):
        """The occlusion cell for a mode ("robot" / "sensor"), built once."""
        if mode not in self._cells:
            from vpdrake.cell.diagram import Cell

            cell = Cell(self.config, self.workpiece, self.occlusion_spec, mode=mode, camera_model=self.camera_model,
                        noise=False, depth_range=(self.occlusion_spec.depth_min, self.occlusion_spec.depth_max))
            self._cells[mode] = (cell, cell.new_context())
        return self._cells[mode]

    def camera_offsets(self) -> list[np.ndarray]:
        """Camera positions in the sensor frame for this engine's camera model."""
        return self.spec.camera_offsets(self.camera_model)

    def occlusion_images(self, X_WS: np.ndarray, q: np.ndarray | None = None) -> tuple[list[np.ndarray], np.ndarray]:
        """Rendered occlusion depth images per camera and the sensor pose they were taken from."""
        cell, context = self._cell("robot" if q is not None else "sensor")
        if q is not None:
            cell.set_joints(context, q)
            X_WS = cell.X_WS()
        else:
            cell.set_sensor_pose(context, X_WS)
        return cell.depth_images(context), X_WS

    def measure(self, X_WS: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """Mask (n,) of the samples measured from sensor pose X_WS (robot at q, or the sensor alone)."""
        depths, X_WS = self.occlusion_images(np.asarray(X_WS, dtype=float), q)
        X_WCs = camera_poses(X_WS, self.camera_offsets())
        return measured_mask(self.samples, X_WCs, depths, self.spec, self.occlusion_spec)

    def ray_measurer(self):
        """The ray-casting measurer of this engine's samples and sensor (vpdrake.coverage.raycast), built once."""
        if self._rays is None:
            from vpdrake.coverage.raycast import RayMeasurer

            self._rays = RayMeasurer(self.config, self.workpiece, self.samples, self.spec, self.occlusion_spec,
                                     self.camera_offsets())
        return self._rays

    def measure_rays(self, X_WS: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """Like `measure`, occlusion by rays from each camera to each sample instead of rendered images."""
        cols = self.ray_measurer().measure_many(np.asarray(X_WS, dtype=float)[None],
                                                None if q is None else np.asarray(q, dtype=float)[None])
        mask = np.zeros(len(self.samples), dtype=bool)
        mask[cols[0]] = True
        return mask

    def measure_without_occlusion(self, X_WS: np.ndarray) -> np.ndarray:
        """Mask (n,) from frustum, range and incidence alone: an upper bound, and a cheap pre-filter."""
        X_WCs = camera_poses(np.asarray(X_WS, dtype=float), self.camera_offsets())
        return measured_mask(self.samples, X_WCs, None, self.spec)
