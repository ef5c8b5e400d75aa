"""The UR10e arm: DH kinematics and closed-form IK (numpy only); the URDF lives in models/ur10e/."""

from vpdrake.robot.ur_kinematics import (
    IK_STATUSES,
    Q_HOME,
    UR10E,
    UR_JOINT_NAMES,
    URParams,
    fk,
    fk_batch,
    ik,
    ik_batch,
    ik_solutions,
    ik_status,
    ik_status_batch,
)

__all__ = ["IK_STATUSES", "Q_HOME", "UR10E", "UR_JOINT_NAMES", "URParams", "fk", "fk_batch", "ik", "ik_batch",
           "ik_solutions", "ik_status", "ik_status_batch"]
