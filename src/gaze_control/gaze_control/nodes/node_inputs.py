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

Who is matched is asked of the middleware per message (gaze_msgs_py.runtime.matched_publishers):
the subscription's matched events come late, after the first message of a new publisher.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.core.model import AxisModel
from gaze_msgs_py import cdr, contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import InvalidMessage
from gaze_msgs_py.runtime import clock_ns, matched_publishers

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
        self.count: Callable[[], int] = lambda: 0  # the publishers matched now (watch)
        self.refused = 0  # messages refused while a node besides the loop's published the topic too (shared)

    def watch(self, subscription: Subscription) -> Subscription:
        """Count the publishers matched with the topic's `subscription`."""
        self.count = matched_publishers(subscription)
        return subscription

    def shared(self, refusals: Refusals, subject: str, unknown: str = "unknown whose it is") -> bool:
        """Whether more than one publisher is matched, so that a message must be refused (no message says whose it is).

        Then it is counted (`refused`) and an ERROR naming them is reported through `refusals`:
        "<subject>: N publishers on the topic, ...".
        """
        count = self.count()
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


# A message whose inertia is this many times (or a this-th of) the one in use waits for the next to
# agree. The RLS's own steps are smaller: 15 % in 10 ms after a covariance reset, 2.5x at most in
# one message from a parameter estimator respawned (from its initial guesses) after a camera swap.
MAX_INERTIA_JUMP = 4.0


class EstimatesInput:
    """A node's intake of /head/parameter_estimates: NaN models for a refused message (pairing by order).

    While a publisher besides the loop's is matched, each message is refused (counted, an ERROR
    naming the others), and the model before the one taken last is used meanwhile: the last may be
    the newcomer's first, delivered as it matched, before even the middleware's count said so
    (make faults, "parameter_estimates plausible": 1 of about 30 runs with that count, 20.9 deg).
    Nor is a model used that jumps by MAX_INERTIA_JUMP from the one in use, until the next message
    jumps as well: until the count says so, such a newcomer's model drove the head at 10 A.
    Losing one of the loop's own estimates costs nothing: they move slowly.
    """

    def __init__(self, node: Node, report: Report) -> None:
        self._node = node
        self.publishers = Publishers(node, contract.PARAMETER_ESTIMATES)
        self._refusals = Refusals(node, contract.PARAMETER_ESTIMATES, report,
                                  lambda: {"foreign": self.foreign, "jumped": self.jumped})
        self._taken: deque[dict[str, AxisModel]] = deque(maxlen=2)  # the last two usable messages' models
        self._jumped_last = False  # the last message jumped from the model in use
        self.jumped = 0  # messages held back for a jump

    def subscribe(self, callback: Callable[[bytes], None]) -> Subscription:
        """The node's raw subscription to the topic (loop QoS), counting the publishers it is matched with.

        The callback gets the serialized message: its `models`.
        """
        return self.publishers.watch(self._node.create_subscription(
            Float64MultiArray, contract.PARAMETER_ESTIMATES, callback, contract.LOOP_QOS, raw=True))

    @property
    def foreign(self) -> int:
        """Messages refused because a node besides the loop's publishes the topic."""
        return self.publishers.refused

    def models(self, data: bytes) -> dict[str, AxisModel]:
        """The model of each joint from a serialized message; NaN models if it is refused.

        Refused because the topic is shared: the models before the last taken (NaN without them).
        """
        if self.publishers.shared(self._refusals, "parameter estimates", "unknown whose they are"):
            return self._taken[0] if len(self._taken) == 2 else _nan_models()
        models = parse_estimates_or_nan(data, self._node.get_logger())
        if any(math.isnan(model.inertia) for model in models.values()):
            return models
        jump = self._jump(models)
        if jump and not self._jumped_last:
            self._jumped_last = True
            self.jumped += 1
            self._refusals.report(lambda: f"parameter estimates: {jump}: taken if the next message agrees")
            return _nan_models()
        self._jumped_last = False
        self._taken.append(models)
        return models

    def _jump(self, models: Mapping[str, AxisModel]) -> str:
        """What jumps by MAX_INERTIA_JUMP from the model in use ("" if nothing)."""
        if not self._taken:
            return ""
        used = self._taken[-1]
        return ", ".join(f"{joint}.inertia {model.inertia:.4g} against {used[joint].inertia:.4g} kg m^2 in use"
                         for joint, model in models.items() if joint in used
                         and not 1.0 / MAX_INERTIA_JUMP <= model.inertia / used[joint].inertia <= MAX_INERTIA_JUMP)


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
        return self._publishers.count()

    def subscribe(self, callback: Callable[[bytes], None]) -> Subscription:
        """The node's raw subscription to the topic (JointState, loop QoS), counting the publishers it is matched with.

        The callback gets the serialized message: `decode` it.
        """
        return self._publishers.watch(
            self._node.create_subscription(JointState, self._name, callback, contract.LOOP_QOS, raw=True))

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
        if self._publishers.shared(self._refusals, f"sample {index}"):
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
