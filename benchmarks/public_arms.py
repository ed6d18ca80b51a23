"""Scenes on arms loaded from public URDF files nobody here tuned a resolver to, a ball in the
sweep of the forearm (or on the hand's path): the held-out check of the optimisation resolvers'
clearance (docs/robots.md, "Public arms").

Run: ``python benchmarks/public_arms.py OUT`` writes one scenario file per scene into OUT (the
URDFs stay where their packages installed them) and prints their names; ``scenes(OUT)`` does the
same for a script (``benchmarks/bench_clearance.py``). The arms come from example-robot-data (a
test dependency: the UR5 and the Panda) and from pybullet's ``pybullet_data`` (the iiwa, whose file
allows 10 rad/s on every joint; ``pip install pybullet``): a scene whose package is not installed
is left out, with a line saying so.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from pathlib import Path

_ERD = ("cmeel.prefix", "share", "example-robot-data", "robots")


def _erd(relative: str) -> Path | None:
    """A file of example-robot-data's robots folder (in site-packages' cmeel.prefix), or None."""
    for folder in map(Path, sys.path):
        path = folder.joinpath(*_ERD, relative)
        if path.is_file():
            return path
    return None


def _pybullet(relative: str) -> Path | None:
    spec = importlib.util.find_spec("pybullet_data")
    if spec is None or not spec.submodule_search_locations:
        return None
    path = Path(next(iter(spec.submodule_search_locations))) / relative
    return path if path.is_file() else None


_IIWA: tuple[str, str, str | None, list[float], list[float], list[float]] = (
    "pybullet",
    "kuka_iiwa/model.urdf",
    None,
    [0.0, 30.0, 0.0, -80.0, 0.0, 60.0, 0.0],
    [0.6, 0.0, 0.507],
    [0.25, 0.5, 0.507],
)
"""pybullet's iiwa, its start and its hand's path, shared by two scenes."""

# name: (where the URDF comes from, its path there, tip, q0 [deg], path start, end [m], ball
# centre [m], radius [m], what the scene is)
SCENES: dict[str, tuple[str, str, str | None, list[float], list[float], list[float], list[float], float, str]] = {
    "erd_ur5_ball": (
        "example-robot-data",
        "ur_description/urdf/ur5_robot.urdf",
        "tool0",
        [0, -90, 90, -90, -90, 0],
        [0.487, 0.109, 0.432],
        [0.30, -0.40, 0.432],
        [0.22, -0.22, 0.64],
        0.05,
        "UR5, the hand swept sideways; a ball in the forearm's sweep (pinv's forearm hits it)",
    ),
    "erd_panda_ball": (
        "example-robot-data",
        "panda_description/urdf/panda_collision.urdf",
        "panda_link8",
        [0, -30, 0, -120, 0, 90, 45],
        [0.385, 0.0, 0.623],
        [0.20, 0.45, 0.50],
        [0.10, 0.20, 0.76],
        0.05,
        "Panda, the hand swept sideways; a ball in the forearm's sweep",
    ),
    "pyb_iiwa_ball": (
        *_IIWA,
        [0.15, 0.22, 0.74],
        0.06,
        "iiwa (10 rad/s joints), the hand swept sideways; a ball in the forearm's sweep (pinv 82 mm deep)",
    ),
    "pyb_iiwa_through": (
        *_IIWA,
        [0.425, 0.25, 0.507],
        0.05,
        "iiwa (10 rad/s joints), the hand's path straight through a ball: the task must give way",
    ),
}


def _toml(
    name: str,
    urdf: Path,
    tip: str | None,
    q0: list[float],
    a: list[float],
    b: list[float],
    c: list[float],
    r: float,
    text: str,
) -> str:
    robot = f'{{ urdf = "{urdf.as_posix()}"' + (f', tip = "{tip}"' if tip else "") + " }"
    return f'''name = "{name}"
description = "{text}"
robot = {robot}
q0_deg = {q0}
start = "ik"
h = 0.03
kp = 10.0

[path]
type = "segment"
start = {a}
end = {b}
duration = 8.0
scaling = "quintic"

[[bodies]]
name = "ball"
role = "obstacle"
shape = "sphere"
radius = {r}
position = {c}
'''


def scenes(out: Path, say: bool = True) -> list[Path]:
    """Write the scenes whose URDF is installed into ``out``; their paths (a line on stderr for
    each one left out, when ``say``)."""
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name, (source, relative, tip, q0, a, b, c, r, text) in SCENES.items():
        urdf = _erd(relative) if source == "example-robot-data" else _pybullet(relative)
        if urdf is None:
            if say:
                hint = "pip install pybullet" if source == "pybullet" else "pip install example-robot-data"
                print(f"{name}: left out, {source} is not installed ({hint})", file=sys.stderr)
            continue
        path = out / f"{name}.toml"
        path.write_text(_toml(name, urdf, tip, q0, a, b, c, r, text))
        written.append(path)
    return written


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", type=Path, help="folder for the scenario files")
    for path in scenes(ap.parse_args().out):
        print(path)


if __name__ == "__main__":
    main()
