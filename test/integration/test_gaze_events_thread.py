"""The controller's gaze events worked out on their own thread (real time) are those of the loop's thread.

Fed the same samples (a saccade and back, a refused target, a stale state), the events on
/head/gaze_events and the settled flags come out the same and in the same order either way. The
minimum times then come from a worker process, which dies with its process however that ends.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import subprocess
import sys
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node
from std_msgs.msg import Bool

from gaze_control.core.model import AxisModel
from gaze_control.nodes.vision_events import GazeEventPublisher
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import JOINTS, GazeTarget, JointEstimate
from gaze_msgs_py.runtime import make_executor

from rostest_helpers import spin_until

VALUES = {"sample_time": 0.001, "saccade_threshold": math.radians(1.0),
          **{f"{j}.{name}": value for j in JOINTS for name, value in
             (("lower_limit", -1.5), ("upper_limit", 1.5), ("torque_constant", 0.51), ("max_current", 10.0))}}
MODEL = AxisModel(inertia=0.03, viscous_friction=0.06, spring=0.3, coulomb_friction=0.18, unbalance_torque=0.15)


def feed(events: GazeEventPublisher) -> None:
    """A 10 deg saccade of pan (first-order approach), a refused target, back, a stale state."""
    position = 0.0
    for k in range(300):
        goal = math.radians(10.0) if k < 150 else 0.0
        position += (goal - position) * 0.05
        if k == 100:
            events.target("target_refused", k * 1_000_000, "pan: NaN")
        states = {j: JointEstimate(position if j == "pan" else 0.0, 0.0, 0.0) for j in JOINTS}
        targets = {j: GazeTarget(goal if j == "pan" else 0.0) for j in JOINTS}
        events.sample(k * 1_000_000, targets, states, {}, {j: MODEL for j in JOINTS}, VALUES)
    events.stale(300 * 1_000_000, "no state estimate for 0.006 s: 0 A")


def run(context: Context, background: bool) -> tuple[list[vision_contract.GazeEventRecord], list[bool]]:
    node = Node("gaze_controller", context=context)
    listener = Node("event_listener", context=context)
    seen: list[vision_contract.GazeEventRecord] = []
    settled: list[bool] = []
    listener.create_subscription(DiagnosticArray, contract.GAZE_EVENTS,
                                 lambda m: seen.extend(vision_contract.parse_gaze_events(m)), contract.EVENTS_QOS)
    listener.create_subscription(Bool, contract.GAZE_SETTLED, lambda m: settled.append(m.data), contract.LATCHED_QOS)
    events = GazeEventPublisher(node, VALUES, background=background)
    executor = make_executor("events", context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        spin_until(executor, lambda: node.count_subscribers(contract.GAZE_EVENTS) == 1
                   and node.count_subscribers(contract.GAZE_SETTLED) == 1)  # both read before the first event
        feed(events)
        if background:  # the minimum times come from a worker process forked by the events thread
            spin_until(executor, lambda: bool(multiprocessing.active_children()), what="the minimum-time worker")
        else:
            assert not multiprocessing.active_children()
        events.close()  # the thread's queue worked off
        assert not multiprocessing.active_children()  # the worker ends with the thread
        spin_until(executor, lambda: any(e.kind == "fault" for e in seen) and bool(settled))
    finally:
        executor.shutdown()
        listener.destroy_node()
        node.destroy_node()
    return seen, settled


def test_events_on_their_own_thread_are_those_of_the_loop_in_order(ros_context: Context) -> None:
    switching = sys.getswitchinterval()
    inline = run(ros_context, background=False)
    threaded = run(ros_context, background=True)
    assert sys.getswitchinterval() == switching  # as it was: the next tests in this process run as before
    kinds = [e.kind for e in inline[0]]
    assert kinds.count("saccade_started") == 2 and "target_refused" in kinds and kinds[-1] == "fault", kinds
    assert threaded == inline  # the settled flag latched: its last value, True


# A process with a background GazeEventPublisher: prints its minimum-time worker's pid, then waits.
_WITH_WORKER = """
import json, multiprocessing, sys, time
import rclpy
from rclpy.node import Node
from gaze_control.nodes.vision_events import GazeEventPublisher
rclpy.init()
events = GazeEventPublisher(Node("gaze_controller"), json.loads(sys.argv[1]), background=True)
deadline = time.monotonic() + 30.0
while not multiprocessing.active_children() and time.monotonic() < deadline:
    time.sleep(0.05)
print(*(child.pid for child in multiprocessing.active_children()), flush=True)
time.sleep(60.0)
"""


def test_the_minimum_time_worker_dies_with_its_process(child_env: dict[str, str]) -> None:
    process = subprocess.Popen([sys.executable, "-c", _WITH_WORKER, json.dumps(VALUES)],
                               stdout=subprocess.PIPE, text=True, env=child_env)
    try:
        assert process.stdout is not None
        workers = [int(pid) for pid in process.stdout.readline().split()]
        assert len(workers) == 1, "the minimum-time worker did not start within 30 s"
    finally:
        process.kill()  # SIGKILL: no handler, no clean-up of ours runs
        process.wait(timeout=10.0)
    deadline = time.monotonic() + 5.0
    while Path(f"/proc/{workers[0]}").exists() and _state(workers[0]) != "Z":
        assert time.monotonic() < deadline, f"the worker (pid {workers[0]}) outlived its killed process by 5 s"
        time.sleep(0.05)


def _state(pid: int) -> str:
    """A process's state letter ('Z': a zombie, gone but not yet reaped by init); '' once it is gone."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[0]
    except OSError:
        return ""
