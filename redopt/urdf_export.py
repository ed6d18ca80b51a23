"""Writing URDF: any :class:`~redopt.robot.Robot` as a file that pinocchio, MuJoCo, adam-robotics,
yourdfpy and :func:`redopt.urdf.load_urdf` read.

Link ``link0`` (the base, the world) to ``link<n>``, one joint per chain joint (origins from
:meth:`~redopt.chain.Chain.joint_origins`, axes, limits, effort 0: the file carries no dynamics; each
moving link has a placeholder mass so that simulators load it), the hand as link ``hand`` on a
fixed joint, and every capsule as a cylinder with a sphere at each end (a zero-length capsule as a
sphere). Loading the file back gives the same frame origins, hand pose and capsules to rounding.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from .errors import ValueRangeError

if TYPE_CHECKING:
    from .robot import Link, Robot

__all__ = ["write_urdf", "link_capsules", "matrix_rpy", "HAND_LINK", "PLACEHOLDER_MASS"]

Array = NDArray[np.float64]

PLACEHOLDER_INERTIA = 1e-6
_RIGID_TOL = 1e-9  # [m] a segment capsule's ends must keep their place in its frame to this
_ZERO_LENGTH = 1e-12  # [m] a capsule shorter than this is written as a sphere
HAND_LINK = "hand"
"""Name of the hand link :func:`write_urdf` writes (the tip to pass when loading the file back)."""
PLACEHOLDER_MASS = 1e-3
"""[kg] The mass :func:`write_urdf` gives every moving link (with inertia 1e-6 kg m^2 about each
axis), so that simulators load the file: not the robot's dynamics."""


def write_urdf(robot: Robot, path: str | Path) -> Path:
    """Write ``robot`` as a URDF file (see the module docstring) and return its path.

    Links ``link0`` .. ``link<n>`` and ``hand`` (:data:`HAND_LINK`), the chain's joint names (or
    ``joint1`` .. when they are not distinct), every capsule as a cylinder with two end spheres in
    its link's frame. ``load_urdf(path, tip="hand")`` gives the robot back: the same frame origins,
    hand pose, limits and capsules (the intermediate frames' rotations may differ by the joint
    offsets, which the file folds into the joint origins).
    """
    chain = robot.chain
    n = chain.dof
    origins, tip = chain.joint_origins()
    joint_names = list(chain.joint_names)
    if len(set(joint_names)) != n or "hand_joint" in joint_names:
        joint_names = [f"joint{k + 1}" for k in range(n)]
    root = ET.Element("robot", name=robot.name)
    root.append(ET.Comment(" written by redopt: kinematics, limits and collision capsules; no dynamics "))
    links = [ET.SubElement(root, "link", name=f"link{k}") for k in range(n + 1)]
    for link in links[1:]:  # a placeholder mass: simulators (MuJoCo) refuse massless moving links
        inertial = ET.SubElement(link, "inertial")
        ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")  # optional, but adam needs it
        ET.SubElement(inertial, "mass", value=_number(PLACEHOLDER_MASS))
        ET.SubElement(inertial, "inertia", ixx=_number(PLACEHOLDER_INERTIA), ixy="0", ixz="0",
                      iyy=_number(PLACEHOLDER_INERTIA), iyz="0", izz=_number(PLACEHOLDER_INERTIA))  # fmt: skip
    for k in range(n):
        joint = ET.SubElement(
            root, "joint", name=joint_names[k], type="prismatic" if chain.prismatic[k] else "revolute"
        )
        _write_origin(joint, origins[k])
        ET.SubElement(joint, "parent", link=f"link{k}")
        ET.SubElement(joint, "child", link=f"link{k + 1}")
        ET.SubElement(joint, "axis", xyz=_numbers(chain.axes[k]))
        ET.SubElement(
            joint,
            "limit",
            lower=_number(robot.lower[k]),
            upper=_number(robot.upper[k]),
            velocity=_number(robot.velocity_limit[k]),
            effort="0",
        )
    ET.SubElement(root, "link", name=HAND_LINK)
    hand = ET.SubElement(root, "joint", name="hand_joint", type="fixed")
    _write_origin(hand, tip)
    ET.SubElement(hand, "parent", link=f"link{n}")
    ET.SubElement(hand, "child", link=HAND_LINK)
    for capsule, a, b in link_capsules(robot):
        _write_capsule(links[capsule.end], a, b, capsule.radius, capsule.name)
    ET.indent(root)
    file = Path(path)
    ET.ElementTree(root).write(file, encoding="utf-8", xml_declaration=True)
    return file


