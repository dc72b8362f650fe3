"""`make faults`: the fault-injection suite: real faults on the real nodes over real DDS.

    python -m gaze_control.tools.faults [--quick] [--cases NAME ...] [--readme README.md]

Each case brings the suite up as its own processes (gaze-bringup's Suite, the reference head
3c), holds a target, injects one fault, watches the head for a while and measures
from /head/joint_states what the driver did: the peak |current| applied after the fault, the time
from the fault until every joint's current was 0 A (where the case demands it), the peak
excursion past the target and past the joint limits, the ticks whose sample never arrived, and
whether the loop recovered (the head back within 0.5 deg of its target and commands flowing).
Bad input runs on the lockstep simulator, so that what is measured is the fault's doing and not
the machine's load; the SIGKILL cases need the wall clock and run in real time (their timing
varies with load: the load average is printed with the table).
Every case has its rule of what must happen; the suite prints one markdown table and, with
--readme, writes it into the README between the `faults:begin` / `faults:end` markers. The exit
code is 1 when a case broke its rule. --quick runs the cases `make test` runs too.
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import signal
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, MultiArrayLayout

from gaze_control.io.bags import TickAccount
from gaze_control.tools.bringup import Suite
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS, GazeTarget
from gaze_msgs_py.errors import InvalidMessage
from gaze_msgs_py.runtime import make_executor
from gaze_sim.schema import load_values

REPO = Path(__file__).resolve().parents[4]
CONFIG = REPO / "config"
PARAMS = (CONFIG / "suite.yaml", CONFIG / "head_3c.yaml")
HOLD = {"pan": math.radians(10.0), "tilt": math.radians(5.0)}  # the target held before each fault
SACCADE = {"pan": math.radians(-10.0), "tilt": math.radians(5.0)}
_BEGIN, _END = "<!-- faults:begin -->", "<!-- faults:end -->"
_DRIVER_CHECK_TIME = float(load_values(*PARAMS)["driver_check_time"])
_STALL_RESYNC = 1.0  # [s]


class FaultError(RuntimeError):
    """The suite could not run a case at all (the head never came up, a wait ran out)."""


# --- watching the head ---------------------------------------------------------------------------

@dataclass
class Trace:
    """What the monitor saw: per tick the measured positions and applied currents; commands; diagnostics."""

    positions: dict[int, dict[str, float]] = field(default_factory=dict)
    applied: dict[int, dict[str, float]] = field(default_factory=dict)
    commands: int = 0
    errors: list[str] = field(default_factory=list)  # ERROR diagnostics, "name: message"
    ticks: TickAccount = field(default_factory=lambda: TickAccount(1_000_000))

    def after(self, tick: int) -> list[int]:
        """The ticks from `tick` on that have a sample."""
        return [k for k in sorted(self.positions) if k >= tick]


class Harness:
    """The suite's processes, a monitor and an injector node in this process, one executor."""

    def __init__(self, context: Context, *, lockstep: bool, workdir: Path) -> None:
        # A lost message stalls a lockstep loop until the driver resynchronises: sooner here.
        overrides = workdir / "faults.yaml"
        overrides.write_text(f"/**/gaze_sim:\n  ros__parameters:\n    stall_resync: {_STALL_RESYNC}\n")
        self.suite = Suite([*(p.resolve() for p in PARAMS), overrides], lockstep=lockstep)
        self.node = Node("fault_harness", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.trace = Trace()
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_states, contract.LOOP_QOS)
        self.node.create_subscription(JointState, contract.CURRENT_COMMAND, self._on_command, contract.LOOP_QOS)
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_diagnostics,
                                      contract.DIAGNOSTICS_QOS)
        self.targets = self.node.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
        self._publishers: dict[str, object] = {}

    def _on_states(self, msg: JointState) -> None:
        try:
            samples = contract.parse_joint_states(msg)
        except InvalidMessage:
            return  # an injected one
        k = contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000)
        # The driver's samples only: an injected one is partial, not finite, far off the tick, or second.
        plausible = all(math.isfinite(s.position) and abs(s.position) < 2.0 * math.pi for s in samples.values())
        near = not self.trace.positions or abs(k - self.tick) < 1000
        if set(samples) == set(JOINTS) and plausible and near and k not in self.trace.positions:
            self.trace.positions[k] = {j: s.position for j, s in samples.items()}
            self.trace.applied[k] = {j: s.applied_current for j, s in samples.items()}
            self.trace.ticks.add_stamp(contract.JOINT_STATES, k)

    def _on_command(self, msg: JointState) -> None:
        self.trace.commands += 1

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        self.trace.errors += [f"{s.name}: {s.message}" for s in msg.status if s.level == DiagnosticStatus.ERROR]

    @property
    def tick(self) -> int:
        """The newest tick seen."""
        return max(self.trace.positions, default=0)

    def spin_for(self, seconds: float) -> None:
        """Spin for `seconds` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def spin_until(self, condition: Callable[[], bool], what: str, timeout: float = 30.0) -> None:
        """Spin until `condition()`; FaultError naming `what` after `timeout` s."""
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise FaultError(f"waited {timeout:g} s for {what}")
            self.executor.spin_once(timeout_sec=0.01)

    def start(self) -> None:
        """Bring the suite up, wait for the loop, hold the target until settled."""
        started = time.monotonic()
        self.suite.start()
        self.spin_until(lambda: self.trace.commands > 200, "the loop to run (current commands flowing)", 60.0)
        self.spin_until(lambda: self.targets.get_subscription_count() > 0, "the controller's target reader")
        self.send_target(HOLD)
        # Settled, and the driver past its check for other drivers (an injected joint_states
        # publisher must be reported by it, not make it refuse to run).
        self.spin_for(max(1.5, _DRIVER_CHECK_TIME + 1.0 - (time.monotonic() - started)))

    def send_target(self, targets: dict[str, float]) -> None:
        """Publish a gaze target [rad] per joint."""
        self.targets.publish(contract.gaze_target_message({j: GazeTarget(p) for j, p in targets.items()}))

    def publisher(self, topic: str, qos: QoSProfile) -> object:
        """The injector's publisher on `topic` (one per topic, made on first use)."""
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(contract.TOPIC_TYPES[topic], topic, qos)
        return self._publishers[topic]

    def drop_publishers(self) -> None:
        """Destroy the injector's publishers: the fault is over."""
        for publisher in self._publishers.values():
            self.node.destroy_publisher(publisher)
        self._publishers.clear()

    def child(self, name: str) -> object:
        """The suite's child process of node `name`."""
        return next(child for child in self.suite.children if child.name == name)

    def close(self) -> None:
        """Stop the suite's processes and this node."""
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
    check: Callable[["Result"], bool]
    recovers: bool = True  # the loop must come back after it
    quick: bool = False
    lockstep: bool = True
    zero_current: bool = False  # the rule is about the driver's current going to 0 A


