"""Coverage-engine figures: one view at full resolution, a cached update, the seed's voxel method side by side.

Run: `python -m vpdrake.bench.coverage [--repeats N]`. Prints a table and the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from dataclasses import replace

import numpy as np

from vpdrake.cell.config import CellConfig
from vpdrake.coverage.engine import CoverageEngine
from vpdrake.coverage.seed_voxel import SeedVoxelCoverage
from vpdrake.coverage.measurement import measured_points
from vpdrake.mesh.workpieces import load_workpiece
from vpdrake.views.reachability import default_view_of_part
from vpdrake.cell.sensor import load_sensor_spec
from vpdrake.cell.diagram import Cell


def machine() -> str:
    """A one-line description of this machine."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def _median_seconds(fn, repeats: int) -> float:
    fn()  # warm-up (first render allocates the VTK pipeline)
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def run(repeats: int = 10) -> dict:
    """Measure the coverage-engine figures on the default part; returns them as a dict."""
    wp = load_workpiece(None)
    spec = load_sensor_spec()
    config = CellConfig(noise=False)
    X = default_view_of_part(wp, spec)
    X[:3, 3] += [0.0, 0.0, -0.15]  # the base plate in range too
    out: dict = {"machine": machine(), "workpiece": wp.name}
    for camera in ("single", "stereo"):
        engine = CoverageEngine(config, wp, spec, occlusion_width=spec.width, camera_model=camera)
        out[f"view_full_res_{camera}_ms"] = 1e3 * _median_seconds(lambda: engine.measure(X), repeats)
    engine = CoverageEngine(config, wp, spec)
    out["view_default_res_stereo_ms"] = 1e3 * _median_seconds(lambda: engine.measure(X), repeats)
    out["samples"] = len(engine.samples)
    # A coverage update from a cached visibility column (bitset of the samples a view measures).
    import scipy.sparse as sp

    from vpdrake.rl.envs.packed_coverage import PackedCoverage

    col = np.flatnonzero(engine.measure(X))
    matrix = sp.csc_matrix((np.ones(len(col), bool), (col, np.zeros(len(col), int))), shape=(len(engine.samples), 1))
    packed = PackedCoverage(matrix, float(engine.samples.areas[0]), engine.samples.inspectable)
    n = 5000
    t = time.perf_counter()
    for _ in range(n):
        packed.reset()
        packed.add(0)
    out["cached_update_us"] = 1e6 * (time.perf_counter() - t) / n
    # The seed's method on the same (noisy, 256 px) depth images vs ours on the same images.
    seed_spec = spec.scaled(256)
    cell = Cell(replace(config, noise=True), wp, seed_spec, mode="sensor")
    context = cell.new_context()
    cell.set_sensor_pose(context, X)
    depths = cell.depth_images(context)
    X_WCs = [cell.X_WC(i) for i in range(cell.num_cameras)]
    from vpdrake.coverage.visibility import measured_mask

    ours = _median_seconds(lambda: measured_mask(engine.samples, X_WCs, depths, spec, seed_spec), repeats)
    seed = _median_seconds(lambda: SeedVoxelCoverage().add(measured_points(depths, X_WCs, seed_spec)), max(3, repeats // 3))
    out["seed_voxel_update_ms"] = 1e3 * seed
    out["our_update_same_images_ms"] = 1e3 * ours
    out["coverage_update_speedup_vs_seed_method"] = seed / ours
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=10)
    parser.add_argument("--json", default=None)
    args = parser.parse_args()
    res = run(args.repeats)
    for k, v in res.items():
        print(f"{k:<40} {v:.3f}" if isinstance(v, float) else f"{k:<40} {v}")
    if args.json:
        from vpdrake.util.atomic import write_json_atomic

        write_json_atomic(args.json, res)


if __name__ == "__main__":
    main()
