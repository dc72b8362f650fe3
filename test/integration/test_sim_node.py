"""The simulated driver over real DDS: lockstep determinism, safety, run-time parameters."""

from __future__ import annotations

import math
import time

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gaze_msgs_py import contract
from gaze_msgs_py.loop_timing import TimingCounters
from gaze_msgs_py.parameters import Value
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim

from conftest import CONFIG
from rostest_helpers import Commander, Policy, spin_until

PARAMS = ["--ros-args", "--params-file", str(CONFIG / "head_3c.yaml")]


def bring_up(context: Context, policy: Policy, *, executor: str = "events",
             **overrides: Value) -> tuple[GazeSim, Commander, Executor]:
    sim = GazeSim(context=context, cli_args=PARAMS,
                  parameter_overrides=[Parameter(k.replace("__", "."), value=v) for k, v in overrides.items()])
    commander = Commander(context, policy)
    spinner = make_executor(executor, context)
    spinner.add_node(sim)
    spinner.add_node(commander.node)
    return sim, commander, spinner


def tear_down(sim: GazeSim, commander: Commander, spinner: Executor) -> None:
    spinner.shutdown()
    commander.node.destroy_node()
    sim.destroy_node()


def bang_bang(t: float, samples: dict) -> dict:
    """Switching feedback between +-0.2 rad: many current sign changes, a repeatable path."""
    target = 0.2 if (t % 0.2) < 0.1 else -0.2
    return {joint: (5.0 if s.position < target else -5.0) for joint, s in samples.items()}


def run_lockstep(context: Context, ticks: int, executor: str) -> list[tuple[int, tuple[float, ...], tuple[float, ...]]]:
    sim, commander, spinner = bring_up(context, bang_bang, executor=executor, lockstep=True,
                                       pan__position_noise=2e-4, tilt__position_noise=2e-4, seed=11)
    try:
        spin_until(spinner, lambda: sim.tick >= ticks)
        return commander.trace()[:ticks]
    finally:
        tear_down(sim, commander, spinner)


@pytest.mark.parametrize("executor", ["single", "events"])
def test_lockstep_runs_are_bit_identical(domain_id: int, executor: str) -> None:
    import rclpy
    from rclpy.context import Context

    traces = []
    for _ in range(2):
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        try:
            traces.append(run_lockstep(context, 400, executor))
        finally:
            rclpy.try_shutdown(context=context)
    first, second = traces
    assert [stamp for stamp, _, _ in first] == [k * 1_000_000 for k in range(400)]
    assert first == second
    currents = [effort[0] for _, _, effort in first]
    assert sum(1 for a, b in zip(currents, currents[1:]) if a * b < 0) >= 4  # it really switched


def test_a_joint_without_fresh_commands_gets_zero_current_and_a_diagnostic(ros_context: Context) -> None:
    def pan_only_after_100_ms(t: float, samples: dict) -> dict:
        return {"pan": 1.0} if t >= 0.1 else {"pan": 1.0, "tilt": 1.0}

    sim, commander, spinner = bring_up(ros_context, pan_only_after_100_ms, lockstep=True, command_timeout=0.05)
    try:
        spin_until(spinner, lambda: sim.tick >= 300)
        spin_until(spinner, lambda: "command timeout, 0 A" in commander.status_messages("head/gaze_sim: tilt"))
        efforts = {stamp // 1_000_000: effort for stamp, _, effort in commander.trace()}
        assert efforts[120] == (1.0, 1.0)  # the last tilt command still acts within the timeout
        assert efforts[160] == (1.0, 0.0) and efforts[299] == (1.0, 0.0)
    finally:
        tear_down(sim, commander, spinner)


def test_current_pushing_beyond_a_limit_is_cut(ros_context: Context) -> None:
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 4.0, "tilt": 0.0}, lockstep=True,
                                       pan__upper_limit=0.2)
    try:
        at_stop = 0.2 - 2.0 * math.pi / 131072  # the end stop's reading, within one count
        spin_until(spinner, lambda: commander.samples and commander.samples[-1][1]["pan"].position >= at_stop)
        reached = sim.tick
        spin_until(spinner, lambda: sim.tick >= reached + 3)
        assert commander.samples[-1][1]["pan"].applied_current == 0.0
        assert sim.axes["pan"].limit_active
    finally:
        tear_down(sim, commander, spinner)


