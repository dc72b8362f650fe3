"""The whole suite in one process on the lockstep simulator, driven by a target script.

For tests and experiments that need the real nodes over real DDS and a deterministic run: the
driver, both estimators, the controller, the target scheduler and a recorder share one executor.
The recording keeps, per sample, what the saccade analysis needs.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int8MultiArray

from gaze_control.io.target_script import TargetScheduler, TargetScript
from gaze_control.tools.experiments.saccades import SaccadeReport, Samples, saccade_reports
from gaze_control.tools.suite_nodes import NodeOverrides, in_process_nodes
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.runtime import make_executor
from gaze_sim.axis import AxisConfig
from gaze_sim.tick_group import TickGroup


@dataclass
class Recording:
    """Per sample index k: measured positions, commands, modes, state and parameter estimates."""

    positions: dict[int, dict[str, float]] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    commands: dict[int, dict[str, float]] = field(default_factory=dict)
    states: dict[int, dict[str, contract.JointEstimate]] = field(default_factory=dict)
    modes: list[dict[str, int]] = field(default_factory=list)  # in order of the commands
    estimates: list[dict[str, tuple[float, ...]]] = field(default_factory=list)  # message m: sample m * P

    def samples(self, joint: str, sample_time: float = 1e-3) -> Samples:
        """What the saccade analysis reads: each sample's measured position and its command (0 A if none)."""
        ticks = sorted(self.positions)
        return Samples(np.array([k * sample_time for k in ticks]), np.array([self.positions[k][joint] for k in ticks]),
                       np.array([self.commands.get(k, {}).get(joint, 0.0) for k in ticks]))


class _Recorder(Node):
    def __init__(self, recording: Recording, sample_ns: int, **kwargs: object) -> None:
        kwargs.setdefault("namespace", contract.DEFAULT_NAMESPACE)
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


# The head's own readers of its joint states: both estimators, gaze_vision, the scheduler, the recorder.
OWN_READERS = 5


class InProcessHead:
    """The head's whole suite (sim, both estimators, gaze_controller, gaze_vision) + script + recorder."""

    def __init__(self, context: Context, params: Sequence[Path], script: TargetScript, *,
                 overrides: NodeOverrides | None = None, executor: str | Executor = "events",
                 namespace: str = contract.DEFAULT_NAMESPACE, tick_group: TickGroup | None = None,
                 extra_readers: int = 0) -> None:
        overrides = dict(overrides or {})
        # Tick 0 waits for its readers (its own and the caller's `extra_readers`): a reader that
        # matched after the loop ran ahead would miss the first samples.
        readers = Parameter("wait_for_subscribers", value=OWN_READERS + extra_readers)
        overrides["gaze_sim"] = [readers, *overrides.get("gaze_sim", ())]
        suite = in_process_nodes(context, params, overrides=overrides, namespace=namespace, tick_group=tick_group)
        self.sim = suite["gaze_sim"]
        self.parameter_estimator = suite["parameter_estimator"]
        self.state_estimator = suite["state_estimator"]
        self.controller = suite["gaze_controller"]
        self.scheduler = TargetScheduler(script, context=context, namespace=namespace)
        self.recording = Recording()
        sample_ns = round(float(self.sim.get_parameter("sample_time").value) * 1e9)
        self._recorder = _Recorder(self.recording, sample_ns, context=context, namespace=namespace)
        # Every node is held here: one dropped (once gaze_vision was) is destroyed at the next garbage
        # collection, and a driver still waiting for its readers then waits for good.
        self.nodes: list[Node] = [*suite.values(), self.scheduler, self._recorder]
        self.executor = make_executor(executor, context) if isinstance(executor, str) else executor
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


def saccade_rows(recording: Recording, script: TargetScript, joint: str, axis: AxisConfig, *,
                 after: float = 0.0) -> list[SaccadeReport]:
    """The experiments' saccade rows of `joint` (between -A and +A) from `after` on, against the true plant `axis`."""
    return saccade_reports(script, joint, recording.samples(joint), axis, plant="in-process", mode="-", after=after)
