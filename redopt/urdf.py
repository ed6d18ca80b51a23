"""Reading URDF: any serial arm in, as a :class:`~redopt.robot.Robot` (and, re-exported, writing it).

:func:`load_urdf` reads a file with yourdfpy (no parser of our own) and walks it from the root link
to the hand link (``tip``):

* fixed joints are folded into the transforms; ``revolute`` and ``prismatic`` joints move, and a
  ``continuous`` joint is a revolute one with limits -pi .. pi (its ``<limit>`` may give only a
  velocity); ``floating`` and ``planar`` joints and mimic joints on the way are errors;
* joint axes are normalised; position limits and velocity limits come from ``<limit>``, and a
  moving joint without a velocity limit (or with velocity 0) is an error: redopt's resolvers need
  every speed limit and a made-up one would change the results;
* collision geometry becomes capsules (:class:`~redopt.robot.LinkCapsule`) in the link frames: a
  cylinder the capsule along its axis between its end faces (which contains it), a box the
  smallest-volume capsule along its longest axis that contains it, a mesh a capsule fitted to its
  vertices (principal axis; radius the largest distance to that axis; the shortest segment that
  then holds every vertex), a sphere nothing when it lies inside a capsule of the same arm link
  (Franka-style cylinder + end-sphere models; to :data:`INSIDE_TOL`) and a zero-length capsule otherwise. A mesh that
  cannot be found or read is an error naming the file. Links reached through fixed joints belong
  to the arm link they hang from (a tool after the last joint belongs to the last link); links
  behind moving joints off the root-to-tip path (fingers) are left out, with a warning;
* visual geometry is kept for drawing only (:attr:`~redopt.robot.Robot.visuals`, what ``redopt show``
  draws): a :class:`~redopt.robot.Visual` per ``<visual>`` of a link on the chain (fixed links
  included, as for the capsules), its pose in the arm link's frame, a mesh by its resolved path
  (not read here), a box, cylinder or sphere by its size, and its material's colour; a visual
  mesh that cannot be found is dropped with a warning.

:func:`write_urdf` (in :mod:`redopt.urdf_export`, re-exported here) writes any Robot as URDF.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import site
import sys
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .chain import MAX_JOINTS, Chain
from .config import file_error
from .errors import ConfigError, ConfigRangeError, RedoptError, UnknownNameError, did_you_mean
from .robot import LinkCapsule, Robot, Visual
from .urdf_export import HAND_LINK, PLACEHOLDER_MASS, link_capsules, matrix_rpy, write_urdf

__all__ = [
    "load_urdf",
    "write_urdf",
    "link_capsules",
    "fit_capsule",
    "file_hashes",
    "matrix_rpy",
    "HAND_LINK",
    "INSIDE_TOL",
    "MAX_URDF_BYTES",
    "MAX_LINKS",
    "MAX_MESH_BYTES",
    "MAX_MESH_VERTICES",
    "MESH_TYPES",
    "PLACEHOLDER_MASS",
]

Array = NDArray[np.float64]

INSIDE_TOL = 1e-4
"""[m] A sphere that sticks out of a capsule of the same link by at most this counts as inside it
(files round their numbers: Franka's hand cylinder is turned by rpy 1.57, not pi/2, which moves its
ends 0.06 mm off its end spheres)."""


MAX_URDF_BYTES = 10 * 2**20
"""Largest URDF file read [bytes] (10 MiB; robot descriptions are far smaller)."""
MAX_LINKS = 1000
"""Most links (and most joints, and most collision elements) in a URDF file."""
MAX_MESH_BYTES = 50 * 2**20
"""Largest mesh file read for a capsule fit, or kept for drawing [bytes] (50 MiB)."""
MAX_MESH_VERTICES = 2_000_000
"""Most vertices of a collision mesh."""
MAX_CAPSULE_RADIUS = 1.0
"""[m] The largest ``radius`` of :func:`load_urdf`'s segment capsules."""
MAX_OFFSET = 100.0
"""[m] The farthest a joint origin may sit from its parent link's frame, and the largest size of a
collision shape or a prismatic joint's limit: a file beyond it is wrong, not a robot."""
MAX_ANGLE = 100.0
"""[rad] The largest |limit| of a revolute joint (about 16 turns)."""
MAX_JOINT_SPEED = 1e4
"""[rad/s or m/s] The largest velocity limit."""
MESH_TYPES = (".stl", ".obj", ".dae", ".ply", ".off", ".glb", ".gltf")
"""Mesh file types read (by name; no archives, which trimesh would unpack)."""


