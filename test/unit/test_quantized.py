"""A Gaussian conditioned on a reading's interval (core.estimation.quantized) against scipy's truncnorm."""

from __future__ import annotations

import math

import pytest
from scipy.stats import truncnorm

from gaze_control.core.estimation.quantized import truncated_normal_moments


@pytest.mark.parametrize(("low", "high"), [
    (-0.5, 0.5), (-3.0, 0.2), (0.2, 3.0), (-0.01, 0.01),  # around the mean, narrow and wide
    (2.0, 3.0), (-3.0, -2.0), (6.0, 7.0), (-12.0, -9.0), (25.0, 26.0),  # a tail, each side, far out
    (1.0, math.inf), (-math.inf, -4.0), (-math.inf, math.inf),  # half-open and open
])
@pytest.mark.parametrize(("mean", "std"), [(0.0, 1.0), (3e-4, 2e-5)])
def test_the_moments_are_those_of_the_truncated_normal(low: float, high: float, mean: float, std: float) -> None:
    expected_mean, expected_variance = truncnorm.stats(low, high, loc=mean, scale=std, moments="mv")
    got_mean, got_variance = truncated_normal_moments(mean, std**2, mean + low * std, mean + high * std)
    assert got_mean == pytest.approx(float(expected_mean), rel=1e-7, abs=1e-9 * std)
    assert got_variance == pytest.approx(float(expected_variance), rel=1e-5, abs=1e-12 * std**2)


def test_beyond_erfc_the_tail_is_its_asymptote_and_stays_in_the_interval() -> None:
    mean, variance = truncated_normal_moments(0.0, 1.0, 40.0, 41.0)
    assert mean == pytest.approx(40.0 + 1.0 / 40.0, rel=1e-4)
    assert variance == pytest.approx(1.0 / 40.0**2, rel=1e-2)
    mean, variance = truncated_normal_moments(0.0, 1.0, -40.001, -40.0)  # narrower than the tail's spread
    assert -40.001 <= mean <= -40.0
    assert 0.0 < variance <= 0.001**2 / 12.0


def test_far_inside_a_wide_interval_nothing_changes() -> None:
    mean, variance = truncated_normal_moments(0.1, 1e-4, -1.0, 1.0)
    assert mean == pytest.approx(0.1, abs=1e-12)
    assert variance == pytest.approx(1e-4, rel=1e-9)
