"""The test for steps of tau_d (core.estimation.step_detection) alone and in the Kalman filter."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from gaze_control.core.estimation.kalman import (
    KalmanConfig,
    KalmanFilter,
    StateEstimate,
    discrete_model,
    process_noise,
)
from gaze_control.core.estimation.step_detection import Correction, Signature, StepDetector, signature
from gaze_control.core.model import AxisModel
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py.errors import ParameterValueError
from gaze_sim.axis import SimulatedAxis

from estimation_helpers import pan_axis, saccade_command

SAMPLE_TIME = 1e-3
TESTED = 12.0  # the step test on (step_threshold, as by default)
MODEL_3C = AxisModel(0.026, 0.05, 0.2, 0.15, 0.1)


def constant_correction(innovation: float) -> Correction:
    """A filter's sample on the 3c model with a fixed gain and S, measuring `innovation`."""
    a, _ = discrete_model(MODEL_3C, torque_constant=0.51, sample_time=SAMPLE_TIME)
    return Correction((*a[0, :3].tolist(), *a[1].tolist()), SAMPLE_TIME, (0.4, 60.0, 300.0, 2000.0), innovation,
                      (2e-5) ** 2)


def unit_step(samples: int) -> list[float]:
    """rho_1 .. rho_n of a unit step under constant_correction, by the recursion written out with numpy."""
    a, _ = discrete_model(MODEL_3C, torque_constant=0.51, sample_time=SAMPLE_TIME)
    gain = np.array(constant_correction(0.0).gain)
    error, rhos = np.array([0.0, 0.0, 1.0, 0.0]), []
    for _ in range(samples):
        error = a @ error
        rhos.append(float(error[0]))
        error = error - gain * error[0]
    return rhos


def both(innovation: float, own: float | None = None) -> tuple[float, float, Signature, Correction]:
    """The test filter's nu, S and Signature, the corrected filter's sample (measuring `own`, default: the same)."""
    c = constant_correction(0.0)
    return (innovation, c.innovation_variance, signature(c.a_rows, SAMPLE_TIME, c.gain, 4),
            constant_correction(innovation if own is None else own))


def test_the_signature_is_the_recursion_written_out() -> None:
    c = constant_correction(0.0)
    test = signature(c.a_rows, SAMPLE_TIME, c.gain, 4)
    assert list(test.rhos) == pytest.approx(unit_step(4), rel=1e-12)


def test_a_noise_free_step_is_declared_with_its_size_and_onset() -> None:
    detector = StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10)
    size, onset = -0.8, 5  # the step follows the correction of sample 5
    rhos = unit_step(4)
    declared = []
    for k in range(12):
        innovation = size * rhos[k - onset - 1] if onset < k <= onset + 4 else 0.0
        step = detector.update(*both(innovation))
        if step is not None:
            declared.append((k, step))
    assert len(declared) == 1
    k, step = declared[0]
    assert k - onset == step.age <= 4
    assert step.size == pytest.approx(size, rel=1e-9) and step.estimate_size == pytest.approx(size, rel=1e-9)
    assert step.statistic > 12.0 and step.variance <= 0.5**2


def test_the_test_filter_must_see_the_step_and_the_corrected_one_agree() -> None:
    rhos = unit_step(4)
    seen = [both(-0.8 * rho) for rho in rhos]
    only_the_corrected = [(0.0, s, test, estimate) for _, s, test, estimate in seen]
    opposite = [both(-0.8 * rho, own=0.1 * rho) for rho in rhos]
    for samples, declares in ((seen, True), (only_the_corrected, False), (opposite, False)):
        detector = StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10)
        steps = [detector.update(*pair) for pair in [both(0.0), *samples]]
        assert any(s is not None for s in steps) == declares


def steps_declared(detector: StepDetector, sizes: dict[int, float], samples: int) -> list[tuple[int, float]]:
    """Noise-free steps of sizes[k] from sample k on (each seen 4 samples); the (k, size) declared."""
    rhos, declared = unit_step(4), []
    for k in range(samples):
        innovation = sum(size * rhos[k - at - 1] for at, size in sizes.items() if at < k <= at + 4)
        step = detector.update(*both(innovation))
        if step is not None:
            declared.append((k, step.size))
    return declared


def test_after_a_step_the_blanking_holds_the_next_one_back() -> None:
    detector = StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10)
    declared = [k for k, _ in steps_declared(detector, {0: -0.8, 5: 0.8, 20: 0.8}, 30)]
    assert declared == [3, 23]  # the one at 5 came within the blanking of the first


def test_a_step_of_the_same_sign_soon_after_one_is_not_declared() -> None:
    detector = StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10, repeat_window=100)
    declared = steps_declared(detector, {0: -0.8, 20: -0.8, 40: 0.8, 200: 0.8}, 220)
    assert [k for k, _ in declared] == [3, 43, 203]  # the one at 20 repeated the first
    assert [math.copysign(1.0, size) for _, size in declared] == [-1.0, 1.0, 1.0]


@dataclass(frozen=True)
class Run:
    estimates: list[StateEstimate]
    steps: list[int]  # samples at which the filter declared a step
    last_step_size: float | None


