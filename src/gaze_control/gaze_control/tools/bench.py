"""The suite's benchmark: saccades of every mode and of a time-optimal baseline, loop rates, compute times.

    python -m gaze_control.tools.bench [--params FILE ...] [--out DIR] [--quick]

Measured in one run and printed as Markdown (a benchmark, not a test: it never fails on a number):

1. saccades between -A and +A on each plant: the `saccades` experiment (real nodes over DDS,
   lockstep, report from the bags) for the hybrid, paper and state_space modes; beside it a
   baseline outside the paper, a time-optimal trajectory of `ruckig` limited to what the plant
   can do, tracked by a state-space law in a ROS-free closed loop on `SimulatedAxis` with the
   Kalman filter and the true model (and, as the like-for-like control, the hybrid in that loop);
2. lockstep ticks per second: the driver against a pulse commander (transport and simulator
   only, `bench_loop`) and the whole suite, from the bags of the experiment runs, with the nodes in
   their own processes and all in one;
3. the per-sample compute time of each core step, replaying the inputs of a closed-loop run.

Every plant file is read after config/suite.yaml (the suite's tuning), as the experiments do.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import tempfile
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from datetime import datetime
from functools import partial
from importlib.metadata import version
from pathlib import Path
from typing import TypeVar

import numpy as np
import rclpy
from rclpy.context import Context
from ruckig import InputParameter, Result, Ruckig, Trajectory

from gaze_control.core.analysis.minimum_time import minimum_time, minimum_time_move
from gaze_control.core.analysis.saccade_metrics import saccade_metrics
from gaze_control.core.control.hybrid import ControlMode, ControlOutput, HybridConfig, HybridController, Target
from gaze_control.core.estimation.kalman import KalmanConfig, KalmanFilter, StateEstimate
from gaze_control.core.estimation.parameter_estimation import ParameterEstimator, ParameterEstimatorConfig
from gaze_control.core.model import AxisModel, axis_torque
from gaze_control.io.bags import read_ros_messages
from gaze_control.io.target_script import TargetScript, saccade_script
from gaze_control.nodes.controller_schema import NODE_NAME as CONTROLLER_NODE
from gaze_control.nodes.controller_schema import SCHEMA as CONTROLLER_SCHEMA
from gaze_control.nodes.controller_schema import hybrid_config
from gaze_control.nodes.estimator_schema import (
    PARAMETER_ESTIMATOR_SCHEMA,
    STATE_ESTIMATOR_SCHEMA,
    kalman_config,
    parameter_estimator_config,
)
from gaze_control.tools import bench_loop
from gaze_control.tools.bringup import Suite
from gaze_control.tools.experiments import DWELL, REPO, RunReport, SaccadeReport, markdown, run_all
from gaze_control.tools.pulse import PulseCommander
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py import contract
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.parameters import load_node_values
from gaze_msgs_py.runtime import make_executor
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.schema import axis_config, load_values

SUITE_PARAMS = REPO / "config" / "suite.yaml"
DEFAULT_PLANTS = (REPO / "config" / "head_3c.yaml", REPO / "config" / "head_5c.yaml")
MODES = ("hybrid", "paper", "state_space")
JOINT = "pan"  # the experiments move pan; tilt is parked
AMPLITUDES = tuple(math.radians(a) for a in (10.0, 20.0, 30.0))
HOLD = 0.1  # [s] at rest before the first target: the Kalman filter settles on the resting axis
MICROSECONDS = 1e6

T = TypeVar("T")


class BenchError(GazeError):
    pass


@dataclass(frozen=True)
class Scale:
    """How much of everything one run measures (full, or --quick for a smoke test)."""

    amplitudes: tuple[float, ...]  # [rad]
    replays: int  # closed-loop recordings replayed per core step for its timing
    driver_ticks: int  # lockstep ticks of the in-process driver-only loop
    driver_seconds: float  # [s] wall time of each multi-process driver-only loop


FULL = Scale(AMPLITUDES, replays=5, driver_ticks=5000, driver_seconds=8.0)
QUICK = Scale(AMPLITUDES[:1], replays=2, driver_ticks=1000, driver_seconds=2.0)


# --- the ROS-free closed loop ----------------------------------------------------------------

@dataclass(frozen=True)
class LoopSetup:
    """One plant's pan axis and the suite's configs of it, from the parameter files the nodes read."""

    plant: str  # the name of the plant's params file
    axis: AxisConfig
    sample_time: float  # [s]
    delay_samples: int
    substeps: int
    controller: HybridConfig
    kalman: KalmanConfig
    estimator: ParameterEstimatorConfig

    @property
    def model(self) -> AxisModel:
        return true_model(self.axis.plant)


def loop_setup(params: Sequence[Path]) -> LoopSetup:
    sim = load_values(*params)
    return LoopSetup(
        plant=params[-1].stem,
        axis=axis_config(sim, JOINT),
        sample_time=float(sim["sample_time"]),
        delay_samples=int(sim["actuation_delay"]),
        substeps=int(sim["substeps"]),
        controller=hybrid_config(load_node_values(CONTROLLER_SCHEMA, CONTROLLER_NODE, *params)),
        kalman=kalman_config(load_node_values(STATE_ESTIMATOR_SCHEMA, "state_estimator", *params), JOINT),
        estimator=parameter_estimator_config(
            load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params), JOINT),
    )


def new_axis(setup: LoopSetup) -> SimulatedAxis:
    return SimulatedAxis(setup.axis, sample_time=setup.sample_time, delay_samples=setup.delay_samples,
                         substeps=setup.substeps)


@dataclass
class LoopRecord:
    """Per sample k of a closed-loop run, what each core step got and gave (for metrics and replays)."""

    measured: list[float]  # phi_k, the encoder reading [rad]
    applied: list[float]  # current applied over (t_{k-1}, t_k] [A]
    targets: list[Target]
    states: list[StateEstimate]
    in_flight: list[tuple[float, ...]]  # the commands sent but not yet acting at k [A]
    commands: list[float]  # computed at k [A]

    def add(self, measured: float, applied: float, target: Target, state: StateEstimate,
            in_flight: tuple[float, ...], command: float) -> None:
        self.measured.append(measured)
        self.applied.append(applied)
        self.targets.append(target)
        self.states.append(state)
        self.in_flight.append(in_flight)
        self.commands.append(command)


def run_loop(setup: LoopSetup, control: HybridConfig, references: Sequence[Target]) -> LoopRecord:
    """Sample k: encoder -> Kalman filter -> controller -> drive, as the nodes do, without ROS."""
    axis = new_axis(setup)
    kalman = KalmanFilter(setup.kalman, sample_time=setup.sample_time)
    controller = HybridController(control)
    model, plant = setup.model, setup.axis.plant
    in_flight: deque[float] = deque([0.0] * control.delay_samples, maxlen=control.delay_samples)
    record = LoopRecord([], [], [], [], [], [])
    for k, target in enumerate(references):
        measured, applied = axis.measure(), axis.applied_current
        state = kalman.step(k, measured, applied, model)
        sent = tuple(in_flight)
        output = controller.step(target, state, model, torque_constant=plant.torque_constant,
                                 max_current=setup.axis.max_current, previous_commands=sent)
        axis.advance(output.current)
        in_flight.append(output.current)
        record.add(measured, applied, target, state, sent, output.current)
    return record


# --- the baseline: a time-optimal trajectory within the plant's reach ---------------------------

@dataclass(frozen=True)
class Limits:
    velocity: float  # [rad/s]
    acceleration: float  # [rad/s^2]


def reachable_limits(axis: AxisConfig, start: float, goal: float) -> Limits:
    """Limits the plant meets at full current everywhere on the move from `start` to `goal` at rest.

    Velocity: the peak speed of the bang-bang minimum-time move, the fastest the head gets over
    that distance. Acceleration: what k_m I_max leaves at the worst point of |phi| <= the farther
    end, |phi_dot| <= that speed, while accelerating (friction then opposes the motor; braking it
    helps, so that value is the smaller): Coulomb, unbalance, spring and viscous torques all taken
    against the motor, over J.
    """
    plant = axis.plant
    move = minimum_time_move(true_model(plant), plant.torque_constant, axis.max_current, start, goal)
    velocity = abs(move.peak_velocity)
    # (5) at phi = the farther end, phi_dot = that speed, with |tau_u cos(phi)| at its bound |tau_u|.
    spare_torque = axis_torque(plant.with_changes(unbalance_torque=0.0), plant.torque_constant, axis.max_current,
                               max(abs(start), abs(goal)), velocity, 1.0, abs(plant.unbalance_torque))
    if spare_torque <= 0.0:
        raise BenchError(f"full current leaves no torque to accelerate with on the move {start} -> {goal} rad")
    return Limits(velocity, spare_torque / plant.inertia)


Move = Callable[[float], Target]  # the reference [rad, rad/s] at a time [s] after the move's start


def time_optimal_move(start: float, goal: float, limits: Limits) -> Move:
    """Ruckig's time-optimal rest-to-rest trajectory; jerk unlimited (the drive sets current, not its rate)."""
    request = InputParameter(1)
    request.current_position, request.target_position = [start], [goal]
    request.max_velocity, request.max_acceleration = [limits.velocity], [limits.acceleration]
    request.max_jerk = [math.inf]
    trajectory = Trajectory(1)
    result = Ruckig(1).calculate(request, trajectory)
    if result != Result.Working:
        raise BenchError(f"ruckig: no trajectory from {start} to {goal} rad within {limits} ({result})")
    duration = trajectory.duration

    def at(elapsed: float) -> Target:
        if elapsed >= duration:
            return Target(goal)  # exactly, not ruckig's last rounding of it
        position, velocity, _ = trajectory.at_time(elapsed)
        return Target(position[0], velocity[0])

    return at


