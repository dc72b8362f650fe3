"""What the ROS plumbing of one lockstep tick costs alone: the suite's messages between trivial nodes.

    python -m gaze_control.tools.bench.plumbing [--ticks N] [--remote]

Five nodes in this process on the events executor, with the loop's topics, QoS and serialized
messages (gaze_msgs_py.cdr) as the suite sends them each tick: the driver's joint_states to three
readers (the estimators, gaze_vision), the state estimate to the controller, its current command
to the driver and its controller_mode to no one; every callback does nothing else. The driver's
next tick goes out when the command arrives, as in lockstep. `--remote`: a reader of joint_states
and current_command in a child process too (as the bench's recorder reads them). Prints the CPU
time of this process's thread per tick and ticks per second, with the load average beside them:
what a tick of the suite pays for its messages whatever its nodes compute. The topics are in a
namespace of their own, so a suite running on the domain is not disturbed.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from collections.abc import Sequence

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Int8MultiArray

from gaze_control.tools.bench.settings import load_average
from gaze_control.tools.processes import child_environment
from gaze_msgs_py import contract
from gaze_msgs_py.discovery import use_short_lease
from gaze_msgs_py.runtime import DEFAULT_EXECUTOR, make_executor, signal_on_parent_death

NAMESPACE = "/gaze_plumbing_bench"
_SAMPLES = {"pan": contract.JointSample(0.1, 1.5), "tilt": contract.JointSample(-0.2, -2.0)}
_ESTIMATES = {"pan": contract.JointEstimate(0.1, 0.5, 0.01), "tilt": contract.JointEstimate(-0.2, -0.3, 0.02)}
_CURRENTS = {"pan": 1.0, "tilt": -1.0}
_MODES = b"\x00\x01\x00\x00" + bytes(12)  # an Int8MultiArray, serialized: empty layout, no data
_MATCH_TIMEOUT = 10.0  # [s] for the readers to match
_MODULE = "gaze_control.tools.bench.plumbing"  # the child of --remote runs it too


class _Driver(Node):
    """Publishes a joint_states sample, and the next once its command came, `ticks` times."""

    def __init__(self, context: Context, ticks: int) -> None:
        super().__init__("driver", namespace=NAMESPACE, context=context)
        self.ticks, self.tick = ticks, 0
        self.states = self.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
        self.create_subscription(JointState, contract.CURRENT_COMMAND, self._on_command, contract.LOOP_QOS, raw=True)

    def publish(self) -> None:
        """The present tick's sample."""
        self.states.publish(contract.joint_states_cdr(self.tick * 1_000_000, _SAMPLES))

    def _on_command(self, _data: bytes) -> None:
        self.tick += 1
        if self.tick < self.ticks:
            self.publish()
        else:
            self.context.try_shutdown()  # ends the executor's spin


class _Reader(Node):
    """A reader of joint_states; the state estimator's also publishes a state estimate per sample."""

    def __init__(self, context: Context, name: str, *, estimates: bool = False) -> None:
        super().__init__(name, namespace=NAMESPACE, context=context)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS, raw=True)
        self._out = self.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS) if estimates else None

    def _on_sample(self, _data: bytes) -> None:
        if self._out is not None:
            self._out.publish(contract.state_estimate_cdr(1_000_000, _ESTIMATES))


class _Controller(Node):
    """A command and a controller_mode per state estimate."""

    def __init__(self, context: Context) -> None:
        super().__init__("controller", namespace=NAMESPACE, context=context)
        self.create_subscription(JointState, contract.STATE_ESTIMATE, self._on_state, contract.LOOP_QOS, raw=True)
        self._command = self.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        self._mode = self.create_publisher(Int8MultiArray, contract.CONTROLLER_MODE, contract.LOOP_QOS)

    def _on_state(self, _data: bytes) -> None:
        self._command.publish(contract.current_command_cdr(1_000_000, _CURRENTS))
        self._mode.publish(_MODES)


def remote_reader() -> None:
    """The child of `--remote`: reads joint_states and current_command until it is killed."""
    rclpy.init()
    node = Node("remote_reader", namespace=NAMESPACE)
    for name in (contract.JOINT_STATES, contract.CURRENT_COMMAND):
        node.create_subscription(JointState, name, lambda _data: None, contract.LOOP_QOS, raw=True)
    executor = make_executor(DEFAULT_EXECUTOR)  # the suite's
    executor.add_node(node)
    executor.spin()


def run(ticks: int, remote: bool) -> tuple[float, float]:
    """CPU time [s] of this thread per tick and ticks per second, over `ticks` ticks."""
    child = subprocess.Popen([sys.executable, "-m", _MODULE, "--reader"], env=child_environment(),
                             preexec_fn=signal_on_parent_death) if remote else None
    context = Context()
    rclpy.init(context=context)
    try:
        driver = _Driver(context, ticks)
        nodes = [driver, _Reader(context, "state_estimator", estimates=True), _Reader(context, "parameter_estimator"),
                 _Reader(context, "gaze_vision"), _Controller(context)]
        executor = make_executor(DEFAULT_EXECUTOR, context)
        for node in nodes:
            executor.add_node(node)
        readers = 3 + (child is not None)
        deadline = time.monotonic() + _MATCH_TIMEOUT
        while driver.states.get_subscription_count() < readers:
            if child is not None and child.poll() is not None:
                raise RuntimeError(f"the remote reader ended at once (exit code {child.returncode})")
            if time.monotonic() > deadline:
                raise TimeoutError(f"{readers} readers of joint_states did not match within {_MATCH_TIMEOUT} s")
            executor.spin_once(timeout_sec=0.05)
        wall, cpu = time.monotonic(), time.thread_time()
        driver.publish()
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        return (time.thread_time() - cpu) / ticks, ticks / (time.monotonic() - wall)
    finally:
        context.try_shutdown()
        if child is not None:
            child.kill()  # its executor's spin never returns to Python: no signal handler of its would run
            child.wait()


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: one line of figures, 0."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.plumbing",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20000, help="ticks to time (default 20000)")
    parser.add_argument("--remote", action="store_true", help="and a reader of two topics in another process")
    parser.add_argument("--reader", action="store_true", help=argparse.SUPPRESS)  # the child of --remote
    options = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_short_lease(os.environ)  # the suite's Fast DDS profile, as every node of it runs with
    if options.reader:
        remote_reader()
        return 0
    per_tick, rate = run(options.ticks, options.remote)
    where = "with a reader in another process" if options.remote else "in one process"
    print(f"plumbing {where}: {per_tick * 1e6:.1f} us CPU per tick, {rate:.0f} ticks/s, "
          f"load average {load_average()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
