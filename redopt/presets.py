"""Robot presets and ``load_robot``: the PA10-7C of the paper, an n-link planar arm, the Franka
Panda and the KUKA LBR iiwa 14 R820, written from their published kinematic parameters (joint
origins, axes, limits), so that none needs a download; and URDF files by path.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .chain import Chain, transform
from .checks import as_vector, require_positive
from .dh import DHTable
from .errors import UnknownNameError, ValueRangeError
from .robot import LinkCapsule, Robot

__all__ = [
    "PRESETS",
    "load_robot",
    "pa10",
    "planar",
    "panda",
    "iiwa14",
    "MAX_PLANAR_LINKS",
    "MAX_LINK_LENGTH",
    "MAX_RADIUS",
]

_DEG = np.pi / 180.0
MAX_PLANAR_LINKS = 64
"""Most links of a ``planar`` arm (its set-up cost grows with n^3)."""
MAX_LINK_LENGTH = 10.0
"""Longest link of a ``planar`` arm [m]."""
MAX_RADIUS = 1.0
"""Largest capsule radius of a ``planar`` arm [m]."""


def pa10() -> Robot:
    """Mitsubishi PA10-7C with the DH table, limits and capsules of docs/method.md section 1.

    At q = 0 the arm points straight up with the flange at (0, 0, 1.317) m. Capsule radii: base
    column 0.08 m, upper arm and forearm 0.06 m, wrist 0.045 m. Joint speed 180 deg/s.
    """
    return Robot(
        name="PA10-7C",
        chain=DHTable(
            d=(0.317, 0.0, 0.450, 0.0, 0.480, 0.0, 0.070),
            a=(0.0,) * 7,
            alpha=tuple(x * _DEG for x in (-90, 90, -90, 90, -90, 90, 0)),
        ),
        lower=[-x * _DEG for x in (177, 94, 174, 137, 255, 165, 255)],
        upper=[x * _DEG for x in (177, 94, 174, 137, 255, 165, 255)],
        velocity_limit=[180 * _DEG] * 7,
        link_radii=(0.08, 0.06, 0.06, 0.045),
        point_names=("elbow", "wrist"),
        link_names=("base", "upper_arm", "forearm", "wrist"),
    )


def planar(n: int, lengths: Sequence[float] | None = None, radius: float = 0.03) -> Robot:
    """An n-link planar arm in the x-y plane (task rows x, y), joints within +-pi, 2 rad/s.

    Args:
        n: Number of links, 1 .. MAX_PLANAR_LINKS (64).
        lengths: Link lengths [m], each in (0, 10]; default 1/n each (reach 1 m).
        radius: Capsule radius of every link [m], in [0, 1].
    """
    try:
        whole = int(n) == n
    except (TypeError, ValueError, OverflowError):
        whole = False
    if not whole or not 1 <= n <= MAX_PLANAR_LINKS:
        raise ValueRangeError(f"n: expected a whole number of links in [1, {MAX_PLANAR_LINKS}], got {n!r}")
    n = int(n)
    L = as_vector(lengths if lengths is not None else [1.0 / n] * n, n, "lengths")
    for i, x in enumerate(L):
        require_positive(x, f"lengths[{i}]")
        if x > MAX_LINK_LENGTH:
            raise ValueRangeError(f"lengths[{i}]: expected a link length in (0, {MAX_LINK_LENGTH:g}] m, got {x}")
    if require_positive(radius, "radius", allow_zero=True) > MAX_RADIUS:
        raise ValueRangeError(f"radius: expected a capsule radius in [0, {MAX_RADIUS:g}] m, got {radius}")
    return Robot(
        name=f"planar{n}",
        chain=DHTable(d=(0.0,) * n, a=tuple(L.tolist()), alpha=(0.0,) * n),
        lower=[-np.pi] * n,
        upper=[np.pi] * n,
        velocity_limit=[2.0] * n,
        link_radii=[require_positive(radius, "radius", allow_zero=True)] * n,
        task_rows=(0, 1),
    )


def panda() -> Robot:
    """Franka Emika Panda (FR3's predecessor) with its hand: the joint origins, axes, position and
    velocity limits of Franka's published description (franka_description, panda_arm.xacro), the
    hand point at the fingertip centre (TCP, 0.1034 m past the hand's base, which sits 0.107 m past
    the flange and is turned -45 deg about z), and one capsule per collision cylinder of Franka's
    collision model (each cylinder with its two end spheres, radii 0.09 m on the arm).

    At q = 0 the arm is upright (shoulder at 0.333 m, elbow offset 0.0825 m); the usual ready
    pose is q = (0, -45, 0, -135, 0, 90, 45) deg.
    """
    half_pi = np.pi / 2
    origins = [
        transform((0, 0, 0.333)),
        transform(rpy=(-half_pi, 0, 0)),
        transform((0, -0.316, 0), (half_pi, 0, 0)),
        transform((0.0825, 0, 0), (half_pi, 0, 0)),
        transform((-0.0825, 0.384, 0), (-half_pi, 0, 0)),
        transform(rpy=(half_pi, 0, 0)),
        transform((0.088, 0, 0), (half_pi, 0, 0)),
    ]
    hand = transform((0, 0, 0.107), (0, 0, -np.pi / 4))  # link7 -> hand
    tcp = hand @ transform((0, 0, 0.1034))

    def in_link7(p: Sequence[float]) -> tuple[float, float, float]:
        x = hand[:3, :3] @ np.asarray(p, float) + hand[:3, 3]
        return (float(x[0]), float(x[1]), float(x[2]))

    capsules = [
        LinkCapsule("link0", 0, (-0.09, 0, 0.06), (-0.06, 0, 0.06), 0.09),
        LinkCapsule("link1", 1, (0, 0, -0.333), (0, 0, -0.05), 0.09),
        LinkCapsule("link2", 2, (0, 0, -0.06), (0, 0, 0.06), 0.09),
        LinkCapsule("link3", 3, (0, 0, -0.22), (0, 0, -0.07), 0.09),
        LinkCapsule("link4", 4, (0, 0, -0.06), (0, 0, 0.06), 0.09),
        LinkCapsule("link5", 5, (0, 0, -0.31), (0, 0, -0.21), 0.09),
        LinkCapsule("link5_front", 5, (0, 0.08, -0.2), (0, 0.08, -0.06), 0.055),
        LinkCapsule("link6", 6, (0, 0, -0.07), (0, 0, 0.01), 0.08),
        LinkCapsule("link7", 7, (0, 0, -0.06), (0, 0, 0.08), 0.07),
        LinkCapsule("hand", 7, in_link7((0, -0.075, 0.03)), in_link7((0, 0.075, 0.03)), 0.05),
        LinkCapsule("fingers", 7, in_link7((0, 0, 0.0734)), in_link7((0, 0, 0.0884)), 0.03),
    ]
    return Robot(
        name="Panda",
        chain=Chain.from_joints(origins, [(0, 0, 1)] * 7, tip=tcp, names=tuple(f"panda_joint{k}" for k in range(1, 8))),
        lower=[-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973],
        upper=[2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973],
        velocity_limit=[2.175] * 4 + [2.61] * 3,
        capsules=capsules,
        point_names=("shoulder", "elbow", "forearm", "wrist"),
    )


def iiwa14() -> Robot:
    """KUKA LBR iiwa 14 R820: the standard DH table of its published dimensions (shoulder 0.36 m,
    upper arm 0.42 m, forearm 0.40 m, flange 0.126 m past the wrist), the data sheet's axis ranges
    (+-170, 120, 170, 120, 170, 120, 175 deg) and speeds (85, 85, 100, 75, 130, 135, 135 deg/s), and
    capsules on its four segments sized to the arm (radii 0.09, 0.075, 0.07, 0.06 m). At q = 0 it
    points straight up with the flange at (0, 0, 1.306) m. Hand point: the flange centre.
    """
    ranges = (170, 120, 170, 120, 170, 120, 175)
    return Robot(
        name="LBR iiwa 14 R820",
        chain=DHTable(
            d=(0.36, 0.0, 0.42, 0.0, 0.40, 0.0, 0.126),
            a=(0.0,) * 7,
            alpha=tuple(x * _DEG for x in (-90, 90, 90, -90, -90, 90, 0)),
        ),
        lower=[-x * _DEG for x in ranges],
        upper=[x * _DEG for x in ranges],
        velocity_limit=[x * _DEG for x in (85, 85, 100, 75, 130, 135, 135)],
        link_radii=(0.09, 0.075, 0.07, 0.06),
        point_names=("elbow", "wrist"),
        link_names=("base", "upper_arm", "forearm", "wrist"),
    )


PRESETS: dict[str, Callable[[], Robot]] = {
    "pa10": pa10,
    "planar": lambda: planar(3),
    "panda": panda,
    "iiwa14": iiwa14,
}
"""Preset robots by name (``planar`` with its defaults: 3 links)."""


def load_robot(name_or_path: str | Path, tip: str | None = None) -> Robot:
    """A preset by name (``pa10``, ``planar``, ``panda``, ``iiwa14``) or a URDF file by path.

    ``tip`` names the URDF link that carries the hand point (default: the chain's single leaf);
    presets take no tip. Joint limits, velocity limits and collision capsules come from the file
    (see :func:`redopt.urdf.load_urdf`).
    """
    text = str(name_or_path)
    if text in PRESETS and not Path(text).is_file():
        if tip is not None:
            raise ValueRangeError(f"tip: presets have a fixed hand point; tip applies to URDF files, got {tip!r}")
        return PRESETS[text]()
    if text.lower().endswith(".urdf") or Path(text).is_file():
        from .urdf import load_urdf

        return load_urdf(text, tip=tip)
    raise UnknownNameError(f"robot: unknown preset {text!r} and no such URDF file; allowed: {', '.join(PRESETS)}")
