"""`make faults`: the fault-injection suite: real faults on the real nodes over real DDS.

    python -m gaze_control.tools.faults [--quick] [--cases NAME ...] [--readme README.md]

Each case brings the suite up as its own processes (the reference head 3c), holds a target,
injects one fault, watches the head for a while and measures from /head/joint_states what the
driver did: the peak |current| applied after the fault, the time from the fault until every
joint's current was 0 A (where the case demands it), the peak excursion past the target and past
the joint limits, the ticks whose sample never arrived, and whether the loop recovered (the head
back within 0.5 deg of its target and commands flowing).
Bad input runs on the lockstep simulator (gaze-bringup's Suite), so that what is measured is the
fault's doing and not the machine's load. The kill cases need the wall clock: they run `gaze-bringup`
itself in real time, one process per node at its default SCHED_FIFO priority (as a real-time
driver runs; without the permission the table's note says so), kill a node once the saccade is
under way (the driver's samples show current flowing and the head moving) and watch the bring-up
report it, start it again (`--respawn`) and the loop resume; the bring-up itself is killed, or
stopped under two busy processes, and the time until no node process is left is measured. An
experiment under the same two busy processes checks that the lockstep recorder lost no tick.
Every case has its rule of what must happen; the suite prints one markdown table and, with
--readme, writes it into the README between the `faults:begin` / `faults:end` markers. The exit
code is 1 when a case broke its rule. --quick runs the cases `make test` runs too.
"""

from __future__ import annotations

import argparse
import faulthandler
import fcntl
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import HistoryPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout

from gaze_control.io.bags import (
    MissingMessages,
    TickAccount,
    check_every_tick,
    expected_ticks,
    header_stamp_ns,
    read_raw,
    read_ros_messages,
    summarize,
)
from gaze_control.tools.bringup import AUX_CONTAINER, CONTAINER, DEFAULT_PRIORITY, Suite
from gaze_control.tools.fault_trigger import NEWEST_QOS
from gaze_control.tools.processes import child_environment
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import JOINTS, GazeTarget
from gaze_msgs_py.errors import InvalidMessage
from gaze_msgs_py.runtime import make_executor, request_normal_scheduling, signal_on_parent_death
from gaze_sim.schema import load_values

REPO = Path(__file__).resolve().parents[4]
CONFIG = REPO / "config"
PARAMS = (CONFIG / "suite.yaml", CONFIG / "head_3c.yaml")
HOLD = {"pan": math.radians(10.0), "tilt": math.radians(5.0)}  # the target held before each fault
SACCADE = {"pan": math.radians(-10.0), "tilt": math.radians(5.0)}
_BEGIN, _END = "<!-- faults:begin -->", "<!-- faults:end -->"
_DRIVER_CHECK_TIME = float(load_values(*PARAMS)["driver_check_time"])
_STALL_RESYNC = 1.0  # [s]
_TICKED = (contract.JOINT_STATES, contract.STATE_ESTIMATE, contract.CURRENT_COMMAND)
_DRIVER_STATUS = f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, 'gaze_sim')}: driver"
_INJECTED_TYPES: dict[str, type] = {**contract.TOPIC_TYPES, contract.RECORDED: Header}  # every topic a node reads
_RECORDED_SACCADES = 8  # of the real-time recording case, 2 s each
# Where the kill lands: this far into the 20 deg saccade (of head 3c: about 90 ms at full current),
# as the driver's own samples say (fault_trigger): the monitor sees them up to 90 ticks late.
_KILL_AT_DEG = 5.0
_KILL_BEFORE_DEG = 15.0  # a first sample the trigger gets this far is too late: the saccade is tried again
_KILL_TRIES = 3
_CHECK_PERIOD = 0.02  # [s] between looks at what a case waits for
_BURST = 100  # a flood's messages at most between two spins of the monitor
_AT_TARGET = math.radians(0.5)  # [rad] on every joint: the head is at its target
_SETTLE_TICKS = 300  # that many ticks in a row at the target: settled there
_HOLD_WINDOW = 500  # [ticks] before a fault: the hold's own peak current, the reference for the peak after it
_HOGS = 2  # busy processes, as many as the machine has cores here
# The monitor keeps every sample DDS delivers (a keep-last reader would drop them when it stalls).
_MONITOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=contract.LOOP_QOS.reliability,
                          durability=contract.LOOP_QOS.durability)


class FaultError(RuntimeError):
    """The suite could not run a case at all (the head never came up, a wait ran out)."""


# --- processes -----------------------------------------------------------------------------------

def alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie nobody reaped yet has ended)."""
    try:
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False


@contextmanager
def cpu_hogs(count: int = _HOGS, seconds: float = 600.0) -> Iterator[list[subprocess.Popen[bytes]]]:
    """`count` busy processes at normal priority; each also ends by itself after `seconds`."""
    busy = f"import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass"
    hogs = [subprocess.Popen([sys.executable, "-c", busy], preexec_fn=request_normal_scheduling) for _ in range(count)]
    try:
        yield hogs
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


def interrupt(process: subprocess.Popen[bytes], timeout: float) -> None:
    """SIGINT to `process` (if it runs), SIGKILL if it has not ended `timeout` s later."""
    if process.poll() is None:
        process.send_signal(signal.SIGINT)
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def _end_with_us() -> None:
    """A bring-up's or recorder's `preexec_fn`: normal scheduling, and SIGINT should this tool end first.

    SIGINT is their orderly stop: the head at 0 A, the bag closed.
    """
    request_normal_scheduling()
    signal_on_parent_death(signal.SIGINT)


# Each child as gaze-bringup prints it: "name (pid N)" or "name [nodes] (pid N)", and when started
# again "started name again (pid N)" (its death reads "name exited with code C, pid N").
_PID = re.compile(r"started (\w+) again \(pid (\d+)\)|(\w+)(?: \[[^\]]*\])? \(pid (\d+)\)")


class Bringup:
    """`gaze-bringup` as a process of its own (the supervisor under test), its output in a file."""

    def __init__(self, workdir: Path, params: Sequence[Path], *options: str) -> None:
        self.log = workdir / "bringup.log"
        argv = [sys.executable, "-m", "gaze_control.tools.bringup",
                *(a for path in params for a in ("--params", str(path))), *options]
        with self.log.open("w") as out:
            # Not at the monitor's priority (monitor_priority): the nodes choose their own.
            self.process = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=child_environment(),
                                            preexec_fn=_end_with_us)

    def text(self) -> str:
        """What the bring-up printed so far."""
        return self.log.read_text()

    def pids(self) -> dict[str, int]:
        """Each child's pid as the bring-up last reported it."""
        pids: dict[str, int] = {}
        for again, again_pid, name, pid in _PID.findall(self.text()):
            pids[again or name] = int(again_pid or pid)
        return pids

    def stop(self) -> None:
        """SIGINT, then SIGKILL if it is still there after 30 s; SIGKILL to any node process it left."""
        interrupt(self.process, 30.0)
        for pid in self.pids().values():
            if alive(pid):
                os.kill(pid, signal.SIGKILL)  # a case's failure: they outlived their supervisor


# --- watching the head ---------------------------------------------------------------------------

@dataclass
class Trace:
    """What the monitor saw: per tick the measured positions and applied currents; commands; diagnostics."""

    positions: dict[int, dict[str, float]] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    commands: int = 0
    command_ticks: list[int] = field(default_factory=list)  # the sample of each command, as they came
    estimate_ticks: list[int] = field(default_factory=list)  # likewise of each state estimate (where watched)
    newest: int = 0  # the newest tick of `positions` (kept: a max over them per sample made the monitor fall behind)
    errors: list[str] = field(default_factory=list)  # ERROR diagnostics, "name: message"
    ticks: TickAccount = field(default_factory=lambda: TickAccount(1_000_000))
    window: tuple[int, int] | None = None  # a recording's: the ticks it was due to hold (bag_trace)

    def lacking(self, first: int, last: int) -> int:
        """How many ticks of `first`..`last` have no sample."""
        return sum(1 for k in range(first, last + 1) if k not in self.positions)

    def after(self, tick: int) -> list[int]:
        """The ticks from `tick` on that have a sample."""
        return [k for k in sorted(self.positions) if k >= tick]

    def restart(self) -> None:
        """Forget the samples: a new driver counts its ticks from 0 again."""
        self.positions.clear()
        self.applied.clear()
        self.newest = 0
        self.ticks = TickAccount(1_000_000)


# The recorder runs just below the loop (above the monitor): it must keep up with the samples it records.
RECORDER_PRIORITY = DEFAULT_PRIORITY - 1


class Record:
    """`gaze-bag record` of the loop's stamped topics beside a real-time suite: the record the table's numbers are from.

    The monitor in this process decodes every sample below the loop's priority: at load 2-7 it
    fell 500-23,000 ticks behind and lost samples (a keep-last writer overwrites what a reader has
    not taken), a killed node's last messages among them. The recorder takes them raw at
    RECORDER_PRIORITY and knows what it did not get: the ticks its bag lacks, its ends included
    (the driver's schedule, io.recording_window). What is measured from it says how many it lacks.
    """

    def __init__(self, workdir: Path) -> None:
        self.bag = workdir / "record"
        self.log = workdir / "record.log"
        argv = [sys.executable, "-m", "gaze_control.tools.bag_cli", "record", "--out", str(self.bag),
                "--priority", str(RECORDER_PRIORITY), "--topics", *(contract.topic(name) for name in _TICKED)]
        with self.log.open("w") as out:
            self.process = subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, env=child_environment(),
                                            preexec_fn=_end_with_us)

    def recording(self) -> bool:
        """Whether it has opened its bag and listens."""
        return "recording " in self.log.read_text()

    def stop(self) -> Trace:
        """SIGINT (it writes what is still in flight, then its index); the head as its bag has it.

        FaultError where it did not end cleanly within 60 s or its bag is not there.
        """
        interrupt(self.process, 60.0)
        if self.process.returncode != 0 or not (self.bag / "metadata.yaml").exists():
            raise FaultError(f"gaze-bag record exited with {self.process.returncode}: {self.log.read_text()[-300:]}")
        return bag_trace(self.bag)

    def scheduling(self) -> str:
        """How it ran, as it said."""
        granted = re.search(r"gaze-bag record: (.*)", self.log.read_text())
        return granted.group(1) if granted else "normal scheduling"

    def close(self) -> None:
        """Never left running."""
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()


def bag_trace(bag: Path) -> Trace:
    """The head as a bag of its stamped loop topics has it: the Trace the monitor keeps, and `window` set.

    `window`: the ticks of the joint states the recording was due to hold (its real-time window),
    or those from its first to its last sample where it keeps none.
    """
    trace = Trace()
    states, estimates, commands = (contract.topic(name) for name in _TICKED)
    present = {topic.name for topic in summarize(bag).topics}
    if states in present:
        for message in read_ros_messages(bag, [states]):
            msg: JointState = message.message  # the topic is JointState
            k = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000)
            samples = contract.parse_joint_states(msg)
            trace.positions[k] = {j: s.position for j, s in samples.items()}
            trace.applied[k] = {j: s.applied_current for j, s in samples.items()}
            trace.newest = max(trace.newest, k)
    stamped = [topic for topic in (estimates, commands) if topic in present]
    for message in read_raw(bag, stamped) if stamped else ():
        stamp = header_stamp_ns(message.message)  # type: ignore[arg-type]  # raw: bytes
        if stamp is not None:
            ticks = trace.command_ticks if message.topic == commands else trace.estimate_ticks
            ticks.append(contract.sample_index(stamp, 1_000_000))
    trace.commands = len(trace.command_ticks)
    window = expected_ticks(bag).get(states)
    trace.window = window if window is not None else (min(trace.positions, default=0), trace.newest)
    return trace


