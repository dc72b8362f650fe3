"""Loop timing of the whole suite per process layout of `gaze-bringup`, real time and lockstep.

    python -m gaze_control.tools.bench.layouts [--seconds S] [--lockstep-seconds S] [--layout NAME=ARGS ...]

Each run starts `gaze-bringup` with the layout, and from this process records /head/joint_states
and /head/current_command into a bag while a target script (saccades, then a sine pursuit) runs.
The figures come from `gaze_msgs_py.loop_timing` twice: on the bag's receive times and on the
driver's own (its /diagnostics), which must agree. The load average is printed beside each run:
wall-clock numbers here depend on what else the machine does. Beside them, the CPU time the node
processes took per tick (Linux /proc): what a tick costs, whatever the load. `make bench` prints
this table too.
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
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from gaze_control.io.bags import BagRecorder, spin_until_quiet
from gaze_control.io.target_script import TargetScheduler, TargetScript, TargetStep, sine_script
from gaze_control.tools.bench.rates import bag_timing
from gaze_control.tools.bench.settings import BenchError, suite_params
from gaze_control.tools.config_files import config_file
from gaze_control.tools.processes import child_environment
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.loop_timing import LoopTiming
from gaze_msgs_py.runtime import make_executor

DRIVER_STATUS = f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, 'gaze_sim')}: driver"
LAYOUTS = {"composed (default)": [], "single": ["--layout", "single"], "isolated": ["--isolated"]}
# Lockstep holds tick 0 for the joint_states readers: the two estimators, gaze_vision, the recorder,
# the target script, and the bench's gate (see CommanderGate).
LOCKSTEP_READERS = 6


def load_average() -> str:
    """The 1, 5 and 15 min load averages, as printed beside every wall-clock number."""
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


@dataclass
class DriverView:
    """The driver's own account of a run, from its periodic diagnostics.

    Counted between the first report heard and the last, the stretch the bag covers too.
    """

    first: tuple[int, int] | None = None  # (receive time [ns], tick) of the first report
    last: tuple[int, int] | None = None
    first_values: dict[str, str] | None = None
    values: dict[str, str] | None = None  # the last report's

    def add(self, values: dict[str, str]) -> None:
        """One more report."""
        mark = (time.monotonic_ns(), int(values["tick"]))
        if self.first is None:
            self.first, self.first_values = mark, values
        self.last, self.values = mark, values

    def counted(self, key: str) -> int | None:
        """A running total's increase from the first report to the last."""
        if self.values is None or self.first_values is None or key not in self.values:
            return None
        return int(self.values[key]) - int(self.first_values[key])

    @property
    def late_rate(self) -> float:
        """Late commands over judged ticks, between the first report and the last."""
        late, judged = self.counted("late_commands"), self.counted("judged_ticks")
        return late / judged if late is not None and judged else math.nan

    @property
    def ticks_per_second(self) -> float:
        """Ticks between the first and the last report over the wall time between their arrivals."""
        if self.first is None or self.last is None or self.last[0] == self.first[0]:
            return math.nan
        return (self.last[1] - self.first[1]) / ((self.last[0] - self.first[0]) * 1e-9)

    def get(self, key: str) -> str:
        """A value of the last report, '?' if it had none."""
        return (self.values or {}).get(key, "?")