def test_an_axis_at_speed_stops_at_the_end_stop_with_an_error_diagnostic(ros_context) -> None:  # noqa: ANN001
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 10.0, "tilt": 0.0}, lockstep=True,
                                       pan__upper_limit=0.2)
    try:
        spin_until(spinner, lambda: any(m.startswith("hit the end stop") for m in
                                        commander.status_messages("head/gaze_sim: pan")))
        spin_until(spinner, lambda: sim.tick >= 300)
        peak = max(samples["pan"].position for _, samples in commander.samples)
        assert peak <= 0.2 + 2.0 * math.pi / 131072  # at most one encoder count: the axis stopped there
        assert sim.axes["pan"].position == 0.2 and sim.axes["pan"].velocity == 0.0
    finally:
        tear_down(sim, commander, spinner)


def test_a_camera_swap_by_parameter_acts_from_the_next_tick(ros_context: Context) -> None:
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 2.0, "tilt": 0.0}, lockstep=True)
    client = commander.node.create_client(SetParameters, "gaze_sim/set_parameters")
    try:
        spin_until(spinner, lambda: sim.tick >= 50 and client.service_is_ready())
        request = SetParameters.Request(parameters=[Parameter("pan.inertia", value=0.045).to_parameter_msg()])
        future = client.call_async(request)  # what `ros2 param set /gaze_sim pan.inertia 0.045` sends
        spin_until(spinner, future.done)
        assert future.result().results[0].successful
        assert sim.axes["pan"].config.plant.inertia == 0.045
        swap_tick = sim.tick
        spin_until(spinner, lambda: sim.tick >= swap_tick + 20)
        true_velocity = sim.axes["pan"].velocity
        # After the swap the acceleration is that of the new inertia (friction and spring included).
        p = sim.axes["pan"].config.plant
        expected = (p.torque_constant * 2.0 - p.coulomb_friction - p.viscous_friction * true_velocity
                    - p.spring * sim.axes["pan"].position - p.unbalance_torque * math.cos(sim.axes["pan"].position))
        before = true_velocity
        spin_until(spinner, lambda: sim.tick >= swap_tick + 21)
        assert (sim.axes["pan"].velocity - before) / 1e-3 == pytest.approx(expected / 0.045, rel=1e-2)
    finally:
        tear_down(sim, commander, spinner)


def test_out_of_range_parameters_are_refused_with_the_allowed_range(ros_context: Context) -> None:
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {}, lockstep=True)
    try:
        result = sim.set_parameters([Parameter("pan.inertia", value=-1.0)])[0]
        assert not result.successful and "pan.inertia" in result.reason and "1e-06" in result.reason
        result = sim.set_parameters([Parameter("tilt.lower_limit", value=1.0)])[0]
        assert not result.successful and "read-only parameter: tilt.lower_limit" in result.reason  # shared limits
        assert sim.axes["pan"].config.plant.inertia == 0.026
    finally:
        tear_down(sim, commander, spinner)
    from gaze_msgs_py.errors import ParameterValueError

    with pytest.raises(ParameterValueError, match="allowed < tilt.upper_limit"):
        GazeSim(context=ros_context, cli_args=PARAMS, parameter_overrides=[Parameter("tilt.lower_limit", value=1.0)])