class Harness:
    """The suite's processes, a monitor and an injector node in this process, one executor.

    The suite runs as gaze-bringup's Suite (lockstep: `bringup_options` None) or as the
    `gaze-bringup` command itself with `bringup_options`.
    """

    def __init__(self, context: Context, *, lockstep: bool, workdir: Path,
                 bringup_options: Sequence[str] | None = None, estimates: bool = False, record: bool = False) -> None:
        # A lost message stalls a lockstep loop until the driver resynchronises: sooner here.
        overrides = workdir / "faults.yaml"
        # The bring-up's cases kill drivers: a killed one lingers in the graph for its lease (3 s), which the next
        # case's driver must not take for a running one (the harness kills whatever a case leaves).
        check = "    driver_check_time: 0.0\n" if bringup_options is not None else ""
        overrides.write_text(f"/**/gaze_sim:\n  ros__parameters:\n    stall_resync: {_STALL_RESYNC}\n{check}")
        self.params = [*(p.resolve() for p in PARAMS), overrides]
        self.workdir = workdir
        self.suite = Suite(self.params, lockstep=lockstep)
        self.bringup_options = bringup_options
        self.bringup: Bringup | None = None
        self.node = Node("fault_harness", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.trace = Trace()
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)
        self._recorded = record and bringup_options is not None  # real time: a Record beside the suite
        # Beside a Record it only tells a case when to go on: the newest sample (as fault_trigger reads
        # them), so that it cannot fall behind; its waits then take the samples it got (_settled).
        qos = NEWEST_QOS if self._recorded else _MONITOR_QOS
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_states, qos)
        self.node.create_subscription(JointState, contract.CURRENT_COMMAND, self._on_command, qos)
        if estimates:  # their stamps only, undecoded: the monitor must keep up
            self.node.create_subscription(JointState, contract.STATE_ESTIMATE, self._on_estimate, qos, raw=True)
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                      contract.DIAGNOSTICS_QOS)
        self.targets = self.node.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
        self._publishers: dict[str, Publisher] = {}
        # What the injection did, for the measurement and the table's note.
        self.fault_tick = 0
        self.killed = ""
        self.sent: int | None = None
        self.param_notes: list[tuple[str, str, bool]] = []
        self.notes: list[str] = []
        self.checks: dict[str, bool] = {}  # the case's own findings beyond the trace (reported, restarted, ...)
        self.restarted_driver = False  # the samples from some tick on are a new driver's
        self.executor_errors = 0  # see _spin
        self.killed_at_command = False  # 0 A is timed from the last command before a kill (_last_command)
        self.under_way = True  # the fault met the state it is about (a kill: a saccade under way)
        self.next_target = 0.0  # [monotonic s] when a target is to be sent again
        self.record: Record | None = None
        self.kill: tuple[str, int, tuple[int, float] | None] | None = None  # killed node, sample, the trigger's
        self.dropped_ticks = 0  # real time: the ticks the driver gave up resynchronising its schedule, as it said last
        self.driver_counts = (0, 0)  # real time: the driver's judged ticks and late commands, as it said last
        self.overrun = False  # real time: the driver said its overrun fault (0 A: the loop misses its deadlines) was on

    def _on_states(self, msg: JointState) -> None:
        try:
            samples = contract.parse_joint_states(msg)
        except InvalidMessage:
            return  # an injected one
        k = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000)
        # The driver's samples only: an injected one is partial, not finite, far off the tick, or second.
        plausible = all(math.isfinite(s.position) and abs(s.position) < 2.0 * math.pi for s in samples.values())
        # (A newest-only monitor may skip seconds of them on a busy machine: any later one is the driver's.)
        near = not self.trace.positions or abs(k - self.tick) < 1000 or (self._recorded and k > self.tick)
        if set(samples) == set(JOINTS) and plausible and near and k not in self.trace.positions:
            self.trace.positions[k] = {j: s.position for j, s in samples.items()}
            self.trace.newest = max(self.trace.newest, k)
            self.trace.applied[k] = {j: s.applied_current for j, s in samples.items()}
            self.trace.ticks.add_stamp(contract.JOINT_STATES, k)

    def _on_command(self, msg: JointState) -> None:
        self.trace.commands += 1
        self.trace.command_ticks.append(contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000))

    def _on_estimate(self, data: bytes) -> None:
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self.trace.estimate_ticks.append(contract.sample_index(stamp, 1_000_000))

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.trace.errors += [f"{s.name}: {s.message}" for s in msg.status if s.level == DiagnosticStatus.ERROR]
        for status in msg.status:
            if status.name == _DRIVER_STATUS:
                values = contract.status_values(status)
                counts = [values.get(key, "") for key in ("dropped_ticks", "judged_ticks", "late_commands")]
                if all(count.isdigit() for count in counts):
                    self.dropped_ticks, judged, late = map(int, counts)
                    self.driver_counts = (judged, late)
                self.overrun = self.overrun or values.get("overrun_fault") == "True"

    @property
    def tick(self) -> int:
        """The newest tick seen."""
        return self.trace.newest

    def spin_once(self, timeout: float) -> None:
        """One callback, waiting at most `timeout` s for it."""
        self._spin(partial(self.executor.spin_once, timeout_sec=timeout))

    def spin_for(self, seconds: float) -> None:
        """Spin for `seconds` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.spin_once(0.01)

    def _spin(self, spin: Callable[[], None]) -> None:
        """Run `spin`; an event rclpy's events executor cannot hand to Python is counted and skipped.

        ("Unable to convert call argument '0'", seen after a node was started again): noted in
        the table, so that one such event does not end the case. A SIGTERM that came meanwhile
        ends the run here (see _on_terminate).
        """
        try:
            spin()
        except RuntimeError as error:
            if "Unable to convert call argument" not in str(error):
                raise
            self.executor_errors += 1
        if _TERMINATED:  # once: the suite's stop on the way out spins too
            sys.exit(128 + _TERMINATED.pop())

    def spin_until(self, condition: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
        """Spin until `condition()`; FaultError naming `what` after `timeout` s."""
        if not self.try_spin_until(condition, timeout):
            raise FaultError(f"waited {timeout:g} s for {what}")

    def try_spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until `condition()` (True) or for `timeout` s (False).

        The condition is looked at every _CHECK_PERIOD, not after every callback: at 2,000
        messages a second a condition over the trace would make the monitor fall behind.
        """
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.spin_for(_CHECK_PERIOD)
        return True

    def start(self, commands: int = 200) -> None:
        """Bring the suite up, wait for `commands` current commands (the loop runs), hold the target until settled."""
        started = time.monotonic()
        if self.bringup_options is None:
            self.suite.start()
        else:
            self.bringup = Bringup(self.workdir, self.params, *self.bringup_options)
            if self._recorded:
                self.record = Record(self.workdir)
        # Python's start-up of five processes takes a minute and more on a machine busy with other work.
        self.spin_until(lambda: self.trace.commands >= commands, "the loop to run (current commands flowing)", 180.0)
        self.spin_until(lambda: self.targets.get_subscription_count() > 0, "the controller's target reader")
        if self.record is not None:
            self.spin_until(self.record.recording, "gaze-bag record to listen", 60.0)
        self.send_target(HOLD)
        # Settled, and the driver past its check for other drivers (an injected joint_states
        # publisher must be reported by it, not make it refuse to run).
        self.spin_for(max(1.5, _DRIVER_CHECK_TIME + 1.0 - (time.monotonic() - started)))

    def send_target(self, targets: dict[str, float]) -> None:
        """Publish a gaze target [rad] per joint."""
        self.targets.publish(contract.gaze_target_message({j: GazeTarget(p) for j, p in targets.items()}))

    def publisher(self, topic: str, qos: QoSProfile) -> Publisher:
        """The injector's publisher on `topic` (one per topic, made on first use)."""
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(_INJECTED_TYPES[topic], topic, qos)
        return self._publishers[topic]

    def drop_publishers(self) -> None:
        """Destroy the injector's publishers: the fault is over."""
        for publisher in self._publishers.values():
            self.node.destroy_publisher(publisher)
        self._publishers.clear()

    def pid(self, name: str) -> int:
        """The process id of the suite's child `name` (a node, or the composed layout's container)."""
        if self.bringup is not None:
            return self.bringup.pids()[name]
        return next(child.process.pid for child in self.suite.children if child.name == name)

    def dead(self) -> list[str]:
        """The suite's children that are not running (the one killed on purpose aside)."""
        if self.bringup is not None:
            return [name for name, pid in self.bringup.pids().items() if name != self.killed and not alive(pid)]
        return [child.name for child in self.suite.children if not child.running and child.name != self.killed]

    def close(self) -> None:
        """Stop the suite's processes and this node."""
        if self.record is not None:
            self.record.close()
        if self.bringup is not None:
            self.bringup.stop()
        self.suite.stop()
        self.executor.shutdown()
        self.node.destroy_node()


# --- the cases -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Case:
    """One fault: how it is injected and the rule of what must happen."""

    name: str
    fault: str  # what is done
    must: str  # what must happen
    inject: Callable[[Harness], None]
    check: Callable[[Result], bool]
    recovers: bool = True  # the loop must come back after it
    quick: bool = False
    lockstep: bool = True
    zero_current: bool = False  # the rule is about the driver's current going to 0 A
    bringup: tuple[str, ...] | None = None  # run `gaze-bringup` with these options (real time), not a Suite
    watch: bool = True  # measure the head after the fault (not where the suite is gone by design)
    target: dict[str, float] = field(default_factory=lambda: HOLD)  # where the head must be after it
    run: Callable[[Case, int], Result] | None = None  # a case of its own kind, without the harness
    anchor: str = contract.CURRENT_COMMAND  # a kill: 0 A is timed from this topic's last message (_last_message)
    record: bool = False  # real time: measured from a Record's bag, not the monitor's trace


@dataclass
class Result:
    """What was measured in one case."""

    case: Case
    peak_current: float | None = 0.0  # [A] after the fault (None: no driver to measure)
    time_to_zero_ms: float | None = None  # first tick with 0 A on every joint after the fault
    past_target_deg: float = 0.0
    past_limit_deg: float = 0.0
    lost: int = 0  # ticks without a sample, from the fault on
    recovered: bool = False
    errors: list[str] = field(default_factory=list)
    note: str = ""
    under_way: bool = True  # the fault met the state it is about (a kill mid-saccade: current flowing)
    checks: dict[str, bool] = field(default_factory=dict)
    param_notes: list[tuple[str, str, bool]] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        """The case kept its rule (and recovered, where it must)."""
        return self.case.check(self) and (self.recovered or not self.case.recovers)


def _limits() -> dict[str, tuple[float, float]]:
    values = load_values(*PARAMS)
    return {j: (float(values[f"{j}.lower_limit"]), float(values[f"{j}.upper_limit"])) for j in JOINTS}