class CommanderGate:
    """Lockstep: tick 0 waits until the bench's recorder hears the commander, so the bag has every command.

    The driver waits for its joint_states readers only; a recorder that matched the controller's
    command publisher later (an isolated run under load: 2.6 s, 991 ticks, later) lacked the
    first commands and got the last 10 of them from the commander's history in one burst. The
    probe on current_command matches in the recorder's participant with the recorder's own
    subscription; once it has a publisher, the gate joins joint_states as the last awaited reader.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._probe: Subscription | None = node.create_subscription(
            JointState, contract.CURRENT_COMMAND, self._ignore, contract.LOOP_QOS, raw=True)
        self._gate: Subscription | None = None

    @staticmethod
    def _ignore(_msg: bytes) -> None:
        pass

    def poll(self) -> None:
        """Open the gate once the commander is heard."""
        if self._gate is None and self._probe is not None and self._probe.get_publisher_count() > 0:
            self._gate = self._node.create_subscription(JointState, contract.JOINT_STATES, self._ignore,
                                                        contract.LOOP_QOS, raw=True)

    def close(self) -> None:
        """Tick 0 is out: the gate and the probe are no longer needed (each would take every sample)."""
        for subscription in (self._probe, self._gate):
            if subscription is not None:
                self._node.destroy_subscription(subscription)
        self._probe = self._gate = None


def node_processes_cpu(bringup: int) -> float:
    """CPU time [s] the node processes of a bring-up (its children) have used so far; NaN without /proc."""
    total = 0
    try:
        children = Path(f"/proc/{bringup}/task/{bringup}/children").read_text().split()
        for child in children:
            fields = Path(f"/proc/{child}/stat").read_text().rpartition(")")[2].split()
            total += int(fields[11]) + int(fields[12])  # utime, stime [clock ticks]
    except (OSError, IndexError, ValueError):
        return math.nan
    return total / os.sysconf("SC_CLK_TCK")


@dataclass
class RunResult:
    """One layout's run: the bag's figures and the driver's."""

    layout: str
    mode: str
    bag: LoopTiming
    driver: DriverView
    load: str
    cpu_per_tick: float = math.nan  # [s] of the node processes, between the driver's first report and its last


def _bringup(layout: Sequence[str], lockstep: bool, log: Path, extra_params: Sequence[Path]) -> subprocess.Popen:
    params = [a for p in (suite_params(), config_file("head_3c.yaml"), *extra_params) for a in ("--params", str(p))]
    argv = [sys.executable, "-m", "gaze_control.tools.bringup", *params, *layout, *(["--lockstep"] if lockstep else [])]
    return subprocess.Popen(argv, stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_environment())


def run_layout(name: str, layout: Sequence[str], seconds: float, work: Path, *, lockstep: bool = False) -> RunResult:
    """The suite in `layout` for `seconds` of wall time (real time) or sim time (lockstep)."""
    bag = work / f"{name}-{'lockstep' if lockstep else 'real-time'}"
    log = bag.with_suffix(".log")
    extra = []
    if lockstep:  # hold tick 0 for the recorder and the script, and stop at the script's end
        gate = work / f"{bag.name}.yaml"
        gate.write_text(f"/**/gaze_sim:\n  ros__parameters:\n    wait_for_subscribers: {LOCKSTEP_READERS}\n"
                        f"    end_time: {seconds}\n")
        extra.append(gate)
    context = Context()
    rclpy.init(context=context)
    driver = DriverView()
    process: subprocess.Popen | None = None
    executor = make_executor("events", context)
    nodes: list[Node] = []
    try:
        recorder_node = Node("gaze_loop_bench_recorder", context=context, namespace=contract.DEFAULT_NAMESPACE)
        recorder = BagRecorder(recorder_node, bag, topics=[contract.JOINT_STATES, contract.CURRENT_COMMAND])
        commander_gate = CommanderGate(recorder_node) if lockstep else None

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                if status.name == DRIVER_STATUS:
                    driver.add(contract.status_values(status))
                    if process is not None and driver.last is not None:
                        cpu.append((driver.last[1], node_processes_cpu(process.pid)))

        recorder_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, on_diagnostics,
                                          contract.DIAGNOSTICS_QOS)
        cpu: list[tuple[int, float]] = []  # (tick, CPU time) at the driver's reports
        scheduler = TargetScheduler(workload(seconds), context=context)
        nodes += [recorder_node, scheduler]
        for node in nodes:
            executor.add_node(node)
        process = _bringup(layout, lockstep, log, extra)
        deadline = time.monotonic() + 60.0
        while recorder.counts[contract.topic(contract.JOINT_STATES)] == 0:
            if process.poll() is not None or time.monotonic() > deadline:
                raise BenchError(f"{name}: no joint states within 60 s:\n{log.read_text()}")
            if commander_gate is not None:
                commander_gate.poll()
            executor.spin_once(timeout_sec=0.1)
        if commander_gate is not None:
            commander_gate.close()
        end = time.monotonic() + seconds
        while (scheduler.now_ns < seconds * 1e9) if lockstep else (time.monotonic() < end):
            if process.poll() is not None:
                raise BenchError(f"{name}: the bring-up exited ({process.returncode}):\n{log.read_text()}")
            if time.monotonic() > end + 600.0:
                raise BenchError(f"{name}: lockstep run not done within 600 s")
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
    ticks = cpu[-1][0] - cpu[0][0] if cpu else 0
    per_tick = (cpu[-1][1] - cpu[0][1]) / ticks if ticks > 0 else math.nan
    return RunResult(name, "lockstep" if lockstep else "real time", bag_timing(bag), driver, load, per_tick)


