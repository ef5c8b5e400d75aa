"""The UR10e URDF and the closed-form kinematics agree with an independent DH product and with Drake."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest

from vpdrake.util.folders import MODELS_DIR
from vpdrake.robot import make_urdf
from vpdrake.robot.ur_kinematics import (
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

UR10E_URDF = MODELS_DIR / "ur10e" / "ur10e.urdf"  # the bundled default arm, read directly

# Nominal UR10e DH table, written out again here so that the test does not trust URParams.
D = (0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655)
A = (0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0)
ALPHA = (math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0)
LOWER = np.array([-2 * math.pi] * 2 + [-math.pi] + [-2 * math.pi] * 3)
UPPER = -LOWER
V_MAX = np.radians([120.0, 120.0, 180.0, 180.0, 180.0, 180.0])
EFFORT = (330.0, 330.0, 150.0, 56.0, 56.0, 56.0)
LINKS = ("base_link", "shoulder_link", "upper_arm_link", "forearm_link",
         "wrist_1_link", "wrist_2_link", "wrist_3_link")
JOINTS = ("shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint",
          "wrist_1_joint", "wrist_2_joint", "wrist_3_joint")


def ref_frames(q: np.ndarray) -> list[np.ndarray]:
    """DH frames X_B0..X_B6 for one q (6,), as a plain product of elementary transforms."""
    def rz(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def rx(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])

    def tz(v):
        T = np.eye(4)
        T[2, 3] = v
        return T

    def tx(v):
        T = np.eye(4)
        T[0, 3] = v
        return T

    frames = [np.eye(4)]
    for i in range(6):
        frames.append(frames[-1] @ rz(q[i]) @ tz(D[i]) @ tx(A[i]) @ rx(ALPHA[i]))
    return frames


def ref_fk(q: np.ndarray) -> np.ndarray:
    """X_BT (4,4) from the reference DH product."""
    return ref_frames(q)[6]


def wrapped(a: np.ndarray) -> np.ndarray:
    """Angles wrapped to [-pi, pi)."""
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


def random_q(rng: np.random.Generator, n: int) -> np.ndarray:
    """n configurations (n,6) uniform within the UR10e joint limits."""
    return rng.uniform(LOWER, UPPER, size=(n, 6))


@pytest.fixture(scope="module")
def drake_arm(ur10e_drake):
    """(diagram, plant, scene_graph, context) with base_link welded to world at identity (conftest's plant)."""
    a = ur10e_drake
    return a.diagram, a.plant, a.scene_graph, a.context


def _query(drake_arm, q):
    """(plant, inspector, query_object) with the arm posed at q."""
    diagram, plant, scene_graph, context = drake_arm
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    qo = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    return plant, qo.inspector(), qo


# ----------------------------------------------------------------------------- parameters / URDF


def test_params_are_the_nominal_ur10e() -> None:
    assert UR10E.d == D and UR10E.a == A
    np.testing.assert_allclose(UR10E.alpha, ALPHA, atol=0)
    np.testing.assert_allclose(UR10E.q_lower, LOWER, atol=0)
    np.testing.assert_allclose(UR10E.q_upper, UPPER, atol=0)
    np.testing.assert_allclose(UR10E.v_max, V_MAX, rtol=1e-15)
    assert Q_HOME.shape == (6,)
    assert UR_JOINT_NAMES == JOINTS
    assert np.all(Q_HOME >= LOWER) and np.all(Q_HOME <= UPPER)


def test_urdf_file_is_the_generator_output() -> None:
    text = UR10E_URDF.read_text()
    assert text == make_urdf.urdf_text(), "run: python -m vpdrake.robot.make_urdf"
    assert "package://" not in text and "<mesh" not in text


def test_params_reject_non_ur_structure() -> None:
    with pytest.raises(ValueError):
        URParams(d=D, a=(0.1,) + A[1:], alpha=ALPHA, q_lower=tuple(LOWER), q_upper=tuple(UPPER),
                 v_max=tuple(V_MAX))


# ----------------------------------------------------------------------------- forward kinematics


def test_drake_and_fk_match_independent_dh(drake_arm) -> None:
    diagram, plant, _, context = drake_arm
    pc = plant.GetMyMutableContextFromRoot(context)
    world, tool0 = plant.world_frame(), plant.GetFrameByName("tool0")
    frames = [plant.GetFrameByName(n) for n in LINKS[1:]]
    rng = np.random.default_rng(20240601)
    Q = random_q(rng, 150)
    batch = fk_batch(Q)
    for k, q in enumerate(Q):
        ref = ref_frames(q)
        plant.SetPositions(pc, q)
        X_WT = plant.CalcRelativeTransform(pc, world, tool0).GetAsMatrix4()
        np.testing.assert_allclose(X_WT, ref[6], atol=1e-9)
        np.testing.assert_allclose(fk(q), ref[6], atol=1e-9)
        np.testing.assert_allclose(batch[k], ref[6], atol=1e-9)
        # Link i's frame is DH frame i-1 turned by q_i about z: same origin, same z axis.
        for i, frame in enumerate(frames):
            X_WL = plant.CalcRelativeTransform(pc, world, frame).GetAsMatrix4()
            np.testing.assert_allclose(X_WL[:3, 3], ref[i][:3, 3], atol=1e-9)
            np.testing.assert_allclose(X_WL[:3, 2], ref[i][:3, 2], atol=1e-9)


def test_home_points_flange_down() -> None:
    X = fk(Q_HOME)
    np.testing.assert_allclose(X[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)


# ----------------------------------------------------------------------------- limits, mass, geometry


def test_limits_read_back_from_drake(drake_arm) -> None:
    _, plant, _, _ = drake_arm
    assert plant.num_positions() == 6 and plant.num_actuators() == 6
    idx = [plant.GetJointByName(n).position_start() for n in JOINTS]
    np.testing.assert_allclose(plant.GetPositionLowerLimits()[idx], UR10E.q_lower, atol=0)
    np.testing.assert_allclose(plant.GetPositionUpperLimits()[idx], UR10E.q_upper, atol=0)
    vidx = [plant.GetJointByName(n).velocity_start() for n in JOINTS]
    np.testing.assert_allclose(plant.GetVelocityUpperLimits()[vidx], UR10E.v_max, atol=0)
    np.testing.assert_allclose(plant.GetVelocityLowerLimits()[vidx], -np.asarray(UR10E.v_max), atol=0)
    for name, effort in zip(JOINTS, EFFORT):
        act = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()
               if plant.get_joint_actuator(i).joint().name() == name]
        assert len(act) == 1 and act[0].effort_limit() == effort


def test_total_mass(drake_arm) -> None:
    _, plant, _, context = drake_arm
    mass = plant.CalcTotalMass(plant.GetMyContextFromRoot(context))
    assert abs(mass - 33.5) <= 1.0
    for name in LINKS:
        body = plant.GetBodyByName(name)
        I = body.default_rotational_inertia().CopyToFullMatrix3()
        assert np.all(np.linalg.eigvalsh(I) > 0), name


def test_every_link_has_collision_and_visual_geometry(drake_arm) -> None:
    from pydrake.geometry import Role

    plant, inspector, _ = _query(drake_arm, Q_HOME)
    for name in LINKS:
        fid = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(name).index())
        assert len(inspector.GetGeometries(fid, Role.kProximity)) >= 1, name
        assert len(inspector.GetGeometries(fid, Role.kIllustration)) >= 1, name


