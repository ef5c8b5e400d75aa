"""Kinematics of any 6- or 7-revolute-joint serial arm from its URDF: FK by Drake, IK by damped least squares
from seeds.

For an arm whose URDF fits no closed form (robot/urdf_arm.py tries OPW first), `NumericKinematics`
implements the robot.model.Kinematics protocol between the URDF's base link B and its flange link F:

- `fk_batch`: Drake's `MultibodyPlant` of the URDF (base welded to the world),
  `CalcRelativeTransform(B, F)` per configuration.
- `ik_solutions`: Levenberg-Marquardt (damped least squares, the damping adapted per start) on the chain's
  geometric Jacobian, from `N_SEEDS` fixed seeds (a Halton set over each joint's limits within
  [-pi, pi]) and q_ref, for every pose of a chunk at once (numpy, vectorised over poses x starts). The
  descent's FK and Jacobian are the chain's own in numpy (`SerialChain`: the URDF's joint origins and
  axes, checked against Drake's FK when the arm is loaded): Drake's FK and Jacobian, called per start
  and iteration from Python, cost 8.6 us a configuration against 1.35 us here (CPU time, 4,000 at once).
  Every converged start is wrapped into the limits (each joint the 2 pi-equivalent nearest q_ref), the
  ones agreeing to `DUPLICATE_RAD` on every joint merged, and each survivor kept only if Drake's FK puts
  the flange at the target to `VERIFY_TOL` (every element of X_BF: m and rotation entries). Rows are
  sorted nearest q_ref first (without q_ref: angles nearest 0, lexicographic), as the closed forms. A
  pose farther from the shoulder than the reach bound is out of reach without a descent.
- `ik_status_batch`: "ok" (a verified solution within the limits), "joint_limits" (verified solutions,
  none within the limits) or "out_of_reach" (no start converged).

What a numeric solve cannot promise: a general 6R arm has up to 16 solutions and 33 starts need not find
every one. Each it returns is exact to 1e-9; a branch it misses is not offered to the planner, and a
pose none of the starts converges to is reported "out_of_reach". Measured (tests/test_urdf_arm.py): on
the KR 10 R1420 it finds 99.6 % of the closed form's solutions, the one nearest q_ref in 296 of 300 poses;
on the UR10e 98 %. The result depends only on the pose and q_ref, never on the other poses of the batch,
so it is deterministic.

A 7-joint (redundant) arm has a one-parameter family of solutions per pose: the distinct converged starts are a
sampling of it (15 per pose on average on tests/data/urdf_arms/offset_wrist_7r.urdf), and its damped step is
taken in the dual form J^T (J J^T + lam I)^-1 e, J^T J being singular (docs/robots.md, 7-axis arms).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from vpdrake.robot.joints import wrap_to_limits

_TWO_PI = 2.0 * math.pi
N_SEEDS = 32                # fixed starts per pose, besides q_ref
MAX_ITERS = 60              # Levenberg-Marquardt iterations per start, at most
_STALL_EVERY = 10           # iterations: a start whose squared error has not fallen to a quarter is dropped
CONVERGED = 1e-12           # m and rad: a start has converged when every error component is below this
_NEAR = 1e-10               # m and rad: a start stopped (stalled, out of iterations) this near is offered too
VERIFY_TOL = 1e-9           # every element of Drake's X_BF within this of the target (m, and unitless)
DUPLICATE_RAD = 1e-6        # two solutions whose every joint agrees to this (mod 2 pi) are one
_MAX_STEP = 0.5             # rad: the largest joint step per iteration (a damped step beyond is scaled)
_MEMO = 200_000             # poses whose status ik_status_batch remembers from the last solves
_CHUNK = 1024               # poses solved together (memory: about 1 kB per start)


def _halton(n: int, dims: int) -> np.ndarray:
    """The first n points (skipping 0) of the Halton sequence in [0, 1)^dims, bases 2, 3, 5, 7, 11, 13."""
    bases = (2, 3, 5, 7, 11, 13, 17, 19)[:dims]
    out = np.zeros((n, dims))
    for d, b in enumerate(bases):
        for i in range(n):
            f, r, k = 1.0, 0.0, i + 1
            while k > 0:
                f /= b
                r += f * (k % b)
                k //= b
            out[i, d] = r
    return out


def _rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (m,3) of rotation matrices (m,3,3): axis * angle, angle in [0, pi]."""
    v = 0.5 * np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], axis=1)
    s = np.linalg.norm(v, axis=1)                        # sin(angle)
    c = 0.5 * (R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2] - 1.0)  # cos(angle)
    angle = np.arctan2(s, c)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = v * np.where(s > 1e-300, angle / s, 1.0)[:, None]
    near_pi = c < -0.99                                  # sin is small and its axis poorly known: use R + R^T
    if near_pi.any():
        B = 0.5 * (R[near_pi] + np.swapaxes(R[near_pi], 1, 2)) - c[near_pi, None, None] * np.eye(3)
        # B = (1 - cos) a a^T: the column of its largest diagonal element is a, up to sign and length.
        k = np.argmax(np.diagonal(B, axis1=1, axis2=2), axis=1)
        a = np.take_along_axis(B, k[:, None, None], axis=2)[:, :, 0]
        a /= np.linalg.norm(a, axis=1)[:, None]
        sign = np.where((a * v[near_pi]).sum(axis=1) < 0, -1.0, 1.0)
        out[near_pi] = a * (sign * angle[near_pi])[:, None]
    return out


