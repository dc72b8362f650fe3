"""The controller's gaze events and settled flag on the wire (glue around core.vision.gaze_events).

The controller owns one `GazeEventPublisher` and hands it every sample's targets, state estimates,
control outputs and models; it publishes /head/gaze_events (one DiagnosticArray per event, fields in
gaze_msgs_py.vision_contract) and /head/gaze_settled (latched Bool, on change). Driver faults come
from the driver's /diagnostics (an ERROR status of gaze_sim, once per onset, with its message as the
reason); controller faults (unusable inputs, a stale state estimate) from the controller.

In real time the events are worked out on a thread of their own, in the order they come: the
minimum time of a saccade_started takes 3-13 ms to compute, a dozen ticks of the loop, which must
not wait for it (the messages are the same). That thread runs below the loop's priority and off its
CPU (gaze_msgs_py.side_work), and the minimum times are computed in a worker process
forked from it: on a thread of the loop's process they took the loop's Python (the GIL) from it for
as long, and most of the loop's late commands in saccades were theirs. In lockstep they are worked
out in the loop, so that a run stays reproducible message for message.
"""

from __future__ import annotations

import math
import multiprocessing
import signal
from collections.abc import Callable, Mapping
from concurrent.futures import BrokenExecutor, ProcessPoolExecutor
from functools import partial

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
from gaze_msgs_py.runtime import signal_on_parent_death
from gaze_msgs_py.side_work import SideWork

DRIVER = "gaze_sim"


class GazeEventPublisher:
    """Detects and publishes the gaze events of the controller `node` (on a thread of their own with `background`)."""

    def __init__(self, node: Node, values: Mapping[str, Value], *, background: bool = False) -> None:
        self._node = node
        self._source = node.get_name()
        self._detector = GazeEventDetector(JOINTS, EventConfig(
            sample_time=float(values["sample_time"]), saccade_threshold=float(values["saccade_threshold"])))
        self._settled: bool | None = None
        # Read-only parameters (gaze_msgs_py.limits): read once.
        self._limits = {j: (float(values[f"{j}.lower_limit"]), float(values[f"{j}.upper_limit"])) for j in JOINTS}
        self._faulty: set[str] = set()  # joints (or "head") with a fault reported and not yet cleared
        self._driver_faults: dict[str, str] = {}
        # /diagnostics is global: only this head's driver counts.
        self._driver = contract.status_prefix(node.get_namespace(), DRIVER) + ": "
        self._events_pub = node.create_publisher(DiagnosticArray, contract.GAZE_EVENTS, contract.EVENTS_QOS)
        self._settled_pub = node.create_publisher(Bool, contract.GAZE_SETTLED, contract.LATCHED_QOS)
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics, contract.DIAGNOSTICS_QOS)
        self._bounds: ProcessPoolExecutor | None = None  # background only: the minimum times' worker process
        self._side = SideWork(node, "gaze events", background=background, prepare=self._start_bounds)
        self._do = self._side.do

    def _start_bounds(self) -> Callable[[], None]:
        """On the events thread, placed: the minimum times' worker process; returns its shutdown."""
        # Forked from this thread now, before the loop runs (the worker inherits the placement); it
        # dies with this thread, also when the process is killed.
        bounds = ProcessPoolExecutor(1, multiprocessing.get_context("fork"), signal_on_parent_death, (signal.SIGKILL,))
        try:
            bounds.submit(int).result()
            self._bounds = bounds
        except (BrokenExecutor, OSError) as error:
            self._node.get_logger().error(f"gaze events: no minimum-time worker, computed on this thread ({error})")
        return partial(bounds.shutdown, wait=True, cancel_futures=True)

    def close(self) -> None:
        """Work off the events queued so far (background only) and end the thread."""
        self._side.close()

    def sample(self, stamp_ns: int, targets: Mapping[str, GazeTarget], states: Mapping[str, JointEstimate],
               outputs: Mapping[str, ControlOutput], models: Mapping[str, AxisModel],
               values: Mapping[str, Value]) -> None:
        """The events of the controller's sample stamped `stamp_ns` (on the thread: of copies, the caller goes on)."""
        if not self._side.background:
            self._sample(stamp_ns, targets, states, outputs, models, values)
        else:
            self._do(partial(self._sample, stamp_ns, dict(targets), dict(states), dict(outputs), dict(models), values))

    def _sample(self, stamp_ns: int, targets: Mapping[str, GazeTarget], states: Mapping[str, JointEstimate],
                outputs: Mapping[str, ControlOutput], models: Mapping[str, AxisModel],
                values: Mapping[str, Value]) -> None:
        samples = {j: JointSample(targets[j].position, targets[j].rate, states[j].position, states[j].velocity,
                                  *self._limits[j]) for j in JOINTS}

        def bound(joint: str, start: float, goal: float) -> float:
            try:
                return self._minimum_time(models[joint], float(values[f"{joint}.torque_constant"]),
                                          float(values[f"{joint}.max_current"]), start, goal)
            except (GazeError, ValueError, KeyError):
                return math.nan  # no usable model yet: the event still goes out

        for event in self._detector.step(stamp_ns, samples, bound):
            self._publish(event)
        for joint, output in outputs.items():
            if output.fallback or joint in self._faulty:  # else nothing to report or clear
                self._controller_fault(stamp_ns, joint, output.fallback,
                                       "controller inputs unusable (state estimate or model): 0 A")
        settled = self._detector.settled
        if settled != self._settled:
            self._settled = settled
            self._settled_pub.publish(Bool(data=settled))

    def _minimum_time(self, model: AxisModel, torque_constant: float, max_current: float, start: float,
                      goal: float) -> float:
        """core.analysis.minimum_time, in the worker process where there is one (the same numbers)."""
        if self._bounds is not None:
            try:
                return self._bounds.submit(minimum_time, model, torque_constant, max_current, start, goal).result()
            except BrokenExecutor as error:  # the worker died: on this thread from now on
                self._node.get_logger().error(f"gaze events: the minimum-time worker is gone ({error})")
                self._bounds = None
        return minimum_time(model, torque_constant, max_current, start, goal)

    def target(self, kind: str, stamp_ns: int, reason: str) -> None:
        """A target_clamped or target_refused event."""
        self._do(partial(self._publish, GazeEvent(kind, stamp_ns, "", reason, {"reason": reason})))

    def stale(self, stamp_ns: int, reason: str) -> None:
        """The controller has no fresh state estimate: a fault of the head."""
        self._do(partial(self._controller_fault, stamp_ns, "", True, reason))

    def _controller_fault(self, stamp_ns: int, joint: str, faulty: bool, reason: str) -> None:
        key = joint or vision_contract.HEAD
        if faulty and key not in self._faulty:
            self._faulty.add(key)
            self._publish(GazeEvent(gaze_events.FAULT, stamp_ns, joint, reason, {"reason": reason}))
        elif not faulty:
            self._faulty.discard(key)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self._do(partial(self._driver_statuses, msg))

    def _driver_statuses(self, msg: DiagnosticArray) -> None:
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
