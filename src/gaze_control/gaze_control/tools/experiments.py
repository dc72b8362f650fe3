"""The paper's experiments (section VI) on the simulated head, from one command.

    gaze-experiment saccades [--params FILE ...] [--bag DIR] [--out DIR] [--amplitudes 10,20,30]
                             [--modes hybrid,paper,state_space] [--in-process]
    gaze-experiment sawtooth | pursuit | camera-swap [--swap-to FILE]

Each run brings the suite up on the lockstep simulator (its own processes unless --in-process),
lets the estimators converge on warm-up saccades of both joints from their initial guesses,
runs the script of targets, records every topic of the contract to a rosbag2 bag and stops
everything. The report (Markdown and JSON) and the figures are computed from the bag.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.core.analysis.saccade_metrics import saccade_metrics
from gaze_control.core.control.hybrid import ControlMode
from gaze_control.io.bags import BagRecorder, check_every_tick, read_ros_messages, spin_until_quiet
from gaze_control.io.target_script import (
    TargetScheduler,
    TargetScript,
    TargetStep,
    saccade_script,
    sawtooth_script,
    sine_script,
)
from gaze_control.nodes.controller_node import GazeController
from gaze_control.nodes.estimator_schema import PARAMETER_ESTIMATOR_SCHEMA
from gaze_control.nodes.parameter_estimator_node import ParameterEstimatorNode
from gaze_control.nodes.state_estimator_node import StateEstimatorNode
from gaze_control.tools.bringup import SUITE, Suite
from gaze_control.tools.plots import BagSeries, read_bag, write_figures
from gaze_control.tools.true_plant import true_model
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS, GazeTarget
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.parameters import load_node_values
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.schema import PLANT_FIELDS, load_axis_configs, load_values

EXPERIMENTS = ("saccades", "sawtooth", "pursuit", "camera-swap")
REPO = Path(__file__).resolve().parents[4]
DEFAULT_PARAMS = (REPO / "config" / "suite.yaml", REPO / "config" / "head_3c.yaml")
DWELL = 0.4  # [s] a target is held this long
WARM_UP_AMPLITUDE = math.radians(10.0)
WARM_UP_CYCLES = 3


class ExperimentError(GazeError):
    pass


# --- what to run ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    label: str  # e.g. "saccades-head_3c-hybrid"
    plant: str  # the name of the plant's params file
    mode: str  # control_mode
    params: tuple[Path, ...]
    script: TargetScript  # warm-up included
    measured_from: float  # [s] the experiment proper starts here
    swap_to: Path | None = None
    swap_time: float = 0.0


def warm_up() -> TargetScript:
    """Saccades of both joints between +-10 deg, then both parked at 0: excitation for the RLS."""
    steps = []
    t = 0.1
    for cycle in range(WARM_UP_CYCLES):
        for sign in (-1.0, 1.0):
            steps.append(TargetStep(t, {j: GazeTarget(sign * WARM_UP_AMPLITUDE) for j in JOINTS}))
            t += DWELL
    steps.append(TargetStep(t, {j: GazeTarget(0.0) for j in JOINTS}))
    return TargetScript(tuple(steps), t + DWELL)


def after_warm_up(script: TargetScript) -> tuple[TargetScript, float]:
    head = warm_up()
    steps = tuple(TargetStep(s.time + head.duration, s.targets) for s in script.steps)
    return TargetScript((*head.steps, *steps), head.duration + script.duration), head.duration


def experiment_script(name: str, amplitudes: Sequence[float]) -> TargetScript:
    if name in ("saccades", "camera-swap"):
        repeat = 1 if name == "saccades" else 4
        return saccade_script("pan", [a for a in amplitudes for _ in range(repeat)], start=0.0, dwell=DWELL)
    if name == "sawtooth":
        return sawtooth_script("pan", start=0.0, rate=math.radians(20.0), jump=math.radians(20.0), teeth=4)
    return sine_script("pan", start=0.0, amplitude=math.radians(20.0), frequency=0.5, periods=3)


def plan(name: str, params: Sequence[Path], amplitudes: Sequence[float], modes: Sequence[str],
         swap_to: Path | None) -> list[Run]:
    plant = params[-1].stem
    script, start = after_warm_up(experiment_script(name, amplitudes))
    runs = []
    for mode in modes:
        swap_time = start + 1.0 if name == "camera-swap" else 0.0
        target_plant = swap_to if name == "camera-swap" else None
        runs.append(Run(f"{name}-{plant}-{mode}", plant, mode, tuple(params), script, start, target_plant, swap_time))
    return runs


# --- running -------------------------------------------------------------------------------

class _Swapper(Node):
    """At `time` of sim time, sets the simulator's plant parameters to those of `values`."""

    def __init__(self, values: dict[str, Parameter], at: float, **kwargs: object) -> None:
        super().__init__("gaze_experiment_swap", **kwargs)
        self._parameters = list(values.values())
        self._at_ns = round(at * 1e9)
        self._client = self.create_client(SetParameters, "/gaze_sim/set_parameters")
        self.done = False
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)

    def _on_sample(self, msg: JointState) -> None:
        if self.done or contract.stamp_to_ns(msg.header.stamp) < self._at_ns:
            return
        self.done = True
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in self._parameters])
        self._client.call_async(request)