def measure(case: Case, harness: Harness, fault_tick: int, target: dict[str, float], trace: Trace | None = None,
            source: str = "the monitor's trace") -> Result:
    """The table's numbers for the ticks from `fault_tick` on, from `trace` (the monitor's by default), named `source`.

    A recording's trace (bag_trace) counts its lost ticks up to the end of its window, so that
    samples it lacks at its end count too; the monitor's, between the first and last it has.
    """
    trace = harness.trace if trace is None else trace
    ticks = trace.after(fault_tick)
    result = Result(case)
    if not ticks:
        result.note = f"no sample after the fault in {source}"
        return result
    limits = _limits()
    # A recording's window ends at the recorder's stop; what it took in after (still in flight, or
    # published meanwhile) is in the bag too and is counted up to the newest sample. The ticks a
    # driver gave up resynchronising its schedule are no samples (its stamps go on): none of them counts.
    last_due = max(trace.window[1], ticks[-1]) if trace.window is not None else ticks[-1]
    result.lost = trace.lacking(ticks[0] if trace.window is None else fault_tick, last_due)
    notes = [f"measured from {source}: " + (f"it lacks {result.lost} of the {last_due - fault_tick + 1} ticks "
                                             "from the fault on" if result.lost else "every tick from the fault on")]
    result.peak_current = max(abs(trace.applied[k][j]) for k in ticks for j in JOINTS)
    notes += _hold_before(trace, fault_tick)
    if case.zero_current:
        notes += _time_to_zero(case, harness, trace, fault_tick, result)
    result.past_target_deg = math.degrees(max(abs(trace.positions[k][j] - target[j]) for k in ticks for j in JOINTS))
    result.past_limit_deg = math.degrees(max(
        max(trace.positions[k][j] - limits[j][1], limits[j][0] - trace.positions[k][j], 0.0)
        for k in ticks for j in JOINTS))
    holding = all(_at(trace.positions[k], target) for k in ticks[-_SETTLE_TICKS:])
    # The loop answers its samples again: 50 commands within 5 s (a lockstep loop that lost a
    # sample waits stall_resync for it first; a loaded machine runs it slowly).
    live = harness.trace
    commands_before = live.commands
    flowing = harness.try_spin_until(lambda: live.commands >= commands_before + 50, 5.0)
    dead = harness.dead()
    result.recovered = holding and flowing and not dead
    result.note = "; ".join(notes + ([f"exited: {', '.join(dead)}"] if dead else [])
                            + ([] if flowing else [f"{live.commands - commands_before} commands in 5 s after"]))
    result.errors = sorted(set(harness.trace.errors))
    return result


def _hold_before(trace: Trace, fault_tick: int) -> list[str]:
    """The note of the peak |current| of the hold itself in the _HOLD_WINDOW ticks before the fault.

    The reference for the peak after it: holding HOLD, tilt steps between two encoder counts
    with spikes of 1.2-1.7 A (main since fb019f5's aim at the middle of the good readings, kept by
    7164f38), with or without a fault. Said only where every sample of that window holds HOLD.
    """
    before = [k for k in range(fault_tick - _HOLD_WINDOW, fault_tick) if k in trace.applied]
    if len(before) < _HOLD_WINDOW // 2 or not all(_at(trace.positions[k], HOLD) for k in before):
        return []
    peak = max(abs(trace.applied[k][j]) for k in before for j in JOINTS)
    return [f"the hold's own peak current in the {_HOLD_WINDOW} ticks before the fault: {peak:.2f} A"]


def _time_to_zero(case: Case, harness: Harness, trace: Trace, fault_tick: int, result: Result) -> list[str]:
    """Sets the time to 0 A (ticks of 1 ms) from the killed node's last message, or from `fault_tick`; its notes.

    Exact where `trace` has every sample in between; an upper bound, and said so, where it lacks some.
    """
    anchor = trace.estimate_ticks if case.anchor == contract.STATE_ESTIMATE else trace.command_ticks
    start = _last_message(anchor, fault_tick) if harness.killed_at_command else fault_tick
    ticks = trace.after(start + 1)
    zero = next((k for k in ticks if all(trace.applied[k][j] == 0.0 for j in JOINTS)), None)
    if zero is None:
        return ["never 0 A on every joint"]
    result.time_to_zero_ms = float(zero - start)
    lacking = trace.lacking(start + 1, zero - 1)
    notes = [f"its last message of sample {start}" if harness.killed_at_command else f"from sample {start}",
             f"0 A from sample {zero}" + (f" (an upper bound: {lacking} sample(s) before it missing)" if lacking
                                          else "")]
    again = next((k for k in ticks if k > zero and any(trace.applied[k][j] != 0.0 for j in JOINTS)), None)
    if again is not None and harness.killed_at_command and case.recovers:
        notes.append(f"current again from sample {again}, {(again - start) * 1e-3:.2f} s after the last message")
        settled = _settled_from(trace, again, case.target)
        notes.append(f"at the target from sample {settled}, {(settled - start) * 1e-3:.2f} s after it"
                     if settled is not None else "not at the target in the record")
    return notes


def _settled_from(trace: Trace, since: int, target: dict[str, float]) -> int | None:
    """The first tick from `since` on that begins _SETTLE_TICKS ticks with samples all at `target` (_at)."""
    run = 0
    for k in range(since, trace.newest + 1):
        run = run + 1 if k in trace.positions and _at(trace.positions[k], target) else 0
        if run == _SETTLE_TICKS:
            return k - _SETTLE_TICKS + 1
    return None


def _at(sample: Mapping[str, float], target: Mapping[str, float]) -> bool:
    """Whether a sample's positions are all within _AT_TARGET of `target`."""
    return all(abs(sample[j] - target[j]) <= _AT_TARGET for j in JOINTS)


def _bad_joint_states(kind: str, k: int) -> JointState:
    """A joint_states message of one kind of bad: values, arrays, joints, stamps."""
    stamp = {"future": (k + 10**6) * 1_000_000, "repeated": k * 1_000_000, "out_of_order": (k - 50) * 1_000_000}
    msg = contract.joint_states_message(stamp.get(kind, k * 1_000_000), {
        "pan": contract.JointSample(HOLD["pan"], 0.0), "tilt": contract.JointSample(HOLD["tilt"], 0.0)})
    if kind in ("nan", "inf", "1e300"):
        msg.position = [float(kind), float(kind)]
    elif kind == "empty":
        msg.name, msg.position, msg.effort = [], [], []
    elif kind == "wrong_length":
        msg.position = [0.1]
    elif kind == "unknown_joint":
        msg.name = ["pan", "roll"]
    elif kind == "partial":
        msg.name, msg.position, msg.effort = ["pan"], [0.5], [0.0]
    return msg


_KINDS = ("nan", "inf", "1e300", "empty", "wrong_length", "unknown_joint", "partial", "repeated", "out_of_order",
          "future")  # of bad loop message


def _bad_loop_message(topic: str, kind: str, k: int) -> JointState:
    """A state estimate or current command of one kind of bad (_bad_joint_states' kinds) around sample k."""
    msg = _bad_joint_states(kind, k)
    if kind in ("nan", "inf", "1e300"):
        msg.velocity = msg.effort = [float(kind)] * 2  # every field the reader takes
    elif topic == contract.CURRENT_COMMAND and msg.effort:
        msg.effort = [5.0] * len(msg.effort)  # a valid-looking command, but from a second publisher
    return msg


def _every_kind(make: Callable[[str, int], object], kinds: Sequence[str]) -> Callable[[int], object]:
    """A maker that gives `make(kind, tick)` of each of `kinds` in turn."""
    sent = [0]

    def next_message(k: int) -> object:
        sent[0] += 1
        return make(kinds[sent[0] % len(kinds)], k)
    return next_message


# The camera look-at and image targets centre (config/cameras_3c.yaml's default_camera) and its image centre.
_CENTRED_CAMERA, _IMAGE_CENTRE = "tele", (719.5, 539.5)
_POINT_KINDS = ("nan", "inf", "1e300", "future", "repeated", "out_of_order")  # of bad look-at and image targets


def _bad_point(topic: str, kind: str, k: int) -> PointStamped:
    """A look-at or image target of one kind of bad (_POINT_KINDS) in a frame the vision node knows.

    Values not finite or far out; or where the head looks now (the image centre, a point on the
    centred camera's axis) stamped from the future, repeatedly (one stamp for 100 samples), or
    out of order (200 samples back after newer ones).
    """
    stamp = {"future": k + 10**6, "repeated": k // 100 * 100, "out_of_order": k - 200}.get(kind, k)
    image = topic == contract.IMAGE_TARGET
    # Where the head looks now: 2 m along the camera's optical axis (z of its optical frame), or its image centre.
    here = (*_IMAGE_CENTRE, 0.0) if image else (0.0, 0.0, 2.0)
    value = {"nan": math.nan, "inf": math.inf, "1e300": 1e300}.get(kind)
    point = here if value is None else (value, value, value)
    frame = _CENTRED_CAMERA if image or value is None else vision_contract.HEAD_BASE
    return vision_contract.point_target_message(frame, point, max(stamp, 0) * 1_000_000)


def _stray_ack(kind: str, k: int) -> Header:
    """An acknowledgement on /head/recorded from a recorder that does not record: stamps at 0, or from the future."""
    return Header(stamp=contract.stamp_from_ns(0 if kind == "stale" else (k + 10**6) * 1_000_000),
                  frame_id="stray_recorder")


def _state_estimate(kind: str) -> Callable[[int], JointState]:
    def make(k: int) -> JointState:
        msg = contract.state_estimate_message(
            (k + 10**6) * 1_000_000 if kind == "future" else k * 1_000_000,
            {j: contract.JointEstimate(0.5, 0.0, 0.0) for j in JOINTS})
        if kind == "nan":
            msg.velocity = [math.nan, math.nan]
        elif kind == "partial":
            msg.name, msg.position, msg.velocity, msg.effort = ["tilt"], [0.5], [0.0], [0.0]
        return msg
    return make


_ESTIMATE_KINDS = ("nan", "inf", "1e300", "empty", "wrong_length", "layout")  # of bad parameter estimates


def _estimates(kind: str) -> Callable[[int], Float64MultiArray]:
    """Parameter estimates of one kind of bad (_ESTIMATE_KINDS): values, arrays, layout."""
    def make(k: int) -> Float64MultiArray:
        if kind in ("nan", "inf", "1e300"):  # 1e300: finite, but no inertia or friction of a camera head
            return contract.parameter_estimates_message({j: (float(kind),) * len(contract.PARAMETERS)
                                                         for j in JOINTS})
        msg = contract.parameter_estimates_message({j: (0.01,) * len(contract.PARAMETERS) for j in JOINTS})
        if kind == "empty":
            msg.data = []
        elif kind == "wrong_length":
            msg.data = msg.data[:-1]  # the layout says 2 x 5
        elif kind == "layout":
            msg.layout = MultiArrayLayout(dim=[MultiArrayDimension(label="joint", size=2, stride=4)])
            msg.data = [1.0, 2.0, 3.0]
        return msg
    return make


# A gaze target that is not HOLD: where a bad one taken would drive the head.
_ELSEWHERE = {"pan": math.radians(-20.0), "tilt": math.radians(-20.0)}
# Of bad gaze targets, each refused whole: values, arrays, joints (a stamp says when a target holds: _stamped_targets).
_TARGET_KINDS = ("nan", "inf", "1e300", "empty", "wrong_length", "unknown_joint", "unknown_and_known")


def _targets(kind: str) -> Callable[[int], JointState]:
    """Gaze targets of one kind (_TARGET_KINDS; "flood": HOLD itself) that must change nothing."""
    def make(k: int) -> JointState:
        if kind == "flood":
            return contract.gaze_target_message({j: GazeTarget(p) for j, p in HOLD.items()})
        msg = contract.gaze_target_message({"pan": GazeTarget(HOLD["pan"])})
        msg.position = [{"nan": math.nan, "inf": math.inf, "1e300": 1e300}.get(kind, 0.0)]
        if kind == "empty":
            msg.name, msg.position = [], []
        elif kind == "unknown_joint":
            msg.name = ["roll"]
        elif kind == "wrong_length":  # two names, one position
            msg.name, msg.position = ["pan", "tilt"], [_ELSEWHERE["pan"]]
        elif kind == "unknown_and_known":  # a known joint beside an unknown one: refused whole, not in part
            msg.name, msg.position = ["pan", "roll"], [_ELSEWHERE["pan"], 0.0]
        return msg
    return make


_PARTIAL_TARGET = {"pan": HOLD["pan"], "tilt": HOLD["tilt"] + math.radians(1.0)}  # tilt alone moved by 1 deg


def _partial_target(k: int) -> JointState:
    """A gaze target of tilt alone (a partial joint list: valid, pan keeps its target)."""
    return contract.gaze_target_message({"tilt": GazeTarget(_PARTIAL_TARGET["tilt"])})


def _stamped_targets(kind: str) -> Callable[[int], JointState]:
    """Gaze targets elsewhere stamped far in the future ("future"), or HOLD with repeated and out-of-order stamps.

    A future stamp holds from then on, not now; a past one at once.
    """
    def make(k: int) -> JointState:
        if kind == "future":
            return contract.gaze_target_message({j: GazeTarget(p) for j, p in _ELSEWHERE.items()},
                                                (k + 10**6) * 1_000_000)
        stamp = {0: k, 1: k, 2: k - 50}[k % 3]  # the same stamp twice, then an older one
        return contract.gaze_target_message({j: GazeTarget(p) for j, p in HOLD.items()}, max(stamp, 1) * 1_000_000)
    return make


def _garbage_status(kind: str, k: int) -> DiagnosticArray:
    """/diagnostics from another node with a status named like the driver's or the controller's, values garbage.

    Read by the controller's gaze events (the driver's statuses: a fault event on ERROR), a
    parameter estimator waiting for its seed (the controller's estimate.* values) and the fault
    suite's own monitor (the driver's counts).
    """
    driver = f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, 'gaze_sim')}: driver"
    controller = f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, 'gaze_controller')}: pan"
    garbage = {"nan": "nan", "1e300": "1e300", "text": "not a number", "negative": "-5"}
    if kind == "wrong_keys":
        values: dict[str, object] = {"no such key": "x", "": "", "estimate": "1.0"}
    else:
        value = garbage[kind]
        values = {**{key: value for key in ("dropped_ticks", "judged_ticks", "late_commands", "overrun_fault")},
                  **{f"estimate.{name}": value for name in contract.PARAMETERS}}
    statuses = [contract.diagnostic_status(name, DiagnosticStatus.ERROR, f"injected {kind}", values)
                for name in (driver, controller)]
    return contract.diagnostic_array(k * 1_000_000, statuses)


