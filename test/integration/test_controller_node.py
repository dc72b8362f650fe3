"""The controller node's safety and interface, driven over DDS by a stand-in for the rest of the loop."""

from __future__ import annotations

import math

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Int8MultiArray

from gaze_control.nodes.controller_node import GazeController
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.parameters import Value
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import spin_until

MODEL = (0.026, 0.05, 0.2, 0.15, 0.1)


class Loop:
    """Publishes clock, state estimates and parameter estimates; records commands and diagnostics."""

    def __init__(self, context: Context, files: tuple[str, ...] = ("suite.yaml",), **overrides: Value) -> None:
        params = [arg for name in files for arg in ("--params-file", str(CONFIG / name))]
        self.controller = GazeController(
            context=context, cli_args=["--ros-args", *params],
            parameter_overrides=[Parameter("use_sim_time", value=True),
                                 *[Parameter(k, value=v) for k, v in overrides.items()]])
        self.node = Node("loop_stand_in", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.commands: dict[int, dict[str, float]] = {}
        self.command_log: list[tuple[int, dict[str, float]]] = []  # every command, in order
        self.modes: list[int] = []
        self.events: list[str] = []
        self.clock = self.node.create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
        self.states = self.node.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
        self.estimates = self.node.create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                                    contract.LOOP_QOS)
        self.targets = self.node.create_publisher(JointState, contract.GAZE_TARGET, 10)
        self.node.create_subscription(JointState, contract.CURRENT_COMMAND, self._on_command, contract.LOOP_QOS)
        self.node.create_subscription(Int8MultiArray, contract.CONTROLLER_MODE,
                                      lambda m: self.modes.append(m.data[0]), contract.LOOP_QOS)
        from diagnostic_msgs.msg import DiagnosticArray
        self.node.create_subscription(
            DiagnosticArray, contract.DIAGNOSTICS,
            lambda m: self.events.extend(s.message for s in m.status if s.name == "head/gaze_controller: event"),
            contract.DIAGNOSTICS_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.controller)
        self.executor.add_node(self.node)
        spin_until(self.executor, lambda: self.states.get_subscription_count() > 0
                   and self.targets.get_subscription_count() > 0 and self.node.count_subscribers(contract.CLOCK) > 0)

    def _on_command(self, msg: JointState) -> None:
        k = contract.stamp_to_ns(msg.header.stamp) // 1_000_000
        self.commands[k] = contract.parse_current_command(msg)
        self.command_log.append((k, self.commands[k]))

    def sample(self, k: int, position: float = 0.0, *, clock_ms: int | None = None,
               joints: tuple[str, ...] = contract.JOINTS, estimates: bool = True) -> None:
        """Sample k of `joints` at rest at `position`; the sim clock at `clock_ms` (default k)."""
        self.clock.publish(contract.clock_message((k if clock_ms is None else clock_ms) * 1_000_000))
        if estimates:
            self.estimates.publish(contract.parameter_estimates_message({"pan": MODEL, "tilt": MODEL}))
        answered = len(self.command_log)
        self.states.publish(contract.state_estimate_message(k * 1_000_000, {
            joint: contract.JointEstimate(position, 0.0, 0.0) for joint in joints}))
        spin_until(self.executor, lambda: len(self.command_log) > answered and self.command_log[-1][0] == k)

    def close(self) -> None:
        self.executor.shutdown()
        self.controller.destroy_node()
        self.node.destroy_node()


def test_a_target_beyond_the_limit_is_clamped_with_a_warning(ros_context: Context) -> None:
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        loop.targets.publish(contract.gaze_target_message({"pan": GazeTarget(3.0)}))
        spin_until(loop.executor, lambda: any("clamped to 1.5708" in e for e in loop.events))
        loop.sample(1)
        assert loop.commands[1]["pan"] == 10.0  # a saccade towards the upper limit: full current
    finally:
        loop.close()


