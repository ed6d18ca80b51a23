"""The per-configuration kinematics and geometry of a world, as one compiled CasADi function.

``GeometryKernel(world)(q)`` gives, at q (dof,), or at a batch (B, dof) when built with
``batch=B``, in one call of compiled code (``redopt.compiled``):

| field | shape | meaning |
| --- | --- | --- |
| hand | (3,) | hand position r_n [m] |
| jacobian | (3, dof) | its Jacobian [m/rad] (all three rows) |
| ends | (L, 2, 3) | each link capsule's segment start and end [m] |
| distance | (K,) | signed capsule-body distance of every pair [m] |
| axis_s | (K,) | where on the segment (0 start, 1 end) the closest axis point lies |
| normal | (K, 3) | unit normal from that axis point towards the body |
| end_distance | (K, 2) | signed distance of the capsule's start and end spheres to the body [m] |
| end_normal | (K, 2, 3) | unit normals from the start and end towards the body |
| distance_gradient | (K, dof) | d distance / dq = -n^T J_axis [m/rad], J_axis that of the closest axis point |
| end_distance_gradient | (K, 2, dof) | the same for the start and end spheres |

and, for a robot whose task has angular rows (a pose task, ``Robot.orientation_rows``), also

| field | shape | meaning |
| --- | --- | --- |
| rotation | (3, 3) | hand rotation (world-aligned), ``Robot.hand_pose(q)[:3, :3]`` |
| task_jacobian | (m, dof) | the task rows of the 6-row hand Jacobian (``Robot.task_jacobian``) |

(the Jacobian's linear rows [m/rad], then angular [rad/rad], world axes; both fields None for a
position task, whose kernel is built without them; with a leading batch axis when batched).
The distances are the exact SDF distances of ``World.distances_batch(method="analytic")``: a shape's
closed form for the segment's closest point where it is exact (``Shape.segment_min_symbolic``),
else the same samples and golden-section steps (a conditional: only one runs). The result is a
:class:`~redopt.geometry.distances.Distances` record (with ``exact`` all True) plus the
kinematics and gradients above. The Jacobian of the axis point at ``axis_s`` is
``(1 - s) J_start + s J_end`` (s held: the first-order change of the distance). The arrays
returned are the kernel's buffers, reused by the next call.

The kernel of a dynamic world (``World.dynamic``: a body moves or emerges) takes the bodies' poses
as a second, optional argument: ``kernel(q, poses)`` with poses (N, 3, 4) (each body's rotation,
then its centre, as ``World.poses_at``), or, for a batched kernel, (B, N, 3, 4) (one set per
configuration) or (N, 3, 4) (shared). One compile serves every pose; without ``poses`` the world's
own poses are used. A static world's kernel has the poses as constants, exactly as before, and
refuses ``poses``.

A kernel built with ``terms`` (:class:`KernelTerms`) computes further outputs of its caller's in the
same call, from its own expressions and a parameter vector: ``kernel(q, params=p)``, the values in
``kernel.terms`` (e.g. the QP resolver's rows, ``solvers.qp.terms``).
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from .. import symbolic
from ..compiled import FastFunction, fast
from ..errors import ValueRangeError
from ..robot import Robot
from .distances import Distances
from .segment import sdf_normal_symbolic, segment_argmin_symbolic
from .shapes import Shape
from .world import World

__all__ = ["GeometryKernel", "Geometry", "KernelTerms", "hand_kernel"]

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Geometry(Distances):
    """The kernel's outputs at one configuration or a batch (see the module docstring): the pair
    distances of every backend plus the hand kinematics and the distance gradients."""

    hand: Array
    jacobian: Array
    end_distance: Array
    end_normal: Array
    distance_gradient: Array
    end_distance_gradient: Array
    rotation: Array | None = None
    task_jacobian: Array | None = None


Terms = Callable[[Any, Any, dict[str, Any]], dict[str, tuple[Any, tuple[int, ...]]]]
"""``build(q, params, sym)`` -> {name: (SX expression, shape of its value)}: see :class:`KernelTerms`."""


@dataclass(frozen=True)
class KernelTerms:
    """Further outputs of a (single-configuration) geometry kernel, computed in its compiled call.

    ``build(q, params, sym)`` gets q (dof x 1 SX), the parameter vector (``params`` x 1 SX) and
    the kernel's own expressions ``sym``: ``hand`` (3 x 1), ``jacobian`` (3 x dof), ``task_jacobian``
    (m x dof, the task rows of the 6-row hand Jacobian), ``distance`` (K x 1), ``distance_gradient``
    (K x dof), ``end_distance`` (K x 2: start, end), ``start_gradient`` and ``end_gradient`` (K x dof),
    ``normal`` (K x 3) and ``end_normal`` (K x 6: start, end); it returns {name: (SX, shape)}, each
    value reshaped row-major to ``shape`` in ``GeometryKernel.terms``.
    """

    params: int
    build: Terms


def pair_kinds(world: World) -> dict[type[Shape], list[int]]:
    """The pairs of each shape kind, in pair order: the kernels run one pair function per kind."""
    kinds: dict[type[Shape], list[int]] = {}
    for k, (_, bi) in enumerate(world.pairs):
        kinds.setdefault(type(world.bodies[bi].shape), []).append(k)
    return kinds


def _pair_function(kind: type[Shape], n_params: int, full: bool = True) -> ca.Function:
    """(a, b, R, c, params, radius) -> (d, s, normal, end_d, end_n) of one capsule-body pair of a
    shape kind (``full=False``: d only): a, b the segment ends and R, c the body's rotation and
    centre (world frame). The minimum along the axis: the kind's closed-form closest point, or its
    closed-form minimum where that is exact (``Shape.segment_min_symbolic``) with the
    golden-section search where not, as a conditional (an MX function: only one of them runs), or
    the search alone."""
    a_w, b_w, c = ca.SX.sym("a", 3), ca.SX.sym("b", 3), ca.SX.sym("c", 3)
    R, params, radius = ca.SX.sym("R", 3, 3), ca.SX.sym("params", n_params), ca.SX.sym("radius")
    a, b = ca.mtimes(R.T, a_w - c), ca.mtimes(R.T, b_w - c)  # the segment in the body frame
    args = [a_w, b_w, R, c, params, radius]
    name = f"pair_{kind.kind}" + ("" if full else "_distance")

    def f(p: Any) -> Any:
        return kind.sdf_symbolic(p, params)

    def finish(d: Any, s: Any) -> list[Any]:
        if not full:
            return [d - radius]
        normal = ca.mtimes(R, sdf_normal_symbolic(f, a + s * (b - a)))
        end_d = ca.vertcat(f(a), f(b)) - radius
        end_n = ca.vertcat(ca.mtimes(R, sdf_normal_symbolic(f, a)), ca.mtimes(R, sdf_normal_symbolic(f, b)))
        return [d - radius, s, normal, end_d, end_n]

    s_closed = kind.closest_point_symbolic(a, b)
    if s_closed is not None:
        return ca.Function(name, args, finish(f(a + s_closed * (b - a)), s_closed))
    closed = kind.segment_min_symbolic(a, b, params)
    if closed is None:
        return ca.Function(name, args, finish(*segment_argmin_symbolic(f, a, b)))
    closed_form = ca.Function(f"{name}_closed", args, list(closed))
    search = ca.Function(f"{name}_search", args, list(segment_argmin_symbolic(f, a, b)))
    d_axis, s_axis = ca.SX.sym("d"), ca.SX.sym("s")
    rest = ca.Function(f"{name}_finish", [*args, d_axis, s_axis], finish(d_axis, s_axis))
    m = [ca.MX.sym(n, x.sparsity()) for n, x in zip(("a", "b", "R", "c", "params", "radius"), args, strict=True)]
    d_c, s_c, exact = closed_form(*m)
    chosen = ca.if_else(exact, ca.vertcat(d_c, s_c), ca.vertcat(*search(*m)), True)
    return ca.Function(name, m, rest.call([*m, chosen[0], chosen[1]]))


_PAIR_OUTPUTS = (("d", 1), ("s", 1), ("normal", 3), ("end_d", 2), ("end_n", 6))
"""The outputs of a pair function and their rows."""


def _rowmajor(M: Any) -> Any:
    return ca.vec(M.T)


class GeometryKernel:
    """Compiled kinematics and link-body geometry of ``world`` (see the module docstring).

    Args:
        world: The robot and bodies.
        batch: None for one configuration per call, or B for a batch of B (a CasADi map).
        compile: Compile to C (cached per machine) when a compiler is present.
        label: What the kernel is, in words, for the line that announces its compile (default
            "the geometry kernel of" the world's source).
    """

    name = "kernel"

    def __init__(
        self,
        world: World,
        batch: int | None = None,
        compile: bool = True,
        label: str | None = None,
        terms: KernelTerms | None = None,
    ) -> None:
        if terms is not None and batch is not None:
            raise ValueRangeError("terms: a batched geometry kernel has none")
        robot = world.robot
        n, links, K = robot.dof, robot.links, len(world.pairs)
        self.world, self.batch = world, batch
        q = ca.SX.sym("q", n)
        self.dynamic = bool(getattr(world, "dynamic", False))
        N = len(world.bodies)
        P: Any = ca.SX.sym("poses", 12 * N) if self.dynamic else None  # per body: rows of [R | centre]

        def rotation_of(bi: int) -> Any:
            return ca.reshape(P[12 * bi : 12 * bi + 12], 4, 3).T[:, :3]

        def centre_of(bi: int) -> Any:
            return ca.reshape(P[12 * bi : 12 * bi + 12], 4, 3).T[:, 3]

        T = symbolic.frames(robot, q)
        hand = T[-1][:3, 3]
        ends = symbolic.link_ends(robot, T)
        flat_ends = [p for pair in ends for p in pair]
        J_hand = ca.jacobian(hand, q)
        outputs: dict[str, Any] = {
            "hand": hand,
            "jacobian": _rowmajor(J_hand),
            "ends": ca.vertcat(*flat_ends),
        }
        end_jac = [(ca.jacobian(a, q), ca.jacobian(b, q)) for a, b in ends]
        # per shape kind, one pair function evaluated over its pairs (inlined in the graph), in pair order
        kinds = pair_kinds(world)
        # the pairs run between two SX stages (their functions may hold a conditional): stage 1
        # gives their inputs from q (and the poses), stage 2 everything else from q and their
        # results, here placeholders
        per_pair: list[list[Any]] = [[] for _ in range(K)]
        pair_inputs: list[Any] = []  # per kind: its pairs' a, b, R, c (SX of q, P or constants)
        placeholders: list[Any] = []  # per kind: d, s, normal, end_d, end_n of its pairs
        for kind, ks in kinds.items():
            bodies = [world.bodies[world.pairs[k][1]] for k in ks]
            if P is not None:
                rot = ca.horzcat(*[rotation_of(world.pairs[k][1]) for k in ks])
                cen = ca.horzcat(*[centre_of(world.pairs[k][1]) for k in ks])
            else:
                rot = ca.DM(np.hstack([np.asarray(b.rotation, dtype=float) for b in bodies]))
                cen = ca.DM(np.array([b.position for b in bodies], dtype=float).T)
            pair_inputs.append(
                [
                    ca.horzcat(*[ends[world.pairs[k][0]][0] for k in ks]),
                    ca.horzcat(*[ends[world.pairs[k][0]][1] for k in ks]),
                    rot,
                    cen,
                    ca.DM(np.array([b.shape.params for b in bodies], dtype=float).T),
                    ca.DM(np.array([[links[world.pairs[k][0]].radius for k in ks]])),
                ]
            )
            results = [ca.SX.sym(f"{kind.kind}_{field}", rows, len(ks)) for field, rows in _PAIR_OUTPUTS]
            placeholders.append(results)
            for j, k in enumerate(ks):
                per_pair[k] = [r[:, j] for r in results]
        dist, s_out, normal, end_d, end_n = (list(col) for col in zip(*per_pair, strict=True)) if K else ([],) * 5
        # d distance / dq = -n^T J of the axis point (1 - s) J_start + s J_end; of the ends likewise
        grad, end_grad = [], []
        for k, (li, _) in enumerate(world.pairs):
            Ja, Jb = end_jac[li]
            grad.append(-ca.mtimes(normal[k].T, (1 - s_out[k]) * Ja + s_out[k] * Jb).T)
            end_grad.append(-ca.mtimes(end_n[k][:3].T, Ja).T)
            end_grad.append(-ca.mtimes(end_n[k][3:].T, Jb).T)
        outputs["distance"] = ca.vertcat(*dist) if K else ca.SX(0, 1)
        outputs["axis_s"] = ca.vertcat(*s_out) if K else ca.SX(0, 1)
        outputs["normal"] = ca.vertcat(*normal) if K else ca.SX(0, 1)
        outputs["end_distance"] = ca.vertcat(*end_d) if K else ca.SX(0, 1)
        outputs["end_normal"] = ca.vertcat(*end_n) if K else ca.SX(0, 1)
        outputs["distance_gradient"] = ca.vertcat(*grad) if K else ca.SX(0, 1)
        outputs["end_distance_gradient"] = ca.vertcat(*end_grad) if K else ca.SX(0, 1)
        pose = bool(robot.orientation_rows)  # a position task's kernel has the outputs above only
        if pose:
            J6 = ca.vertcat(J_hand, symbolic.angular_jacobian(robot, T, q))
            outputs["rotation"] = _rowmajor(T[-1][:3, :3])
            outputs["task_jacobian"] = _rowmajor(J6[list(robot.task_rows), :])
        extra: dict[str, tuple[Any, tuple[int, ...]]] = {}
        params = ca.SX.sym("params", terms.params if terms is not None else 0)
        if terms is not None:
            empty = ca.SX(0, n)
            sym = {
                "hand": hand,
                "jacobian": J_hand,
                "task_jacobian": J6[list(robot.task_rows), :] if pose else J_hand[list(robot.task_rows), :],
                "distance": outputs["distance"],
                "distance_gradient": ca.horzcat(*grad).T if K else empty,
                "end_distance": ca.horzcat(*end_d).T if K else ca.SX(0, 2),
                "start_gradient": ca.horzcat(*end_grad[0::2]).T if K else empty,
                "end_gradient": ca.horzcat(*end_grad[1::2]).T if K else empty,
                "normal": ca.horzcat(*normal).T if K else ca.SX(0, 3),
                "end_normal": ca.horzcat(*end_n).T if K else ca.SX(0, 6),
            }
            extra = terms.build(q, params, sym)
        shapes = {
            "hand": (3,),
            "jacobian": (3, n),
            "ends": (len(links), 2, 3),
            "distance": (K,),
            "axis_s": (K,),
            "normal": (K, 3),
            "end_distance": (K, 2),
            "end_normal": (K, 2, 3),
            "distance_gradient": (K, n),
            "end_distance_gradient": (K, 2, n),
            "rotation": (3, 3),
            "task_jacobian": (robot.task_dim, n),
        }
        names = list(outputs)
        for name, (expr, shape) in extra.items():  # row-major, like the kernel's own matrices
            outputs[name], shapes[name] = (_rowmajor(expr) if len(shape) == 2 else expr), shape
        term_names = list(extra)
        every = names + term_names
        symbols = [q] + ([P] if P is not None else []) + ([params] if terms is not None else [])
        input_names = ["q"] + (["poses"] if P is not None else []) + (["params"] if terms is not None else [])
        flat_results = [r for group in placeholders for r in group]
        stage2 = ca.Function("geometry_stage2", symbols + flat_results, [ca.densify(outputs[k]) for k in every])
        stage1_outs = [x for group in pair_inputs for x in group[:4]]
        stage1 = ca.Function("geometry_stage1", symbols[: 2 if P is not None else 1], stage1_outs)
        m = [ca.MX.sym(n_, x.sparsity()) for n_, x in zip(input_names, symbols, strict=True)]
        pair_args = iter(stage1(*m[: 2 if P is not None else 1]) if stage1_outs else ())
        results_m: list[Any] = []
        for (kind, ks), group in zip(kinds.items(), pair_inputs, strict=True):
            a_m, b_m, rot_m, cen_m = (next(pair_args) for _ in range(4))
            n_params = len(world.bodies[world.pairs[ks[0]][1]].shape.params)
            pairs = _pair_function(kind, n_params).map(len(ks), "serial")
            results_m += pairs.call([a_m, b_m, rot_m, cen_m, *group[4:]])
        f = ca.Function("geometry_kernel", m, stage2.call([*m, *results_m]), input_names, every)
        self._bodies = N
        self._default_poses = world.poses().reshape(N, 12) if self.dynamic else None
        if batch is not None:
            f = f.map(int(batch), "serial")
        self._f: FastFunction = fast(f, compile=compile, label=label or f"the geometry kernel of {world.source}")
        # the output buffers never move: shape them once
        outs = self._f.outputs
        if batch is None:
            views = {k: o.reshape(shapes[k]) for k, o in zip(names + term_names, outs, strict=True)}
        else:
            views = {k: o.T.reshape((int(batch), *shapes[k])) for k, o in zip(names, outs, strict=True)}
        self.terms: dict[str, Array] = {k: views.pop(k) for k in term_names}
        """The values of ``terms`` at the last call (the kernel's buffers), by name."""
        self._has_params = terms is not None
        exact = np.ones((K,) if batch is None else (int(batch), K), dtype=bool)
        self._geometry = Geometry(pairs=world.pairs, exact=exact, **views)

    @property
    def compiled(self) -> bool:
        """Whether compiled C runs (else CasADi's virtual machine)."""
        return self._f.compiled

    def __call__(self, q: Any, poses: Any = None, params: Any = None) -> Geometry:
        """The geometry at q (dof,), or at a batch (B, dof) for a batched kernel (its buffers);
        ``poses``: the bodies' poses of a dynamic world's kernel (see the module docstring);
        ``params``: the parameter vector of a kernel built with ``terms`` (their values in
        :attr:`terms`)."""
        args = [q if self.batch is None else np.asarray(q).T]
        if self.dynamic:
            args.append(self._pose_input(poses))
        elif poses is not None:
            raise ValueRangeError("poses: this kernel's world is static (its poses are compiled in)")
        if self._has_params:
            if params is None:
                raise ValueRangeError("params: this kernel was built with terms: give their parameters")
            args.append(params)
        self._f(*args)
        return self._geometry

    def _pose_input(self, poses: Any) -> Array:
        N = self._bodies
        P = self._default_poses if poses is None else np.asarray(poses, dtype=float)
        assert P is not None
        if P.size == 12 * N and (self.batch is None or P.ndim <= 3):
            flat = P.reshape(12 * N)
            return flat if self.batch is None else np.broadcast_to(flat[:, None], (12 * N, int(self.batch)))
        if self.batch is not None and P.shape == (int(self.batch), N, 3, 4):
            return P.reshape(int(self.batch), 12 * N).T
        raise ValueRangeError(
            f"poses: expected ({N}, 3, 4)"
            + ("" if self.batch is None else f" or ({self.batch}, {N}, 3, 4)")
            + f", got shape {P.shape}"
        )

    def distances(self, q: Any, poses: Any = None) -> Geometry:
        """The distance-backend contract: the same as calling the kernel."""
        return self(q, poses)


_HAND_KERNELS: weakref.WeakKeyDictionary[Robot, FastFunction] = weakref.WeakKeyDictionary()


def hand_kernel(robot: Robot) -> FastFunction:
    """Compiled kinematics of ``robot``'s hand, built once per robot object (and dropped with it).

    For a position task: q (dof,) -> (hand position (3,) [m], hand Jacobian (3, dof) [m/rad]).
    For a task with angular rows (a pose task): q -> (hand position (3,), the 6-row hand Jacobian
    (6, dof) (linear rows [m/rad], then angular rows, world axes), hand rotation (3, 3)). The
    returned arrays are reused by the next call."""
    kernel = _HAND_KERNELS.get(robot)
    if kernel is None:
        q = ca.SX.sym("q", robot.dof)
        if robot.orientation_rows:
            T = symbolic.frames(robot, q)
            J = symbolic.task_jacobian(robot, q, rows=range(6), T=T)
            outputs = [T[-1][:3, 3], ca.densify(J), ca.densify(T[-1][:3, :3])]
        else:
            hand = symbolic.hand_position(robot, q)
            outputs = [hand, ca.densify(ca.jacobian(hand, q))]
        kernel = fast(
            ca.Function("hand_kernel", [q], outputs),
            label=f"the hand kinematics of {robot.name}",
        )
        _HAND_KERNELS[robot] = kernel
    return kernel
