"""A second in-process suite on a domain where a head's driver runs refuses to start; the first goes on.

Two lockstep suites on one domain hold each other's ticks for good (each driver counts the other's
controller as a second commander): the newcomer must refuse, naming the domain and the topic.
"""

from __future__ import annotations

import math
import subprocess
import sys

import pytest
import rclpy
from rclpy.context import Context

from gaze_control.io.target_script import saccade_script
from gaze_control.tools.suite_nodes import DriverLook
from gaze_msgs_py.errors import GazeError

from closed_loop import InProcessHead
from conftest import CONFIG

PARAMS = [CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"]
SCRIPT = saccade_script("pan", [math.radians(10.0)], start=0.1, dwell=0.3)


def test_a_second_in_process_suite_refuses_and_the_first_finishes(ros_context: Context, domain_id: int,
                                                                  child_env: dict[str, str]) -> None:
    first = InProcessHead(ros_context, PARAMS, SCRIPT)
    second_context = Context()
    rclpy.init(context=second_context, domain_id=domain_id)
    try:
        first.run(until=0.05, wall_timeout=120.0)  # its driver runs
        with pytest.raises(GazeError, match=rf"ROS_DOMAIN_ID {domain_id} \(/head/gaze_sim publishes "
                                            r"/head/joint_states\): not starting a second one"):
            InProcessHead(second_context, PARAMS, SCRIPT)
        bringup = subprocess.run([sys.executable, "-m", "gaze_control.tools.bringup", "--in-process", "--lockstep",
                                  *(a for path in PARAMS for a in ("--params", str(path)))],
                                 capture_output=True, text=True, env=child_env, timeout=120)
        assert bringup.returncode == 2, bringup.stdout + bringup.stderr
        assert f"a driver runs already on ROS_DOMAIN_ID {domain_id}" in bringup.stderr, bringup.stderr
        # The look runs on while its caller does other work (the suite's imports), and refuses all the same.
        look = DriverLook(second_context, 2.0)
        assert not look.done()
        with pytest.raises(GazeError, match=rf"ROS_DOMAIN_ID {domain_id} .* not starting a second one"):
            look.refuse()
        recording = first.run(wall_timeout=120.0)  # to the script's end, not stalled by a second suite
        assert recording.samples("pan").times[-1] >= SCRIPT.duration - 0.01
    finally:
        rclpy.try_shutdown(context=second_context)
        first.close()
