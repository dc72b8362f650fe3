"""What the estimator and controller nodes do alike with an incoming loop message.

A refused message is logged as a warning (the same text in every node) and then either dropped
(a joint_states sample: nothing was measured) or, for parameter estimates, replaced by NaN models:
the pairing of estimates with samples is by order (gaze_msgs_py.lockstep), so a refused message
must still be counted, and the cores refuse a NaN model and keep their last usable one.
A loop sample goes through a LoopInput: only each joint's next sample is taken (resynchronisation).
Its subscription is raw: the node decodes the serialized JointState itself (gaze_msgs_py.cdr, a
sixth of rclpy's conversion to a message object).

Each loop input has one publisher in the suite (LOOP_PUBLISHERS, in the node's namespace); a
stand-in or a replay alone takes its place. While another publisher is matched besides it, every
message of the topic is refused and counted ("foreign"), and an ERROR names the nodes the graph
shows: rclpy 7.1.6's message info carries no publisher gid (source_timestamp, received_timestamp
and the two sequence numbers only), so no message says whose it is. The graph is read only while a
message is refused, at most every report period.

Which count decides: the matched events keep one for free, but late. Fast DDS matches a writer on
its discovery thread and delivers the writer's transient-local history at once, and the executor
runs a ready subscription before a ready event: the first message of a new publisher is taken
while the event's count still says 1 (make faults, "parameter_estimates plausible": 4 of 6 runs).
For a loop sample that is one sample, which the stamp gate and the filter's outlier gate bound,
and the next are refused. A parameter estimates message is a model the cores keep until the next
usable one, so it is judged by the subscription's matched count as the middleware has it when the
message is taken (get_publisher_count, 2.7 us; one message in estimates_period samples).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.core.model import AxisModel
from gaze_msgs_py import cdr, contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import InvalidMessage
from gaze_msgs_py.runtime import clock_ns

# The suite's node that publishes each loop input (in the subscriber's namespace).
LOOP_PUBLISHERS = {contract.JOINT_STATES: "gaze_sim", contract.STATE_ESTIMATE: "state_estimator",
                   contract.PARAMETER_ESTIMATES: "parameter_estimator"}
Report = Callable[[bytes, str], None]  # a diagnostic: level (DiagnosticStatus.WARN, ERROR), text


def joint_states_of(data: bytes) -> tuple[cdr.JointStateFields, Mapping[str, contract.JointSample]]:
    """The fields and joints of a serialized joint_states message; InvalidMessage if it breaks the contract.

    Those of the last message are kept: in one process every reader of joint_states gets the same
    sample's bytes, and they are decoded and parsed once. So the joints are a read-only mapping.
    """
    last = _last_joint_states.entry  # one read and one write of it (another thread may parse too)
    if last is not None and data == last[0]:
        return last[1], last[2]
    fields = cdr.decode_joint_state(data, contract.JOINT_STATES)
    samples = contract.parse_joint_states(fields)
    _last_joint_states.entry = data, fields, samples
    return fields, samples


class _LastJointStates:
    """The joint_states message parsed last: its bytes, fields and joints (joint_states_of)."""

    __slots__ = ("entry",)

    def __init__(self) -> None:
        self.entry: tuple[bytes, cdr.JointStateFields, Mapping[str, contract.JointSample]] | None = None


_last_joint_states = _LastJointStates()


def _nan_models() -> dict[str, AxisModel]:
    return {joint: AxisModel.from_sequence((math.nan,) * len(contract.PARAMETERS)) for joint in JOINTS}


def parse_estimates_or_nan(data: bytes, logger: RcutilsLogger) -> dict[str, AxisModel]:
    """The model of each joint from a serialized parameter_estimates message; NaN models (logged) if it is refused."""
    try:
        estimates = contract.parse_parameter_estimates_cdr(data)
    except InvalidMessage as error:
        logger.warning(f"parameter estimates refused: {error}")
        return _nan_models()
    return {joint: AxisModel.from_sequence(values) for joint, values in estimates.items()}


class Publishers:
    """Who publishes one of a node's loop inputs: its matched count, and by the graph, the nodes besides the loop's."""

    def __init__(self, node: Node, topic: str) -> None:
        self._node = node
        self.topic = node.resolve_topic_name(topic)  # in the node's namespace, remaps included
        self.expected = _full_name(node.get_namespace(), LOOP_PUBLISHERS[topic])
        # Kept by the subscription's matched events, for free but late (the module's docstring).
        self.count = 0
        self.refused = 0  # messages refused while a node besides the loop's published the topic too (shared)

    def callbacks(self) -> SubscriptionEventCallbacks:
        """The event callbacks of the topic's subscription that keep `count`."""
        return SubscriptionEventCallbacks(matched=self._matched)

    def _matched(self, info: QoSSubscriptionMatchedInfo) -> None:
        self.count = info.current_count

    def shared(self, count: int, refusals: Refusals, subject: str, unknown: str = "unknown whose it is") -> bool:
        """Whether `count` publishers matched mean that a message must be refused (no message says whose it is).

        Then it is counted (`refused`) and an ERROR naming them is reported through `refusals`:
        "<subject>: N publishers on the topic, ...".
        """
        if count <= 1:
            return False
        self.refused += 1
        refusals.report(lambda: f"{subject}: {count} publishers on the topic, {self.who()}: {unknown}",
                        DiagnosticStatus.ERROR)
        return True

    def who(self) -> str:
        """The publishers the graph shows, named (a graph query: not per message)."""
        names = [_full_name(info.node_namespace, info.node_name)
                 for info in self._node.get_publishers_info_by_topic(self.topic)]
        others = [name for name in names if name != self.expected]
        if not names:
            return "not in the graph yet"
        if len(others) < len(names):
            return f"{', '.join(others) or 'another ' + self.expected} besides the loop's {self.expected}"
        return f"{', '.join(names)}, none of them the loop's {self.expected}"