def test_a_bad_target_is_refused_and_the_last_valid_one_kept(ros_context: Context) -> None:
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        loop.targets.publish(contract.gaze_target_message({"pan": GazeTarget(math.nan)}))
        spin_until(loop.executor, lambda: any("gaze target refused" in e and "position[0] is nan" in e
                                              for e in loop.events))
        loop.sample(1)
        assert abs(loop.commands[1]["pan"]) < 1.0  # still holding where it was
    finally:
        loop.close()


def test_a_truncated_target_is_refused_naming_the_field_and_the_next_one_taken(ros_context: Context) -> None:
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        whole = serialize_message(contract.gaze_target_message({"pan": GazeTarget(3.0)}))
        loop.targets.publish(whole[:-12])  # the bytes of a JointState cut short (raw, as any DDS writer may)
        spin_until(loop.executor, lambda: any("gaze target refused" in e and "truncated" in e for e in loop.events))
        loop.sample(1)
        assert abs(loop.commands[1]["pan"]) < 1.0  # still holding where it was
        loop.targets.publish(whole)  # taken: past the limit, clamped with a warning
        spin_until(loop.executor, lambda: any("clamped to 1.5708" in e for e in loop.events))
        loop.sample(2)
        assert loop.commands[2]["pan"] == 10.0
    finally:
        loop.close()


def test_a_stale_state_estimate_gives_zero_current_and_a_diagnostic(ros_context: Context) -> None:
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        loop.sample(1)
        loop.sample(2, clock_ms=50)  # the estimate of sample 2 arrives 48 ms late
        assert loop.commands[2] == {"pan": 0.0, "tilt": 0.0}
        spin_until(loop.executor, lambda: any("s old: 0 A" in e for e in loop.events))
    finally:
        loop.close()


def test_tuning_changes_at_run_time_and_bad_tuning_is_refused(ros_context: Context) -> None:
    loop = Loop(ros_context)
    try:
        result = loop.controller.set_parameters([Parameter("control_mode", value="state_space")])[0]
        assert result.successful
        bad = loop.controller.set_parameters([Parameter("pursuit_threshold", value=0.5)])[0]
        assert not bad.successful
        assert "pursuit_threshold = 0.5 is out of range: allowed < saccade_threshold" in bad.reason
        unknown_mode = loop.controller.set_parameters([Parameter("control_mode", value="pid")])[0]
        assert not unknown_mode.successful and "one of hybrid, paper, state_space, sliding_mode" in unknown_mode.reason
        loop.sample(0)
        loop.targets.publish(contract.gaze_target_message({"pan": GazeTarget(0.5)}))
        for k in range(1, 20):
            loop.sample(k)
        spin_until(loop.executor, lambda: len(loop.modes) >= 20)
        assert set(loop.modes) == {0}  # a 29 deg error, yet state space only
        loop.controller.set_parameters([Parameter("control_mode", value="hybrid")])
        loop.sample(20)
        spin_until(loop.executor, lambda: len(loop.modes) >= 21)
        assert loop.modes[-1] == 1  # the hybrid law starts a saccade from the next sample
    finally:
        loop.close()


def test_a_partial_state_estimate_is_controlled_joint_by_joint(ros_context) -> None:  # noqa: ANN001
    loop = Loop(ros_context)
    try:
        loop.sample(0, joints=("pan",))
        assert loop.command_log[-1][0] == 0 and set(loop.command_log[-1][1]) == {"pan"}
        loop.sample(0, joints=("tilt",), estimates=False)  # the other joint, same stamp: taken
        assert loop.command_log[-1][0] == 0 and set(loop.command_log[-1][1]) == {"tilt"}
        loop.sample(1)
        assert set(loop.commands[1]) == {"pan", "tilt"}
    finally:
        loop.close()


