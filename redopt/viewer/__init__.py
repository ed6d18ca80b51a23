"""A 3-D viewer of runs in the browser, on viser (the ``viewer`` extra; docs/viewer.md).

viewer = redopt.show(run)                # or redopt.show([run_a, run_b]): overlaid, one slider
viewer.url; viewer.set_time(2.5); viewer.play(); viewer.record("run.html"); viewer.stop()

``scene`` computes what is drawn from the runs (no viser), ``server`` serves it with its GUI,
``record`` saves a recording that opens without Python, ``browser`` takes screenshots in headless
Chromium. Importing this package does not import viser.
"""

from __future__ import annotations

from .record import RECORD_SUFFIXES, record
from .scene import RunScene, load_runs, scene_difference
from .server import DEFAULT_PORT, LAYERS, VIEWER_INSTALL, Viewer, show, viser_missing

__all__ = [
    "DEFAULT_PORT",
    "LAYERS",
    "RECORD_SUFFIXES",
    "RunScene",
    "VIEWER_INSTALL",
    "Viewer",
    "load_runs",
    "record",
    "scene_difference",
    "show",
    "viser_missing",
]