def _swap_parameters(path: Path) -> dict[str, Parameter]:
    values = load_values(path)
    return {f"{j}.{name}": Parameter(f"{j}.{name}", value=float(values[f"{j}.{name}"]))
            for j in JOINTS for name in PLANT_FIELDS}


def _run_file(directory: Path, mode: str, js_readers: int, end_time: float) -> Path:
    """This run's own settings, given last: the control mode, the simulator's start gate and end."""
    path = directory / f"run_{mode}.yaml"
    path.write_text(f"gaze_controller:\n  ros__parameters:\n    control_mode: {mode}\n"
                    f"gaze_sim:\n  ros__parameters:\n    wait_for_subscribers: {js_readers}\n"
                    f"    end_time: {end_time}\n")
    return path


def _suite_nodes(context: Context, params: Sequence[Path]) -> list[Node]:
    cli = ["--ros-args", *[a for p in params for a in ("--params-file", str(p))]]
    lockstep, sim_time = Parameter("lockstep", value=True), Parameter("use_sim_time", value=True)
    return [
        GazeSim(context=context, cli_args=cli, parameter_overrides=[lockstep]),
        ParameterEstimatorNode(context=context, cli_args=cli, parameter_overrides=[sim_time]),
        StateEstimatorNode(context=context, cli_args=cli, parameter_overrides=[lockstep, sim_time]),
        GazeController(context=context, cli_args=cli, parameter_overrides=[lockstep, sim_time]),
    ]


def _progress(label: str, now: float, total: float, started: float) -> None:
    elapsed = time.monotonic() - started
    left = elapsed / now * (total - now) if now > 0.05 else float("nan")
    print(f"\r{label}: {now:5.1f} / {total:.1f} s of sim time, about {left:4.0f} s left ",
          end="", file=sys.stderr, flush=True)


def execute(run: Run, bag: Path, *, in_process: bool, wall_timeout: float = 900.0) -> None:
    """Bring the suite up, run the script while recording, stop everything; the bag is complete.

    The simulator starts last and holds tick 0 until every reader of the joint states (the
    estimators, the scheduler, the recorder, the swapper) has matched: in lockstep the loop would
    otherwise run ahead of a recorder or a target topic still in discovery.
    """
    js_readers = 4 + (run.swap_to is not None)
    with tempfile.TemporaryDirectory() as scratch:
        params = [*run.params, _run_file(Path(scratch), run.mode, js_readers, run.script.duration)]
        others = tuple(entry for entry in SUITE if entry.name != "gaze_sim")
        simulator = tuple(entry for entry in SUITE if entry.name == "gaze_sim")
        suites = [] if in_process else [Suite(params, lockstep=True, entries=others),
                                        Suite(params, lockstep=True, entries=simulator)]
        context = Context()
        rclpy.init(context=context)
        nodes: list[Node] = []
        executor = make_executor("events", context)
        try:
            recorder_node = Node("gaze_experiment_recorder", context=context)
            recorder = BagRecorder(recorder_node, bag)
            scheduler = TargetScheduler(run.script, context=context)
            nodes += [recorder_node, scheduler]
            if run.swap_to is not None:
                nodes.append(_Swapper(_swap_parameters(run.swap_to), run.swap_time, context=context))
            if in_process:
                nodes += _suite_nodes(context, params)
            for node in nodes:
                executor.add_node(node)
            if suites:
                suites[0].start()
                _wait_for_graph(executor, scheduler, recorder_node, suites[0])
                suites[1].start()
            _spin_script(run, scheduler, executor, suites, wall_timeout)
            _halt_simulator(nodes, suites)
            spin_until_quiet(executor, recorder)
            recorder.close()
        finally:
            executor.shutdown()
            for suite in reversed(suites):
                suite.stop()
            for node in nodes:
                node.destroy_node()
            rclpy.try_shutdown(context=context)
        print(file=sys.stderr)