def step_move(_start: float, goal: float) -> Move:
    return lambda _elapsed: Target(goal)


MovePlanner = Callable[[float, float], Move]


def ruckig_planner(axis: AxisConfig) -> MovePlanner:
    return lambda start, goal: time_optimal_move(start, goal, reachable_limits(axis, start, goal))


def references(script: TargetScript, planner: MovePlanner, sample_time: float) -> list[Target]:
    """The target of every sample of the script: each step's goal reached by the planner's move."""
    samples = round(script.duration / sample_time)
    steps = [(round(step.time / sample_time), step.targets[JOINT].position) for step in script.steps]
    targets = [Target(0.0)] * samples
    previous = 0.0  # the script starts with the head parked at 0
    for index, (first, goal) in enumerate(steps):
        last = steps[index + 1][0] if index + 1 < len(steps) else samples
        move = planner(previous, goal)
        targets[first:last] = [move((k - first) * sample_time) for k in range(first, last)]
        previous = goal
    return targets


@dataclass(frozen=True)
class Variant:
    mode: str  # as printed in the table
    control: Callable[[HybridConfig], HybridConfig]
    planner: Callable[[AxisConfig], MovePlanner]


HYBRID_LOOP = "hybrid (ROS-free)"
VARIANTS = (
    # The paper's state-space law as its state_space mode runs it: lambda 0.3, no prediction.
    Variant("ruckig+state_space", lambda c: replace(c, control_mode=ControlMode.STATE_SPACE), ruckig_planner),
    # The hybrid's inner law (stiff lambda, prediction over the delay, softened Coulomb sign), kept
    # in pursuit by an unreachable saccade threshold: the tracker the hybrid itself ends with.
    Variant("ruckig+inner", lambda c: replace(c, control_mode=ControlMode.HYBRID, saccade_threshold=math.pi),
            ruckig_planner),
    # The hybrid on step targets in this same loop: what the ROS rows differ by besides the law.
    Variant(HYBRID_LOOP, lambda c: replace(c, control_mode=ControlMode.HYBRID), lambda _axis: step_move),
)


