"""A view command as a Drake system: normalised action -> sensor pose -> closed-form IK -> joint positions."""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from vpdrake.candidates import pose_from_seed_action
from vpdrake.reachability import REASONS, ReachabilityChecker
from vpdrake.robot.ur_kinematics import Q_HOME


class ViewCommand(LeafSystem):
    """Input `actions` (k in [-1, 1]) -> outputs `joint_positions` (6), `valid` (1), `reason` (1, index into REASONS).

    The free pose components (of x, y, z in m, roll, pitch, yaw in degrees: the seed's A4) are mapped
    linearly from [-1, 1] to [low, high]; the others stay at `fixed`. An unreachable view reports
    valid = 0 and its reason.
    """

    def __init__(self, checker: ReachabilityChecker, low: np.ndarray, high: np.ndarray, free: np.ndarray,
                 fixed: np.ndarray) -> None:
        super().__init__()
        self._checker = checker
        self._low, self._high = np.asarray(low, float), np.asarray(high, float)
        self._free = np.asarray(free, dtype=bool)
        self._fixed = np.asarray(fixed, float)
        self.DeclareVectorInputPort("actions", int(self._free.sum()))
        self._memo: tuple[bytes, tuple] | None = None
        self.DeclareVectorOutputPort("joint_positions", 6, self._CalcQ)
        self.DeclareVectorOutputPort("valid", 1, lambda c, o: o.SetAtIndex(0, float(self._reach(c)[1])))
        self.DeclareVectorOutputPort("reason", 1, lambda c, o: o.SetAtIndex(0, float(REASONS.index(self._reach(c)[2]))))

    def pose_of(self, action: np.ndarray) -> np.ndarray:
        """X_WS (4x4) of a normalised action."""
        a = np.asarray(action, dtype=float)
        v = self._fixed.copy()
        v[self._free] = self._low[self._free] + (np.clip(a, -1, 1) + 1) / 2 * (self._high - self._low)[self._free]
        return pose_from_seed_action(v)

    def _reach(self, context: Context) -> tuple:
        """(q or None, reachable, reason) of the current action; a pure function, memoised on the action."""
        a = np.asarray(self.get_input_port(0).Eval(context), dtype=float)
        key = a.tobytes()
        if self._memo is None or self._memo[0] != key:
            r = self._checker.check(self.pose_of(a))
            self._memo = (key, (r.q if r.reachable else None, r.reachable, r.reason))
        return self._memo[1]

    def _CalcQ(self, context: Context, output: BasicVector) -> None:
        q, ok, _ = self._reach(context)
        # An unreachable command is not measured (valid = 0); the robot is drawn at home meanwhile.
        output.SetFromVector(q if ok else Q_HOME)
