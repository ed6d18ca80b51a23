"""Recording a viewer: its scene and its playback in viser's own format, which opens later without
Python. ``.html``: one self-contained page (viser's client with the recording inside; any browser,
offline). ``.viser``: the bare recording, for viser's client served by any static web server
(``?playbackPath=...``, docs/viewer.md)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError
from ..files import atomic_path

if TYPE_CHECKING:
    from .server import Viewer

__all__ = ["record", "RECORD_SUFFIXES"]

RECORD_SUFFIXES = (".html", ".viser")
"""The kinds of recording: a standalone page, or viser's recording file."""


def record(viewer: Viewer, path: str | Path, fps: float = 30.0) -> Path:
    """Write the viewer's scene and its playback from t = 0 to the end at real time, ``fps`` frames
    per second (at most one per control period), into ``path`` (``.html`` or ``.viser``). What is
    hidden and the link colouring stay as set. The viewer is paused and ends where it was."""
    target = Path(path)
    suffix = target.suffix.lower()
    if suffix not in RECORD_SUFFIXES:
        raise ConfigError(f"--record {target}: expected a file name ending in {' or '.join(RECORD_SUFFIXES)}")
    if not fps > 0:
        raise ConfigError(f"record: fps: expected a number > 0, got {fps}")
    if not target.parent.is_dir():
        raise ConfigError(f"--record {target}: its folder {target.parent} does not exist")
    was_playing, t0 = viewer.playing, viewer.time
    viewer.pause()
    viewer.set_time(0.0)
    serializer = viewer.server.get_scene_serializer()
    times = np.arange(0.0, viewer.end + 1e-9, max(viewer.h, 1.0 / fps))
    for before, t in zip(times[:-1], times[1:], strict=True):
        serializer.insert_sleep(float(t - before))
        viewer.set_time(float(t))
    data = serializer.as_html().encode() if suffix == ".html" else serializer.serialize()
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    viewer.set_time(t0)
    if was_playing:
        viewer.play()
    return target