def _full_name(namespace: str, name: str) -> str:
    return f"{namespace.rstrip('/')}/{name}"


class Refusals:
    """The reports of a node's refusals on one input, with `counts()` so far, at most every `period` s of wall time.

    A flood of bad messages cannot flood the log and /diagnostics as well.
    """

    def __init__(self, node: Node, topic: str, report: Report, counts: Callable[[], dict[str, int]],
                 period: float = 0.2) -> None:
        self._node = node
        self._topic = node.resolve_topic_name(topic)
        self._report = report
        self._counts = counts
        self._period = period
        self._last = -math.inf

    def report(self, why: Callable[[], str], level: bytes = DiagnosticStatus.WARN) -> None:
        """Report a refusal already counted: `why()` is built only when reported (throttled)."""
        now = time.monotonic()
        if now - self._last < self._period:
            return
        self._last = now
        counts = ", ".join(f"{reason} {count}" for reason, count in self._counts().items() if count)
        text = f"{self._topic}: refused {why()}" + (f" (so far: {counts})" if counts else "")
        # One call per severity: rclpy refuses a call site that logs at two.
        if level == DiagnosticStatus.ERROR:
            self._node.get_logger().error(text)
        else:
            self._node.get_logger().warning(text)
        self._report(level, text)


class EstimatesInput:
    """A node's intake of /head/parameter_estimates: NaN models for a refused message (pairing by order).

    While a publisher besides the loop's is matched, each message is refused (counted, an ERROR
    naming the others): the cores keep their last usable model meanwhile.
    """

    def __init__(self, node: Node, report: Report) -> None:
        self._node = node
        self.publishers = Publishers(node, contract.PARAMETER_ESTIMATES)
        self._refusals = Refusals(node, contract.PARAMETER_ESTIMATES, report, lambda: {"foreign": self.foreign})
        self._subscription: Subscription | None = None

    def subscribe(self, callback: Callable[[bytes], None]) -> Subscription:
        """The node's raw subscription to the topic (loop QoS), counting the publishers it is matched with.

        The callback gets the serialized message: its `models`.
        """
        self._subscription = self._node.create_subscription(
            Float64MultiArray, contract.PARAMETER_ESTIMATES, callback, contract.LOOP_QOS, raw=True,
            event_callbacks=self.publishers.callbacks())
        return self._subscription

    def matched(self) -> int:
        """The publishers matched as the middleware counts them now (not the events' late count)."""
        return self._subscription.get_publisher_count() if self._subscription is not None else 0

    @property
    def foreign(self) -> int:
        """Messages refused because a node besides the loop's publishes the topic."""
        return self.publishers.refused

    def models(self, data: bytes) -> dict[str, AxisModel]:
        """The model of each joint from a serialized message; NaN models if it is refused."""
        if self.publishers.shared(self.matched(), self._refusals, "parameter estimates", "unknown whose they are"):
            return _nan_models()
        return parse_estimates_or_nan(data, self._node.get_logger())


