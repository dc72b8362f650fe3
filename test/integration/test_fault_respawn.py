"""`gaze-bringup --respawn` over real processes: a node killed with SIGKILL is started again and the loop resumes.

Lockstep, so that what is checked is the supervision and not the machine's load; there a dead node
restarts the whole suite. The fault suite (`make faults`) measures a node restarted alone in real time.
"""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG

BRINGUP = [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(CONFIG / "suite.yaml"),
           "--params", str(CONFIG / "head_3c.yaml"), "--lockstep", "--respawn"]


class Head:
    """The user's side: the newest pan position and tick, and gaze targets."""

    def __init__(self, context: Context) -> None:
        self.node = Node("user", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.pan = math.nan
        self.tick = -1
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_states, contract.LOOP_QOS)
        self.targets = self.node.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)

    def _on_states(self, msg: JointState) -> None:
        self.pan = contract.parse_joint_states(msg)["pan"].position
        self.tick = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000)

    def reach(self, pan_deg: float, timeout: float = 60.0) -> None:
        """Send a pan target (again and again: a restarted controller has none) until the head is there."""
        target = math.radians(pan_deg)
        deadline = time.monotonic() + timeout
        while not abs(self.pan - target) <= math.radians(0.2):  # NaN until the first sample
            if time.monotonic() > deadline:
                pytest.fail(f"pan at {math.degrees(self.pan):.2f} deg, not {pan_deg} deg, {timeout} s after the target")
            self.targets.publish(contract.gaze_target_message({"pan": contract.GazeTarget(target)}))
            end = time.monotonic() + 0.2
            while time.monotonic() < end:
                self.executor.spin_once(timeout_sec=0.02)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


def wait_for_log(log: Path, pattern: str, process: subprocess.Popen, timeout: float = 60.0) -> re.Match:
    deadline = time.monotonic() + timeout
    while (match := re.search(pattern, log.read_text())) is None:
        assert process.poll() is None, f"the bring-up ended ({process.returncode}):\n{log.read_text()}"
        assert time.monotonic() < deadline, f"{pattern!r} not printed within {timeout} s:\n{log.read_text()}"
        time.sleep(0.05)
    return match


def pid_of(log: Path, name: str, process: subprocess.Popen, after: int = 0) -> int:
    """The pid of child `name` as the bring-up last reported it (past `after` characters of the log)."""
    pattern = rf"{name}(?: \[[^\]]*\])? \(pid (\d+)\)|started {name} again \(pid (\d+)\)"
    wait_for_log(log, pattern, process)
    found = re.findall(pattern, log.read_text()[after:])
    return int(next(filter(None, found[-1])))


def test_respawn_in_lockstep_restarts_the_whole_suite_for_a_killed_controller_and_for_a_killed_driver(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen([*BRINGUP, "--isolated"], stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    head = Head(ros_context)
    try:
        head.reach(10.0)
        controller = pid_of(log, "gaze_controller", process)
        os.kill(controller, signal.SIGKILL)
        wait_for_log(log, rf"gaze_controller exited with code -9 \(killed by SIGKILL\), pid {controller}; "
                     r"started the whole suite again \(lockstep pairs estimates by their count\)", process)
        head.reach(-10.0)  # the loop resumed
        driver = pid_of(log, "gaze_sim", process)
        mark = len(log.read_text())
        os.kill(driver, signal.SIGKILL)
        wait_for_log(log, rf"gaze_sim exited with code -9 \(killed by SIGKILL\), pid {driver}; "
                     r"started the whole suite again \(the driver's ticks start at 0\)", process)
        assert pid_of(log, "gaze_sim", process, after=mark) != driver
        head.reach(5.0)  # the new driver's loop, from tick 0
    finally:
        head.close()
        process.send_signal(signal.SIGINT)
        try:
            status = process.wait(timeout=30)
        finally:
            process.kill()
    assert status == 0, log.read_text()


def test_respawn_in_the_composed_layout_starts_the_whole_suite_again_when_its_loop_process_dies(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen(BRINGUP, stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    head = Head(ros_context)
    try:
        head.reach(10.0)
        container = pid_of(log, "gaze_head", process)
        os.kill(container, signal.SIGKILL)
        wait_for_log(log, rf"gaze_head exited with code -9 \(killed by SIGKILL\), pid {container}; "
                     r"started the whole suite again \(the driver's ticks start at 0\)", process)
        head.reach(-10.0)
    finally:
        head.close()
        process.send_signal(signal.SIGINT)
        try:
            status = process.wait(timeout=30)
        finally:
            process.kill()
    assert status == 0, log.read_text()
