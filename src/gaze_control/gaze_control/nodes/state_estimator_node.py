"""Node `state_estimator`: the Kalman filter of (13)-(16) per joint, section IV.

Subscribes /head/joint_states and /head/parameter_estimates; publishes /head/state_estimate for
every sample, stamped like it. The model of sample k is the parameter-estimate message k // P
(gaze_msgs_py.lockstep); with `lockstep` the node waits for it, so the loop is reproducible.
Before any estimate arrives (real time only) it uses the configured initial guesses. Only each
joint's next sample is taken (StampGate): a driver may send the joints in separate messages of
the same stamp; repeated, late and future stamps are refused, counted and reported.
"""

from __future__ import annotations

import sys
from collections import deque
from collections.abc import Mapping
from typing import Unpack

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_control.core.estimation.kalman import KalmanFilter, KalmanStatus, StateEstimate
from gaze_control.core.model import AxisModel
from gaze_control.nodes.estimator_schema import (
    STATE_ESTIMATOR_SCHEMA,
    check_state_estimator,
    initial_model,
    kalman_config,
)
from gaze_control.nodes.node_inputs import EstimatesInput, LoopInput
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.lockstep import EstimatesPairing
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.parameters import Value, declare_schema
from gaze_msgs_py.runtime import raw_publish, run_nodes
from gaze_msgs_py.side_work import DiagnosticsOut, Status

NODE_NAME = "state_estimator"
# A right measurement noise gates almost nothing at 6 std; a share above this says it is too small.
_GATED_SHARE_WARNING = 0.05
_NOTEWORTHY = (KalmanStatus.GATED, KalmanStatus.MISSING_POSITION, KalmanStatus.REPEATED_SAMPLE,
               KalmanStatus.OUT_OF_ORDER)

Models = dict[str, AxisModel]


