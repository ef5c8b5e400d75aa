"""`robot: {urdf: FILE, ...}` in a cell file: an arm's URDF plus what a URDF cannot say (controller, home, limits).

A URDF read alone (robot/urdf_arm.py) gives no controller, home at the zero configuration, an assumed
acceleration limit, no payload and a sampled reach; a bundled arm's robot.yaml gives all of them. The cell
file's mapping gives them for an arm that has no folder under models/: each key is checked (typed_yaml, then
against the URDF's own joints) in one line naming `robot.KEY`, before any work.

`urdf` is relative to the cell file's folder (`resolve`, which `load_cell_config` calls); the model keeps the
URDF's absolute path, so plan.json's cell, read back by `verify` in another folder, names the same file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from pathlib import Path
from typing import Annotated, Literal

from vpdrake.robot.model import RobotModel
from vpdrake.util.errors import VpdrakeError
from vpdrake.util.typed_yaml import Range, one_line, refusal, show

_Text = Annotated[str, one_line()]
# Degrees: a joint's range is at most a few turns (the bundled arms: +-360 deg).
_Degrees = Annotated[tuple[float, ...], Range(-3600.0, 3600.0, unit="deg")]
_Speeds = Annotated[tuple[float, ...], Range(0.0, 3600.0, lo_open=True, unit="deg/s")]
_Accel = Annotated[float, Range(0.0, 1000.0, lo_open=True, unit="rad/s^2")]
_Accels = Annotated[tuple[float, ...], Range(0.0, 1000.0, lo_open=True, unit="rad/s^2")]


@dataclass(frozen=True, kw_only=True)
class UrdfArm:
    """The cell file's `robot:` mapping: the URDF and the figures robot.yaml would give (None: the URDF's rule)."""

    urdf: _Text                                   # the arm's URDF, relative to the cell file
    controller: _Text | None = None               # the controller that runs its programs (vpdrake.controllers)
    label: _Text | None = None                    # as its maker writes it (default: the URDF's <robot name>)
    home_deg: _Degrees | None = None              # one per joint, inside the URDF's limits (default: zeros, clipped)
    speed_deg_s: _Speeds | None = None            # one per joint, at most the URDF's velocity (controller data)
    accel_rad_s2: _Accel | _Accels | None = None  # one for all joints or one per joint (default 5 rad/s^2)
    payload_kg: Annotated[float, Range(0.0, 2000.0, lo_open=True, unit="kg")] | None = None  # the datasheet's
    reach_m: Annotated[float, Range(0.0, 10.0, lo_open=True, unit="m")] | None = None      # the datasheet's
    kinematics: Literal["auto", "opw", "numeric"] = "auto"   # auto: closed-form OPW where it fits, else numeric


def resolve(arm: UrdfArm, folder: Path | None) -> UrdfArm:
    """`arm` with its urdf made absolute against `folder` (the cell file's; None: the working directory)."""
    path = Path(arm.urdf).expanduser()
    if not path.is_absolute():
        path = (folder or Path.cwd()) / path
    return replace(arm, urdf=str(path.resolve()))


def _per_joint(values: tuple[float, ...], n: int, key: str, where: str, words: str) -> tuple[float, ...]:
    if len(values) != n:
        raise refusal(where, f"robot.{key}", f"{n} numbers, one per joint of the URDF ({words})", values)
    return values


def arm_model(arm: UrdfArm, where: str = "cell") -> RobotModel:
    """The RobotModel of the URDF with the mapping's figures; VpdrakeError (one line, `where: robot.KEY ...`)."""
    path = Path(arm.urdf)
    if not path.is_absolute():
        arm = resolve(arm, None)
        path = Path(arm.urdf)
    stat = path.stat() if path.is_file() else None
    return _arm_model(arm, where, stat.st_mtime_ns if stat else 0, stat.st_size if stat else 0)


@lru_cache(maxsize=None)
def _arm_model(arm: UrdfArm, where: str, mtime_ns: int, size: int) -> RobotModel:
    if not Path(arm.urdf).is_file():
        raise VpdrakeError(f"{where}: robot.urdf {arm.urdf} not found; name the arm's URDF relative to the cell file")
    base = _load(arm.urdf, mtime_ns, size, arm.kinematics)
    n = base.dof
    changes: dict = {}
    if arm.controller is not None:
        from vpdrake.controllers import controller_names

        if arm.controller not in controller_names():
            raise refusal(where, "robot.controller", f"one of {', '.join(controller_names())}", arm.controller)
        changes["controller"] = arm.controller
    if arm.label is not None:
        changes["label"] = arm.label
    if arm.home_deg is not None:
        home = tuple(math.radians(x) for x in _per_joint(arm.home_deg, n, "home_deg", where, "deg"))
        bad = next((i for i, (q, lo, hi) in enumerate(zip(home, base.q_lower, base.q_upper)) if not lo <= q <= hi),
                   None)
        if bad is not None:
            raise refusal(where, "robot.home_deg", f"inside the URDF's joint limits (joint {base.joint_names[bad]}: "
                          f"{math.degrees(base.q_lower[bad]):g} to {math.degrees(base.q_upper[bad]):g} deg)",
                          arm.home_deg)
        changes["q_home"] = home
    if arm.speed_deg_s is not None:
        speed = tuple(math.radians(x) for x in _per_joint(arm.speed_deg_s, n, "speed_deg_s", where, "deg/s"))
        bad = next((i for i, (v, top) in enumerate(zip(speed, base.v_max)) if v > top * (1 + 1e-12)), None)
        if bad is not None:
            limits = show(tuple(round(math.degrees(v), 3) for v in base.v_max))
            raise refusal(where, "robot.speed_deg_s", f"at most the URDF's velocity limits {limits} deg/s (joint "
                          f"{base.joint_names[bad]} is faster)", arm.speed_deg_s)
        changes["v_max"] = speed
    if arm.accel_rad_s2 is not None:
        a = arm.accel_rad_s2
        changes["a_max"] = (float(a),) * n if isinstance(a, (int, float)) else \
            tuple(float(x) for x in _per_joint(a, n, "accel_rad_s2", where, "rad/s^2"))
    if arm.payload_kg is not None:
        changes["payload_kg"] = float(arm.payload_kg)
    if arm.reach_m is not None:
        changes["reach_m"] = float(arm.reach_m)
    if not changes:
        return base
    given = ", ".join(k for k in ("controller", "label", "home_deg", "speed_deg_s", "accel_rad_s2", "payload_kg",
                                  "reach_m") if getattr(arm, k) is not None)
    return replace(base, **changes, source=f"{base.source}; the cell file's robot mapping gives {given}")


@lru_cache(maxsize=None)
def _load(path: str, mtime_ns: int, size: int, kinematics: str) -> RobotModel:
    from vpdrake.robot.urdf_arm import arm_from_urdf

    return arm_from_urdf(path, kinematics)
