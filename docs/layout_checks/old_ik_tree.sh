#!/bin/sh
# Two exports of one commit: $CHECK_DIR/cur as committed, $CHECK_DIR/curold with the old scalar IK behind the new names.
set -e
: "${CHECK_DIR:?set CHECK_DIR to a fresh folder first: export CHECK_DIR=$(mktemp -d)}"
rev=${1:-HEAD}
rm -rf "$CHECK_DIR"/cur "$CHECK_DIR"/curold
git archive "$rev" --prefix=cur/ | tar -x -C "$CHECK_DIR"
git archive "$rev" --prefix=curold/ | tar -x -C "$CHECK_DIR"
cp "$CHECK_DIR"/oldk/old_urk.py "$CHECK_DIR"/curold/vpdrake/robot/ur_kinematics.py
cat >> "$CHECK_DIR"/curold/vpdrake/robot/ur_kinematics.py <<'PY'


UR_JOINT_NAMES = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
                  "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def ik_solutions(X_BT, params=UR10E, q_ref=None):
    """The old per-pose scalar `ik` behind the batched name."""
    return [ik(X, params, q_ref) for X in _as_poses(X_BT)]
PY
