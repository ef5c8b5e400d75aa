"""Any URDF of a 6- or 7-axis serial arm as a RobotModel: `load_robot("path/to/arm.urdf")` (catalog.py) calls
`arm_from_urdf`.

What is read from the URDF, and the rules where it says nothing:

- The chain: the root link (the one link that is no joint's child) is the base frame B; the flange
  link F is `tool0` if the URDF has one, else `flange`, else the one leaf link that follows a movable
  joint (leaves fixed to the base only, such as ROS-Industrial's `base`, do not count). Between them
  there must be exactly 6 or 7 `revolute` joints (fixed ones may sit anywhere between); no other movable
  joint may hang off the chain (a gripper finger, a second arm); `prismatic`, `floating`, `planar`,
  `continuous` (no position limits) and `<mimic>` joints are refused. F's z axis should point out of
  the flange, as REP 199's `tool0`: the sensor is mounted on it. The wrist link is joint 6's child.
- Limits: each joint's `<limit lower upper velocity>` (rad, rad/s), required. URDF has no acceleration:
  every joint gets `DEFAULT_ACCEL_RAD_S2` (5 rad/s^2, the figure the bundled arms assume).
- Home: all joints 0 (the URDF's zero configuration), each clipped into its limits. Whether the arm
  collides there is the cell's question: `vpdrake plan` checks it before any work.
- reach_m: the largest distance of the flange origin from the shoulder point over `REACH_SAMPLES`
  configurations within the limits (the blend rule's scale; no data sheet here). shoulder_B and
  flange_reach_m (an upper bound, for the cell's "part out of reach" check): closed-form ones for an
  OPW arm (robot/opw.py), else joint 2's origin at home and the sum of the chain's constant joint-to-joint
  distances plus joint 1 carrying joint 2's origin round its axis.
- payload_kg: 0.0 (unknown: URDF has none); maker: ""; controller: "" (no known controller: the cell
  file's `controller:` must name the one that writes the program); name: the URDF's absolute path (so
  that `load_robot(model.name)`, which every process of a plan does with the cell's `robot`, finds it
  again); label: the URDF's `<robot name>`.
- Meshes (`<mesh filename>`): a relative name resolves against the URDF's folder (as Drake resolves it),
  `file://` names an absolute path; `package://` is refused (vpdrake has no ROS package path), and so
  is a mesh format Drake cannot collide or render (.obj and .gltf are accepted). Every mesh joins the
  arm's `files` (cache keys).
- Kinematics: closed-form OPW (robot/opw.py) when the joint axes and offsets fit the OPW form (the
  parameters are fitted from the URDF's zero configuration and accepted only if their FK equals
  Drake's FK of the URDF to `OPW_FIT_TOL` on `OPW_FIT_SAMPLES` configurations over +-2 pi), else
  numeric IK (robot/numeric_ik.py).

Anything else wrong with the file is one VpdrakeError line naming the problem and the fix, before any
work: not XML, not a URDF, not one tree, not one chain of 6 revolute joints, a joint without limits,
a missing mesh, or anything Drake itself refuses when it parses the file with its geometry.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vpdrake.robot.model import RobotModel
from vpdrake.robot.numeric_ik import NumericKinematics, SerialChain
from vpdrake.robot.opw import OPWKinematics, _ry, _rz
from vpdrake.util.errors import VpdrakeError

DOF = 6                    # the arms of the closed forms (OPW); a URDF arm has DOF or DOF + 1 (redundant) joints
DOFS = (DOF, DOF + 1)
DEFAULT_ACCEL_RAD_S2 = 5.0
FLANGE_NAMES = ("tool0", "flange")
REACH_SAMPLES = 4096
OPW_FIT_TOL = 1e-9
OPW_FIT_SAMPLES = 256
_GEOMETRY_TOL = 1e-9       # m and unit vectors: how exactly the zero configuration must show the OPW form
_MESH_SUFFIXES = (".obj", ".gltf")
_REFUSED = {
    "prismatic": "is prismatic; vpdrake plans for arms of 6 revolute joints",
    "continuous": "is continuous (no position limits); make it revolute with <limit lower=\"...\" upper=\"...\" "
                  "velocity=\"...\" effort=\"...\"/> (rad, rad/s)",
    "floating": "is floating; vpdrake plans for arms of 6 revolute joints (the cell places the base)",
    "planar": "is planar; vpdrake plans for arms of 6 revolute joints",
}


@dataclass(frozen=True)
class UrdfChain:
    """What vpdrake reads off an arm's URDF: the base-to-flange chain, its joints' limits and the files."""

    path: Path                              # the URDF, absolute
    label: str                              # <robot name>
    base: str                               # root link
    flange: str                             # flange link (tool0, flange, or the leaf)
    wrist: str                              # joint 6's child link
    joint_names: tuple[str, ...]            # the 6 revolute joints, base to flange
    lower: tuple[float, ...]                # rad
    upper: tuple[float, ...]                # rad
    velocity: tuple[float, ...]             # rad/s
    steps: tuple[tuple[np.ndarray, np.ndarray | None], ...]   # per chain joint: X_PJ, axis (None: fixed)
    meshes: tuple[Path, ...]                # every mesh file it names, sorted


def _fail(path: Path, what: str) -> VpdrakeError:
    return VpdrakeError(f"robot URDF {path}: {what}")


def _number(text: str | None, path: Path, what: str) -> float:
    try:
        v = float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v):
        raise _fail(path, f"{what} is {text!r}, not a finite number; fix the URDF")
    return v


def _mesh_path(filename: str, urdf: Path) -> Path | None:
    """The file a <mesh filename> names (relative: against the URDF's folder), None for a URI vpdrake refuses."""
    if filename.startswith("file://"):
        return Path(filename[len("file://"):])
    if "://" in filename:
        return None
    p = Path(filename)
    return p if p.is_absolute() else urdf.parent / p


def _meshes(robot: ET.Element, path: Path) -> tuple[Path, ...]:
    """Every mesh file the links name, checked to exist and be of a format Drake uses."""
    out = set()
    for link in robot.findall("link"):
        for role in ("visual", "collision"):
            for el in link.findall(role):
                for mesh in el.iter("mesh"):
                    name = mesh.get("filename")
                    if not name:
                        raise _fail(path, f"link {link.get('name')!r} has a <mesh> without a filename; fix the URDF")
                    file = _mesh_path(name, path)
                    if file is None:
                        raise _fail(path, f"link {link.get('name')!r} names mesh {name!r}; vpdrake resolves no "
                                          f"{name.split('://')[0]}:// URIs: copy the mesh next to the URDF and name it "
                                          "by a path relative to the URDF's folder (e.g. meshes/link_1.obj)")
                    if not file.is_file():
                        raise _fail(path, f"mesh {name} that link {link.get('name')!r} names is missing (no file "
                                          f"{file}); restore it or fix the filename (relative names resolve against "
                                          "the URDF's folder)")
                    if file.suffix.lower() not in _MESH_SUFFIXES:
                        raise _fail(path, f"mesh {name} of link {link.get('name')!r} is {file.suffix or 'no'} format; "
                                          f"Drake's collision and rendering take {' or '.join(_MESH_SUFFIXES)}: "
                                          "convert it to OBJ and name that")
                    out.add(file.resolve())
    return tuple(sorted(out))


def read_urdf_chain(path: str | Path) -> UrdfChain:
    """The base-to-flange chain of an arm's URDF (module doc's rules); VpdrakeError (one line) for anything else."""
    from vpdrake.robot.urdf_tree import load_urdf_tree

    path = Path(path).expanduser()
    if not path.is_file():
        raise VpdrakeError(f"robot URDF {path} not found; pass an existing .urdf file or a bundled robot's name "
                           "(vpdrake robots)")
    path = path.resolve()
    try:
        robot = ET.parse(path).getroot()
    except ET.ParseError as e:
        raise _fail(path, f"not XML ({e}); pass the URDF of a 6-axis arm") from None
    except OSError as e:
        raise _fail(path, f"cannot be read ({e.__class__.__name__}); check the file") from None
    if robot.tag != "robot":
        raise _fail(path, f"XML but not a URDF (its root element is <{robot.tag}>, not <robot>); pass a URDF file")
    if path.suffix.lower() != ".urdf":
        raise _fail(path, f"Drake reads a URDF only by its .urdf suffix, and this is {path.name}: rename it (or copy "
                          f"it) to {path.stem}.urdf")
    links = [link.get("name") for link in robot.findall("link")]
    if not links or any(not name for name in links):
        raise _fail(path, "has a <link> without a name (or none at all); fix the URDF")
    if len(set(links)) != len(links):
        dup = sorted({n for n in links if links.count(n) > 1})
        raise _fail(path, f"declares link {dup[0]!r} twice; give every link its own name")
    joints: dict[str, ET.Element] = {}
    parent_of: dict[str, str] = {}       # child link -> joint name
    children: dict[str, list[str]] = {name: [] for name in links}
    for j in robot.findall("joint"):
        name = j.get("name")
        if not name:
            raise _fail(path, "has a <joint> without a name; fix the URDF")
        if name in joints:
            raise _fail(path, f"declares joint {name!r} twice; give every joint its own name")
        ends = []
        for tag in ("parent", "child"):
            el = j.find(tag)
            link = el.get("link") if el is not None else None
            if link is None:
                raise _fail(path, f"joint {name!r} has no <{tag} link=...>; fix the URDF")
            if link not in children:
                raise _fail(path, f"joint {name!r} names {tag} link {link!r}, which the URDF does not declare; fix it")
            ends.append(link)
        parent, child = ends
        if child in parent_of:
            raise _fail(path, f"link {child!r} is the child of joints {parent_of[child]!r} and {name!r}; a URDF is a "
                              "tree: give each link one parent")
        joints[name] = j
        parent_of[child] = name
        children[parent].append(name)
    roots = [name for name in links if name not in parent_of]
    if len(roots) != 1:
        what = f"{len(roots)} separate trees (roots {', '.join(roots)})" if roots else "a loop (no root link)"
        raise _fail(path, f"its links form {what}; vpdrake needs one tree from the arm's base link: join or remove "
                          "them")
    base = roots[0]
    if base == "world":
        raise _fail(path, "its root link is 'world' (the arm fixed to the world); remove the world link and its joint: "
                          "the cell places the base (robot_base_xyzrpy)")

    def chain_to(link: str) -> list[str]:
        out = []
        while link in parent_of:
            out.append(parent_of[link])
            link = joints[parent_of[link]].find("parent").get("link")
        return out[::-1]

    def movable(name: str) -> bool:
        return joints[name].get("type") != "fixed"

    flange = next((n for n in FLANGE_NAMES if n in children), None)
    if flange is None:
        leaves = [n for n in links if not children[n] and any(movable(j) for j in chain_to(n))]
        if len(leaves) > 1:
            raise _fail(path, f"its tree branches (leaf links {', '.join(leaves)} each follow a movable joint) and no "
                              f"link is named {' or '.join(FLANGE_NAMES)}; vpdrake plans for one serial chain of 6 "
                              "revolute joints: remove the branches or name the flange link tool0")
        if not leaves:
            raise _fail(path, "has no movable joint; vpdrake plans for 6-axis arms: pass an arm's URDF")
        flange = leaves[0]
    path_joints = chain_to(flange)
    on_chain = set(path_joints)
    for name, j in joints.items():
        if movable(name) and name not in on_chain:
            raise _fail(path, f"joint {name!r} (to link {j.find('child').get('link')!r}) branches off the chain "
                              f"{base} -> {flange}; vpdrake plans for one serial chain of 6 revolute joints: remove "
                              f"the branch or make {name!r} fixed")
    revolute = []
    for name in path_joints:
        kind = joints[name].get("type")
        if kind in _REFUSED:
            raise _fail(path, f"joint {name!r} {_REFUSED[kind]}")
        if kind not in ("revolute", "fixed"):
            raise _fail(path, f"joint {name!r} has type {kind!r}; URDF joints are revolute, fixed, continuous, "
                              "prismatic, floating or planar, and vpdrake's arms have 6 revolute ones")
        if kind == "revolute":
            if joints[name].find("mimic") is not None:
                raise _fail(path, f"joint {name!r} mimics another (coupled joints); vpdrake plans for 6 independent "
                                  "revolute joints: remove the <mimic>")
            revolute.append(name)
    if len(revolute) not in DOFS:
        raise _fail(path, f"vpdrake plans for 6- and 7-axis arms; this chain ({base} -> {flange}) has {len(revolute)} "
                          f"joint{'s' if len(revolute) != 1 else ''} ({', '.join(revolute) or 'none'}): pass a 6- or "
                          "7-axis arm's URDF (or make the extra joints fixed)")
    lower, upper, velocity = [], [], []
    for name in revolute:
        lim = joints[name].find("limit")
        if lim is None:
            raise _fail(path, f"joint {name!r} has no <limit>; add <limit lower=\"...\" upper=\"...\" "
                              "velocity=\"...\" effort=\"...\"/> (rad, rad/s): vpdrake plans within the joint limits")
        for key, unit in (("lower", "rad"), ("upper", "rad"), ("velocity", "rad/s")):
            if lim.get(key) is None:
                raise _fail(path, f"joint {name!r}: its <limit> has no {key}; add {key}=\"...\" ({unit}): vpdrake "
                                  "plans within the joint limits and times moves at the speed limits")
        lo, hi, v = (_number(lim.get(k), path, f"joint {name!r}: its limit {k}")
                     for k in ("lower", "upper", "velocity"))
        if lo >= hi:
            raise _fail(path, f"joint {name!r}: its limit lower {lo:g} is not below upper {hi:g} rad; fix the URDF")
        if v <= 0:
            raise _fail(path, f"joint {name!r}: its limit velocity is {v:g}; give its speed limit in rad/s (> 0)")
        lower.append(lo), upper.append(hi), velocity.append(v)
    meshes = _meshes(robot, path)
    try:
        tree = load_urdf_tree(path)
    except (ValueError, TypeError, AttributeError) as e:
        raise _fail(path, f"vpdrake cannot read it ({e.__class__.__name__}: {str(e).splitlines()[0]}); fix the "
                          "URDF") from None
    by_name = {j.name: j for j in tree.joints}
    steps = []
    for name in path_joints:
        j = by_name[name]
        axis = None
        if j.type == "revolute":
            norm = float(np.linalg.norm(j.axis))
            if not math.isfinite(norm) or norm < 1e-12:
                raise _fail(path, f"joint {name!r} has axis {tuple(j.axis)}; give it a non-zero <axis xyz>")
            axis = j.axis / norm
        steps.append((j.X_PJ, axis))
    wrist = joints[revolute[-1]].find("child").get("link")
    label = robot.get("name") or path.stem
    return UrdfChain(path, label, base, flange, wrist, tuple(revolute), tuple(lower), tuple(upper), tuple(velocity),
                     tuple(steps), meshes)


def _check_with_drake(chain: UrdfChain) -> None:
    """Drake parses the URDF with its geometry (as the cell will) or says why not: one line."""
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    plant, scene_graph = MultibodyPlant(0.0), SceneGraph()   # the plant keeps a pointer: hold it while it lives
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    try:
        Parser(plant).AddModels(str(chain.path))
        plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(chain.base))
        plant.Finalize()
    except RuntimeError as e:
        msg = " ".join(str(e).split())
        raise _fail(chain.path, f"Drake cannot load it ({msg}); fix the URDF") from None


