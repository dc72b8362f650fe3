"""Helpers for the integration tests (importable: test/ is on pytest's pythonpath)."""

from __future__ import annotations

import re
import signal
import subprocess
import time
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeAlias, TypeVar

import pytest

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.executors import Executor
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from gaze_msgs_py.contract import JointSample

# A stand-in controller's answer to one sample: currents [A] by joint from (time [s], samples by joint).
Policy: TypeAlias = "Callable[[float, dict[str, JointSample]], Mapping[str, float]]"


def spin_until(executor: Executor, condition: Callable[[], bool], timeout: float = 20.0, what: str = "") -> None:
    """Spin until `condition()` holds; fail (never hang) when `timeout` wall seconds pass first.

    The failure names what was waited for: `what`, or else where the condition is written.
    """
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            code = getattr(condition, "__code__", None)
            where = f"the condition at {Path(code.co_filename).name}:{code.co_firstlineno}" if code else repr(condition)
            pytest.fail(f"{what or where} not reached within {timeout} s")
        executor.spin_once(timeout_sec=0.05)


class _Spinning(Protocol):
    """A test's own node and the executor that spins it."""

    node: Node
    executor: Executor


Spinning = TypeVar("Spinning", bound=_Spinning)


@contextmanager
def on_the_suite_domain(make: Callable[[], Spinning], child_env: Mapping[str, str],
                        monkeypatch: pytest.MonkeyPatch) -> Iterator[Spinning]:
    """`make()` on the domain the suite's processes use (child_env's), its executor and node ended after."""
    monkeypatch.setenv("ROS_DOMAIN_ID", child_env["ROS_DOMAIN_ID"])
    spinning = make()
    try:
        yield spinning
    finally:
        spinning.executor.shutdown()
        spinning.node.destroy_node()


def wait_for_log(log: Path, pattern: str, process: subprocess.Popen, timeout: float = 20.0) -> re.Match:
    """The first match of `pattern` in the log of `process`; fail if it ends, or `timeout` passes, without it."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        match = re.search(pattern, log.read_text())
        if match:
            return match
        if process.poll() is not None and not re.search(pattern, log.read_text()):
            pytest.fail(f"{Path(str(process.args[0])).name} exited ({process.returncode}) before printing "
                        f"{pattern!r}:\n{log.read_text()}")
        time.sleep(0.05)
    pytest.fail(f"{pattern!r} not printed within {timeout} s:\n{log.read_text()}")


def interrupt(process: subprocess.Popen, log: Path, timeout: float = 30.0) -> int:
    """SIGINT, then the exit code; a process still there after `timeout` is killed (never left running) and fails."""
    process.send_signal(signal.SIGINT)
    try:
        return process.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        name = Path(str(process.args[0])).name
        pytest.fail(f"{name} (pid {process.pid}) did not stop within {timeout} s of SIGINT:\n{log.read_text()}")


class Commander:
    """A stand-in controller: answers every joint_states sample with `policy(t, samples)`.

    It records every sample (stamp, positions, applied currents) and every diagnostic status.
    """

    def __init__(self, context: Context, policy: Policy, namespace: str | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.node import Node
        from sensor_msgs.msg import JointState

        from gaze_msgs_py import contract

        self.node = Node("commander", context=context, namespace=namespace or contract.DEFAULT_NAMESPACE)
        self.policy = policy
        self.answering = True
        self.samples: list[tuple[int, dict]] = []
        self.statuses: list = []
        self._contract = contract
        self._pub = self.node.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS,
                                      lambda msg: self.statuses.extend(msg.status), contract.DIAGNOSTICS_QOS)

    def _on_sample(self, msg: JointState) -> None:
        stamp = self._contract.stamp_to_ns(msg.header.stamp)
        samples = self._contract.parse_joint_states(msg)
        self.samples.append((stamp, samples))
        if self.answering:
            currents = self.policy(stamp * 1e-9, samples)
            self._pub.publish(self._contract.current_command_message(stamp, currents))

    def trace(self) -> list[tuple[int, tuple[float, ...], tuple[float, ...]]]:
        return [(stamp, tuple(s.position for s in samples.values()), tuple(s.applied_current for s in samples.values()))
                for stamp, samples in self.samples]

    def status_messages(self, name: str) -> list[str]:
        return [status.message for status in self.statuses if status.name == name]
