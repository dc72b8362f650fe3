"""The per-axis parameter estimator against the simulated axis: the issue's acceptance numbers.

Excitation: saccades between +-A (A cycling through 8..25 deg, 0.3 s each), driven by a
switching feedback on the true state, so the current is a square wave of varying period. Initial
guesses are off by a factor 2 in J and by 50 % in the other parameters. The pursuit test closes
the loop as on the head: Kalman filter and hybrid controller on the estimated model.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import pytest

from gaze_control.core.control.hybrid import HybridController, Target
from gaze_control.core.estimation.kalman import KalmanConfig, KalmanFilter
from gaze_control.core.estimation.parameter_estimation import (
    EstimatorStatus,
    ParameterEstimate,
    ParameterEstimator,
    ParameterEstimatorConfig,
)
from gaze_control.core.estimation.rls import ParameterBounds, RlsConfig
from gaze_control.core.model import AxisModel
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py.errors import ParameterValueError
from gaze_sim.axis import AxisConfig, SimulatedAxis

from estimation_helpers import pan_axis, saccade_command, sine_target, torque_errors

SAMPLE_TIME = 1e-3
BOUNDS = ParameterBounds(lower=AxisModel(0.005, 0.0, 0.0, 0.0, -2.0), upper=AxisModel(0.2, 1.0, 2.0, 2.0, 2.0))
GUESSES = {"J x2, rest x1.5": (2.0, 1.5), "J x0.5, rest x0.5": (0.5, 0.5)}


def estimator_for(config: AxisConfig, factors: tuple[float, float]) -> ParameterEstimator:
    truth = true_model(config.plant).as_tuple()
    initial = AxisModel(factors[0] * truth[0], *(factors[1] * v for v in truth[1:]))
    rls = RlsConfig(torque_constant=config.plant.torque_constant, bounds=BOUNDS)
    return ParameterEstimator(ParameterEstimatorConfig(initial_model=initial, rls=rls), sample_time=SAMPLE_TIME)


@dataclass(frozen=True)
class Record:
    time: float
    estimate: ParameterEstimate
    truth: AxisModel
    position: float  # true [rad]


Sample = tuple[int, float, float]  # index, measured position, applied current


def run(
    config: AxisConfig,
    estimator: ParameterEstimator,
    seconds: float,
    *,
    swap: tuple[float, AxisConfig] | None = None,
    fault: Callable[[Sample], list[Sample]] = lambda sample: [sample],
) -> list[Record]:
    """Simulate; `fault` turns each driver sample into what reaches the estimator (none, several)."""
    axis = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1)
    records, applied = [], 0.0
    for k in range(round(seconds / SAMPLE_TIME)):
        time = k * SAMPLE_TIME
        if swap is not None and k == round(swap[0] / SAMPLE_TIME):
            axis.reconfigure(swap[1])
        for sample in fault((k, axis.measure(), applied)):
            records.append(Record(time, estimator.update(*sample), true_model(axis.config.plant), axis.position))
        applied = axis.advance(saccade_command(axis, time))
    return records


def acceptance_errors(estimate: AxisModel, truth: AxisModel, full_torque: float) -> tuple[float, float, float]:
    """|J_hat/J - 1|, and the worst friction and position torque errors as fractions of k_m I_max.

    Friction over 0.5..5 rad/s, position over |phi| <= 30 deg.
    """
    friction, position = torque_errors(estimate, truth)
    return abs(estimate.inertia / truth.inertia - 1.0), friction / full_torque, position / full_torque


def accepted(record: Record, full_torque: float) -> bool:
    inertia, friction, position = acceptance_errors(record.estimate.model, record.truth, full_torque)
    return inertia <= 0.03 and friction <= 0.02 and position <= 0.02


@pytest.mark.parametrize("guess", sorted(GUESSES))
@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_estimates_meet_the_acceptance_numbers_within_5_s(plant: str, guess: str) -> None:
    config = pan_axis(plant)
    full_torque = config.plant.torque_constant * config.max_current
    records = run(config, estimator_for(config, GUESSES[guess]), 5.0)
    assert max(abs(r.position) for r in records) <= math.radians(30.0)
    # From 2.5 s on (the estimates meet them within 0.7 s) to the end at 5 s.
    assert all(accepted(r, full_torque) for r in records if r.time >= 2.5)
    inertia, friction, position = acceptance_errors(records[-1].estimate.model, records[-1].truth, full_torque)
    assert inertia < 0.01 and friction < 0.01 and position < 0.01
    assert records[-1].estimate.converged


@pytest.mark.parametrize(("bits", "noise", "window", "gate"),
                         [(17, 0.0, 8, 20.0), (14, 0.0, 8, 24.0), (13, 0.0, 16, 24.0), (12, 0.0, 31, 24.7),
                          (17, 2e-4, 13, 24.9)])
def test_the_window_and_the_gate_follow_from_the_encoder(bits: int, noise: float, window: int, gate: float) -> None:
    config = ParameterEstimatorConfig(initial_model=AxisModel(0.03, 0.05, 0.2, 0.15, 0.1),
                                      rls=RlsConfig(torque_constant=0.51, bounds=BOUNDS),
                                      encoder_counts=2**bits, position_noise=noise)
    assert config.window(SAMPLE_TIME) == window
    assert config.excitation_gate(SAMPLE_TIME) == pytest.approx(gate, abs=0.05)
    # The encoder's worst error moves a window's mean acceleration by at most ~100 rad/s^2.
    assert config.reading_error_bound() / (window * SAMPLE_TIME**2) <= 100.0


@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_a_12_bit_encoder_still_gives_the_inertia_within_5_percent(plant: str) -> None:
    """With the 17-bit window (8 samples, gate 20 rad/s^2) J_hat is off by 30 % (3c) and 51 % (5c) here."""
    config = replace(pan_axis(plant), encoder_counts=2**12)
    truth = true_model(config.plant).as_tuple()
    rls = RlsConfig(torque_constant=config.plant.torque_constant, bounds=BOUNDS)
    estimator = ParameterEstimator(ParameterEstimatorConfig(
        initial_model=AxisModel(2.0 * truth[0], *(1.5 * v for v in truth[1:])), rls=rls, encoder_counts=2**12),
        sample_time=SAMPLE_TIME)
    records = run(config, estimator, 4.0)
    assert all(abs(r.estimate.model.inertia / r.truth.inertia - 1.0) <= 0.05 for r in records if r.time >= 2.0)


@pytest.mark.parametrize(("before", "after"), [("3c", "5c"), ("5c", "3c")])
def test_a_payload_swap_is_tracked_within_3_s(before: str, after: str) -> None:
    config, swapped = pan_axis(before), pan_axis(after)
    records = run(config, estimator_for(config, GUESSES["J x2, rest x1.5"]), 7.0, swap=(3.0, swapped))
    assert not any(r.estimate.rls is not None and r.estimate.rls.reset for r in records if r.time < 3.0)
    assert any(r.estimate.rls is not None and r.estimate.rls.reset for r in records if 3.0 <= r.time < 3.5)
    for record in records:
        if record.time >= 6.0:
            assert abs(record.estimate.model.inertia / swapped.plant.inertia - 1.0) <= 0.03


def run_pursuit(config: AxisConfig, estimator: ParameterEstimator, *, saccades: float, hold: float,
                pursuit: float) -> list[Record]:
    """Saccades for `saccades` s, then pursuit under the hybrid controller; the records of the pursuit.

    The controller (on the Kalman states and the estimated model) parks the axis at 0 for `hold` s and
    follows sine_target for `pursuit` s.
    """
    axis = SimulatedAxis(config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman = KalmanFilter(KalmanConfig(torque_constant=config.plant.torque_constant), sample_time=SAMPLE_TIME)
    controller = HybridController()
    records, applied, command = [], 0.0, 0.0
    for k in range(round((saccades + hold + pursuit) / SAMPLE_TIME)):
        time, measured = k * SAMPLE_TIME, axis.measure()
        estimate = estimator.update(k, measured, applied)
        state = kalman.step(k, measured, applied, estimate.model)
        if time < saccades:
            command = saccade_command(axis, time)
        else:
            position, rate = sine_target(time - saccades - hold) if time >= saccades + hold else (0.0, 0.0)
            command = controller.step(
                Target(position, rate), state, estimate.model, torque_constant=config.plant.torque_constant,
                max_current=config.max_current, previous_commands=[command],
            ).current
        if time >= saccades + hold:
            records.append(Record(time, estimate, true_model(axis.config.plant), axis.position))
        applied = axis.advance(command)
    return records


@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_smooth_pursuit_keeps_what_the_saccades_taught(plant: str) -> None:
    # 0.5 Hz, +-20 deg: 3.4 rad/s^2 at most, below what quantisation alone puts into a window. With
    # every moving window updating (min_acceleration 0) J_hat drifted by 10 % (3c), 21 % (5c) here.
    config = pan_axis(plant)
    full_torque = config.plant.torque_constant * config.max_current
    estimator = estimator_for(config, GUESSES["J x2, rest x1.5"])
    saccades, hold = 2.5, 0.4
    records = run_pursuit(config, estimator, saccades=saccades, hold=hold, pursuit=6.0)
    start_time = saccades + hold
    error = max(abs(r.position - sine_target(r.time - start_time)[0]) for r in records if r.time >= start_time + 1.0)
    assert error < math.radians(0.1)  # it is pursuit: no saccade after the first second
    start = records[0].estimate.model.inertia
    assert max(abs(r.estimate.model.inertia / start - 1.0) for r in records) < 0.02
    assert all(accepted(r, full_torque) for r in records)
    assert EstimatorStatus.NOT_EXCITED in {r.estimate.status for r in records}


def test_rest_changes_neither_the_estimate_nor_its_covariance() -> None:
    config = pan_axis("3c")
    estimator = estimator_for(config, GUESSES["J x2, rest x1.5"])
    records = run(config, estimator, 1.0)
    last_update = next(r.estimate for r in reversed(records) if r.estimate.updated)
    position, current = 0.1, 0.4  # held: stuck, friction takes up whatever is left
    start = len(records) + 1  # one index skipped: the rest starts a new history
    rest = [estimator.update(start + k, position, current) for k in range(10_000)]
    assert all(estimate.status is EstimatorStatus.NOT_MOVING for estimate in rest[2:])
    assert all(estimate.model == last_update.model for estimate in rest)
    # The next saccade starts from the covariance of before the rest: no wind-up. Its samples
    # leave at 1 rad/s and accelerate at the true plant's 186 rad/s^2 under 10 A.
    times = SAMPLE_TIME * np.arange(12)
    positions = position + 1.0 * times + 0.5 * 186.0 * times**2
    resumed = [estimator.update(start + 10_000 + k, float(x), 10.0) for k, x in enumerate(positions)][-1]
    assert resumed.updated and resumed.rls is not None and last_update.rls is not None
    assert resumed.rls.covariance_trace <= 1.01 * last_update.rls.covariance_trace


@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_bad_samples_are_skipped_without_nan_or_jump(plant: str) -> None:
    config = pan_axis(plant)

    def fault(sample: Sample) -> list[Sample]:
        index, position, current = sample
        if index == 1500:
            return [(index, math.nan, current)]
        if index == 2000:
            return [sample, sample]  # delivered twice
        if index in (2500, 2700):
            return [(index, position + 10 * config.encoder_resolution, current)]  # an encoder glitch
        if 3000 <= index < 3050:
            return []  # 50 samples lost
        return [sample]

    records = run(config, estimator_for(config, GUESSES["J x2, rest x1.5"]), 4.0, fault=fault)
    status = {round(r.time / SAMPLE_TIME): r.estimate.status for r in records}
    assert status[1500] is EstimatorStatus.INVALID_INPUT
    assert [r.estimate.status for r in records if round(r.time / SAMPLE_TIME) == 2000][1] is (
        EstimatorStatus.REPEATED_SAMPLE
    )
    assert status[3050] is EstimatorStatus.FILLING_HISTORY
    assert EstimatorStatus.OUTLIER in {status[k] for k in (*range(2500, 2503), *range(2700, 2703))}
    full_torque = config.plant.torque_constant * config.max_current
    models = [r.estimate.model for r in records if r.time >= 1.0]
    assert all(all(math.isfinite(v) for v in model.as_tuple()) for model in models)
    # No sample moves J by 1 % or a friction or position torque by 0.5 % of k_m I_max.
    for previous, model in zip(models, models[1:]):
        inertia, friction, position = acceptance_errors(model, previous, full_torque)
        assert inertia < 0.01 and friction < 0.005 and position < 0.005
    assert accepted(records[-1], full_torque)


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"min_speed": 0.0}, "min_speed"),
        ({"summed_samples": 0}, "summed_samples"),
        ({"outlier_gate": 1.0}, "outlier_gate"),
        ({"min_acceleration": -1.0}, "min_acceleration"),
        ({"min_acceleration": math.inf}, "min_acceleration"),
    ],
)
def test_config_refuses_values_out_of_range(changes: dict[str, float], field: str) -> None:
    rls = RlsConfig(torque_constant=0.51, bounds=BOUNDS)
    with pytest.raises(ParameterValueError, match=rf"{field} = .* out of range: allowed"):
        ParameterEstimatorConfig(initial_model=AxisModel(0.05, 0.1, 0.3, 0.2, 0.1), rls=rls, **changes)


def test_sample_time_must_be_positive() -> None:
    config = ParameterEstimatorConfig(AxisModel(0.05, 0.1, 0.3, 0.2, 0.1), RlsConfig(0.51, BOUNDS))
    with pytest.raises(ParameterValueError, match=r"sample_time = 0.0 is out of range"):
        ParameterEstimator(config, sample_time=0.0)