def saccade_reports(setup: LoopSetup, script: TargetScript, record: LoopRecord, mode: str) -> list[SaccadeReport]:
    """The saccades between -A and +A, judged as the experiments' analysis judges them."""
    plant = setup.axis.plant
    times = np.arange(len(record.measured)) * setup.sample_time
    positions, currents = np.array(record.measured), np.array(record.commands)
    reports = []
    previous = 0.0
    for index, step in enumerate(script.steps):
        goal = step.targets[JOINT].position
        end = script.steps[index + 1].time if index + 1 < len(script.steps) else script.duration
        if abs(goal + previous) < 1e-9 and goal != previous:
            window = (times >= step.time - 1e-9) & (times < end - 1e-9)
            m = saccade_metrics(times[window], positions[window], currents[window],
                                start=previous, goal=goal, step_time=step.time)
            bound = minimum_time(setup.model, plant.torque_constant, setup.axis.max_current, previous, goal)
            reports.append(SaccadeReport(
                setup.plant, mode, JOINT, step.time, round(abs(math.degrees(goal - previous)) / 2.0, 2),
                "+" if goal > previous else "-", m.settle_time * 1e3, bound * 1e3, m.settle_time / bound,
                math.degrees(m.overshoot), m.sign_switches_until_settled, m.settled))
        previous = goal
    return reports