def test_a_state_estimate_from_the_future_is_refused_and_the_loop_goes_on(ros_context) -> None:  # noqa: ANN001
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        loop.sample(1)
        answered = len(loop.command_log)
        loop.states.publish(contract.state_estimate_message(10**12, {  # 1000 s ahead: another head's
            joint: contract.JointEstimate(0.0, 0.0, 0.0) for joint in contract.JOINTS}))
        spin_until(loop.executor, lambda: any("refused sample 1000000 future" in e for e in loop.events))
        for k in range(2, 5):
            loop.sample(k)  # the genuine samples after it are answered
        assert [k for k, _ in loop.command_log[answered:]] == [2, 3, 4]
        for stale in (4, 1):  # a repeat and a late one: refused, counted
            loop.states.publish(contract.state_estimate_message(stale * 1_000_000, {
                joint: contract.JointEstimate(0.0, 0.0, 0.0) for joint in contract.JOINTS}))
        loop.sample(5)
        assert [k for k, _ in loop.command_log[answered:]] == [2, 3, 4, 5]
        assert loop.controller._input.counts == {"invalid": 0, "foreign": 0, "empty": 0, "repeated": 1, "late": 1,
                                                 "future": 1}
    finally:
        loop.close()


def test_the_controller_takes_the_heads_limits_from_the_shared_section(ros_context) -> None:  # noqa: ANN001
    loop = Loop(ros_context, files=("suite.yaml", "head_3c.yaml"))
    try:
        assert loop.controller.get_parameter("tilt.upper_limit").value == 0.7854
        loop.sample(0)
        loop.targets.publish(contract.gaze_target_message({"tilt": GazeTarget(math.radians(60.0))}))
        spin_until(loop.executor, lambda: any("clamped to 0.7854" in e for e in loop.events))
        refused = loop.controller.set_parameters([Parameter("tilt.upper_limit", value=1.5)])[0]
        assert not refused.successful  # read-only: no node can come to disagree
    finally:
        loop.close()


def test_a_target_rate_beyond_the_rate_limit_is_clamped_with_a_warning(ros_context) -> None:  # noqa: ANN001
    loop = Loop(ros_context, files=("suite.yaml", "head_3c.yaml"))
    try:
        loop.sample(0)
        loop.targets.publish(contract.gaze_target_message({"pan": GazeTarget(0.0, 1e3)}))  # deg/s typed as rad/s
        spin_until(loop.executor, lambda: any("velocity[0] = 1000 rad/s" in e and "clamped to 8.0000" in e
                                              for e in loop.events))
    finally:
        loop.close()


def test_state_estimates_are_refused_while_a_second_node_publishes_them(ros_context) -> None:  # noqa: ANN001
    loop = Loop(ros_context)
    try:
        loop.sample(0)
        intruder = loop.node.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
        spin_until(loop.executor, lambda: loop.controller._input.publishers == 2)  # matched with the intruder
        answered = len(loop.command_log)
        loop.states.publish(contract.state_estimate_message(1_000_000, {
            joint: contract.JointEstimate(0.5, 0.0, 0.0) for joint in contract.JOINTS}))
        spin_until(loop.executor, lambda: any("2 publishers on the topic" in e for e in loop.events))
        assert len(loop.command_log) == answered  # not answered: whose estimate was it?
        loop.node.destroy_publisher(intruder)
        spin_until(loop.executor, lambda: loop.controller._input.publishers == 1)
        loop.sample(2)  # one publisher again: the loop goes on
    finally:
        loop.close()


def test_in_lockstep_the_loop_topics_writers_keep_the_recorder_window(ros_context) -> None:  # noqa: ANN001
    # controller_mode is not stamped, so no recorder acknowledges it: with a history of 10 a recorder
    # slowed by a parallel test lost 43 of its 2,000 samples while the loop ran up to its window ahead.
    for lockstep, depth in ((True, contract.LOCKSTEP_LOOP_QOS.depth), (False, contract.LOOP_QOS.depth)):
        controller = GazeController(context=ros_context,
                                    cli_args=["--ros-args", "--params-file", str(CONFIG / "suite.yaml")],
                                    parameter_overrides=[Parameter("lockstep", value=lockstep)])
        try:
            depths = {p.topic_name: p.qos_profile.depth for p in controller.publishers}
            assert depths[f"{contract.DEFAULT_NAMESPACE}/{contract.CURRENT_COMMAND}"] == depth
            assert depths[f"{contract.DEFAULT_NAMESPACE}/{contract.CONTROLLER_MODE}"] == depth
        finally:
            controller.destroy_node()
