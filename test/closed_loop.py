"""The whole suite in one process on the lockstep simulator, driven by a target script.

For tests and experiments that need the real nodes over real DDS and a deterministic run: the
driver, both estimators, the controller, the target scheduler and a recorder share one executor.
The recording keeps, per sample, what the saccade analysis needs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int8MultiArray

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.core.analysis.saccade_metrics import SaccadeMetrics, saccade_metrics
from gaze_control.io.target_script import TargetScheduler, TargetScript
from gaze_control.nodes.controller_node import GazeController
from gaze_control.nodes.parameter_estimator_node import ParameterEstimatorNode
from gaze_control.nodes.state_estimator_node import StateEstimatorNode
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.plant import PlantParameters

NodeOverrides = Mapping[str, Sequence[Parameter]]


@dataclass
class Recording:
    """Per sample index k: measured positions, commands, modes, state and parameter estimates."""

    positions: dict[int, dict[str, float]] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    commands: dict[int, dict[str, float]] = field(default_factory=dict)
    states: dict[int, dict[str, contract.JointEstimate]] = field(default_factory=dict)
    modes: list[dict[str, int]] = field(default_factory=list)  # in order of the commands
    estimates: list[dict[str, tuple[float, ...]]] = field(default_factory=list)  # message m: sample m * P

    def series(self, joint: str, start: float, end: float, sample_time: float = 1e-3) -> tuple[np.ndarray, ...]:
        """Times [s], positions [rad], commanded currents [A] of the samples in [start, end)."""
        ticks = [k for k in sorted(self.positions) if start <= k * sample_time < end]
        times = np.array([k * sample_time for k in ticks])
        positions = np.array([self.positions[k][joint] for k in ticks])
        currents = np.array([self.commands.get(k, {}).get(joint, 0.0) for k in ticks])
        return times, positions, currents


class _Recorder(Node):
    def __init__(self, recording: Recording, sample_ns: int, **kwargs: object) -> None:
        super().__init__("gaze_loop_recorder", **kwargs)
        self._recording = recording
        self._sample_ns = sample_ns
        qos = contract.LOOP_QOS
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_states, qos)
        self.create_subscription(JointState, contract.CURRENT_COMMAND, self._on_command, qos)
        self.create_subscription(JointState, contract.STATE_ESTIMATE, self._on_estimate, qos)
        self.create_subscription(Int8MultiArray, contract.CONTROLLER_MODE,
                                 lambda m: recording.modes.append(dict(zip(JOINTS, m.data))), qos)
        self.create_subscription(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                 lambda m: recording.estimates.append(contract.parse_parameter_estimates(m)), qos)

    def _index(self, msg: JointState) -> int:
        return contract.sample_index(contract.stamp_to_ns(msg.header.stamp), self._sample_ns)

    def _on_states(self, msg: JointState) -> None:
        samples = contract.parse_joint_states(msg)
        k = self._index(msg)
        self._recording.positions[k] = {j: s.position for j, s in samples.items()}
        self._recording.applied[k] = {j: s.applied_current for j, s in samples.items()}

    def _on_command(self, msg: JointState) -> None:
        self._recording.commands[self._index(msg)] = contract.parse_current_command(msg)

    def _on_estimate(self, msg: JointState) -> None:
        self._recording.states[self._index(msg)] = contract.parse_state_estimate(msg)


def _cli(params: Sequence[Path]) -> list[str]:
    return ["--ros-args", *[arg for path in params for arg in ("--params-file", str(path))]]


class InProcessHead:
    """sim + parameter_estimator + state_estimator + gaze_controller + script + recorder."""

    def __init__(self, context: Context, params: Sequence[Path], script: TargetScript, *,
                 overrides: NodeOverrides | None = None, executor: str = "events") -> None:
        overrides = overrides or {}
        cli = _cli(params)
        lockstep = [Parameter("lockstep", value=True)]
        sim_time = [Parameter("use_sim_time", value=True)]

        def extra(name: str) -> list[Parameter]:
            return list(overrides.get(name, ()))

        # Tick 0 waits for its four readers (both estimators, the scheduler, the recorder): a
        # reader that matched after the loop ran ahead would miss the first samples.
        gate = [Parameter("wait_for_subscribers", value=4)]
        self.sim = GazeSim(context=context, cli_args=cli, parameter_overrides=lockstep + gate + extra("gaze_sim"))
        self.parameter_estimator = ParameterEstimatorNode(
            context=context, cli_args=cli, parameter_overrides=sim_time + extra("parameter_estimator"))
        self.state_estimator = StateEstimatorNode(
            context=context, cli_args=cli, parameter_overrides=lockstep + sim_time + extra("state_estimator"))
        self.controller = GazeController(
            context=context, cli_args=cli, parameter_overrides=lockstep + sim_time + extra("gaze_controller"))
        self.scheduler = TargetScheduler(script, context=context)
        self.recording = Recording()
        sample_ns = round(float(self.sim.get_parameter("sample_time").value) * 1e9)
        self._recorder = _Recorder(self.recording, sample_ns, context=context)
        self.nodes: list[Node] = [self.sim, self.parameter_estimator, self.state_estimator, self.controller,
                                  self.scheduler, self._recorder]
        self.executor = make_executor(executor, context)
        for node in self.nodes:
            self.executor.add_node(node)

    def run(self, *, until: float | None = None, wall_timeout: float = 600.0) -> Recording:
        """Spin until the script is over (or sim time `until`); TimeoutError past `wall_timeout`."""
        deadline = time.monotonic() + wall_timeout
        end_ns = None if until is None else round(until * 1e9)
        while not (self.scheduler.finished if end_ns is None else self.sim.now_ns >= end_ns):
            if time.monotonic() > deadline:
                raise TimeoutError(f"the loop stood at tick {self.sim.tick} after {wall_timeout} s")
            self.executor.spin_once(timeout_sec=0.5)
        return self.recording

    def close(self) -> None:
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()


@dataclass(frozen=True)
class SaccadeRow:
    time: float  # [s] when the target acted
    joint: str
    start: float  # [rad]
    goal: float  # [rad]
    minimum_time: float  # [s] bang-bang bound of the true plant
    metrics: SaccadeMetrics

    @property
    def ratio(self) -> float:
        return self.metrics.settle_time / self.minimum_time

    @property
    def amplitude_deg(self) -> float:
        return round(abs(math.degrees(self.goal - self.start)) / 2.0, 3)

    @property
    def direction(self) -> str:
        return "+" if self.goal > self.start else "-"


def saccade_rows(recording: Recording, script: TargetScript, joint: str, plant: PlantParameters,
                 max_current: float, *, after: float = 0.0) -> list[SaccadeRow]:
    """One row per target step of `joint` from `after` on that moves it (against the true plant)."""
    rows = []
    previous: float | None = None
    steps = [step for step in script.steps if joint in step.targets]
    for index, step in enumerate(steps):
        goal = step.targets[joint].position
        end = steps[index + 1].time if index + 1 < len(steps) else script.duration
        if previous is not None and goal != previous and step.time >= after:
            times, positions, currents = recording.series(joint, step.time, end)
            metrics = saccade_metrics(times, positions, currents, start=previous, goal=goal, step_time=step.time)
            bound = minimum_time(true_model(plant), plant.torque_constant, max_current, previous, goal)
            rows.append(SaccadeRow(step.time, joint, previous, goal, bound, metrics))
        previous = goal
    return rows
