"""The bundled arms (models/NAME/robot.yaml) and the one loader every command uses: `load_robot(name)`.

A robot folder holds `robot.yaml` (kinematics, limits, home, reach, controller) and the URDF it names;
docs/robots.md says how to add one.
"""

from __future__ import annotations

import difflib
import math
from functools import lru_cache
from pathlib import Path
from typing import Any

import yaml

from vpdrake.robot.cell_arm import UrdfArm, arm_model
from vpdrake.robot.model import RobotModel
from vpdrake.robot.opw import OPWKinematics
from vpdrake.robot.ur_kinematics import URParams
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.folders import MODELS_DIR

DEFAULT_ROBOT = "ur10e"
_UR_ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)


def robot_names() -> list[str]:
    """Names of the bundled robots (folders of models/ with a robot.yaml), sorted."""
    return sorted(p.parent.name for p in MODELS_DIR.glob("*/robot.yaml"))


def _numbers(raw: dict[str, Any], key: str, n: int, where: Path) -> tuple[float, ...]:
    """raw[key] as n finite floats; VpdrakeError naming the key otherwise."""
    v = raw.get(key)
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        out = ()
    if len(out) != n or not all(math.isfinite(x) for x in out):
        raise VpdrakeError(f"{where}: {key} must be a list of {n} finite numbers, got {v!r}; fix the robot file")
    return out


def _positive(raw: dict[str, Any], key: str, where: Path) -> float:
    """raw[key] as a positive finite float."""
    v = raw.get(key)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
        raise VpdrakeError(f"{where}: {key} must be a positive number, got {v!r}; fix the robot file")
    return float(v)


def robot_from_yaml(path: Path, require_urdf: bool = True) -> RobotModel:
    """Read one robot folder's robot.yaml (and check its URDF exists, unless it is about to be made) into a RobotModel."""
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as e:
        raise VpdrakeError(f"robot file {path} cannot be read ({e.__class__.__name__}); fix or remove it") from None
    names = tuple(str(x) for x in raw.get("joint_names") or ())
    n = len(names)
    if n != 6:
        raise VpdrakeError(f"{path}: joint_names must list the arm's 6 joints, got {n}; fix the robot file")
    lower = tuple(math.radians(x) for x in _numbers(raw, "lower_deg", n, path))
    upper = tuple(math.radians(x) for x in _numbers(raw, "upper_deg", n, path))
    if any(lo >= hi for lo, hi in zip(lower, upper)):
        raise VpdrakeError(f"{path}: every lower_deg must be below its upper_deg; fix the robot file")
    v_max = tuple(math.radians(x) for x in _numbers(raw, "speed_deg_s", n, path))
    a_max = _numbers(raw, "accel_rad_s2", n, path)
    if min(v_max) <= 0 or min(a_max) <= 0:
        raise VpdrakeError(f"{path}: speed_deg_s and accel_rad_s2 must be positive; fix the robot file")
    home = tuple(math.radians(x) for x in _numbers(raw, "home_deg", n, path))
    kin = raw.get("kinematics") or {}
    kinematics: URParams | OPWKinematics
    if kin.get("type") == "ur_dh":
        kinematics = URParams(d=_numbers(kin, "d", n, path), a=_numbers(kin, "a", n, path), alpha=_UR_ALPHA,
                              q_lower=lower, q_upper=upper, v_max=v_max)
        # UR DH: joint 2 sits d1 above the base; the links after it are at most |a2| + |a3| + d4 + d5 + d6 long.
        shoulder_B = (0.0, 0.0, kinematics.d[0])
        flange_reach_m = abs(kinematics.a[1]) + abs(kinematics.a[2]) + sum(abs(x) for x in kinematics.d[3:])
    elif kin.get("type") == "opw":
        kinematics = _opw(kin, lower, upper, path)
        # OPW: joint 2's axis runs through (a1, 0, c1) of link 1, which joint 1 carries round: the point at
        # home, and a bound that covers joint 1 turning it anywhere within its limits.
        shoulder_B = kinematics.shoulder_point(home[0])
        flange_reach_m = kinematics.flange_reach_bound(home[0])
    else:
        raise VpdrakeError(f"{path}: kinematics type {kin.get('type')!r} is unknown; use ur_dh or opw")
    urdf = path.parent / str(raw.get("urdf", ""))
    if require_urdf and not urdf.is_file():
        raise VpdrakeError(f"{path}: its URDF {urdf.name} is missing; regenerate it "
                           f"(python -m vpdrake.robot.make_urdf --robot {path.parent.name})")
    files: tuple[Path, ...] = (path, urdf)
    if kin.get("type") == "opw" and urdf.is_file():
        # A ROS-Industrial arm's URDF names its meshes: they define the arm too (collision, rays, cache keys).
        files += _urdf_meshes(urdf, path, require_urdf)
    links = raw.get("links") or {}
    model = RobotModel(
        name=str(raw.get("name", path.parent.name)), label=str(raw.get("label", raw.get("name", path.parent.name))),
        maker=str(raw.get("maker", "")),
        controller=str(raw.get("controller", "urscript")), urdf_path=urdf, kinematics=kinematics,
        joint_names=names, q_lower=lower, q_upper=upper, v_max=v_max, a_max=a_max, q_home=home,
        reach_m=_positive(raw, "reach_m", path), payload_kg=_positive(raw, "payload_kg", path),
        shoulder_B=shoulder_B, flange_reach_m=flange_reach_m,
        base_link=str(links.get("base", "base_link")), flange_link=str(links.get("flange", "tool0")),
        wrist_link=str(links.get("wrist", "wrist_3_link")), source=" ".join(str(raw.get("source", "")).split()),
        files=files)
    if not model.within_limits(model.home):
        raise VpdrakeError(f"{path}: home_deg lies outside the joint limits; fix the robot file")
    return model


