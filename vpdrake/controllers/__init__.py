"""Controller plug-ins: each robot controller's motion timing, program writer and `verify` reader.

`controller_of(config)` picks the cell's: cell.yaml's `controller:` or, by default, the one its arm's
robot.yaml names (its maker's). docs/controllers.md says how to add one.
"""

from __future__ import annotations

import importlib

from vpdrake.controllers.base import Check, Controller, ProgramRun
from vpdrake.planning.movej import MotionParams
from vpdrake.util.errors import VpdrakeError

# name -> the package that defines CONTROLLER
_PACKAGES = {"urscript": "vpdrake.controllers.urscript", "krl": "vpdrake.controllers.krl",
             "rapid": "vpdrake.controllers.rapid"}


def controller_names() -> list[str]:
    """The controllers vpdrake writes programs for."""
    return sorted(_PACKAGES)


def load_controller(name: str) -> Controller:
    """The controller plug-in `name`; VpdrakeError naming the known ones otherwise."""
    if name not in _PACKAGES:
        raise VpdrakeError(f"unknown controller {name!r}; vpdrake writes programs for {', '.join(controller_names())}")
    return importlib.import_module(_PACKAGES[name]).CONTROLLER


def controller_of(config) -> Controller:
    """The controller of a CellConfig: its `controller`, or its arm's maker's."""
    name = config.controller or config.robot_model().controller
    if not name:
        raise VpdrakeError(f"the arm {config.robot_model().label} names no controller; set controller: "
                           f"{' | '.join(controller_names())} in the cell file")
    controller, robot = load_controller(name), config.robot_model()
    if robot.dof not in controller.axes:
        able = [n for n in controller_names() if robot.dof in load_controller(n).axes]
        raise VpdrakeError(f"the {controller.language} controller writes programs for {controller.axes[-1]}-axis "
                           f"arms and the arm {robot.label} has {robot.dof} joints; set controller: "
                           f"{' | '.join(able) or 'none fits'} in the cell file")
    return controller


def cell_motion(config) -> MotionParams:
    """The motion parameters of a CellConfig as its controller runs them (ordering, timeline, logs, verify)."""
    return controller_of(config).motion_params(config)


__all__ = ["Check", "Controller", "ProgramRun", "cell_motion", "controller_names", "controller_of",
           "load_controller"]
