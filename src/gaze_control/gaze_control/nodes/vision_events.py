"""The controller's gaze events and settled flag on the wire (glue around core.vision.gaze_events).

The controller owns one `GazeEventPublisher` and hands it every sample's targets, state estimates,
control outputs and models; it publishes /head/gaze_events (one DiagnosticArray per event, fields in
gaze_msgs_py.vision_contract) and /head/gaze_settled (latched Bool, on change). Driver faults come
from the driver's /diagnostics (an ERROR status of gaze_sim, once per onset, with its message as the
reason); controller faults (unusable inputs, a stale state estimate) from the controller.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from std_msgs.msg import Bool

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.core.control.hybrid import ControlOutput
from gaze_control.core.model import AxisModel
from gaze_control.core.vision import gaze_events
from gaze_control.core.vision.gaze_events import EventConfig, GazeEvent, GazeEventDetector, JointSample
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import JOINTS, GazeTarget, JointEstimate
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.parameters import Value

DRIVER = "gaze_sim"


class GazeEventPublisher:
    """Detects and publishes the gaze events of the controller `node`."""

    def __init__(self, node: Node, values: Mapping[str, Value]) -> None:
        self._node = node
        self._source = node.get_name()
        self._detector = GazeEventDetector(JOINTS, EventConfig(
            sample_time=float(values["sample_time"]), saccade_threshold=float(values["saccade_threshold"])))
        self._settled: bool | None = None
        self._faulty: set[str] = set()  # joints (or "head") with a fault reported and not yet cleared
        self._driver_faults: dict[str, str] = {}
        # /diagnostics is global: only this head's driver counts.
        self._driver = contract.status_prefix(node.get_namespace(), DRIVER) + ": "
        self._events_pub = node.create_publisher(DiagnosticArray, contract.GAZE_EVENTS, contract.EVENTS_QOS)
        self._settled_pub = node.create_publisher(Bool, contract.GAZE_SETTLED, contract.LATCHED_QOS)
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics, contract.DIAGNOSTICS_QOS)

    def sample(self, stamp_ns: int, targets: Mapping[str, GazeTarget], states: Mapping[str, JointEstimate],
               outputs: Mapping[str, ControlOutput], models: Mapping[str, AxisModel],
               values: Mapping[str, Value]) -> None:
        """The events of the controller's sample stamped `stamp_ns`."""
        samples = {j: JointSample(targets[j].position, targets[j].rate, states[j].position, states[j].velocity,
                                  float(values[f"{j}.lower_limit"]), float(values[f"{j}.upper_limit"]))
                   for j in JOINTS}

        def bound(joint: str, start: float, goal: float) -> float:
            try:
                return minimum_time(models[joint], float(values[f"{joint}.torque_constant"]),
                                    float(values[f"{joint}.max_current"]), start, goal)
            except (GazeError, ValueError, KeyError):
                return math.nan  # no usable model yet: the event still goes out

        for event in self._detector.step(stamp_ns, samples, bound):
            self._publish(event)
        for joint, output in outputs.items():
            self._controller_fault(stamp_ns, joint, output.fallback,
                                   "controller inputs unusable (state estimate or model): 0 A")
        settled = self._detector.settled
        if settled != self._settled:
            self._settled = settled
            self._settled_pub.publish(Bool(data=settled))

    def target(self, kind: str, stamp_ns: int, reason: str) -> None:
        """A target_clamped or target_refused event."""
        self._publish(GazeEvent(kind, stamp_ns, "", reason, {"reason": reason}))

    def stale(self, stamp_ns: int, reason: str) -> None:
        """The controller has no fresh state estimate: a fault of the head."""
        self._controller_fault(stamp_ns, "", True, reason)

    def _controller_fault(self, stamp_ns: int, joint: str, faulty: bool, reason: str) -> None:
        key = joint or vision_contract.HEAD
        if faulty and key not in self._faulty:
            self._faulty.add(key)
            self._publish(GazeEvent(gaze_events.FAULT, stamp_ns, joint, reason, {"reason": reason}))
        elif not faulty:
            self._faulty.discard(key)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if not status.name.startswith(self._driver):
                continue
            if status.level == DiagnosticStatus.ERROR and self._driver_faults.get(status.name) != status.message:
                self._driver_faults[status.name] = status.message
                joint = status.name.rpartition(": ")[2] if status.name.rpartition(": ")[2] in JOINTS else ""
                reason = f"driver: {status.message}"
                self._publish(GazeEvent(gaze_events.FAULT, contract.stamp_to_ns(msg.header.stamp), joint, reason,
                                        {"reason": reason}))
            elif status.level != DiagnosticStatus.ERROR:
                self._driver_faults.pop(status.name, None)

    def _publish(self, event: GazeEvent) -> None:
        self._events_pub.publish(vision_contract.gaze_event_message(
            event.kind, event.stamp_ns, event.joint, event.message, event.values, self._source))
