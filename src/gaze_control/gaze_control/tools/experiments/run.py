"""Running a planned experiment: the suite on the lockstep simulator, the script, the recorder."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Unpack

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.context import Context
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from gaze_control.io.bags import BagRecorder, record_topics, spin_until_quiet
from gaze_control.io.series import read_bag
from gaze_control.io.target_script import (
    TargetScheduler,
)
from gaze_control.tools.bringup import Suite
from gaze_control.tools.experiments.analysis import RunReport, analyse
from gaze_control.tools.experiments.plan import ExperimentError, Run, Variation, plan
from gaze_control.tools.plots import write_figures
from gaze_control.tools.suite_nodes import SUITE, in_process_nodes
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.discovery import use_short_lease
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.schema import PLANT_FIELDS, load_values


class _Swapper(Node):
    """At `time` of sim time, sets the simulator's plant parameters to those of `values`."""

    def __init__(self, values: dict[str, Parameter], at: float, name: str = "gaze_experiment_swap",
                 **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(name, **in_head_namespace(kwargs))
        self._plant_parameters = list(values.values())  # not _parameters: rclpy's Node keeps its own there
        self._at_ns = round(at * 1e9)
        self._client = self.create_client(SetParameters, "gaze_sim/set_parameters")  # the head's driver
        self.done = False
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)

    def _on_sample(self, msg: JointState) -> None:
        if self.done or contract.stamp_to_ns(msg.header.stamp) < self._at_ns:
            return
        self.done = True
        request = SetParameters.Request(parameters=[p.to_parameter_msg() for p in self._plant_parameters])
        self._client.call_async(request)


def _swap_parameters(path: Path) -> dict[str, Parameter]:
    values = load_values(path)
    return {f"{j}.{name}": Parameter(f"{j}.{name}", value=float(values[f"{j}.{name}"]))
            for j in JOINTS for name in PLANT_FIELDS}


def _run_file(directory: Path, run: Run, js_readers: int) -> Path:
    """This run's own settings, given last: the control mode, the simulator's start gate and end.

    And an encoder (--encoder-counts, --position-noise) for every node that declares one: the
    driver, both estimators and the controller.
    """
    path = directory / f"run_{run.mode}.yaml"
    encoder = {name: value for name, value in (("encoder_counts", run.encoder_counts),
                                                ("position_noise", run.position_noise)) if value is not None}
    shared = "".join(f"    {joint}: {{{', '.join(f'{k}: {v!r}' for k, v in encoder.items())}}}\n" for joint in JOINTS)
    path.write_text((f"/**:\n  ros__parameters:\n{shared}" if encoder else "")
                    + f"/**/gaze_controller:\n  ros__parameters:\n    control_mode: {run.mode}\n"
                    f"/**/gaze_sim:\n  ros__parameters:\n    wait_for_subscribers: {js_readers}\n"
                    "    wait_for_recorders: 1\n"
                    f"    end_time: {run.script.duration}\n")
    return path


def _progress(label: str, now: float, total: float, started: float) -> None:
    elapsed = time.monotonic() - started
    left = elapsed / now * (total - now) if now > 0.05 else float("nan")
    print(f"\r{label}: {now:5.1f} / {total:.1f} s of sim time, about {left:4.0f} s left ",
          end="", file=sys.stderr, flush=True)


def execute(run: Run, bag: Path, *, in_process: bool, wall_timeout: float = 900.0,
            namespace: str = contract.DEFAULT_NAMESPACE) -> None:
    """Bring the suite up, run the script while recording, stop everything; the bag is complete.

    The simulator starts last and holds tick 0 until every reader of the joint states (the
    estimators, the scheduler, the recorder, the swapper) and the recorder's acknowledgements have
    matched: in lockstep the loop would otherwise run ahead of a recorder or a target topic still
    in discovery. From then on the recorder holds the loop back: however loaded the machine, the
    bag has every tick.
    """
    js_readers = 4 + (run.swap_to is not None) + (run.torque_step is not None)
    with tempfile.TemporaryDirectory() as scratch:
        params = [*run.params, _run_file(Path(scratch), run, js_readers)]
        others = tuple(entry for entry in SUITE if entry.name != "gaze_sim")
        simulator = tuple(entry for entry in SUITE if entry.name == "gaze_sim")
        suites = [] if in_process else [Suite(params, lockstep=True, entries=others, namespace=namespace),
                                        Suite(params, lockstep=True, entries=simulator, namespace=namespace)]
        use_short_lease(os.environ)  # another head's driver on the domain is found within driver_check_time
        context = Context()
        rclpy.init(context=context)
        nodes: list[Node] = []
        executor = make_executor("events", context)
        try:
            recorder_node = Node("gaze_experiment_recorder", context=context, namespace=namespace)
            recorder = BagRecorder(recorder_node, bag, topics=record_topics(None, [namespace]))
            scheduler = TargetScheduler(run.script, context=context, namespace=namespace)
            nodes += [recorder_node, scheduler]
            if run.swap_to is not None:
                nodes.append(_Swapper(_swap_parameters(run.swap_to), run.swap_time, context=context,
                                      namespace=namespace))
            if run.torque_step is not None:
                at, torque = run.torque_step
                push = {"pan.external_torque": Parameter("pan.external_torque", value=float(torque))}
                nodes.append(_Swapper(push, at, "gaze_experiment_torque_step", context=context, namespace=namespace))
            if in_process:
                nodes += in_process_nodes(context, params, namespace=namespace).values()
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


def _wait_for_graph(executor: Executor, scheduler: TargetScheduler, recorder: Node, suite: Suite,
                    timeout: float = 30.0) -> None:
    """Wait until, before the simulator starts, the controller hears the scheduler's targets.

    And the recorder hears every output of the suite (the simulator's own readers are its start gate).
    """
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


def _spin_script(run: Run, scheduler: TargetScheduler, executor: Executor, suites: Sequence[Suite],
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
            raise ExperimentError(f"{run.label}: no progress within {wall_timeout} s "
                                  f"(sim time {scheduler.now_ns * 1e-9:.2f} s)")
        if now >= next_report:
            _progress(run.label, scheduler.now_ns * 1e-9, run.script.duration, started)
            next_report = now + 0.5




def run_all(name: str, params: Sequence[Path], amplitudes: Sequence[float], modes: Sequence[str], bag_dir: Path,
            out: Path, *, in_process: bool, swap_to: Path | None = None,
            variation: Variation | None = None, namespace: str = contract.DEFAULT_NAMESPACE) -> list[RunReport]:
    """Plan, run, analyse and draw every run of experiment `name`; a bag that exists already is refused."""
    reports = []
    for run in plan(name, [p.resolve() for p in params], amplitudes, modes, swap_to, variation):
        bag = bag_dir / run.label
        if bag.exists():
            raise ExperimentError(f"{bag}: exists already; choose another --bag directory or remove it")
        execute(run, bag, in_process=in_process, namespace=namespace)
        report = analyse(run, bag, namespace)
        figures = write_figures(read_bag(bag, namespace), out / "figures" / run.label, joints=("pan",))
        report.figures = [str(path) for path in figures.written]
        reports.append(report)
    return reports
