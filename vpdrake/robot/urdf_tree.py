"""A URDF's kinematic tree and visual shapes (numpy, no Drake): parent -> child transforms per joint, like
ROS's robot_state_publisher, so a log can carry the robot exactly as the committed URDF describes it.

Supports what models/ur10e/ur10e.urdf uses: revolute / continuous / fixed joints, cylinder / box /
sphere visuals with named materials. Transforms are 4x4, X_PC = pose of the child link in its parent.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

MOVABLE = ("revolute", "continuous")
_GREY = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True)
class Joint:
    """One URDF joint: parent and child link, origin X_PJ (4x4) and axis (3,) in the joint frame."""

    name: str
    type: str
    parent: str
    child: str
    X_PJ: np.ndarray
    axis: np.ndarray


@dataclass(frozen=True)
class Visual:
    """One visual shape in its link frame: kind (cylinder, box, sphere), size (m), pose X_LG and colour."""

    link: str
    name: str
    kind: str
    size: tuple[float, ...]   # cylinder (radius, length), box (x, y, z), sphere (radius,)
    X_LG: np.ndarray
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class UrdfTree:
    """The robot's links (root first), joints in tree order (each parent before its children) and visuals."""

    name: str
    root: str
    joints: tuple[Joint, ...]
    visuals: tuple[Visual, ...]

    @property
    def movable(self) -> tuple[str, ...]:
        """Names of the movable joints, in tree order (the order of the q columns below)."""
        return tuple(j.name for j in self.joints if j.type in MOVABLE)

    def joint_transforms(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """X_PC per child link (n,4,4) for joint positions q (n, n_movable) rad, columns in `movable` order."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if q.shape[1] != len(self.movable):
            raise ValueError(f"q needs {len(self.movable)} columns ({', '.join(self.movable)}), got {q.shape}")
        out = {}
        col = 0
        for j in self.joints:
            if j.type in MOVABLE:
                out[j.child] = j.X_PJ @ _axis_rotation(j.axis, q[:, col])
                col += 1
            else:
                out[j.child] = np.broadcast_to(j.X_PJ, (len(q), 4, 4)).copy()
        return out

    def link_poses(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """X_RL per link (n,4,4) in the root link's frame for joint positions q (n, n_movable) rad."""
        rel = self.joint_transforms(q)
        n = len(np.atleast_2d(q))
        poses = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4)).copy()}
        for j in self.joints:  # tree order: the parent's pose is known
            poses[j.child] = poses[j.parent] @ rel[j.child]
        return poses


def _axis_rotation(axis: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(n,4,4) rotations by `angles` (n,) rad about the unit `axis` (Rodrigues)."""
    k = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    a = np.asarray(angles, dtype=float)[:, None, None]
    out = np.zeros((len(angles), 4, 4))
    out[:, :3, :3] = np.eye(3) + np.sin(a) * K + (1.0 - np.cos(a)) * (K @ K)
    out[:, 3, 3] = 1.0
    return out


def _origin(el: ET.Element | None) -> np.ndarray:
    """4x4 of a URDF <origin xyz rpy> (R = Rz(yaw) Ry(pitch) Rx(roll)); identity when absent."""
    X = np.eye(4)
    if el is None:
        return X
    xyz = [float(v) for v in el.get("xyz", "0 0 0").split()]
    r, p, y = (float(v) for v in el.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    X[:3, :3] = (np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
                 @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]]))
    X[:3, 3] = xyz
    return X


def _shape(geometry: ET.Element) -> tuple[str, tuple[float, ...]] | None:
    """(kind, size) of a <geometry>, None for shapes the log does not draw (meshes)."""
    if (c := geometry.find("cylinder")) is not None:
        return "cylinder", (float(c.get("radius")), float(c.get("length")))
    if (b := geometry.find("box")) is not None:
        return "box", tuple(float(v) for v in b.get("size").split())
    if (s := geometry.find("sphere")) is not None:
        return "sphere", (float(s.get("radius")),)
    return None


def _rgba(material: ET.Element | None, named: dict[str, tuple[float, ...]]) -> tuple[float, float, float, float]:
    """A visual's colour: its own <color>, else its named material's, else grey."""
    if material is None:
        return _GREY
    color = material.find("color")
    if color is not None:
        return tuple(float(v) for v in color.get("rgba").split())  # type: ignore[return-value]
    return named.get(material.get("name", ""), _GREY)  # type: ignore[return-value]


def load_urdf_tree(path: str | Path) -> UrdfTree:
    """Parse a URDF file into its tree (ValueError when it is not a single tree)."""
    robot = ET.parse(path).getroot()
    named = {m.get("name"): tuple(float(v) for v in m.find("color").get("rgba").split())
             for m in robot.findall("material") if m.find("color") is not None}
    links = [link.get("name") for link in robot.findall("link")]
    joints = []
    for j in robot.findall("joint"):
        axis = j.find("axis")
        joints.append(Joint(j.get("name"), j.get("type"), j.find("parent").get("link"), j.find("child").get("link"),
                            _origin(j.find("origin")),
                            np.array([float(v) for v in (axis.get("xyz") if axis is not None else "1 0 0").split()])))
    children = {j.child for j in joints}
    roots = [name for name in links if name not in children]
    if len(roots) != 1:
        raise ValueError(f"{path}: a URDF needs exactly one root link, found {roots}")
    ordered: list[Joint] = []
    frontier = [roots[0]]
    while frontier:  # breadth first from the root, so every parent comes before its children
        parent = frontier.pop(0)
        for j in joints:
            if j.parent == parent:
                ordered.append(j)
                frontier.append(j.child)
    if len(ordered) != len(joints):
        raise ValueError(f"{path}: joints not connected to the root {roots[0]!r}")
    visuals = []
    for link in robot.findall("link"):
        for v in link.findall("visual"):
            shape = _shape(v.find("geometry"))
            if shape is not None:
                visuals.append(Visual(link.get("name"), v.get("name", ""), shape[0], shape[1],
                                      _origin(v.find("origin")), _rgba(v.find("material"), named)))
    return UrdfTree(robot.get("name", ""), roots[0], tuple(ordered), tuple(visuals))
