"""Lockstep ticks per second: the driver against a pulse commander, and the whole suite from its bags."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rclpy
from rclpy.context import Context

from gaze_control.io.bags import read_ros_messages
from gaze_control.tools import bench_loop
from gaze_control.tools.bench.settings import BenchError, Scale
from gaze_control.tools.bringup import Suite
from gaze_control.tools.pulse import PulseCommander
from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor


def bag_tick_rate(bag: Path, sample_time: float) -> float:
    """Ticks of sim time per wall second over a lockstep run, from its bag.

    The joint states' stamps against the recorder's receive times (start-up and shutdown are outside).
    """
    stamps, received = [], []
    for message in read_ros_messages(bag, [contract.JOINT_STATES]):
        stamps.append(contract.stamp_to_ns(message.message.header.stamp))
        received.append(message.timestamp_ns)
    ticks = (stamps[-1] - stamps[0]) * 1e-9 / sample_time
    return ticks / ((received[-1] - received[0]) * 1e-9)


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


def driver_two_process_rate(plant: Path, seconds: float, executor: str, sample_time: float) -> float:
    """Lockstep ticks/s of the driver in its own process answered by a pulse commander in this one.

    Counted from the first answered sample on: the child's start and discovery stay outside the window.
    """
    suite = Suite([plant], lockstep=True, executor=executor)
    context = Context()
    rclpy.init(context=context)
    try:
        suite.start()
        commander = PulseCommander(bench_loop.PULSE, emit=lambda _line: None, context=context)
        spinner = make_executor(executor, context)
        spinner.add_node(commander)
        try:
            deadline = time.monotonic() + 30.0
            while not commander.rows:
                if time.monotonic() > deadline:
                    raise BenchError("the driver in its own process did not start ticking within 30 s")
                spinner.spin_once(timeout_sec=0.1)
            began, first = time.monotonic(), commander.rows[-1][0]
            while time.monotonic() < began + seconds:
                spinner.spin_once(timeout_sec=0.1)
            return (commander.rows[-1][0] - first) / sample_time / (time.monotonic() - began)
        finally:
            spinner.shutdown()
            commander.destroy_node()
    finally:
        suite.stop()
        rclpy.try_shutdown(context=context)


def driver_rates(plant: Path, scale: Scale, sample_time: float) -> list[Rate]:
    """The driver answered by the open-loop pulse commander: transport and simulator only."""
    rates = []
    for executor in ("events", "single"):
        rate = bench_loop.in_process_rate(plant, scale.driver_ticks, executor)
        rates.append(Rate(f"driver + pulse commander ({executor} executor)", "1", f"{rate:.0f}"))
    for executor in ("events", "single"):
        rate = driver_two_process_rate(plant, scale.driver_seconds, executor, sample_time)
        rates.append(Rate(f"driver + pulse commander ({executor} executor)", "2", f"{rate:.0f}"))
    return rates
