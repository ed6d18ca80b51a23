"""The run figure: the scene's bodies in the top view, log scales where values span decades, and
legends outside the axes (they hide no data)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from matplotlib.colors import to_rgb

import redopt
from redopt.plot import OBSTACLE_COLOR, TARGET_COLOR, pyplot, run_figure, run_scenario


@pytest.fixture(scope="module")
def cluttered_figure(pinv_runs):
    run = pinv_runs["cluttered"]
    fig = run_figure(run)
    fig.canvas.draw()
    yield run, fig
    pyplot().close(fig)


def _overlaps(a, b) -> bool:  # noqa: ANN001
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def test_the_top_view_draws_every_body_in_its_roles_colour(cluttered_figure):
    run, fig = cluttered_figure
    top = fig.axes[0]
    world = run_scenario(run).world
    fills = [p for p in top.patches if p.get_alpha() == 0.25]
    assert len(fills) == len(world.bodies)
    colours = sorted(tuple(np.round(p.get_facecolor()[:3], 3)) for p in fills)
    expected = sorted(
        tuple(np.round(to_rgb(TARGET_COLOR if b.role == "target" else OBSTACLE_COLOR), 3)) for b in world.bodies
    )
    assert colours == expected
    names = {t.get_text().split("\n")[0] for t in top.texts}
    assert names == {b.name for b in world.bodies}
    for body in world.bodies:  # each silhouette covers its body's centre, seen from above
        x, y = body.position[:2]
        assert any(p.get_path().contains_point((x, y)) for p in fills), body.name
    labels = top.get_legend_handles_labels()[1]
    assert {"target object", "obstacle", "hand", "target path r_d"} <= set(labels)


def test_values_that_span_decades_are_on_log_axes(cluttered_figure):
    _, fig = cluttered_figure
    titles = {ax.get_title().split(" (")[0]: ax for ax in fig.axes}
    for title in ("tracking error", "compute time per step", "AMSI and AMSIP"):
        assert titles[title].get_yscale() == "log", title
    assert titles["clearance per link"].get_yscale() == "linear"  # signed: a collision is below 0


def test_legends_sit_outside_every_axes(cluttered_figure):
    _, fig = cluttered_figure
    renderer = fig.canvas.get_renderer()
    legends = [(ax, ax.get_legend()) for ax in fig.axes if ax.get_legend() is not None]
    assert len(legends) >= 4
    boxes = [ax.get_window_extent(renderer) for ax in fig.axes]
    for ax, legend in legends:
        box = legend.get_window_extent(renderer)
        assert not any(_overlaps(box, b) for b in boxes), ax.get_title()


def test_a_collision_is_named_in_the_title(cluttered_figure):
    run, fig = cluttered_figure
    steps = int(redopt.metrics(run)["collision_steps"])
    assert steps > 0 and f"{steps} collision steps" in fig.texts[0].get_text()  # the suptitle


def test_a_run_whose_scene_is_gone_is_drawn_without_bodies(pinv_runs):
    run = dataclasses.replace(pinv_runs["straight"], scenario_source="/nowhere/gone.toml")
    fig = run_figure(run)
    assert "scene not found" in fig.axes[0].get_title() and not fig.axes[0].patches
    pyplot().close(fig)


def test_run_scenario_applies_the_perturbation_it_is_given(pinv_runs):
    run = dataclasses.replace(pinv_runs["cluttered"], seed=1)
    plain = run_scenario(run)  # the file has no [perturb] of its own: seed 1 is the scene as written
    moved = run_scenario(run, '{"bodies_m": 0.01, "q0_deg": 2.0}')
    obstacles = [i for i, b in enumerate(plain.world.bodies) if b.role == "obstacle"]
    shift = [np.subtract(moved.world.bodies[i].position, plain.world.bodies[i].position) for i in obstacles]
    assert all(0 < np.abs(s).max() <= 0.01 for s in shift)
