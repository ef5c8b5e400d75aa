"""The 3D sensor description (intrinsics, range, stereo baseline, noise, housing, mount), read from a file.

The file is checked whole before anything uses it (check_sensor_file): every key against its type and
physical range (the SensorFile schema, read by vpdrake.util.typed_yaml) and the bounds keys put on each
other; an unknown, repeated or missing key, a value out of range or NaN is one line of VpdrakeError
naming the key, its value and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

import numpy as np

from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import N35_DIR
from vpdrake.util.typed_yaml import Must, Range, from_data, one_line, read_yaml, refusal, schema_keys, show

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
        raise VpdrakeError(f"unknown camera model {model!r}; use one of {', '.join(CAMERA_MODELS)}")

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


# --- the sensor file's schema: its keys, their types and physical ranges (vpdrake.util.typed_yaml) --

CameraModel = Literal["stereo", "single"]  # what camera_offsets (and a cell's camera_model) may name
CAMERA_MODELS: tuple[str, ...] = get_args(CameraModel)
# Lengths on the sensor and its mount (m): a hand-held sensor on an arm of at most ~1.8 m reach.
_MAX_EXTENT_M = 2.0
# Depth and clipping distances (m).
_MAX_RANGE_M = 100.0
_Pixels = Annotated[int, Range(1, 100_000, unit="px")]
_Focal = Annotated[float, Range(0, 1e6, lo_open=True, unit="px")]
_Distance = Annotated[float, Range(0, _MAX_RANGE_M, lo_open=True, unit="m")]
_Extent = Annotated[float, Range(0, _MAX_EXTENT_M, lo_open=True, unit="m")]
_Offset = Annotated[tuple[float, float, float], Range(-_MAX_EXTENT_M, _MAX_EXTENT_M, unit="m")]
_Direction = Annotated[tuple[float, float, float], Must(lambda v: math.hypot(*v) >= 1e-9,
                                                          "a direction: 3 finite numbers, not all 0")]


@dataclass(frozen=True, kw_only=True)
class CameraKeys:
    """camera: the pinhole intrinsics (px) and the clipping distances (m)."""

    width: _Pixels
    height: _Pixels
    fx: _Focal
    fy: _Focal
    # The principal point lies inside the image; the bound by its size is checked with the others below.
    cx: Annotated[float, Range(-0.5, 100_000, unit="px", words="[-0.5, camera.width - 0.5] px")]
    cy: Annotated[float, Range(-0.5, 100_000, unit="px", words="[-0.5, camera.height - 0.5] px")]
    clipping_near_m: _Distance = 0.05
    clipping_far_m: _Distance = 2.0


@dataclass(frozen=True, kw_only=True)
class StereoKeys:
    """stereo: the distance between the two cameras (0: one camera)."""

    baseline_m: Annotated[float, Range(0, _MAX_EXTENT_M, unit="m")] = 0.0


@dataclass(frozen=True, kw_only=True)
class NoiseKeys:
    """noise: the depth noise's standard deviation sigma_ref_m at depth z_ref_m (it grows with depth squared)."""

    sigma_ref_m: Annotated[float, Range(0, 1.0, unit="m")]
    z_ref_m: _Distance


@dataclass(frozen=True, kw_only=True)
class HousingKeys:
    """housing: the sensor's box (size, centre in the sensor frame) and the width of its bracket."""

    size_m: Annotated[tuple[float, float, float], Range(0, _MAX_EXTENT_M, lo_open=True, unit="m")]
    center_m: _Offset
    bracket_width_m: _Extent = 0.04


@dataclass(frozen=True, kw_only=True)
class MountKeys:
    """mount: the sensor frame in the flange frame `parent` (position, optical axis z, image x)."""

    parent: Literal["tool0", "ee_link"] = "tool0"
    position_m: _Offset
    z_axis: _Direction
    x_axis: _Direction


@dataclass(frozen=True, kw_only=True)
class PayloadKeys:
    """payload: what the arm carries (vpdrake.robot.payload)."""

    # At most the largest rated payload of the bundled arms (30 kg); whether the cell's arm carries
    # sensor and bracket is the arm's check.
    sensor_mass_kg: Annotated[float, Range(0, 30.0, lo_open=True, unit="kg")]
    bracket_wall_m: Annotated[float, Range(0, 0.05, lo_open=True, unit="m")]
    # Osmium, the densest element, is 22,590 kg/m3.
    bracket_density_kg_m3: Annotated[float, Range(0, 25_000, lo_open=True, unit="kg/m3")]


@dataclass(frozen=True, kw_only=True)
class SensorFile:
    """Every key a sensor file may hold (models/ensenso_n35/n35.yaml shows them all)."""

    name: Annotated[str, one_line()]
    camera: CameraKeys
    depth_range_m: Annotated[tuple[float, float], Range(0, _MAX_RANGE_M, lo_open=True, unit="m")]  # [min, max]
    stereo: StereoKeys = field(default_factory=StereoKeys)
    noise: NoiseKeys
    max_incidence_deg: Annotated[float, Range(0, 90, lo_open=True, unit="deg")]
    housing: HousingKeys
    mount: MountKeys
    payload: PayloadKeys