_SUITE_OUTPUTS = (contract.STATE_ESTIMATE, contract.PARAMETER_ESTIMATES, contract.CURRENT_COMMAND,
                  contract.CONTROLLER_MODE)


def _wait_for_graph(executor, scheduler: TargetScheduler, recorder: Node, suite: Suite,  # noqa: ANN001
                    timeout: float = 30.0) -> None:
    """Before the simulator starts: the controller hears the scheduler's targets and the recorder
    hears every output of the suite (the simulator's own readers are its start gate)."""
    deadline = time.monotonic() + timeout
    while not (scheduler.has_listener and all(recorder.count_publishers(t) >= 1 for t in _SUITE_OUTPUTS)):
        if (dead := suite.dead_child()) is not None:
            raise ExperimentError(f"{dead.name} exited with code {dead.process.returncode} at start-up")
        if time.monotonic() > deadline:
            raise ExperimentError(f"the suite's nodes were not all discovered within {timeout} s")
        executor.spin_once(timeout_sec=0.05)


def _halt_simulator(nodes: Sequence[Node], suites: Sequence[Suite]) -> None:
    """The script is over: stop the ticking, so that the recorder can drain what is in flight."""
    if suites:
        suites[-1].stop()
    for node in nodes:
        if isinstance(node, GazeSim):
            node.stop()


def _spin_script(run: Run, scheduler: TargetScheduler, executor, suites: Sequence[Suite],  # noqa: ANN001
                 wall_timeout: float) -> None:
    started = time.monotonic()
    next_report = started
    while not scheduler.finished:
        executor.spin_once(timeout_sec=0.1)
        now = time.monotonic()
        dead = next((child for suite in suites if (child := suite.dead_child()) is not None), None)
        if dead is not None:
            raise ExperimentError(f"{dead.name} exited with code {dead.process.returncode} during {run.label}")
        if now - started > wall_timeout:
            raise ExperimentError(f"{run.label}: no progress within {wall_timeout} s (sim time {scheduler.now_ns * 1e-9:.2f} s)")
        if now >= next_report:
            _progress(run.label, scheduler.now_ns * 1e-9, run.script.duration, started)
            next_report = now + 0.5


# --- the report ----------------------------------------------------------------------------

@dataclass(frozen=True)
class SaccadeReport:
    plant: str
    mode: str
    joint: str
    time: float  # [s] when the target acted
    amplitude_deg: float  # A of a saccade between -A and +A (half the step)
    direction: str  # "+" or "-"
    settle_ms: float
    minimum_ms: float
    ratio: float
    overshoot_deg: float
    sign_switches: int  # of the commanded current until settled
    settled: bool


@dataclass
class RunReport:
    label: str
    plant: str
    mode: str
    bag: str
    convergence_s: float | None  # J_hat within 3 % of the true inertia (and staying) after this
    saccades: list[SaccadeReport] = field(default_factory=list)
    pursuit_rms_deg: float | None = None
    mode_switches: int | None = None  # sliding -> state space and back, whole experiment part
    figures: list[str] = field(default_factory=list)
    reconvergence_s: float | None = None  # camera-swap: the same for the new inertia, from the swap


def _samples(series: BagSeries, joint: str, start: float, end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    measured = series.measured_position[joint]
    t = measured.time + series.origin
    keep = (t >= start - 1e-9) & (t < end - 1e-9)
    command = series.commanded_current[joint]
    currents = np.interp(t[keep], command.time + series.origin, command.value, left=0.0)
    return t[keep], measured.value[keep], currents


def convergence_time(bag: Path, inertia: float, params: Sequence[Path], *, start: float = 0.0,
                     end: float = math.inf) -> float | None:
    """Sim time in [start, end) from which J_hat of pan stays within 3 % of `inertia` until `end`.

    Message m of the estimates holds those after sample m * P (the pairing rule of the contract),
    which dates them exactly, unlike the recorder's receive times.
    """
    values = load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params)
    step = int(values["estimates_period"]) * float(values["sample_time"])
    inertias = np.array([contract.parse_parameter_estimates(m.message)["pan"][0]
                         for m in read_ros_messages(bag, [contract.PARAMETER_ESTIMATES])])
    times = np.arange(inertias.size) * step
    window = (times >= start) & (times < end)
    times, inertias = times[window], inertias[window]
    outside = np.flatnonzero(np.abs(inertias / inertia - 1.0) > 0.03)
    if inertias.size == 0 or (outside.size and outside[-1] == inertias.size - 1):
        return None
    return float(times[outside[-1] + 1]) if outside.size else float(times[0])


