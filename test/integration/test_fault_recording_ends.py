"""A real-time recording counts the samples it lost at either end, not only between those it got.

The stand-in driver here publishes joint states on a real-time schedule (sample k at t0 + k ms)
and says so in its "driver" status; current commands (a controller that came late and died early)
go out from sample 100 until 200 ms before the recorder is stopped. A real `gaze-bag record` is
stopped (SIGSTOP) once its readers have matched, before the first sample, for 500 ms: what it may
have lost then (a keep-last writer overwrites what a reader does not acknowledge) is due from the
stall's start, so the 100 commands missing before its first are counted, as are the 200 at the
end and whatever the stall lost in between. Its counts must be the bag's holes, its window must
be in the bag, and check_every_tick must refuse the bag for them.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_control.io.bags import MissingMessages, check_every_tick, expected_ticks
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS

from rostest_helpers import interrupt

STATES, COMMANDS = contract.topic(contract.JOINT_STATES), contract.topic(contract.CURRENT_COMMAND)
STALL, AFTER = 500, 1000  # [samples] with the recorder stopped, then running
LATE, EARLY = 100, 200  # [samples] without commands at the start and before the stop


class RealTimeDriver(Node):
    """Joint states on the wall-clock schedule from its first `run`, a driver status saying real time; commands."""

    def __init__(self, context: Context) -> None:
        super().__init__("gaze_sim", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.states = self.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        self.commands = self.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        self.status = self.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
        self.started_ns: int | None = None
        self.next = 0  # the next sample to publish
        self.commanding = range(LATE, 1 << 62)  # the samples with a command

    def run(self, samples: int) -> None:
        """Publish on schedule until `samples` more are out (a status every 100)."""
        if self.started_ns is None:
            self.started_ns = time.monotonic_ns()
        end = self.next + samples
        while self.next < end:
            if self.next > (time.monotonic_ns() - self.started_ns) // 1_000_000:
                time.sleep(0.0002)
                continue
            stamp = self.next * 1_000_000
            rest = {j: contract.JointSample(0.1, 0.0) for j in JOINTS}
            self.states.publish(contract.joint_states_message(stamp, rest))
            if self.next in self.commanding:
                self.commands.publish(contract.current_command_message(stamp, dict.fromkeys(JOINTS, 0.0)))
            if self.next % 100 == 0:
                status = contract.diagnostic_status("head/gaze_sim: driver", DiagnosticStatus.OK, "running",
                                                    {"mode": "real time", "tick": self.next})
                self.status.publish(contract.diagnostic_array(stamp, [status]))
            self.next += 1


def _wait(condition: Callable[[], bool], what: str, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while not condition():
        assert time.monotonic() < deadline, f"waited {timeout} s for {what}"
        time.sleep(0.01)


def _counts(line: str) -> dict[str, str]:
    return dict(item.rsplit(" ", 1) for item in line.split(": ", 1)[1].split(", "))


def test_a_real_time_recording_counts_the_samples_lost_at_its_ends(ros_context: Context, child_env: dict[str, str],
                                                                     tmp_path: Path) -> None:
    driver = RealTimeDriver(ros_context)
    bag, log = tmp_path / "bag", tmp_path / "record.log"
    recorder = subprocess.Popen([str(Path(sys.executable).parent / "gaze-bag"), "record", "--out", str(bag),
                                 "--topics", STATES, COMMANDS], stdout=log.open("w"), stderr=subprocess.STDOUT,
                                env=child_env)
    try:
        _wait(lambda: driver.states.get_subscription_count() > 0 and driver.commands.get_subscription_count() > 0,
              "the recorder's readers")
        time.sleep(1.0)  # its heartbeat has seen them matched
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            driver.run(STALL)  # lost but for the writers' last 10: it acknowledges nothing
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        driver.run(AFTER - EARLY)
        driver.commanding = range(LATE, driver.next)
        driver.run(EARLY)
        recorder.send_signal(signal.SIGINT)
        driver.run(100)  # on schedule until it has surely stopped listening (what it gets after is extra)
    finally:
        status = interrupt(recorder, log)
        driver.destroy_node()
    output = log.read_text()
    assert status == 0, output
    lost = re.search(r"LOST samples \(ticks never received\): .*", output)
    ends = re.search(r"before the first / after the last received .*", output)
    assert lost and ends, output
    lost_counts = {topic: int(n) for topic, n in _counts(lost[0]).items()}
    # The line names only the topics with a loss at an end: the others lost 0 / 0 there.
    edges = dict.fromkeys((STATES, COMMANDS), (0, 0))
    edges.update({topic: tuple(int(n) for n in ends.split("/")) for topic, ends in _counts(ends[0]).items()})
    windows = expected_ticks(bag)
    assert set(windows) == {STATES, COMMANDS} and all(first == 0 for first, _ in windows.values()), windows
    # Its first joint states came through the stall in the socket's buffer (here all but sample 0), the
    # last at the stop.
    assert edges[STATES][0] <= 5 and edges[STATES][1] == 0, output
    assert LATE <= edges[COMMANDS][0] <= LATE + 50, output  # what came in the socket's buffer is its first
    assert EARLY - 5 <= edges[COMMANDS][1] <= EARLY + 100, output  # its stop at most 100 ms after the SIGINT
    for topic in (STATES, COMMANDS):
        with pytest.raises(MissingMessages, match=rf"{topic} lacks {lost_counts[topic]} sample\(s\)"):
            check_every_tick(bag, 1e-3, [topic])


def test_a_recording_whose_driver_ended_while_it_stalled_says_its_end_is_unknown(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    # The driver publishes 300 samples more while the recorder is stopped (SIGSTOP), then ends. What the
    # recorder got of them, and whether it lost any after the last it got, nothing tells: its window
    # ends at its newest sample, so that a loss there went uncounted and the bag was taken as whole.
    driver = RealTimeDriver(ros_context)
    bag, log = tmp_path / "bag", tmp_path / "record.log"
    recorder = subprocess.Popen([str(Path(sys.executable).parent / "gaze-bag"), "record", "--out", str(bag),
                                 "--topics", STATES], stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    try:
        _wait(lambda: driver.states.get_subscription_count() > 0, "the recorder's reader")
        driver.run(AFTER)
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            driver.run(300)
            driver.destroy_node()  # the driver is gone before the recorder runs again
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        time.sleep(1.0)  # it listens on: no sample comes any more
    finally:
        status = interrupt(recorder, log)
    output = log.read_text()
    assert status == 0, output
    unknown = re.search(rf"UNKNOWN END of {STATES}: it stalled for (\d+) ms right after its last sample \(tick (\d+)\)",
                        output)
    assert unknown, output
    assert int(unknown[1]) >= 250 and AFTER - 1 <= int(unknown[2]) <= AFTER + 299, output
    with pytest.raises(MissingMessages, match=rf"{STATES} may lack samples after its last, tick {unknown[2]}"):
        check_every_tick(bag, 1e-3, [STATES])
