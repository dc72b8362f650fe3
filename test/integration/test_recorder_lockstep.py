"""A lockstep recorder holds the loop back until it hears every stamped loop topic it records (issue 10).

Real processes over real DDS: `gaze-bag record`, the driver and both estimators, and the
controller started after them. The driver waits for the recorder's acknowledgements; a recorder
that acknowledged what it had written of joint_states before it had heard the controller's
current_command let the loop run on, and the commands sent before it heard them were lost.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gaze_control.io.bags import check_every_tick, read_ros_messages
from gaze_control.tools.bringup import Suite
from gaze_control.tools.suite_nodes import SUITE
from gaze_msgs_py import contract
from gaze_msgs_py.discovery import PROFILE_VARIABLES, PROFILES
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import RECORDER_WINDOW

from conftest import CONFIG
from rostest_helpers import interrupt, on_the_suite_domain, spin_until

BIN = Path(sys.executable).parent
STATES, COMMANDS = contract.topic(contract.JOINT_STATES), contract.topic(contract.CURRENT_COMMAND)
DRIVER_STATUS = "head/gaze_sim: driver"
END_TICK = 1000  # end_time 1.0 s


class Watcher:
    """The test's reader of the head's joint states (the ticks) and of how long the driver waited for a recorder."""

    def __init__(self, context: Context) -> None:
        self.node = Node("watcher", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.newest = -1
        self.waited_for_recorder = 0.0  # [s], the longest wait the driver reported
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                      contract.DIAGNOSTICS_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)

    def _on_sample(self, msg: JointState) -> None:
        self.newest = max(self.newest, contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            match = re.fullmatch(r"waiting ([0-9.]+) s for recorder\(s\) .*", status.message)
            if status.name == DRIVER_STATUS and match:
                self.waited_for_recorder = max(self.waited_for_recorder, float(match[1]))


@pytest.fixture
def watcher(ros_context: Context, child_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Watcher]:
    """The watcher, on the domain the suite's processes use too."""
    with on_the_suite_domain(lambda: Watcher(ros_context), child_env, monkeypatch) as watching:
        yield watching


def test_a_recorder_that_hears_the_controller_after_the_driver_still_gets_every_command_from_tick_0(
        watcher: Watcher, child_env: dict[str, str], tmp_path: Path) -> None:
    """The recorder is stopped (SIGSTOP) while the controller starts, so the driver hears it first.

    The loop then runs to the recorder's window and waits for it. Resumed, the recorder has
    every joint state up to there and no command: before the fix it acknowledged them, the loop
    ran on while it was still discovering the controller, and commands 0, 1, ... had left the
    controller's history by the time it heard them (its bag began some ticks in).
    """
    run = tmp_path / "run.yaml"
    # Tick 0 once the recorder acknowledges and the joint_states readers listen (two estimators, the
    # recorder, the watcher); a wait for the recorder reported at once and never given up on here.
    run.write_text("/**/gaze_sim:\n  ros__parameters:\n    wait_for_recorders: 1\n    wait_for_subscribers: 4\n"
                   f"    end_time: {END_TICK / 1000}\n    stall_warning: 0.2\n    stall_resync: 600.0\n")
    params = [CONFIG / "suite.yaml", CONFIG / "head_3c.yaml", run]
    controller = next(entry for entry in SUITE if entry.name == "gaze_controller")
    loop = Suite(params, lockstep=True, entries=[e for e in SUITE if e.name in ("gaze_sim", "parameter_estimator",
                                                                                  "state_estimator")])
    commander = Suite(params, lockstep=True, entries=[controller])
    bag = tmp_path / "bag"
    log = tmp_path / "recorder.log"
    # Stopped for as long as the controller takes to start: a lease that outlasts that (the suite's
    # 3 s would have the driver forget the recorder, and no longer wait for it).
    profile = tmp_path / "long_lease.xml"
    profile.write_text(PROFILES.read_text().replace("<sec>3</sec>", "<sec>300</sec>"))
    recorder = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag), "--topics",
                                 contract.JOINT_STATES, contract.CURRENT_COMMAND],
                                stdout=log.open("w"), stderr=subprocess.STDOUT,
                                env={**child_env, **dict.fromkeys(PROFILE_VARIABLES, str(profile))})
    try:
        loop.start()
        spin_until(watcher.executor, lambda: watcher.newest >= 0, timeout=90.0,
                   what="tick 0 (the recorder and the estimators listening)")
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            commander.start()
            spin_until(watcher.executor, lambda: watcher.waited_for_recorder >= 0.5, timeout=90.0,
                       what="the driver waiting for the stopped recorder (the controller's commands flowing)")
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        held_at = watcher.newest
        spin_until(watcher.executor, lambda: watcher.newest >= END_TICK, timeout=120.0,
                   what=f"the loop's last tick, {END_TICK}")
    finally:
        commander.stop()
        loop.stop()
        assert interrupt(recorder, log) == 0, log.read_text()
    output = log.read_text()
    assert 0 < held_at < RECORDER_WINDOW + 12, output  # the driver held the loop at the recorder's window
    assert "NO PUBLISHER" not in output and "LOST" not in output, output
    first = next(read_ros_messages(bag, [COMMANDS])).message
    assert contract.stamp_to_ns(first.header.stamp) == 0, output
    assert check_every_tick(bag, 0.001, [STATES, COMMANDS]) == END_TICK + 1, output