def _pair_distances(drake_arm, q) -> dict[tuple[str, str], float]:
    """Smallest signed distance per unfiltered body pair at q."""
    plant, inspector, qo = _query(drake_arm, q)
    out: dict[tuple[str, str], float] = {}
    for p in qo.ComputeSignedDistancePairwiseClosestPoints(max_distance=10.0):
        names = sorted(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name() for g in (p.id_A, p.id_B))
        key = (names[0], names[1])
        out[key] = min(out.get(key, math.inf), p.distance)
    return out


@pytest.mark.parametrize("q", [Q_HOME, np.zeros(6)], ids=["home", "zero"])
def test_no_self_collision_between_non_adjacent_links(drake_arm, q) -> None:
    dist = _pair_distances(drake_arm, q)
    # Drake filters exactly the pairs joined by a joint; every other pair is checked.
    non_adjacent = {tuple(sorted((LINKS[i], LINKS[j])))
                    for i, j in itertools.combinations(range(7), 2) if j - i >= 2}
    assert set(dist) == non_adjacent
    # More than the cell's 1 cm collision margin.
    worst = min(dist, key=dist.get)
    assert dist[worst] > 0.02, (worst, dist[worst])
    _, _, qo = _query(drake_arm, q)
    assert not qo.HasCollisions()