@dataclass
class Result:
    """What was measured in one case."""

    case: Case
    peak_current: float = 0.0  # [A] after the fault
    time_to_zero_ms: float | None = None  # first tick with 0 A on every joint after the fault
    past_target_deg: float = 0.0
    past_limit_deg: float = 0.0
    lost: int = 0  # ticks without a sample, from the fault on
    recovered: bool = False
    errors: list[str] = field(default_factory=list)
    note: str = ""
    valid: bool = True  # the fault met the state it is about (a kill mid-saccade: current flowing)

    @property
    def passed(self) -> bool:
        """The case kept its rule (and recovered, where it must)."""
        return self.valid and self.case.check(self) and (self.recovered or not self.case.recovers)


def _limits() -> dict[str, tuple[float, float]]:
    values = load_values(*PARAMS)
    return {j: (float(values[f"{j}.lower_limit"]), float(values[f"{j}.upper_limit"])) for j in JOINTS}


def measure(case: Case, harness: Harness, fault_tick: int, target: dict[str, float]) -> Result:
    """The table's numbers for the ticks from `fault_tick` on."""
    trace = harness.trace
    ticks = trace.after(fault_tick)
    result = Result(case)
    if not ticks:
        result.note = "no sample after the fault"
        return result
    limits = _limits()
    result.peak_current = max(abs(trace.applied[k][j]) for k in ticks for j in JOINTS)
    if case.zero_current:
        zero = next((k for k in ticks if all(trace.applied[k][j] == 0.0 for j in JOINTS)), None)
        result.time_to_zero_ms = None if zero is None else float(zero - fault_tick)
    result.past_target_deg = math.degrees(max(abs(trace.positions[k][j] - target[j]) for k in ticks for j in JOINTS))
    result.past_limit_deg = math.degrees(max(
        max(trace.positions[k][j] - limits[j][1], limits[j][0] - trace.positions[k][j], 0.0)
        for k in ticks for j in JOINTS))
    seen = sorted(k for k in trace.positions if k >= fault_tick)
    result.lost = seen[-1] - seen[0] + 1 - len(seen)
    last = ticks[-300:]
    holding = all(abs(trace.positions[k][j] - target[j]) <= math.radians(0.5) for k in last for j in JOINTS)
    # The loop answers its samples again: 50 commands within 5 s (a lockstep loop that lost a
    # sample waits stall_resync for it first; a loaded machine runs it slowly).
    commands_before = trace.commands
    deadline = time.monotonic() + 5.0
    while trace.commands < commands_before + 50 and time.monotonic() < deadline:
        harness.executor.spin_once(timeout_sec=0.01)
    flowing = trace.commands >= commands_before + 50
    dead = [c.name for c in harness.suite.children if not c.running and c.name != getattr(harness, "killed", "")]
    result.recovered = holding and flowing and not dead
    if dead:
        result.note = f"exited: {', '.join(dead)}"
    if not flowing:
        result.note = f"{trace.commands - commands_before} commands in 5 s after"
    if case.lockstep is False:
        # A kill mid-saccade measures something only if a saccade was under way (current flowing):
        # on a machine too loaded for the real-time loop the driver was at 0 A already.
        before = [k for k in sorted(trace.applied) if fault_tick - 30 <= k < fault_tick]
        result.valid = any(abs(trace.applied[k][j]) > 1.0 for k in before for j in JOINTS)
    result.errors = sorted(set(trace.errors))
    return result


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
            if time.monotonic() >= next_send:
                publisher.publish(make(harness.tick))
                sent += 1
                next_send += period
            harness.executor.spin_once(timeout_sec=0.0)
        harness.drop_publishers()
        harness.sent = sent
    return inject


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