# -- reading --------------------------------------------------------------------------------------
def _read_xml(file: Path) -> Any:
    """The root element of a URDF file, parsed without entities: a regular file of at most
    MAX_URDF_BYTES, well-formed XML (no recovery), no DOCTYPE (so no entity declarations: neither
    expansion bombs nor external entities), a ``<robot>`` root of at most MAX_LINKS links and joints."""
    from lxml import etree

    if not file.exists():
        raise ConfigError(f"urdf: {file}: no such file")
    if not file.is_file():
        raise ConfigError(f"urdf: {file}: not a regular file")
    size = file.stat().st_size
    if size > MAX_URDF_BYTES:
        raise ConfigError(f"urdf: {file}: {size} bytes, more than the {MAX_URDF_BYTES} allowed for a URDF file")
    with open(file, "rb") as f:
        data = f.read(MAX_URDF_BYTES + 1)
    if re.search(rb"<!(DOCTYPE|ENTITY)", data.partition(b"<robot")[0]):  # before libxml2 sees the entities
        raise ConfigError(f"urdf: {file}: a <!DOCTYPE> (with entity declarations) is not allowed in a URDF file")
    parser = etree.XMLParser(
        resolve_entities=False,
        no_network=True,
        huge_tree=False,
        load_dtd=False,
        dtd_validation=False,
        remove_blank_text=True,
        remove_comments=True,
        remove_pis=True,
    )
    try:
        root = etree.fromstring(data, parser) if data.strip() else None
    except etree.XMLSyntaxError as e:
        reason = " ".join(str(e).split())
        raise ConfigError(f"urdf: {file}: cannot read it as URDF: not well-formed XML: {reason[:200]}") from e
    if root is None:
        raise ConfigError(f"urdf: {file}: cannot read it as URDF: the file is empty")
    docinfo = root.getroottree().docinfo
    if docinfo.doctype or docinfo.internalDTD is not None:
        raise ConfigError(f"urdf: {file}: a <!DOCTYPE> (with entity declarations) is not allowed in a URDF file")
    if root.tag != "robot":
        raise ConfigError(f"urdf: {file}: expected a <robot> root element, got <{str(root.tag)[:40]}>")
    for tag in ("link", "joint"):
        count = len(root.findall(tag))
        if count > MAX_LINKS:
            raise ConfigError(f"urdf: {file}: {count} <{tag}> elements, more than the {MAX_LINKS} allowed")
    collisions = len(root.findall("link/collision"))
    if collisions > MAX_LINKS:
        raise ConfigError(f"urdf: {file}: {collisions} <collision> elements, more than the {MAX_LINKS} allowed")
    etree.cleanup_namespaces(root)
    return root


