"""Parameter and state estimators as nodes over real DDS, in the lockstep simulator."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.context import Context
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.nodes.parameter_estimator_node import ParameterEstimatorNode
from gaze_control.nodes.state_estimator_node import StateEstimatorNode
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.schema import load_axis_configs

from conftest import CONFIG
from rostest_helpers import Commander, Policy, spin_until

SATURATION_TORQUE = 0.51 * 10.0  # k_m I_max of both reference plants


def args(plant: str) -> list[str]:
    return ["--ros-args", "--params-file", str(CONFIG / "suite.yaml"),
            "--params-file", str(CONFIG / f"head_{plant}.yaml")]


def guesses_off(plant: str) -> list[Parameter]:
    """Initial guesses a factor 2 off in J and 50 % off in the others."""
    overrides = []
    for joint, config in load_axis_configs(CONFIG / f"head_{plant}.yaml").items():
        p = config.plant
        truth = {"inertia": 2.0 * p.inertia, "viscous_friction": 1.5 * p.viscous_friction,
                 "spring": 1.5 * p.spring, "coulomb_friction": 1.5 * p.coulomb_friction,
                 "unbalance_torque": 1.5 * p.unbalance_torque}
        overrides += [Parameter(f"{joint}.initial.{name}", value=value) for name, value in truth.items()]
    return overrides


def saccades(t: float, states: dict) -> dict:
    """Full-current switching between +-0.4 rad: the square-wave currents of saccades."""
    target = 0.4 if (t % 0.4) < 0.2 else -0.4
    return {joint: (10.0 if s.position < target else -10.0) for joint, s in states.items()}


class Loop:
    """Simulator + estimators + a commander in one executor, closed as the real loop is.

    The commander answers the state estimate of sample k (not the joint states), so each tick
    waits for the whole estimation chain, as the controller will. At that moment the simulator
    still stands at tick k: its true state and the estimators' models are those of sample k.
    """

    def __init__(self, context: Context, plant: str, policy: Policy, *, parameter_estimator: bool = True) -> None:
        # The full-current switching swings both joints up to 2.1 rad, past their end stops; stops
        # out of the way keep the motion free (an inelastic hit is no motion to estimate from).
        wide_stops = [Parameter(f"{joint}.{name}", value=value) for joint in JOINTS
                      for name, value in (("lower_limit", -3.0), ("upper_limit", 3.0))]
        self.sim = GazeSim(context=context, cli_args=args(plant),
                           parameter_overrides=[Parameter("lockstep", value=True), *wide_stops])
        self.nodes: list = [self.sim]
        self.parameter_estimator = None
        if parameter_estimator:
            self.parameter_estimator = ParameterEstimatorNode(context=context, cli_args=args(plant),
                                                              parameter_overrides=guesses_off(plant))
            self.nodes.append(self.parameter_estimator)
        self.nodes.append(StateEstimatorNode(context=context, cli_args=args(plant),
                                             parameter_overrides=[Parameter("lockstep", value=True),
                                                                  *guesses_off(plant)]))
        self.policy = policy
        self.commander = Commander(context, policy)
        self.commander.answering = False
        self.truth: dict[int, dict[str, tuple[float, float]]] = {}
        self.models: dict[int, dict[str, tuple[float, ...]]] = {}
        self.states: dict[int, dict[str, contract.JointEstimate]] = {}
        node = self.commander.node
        self._command_pub = self.commander._pub  # one publisher: a second would make the driver hold 0 A
        node.create_subscription(JointState, contract.STATE_ESTIMATE, self._on_state, contract.LOOP_QOS)
        self.executor = make_executor("events", context)
        for n in [*self.nodes, node]:
            self.executor.add_node(n)

    def _on_state(self, msg: JointState) -> None:
        stamp = contract.stamp_to_ns(msg.header.stamp)
        k = round(stamp / 1e6)
        self.states[k] = contract.parse_state_estimate(msg)
        self.truth[k] = {j: (a.position, a.velocity) for j, a in self.sim.axes.items()}
        if self.parameter_estimator is not None:
            self.models[k] = {j: m.as_tuple() for j, m in self.parameter_estimator.models.items()}
        self._command_pub.publish(contract.current_command_message(stamp, self.policy(stamp * 1e-9, self.states[k])))

    def run_until(self, seconds: float) -> None:
        last = round(seconds * 1000) - 1
        spin_until(self.executor, lambda: last in self.states, timeout=60.0)

    def close(self) -> None:
        self.executor.shutdown()
        for n in [*self.nodes, self.commander.node]:
            n.destroy_node()


def torque_errors(estimate: tuple[float, ...], joint: str, plant: str) -> tuple[float, float, float]:
    p = load_axis_configs(CONFIG / f"head_{plant}.yaml")[joint].plant
    inertia, d, c, tau_c, tau_u = estimate
    speeds = np.linspace(0.5, 5.0, 50)
    angles = np.radians(np.linspace(-30.0, 30.0, 61))
    friction = np.max(np.abs((tau_c - p.coulomb_friction) + (d - p.viscous_friction) * speeds))
    position = np.max(np.abs((c - p.spring) * angles + (tau_u - p.unbalance_torque) * np.cos(angles)))
    return abs(inertia / p.inertia - 1.0), friction / SATURATION_TORQUE, position / SATURATION_TORQUE


@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_estimates_converge_within_5_s_and_the_kalman_velocity_tracks(ros_context: Context, plant: str) -> None:
    loop = Loop(ros_context, plant, saccades)
    try:
        loop.run_until(5.0)
        final = loop.models[4999]
        for joint in JOINTS:
            inertia_error, friction_error, position_error = torque_errors(final[joint], joint, plant)
            assert inertia_error <= 0.03, (joint, final[joint])
            assert friction_error <= 0.02, (joint, final[joint])
            assert position_error <= 0.02, (joint, final[joint])
        # Kalman velocity during the saccades of the last 2 s (after convergence)
        for joint in JOINTS:
            ticks = [k for k in range(3000, 5000) if k in loop.states and abs(loop.truth[k][joint][1]) > 0.05]
            true_v = np.array([loop.truth[k][joint][1] for k in ticks])
            est_v = np.array([loop.states[k][joint].velocity for k in ticks])
            relative_rms = math.sqrt(np.mean((est_v - true_v) ** 2)) / math.sqrt(np.mean(true_v ** 2))
            assert len(ticks) > 1000 and relative_rms <= 0.02, (joint, relative_rms)
    finally:
        loop.close()


def test_a_camera_swap_is_tracked_again_within_3_s(ros_context: Context) -> None:
    loop = Loop(ros_context, "3c", saccades)
    five_c = load_axis_configs(CONFIG / "head_5c.yaml")["pan"].plant
    try:
        loop.run_until(4.0)
        assert abs(loop.models[3999]["pan"][0] / 0.026 - 1.0) <= 0.03
        swap = [Parameter(f"pan.{name}", value=getattr(five_c, name)) for name in
                ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")]
        assert all(r.successful for r in loop.sim.set_parameters(swap))
        swap_tick = loop.sim.tick  # the swap acts over the interval after this tick
        loop.run_until(swap_tick / 1000 + 3.0)
        inertia_after = loop.models[swap_tick + 3000 - 1]["pan"][0]
        assert abs(inertia_after / five_c.inertia - 1.0) <= 0.03, inertia_after
    finally:
        loop.close()


def test_the_disturbance_estimate_follows_a_step_of_external_torque(ros_context: Context) -> None:
    """With the true model as estimates (published in order, as the parameter estimator would)."""
    plant = load_axis_configs(CONFIG / "head_3c.yaml")
    true_model = {j: (c.plant.inertia, c.plant.viscous_friction, c.plant.spring, c.plant.coulomb_friction,
                      c.plant.unbalance_torque) for j, c in plant.items()}

    def slow_motion(t: float, states: dict) -> dict:
        """A speed loop at 0.5 rad/s: the axis keeps moving, so sgn in (9) is known."""
        return {"pan": 0.6 + 5.0 * (0.5 - states["pan"].velocity), "tilt": 0.0}

    loop = Loop(ros_context, "3c", slow_motion, parameter_estimator=False)
    publisher = loop.commander.node.create_publisher(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                                     contract.LOOP_QOS)
    # In the parameter estimator's place: one message per sample, in order.
    loop.commander.node.create_subscription(
        JointState, contract.JOINT_STATES,
        lambda msg: publisher.publish(contract.parameter_estimates_message(true_model)), contract.LOOP_QOS)
    try:
        loop.run_until(0.3)
        assert all(r.successful for r in loop.sim.set_parameters([Parameter("pan.external_torque", value=0.3)]))
        step = loop.sim.tick
        loop.run_until(step / 1000 + 0.45)
        before = np.mean([loop.states[k]["pan"].disturbance_torque for k in range(step - 100, step)])
        after = np.mean([loop.states[k]["pan"].disturbance_torque for k in range(step + 150, step + 400)])
        assert abs(before) < 0.03 and after == pytest.approx(0.3, abs=0.03), (before, after)
    finally:
        loop.close()


def test_bad_samples_give_no_nan_and_no_jump_and_a_diagnostic(ros_context: Context) -> None:
    estimator_args = args("3c")
    pe = ParameterEstimatorNode(context=ros_context, cli_args=estimator_args)
    se = StateEstimatorNode(context=ros_context, cli_args=estimator_args)  # real time: no lockstep wait
    feeder = Commander(ros_context, lambda t, s: {})
    feeder.answering = False
    states: list[tuple[int, dict]] = []
    estimates: list[dict] = []
    node = feeder.node
    node.create_subscription(JointState, contract.STATE_ESTIMATE,
                             lambda m: states.append((contract.stamp_to_ns(m.header.stamp),
                                                      contract.parse_state_estimate(m))), contract.LOOP_QOS)
    node.create_subscription(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                             lambda m: estimates.append(contract.parse_parameter_estimates(m)), contract.LOOP_QOS)
    publisher = node.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
    executor = make_executor("events", ros_context)
    for n in (pe, se, node):
        executor.add_node(n)

    def position(k: int) -> float:
        return 0.3 * math.sin(2.0 * math.pi * k / 400.0)

    ticks = [k for k in range(400) if not 200 <= k < 250]  # a gap of 50 samples
    try:
        spin_until(executor, lambda: publisher.get_subscription_count() >= 3)
        for k in ticks:
            sample_position = math.nan if k == 100 else position(k)
            msg = contract.joint_states_message(k * 1_000_000, {
                "pan": contract.JointSample(sample_position, 1.0), "tilt": contract.JointSample(0.0, 0.0)})
            publisher.publish(msg)
            if k == 150:
                publisher.publish(msg)  # a repeated stamp
            spin_until(executor, lambda: len(states) >= ticks.index(k) + 1)
        executor.spin_once(timeout_sec=0.1)
        assert [stamp // 1_000_000 for stamp, _ in states] == ticks
        pan = [s["pan"] for _, s in states]
        assert all(math.isfinite(v) for e in pan for v in (e.position, e.velocity, e.disturbance_torque))
        steps = [abs(b.position - a.position) for a, b in zip(pan, pan[1:])]
        largest_true_step = max(abs(position(k + 1) - position(k)) for k in range(399))
        assert max(steps) < 55 * largest_true_step  # across the gap, the filter bridged it smoothly
        assert all(math.isfinite(v) for e in estimates for joint in e.values() for v in joint)
        messages = feeder.status_messages("head/state_estimator: input")
        assert any("missing_position" in m for m in messages)
        assert any("refused sample 150 repeated" in m for m in messages)
        assert any(m == "sample not used: invalid_input"
                   for m in feeder.status_messages("head/parameter_estimator: pan"))
    finally:
        executor.shutdown()
        for n in (pe, se, node):
            n.destroy_node()


def test_a_driver_sending_each_joint_in_its_own_message_has_both_estimated(ros_context) -> None:  # noqa: ANN001
    se = StateEstimatorNode(context=ros_context, cli_args=args("3c"))  # real time: no lockstep wait
    feeder = Commander(ros_context, lambda t, s: {})
    feeder.answering = False
    states: list[tuple[int, set[str]]] = []
    node = feeder.node
    node.create_subscription(JointState, contract.STATE_ESTIMATE,
                             lambda m: states.append((contract.stamp_to_ns(m.header.stamp) // 1_000_000,
                                                      set(contract.parse_state_estimate(m)))), contract.LOOP_QOS)
    publisher = node.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
    executor = make_executor("events", ros_context)
    for n in (se, node):
        executor.add_node(n)
    try:
        spin_until(executor, lambda: publisher.get_subscription_count() >= 2)
        for k in range(3):
            for joint in JOINTS:  # one message per joint, both stamped t_k
                publisher.publish(contract.joint_states_message(k * 1_000_000, {joint: contract.JointSample(0.1, 0.0)}))
        spin_until(executor, lambda: len(states) >= 6)
        assert states == [(k, {joint}) for k in range(3) for joint in JOINTS]
    finally:
        executor.shutdown()
        for n in (se, node):
            n.destroy_node()


@pytest.mark.parametrize("shared", [True, False], ids=["encoder-shared", "driver-only"])
def test_the_state_estimator_says_which_noise_it_uses_and_warns_when_the_innovations_disagree(
    ros_context, shared: bool  # noqa: ANN001
) -> None:
    """A 14-bit encoder with noise, declared to both nodes or changed in the driver only.

    Shared, it gives the filter its noise; in the driver only, the estimator keeps the 17-bit
    noise and its innovations say so.
    """
    encoder = [Parameter("pan.encoder_counts", value=2**14), Parameter("pan.position_noise", value=1e-4)]
    wide_stops = [Parameter(f"{joint}.{name}", value=value) for joint in JOINTS  # the saccades pass +-90 deg
                  for name, value in (("lower_limit", -3.0), ("upper_limit", 3.0))]
    sim = GazeSim(context=ros_context, cli_args=args("3c"), parameter_overrides=[Parameter("lockstep", value=True),
                                                                                  *encoder, *wide_stops])
    estimator = StateEstimatorNode(context=ros_context, cli_args=args("3c"),
                                   parameter_overrides=encoder if shared else [])
    commander = Commander(ros_context, saccades)
    executor = make_executor("events", ros_context)
    nodes = (sim, estimator, commander.node)
    for n in nodes:
        executor.add_node(n)
    try:
        spin_until(executor, lambda: len(commander.samples) >= 1600, timeout=120.0)
        executor.spin_once(timeout_sec=0.1)
        noise = [s for s in commander.statuses if s.name == "head/state_estimator: pan noise"]
        assert noise, "no noise diagnostic of pan"
        last = noise[-1]
        values = {kv.key: kv.value for kv in last.values}
        if shared:
            assert last.level == DiagnosticStatus.OK
            expected = math.hypot(2.0 * math.pi / 2**14 / math.sqrt(12.0), 1e-4)
            assert float(values["measurement_std"]) == pytest.approx(expected, rel=1e-3)
            assert "encoder: 16384 counts" in values["source"]
        else:
            assert last.level == DiagnosticStatus.WARN
            assert "noisier than measurement_std" in last.message
            assert float(values["gated_share"]) > 0.05  # most innovations beyond 6 std of the 17-bit noise
    finally:
        executor.shutdown()
        for n in nodes:
            n.destroy_node()


def test_an_estimator_started_again_next_to_a_running_controller_starts_from_its_estimates(
        ros_context: Context) -> None:
    from rclpy.node import Node

    ours = {"pan": (0.0261, 0.0531, 0.222, 0.15, 0.0858), "tilt": (0.0151, 0.0439, 0.0587, 0.14, 0.117)}
    other_head = (0.05, 0.07, 0.4, 0.2, 0.2)
    estimator = ParameterEstimatorNode(context=ros_context, cli_args=args("3c"),
                                       parameter_overrides=[Parameter("initial_from_controller", value=True)])
    controller = Node("controller_status", context=ros_context)  # stands for the running controller's /diagnostics

    def status(head: str, joint: str, model: tuple[float, ...]) -> DiagnosticStatus:
        return contract.diagnostic_status(f"{head}/gaze_controller: {joint}", DiagnosticStatus.OK, "pursuit",
                                          {f"estimate.{n}": f"{v:.5g}" for n, v in zip(contract.PARAMETERS, model)})

    # Another head's controller first: were it taken, the estimates would be its.
    statuses = [status("left_head", joint, other_head) for joint in JOINTS]
    statuses += [status("head", joint, ours[joint]) for joint in JOINTS]
    publisher = controller.create_publisher(type(contract.diagnostic_array(0, [])), contract.DIAGNOSTICS,
                                            contract.DIAGNOSTICS_QOS)
    controller.create_timer(0.05, lambda: publisher.publish(contract.diagnostic_array(0, statuses)))
    executor = make_executor("events", ros_context)
    executor.add_node(estimator)
    executor.add_node(controller)
    try:
        spin_until(executor, lambda: all(estimator.models[j].as_tuple() == ours[j] for j in JOINTS),
                   what="both joints' estimates seeded from this head's controller")
        assert all(estimator.get_parameter(f"{j}.initial.inertia").value == ours[j][0] for j in JOINTS)
    finally:
        executor.shutdown()
        controller.destroy_node()
        estimator.destroy_node()


def _seed_status(head: str, joint: str, model: tuple[float, ...]) -> DiagnosticStatus:
    return contract.diagnostic_status(f"{head}/gaze_controller: {joint}", DiagnosticStatus.OK, "pursuit",
                                      {f"estimate.{n}": f"{v:.5g}" for n, v in zip(contract.PARAMETERS, model)})


class _SeedBench:
    """A seeded estimator fed resting samples, a stand-in controller status publisher, its estimates recorded."""

    def __init__(self, context: Context, overrides: list[Parameter]) -> None:
        from rclpy.node import Node

        self.estimator = ParameterEstimatorNode(
            context=context, cli_args=args("3c"),
            parameter_overrides=[Parameter("initial_from_controller", value=True), *overrides])
        self.peer = Node("seed_peer", context=context, namespace="/head")
        self.states = self.peer.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        self.status = self.peer.create_publisher(type(contract.diagnostic_array(0, [])), contract.DIAGNOSTICS,
                                                 contract.DIAGNOSTICS_QOS)
        self.estimates: list[dict[str, tuple[float, ...]]] = []
        self.peer.create_subscription(Float64MultiArray, contract.PARAMETER_ESTIMATES,
                                      lambda m: self.estimates.append(contract.parse_parameter_estimates(m)),
                                      contract.LOOP_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.estimator)
        self.executor.add_node(self.peer)
        self.sent = 0

    def feed(self, samples: int) -> None:
        """`samples` more resting samples, one per spin (nothing excites the estimator off its start)."""
        for _ in range(samples):
            rest = {j: contract.JointSample(0.1, 0.0) for j in JOINTS}
            self.states.publish(contract.joint_states_message(self.sent * 1_000_000, rest))
            self.sent += 1
            self.executor.spin_once(timeout_sec=0.001)

    def close(self) -> None:
        self.executor.shutdown()
        self.peer.destroy_node()
        self.estimator.destroy_node()


def test_a_seeded_estimator_publishes_nothing_before_the_controllers_estimates_come(ros_context: Context) -> None:
    ours = {"pan": (0.0261, 0.0531, 0.222, 0.15, 0.0858), "tilt": (0.0151, 0.0439, 0.0587, 0.14, 0.117)}
    bench = _SeedBench(ros_context, [Parameter("seed_timeout", value=60.0)])
    try:
        spin_until(bench.executor, lambda: bench.states.get_subscription_count() > 0 and bench.status
                   .get_subscription_count() > 0, what="the estimator's readers")
        bench.feed(300)  # the controller's status is late (its period is 0.5 s): its guesses must not go out
        assert bench.estimates == [], f"{len(bench.estimates)} estimates published before the controller's came"
        bench.status.publish(contract.diagnostic_array(0, [_seed_status("head", j, ours[j]) for j in JOINTS]))
        for _ in range(500):  # its next sample after the status
            if bench.estimates:
                break
            bench.feed(10)
        assert bench.estimates, "no estimates in 5000 samples after the controller's came"
        assert bench.estimates[0] == ours, "the first estimates published are not the controller's"
    finally:
        bench.close()


@pytest.mark.parametrize("garbage", ["nan", "1e300", "not a number", "-5", None])  # None: wrong keys
def test_a_seeded_estimator_refuses_garbage_in_a_status_named_like_its_controllers_and_starts_from_its_guesses(
        ros_context: Context, garbage: str | None) -> None:
    bench = _SeedBench(ros_context, [Parameter("seed_timeout", value=60.0)])
    values = {"estimate": "0.1", "no such key": ""} if garbage is None else \
        {f"estimate.{name}": garbage for name in contract.PARAMETERS}
    try:
        spin_until(bench.executor, lambda: bench.states.get_subscription_count() > 0 and bench.status
                   .get_subscription_count() > 0, what="the estimator's readers")
        guesses = {j: bench.estimator.models[j].as_tuple() for j in JOINTS}
        bench.status.publish(contract.diagnostic_array(0, [contract.diagnostic_status(
            f"{contract.status_prefix('/head', 'gaze_controller')}: {j}", DiagnosticStatus.OK, "garbage", values)
            for j in JOINTS]))
        for _ in range(500):  # refused, taken as no seed: its guesses go out with its next samples
            if bench.estimates:
                break
            bench.feed(10)
        assert bench.estimates, f"no estimates in 5000 samples after a status of {garbage!r} estimates"
        assert bench.estimates[0] == guesses, "the first estimates published are not the estimator's guesses"
        assert all(math.isfinite(v) for model in bench.estimates for values in model.values() for v in values)
    finally:
        bench.close()


def test_a_seeded_estimator_without_a_controller_starts_from_its_guesses_after_seed_timeout(
        ros_context: Context) -> None:
    bench = _SeedBench(ros_context, [Parameter("seed_timeout", value=0.5)])
    started = time.monotonic()
    try:
        spin_until(bench.executor, lambda: bench.states.get_subscription_count() > 0, what="the estimator's reader")
        while time.monotonic() - started < 0.45:  # the timeout cannot have passed yet
            bench.feed(10)
        assert bench.estimates == [], "estimates published before seed_timeout passed"
        while not bench.estimates and time.monotonic() - started < 30.0:
            bench.feed(10)
        assert bench.estimates, "no estimates within 30 s: seed_timeout 0.5 s never ended the wait"
        guesses = {j: bench.estimator.models[j].as_tuple() for j in JOINTS}
        assert bench.estimates[0] == guesses
    finally:
        bench.close()