def _estimates(kind: str) -> Callable[[int], Float64MultiArray]:
    def make(k: int) -> Float64MultiArray:
        if kind == "nan":
            return contract.parameter_estimates_message({j: (math.nan,) * 5 for j in JOINTS})
        layout = MultiArrayLayout(dim=[MultiArrayDimension(label="joint", size=2, stride=4)])
        return Float64MultiArray(layout=layout, data=[1.0, 2.0, 3.0])
    return make


def _targets(kind: str) -> Callable[[int], JointState]:
    def make(k: int) -> JointState:
        if kind == "flood":
            return contract.gaze_target_message({j: GazeTarget(p) for j, p in HOLD.items()})
        msg = contract.gaze_target_message({"pan": GazeTarget(HOLD["pan"])})
        msg.position = [{"nan": math.nan, "inf": math.inf, "1e300": 1e300}.get(kind, 0.0)]
        if kind == "empty":
            msg.name, msg.position = [], []
        elif kind == "unknown_joint":
            msg.name = ["roll"]
        return msg
    return make


def _kill(name: str) -> Callable[[Harness], None]:
    def inject(harness: Harness) -> None:
        harness.send_target(SACCADE)
        harness.spin_for(0.03)  # mid-saccade
        harness.fault_tick = harness.tick
        os.kill(harness.child(name).process.pid, signal.SIGKILL)
        harness.killed = name
        harness.spin_for(0.5)
    return inject


def _param_set(harness: Harness) -> None:
    """Out-of-range `ros2 param set` on every node, through their parameter services."""
    tries = {"gaze_sim": ("pan.inertia", -1.0), "parameter_estimator": ("pan.forgetting_factor", 2.0),
             "state_estimator": ("pan.measurement_noise", -1.0), "gaze_controller": ("damping", 0.5)}
    harness.param_notes = []
    for node, (name, value) in tries.items():
        before = _call(harness, node, "get_parameters", GetParameters, GetParameters.Request(names=[name]))
        request = SetParameters.Request(parameters=[ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=value))])
        result = _call(harness, node, "set_parameters", SetParameters, request).results[0]
        after = _call(harness, node, "get_parameters", GetParameters, GetParameters.Request(names=[name]))
        unchanged = before.values[0].double_value == after.values[0].double_value
        harness.param_notes.append((node, name, not result.successful and unchanged))


