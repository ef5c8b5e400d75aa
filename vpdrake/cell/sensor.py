"""The 3D sensor description (intrinsics, range, stereo baseline, noise, housing, mount), read from a file."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import N35_DIR

DEFAULT_SENSOR_FILE = N35_DIR / "n35.yaml"

# tool0 (z out of the flange, DH frame 6) <- ee_link (x out of the flange, the ROS/seed convention).
# Columns are ee_link's axes in tool0: x_ee = z_tool0, y_ee = -x_tool0, z_ee = -y_tool0.
R_TOOL0_EELINK = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class SensorSpec:
    """A depth sensor: pinhole intrinsics (px), depth range (m), stereo baseline, noise and mount.

    The sensor frame S is the optical frame midway between the cameras: +z along the optical axis,
    +x right and +y down in the image (Drake's camera convention).
    """

    name: str
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    clipping_near: float
    clipping_far: float
    depth_min: float
    depth_max: float
    baseline: float
    sigma_ref: float
    z_ref: float
    max_incidence_deg: float
    housing_size: tuple[float, float, float]
    housing_center: tuple[float, float, float]
    bracket_width: float
    X_FS: np.ndarray  # 4x4 pose of the sensor frame S in the flange frame tool0 (F)
    source: str = ""

    def scaled(self, width: int) -> "SensorSpec":
        """The same sensor rendered at `width` px (height and intrinsics scaled, aspect kept)."""
        s = width / self.width
        height = max(1, int(round(self.height * s)))
        return _replace(self, width=width, height=height, fx=self.fx * s, fy=self.fy * s,
                        cx=(self.cx + 0.5) * s - 0.5, cy=(self.cy + 0.5) * s - 0.5)

    def camera_offsets(self, model: str) -> list[np.ndarray]:
        """Positions (m) of the cameras in the sensor frame: two for "stereo", one for "single"."""
        if model == "stereo":
            return [np.array([-self.baseline / 2, 0.0, 0.0]), np.array([self.baseline / 2, 0.0, 0.0])]
        if model == "single":
            return [np.zeros(3)]
        raise VpdrakeError(f"unknown camera model {model!r}; use 'stereo' or 'single'")

    def depth_sigma(self, z: np.ndarray) -> np.ndarray:
        """Standard deviation (m) of the measured depth at depth z (m)."""
        return self.sigma_ref * (np.asarray(z) / self.z_ref) ** 2

    def to_dict(self) -> dict[str, Any]:
        """A JSON-friendly copy of the description (for plan.json)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "X_FS"}
        d["X_FS"] = self.X_FS.tolist()
        d["housing_size"] = list(self.housing_size)
        d["housing_center"] = list(self.housing_center)
        return d


def _replace(spec: SensorSpec, **changes: Any) -> SensorSpec:
    from dataclasses import replace

    return replace(spec, **changes)


def _frame_from_axes(z_axis: Any, x_axis: Any) -> np.ndarray:
    """Rotation whose z column is z_axis and whose x column is x_axis made orthogonal to it."""
    z = np.asarray(z_axis, dtype=float)
    x = np.asarray(x_axis, dtype=float)
    z = z / np.linalg.norm(z)
    x = x - z * (x @ z)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("mount x_axis is parallel to z_axis")
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def load_sensor_spec(path: str | Path | None = None) -> SensorSpec:
    """Read a sensor description file (YAML); None reads the bundled Ensenso N35."""
    path = Path(path) if path is not None else DEFAULT_SENSOR_FILE
    if not path.is_file():
        raise VpdrakeError(f"sensor file {path} not found; pass --sensor with an existing YAML file")
    try:
        raw = yaml.safe_load(path.read_text())
        cam, mount = raw["camera"], raw["mount"]
        R_PS = _frame_from_axes(mount["z_axis"], mount["x_axis"])
        p_PS = np.asarray(mount["position_m"], dtype=float)
        parent = mount.get("parent", "tool0")
        if parent == "ee_link":
            R_FS, p_FS = R_TOOL0_EELINK @ R_PS, R_TOOL0_EELINK @ p_PS
        elif parent == "tool0":
            R_FS, p_FS = R_PS, p_PS
        else:
            raise ValueError(f"mount parent {parent!r} is neither 'tool0' nor 'ee_link'")
        X_FS = np.eye(4)
        X_FS[:3, :3], X_FS[:3, 3] = R_FS, p_FS
        housing = raw["housing"]
        spec = SensorSpec(
            name=str(raw["name"]),
            width=int(cam["width"]), height=int(cam["height"]),
            fx=float(cam["fx"]), fy=float(cam["fy"]), cx=float(cam["cx"]), cy=float(cam["cy"]),
            clipping_near=float(cam.get("clipping_near_m", 0.05)),
            clipping_far=float(cam.get("clipping_far_m", 2.0)),
            depth_min=float(raw["depth_range_m"][0]), depth_max=float(raw["depth_range_m"][1]),
            baseline=float(raw.get("stereo", {}).get("baseline_m", 0.0)),
            sigma_ref=float(raw["noise"]["sigma_ref_m"]), z_ref=float(raw["noise"]["z_ref_m"]),
            max_incidence_deg=float(raw["max_incidence_deg"]),
            housing_size=tuple(float(v) for v in housing["size_m"]),  # type: ignore[arg-type]
            housing_center=tuple(float(v) for v in housing["center_m"]),  # type: ignore[arg-type]
            bracket_width=float(housing.get("bracket_width_m", 0.04)),
            X_FS=X_FS,
            source=str(path),
        )
    except (KeyError, TypeError, ValueError, IndexError, yaml.YAMLError) as e:
        detail = " ".join(str(e).split())
        raise VpdrakeError(f"sensor file {path} is malformed ({type(e).__name__}: {detail}); "
                           f"compare it with {DEFAULT_SENSOR_FILE}") from None
    if not (0 < spec.depth_min < spec.depth_max) or spec.width <= 0 or spec.height <= 0:
        raise VpdrakeError(f"sensor file {path}: need 0 < depth_min < depth_max and a positive image size")
    return spec
