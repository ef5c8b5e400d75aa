"""Write what the cell's sensor measured: depth/colour PNGs, the point cloud as PLY, and the pose as JSON."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from vpdrake.util.atomic import atomic_path, write_json_atomic
from vpdrake.coverage.measurement import measured_points


def depth_png_mm(depth: np.ndarray) -> np.ndarray:
    """Depth (m) as 16-bit millimetres; 0 where nothing was measured (the usual depth-PNG convention)."""
    mm = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * 1000.0), 0.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def write_ply(path: Path, points: np.ndarray) -> None:
    """Write points (n, 3) as a binary PLY, atomically."""
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, dtype=float)))
    with atomic_path(path) as tmp:
        if not o3d.io.write_point_cloud(str(tmp), pcd, write_ascii=False):
            raise OSError(f"could not write {path}")


def write_measurement(cell, context, out: Path) -> list[Path]:
    """Render every camera of `cell` at `context` and write depth_i.png, color_i.png, measurement.ply, view.json."""
    out.mkdir(parents=True, exist_ok=True)
    depths = cell.depth_images(context)
    colors = cell.color_images(context)
    files: list[Path] = []
    for i, (depth, color) in enumerate(zip(depths, colors)):
        for name, image in ((f"depth_{i}.png", Image.fromarray(depth_png_mm(depth))),
                            (f"color_{i}.png", Image.fromarray(color))):
            with atomic_path(out / name) as tmp:
                image.save(tmp, format="PNG")
            files.append(out / name)
    points = measured_points(depths, [cell.X_WC(i) for i in range(cell.num_cameras)], cell.spec)
    write_ply(out / "measurement.ply", points)
    files.append(out / "measurement.ply")
    write_json_atomic(out / "view.json", {
        "workpiece": cell.workpiece.name,
        "mode": cell.mode,
        "camera_model": cell.camera_model,
        "X_WS": cell.X_WS().tolist(),
        "X_WC": [cell.X_WC(i).tolist() for i in range(cell.num_cameras)],
        "points": int(len(points)),
        "cell": cell.config.to_dict(),
    })
    files.append(out / "view.json")
    return files
