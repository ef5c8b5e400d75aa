"""ABB's controller: a RAPID program module (program.mod) run by MoveAbsJ, ABB's synchronised axis motion.

Motion timing: the synchronised profile at joint_speed[i] = min(motion.speed, v_max[i]) and
joint_accel[i] = min(motion.accel, a_max[i]) (the arm's limits in its robot.yaml); the program
states each move's time (MoveAbsJ \\T) at these limits, so the controller runs what vpdrake times
(writer's docstring). No blends: every zone is `fine`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from vpdrake.controllers.base import Controller
from vpdrake.planning.movej import MotionParams


def motion_params(config) -> MotionParams:
    """MoveAbsJ as vpdrake times it: per-axis limits min(cell, arm); no blends."""
    m, robot = config.motion, config.robot_model()
    return MotionParams(speed=m.speed, accel=m.accel, settle_s=m.settle_s, capture_s=m.capture_s, blend_m=0.0,
                        reach_m=robot.reach_m, joint_speed=tuple(min(m.speed, v) for v in robot.v_max),
                        joint_accel=tuple(min(m.accel, a) for a in robot.a_max))


def program_texts(doc: Mapping[str, Any], plan_text: str, speed_fraction: float = 1.0) -> dict[str, str]:
    """program.mod for plan.json."""
    from vpdrake.controllers.rapid.writer import rapid_from_plan

    return {"program.mod": rapid_from_plan(doc, plan_text, speed_fraction=speed_fraction)}


def _read(files, doc, plan_text, config):
    from vpdrake.controllers.rapid.checks import read_rapid

    return read_rapid(files, doc, plan_text, config)


CONTROLLER = Controller(name="rapid", language="RAPID", program_files=("program.mod",),
                        motion_params=motion_params, program_texts=program_texts, read_program=_read,
                        axes=(6, 7))