def link_capsules(robot: Robot) -> list[tuple[Link, Array, Array]]:
    """Each capsule (``Robot.links``, in order) with its segment's end points a, b [m] in the frame of
    the URDF link ``link<Link.end>`` that :func:`write_urdf` writes (where it hangs its geometry)."""
    chain = robot.chain
    T = chain.frames(robot.random_configurations(np.random.default_rng(0), 8))
    out = []
    for link in robot.links:
        e = link.end
        to_link = chain.base if e == 0 else chain.after[e - 1]  # internal frame e -> URDF link e
        ends = [np.asarray(p, float) for p in link.points]
        if link.start != link.end:  # the start point lives in another frame: express it in frame e
            world = T[:, link.start, :3, :3] @ ends[0] + T[:, link.start, :3, 3]
            local = np.einsum("sji,sj->si", T[:, e, :3, :3], world - T[:, e, :3, 3])
            if np.ptp(local, axis=0).max() > _RIGID_TOL:
                raise ValueRangeError(
                    f"capsule {link.name!r}: its ends do not keep their distance (a prismatic joint between "
                    "frames): a URDF link cannot carry it"
                )
            ends[0] = local[0]
        a, b = (to_link[:3, :3] @ p + to_link[:3, 3] for p in ends)
        out.append((link, a, b))
    return out


def _write_capsule(link: ET.Element, a: Array, b: Array, radius: float, name: str) -> None:
    axis = b - a
    length = float(np.linalg.norm(axis))
    if length > _ZERO_LENGTH:
        pose = np.eye(4)
        pose[:3, :3] = _z_to(axis / length)
        pose[:3, 3] = 0.5 * (a + b)
        c = ET.SubElement(link, "collision", name=name)
        _write_origin(c, pose)
        ET.SubElement(ET.SubElement(c, "geometry"), "cylinder", radius=_number(radius), length=_number(length))
    for i, end in enumerate((a, b) if length > _ZERO_LENGTH else (a,)):
        c = ET.SubElement(link, "collision", name=f"{name}_end{i + 1}" if length > _ZERO_LENGTH else name)
        ET.SubElement(c, "origin", xyz=_numbers(end), rpy="0 0 0")
        ET.SubElement(ET.SubElement(c, "geometry"), "sphere", radius=_number(radius))


def _write_origin(parent: ET.Element, T: Array) -> None:
    ET.SubElement(parent, "origin", xyz=_numbers(T[:3, 3]), rpy=_numbers(matrix_rpy(T[:3, :3])))


def _number(x: float) -> str:
    """Shortest text that reads back as the same float; rounding noise below 1e-15 as 0."""
    return "0" if abs(x) < 1e-15 else repr(float(x))


def _numbers(xs: Sequence[float] | Array) -> str:
    return " ".join(_number(x) for x in xs)


def matrix_rpy(R: Array) -> Array:
    """Roll, pitch, yaw [rad] of a rotation matrix (URDF's convention, the inverse of
    :func:`redopt.chain.rpy_matrix`); at pitch +-pi/2 the yaw is 0."""
    R = np.asarray(R, float)
    cos_pitch = math.hypot(R[0, 0], R[1, 0])
    pitch = math.atan2(-R[2, 0], cos_pitch)
    if cos_pitch > 1e-9:
        return np.array([math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])])
    if R[2, 0] < 0:  # pitch = +pi/2: R[0, 1] = sin(roll - yaw), R[1, 1] = cos(roll - yaw)
        return np.array([math.atan2(R[0, 1], R[1, 1]), pitch, 0.0])
    return np.array([math.atan2(-R[0, 1], R[1, 1]), pitch, 0.0])  # pitch = -pi/2


def _z_to(d: Array) -> Array:
    """A rotation that takes the z axis to the unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    s, c = float(np.linalg.norm(v)), float(d[2])
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = v / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * (K @ K)