# Sideways offsets of the tubes along the shoulder axis, in the geometry (from ur_e_description).
TUBE_OFFSETS = {"upper_arm_link": ("upper_arm_tube", 0.176), "forearm_link": ("forearm_tube", 0.039)}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_collision_geometry_follows_the_arm(drake_arm, seed) -> None:
    from pydrake.geometry import Cylinder, Role

    q = np.array([0.0, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0]) if seed == 0 else random_q(
        np.random.default_rng(seed), 1)[0]
    plant, inspector, qo = _query(drake_arm, q)
    F = ref_frames(q)
    o = [X[:3, 3] for X in F]
    z = [X[:3, 2] for X in F]
    for k, name in enumerate(LINKS):
        fid = plant.GetBodyFrameIdOrThrow(plant.GetBodyByName(name).index())
        for g in inspector.GetGeometries(fid, Role.kProximity):
            X_WG = qo.GetPoseInWorld(g).GetAsMatrix4()
            c = X_WG[:3, 3]
            gname = inspector.GetName(g).split("::")[-1]
            if k == 0:
                # Base: on the base axis, above the mounting face.
                assert np.hypot(c[0], c[1]) < 1e-9 and c[2] > 0, gname
                continue
            # Link k spans DH origin k-1 -> k, shifted only along the joint axes z_{k-1}, z_k.
            basis = np.column_stack([o[k] - o[k - 1], z[k - 1], z[k]])
            coef, *_ = np.linalg.lstsq(basis, c - o[k - 1], rcond=None)
            assert np.linalg.norm(basis @ coef - (c - o[k - 1])) < 1e-9, (name, gname)
            seg = o[k] - o[k - 1]
            s = np.clip((c - o[k - 1]) @ seg / (seg @ seg), 0.0, 1.0)
            assert np.linalg.norm(c - (o[k - 1] + s * seg)) < 0.2, (name, gname)
            shape = inspector.GetShape(g)
            assert isinstance(shape, Cylinder)
            if name in TUBE_OFFSETS and gname == TUBE_OFFSETS[name][0]:
                off = TUBE_OFFSETS[name][1]
                ends = [X_WG[:3, :3] @ [0, 0, s * shape.length() / 2] + c for s in (-1, 1)]
                expect = [o[k - 1] + off * z[k - 1], o[k] + off * z[k]]
                err = min(np.linalg.norm(ends[0] - expect[0]) + np.linalg.norm(ends[1] - expect[1]),
                          np.linalg.norm(ends[0] - expect[1]) + np.linalg.norm(ends[1] - expect[0]))
                assert err < 1e-9, (name, err)
            else:
                # Joint housings: centred on a joint axis of the link (k-1 or k), axis parallel or normal.
                on_axis = [np.linalg.norm(np.cross(c - o[j], z[j])) < 1e-9 for j in (k - 1, k)]
                assert any(on_axis), (name, gname)


# ----------------------------------------------------------------------------- inverse kinematics


def _assert_branches_solve(sol: np.ndarray, X: np.ndarray, params: URParams = UR10E) -> None:
    assert sol.ndim == 2 and sol.shape[1] == 6 and np.all(np.isfinite(sol))
    assert np.all(sol >= np.asarray(params.q_lower)) and np.all(sol <= np.asarray(params.q_upper))
    for qb in sol:
        np.testing.assert_allclose(ref_fk(qb), X, atol=1e-9)


def test_ik_round_trip_random_poses() -> None:
    rng = np.random.default_rng(7)
    for q in random_q(rng, 200):
        X = ref_fk(q)
        sol = ik(X)
        assert 1 <= len(sol) <= 8
        _assert_branches_solve(sol, X)
        assert np.abs(wrapped(sol - q)).max(axis=1).min() < 1e-7
        assert ik_status(X) == "ok"
        # With q as reference its own branch comes first, with the same (not just equivalent) angles.
        sol_ref = ik(X, q_ref=q)
        np.testing.assert_allclose(sol_ref[0], q, atol=1e-7)
        dists = np.linalg.norm(sol_ref - q, axis=1)
        assert np.all(np.diff(dists) >= 0)


def test_ik_without_reference_is_sorted_and_principal() -> None:
    X = fk(np.array([0.4, -1.1, 1.3, -0.8, 1.2, 2.5]))
    sol = ik(X)
    assert len(sol) == 8
    assert np.all(np.abs(sol) <= math.pi + 1e-12)
    assert [tuple(r) for r in sol] == sorted(tuple(r) for r in sol)


def _same_branches(ours: np.ndarray, theirs: np.ndarray, tol: float) -> None:
    """Every branch of one set is a branch of the other, angles compared modulo 2 pi."""
    d = np.abs(wrapped(ours[:, None, :] - theirs[None, :, :])).max(axis=-1)
    assert d.min(axis=1).max() < tol and d.min(axis=0).max() < tol


