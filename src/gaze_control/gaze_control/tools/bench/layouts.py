"""Loop timing of the whole suite per process layout of `gaze-bringup`, real time and lockstep.

    python -m gaze_control.tools.bench.layouts [--seconds S] [--lockstep-seconds S] [--layout NAME=ARGS ...]

Each run starts `gaze-bringup` with the layout, and from this process records /head/joint_states
and /head/current_command into a bag while a target script (saccades, then a sine pursuit) runs;
tick 0 waits for this process's readers and the driver stops at the script's end, in real time as
in lockstep. The figures come from `gaze_msgs_py.loop_timing` twice: on the bag's receive times
and on the driver's own (the running totals of its last /diagnostics report), which must agree.
In real time this process runs SCHED_FIFO one below the loop's priority, as the fault suite's
recorder: at normal priority beside five real-time processes its recorder got 9,760-16,643 of
60,000 samples. A bag that still lacks samples says so, and its late rate is not given (a command
the recorder lost would count as late). The load average is printed beside each run: wall-clock
numbers here depend on what else the machine does. Beside them, the CPU time the node processes
took per tick (Linux /proc): what a tick costs, whatever the load. `make bench` prints this table too.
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
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.subscription import Subscription
from sensor_msgs.msg import JointState

from gaze_control.io.bags import BagRecorder, spin_until_quiet
from gaze_control.io.target_script import TargetScheduler, TargetScript, TargetStep, sine_script
from gaze_control.tools.bench.rates import bag_timing
from gaze_control.tools.bench.settings import BenchError, load_average, suite_params
from gaze_control.tools.bringup import DEFAULT_PRIORITY
from gaze_control.tools.config_files import config_file
from gaze_control.tools.processes import child_environment
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.loop_timing import LoopTiming, TimingCounters
from gaze_msgs_py.runtime import (
    loop_cpus,
    make_executor,
    request_cpus,
    request_normal_scheduling,
    request_realtime_priority,
)

DRIVER_STATUS = f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, 'gaze_sim')}: driver"
LAYOUTS = {"composed (default)": [], "single": ["--layout", "single"], "isolated": ["--isolated"]}
# Tick 0 waits for the joint_states readers: the two estimators, gaze_vision, the recorder, the
# target script, and the bench's gate (see CommanderGate).
AWAITED_READERS = 6
# Real time: this process (recorder, diagnostics reader, target script) one below the loop's nodes.
BENCH_PRIORITY = DEFAULT_PRIORITY - 1
# Lockstep: the bring-up's CPU and this recorder's (bench_scheduling), as this process started.
LOCKSTEP_PLACEMENT = (loop_cpus(True), loop_cpus(False))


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
    """The driver's own account of a run: the running totals of the last of its reports heard.

    The totals count from the driver's first command on (gaze_msgs_py.loop_timing.TimingCounters),
    so reports lost or heard late lose nothing. Beside each report, the CPU time of the bring-up's
    node processes so far.
    """

    bringup: subprocess.Popen | None = None
    values: dict[str, str] | None = None  # the last report's
    cpu: list[tuple[int, float]] = field(default_factory=list)  # (tick, CPU time [s]) at the reports heard

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        """A /diagnostics message: the driver's report, if it has one."""
        for status in msg.status:
            if status.name == DRIVER_STATUS:
                self.values = contract.status_values(status)
                if self.bringup is not None:
                    self.cpu.append((int(self.values["tick"]), node_processes_cpu(self.bringup.pid)))

    @property
    def timing(self) -> LoopTiming:
        """The run as the driver judged it."""
        counters = TimingCounters.from_values(self.values or {})
        return (counters or TimingCounters()).since()

    @property
    def cpu_per_tick(self) -> float:
        """CPU time [s] of the node processes per tick, between the first report heard and the last; NaN without."""
        if not self.cpu:
            return math.nan
        ticks = self.cpu[-1][0] - self.cpu[0][0]
        used = self.cpu[-1][1] - self.cpu[0][1]  # less where a node process had ended by the last report
        return used / ticks if ticks > 0 and used >= 0.0 else math.nan

    def get(self, key: str) -> str:
        """A value of the last report, '?' if it had none."""
        return (self.values or {}).get(key, "?")