def run(config: KalmanConfig, seconds: float, torque_step: tuple[int, float] | None = None,
        plant: str = "3c") -> Run:
    """The filter on the true model of a simulated axis doing saccades, an external torque from a sample on."""
    axis_config = pan_axis(plant)
    axis = SimulatedAxis(axis_config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman, applied, estimates, steps = KalmanFilter(config, sample_time=SAMPLE_TIME), 0.0, [], []
    model = true_model(axis_config.plant)
    for k in range(round(seconds / SAMPLE_TIME)):
        if torque_step is not None and k == torque_step[0]:
            pushed = axis_config.plant.with_changes(external_torque=torque_step[1])
            axis.reconfigure(axis_config.with_changes(plant=pushed))
        declared = kalman.detected_steps
        estimates.append(kalman.step(k, axis.measure(), applied, model))
        if kalman.detected_steps > declared:
            steps.append(k)
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    return Run(estimates, steps, None if kalman.last_step is None else kalman.last_step.size)


def test_without_a_step_the_filter_declares_none_and_estimates_as_without_the_test() -> None:
    tested = run(KalmanConfig(torque_constant=0.51, step_threshold=TESTED), 1.5)
    assert tested.steps == []
    assert tested.estimates == run(KalmanConfig(torque_constant=0.51, step_threshold=0.0), 1.5).estimates


@pytest.mark.parametrize("torque", [-1.0, 1.0])
def test_a_step_during_a_saccade_is_declared_within_three_samples_and_known_at_once(torque: float) -> None:
    at = 1275  # in the braking of the fifth saccade (+12 -> -20 deg from 1.2 s, braking from 1.25 s)
    tested = run(KalmanConfig(torque_constant=0.51, step_threshold=TESTED), 1.3, (at, torque))
    untested = run(KalmanConfig(torque_constant=0.51, step_threshold=0.0), 1.3, (at, torque))
    assert tested.steps and at < tested.steps[0] <= at + 3
    first = tested.steps[0]
    assert tested.last_step_size is not None and math.copysign(1.0, tested.last_step_size) == math.copysign(1.0, torque)
    # tau_d right after the declaration: most of the step, where the filter alone has a fraction of it.
    assert abs(tested.estimates[first].disturbance_torque - torque) <= 0.5
    assert abs(untested.estimates[first].disturbance_torque - torque) >= 0.8


def test_the_step_fields_are_checked() -> None:
    with pytest.raises(ParameterValueError, match="^step_window = "):
        KalmanConfig(torque_constant=0.51, step_window=0)
    with pytest.raises(ParameterValueError, match="^step_max_std = "):
        KalmanConfig(torque_constant=0.51, step_max_std=0.0)
    assert KalmanConfig(torque_constant=0.51, step_threshold=TESTED).test_filter().step_threshold == 0.0
    assert KalmanConfig(torque_constant=0.51).step_threshold == TESTED  # on by default (kalman.py)


def test_the_detector_declares_the_same_with_a_constant_gain_given_per_sample() -> None:
    sizes = {0: -0.8, 20: 0.8, 200: -0.8}
    by_signature = steps_declared(StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10), sizes, 220)
    rhos, by_correction = unit_step(4), []
    detector = StepDetector(threshold=12.0, window=4, max_std=0.5, blanking=10)
    for k in range(220):
        innovation = sum(size * rhos[k - at - 1] for at, size in sizes.items() if at < k <= at + 4)
        correction = constant_correction(innovation)
        step = detector.update(innovation, correction.innovation_variance, correction, correction)
        if step is not None:
            by_correction.append((k, step.size))
    assert len(by_signature) == 3
    assert [k for k, _ in by_correction] == [k for k, _ in by_signature]
    assert [s for _, s in by_correction] == pytest.approx([s for _, s in by_signature], rel=1e-12)


def test_the_test_filter_runs_at_its_steady_state_and_estimates_as_the_full_filter_would() -> None:
    """On the same samples as a KalmanFilter of the test filter's noise, sample 1000 missing."""
    config = KalmanConfig(torque_constant=0.51, step_threshold=TESTED)
    axis_config = pan_axis("3c")
    axis = SimulatedAxis(axis_config, sample_time=SAMPLE_TIME, delay_samples=1)
    kalman = KalmanFilter(config, sample_time=SAMPLE_TIME)
    reference = KalmanFilter(config.test_filter(), sample_time=SAMPLE_TIME)
    model, applied, steady, worst = true_model(axis_config.plant), 0.0, {}, [0.0, 0.0]
    test_filter = kalman._test_filter
    assert test_filter is not None
    for k in range(2500):
        position = axis.measure()
        if k != 1000:
            kalman.step(k, position, applied, model)
            expected = reference.step(k, position, applied, model)
            steady[k] = test_filter.steady
            if test_filter.steady:
                worst[0] = max(worst[0], abs(test_filter._state[0] - expected.position))
                worst[1] = max(worst[1], abs(test_filter._state[2] - expected.disturbance_torque))
        applied = axis.advance(saccade_command(axis, k * SAMPLE_TIME))
    assert kalman.detected_steps == 0
    first = min(k for k, s in steady.items() if s)
    assert 100 < first < 1000 and steady[999] and not steady[1001] and steady[2499]
    assert worst[0] < 1e-4 * 2.2e-5 and worst[1] < 1e-4  # [rad]: of the innovation's std; [N m]
    # Its gain: the Riccati recursion's, converged, to 1e-3.
    a, _ = discrete_model(model, torque_constant=0.51, sample_time=SAMPLE_TIME)
    test_config = config.test_filter()
    q, r = process_noise(test_config, model.inertia, SAMPLE_TIME), test_config.measurement_std**2
    p = np.diag([r, 1.0, 1.0, 100.0])
    for _ in range(3000):
        p = a @ p @ a.T + q
        gain = p[:, 0] / (p[0, 0] + r)
        p = p - np.outer(gain, p[0])
    np.testing.assert_allclose(test_filter._gain, gain, rtol=1e-3)
