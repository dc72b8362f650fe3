"""Node `parameter_estimator`: RLS with projection on (7) per joint, section III.

Subscribes /head/joint_states; every `estimates_period` samples (k = 0, P, 2P, ...) it publishes
/head/parameter_estimates, the estimates after sample k (the pairing rule of gaze_msgs_py.lockstep),
and a diagnostic per joint (converged or not, covariance trace, excitation) every
`diagnostics_period` and whenever a sample is refused. Started with `initial_from_controller`
(gaze-bringup --respawn, next to a running controller), it uses no sample and publishes nothing
until the controller's estimates have come (its guesses would reach the controller meanwhile), or
`seed_timeout` has passed (a warning: from the initial guesses then).
"""

from __future__ import annotations

import sys
from collections.abc import Collection, Mapping
from typing import Unpack

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray

from gaze_control.core.estimation.parameter_estimation import EstimatorStatus, ParameterEstimate, ParameterEstimator
from gaze_control.core.estimation.rls import RlsOutput
from gaze_control.core.model import AxisModel
from gaze_control.nodes.controller_schema import NODE_NAME as CONTROLLER_NODE
from gaze_control.nodes.estimator_schema import (
    PARAMETER_ESTIMATOR_SCHEMA,
    check_parameter_estimator,
    parameter_estimator_config,
)
from gaze_control.nodes.node_inputs import LoopInput
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.parameters import Value, declare_schema
from gaze_msgs_py.runtime import run_nodes

NODE_NAME = "parameter_estimator"
_REFUSED = (EstimatorStatus.INVALID_INPUT, EstimatorStatus.REPEATED_SAMPLE, EstimatorStatus.RLS_REJECTED)


