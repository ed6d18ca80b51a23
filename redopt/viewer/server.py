"""The viewer itself: a viser server on the loopback interface that draws one run, or several
overlaid on the same scene, with a time slider, play/pause, a speed control and the metrics."""

from __future__ import annotations

import contextlib
import html
import importlib.util
import io
import re
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..files import plain
from ..run import Run
from .scene import (
    CLEAR,
    CONTACT,
    MESH_GREY,
    NEAR,
    OBSTACLE,
    RUN_COLORS,
    TARGET,
    UNPAIRED,
    RunScene,
    body_mesh,
    capsule_mesh,
    link_lengths,
    matrix_wxyz,
    scene_difference,
    tint,
    visual_mesh,
)

__all__ = ["Viewer", "show", "escaped", "VIEWER_INSTALL", "viser_missing", "DEFAULT_PORT", "SPEEDS", "LAYERS"]

VIEWER_INSTALL = 'pip install -e ".[viewer]"'
"""How to install the viewer's dependency (viser) in a clone of redopt."""
DEFAULT_PORT = 8080
"""viser's default port (the next free one is taken if it is busy)."""
SPEEDS = ("0.1x", "0.25x", "0.5x", "1x", "2x", "4x")
"""The playback speeds offered (simulated seconds per wall-clock second)."""
LAYERS = ("arms", "capsules", "bodies", "paths", "imaginary arms", "previews")
"""What the "show" checkboxes switch on and off. "arms": the arms as drawn, their visual meshes if the
robot has them (a URDF's), else their capsules; "capsules": the capsules of a robot with meshes,
drawn translucent over them (hidden at first)."""
_FPS = 30.0  # playback frames per wall-clock second
_IMAGINARY_RADIUS = 0.35  # imaginary arms: this share of the real link radius
_IMAGINARY_OPACITY = 0.3
_OVERLAY_OPACITY = 0.55  # the arms of the second and later runs, so that the first shows through
_CAPSULE_OPACITY = 0.4  # the capsules over the visual meshes


@dataclass
class _ArmMeshes:
    """The visual meshes of one run's arm in the viewer."""

    frames: list[tuple[int, Any]] = field(default_factory=list)
    """(slot in ``RunScene.visual_links``, frame handle): placed at the link's pose each step."""
    meshes: list[Any] = field(default_factory=list)
    """Every mesh handle (children of the frames)."""
    simple: list[tuple[int, Any, tuple[int, int, int]]] = field(default_factory=list)
    """(slot, handle, own colour) of the one-colour meshes: recoloured each step."""


def _rgb(color: Sequence[float]) -> tuple[int, int, int]:
    r, g, b = (int(round(255 * float(c))) for c in color[:3])
    return (r, g, b)


def viser_missing() -> str:
    """ "" if viser can be imported, else a one-line message with the install command."""
    if importlib.util.find_spec("viser") is None:
        return f"the viewer needs viser (the 'viewer' extra): {VIEWER_INSTALL}"
    return ""


def _as_scenes(runs: Run | RunScene | Sequence[Run | RunScene], influence: float | None) -> list[RunScene]:
    items = [runs] if isinstance(runs, Run | RunScene) else list(runs)
    if not items:
        raise ConfigError("show: expected at least one run")
    scenes = [x if isinstance(x, RunScene) else RunScene.from_run(x, influence=influence) for x in items]
    for other in scenes[1:]:
        why = scene_difference(scenes[0].scenario, other.scenario)
        if why:
            raise ConfigError(
                f"show: {scenes[0].label} and {other.label} are not on the same scene ({why}); "
                "overlaid runs must share robot and bodies"
            )
    return scenes