def _urdf_meshes(urdf: Path, where: Path, require: bool) -> tuple[Path, ...]:
    """The mesh files the URDF's <mesh filename> name (relative to it), sorted; VpdrakeError for one missing
    (with `require`) or for a package:// or absolute name, which the bundled arms never use."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise VpdrakeError(f"{where}: its URDF {urdf.name} cannot be read ({e.__class__.__name__}); fix it") from None
    out = set()
    for mesh in root.iter("mesh"):
        name = str(mesh.get("filename", ""))
        if "://" in name or Path(name).is_absolute():
            raise VpdrakeError(f"{where}: {urdf.name} names mesh {name!r}; bundled URDFs name meshes relative to "
                               "themselves (meshes/...)")
        mesh_path = urdf.parent / name
        if require and not mesh_path.is_file():
            raise VpdrakeError(f"{where}: mesh {name} that {urdf.name} names is missing; restore the robot folder")
        out.add(mesh_path)
    return tuple(sorted(out))


_OPW_LENGTHS = ("a1", "a2", "b", "c1", "c2", "c3", "c4")


def _opw(kin: dict[str, Any], lower: tuple[float, ...], upper: tuple[float, ...], where: Path) -> OPWKinematics:
    """The `kinematics: {type: opw, ...}` section (lengths m, offsets rad, sign corrections +-1) as OPWKinematics."""
    lengths = {}
    for key in _OPW_LENGTHS:
        v = kin.get(key)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise VpdrakeError(f"{where}: kinematics {key} must be a finite number (m), got {v!r}; fix the robot file")
        lengths[key] = float(v)
    offsets = _numbers(kin, "offsets", 6, where)
    signs = _numbers(kin, "sign_corrections", 6, where)
    if any(s not in (1.0, -1.0) for s in signs):
        raise VpdrakeError(f"{where}: kinematics sign_corrections must each be 1 or -1, got {signs}; "
                           "fix the robot file")
    try:
        return OPWKinematics(**lengths, offsets=offsets, sign_corrections=tuple(int(s) for s in signs),
                             q_lower=lower, q_upper=upper)
    except ValueError as e:
        raise VpdrakeError(f"{where}: {e}; fix the robot file") from None


@lru_cache(maxsize=None)
def _bundled(name: str) -> RobotModel:
    return robot_from_yaml(MODELS_DIR / name / "robot.yaml")


@lru_cache(maxsize=None)
def _urdf_arm(path: str, mtime_ns: int, size: int) -> RobotModel:
    from vpdrake.robot.urdf_arm import arm_from_urdf

    return arm_from_urdf(path)


def _names_urdf(name: str | Path, known: list[str]) -> bool:
    """`name` is a URDF file's path rather than a bundled robot's name: a Path, a name ending in .urdf, or
    (not being a bundled name) an existing file."""
    if isinstance(name, Path):
        return True
    text = name.strip()
    return text.lower().endswith(".urdf") or (text.lower() not in known and Path(text).expanduser().is_file())


def load_robot(name: str | Path | UrdfArm | RobotModel | None = None) -> RobotModel:
    """The robot named `name` (a bundled name, case-insensitive; None: the default UR10e), or `name` itself.

    `name` may also be the path of any 6-axis arm's URDF (a name ending in .urdf, or an existing file):
    robot/urdf_arm.py reads it (its rules there); the model's `name` is then the file's absolute path, so
    loading that again (every process of a plan does) finds the same arm, re-read when the file changes.
    A `UrdfArm` (a cell file's `robot: {urdf: FILE, ...}`) is that URDF with the mapping's figures (cell_arm.py).
    """
    if isinstance(name, RobotModel):
        return name
    if isinstance(name, UrdfArm):
        return arm_model(name)
    known = robot_names()
    if name is not None and _names_urdf(name, known):
        from vpdrake.robot.urdf_arm import read_urdf_chain

        path = Path(str(name).strip()).expanduser()
        if not path.is_file():
            read_urdf_chain(path)  # raises the one-line "not found"
        stat = path.resolve().stat()
        return _urdf_arm(str(path.resolve()), stat.st_mtime_ns, stat.st_size)
    key = (name or DEFAULT_ROBOT).strip().lower()
    if key not in known:
        close = difflib.get_close_matches(key, known, n=3, cutoff=0.5)
        hint = f"did you mean {' or '.join(repr(c) for c in close)}? " if close else ""
        raise VpdrakeError(f"unknown robot {name!r}: {hint}bundled robots are {', '.join(known)} (vpdrake robots), "
                           "or pass a 6-axis arm's URDF file")
    return _bundled(key)