def test_a_bad_command_is_refused_and_the_joint_keeps_its_last_command(ros_context: Context) -> None:
    def nan_after_20_ms(t: float, samples: dict) -> dict:
        return {"pan": math.nan if t >= 0.02 else 1.5, "tilt": 0.0}

    sim, commander, spinner = bring_up(ros_context, nan_after_20_ms, lockstep=False, command_timeout=5.0)
    try:
        spin_until(spinner, lambda: sim.tick >= 60)
        efforts = [effort[0] for stamp, _, effort in commander.trace() if stamp >= 30_000_000]
        assert efforts and all(e == 1.5 for e in efforts)
    finally:
        tear_down(sim, commander, spinner)


def test_real_time_mode_ticks_on_the_wall_clock_and_times_out_a_silent_controller(ros_context: Context) -> None:
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 1.0, "tilt": -1.0}, lockstep=False)
    try:
        spin_until(spinner, lambda: sim.tick >= 300)
        assert any(effort == (1.0, -1.0) for _, _, effort in commander.trace())
        commander.answering = False
        commander.statuses.clear()  # a tick late by jitter may have timed out before: only what follows
        spin_until(spinner, lambda: "command timeout, 0 A" in commander.status_messages("head/gaze_sim: pan"))
        silent_from = sim.tick
        spin_until(spinner, lambda: sim.tick >= silent_from + 5)
        assert commander.samples[-1][1]["pan"].applied_current == 0.0
    finally:
        tear_down(sim, commander, spinner)


def test_a_real_time_driver_does_not_wait_for_recorders_which_only_acknowledge_in_lockstep(
        ros_context: Context) -> None:
    # One parameter file for both modes (the bench's): in real time no recorder acknowledges, so
    # waiting for one would hold tick 0 for ever.
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 0.0, "tilt": 0.0}, lockstep=False,
                                       wait_for_recorders=1)
    try:
        spin_until(spinner, lambda: sim.tick >= 50)
    finally:
        tear_down(sim, commander, spinner)


def test_a_loop_that_misses_its_deadlines_latches_zero_current_until_on_time_again(ros_context: Context) -> None:
    """Real time: commands from 20 samples back (a starved controller) are never applied."""
    delay = {"samples": 20}

    def stale_then_fresh(t: float, samples: dict) -> dict:
        return {"pan": 2.0, "tilt": 0.0}

    sim, commander, spinner = bring_up(ros_context, stale_then_fresh, lockstep=False)
    publish = commander._pub.publish  # the stand-in controller's own publisher, delayed here
    commander._pub.publish = lambda msg: publish(_restamped(msg, -delay["samples"] * 1_000_000))
    try:
        spin_until(spinner, lambda: "loop misses its deadlines, 0 A" in commander.status_messages("head/gaze_sim: pan"))
        faulted_from = sim.tick
        spin_until(spinner, lambda: sim.tick >= faulted_from + 20)
        assert all(effort[0] == 0.0 for stamp, _, effort in commander.trace() if stamp > faulted_from * 1_000_000)
        delay["samples"] = 0
        # On a busy machine this pytest process may need many tries at 0.2 s of commands on time.
        spin_until(spinner, lambda: commander.samples[-1][1]["pan"].applied_current == 2.0, timeout=60.0,
                   what="2 A applied again after 0.2 s of commands on time")
        assert sim.tick >= faulted_from + 200  # released only after 0.2 s of commands on time
    finally:
        tear_down(sim, commander, spinner)


def _restamped(msg: JointState, offset_ns: int) -> JointState:
    from gaze_msgs_py import contract

    msg.header.stamp = contract.stamp_from_ns(max(0, contract.stamp_to_ns(msg.header.stamp) + offset_ns))
    return msg