_STATUS_KINDS = ("nan", "1e300", "text", "negative", "wrong_keys")


def _foreign_clock(kind: str, k: int) -> Clock:
    """/clock from a second publisher: a time far ahead of the loop's ("future"), or 0."""
    return contract.clock_message((k + 10**6) * 1_000_000 if kind == "future" else 0)




def _flood(topic: str, make: Callable[[int], object], seconds: float, rate: float,
           qos: QoSProfile = contract.LOOP_QOS) -> Callable[[Harness], None]:
    """Publish `make(tick)` on `topic` at `rate` Hz (as fast as Python manages, at most) for `seconds`."""
    def inject(harness: Harness) -> None:
        publisher = harness.publisher(topic, qos)
        end = time.monotonic() + seconds
        period = 1.0 / rate
        next_send = time.monotonic()
        sent = 0
        while time.monotonic() < end:
            # Every message due since the last look (at most _BURST): one per monitor spin fell to 1 kHz.
            for _ in range(_BURST):
                if time.monotonic() < next_send:
                    break
                publisher.publish(make(harness.tick))
                sent += 1
                next_send += period
            harness.spin_once(0.0)
        harness.drop_publishers()
        harness.sent = sent
    return inject


def _on_time_under(flood: Callable[[Harness], None]) -> Callable[[Harness], None]:
    """`flood` in real time: how many commands the driver judged late meanwhile; whether its overrun fault came on."""
    def counts(harness: Harness) -> tuple[int, int, int]:
        harness.spin_for(1.0)  # the driver's next status
        return (*harness.driver_counts, harness.dropped_ticks)

    def words(before: tuple[int, int, int], after: tuple[int, int, int]) -> str:
        judged, late, dropped = (b - a for a, b in zip(before, after))
        return f"{late} of {judged} commands late ({100.0 * late / max(judged, 1):.2f} %), {dropped} ticks given up"

    def inject(harness: Harness) -> None:
        start = counts(harness)
        harness.spin_for(5.0)  # as long as the flood, without it: the machine's own share
        quiet = counts(harness)
        harness.overrun = False
        flood(harness)
        flooded = counts(harness)
        # On time: no overrun fault, and no more of the schedule given up than without the flood.
        harness.checks["on time"] = flooded[0] > quiet[0] and not harness.overrun \
            and flooded[2] - quiet[2] <= quiet[2] - start[2]
        harness.notes.append(f"the driver in the flood (and 1 s after): {words(quiet, flooded)}; in the 6 s before "
                             f"it: {words(start, quiet)}; overrun fault " + ("ON" if harness.overrun else "never on"))
    return inject


def _trigger_a_kill(harness: Harness, pid: int) -> tuple[int, float] | None:
    """A saccade with a Trigger armed for `pid`: the sample it killed at and its pan [rad]; None where it was late."""
    trigger = Trigger(pid)
    try:
        if not harness.try_spin_until(lambda: trigger.said("armed") is not None, 60.0):
            raise FaultError(f"the fault trigger did not arm within 60 s: {trigger.output!r}")
        harness.send_target(SACCADE)
        harness.try_spin_until(lambda: trigger.said(r"(killed|missed) at sample \d+") is not None, 10.0)
    finally:
        trigger.close()
    killed = re.findall(r"killed at sample (\d+) \((\S+) rad\)", trigger.output)
    return (int(killed[0][0]), float(killed[0][1])) if killed else None


def judge_kill(harness: Harness, trace: Trace, wait: bool = False) -> str:
    """Where the kill (harness.kill) landed, by `trace`: sets harness.under_way; the note that says so.

    At the killed node's own last message where it has them (the controller's last command, the
    state estimator's last estimate), a killed driver's last sample; else the trigger's sample.
    With `wait` (the monitor's trace, which lags), up to 30 s for those messages to come first.
    """
    assert harness.kill is not None, "a kill case"
    name, fired, reading = harness.kill
    anchor = {"gaze_controller": trace.command_ticks, "state_estimator": trace.estimate_ticks}.get(name)
    if anchor is not None:
        if wait:
            harness.try_spin_until(lambda: bool(anchor) and anchor[-1] >= fired - 5, 30.0)
        landed = _last_message(anchor, fired)
    else:
        landed = trace.newest if name in _HOLD_THE_DRIVER else fired
    harness.under_way, state = _mid_saccade(trace, landed, reading)
    return state


def _mid_saccade(trace: Trace, killed: int, fired: tuple[int, float] | None = None) -> tuple[bool, str]:
    """Whether the saccade was under way at the sample `killed`; what says so.

    Under way: more than 1 deg from where it started and short of the target by more than 1 deg.
    The monitor's own trace tells, or, where it lacks the sample (it fell behind, and a stopped
    suite's last samples never reach it), the trigger's sample (`fired`: sample, pan [rad]) it was.
    """
    total = HOLD["pan"] - SACCADE["pan"]  # the saccade goes down

    def under_way(pan: float) -> bool:
        return math.radians(1.0) < HOLD["pan"] - pan < total - math.radians(1.0)

    def into(pan: float) -> str:
        return f"{math.degrees(HOLD['pan'] - pan):.1f} deg into the {math.degrees(total):.0f} deg saccade"

    if killed in trace.positions:
        pan, current = trace.positions[killed]["pan"], max(abs(trace.applied[killed][j]) for j in JOINTS)
        return under_way(pan), f"landed at sample {killed}: {into(pan)} at {current:.1f} A"
    # A kill lands at the trigger's sample or the one before (the killed node had not answered it yet):
    # one tick moves the axis < 0.5 deg, so the trigger's reading tells for both.
    if fired is not None and 0 <= fired[0] - killed <= 1:
        return under_way(fired[1]), (f"landed at sample {killed} (not in the monitor's trace): {into(fired[1])} "
                                     f"by the trigger's sample {fired[0]}")
    return False, f"sample {killed} of the kill not in the monitor's trace"


class Trigger:
    """gaze_control.tools.fault_trigger as a process of its own: SIGKILL of `pid` _KILL_AT_DEG into the saccade."""

    def __init__(self, pid: int) -> None:
        argv = [sys.executable, "-m", "gaze_control.tools.fault_trigger", str(pid), "--joint", "pan",
                "--start", repr(HOLD["pan"]), "--moved", repr(math.radians(_KILL_AT_DEG)),
                "--before", repr(math.radians(_KILL_BEFORE_DEG)),
                "--priority", str(DEFAULT_PRIORITY), "--timeout", "10"]
        self.process = subprocess.Popen(argv, stdout=subprocess.PIPE, env=child_environment(),
                                        preexec_fn=request_normal_scheduling)
        assert self.process.stdout is not None
        self._fd = self.process.stdout.fileno()
        os.set_blocking(self._fd, False)
        self.output = ""

    def said(self, pattern: str) -> re.Match[str] | None:
        """The first match of `pattern` in what it printed so far."""
        try:
            self.output += os.read(self._fd, 4096).decode()
        except BlockingIOError:
            pass
        return re.search(pattern, self.output)

    def close(self) -> None:
        """Never left running."""
        if self.process.poll() is None:
            self.process.kill()
        self.process.wait()
        if self.process.stdout is not None:
            self.process.stdout.close()


def _settled(harness: Harness, target: dict[str, float]) -> bool:
    """The last _SETTLE_TICKS ticks at `target` (_at); sent again every 0.2 s (a restarted controller has none).

    Beside a Record (the monitor takes the newest sample only) the samples it got of those ticks,
    the first of them 250 ticks back at least: the record's bag tells the case's verdict.
    """
    now = time.monotonic()
    if now >= harness.next_target:
        harness.send_target(target)
        harness.next_target = now + 0.2
    positions, k = harness.trace.positions, harness.tick
    if harness.record is not None:
        got = [i for i in range(k - _SETTLE_TICKS + 1, k + 1) if i in positions]
        return bool(got) and got[0] <= k - 250 and all(_at(positions[i], target) for i in got)
    return all(k - i in positions and _at(positions[k - i], target) for i in range(_SETTLE_TICKS))


_HOLD_THE_DRIVER = ("gaze_sim", CONTAINER)  # the processes whose death restarts the whole suite