class LoopInput:
    """A node's intake of one loop topic: its subscription, the StampGate, and its refusals logged and reported.

    A refused message is dropped and counted (`counts`, by reason); a warning (an ERROR for a
    publisher besides the loop's) with the counts is logged and reported at most every
    `report_period` seconds of wall time (Refusals).
    """

    def __init__(self, node: Node, topic: str, sample_ns: int, report: Report, report_period: float = 0.2) -> None:
        self._node = node
        self._name = topic  # as the node subscribes it
        self._sample_ns = sample_ns
        self._refusals = Refusals(node, topic, report, lambda: self.counts, report_period)
        self._publishers = Publishers(node, topic)
        self.gate = contract.StampGate(max(1, round(contract.MAX_STAMP_LEAD * 1e9 / sample_ns)))
        self.invalid = 0  # messages refused before the gate: malformed, NaN, unknown joints

    @property
    def publishers(self) -> int:
        """The publishers matched on the topic."""
        return self._publishers.count

    def subscribe(self, callback: Callable[[bytes], None]) -> Subscription:
        """The node's raw subscription to the topic (JointState, loop QoS), counting the publishers it is matched with.

        The callback gets the serialized message: `decode` it.
        """
        return self._node.create_subscription(JointState, self._name, callback, contract.LOOP_QOS, raw=True,
                                              event_callbacks=self._publishers.callbacks())

    @property
    def foreign(self) -> int:
        """Messages refused because a node besides the loop's publishes the topic."""
        return self._publishers.refused

    @property
    def counts(self) -> dict[str, int]:
        """Refused messages so far, by reason."""
        return {"invalid": self.invalid, "foreign": self.foreign, **self.gate.refused}

    def clock_index(self) -> int | None:
        """The node's clock as a sample index; None before it runs (no /clock received yet)."""
        now = clock_ns(self._node)
        return now // self._sample_ns if now > 0 else None

    def admit(self, index: int, joints: Sequence[str]) -> frozenset[str]:
        """The joints of sample `index` to take; empty (counted, reported) if the message is refused.

        While more than one publisher is matched on the topic, every message is refused (the
        module's docstring: no message says whose it is), with an ERROR naming the others.
        """
        count = self._publishers.count
        if count > 1 and self._publishers.shared(count, self._refusals, f"sample {index}"):  # text: rarely
            return frozenset()
        verdict = self.gate.admit(index, joints, self.clock_index())
        if verdict.refused:
            self.refused(f"sample {index} {verdict.refused}")
        return verdict.joints

    def parse_joint_states(self, msg: bytes) -> tuple[int, Mapping[str, contract.JointSample]] | None:
        """The sample index and joints of a serialized joint_states message; None (counted, reported) if malformed."""
        try:
            fields, samples = joint_states_of(msg)
        except InvalidMessage as error:
            self.invalid_message(error)
            return None
        return contract.sample_index(fields.stamp_ns, self._sample_ns), samples

    def invalid_message(self, error: Exception) -> None:
        """Count and report a message that breaks the contract."""
        self.invalid += 1
        self.refused(str(error))

    def refused(self, why: str) -> None:
        """Report a refused message, with the counts so far (throttled)."""
        self._refusals.report(lambda: why)