def test_a_second_publisher_of_commands_makes_the_driver_hold_zero_current(ros_context) -> None:  # noqa: ANN001
    from sensor_msgs.msg import JointState

    from gaze_msgs_py import contract

    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 2.0, "tilt": 0.0}, lockstep=True)
    try:
        spin_until(spinner, lambda: sim.tick >= 20 and commander.samples[-1][1]["pan"].applied_current == 2.0)
        intruder = commander.node.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        spin_until(spinner, lambda: any("publishers on /head/current_command: 0 A" in m
                                        for m in commander.status_messages("head/gaze_sim: driver")))
        held_at = sim.tick
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            spinner.spin_once(timeout_sec=0.01)
        assert sim.tick <= held_at + 1  # lockstep: the tick waits (0 A) while two commanders publish
        commander.node.destroy_publisher(intruder)
        spin_until(spinner, lambda: commander.samples[-1][1]["pan"].applied_current == 2.0)  # driving again
    finally:
        tear_down(sim, commander, spinner)


def test_a_second_driver_on_the_domain_refuses_to_run(ros_context) -> None:  # noqa: ANN001
    from gaze_msgs_py.errors import GazeError

    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 0.0, "tilt": 0.0}, lockstep=False,
                                       driver_check_time=0.2)
    second = GazeSim(context=ros_context, cli_args=PARAMS)  # a second bring-up's driver, just started
    other = make_executor("events", ros_context)
    other.add_node(second)
    try:
        spin_until(spinner, lambda: sim.tick >= 300)
        deadline = time.monotonic() + 30.0  # its check after driver_check_time, on a busy machine
        with pytest.raises(GazeError, match="another driver publishes /head/joint_states"):
            while time.monotonic() < deadline:
                other.spin_once(timeout_sec=0.05)
                spinner.spin_once(timeout_sec=0.0)
        ticks = sim.tick
        spin_until(spinner, lambda: sim.tick >= ticks + 100)  # the first one runs on, reporting the intruder
        assert "another driver publishes /head/joint_states" in commander.status_messages("head/gaze_sim: driver")
    finally:
        other.shutdown()
        second.destroy_node()
        tear_down(sim, commander, spinner)


def test_a_command_stamped_for_a_tick_not_yet_published_is_refused(ros_context) -> None:  # noqa: ANN001
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 1.0, "tilt": 0.0}, lockstep=False)
    publish = commander._pub.publish
    future = {"on": False}
    commander._pub.publish = lambda msg: publish(
        _restamped(msg, 10**9) if future["on"] else msg)
    try:
        spin_until(spinner, lambda: sim.tick >= 100 and commander.samples[-1][1]["pan"].applied_current == 1.0)
        future["on"] = True
        commander.statuses.clear()  # a tick late by load may have timed out before: only what follows
        spin_until(spinner, lambda: sim._refused_stamps["future"] > 0)
        refused_from = sim.tick
        spin_until(spinner, lambda: sim.tick >= refused_from + 10)
        assert commander.samples[-1][1]["pan"].applied_current == 0.0  # the future commands never act
    finally:
        tear_down(sim, commander, spinner)


def test_the_driver_judges_every_answered_sample_once_and_none_late_in_lockstep(ros_context: Context) -> None:
    """The driver's timing tally, sample by sample: each period's judged ticks are that period's samples."""
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 0.5, "tilt": 0.0}, lockstep=True,
                                       diagnostics_period=0.1)
    try:
        spin_until(spinner, lambda: sim.tick >= 700, what="700 lockstep ticks")
        reports = [{kv.key: kv.value for kv in status.values} for status in commander.statuses
                   if status.name == "head/gaze_sim: driver"]
        periodic = [r for r in reports if int(r["tick"]) % 100 == 0 and int(r["judged_ticks"]) > 0]
        assert len(periodic) >= 4, reports
        judged = [int(r["judged_ticks"]) for r in periodic]
        assert all(later - earlier == 100 for earlier, later in zip(judged, judged[1:])), judged
        assert all(r["late_commands"] == "0" and float(r["latency_p50_ms"]) > 0.0 for r in periodic), periodic
        assert float(periodic[-1]["ticks_per_second"]) > 0.0
        # The running totals: any two reports give the stretch between them, a report lost in between or not.
        first, last = TimingCounters.from_values(periodic[0]), TimingCounters.from_values(periodic[-1])
        assert first is not None and last is not None
        stretch = last.since(first)
        assert (stretch.ticks, stretch.late) == (judged[-1] - judged[0], 0)
        assert stretch.intervals == stretch.ticks and stretch.latency_p50 > 0.0
    finally:
        tear_down(sim, commander, spinner)