class Viewer:
    """A running viewer of one or more runs (overlaid; one slider drives all), served at :attr:`url`
    until :meth:`stop`. Use :func:`show` to start one.

    Attributes:
        url: Where to open it, http://127.0.0.1:PORT.
        scenes: What is drawn of each run.
        server: The ``viser.ViserServer``.
        connections: How many browser clients have connected so far.
        meshes: The visual mesh files drawn (a recording carries each).
        outside: The visual mesh files not drawn because they lie outside their URDF's own folders
            (:attr:`redopt.robot.Visual.own`; a URDF may name any file); ``any_mesh=True`` draws them.

    Every string from a run (labels, names, statuses) reaches the GUI's Markdown escaped
    (:func:`escaped`): viser renders it as HTML.
    """

    def __init__(
        self,
        runs: Run | RunScene | Sequence[Run | RunScene],
        port: int = DEFAULT_PORT,
        influence: float | None = None,
        any_mesh: bool = False,
    ) -> None:
        missing = viser_missing()
        if missing:
            raise ModuleNotFoundError(missing, name="viser")
        import viser

        self.scenes = _as_scenes(runs, influence)
        self.end = max(float(s.t[-1]) for s in self.scenes)
        self.h = min(float(s.run.h) for s in self.scenes)
        self.connections = 0
        self.any_mesh = any_mesh
        self.meshes: list[str] = []
        self.outside: list[str] = []
        self._lock = threading.RLock()
        self._time = 0.0
        self._playing = False
        self._stopped = threading.Event()
        self._colors: dict[int, tuple[int, int, int]] = {}  # last colour sent, by handle id
        with contextlib.redirect_stdout(io.StringIO()):  # viser's own banner; we print the URL
            self.server = viser.ViserServer(host="127.0.0.1", port=port, verbose=False)
        self.url = f"http://127.0.0.1:{self.server.get_port()}"
        self.server.on_client_connect(self._on_connect)
        self.server.scene.set_up_direction("+z")
        self._layers: dict[str, list[Any]] = {name: [] for name in LAYERS}
        # viser's handles, typed loosely (viser may be absent when the types are checked)
        self._slider: Any = None
        self._button: Any = None
        self._speed: Any = None
        self._loop: Any = None
        self._status: Any = None
        self._coloring: Any = None
        self._checks: dict[str, Any] = {}
        self._hidden: set[str] = set()  # layers that start hidden
        try:
            self._build_scene()
            self._build_gui()
            self._draw(0.0)
        except BaseException:
            self.server.stop()
            raise
        self._thread = threading.Thread(target=self._playback, name="redopt-viewer-playback", daemon=True)
        self._thread.start()

    # -- the scene --------------------------------------------------------------------------------

    def _build_scene(self) -> None:
        scene, first = self.server.scene, self.scenes[0]
        reach = float(np.max(np.abs(self._extent()[:, :2])))  # the ground: 0.1 m squares around the base
        side = 2 * np.ceil(reach + 0.3)
        scene.add_grid("/ground", width=side, height=side, cell_size=0.1, plane_opacity=0.0, shadow_opacity=0.1)
        for body in first.scenario.world.bodies:
            mesh = body_mesh(body)
            target = body.role == "target"
            handle = scene.add_mesh_simple(
                f"/bodies/{body.name}",
                mesh.vertices,
                mesh.faces,
                color=TARGET if target else OBSTACLE,
                opacity=0.55 if target else None,
                position=body.position,
                wxyz=matrix_wxyz(body.rotation),
            )
            self._layers["bodies"].append(handle)
        world = first.scenario.world  # moving bodies follow their motions: their poses at each step's t
        self._body_poses = (
            np.stack([world.poses_at(float(t)) for t in first.run["t"]]) if world.dynamic and first.run.steps else None
        )
        drawn: list[np.ndarray] = []
        for i, s in enumerate(self.scenes):
            color = RUN_COLORS[i % len(RUN_COLORS)]
            path = np.asarray(s.run["target"], dtype=float)
            if not any(p.shape == path.shape and np.allclose(p, path, atol=1e-6) for p in drawn):
                drawn.append(path)
                self._layers["paths"].append(self._polyline(f"/paths/target{i}", path, (20, 20, 20), 2.5))
            self._layers["paths"].append(self._polyline(f"/paths/hand{i}", s.run["hand"], color, 1.5))
        self._meshes = [self._add_visuals(f"/run{i}/visuals", s, i) for i, s in enumerate(self.scenes)]
        if self.outside:
            warnings.warn(
                f"viewer: {len(self.outside)} visual mesh file(s) outside the URDF's own folders not drawn, so that "
                f"no recording carries them: {', '.join(self.outside[:3])}{', ...' if len(self.outside) > 3 else ''}; "
                "draw them with --any-mesh (Viewer(any_mesh=True))",
                stacklevel=3,
            )
        meshes = any(arm.meshes for arm in self._meshes)  # then the capsules are a layer of their own
        capsules = "capsules" if meshes else "arms"
        if meshes:
            self._hidden.add("capsules")
        for arm in self._meshes:
            self._layers["arms"] += arm.meshes
        self._arms = [
            self._add_arm(
                f"/run{i}/arm",
                s,
                1.0,
                None,
                opacity=(None if i == 0 else _OVERLAY_OPACITY) if not meshes else _CAPSULE_OPACITY,
                visible=not meshes,
                shadow=not meshes,
            )
            for i, s in enumerate(self.scenes)
        ]
        for handles in self._arms:
            self._layers[capsules] += handles
        self._markers = []
        for i, _ in enumerate(self.scenes):
            m = scene.add_icosphere(f"/run{i}/target", radius=0.012, color=(20, 20, 20))
            self._markers.append(m)
            self._layers["paths"].append(m)
        self._imaginary: list[list[list[Any]]] = []
        self._previews: list[list[Any]] = []
        for i, s in enumerate(self.scenes):
            color = RUN_COLORS[i % len(RUN_COLORS)]
            arms = []
            if s.imaginary is not None:
                for j in range(s.imaginary.position.shape[1]):
                    arms.append(self._add_arm(f"/run{i}/imaginary{j}", s, _IMAGINARY_RADIUS, color))
                    self._layers["imaginary arms"] += arms[-1]
            self._imaginary.append(arms)
            previews = []
            if s.previews is not None:
                for j in range(s.previews.shape[1]):
                    previews.append(scene.add_icosphere(f"/run{i}/preview{j}", radius=0.01, color=color))
                self._layers["previews"] += previews
            self._previews.append(previews)
        self._aim_camera()

    def _add_arm(
        self,
        name: str,
        s: RunScene,
        scale: float,
        color: tuple[int, int, int] | None,
        opacity: float | None = _IMAGINARY_OPACITY,
        visible: bool = True,
        shadow: bool = True,
    ) -> list[Any]:
        """One capsule mesh per link, ``scale`` times its radius; ``color`` None: coloured per step
        (clearance or run colour), casting shadows if ``shadow``; ``opacity`` None: opaque."""
        robot = s.scenario.robot
        lengths = link_lengths(robot, np.asarray(s.run["q"][0], dtype=float))
        handles = []
        for j, (link, length) in enumerate(zip(robot.links, lengths, strict=True)):
            # every other link drawn 2 % thinner: neighbours that share a joint and a radius would
            # otherwise cross each other's tessellated end spheres there (speckles)
            mesh = capsule_mesh(link.radius * scale * (1.0 - 0.02 * (j % 2)), float(length))
            handles.append(
                self.server.scene.add_mesh_simple(
                    f"{name}/{link.name}",
                    mesh.vertices,
                    mesh.faces,
                    color=color or UNPAIRED,
                    opacity=opacity,
                    cast_shadow=color is None and shadow,
                    visible=visible,
                )
            )
        return handles

    def _add_visuals(self, name: str, s: RunScene, i: int) -> _ArmMeshes:
        """The robot's visual meshes: a frame per arm link of ``s.visual_links`` (placed per step),
        each visual a mesh under it at its origin. The first run's meshes keep their file's colours
        (GLB) if they have any; the others are drawn in one colour (the URDF material's, else
        grey; a later run's translucent), recoloured per step."""
        out = _ArmMeshes()
        scene = self.server.scene
        for slot, index in enumerate(s.visual_links):
            frame: Any = None
            for v_index, visual in enumerate(s.scenario.robot.visuals):
                if visual.link != index:
                    continue
                if visual.file and not (visual.own or self.any_mesh):
                    if visual.file not in self.outside:
                        self.outside.append(visual.file)
                    continue
                loaded = visual_mesh(visual)
                if loaded is None:
                    continue
                if frame is None:
                    frame = scene.add_frame(f"{name}/link{index}", show_axes=False)
                    out.frames.append((slot, frame))
                T = np.asarray(visual.origin, dtype=float)
                node = f"{name}/link{index}/visual{v_index}"
                position, wxyz = T[:3, 3], matrix_wxyz(T[:3, :3])
                sx, sy, sz = visual.scale
                scale = (float(sx), float(sy), float(sz))
                handle: Any
                if loaded.glb is not None and i == 0:
                    handle = scene.add_glb(node, loaded.glb, scale=scale, wxyz=wxyz, position=position)
                else:
                    own = MESH_GREY if visual.color is None else _rgb(visual.color)
                    handle = scene.add_mesh_simple(
                        node,
                        loaded.mesh.vertices,
                        loaded.mesh.faces,
                        color=own if i == 0 else RUN_COLORS[i % len(RUN_COLORS)],
                        opacity=None if i == 0 else _OVERLAY_OPACITY,
                        cast_shadow=i == 0,
                        scale=scale,
                        wxyz=wxyz,
                        position=position,
                    )
                    out.simple.append((slot, handle, own))
                out.meshes.append(handle)
                if visual.file and visual.file not in self.meshes:
                    self.meshes.append(visual.file)
        return out

    def _polyline(self, name: str, points: Any, color: tuple[int, int, int], px: float) -> Any:
        p = np.asarray(points, dtype=np.float32)
        segments = np.stack([p[:-1], p[1:]], axis=1) if len(p) > 1 else np.repeat(p[:, None], 2, axis=1)
        return self.server.scene.add_line_segments(name, segments, colors=color, thickness=px, thickness_units="screen")

    def _extent(self) -> np.ndarray:
        """Points (n, 3) that bound what is drawn: the paths, the arms' capsule centres, the bodies' boxes."""
        first = self.scenes[0]
        points = [np.asarray(first.run["target"]), np.zeros((1, 3))]
        points += [s.arm.position.reshape(-1, 3) for s in self.scenes]
        points += [np.asarray(b.aabb()) for b in first.scenario.world.bodies]
        return np.concatenate(points)

    def _aim_camera(self) -> None:
        """Look over the arm's shoulder (from behind it, left and above) at the middle of the bodies,
        the path and the arm; the scene sits left of the image centre, clear of the GUI panel."""
        cloud = self._extent()
        centre = (cloud.min(axis=0) + cloud.max(axis=0)) / 2
        size = max(float(np.max(cloud.max(axis=0) - cloud.min(axis=0))), 0.3)
        back = np.array([-1.0, -1.5, 1.0]) / np.linalg.norm([-1.0, -1.5, 1.0])
        right = np.cross(-back, (0.0, 0.0, 1.0))
        aim = centre + right / np.linalg.norm(right) * 0.22 * size
        camera = self.server.initial_camera
        camera.look_at = tuple(aim)
        camera.position = tuple(aim + back * 1.35 * size)
        camera.up = (0.0, 0.0, 1.0)

    # -- the GUI ----------------------------------------------------------------------------------

    def _build_gui(self) -> None:
        gui = self.server.gui
        gui.configure_theme(control_width="large", show_share_button=False)
        with gui.add_folder("Playback"):
            self._slider = gui.add_slider("t [s]", min=0.0, max=self.end, step=self.h, initial_value=0.0)
            self._button = gui.add_button("Play")
            self._speed = gui.add_dropdown("speed", SPEEDS, initial_value="1x")
            self._loop = gui.add_checkbox("loop", initial_value=True)
            self._status = gui.add_markdown("")
        self._slider.on_update(self._on_slider)
        self._button.on_click(lambda _: self.pause() if self._playing else self.play())
        with gui.add_folder("Show"):
            options = ("clearance", "run")
            self._coloring = gui.add_dropdown(
                "link colours", options, initial_value="clearance" if len(self.scenes) == 1 else "run"
            )
            self._coloring.on_update(lambda _: self._draw(self._time))
            for name in LAYERS:
                if self._layers[name]:
                    box = gui.add_checkbox(name, initial_value=name not in self._hidden)
                    box.on_update(self._layer_switch(name))
                    self._checks[name] = box
            gui.add_markdown(self._legend())
        with gui.add_folder("Metrics"):
            gui.add_markdown(self._metrics_table())

    def _legend(self) -> str:
        def swatch(rgb: tuple[int, int, int], text: str) -> str:
            return f'<span style="color:rgb{rgb}">&#9632;</span> {text}'

        lines = [
            swatch(CLEAR, f"clear (> {self.scenes[0].influence * 1e3:g} mm)"),
            swatch(NEAR, "within the influence distance"),
            swatch(CONTACT, "in contact (<= 0)"),
            swatch(UNPAIRED, "no pairs"),
        ]
        lines += [swatch(RUN_COLORS[i % len(RUN_COLORS)], self._name(i)) for i in range(len(self.scenes))]
        if self._layers["capsules"]:
            lines.append(
                "the arms: their visual meshes (the colours of their files; one-colour meshes turn amber "
                "or red with their link); check <i>capsules</i> for the collision capsules"
            )
        if any(s.imaginary is not None for s in self.scenes):
            lines.append("thin, translucent: the imaginary arms (q~); dots: the previewed targets")
        return "<br/>".join(lines)

    def _name(self, i: int, short: bool = False) -> str:
        """A run's name in the GUI: its label, or resolver and seed; lettered A, B, ... if overlaid."""
        s = self.scenes[i]
        name = f"{s.run.resolver} s{s.run.seed}" if short else s.label
        return escaped(f"{chr(65 + i)}: {name}" if len(self.scenes) > 1 else name)

    def _metrics_table(self) -> str:
        from ..metrics import metrics

        rows = (
            ("tracking RMS", "tracking_rms_m", 1e6, "um"),  # the report's units
            ("min clearance", "min_clearance_m", 1e3, "mm"),
            ("collision steps", "collision_steps", None, ""),
            ("AMSIP mean", "amsip_mean", None, ""),
            ("step time median", "step_time_median_s", 1e6, "us"),
        )
        scores = [metrics(s.run) for s in self.scenes]
        head = "| | " + " | ".join(self._name(i, short=True) for i in range(len(self.scenes))) + " |"
        lines = [head, "|---" * (len(self.scenes) + 1) + "|"]
        for text, key, scale, unit in rows:
            cells = [_fmt(m[key], scale, unit) for m in scores]
            lines.append(f"| {text} | " + " | ".join(cells) + " |")
        lines.append("| status | " + " | ".join(escaped(str(m["status"])) for m in scores) + " |")
        return "\n".join(lines)

    def _layer_switch(self, name: str) -> Callable[[Any], None]:
        return lambda event: self._set_layer(name, bool(event.target.value))

    def _set_layer(self, name: str, visible: bool) -> None:
        with self._lock:
            for handle in self._layers[name]:
                handle.visible = visible

    # -- time -------------------------------------------------------------------------------------

    def _on_connect(self, client: Any) -> None:
        self.connections += 1

    def _on_slider(self, event: Any) -> None:
        if event.client_id is not None:  # a user moved it (set_time assigns it itself)
            self._draw(float(self._slider.value))

    def _draw(self, t: float) -> None:
        """Put every run at time t [s]."""
        with self._lock, self.server.atomic():
            self._time = t = float(np.clip(t, 0.0, self.end))
            by_run = self._coloring.value == "run"
            status = [f"t = {t:.3f} s"]
            if self._body_poses is not None:
                pose = self._body_poses[self.scenes[0].index(t)]
                for n, handle in enumerate(self._layers["bodies"]):
                    handle.position, handle.wxyz = pose[n, :, 3], matrix_wxyz(pose[n, :, :3])
            for i, s in enumerate(self.scenes):
                k = s.index(t)
                colors = [RUN_COLORS[i % len(RUN_COLORS)]] * len(s.clearance[k]) if by_run else s.link_colors(k)
                for j, handle in enumerate(self._arms[i]):
                    handle.position, handle.wxyz = s.arm.position[k, j], s.arm.wxyz[k, j]
                    self._recolor(handle, colors[j])
                visuals = self._meshes[i]
                if s.links is not None and visuals.meshes:
                    for slot, frame in visuals.frames:
                        frame.position, frame.wxyz = s.links.position[k, slot], s.links.wxyz[k, slot]
                    states = s.visual_link_colors(k)
                    run_color = RUN_COLORS[i % len(RUN_COLORS)]
                    for slot, handle, own in visuals.simple:  # a later run's: its colour, tinted
                        base = own if i == 0 else run_color
                        self._recolor(handle, run_color if by_run else tint(base, states[slot]))
                self._markers[i].position = s.run["target"][k]
                if s.imaginary is not None:
                    for p, arm in enumerate(self._imaginary[i]):
                        for j, handle in enumerate(arm):
                            handle.position = s.imaginary.position[k, p, j]
                            handle.wxyz = s.imaginary.wxyz[k, p, j]
                if s.previews is not None:
                    for p, marker in enumerate(self._previews[i]):
                        marker.position = s.previews[k, p]
                d = s.clearance[k]
                if np.isfinite(d).any():
                    j = int(np.nanargmin(d))
                    status.append(
                        escaped(
                            f"{s.run.resolver}: step {k}, min clearance {d[j] * 1e3:.1f} mm ({s.run.link_names[j]})"
                        )
                    )
            self._slider.value = round(t, 9)
            self._status.content = "  \n".join(status)

    def _recolor(self, handle: Any, color: tuple[int, int, int]) -> None:
        if self._colors.get(id(handle)) != color:
            handle.color = color
            self._colors[id(handle)] = color

    def _playback(self) -> None:
        last = time.monotonic()
        while not self._stopped.wait(1.0 / _FPS):
            now = time.monotonic()
            if self._playing:
                speed = float(str(self._speed.value).rstrip("x"))
                t = self._time + (now - last) * speed
                if t > self.end:
                    t = 0.0 if self._loop.value else self.end
                    if not self._loop.value:
                        self.pause()
                self._draw(t)
            last = now

    @property
    def time(self) -> float:
        """The time shown [s]."""
        return self._time

    @property
    def playing(self) -> bool:
        """Whether it is playing."""
        return self._playing

    def set_time(self, t: float) -> None:
        """Show time t [s] (clipped to the runs' span)."""
        self._draw(t)

    def play(self) -> None:
        """Play from the time shown (from the start if at the end)."""
        if self._time >= self.end:
            self._draw(0.0)
        self._playing = True
        self._button.label = "Pause"

    def pause(self) -> None:
        """Stop at the time shown."""
        self._playing = False
        self._button.label = "Play"

    def set_layer(self, name: str, visible: bool) -> None:
        """Show or hide one of :data:`LAYERS` (as its checkbox does)."""
        if name not in LAYERS:
            raise ConfigError(f"set_layer: unknown layer {name!r}; layers: {', '.join(LAYERS)}")
        if name in self._checks:
            self._checks[name].value = visible
        self._set_layer(name, visible)

    def nodes(self, layer: str) -> list[str]:
        """The scene-tree names of what a layer of :data:`LAYERS` draws (e.g. "arms": each visual
        mesh, or each capsule), in order; ConfigError for an unknown layer."""
        if layer not in LAYERS:
            raise ConfigError(f"nodes: unknown layer {layer!r}; layers: {', '.join(LAYERS)}")
        return [str(handle.name) for handle in self._layers[layer]]

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Where body ``name`` is drawn now: (centre [m], rotation quaternion w, x, y, z)."""
        for handle in self._layers["bodies"]:
            if str(handle.name) == f"/bodies/{name}":
                return np.array(handle.position, float), np.array(handle.wxyz, float)  # copies: viser reuses its own
        raise ConfigError(f"body_pose: no body {name!r}; bodies: {', '.join(self.nodes('bodies'))}")

    def layer_visible(self, layer: str) -> bool:
        """Whether a layer with something in it is shown (its checkbox; "capsules" starts hidden)."""
        return bool(self._checks[layer].value) if layer in self._checks else False

    def wait_for_client(self, timeout: float = 10.0) -> bool:
        """Wait until a browser has connected (True) or ``timeout`` seconds passed (False)."""
        end = time.monotonic() + timeout
        while self.connections == 0 and time.monotonic() < end:
            time.sleep(0.05)
        return self.connections > 0

    def record(self, path: str | Path, fps: float = _FPS) -> Path:
        """Save the scene and its playback (see :func:`redopt.viewer.record.record`)."""
        from .record import record

        return record(self, path, fps)

    def stop(self) -> None:
        """Stop playback and the server: the port is free and the threads are joined when it returns."""
        self._stopped.set()
        if self._thread.is_alive() and self._thread is not threading.current_thread():
            self._thread.join()
        with contextlib.redirect_stdout(io.StringIO()):  # "(viser) Server stopped"
            self.server.stop()

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def __repr__(self) -> str:
        return f"Viewer({', '.join(s.label for s in self.scenes)} at {self.url})"


def _fmt(value: Any, scale: float | None, unit: str) -> str:
    if isinstance(value, float) and not np.isfinite(value):
        return "n/a"
    if scale is None:
        return f"{value:.4g}" if isinstance(value, float) else str(value)
    x = float(value * scale)  # 3 significant digits, never an exponent next to a unit (1210 us)
    return f"{np.format_float_positional(x, precision=3, unique=False, fractional=False, trim='-')} {unit}"


_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~>])")


def escaped(text: str) -> str:
    """``text`` (from a run: a label, a resolver's or a link's name, a status) as literal text in
    viser's GUI Markdown, which renders HTML: HTML escaped, Markdown's punctuation backslashed,
    line breaks as spaces."""
    flat = plain(text)
    return _MARKDOWN.sub(r"\\\1", html.escape(flat, quote=True))


def show(
    runs: Run | RunScene | Sequence[Run | RunScene],
    port: int = DEFAULT_PORT,
    influence: float | None = None,
    any_mesh: bool = False,
) -> Viewer:
    """Serve a 3-D viewer of ``runs`` (one run, or several on the same scene, overlaid) at
    http://127.0.0.1:PORT (the next free port if PORT is busy; 0: any free one) and return its
    handle (``.url``, ``.set_time(t)``, ``.play()``, ``.stop()``). ``influence`` [m]: links closer
    than this to a body show amber (None: the run's ``influence_distance`` setting, else 0.1 m).
    ``any_mesh``: draw visual meshes outside their URDF's own folders too (see :class:`Viewer`).
    Needs viser (``pip install -e ".[viewer]"``); ConfigError if the runs are not on one scene."""
    return Viewer(runs, port=port, influence=influence, any_mesh=any_mesh)