def baseline(setup: LoopSetup, script: TargetScript) -> tuple[list[SaccadeReport], dict[str, LoopRecord]]:
    """Every variant's saccades, and its recording by mode."""
    rows: list[SaccadeReport] = []
    records = {}
    for variant in VARIANTS:
        control = variant.control(setup.controller)
        record = run_loop(setup, control, references(script, variant.planner(setup.axis), setup.sample_time))
        rows += saccade_reports(setup, script, record, variant.mode)
        records[variant.mode] = record
    return rows, records


# --- compute time per sample ------------------------------------------------------------------

def timed_calls(function: Callable[..., T], arguments: Iterable[Sequence[object]]) -> tuple[list[float], list[T]]:
    """The wall time [s] of each call, perf_counter around it alone, and its result."""
    durations, results = [], []
    clock = time.perf_counter_ns
    for args in arguments:
        began = clock()
        result = function(*args)
        durations.append((clock() - began) * 1e-9)
        results.append(result)
    return durations, results


@dataclass(frozen=True)
class Timing:
    step: str
    case: str
    mean: float  # [s]
    median: float  # [s]
    p99: float  # [s]
    calls: int


def timing(step: str, case: str, durations: Sequence[float]) -> Timing:
    values = np.asarray(durations)
    return Timing(step, case, float(values.mean()), float(np.median(values)), float(np.percentile(values, 99.0)),
                  values.size)


def _replayed(replays: int, make: Callable[[], Callable[..., T]],
              arguments: Sequence[Sequence[object]]) -> tuple[list[float], list[T]]:
    """Every replay on a fresh instance: the steps keep state, and it must be the recorded one's."""
    durations: list[float] = []
    results: list[T] = []
    for _ in range(replays):
        d, r = timed_calls(make(), arguments)
        durations += d
        results += r
    return durations, results


def _split(step: str, durations: Sequence[float], labels: Sequence[str]) -> list[Timing]:
    return [timing(step, label, [d for d, case in zip(durations, labels, strict=True) if case == label])
            for label in sorted(set(labels))]


ControllerStep = Callable[[Target, StateEstimate, tuple[float, ...]], ControlOutput]


def _controller_step(setup: LoopSetup, mode: ControlMode) -> ControllerStep:
    controller = HybridController(replace(setup.controller, control_mode=mode))
    model, plant = setup.model, setup.axis.plant

    def step(target: Target, state: StateEstimate, in_flight: tuple[float, ...]) -> ControlOutput:
        return controller.step(target, state, model, torque_constant=plant.torque_constant,
                               max_current=setup.axis.max_current, previous_commands=in_flight)

    return step


def core_timings(setup: LoopSetup, record: LoopRecord, replays: int) -> list[Timing]:
    """Each core step fed the recorded inputs of a closed-loop run, `replays` times over."""
    samples = [(k, p, i) for k, (p, i) in enumerate(zip(record.measured, record.applied, strict=True))]
    rows = [timing("SimulatedAxis.advance", "all samples",
                   _replayed(replays, lambda: new_axis(setup).advance, [(c,) for c in record.commands])[0])]
    durations, estimates = _replayed(
        replays, lambda: ParameterEstimator(setup.estimator, sample_time=setup.sample_time).update, samples)
    rows += [timing("ParameterEstimator.update", "all samples", durations),
             timing("ParameterEstimator.update", "RLS-updating samples",
                    [d for d, e in zip(durations, estimates, strict=True) if e.updated])]
    durations, _ = _replayed(replays, lambda: KalmanFilter(setup.kalman, sample_time=setup.sample_time).step,
                             [(*s, setup.model) for s in samples])
    rows.append(timing("KalmanFilter.step", "all samples", durations))
    controller_inputs = list(zip(record.targets, record.states, record.in_flight, strict=True))
    for mode in ControlMode:
        durations, outputs = _replayed(replays, partial(_controller_step, setup, mode), controller_inputs)
        rows += _split(f"HybridController.step {mode.value}", durations, [o.mode.name.lower() for o in outputs])
    return rows


def timer_overhead(calls: int = 20000) -> float:
    """Mean time [s] the measurement adds to a call: that of an empty one."""
    return float(np.mean(timed_calls(lambda: None, [()] * calls)[0]))