def analyse(run: Run, bag: Path) -> RunReport:
    """The run's report; MissingMessages (no report at all) if a tick of the bag lacks its sample."""
    heads = [p for p in run.params if "head" in p.name]
    check_every_tick(bag, float(load_values(*heads)["sample_time"]))
    series = read_bag(bag)
    configs = load_axis_configs(*heads)
    pan = configs["pan"]
    swap = run.swap_time if run.swap_to is not None else math.inf
    report = RunReport(run.label, run.plant, run.mode, str(bag),
                       convergence_time(bag, pan.plant.inertia, run.params, end=swap))
    if run.swap_to is not None:
        swapped = load_axis_configs(run.swap_to)["pan"].plant.inertia
        again = convergence_time(bag, swapped, run.params, start=run.swap_time)
        report.reconvergence_s = None if again is None else again - run.swap_time
    steps = [s for s in run.script.steps if "pan" in s.targets]
    previous = None
    for index, step in enumerate(steps):
        goal = step.targets["pan"].position
        end = steps[index + 1].time if index + 1 < len(steps) else run.script.duration
        # The saccades between -A and +A; the move from the parked 0 to -A positions the head.
        between = previous is not None and goal != previous and abs(goal + previous) < 1e-9
        if step.time >= run.measured_from and between and step.targets["pan"].rate == 0.0:
            plant = pan
            if run.swap_to is not None and step.time >= run.swap_time:
                plant = load_axis_configs(run.swap_to)["pan"]
            times, positions, currents = _samples(series, "pan", step.time, end)
            m = saccade_metrics(times, positions, currents, start=previous, goal=goal, step_time=step.time)
            bound = minimum_time(true_model(plant.plant), plant.plant.torque_constant, plant.max_current, previous, goal)
            report.saccades.append(SaccadeReport(
                run.plant if plant is pan else f"{run.plant}->{run.swap_to.stem}", run.mode, "pan", step.time,
                round(abs(math.degrees(goal - previous)) / 2.0, 2), "+" if goal > previous else "-",
                m.settle_time * 1e3, bound * 1e3, m.settle_time / bound, math.degrees(m.overshoot),
                m.sign_switches_until_settled, m.settled))
        previous = goal
    _pursuit_and_modes(run, series, bag, report)
    return report


def _sample_time(params: Sequence[Path]) -> float:
    return float(load_node_values(PARAMETER_ESTIMATOR_SCHEMA, "parameter_estimator", *params)["sample_time"])


def _pursuit_and_modes(run: Run, series: BagSeries, bag: Path, report: RunReport) -> None:
    times, positions, _ = _samples(series, "pan", run.measured_from, run.script.duration)
    ramps = [s for s in run.script.steps if s.time >= run.measured_from and s.targets["pan"].rate != 0.0]
    if run.label.startswith("pursuit") and ramps and times.size:
        # The reference the controller follows: each update's position, moving on at its rate.
        step_times = np.array([s.time for s in ramps])
        latest = np.clip(np.searchsorted(step_times, times, side="right") - 1, 0, None)
        positions_at = np.array([s.targets["pan"].position for s in ramps])[latest]
        rates_at = np.array([s.targets["pan"].rate for s in ramps])[latest]
        reference = positions_at + rates_at * np.maximum(times - step_times[latest], 0.0)
        tail = times >= run.measured_from + 2.0  # after the first period of the 0.5 Hz sine
        if tail.any():
            report.pursuit_rms_deg = math.degrees(float(np.sqrt(np.mean((positions[tail] - reference[tail]) ** 2))))
    # One controller_mode message per sample from sample 0 on: dated by their order, exactly.
    modes = [m.message.data[0] for m in read_ros_messages(bag, [contract.CONTROLLER_MODE])]
    if modes:
        first = round(run.measured_from / _sample_time(run.params)) - 1  # the sample before the first target
        report.mode_switches = int(np.count_nonzero(np.diff(modes[first:]) != 0))


