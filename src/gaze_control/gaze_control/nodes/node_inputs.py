"""What the estimator and controller nodes do alike with an incoming loop message.

A refused message is logged as a warning (the same text in every node) and then either dropped
(a joint_states sample: nothing was measured) or, for parameter estimates, replaced by NaN models:
the pairing of estimates with samples is by order (gaze_msgs_py.lockstep), so a refused message
must still be counted, and the cores refuse a NaN model and keep their last usable one.
A loop sample goes through a LoopInput: only each joint's next sample is taken (resynchronisation).
Its subscription is raw: the node decodes the serialized JointState itself (gaze_msgs_py.cdr, a
sixth of rclpy's conversion to a message object).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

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


def parse_estimates_or_nan(msg: Float64MultiArray, logger: RcutilsLogger) -> dict[str, AxisModel]:
    """The model of each joint from a parameter_estimates message; NaN models (logged) if it is refused."""
    try:
        estimates = contract.parse_parameter_estimates(msg)
    except InvalidMessage as error:
        logger.warning(f"parameter estimates refused: {error}")
        estimates = {joint: (math.nan,) * len(contract.PARAMETERS) for joint in JOINTS}
    return {joint: AxisModel.from_sequence(values) for joint, values in estimates.items()}


class LoopInput:
    """A node's intake of one loop topic: its subscription, the StampGate, and its refusals logged and reported.

    A refused message is dropped and counted (`counts`, by reason); a warning with the counts is
    logged and reported at most every `report_period` seconds of wall time, so a flood of bad
    messages cannot flood the log and /diagnostics as well.
    """

    def __init__(self, node: Node, topic: str, sample_ns: int, report: Callable[[str], None],
                 report_period: float = 0.2) -> None:
        self._node = node
        self._name = topic  # as the node subscribes it
        self._topic = node.resolve_topic_name(topic)  # in the node's namespace, remaps included
        self._sample_ns = sample_ns
        self._report = report
        self._report_period = report_period
        self._last_report = -math.inf
        self.gate = contract.StampGate(max(1, round(contract.MAX_STAMP_LEAD * 1e9 / sample_ns)))
        self.invalid = 0  # messages refused before the gate: malformed, NaN, unknown joints
        self.foreign = 0  # messages refused because more than one node publishes the topic
        # Kept by the subscription's matched events (a graph query per message cost 6 us, three a tick):
        # a publisher is matched before any of its messages is delivered, so none slips through.
        self.publishers = 0

    def subscribe(self, callback: Callable[[bytes], None]) -> Subscription:
        """The node's raw subscription to the topic (JointState, loop QoS), counting the publishers it is matched with.

        The callback gets the serialized message: `decode` it.
        """
        return self._node.create_subscription(JointState, self._name, callback, contract.LOOP_QOS, raw=True,
                                              event_callbacks=SubscriptionEventCallbacks(matched=self._matched))

    def _matched(self, info: QoSSubscriptionMatchedInfo) -> None:
        self.publishers = info.current_count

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

        While more than one publisher is matched on the topic, every message is refused: without
        message info (the events executor) nobody can tell the loop's from another head's or a replay's.
        """
        publishers = self.publishers
        if publishers > 1:
            self.foreign += 1
            self.refused(f"sample {index}: {publishers} publishers on the topic, unknown which is the loop's")
            return frozenset()
        verdict = self.gate.admit(index, joints, self.clock_index())
        if verdict.refused:
            self.refused(f"sample {index} {verdict.refused}")
        return verdict.joints

    def parse_joint_states(self, msg: bytes) -> tuple[int, dict[str, contract.JointSample]] | None:
        """The sample index and joints of a serialized joint_states message; None (counted, reported) if malformed."""
        try:
            fields = cdr.decode_joint_state(msg, contract.JOINT_STATES)
            samples = contract.parse_joint_states(fields)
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
        now = time.monotonic()
        if now - self._last_report < self._report_period:
            return
        self._last_report = now
        counts = ", ".join(f"{reason} {count}" for reason, count in self.counts.items() if count)
        text = f"{self._topic}: refused {why}" + (f" (so far: {counts})" if counts else "")
        self._node.get_logger().warning(text)
        self._report(text)
