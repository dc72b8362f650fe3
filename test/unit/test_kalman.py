"""The Kalman filter of (13)-(16) against the simulated axis (1-sample delay, 17-bit encoder)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from scipy.linalg import expm

from gaze_control.core.estimation.kalman import (
    KalmanConfig,
    KalmanFilter,
    KalmanStatus,
    StateEstimate,
    discrete_model,
    feedforward_current,
)
from gaze_control.core.estimation.parameter_estimation import ParameterEstimator, ParameterEstimatorConfig
from gaze_control.core.estimation.rls import ParameterBounds, RlsConfig
from gaze_control.core.model import AxisModel
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py.errors import ParameterValueError
from gaze_sim.axis import AxisConfig, SimulatedAxis

from estimation_helpers import pan_axis, saccade_command

SAMPLE_TIME = 1e-3
PLANTS = ["3c", "5c"]


def new_filter(config: AxisConfig) -> KalmanFilter:
    return KalmanFilter(KalmanConfig(torque_constant=config.plant.torque_constant), sample_time=SAMPLE_TIME)


@dataclass(frozen=True)
class Record:
    index: int
    estimate: StateEstimate
    position: float  # true [rad]
    velocity: float  # true [rad/s]


Sample = tuple[int, float, float]  # index, measured position, applied current


def run(
    config: AxisConfig,
    seconds: float,
    *,
    model: Callable[[Sample], AxisModel] | None = None,
    external_torque_from: tuple[float, float] | None = None,
    fault: Callable[[Sample], list[Sample]] = lambda sample: [sample],
) -> list[Record]:
    """Simulate the axis for `seconds` with the filter estimating its state.

    `model` gives the filter its model per sample (default: the truth); `fault` turns a driver sample
    into what reaches the filter; external_torque_from = (time, torque).
    """
    axis = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman, records, applied = new_filter(config), [], 0.0
    for k in range(round(seconds / SAMPLE_TIME)):
        if external_torque_from is not None and k == round(external_torque_from[0] / SAMPLE_TIME):
            pushed = config.plant.with_changes(external_torque=external_torque_from[1])
            axis.reconfigure(config.with_changes(plant=pushed))
        driver_sample = (k, axis.measure(), applied)
        current_model = true_model(config.plant) if model is None else model(driver_sample)
        for sample in fault(driver_sample):
            records.append(Record(k, kalman.step(*sample, current_model), axis.position, axis.velocity))
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    return records


def relative_velocity_error(records: list[Record]) -> float:
    """RMS velocity error over the saccades (|phi_dot| >= 0.1 rad/s), relative to their RMS speed."""
    moving = [(r.estimate.velocity, r.velocity) for r in records if abs(r.velocity) >= 0.1]
    error = np.array([estimate - truth for estimate, truth in moving])
    speed = np.array([truth for _, truth in moving])
    return float(np.sqrt(np.mean(error**2)) / np.sqrt(np.mean(speed**2)))


def matrix_filter(config: KalmanConfig, model: AxisModel, samples: list[Sample]) -> np.ndarray:
    """The textbook equations of (13)-(16) in matrix form: x, P = A x + B u, A P A' + Q; then K = P C' / S."""
    a, b = discrete_model(model, torque_constant=config.torque_constant, sample_time=SAMPLE_TIME)
    t = SAMPLE_TIME
    ramp = np.array([[t**3 / 3.0, t**2 / 2.0], [t**2 / 2.0, t]])
    q = np.zeros((4, 4))
    q[:2, :2], q[2:, 2:] = (config.torque_noise / model.inertia) ** 2 * ramp, config.disturbance_noise**2 * ramp
    r = config.measurement_std**2
    x = np.array([samples[0][1], 0.0, 0.0, 0.0])
    p = np.diag(np.square([config.measurement_std, config.initial_velocity_std, config.initial_disturbance_std,
                           config.initial_disturbance_rate_std]))
    states = [x]
    for (_, position, current), (_, previous_position, previous_current) in zip(samples[1:], samples):
        feedforward = feedforward_current(model, position=x[0], velocity=x[1], torque_constant=config.torque_constant,
                                          speed_threshold=config.coulomb_speed_threshold)
        x, p = a @ x + b * (current - feedforward), a @ p @ a.T + q
        gain = p[:, 0] / (p[0, 0] + r)
        x, p = x + gain * (position - x[0]), p - np.outer(gain, p[0])
        states.append(x)
    return np.array(states)


@pytest.mark.parametrize("counts", [2**12, 2**17])
def test_the_filter_computes_the_matrix_equations(counts: int) -> None:
    """The per-sample arithmetic, written out on floats for speed, is (13)-(16) to rounding."""
    config = pan_axis("3c").with_changes(encoder_counts=counts, position_noise=1e-4)
    axis, samples, applied = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1, seed=1), [], 0.0
    for k in range(1500):
        samples.append((k, axis.measure(), applied))
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    kalman_config = KalmanConfig(torque_constant=config.plant.torque_constant, encoder_counts=counts,
                                 position_noise=1e-4)
    kalman, model = KalmanFilter(kalman_config, sample_time=SAMPLE_TIME), true_model(config.plant)
    estimates = [kalman.step(*sample, model) for sample in samples]
    assert all(e.status is KalmanStatus.CORRECTED for e in estimates[1:])
    found = np.array([[e.position, e.velocity, e.disturbance_torque, e.disturbance_torque_rate] for e in estimates])
    expected = matrix_filter(kalman_config, model, samples)
    assert np.max(np.abs(found - expected), axis=0) == pytest.approx(np.zeros(4), abs=1e-9)
    assert np.max(np.abs(expected[:, 1])) > 1.0  # the run moved: saccades, not a resting axis


@pytest.mark.parametrize("plant", PLANTS)
def test_velocity_is_within_2_percent_rms_during_saccades(plant: str) -> None:
    records = run(pan_axis(plant), 3.0)
    assert all(r.estimate.status is KalmanStatus.CORRECTED for r in records[1:])
    assert relative_velocity_error([r for r in records if r.index >= 100]) <= 0.02


@pytest.mark.parametrize("plant", PLANTS)
def test_velocity_is_within_2_percent_rms_with_estimated_parameters(plant: str) -> None:
    config = pan_axis(plant)
    truth = true_model(config.plant).as_tuple()
    bounds = ParameterBounds(lower=AxisModel(0.005, 0.0, 0.0, 0.0, -2.0), upper=AxisModel(0.2, 1.0, 2.0, 2.0, 2.0))
    estimator = ParameterEstimator(
        ParameterEstimatorConfig(
            initial_model=AxisModel(2.0 * truth[0], *(1.5 * v for v in truth[1:])),
            rls=RlsConfig(torque_constant=config.plant.torque_constant, bounds=bounds),
        ),
        sample_time=SAMPLE_TIME,
    )
    records = run(config, 3.0, model=lambda sample: estimator.update(*sample).model)
    assert relative_velocity_error([r for r in records if r.index >= 1000]) <= 0.02


@pytest.mark.parametrize("plant", PLANTS)
@pytest.mark.parametrize("torque", [0.5, -1.0])
def test_disturbance_estimate_follows_a_step_of_external_torque(plant: str, torque: float) -> None:
    records = run(pan_axis(plant), 1.6, external_torque_from=(1.0, torque))
    before = [r.estimate.disturbance_torque for r in records if 500 <= r.index < 1000]
    after = [(r.index - 1000, r.estimate.disturbance_torque - torque) for r in records if r.index >= 1000]
    assert np.median(np.abs(before)) < 0.02
    reached = next(samples for samples, error in after if abs(error) < 0.1 * abs(torque))
    assert reached * SAMPLE_TIME <= 0.1
    assert np.median([abs(error) for samples, error in after if samples >= 150]) <= 0.05 * abs(torque)
    assert relative_velocity_error(records[100:]) <= 0.02


@pytest.mark.parametrize("plant", PLANTS)
def test_nan_repeated_outlier_and_gap_give_no_nan_and_no_jump(plant: str) -> None:
    gap = range(1205, 1255)  # 50 samples lost during a saccade

    def fault(sample: Sample) -> list[Sample]:
        index, position, current = sample
        if index == 700:
            return [(index, math.nan, current)]
        if index == 800:
            return [sample, sample]
        if index == 900:
            return [(index, position + math.radians(2.0), current)]
        return [] if index in gap else [sample]

    records = run(pan_axis(plant), 1.5, fault=fault)
    for r in records:
        values = (r.estimate.position, r.estimate.velocity, r.estimate.disturbance_torque)
        assert all(math.isfinite(v) for v in values)
    by_index: dict[int, list[Record]] = {}
    for r in records:
        by_index.setdefault(r.index, []).append(r)
    assert by_index[700][0].estimate.status is KalmanStatus.MISSING_POSITION
    first, again = by_index[800]
    assert again.estimate.status is KalmanStatus.REPEATED_SAMPLE
    assert (again.estimate.position, again.estimate.velocity) == (first.estimate.position, first.estimate.velocity)
    outlier = by_index[900][0]
    assert outlier.estimate.gated
    assert abs(outlier.estimate.position - outlier.position) < math.radians(0.01)
    resumed = by_index[gap.stop][0]
    assert resumed.estimate.predictions == len(gap) + 1
    # Position is right at once; the velocity after the second sample (a current switch inside
    # the gap cannot be seen in one position).
    assert abs(resumed.estimate.position - resumed.position) < math.radians(0.01)
    for r in records:
        if 600 <= r.index < gap.start or gap.stop + 2 <= r.index < gap.stop + 50:
            assert abs(r.estimate.position - r.position) < math.radians(0.01)
            assert abs(r.estimate.velocity - r.velocity) < 0.1


def test_invalid_model_or_current_falls_back_to_the_last_valid_one() -> None:
    config = pan_axis("3c")
    model = true_model(config.plant)
    kalman = new_filter(config)
    kalman.step(0, 0.0, 0.0, model)
    kalman.step(1, 0.0, 1.0, model)
    broken = AxisModel(math.nan, 0.05, 0.2, 0.15, 0.1)
    estimate = kalman.step(2, 0.0, 1.0, broken)
    assert estimate.invalid_model and estimate.status is KalmanStatus.CORRECTED
    estimate = kalman.step(3, 0.0, math.inf, model)
    assert estimate.invalid_current and not estimate.invalid_model
    assert all(math.isfinite(v) for v in (estimate.position, estimate.velocity, estimate.disturbance_torque))


def test_start_waits_for_a_valid_position_and_model() -> None:
    config = pan_axis("3c")
    kalman = new_filter(config)
    assert kalman.step(0, 0.1, 0.0, AxisModel(-1.0, 0.0, 0.0, 0.0, 0.0)).status is KalmanStatus.UNINITIALIZED
    estimate = kalman.step(1, math.nan, 0.0, true_model(config.plant))
    assert estimate.status is KalmanStatus.UNINITIALIZED and estimate.position == 0.0
    estimate = kalman.step(2, 0.1, 0.0, true_model(config.plant))
    assert estimate.status is KalmanStatus.INITIALIZED and estimate.position == 0.1


def test_a_gap_longer_than_allowed_restarts_at_the_measurement() -> None:
    config = pan_axis("3c")
    kalman = KalmanFilter(KalmanConfig(torque_constant=0.51, max_gap_samples=100), sample_time=SAMPLE_TIME)
    kalman.step(0, 0.0, 5.0, true_model(config.plant))
    estimate = kalman.step(102, 0.3, 0.0, true_model(config.plant))
    assert estimate.status is KalmanStatus.INITIALIZED
    assert (estimate.position, estimate.velocity) == (0.3, 0.0)


@pytest.mark.parametrize("plant", PLANTS)
def test_discretisation_matches_the_zero_order_hold_to_third_order(plant: str) -> None:
    model, t = true_model(pan_axis(plant).plant), SAMPLE_TIME
    j = model.inertia
    f = np.array(
        [[0, 1, 0, 0], [-model.spring / j, -model.viscous_friction / j, -1 / j, 0], [0, 0, 0, 1], [0, 0, 0, 0]]
    )
    augmented = np.zeros((5, 5))
    augmented[:4, :4], augmented[1, 4] = f, 0.51 / j
    exact = expm(augmented * t)
    a, b = discrete_model(model, torque_constant=0.51, sample_time=t)
    assert np.max(np.abs(a - exact[:4, :4])) < 1e-6
    assert np.max(np.abs(b - exact[:4, 4]) / np.max(np.abs(exact[:4, 4]))) < 1e-5


def test_feedforward_is_9_with_no_coulomb_term_near_rest() -> None:
    model = AxisModel(0.026, 0.05, 0.2, 0.15, 0.1)
    moving = feedforward_current(model, position=0.3, velocity=-2.0, torque_constant=0.51, speed_threshold=0.05)
    assert moving == pytest.approx((-0.15 + 0.1 * math.cos(0.3)) / 0.51)
    resting = feedforward_current(model, position=0.3, velocity=0.01, torque_constant=0.51, speed_threshold=0.05)
    assert resting == pytest.approx(0.1 * math.cos(0.3) / 0.51)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"torque_constant": 0.0}, "torque_constant"),
        ({"measurement_noise": -1.0}, "measurement_noise"),
        ({"disturbance_noise": math.nan}, "disturbance_noise"),
        ({"innovation_gate": 0.0}, "innovation_gate"),
        ({"max_rejected_samples": 0}, "max_rejected_samples"),
        ({"encoder_counts": 2}, "encoder_counts"),
        ({"position_noise": -1e-4}, "position_noise"),
        ({"innovation_window": 0}, "innovation_window"),
    ],
)
def test_config_refuses_values_out_of_range(changes: dict[str, float], field: str) -> None:
    with pytest.raises(ParameterValueError, match=rf"{field} = .* out of range: allowed"):
        KalmanConfig(**{"torque_constant": 0.51, **changes})


def test_sample_time_must_be_positive() -> None:
    with pytest.raises(ParameterValueError, match=r"sample_time = -0.001 is out of range"):
        KalmanFilter(KalmanConfig(torque_constant=0.51), sample_time=-0.001)


def test_the_measurement_noise_comes_from_the_encoder_unless_overridden() -> None:
    count = 2.0 * math.pi / 2**14
    config = KalmanConfig(torque_constant=0.51, encoder_counts=2**14, position_noise=1e-4)
    assert config.measurement_std == pytest.approx(math.sqrt(count**2 / 12.0 + 1e-8))
    assert KalmanConfig(torque_constant=0.51).measurement_std == pytest.approx(2.0 * math.pi / 2**17 / math.sqrt(12.0))
    override = KalmanConfig(torque_constant=0.51, encoder_counts=2**14, measurement_noise=3e-5)
    assert override.measurement_std == 3e-5
    assert override.encoder_std == pytest.approx(count / math.sqrt(12.0))


def innovation_ratio_after_saccades(encoder_counts: int, position_noise: float, config: KalmanConfig) -> float:
    axis_config = pan_axis("3c").with_changes(encoder_counts=encoder_counts, position_noise=position_noise)
    axis = SimulatedAxis(axis_config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman, applied = KalmanFilter(config, sample_time=SAMPLE_TIME), 0.0
    for k in range(3000):
        kalman.step(k, axis.measure(), applied, true_model(axis_config.plant))
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    return kalman.innovation_ratio


@pytest.mark.parametrize(("counts", "noise"), [(2**14, 0.0), (2**17, 1e-4), (2**20, 2e-4)])
def test_the_innovations_agree_with_the_encoder_noise_and_expose_a_wrong_one(counts: int, noise: float) -> None:
    from_encoder = KalmanConfig(torque_constant=0.51, encoder_counts=counts, position_noise=noise)
    assert 0.3 < innovation_ratio_after_saccades(counts, noise, from_encoder) < 1.5
    # The filter told of a 17-bit encoder without noise (the old fixed default): noisier than it thinks.
    assert innovation_ratio_after_saccades(counts, noise, KalmanConfig(torque_constant=0.51)) > 4.0


def test_the_innovation_ratio_is_nan_until_a_window_is_full() -> None:
    kalman = KalmanFilter(KalmanConfig(torque_constant=0.51, innovation_window=10), sample_time=SAMPLE_TIME)
    model = AxisModel(0.026, 0.05, 0.2, 0.15, 0.1)
    for k in range(10):
        kalman.step(k, 0.0, 0.0, model)
        assert math.isnan(kalman.innovation_ratio)
    kalman.step(10, 0.0, 0.0, model)
    assert 0.0 <= kalman.innovation_ratio < 0.01  # a still axis: innovations far below the expected spread
