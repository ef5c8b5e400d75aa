"""The cell as data: robot base, table, workpiece and sensor, loadable from YAML (defaults = the seed's cell)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Annotated, Any, Literal, get_args

from vpdrake.cell.sensor import CameraModel, MountKeys, check_mount
from vpdrake.cell.turntable import TurntableConfig
from vpdrake.robot.catalog import DEFAULT_ROBOT, load_robot
from vpdrake.robot.cell_arm import UrdfArm, arm_model, resolve
from vpdrake.robot.model import RobotModel
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.typed_yaml import Range, check_fields, from_data, one_line, read_yaml


# The cell file's schema is the annotations of these dataclasses (vpdrake.util.typed_yaml reads them); every
# value is checked where a dataclass is made, so no key escapes: one line names key, value and what is allowed.
_MAX_M = 100.0  # m: no cell dimension, position or height is larger
_Name = Annotated[str, one_line()]
_Coordinate = Annotated[float, Range(-_MAX_M, _MAX_M, unit="m")]
_Pose = Annotated[tuple[float, float, float, float, float, float], Range(-_MAX_M, _MAX_M)]  # m and rad
_Seconds = Annotated[float, Range(0.0, 60.0, unit="s")]
_PositiveSeconds = Annotated[float, Range(0.0, None, lo_open=True, unit="s")]
_DigitalIO = Annotated[int, Range(0, 7)]  # a standard digital output or input of the controller


@dataclass(frozen=True)
class TableConfig:
    """A box table; its top face is the plane the robot and the workpiece stand on."""

    center_xy: Annotated[tuple[float, float], Range(-_MAX_M, _MAX_M, unit="m")] = (1.1, -0.6)
    size_xy: Annotated[tuple[float, float], Range(0.0, _MAX_M, lo_open=True, unit="m")] = (2.4, 2.2)
    top_z: _Coordinate = 1.02
    thickness: Annotated[float, Range(0.0, 10.0, lo_open=True, unit="m")] = 0.05

    def __post_init__(self) -> None:
        check_fields(self, "cell", "table.")


@dataclass(frozen=True)
class MotionConfig:
    """How the controller runs the exported program (vpdrake.planning.movej reads it; the URScript writes it).

    `speed` is the leading joint's, so it must stay below the slowest joint's limit of the cell's arm
    whichever joint leads, and `accel` below the arm's acceleration limit (models/NAME/robot.yaml;
    `verify` checks both). The defaults suit every bundled UR arm (slowest joints 120 deg/s = 2.09
    rad/s, 5 rad/s^2); docs/robots.md has the figures. The N35 with its bracket is a small fraction
    of the arms' payloads, so the arm's own limits bind, not the load. `settle_s`:
    time for the arm's residual vibration to die out after a stop before the N35 exposes;
    `capture_s`: the trigger and exposure with the arm still (matching runs after the arm moves on).
    """

    speed: Annotated[float, Range(0.0, 20.0, lo_open=True, unit="rad/s")] = 2.0      # leading joint (movej v)
    accel: Annotated[float, Range(0.0, 200.0, lo_open=True, unit="rad/s^2")] = 4.0   # leading joint (movej a)
    settle_s: _Seconds = 0.3       # at every view before the capture
    capture_s: _Seconds = 0.1      # the arm stands still while the sensor exposes
    blend_m: Annotated[float, Range(0.0, 1.0, unit="m")] = 0.0   # movej blend radius r at via-points (0: stop)

    def __post_init__(self) -> None:
        check_fields(self, "cell", "motion.")


Handshake = Literal["digital_out", "none"]
CAPTURE_HANDSHAKES: tuple[str, ...] = get_args(Handshake)


@dataclass(frozen=True)
class CaptureConfig:
    """How the exported program triggers the N35 at each view (vpdrake.controllers.urscript.writer writes it).

    "digital_out": pulse standard digital output `trigger_output` for `pulse_s`, then wait up to
    `timeout_s` for standard digital input `ack_input` (the sensor PC's "captured" line); no
    acknowledgement stops the program with an error popup. Before the pulse the input must be low,
    so a stuck line is caught rather than taken for an acknowledgement. "none": simulation (URSim,
    no sensor wired): the program waits the cell's motion.capture_s instead.
    """

    handshake: Handshake = "digital_out"
    trigger_output: _DigitalIO = 0   # standard digital output 0-7
    ack_input: _DigitalIO = 0        # standard digital input 0-7
    pulse_s: _PositiveSeconds = 0.05  # trigger pulse length (the N35's hardware trigger needs >= 1 ms)
    timeout_s: _PositiveSeconds = 5.0  # longest wait for the acknowledgement before the program stops

    def __post_init__(self) -> None:
        check_fields(self, "cell", "capture.")


@dataclass(frozen=True)
class CellConfig:
    """Everything that defines a cell; the seed's setup is the default.

    `robot` is a bundled arm's name (`vpdrake robots`), a URDF's path or a `{urdf: FILE, ...}` mapping
    (vpdrake.robot.cell_arm; FILE relative to the cell file); `sensor_mount` (the sensor file's `mount:` keys)
    puts the sensor on the flange instead of the sensor file's mount; `workpiece` is a bundled name or a mesh
    file (None: the default part); `workpiece_pose` is (x, y, z, roll, pitch, yaw) of the part frame in the
    world (None: the part's default pose).
    """

    robot: _Name | UrdfArm = DEFAULT_ROBOT
    controller: _Name | None = None  # the program's controller (vpdrake.controllers); None: the arm's maker's
    robot_base_xyzrpy: _Pose = (0.5, -0.6, 1.02, 0.0, 0.0, 0.0)
    table: TableConfig = field(default_factory=TableConfig)
    workpiece: _Name | None = None
    workpiece_units: Literal["m", "mm"] = "m"
    workpiece_pose: _Pose | None = None
    sensor_file: _Name | None = None
    sensor_mount: MountKeys | None = None  # the flange-to-sensor transform; None: the sensor file's mount
    camera_model: CameraModel = "stereo"  # "stereo" (both N35 cameras must see a point) or "single"
    noise: bool = True
    noise_seed: Annotated[int, Range(0, 2**32 - 1)] = 0
    collision_margin_m: Annotated[float, Range(0.0, 0.5, unit="m")] = 0.01
    # An operator's re-fixture between two setups of a multi-setup plan.
    setup_change_s: Annotated[float, Range(0.0, 86400.0, unit="s")] = 30.0
    motion: MotionConfig = field(default_factory=MotionConfig)
    capture: CaptureConfig = field(default_factory=CaptureConfig)
    # A rotary table the part sits on (vpdrake/cell/turntable.py; used by `vpdrake plan --turntable`).
    turntable: TurntableConfig | None = None

    def __post_init__(self) -> None:
        check_fields(self, "cell")
        if self.turntable is not None:
            self.turntable.check_in(self)
        x, y = self.robot_base_xyzrpy[:2]
        (cx, cy), (sx, sy) = self.table.center_xy, self.table.size_xy
        if abs(x - cx) > sx / 2 or abs(y - cy) > sy / 2:
            raise VpdrakeError(f"cell robot_base_xyzrpy puts the robot base at x {x:g}, y {y:g}, off the table "
                               f"(x {cx - sx / 2:g} to {cx + sx / 2:g}, y {cy - sy / 2:g} to {cy + sy / 2:g} m); "
                               "move the base or the table")

    def to_dict(self) -> dict[str, Any]:
        """Plain-data copy, for saving next to every output (no turntable or sensor_mount key in a cell without one)."""
        d = asdict(self)
        for key in ("turntable", "sensor_mount"):   # a cell without one writes what it wrote before there was one
            if d[key] is None:
                del d[key]
        return d

    def robot_model(self) -> RobotModel:
        """The arm this cell holds (loaded once per process)."""
        return load_robot(self.robot)


def cell_config_from_dict(raw: Any, where: str = "cell", folder: Path | None = None) -> CellConfig:
    """Build a CellConfig from plain data (a cell file, plan.json's "cell"), every key checked, one line if not.

    `folder`: what a `robot: {urdf: FILE}` is relative to (the cell file's folder; None: the working directory)."""
    config = from_data(raw, CellConfig, where)
    if isinstance(config.robot, UrdfArm):   # every key checked against the URDF now, not when planning
        arm = resolve(config.robot, folder)
        arm_model(arm, where)
        config = replace(config, robot=arm)
    elif isinstance(raw, dict) and "robot" in raw:   # a bundled arm's name or alias, as the catalogue spells it
        config = replace(config, robot=load_robot(config.robot).name)
    if config.sensor_mount is not None:
        check_mount(config.sensor_mount, where, "sensor_mount.")
    if config.controller is not None:
        from vpdrake.controllers import controller_names

        if config.controller not in controller_names():
            raise VpdrakeError(f"{where}: controller {config.controller!r} is unknown; use one of {controller_names()}")
    return config


def load_cell_config(path: str | Path) -> CellConfig:
    """Read a cell description YAML file (keys as in CellConfig)."""
    where = f"cell file {path}"
    return cell_config_from_dict(read_yaml(path, where), where, Path(path).resolve().parent)