def test_ik_batch_is_the_independent_solvers_branch_set(ur10e_drake) -> None:
    """ik_batch against the C++ ur-analytic-ik (a second implementation): the same branches, each putting Drake's
    tool0 at the pose, NaN where not valid; at q_ref each angle is the turn of it nearest q_ref."""
    import ur_analytic_ik as uai

    rng = np.random.default_rng(11)
    Q = random_q(rng, 60)
    X = np.array([ref_fk(q) for q in Q])
    qb, valid = ik_batch(X, q_ref=Q_HOME)
    assert qb.shape == (60, 8, 6) and valid.shape == (60, 8)
    assert np.all(np.isnan(qb[~valid])) and np.all(np.isfinite(qb[valid]))
    for k in range(60):
        ours = qb[k][valid[k]]
        theirs = np.array(uai.ur10e.inverse_kinematics(X[k]))
        assert 1 <= len(ours) == len(theirs) <= 8  # random poses: regular, every branch inside the +-2 pi limits
        _same_branches(ours, theirs, 1e-7)
        for qk in ours:
            np.testing.assert_allclose(ur10e_drake.X_B(qk), X[k], atol=1e-9)
        # Joints with +-2 pi limits: the turn nearest home; the elbow (+-pi) has one turn only.
        assert np.all(np.abs(np.delete(ours - Q_HOME, 2, axis=1)) <= math.pi + 1e-9)
        assert np.all(np.abs(ours[:, 2]) <= math.pi)
    assert list(ik_status_batch(X)) == ["ok"] * 60


def test_out_of_reach() -> None:
    X = np.eye(4)
    X[:3, 3] = [2.0, 0.0, 0.5]
    assert ik(X).shape == (0, 6)
    assert ik(X, q_ref=Q_HOME).shape == (0, 6)
    assert ik_status(X) == "out_of_reach"
    _, valid = ik_batch(X)
    assert not valid.any()
    # Inside the d4 cylinder around the base axis is unreachable too.
    X[:3, 3] = [0.0, 0.0, 0.3 + UR10E.d[5]]
    X[:3, :3] = np.diag([1.0, -1.0, -1.0])
    assert ik_status(X) == "out_of_reach" and len(ik(X)) == 0


def test_joint_limits_status() -> None:
    narrow = URParams(d=D, a=A, alpha=ALPHA, q_lower=(-1.0, -2.0, 0.2, -2.0, -2.0, -2.0),
                      q_upper=(1.0, -1.0, 1.2, 2.0, 2.0, 2.0), v_max=tuple(V_MAX))
    inside = np.array([0.3, -1.5, 0.8, -0.5, 1.0, 0.4])
    X = fk(inside, narrow)
    sol = ik(X, narrow)
    _assert_branches_solve(sol, X, narrow)
    assert np.abs(sol - inside).max(axis=1).min() < 1e-7 and ik_status(X, narrow) == "ok"
    outside = np.array([2.5, 0.5, -1.0, 2.9, -2.8, 0.0])
    X = fk(outside)
    assert len(ik(X, narrow)) == 0 and len(ik(X)) > 0
    assert ik_status(X, narrow) == "joint_limits"
    assert list(ik_status_batch(np.stack([X, fk(inside)]), narrow)) == ["joint_limits", "ok"]


@pytest.mark.parametrize("q5", [0.0, math.pi, -math.pi, 1e-13])
def test_wrist_singularity(q5) -> None:
    q = np.array([0.5, -1.2, 1.4, -1.0, q5, 0.3])
    X = fk(q)
    q_ref = np.array([0.0, -1.0, 1.0, -1.0, 0.0, 0.7])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = ik(X, q_ref=q_ref)
        sol0 = ik(X)
    for s, q6 in ((sol, 0.7), (sol0, 0.0)):
        _assert_branches_solve(s, X)
        # On q's shoulder side the wrist flips coincide (2 branches, not 4); the other side is regular.
        singular = np.abs(np.sin(s[:, 4])) < 1e-9
        assert 1 <= singular.sum() <= 2 and (~singular).sum() <= 4
        # q6 is free there: it takes q_ref's value (0 without q_ref), q4 absorbs the rest.
        np.testing.assert_allclose(s[singular, 5], q6, atol=1e-12)