def load_urdf(path: str | Path, tip: str | None = None, name: str | None = None, radius: float | None = None) -> Robot:
    """A Robot from a URDF file (the rules are in the module docstring).

    Args:
        path: The URDF file. ``package://pkg/...`` mesh names are looked up next to the file and its
            parent folders, then in ``share/pkg`` of ROS_PACKAGE_PATH, AMENT_PREFIX_PATH,
            CMAKE_PREFIX_PATH, the Python prefix and pip's ``cmeel.prefix`` (example-robot-data).
        tip: The link that carries the hand point; default: the tree's single leaf link.
        name: The robot's name; default: the file's ``<robot name>``.
        radius: [m] Capsules of this radius on the segments between consecutive joint origins
            (base to hand) instead of the URDF's collision geometry. Without it, a URDF with no
            collision geometry on its moving links loads with zero-radius segments (their centre
            lines: enough for kinematics), with a warning; a scenario with bodies then refuses it.

    Raises:
        ConfigError: a missing or unreadable file, a floating, planar or mimic joint on the way to
            the tip, a missing limit, unusable collision geometry or none on the moving links.
        UnknownNameError: an unknown ``tip`` (the message lists the links).
    """
    import yourdfpy

    file = Path(path)
    root = _read_xml(file)
    resolve = _filename_handler(file)
    try:  # yourdfpy's URDF.load without its parsing (which would retry a broken file with recover=True)
        model = yourdfpy.URDF(
            robot=yourdfpy.URDF._parse_robot(xml_element=root),
            build_scene_graph=False,
            load_meshes=False,
            filename_handler=resolve,
            mesh_dir=str(file.parent),
        ).robot
    except Exception as e:  # yourdfpy raises whatever its parser met
        reason = " ".join(str(e).split())
        raise ConfigError(f"urdf: {file}: cannot read it as URDF: {reason[:200]}") from e
    where = f"urdf: {file.name}"
    tree = _Tree(model, where)
    tip_link = tree.tip(tip)
    path_joints = tree.path_to(tip_link)
    moving = sum(joint.type != "fixed" for joint in path_joints)
    if moving > MAX_JOINTS:
        raise ConfigError(
            f"{where}: {moving} moving joints between {tree.root!r} and {tip_link!r}, "
            f"more than the {MAX_JOINTS} allowed"
        )

    origins: list[Array] = []
    axes: list[list[float]] = []
    kinds: list[str] = []
    names: list[str] = []
    lower: list[float] = []
    upper: list[float] = []
    velocity: list[float] = []
    pending = np.eye(4)  # fixed transforms since the last moving joint's child link
    owner = {tree.root: (0, np.eye(4))}  # link -> (arm link index, transform from that link's frame)
    for joint in path_joints:
        origin = _origin(joint.origin)
        if not (np.all(np.isfinite(origin)) and np.all(np.abs(origin[:3, 3]) <= MAX_OFFSET)):
            raise ConfigRangeError(
                f"{where}: joint {joint.name!r}: origin: expected finite numbers within {MAX_OFFSET:g} m of the parent "
                f"link, got xyz {np.round(origin[:3, 3], 6).tolist()}"
            )
        if joint.type == "fixed":
            pending = pending @ origin
            index, T = owner[joint.parent]
            owner[joint.child] = (index, T @ origin)
            continue
        _check_moving(joint, where)
        axis = np.asarray(joint.axis, float)
        norm = float(np.linalg.norm(axis))
        if not (axis.shape == (3,) and np.all(np.isfinite(axis)) and norm > 1e-12 and np.all(np.abs(axis) <= 1e6)):
            raise ConfigError(
                f"{where}: joint {joint.name!r}: expected a non-zero axis of finite numbers within 1e6, "
                f"got {axis.tolist()}"
            )
        origins.append(pending @ origin)
        pending = np.eye(4)
        axes.append((axis / norm).tolist())
        kinds.append("prismatic" if joint.type == "prismatic" else "revolute")
        names.append(joint.name)
        lo, hi, v = _limits(joint, where)
        lower.append(lo)
        upper.append(hi)
        velocity.append(v)
        owner[joint.child] = (len(origins), np.eye(4))
    if not origins:
        raise ConfigError(f"{where}: no revolute, continuous or prismatic joint between {tree.root!r} and {tip_link!r}")
    left_out = [link for link in tree.attach_fixed(owner) if tree.link_map[link].collisions]
    if left_out:
        warnings.warn(
            f"{where}: links behind moving joints off the chain to {tip_link!r} get no capsules: "
            + ", ".join(left_out),
            stacklevel=2,
        )
    chain = Chain.from_joints(origins, axes, kinds, tip=pending, names=names)
    visuals = _visuals(tree, owner, model, resolve, where, _own_folders(file))
    if radius is not None and not (math.isfinite(radius) and 0 <= radius <= MAX_CAPSULE_RADIUS):
        raise ConfigRangeError(f"{where}: radius: expected a radius in [0, {MAX_CAPSULE_RADIUS:g}] m, got {radius!r}")
    capsules = _capsules(tree, owner, resolve, where) if radius is None else []
    segments: float | None = radius
    if radius is None and not any(c.link > 0 for c in capsules):
        warnings.warn(
            f"{where}: no collision geometry on the links that move (links "
            f"{_names([l for l, (k, _) in owner.items() if k > 0])}): loaded with zero-radius segments between "
            "the joints, for kinematics; give radius (robot = { urdf = ..., radius = 0.05 }) for capsules",
            stacklevel=2,
        )
        segments = 0.0
    try:
        robot = Robot(
            name=name if name is not None else (model.name or file.stem),
            chain=chain,
            lower=lower,
            upper=upper,
            velocity_limit=velocity,
            link_radii=segments,
            capsules=None if segments is not None else capsules,
            visuals=visuals,
            files=file_hashes([file, *resolve.read, *(v.file for v in visuals if v.file)]),
        )
    except RedoptError as e:
        raise file_error(f"{where}: {e}", e) from e
    if all(link.fixed for link in robot.links):
        raise ConfigError(f"{where}: no collision capsule moves with a joint: redopt needs the arm's capsules")
    return robot


