"""gaze-bringup stopped by signals at awkward moments: a one-line message, no traceback, no child left."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from rclpy.context import Context
from rclpy.node import Node

from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import spin_until, wait_for_log

BRINGUP = [sys.executable, "-m", "gaze_control.tools.bringup", "--params", str(CONFIG / "suite.yaml"),
           "--params", str(CONFIG / "head_3c.yaml")]
# As a shell starts a background job (`gaze-bringup ... &` in a script): SIGINT ignored, inherited.
SIGINT_IGNORED = [sys.executable, "-c", "import os, signal, sys; signal.signal(signal.SIGINT, signal.SIG_IGN); "
                  "os.execv(sys.executable, sys.argv[1:])", *BRINGUP]
STARTED = r"gaze-bringup: started gaze_head \[.*\] \(pid (\d+)\), gaze_head_aux \[.*\] \(pid (\d+)\)"


def alive(pid: int) -> bool:
    """Running (a zombie nobody reaped yet has ended)."""
    try:
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return False


def start(tmp_path: Path, env: dict[str, str], *extra: str) -> tuple[subprocess.Popen[bytes], Path]:
    log = tmp_path / "bringup.log"
    with log.open("w") as out:
        return subprocess.Popen([*SIGINT_IGNORED, *extra], stdout=out, stderr=subprocess.STDOUT, env=env), log


def test_a_second_sigint_during_the_stop_is_noted_and_the_stop_goes_on_to_the_end(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    process, log = start(tmp_path, child_env, "--lockstep")
    aux = 0
    try:
        loop, aux = map(int, wait_for_log(log, STARTED, process, timeout=60.0).groups())
        node = Node("graph_watch", context=ros_context)
        spinner = make_executor("events", ros_context)
        spinner.add_node(node)
        try:  # every node up (a child still importing would just end on the stop's SIGTERM)
            names = {"gaze_sim", "parameter_estimator", "state_estimator", "gaze_controller", "gaze_vision"}
            spin_until(spinner, lambda: names <= set(node.get_node_names()), timeout=60.0)
        finally:
            spinner.shutdown()
            node.destroy_node()
        # The listeners' process held: the stop waits for it, and a second SIGINT comes in the middle of it.
        os.kill(aux, signal.SIGSTOP)
        process.send_signal(signal.SIGINT)
        wait_for_log(log, "gaze-bringup: stopping", process)
        process.send_signal(signal.SIGINT)
        wait_for_log(log, r"gaze-bringup: SIGINT again: already stopping \(the driver last\)", process)
        os.kill(aux, signal.SIGCONT)
        assert process.wait(timeout=30) == 0, log.read_text()
    finally:
        if aux and alive(aux):
            os.kill(aux, signal.SIGCONT)
        if process.poll() is None:
            process.kill()
            process.wait()
    text = log.read_text()
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text
    assert text.count("gaze-bringup: stopping") == 1, text
    assert "gaze-bringup: stopped gaze_head (0), gaze_head_aux (0)" in text, text
    assert not alive(loop) and not alive(aux)


def test_a_sigint_while_it_looks_for_a_running_driver_ends_it_before_any_node_starts(
        child_env: dict[str, str], tmp_path: Path) -> None:
    slow = tmp_path / "slow_look.yaml"  # a look that lasts: the SIGINT surely lands in it
    slow.write_text("/**/gaze_sim:\n  ros__parameters:\n    driver_check_time: 60.0\n")
    process, log = start(tmp_path, child_env, "--lockstep", "--params", str(slow))
    try:
        wait_for_log(log, r"gaze-bringup: looking for a running driver of /head \(60 s\)", process, timeout=60.0)
        process.send_signal(signal.SIGINT)
        assert process.wait(timeout=30) == 0, log.read_text()
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    text = log.read_text()
    assert "gaze-bringup: stopped before starting any node" in text, text
    assert "Traceback" not in text and "gaze-bringup: started" not in text, text
