"""The target motion estimator: pursuit of a moving object, a new object by the gate or a loss."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.vision.target_motion import TargetMotionConfig, TargetMotionError, TargetMotionEstimator

FRAME = 1.0 / 30.0
STD = 1e-4  # [rad], 0.5 px of the tele camera


def test_a_sweep_gives_its_rate_and_position() -> None:
    estimator = TargetMotionEstimator()
    rate = math.radians(20.0)
    rng = np.random.default_rng(1)
    for k in range(60):
        t = k * FRAME
        estimate = estimator.update(t, (0.1 + rate * t + rng.normal(0, STD), -0.05 + rng.normal(0, STD)), STD)
        assert estimate.new_object == (k == 0)
    assert estimate.rate[0] == pytest.approx(rate, abs=math.radians(0.2))
    assert estimate.rate[1] == pytest.approx(0.0, abs=math.radians(0.2))
    assert estimate.position[0] == pytest.approx(0.1 + rate * 59 * FRAME, abs=3 * STD)


def test_a_jump_beyond_the_gate_is_a_new_object_at_rest() -> None:
    estimator = TargetMotionEstimator(TargetMotionConfig(gate=math.radians(2.0)))
    for k in range(10):
        estimator.update(k * FRAME, (0.01 * k, 0.0), STD)
    estimate = estimator.update(10 * FRAME, (0.1 + math.radians(3.0), 0.0), STD)
    assert estimate.new_object and estimate.rate == (0.0, 0.0)
    assert estimate.position == pytest.approx((0.1 + math.radians(3.0), 0.0))


def test_after_a_loss_the_next_detection_is_a_new_object() -> None:
    estimator = TargetMotionEstimator(TargetMotionConfig(lost_after=0.3))
    estimator.update(0.0, (0.0, 0.0), STD)
    assert not estimator.update(0.2, (0.0, 0.0), STD).new_object
    assert estimator.update(0.51, (0.0, 0.0), STD).new_object


@pytest.mark.parametrize(("stamp", "direction", "std", "match"), [
    (0.0, (math.nan, 0.0), STD, "finite numbers"),
    (0.0, (0.0, 0.0), 0.0, "measurement_std"),
    (-1.0, (0.0, 0.0), STD, "older than the last one"),
])
def test_bad_detections_are_refused(stamp: float, direction: tuple[float, float], std: float, match: str) -> None:
    estimator = TargetMotionEstimator()
    estimator.update(0.0, (0.0, 0.0), STD)
    with pytest.raises(TargetMotionError, match=match):
        estimator.update(stamp, direction, std)


def test_a_bad_config_names_the_field() -> None:
    with pytest.raises(ValueError, match="gate = -1.0"):
        TargetMotionConfig(gate=-1.0)


def target_error_rms(truth, config: TargetMotionConfig) -> float:  # noqa: ANN001
    """RMS [rad] of the target the controller follows (position moved on at the rate) after 1 s."""
    estimator = TargetMotionEstimator(config)
    rng = np.random.default_rng(0)
    errors = []
    for k in range(180):
        t = k * FRAME
        estimate = estimator.update(t, (truth(t) + rng.normal(0, STD), 0.0), STD)
        if t > 1.0:
            errors += [estimate.position[0] + estimate.rate[0] * tau - truth(t + tau)
                       for tau in np.linspace(0, FRAME, 10, endpoint=False)]
    return float(np.sqrt(np.mean(np.square(errors))))


def test_the_adaptive_process_noise_follows_a_sine_better_and_a_sweep_as_well() -> None:
    def sine(t: float) -> float:
        return math.radians(10.0) * math.sin(math.pi * t)

    def sweep(t: float) -> float:
        return math.radians(20.0) * t

    fixed, adaptive = TargetMotionConfig(max_adaptation=1.0), TargetMotionConfig(max_adaptation=100.0)
    assert target_error_rms(sine, adaptive) < 0.7 * target_error_rms(sine, fixed)
    assert target_error_rms(sweep, adaptive) == pytest.approx(target_error_rms(sweep, fixed), rel=0.05)
    assert target_error_rms(sweep, adaptive) < 1.5 * STD  # 0.7 px of the tele camera
