"""A kill that lands mid-saccade: SIGKILL of a process once the head's own samples show a joint moved far enough.

    python -m gaze_control.tools.fault_trigger PID --joint pan --start RAD --moved RAD [--before RAD]
                                               [--priority N] [--timeout S]

The fault suite's monitor keeps every sample of several loop topics and sees the driver's
samples up to about 90 ticks late: a kill timed by what it has seen came after the 90 ms
saccade. This process reads only the head's joint states, SCHED_FIFO at `--priority` where
permitted, and only the newest of them (a reader of depth 1), so the kill comes at the sample it
is about, or a tick after. On stdout: "armed" once its reader has
matched the driver, then "killed at sample K (RAD rad)", "missed at sample K (RAD rad)" where the
first sample it got that far was `--before` off already (it was late: the caller may try again),
or "not moved within S s".
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import time
from collections.abc import Callable, Sequence

import rclpy
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from sensor_msgs.msg import JointState

from gaze_msgs_py import contract
from gaze_msgs_py.runtime import die_with_supervisor, fifo_priority, make_executor, request_realtime_priority

# Only the newest sample of a loop topic: a reader that works off a queue falls behind the loop under
# load (the events executor queues every arrival; it was 240 samples behind at load 7).
NEWEST_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=contract.LOOP_QOS.reliability,
                        durability=contract.LOOP_QOS.durability)


def _options(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="gaze-fault-trigger", description=__doc__.splitlines()[0])
    parser.add_argument("pid", type=int)
    parser.add_argument("--joint", default="pan", choices=contract.JOINTS)
    parser.add_argument("--start", type=float, required=True, help="[rad] where the joint stands before")
    parser.add_argument("--moved", type=float, required=True, help="[rad] off --start at which to kill")
    parser.add_argument("--before", type=float, default=math.inf,
                        help="[rad] off --start: a first sample this far is too late to kill at")
    parser.add_argument("--priority", type=fifo_priority, default=0,
                        help="SCHED_FIFO priority (0: normal scheduling)")
    parser.add_argument("--timeout", type=float, default=30.0, help="[s] to wait for the driver, then for the move")
    return parser.parse_args(argv)


def _trigger(options: argparse.Namespace, done: list[int]) -> Callable[[JointState], None]:
    """The joint_states callback: kills `options.pid` at the first sample `--moved` off `--start`."""

    def on_states(msg: JointState) -> None:
        if done or options.joint not in msg.name or len(msg.position) != len(msg.name):
            return
        position = msg.position[list(msg.name).index(options.joint)]
        off = abs(position - options.start)
        if off >= options.moved:
            sample = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000)
            if off < options.before:
                os.kill(options.pid, signal.SIGKILL)
            done.append(sample)
            print(f"{'killed' if off < options.before else 'missed'} at sample {sample} ({position:.4f} rad)",
                  flush=True)

    return on_states


def _spin_until(executor: Executor, ready: Callable[[], bool], timeout: float) -> bool:
    """Spin until `ready()`; False if `timeout` [s] passes first."""
    deadline = time.monotonic() + timeout
    while not ready():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.01)
    return True


def main(argv: Sequence[str] | None = None) -> int:
    """Arm, wait for `--moved` rad off `--start`, kill `PID`: 0 killed or missed, 1 no move, 2 no driver."""
    options = _options(argv)
    die_with_supervisor()
    if options.priority:
        request_realtime_priority(options.priority)  # before rclpy starts its threads
    rclpy.init(args=[])
    node = Node("gaze_fault_trigger", namespace=contract.DEFAULT_NAMESPACE)
    done: list[int] = []  # the sample it killed at or missed at
    subscription = node.create_subscription(JointState, contract.JOINT_STATES, _trigger(options, done), NEWEST_QOS)
    executor = make_executor("events")
    executor.add_node(node)
    try:
        if not _spin_until(executor, lambda: subscription.get_publisher_count() > 0, options.timeout):
            print(f"no driver publishes {contract.topic(contract.JOINT_STATES)} within {options.timeout:g} s",
                  flush=True)
            return 2
        print("armed", flush=True)
        if not _spin_until(executor, lambda: bool(done), options.timeout):
            print(f"not moved within {options.timeout:g} s", flush=True)
            return 1
        return 0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