def fit_opw(serial: SerialChain, lower: tuple[float, ...], upper: tuple[float, ...],
            drake_fk) -> OPWKinematics | None:
    """The OPW parameters of a chain whose zero configuration shows the OPW form (opw.py's module doc), or None.

    From the joint axes u_i and origins o_i at q = 0 (base frame): joint 1's axis is B's z axis, joints 2 and 3
    parallel and horizontal, joint 4 perpendicular to them, 5 to 4, 6 to 5, axes 4, 5 and 6 meeting in one
    point (the spherical wrist) and the flange's z axis along joint 6's. Each sign choice the axes leave open is
    tried (the fit nearest the usual convention is kept); parameters are accepted only if their FK equals
    `drake_fk` (configurations (n,6) -> (n,4,4)) to OPW_FIT_TOL on OPW_FIT_SAMPLES configurations over +-2 pi
    (Halton points: deterministic).
    """
    X0, U, O = serial.frames(np.zeros((1, DOF)))
    X0, u, o = X0[0], U[0], O[0]
    tol = _GEOMETRY_TOL
    z = np.array([0.0, 0.0, 1.0])
    R_F0, p_F0 = X0[:3, :3], X0[:3, 3]
    if abs(abs(u[0] @ z) - 1.0) > tol or np.linalg.norm(o[0][:2]) > tol or abs(abs(u[5] @ R_F0[:, 2]) - 1.0) > tol:
        return None
    s1, s6 = float(np.sign(u[0] @ z)), float(np.sign(u[5] @ R_F0[:, 2]))
    # Wrist centre: the point nearest axes 4, 5, 6 (least squares; 4 and 5 are never parallel in OPW form).
    P = [np.eye(3) - np.outer(u[i], u[i]) for i in (3, 4, 5)]
    try:
        C = np.linalg.solve(sum(P), sum(Pi @ o[i] for Pi, i in zip(P, (3, 4, 5))))
    except np.linalg.LinAlgError:
        return None
    if max(np.linalg.norm(Pi @ (C - o[i])) for Pi, i in zip(P, (3, 4, 5))) > tol:
        return None                                       # not a spherical wrist
    d = p_F0 - C
    c4 = float(d @ R_F0[:, 2])
    if np.linalg.norm(d - c4 * R_F0[:, 2]) > tol:
        return None                                       # the flange is off joint 6's axis
    checks = _halton_q(OPW_FIT_SAMPLES)
    reference = drake_fk(checks)
    fits: list[OPWKinematics] = []
    for s2 in (1.0, -1.0):
        w2 = s2 * u[1]
        if abs(w2[2]) > tol or abs(abs(u[2] @ w2) - 1.0) > tol:
            return None
        s3 = float(np.sign(u[2] @ w2))
        t1 = math.atan2(-w2[0], w2[1])
        R1 = _rz(np.array(t1))
        o2, o3, Cl = R1.T @ o[1], R1.T @ o[2], R1.T @ C
        a1, c1 = float(o2[0]), float(o2[2])
        dx, dz = float(o3[0] - a1), float(o3[2] - c1)
        c2, t2 = math.hypot(dx, dz), math.atan2(dx, dz)
        for s4 in (1.0, -1.0):
            w4 = R1.T @ (s4 * u[3])
            if abs(w4[1]) > tol:
                return None
            t23 = math.atan2(w4[0], w4[2])
            R2 = R1 @ _ry(np.array(t23))
            for s5 in (1.0, -1.0):
                w5 = R2.T @ (s5 * u[4])
                if abs(w5[2]) > tol:
                    return None
                t4 = math.atan2(-w5[0], w5[1])
                R3 = R2 @ _rz(np.array(t4))
                w6 = R3.T @ (s6 * u[5])
                if abs(w6[1]) > tol:
                    return None
                t5 = math.atan2(w6[0], w6[2])
                M = (R3 @ _ry(np.array(t5))).T @ R_F0
                if abs(M[2, 2] - 1.0) > tol:
                    continue
                t6 = math.atan2(M[1, 0], M[0, 0])
                ex, ez = float(Cl[0] - a1 - c2 * math.sin(t2)), float(Cl[2] - c1 - c2 * math.cos(t2))
                a2 = ex * math.cos(t23) - ez * math.sin(t23)
                c3 = ex * math.sin(t23) + ez * math.cos(t23)
                lengths = {k: 0.0 if abs(x) < 1e-12 else x                  # rounding left by the rotations
                           for k, x in zip(("a1", "a2", "b", "c1", "c2", "c3", "c4"),
                                           (a1, a2, float(Cl[1]), c1, c2, c3, c4))}
                theta0 = (t1, t2, t23 - t2, t4, t5, t6)
                try:
                    kin = OPWKinematics(**lengths,
                                        offsets=tuple(0.0 if abs(t) < 1e-12 else -t for t in theta0),
                                        sign_corrections=tuple(int(s) for s in (s1, s2, s3, s4, s5, s6)),
                                        q_lower=lower, q_upper=upper)
                except ValueError:
                    continue
                if np.abs(kin.fk_batch(checks) - reference).max() < OPW_FIT_TOL:
                    fits.append(kin)
    # Every fit is exact; the one nearest the usual convention (forearm c3 > 0, fewest offsets) is kept.
    return min(fits, key=lambda k: (k.c3 <= 0, sum(abs(o) > 1e-12 for o in k.offsets)), default=None)


