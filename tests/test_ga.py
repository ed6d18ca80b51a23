"""The 1-step GA engine: settings, repair, determinism, improvement."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.amsip import amsip_from_distances
from solvers.ga import GASettings, OneStepGA


def _ga(sc, seed, count=3, **settings):
    def fitness(Q):
        return amsip_from_distances(
            sc.world, redopt.amsi(sc.robot, Q), sc.world.distances_batch(Q, method="analytic"), sc.potential
        )

    return OneStepGA(sc.robot, fitness, count, GASettings(**settings), np.random.default_rng(seed))


def test_settings_validation():
    with pytest.raises(redopt.ValueRangeError, match=r"elite: expected 0 <= elite < population \(4\), got 4"):
        GASettings(population=4, elite=4)
    with pytest.raises(redopt.ValueRangeError, match=r"population: expected a whole number in \[2, 10000\], got 1"):
        GASettings(population=1, elite=0, immigrants=0)
    with pytest.raises(redopt.ValueRangeError, match="immigrants"):
        GASettings(population=5, elite=2, immigrants=4)
    with pytest.raises(redopt.ValueRangeError, match=r"mutation_rate: expected a finite number in \[0, 1\], got 1.5"):
        GASettings(mutation_rate=1.5)
    with pytest.raises(redopt.ValueRangeError, match=r"tournament: expected a size in \[1, population \(4\)\], got 5"):
        GASettings(population=4, elite=1, immigrants=1, tournament=5)
    with pytest.raises(redopt.ConfigError, match=r"ik_iterations: expected a whole number in \[0, 1000\], got 2.5"):
        GASettings(ik_iterations=2.5)


def test_the_preview_resolvers_pass_the_declared_ga_settings_on():
    from solvers.ga import GAOptions
    from solvers.multipreview import MultiPreview

    r = MultiPreview(population=12, elite=1, ik_iterations=5)
    assert r.ga_settings.population == 12 and r.ga_settings.elite == 1 and r.ga_settings.ik_iterations == 5
    assert set(GAOptions.parameters()) <= set(MultiPreview.parameters())  # declared once, in solvers.ga
    engine_only = set(GASettings.parameters()) - set(GAOptions.parameters())
    assert engine_only == {"init_sigma", "ik_damping", "hand_tolerance", "angle_tolerance", "switch_threshold"}
    assert not engine_only & set(MultiPreview.parameters())
    assert r.ga_settings.init_sigma == GASettings.parameters()["init_sigma"].default


def test_repaired_individuals_reach_their_targets(straight):
    ga = _ga(straight, 0)
    targets = straight.trajectory.preview(0.0, 0.3, 3)[0]
    res = ga.step(straight.q0, targets)
    assert ga.pop.shape == (3, 30, 7) and res.best.shape == (3, 7)
    np.testing.assert_allclose(straight.robot.hand_position(res.best), targets, atol=1e-3)
    fit_ok = ga.fit > 0
    err = np.linalg.norm(straight.robot.hand_position(ga.pop) - targets[:, None], axis=-1)
    assert np.all(err[fit_ok] < 1e-3) and fit_ok.mean() > 0.5
    assert np.all(straight.robot.within_limits(ga.pop))


def test_deterministic_with_a_seed(straight):
    targets = straight.trajectory.preview(0.0, 0.3, 3)[0]
    runs = []
    for _ in range(2):
        ga = _ga(straight, 42)
        runs.append([ga.step(straight.q0, targets).best for _ in range(5)])
    np.testing.assert_array_equal(np.array(runs[0]), np.array(runs[1]))
    other = _ga(straight, 43)
    assert not np.array_equal([other.step(straight.q0, targets).best for _ in range(5)], runs[0])


def test_improves_amsip_on_a_static_target(straight):
    ga = _ga(straight, 1, count=1)
    target = straight.trajectory.position(5.0)[None]
    first = ga.step(straight.q0, target)
    initial_best = first.best_fitness[0]
    for _ in range(40):
        last = ga.step(straight.q0, target)
    assert last.best_fitness[0] > 1.05 * initial_best  # measured: +15 % after 40 generations
    assert last.mean_fitness[0] > first.mean_fitness[0]


def test_generations_per_step(straight):
    target = straight.trajectory.position(5.0)[None]
    one, three = _ga(straight, 5, count=1), _ga(straight, 5, count=1, generations_per_step=3)
    f1 = [one.step(straight.q0, target).best_fitness[0] for _ in range(6)]
    f3 = [three.step(straight.q0, target).best_fitness[0] for _ in range(2)]
    assert f3[-1] >= 0.9 * f1[-1]  # 2 x 3 generations reach about what 6 x 1 do
