"""The benchmark's ROS-free closed loop: SimulatedAxis -> KalmanFilter -> HybridController, sample by sample."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gaze_control.core.control.hybrid import AxisState, HybridConfig, HybridController, StateLike, Target
from gaze_control.core.estimation.kalman import KalmanConfig, KalmanFilter, StateEstimate
from gaze_control.core.estimation.parameter_estimation import ParameterEstimator, ParameterEstimatorConfig
from gaze_control.core.model import AxisModel
from gaze_control.nodes.controller_schema import NODE_NAME as CONTROLLER_NODE
from gaze_control.nodes.controller_schema import SCHEMA as CONTROLLER_SCHEMA
from gaze_control.nodes.controller_schema import hybrid_config
from gaze_control.nodes.estimator_schema import (
    PARAMETER_ESTIMATOR_SCHEMA,
    STATE_ESTIMATOR_SCHEMA,
    kalman_config,
    parameter_estimator_config,
)
from gaze_control.tools.bench.settings import JOINT
from gaze_control.tools.experiments.saccades import Samples
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py.parameters import load_node_values
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.schema import axis_config, load_values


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
    estimates_period: int  # P [samples]: sample k runs on the estimates after sample (k // P) P (gaze_msgs_py.lockstep)

    @property
    def model(self) -> AxisModel:
        """The true model of the plant (the baseline runs without RLS)."""
        return true_model(self.axis.plant)


def loop_setup(params: Sequence[Path]) -> LoopSetup:
    """The pan axis and the configs the nodes would read from `params` (later files override)."""
    sim = load_values(*params)
    estimator = load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params)
    return LoopSetup(
        plant=params[-1].stem,
        axis=axis_config(sim, JOINT),
        sample_time=float(sim["sample_time"]),
        delay_samples=int(sim["actuation_delay"]),
        substeps=int(sim["substeps"]),
        controller=hybrid_config(load_node_values(CONTROLLER_SCHEMA, CONTROLLER_NODE, *params), JOINT),
        kalman=kalman_config(load_node_values(STATE_ESTIMATOR_SCHEMA, "state_estimator", *params), JOINT),
        estimator=parameter_estimator_config(estimator, JOINT),
        estimates_period=int(estimator["estimates_period"]),
    )


def new_axis(setup: LoopSetup, seed: int = 0) -> SimulatedAxis:
    """A fresh simulated axis at rest; `seed` draws its position noise."""
    return SimulatedAxis(setup.axis, sample_time=setup.sample_time, delay_samples=setup.delay_samples,
                         substeps=setup.substeps, seed=seed)


@dataclass
class LoopRecord:
    """Per sample k of a closed-loop run, what each core step got and gave (for metrics and replays)."""

    measured: list[float]  # phi_k, the encoder reading [rad]
    applied: list[float]  # current applied over (t_{k-1}, t_k] [A]
    targets: list[Target]
    states: list[StateEstimate]
    in_flight: list[tuple[float, ...]]  # the commands sent but not yet acting at k [A]
    commands: list[float]  # computed at k [A]
    true_positions: list[float]  # the axis' position at t_k [rad], what the encoder read

    def add(self, measured: float, applied: float, target: Target, state: StateEstimate,
            in_flight: tuple[float, ...], command: float, true_position: float) -> None:
        """Append sample k."""
        self.measured.append(measured)
        self.true_positions.append(true_position)
        self.applied.append(applied)
        self.targets.append(target)
        self.states.append(state)
        self.in_flight.append(in_flight)
        self.commands.append(command)

    def samples(self, sample_time: float) -> Samples:
        """What the saccade analysis reads: the encoder readings and the commands, at t_k = k T."""
        return Samples(np.arange(len(self.measured)) * sample_time, np.array(self.measured), np.array(self.commands))


def run_loop(setup: LoopSetup, control: HybridConfig, references: Sequence[Target], seed: int = 0,
             estimated: bool = False, true_state: bool = False,
             torque_step: tuple[int, float] | None = None) -> LoopRecord:
    """Sample k: encoder -> Kalman filter -> controller -> drive, as the nodes do, without ROS.

    On the true model, or `estimated`: on the parameter estimator's (setup.estimator, from its
    initial guesses), paired with the samples as the suite pairs them (LoopSetup.estimates_period).
    `true_state`: the controller gets the axis' true position and velocity at t_k instead of the
    filter's (tau_d still the filter's), to judge the control law apart from the estimate; the
    record keeps the filter's. `torque_step` (k, tau_ext [N m]): from sample k on, the plant's
    external_torque is tau_ext, as the suite's `<joint>.external_torque` set at run time.
    """
    axis = new_axis(setup, seed)
    kalman = KalmanFilter(setup.kalman, sample_time=setup.sample_time)
    controller = HybridController(control)
    estimator = ParameterEstimator(setup.estimator, sample_time=setup.sample_time) if estimated else None
    model, plant = setup.model, setup.axis.plant
    in_flight: deque[float] = deque([0.0] * control.delay_samples, maxlen=control.delay_samples)
    record = LoopRecord([], [], [], [], [], [], [])
    for k, target in enumerate(references):
        if torque_step is not None and k == torque_step[0]:
            axis.reconfigure(setup.axis.with_changes(plant=replace(setup.axis.plant, external_torque=torque_step[1])))
        measured, applied, true_position = axis.measure(), axis.applied_current, axis.position
        if estimator is not None:
            estimator.update(k, measured, applied)
            if k % setup.estimates_period == 0:
                model = estimator.model
        state = kalman.step(k, measured, applied, model)
        sent = tuple(in_flight)
        known: StateLike = AxisState(axis.position, axis.velocity, state.disturbance_torque) if true_state else state
        output = controller.step(target, known, model, torque_constant=plant.torque_constant,
                                 max_current=setup.axis.max_current, previous_commands=sent)
        axis.advance(output.current)
        in_flight.append(output.current)
        record.add(measured, applied, target, state, sent, output.current, true_position)
    return record