def test_a_driver_at_its_end_time_judges_every_sample_whose_deadline_it_published(ros_context: Context) -> None:
    """At end_time no later tick judges what _JUDGE_LAG held back: the last report has every judged sample."""
    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 0.5, "tilt": 0.0}, lockstep=True,
                                       end_time=0.3, diagnostics_period=0.1)
    try:
        spin_until(spinner, lambda: sim.tick >= 300, what="the end time's 300 lockstep ticks")
        spin_until(spinner, lambda: any(s.name == "head/gaze_sim: driver" and dict(
            (kv.key, kv.value) for kv in s.values).get("tick") == "300" for s in commander.statuses),
                   what="the report of tick 300")
        report = next(dict((kv.key, kv.value) for kv in s.values) for s in reversed(commander.statuses)
                      if s.name == "head/gaze_sim: driver")
        totals = TimingCounters.from_values(report)
        assert totals is not None
        # Judged from sample 1 (command 0 came before it went out) to 298, whose deadline is sample 300.
        assert (totals.ticks, totals.late) == (298, 0)
    finally:
        tear_down(sim, commander, spinner)



def test_real_time_ticks_a_few_behind_the_schedule_wait_for_their_commands_and_more_do_not(
        ros_context: Context) -> None:
    """A few ticks behind, the driver makes a tick up only once its command is in; far behind, two a wake-up.

    The schedule's due tick is fixed here and the wake-ups and the command are handed to the
    running driver directly (no spinning between), so the test does not depend on how busy the
    machine is.
    """
    from gaze_msgs_py import contract

    sim, commander, spinner = bring_up(ros_context, lambda t, s: {"pan": 1.0, "tilt": -1.0}, lockstep=False)
    try:
        spin_until(spinner, lambda: sim.tick >= 100, what="100 real-time ticks")
        for queued in sim._queued.values():
            queued.clear()  # nothing answered ahead
        before = sim.tick
        sim._due_tick = lambda: before + 3  # a late wake-up: 3 ticks due (the schedule stands still here)
        sim._on_tick_timer()
        assert sim.tick == before + 1  # the due tick goes ahead; the ticks behind it wait (before: two a wake-up)
        sim._on_tick_timer()
        assert sim.tick == before + 2  # one a wake-up without commands
        answer = contract.current_command_cdr((sim.tick - 1) * 1_000_000, {"pan": 0.7, "tilt": -0.7})
        sim._on_command(answer)  # serialized (raw subscription); the command the next tick needs: made up at once
        assert sim.tick == before + 3 and sim.axes["pan"].applied_current == pytest.approx(0.7)
        sim._due_tick = lambda: before + 13  # 10 behind: the plant's clock must not slip
        sim._on_tick_timer()
        assert sim.tick == before + 5
    finally:
        tear_down(sim, commander, spinner)


def test_in_lockstep_the_clock_writer_keeps_the_recorder_window(ros_context: Context) -> None:
    # A recorder slowed by a parallel test lost 4 of 200 clocks with a history of 1: the loop ran
    # up to RECORDER_WINDOW ticks ahead of its acknowledgement, several clock periods.
    for lockstep, depth in ((True, contract.LOCKSTEP_LOOP_QOS.depth), (False, contract.CLOCK_QOS.depth)):
        sim = GazeSim(context=ros_context, cli_args=PARAMS, parameter_overrides=[Parameter("lockstep", value=lockstep)])
        try:
            assert {p.topic_name: p.qos_profile.depth for p in sim.publishers}[contract.CLOCK] == depth
        finally:
            sim.destroy_node()
