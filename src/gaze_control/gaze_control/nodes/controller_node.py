"""Node `gaze_controller`: hybrid adaptive control of both joints, section V.

Subscribes /head/gaze_target (position plus rate, any subset of joints), /head/state_estimate and
/head/parameter_estimates; for every state estimate (sample k) it publishes /head/current_command
stamped t_k, /head/controller_mode, and diagnostics (mode, s, alpha, estimates in use). The model
of sample k is the parameter-estimate message k // P (gaze_msgs_py.lockstep); with `lockstep`
it waits for it. A state estimate older than `state_timeout` (by the node's clock, sim time under
the simulator) gives 0 A; so does a stop. Targets beyond the joint limits (position, rate: the
head's, shared under `/**`) are clamped, with a warning; bad targets are refused and the last
valid one kept. A state estimate may carry any subset of the joints: each joint is controlled
from its own estimates. Only each joint's next sample is taken (StampGate): repeated, late and
future stamps are refused, counted and reported, and the loop goes on with the next good one.
(/head/gaze_events, /head/gaze_settled) come from nodes.vision_events (gaze events and settled flag).
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Mapping
from typing import Unpack

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Int8MultiArray

from gaze_control.core.control.hybrid import ActiveLaw, ControlOutput, HybridController, Target
from gaze_control.core.model import AxisModel
from gaze_control.nodes.controller_schema import NODE_NAME, SCHEMA, check, hybrid_config
from gaze_control.nodes.estimator_schema import initial_model
from gaze_control.nodes.node_inputs import EstimatesInput, LoopInput
from gaze_control.nodes.vision_events import GazeEventPublisher
from gaze_msgs_py import cdr, contract
from gaze_msgs_py.contract import JOINTS, GazeTarget, TargetBook
from gaze_msgs_py.errors import InvalidMessage
from gaze_msgs_py.lockstep import EstimatesPairing
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.parameters import Value, declare_schema
from gaze_msgs_py.runtime import clock_ns, raw_publish, run_nodes
from gaze_msgs_py.side_work import DiagnosticsOut, Status

Models = dict[str, AxisModel]


class GazeController(Node):
    """The `gaze_controller` node: the hybrid controller of each joint, run on every state estimate."""

    def __init__(self, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(NODE_NAME, **in_head_namespace(kwargs))
        self._values = declare_schema(self, SCHEMA, self._apply, check)
        self._sample_ns = round(float(self._values["sample_time"]) * 1e9)
        self._controllers = {joint: HybridController(hybrid_config(self._values, joint)) for joint in JOINTS}
        self._read_values()
        delay = int(self._values["actuation_delay"])
        self._in_flight = {joint: deque([0.0] * delay, maxlen=delay) for joint in JOINTS}
        self._pairing: EstimatesPairing[Models] = EstimatesPairing(
            int(self._values["estimates_period"]), lockstep=bool(self._values["lockstep"]))
        self._targets: TargetBook | None = None  # from the first state estimate: hold where the head is
        # Before the first state: kept and applied in order, as many as the book itself takes (the oldest go).
        self._early_targets: deque[cdr.JointStateFields] = deque(maxlen=contract.MAX_PENDING_TARGETS)
        self._pending: deque[tuple[int, Mapping[str, contract.JointEstimate]]] = deque()  # (sample index, states)
        self._input = LoopInput(self, contract.STATE_ESTIMATE, self._sample_ns, self._report_event)
        self._estimates = EstimatesInput(self, self._report_event)
        self._last: dict[str, ControlOutput] = {}
        self._models: Models = {}
        self._stopped = False

        writer_qos = contract.loop_writer_qos(bool(self._values["lockstep"]))
        self._command_pub = self.create_publisher(JointState, contract.CURRENT_COMMAND, writer_qos)
        self._mode_pub = self.create_publisher(Int8MultiArray, contract.CONTROLLER_MODE, writer_qos)
        self._publish_command, self._publish_mode = raw_publish(self._command_pub), raw_publish(self._mode_pub)
        self._mode_msgs: dict[tuple[ActiveLaw, ...], bytes] = {}  # one per combination of modes, serialized once
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
        self._diagnostics = DiagnosticsOut(self._diag_pub, spread=not bool(self._values["lockstep"]))
        self._status_names = {item: contract.status_name(self, item) for item in (*JOINTS, "event")}
        # Raw as the loop's topics: a target flood (10 kHz) is paid for on the loop's thread.
        self.create_subscription(JointState, contract.GAZE_TARGET, self._on_target, contract.TARGET_QOS, raw=True)
        self._estimates.subscribe(self._on_estimates)
        self._input.subscribe(self._on_state)
        self.create_timer(float(self._values["state_timeout"]), self._check_state_age)
        # /head/gaze_events, /head/gaze_settled; in real time off the loop's thread
        self._events = GazeEventPublisher(self, self._values, background=not bool(self._values["lockstep"]))

    # --- parameters -----------------------------------------------------------------------------

    def _limits(self) -> dict[str, tuple[float, float]]:
        return {j: (float(self._values[f"{j}.lower_limit"]), float(self._values[f"{j}.upper_limit"])) for j in JOINTS}

    def _read_values(self) -> None:
        """What each sample needs of the parameters, read once, not per sample."""
        values = self._values
        self._drives = {j: (float(values[f"{j}.torque_constant"]), float(values[f"{j}.max_current"])) for j in JOINTS}
        self._state_timeout_ns = float(values["state_timeout"]) * 1e9
        self._diagnostics_every = contract.samples_per(float(values["diagnostics_period"]), self._sample_ns)

    def _apply(self, values: Mapping[str, Value], changed: set[str]) -> None:
        self._values = dict(values)  # the limits are read-only: the TargetBook keeps its own
        self._read_values()
        if any("." not in name for name in changed):  # tuning or control_mode: new laws from the next sample
            self._controllers = {joint: HybridController(hybrid_config(values, joint)) for joint in JOINTS}
            self.get_logger().info(f"control laws rebuilt: control_mode {values['control_mode']}")

    # --- inputs ---------------------------------------------------------------------------------

    def _on_target(self, data: bytes) -> None:
        try:
            msg = cdr.decode_joint_state(data, contract.GAZE_TARGET)
        except InvalidMessage as error:
            self._refuse_target(error)
            return
        self._take_target(msg)

    def _take_target(self, msg: cdr.JointStateFields) -> None:
        if self._targets is None:
            self._early_targets.append(msg)
            return
        try:
            warnings = self._targets.update(msg)
        except InvalidMessage as error:
            self._refuse_target(error)
            return
        for warning in warnings:
            self.get_logger().warning(warning)
            self._report_event(DiagnosticStatus.WARN, warning)
            self._events.target("target_clamped", (self._input.gate.newest or 0) * self._sample_ns, warning)

    def _refuse_target(self, error: InvalidMessage) -> None:
        self.get_logger().warning(f"gaze target refused, keeping the last valid one: {error}")
        self._report_event(DiagnosticStatus.WARN, f"gaze target refused: {error}")
        self._events.target("target_refused", (self._input.gate.newest or 0) * self._sample_ns, str(error))

    def _on_estimates(self, msg: bytes) -> None:
        # A refused message counts all the same (pairing by order); the core falls back on its last usable model.
        self._pairing.add(self._estimates.models(msg))
        self._drain()

    def _on_state(self, msg: bytes) -> None:
        try:
            fields = cdr.decode_joint_state(msg, contract.STATE_ESTIMATE)
            states = contract.parse_state_estimate(fields)
        except InvalidMessage as error:
            self._input.invalid_message(error)
            return
        index = contract.sample_index(fields.stamp_ns, self._sample_ns)
        taken = self._input.admit(index, tuple(states))
        if not taken:
            return
        if len(taken) < len(states):
            states = {joint: state for joint, state in states.items() if joint in taken}
        if self._targets is None:
            self._start_targets(states)
        assert self._targets is not None
        if len(self._targets.held) < len(JOINTS):  # a joint's first estimate: hold it there
            for joint in states.keys() - self._targets.held:
                self._targets.hold(joint, GazeTarget(states[joint].position))
        self._pending.append((index, states))
        self._drain()

    def _start_targets(self, states: Mapping[str, contract.JointEstimate]) -> None:
        max_rates = {j: float(self._values[f"{j}.max_rate"]) for j in JOINTS}
        self._targets = TargetBook(self._limits(), {j: GazeTarget(s.position) for j, s in states.items()},
                                   clamp=True, max_rates=max_rates)
        early, self._early_targets = self._early_targets, deque(maxlen=contract.MAX_PENDING_TARGETS)
        for msg in early:
            self._take_target(msg)

    # --- the sample -----------------------------------------------------------------------------

    def _drain(self) -> None:
        while self._pending and not self._stopped:
            index, states = self._pending[0]
            models = self._pairing.for_sample(index)
            if models is None and self._pairing.lockstep:
                return  # lockstep: wait for this sample's estimates
            self._pending.popleft()
            self._models = models or {joint: initial_model(self._values, joint) for joint in JOINTS}
            self._control(index, states)

    def _control(self, index: int, states: Mapping[str, contract.JointEstimate]) -> None:
        assert self._targets is not None
        stamp = index * self._sample_ns
        targets = self._targets.at(stamp)
        age = clock_ns(self) - stamp
        stale = age > self._state_timeout_ns
        currents: dict[str, float] = {}
        last, flagged = self._last, False
        for joint, state in states.items():
            target = targets[joint]
            torque_constant, max_current = self._drives[joint]
            in_flight = self._in_flight[joint]
            last[joint] = output = self._controllers[joint].step(
                Target(target.position, target.rate, self._targets.age_ns(joint, stamp) * 1e-9),
                state, self._models[joint],
                torque_constant=torque_constant,
                max_current=max_current,
                previous_commands=tuple(in_flight),
            )
            currents[joint] = current = 0.0 if stale else output.current
            in_flight.append(current)
            flagged = flagged or output.fallback or output.stale_model
        self._publish_command(contract.current_command_cdr(stamp, currents))
        self._diagnostics.step()
        if len(last) == len(JOINTS):  # the mode message carries every joint
            self._publish_mode(self._mode_message(tuple([last[j].mode for j in JOINTS])))
        if len(states) == len(JOINTS):  # gaze events judge whole samples (the joints are JOINTS, each once)
            self._events.sample(stamp, targets, states, last, self._models, self._values)
        if flagged or stale or index % self._diagnostics_every == 0:
            self._publish_diagnostics(stamp, self._event_text(stale, age))

    def _event_text(self, stale: bool, age: int) -> str:
        """What went wrong at the sample: fallbacks, stale models (by joint), a stale state estimate; "" if nothing."""
        events = [f"{j}: {flag}" for j, o in self._last.items() if o.fallback or o.stale_model
                  for flag in ("fallback", "stale_model") if getattr(o, flag)]
        if stale:
            events.append(f"state estimate {age * 1e-9:.3f} s old: 0 A")
        return "; ".join(events)

    def _mode_message(self, modes: tuple[ActiveLaw, ...]) -> bytes:
        """The controller_mode message of these modes (JOINTS order), serialized: published without a conversion."""
        message = self._mode_msgs.get(modes)
        if message is None:
            message = serialize_message(contract.controller_mode_message(dict(zip(JOINTS, map(int, modes)))))
            self._mode_msgs[modes] = message
        return message

    def _check_state_age(self) -> None:
        """No state estimate for state_timeout: command 0 A (the driver's own timeout backs this up)."""
        newest = self._input.gate.newest
        if newest is None or self._stopped:
            return
        now = self.get_clock().now().nanoseconds
        age = now - newest * self._sample_ns
        if age > float(self._values["state_timeout"]) * 1e9:
            self._command_pub.publish(contract.current_command_cdr(now, {joint: 0.0 for joint in JOINTS}))
            reason = f"no state estimate for {age * 1e-9:.3f} s: 0 A"
            self._report_event(DiagnosticStatus.ERROR, reason)
            self._events.stale(now, reason)

    # --- diagnostics and stop --------------------------------------------------------------------

    def _publish_diagnostics(self, stamp: int, event: str) -> None:
        statuses = [self._joint_status(joint, output) for joint, output in self._last.items()]
        if event:
            statuses.append((self._status_names["event"], DiagnosticStatus.WARN, event, {}))
        self._diagnostics.publish(stamp, statuses, spread=True)

    def _report_event(self, level: bytes, message: str) -> None:
        stamp = self.get_clock().now().nanoseconds
        self._diagnostics.publish(stamp, [(self._status_names["event"], level, message, {})], spread=False)

    def _joint_status(self, joint: str, output: ControlOutput) -> Status:
        mode = "saccade (sliding mode)" if output.mode is ActiveLaw.SACCADE else "pursuit (state space)"
        level = DiagnosticStatus.WARN if (output.fallback or output.stale_model) else DiagnosticStatus.OK
        values: dict[str, object] = {
            "mode": mode, "current": f"{output.current:.4f}", "sliding_variable": f"{output.sliding_variable:.5g}",
            "alpha": f"{output.alpha:.5g}", "alpha_clamped": output.alpha_clamped, "saturated": output.saturated,
            "fallback": output.fallback, "stale_model": output.stale_model,
            "control_mode": self._values["control_mode"],
        }
        model = self._models.get(joint)
        if model is not None:
            values.update({f"estimate.{name}": f"{v:.5g}" for name, v in zip(contract.PARAMETERS, model.as_tuple())})
        return self._status_names[joint], level, mode, values

    def stop(self) -> None:
        """0 A on every joint, then nothing more."""
        if self._stopped:
            return
        self._stopped = True
        stamp = (self._input.gate.newest or 0) * self._sample_ns
        if self.context.ok():
            self._command_pub.publish(contract.current_command_cdr(stamp, {joint: 0.0 for joint in JOINTS}))
        self.get_logger().info("stopped: 0 A commanded on every joint")

    def destroy_node(self) -> None:
        """The events thread ends first (its queue worked off), and the diagnostics queued go out."""
        self._events.close()
        self._diagnostics.flush()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the `gaze_controller` node."""
    sys.exit(run_nodes([GazeController], args=args, description=__doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
