"""The per-configuration kinematics and geometry of a world, as one compiled CasADi function.

``GeometryKernel(world)(q)`` gives, at q (dof,), or at a batch (B, dof) when built with
``batch=B``, in one call of compiled code (``redopt.compiled``):

| field | shape | meaning |
| --- | --- | --- |
| hand | (3,) | hand position r_n [m] |
| jacobian | (3, dof) | its Jacobian [m/rad] (all three rows) |
| ends | (L, 2, 3) | each link capsule's segment start and end [m] |
| end_jacobians | (L, 2, 3, dof) | their Jacobians [m/rad] |
| distance | (K,) | signed capsule-body distance of every pair [m] |
| axis_s | (K,) | where on the segment (0 start, 1 end) the closest axis point lies |
| normal | (K, 3) | unit normal from that axis point towards the body |
| end_distance | (K, 2) | signed distance of the capsule's start and end spheres to the body [m] |
| end_normal | (K, 2, 3) | unit normals from the start and end towards the body |

(with a leading batch axis when batched). The distances are the exact SDF distances of
``World.distances_batch(method="analytic")`` (the same samples and golden-section steps), which agree
with FCL to about 1e-6 m and are exact where FCL's GJK is not. The Jacobian of the axis point at
``axis_s`` is ``(1 - s) J_start + s J_end``. The arrays returned are the kernel's buffers, reused by
the next call.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from . import symbolic, symbolic_sdf
from .compiled import FastFunction, fast
from .world import Box, Capsule, Cylinder, Sphere, World

__all__ = ["GeometryKernel", "Geometry"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Geometry:
    """The kernel's outputs at one configuration or a batch (see the module docstring)."""

    hand: Array
    jacobian: Array
    ends: Array
    end_jacobians: Array
    distance: Array
    axis_s: Array
    normal: Array
    end_distance: Array
    end_normal: Array


def _body_sdf(shape: Any) -> Any:
    if isinstance(shape, Sphere):
        return lambda p: symbolic_sdf.sphere_sdf(p, shape.radius)
    if isinstance(shape, Box):
        return lambda p: symbolic_sdf.box_sdf(p, shape.half_extent())
    if isinstance(shape, Cylinder):
        return lambda p: symbolic_sdf.cylinder_sdf(p, shape.radius, shape.height / 2)
    if isinstance(shape, Capsule):
        return lambda p: symbolic_sdf.capsule_sdf(p, shape.radius, shape.length / 2)
    raise TypeError(f"GeometryKernel: no SDF for shape {type(shape).__name__}")


def _rowmajor(M: Any) -> Any:
    return ca.vec(M.T)


class GeometryKernel:
    """Compiled kinematics and link-body geometry of ``world`` (see the module docstring).

    Args:
        world: The robot and bodies.
        batch: None for one configuration per call, or B for a batch of B (a CasADi map).
        compile: Compile to C (cached per machine) when a compiler is present.
    """

    def __init__(self, world: World, batch: int | None = None, compile: bool = True) -> None:
        robot = world.robot
        n, links, K = robot.dof, robot.links, len(world.pairs)
        self.world, self.batch = world, batch
        q = ca.SX.sym("q", n)
        T = symbolic.frames(robot, q)
        origins = [Tk[:3, 3] for Tk in T]
        hand = origins[-1]
        ends = [(origins[l.start], origins[l.end]) for l in links]
        flat_ends = [p for pair in ends for p in pair]
        outputs: dict[str, Any] = {
            "hand": hand,
            "jacobian": _rowmajor(ca.jacobian(hand, q)),
            "ends": ca.vertcat(*flat_ends),
            "end_jacobians": ca.vertcat(*[_rowmajor(ca.jacobian(p, q)) for p in flat_ends]),
        }
        dist, s_out, normal, end_d, end_n = [], [], [], [], []
        for li, bi in world.pairs:
            body, radius = world.bodies[bi], links[li].radius
            R, c = ca.DM(np.asarray(body.rotation, dtype=float)), ca.DM(np.asarray(body.position, dtype=float))
            a = ca.mtimes(R.T, ends[li][0] - c)  # segment ends in the body frame
            b = ca.mtimes(R.T, ends[li][1] - c)
            f = _body_sdf(body.shape)
            if isinstance(body.shape, Sphere):
                ab = b - a
                s = ca.fmin(ca.fmax(-ca.dot(a, ab) / ca.fmax(ca.dot(ab, ab), 1e-300), 0), 1)
                d = f(a + s * ab)
            else:
                d, s = symbolic_sdf.segment_min(f, a, b)
            dist.append(d - radius)
            s_out.append(s)
            normal.append(ca.mtimes(R, symbolic_sdf.sdf_normal(f, a + s * (b - a))))
            for p in (a, b):
                end_d.append(f(p) - radius)
                end_n.append(ca.mtimes(R, symbolic_sdf.sdf_normal(f, p)))
        outputs["distance"] = ca.vertcat(*dist) if K else ca.SX(0, 1)
        outputs["axis_s"] = ca.vertcat(*s_out) if K else ca.SX(0, 1)
        outputs["normal"] = ca.vertcat(*normal) if K else ca.SX(0, 1)
        outputs["end_distance"] = ca.vertcat(*end_d) if K else ca.SX(0, 1)
        outputs["end_normal"] = ca.vertcat(*end_n) if K else ca.SX(0, 1)
        self._shapes = {
            "hand": (3,),
            "jacobian": (3, n),
            "ends": (len(links), 2, 3),
            "end_jacobians": (len(links), 2, 3, n),
            "distance": (K,),
            "axis_s": (K,),
            "normal": (K, 3),
            "end_distance": (K, 2),
            "end_normal": (K, 2, 3),
        }
        names = list(outputs)
        f = ca.Function("geometry_kernel", [q], [ca.densify(outputs[k]) for k in names], ["q"], names)
        if batch is not None:
            f = f.map(int(batch), "serial")
        self._f: FastFunction = fast(f, compile=compile)
        self._names = names

    @property
    def compiled(self) -> bool:
        """Whether compiled C runs (else CasADi's virtual machine)."""
        return self._f.compiled

    def __call__(self, q: Any) -> Geometry:
        """The geometry at q (dof,), or at a batch (B, dof) for a batched kernel."""
        if self.batch is None:
            outs = self._f(q)
            return Geometry(**{k: o.reshape(self._shapes[k]) for k, o in zip(self._names, outs, strict=True)})
        outs = self._f(np.asarray(q).T)
        return Geometry(
            **{k: o.T.reshape((self.batch, *self._shapes[k])) for k, o in zip(self._names, outs, strict=True)}
        )
