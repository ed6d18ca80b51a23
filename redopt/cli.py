"""The ``redopt`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import numpy as np

from .errors import RedoptError

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    """Print the PA10's hand position, omega and AMSI along a joint-space motion."""
    from . import amsi, omega, pa10

    robot = pa10()
    deg = np.pi / 180
    q0 = np.array([0, 30, 0, 60, 0, 45, 0]) * deg
    q1 = np.array([45, 45, 30, 90, -30, 45, 0]) * deg
    s = np.linspace(0.0, 1.0, args.steps)
    Q = q0 + s[:, None] * (q1 - q0)
    P, W, A = robot.hand_position(Q), omega(robot, Q), amsi(robot, Q)
    print(
        f"{robot.name}: avoidance points {', '.join(robot.point_names)} "
        f"(structural ranks {', '.join(str(p.rank) for p in robot.points)})"
    )
    print(f"{'s':>5} {'x [m]':>8} {'y [m]':>8} {'z [m]':>8} {'omega':>8} {'AMSI':>10}")
    for si, p, w, a in zip(s, P, W, A, strict=True):
        print(f"{si:5.2f} {p[0]:8.4f} {p[1]:8.4f} {p[2]:8.4f} {w:8.4f} {a:10.3e}")
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="redopt", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="print hand position, omega and AMSI along a PA10 motion")
    demo.add_argument("--steps", type=int, default=11, help="number of samples along the motion")
    demo.set_defaults(func=_demo)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for a usage or configuration error)."""
    args = _parser().parse_args(argv)
    try:
        return int(args.func(args))
    except RedoptError as e:
        print(f"redopt: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