class StandIns:
    """The test's stand-ins for the driver and the controller, and its reader of the recorder's acknowledgements."""

    def __init__(self, context: Context) -> None:
        self.node = Node("stand_ins", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.states = self.node.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        self.acks: list[int] = []  # the stamps acknowledged [ns], in order
        self.node.create_subscription(Header, contract.RECORDED, lambda m: self.acks.append(
            contract.stamp_to_ns(m.stamp)), contract.RECORDED_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)

    def publish(self, publisher: Publisher, make: Callable[[int, dict[str, float]], JointState], ticks: range) -> None:
        """Stamped samples of `ticks`, each in the recorder's reader (acknowledged by DDS) before the call returns."""
        for k in ticks:
            publisher.publish(make(k * 1_000_000, {"pan": 0.001 * k}))
        assert publisher.wait_for_all_acked(Duration(seconds=10))

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def _states(stamp_ns: int, values: dict[str, float]) -> JointState:
    return contract.joint_states_message(stamp_ns, {j: contract.JointSample(v, 0.0) for j, v in values.items()})


def _record(bag: Path, env: dict[str, str], *options: str) -> tuple[subprocess.Popen, Path]:
    log = bag.with_suffix(".log")
    process = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag), "--topics", contract.JOINT_STATES,
                                contract.CURRENT_COMMAND, *options], stdout=log.open("w"), stderr=subprocess.STDOUT,
                               env=env)
    return process, log


def test_the_recorder_acknowledges_nothing_until_it_has_heard_a_publisher_of_each_stamped_topic(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    """Joint states written and no publisher of current_command: no acknowledgement (for 1 s of its 30).

    A command publisher appears: its samples come, and with them the acknowledgement of both topics.
    The match timeout is 30 s, not the default 4: the new publisher's discovery took over 3 s at
    times (a discovery message repaired at Fast DDS's heartbeat), and the recorder gave up on it.
    """
    stand_ins = StandIns(ros_context)
    recorder, log = _record(tmp_path / "bag", child_env, "--match-timeout", "30")
    try:
        spin_until(stand_ins.executor, lambda: stand_ins.states.get_subscription_count() > 0, timeout=30.0,
                   what="the recorder's joint_states reader")
        stand_ins.publish(stand_ins.states, _states, range(8))
        # Absent by design for the match timeout; before the fix the acknowledgement came within milliseconds.
        waited = stand_ins.node.get_clock().now()
        while (stand_ins.node.get_clock().now() - waited).nanoseconds < 1e9 and not stand_ins.acks:
            stand_ins.executor.spin_once(timeout_sec=0.05)
        unheard_acks = list(stand_ins.acks)
        commands = stand_ins.node.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        spin_until(stand_ins.executor, lambda: commands.get_subscription_count() > 0, timeout=30.0,
                   what="the recorder's current_command reader")
        stand_ins.publish(commands, contract.current_command_message, range(8))
        spin_until(stand_ins.executor, lambda: bool(stand_ins.acks), timeout=30.0, what="an acknowledgement")
    finally:
        stand_ins.close()
        assert interrupt(recorder, log) == 0, log.read_text()
    assert unheard_acks == [], log.read_text()
    assert 0 <= stand_ins.acks[0] <= 7_000_000, (stand_ins.acks, log.read_text())  # ticks both topics have
    assert "NO PUBLISHER" not in log.read_text()


def test_a_stamped_topic_never_heard_is_given_up_on_after_the_match_timeout_and_named(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    """No publisher of current_command ever: the recorder acknowledges after --match-timeout, and says so."""
    stand_ins = StandIns(ros_context)
    recorder, log = _record(tmp_path / "bag", child_env, "--match-timeout", "1")
    try:
        spin_until(stand_ins.executor, lambda: stand_ins.states.get_subscription_count() > 0, timeout=30.0,
                   what="the recorder's joint_states reader")
        stand_ins.publish(stand_ins.states, _states, range(8))
        spin_until(stand_ins.executor, lambda: bool(stand_ins.acks), timeout=30.0, what="an acknowledgement")
    finally:
        stand_ins.close()
        assert interrupt(recorder, log) == 0, log.read_text()
    assert stand_ins.acks[0] == 7_000_000, (stand_ins.acks, log.read_text())
    named = [line for line in log.read_text().splitlines() if "NO PUBLISHER" in line]
    assert len(named) == 1 and f"NO PUBLISHER of {COMMANDS} was heard within 1." in named[0], log.read_text()
