"""`gaze-bringup` over real processes: start, serve the loop, stop, report a dead child, die whole."""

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

from gaze_control.tools.suite_nodes import SUITE
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import interrupt, spin_until, wait_for_log

BRINGUP = [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(CONFIG / "head_3c.yaml")]
# As a shell starts a background job (`gaze-bringup ... &` in a script): SIGINT ignored, inherited.
SIGINT_IGNORED = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                  "os.execv(sys.executable, sys.argv[1:])", *BRINGUP]
STARTED = r"gaze-bringup: started (.*) \((real time|lockstep), layout (\w+)\)"


def start_bringup(tmp_path: Path, env: dict[str, str], *extra: str,
                  command: list[str] = BRINGUP) -> tuple[subprocess.Popen, Path]:
    log = tmp_path / "bringup.log"
    process = subprocess.Popen([*command, *extra], stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)
    return process, log


def child_pids(log: Path, process: subprocess.Popen) -> list[int]:
    """The pids the bring-up printed for its children."""
    return [int(pid) for pid in re.findall(r"\(pid (\d+)\)", wait_for_log(log, STARTED, process).group(1))]


def alive(pid: int) -> bool:
    """Running (a zombie nobody reaped yet has ended)."""
    try:
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False


def steer_head(context: Context, target: float, driver_reports: list[dict[str, str]] | None = None) -> list[float]:
    """Publish a gaze target like `ros2 topic pub` would; the pan positions seen until it is reached.

    The driver's diagnostics meanwhile go into `driver_reports`.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from gaze_msgs_py import contract

    node = Node("user", context=context, namespace=contract.DEFAULT_NAMESPACE)
    positions: list[float] = []
    node.create_subscription(JointState, contract.JOINT_STATES,
                             lambda m: positions.append(contract.parse_joint_states(m)["pan"].position),
                             contract.LOOP_QOS)
    if driver_reports is not None:
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: driver_reports.extend(
            {kv.key: kv.value for kv in s.values} for s in m.status if s.name == "head/gaze_sim: driver"),
            contract.DIAGNOSTICS_QOS)
    publisher = node.create_publisher(JointState, contract.GAZE_TARGET, 10)
    spinner = make_executor("events", context)
    spinner.add_node(node)
    try:
        # Under load the bring-up's processes take many seconds to import and discover each other.
        spin_until(spinner, lambda: len(positions) > 100 and publisher.get_subscription_count() > 0, timeout=60.0,
                   what="100 joint_states samples and a subscriber of the gaze target")
        publisher.publish(contract.gaze_target_message({"pan": contract.GazeTarget(target)}))
        spin_until(spinner, lambda: abs(positions[-1] - target) < 1e-3, timeout=30.0)
        if driver_reports is not None:  # two periodic reports after the move at least
            seen = len(driver_reports)
            spin_until(spinner, lambda: len(driver_reports) >= seen + 2, timeout=30.0)
    finally:
        spinner.shutdown()
        node.destroy_node()
    return positions


# Real time: the default (composed) layout; one process per node does not hold 1 kHz on two busy
# cores and then runs into the driver's overrun fault (see test_sim_node), right but no steering test.
@pytest.mark.parametrize("mode", [["--lockstep"], ["--lockstep", "--isolated"], ["--lockstep", "--in-process"],
                                  ["--in-process"]])
def test_bringup_steers_the_head_to_a_target_and_stops_cleanly_on_ctrl_c(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, mode: list[str]) -> None:
    process, log = start_bringup(tmp_path, child_env, "--params", str(CONFIG / "suite.yaml"), *mode)
    try:
        positions = steer_head(ros_context, 0.1)
        assert max(positions) < 0.1 + math.radians(0.5)  # no wild move on the way
    finally:
        assert interrupt(process, log) == 0, log.read_text()
    text = log.read_text()
    assert "current 0 A on every joint" in text and "0 A commanded on every joint" in text
    if "--isolated" in mode:
        assert "stopped gaze_sim (0), parameter_estimator (0), state_estimator (0), gaze_controller (0)" in text
    elif "--in-process" not in mode:
        assert "stopped gaze_head (0)" in text


@pytest.mark.alone  # "no overrun fault in a quiet run": not beside another test's loop
def test_the_default_real_time_bringup_reaches_a_target_from_another_process_without_overrun(
        ros_context, child_env, tmp_path) -> None:  # noqa: ANN001
    process, log = start_bringup(tmp_path, child_env, "--params", str(CONFIG / "suite.yaml"))
    reports: list[dict[str, str]] = []
    try:
        assert wait_for_log(log, STARTED, process).group(3) == "composed"
        positions = steer_head(ros_context, 0.1745, reports)  # 10 deg, what the user sent
        assert max(positions) < 0.1745 + math.radians(0.5)
    finally:
        assert interrupt(process, log) == 0, log.read_text()
    text = log.read_text()
    assert reports and all(report["mode"] == "real time" for report in reports)
    assert not any(report["overrun_fault"] == "True" for report in reports), reports
    assert "misses its deadlines" not in text, text
    assert "stopped gaze_head (0)" in text


def test_cpus_kept_awake_get_a_sched_idle_busy_process_each_that_ends_with_the_bringup(
        ros_context, child_env, tmp_path) -> None:  # noqa: ANN001
    process, log = start_bringup(tmp_path, child_env, "--params", str(CONFIG / "suite.yaml"), "--keep-cpus-awake")
    try:
        line = wait_for_log(log, r"keeping CPUs ([\d, ]+) awake .*: pids ([\d, ]+)\)", process)
        cpus, pids = ([int(n) for n in group.split(", ")] for group in line.groups())
        assert cpus == sorted(os.sched_getaffinity(0)) and len(pids) == len(cpus)
        for cpu, pid in zip(cpus, pids, strict=True):
            assert os.sched_getscheduler(pid) == os.SCHED_IDLE and os.sched_getaffinity(pid) == {cpu}
        steer_head(ros_context, 0.1)  # the loop runs beside them
    finally:
        assert interrupt(process, log) == 0, log.read_text()
    assert not any(alive(pid) for pid in pids)
    assert "stopped gaze_head (0), gaze_head_aux (0)" in log.read_text()


def test_cpus_are_kept_awake_in_real_time_only() -> None:
    result = subprocess.run([*BRINGUP, "--lockstep", "--keep-cpus-awake"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 2
    assert "--keep-cpus-awake: real time only, with child processes (not with --lockstep or --in-process)" \
        in result.stderr


def test_the_isolated_layout_starts_one_process_per_node_and_stops_cleanly(
        ros_context, child_env, tmp_path) -> None:  # noqa: ANN001
    process, log = start_bringup(tmp_path, child_env, "--params", str(CONFIG / "suite.yaml"), "--isolated")
    try:
        pids = child_pids(log, process)
        assert len(pids) == len(SUITE) and process.pid not in pids
        spinner = make_executor("events", ros_context)
        from rclpy.node import Node

        node = Node("graph_watch", context=ros_context)
        spinner.add_node(node)
        names = {"gaze_sim", "parameter_estimator", "state_estimator", "gaze_controller"}
        spin_until(spinner, lambda: names <= set(node.get_node_names()), timeout=30.0)
        spinner.shutdown()
        node.destroy_node()
    finally:
        assert interrupt(process, log) == 0, log.read_text()
    assert "stopped gaze_sim (0), parameter_estimator (0), state_estimator (0), gaze_controller (0)" in log.read_text()
    assert not any(alive(pid) for pid in pids)


@pytest.mark.parametrize("layout", [[], ["--isolated"]])
def test_sigkill_of_the_bringup_leaves_no_node_process_after_2_s(child_env, tmp_path, layout) -> None:  # noqa: ANN001
    process, log = start_bringup(tmp_path, child_env, *layout)
    pids = child_pids(log, process)
    assert all(alive(pid) for pid in pids)
    process.kill()
    process.wait(timeout=5)
    deadline = time.monotonic() + 2.0
    while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [pid for pid in pids if alive(pid)] == [], log.read_text()


def test_a_bringup_started_with_sigint_ignored_still_stops_on_sigint(child_env, tmp_path) -> None:  # noqa: ANN001
    process, log = start_bringup(tmp_path, child_env, "--lockstep", command=SIGINT_IGNORED)
    pids = child_pids(log, process)
    assert interrupt(process, log) == 0, log.read_text()
    assert "gaze-bringup: stopping" in log.read_text()
    assert not any(alive(pid) for pid in pids)


def test_a_dead_child_is_reported_with_its_exit_code_and_the_rest_stopped(
        child_env: dict[str, str], tmp_path: Path) -> None:
    process, log = start_bringup(tmp_path, child_env, "--isolated")
    pid = int(wait_for_log(log, r"gaze_sim \(pid (\d+)\)", process).group(1))
    os.kill(pid, signal.SIGKILL)
    assert process.wait(timeout=20) == 1
    assert "gaze_sim exited with code -9" in log.read_text()


def test_a_bad_parameter_file_stops_the_suite_with_a_clear_error(child_env: dict[str, str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/gaze_sim:\n  ros__parameters:\n    pan:\n      inertia: -1.0\n")
    log = tmp_path / "bringup.log"
    process = subprocess.run(
        [*BRINGUP, "--params", str(bad)],
        stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env, timeout=30,
    )
    text = log.read_text()
    assert process.returncode == 1
    assert "pan.inertia" in text and "gaze_head exited with code 2" in text
    assert "Traceback" not in text


def test_a_missing_parameter_file_is_refused_before_anything_starts(child_env: dict[str, str], tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(tmp_path / "none.yaml")],
        capture_output=True, text=True, env=child_env, timeout=30,
    )
    assert result.returncode == 2 and "none.yaml: no such file" in result.stderr


def test_a_second_bringup_on_a_domain_with_a_running_driver_refuses_to_start(ros_context, child_env, tmp_path) -> None:  # noqa: ANN001
    from rclpy.node import Node

    from gaze_msgs_py import contract

    first, log = start_bringup(tmp_path, child_env, "--lockstep")
    node = Node("graph_watch", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    try:
        child_pids(log, first)
        spinner = make_executor("events", ros_context)
        spinner.add_node(node)
        spin_until(spinner, lambda: node.count_publishers(contract.JOINT_STATES) > 0, timeout=30.0)
        spinner.shutdown()
        second = subprocess.run(BRINGUP, capture_output=True, text=True, env=child_env, timeout=60)
        # Refused by the bring-up (2) or, when discovery was slower than its look, by its container (1).
        assert second.returncode in (1, 2), second.stdout + second.stderr
        # The bring-up's words, or its driver's (which looks for another driver itself).
        said = second.stdout + second.stderr
        assert "a driver runs already" in said or "refusing to run a second one" in said, said
    finally:
        node.destroy_node()
        first.send_signal(signal.SIGINT)
        assert first.wait(timeout=30) == 0, log.read_text()