@pytest.mark.parametrize("q", [
    np.array([0.3, -math.pi / 2, 0.0, math.pi / 2, 0.4, 0.2]),     # wrist centre on the d4 cylinder, arm stretched
    np.array([-1.0, -0.7, 0.0, -1.3, 0.9, -2.0]),                  # elbow stretched (edge of reach)
    np.array([2.0, -2.0, math.pi, 0.5, 1.0, 0.0]),                 # elbow folded back at its limit
    np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0]),                      # zero: stretched and wrist-singular
    # Wrist-singular where q6 = 0 would leave o3 out of the 2R chain's reach: q6 must adapt.
    np.array([2.64503549, -2.10152617, 0.0, -2.17641123, 0.0, -3.00871575]),
    np.array([-2.53595038, 2.52962546, -0.27786577, -1.87010613, math.pi, 0.49775123]),
    np.array([1.50226061, -1.92524666, 1e-13, -1.5376461, 1e-13, -2.16261232]),
])
def test_shoulder_and_elbow_singularities(q) -> None:
    X = fk(q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = ik(X, q_ref=q)
        sol0 = ik(X)
        status = ik_status(X)
        qb, valid = ik_batch(X)
    assert status == "ok" and len(sol) >= 1 and len(sol0) >= 1 and valid.any()
    _assert_branches_solve(sol, X)
    _assert_branches_solve(sol0, X)
    _assert_branches_solve(qb[0][valid[0]], X)
    assert np.abs(wrapped(sol - q)).max(axis=1).min() < 1e-6


def test_ik_never_raises_on_bad_poses() -> None:
    bad = np.full((4, 4), np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert ik(bad).shape == (0, 6) and ik_status(bad) == "out_of_reach"
        qb, valid = ik_batch(bad)
    assert not valid.any()
    with pytest.raises(ValueError):
        ik(np.eye(3))


def test_matches_ur_analytic_ik_package() -> None:
    """Second, independent implementation (C++ `ur-analytic-ik`, a test dependency)."""
    import ur_analytic_ik as uai

    rng = np.random.default_rng(5)
    for q in random_q(rng, 50):
        X = fk(q)
        np.testing.assert_allclose(uai.ur10e.forward_kinematics(*q), X, atol=1e-9)
        theirs = np.array(uai.ur10e.inverse_kinematics(X))
        ours = ik(X)
        d = np.abs(wrapped(theirs[:, None, :] - ours[None, :, :])).max(axis=-1)
        assert len(theirs) == len(ours)
        assert d.min(axis=1).max() < 1e-7 and d.min(axis=0).max() < 1e-7


def test_many_poses_solved_at_once_are_the_independent_solvers_and_distinct(ur10e_drake) -> None:
    """ik_solutions over many poses against ur-analytic-ik pose by pose (regular poses: the same branches),
    each branch checked by Drake's FK; at singular poses, where the two solvers report coinciding branches
    differently, each of ours solves the pose by Drake's FK, none twice, on the same shoulder sides as theirs."""
    import ur_analytic_ik as uai

    rng = np.random.default_rng(13)
    regular = random_q(rng, 40)
    singular = np.array([[0.0] * 6, [0.5, -1.2, 1.4, -1.0, 0.0, 0.3], [2.0, -2.0, math.pi, 0.5, 1.0, 0.0]])
    Q = np.vstack([regular, singular])
    X = np.array([ref_fk(q) for q in Q])
    for q_ref in (None, Q_HOME):
        together = ik_solutions(X, q_ref=q_ref)
        assert len(together) == len(X)
        for k, sols in enumerate(together):
            theirs = np.array(uai.ur10e.inverse_kinematics(X[k]))
            assert sols.ndim == 2 and sols.shape[1] == 6 and len(sols) >= 1
            for qk in sols:
                np.testing.assert_allclose(ur10e_drake.X_B(qk), X[k], atol=1e-9)
            d = np.abs(wrapped(sols[:, None, :] - sols[None, :, :])).max(axis=-1)
            assert np.all(d[~np.eye(len(sols), dtype=bool)] > 1e-8)  # no solution twice
            if k < len(regular):
                assert len(sols) == len(theirs)
                _same_branches(sols, theirs, 1e-7)
            else:  # the same shoulder sides: the base angles of both solvers' branches, modulo 2 pi
                d1 = np.abs(wrapped(sols[:, None, 0] - theirs[None, :, 0]))
                assert d1.min(axis=1).max() < 1e-7 and d1.min(axis=0).max() < 1e-7
            if q_ref is None:
                assert np.all(np.abs(sols) <= math.pi + 1e-12)  # principal angles
            else:
                dist = np.linalg.norm(sols - q_ref, axis=1)
                assert np.all(np.diff(dist) >= -1e-12)  # nearest q_ref first