def _ms(value: float) -> str:
    return f"{value * 1e3:.2f}"


def table(results: Sequence[RunResult]) -> str:
    """The runs as a Markdown table: the bag's figures beside the driver's."""
    lines = ["| layout | mode | ticks/s (bag / driver) | late commands (bag / driver) | late rate (bag / driver) | "
             "latency p50 / p99 / max [ms] (bag) | overrun fault | CPU per tick [ms] | load average |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        b, d = r.bag, r.driver
        lines.append(
            f"| {r.layout} | {r.mode} | {b.ticks_per_second:.0f} / {d.ticks_per_second:.0f} | "
            f"{b.late} of {b.ticks} / {d.counted('late_commands')} of {d.counted('judged_ticks')} | "
            f"{b.late_rate:.4f} / {d.late_rate:.4f} | "
            f"{_ms(b.latency_p50)} / {_ms(b.latency_p99)} / {_ms(b.latency_max)} | "
            f"{d.get('overrun_fault')} | {_ms(r.cpu_per_tick)} | {r.load} |")
    return "\n".join(lines)


def layout_runs(seconds: float, lockstep_seconds: float, work: Path,
                layouts: dict[str, list[str]] | None = None) -> list[RunResult]:
    """Every layout in real time for `seconds`, then in lockstep for `lockstep_seconds` of sim time."""
    layouts = LAYOUTS if layouts is None else layouts
    results = [run_layout(name, args, seconds, work) for name, args in layouts.items()]
    return results + [run_layout(name, args, lockstep_seconds, work, lockstep=True) for name, args in layouts.items()]


def layout_section(results: Sequence[RunResult]) -> str:
    """The bench's section on the process layouts."""
    return "\n".join([
        "## The whole suite per process layout of `gaze-bringup` (real time at 1 kHz, and lockstep)", "",
        "Saccades of both joints, then a sine pursuit; this process records /head/joint_states and "
        "/head/current_command. Figures by `gaze_msgs_py.loop_timing`: from the bag's receive times, and the "
        "driver's own from its /diagnostics. Late: the command of sample k not at the driver when it advances "
        "to tick k+1+delay. Latency: joint_states of sample k out -> its command in.", "",
        table(results), ""])


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.layouts",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="wall time of each real-time run")
    parser.add_argument("--lockstep-seconds", type=float, default=10.0, help="sim time of each lockstep run")
    parser.add_argument("--layout", action="append", metavar="NAME=ARGS",
                        help="a layout as NAME=bring-up args (repeat); default: " + ", ".join(LAYOUTS))
    parser.add_argument("--out", type=Path, help="keep the bags here")
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the table, 0; 2 on a suite error (printed)."""
    options = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    layouts = LAYOUTS if not options.layout else {
        name: args.split() for name, _, args in (entry.partition("=") for entry in options.layout)}
    print(f"load average at the start: {load_average()}", flush=True)
    with tempfile.TemporaryDirectory(prefix="gaze_loop_bench_") as scratch:
        work = options.out or Path(scratch)
        work.mkdir(parents=True, exist_ok=True)
        try:
            results = layout_runs(options.seconds, options.lockstep_seconds, work, layouts)
        except GazeError as error:
            print(f"layouts: {error}", file=sys.stderr)
            return 2
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