class StateEstimatorNode(Node):
    """The `state_estimator` node: one Kalman filter per joint, fed by joint_states and the parameter estimates."""

    def __init__(self, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(NODE_NAME, **in_head_namespace(kwargs))
        self._values = declare_schema(self, STATE_ESTIMATOR_SCHEMA, self._apply, check_state_estimator)
        self._sample_ns = round(float(self._values["sample_time"]) * 1e9)
        self._diagnostics_every = contract.samples_per(float(self._values["diagnostics_period"]), self._sample_ns)
        self._filters = {joint: self._new_filter(joint) for joint in JOINTS}
        self._pairing: EstimatesPairing[Models] = EstimatesPairing(
            int(self._values["estimates_period"]), lockstep=bool(self._values["lockstep"]))
        self._pending: deque[tuple[int, Mapping[str, contract.JointSample]]] = deque()
        self._input = LoopInput(self, contract.JOINT_STATES, self._sample_ns, self._report_input)
        self._estimates = EstimatesInput(self, self._report_input)
        self._last: dict[str, StateEstimate] = {}
        self._noise_warned: set[str] = set()
        self._estimate_pub = self.create_publisher(JointState, contract.STATE_ESTIMATE,
                                                   contract.loop_writer_qos(bool(self._values["lockstep"])))
        self._publish_estimate = raw_publish(self._estimate_pub)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
        self._diagnostics = DiagnosticsOut(self._diag_pub, spread=not bool(self._values["lockstep"]))
        self._status_names = {item: contract.status_name(self, item)
                              for item in (*JOINTS, *(f"{joint} noise" for joint in JOINTS), "input")}
        self._estimates.subscribe(self._on_estimates)
        self._input.subscribe(self._on_sample)

    def _new_filter(self, joint: str) -> KalmanFilter:
        return KalmanFilter(kalman_config(self._values, joint), sample_time=self._sample_ns * 1e-9)

    def _apply(self, values: Mapping[str, Value], changed: set[str]) -> None:
        """New noise settings restart a joint's filter at its next measurement."""
        self._values = dict(values)
        self._diagnostics_every = contract.samples_per(float(values["diagnostics_period"]), self._sample_ns)
        for joint in JOINTS:
            if any(name.startswith(f"{joint}.") and ".initial." not in name for name in changed):
                self._filters[joint] = self._new_filter(joint)

    def _on_estimates(self, msg: bytes) -> None:
        # A refused message counts all the same: the pairing is by order, and the filter refuses bad models.
        self._pairing.add(self._estimates.models(msg))
        self._drain()

    def _on_sample(self, msg: bytes) -> None:
        parsed = self._input.parse_joint_states(msg)
        if parsed is None:
            return
        index, samples = parsed
        taken = self._input.admit(index, tuple(samples))
        if not taken:
            return
        if len(taken) < len(samples):
            samples = {joint: sample for joint, sample in samples.items() if joint in taken}
        self._pending.append((index, samples))
        self._drain()

    def _drain(self) -> None:
        while self._pending:
            index, samples = self._pending[0]
            models = self._pairing.for_sample(index)
            if models is None and self._pairing.lockstep:
                return  # lockstep: wait for this sample's estimates
            self._pending.popleft()
            self._estimate(index, samples, models or {j: initial_model(self._values, j) for j in JOINTS})

    def _estimate(self, index: int, samples: Mapping[str, contract.JointSample], models: Models) -> None:
        for joint, sample in samples.items():
            self._last[joint] = self._filters[joint].step(index, sample.position, sample.applied_current,
                                                          models[joint])
        # This sample's joints only (a StateEstimate reads as a contract.JointEstimate).
        self._publish_estimate(contract.state_estimate_cdr(index * self._sample_ns, {
            joint: self._last[joint] for joint in samples}))
        self._diagnostics.step()
        unusual = [f"{joint}: {e.status.value}" for joint, e in self._last.items()
                   if e.status in _NOTEWORTHY or e.invalid_model or e.invalid_current]
        if unusual or index % self._diagnostics_every == 0:
            self._report(index, "; ".join(unusual), spread=True)

    def _report_input(self, level: bytes, text: str) -> None:
        self._report(self._input.gate.newest or 0, text, level=level)

    def _report(self, index: int, event: str, *, spread: bool = False, level: bytes = DiagnosticStatus.WARN) -> None:
        """The estimator's diagnostics; `spread` over the next samples (real time) when published from a sample."""
        statuses = [self._joint_status(joint, e) for joint, e in self._last.items()]
        statuses += [self._noise_status(joint) for joint in self._last]
        if event:
            statuses.append((self._status_names["input"], level, event, {}))
        self._diagnostics.publish(index * self._sample_ns, statuses, spread=spread)

    def _joint_status(self, joint: str, e: StateEstimate) -> Status:
        level = DiagnosticStatus.WARN if (e.status in _NOTEWORTHY or e.invalid_model) else DiagnosticStatus.OK
        values = {"status": e.status.value, "velocity": f"{e.velocity:.5g}",
                  "disturbance_torque": f"{e.disturbance_torque:.5g}",
                  "normalized_innovation": f"{e.normalized_innovation:.3g}",
                  "invalid_model": e.invalid_model, "invalid_current": e.invalid_current}
        return self._status_names[joint], level, e.status.value, values


    def _noise_status(self, joint: str) -> Status:
        """The measurement noise the filter uses, whether the innovations agree, the torque steps declared."""
        kalman = self._filters[joint]
        config, ratio, gated = kalman.config, kalman.innovation_ratio, kalman.gated_share
        source = "measurement_noise (override)" if config.measurement_noise > 0.0 else (
            f"encoder: {config.encoder_counts} counts, position_noise {config.position_noise:.3g} rad")
        values = {"measurement_std": f"{config.measurement_std:.4g}", "source": source,
                  "encoder_std": f"{config.encoder_std:.4g}", "innovation_ratio": f"{ratio:.3g}",
                  "gated_share": f"{gated:.3g}", "torque_steps": str(kalman.detected_steps),
                  "last_torque_step": "" if kalman.last_step is None else f"{kalman.last_step.size:.3g}"}
        limit = float(self._values[f"{joint}.innovation_warning_ratio"])
        if ratio > limit or gated > _GATED_SHARE_WARNING:
            if joint not in self._noise_warned:
                self._noise_warned.add(joint)
                self.get_logger().warning(f"{joint}: innovations {ratio:.3g}x their expected variance: "
                                          "the measurement noise is set too small, or the model is off")
            message = (f"innovations {ratio:.3g}x their expected variance, {gated:.0%} gated: the position is "
                       f"noisier than measurement_std {config.measurement_std:.3g} rad (check encoder_counts and "
                       "position_noise), or the model is off")
            level = DiagnosticStatus.WARN
        else:
            level, message = DiagnosticStatus.OK, f"measurement_std {config.measurement_std:.3g} rad from {source}"
        return self._status_names[f"{joint} noise"], level, message, values

    def destroy_node(self) -> None:
        """The diagnostics queued go out first."""
        self._diagnostics.flush()
        super().destroy_node()


def main(args: list[str] | None = None) -> None:
    """Run the `state_estimator` node."""
    sys.exit(run_nodes([StateEstimatorNode], args=args, description=__doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