class _Tree:
    """The link tree of a parsed URDF."""

    def __init__(self, model: Any, where: str) -> None:
        self.where = where
        self.links = [link.name for link in model.links]
        self.link_map = {link.name: link for link in model.links}
        self.parent_joint: dict[str, Any] = {}
        self.children: dict[str, list[Any]] = {name: [] for name in self.links}
        for joint in model.joints:
            for end in (joint.parent, joint.child):
                if end not in self.link_map:
                    raise ConfigError(f"{where}: joint {joint.name!r} names an unknown link {end!r}")
            if joint.child in self.parent_joint:
                raise ConfigError(f"{where}: link {joint.child!r} is the child of two joints: not a tree")
            self.parent_joint[joint.child] = joint
            self.children[joint.parent].append(joint)
        roots = [name for name in self.links if name not in self.parent_joint]
        if len(roots) != 1:
            raise ConfigError(f"{where}: expected one root link, got {len(roots)}: {_names(roots) or 'none'}")
        self.root = roots[0]

    def tip(self, tip: str | None) -> str:
        if tip is not None:
            if tip not in self.link_map:
                raise UnknownNameError(
                    f"tip: unknown link {tip[:80]!r}; links: {_names(self.links)}{did_you_mean(tip[:80], self.links)}"
                )
            return tip
        leaves = [name for name in self.links if not self.children[name]]
        if len(leaves) != 1:
            raise ConfigError(f"tip: the URDF has {len(leaves)} leaf links; name the hand link: {_names(leaves)}")
        return leaves[0]

    def path_to(self, tip: str) -> list[Any]:
        joints = []
        link = tip
        while link != self.root:
            joint = self.parent_joint[link]
            joints.append(joint)
            link = joint.parent
        return joints[::-1]

    def attach_fixed(self, owner: dict[str, tuple[int, Array]]) -> list[str]:
        """Give every link reached from an owned link through fixed joints its owner (in place);
        return the links left out (behind moving joints off the path)."""
        stack = list(owner)
        while stack:
            link = stack.pop()
            index, T = owner[link]
            for joint in self.children[link]:
                if joint.child not in owner and joint.type == "fixed":
                    owner[joint.child] = (index, T @ _origin(joint.origin))
                    stack.append(joint.child)
        return [name for name in self.links if name not in owner]


def _names(names: list[str], most: int = 30) -> str:
    """Names for a one-line message: quoted if they hold odd characters, at most ``most`` of them."""
    shown = [n if n.isprintable() and "," not in n else repr(n) for n in names[:most]]
    return ", ".join(shown) + (f", ... ({len(names)} in all)" if len(names) > most else "")


def _origin(origin: Any) -> Array:
    return np.eye(4) if origin is None else np.asarray(origin, float)


def _check_moving(joint: Any, where: str) -> None:
    if joint.type in ("floating", "planar"):
        raise ConfigError(
            f"{where}: joint {joint.name!r} is {joint.type}: only revolute, continuous, prismatic and "
            "fixed joints form an arm (fix the base in the file)"
        )
    if joint.type not in ("revolute", "continuous", "prismatic"):
        raise ConfigError(f"{where}: joint {joint.name!r}: unknown joint type {joint.type!r}")
    if joint.mimic is not None:
        raise ConfigError(
            f"{where}: joint {joint.name!r} mimics {joint.mimic.joint!r}: mimic joints on the arm are not supported"
        )