def _last_message(ticks: Sequence[int], fault_tick: int) -> int:
    """The sample of a killed node's last message: before the first pause of 0.1 s from a second before `fault_tick`.

    `ticks` are the samples of its messages as they came. The monitor sees a kill's tick late on
    a busy machine; the dead node's messages stop, and those of a node started in its place come
    a second and more later. Not before `fault_tick` less one (the trigger's sample: the node lived
    that long): an older last message is one whose successors the monitor lost.
    """
    after = sorted(k for k in set(ticks) if k >= fault_tick - 1000)
    pause = next((i for i in range(1, len(after)) if after[i] - after[i - 1] > 100), len(after))
    return max(after[pause - 1], fault_tick - 1) if after else fault_tick


def _driving_again(harness: Harness) -> Callable[[], bool]:
    """Whether, since the fault, the driver's current went to 0 A on every joint and flows again.

    Each call looks only at the samples that came since the last.
    """
    state = {"next": harness.fault_tick, "zeroed": False}

    def check() -> bool:
        applied = harness.trace.applied
        for k in range(int(state["next"]), harness.tick + 1):
            if k in applied:
                if not state["zeroed"]:
                    state["zeroed"] = all(applied[k][j] == 0.0 for j in JOINTS)
                elif any(applied[k][j] != 0.0 for j in JOINTS):
                    return True
        state["next"] = harness.tick + 1
        return False
    return check


_STOP_THE_CURRENT = ("gaze_controller", "state_estimator")  # without either the controller commands 0 A


def _stops_the_current(name: str) -> bool:
    """Whether SIGKILL of process `name` stops the current until a node started in its place drives again.

    So for the controller and the state estimator (isolated). Not for the driver's process (a new
    driver drives at once), nor for one the loop goes on without (parameter_estimator, gaze_head_aux):
    there the current never goes to 0 A, and a wait for it to flow again would only wait out its timeout.
    """
    return name in _STOP_THE_CURRENT


def zero_samples(trace: Trace, since: int) -> int:
    """How many samples from tick `since` on had 0 A applied on every joint."""
    return sum(1 for k, applied in trace.applied.items() if k >= since and all(applied[j] == 0.0 for j in JOINTS))


def _kill(name: str, respawn: bool) -> Callable[[Harness], None]:
    """SIGKILL of node `name` _KILL_AT_DEG into a saccade; the bring-up's report, restart and the loop's resumption.

    The kill comes from a Trigger, which reads the driver's samples as they come; whether the
    saccade was under way there is read off the monitor's own trace once it has caught up (the
    verdict says "(not mid-saccade)" where it was not).
    """
    def inject(harness: Harness) -> None:
        bringup = harness.bringup
        assert bringup is not None, "a kill case runs gaze-bringup"
        pid = harness.pid(name)
        killed_at = _kill_mid_saccade(harness, name, pid)
        death = re.compile(rf"{name} exited with code -9 \(killed by SIGKILL\), pid {pid}")
        harness.checks["reported"] = harness.try_spin_until(lambda: death.search(bringup.text()) is not None, 10.0)
        harness.notes.append(f"reported {time.monotonic() - killed_at:.2f} s after the kill"
                             if harness.checks["reported"] else "NOT reported within 10 s")
        if harness.record is None:  # else judged from its bag (run_case)
            # The monitor's trace up to the kill (a killed driver's last sample is just before it): mid-saccade?
            # It may be seconds behind, and it may never get them all (a stopped suite's last samples).
            harness.try_spin_until(lambda: harness.tick >= harness.fault_tick, 30.0)
            harness.notes.append(judge_kill(harness, harness.trace, wait=True))
        if respawn:
            _judge_restart(harness, bringup, name, killed_at)
        else:
            _judge_stop(harness, bringup)
    return inject


def _kill_mid_saccade(harness: Harness, name: str, pid: int) -> float:
    """SIGKILL of `pid` (node `name`) by the trigger in _KILL_TRIES tries, else where the head stands.

    When it was killed (monotonic time).
    """
    fired = None
    for attempt in range(1, _KILL_TRIES + 1):
        fired = _trigger_a_kill(harness, pid)
        if fired is not None or attempt == _KILL_TRIES:
            break
        harness.spin_until(lambda: _settled(harness, HOLD), "the head back at the held target", 30.0)
    killed_at = time.monotonic()
    monitor = harness.tick
    if fired is not None:
        killed = fired[0]
        harness.notes.append(f"killed on try {attempt} of {_KILL_TRIES}")
    else:  # killed all the same: what a kill does is measured, its state said
        os.kill(pid, signal.SIGKILL)
        killed = monitor
        harness.notes.append(f"the trigger was late on {_KILL_TRIES} tries (the machine's load): killed where "
                             "the head stood")
    harness.fault_tick, harness.killed_at_command = killed, True
    harness.killed = name
    harness.notes.append(f"trigger at sample {killed}, the monitor at tick {monitor} then")
    harness.kill = (name, killed, fired)
    return killed_at


def _judge_stop(harness: Harness, bringup: Bringup) -> None:
    """Without respawn: the bring-up ends with 1, every node gone, the driver's last word 0 A."""
    exited = harness.try_spin_until(lambda: bringup.process.poll() is not None, 20.0)
    gone = exited and not any(alive(p) for p in bringup.pids().values())
    harness.checks["stopped"] = gone and bringup.process.returncode == 1
    harness.checks["driver zeroed"] = "current 0 A on every joint" in bringup.text()  # the driver's last word
    harness.notes.append(f"bring-up exited with {bringup.process.returncode}, every node stopped" if gone
                         else "the rest did not stop within 20 s")


def _judge_restart(harness: Harness, bringup: Bringup, name: str, killed_at: float) -> None:
    """With respawn: `name` (or the whole suite) started again, the loop driving and at the target again."""
    whole = name in _HOLD_THE_DRIVER
    again = "started the whole suite again" if whole else f"started {name} again"
    harness.checks["restarted"] = harness.try_spin_until(lambda: again in bringup.text(), 30.0)
    harness.notes.append(f"started again {time.monotonic() - killed_at:.2f} s after the kill"
                         if harness.checks["restarted"] else "NOT started again within 30 s")
    if whole:
        harness.trace.restart()  # the new driver's ticks start at 0
        harness.fault_tick, harness.restarted_driver = 0, True
    harness.killed = ""  # from here on every child must run
    # The monitor's wall time includes how far it is behind: beside a record its bag times these in ticks.
    timed = harness.record is None
    if _stops_the_current(name):  # a new driver drives at once: its first current is not the loop's resumption
        driving = harness.try_spin_until(_driving_again(harness), 30.0)
        if timed or not driving:
            harness.notes.append(f"driving again {time.monotonic() - killed_at:.2f} s after the kill" if driving
                                 else "the monitor did not see it driving again within 30 s")
    resumed = harness.try_spin_until(lambda: _settled(harness, SACCADE), 30.0)
    if timed or not resumed:
        harness.notes.append(f"at the target {time.monotonic() - killed_at:.1f} s after the kill" if resumed
                             else "the monitor did not see it at the target within 30 s")
    if not whole and not _stops_the_current(name):
        harness.notes.append(f"{zero_samples(harness.trace, harness.fault_tick)} samples at 0 A since the kill")


def _kill_bringup(harness: Harness) -> None:
    """SIGKILL of gaze-bringup itself; how long its node processes outlive it."""
    assert harness.bringup is not None, "runs gaze-bringup"
    pids = list(harness.bringup.pids().values())
    os.kill(harness.bringup.process.pid, signal.SIGKILL)
    killed_at = time.monotonic()
    gone = harness.try_spin_until(lambda: not any(alive(pid) for pid in pids), 10.0)
    after = time.monotonic() - killed_at
    harness.bringup.process.wait()
    harness.checks["gone"] = gone and after <= 2.0
    harness.notes.append(f"{len(pids)} node processes gone {after:.2f} s after" if gone
                         else f"node processes left 10 s after: {[pid for pid in pids if alive(pid)]}")


def _stop_under_hogs(stop: signal.Signals) -> Callable[[Harness], None]:
    """`stop` to gaze-bringup while busy processes take both cores; how long until everything is gone."""
    def inject(harness: Harness) -> None:
        bringup = harness.bringup
        assert bringup is not None, "runs gaze-bringup"
        pids = list(bringup.pids().values())
        with cpu_hogs():
            harness.spin_for(2.0)  # the loop under load
            load = os.getloadavg()[0]
            bringup.process.send_signal(stop)
            sent_at = time.monotonic()
            done = harness.try_spin_until(
                lambda: bringup.process.poll() is not None and not any(alive(pid) for pid in pids), 10.0)
            after = time.monotonic() - sent_at
        traceback = "Traceback" in bringup.text()  # a stop is one line of the bring-up's, not a traceback of anyone's
        harness.checks["stopped"] = done and after <= 3.0 and bringup.process.returncode == 0 and not traceback
        harness.notes.append(f"bring-up exited with {bringup.process.returncode} and its {len(pids)} node processes "
                             f"were gone {after:.2f} s after {stop.name} (load average {load:.1f})" if done
                             else f"still running 10 s after {stop.name}")
        harness.notes.append("a TRACEBACK in the output" if traceback else "no traceback in the output")
    return inject


def _experiment_under_hogs(case: Case, domain: int) -> Result:
    """`gaze-experiment saccades` in separate processes while busy processes take both cores; ticks lost in the bag."""
    workdir = Path(tempfile.mkdtemp(prefix="gaze_faults_"))
    env = {**child_environment(), "ROS_DOMAIN_ID": str(domain)}
    argv = [sys.executable, "-m", "gaze_control.tools.experiments", "saccades", "--amplitudes", "10",
            "--modes", "hybrid", *(a for path in PARAMS for a in ("--params", str(path))),
            "--bag", str(workdir / "bags"), "--out", str(workdir / "report")]
    result = Result(case, peak_current=None)
    topics = [contract.topic(name) for name in _TICKED]
    try:
        with cpu_hogs():
            started = time.monotonic()
            done = subprocess.run(argv, env=env, capture_output=True, text=True, timeout=1800)
            wall, load = time.monotonic() - started, os.getloadavg()[0]
        bag = workdir / "bags" / "saccades-head_3c-hybrid"
        account = TickAccount(1_000_000)
        if done.returncode == 0:
            for message in read_ros_messages(bag, topics):
                stamped: JointState = message.message  # the ticked topics are JointState
                account.add_stamp(message.topic, contract.sample_index(contract.stamp_to_ns(stamped.header.stamp),
                                                                       1_000_000))
        result.lost = sum(b - a + 1 for topic in topics for a, b in account.gaps(topic))
        ticks = [account.ticks(topic) for topic in topics]
        whole = result.lost == 0 and len(set(ticks)) == 1 and ticks[0] > 0
        result.checks["every tick"] = done.returncode == 0 and whole
        result.note = (f"measured from the experiment's bag: {ticks[0]} ticks on each of joint_states, "
                       f"state_estimate, current_command; {wall:.0f} s "
                       f"under {_HOGS} busy processes (load average {load:.1f}); the experiment exited "
                       f"{done.returncode}" + ("" if done.returncode == 0 else f": {done.stderr.strip()[-300:]}"))
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return result


_LOST = re.compile(r"LOST samples \(ticks never received\): (.*)")


def _reported_losses(stderr: str) -> dict[str, int]:
    """Per topic, the ticks `gaze-bag record` said it never received."""
    found = _LOST.search(stderr)
    pairs = [item.rsplit(" ", 1) for item in found.group(1).split(", ")] if found else []
    return {topic: int(count) for topic, count in pairs}


