#!/bin/sh
# Two exports of one commit: /tmp/cur as committed, /tmp/curold with the old scalar IK behind the new names.
set -e
rev=${1:-HEAD}
rm -rf /tmp/cur /tmp/curold
git archive "$rev" --prefix=cur/ | tar -x -C /tmp
git archive "$rev" --prefix=curold/ | tar -x -C /tmp
cp /tmp/oldk/old_urk.py /tmp/curold/vpdrake/robot/ur_kinematics.py
cat >> /tmp/curold/vpdrake/robot/ur_kinematics.py <<'PY'


UR_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                  "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def ik_solutions(X_BT, params=UR10E, q_ref=None):
    """The old per-pose scalar `ik` behind the batched name."""
    return [ik(X, params, q_ref) for X in _as_poses(X_BT)]
PY
