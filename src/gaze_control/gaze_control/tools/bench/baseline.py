"""The baseline outside the paper: a time-optimal trajectory within the plant's reach, tracked in the ROS-free loop."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from gaze_control.core.analysis.minimum_time import minimum_time_move
from gaze_control.core.control.hybrid import ControlMode, HybridConfig, Target
from gaze_control.core.model import axis_torque
from gaze_control.io.target_script import TargetScript
from gaze_control.tools.bench.loop import LoopRecord, LoopSetup, run_loop
from gaze_control.tools.bench.settings import JOINT, BenchError
from gaze_control.tools.bench.timing import timed_calls
from gaze_control.tools.experiments.saccades import SaccadeReport, saccade_reports
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import AxisConfig


@dataclass(frozen=True)
class Limits:
    """The velocity and acceleration a trajectory may ask of the axis."""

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
    """The goal at once: the step target the experiments give."""
    return lambda _elapsed: Target(goal)


MovePlanner = Callable[[float, float], Move]


def ruckig_planner(axis: AxisConfig) -> MovePlanner:
    """Plans each move with ruckig, within what the axis reaches on it."""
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
    """One row group of the baseline: a control law and how its references are planned."""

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


def baseline(setup: LoopSetup, script: TargetScript) -> tuple[list[SaccadeReport], dict[str, LoopRecord]]:
    """Every variant's saccades, and its recording by mode."""
    rows: list[SaccadeReport] = []
    records = {}
    for variant in VARIANTS:
        control = variant.control(setup.controller)
        record = run_loop(setup, control, references(script, variant.planner(setup.axis), setup.sample_time))
        rows += saccade_reports(script, JOINT, record.samples(setup.sample_time), setup.axis, plant=setup.plant,
                                mode=variant.mode, sample_time=setup.sample_time, delay_samples=setup.delay_samples)
        records[variant.mode] = record
    return rows, records


def bound_call_line(axis: AxisConfig, plant: str, calls: int = 20) -> str:
    """The compute time of one call of the bound (minimum_time_move, -30 -> +30 deg), as a report line.

    Every saccade of every report computes it once: a benchmark number, printed with the load average.
    """
    start, goal = math.radians(-30.0), math.radians(30.0)
    model, torque_constant = true_model(axis.plant), axis.plant.torque_constant
    durations, _ = timed_calls(minimum_time_move, [(model, torque_constant, axis.max_current, start, goal)] * calls)
    return (f"The bound, one call (minimum_time_move on {plant}, -30 -> +30 deg): median "
            f"{np.median(durations) * 1e3:.1f} ms, max {max(durations) * 1e3:.1f} ms "
            f"over {calls} calls.")