def _limits(joint: Any, where: str) -> tuple[float, float, float]:
    """Lower, upper and velocity limits of a moving joint (continuous: -pi .. pi)."""
    limit = joint.limit
    velocity = None if limit is None else limit.velocity
    if velocity is None or not (math.isfinite(velocity) and 0 < velocity <= MAX_JOINT_SPEED):
        raise ConfigError(
            f"{where}: joint {joint.name!r}: expected a velocity limit in (0, {MAX_JOINT_SPEED:g}] "
            f"(<limit velocity=...>), got {velocity}"
        )
    if joint.type == "continuous":
        return -math.pi, math.pi, float(velocity)
    lo = None if limit is None else limit.lower
    hi = None if limit is None else limit.upper
    if lo is None or hi is None or not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ConfigError(
            f"{where}: joint {joint.name!r}: expected position limits lower < upper (<limit lower=... upper=...>), "
            f"got lower={lo}, upper={hi}"
        )
    bound, unit = (MAX_OFFSET, "m") if joint.type == "prismatic" else (MAX_ANGLE, "rad")
    if max(abs(lo), abs(hi)) > bound:
        raise ConfigError(
            f"{where}: joint {joint.name!r}: expected position limits within +-{bound:g} {unit}, "
            f"got lower={lo}, upper={hi}"
        )
    return float(lo), float(hi), float(velocity)


@dataclass
class _Piece:
    """A capsule or a sphere in an arm link's frame."""

    name: str
    link: int
    a: Array
    b: Array
    radius: float
    sphere: bool = False


def _capsules(tree: _Tree, owner: dict[str, tuple[int, Array]], resolve: _MeshFiles, where: str) -> list[LinkCapsule]:
    names = Counter(c.name for link in tree.link_map.values() for c in link.collisions if c.name)
    unique = {x for x, n in names.items() if n == 1}
    pieces: list[_Piece] = []
    for link_name in tree.links:
        if link_name not in owner:
            continue
        index, T_link = owner[link_name]
        collisions = tree.link_map[link_name].collisions
        mine = []
        for c in collisions:
            T = T_link @ _origin(c.origin)
            what = f"{where}: link {link_name!r}"
            piece = _piece(c.geometry, T, resolve, what)
            if piece is not None:
                a, b, r, sphere = piece
                mine.append(_Piece(c.name if c.name in unique else link_name, index, a, b, r, sphere))
        pieces.extend(mine)
    kept = [
        p
        for p in pieces
        if not p.sphere
        or not any(
            q.link == p.link
            and not q.sphere
            and _distance_to_segment(p.a, q.a, q.b) + p.radius <= q.radius + INSIDE_TOL
            for q in pieces
        )
    ]
    count: dict[str, int] = {}
    for p in kept:
        count[p.name] = count.get(p.name, 0) + 1
    seen: dict[str, int] = {}
    out = []
    for p in kept:  # its collision element's name if unique, else its link's, numbered when repeated
        seen[p.name] = seen.get(p.name, 0) + 1
        label = p.name if count[p.name] == 1 else f"{p.name}_{seen[p.name]}"
        out.append(LinkCapsule(label, p.link, tuple(p.a.tolist()), tuple(p.b.tolist()), p.radius))
    return out


def _own_folders(urdf: Path) -> list[Path]:
    """The URDF's own folders: its folder and the ROS package that holds it (the nearest folder with
    a ``package.xml`` among the folder and its parents, at most :data:`_PACKAGE_DEPTH` up, never
    the file system's root). What the URDF's mesh names say is not trusted for this: a
    ``package://tmp/...`` name must not make /tmp the URDF's own."""
    folder = urdf.resolve().parent
    near = [folder, *folder.parents][: _PACKAGE_DEPTH + 1]
    package = next((p for p in near if p.parent != p and (p / "package.xml").is_file()), None)
    if package is not None and package != folder and _shared(package):
        package = None  # a package.xml in a folder anyone may write to (/tmp) is anyone's
    return [folder] + ([package] if package is not None else [])


def _shared(folder: Path) -> bool:
    """Whether others may write into ``folder`` (mode o+w, as /tmp)."""
    try:
        return bool(folder.stat().st_mode & 0o002)
    except OSError:
        return True


_PACKAGE_DEPTH = 3
"""How many folders above a URDF its ROS package (``package.xml``) may be (``pkg/urdf/robots/x.urdf``)."""


