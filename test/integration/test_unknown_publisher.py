"""A loop input published by a node besides the loop's is refused, counted, and the node named (issue 10).

Real nodes over real DDS: the controller and the state estimator, fed by stand-ins with the loop's
node names (state_estimator, gaze_sim, parameter_estimator), and an intruder with plausible stamps
and implausible values: were they taken, the controller would command full current, the state
estimate would jump by a radian.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.nodes.controller_node import GazeController
from gaze_control.nodes.state_estimator_node import StateEstimatorNode
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS, JointEstimate, JointSample
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import spin_until

MODEL = (0.026, 0.05, 0.2, 0.15, 0.1)
ARGS = ["--ros-args", "--params-file", str(CONFIG / "suite.yaml"), "--params-file", str(CONFIG / "head_3c.yaml")]


@dataclass(frozen=True)
class Status:
    """One diagnostic status heard."""

    name: str
    level: bytes
    message: str


class Bench:
    """The node under test, stand-ins of its loop peers, an intruder node, and what comes out, on one executor."""

    def __init__(self, context: Context, tested: Node, peers: tuple[str, ...]) -> None:
        self.tested = tested
        self.peers = {name: Node(name, context=context, namespace=contract.DEFAULT_NAMESPACE) for name in peers}
        self.intruder = Node("intruder", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.listener = Node("listener", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.statuses: list[Status] = []
        self.out: list[tuple[int, JointState]] = []  # (sample, message) the node under test published
        self.listener.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: self.statuses.extend(
            Status(s.name, s.level, s.message) for s in m.status), contract.DIAGNOSTICS_QOS)
        self.executor = make_executor("events", context)
        for node in (tested, *self.peers.values(), self.intruder, self.listener):
            self.executor.add_node(node)

    def listen(self, topic: str) -> None:
        """Keep what the node under test publishes on `topic`."""
        self.listener.create_subscription(JointState, topic, lambda m: self.out.append(
            (contract.stamp_to_ns(m.header.stamp) // 1_000_000, m)), contract.LOOP_QOS)

    def matched(self, publisher: Publisher, count: int = 1) -> None:
        """Spin until `publisher` has `count` subscribers."""
        spin_until(self.executor, lambda: publisher.get_subscription_count() >= count,
                   what=f"{count} subscriber(s) of {publisher.topic_name}")

    def loop_estimates(self) -> Publisher:
        """The loop's parameter estimates publisher (the stand-in's), matched."""
        estimates = self.peers["parameter_estimator"].create_publisher(Float64MultiArray,
                                                                       contract.PARAMETER_ESTIMATES, contract.LOOP_QOS)
        self.matched(estimates)
        return estimates

    def intrude_unspun(self, kind: type, topic: str, count: Callable[[], int]) -> None:
        """An intruder publishing `topic`, waited for until `count()` (the middleware's) is 2, without spinning.

        The middleware matches on its own threads; no matched event of the node under test can run.
        """
        self.intruder.create_publisher(kind, topic, contract.LOOP_QOS)  # the node keeps it
        deadline = time.monotonic() + 20.0
        while count() < 2:
            assert time.monotonic() < deadline, f"the intruder on {topic} matched by the node under test within 20 s"
            time.sleep(0.005)

    def answered(self, sample: int) -> JointState:
        """Spin until the node under test published for `sample`; its message."""
        spin_until(self.executor, lambda: any(k == sample for k, _ in self.out), what=f"the answer to sample {sample}")
        return next(m for k, m in self.out if k == sample)

    def pair(self, loop: Publisher, loop_message: object, intruder: Publisher, intruder_message: object,
             refused: Callable[[], int]) -> None:
        """The intruder's message and the loop's, each `refused()` before the next (a keep-last reader drops)."""
        for publisher, message in ((intruder, intruder_message), (loop, loop_message)):
            before = refused()
            publisher.publish(message)
            spin_until(self.executor, lambda: refused() > before, what=f"a message on {publisher.topic_name} refused")

    def errors(self, name: str) -> list[str]:
        """The ERROR messages of status `name` so far."""
        return [s.message for s in self.statuses if s.name == name and s.level == DiagnosticStatus.ERROR]

    def close(self) -> None:
        self.executor.shutdown()
        for node in (self.tested, *self.peers.values(), self.intruder, self.listener):
            node.destroy_node()


@pytest.fixture
def controller_bench(ros_context: Context) -> Iterator[Bench]:
    controller = GazeController(context=ros_context, cli_args=ARGS,
                                parameter_overrides=[Parameter("use_sim_time", value=True)])
    bench = Bench(ros_context, controller, ("state_estimator", "parameter_estimator", "gaze_sim"))
    bench.listen(contract.CURRENT_COMMAND)
    yield bench
    bench.close()


def _estimate(k: int, position: float) -> JointState:
    return contract.state_estimate_message(k * 1_000_000, {j: JointEstimate(position, 0.0, 0.0) for j in JOINTS})


def test_a_second_publisher_of_state_estimates_is_refused_by_the_controller_and_named(
        controller_bench: Bench) -> None:
    bench = controller_bench
    clock = bench.peers["gaze_sim"].create_publisher(Clock, contract.CLOCK, contract.CLOCK_QOS)
    states = bench.peers["state_estimator"].create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
    estimates = bench.peers["parameter_estimator"].create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                                                    contract.LOOP_QOS)
    bench.matched(states)
    bench.matched(estimates)
    estimates.publish(contract.parameter_estimates_message({j: MODEL for j in JOINTS}))
    clock.publish(contract.clock_message(0))
    states.publish(_estimate(0, 0.0))
    assert max(abs(c) for c in contract.parse_current_command(bench.answered(0)).values()) < 1.0  # holding at 0
    intruder = bench.intruder.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
    bench.matched(intruder)
    spin_until(bench.executor, lambda: bench.tested._input.publishers == 2, what="the controller matched twice")
    for k in range(1, 21):  # the loop's samples and the intruder's, a radian off, with the same stamps
        clock.publish(contract.clock_message(k * 1_000_000))
        bench.pair(states, _estimate(k, 0.0), intruder, _estimate(k, 1.0), lambda: bench.tested._input.foreign)
    named = "/head/intruder besides the loop's /head/state_estimator"
    spin_until(bench.executor, lambda: any(named in m for m in bench.errors("head/gaze_controller: event")),
               what="an ERROR naming the intruder")
    assert bench.tested._input.foreign == 40
    wild = [(k, c) for k, m in bench.out for c in contract.parse_current_command(m).values() if abs(c) >= 1.0]
    assert wild == []  # no sample of the intruder's moved the head
    bench.intruder.destroy_publisher(intruder)
    spin_until(bench.executor, lambda: bench.tested._input.publishers == 1, what="the intruder gone")
    clock.publish(contract.clock_message(21_000_000))
    states.publish(_estimate(21, 0.0))
    assert max(abs(c) for c in contract.parse_current_command(bench.answered(21)).values()) < 1.0  # the loop goes on


def test_a_second_publisher_of_parameter_estimates_is_refused_by_the_controller_and_named(
        controller_bench: Bench) -> None:
    bench = controller_bench
    estimates = bench.peers["parameter_estimator"].create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                                                    contract.LOOP_QOS)
    intruder = bench.intruder.create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES, contract.LOOP_QOS)
    bench.matched(estimates)
    bench.matched(intruder)
    spin_until(bench.executor, lambda: bench.tested._estimates.publishers.count() == 2,
               what="the controller matched twice")
    intruder.publish(contract.parameter_estimates_message({j: tuple(10 * v for v in MODEL) for j in JOINTS}))
    named = "/head/intruder besides the loop's /head/parameter_estimator"
    spin_until(bench.executor, lambda: any(named in m for m in bench.errors("head/gaze_controller: event")),
               what="an ERROR naming the intruder")
    assert bench.tested._estimates.foreign == 1


def test_the_first_message_of_a_new_publisher_of_parameter_estimates_is_refused(controller_bench: Bench) -> None:
    """Refused by the middleware's count, before the executor could run a matched event.

    Fast DDS delivers a transient-local writer's history as it matches it, and the executor
    takes a ready message before it runs a ready event: a count kept by the events would still
    say 1 then. Here the executor is not spun between the match and the message, so it always would.
    """
    bench = controller_bench
    bench.loop_estimates()
    bench.intrude_unspun(Float64MultiArray, contract.PARAMETER_ESTIMATES, bench.tested._estimates.publishers.count)
    message = contract.parameter_estimates_message({j: tuple(10 * v for v in MODEL) for j in JOINTS})
    models = bench.tested._estimates.models(serialize_message(message))
    assert all(math.isnan(v) for model in models.values() for v in model.as_tuple())
    assert bench.tested._estimates.foreign == 1


def test_the_model_taken_last_before_a_second_publisher_shows_is_given_up(controller_bench: Bench) -> None:
    """A newcomer's first message may come before the middleware counts it: while shared, the one before is used."""
    bench = controller_bench
    bench.loop_estimates()
    own, wrong = ({j: tuple(scale * v for v in MODEL) for j in JOINTS} for scale in (1, 2))
    taken = bench.tested._estimates.models
    assert taken(serialize_message(contract.parameter_estimates_message(own)))["pan"].as_tuple() == MODEL
    assert taken(serialize_message(contract.parameter_estimates_message(wrong)))["pan"].inertia == 2 * MODEL[0]
    bench.intrude_unspun(Float64MultiArray, contract.PARAMETER_ESTIMATES, bench.tested._estimates.publishers.count)
    for _ in range(3):  # every message refused meanwhile, the model before the wrong one used
        models = taken(serialize_message(contract.parameter_estimates_message(own)))
        assert all(model.as_tuple() == MODEL for model in models.values())
    assert bench.tested._estimates.foreign == 3


def test_a_model_that_jumps_is_taken_only_when_the_next_message_agrees(controller_bench: Bench) -> None:
    bench = controller_bench
    bench.loop_estimates()

    def inertia(scale: float) -> float:
        message = contract.parameter_estimates_message({j: tuple(scale * v for v in MODEL) for j in JOINTS})
        return bench.tested._estimates.models(serialize_message(message))["pan"].inertia

    assert inertia(1.0) == MODEL[0]
    assert inertia(3.9) == 3.9 * MODEL[0]  # within MAX_INERTIA_JUMP of the one in use
    assert inertia(1.0) == MODEL[0]
    assert math.isnan(inertia(10.0))  # held back: the one in use stays
    assert inertia(1.0) == MODEL[0]  # the next did not agree
    assert math.isnan(inertia(0.1))
    assert inertia(0.1) == 0.1 * MODEL[0]  # it did: a real jump (a respawned estimator's guesses, say)
    assert bench.tested._estimates.jumped == 2


def test_the_first_sample_of_a_new_publisher_of_state_estimates_is_refused(controller_bench: Bench) -> None:
    """As the parameter estimates above: the count is the middleware's when the sample is taken."""
    bench = controller_bench
    states = bench.peers["state_estimator"].create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
    bench.matched(states)
    bench.intrude_unspun(JointState, contract.STATE_ESTIMATE, lambda: bench.tested._input.publishers)
    assert bench.tested._input.admit(0, JOINTS) == frozenset()
    assert bench.tested._input.foreign == 1


def _states(k: int, position: float, current: float) -> JointState:
    return contract.joint_states_message(k * 1_000_000, {j: JointSample(position, current) for j in JOINTS})


def test_a_second_publisher_of_joint_states_is_refused_by_the_state_estimator_and_named(ros_context: Context) -> None:
    estimator = StateEstimatorNode(context=ros_context, cli_args=ARGS)  # real time: no wait for estimates
    bench = Bench(ros_context, estimator, ("gaze_sim",))
    bench.listen(contract.STATE_ESTIMATE)
    try:
        driver = bench.peers["gaze_sim"].create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        bench.matched(driver)
        driver.publish(contract.joint_states_message(0, {j: JointSample(0.0, 0.0) for j in JOINTS}))
        bench.answered(0)
        intruder = bench.intruder.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        bench.matched(intruder)
        spin_until(bench.executor, lambda: estimator._input.publishers == 2, what="the estimator matched twice")
        for k in range(1, 21):
            bench.pair(driver, _states(k, 0.0, 0.0), intruder, _states(k, 1.0, 5.0), lambda: estimator._input.foreign)
        named = "/head/intruder besides the loop's /head/gaze_sim"
        spin_until(bench.executor, lambda: any(named in m for m in bench.errors("head/state_estimator: input")),
                   what="an ERROR naming the intruder")
        assert estimator._input.foreign == 40
        jumps = [(k, e.position) for k, m in bench.out for e in contract.parse_state_estimate(m).values()
                 if abs(e.position) > 0.01]
        assert jumps == []  # no sample of the intruder's in the estimates
        bench.intruder.destroy_publisher(intruder)
        spin_until(bench.executor, lambda: estimator._input.publishers == 1, what="the intruder gone")
        driver.publish(_states(21, 0.0, 0.0))
        assert all(abs(e.position) < 0.01 for e in contract.parse_state_estimate(bench.answered(21)).values())
        reported = time.monotonic()  # the reports' throttle (0.2 s): the next one is logged
        spin_until(bench.executor, lambda: time.monotonic() > reported + 0.3, what="the reports' throttle period")
        driver.publish(_states(21, 0.0, 0.0))  # a repeat: a warning from the same reporter as the ERROR
        spin_until(bench.executor, lambda: estimator._input.counts["repeated"] == 1, what="the repeat refused")
        driver.publish(_states(22, 0.0, 0.0))
        bench.answered(22)  # the estimator lives on
    finally:
        bench.close()
