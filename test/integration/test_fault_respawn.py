"""`gaze-bringup --respawn` over real processes: a node killed with SIGKILL is started again and the loop resumes.

Lockstep, so that what is checked is the supervision and not the machine's load; there a dead node
restarts the whole suite. The fault suite (`make faults`) measures a node restarted alone in real time.
A killed child leaves the ROS graph within the suite's participant lease (gaze_msgs_py.discovery),
so that a node started again in its place is not taken for a second one.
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

from gaze_control.tools.processes import start_child
from gaze_msgs_py import contract
from gaze_msgs_py.discovery import PARTICIPANT_LEASE, PROFILE_VARIABLES
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import interrupt, wait_for_log

RESTART_TIMEOUT = 60.0  # [s] a suite started again: several Python start-ups on a busy machine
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


def pid_of(log: Path, name: str, process: subprocess.Popen, after: int = 0) -> int:
    """The pid of child `name` as the bring-up last reported it (past `after` characters of the log)."""
    pattern = rf"{name}(?: \[[^\]]*\])? \(pid (\d+)\)|started {name} again \(pid (\d+)\)"
    wait_for_log(log, pattern, process, timeout=RESTART_TIMEOUT)
    found = re.findall(pattern, log.read_text()[after:])
    return int(next(filter(None, found[-1])))


def kill(log: Path, process: subprocess.Popen, name: str, restarted_why: str) -> int:
    """SIGKILL child `name` of the bring-up; its pid, once the bring-up reported the whole suite started again."""
    pid = pid_of(log, name, process)
    os.kill(pid, signal.SIGKILL)
    # Reported before the restart takes (its own line: the children's output may come between).
    wait_for_log(log, rf"{name} exited with code -9 \(killed by SIGKILL\), pid {pid}; starting it again\n"
                 rf"(?:.*\n)*?gaze-bringup: started the whole suite again \({re.escape(restarted_why)}\)", process,
                 timeout=RESTART_TIMEOUT)
    return pid


def test_respawn_in_lockstep_restarts_the_whole_suite_for_a_killed_controller_and_for_a_killed_driver(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen([*BRINGUP, "--isolated"], stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    head = Head(ros_context)
    try:
        head.reach(10.0)
        kill(log, process, "gaze_controller", "lockstep pairs estimates by their count")
        head.reach(-10.0)  # the loop resumed
        mark = len(log.read_text())
        driver = kill(log, process, "gaze_sim", "the driver's ticks start at 0")
        assert pid_of(log, "gaze_sim", process, after=mark) != driver
        head.reach(5.0)  # the new driver's loop, from tick 0
    finally:
        head.close()
        status = interrupt(process, log)
    assert status == 0, log.read_text()


def test_respawn_in_the_composed_layout_starts_the_whole_suite_again_when_its_loop_process_dies(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen(BRINGUP, stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    head = Head(ros_context)
    try:
        head.reach(10.0)
        kill(log, process, "gaze_head", "the driver's ticks start at 0")
        head.reach(-10.0)
    finally:
        head.close()
        status = interrupt(process, log)
    assert status == 0, log.read_text()


# A commander as a child of ours: a publisher on the head's current_command, spinning until killed.
_COMMANDER = """
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import JointState
from gaze_msgs_py import contract
rclpy.init()
node = Node("commander", namespace=contract.DEFAULT_NAMESPACE)
node.create_publisher(JointState, contract.CURRENT_COMMAND, contract.topic_qos(contract.CURRENT_COMMAND))
rclpy.spin(node)
"""


def test_a_child_killed_with_sigkill_leaves_the_graph_within_the_suites_participant_lease(
        ros_context: Context, domain_id: int) -> None:
    observer = Node("observer", context=ros_context)
    env = {name: value for name, value in os.environ.items() if name not in PROFILE_VARIABLES}
    child = start_child("commander", [sys.executable, "-c", _COMMANDER], {**env, "ROS_DOMAIN_ID": str(domain_id)})
    command_topic = contract.topic(contract.CURRENT_COMMAND)
    try:
        deadline = time.monotonic() + 60.0  # a Python start-up on a busy machine
        while not observer.get_publishers_info_by_topic(command_topic):
            assert child.running, f"the commander ended ({child.process.returncode})"
            assert time.monotonic() < deadline, f"the commander not in the graph within 60 s on {command_topic}"
            time.sleep(0.05)
        os.kill(child.process.pid, signal.SIGKILL)
        child.process.wait()
        killed = time.monotonic()
        # Fast DDS's own lease is 20 s: a few seconds past the suite's tell the two apart.
        allowed = PARTICIPANT_LEASE + 4.0
        while observer.get_publishers_info_by_topic(command_topic):
            assert time.monotonic() - killed < allowed, f"the killed commander still in the graph {allowed} s after"
            time.sleep(0.05)
    finally:
        if child.running:
            child.process.kill()
            child.process.wait()
        observer.destroy_node()



def _child_scheduler(start_priority: int) -> int:
    """The scheduling policy of a child start_child started with `start_priority`, seen while it sleeps."""
    child = start_child("sleeper", [sys.executable, "-c", "import time; time.sleep(60)"], start_priority=start_priority)
    try:
        return os.sched_getscheduler(child.process.pid)
    finally:
        child.process.kill()
        child.process.wait()


def test_a_child_starts_with_normal_scheduling_or_its_start_priority_whatever_its_supervisor_runs_with() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))  # a supervisor at real-time priority
    except PermissionError:
        pytest.skip("SCHED_FIFO is not permitted here")
    try:
        assert _child_scheduler(0) == os.SCHED_OTHER
        assert _child_scheduler(5) == os.SCHED_FIFO
    finally:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