def _call(harness: Harness, node: str, service: str, kind: type, request: object) -> object:
    client = harness.node.create_client(kind, f"/{node}/{service}")
    try:
        harness.spin_until(lambda: client.service_is_ready(), f"/{node}/{service}")
        future = client.call_async(request)
        harness.spin_until(future.done, f"the answer of /{node}/{service}")
        return future.result()
    finally:
        harness.node.destroy_client(client)


def _calm(result: Result) -> bool:
    """The head did not move wildly: within 2 deg of the held target, never past a limit."""
    return result.past_target_deg <= 2.0 and result.past_limit_deg == 0.0


def _zero_within(ms: float) -> Callable[[Result], bool]:
    return lambda result: result.time_to_zero_ms is not None and result.time_to_zero_ms <= ms


def quick_cases() -> list[Case]:
    """The cases `make test` runs too."""
    return [case for case in _cases() if case.quick]


def _cases() -> list[Case]:
    cases = []
    for kind in ("nan", "inf", "1e300", "empty", "wrong_length", "unknown_joint", "partial", "repeated",
                 "out_of_order", "future"):
        cases.append(Case(f"joint_states {kind}", f"a second publisher sends {kind} joint_states, 1 kHz for 1 s",
                          "refused or bridged; the head stays calm; the loop goes on",
                          _flood(contract.JOINT_STATES, lambda k, kind=kind: _bad_joint_states(kind, k), 1.0, 1000.0),
                          _calm, quick=kind == "future"))
    for kind in ("nan", "partial", "future"):
        cases.append(Case(f"state_estimate {kind}", f"{kind} state estimates, 1 kHz for 1 s",
                          "refused (or the joint taken alone); the head stays calm; the loop goes on",
                          _flood(contract.STATE_ESTIMATE, _state_estimate(kind), 1.0, 1000.0), _calm,
                          quick=kind == "future"))
    for kind in ("nan", "layout"):
        cases.append(Case(f"parameter_estimates {kind}", f"{kind} parameter estimates, 1 kHz for 1 s",
                          "refused: the last usable model kept; the head stays calm",
                          _flood(contract.PARAMETER_ESTIMATES, _estimates(kind), 1.0, 1000.0), _calm))
    for kind in ("nan", "inf", "1e300", "empty", "unknown_joint"):
        cases.append(Case(f"gaze_target {kind}", f"{kind} gaze targets, 100 Hz for 1 s",
                          "refused, the last valid target kept", _flood(contract.GAZE_TARGET, _targets(kind), 1.0,
                                                                        100.0, contract.TARGET_QOS), _calm))
    cases.append(Case("gaze_target flood", "10 kHz of targets (as fast as one Python publisher goes) for 5 s",
                      "the loop stays on time; the head holds", _flood(contract.GAZE_TARGET, _targets("flood"), 5.0,
                                                                       10000.0, contract.TARGET_QOS), _calm))
    cases.append(Case("second commander", "a second publisher on /head/current_command (5 A commands, 1 kHz, 1 s)",
                      "ERROR diagnostic; the driver holds 0 A while it is there",
                      _flood(contract.CURRENT_COMMAND, lambda k: contract.current_command_message(
                          k * 1_000_000, {j: 5.0 for j in JOINTS}), 1.0, 1000.0),
                      lambda r: r.past_limit_deg == 0.0 and any("publishers on /head/current_command" in e
                                                                 for e in r.errors), quick=True, zero_current=True))
    cases.append(Case("param set out of range", "out-of-range `ros2 param set` on every node",
                      "refused, nothing changes", _param_set,
                      lambda r: all(ok for _, _, ok in getattr(r, "param_notes", [])) and _calm(r)))
    for name in ("gaze_controller", "state_estimator", "parameter_estimator"):
        cases.append(Case(f"SIGKILL {name}", f"SIGKILL of {name} 30 ms into a 20 deg saccade",
                          "0 A within command_timeout (3 ms; 5 ticks allowed for delivery)"
                          if name != "parameter_estimator" else "the loop goes on with the last estimates",
                          _kill(name), _zero_within(5.0) if name != "parameter_estimator"
                          else (lambda r: r.past_limit_deg == 0.0),
                          recovers=name == "parameter_estimator", lockstep=False,
                          zero_current=name != "parameter_estimator"))
    return cases


