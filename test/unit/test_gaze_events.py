"""The gaze event detector on sampled trajectories.

One start and one done per saccade, with the settle time and overshoot of saccade_metrics;
pursuit, limits, the settled flag.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.analysis.saccade_metrics import saccade_metrics
from gaze_control.core.vision.gaze_events import EventConfig, GazeEventDetector, JointSample

T_NS = 1_000_000
LIMITS = (-1.5708, 1.5708)


def no_bound(joint: str, start: float, goal: float) -> float:
    return 0.1


def sample(target: float, position: float, velocity: float = 0.0, rate: float = 0.0) -> JointSample:
    return JointSample(target, rate, position, velocity, *LIMITS)


def saccade_trajectory(goal: float, n: int = 400) -> np.ndarray:
    """A step response with an overshoot of 0.1 deg that decays into the band at about 90 ms."""
    t = np.arange(n) * 1e-3
    return goal * (1.0 - np.exp(-t / 0.02) * np.cos(t / 0.02 * 1.2))


def run(detector: GazeEventDetector, targets: np.ndarray, positions: np.ndarray, start: int = 0) -> list:
    velocities = np.gradient(positions, 1e-3)
    events = []
    for k, (target, position, velocity) in enumerate(zip(targets, positions, velocities), start):
        events += detector.step(k * T_NS, {"pan": sample(float(target), float(position), float(velocity))}, no_bound)
    return events


def test_a_saccade_gives_one_start_and_one_done_with_the_metrics_settle_time() -> None:
    goal = math.radians(20.0)
    positions = np.concatenate([np.zeros(100), saccade_trajectory(goal)])
    targets = np.concatenate([np.zeros(100), np.full(400, goal)])
    detector = GazeEventDetector(["pan"])
    events = run(detector, targets, positions)
    assert [e.kind for e in events] == ["saccade_started", "saccade_done"]
    started, done = events
    assert started.stamp_ns == 100 * T_NS
    assert started.values["amplitude"] == pytest.approx(goal) and started.values["minimum_time"] == 0.1
    times = np.arange(100, 500) * 1e-3
    metrics = saccade_metrics(times, positions[100:], np.zeros(400), start=0.0, goal=goal, step_time=0.1)
    assert done.values["settle_time"] == pytest.approx(metrics.settle_time, abs=1e-12)
    assert done.stamp_ns == round((0.1 + metrics.settle_time) * 1e9)
    assert done.values["overshoot"] == pytest.approx(metrics.overshoot)
    assert detector.settled


def test_a_pass_through_the_band_is_not_the_end() -> None:
    goal = 0.2
    band = math.radians(0.05)
    # in band for 5 ms at speed, out again, then in for good
    positions = np.array([0.0] * 11 + [goal - 0.01] * 9 + [goal] * 5 + [goal + 2 * band] * 10 + [goal] * 40)
    targets = np.array([0.0] * 10 + [goal] * 65)
    events = run(GazeEventDetector(["pan"], EventConfig(settle_speed=100.0)), targets, positions)
    assert [e.kind for e in events] == ["saccade_started", "saccade_done"]
    assert events[1].values["settle_time"] == pytest.approx(0.025)


def test_pursuit_and_limits() -> None:
    detector = GazeEventDetector(["pan"])
    events = detector.step(0, {"pan": sample(0.0, 0.0, 0.0, rate=0.3)}, no_bound)
    assert [e.kind for e in events] == ["pursuit_started"]
    assert detector.step(T_NS, {"pan": sample(0.0003, 0.0003, 0.3, rate=0.3)}, no_bound) == []
    assert detector.settled  # on target and moving with it
    events = detector.step(2 * T_NS, {"pan": sample(1.5708, 1.5700, 0.0)}, no_bound)
    assert [e.kind for e in events] == ["limit_reached"]
    assert detector.step(3 * T_NS, {"pan": sample(1.5708, 1.5700, 0.0)}, no_bound) == []


def test_not_settled_while_moving_in_the_band() -> None:
    detector = GazeEventDetector(["pan", "tilt"])
    detector.step(0, {"pan": sample(0.0, 0.0, 0.5), "tilt": sample(0.0, 0.0)}, no_bound)
    assert not detector.settled
    detector.step(T_NS, {"pan": sample(0.0, 0.0, 0.0), "tilt": sample(0.0, 0.0)}, no_bound)
    assert detector.settled


def test_a_target_that_jumps_onto_the_head_during_a_saccade_starts_no_new_one() -> None:
    detector = GazeEventDetector(["pan"])
    assert [e.kind for e in detector.step(0, {"pan": sample(0.2, 0.0, 1.0)}, no_bound)] == ["saccade_started"]
    assert detector.step(T_NS, {"pan": sample(0.05, 0.05, 1.0)}, no_bound) == []  # moved > eps_u, error 0
    events = [e for k in range(2, 40) for e in detector.step(k * T_NS, {"pan": sample(0.05, 0.05, 0.0)}, no_bound)]
    assert [e.kind for e in events] == ["saccade_done"]
    assert events[0].values["settle_time"] == pytest.approx(0.001)
