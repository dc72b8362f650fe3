"""Loop benchmark: lockstep ticks per second and real-time late-command rate (prints numbers).

The driver is answered by the open-loop pulse commander, so this measures the transport and the
simulator, not the estimators or controllers.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.parameter import Parameter

from gaze_control.tools.bringup import Suite
from gaze_control.tools.pulse import Pulse, PulseCommander
from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim

PULSE = Pulse({"pan": 1.0, "tilt": -1.0}, run_time=1e9)


def _driver_values(statuses: Sequence[DiagnosticStatus]) -> dict[str, str]:
    for status in reversed(statuses):
        if status.name == "gaze_sim: driver":
            return {kv.key: kv.value for kv in status.values}
    return {}


def in_process_rate(params: Path, ticks: int, executor: str) -> float:
    """Lockstep ticks/s of the driver and the pulse commander on one executor, over `ticks` ticks."""
    context = Context()
    rclpy.init(context=context)
    try:
        sim = GazeSim(context=context, cli_args=["--ros-args", "--params-file", str(params)],
                      parameter_overrides=[Parameter("lockstep", value=True)])
        commander = PulseCommander(PULSE, emit=lambda line: None, context=context)
        spinner = make_executor(executor, context)
        spinner.add_node(sim)
        spinner.add_node(commander)
        start = time.perf_counter()
        while sim.tick < ticks:
            spinner.spin_once(timeout_sec=1.0)
        rate = sim.tick / (time.perf_counter() - start)
        spinner.shutdown()
        commander.destroy_node()
        sim.destroy_node()
        return rate
    finally:
        rclpy.try_shutdown(context=context)


def multi_process(params: Path, seconds: float, lockstep: bool, executor: str) -> dict[str, str]:
    """Run the driver in its own process for `seconds`, answered from here; its last diagnostics."""
    suite = Suite([params], lockstep=lockstep, executor=executor)
    context = Context()
    rclpy.init(context=context)
    statuses: list[DiagnosticStatus] = []

    def on_diagnostics(msg: DiagnosticArray) -> None:
        statuses.extend(msg.status)

    try:
        suite.start()
        commander = PulseCommander(PULSE, emit=lambda line: None, context=context)
        commander.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diagnostics, contract.DIAGNOSTICS_QOS)
        spinner = make_executor(executor, context)
        spinner.add_node(commander)
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            spinner.spin_once(timeout_sec=0.1)
        spinner.shutdown()
        commander.destroy_node()
    finally:
        suite.stop()
        rclpy.try_shutdown(context=context)
    return _driver_values(statuses)


def main(argv: Sequence[str] | None = None) -> None:
    """Print the rates: lockstep in one and two processes, and real time late commands."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", type=Path, default=Path("config/head_3c.yaml"))
    parser.add_argument("--seconds", type=float, default=10.0, help="wall time of each multi-process run")
    options = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    params = options.params.resolve()
    for executor in ("single", "events"):
        rate = in_process_rate(params, 5000, executor)
        print(f"lockstep, driver + commander in one process ({executor} executor): {rate:8.0f} ticks/s")
    for executor in ("single", "events"):
        values = multi_process(params, options.seconds, lockstep=True, executor=executor)
        print(f"lockstep, driver and commander in two processes ({executor}): "
              f"{values.get('ticks_per_second', '?')} ticks/s")
    for executor in ("single", "events"):
        values = multi_process(params, options.seconds, lockstep=False, executor=executor)
        print(f"real time at 1 kHz, two processes ({executor}): {values.get('tick', '?')} ticks, "
              f"late commands {values.get('late_ticks', '?')} (rate {values.get('late_rate', '?')})")


if __name__ == "__main__":
    main()