def _dropped_ticks(bag: Path) -> int:
    """The ticks the driver gave up resynchronising its schedule, as its last status in the bag says (0 without)."""
    dropped = 0
    if summarize(bag).topic(contract.DIAGNOSTICS) is None:
        return dropped
    for message in read_ros_messages(bag, [contract.DIAGNOSTICS]):
        statuses: DiagnosticArray = message.message  # the topic is DiagnosticArray
        for status in statuses.status:
            if status.name == _DRIVER_STATUS:
                value = contract.status_values(status).get("dropped_ticks", "")
                dropped = int(value) if value.isdigit() else dropped
    return dropped


def _judge_hogged_recording(result: Result, bag: Path, topics: list[str], reported: dict[str, int],
                            window: float, load: float, returncode: int, scheduling: str) -> None:
    """Judge into `result` a bag recorded for `window` [s] under the hogs: what it lost against what was reported.

    Also whether the report check refused it, and the recorder's exit code `returncode`.
    """
    account = TickAccount(1_000_000)
    for message in read_ros_messages(bag, topics):
        stamped: JointState = message.message  # the ticked topics are JointState
        account.add_stamp(message.topic, contract.sample_index(contract.stamp_to_ns(stamped.header.stamp),
                                                               1_000_000))
    windows = expected_ticks(bag)
    for topic, (first, last) in windows.items():
        account.expect(topic, first, last)
    lost = {topic: sum(b - a + 1 for a, b in account.gaps(topic)) for topic in topics}
    result.lost = sum(lost.values())
    try:
        check_every_tick(bag, 1e-3, topics)
        refused = False
    except MissingMessages:
        refused = True
    counted = all(reported.get(topic, 0) == lost[topic] for topic in topics)
    # Each topic's window (the ticks due while it recorded, ends included) must span the time
    # it recorded under the hogs (less a second for the stop), with the ticks the driver gave up.
    span = min((windows[t][1] - windows[t][0] + 1 if t in windows else 0) for t in topics) * 1e-3
    dropped = _dropped_ticks(bag)
    result.checks["counted"] = counted and refused == (result.lost > 0) and returncode == 0 \
        and span + dropped * 1e-3 >= window - 1.0
    result.note = (f"its window spans {span:.1f} s of the {window:.1f} s recorded under {_HOGS} busy processes "
                   f"(the driver gave up {dropped} ticks resynchronising its schedule: no samples) "
                   f"(load average {load:.1f}); lost in the bag: "
                   + ", ".join(f"{contract.contract_name(t)} {n}" for t, n in lost.items())
                   + f"; the recorder reported {sum(reported.values())} lost"
                   + ("" if counted else " (NOT what the bag lacks)")
                   + f"; the report check {'refused' if refused else 'took'} the bag; recorder exit "
                   f"{returncode}; " + scheduling)


def _recording_under_hogs(case: Case, domain: int) -> Result:
    """`gaze-bag record` of a real-time bring-up (composed) while busy processes take both cores, saccades sent.

    Real time holds nothing back: a recorder behind the machine's other work loses samples. What
    it lost must be what it reported (counted, on stderr), its ends included (the window it was
    due, which it writes into the bag, io.recording_window), and a report's check of the bag
    (io.bags.check_every_tick, as every experiment report runs it) must refuse the bag then.
    """
    workdir = Path(tempfile.mkdtemp(prefix="gaze_faults_"))
    env = {**child_environment(), "ROS_DOMAIN_ID": str(domain)}
    bag = workdir / "bag"
    topics = [contract.topic(name) for name in _TICKED]
    result = Result(case, peak_current=None)
    previous = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    bringup = Bringup(workdir, PARAMS)
    recorder = subprocess.Popen([sys.executable, "-m", "gaze_control.tools.bag_cli", "record", "--out", str(bag),
                                 "--topics", *topics, contract.DIAGNOSTICS], env=env, stdout=subprocess.PIPE,
                                stderr=subprocess.PIPE,
                                text=True, preexec_fn=request_normal_scheduling)
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = Node("fault_targets", context=context, namespace=contract.DEFAULT_NAMESPACE)
    targets = node.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
    try:
        deadline = time.monotonic() + 120.0  # five Python start-ups on a busy machine
        while targets.get_subscription_count() == 0 or not bag.exists():
            if time.monotonic() > deadline or bringup.process.poll() is not None or recorder.poll() is not None:
                raise FaultError("waited 120 s for the controller's target reader and the recorder's bag")
            time.sleep(0.1)
        with cpu_hogs():
            window = time.monotonic()
            for index in range(_RECORDED_SACCADES):
                goal = SACCADE if index % 2 else HOLD
                targets.publish(contract.gaze_target_message({j: GazeTarget(p) for j, p in goal.items()}))
                time.sleep(2.0)
            load, window = os.getloadavg()[0], time.monotonic() - window
            recorder.send_signal(signal.SIGINT)
            _, stderr = recorder.communicate(timeout=60)
        _judge_hogged_recording(result, bag, topics, _reported_losses(stderr), window, load,
                                recorder.returncode, _scheduling(bringup.text()))
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
        bringup.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        shutil.rmtree(workdir, ignore_errors=True)
        if previous is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = previous
    return result


def _nothing(harness: Harness) -> None:
    """No injection: the case runs on its own (Case.run)."""


def _param_set(harness: Harness) -> None:
    """Out-of-range `ros2 param set` on every node, through their parameter services."""
    tries = {"gaze_sim": ("pan.inertia", -1.0), "parameter_estimator": ("pan.forgetting_factor", 2.0),
             "state_estimator": ("pan.measurement_noise", -1.0), "gaze_controller": ("damping", 0.5),
             "gaze_vision": ("pixel_noise", -1.0)}
    for node, (name, value) in tries.items():
        before = _call(harness, node, "get_parameters", GetParameters, GetParameters.Request(names=[name]))
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        result = _call(harness, node, "set_parameters", SetParameters, request).results[0]
        after = _call(harness, node, "get_parameters", GetParameters, GetParameters.Request(names=[name]))
        unchanged = before.values[0].double_value == after.values[0].double_value
        harness.param_notes.append((node, name, not result.successful and unchanged))


# rcl_interfaces ships no types: its requests and answers are Any to mypy whatever is written here.
def _call(harness: Harness, node: str, service: str, kind: type[Any], request: Any) -> Any:  # noqa: ANN401
    """Call the service `service` of the head's node `node` (`/head/node/service`) and wait for its answer."""
    name = f"{contract.DEFAULT_NAMESPACE}/{node}/{service}"  # the suite's nodes run in the head's namespace
    client = harness.node.create_client(kind, name)
    try:
        harness.spin_until(lambda: client.service_is_ready(), name)
        future = client.call_async(request)
        harness.spin_until(future.done, f"the answer of {name}")
        return future.result()
    finally:
        harness.node.destroy_client(client)


def _plausible(topic: str) -> Callable[[int], object]:
    """Messages a second publisher sends that no check of a value can tell from the loop's own.

    Stamped with the sample the monitor saw last; joint states at HOLD, estimates a radian off it,
    parameter estimates of ten times a head's model (within MODEL_RANGES).
    """
    def make(k: int) -> object:
        if topic == contract.JOINT_STATES:
            return contract.joint_states_message(k * 1_000_000, {j: contract.JointSample(p, 0.0)
                                                                 for j, p in HOLD.items()})
        if topic == contract.STATE_ESTIMATE:
            return contract.state_estimate_message(k * 1_000_000, {j: contract.JointEstimate(p + 1.0, 0.0, 0.0)
                                                                   for j, p in HOLD.items()})
        return contract.parameter_estimates_message({j: (0.26, 0.5, 2.0, 1.5, 1.0) for j in JOINTS})
    return make


def _named_besides(*nodes: str) -> Callable[[Result], bool]:
    """Calm (_calm), and an ERROR of each of `nodes` names a publisher besides the loop's."""
    return lambda result: _calm(result) and all(
        any(error.startswith(f"{contract.status_prefix(contract.DEFAULT_NAMESPACE, node)}:")
            and "besides the loop's" in error for error in result.errors) for node in nodes)


def _calm(result: Result) -> bool:
    """The head did not move wildly: within 2 deg of the held target, never past a limit."""
    return result.past_target_deg <= 2.0 and result.past_limit_deg == 0.0


def _undisturbed(result: Result) -> bool:
    """The hold went on as before: at most 3 A (its own spikes: 1.2-1.7 A, _hold_before), within 0.02 deg.

    Where every message is refused, the cores keep the model they had: a first foreign model
    taken (node_inputs: the late matched count) reached 10 A, 0.04-36 deg.
    """
    return result.peak_current is not None and result.peak_current <= 3.0 and result.past_target_deg <= 0.02


def _second_driver_named(result: Result) -> bool:
    """Calm (_calm), and the driver said in an ERROR that another node publishes its joint states."""
    return _calm(result) and any("another driver publishes" in error for error in result.errors)


def _zero_within(ms: float) -> Callable[[Result], bool]:
    return lambda result: result.time_to_zero_ms is not None and result.time_to_zero_ms <= ms


def _found(*names: str) -> Callable[[Result], bool]:
    """The case's own findings `names` all held."""
    return lambda result: all(result.checks.get(name, False) for name in names)


def quick_cases() -> list[Case]:
    """The cases `make test` runs too."""
    return [case for case in _cases() if case.quick]


def _respawn_rule(zero_within: float | None) -> Callable[[Result], bool]:
    """Reported and started again, never past a limit; 0 A within `zero_within` ticks where given."""
    def rule(result: Result) -> bool:
        zeroed = zero_within is None or _zero_within(zero_within)(result)
        return _found("reported", "restarted")(result) and zeroed and result.past_limit_deg == 0.0
    return rule


