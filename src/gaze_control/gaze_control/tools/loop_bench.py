"""Loop timing of the whole suite per process layout: real time and lockstep (prints numbers).

    python -m gaze_control.tools.loop_bench [--seconds S] [--layout NAME ...] [--lockstep-seconds S]

Each run starts `gaze-bringup` with the layout, and from this process records /head/joint_states
and /head/current_command into a bag while a target script (saccades, then a sine pursuit) runs.
The figures come from `gaze_msgs_py.loop_timing` twice: on the bag's receive times and on the
driver's own (its /diagnostics), which must agree. The load average is printed beside each run:
wall-clock numbers here depend on what else the machine does.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.node import Node

from gaze_control.io.bags import BagRecorder, read_ros_messages, spin_until_quiet
from gaze_control.io.target_script import TargetScheduler, TargetScript, TargetStep, sine_script
from gaze_control.tools.processes import child_environment
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.loop_timing import LoopTiming, loop_timing
from gaze_msgs_py.runtime import make_executor

REPO = Path(__file__).resolve().parents[4]
PARAMS = (REPO / "config" / "suite.yaml", REPO / "config" / "head_3c.yaml")
SAMPLE_NS = 1_000_000
DELAY = 1  # actuation_delay of the configs
DRIVER_STATUS = "gaze_sim: driver"


class LoopBenchError(GazeError):
    pass


def load_average() -> str:
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def workload(seconds: float) -> TargetScript:
    """Saccades of pan and tilt between +-10 deg every 0.4 s for half the run, then a sine pursuit."""
    steps: list[TargetStep] = []
    t = 0.2
    while t < seconds / 2:
        sign = 1.0 if len(steps) % 2 else -1.0
        steps.append(TargetStep(t, {j: GazeTarget(sign * math.radians(10.0)) for j in contract.JOINTS}))
        t += 0.4
    pursuit = sine_script("pan", start=t, amplitude=math.radians(20.0), frequency=0.5,
                          periods=max(1, int((seconds - t) * 0.5)))
    return TargetScript((*steps, *pursuit.steps), seconds)


def bag_timing(bag: Path) -> LoopTiming:
    """The run's timing as the recorder saw it: receive times of the samples and of their commands."""
    samples: dict[int, int] = {}
    commands: dict[int, int] = {}
    for message in read_ros_messages(bag, [contract.JOINT_STATES, contract.CURRENT_COMMAND]):
        index = contract.sample_index(message.message.header.stamp, SAMPLE_NS)
        seen = samples if message.topic == contract.JOINT_STATES else commands
        seen.setdefault(index, message.timestamp_ns)
    return loop_timing(samples, commands, DELAY)


@dataclass
class RunResult:
    layout: str
    mode: str
    bag: LoopTiming
    driver: dict[str, str]
    load: str


def _bringup(layout: Sequence[str], lockstep: bool, log: Path, extra_params: Sequence[Path]) -> subprocess.Popen:
    params = [a for p in (*PARAMS, *extra_params) for a in ("--params", str(p))]
    argv = [sys.executable, "-m", "gaze_control.tools.bringup", *params, *layout, *(["--lockstep"] if lockstep else [])]
    return subprocess.Popen(argv, stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_environment())


