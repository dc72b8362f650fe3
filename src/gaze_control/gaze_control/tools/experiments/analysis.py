"""From a run's bag to its report: saccade metrics against the minimum time, convergence, pursuit, modes."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import cast

import numpy as np
from std_msgs.msg import Int8MultiArray

from gaze_control.io.bags import check_every_tick, read_ros_messages
from gaze_control.io.series import TargetSignal, read_bag
from gaze_control.nodes.estimator_schema import PARAMETER_ESTIMATOR_SCHEMA
from gaze_control.tools.experiments.plan import Pursuit, Run
from gaze_control.tools.experiments.saccades import SaccadeReport, Samples, bag_samples, saccade_reports
from gaze_msgs_py import contract
from gaze_msgs_py.parameters import load_node_values
from gaze_sim.axis import AxisConfig
from gaze_sim.schema import load_axis_configs, load_values


@dataclass
class RunReport:
    """What one run gave: saccades, convergence, pursuit error, mode changes, figures."""

    label: str
    plant: str
    mode: str
    bag: str
    convergence_s: float | None  # J_hat within 3 % of the true inertia (and staying) after this
    saccades: list[SaccadeReport] = field(default_factory=list)
    pursuit_rms_deg: float | None = None
    mode_switches: int | None = None  # sliding -> state space and back, whole experiment part
    figures: list[str] = field(default_factory=list)
    reconvergence_s: float | None = None  # camera-swap: the same for the new inertia, from the swap
    pursuit_sine_rms_deg: float | None = None  # pursuit: to the sine the frames sample, not their ramps


def convergence_time(bag: Path, inertia: float, params: Sequence[Path], *, start: float = 0.0,
                     end: float = math.inf, namespace: str = contract.DEFAULT_NAMESPACE) -> float | None:
    """Sim time in [start, end) from which J_hat of pan stays within 3 % of `inertia` until `end`.

    Message m of the estimates holds those after sample m * P (the pairing rule of the contract),
    which dates them exactly, unlike the recorder's receive times.
    """
    values = load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params)
    step = int(values["estimates_period"]) * float(values["sample_time"])
    inertias = np.array([contract.parse_parameter_estimates(m.message)["pan"][0]
                         for m in read_ros_messages(bag, [contract.topic(contract.PARAMETER_ESTIMATES, namespace)])])
    times = np.arange(inertias.size) * step
    window = (times >= start) & (times < end)
    times, inertias = times[window], inertias[window]
    outside = np.flatnonzero(np.abs(inertias / inertia - 1.0) > 0.03)
    if inertias.size == 0 or (outside.size and outside[-1] == inertias.size - 1):
        return None
    return float(times[outside[-1] + 1]) if outside.size else float(times[0])


def true_axis(params: Sequence[Path], joint: str) -> AxisConfig:
    """The plant the simulator ran: its `gaze_sim` values from `params` (after `/**`), whatever the files' names."""
    return load_axis_configs(*params)[joint]


def _run_encoder(axis: AxisConfig, run: Run) -> AxisConfig:
    """`axis` with the run's encoder (--encoder-counts, --position-noise), which the saccade analysis judges by."""
    if run.encoder_counts is not None:
        axis = axis.with_changes(encoder_counts=run.encoder_counts)
    if run.position_noise is not None:
        axis = axis.with_changes(position_noise=run.position_noise)
    return axis


def analyse(run: Run, bag: Path, namespace: str = contract.DEFAULT_NAMESPACE) -> RunReport:
    """The report of `run`, from the topics of the head in `namespace` of its bag.

    MissingMessages (no report) if a tick lacks its sample.
    """
    check_every_tick(bag, _sample_time(run.params), (contract.topic(contract.JOINT_STATES, namespace),))
    series = read_bag(bag, namespace)
    pan = _run_encoder(true_axis(run.params, "pan"), run)
    swap = run.swap_time if run.swap_to is not None else math.inf
    report = RunReport(run.label, run.plant, run.mode, str(bag),
                       convergence_time(bag, pan.plant.inertia, run.params, end=swap, namespace=namespace))
    samples = bag_samples(series, "pan")
    sample_time, delay = _sample_time(run.params), _actuation_delay(run.params)
    report.saccades = saccade_reports(run.script, "pan", samples, pan, plant=run.plant, mode=run.mode,
                                      after=run.measured_from, before=swap, sample_time=sample_time,
                                      delay_samples=delay)
    if run.swap_to is not None:
        # The swap sets the plant's fields only; the drive (current limit, encoder) stays the run's.
        swapped = replace(pan, plant=load_axis_configs(run.swap_to)["pan"].plant)
        again = convergence_time(bag, swapped.plant.inertia, run.params, start=run.swap_time, namespace=namespace)
        report.reconvergence_s = None if again is None else again - run.swap_time
        report.saccades += saccade_reports(run.script, "pan", samples, swapped,
                                           plant=f"{run.plant}->{run.swap_to.stem}", mode=run.mode,
                                           after=max(run.measured_from, swap), sample_time=sample_time,
                                           delay_samples=delay)
    _pursuit_and_modes(run, samples.between(run.measured_from, run.script.duration), bag, report, namespace)
    return report


def _sample_time(params: Sequence[Path]) -> float:
    return float(load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params)["sample_time"])


def _actuation_delay(params: Sequence[Path]) -> int:
    return int(load_values(*params)["actuation_delay"])


def _pursuit_and_modes(run: Run, samples: Samples, bag: Path, report: RunReport, namespace: str) -> None:
    """The pursuit error of the pursuit experiment and the controller's mode changes, from `measured_from`."""
    times, positions = samples.times, samples.positions
    ramps = [s for s in run.script.steps if s.time >= run.measured_from and s.targets["pan"].rate != 0.0]
    if run.label.startswith("pursuit") and ramps and times.size:
        # The reference the controller follows: each update's position, moving on at its rate.
        targets = TargetSignal(np.array([s.time for s in ramps]), np.array([s.targets["pan"].position for s in ramps]),
                               np.array([s.targets["pan"].rate for s in ramps]))
        reference = targets.at(times)
        sine = run.pursuit or Pursuit()
        tail = times >= run.measured_from + 1.0 / sine.frequency  # after the first period
        if tail.any():
            report.pursuit_rms_deg = math.degrees(float(np.sqrt(np.mean((positions[tail] - reference[tail]) ** 2))))
            curve = sine.amplitude * np.sin(2.0 * math.pi * sine.frequency * (times[tail] - run.measured_from))
            report.pursuit_sine_rms_deg = math.degrees(float(np.sqrt(np.mean((positions[tail] - curve) ** 2))))
    # One controller_mode message per sample from sample 0 on: dated by their order, exactly.
    modes = [cast(Int8MultiArray, m.message).data[0]
             for m in read_ros_messages(bag, [contract.topic(contract.CONTROLLER_MODE, namespace)])]
    if modes:
        first = round(run.measured_from / _sample_time(run.params)) - 1  # the sample before the first target
        report.mode_switches = int(np.count_nonzero(np.diff(modes[first:]) != 0))