class ParameterEstimatorNode(Node):
    """The `parameter_estimator` node: one RLS parameter estimator per joint, fed by joint_states."""

    def __init__(self, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(NODE_NAME, **in_head_namespace(kwargs))
        self._values = declare_schema(self, PARAMETER_ESTIMATOR_SCHEMA, self._apply, check_parameter_estimator)
        self._sample_ns = round(float(self._values["sample_time"]) * 1e9)
        self._diagnostics_every = contract.samples_per(float(self._values["diagnostics_period"]), self._sample_ns)
        self._estimators = {joint: self._new_estimator(joint) for joint in JOINTS}
        self._last: dict[str, ParameterEstimate] = {}
        self._last_rls: dict[str, RlsOutput] = {}  # the latest update's diagnostics, per joint
        self._input = LoopInput(self, contract.JOINT_STATES, self._sample_ns, self._report_input)
        self._published = 0  # parameter-estimate messages so far
        self._estimates_pub = self.create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES, contract.LOOP_QOS)
        self._diag_pub = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
        self._input.subscribe(self._on_sample)
        self._seeding: dict[str, str] = {}  # controller status name -> joint, while a joint waits for its seed
        if self._values["initial_from_controller"]:
            controller = contract.status_prefix(self.get_namespace(), CONTROLLER_NODE)
            self._seeding = {f"{controller}: {joint}": joint for joint in JOINTS}
            self._seed_sub = self.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_controller_status,
                                                      contract.DIAGNOSTICS_QOS)
            # Wall time: a controller that never reports must not keep the estimator silent for good.
            self._seed_timer = self.create_timer(float(self._values["seed_timeout"]), self._seed_timed_out,
                                                 clock=Clock(clock_type=ClockType.STEADY_TIME))

    @property
    def models(self) -> dict[str, AxisModel]:
        """The estimates after the latest sample."""
        return {joint: estimator.model for joint, estimator in self._estimators.items()}

    def _new_estimator(self, joint: str) -> ParameterEstimator:
        return ParameterEstimator(parameter_estimator_config(self._values, joint),
                                  sample_time=self._sample_ns * 1e-9)

    def _apply(self, values: Mapping[str, Value], changed: set[str]) -> None:
        """New tuning restarts a joint's estimator from its (new) initial guesses."""
        self._values = dict(values)
        self._diagnostics_every = contract.samples_per(float(values["diagnostics_period"]), self._sample_ns)
        for joint in JOINTS:
            if any(name.startswith(f"{joint}.") for name in changed):
                self._estimators[joint] = self._new_estimator(joint)
                self.get_logger().info(f"{joint}: estimator restarted with new parameters")

    def _on_controller_status(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            joint = self._seeding.get(status.name)
            if joint is None:
                continue
            del self._seeding[status.name]  # once, taken or not
            self._seed(joint, contract.status_values(status))
        if not self._seeding:
            self._end_seeding()

    def _seed_timed_out(self) -> None:
        waiting = sorted(self._seeding.values())
        self.get_logger().warning(f"no estimates of {', '.join(waiting)} from the running controller within "
                                  f"seed_timeout ({self._values['seed_timeout']} s): starting from the initial guesses")
        self._seeding.clear()
        self._end_seeding()

    def _end_seeding(self) -> None:
        """The wait for the controller's estimates is over: samples are used from here on."""
        self.destroy_subscription(self._seed_sub)
        self.destroy_timer(self._seed_timer)

    def _seed(self, joint: str, values: Mapping[str, str]) -> None:
        """The controller's estimates of `joint` as its initial guesses (the schema checks them)."""
        try:
            model = {name: float(values[f"estimate.{name}"]) for name in contract.PARAMETERS}
        except (KeyError, ValueError) as error:
            self.get_logger().warning(f"{joint}: the controller's status has no usable estimates ({error}): "
                                      "starting from the initial guesses")
            return
        result = self.set_parameters_atomically(
            [Parameter(f"{joint}.initial.{name}", value=value) for name, value in model.items()])
        if result.successful:
            self.get_logger().info(f"{joint}: starting from the running controller's estimates {model}")
        else:
            self.get_logger().warning(f"{joint}: the controller's estimates refused ({result.reason}): "
                                      "starting from the initial guesses")

    def _on_sample(self, msg: bytes) -> None:
        if self._seeding:
            return  # estimates from the guesses would reach the controller before its own came back
        parsed = self._input.parse_joint_states(msg)
        if parsed is None:
            return
        index, samples = parsed
        newest = self._input.gate.newest
        taken = self._input.admit(index, tuple(samples))
        if not taken:
            return
        first_of_sample = newest is None or index > newest  # a sample's estimates go out once
        period = int(self._values["estimates_period"])
        if newest is None:  # joined late (real time): the pairing counts from here
            self._published = index // period
        self._update(index, samples, taken)
        if first_of_sample:
            self._publish_estimates(index // period)
        refused = any(estimate.status in _REFUSED for estimate in self._last.values())
        if refused or index % self._diagnostics_every == 0:
            self._publish_diagnostics(index)

    def _update(self, index: int, samples: Mapping[str, contract.JointSample], taken: Collection[str]) -> None:
        """Each taken joint's estimator with sample `index`."""
        for joint, sample in samples.items():
            if joint not in taken:
                continue
            estimate = self._estimators[joint].update(index, sample.position, sample.applied_current)
            self._last[joint] = estimate
            if estimate.rls is not None:
                self._last_rls[joint] = estimate.rls

    def _publish_estimates(self, period_index: int) -> None:
        """Message m answers sample m P (pairing by order): one for every period begun up to `period_index`.

        So a sample lost on the way (a flooded reader) cannot shift the pairing for good.
        """
        while self._published <= period_index:
            self._estimates_pub.publish(contract.parameter_estimates_cdr(
                {joint: self._estimators[joint].model.as_tuple() for joint in JOINTS}))
            self._published += 1

    def _report_input(self, level: bytes, text: str) -> None:
        status = contract.diagnostic_status(contract.status_name(self, "input"), level, text, {})
        self._diag_pub.publish(contract.diagnostic_array(self.get_clock().now().nanoseconds, [status]))

    def _publish_diagnostics(self, index: int) -> None:
        statuses = [self._joint_status(joint, estimate, self._last_rls.get(joint))
                    for joint, estimate in self._last.items()]
        self._diag_pub.publish(contract.diagnostic_array(index * self._sample_ns, statuses))

    def _joint_status(self, joint: str, estimate: ParameterEstimate, rls: RlsOutput | None) -> DiagnosticStatus:
        if estimate.status in _REFUSED:
            level, message = DiagnosticStatus.WARN, f"sample not used: {estimate.status.value}"
        elif estimate.converged:
            level, message = DiagnosticStatus.OK, "converged"
        else:
            level, message = DiagnosticStatus.OK, "converging"
        values: dict[str, object] = {"status": estimate.status.value, "converged": estimate.converged}
        values.update({name: f"{value:.6g}" for name, value in zip(contract.PARAMETERS, estimate.model.as_tuple())})
        if rls is not None:
            values.update(covariance_trace=f"{rls.covariance_trace:.4g}", excitation=f"{rls.excitation:.4g}",
                          inertia_relative_std=f"{rls.inertia_relative_std:.4g}")
        return contract.diagnostic_status(contract.status_name(self, joint), level, message, values)


def main(args: list[str] | None = None) -> None:
    """Run the `parameter_estimator` node."""
    sys.exit(run_nodes([ParameterEstimatorNode], args=args, description=__doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