def run_layout(name: str, layout: Sequence[str], seconds: float, work: Path, *, lockstep: bool = False) -> RunResult:
    """The suite in `layout` for `seconds` of wall time (real time) or sim time (lockstep)."""
    bag = work / f"{name}-{'lockstep' if lockstep else 'real-time'}"
    log = bag.with_suffix(".log")
    extra = []
    if lockstep:  # hold tick 0 for the recorder and the script, and stop at the script's end
        gate = work / f"{bag.name}.yaml"
        gate.write_text(f"gaze_sim:\n  ros__parameters:\n    wait_for_subscribers: 4\n    end_time: {seconds}\n")
        extra.append(gate)
    context = Context()
    rclpy.init(context=context)
    driver: dict[str, str] = {}
    process: subprocess.Popen | None = None
    executor = make_executor("events", context)
    nodes: list[Node] = []
    try:
        recorder_node = Node("gaze_loop_bench_recorder", context=context)
        recorder = BagRecorder(recorder_node, bag, topics=[contract.JOINT_STATES, contract.CURRENT_COMMAND])

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.name == DRIVER_STATUS:
                    driver.clear()
                    driver.update({kv.key: kv.value for kv in status.values})

        recorder_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diagnostics,
                                          contract.DIAGNOSTICS_QOS)
        scheduler = TargetScheduler(workload(seconds), context=context)
        nodes += [recorder_node, scheduler]
        for node in nodes:
            executor.add_node(node)
        process = _bringup(layout, lockstep, log, extra)
        deadline = time.monotonic() + 60.0
        while recorder.counts[contract.JOINT_STATES] == 0:
            if process.poll() is not None or time.monotonic() > deadline:
                raise LoopBenchError(f"{name}: no joint states within 60 s:\n{log.read_text()}")
            executor.spin_once(timeout_sec=0.1)
        end = time.monotonic() + seconds
        while (scheduler.now_ns < seconds * 1e9) if lockstep else (time.monotonic() < end):
            if process.poll() is not None:
                raise LoopBenchError(f"{name}: the bring-up exited ({process.returncode}):\n{log.read_text()}")
            if time.monotonic() > end + 600.0:
                raise LoopBenchError(f"{name}: lockstep run not done within 600 s")
            executor.spin_once(timeout_sec=0.1)
        load = load_average()
        process.send_signal(signal.SIGINT)
        spin_until_quiet(executor, recorder)
        recorder.close()
    finally:
        if process is not None and process.poll() is None:
            process.send_signal(signal.SIGINT)
            try:
                process.wait(timeout=20)
            except subprocess.TimeoutExpired:
                process.kill()
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    return RunResult(name, "lockstep" if lockstep else "real time", bag_timing(bag), dict(driver), load)


def _ms(value: float) -> str:
    return f"{value * 1e3:.2f}"


def table(results: Sequence[RunResult]) -> str:
    lines = ["| layout | mode | ticks/s (bag / driver) | late commands (bag / driver) | late rate (bag) | "
             "latency p50 / p99 / max [ms] (bag) | driver p99 [ms] | overrun | load average |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        b, d = r.bag, r.driver
        lines.append(
            f"| {r.layout} | {r.mode} | {b.ticks_per_second:.0f} / {d.get('ticks_per_second', '?')} | "
            f"{b.late} of {b.ticks} / {d.get('late_ticks', d.get('late_commands', '?'))} | {b.late_rate:.4f} | "
            f"{_ms(b.latency_p50)} / {_ms(b.latency_p99)} / {_ms(b.latency_max)} | "
            f"{d.get('latency_p99_ms', '-')} | {d.get('overrun_fault', '?')} | {r.load} |")
    return "\n".join(lines)


LAYOUTS = {"composed": [], "isolated": ["--isolated"], "in-process": ["--in-process"]}


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.loop_bench", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="wall time of each real-time run")
    parser.add_argument("--lockstep-seconds", type=float, default=10.0, help="sim time of each lockstep run")
    parser.add_argument("--layout", action="append", metavar="NAME=ARGS",
                        help="a layout as NAME=bring-up args (repeat); default: " + ", ".join(LAYOUTS))
    parser.add_argument("--out", type=Path, help="keep the bags here")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    options = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    layouts = LAYOUTS if not options.layout else {
        name: args.split() for name, _, args in (entry.partition("=") for entry in options.layout)}
    print(f"load average at the start: {load_average()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="gaze_loop_bench_") as scratch:
        work = options.out or Path(scratch)
        work.mkdir(parents=True, exist_ok=True)
        results = []
        try:
            for name, args in layouts.items():
                results.append(run_layout(name, args, options.seconds, work))
                print(table(results[-1:]).splitlines()[-1], flush=True)
            for name, args in layouts.items():
                results.append(run_layout(name, args, options.lockstep_seconds, work, lockstep=True))
                print(table(results[-1:]).splitlines()[-1], flush=True)
        except GazeError as error:
            print(f"loop_bench: {error}", file=sys.stderr)
            return 2
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