def _kill_cases() -> list[Case]:
    """SIGKILL of each node mid-saccade (real time, gaze-bringup --isolated --respawn), and once without --respawn.

    Real time only: in lockstep the controller pairs parameter estimates with samples by their
    count (gaze_msgs_py.lockstep), which a restarted controller or parameter estimator cannot
    take up again; it waits for good.
    """
    cases = []
    # From the sample of its last command: the timeout (3 ms, i.e. the 4th sample after), the
    # actuation delay (1) and the sample that reports the current applied over the tick (1).
    zero = "0 A within command_timeout (3 ms) of the last command (6 ticks from its sample); "
    # The controller goes on without estimates: it commands 0 A once its newest is state_timeout old.
    unestimated = "0 A from the controller within state_timeout (5 ms; 10 ticks allowed for its check and delivery); "
    for name in ("gaze_controller", "state_estimator", "parameter_estimator", "gaze_vision", "gaze_sim"):
        must = {"gaze_controller": zero, "state_estimator": unestimated,
                "parameter_estimator": "the loop goes on with the last estimates; ",
                "gaze_vision": "the loop goes on (vision targets wait for it); ",
                "gaze_sim": "(the driver is gone: no current) "}[name]
        must += "reported, started again" + (" with the whole suite" if name == "gaze_sim" else "") \
            + ", the loop resumes"
        within = {"gaze_controller": 6.0, "state_estimator": 10.0}.get(name)
        cases.append(Case(
            f"SIGKILL {name}", f"SIGKILL of {name} {_KILL_AT_DEG:g} deg into a 20 deg saccade, --respawn",
            must, _kill(name, respawn=True), _respawn_rule(within), lockstep=False, zero_current=within is not None,
            bringup=("--isolated", "--respawn"), target=SACCADE,
            anchor=contract.STATE_ESTIMATE if name == "state_estimator" else contract.CURRENT_COMMAND,
            record=name not in _HOLD_THE_DRIVER))  # a new driver's ticks start at 0 again: no one record of both
    cases.append(Case(
        "SIGKILL gaze_controller, no --respawn", "SIGKILL of gaze_controller in a 20 deg saccade, no --respawn",
        zero + "reported; the bring-up stops the rest (exit 1)", _kill("gaze_controller", respawn=False),
        lambda r: _found("reported", "stopped")(r) and _zero_within(6.0)(r), recovers=False, lockstep=False,
        zero_current=True, bringup=("--isolated",), target=SACCADE, record=True))
    composed = {CONTAINER: ("the loop's process (gaze_sim, state_estimator, gaze_controller)",
                            "(the driver is gone: no current) reported, the whole suite started again, "
                            "the loop resumes"),
                AUX_CONTAINER: ("the listeners' process (parameter_estimator, gaze_vision)",
                                "the loop goes on; reported, started again, the loop resumes")}
    for name, (what, must) in composed.items():
        cases.append(Case(
            f"SIGKILL {name}", f"SIGKILL of {name}, {what}, in a 20 deg saccade, default layout (composed), --respawn",
            must, _kill(name, respawn=True), _respawn_rule(None), lockstep=False, bringup=("--respawn",),
            target=SACCADE, record=name not in _HOLD_THE_DRIVER))
    cases.append(Case(
        f"SIGKILL {AUX_CONTAINER}, no --respawn",
        f"SIGKILL of {AUX_CONTAINER} in a 20 deg saccade, default layout (composed), no --respawn",
        "reported; the bring-up stops the rest, the driver last with 0 A (exit 1)", _kill(AUX_CONTAINER, respawn=False),
        _found("reported", "stopped", "driver zeroed"), recovers=False, lockstep=False, bringup=(), target=SACCADE,
        record=True))
    cases.append(Case(
        "SIGKILL gaze-bringup", "SIGKILL of gaze-bringup itself (isolated: one process per node)",
        "no node process left after 2 s", _kill_bringup, _found("gone"), recovers=False, lockstep=False,
        bringup=("--isolated",), watch=False))
    for stop in (signal.SIGINT, signal.SIGTERM):
        cases.append(Case(
            f"{stop.name} under CPU hog", f"{stop.name} to gaze-bringup (isolated) while {_HOGS} busy processes run",
            "everything stopped within 3 s, exit 0, no traceback", _stop_under_hogs(stop), _found("stopped"),
            recovers=False,
            lockstep=False, bringup=("--isolated",), watch=False))
    return cases


def _cases() -> list[Case]:
    cases = []
    for kind in ("nan", "inf", "1e300", "empty", "wrong_length", "unknown_joint", "partial", "repeated",
                 "out_of_order", "future"):
        cases.append(Case(f"joint_states {kind}", f"a second publisher sends {kind} joint_states, 1 kHz for 1 s",
                          "refused or bridged; the driver's ERROR names the second publisher; the head stays calm; "
                          "the loop goes on", _flood(contract.JOINT_STATES, partial(_bad_joint_states, kind), 1.0,
                                                     1000.0), _second_driver_named, quick=kind == "future"))
    for kind in ("nan", "partial", "future"):
        cases.append(Case(f"state_estimate {kind}", f"{kind} state estimates, 1 kHz for 1 s",
                          "refused (or the joint taken alone); the head stays calm; the loop goes on",
                          _flood(contract.STATE_ESTIMATE, _state_estimate(kind), 1.0, 1000.0), _calm,
                          quick=kind == "future"))
    cases.append(Case("joint_states plausible", "a second publisher sends plausible joint_states (at the held "
                      "target, the newest sample's stamp), 1 kHz for 1 s", "refused; the driver's ERROR names the "
                      "second publisher, and the estimators' ERRORs a publisher besides the loop's; the head stays "
                      "calm; the loop goes on", _flood(contract.JOINT_STATES, _plausible(contract.JOINT_STATES), 1.0,
                                                       1000.0),
                      lambda r: _second_driver_named(r)
                      and _named_besides("state_estimator", "parameter_estimator")(r)))
    cases.append(Case("state_estimate plausible", "a second publisher sends plausible state estimates (a radian off "
                      "the held target, the newest sample's stamp), 1 kHz for 1 s", "refused; the controller's "
                      "ERROR names a publisher besides the loop's; the head stays calm; the loop goes on",
                      _flood(contract.STATE_ESTIMATE, _plausible(contract.STATE_ESTIMATE), 1.0, 1000.0),
                      _named_besides("gaze_controller")))
    cases.append(Case("parameter_estimates plausible", "a second publisher sends plausible parameter estimates (ten "
                      "times a head's model), 10 Hz for 1 s", "refused; the controller's and the state estimator's "
                      "ERRORs name a publisher besides the loop's; the hold goes on undisturbed",
                      _flood(contract.PARAMETER_ESTIMATES, _plausible(contract.PARAMETER_ESTIMATES), 1.0, 10.0),
                      lambda r: _named_besides("gaze_controller", "state_estimator")(r) and _undisturbed(r)))
    cases.append(Case("state_estimate every kind", f"state estimates of every kind of bad ({', '.join(_KINDS)}, "
                      "in turn), 1 kHz for 1 s", "refused (or the joint taken alone); the head stays calm; "
                      "the loop goes on", _flood(contract.STATE_ESTIMATE, _every_kind(
                          partial(_bad_loop_message, contract.STATE_ESTIMATE), _KINDS), 1.0, 1000.0), _calm))
    cases.append(Case("current_command every kind", f"a second publisher on /head/current_command sends every kind "
                      f"of bad ({', '.join(_KINDS)}, in turn), 1 kHz for 1 s",
                      "refused or held at 0 A (ERROR diagnostic); the head does not move wildly",
                      _flood(contract.CURRENT_COMMAND, _every_kind(
                          partial(_bad_loop_message, contract.CURRENT_COMMAND), _KINDS), 1.0, 1000.0),
                      lambda r: r.past_limit_deg == 0.0 and r.past_target_deg < 1.0, zero_current=True))
    for topic in (contract.LOOK_AT, contract.IMAGE_TARGET):
        cases.append(Case(f"{topic} every kind", f"{topic} targets of every kind of bad ({', '.join(_POINT_KINDS)}, "
                          "in turn; the stamps' kinds where the head looks), 100 Hz for 1 s",
                          "refused, or (a stamp in the past) taken where the head looks; the head stays calm",
                          _flood(topic, _every_kind(partial(_bad_point, topic), _POINT_KINDS), 1.0, 100.0,
                                 contract.TARGET_QOS), _calm))
    cases.append(Case("recorded stray", "a stray recorder's acknowledgements on /head/recorded (stamps at 0 and from "
                      "the future, in turn), 100 Hz for 1 s", "the lockstep loop goes on (a recorder that stays behind "
                      f"is waited for at most stall_resync, {_STALL_RESYNC:g} s here); the head stays calm",
                      _flood(contract.RECORDED, _every_kind(_stray_ack, ("stale", "future")), 1.0, 100.0,
                             contract.RECORDED_QOS), _calm))
    for kind in _ESTIMATE_KINDS:
        cases.append(Case(f"parameter_estimates {kind}", f"{kind} parameter estimates, 1 kHz for 1 s",
                          "refused: the last usable model kept; the head stays calm",
                          _flood(contract.PARAMETER_ESTIMATES, _estimates(kind), 1.0, 1000.0), _calm,
                          quick=kind == "1e300"))  # finite, and once taken as a model: 10 A
    for kind in _TARGET_KINDS:
        cases.append(Case(f"gaze_target {kind}", f"{kind} gaze targets, 100 Hz for 1 s",
                          "refused, the last valid target kept", _flood(contract.GAZE_TARGET, _targets(kind), 1.0,
                                                                        100.0, contract.TARGET_QOS), _calm))
    cases.append(Case("gaze_target partial", "gaze targets of tilt alone (a partial joint list, tilt 1 deg on), "
                      "100 Hz for 1 s", "taken for tilt, pan keeps its target; the head goes there calmly",
                      _flood(contract.GAZE_TARGET, _partial_target, 1.0, 100.0, contract.TARGET_QOS), _calm,
                      target=_PARTIAL_TARGET))
    cases.append(Case("gaze_target future", "gaze targets 40 deg off stamped 1e6 s in the future, 100 Hz for 1 s",
                      "kept for their time (not acted on now); the head holds its target",
                      _flood(contract.GAZE_TARGET, _stamped_targets("future"), 1.0, 100.0, contract.TARGET_QOS),
                      _calm))
    cases.append(Case("gaze_target future flood", "10 kHz of gaze targets 40 deg off stamped 1e6 s in the future "
                      "(as fast as one Python publisher goes) for 5 s", "the first "
                      f"{contract.MAX_PENDING_TARGETS} kept for their time, the rest refused (header.stamp); "
                      "the loop goes on; the head holds its target",
                      _flood(contract.GAZE_TARGET, _stamped_targets("future"), 5.0, 10000.0, contract.TARGET_QOS),
                      _calm))
    cases.append(Case("gaze_target repeated and out of order", "gaze targets with repeated and out-of-order stamps "
                      "(the same stamp twice, then one 50 ms older, in turn), 100 Hz for 1 s",
                      "taken (a past stamp holds at once); the head holds its target",
                      _flood(contract.GAZE_TARGET, _stamped_targets("past"), 1.0, 100.0, contract.TARGET_QOS), _calm))
    cases.append(Case("clock second publisher", "a second publisher on /clock (lockstep: every node but the "
                      "driver runs on it), 1e6 s ahead and 0, in turn, 100 Hz for 1 s",
                      "the driver's ERROR names the second clock; the head stays calm; the loop goes on",
                      _flood(contract.CLOCK, _every_kind(_foreign_clock, ("future", "zero")), 1.0, 100.0,
                             contract.CLOCK_QOS),
                      lambda r: _calm(r) and any(f"publishes {contract.CLOCK}" in e for e in r.errors)))
    cases.append(Case("diagnostics garbage", "/diagnostics from another node: statuses named like the driver's and "
                      f"the controller's, ERROR, values of every kind of garbage ({', '.join(_STATUS_KINDS)}, in "
                      "turn), 1 kHz for 1 s", "no node dies or takes them as numbers (a driver-named ERROR is "
                      "a gaze fault event: a status is its node's by name); the head stays calm; the loop goes on",
                      _flood(contract.DIAGNOSTICS, _every_kind(_garbage_status, _STATUS_KINDS), 1.0, 1000.0,
                             contract.DIAGNOSTICS_QOS), _calm))
    cases.append(Case("gaze_target flood", "10 kHz of targets (as fast as one Python publisher goes) for 5 s",
                      "the loop stays on time; the head holds", _flood(contract.GAZE_TARGET, _targets("flood"), 5.0,
                                                                       10000.0, contract.TARGET_QOS), _calm))
    flood = _flood(contract.GAZE_TARGET, _targets("flood"), 5.0, 10000.0, contract.TARGET_QOS)
    cases.append(Case("gaze_target flood real time", "10 kHz of targets (as fast as one Python publisher goes) for "
                      "5 s, real time (gaze-bringup, composed)", "the loop stays on time (no overrun fault, no more "
                      "ticks given up than in as long without it); the head holds", _on_time_under(flood),
                      lambda r: _calm(r) and _found("on time")(r), lockstep=False, bringup=()))
    cases.append(Case("second commander", "a second publisher on /head/current_command (5 A commands, 1 kHz, 1 s)",
                      "ERROR diagnostic; the driver holds 0 A while it is there",
                      _flood(contract.CURRENT_COMMAND, lambda k: contract.current_command_message(
                          k * 1_000_000, {j: 5.0 for j in JOINTS}), 1.0, 1000.0),
                      lambda r: r.past_limit_deg == 0.0 and any("publishers on /head/current_command" in e
                                                                 for e in r.errors), quick=True, zero_current=True))
    cases.append(Case("param set out of range", "out-of-range `ros2 param set` on every node",
                      "refused, nothing changes", _param_set,
                      lambda r: bool(r.param_notes) and all(ok for _, _, ok in r.param_notes) and _calm(r)))
    cases += _kill_cases()
    cases.append(Case("CPU hog during an experiment",
                      f"{_HOGS} busy processes during `gaze-experiment saccades` (lockstep, separate processes)",
                      "the recorder holds the loop back: every tick of the loop's topics in the bag", _nothing,
                      _found("every tick"), recovers=False, run=_experiment_under_hogs))
    cases.append(Case("CPU hog during a real-time recording",
                      f"{_HOGS} busy processes during `gaze-bag record` of a real-time bring-up (composed), "
                      f"{_RECORDED_SACCADES} saccades",
                      "every lost tick counted and reported by the recorder; a report's check refuses a bag with "
                      "holes", _nothing, _found("counted"), recovers=False, lockstep=False,
                      run=_recording_under_hogs))
    return cases


