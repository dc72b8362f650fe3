"""The one saccade analysis: the saccades between -A and +A of a run, judged against the minimum time.

The experiments (from a bag), the benchmark's ROS-free loop and the tests' in-process loop all
hand their samples of one joint to `saccade_reports` and get the same rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_control.core.analysis.minimum_time import achievable_settle_time, minimum_time
from gaze_control.core.analysis.saccade_metrics import SETTLE_BAND, saccade_metrics
from gaze_control.core.encoder import readable_span
from gaze_control.io.series import BagSeries
from gaze_control.io.target_script import TargetScript
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import AxisConfig

_TIME_TOLERANCE = 1e-9  # [s] a sample at t_k belongs to the step at t_k despite float rounding


@dataclass(frozen=True)
class Samples:
    """One joint's samples in time order: time [s], measured position [rad], commanded current [A]."""

    times: np.ndarray
    positions: np.ndarray
    currents: np.ndarray

    def between(self, start: float, end: float) -> Samples:
        """The samples in [start, end)."""
        keep = (self.times >= start - _TIME_TOLERANCE) & (self.times < end - _TIME_TOLERANCE)
        return Samples(self.times[keep], self.positions[keep], self.currents[keep])


def bag_samples(series: BagSeries, joint: str) -> Samples:
    """The joint states of `joint` on the sample clock, each with the current commanded last before it."""
    measured = series.measured_position[joint]
    times = measured.time + series.origin
    command = series.commanded_current[joint]
    currents = np.interp(times, command.time + series.origin, command.value, left=0.0)
    return Samples(times, measured.value, currents)


@dataclass(frozen=True)
class SaccadeReport:
    """One saccade of a run, judged against the minimum time of the true plant."""

    plant: str
    mode: str
    joint: str
    time: float  # [s] when the target acted
    amplitude_deg: float  # A of a saccade between -A and +A (half the step), to 0.01 deg
    direction: str  # "+" or "-"
    settle_ms: float
    minimum_ms: float
    ratio: float
    overshoot_deg: float
    sign_switches: int  # of the commanded current until settled
    settled: bool
    achievable_ms: float = math.nan  # what an ideal bang-bang scores with the loop's delay, band and grid
    # The chance that an axis held from then at the best point (the middle of the readings within the
    # band) still reads outside the band once before the window ends: the encoder's noise alone.
    hold_risk: float = math.nan

    @property
    def achievable_ratio(self) -> float:
        """settle_ms to the achievable bound (the ratio to the rest-to-rest bound is `ratio`)."""
        return self.settle_ms / self.achievable_ms


def saccade_reports(script: TargetScript, joint: str, samples: Samples, axis: AxisConfig, *, plant: str,
                    mode: str, after: float = 0.0, before: float = math.inf, sample_time: float = 0.001,
                    delay_samples: int = 1) -> list[SaccadeReport]:
    """The saccades of `joint` between -A and +A whose target (at rest) acts in [`after`, `before`).

    A step's window runs to the joint's next step (or the script's end); the move from the parked
    0 to -A only positions the head and is left out. `axis` is the true plant the bound is
    computed for; `plant` and `mode` label the rows. `sample_time` and `delay_samples` (the
    actuation delay) give the achievable bound beside the rest-to-rest one.
    """
    steps = [step for step in script.steps if joint in step.targets]
    model = true_model(axis.plant)
    reports = []
    previous: float | None = None
    for index, step in enumerate(steps):
        target = step.targets[joint]
        goal = target.position
        end = steps[index + 1].time if index + 1 < len(steps) else script.duration
        if (previous is not None and goal != previous and abs(goal + previous) < 1e-9  # between -A and +A
                and after <= step.time < before and target.rate == 0.0):
            window = samples.between(step.time, end)
            m = saccade_metrics(window.times.tolist(), window.positions.tolist(), window.currents.tolist(),
                                start=previous, goal=goal, step_time=step.time)
            bound = minimum_time(model, axis.plant.torque_constant, axis.max_current, previous, goal)
            span = readable_span(goal, axis.encoder_resolution, SETTLE_BAND)
            # As read: in the band once the reading is, at the span's near edge (not the band's).
            entry = SETTLE_BAND if span is None else span.near_edge_distance(goal, previous)
            achievable = achievable_settle_time(model, axis.plant.torque_constant, axis.max_current, previous, goal,
                                                sample_time=sample_time, delay_samples=delay_samples, band=entry)
            held = window.times.size - round(achievable / sample_time)
            hold_risk = 1.0 if span is None else span.outside_probability(axis.position_noise, held)
            reports.append(SaccadeReport(
                plant, mode, joint, step.time, round(abs(math.degrees(goal - previous)) / 2.0, 2),
                "+" if goal > previous else "-", m.settle_time * 1e3, bound * 1e3, m.settle_time / bound,
                math.degrees(m.overshoot), m.sign_switches_until_settled, m.settled, achievable * 1e3, hold_risk))
        previous = goal
    return reports