def _visuals(
    tree: _Tree,
    owner: dict[str, tuple[int, Array]],
    model: Any,
    resolve: _MeshFiles,
    where: str,
    own: Sequence[Path] = (),
) -> list[Visual]:
    """The visual elements of the links on the chain, in their arm links' frames (meshes by path;
    each marked whether it lies in one of the ``own`` folders)."""
    materials = {m.name: m for m in model.materials if m.name}
    out: list[Visual] = []
    dropped: list[str] = []
    for link_name in tree.links:
        if link_name not in owner:
            continue
        index, T_link = owner[link_name]
        for v in tree.link_map[link_name].visuals:
            g = v.geometry
            if g is None:
                continue
            origin = tuple(tuple(float(x) for x in row) for row in T_link @ _origin(v.origin))
            color = _material_color(v.material, materials)
            common = dict(link=index, origin=origin, color=color, name=link_name)
            if g.mesh is not None:
                if not isinstance(g.mesh.filename, str) or not g.mesh.filename:
                    dropped.append(f"{link_name}: a <mesh> without a filename")
                    continue
                file = resolve(g.mesh.filename)
                scale = np.asarray(1.0 if g.mesh.scale is None else g.mesh.scale, float).reshape(-1)
                scale = np.repeat(scale, 3) if scale.size == 1 else scale
                if (
                    not os.path.isfile(file)
                    or _unusable_mesh(file)
                    or scale.shape != (3,)
                    or not np.all(np.isfinite(scale))
                ):
                    dropped.append(f"{link_name}: {g.mesh.filename}")
                    continue
                path = Path(file).resolve()
                mine = any(path.is_relative_to(folder) for folder in own)
                out.append(Visual(file=str(path), scale=tuple(scale.tolist()), own=mine, **common))
                continue
            if g.box is not None:
                shape, size = "box", np.asarray(g.box.size, float).reshape(-1)
            elif g.cylinder is not None:
                shape, size = "cylinder", np.array([g.cylinder.radius, g.cylinder.length], float)
            elif g.sphere is not None:
                shape, size = "sphere", np.array([g.sphere.radius], float)
            else:
                continue
            if (shape != "box" or len(size) == 3) and np.all(np.isfinite(size)) and np.all(size > 0):
                out.append(Visual(shape=shape, size=tuple(size.tolist()), **common))
            else:
                dropped.append(f"{link_name}: {shape} of size {size.tolist()}")
    if dropped:
        warnings.warn(
            f"{where}: visual geometry not found or not usable, not drawn: {'; '.join(dropped)}",
            stacklevel=3,
        )
    return out


def _material_color(material: Any, named: dict[str, Any]) -> tuple[float, float, float, float] | None:
    """A visual's material colour (its own, else that of the robot's material of its name), or None."""
    for m in (material, named.get(getattr(material, "name", None) or "")):
        rgba = getattr(getattr(m, "color", None), "rgba", None)
        if rgba is not None:
            c = np.asarray(rgba, float).reshape(-1)
            if c.shape == (4,) and np.all(np.isfinite(c)):
                return tuple(np.clip(c, 0.0, 1.0).tolist())
    return None


def _mesh_scale(scale: Any, what: str) -> Array:
    """A collision mesh's ``scale`` (none, one number or three), each in (0, 1000] (ConfigError)."""
    x = np.ones(3) if scale is None else np.asarray(scale, dtype=np.float64).reshape(-1)
    if x.size == 1:
        x = np.repeat(x, 3)
    if x.shape != (3,) or not (np.all(np.isfinite(x)) and np.all(x > 0) and np.all(x <= 1e3)):
        raise ConfigError(
            f"{what}: mesh scale: expected 1 or 3 numbers in (0, 1000], got {np.ravel(scale).tolist()[:6]}"
        )
    return x


def _positive(value: Any, what: str) -> float:
    x = float(value) if value is not None else float("nan")
    if not (math.isfinite(x) and 0 < x <= MAX_OFFSET):
        raise ConfigError(f"{what}: expected a size in (0, {MAX_OFFSET:g}] m, got {value}")
    return x


def _piece(geometry: Any, T: Array, resolve: _MeshFiles, what: str) -> tuple[Array, Array, float, bool] | None:
    """End points (in the arm link's frame), radius and is-a-sphere of one collision element."""
    if geometry is None:
        return None

    def at(p: Array) -> Array:
        return T[:3, :3] @ p + T[:3, 3]

    if geometry.cylinder is not None:
        r = _positive(geometry.cylinder.radius, f"{what}: cylinder radius")
        half = 0.5 * _positive(geometry.cylinder.length, f"{what}: cylinder length")
        return at(np.array([0.0, 0.0, -half])), at(np.array([0.0, 0.0, half])), r, False
    if geometry.sphere is not None:
        r = _positive(geometry.sphere.radius, f"{what}: sphere radius")
        centre = at(np.zeros(3))
        return centre, centre.copy(), r, True
    if geometry.box is not None:
        size = np.asarray(geometry.box.size, float).reshape(-1)
        if size.shape != (3,):
            raise ConfigError(f"{what}: box size: expected 3 numbers, got {size.tolist()}")
        for x in size:
            _positive(x, f"{what}: box size")
        i = int(np.argmax(size))
        half, r = _box_capsule(0.5 * size[i], 0.5 * float(np.linalg.norm(np.delete(size, i))))
        e = np.zeros(3)
        e[i] = half
        return at(-e), at(e), r, False
    if geometry.mesh is not None:
        return _mesh_capsule(geometry.mesh, T, resolve, what)
    return None