class CommanderGate:
    """Tick 0 waits until the bench's recorder hears the commander, so both views time the same run.

    The lockstep recorder itself now holds its acknowledgements until it has heard every publisher
    it records (BagRecorder), so its bag has every command either way; but that hold comes after
    tick 0 (isolated: about 2 s), which the driver judges and the bag does not (its sample went out
    before the first command): the driver then read 568 ticks/s where the bag read 736. Held before
    tick 0, both read 636. The probe on current_command matches in the recorder's participant with
    the recorder's own subscription; once it has a publisher, the gate joins joint_states as the
    last awaited reader.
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


def cpu_seconds(stat: Path) -> float:
    """The CPU time [s] (user and system) of a process or thread so far, from its /proc `stat` file."""
    fields = stat.read_text().rpartition(")")[2].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")  # utime, stime [clock ticks]


def node_processes_cpu(bringup: int) -> float:
    """CPU time [s] the node processes of a bring-up (its children) have used so far; NaN without /proc.

    Not its SCHED_IDLE children (`--keep-cpus-awake`): they only burn what the others leave.
    """
    total = 0.0
    try:
        children = Path(f"/proc/{bringup}/task/{bringup}/children").read_text().split()
        for child in children:
            if os.sched_getscheduler(int(child)) != os.SCHED_IDLE:
                total += cpu_seconds(Path(f"/proc/{child}/stat"))
    except (OSError, IndexError, ValueError):
        return math.nan
    return total


@dataclass
class RunResult:
    """One layout's run: the bag's figures and the driver's."""

    layout: str
    mode: str
    bag: LoopTiming
    driver: DriverView
    load: str
    bag_lacks: int = 0  # samples of joint_states and current_command the recorder knows it never got


@contextmanager
def bench_scheduling(lockstep: bool) -> Iterator[str]:
    """Real time: this process SCHED_FIFO at BENCH_PRIORITY for the run (its rclpy threads started inside too).

    Lockstep stays at normal scheduling: the recorder holds that loop back, it cannot lose samples.
    It runs off the loop's CPU instead, where a bring-up puts the work beside the loop
    (runtime.loop_cpus), and the bring-up starts on the loop's (_bringup): left to the scheduler,
    the recorder's threads, woken by each sample, ran on the loop's core and preempted it (single
    layout, 20 s, load 2-3, alternated: 1,292 and 1,246 ticks/s against 2,375 and 2,352 so placed).
    """
    granted = request_realtime_priority(0 if lockstep else BENCH_PRIORITY)
    cpus = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else set()
    placed = request_cpus(LOCKSTEP_PLACEMENT[1]) if lockstep else "any CPU"
    try:
        yield f"{granted} on {placed}"
    finally:
        request_normal_scheduling()
        if lockstep and cpus:
            os.sched_setaffinity(0, cpus)


def _bringup(layout: Sequence[str], lockstep: bool, log: Path, extra_params: Sequence[Path]) -> subprocess.Popen:
    params = [a for p in (suite_params(), config_file("head_3c.yaml"), *extra_params) for a in ("--params", str(p))]
    argv = [sys.executable, "-m", "gaze_control.tools.bringup", *params, *layout, *(["--lockstep"] if lockstep else [])]
    # At normal scheduling whatever this process's: in real time the bring-up chooses its own and its nodes'.
    # Lockstep: on the loop's CPU, off this recorder's (bench_scheduling); a layout that places its
    # processes itself (Suite._pinned) places them all the same.
    preexec = partial(_start_child, LOCKSTEP_PLACEMENT[0] if lockstep else ())
    return subprocess.Popen(argv, stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_environment(),
                            preexec_fn=preexec)


def _start_child(cpus: Sequence[int]) -> None:
    """Between fork and exec of the bring-up: normal scheduling, on `cpus` (any where empty)."""
    request_normal_scheduling()
    if cpus:
        os.sched_setaffinity(0, cpus)


def _spin_until(executor: Executor, done: Callable[[], bool], process: subprocess.Popen, timeout: float,
                what: str, log: Path, each: Callable[[], None] = lambda: None) -> None:
    """Spin until `done()`, calling `each` between; BenchError naming `what` if the bring-up exits or time runs out."""
    deadline = time.monotonic() + timeout
    while not done():
        if process.poll() is not None:
            raise BenchError(f"the bring-up exited ({process.returncode}) before {what}:\n{log.read_text()}")
        if time.monotonic() > deadline:
            raise BenchError(f"not {what} within {timeout:.0f} s:\n{log.read_text()[-2000:]}")
        each()
        executor.spin_once(timeout_sec=0.1)


def _stop(process: subprocess.Popen | None) -> None:
    """SIGINT to a bring-up still running, SIGKILL after 20 s."""
    if process is not None and process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            process.kill()