def _halton_q(n: int, dof: int = DOF) -> np.ndarray:
    from vpdrake.robot.numeric_ik import _halton

    return -2.0 * math.pi + 4.0 * math.pi * _halton(n, dof)


def arm_from_urdf(path: str | Path, kinematics: str = "auto") -> RobotModel:
    """The RobotModel of a 6-axis arm's URDF (module doc); kinematics "auto" (OPW where it fits, else numeric),
    "opw" (VpdrakeError where it does not fit) or "numeric"."""
    if kinematics not in ("auto", "opw", "numeric"):
        raise ValueError(f"kinematics must be auto, opw or numeric, not {kinematics!r}")
    chain = read_urdf_chain(path)
    _check_with_drake(chain)
    serial = SerialChain(list(chain.steps))
    try:
        numeric = NumericKinematics(chain.path, chain.base, chain.flange, chain.joint_names, serial,
                                    chain.lower, chain.upper)
    except (RuntimeError, ValueError) as e:
        raise _fail(chain.path, f"Drake cannot use its chain ({' '.join(str(e).split())}); fix the URDF") from None
    # vpdrake's reading of the chain (numpy, for the IK's descent) must be Drake's.
    dof = len(chain.joint_names)
    probe = _halton_q(64, dof)
    if np.abs(serial.fk(probe) - numeric.fk_batch(probe)).max() > 1e-10:
        raise _fail(chain.path, "vpdrake's reading of its joint origins disagrees with Drake's; check the <origin> "
                                "and <axis> elements (numbers, units)")
    lo, hi = np.asarray(chain.lower), np.asarray(chain.upper)
    home = np.clip(np.zeros(dof), lo, hi)
    kin: OPWKinematics | NumericKinematics = numeric
    opw = None if kinematics == "numeric" or dof != DOF else fit_opw(serial, chain.lower, chain.upper,
                                                                     numeric.fk_batch)
    if kinematics == "opw" and opw is None:
        raise _fail(chain.path, "its chain is not of the OPW form (spherical wrist, ortho-parallel base); load it "
                                "with numeric kinematics")
    if opw is not None:
        kin = opw
    # The shoulder point and reach bound of the cell's sanity checks (OPW's closed-form ones, or the chain's).
    shoulder = np.asarray(kin.shoulder_point(float(home[0])))
    bound = kin.flange_reach_bound(float(home[0]))
    rng = np.random.default_rng(0)
    samples = rng.uniform(lo, hi, size=(REACH_SAMPLES, dof))
    reach = float(np.linalg.norm(serial.fk(samples)[:, :3, 3] - shoulder, axis=1).max())
    kind = "closed-form OPW" if opw is not None else "numeric IK (robot/numeric_ik.py)"
    return RobotModel(
        name=str(chain.path), label=chain.label, maker="", controller="", urdf_path=chain.path, kinematics=kin,
        joint_names=chain.joint_names, q_lower=chain.lower, q_upper=chain.upper, v_max=chain.velocity,
        a_max=(DEFAULT_ACCEL_RAD_S2,) * dof, q_home=tuple(float(x) for x in home), reach_m=reach, payload_kg=0.0,
        shoulder_B=tuple(float(x) + 0.0 for x in shoulder), flange_reach_m=float(bound),
        base_link=chain.base, flange_link=chain.flange, wrist_link=chain.wrist,
        source=(f"URDF {chain.path.name} read by vpdrake.robot.urdf_arm: {kind}; limits and speeds the URDF's, "
                f"acceleration {DEFAULT_ACCEL_RAD_S2:g} rad/s^2 assumed, home the zero configuration clipped into the "
                "limits, reach sampled, payload unknown (0), no controller (set the cell's controller)"),
        files=(chain.path, *chain.meshes))