def _box_capsule(e: float, rho: float) -> tuple[float, float]:
    """Half-length h and radius R of the smallest-volume capsule along a box's longest axis (half
    extent e) containing the box (its corners lie rho off that axis): R = sqrt((e - h)^2 + rho^2),
    volume pi R^2 (2 h + 4 R / 3), minimised over h in [0, e]."""
    from scipy.optimize import minimize_scalar

    def radius(h: float) -> float:
        return math.hypot(e - h, rho)

    def volume(h: float) -> float:
        r = radius(h)
        return r * r * (2.0 * h + 4.0 * r / 3.0)

    best = minimize_scalar(volume, bounds=(0.0, e), method="bounded", options={"xatol": 1e-12 * max(e, 1.0)})
    h = float(min(max(best.x, 0.0), e))
    for candidate in (0.0, e):  # the ends of the interval
        if volume(candidate) < volume(h):
            h = candidate
    return h, radius(h)


def _mesh_capsule(mesh: Any, T: Array, resolve: _MeshFiles, what: str) -> tuple[Array, Array, float, bool]:
    import trimesh

    if not isinstance(mesh.filename, str) or not mesh.filename:
        raise ConfigError(f"{what}: a <mesh> without a filename")
    scale = _mesh_scale(mesh.scale, what)
    filename = resolve(mesh.filename)
    if not os.path.isfile(filename):
        raise ConfigError(
            f"{what}: mesh {mesh.filename!r} not found or not a regular file ({resolve.not_found(mesh.filename)})"
        )
    bad = _unusable_mesh(filename)
    if bad:
        raise ConfigError(f"{what}: mesh {filename}: {bad}")
    resolve.read.append(filename)
    try:
        loaded = trimesh.load(filename, force="mesh")
        vertices = np.asarray(getattr(loaded, "vertices", None), dtype=np.float64)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        reason = " ".join(str(e).split())
        raise ConfigError(f"{what}: mesh {filename}: cannot read it: {reason[:200]}") from e
    if vertices.ndim != 2 or len(vertices) == 0 or not np.all(np.isfinite(vertices)):
        raise ConfigError(f"{what}: mesh {filename}: no usable vertices")
    if len(vertices) > MAX_MESH_VERTICES:
        raise ConfigError(
            f"{what}: mesh {filename}: {len(vertices)} vertices, more than the {MAX_MESH_VERTICES} allowed"
        )
    vertices = vertices * scale
    try:  # the hull's vertices: the same capsule holds them, and PCA is not biased by dense regions
        hull = trimesh.Trimesh(vertices=vertices, process=False).convex_hull
        if len(hull.vertices) >= 4:
            vertices = np.asarray(hull.vertices, dtype=np.float64)
    except Exception:  # a flat or degenerate mesh has no hull: keep every vertex
        pass
    points = vertices @ T[:3, :3].T + T[:3, 3]
    a, b, r = fit_capsule(points)
    return a, b, r, False


def _unusable_mesh(filename: str) -> str:
    """Why a mesh file is not read ("" if it may be): its type or its size."""
    if not filename.lower().endswith(MESH_TYPES):
        return f"unsupported mesh file type; allowed: {', '.join(MESH_TYPES)}"
    size = os.path.getsize(filename)
    if size > MAX_MESH_BYTES:
        return f"{size} bytes, more than the {MAX_MESH_BYTES} allowed for a mesh file"
    return ""