def run_layout(name: str, layout: Sequence[str], seconds: float, work: Path, *, lockstep: bool = False) -> RunResult:
    """The suite in `layout` for `seconds` of sim time (in real time about as much wall time)."""
    mode = "lockstep" if lockstep else "real time"
    bag = work / f"{name}-{mode.replace(' ', '-')}"
    log = bag.with_suffix(".log")
    gate = work / f"{bag.name}.yaml"  # hold tick 0 for this process's readers, and stop at the script's end
    gate.write_text(f"/**/gaze_sim:\n  ros__parameters:\n    wait_for_subscribers: {AWAITED_READERS}\n"
                    f"    end_time: {seconds}\n")
    driver = DriverView()
    with bench_scheduling(lockstep) as scheduling:
        print(f"{name}, {mode}: the bench runs with {scheduling}", flush=True)
        context = Context()
        rclpy.init(context=context)
        executor = make_executor("events", context)
        nodes: list[Node] = []
        try:
            recorder_node = Node("gaze_loop_bench_recorder", context=context, namespace=contract.DEFAULT_NAMESPACE)
            recorder = BagRecorder(recorder_node, bag, topics=[contract.JOINT_STATES, contract.CURRENT_COMMAND])
            commander_gate = CommanderGate(recorder_node)
            recorder_node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, driver.on_diagnostics,
                                              contract.DIAGNOSTICS_QOS)
            scheduler = TargetScheduler(workload(seconds), context=context)
            nodes += [recorder_node, scheduler]
            for node in nodes:
                executor.add_node(node)
            driver.bringup = _bringup(layout, lockstep, log, [gate])
            _spin_until(executor, lambda: recorder.counts[contract.topic(contract.JOINT_STATES)] > 0, driver.bringup,
                        60.0, "joint states came", log, commander_gate.poll)
            commander_gate.close()
            _spin_until(executor, lambda: scheduler.finished, driver.bringup, seconds + 600.0,
                        f"the driver reached {seconds} s of sim time", log)
            load = load_average()
            recorder.end_window()
            driver.bringup.send_signal(signal.SIGINT)
            spin_until_quiet(executor, recorder)
            recorder.close()
        finally:
            _stop(driver.bringup)
            executor.shutdown()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
    return RunResult(name, mode, bag_timing(bag), driver, load, sum(recorder.missing.values()))


def _ms(value: float) -> str:
    return f"{value * 1e3:.2f}"


def _percent(share: float) -> str:
    """A share as the issue states its targets (at most 0.1 % late)."""
    return f"{100.0 * share:.2f} %"


# A bag lacking more of its samples than this (of the ticks it judged) gives no late rate.
LACKING_LIMIT = 0.001


def _bag_late(run: RunResult) -> str:
    """The bag's late commands; where it lacks samples, how many (each lost command counts as a late one).

    A few lost bound the rate (at most that many of the late are the recorder's); many make it meaningless.
    """
    counted = f"{run.bag.late} of {run.bag.ticks} ({_percent(run.bag.late_rate)})"
    if not run.bag_lacks:
        return counted
    if run.bag_lacks > LACKING_LIMIT * max(run.bag.ticks, 1):
        return f"bag lacks {run.bag_lacks} samples: no late rate"
    return f"{counted}, bag lacks {run.bag_lacks} samples"


def table(results: Sequence[RunResult]) -> str:
    """The runs as a Markdown table: the bag's figures beside the driver's."""
    lines = ["| layout | mode | ticks/s (bag / driver) | late commands, bag | late commands, driver | "
             "latency p50 / p99 / max [ms] (bag; driver) | overrun fault | ticks given up | CPU per tick [ms] | "
             "load average |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in results:
        b, d = r.bag, r.driver.timing
        lines.append(
            f"| {r.layout} | {r.mode} | {b.ticks_per_second:.0f} / {d.ticks_per_second:.0f} | {_bag_late(r)} | "
            f"{d.late} of {d.ticks} ({_percent(d.late_rate)}) | "
            f"{_ms(b.latency_p50)} / {_ms(b.latency_p99)} / {_ms(b.latency_max)}; "
            f"{_ms(d.latency_p50)} / {_ms(d.latency_p99)} / {_ms(d.latency_max)} | "
            f"{r.driver.get('overrun_fault')} | {r.driver.get('dropped_ticks')} | {_ms(r.driver.cpu_per_tick)} | "
            f"{r.load} |")
    return "\n".join(lines)


def layout_runs(seconds: float, lockstep_seconds: float, work: Path,
                layouts: dict[str, list[str]] | None = None) -> list[RunResult]:
    """Every layout in real time for `seconds`, then in lockstep for `lockstep_seconds` of sim time (0: none)."""
    layouts = LAYOUTS if layouts is None else layouts
    results = [run_layout(name, args, seconds, work) for name, args in layouts.items()]
    if lockstep_seconds <= 0.0:
        return results
    return results + [run_layout(name, args, lockstep_seconds, work, lockstep=True) for name, args in layouts.items()]


def layout_section(results: Sequence[RunResult]) -> str:
    """The bench's section on the process layouts."""
    return "\n".join([
        "## The whole suite per process layout of `gaze-bringup` (real time at 1 kHz, and lockstep)", "",
        "Saccades of both joints, then a sine pursuit; this process records /head/joint_states and "
        "/head/current_command, in real time at SCHED_FIFO one below the loop. Figures by "
        "`gaze_msgs_py.loop_timing`: from the bag's receive times, and the driver's own (the running totals of "
        "its last /diagnostics report). Late: the command of sample k not at the driver when it advances to tick "
        "k+1+delay. Latency: joint_states of sample k out -> its command in (the driver's: out of the driver -> "
        "into it, the loop's whole latency; the bag's: into the recorder -> into it). A bag that lacks samples "
        "says how many (a command it lost counts as late). Ticks given up: the driver's resynchronisations of "
        "its schedule when more than 20 ticks behind (no samples).", "",
        table(results), ""])


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.layouts",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="sim time (about wall time) of each real-time run")
    parser.add_argument("--lockstep-seconds", type=float, default=10.0,
                        help="sim time of each lockstep run (0: no lockstep runs)")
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
