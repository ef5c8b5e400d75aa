"""The measured choices: occlusion-image resolution and sample density change coverage by < 0.5 %."""

from __future__ import annotations

import numpy as np
import pytest

from vpdrake.views.candidates import SurfaceCandidateParams, surface_views
from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import DEFAULT_OCCLUSION_WIDTH, CoverageEngine
from vpdrake.coverage.samples import DEFAULT_SPACING_M
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.cell.sensor import load_sensor_spec


def _views(engine, n=10):
    c = surface_views(engine.samples, (engine.spec.depth_min, engine.spec.depth_max),
                      SurfaceCandidateParams(anchor_spacing=0.08))
    return c.poses[np.random.default_rng(0).choice(len(c), size=n, replace=False)]


def _coverage(engine, poses):
    s = engine.samples
    covered = np.zeros(len(s), dtype=bool)
    for X in poses:
        covered |= engine.measure(X)
    return s.areas[covered & s.inspectable].sum() / s.inspectable_area


@pytest.mark.parametrize("name", ["bracket", "ribbed_housing"])
def test_occlusion_resolution_and_sample_density(name):
    wp = load_workpiece(name)
    spec = load_sensor_spec()
    base = CoverageEngine(CellConfig(noise=False), wp, spec)
    poses = _views(base)
    c_default = _coverage(base, poses)
    full = CoverageEngine(CellConfig(noise=False), wp, spec, samples=base.samples, occlusion_width=spec.width)
    assert base.occlusion_spec.width == DEFAULT_OCCLUSION_WIDTH
    assert abs(_coverage(full, poses) - c_default) < 0.005
    dense = CoverageEngine(CellConfig(noise=False), wp, spec, spacing=DEFAULT_SPACING_M / np.sqrt(2))
    assert len(dense.samples) == pytest.approx(2 * len(base.samples), rel=0.01)
    assert abs(_coverage(dense, poses) - c_default) < 0.005
    assert c_default > 0.2