def run_case(case: Case, domain: int) -> Result:
    """One case on a fresh suite on ROS domain `domain`."""
    previous = os.environ.get("ROS_DOMAIN_ID")
    os.environ["ROS_DOMAIN_ID"] = str(domain)  # the suite's processes too
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    workdir = Path(tempfile.mkdtemp(prefix="gaze_faults_"))
    harness = Harness(context, lockstep=case.lockstep, workdir=workdir)
    try:
        harness.start()
        harness.fault_tick = harness.tick
        harness.trace.errors.clear()
        case.inject(harness)
        target = HOLD if "SIGKILL" not in case.name else SACCADE
        harness.spin_for(1.5 + _STALL_RESYNC)
        result = measure(case, harness, harness.fault_tick, target)
        if hasattr(harness, "param_notes"):
            result.param_notes = harness.param_notes
            result.note = ", ".join(f"{node} {name}: {'refused' if ok else 'CHANGED'}"
                                    for node, name, ok in harness.param_notes)
        if hasattr(harness, "sent"):
            result.note = "; ".join(filter(None, [f"{harness.sent} sent", result.note]))
        return result
    finally:
        harness.close()
        rclpy.try_shutdown(context=context)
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
        rows.append(f"| {r.case.fault} | {mode} | {r.case.must} | {number(r.peak_current)} | "
                    f"{number(r.time_to_zero_ms, 0)} | {number(r.past_target_deg)} | {number(r.past_limit_deg)} | "
                    f"{r.lost} | "
                    f"{'yes' if r.recovered else 'no' if r.case.recovers else 'no (stopped, by design)'} | "
                    f"{'ok' if r.passed else 'FAILED' if r.valid else 'NOT MEASURED (no saccade under way)'} | "
                    f"{r.note} |")
    rows.append("")
    rows.append(f"Measured by `make faults` (separate processes, head 3c); load average {load}.")
    return "\n".join(rows)


def write_readme(path: Path, text: str) -> None:
    """Put `text` between the README's faults markers."""
    readme = path.read_text()
    if _BEGIN not in readme or _END not in readme:
        raise FaultError(f"{path}: no {_BEGIN} ... {_END} section to write the table into")
    head, rest = readme.split(_BEGIN, 1)
    path.write_text(f"{head}{_BEGIN}\n{text}\n{_END}{rest.split(_END, 1)[1]}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the cases, print the table, write it into the README with --readme."""
    parser = argparse.ArgumentParser(prog="gaze-faults", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the quick cases (those make test runs)")
    parser.add_argument("--cases", nargs="+", metavar="NAME", help="only the cases whose name contains one of these")
    parser.add_argument("--readme", type=Path, help="write the table into this README")
    options = parser.parse_args(argv)
    cases = [c for c in _cases() if (c.quick or not options.quick)
             and (not options.cases or any(part in c.name for part in options.cases))]
    domain = int(os.environ.get("ROS_DOMAIN_ID", "0"))
    # SIGTERM unwinds like Ctrl-C, so that each case's suite is stopped on the way out.
    signal.signal(signal.SIGTERM, lambda signum, frame: sys.exit(128 + signum))
    results = []
    for case in cases:
        print(f"gaze-faults: {case.name} ...", flush=True)
        results.append(run_case(case, domain))
        print(f"gaze-faults: {case.name}: {'ok' if results[-1].passed else 'FAILED'}\n"
              + table(results[-1:], "-").splitlines()[2], flush=True)
    text = table(results, " ".join(f"{v:.2f}" for v in os.getloadavg()))
    print(text)
    if options.readme:
        write_readme(options.readme, text)
    return 0 if all(r.passed for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