def markdown(reports: Sequence[RunReport]) -> str:
    lines = ["| plant | mode | A [deg] | dir | settle [ms] | minimum [ms] | ratio | overshoot [deg] | current sign switches |",
             "|---|---|---|---|---|---|---|---|---|"]
    for report in reports:
        for s in report.saccades:
            settle = f"{s.settle_ms:.0f}" if s.settled else f"> {s.settle_ms:.0f} (not settled)"
            lines.append(f"| {s.plant} | {s.mode} | {s.amplitude_deg:g} | {s.direction} | {settle} | "
                         f"{s.minimum_ms:.1f} | {s.ratio:.3f} | {s.overshoot_deg:.3f} | {s.sign_switches} |")
    extra = []
    for report in reports:
        convergence = "not within the run" if report.convergence_s is None else f"{report.convergence_s:.2f} s"
        line = f"- {report.label}: estimates converged (pan J within 3 %) at {convergence}"
        if report.reconvergence_s is not None:
            line += f", again {report.reconvergence_s:.2f} s after the camera swap"
        if report.pursuit_rms_deg is not None:
            line += f"; pursuit RMS error after the first period {report.pursuit_rms_deg:.4f} deg"
        if report.mode_switches is not None:
            line += f"; controller mode changes {report.mode_switches}"
        extra.append(line + f"; bag {report.bag}")
    return "\n".join(lines + [""] + extra) + "\n"


def write_report(reports: Sequence[RunReport], out: Path, name: str) -> tuple[Path, Path]:
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / f"{name}.md", out / f"{name}.json"
    md.write_text(f"# gaze-experiment {name}\n\n" + markdown(reports))
    js.write_text(json.dumps([asdict(r) for r in reports], indent=2))
    return md, js


# --- command line --------------------------------------------------------------------------

def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="gaze-experiment", description=__doc__.splitlines()[0])
    parser.add_argument("name", choices=EXPERIMENTS)
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="parameter files (default config/suite.yaml config/head_3c.yaml); the last names the plant")
    parser.add_argument("--bag", type=Path, default=Path("out/bags"), help="directory for the bags")
    parser.add_argument("--out", type=Path, default=Path("out/report"), help="directory for the report and figures")
    parser.add_argument("--amplitudes", default="10,20,30", help="saccade amplitudes A [deg], comma separated")
    parser.add_argument("--modes", default=None, help="controller modes, comma separated (saccades: all three)")
    parser.add_argument("--swap-to", type=Path, default=REPO / "config" / "head_5c.yaml",
                        help="camera-swap: the plant to swap to")
    parser.add_argument("--in-process", action="store_true", help="all nodes in this process")
    options = parser.parse_args(argv)
    options.params = options.params or list(DEFAULT_PARAMS)
    for path in [*options.params, options.swap_to]:
        if not path.is_file():
            parser.error(f"{path}: no such file")
    try:
        options.amplitudes = [math.radians(float(a)) for a in options.amplitudes.split(",")]
    except ValueError:
        parser.error(f"--amplitudes {options.amplitudes!r}: expected degrees like 10,20,30")
    if any(not 0.0 < a <= math.radians(60.0) for a in options.amplitudes):
        parser.error("--amplitudes: each A must be in (0, 60] deg")
    default_modes = "hybrid,paper,state_space" if options.name == "saccades" else "hybrid"
    options.modes = (options.modes or default_modes).split(",")
    known = [m.value for m in ControlMode]
    if any(mode not in known for mode in options.modes):
        parser.error(f"--modes {','.join(options.modes)}: each one of {', '.join(known)}")
    return options


def run_all(name: str, params: Sequence[Path], amplitudes: Sequence[float], modes: Sequence[str], bag_dir: Path,
            out: Path, *, in_process: bool, swap_to: Path | None = None) -> list[RunReport]:
    reports = []
    for run in plan(name, [p.resolve() for p in params], amplitudes, modes, swap_to):
        bag = bag_dir / run.label
        if bag.exists():
            raise ExperimentError(f"{bag}: exists already; choose another --bag directory or remove it")
        execute(run, bag, in_process=in_process)
        report = analyse(run, bag)
        figures = write_figures(read_bag(bag), out / "figures" / run.label, joints=("pan",))
        report.figures = [str(path) for path in figures.written]
        reports.append(report)
    return reports


def main(argv: Sequence[str] | None = None) -> int:
    options = parse_args(argv)
    try:
        reports = run_all(options.name, options.params, options.amplitudes, options.modes, options.bag,
                          options.out, in_process=options.in_process, swap_to=options.swap_to)
    except GazeError as error:
        print(f"gaze-experiment: {error}", file=sys.stderr)
        return 2
    md, js = write_report(reports, options.out, options.name)
    print(markdown(reports))
    print(f"report: {md} and {js}; figures under {options.out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