SENSOR_KEYS: tuple[str, ...] = tuple(schema_keys(SensorFile))  # the dotted keys, in the file's order


def check_sensor_file(raw: Any, path: str | Path) -> SensorFile:
    """Every value of a parsed sensor file checked against its type and physical range, defaults filled in.

    Raises VpdrakeError naming the first key that is unknown, missing or out of range, its value and what
    is allowed, in one line.
    """
    where = f"sensor file {path}"
    v = from_data(raw, SensorFile, where)
    _check_together(v, where)
    return v


def _check_together(v: SensorFile, where: str) -> None:
    """The bounds one key puts on another (principal point in the image, ranges in order, axes apart, wall in
    bracket)."""
    cam = v.camera
    for c, size in (("cx", "width"), ("cy", "height")):
        hi = getattr(cam, size) - 0.5
        if getattr(cam, c) > hi:
            raise refusal(where, f"camera.{c}", f"in [-0.5, {hi:g}] px, the principal point inside the image "
                          f"(camera.{size} {getattr(cam, size)})", getattr(cam, c))
    near, far = cam.clipping_near_m, cam.clipping_far_m
    if not far > near:
        raise refusal(where, "camera.clipping_far_m", f"more than camera.clipping_near_m ({near:g} m)", far)
    lo, hi = v.depth_range_m
    if not near <= lo < hi <= far:
        raise refusal(where, "depth_range_m", f"[min, max] with camera.clipping_near_m ({near:g}) <= min < max <= "
                      f"camera.clipping_far_m ({far:g}) m", v.depth_range_m)
    check_mount(v.mount, where)
    width = v.housing.bracket_width_m
    if 2 * v.payload.bracket_wall_m > width:
        raise refusal(where, "payload.bracket_wall_m", f"in (0, {width / 2:g}] m, at most half of "
                      f"housing.bracket_width_m ({width:g} m)", v.payload.bracket_wall_m)


def check_mount(m: MountKeys, where: str, prefix: str = "mount.") -> None:
    """A mount's optical axis and image x apart (the rotation needs both); `prefix`: the keys' section."""
    z = np.asarray(m.z_axis) / np.linalg.norm(m.z_axis)
    x = np.asarray(m.x_axis) / np.linalg.norm(m.x_axis)
    if np.linalg.norm(np.cross(z, x)) < 1e-6:
        raise refusal(where, f"{prefix}x_axis", f"a direction not parallel to {prefix}z_axis {show(m.z_axis)}",
                      m.x_axis)


def mount_transform(m: MountKeys) -> np.ndarray:
    """X_FS (4x4): the sensor frame in the flange frame tool0 for a mount given in tool0 or ee_link."""
    R_PS = _frame_from_axes(m.z_axis, m.x_axis)
    p_PS = np.asarray(m.position_m, dtype=float)
    if m.parent == "ee_link":
        R_FS, p_FS = R_TOOL0_EELINK @ R_PS, R_TOOL0_EELINK @ p_PS
    else:
        R_FS, p_FS = R_PS, p_PS
    X_FS = np.eye(4)
    X_FS[:3, :3], X_FS[:3, 3] = R_FS, p_FS
    return X_FS


def load_sensor_spec(path: str | Path | None = None, mount: MountKeys | None = None) -> SensorSpec:
    """Read a sensor description file (YAML); None reads the bundled Ensenso N35.

    `mount` (the cell file's `sensor_mount`) replaces the file's own: the sensor is the file's, where it sits on
    the flange is the cell's. Every value is checked (check_sensor_file) before anything uses the sensor:
    VpdrakeError, one line.
    """
    path = Path(path) if path is not None else DEFAULT_SENSOR_FILE
    if not path.is_file():
        raise VpdrakeError(f"sensor file {path} not found; pass --sensor with an existing YAML file")
    v = check_sensor_file(read_yaml(path, f"sensor file {path}"), path)
    cam = v.camera
    X_FS = mount_transform(mount if mount is not None else v.mount)
    # Numbers as floats whatever the file's spelling (1 or 1.0), as the description has always held them.
    return SensorSpec(
        name=v.name, width=cam.width, height=cam.height,
        fx=float(cam.fx), fy=float(cam.fy), cx=float(cam.cx), cy=float(cam.cy),
        clipping_near=float(cam.clipping_near_m), clipping_far=float(cam.clipping_far_m),
        depth_min=float(v.depth_range_m[0]), depth_max=float(v.depth_range_m[1]),
        baseline=float(v.stereo.baseline_m),
        sigma_ref=float(v.noise.sigma_ref_m), z_ref=float(v.noise.z_ref_m),
        max_incidence_deg=float(v.max_incidence_deg),
        housing_size=tuple(float(x) for x in v.housing.size_m),  # type: ignore[arg-type]
        housing_center=tuple(float(x) for x in v.housing.center_m),  # type: ignore[arg-type]
        bracket_width=float(v.housing.bracket_width_m),
        X_FS=X_FS,
        source=str(path),
    )