def _rot_vec(R: np.ndarray, v: np.ndarray) -> np.ndarray:
    """R v (3,m) for element arrays R (3,3,m) and one vector v (3,)."""
    return R[:, 0] * v[0] + R[:, 1] * v[1] + R[:, 2] * v[2]


class SerialChain:
    """FK and the geometric Jacobian of a serial chain in numpy: fixed transforms and revolute joint axes.

    steps: per URDF joint from the base link to the flange link, in order, (X_PJ (4,4), axis (3,) unit or
    None for a fixed joint). q columns are the revolute joints in chain order.
    """

    def __init__(self, steps: list[tuple[np.ndarray, np.ndarray | None]]) -> None:
        pre, axes = [], []
        acc = np.eye(4)
        for X_PJ, axis in steps:
            acc = acc @ X_PJ
            if axis is not None:
                pre.append(acc)
                axes.append(np.asarray(axis, dtype=float) / np.linalg.norm(axis))
                acc = np.eye(4)
        self.pre = np.array(pre)          # (dof,4,4): fixed transform before each joint's rotation
        self.axes = np.array(axes)        # (dof,3): each joint's axis in its own joint frame
        self.post = acc                   # (4,4): the last joint's frame to the flange
        self.dof = len(axes)
        K = np.array([[[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]] for k in self.axes])
        P = self.pre[:, :3, :3]
        self._Pa = np.einsum("nij,nj->ni", P, self.axes)      # each joint's axis in the frame before it
        self._PK, self._PKK = P @ K, P @ K @ K

    def frames(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Flange poses X_BF (m,4,4), joint axes in B (m,dof,3) and points on them in B (m,dof,3) for q (m,dof)."""
        q = np.asarray(q, dtype=float)
        m = len(q)
        # Element arrays (3,3,m), products written out: numpy's stacked 3x3 matmul pays a call per matrix, and
        # one (3m x 3) BLAS product threads over every core for a 3-wide product (slower on a busy machine).
        R = np.broadcast_to(np.eye(3)[:, :, None], (3, 3, m))
        t = np.zeros((3, m))
        w = np.empty((self.dof, 3, m))
        p = np.empty((self.dof, 3, m))
        for i in range(self.dof):
            t = t + _rot_vec(R, self.pre[i, :3, 3])
            w[i] = _rot_vec(R, self._Pa[i])
            p[i] = t
            # P Rot(axis, q) = P + sin q (P K) + (1 - cos q) (P K^2)  (Rodrigues; P the fixed rotation before it)
            M = self.pre[i, :3, :3, None] + np.sin(q[:, i]) * self._PK[i, :, :, None] \
                + (1.0 - np.cos(q[:, i])) * self._PKK[i, :, :, None]
            R = R[:, 0, None] * M[None, 0] + R[:, 1, None] * M[None, 1] + R[:, 2, None] * M[None, 2]
        X = np.zeros((m, 4, 4))
        P = self.post[:3, :3]
        X[:, :3, :3] = np.moveaxis(R[:, 0, None] * P[None, 0, :, None] + R[:, 1, None] * P[None, 1, :, None]
                                   + R[:, 2, None] * P[None, 2, :, None], 2, 0)
        X[:, :3, 3] = (t + _rot_vec(R, self.post[:3, 3])).T
        X[:, 3, 3] = 1.0
        return X, np.moveaxis(w, 2, 0), np.moveaxis(p, 2, 0)

    def fk(self, q: np.ndarray) -> np.ndarray:
        """Flange poses X_BF (m,4,4) for configurations q (m,dof) rad."""
        return self.frames(q)[0]

    def joint_origins(self, q: np.ndarray) -> np.ndarray:
        """Each joint frame's origin in B (m,dof,3) (a point on its axis)."""
        return self.frames(q)[2]


class NumericKinematics:
    """The robot.model.Kinematics protocol for a 6- or 7-revolute-joint URDF arm: Drake FK, seeded DLS IK (module doc).

    urdf: the file; base, flange: link names; joint_names: the chain's revolute joints in order (Drake's
    position order, checked); chain: its numpy SerialChain; q_lower / q_upper: the limits (rad).
    """

    def __init__(self, urdf: str | Path, base: str, flange: str, joint_names: tuple[str, ...],
                 chain: SerialChain, q_lower: tuple[float, ...], q_upper: tuple[float, ...],
                 n_seeds: int = N_SEEDS) -> None:
        from pydrake.multibody.parsing import Parser
        from pydrake.multibody.plant import MultibodyPlant

        self.urdf = Path(urdf)
        self.base, self.flange, self.joint_names = base, flange, tuple(joint_names)
        self.chain = chain
        self.q_lower, self.q_upper = tuple(q_lower), tuple(q_upper)
        self.n_seeds = n_seeds
        plant = MultibodyPlant(0.0)
        Parser(plant).AddModels(str(self.urdf))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(base))
        plant.Finalize()
        self.dof = n = len(self.joint_names)
        order = [plant.GetJointByName(name).position_start() for name in self.joint_names]
        if plant.num_positions() != n or order != list(range(n)):
            raise ValueError(f"Drake orders {self.urdf.name}'s joints {order}, not the chain's 0..{n - 1}")
        self._plant, self._ctx = plant, plant.CreateDefaultContext()
        self._B, self._F = plant.GetFrameByName(base), plant.GetFrameByName(flange)
        lo, hi = np.maximum(self.lower, -math.pi), np.minimum(self.upper, math.pi)
        self.seeds = lo + _halton(n_seeds, n) * (hi - lo)
        self._status: dict[bytes, str] = {}
        q1 = float(np.clip(0.0, self.q_lower[0], self.q_upper[0]))
        self._reach = (np.asarray(self.shoulder_point(q1)), self.flange_reach_bound(q1))

    def __reduce__(self):
        # Drake's plant does not pickle: a copy (e.g. in a worker process) builds its own from the file.
        return (NumericKinematics, (self.urdf, self.base, self.flange, self.joint_names, self.chain,
                                    self.q_lower, self.q_upper, self.n_seeds))

    @property
    def lower(self) -> np.ndarray:
        """Lower joint limits (dof,) rad."""
        return np.asarray(self.q_lower, dtype=float)

    @property
    def upper(self) -> np.ndarray:
        """Upper joint limits (dof,) rad."""
        return np.asarray(self.q_upper, dtype=float)

    # -- geometry used by the cell's sanity checks -------------------------------------------------
    def shoulder_point(self, q1: float) -> tuple[float, float, float]:
        """Joint 2's frame origin (a point on its axis) in the base frame with joint 1 at q1 rad."""
        q = np.zeros((1, self.dof))
        q[0, 0] = q1
        return tuple(float(x) + 0.0 for x in self.chain.joint_origins(q)[0, 1])  # + 0.0: no -0.0

    def flange_reach_bound(self, q1_from: float) -> float:
        """An upper bound (m) on |p_BF - shoulder_point(q1_from)| over every configuration within the limits.

        Each joint frame's origin lies on its axis, so the distance between consecutive joints' origins (and
        from the last joint's to the flange) is the same in every configuration: their sum from joint 2 bounds the
        flange's distance from joint 2's origin. Joint 1 carries that origin round its axis (radius r), at
        most a chord 2 r sin(d / 2) from where it is at q1_from (d: the farthest joint 1 turns from it).
        1 nm is added for rounding.
        """
        q = np.zeros((1, self.dof))
        q[0, 0] = q1_from
        X, W, O = self.chain.frames(q)
        r = float(np.linalg.norm(np.cross(W[0, 0], O[0, 1] - O[0, 0])))
        d = min(math.pi, max(self.q_upper[0] - q1_from, q1_from - self.q_lower[0]))
        links = sum(float(np.linalg.norm(O[0, i + 1] - O[0, i])) for i in range(1, self.dof - 1))
        return links + float(np.linalg.norm(X[0, :3, 3] - O[0, -1])) + 2.0 * r * math.sin(d / 2.0) + 1e-9

    # -- forward kinematics (Drake) ---------------------------------------------------------------
    def fk_batch(self, q: np.ndarray) -> np.ndarray:
        """Flange poses X_BF (n,4,4) for configurations q (n,dof) rad: Drake's CalcRelativeTransform(B, F)."""
        q = np.asarray(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.dof:
            raise ValueError(f"q must have shape (n, {self.dof}), got {q.shape}")
        out = np.empty((len(q), 4, 4))
        for i, qi in enumerate(q):
            self._plant.SetPositions(self._ctx, qi)
            out[i] = self._plant.CalcRelativeTransform(self._ctx, self._B, self._F).GetAsMatrix4()
        return out

    # -- inverse kinematics -----------------------------------------------------------------------
    @staticmethod
    def _errors(X: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Pose errors (m,6): position (m) then rotation vector (rad) of target . X^-1, both in B."""
        e = np.empty((len(X), 6))
        e[:, :3] = target[:, :3, 3] - X[:, :3, 3]
        e[:, 3:] = _rotvec(target[:, :3, :3] @ np.swapaxes(X[:, :3, :3], 1, 2))
        return e

    def _descend(self, q: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Levenberg-Marquardt from every start q (m,dof) to its target (m,4,4): (q (m,dof), converged (m,)).

        Rows are independent (each its own damping); a row leaves the working set when it converges, when
        no damping finds a smaller error, or when its squared error has not fallen to a quarter in
        _STALL_EVERY iterations (a local minimum or a crawl along a singularity: the starts are many)."""
        q_out = np.asarray(q, dtype=float).copy()
        done = np.zeros(len(q_out), dtype=bool)
        rows = np.arange(len(q_out))
        q, T = q_out.copy(), target
        X, w, p = self.chain.frames(q)
        e = self._errors(X, T)
        cost = (e * e).sum(axis=1)
        lam = np.full(len(q), 1e-3)
        snapshot = cost.copy()
        n = self.dof
        # A redundant arm's J^T J (n x n) is singular: its damped step in the dual form J^T (J J^T + lam)^-1 e
        # (the same step, with a 6 x 6 system that only a singular pose makes ill-conditioned).
        eye = np.eye(6 if n > 6 else n)
        for it in range(MAX_ITERS + 1):
            err = np.abs(e).max(axis=1)
            conv = err < CONVERGED
            keep = ~conv & (lam <= 1e8)
            if it and it % _STALL_EVERY == 0:
                keep &= cost < 0.25 * snapshot
                snapshot = cost
            if it == MAX_ITERS:
                keep[:] = False
            # A row leaving unconverged within _NEAR of its target (rounding on a large arm) is offered too:
            # Drake's FK decides (VERIFY_TOL).
            out = conv | (~keep & (err < _NEAR))
            q_out[rows[out]], done[rows[out]] = q[out], True
            if not keep.any():
                break
            if not keep.all():
                rows, q, T, X, w, p, e, cost, lam, snapshot = (a[keep] for a in (rows, q, T, X, w, p, e, cost, lam,
                                                                                  snapshot))
            J = np.empty((len(q), 6, n))
            J[:, :3, :] = np.swapaxes(np.cross(w, X[:, None, :3, 3] - p), 1, 2)
            J[:, 3:, :] = np.swapaxes(w, 1, 2)
            JT = np.swapaxes(J, 1, 2)
            if n > 6:
                dq = (JT @ np.linalg.solve(J @ JT + lam[:, None, None] * eye, e[:, :, None]))[:, :, 0]
            else:
                dq = np.linalg.solve(JT @ J + lam[:, None, None] * eye, JT @ e[:, :, None])[:, :, 0]
            dq *= np.minimum(1.0, _MAX_STEP / np.maximum(np.abs(dq).max(axis=1), 1e-300))[:, None]
            q_new = q + dq
            X_new, w_new, p_new = self.chain.frames(q_new)
            e_new = self._errors(X_new, T)
            c_new = (e_new * e_new).sum(axis=1)
            better = c_new < cost
            q, X, w, p, e = (np.where(better.reshape((-1,) + (1,) * (a.ndim - 1)), a_new, a)
                             for a, a_new in ((q, q_new), (X, X_new), (w, w_new), (p, p_new), (e, e_new)))
            cost = np.where(better, c_new, cost)
            lam = np.where(better, np.maximum(lam * 0.2, 1e-15), lam * 10.0)
        return q_out, done

    def _wrap(self, q: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each angle's 2pi-equivalent nearest ref within the limits (..., dof); (q', every joint in its limits)."""
        return wrap_to_limits(q, ref, self.lower, self.upper, turns=2)

    def _verified(self, q: np.ndarray, X: np.ndarray) -> bool:
        """Drake's FK of q (dof,) puts the flange at X (4,4) to VERIFY_TOL in every element."""
        self._plant.SetPositions(self._ctx, q)
        got = self._plant.CalcRelativeTransform(self._ctx, self._B, self._F).GetAsMatrix4()
        return bool(np.abs(got - X).max() <= VERIFY_TOL)

    def _solve(self, X_BF: np.ndarray, q_ref: np.ndarray | None) -> tuple[list[np.ndarray], list[str]]:
        """Per pose: the verified distinct solutions within the limits (unsorted) and the pose's status."""
        from vpdrake.robot.opw import _as_poses

        X = _as_poses(X_BF)
        sols: list[np.ndarray] = []
        statuses: list[str] = []
        for i in range(0, len(X), _CHUNK):
            a, b = self._solve_chunk(X[i:i + _CHUNK], q_ref)
            sols += a
            statuses += b
        if len(self._status) > _MEMO:
            self._status.clear()
        self._status.update((Xi.tobytes(), st) for Xi, st in zip(X, statuses))
        return sols, statuses

    def _solve_chunk(self, X: np.ndarray, q_ref: np.ndarray | None) -> tuple[list[np.ndarray], list[str]]:
        n = len(X)
        sols = [np.zeros((0, self.dof)) for _ in range(n)]
        statuses = ["out_of_reach"] * n
        # Beyond the reach bound no configuration puts the flange there: no descent.
        shoulder, bound = self._reach
        todo = np.flatnonzero(np.linalg.norm(X[:, :3, 3] - shoulder, axis=1) <= bound)
        if not len(todo):
            return sols, statuses
        starts = self.seeds if q_ref is None else np.vstack([q_ref[None], self.seeds])
        s = len(starts)
        # A target rotation not orthonormal to rounding is projected onto SO(3) for the descent (each
        # solution is verified against the pose as given).
        U, _, Vt = np.linalg.svd(X[todo, :3, :3])
        D = np.ones((len(todo), 3))
        D[:, 2] = np.sign(np.linalg.det(U @ Vt))
        T = X[todo].copy()
        T[:, :3, :3] = (U * D[:, None, :]) @ Vt
        q, ok = self._descend(np.tile(starts, (len(todo), 1)), np.repeat(T, s, axis=0))
        ref = np.zeros(self.dof) if q_ref is None else q_ref
        q = q.reshape(len(todo), s, self.dof)
        qw, inside = self._wrap(q, np.broadcast_to(ref, q.shape))
        ok = ok.reshape(len(todo), s)
        good = ok & inside
        # A start is a repeat of an earlier good one of its pose when every joint agrees to DUPLICATE_RAD (mod 2 pi).
        d = np.abs((qw[:, :, None] - qw[:, None, :] + math.pi) % _TWO_PI - math.pi).max(axis=-1)   # (n,s,s)
        earlier = np.tril(np.ones((s, s), dtype=bool), -1)                  # [j, i]: i < j
        repeat = ((d < DUPLICATE_RAD) & earlier & good[:, None, :]).any(axis=-1)
        for t, i in enumerate(todo):
            found = [qw[t, j] for j in np.flatnonzero(good[t] & ~repeat[t]) if self._verified(qw[t, j], X[i])]
            sols[i] = np.array(found).reshape(-1, self.dof)
            if found:
                statuses[i] = "ok"
            elif any(self._verified(q[t, j], X[i]) for j in np.flatnonzero(ok[t] & ~inside[t])):
                statuses[i] = "joint_limits"      # solutions exist, each outside the limits whichever turn
        return sols, statuses

    def ik_solutions(self, X_BF: np.ndarray, q_ref: np.ndarray | None = None) -> list[np.ndarray]:
        """Per pose (n,4,4): the distinct solutions found inside the limits (k_i,dof) rad, each verified by Drake's FK.

        With q_ref (dof,) each joint is its 2pi-equivalent nearest q_ref within the limits and rows are sorted by
        Euclidean distance to q_ref; without, angles nearest 0, rows sorted lexicographically.
        """
        ref = None if q_ref is None else np.asarray(q_ref, dtype=float).reshape(self.dof)
        sols, _ = self._solve(X_BF, ref)
        out = []
        for k in sols:
            if ref is not None:
                k = k[np.argsort(((k - ref) ** 2).sum(axis=1), kind="stable")]
            elif len(k):
                k = k[np.lexsort(k.T[::-1])]
            out.append(k.copy())
        return out

    def ik_status_batch(self, X_BF: np.ndarray) -> np.ndarray:
        """Per pose (n,4,4): "ok", "out_of_reach" (no start converged) or "joint_limits" (n,) str.

        A pose this object solved recently keeps the status of that solve (the planner asks for the status of
        the poses ik_solutions found nothing for); any other is solved now, from the seeds."""
        from vpdrake.robot.opw import _as_poses

        X = _as_poses(X_BF)
        out = np.empty(len(X), dtype=object)
        todo = []
        for i, Xi in enumerate(X):
            st = self._status.get(Xi.tobytes())
            if st is None:
                todo.append(i)
            else:
                out[i] = st
        if todo:
            out[todo] = self._solve(X[todo], None)[1]
        return out
