"""`gaze-pulse`: an open-loop current pulse into the head, printing the joint states it causes.

It answers every joint_states sample with a command (so the lockstep simulator advances): the
pulse current on each joint for the pulse's duration, 0 A before and after. It stops itself
after `--run-time` seconds of sim time.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Unpack

from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_control.tools.namespaces import add_namespace_option
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.runtime import run_nodes


@dataclass(frozen=True)
class Pulse:
    """An open-loop current pulse: currents per joint from `start` for `duration`, run and printed for `run_time`."""

    currents: Mapping[str, float]  # [A] per joint during the pulse
    start: float = 0.02  # [s]
    duration: float = 0.05  # [s]
    run_time: float = 0.5  # [s]
    print_period: float = 0.02  # [s]

    def current(self, joint: str, t: float) -> float:
        """The current [A] of `joint` at sim time `t` [s]."""
        return self.currents.get(joint, 0.0) if self.start <= t < self.start + self.duration else 0.0


class PulseCommander(Node):
    """Answers every joint_states sample with the pulse's currents and prints the joint states."""

    def __init__(self, pulse: Pulse, *, emit: Callable[[str], None] = print, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__("gaze_pulse", **in_head_namespace(kwargs))
        self._pulse = pulse
        self._emit = emit
        self._last_stamp: int | None = None
        self._next_print = 0.0
        self.rows: list[tuple[float, dict[str, contract.JointSample]]] = []
        self._pub = self.create_publisher(JointState, contract.CURRENT_COMMAND, contract.LOOP_QOS)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self._emit("   t [ms] " + "".join(f"| {j} [deg]  {j} I [A] " for j in JOINTS))

    def _on_sample(self, msg: JointState) -> None:
        stamp = contract.stamp_to_ns(msg.header.stamp)
        if stamp == self._last_stamp:
            return
        self._last_stamp = stamp
        t = stamp * 1e-9
        samples = contract.parse_joint_states(msg)
        self._pub.publish(contract.current_command_message(
            stamp, {joint: self._pulse.current(joint, t) for joint in JOINTS}))
        if t + 1e-12 >= self._next_print:
            self._next_print += self._pulse.print_period
            self.rows.append((t, samples))
            self._emit(f"{t * 1e3:9.1f} " + "".join(
                f"| {math.degrees(s.position):10.4f} {s.applied_current:9.3f}   " for s in samples.values()))
        if t >= self._pulse.run_time:
            self.context.try_shutdown()


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The `gaze-pulse` command line."""
    parser = argparse.ArgumentParser(prog="gaze-pulse", description=__doc__.splitlines()[0])
    for joint in JOINTS:
        parser.add_argument(f"--{joint}", type=float, default=2.0 if joint == JOINTS[0] else -2.0,
                            metavar="A", help=f"pulse current on {joint} [A]")
    parser.add_argument("--start", type=float, default=0.02, help="pulse start [s, sim time]")
    parser.add_argument("--duration", type=float, default=0.05, help="pulse length [s]")
    parser.add_argument("--run-time", type=float, default=0.5, help="stop after this much sim time [s]")
    add_namespace_option(parser, "the head to pulse")
    options, _ = parser.parse_known_args(argv)
    return options


def pulse_from_args(options: argparse.Namespace) -> Pulse:
    """The Pulse the options describe."""
    return Pulse({joint: getattr(options, joint) for joint in JOINTS}, options.start, options.duration,
                 options.run_time)


def main(argv: Sequence[str] | None = None) -> int:
    """`gaze-pulse`: run the pulse against a running simulator; the exit code."""
    argv = sys.argv if argv is None else list(argv)
    options = parse_args(argv[1:])
    pulse = pulse_from_args(options)
    return run_nodes([lambda: PulseCommander(pulse, namespace=options.namespace)],
                     args=argv[:1] + ["--ros-args", "-p", "use_sim_time:=true"])


if __name__ == "__main__":
    sys.exit(main())
