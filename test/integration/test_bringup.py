"""`gaze-bringup` over real processes: start, serve the loop, stop cleanly, report a dead child."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.context import Context

from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import spin_until


def start_bringup(tmp_path: Path, env: dict[str, str], *extra: str) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen(
        [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(CONFIG / "head_3c.yaml"), *extra],
        stdout=log.open("w"), stderr=subprocess.STDOUT, env=env,
    )
    return process, log


def wait_for_text(log: Path, pattern: str, process: subprocess.Popen, timeout: float = 20.0) -> re.Match:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        match = re.search(pattern, log.read_text())
        if match:
            return match
        if process.poll() is not None and not re.search(pattern, log.read_text()):
            pytest.fail(f"bring-up exited ({process.returncode}) before printing {pattern!r}:\n{log.read_text()}")
        time.sleep(0.05)
    pytest.fail(f"{pattern!r} not printed within {timeout} s:\n{log.read_text()}")


def steer_head(context: Context, target: float) -> list[float]:
    """Publish a gaze target like `ros2 topic pub` would; the pan positions seen until it is reached."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from gaze_msgs_py import contract

    node = Node("user", context=context)
    positions: list[float] = []
    node.create_subscription(JointState, contract.JOINT_STATES,
                             lambda m: positions.append(contract.parse_joint_states(m)["pan"].position),
                             contract.LOOP_QOS)
    publisher = node.create_publisher(JointState, contract.GAZE_TARGET, 10)
    spinner = make_executor("events", context)
    spinner.add_node(node)
    try:
        spin_until(spinner, lambda: len(positions) > 100 and publisher.get_subscription_count() > 0)
        publisher.publish(contract.gaze_target_message({"pan": contract.GazeTarget(target)}))
        spin_until(spinner, lambda: abs(positions[-1] - target) < 1e-3, timeout=30.0)
    finally:
        spinner.shutdown()
        node.destroy_node()
    return positions


# Real time in one process: four processes need about 1.8 of this machine's 2 cores at 1 kHz and
# then run into the driver's overrun fault (see test_sim_node), which is right but not a steering test.
@pytest.mark.parametrize("mode", [["--lockstep"], ["--lockstep", "--in-process"], ["--in-process"]])
def test_bringup_steers_the_head_to_a_target_and_stops_cleanly_on_ctrl_c(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, mode: list[str]) -> None:
    process, log = start_bringup(tmp_path, child_env, "--params", str(CONFIG / "suite.yaml"), *mode)
    try:
        positions = steer_head(ros_context, 0.1)
        assert max(positions) < 0.1 + math.radians(0.5)  # no wild move on the way
    finally:
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0, log.read_text()
    text = log.read_text()
    assert "current 0 A on every joint" in text and "0 A commanded on every joint" in text
    if "--in-process" not in mode:
        assert "stopped gaze_sim (0), parameter_estimator (0), state_estimator (0), gaze_controller (0)" in text


def test_a_dead_child_is_reported_with_its_exit_code_and_the_rest_stopped(
        child_env: dict[str, str], tmp_path: Path) -> None:
    process, log = start_bringup(tmp_path, child_env)
    pid = int(wait_for_text(log, r"gaze_sim \(pid (\d+)\)", process).group(1))
    import os

    os.kill(pid, signal.SIGKILL)
    assert process.wait(timeout=20) == 1
    assert "gaze_sim exited with code -9" in log.read_text()


def test_a_bad_parameter_file_stops_the_suite_with_a_clear_error(child_env: dict[str, str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("gaze_sim:\n  ros__parameters:\n    pan:\n      inertia: -1.0\n")
    log = tmp_path / "bringup.log"
    process = subprocess.run(
        [sys.executable, "-m", "gaze_control.tools.bringup",
         "--params", str(CONFIG / "head_3c.yaml"), "--params", str(bad)],
        stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env, timeout=30,
    )
    text = log.read_text()
    assert process.returncode == 1
    assert "pan.inertia" in text and "gaze_sim exited with code 2" in text
    assert "Traceback" not in text


def test_a_missing_parameter_file_is_refused_before_anything_starts(child_env: dict[str, str], tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(tmp_path / "none.yaml")],
        capture_output=True, text=True, env=child_env, timeout=30,
    )
    assert result.returncode == 2 and "none.yaml: no such file" in result.stderr