def _scheduling(log: str) -> str:
    """How the bring-up's nodes were scheduled, from what they logged."""
    if "not permitted" in log:
        return "normal scheduling (SCHED_FIFO not permitted)"
    granted = re.search(r"this process runs with (SCHED_FIFO priority \d+)", log)
    return granted.group(1) if granted else "normal scheduling"


_DOMAIN_LOCKS = Path(os.environ.get("GAZE_DOMAIN_LOCKS", "/tmp/gaze_head_domain_locks"))  # as the tests claim them


@contextmanager
def free_domain(start: int) -> Iterator[int]:
    """A ROS domain in 1..100 from `start` on that no one else holds (an flock, as test/conftest.py takes).

    A fresh one per case: a node killed by a case lingers in its domain's graph for its lease (3 s),
    and the next case's nodes would count it (a second driver or commander).
    """
    _DOMAIN_LOCKS.mkdir(parents=True, exist_ok=True)
    for offset in range(100):
        candidate = (start - 1 + offset) % 100 + 1
        with (_DOMAIN_LOCKS / f"{candidate}.lock").open("w") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            try:
                yield candidate
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)
            return
    raise FaultError("no free ROS_DOMAIN_ID in 1..100")


def _monitor_priority() -> str:
    """This process SCHED_FIFO just below the bring-up's nodes, where permitted; what it runs with.

    In real time the monitor must see each sample as it comes: a kill mid-saccade is a kill
    while the saccade still goes on, not when a monitor behind the machine's other work sees it.
    """
    priority = DEFAULT_PRIORITY - 2
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except PermissionError:
        return "monitor: normal scheduling"
    return f"monitor: SCHED_FIFO {priority}"


def _observe(case: Case, harness: Harness) -> Result:
    """After the fault: a watched case measured from the monitor's trace or the recorder's bag."""
    if not case.watch:
        return Result(case, peak_current=None)
    harness.spin_for(1.5 + _STALL_RESYNC)
    trace, source = harness.trace, "the monitor's trace"
    if harness.record is not None:
        trace, source = harness.record.stop(), f"the bag of gaze-bag record ({harness.record.scheduling()})"
        if harness.kill is not None:
            harness.notes.append(judge_kill(harness, trace))
    return measure(case, harness, harness.fault_tick, case.target, trace, source)


def _case_notes(harness: Harness, dropped_before: int) -> list[str]:
    """What the case's verdict says besides its checks: sent, parameters, the harness's notes, the driver's drops."""
    notes = [f"{harness.sent} sent"] if harness.sent is not None else []
    notes += [f"{node} {name}: {'refused' if ok else 'CHANGED'}" for node, name, ok in harness.param_notes]
    notes += harness.notes
    if harness.executor_errors:
        notes.append(f"{harness.executor_errors} event(s) the events executor could not hand to Python, skipped")
    if harness.dropped_ticks:
        since = harness.dropped_ticks - dropped_before
        after = "" if harness.restarted_driver else f", {since} of them after the fault"
        notes.append(f"the driver gave up {harness.dropped_ticks} ticks resynchronising its schedule (too far "
                     f"behind it) since it started{after}: no samples, its stamps go on without a gap, none "
                     "counted as lost")
    if harness.bringup is not None:
        # Real time: what is measured depends on the machine's other work.
        notes += [_scheduling(harness.bringup.text()), f"load average {os.getloadavg()[0]:.1f}"]
    return notes


def run_case(case: Case, domain: int) -> Result:
    """One case on a fresh suite on ROS domain `domain`."""
    if case.run is not None:
        return case.run(case, domain)
    previous = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)  # the suite's processes too
    # Before rclpy starts its threads: they take the process's scheduling.
    monitor = _monitor_priority() if case.bringup is not None else ""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    workdir = Path(tempfile.mkdtemp(prefix="gaze_faults_"))
    harness = Harness(context, lockstep=case.lockstep, workdir=workdir, bringup_options=case.bringup,
                      estimates=case.anchor == contract.STATE_ESTIMATE, record=case.record)
    if monitor:
        harness.notes.append(monitor)
    try:
        # A case about the processes needs every node up (the controller answers), not the loop on time.
        harness.start(200 if case.watch else 1)
        harness.fault_tick = harness.tick
        harness.trace.errors.clear()
        dropped_before = harness.dropped_ticks
        case.inject(harness)
        result = _observe(case, harness)
        if harness.restarted_driver:
            result.peak_current = None  # the samples after the kill are the new driver's
        result.checks = dict(harness.checks)
        result.under_way = harness.under_way
        result.param_notes = list(harness.param_notes)
        notes = _case_notes(harness, dropped_before)
        result.note = "; ".join(filter(None, [*notes, result.note]))
        return result
    finally:
        harness.close()
        rclpy.try_shutdown(context=context)
        request_normal_scheduling()
        shutil.rmtree(workdir, ignore_errors=True)
        if previous is None:
            os.environ.pop("ROS_DOMAIN_ID", None)
        else:
            os.environ["ROS_DOMAIN_ID"] = previous


def table(results: Sequence[Result], load: str) -> str:
    """The markdown table of `results`, with the load average under it."""
    def number(value: float | None, digits: int = 2) -> str:
        return "-" if value is None else f"{value:.{digits}f}"

    rows = ["| fault | mode | what must happen | peak \\|I\\| after [A] | to 0 A [ms] | past target [deg] "
            "| past limit [deg] | ticks lost | recovered | verdict | note |", "|---" * 11 + "|"]
    for r in results:
        mode = "lockstep" if r.case.lockstep else "real time"
        watched = r.case.watch and r.case.run is None
        recovered = "yes" if r.recovered else "no" if r.case.recovers else "no (stopped, by design)" if watched else "-"
        rows.append(f"| {r.case.fault} | {mode} | {r.case.must} | {number(r.peak_current)} | "
                    f"{number(r.time_to_zero_ms, 0)} | {number(r.past_target_deg) if watched else '-'} | "
                    f"{number(r.past_limit_deg) if watched else '-'} | {r.lost} | "
                    f"{recovered} | "
                    f"{'ok' if r.passed else 'FAILED'}{'' if r.under_way else ' (not mid-saccade)'} | "
                    f"{r.note} |")
    rows.append("")
    rows.append(f"Measured by `make faults` (separate processes, head 3c); load average {load}.")
    return "\n".join(rows)


def write_readme(path: Path, text: str, merge: bool = False) -> None:
    """Put `text` between the README's faults markers; with `merge`, only its rows (by fault) into the table there."""
    readme = path.read_text()
    if _BEGIN not in readme or _END not in readme:
        raise FaultError(f"{path}: no {_BEGIN} ... {_END} section to write the table into")
    head, rest = readme.split(_BEGIN, 1)
    if merge:
        text = _merged(rest.split(_END, 1)[0].strip("\n"), text)
    path.write_text(f"{head}{_BEGIN}\n{text}\n{_END}{rest.split(_END, 1)[1]}")


def _merged(old: str, new: str) -> str:
    """The table `old` with the rows of `new` in place of those of the same fault (new ones at the end)."""
    def rows(table: str) -> list[str]:
        return [line for line in table.splitlines()[2:] if line.startswith("| ")]

    updates = {row.split(" | ")[0]: row for row in rows(new)}
    kept = [updates.pop(row.split(" | ")[0], row) for row in rows(old)]
    footer = [line for line in old.splitlines() if line.startswith("Measured by")]
    again = new.splitlines()[-1].replace("Measured by `make faults`", "rows re-measured by `make faults --cases`")
    return "\n".join([*new.splitlines()[:2], *kept, *updates.values(), "", *footer, again])


_TERMINATED: list[int] = []  # a SIGTERM that came and is not yet acted on
# How long the way out after a SIGTERM may take: a bring-up's stop (interrupt: up to 30 s) and the
# case's teardown. Once, a run sat idle 5 min after a `timeout`'s SIGTERM, where is not known.
_TERMINATE_GRACE = 60.0  # s


def _on_terminate(signum: int, frame: object) -> None:
    """SIGTERM unwinds like Ctrl-C at the harness's next spin, so that the case's suite is stopped on the way out.

    Not raised here: raised in a callback inside rclpy's events executor, a SystemExit was
    swallowed there (a `timeout 90` ran on for 12 minutes). Should the way out stall, faulthandler's
    C watchdog (it needs no GIL, which a DDS deadlock may hold) prints every thread's stack and ends
    the process after _TERMINATE_GRACE; the bring-ups and recorders it started get SIGINT then (_end_with_us).
    """
    if not _TERMINATED:
        faulthandler.dump_traceback_later(_TERMINATE_GRACE, exit=True)
    _TERMINATED.append(signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the cases, print the table, write it into the README with --readme."""
    parser = argparse.ArgumentParser(prog="gaze-faults", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the quick cases (those make test runs)")
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="only the cases whose name contains one of these")
    parser.add_argument("--readme", type=Path, help="write the table into this README (with --cases: those rows)")
    options = parser.parse_args(argv)
    cases = [c for c in _cases() if (c.quick or not options.quick)
             and (not options.cases or any(part in c.name for part in options.cases))]
    first = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    signal.signal(signal.SIGTERM, _on_terminate)
    results = []
    for number, case in enumerate(cases):
        print(f"gaze-faults: {case.name} ...", flush=True)
        try:
            with free_domain(first + number) as domain:
                results.append(run_case(case, domain))
        except FaultError as error:
            results.append(Result(case, peak_current=None, note=f"could not run: {error}"))
        except Exception as error:  # one case's crash must not lose the others' rows
            results.append(Result(case, peak_current=None, note=f"could not run: {type(error).__name__}: {error}"))
        print(f"gaze-faults: {case.name}: {'ok' if results[-1].passed else 'FAILED'}\n"
              + table(results[-1:], "-").splitlines()[2], flush=True)
    text = table(results, " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(text)
    if options.readme:
        write_readme(options.readme, text, merge=bool(options.cases))
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
