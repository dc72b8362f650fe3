"""The Kalman filter's update with the count a reading lies in (core.estimation.quantisation)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from gaze_control.core.estimation.kalman import INTERVAL_MAX_NOISE, KalmanConfig, KalmanFilter
from gaze_control.core.estimation.quantisation import truncated_moments
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import SimulatedAxis

from estimation_helpers import pan_axis, saccade_command

SAMPLE_TIME = 1e-3


def grid_moments(mean: float, std: float, low: float, high: float) -> tuple[float, float]:
    """The truncated Gaussian's mean and variance by quadrature on a fine grid.

    scipy's truncnorm loses its digits far in the tails; here the exponent is shifted to its maximum,
    so that nothing underflows.
    """
    u = np.linspace(low, high, 200001)
    exponent = -((u - mean) ** 2) / (2.0 * std**2)
    weight = np.exp(exponent - exponent.max())
    mass = np.trapezoid(weight, u)
    centre = np.trapezoid(weight * u, u) / mass
    return float(centre), float(np.trapezoid(weight * (u - centre) ** 2, u) / mass)


@pytest.mark.parametrize("mean", [-12.0, -8.5, -3.0, -0.4, 0.0, 0.3, 0.45, 2.0, 7.9, 8.1, 12.0, 30.0])
@pytest.mark.parametrize("std", [0.05, 1.0, 3.0])
@pytest.mark.parametrize(("low", "high"), [(-1.0, -0.99), (0.0, 0.5), (0.5, 2.5)])
def test_the_truncated_moments_are_the_quadratures(mean: float, std: float, low: float, high: float) -> None:
    """Inside, at the edges and far in either tail, where the exponential limit is within 2 % of the variance."""
    expected_mean, expected_variance = grid_moments(mean, std, low, high)
    found_mean, found_variance = truncated_moments(mean, std, low, high)
    assert low <= found_mean <= high
    assert found_mean == pytest.approx(expected_mean, abs=2e-3 * min(std, high - low))
    assert found_variance == pytest.approx(expected_variance, rel=0.025)
    if abs(mean - 0.5 * (low + high)) < 4.0 * std:  # no tail: the exact formulas
        assert found_mean == pytest.approx(expected_mean, abs=1e-6 * min(std, high - low))
        assert found_variance == pytest.approx(expected_variance, rel=1e-5)


def test_far_tails_and_a_tiny_spread_stay_finite() -> None:
    """A prediction a billion of its std from the count: the count's near edge, no overflow, no NaN."""
    mean, variance = truncated_moments(0.0, 1e-12, 1e-3, 2e-3)
    assert mean == pytest.approx(1e-3) and 0.0 <= variance < 1e-30
    mean, variance = truncated_moments(0.0, 1e-3, -1e3, -0.9e3)
    assert mean == pytest.approx(-0.9e3) and 0.0 <= variance < 1e-10


def braking_errors(bits: int, noise: float, *, point: bool) -> tuple[float, float]:
    """RMS position [counts] and velocity [counts/sample] error while the saccades' last counts pass.

    The samples at 0.05 to 1.5 counts a sample (the end of the braking and the start of a saccade);
    `point`: the reading taken as a point of variance q^2/12 + sigma^2 (the measurement_noise override).
    """
    config = pan_axis("3c").with_changes(encoder_counts=2**bits, position_noise=noise)
    count = config.encoder_resolution
    kalman_config = KalmanConfig(torque_constant=config.plant.torque_constant, encoder_counts=2**bits,
                                 position_noise=noise)
    if point:
        kalman_config = replace(kalman_config, measurement_noise=kalman_config.encoder_std)
    axis = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman = KalmanFilter(kalman_config, sample_time=SAMPLE_TIME)
    model, applied = true_model(config.plant), 0.0
    position_errors: list[float] = []
    velocity_errors: list[float] = []
    for k in range(3000):
        estimate = kalman.step(k, axis.measure(), applied, model)
        if k >= 100 and 0.05 <= abs(axis.velocity) * SAMPLE_TIME / count <= 1.5:
            position_errors.append((estimate.position - axis.position) / count)
            velocity_errors.append((estimate.velocity - axis.velocity) * SAMPLE_TIME / count)
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    assert len(position_errors) > 100
    return float(np.sqrt(np.mean(np.square(position_errors)))), float(np.sqrt(np.mean(np.square(velocity_errors))))


@pytest.mark.parametrize(("bits", "noise"), [(12, 0.0), (12, 3e-5), (13, 0.0)])
def test_the_count_as_an_interval_tracks_the_last_counts_closer_than_the_point(bits: int, noise: float) -> None:
    """Where the axis crosses a count every few samples, the edges it crosses are what the readings tell."""
    interval = braking_errors(bits, noise, point=False)
    point = braking_errors(bits, noise, point=True)
    # Measured (position, velocity): 12 bits 0.77, 0.81 of the point's; 13 bits 0.89, 0.94.
    assert interval[0] < 0.9 * point[0] and interval[1] < 0.96 * point[1]


@pytest.mark.parametrize(("bits", "noise", "override", "expected"),
                         [(12, 0.0, 0.0, True), (12, 7e-5, 0.0, True), (12, 8e-5, 0.0, False),
                          (17, 2e-6, 0.0, True), (17, 1e-4, 0.0, False), (12, 0.0, 4e-4, False)])
def test_the_count_is_used_for_a_quiet_encoder_without_an_override(bits: int, noise: float, override: float,
                                                                 expected: bool) -> None:
    """Up to INTERVAL_MAX_NOISE counts of noise (a 12-bit count is 1.53e-3 rad, a 17-bit one 4.8e-5 rad)."""
    config = KalmanConfig(torque_constant=0.51, encoder_counts=2**bits, position_noise=noise,
                          measurement_noise=override)
    assert config.interval_update is expected
    assert INTERVAL_MAX_NOISE == 0.05

