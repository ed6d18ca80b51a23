"""Configuration predictors (Eq. 13)."""

from __future__ import annotations

import numpy as np
import pytest

import redopt
from redopt.prediction import FirstOrder, Hold, make_predictor


def test_first_order_is_exact_on_linear_motion(rng):
    q0, v, h = rng.normal(size=7), rng.normal(size=7), 0.03
    t = 2.0
    q, q_prev = q0 + v * t, q0 + v * (t - h)
    horizons = np.array([0.15, 0.3, 1.2])
    np.testing.assert_allclose(
        FirstOrder().predict(q, q_prev, h, horizons), q0 + v * (t + horizons[:, None]), atol=1e-12
    )


def test_first_order_matches_eq_13(rng):
    q, q_prev, h = rng.normal(size=7), rng.normal(size=7), 0.03
    i, tt = 2, 0.6
    expected = (1 + i * tt / h) * q - (i * tt / h) * q_prev
    np.testing.assert_allclose(FirstOrder().predict(q, q_prev, h, np.array([i * tt]))[0], expected)


def test_hold_and_registry(rng):
    q = rng.normal(size=3)
    np.testing.assert_array_equal(Hold().predict(q, q * 0, 0.03, np.array([1.0, 2.0])), [q, q])
    assert isinstance(make_predictor("first_order"), FirstOrder)
    with pytest.raises(redopt.UnknownNameError, match="valid: first_order, hold"):
        make_predictor("second_order")