def fit_capsule(points: Array) -> tuple[Array, Array, float]:
    """A capsule (end points, radius) holding ``points`` (m, 3): its axis the principal axis of the
    points through their centroid, its radius the largest distance to that axis, its segment the
    shortest that then holds every point."""
    centre = points.mean(axis=0)
    X = points - centre
    _, _, Vt = np.linalg.svd(X, full_matrices=False)
    u = Vt[0]
    t = X @ u
    d = np.linalg.norm(X - t[:, None] * u, axis=1)
    r = float(d.max())
    if r <= 0.0:  # collinear points: a thin capsule along them
        r = max(float(np.ptp(t)) * 1e-6, 1e-9)
    s = np.sqrt(np.maximum(r * r - d * d, 0.0))
    lo, hi = float(np.min(t + s)), float(np.max(t - s))
    if lo > hi:  # every point within r of one point of the axis: a ball
        lo = hi = 0.5 * (lo + hi)
    return centre + lo * u, centre + hi * u, r


def _distance_to_segment(p: Array, a: Array, b: Array) -> float:
    ab = b - a
    denom = float(ab @ ab)
    s = 0.0 if denom == 0.0 else min(max(float((p - a) @ ab) / denom, 0.0), 1.0)
    return float(np.linalg.norm(p - (a + s * ab)))


def _share_dirs() -> list[Path]:
    """Folders that hold ROS-style packages (``<dir>/<package>/...``)."""
    dirs: list[Path] = []
    for entry in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if entry:
            dirs.append(Path(entry))
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        for entry in os.environ.get(var, "").split(os.pathsep):
            if entry:
                dirs.append(Path(entry) / "share")
    dirs.append(Path(sys.prefix) / "share")
    for packages in [*site.getsitepackages(), site.getusersitepackages()]:
        dirs.append(Path(packages) / "cmeel.prefix" / "share")
    return [d for d in dirs if d.is_dir()]


class _MeshFiles:
    """Where a URDF's mesh names point, found as ROS and pybullet find them and never relative to
    the working directory: ``package://pkg/rest`` in a parent folder named ``pkg``, then as
    ``pkg/rest`` and as ``rest`` under the URDF's folder and each of its parents (pybullet strips
    the directive; a package's folder often holds the URDF), then under the package folders
    (``share/pkg/rest``); a relative name under the URDF's folder and its parents; ``file://`` and
    absolute names as given. Calling it gives the first candidate that is a file (else the first
    candidate); :meth:`candidates` lists every place tried."""

    def __init__(self, urdf: Path) -> None:
        self.urdf = urdf
        self.folders = [urdf.resolve().parent, *urdf.resolve().parent.parents]
        self.read: list[str] = []
        """The mesh files read for capsules, in order."""

    def candidates(self, fname: str) -> list[str]:
        if fname.startswith("package://"):
            rest = fname[len("package://") :]
            if ".." in Path(rest).parts:
                raise ConfigError(
                    f"urdf: {self.urdf.name}: mesh {fname[:200]!r}: a package:// name may not contain '..'"
                )
            package, _, inner = rest.partition("/")
            out = [str(f / inner) for f in self.folders if f.name == package and inner]
            for f in self.folders:
                out.append(str(f / rest))
                if inner:
                    out.append(str(f / inner))
            out += [str(d / rest) for d in _share_dirs()]
            return list(dict.fromkeys(out))
        if fname.startswith("file://"):
            return [fname[len("file://") :]]
        if os.path.isabs(fname):
            return [fname]
        return list(dict.fromkeys(str(f / fname) for f in self.folders))

    def __call__(self, fname: str) -> str:
        found = self.candidates(fname)
        return next((c for c in found if os.path.isfile(c)), found[0] if found else fname)

    def not_found(self, fname: str) -> str:
        """The end of a "not found" message: every place looked in (the first 8 and a count)."""
        tried = self.candidates(fname)
        more = f" and {len(tried) - 8} more" if len(tried) > 8 else ""
        return f"looked in {', '.join(tried[:8])}{more}"


def file_hashes(files: Sequence[str | Path]) -> dict[str, str]:
    """Each file's absolute path to its SHA-256 (the first 16 hex digits), in the order given, once."""
    out: dict[str, str] = {}
    for f in files:
        path = str(Path(f).resolve())
        if path not in out:
            h = hashlib.sha256()
            with open(path, "rb") as stream:
                for block in iter(lambda: stream.read(1 << 20), b""):
                    h.update(block)
            out[path] = h.hexdigest()[:16]
    return out


def _filename_handler(urdf: Path) -> _MeshFiles:
    """The mesh file resolver of ``urdf`` (yourdfpy's filename handler too)."""
    return _MeshFiles(urdf)
