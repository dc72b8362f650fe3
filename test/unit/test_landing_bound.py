"""How well readings place a resting axis (core.analysis.landing_bound): information, Cramer-Rao bound, fails."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from gaze_control.core.analysis.landing_bound import landing_fail_probability, reading_information, rest_position_bound
from gaze_control.core.encoder import readable_span

COUNT_12 = 2.0 * math.pi / 4096
NOISE = 2e-4  # [rad]: 0.13 counts at 12 bits


def _information_by_difference(x: float, count: float, noise: float) -> float:
    """Sum p_k'^2 / p_k with p_k from scipy and its derivative by central differences."""
    k = np.arange(math.floor(x / count) - 10, math.ceil(x / count) + 11)
    h = 1e-4 * noise

    def p(at: float) -> np.ndarray:
        return norm.cdf(((k + 0.5) * count - at) / noise) - norm.cdf(((k - 0.5) * count - at) / noise)

    slope, mass = (p(x + h) - p(x - h)) / (2.0 * h), p(x)
    keep = mass > 1e-300
    return float(np.sum(slope[keep] ** 2 / mass[keep]))


@pytest.mark.parametrize("offset", [0.0, 0.2, 0.4, 0.5, 0.77])  # counts from a count's centre
def test_the_information_is_the_expected_squared_score(offset: float) -> None:
    x = (114 + offset) * COUNT_12
    assert reading_information(x, COUNT_12, NOISE) == pytest.approx(_information_by_difference(x, COUNT_12, NOISE),
                                                                    rel=1e-5)


def test_a_boundary_says_far_more_than_a_count_middle_and_fine_counts_give_the_noise_alone() -> None:
    middle, boundary = reading_information(114 * COUNT_12, COUNT_12, NOISE), reading_information(
        114.5 * COUNT_12, COUNT_12, NOISE)
    assert boundary > 100.0 * middle  # 0.13 counts of noise: about 300x
    fine = NOISE / 50.0
    assert reading_information(0.3 * fine, fine, NOISE) == pytest.approx(1.0 / NOISE**2, rel=1e-2)
    with pytest.raises(ValueError):
        reading_information(0.0, COUNT_12, 0.0)


def test_the_bound_of_a_resting_axis_is_that_of_independent_readings() -> None:
    x = 114.3 * COUNT_12
    path = [x] * 25
    one = reading_information(x, COUNT_12, NOISE)
    assert rest_position_bound(path, 24, COUNT_12, NOISE, unknowns=1) == pytest.approx(1.0 / math.sqrt(25 * one))
    # At rest all along, a velocity offset changes nothing the readings see: no bound.
    assert rest_position_bound(path, 0, COUNT_12, NOISE, unknowns=2) == math.inf
    with pytest.raises(ValueError):
        rest_position_bound(path, 24, COUNT_12, NOISE, unknowns=4)


def test_more_unknowns_widen_the_bound_and_more_samples_narrow_it() -> None:
    # Braking at 200 rad/s^2 onto rest, then 10 samples at rest.
    t = np.arange(-60, 11) * 1e-3
    path = list(114.0 * COUNT_12 - 0.5 * 200.0 * np.minimum(t, 0.0) ** 2)
    rest = 60
    bounds = [rest_position_bound(path, rest, COUNT_12, NOISE, unknowns=u) for u in (1, 2, 3)]
    assert bounds[0] < bounds[1] < bounds[2] < math.inf
    shorter = rest_position_bound(path[30:], rest - 30, COUNT_12, NOISE, unknowns=2)
    assert shorter > bounds[1]


def test_a_landing_without_spread_fails_as_the_ideal_hold() -> None:
    span = readable_span(math.radians(10.0), COUNT_12, math.radians(0.05))
    assert span is not None
    half = 0.5 * (span.high - span.low)
    assert landing_fail_probability(0.0, half, NOISE, 300) == pytest.approx(span.outside_probability(NOISE, 300),
                                                                             rel=1e-9)
    spreads = [landing_fail_probability(s * COUNT_12, half, NOISE, 300) for s in (0.05, 0.1, 0.2)]
    assert spreads == sorted(spreads)
    assert spreads[1] == pytest.approx(0.26, abs=0.02)  # the module's figure at 0.1 counts