# --- lockstep rates ---------------------------------------------------------------------------

def bag_tick_rate(bag: Path, sample_time: float) -> float:
    """Ticks of sim time per wall second over a lockstep run, from its bag: the joint states'
    stamps against the recorder's receive times (start-up and shutdown are outside)."""
    stamps, received = [], []
    for message in read_ros_messages(bag, [contract.JOINT_STATES]):
        stamps.append(contract.stamp_to_ns(message.message.header.stamp))
        received.append(message.timestamp_ns)
    ticks = (stamps[-1] - stamps[0]) * 1e-9 / sample_time
    return ticks / ((received[-1] - received[0]) * 1e-9)


@dataclass(frozen=True)
class Rate:
    loop: str
    processes: str
    ticks_per_second: str  # as measured, or a range


def _spread(values: Sequence[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.0f}"
    return f"{np.mean(values):.0f} (runs {min(values):.0f}-{max(values):.0f})"


def driver_two_process_rate(plant: Path, seconds: float, executor: str, sample_time: float) -> float:
    """Lockstep ticks/s of the driver in its own process answered by a pulse commander in this one,
    from the first answered sample on: the child's start and discovery stay outside the window."""
    suite = Suite([plant], lockstep=True, executor=executor)
    context = Context()
    rclpy.init(context=context)
    try:
        suite.start()
        commander = PulseCommander(bench_loop.PULSE, emit=lambda _line: None, context=context)
        spinner = make_executor(executor, context)
        spinner.add_node(commander)
        try:
            deadline = time.monotonic() + 30.0
            while not commander.rows:
                if time.monotonic() > deadline:
                    raise BenchError("the driver in its own process did not start ticking within 30 s")
                spinner.spin_once(timeout_sec=0.1)
            began, first = time.monotonic(), commander.rows[-1][0]
            while time.monotonic() < began + seconds:
                spinner.spin_once(timeout_sec=0.1)
            return (commander.rows[-1][0] - first) / sample_time / (time.monotonic() - began)
        finally:
            spinner.shutdown()
            commander.destroy_node()
    finally:
        suite.stop()
        rclpy.try_shutdown(context=context)


def driver_rates(plant: Path, scale: Scale, sample_time: float) -> list[Rate]:
    """The driver answered by the open-loop pulse commander: transport and simulator only."""
    rates = []
    for executor in ("events", "single"):
        rate = bench_loop.in_process_rate(plant, scale.driver_ticks, executor)
        rates.append(Rate(f"driver + pulse commander ({executor} executor)", "1", f"{rate:.0f}"))
    for executor in ("events", "single"):
        rate = driver_two_process_rate(plant, scale.driver_seconds, executor, sample_time)
        rates.append(Rate(f"driver + pulse commander ({executor} executor)", "2", f"{rate:.0f}"))
    return rates


# --- the experiment runs -------------------------------------------------------------------------

@dataclass(frozen=True)
class ExperimentResults:
    reports: list[RunReport]  # nodes in their own processes, every plant and mode
    in_process: RunReport  # the first plant's hybrid run again, all nodes in one process
    multi_process_rates: list[float]  # [ticks/s] of each of `reports`
    in_process_rate: float  # [ticks/s]

    @property
    def deterministic(self) -> bool:
        """The in-process run gave the multi-process run's saccades exactly (lockstep's promise)."""
        twin = next(r for r in self.reports if r.label == self.in_process.label)
        return twin.saccades == self.in_process.saccades


def run_experiments(plants: Sequence[Path], amplitudes: Sequence[float], work: Path,
                    sample_time: float) -> ExperimentResults:
    reports = []
    for plant in plants:
        reports += run_all("saccades", [SUITE_PARAMS, plant], amplitudes, MODES, work / "bags", work / "report",
                           in_process=False)
    [in_process] = run_all("saccades", [SUITE_PARAMS, plants[0]], amplitudes, ["hybrid"], work / "bags-in-process",
                           work / "report-in-process", in_process=True)
    return ExperimentResults(reports, in_process, [bag_tick_rate(Path(r.bag), sample_time) for r in reports],
                             bag_tick_rate(Path(in_process.bag), sample_time))


# --- printing ---------------------------------------------------------------------------------

def _cpu_model() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor() or "unknown CPU"
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown CPU")


def _load() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def header(scale: Scale, plants: Sequence[Path]) -> str:
    return "\n".join([
        f"# gaze-head benchmark{' (--quick)' if scale is QUICK else ''}, {datetime.now():%Y-%m-%d %H:%M}",
        "",
        f"- machine: nproc {os.cpu_count()}, {_cpu_model()}; {platform.platform()}",
        f"- Python {platform.python_version()}, numpy {np.__version__}, ruckig {version('ruckig')}",
        f"- plants: {', '.join(p.stem for p in plants)} (each after {SUITE_PARAMS.name}); joint {JOINT}; "
        f"A = {', '.join(f'{math.degrees(a):g}' for a in scale.amplitudes)} deg",
        f"- load average (1, 5, 15 min) at the start: {_load()}. One run on shared cores: other work on the "
        "machine shows in every wall-clock number below.",
        "",
    ])


def saccade_table(rows: Sequence[SaccadeReport]) -> str:
    """The rows in the experiments' own table format (without the notes it writes under a run's table)."""
    table, _notes = markdown([RunReport("baseline", "", "", "", None, saccades=list(rows))]).split("\n\n", 1)
    return table + "\n"


def side_by_side(rows: Sequence[SaccadeReport]) -> str:
    """One line per saccade, one column per mode: settle time over the minimum / overshoot [deg]
    ("> " where the saccade had not settled by the next target)."""
    modes = list(dict.fromkeys(s.mode for s in rows))
    cells = {(s.plant, s.amplitude_deg, s.direction, s.mode):
             f"{'' if s.settled else '> '}{s.ratio:.2f} / {s.overshoot_deg:.3f}" for s in rows}
    saccades = list(dict.fromkeys((s.plant, s.amplitude_deg, s.direction) for s in rows))
    lines = ["| plant | A [deg] | dir | " + " | ".join(modes) + " |", "|---" * (3 + len(modes)) + "|"]
    lines += [f"| {plant} | {amplitude:g} | {direction} | "
              + " | ".join(cells.get((plant, amplitude, direction, m), "-") for m in modes) + " |"
              for plant, amplitude, direction in saccades]
    return "\n".join(lines) + "\n"


def saccade_section(results: ExperimentResults, baseline_rows: Sequence[SaccadeReport], kept: bool) -> str:
    ros_rows = [s for r in results.reports for s in r.saccades]
    bags = "bags kept" if kept else "bags in a temporary directory, removed at the end; --out keeps them"
    return "\n".join([
        "## Saccades between -A and +A (settled: within +-0.05 deg and staying; minimum: bang-bang bound "
        "of the true plant)",
        "",
        "### The `saccades` experiment: real nodes over DDS, lockstep, each in its own process, RLS estimates "
        f"converged on warm-up saccades; computed from the bags ({bags})",
        "",
        markdown(results.reports),
        "### Baseline: ruckig's time-optimal trajectory, tracked; ROS-free closed loop",
        "",
        "SimulatedAxis (1 sample of actuation delay, 17-bit encoder) -> KalmanFilter -> HybridController -> "
        "drive, sample by sample, with the TRUE model (no RLS). Per saccade ruckig plans rest to rest with jerk "
        "unlimited, velocity limit = the peak speed of the bang-bang minimum-time move and acceleration limit "
        "= (k_m I_max - tau_c - |tau_u| - c A - d v_max) / J, what full current leaves at the worst point of "
        "the move while accelerating (braking is helped by friction); position and rate every sample are the "
        "gaze target. ruckig+state_space: the paper's state-space law (state_space mode, lambda 0.3, no "
        "prediction). ruckig+inner: the hybrid's stiff inner law (lambda 0.12, prediction over the delay), "
        "kept in pursuit. hybrid (ROS-free): the hybrid on step targets in this same loop, the like-for-like "
        "reference for both. The state-space law takes position and rate, no acceleration: it lags an "
        "accelerating reference by about a / omega_0^2 and runs past the goal by about as much as it brakes.",
        "",
        saccade_table(baseline_rows),
        "### Side by side: settle time / minimum time, overshoot [deg]",
        "",
        side_by_side([*ros_rows, *baseline_rows]),
    ])


def rate_section(results: ExperimentResults, driver: Sequence[Rate], timings: Sequence[Timing]) -> str:
    per_sample = sum(t.mean for t in timings if t.case == "all samples"
                     and t.step in ("SimulatedAxis.advance", "ParameterEstimator.update", "KalmanFilter.step"))
    per_sample += next(t.mean for t in timings if t.step == "HybridController.step hybrid" and t.case == "pursuit")
    rates = [
        *driver,
        Rate("whole suite: driver, both estimators, controller, target script, bag recorder (events executor)",
             "5 (a node each; script + recorder)", _spread(results.multi_process_rates)),
        Rate("whole suite, as above", "1", f"{results.in_process_rate:.0f}"),
        Rate("cores only, no ROS: 2 joints x (advance + update + Kalman step + hybrid step), from the means below",
             "-", f"{1.0 / (2.0 * per_sample):.0f}"),
    ]
    lines = ["## Lockstep ticks per second (1 tick = 1 ms of sim time)", "",
             "Driver-only rows: the driver answered by `bench_loop`'s open-loop pulse commander (transport and "
             "simulator only), sim time reached over wall time. Whole suite: from each experiment run's bag, "
             "joint-state stamps over receive times.", "",
             "| loop | processes | ticks/s |", "|---|---|---|"]
    lines += [f"| {r.loop} | {r.processes} | {r.ticks_per_second} |" for r in rates]
    same = "identical" if results.deterministic else "NOT identical"
    lines += ["", f"The in-process run's saccades are {same} to those of the same run in separate processes.", ""]
    return "\n".join(lines)


def timing_section(timings: Sequence[Timing], overhead: float, setup: LoopSetup) -> str:
    lines = ["## Compute time per sample of each core step (one call per sample and joint)", "",
             f"Inputs recorded from the ROS-free hybrid loop on {setup.plant} (the saccades above), replayed on "
             "fresh instances; perf_counter around each call, garbage collector on as in the nodes. "
             f"An empty call measures {overhead * MICROSECONDS:.2f} us, included below.", "",
             "| step | samples | calls | mean [us] | median [us] | p99 [us] |", "|---|---|---|---|---|---|"]
    lines += [f"| {t.step} | {t.case} | {t.calls} | {t.mean * MICROSECONDS:.1f} | {t.median * MICROSECONDS:.1f} | "
              f"{t.p99 * MICROSECONDS:.1f} |" for t in timings]
    return "\n".join(lines) + "\n"


# --- command line --------------------------------------------------------------------------

def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="a plant's parameter file, read after config/suite.yaml (default: head_3c and head_5c)")
    parser.add_argument("--out", type=Path, help="keep the experiments' bags and reports here (default: a temporary "
                        "directory, removed at the end)")
    parser.add_argument("--quick", action="store_true", help="one plant, one amplitude, fewer calls (smoke test)")
    options = parser.parse_args(argv)
    options.params = [p.resolve() for p in (options.params or DEFAULT_PLANTS)]
    for path in options.params:
        if not path.is_file():
            parser.error(f"{path}: no such file")
    return options


