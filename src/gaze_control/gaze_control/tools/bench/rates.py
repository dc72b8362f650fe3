"""Loop rates: the driver against a pulse commander, and any run's timing from its bag.

Every figure comes from the one computation, `gaze_msgs_py.loop_timing`: ticks per second, late
commands, latency percentiles from when each sample and its command were seen.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gaze_control.io.bags import read_ros_messages
from gaze_control.tools.bench.settings import BenchError, Scale
from gaze_control.tools.bringup import SUITE, Suite
from gaze_control.tools.pulse import Pulse, PulseCommander
from gaze_msgs_py import contract
from gaze_msgs_py.loop_timing import LoopTiming, loop_timing
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim

SAMPLE_NS = 1_000_000  # sample_time of the configs
DELAY = 1  # actuation_delay of the configs
PULSE = Pulse({"pan": 1.0, "tilt": -1.0}, run_time=1e9)
DRIVER = tuple(entry for entry in SUITE if entry.name == "gaze_sim")


def bag_timing(bag: Path) -> LoopTiming:
    """A run's timing as its recorder saw it: receive times of the samples and of their commands."""
    samples: dict[int, int] = {}
    commands: dict[int, int] = {}
    topics = [contract.topic(contract.JOINT_STATES), contract.topic(contract.CURRENT_COMMAND)]
    for message in read_ros_messages(bag, topics):
        msg = cast(JointState, message.message)  # read_ros_messages decodes into the topic's rclpy type
        index = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), SAMPLE_NS)
        seen = samples if message.topic == topics[0] else commands
        seen.setdefault(index, message.timestamp_ns)
    return loop_timing(samples, commands, DELAY)


@dataclass(frozen=True)
class Rate:
    """One row of the rate table."""

    loop: str
    processes: str
    ticks_per_second: str  # as measured, or a range


def _spread(values: Sequence[float]) -> str:
    if len(values) == 1:
        return f"{values[0]:.0f}"
    return f"{np.mean(values):.0f} (runs {min(values):.0f}-{max(values):.0f})"


class _Watch:
    """Receive times of the samples and of the commands on `node`, for loop_timing."""

    def __init__(self, node: Node) -> None:
        self.samples: dict[int, int] = {}
        self.commands: dict[int, int] = {}
        node.create_subscription(JointState, contract.JOINT_STATES, lambda m: self._seen(self.samples, m),
                                 contract.LOOP_QOS)
        node.create_subscription(JointState, contract.CURRENT_COMMAND, lambda m: self._seen(self.commands, m),
                                 contract.LOOP_QOS)

    @staticmethod
    def _seen(into: dict[int, int], msg: JointState) -> None:
        into.setdefault(contract.sample_index(contract.stamp_to_ns(msg.header.stamp), SAMPLE_NS), time.time_ns())

    def timing(self) -> LoopTiming:
        return loop_timing(self.samples, self.commands, DELAY)


def driver_rate(plant: Path, seconds: float, executor: str, *, separate: bool) -> LoopTiming:
    """Lockstep: the driver alone (in this process, or in its own) answered by the pulse commander here.

    Only the driver: the rest of the suite is not started (it would answer and load the cores too).
    """
    context = Context()
    rclpy.init(context=context)
    suite = Suite([plant], lockstep=True, executor=executor, entries=DRIVER)
    nodes: list[Node] = []
    spinner = make_executor(executor, context)
    try:
        if separate:
            suite.start()
        else:
            nodes.append(GazeSim(context=context, cli_args=["--ros-args", "--params-file", str(plant)],
                                 parameter_overrides=[Parameter("lockstep", value=True)]))
        commander = PulseCommander(PULSE, emit=lambda _line: None, context=context)
        watch = _Watch(commander)
        nodes.append(commander)
        for node in nodes:
            spinner.add_node(node)
        deadline = time.monotonic() + 30.0
        while not watch.samples:
            if time.monotonic() > deadline:
                raise BenchError("the driver did not start ticking within 30 s")
            spinner.spin_once(timeout_sec=0.1)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            spinner.spin_once(timeout_sec=0.1)
        return watch.timing()
    finally:
        spinner.shutdown()
        for node in nodes:
            node.destroy_node()
        suite.stop()
        rclpy.try_shutdown(context=context)


def driver_rates(plant: Path, scale: Scale) -> list[Rate]:
    """The driver answered by the open-loop pulse commander: transport and simulator only."""
    rates = []
    for separate in (False, True):
        for executor in ("events", "single"):
            timing = driver_rate(plant, scale.driver_seconds, executor, separate=separate)
            rates.append(Rate(f"driver + pulse commander ({executor} executor)", "2" if separate else "1",
                              f"{timing.ticks_per_second:.0f}"))
    return rates
