"""The discrete model (7) and the mapping (8), against the simulated axis (1-sample delay, 17 bit)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.estimation.regression import (
    model_from_per_inertia,
    model_from_theta,
    per_inertia_from_model,
    regression_sample,
    theta_from_model,
)
from gaze_control.core.model import AxisModel
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import AxisConfig, SimulatedAxis

from estimation_helpers import pan_axis

SAMPLE_TIME = 1e-3
PLANTS = ["3c", "5c"]


def square_wave_stream(config: AxisConfig, seconds: float) -> list[tuple[float, float]]:
    """(phi_k, applied current over (t_{k-1}, t_k]) under a bang-bang switching feedback, +-20 deg."""
    axis = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1)
    stream, applied = [], 0.0
    for k in range(round(seconds / SAMPLE_TIME)):
        position = axis.measure()
        stream.append((position, applied))
        target = math.radians(20.0) * (1.0 if (k // 250) % 2 else -1.0)
        # Distance needed to stop at 80 % of the full deceleration: switch when it is reached.
        deceleration = 0.8 * config.plant.torque_constant * config.max_current / config.plant.inertia
        braking = axis.velocity * abs(axis.velocity) / (2.0 * deceleration)
        applied = axis.advance(math.copysign(config.max_current, target - axis.position - braking))
    return stream


def moving_equations(
    stream: list[tuple[float, float]], *, literal_current: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """(7) for every window moving one way at >= 0.3 rad/s; literal: b2 times I_{k-2} alone."""
    outputs, regressors = [], []
    for k in range(2, len(stream)):
        (before, _), (previous, previous_current), (position, current) = stream[k - 2 : k + 1]
        first, second = previous - before, position - previous
        if first * second <= 0.0 or min(abs(first), abs(second)) < 0.3 * SAMPLE_TIME:
            continue
        sample = regression_sample((position, previous, before), (current, previous_current), sample_time=SAMPLE_TIME)
        regressor = sample.regressor.copy()
        if literal_current:
            regressor[2] = previous_current  # the current commanded at k-2, acting over (t_{k-2}, t_{k-1}]
        outputs.append(sample.output)
        regressors.append(regressor)
    return np.array(outputs), np.array(regressors)


@pytest.mark.parametrize("plant", PLANTS)
def test_mapping_8_round_trips(plant: str) -> None:
    model = true_model(pan_axis(plant).plant)
    theta = theta_from_model(model, torque_constant=0.51, sample_time=SAMPLE_TIME)
    back = model_from_theta(theta, torque_constant=0.51, sample_time=SAMPLE_TIME)
    assert back.as_tuple() == pytest.approx(model.as_tuple(), rel=1e-6)
    per_inertia = per_inertia_from_model(model, torque_constant=0.51)
    assert model_from_per_inertia(per_inertia, torque_constant=0.51).as_tuple() == pytest.approx(model.as_tuple())


def test_theta_follows_the_paper_definitions() -> None:
    model = AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.2, coulomb_friction=0.15, unbalance_torque=0.1)
    t, j = SAMPLE_TIME, 0.026
    a1, a2 = t * 0.05 / j - 2.0, 1.0 - t * 0.05 / j + 0.2 * t**2 / j
    expected = [a1, a2, 0.51 * t**2 / j, 0.15 * t**2 / j, 0.1 * t**2 / j]
    assert theta_from_model(model, torque_constant=0.51, sample_time=t) == pytest.approx(expected, rel=1e-12)


def test_per_inertia_form_is_the_position_form_of_7() -> None:
    model = AxisModel(0.026, 0.05, 0.2, 0.15, 0.1)
    a1, a2, b2, delta1, delta2 = theta_from_model(model, torque_constant=0.51, sample_time=SAMPLE_TIME)
    per_inertia = per_inertia_from_model(model, torque_constant=0.51)
    rng = np.random.default_rng(1)
    for _ in range(20):
        before, previous, position = rng.uniform(-0.5, 0.5, 3)
        currents = tuple(rng.uniform(-10.0, 10.0, 2))
        predicted_7 = (
            -a1 * previous
            - a2 * before
            + b2 * 0.5 * sum(currents)
            - delta1 * math.copysign(1.0, previous - before)
            - delta2 * math.cos(before)
        )
        sample = regression_sample((position, previous, before), currents, sample_time=SAMPLE_TIME)
        # The sample's output is exactly phi_k's second difference: equal residuals in both forms.
        residual_7 = (position - predicted_7) / SAMPLE_TIME**2
        assert sample.output - sample.regressor @ per_inertia == pytest.approx(residual_7, rel=1e-6, abs=1e-6)


def test_a_window_at_rest_has_no_sign() -> None:
    sample = regression_sample((0.1, 0.1, 0.1), (1.0, 1.0), sample_time=SAMPLE_TIME)
    assert sample.regressor[3] == 0.0


@pytest.mark.parametrize("plant", PLANTS)
def test_true_parameters_explain_the_simulated_axis(plant: str) -> None:
    config = pan_axis(plant)
    outputs, regressors = moving_equations(square_wave_stream(config, 1.0))
    residuals = outputs - regressors @ per_inertia_from_model(true_model(config.plant), torque_constant=0.51)
    # What is left is the encoder: three quantised positions, (1 + 4 + 1) q^2 / 12 over T^4.
    quantisation = config.encoder_resolution / math.sqrt(2.0) / SAMPLE_TIME**2
    assert len(outputs) > 300
    assert np.sqrt(np.mean(residuals**2)) < 1.2 * quantisation
    assert abs(np.mean(residuals)) < 0.1 * quantisation


@pytest.mark.parametrize("plant", PLANTS)
def test_averaged_current_removes_the_inertia_bias_of_the_literal_regressor(plant: str) -> None:
    config = pan_axis(plant)
    stream = square_wave_stream(config, 2.0)
    inertia = {}
    for literal in (False, True):
        outputs, regressors = moving_equations(stream, literal_current=literal)
        fit = np.linalg.lstsq(regressors, outputs, rcond=None)[0]
        inertia[literal] = model_from_per_inertia(fit, torque_constant=0.51).inertia
    true_inertia = config.plant.inertia
    # Single-sample equations: ~1 % of quantisation noise on 2 s of data (the estimator sums them).
    assert abs(inertia[False] / true_inertia - 1.0) < 0.015
    assert inertia[True] / true_inertia - 1.0 > 0.1