def bench(plants: Sequence[Path], scale: Scale, work: Path, *, keep: bool) -> None:
    print(header(scale, plants), flush=True)
    setups = [loop_setup([SUITE_PARAMS, plant]) for plant in plants]
    script = saccade_script(JOINT, scale.amplitudes, start=HOLD, dwell=DWELL)
    baseline_rows: list[SaccadeReport] = []
    hybrid_loops = []
    for setup in setups:
        rows, records = baseline(setup, script)
        baseline_rows += rows
        hybrid_loops.append(records[HYBRID_LOOP])
    timings = core_timings(setups[0], hybrid_loops[0], scale.replays)
    overhead = timer_overhead()
    driver = driver_rates(plants[0], scale, setups[0].sample_time)
    results = run_experiments(plants, scale.amplitudes, work, setups[0].sample_time)
    print(saccade_section(results, baseline_rows, keep))
    print(rate_section(results, driver, timings))
    print(timing_section(timings, overhead, setups[0]))
    print(f"Load average at the end: {_load()}.")


def main(argv: Sequence[str] | None = None) -> int:
    options = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    plants = options.params[:1] if options.quick else options.params
    scale = QUICK if options.quick else FULL
    try:
        if options.out is not None:
            bench(plants, scale, options.out, keep=True)
        else:
            with tempfile.TemporaryDirectory(prefix="gaze_bench_") as work:
                bench(plants, scale, Path(work), keep=False)
    except GazeError as error:
        print(f"gaze_control.tools.bench: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
