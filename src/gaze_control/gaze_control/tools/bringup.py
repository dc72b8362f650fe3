"""`gaze-bringup`: start every node of the suite, watch them, stop them cleanly (no launch files).

    gaze-bringup --params config/head_3c.yaml [--params more.yaml ...] [--lockstep] [--respawn]
                 [--layout composed|single|isolated | --isolated | --in-process] [--namespace left_head]
                 [--without-driver] [--keep-cpus-awake]

Where the nodes run (each stays its own node, with its name and `--ros-args --params-file FILE
...`, later files overriding earlier ones):
- `--layout composed` (the default): the loop's nodes (driver, state estimator, controller) in one
  child process on one executor, as a ROS 2 component container holds them, and the nodes that
  only listen to the loop (parameter estimator, vision) in a second: the loop's messages skip the
  inter-process hop, and the loop has a core to itself (on two cores, one process for all five
  nodes is busier than 1 kHz allows);
- `--layout single`: all nodes in one child process;
- `--layout isolated` (or `--isolated`): one child process per node;
- `--in-process`: all in this process, no supervisor.
The composed layout's loop process runs on the last CPU and the other on the rest
(gaze_msgs_py.runtime.loop_cpus: a loop moved between cores runs with cold caches); in lockstep the
isolated layout's three loop processes do too (Suite._pinned).
A child that dies is reported with its exit code and the rest are stopped (the driver's current
is 0 A from its command timeout on, and it stops last). With `--respawn` the dead child is started
again instead and the loop resumes, the estimators from their initial guesses (but a parameter
estimator started again alone starts from the running controller's estimates): a node alone in
the isolated layout in real time; the whole suite where the dead process held the driver (the
composed layout's loop process, or the driver alone: its ticks start again at 0, which the other
nodes' stamp checks would refuse as old) and in lockstep (the nodes pair parameter estimates with
samples by their count, which a restarted node cannot take up); a node started again alone starts
up at SCHED_FIFO one below the loop's priority in real time, and the bring-up supervises at
SCHED_FIFO one above the loop's there (it sleeps until a child ends: no wake-up costs the loop,
and a death is reported within milliseconds whatever else runs real time, before the restart).
A killed node leaves the DDS graph within the children's 3 s participant lease
(gaze_msgs_py.discovery). A child that ends with status 2
(a parameter or usage error) or dies a fourth time within 30 s is not started again. Ctrl-C or
SIGTERM stops all, the driver last, so the head's current is zero when it goes. The children die
with the bring-up however it ends (SIGKILL included). Every node runs in the head's namespace,
`--namespace` (`/head` by default; `-r __ns:=` on each node's command line, as for any ROS node),
so several heads share a ROS domain. Where a driver already publishes the joint states of this
namespace on this ROS domain, the bring-up refuses to start a second one; another namespace's
driver is another head. `--without-driver` leaves the driver out: it runs elsewhere, e.g. several
heads' drivers on one lockstep clock (`python -m gaze_sim.heads`). `--keep-cpus-awake` (real
time) keeps every CPU from idling with a busy SCHED_IDLE process on each (processes.keep_cpus_awake).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.context import Context

from gaze_control.tools.namespaces import add_namespace_option
from gaze_control.tools.processes import (
    Child,
    exit_description,
    first_exited,
    keep_cpus_awake,
    start_child,
    stop_children,
    wait_for_exit,
)
from gaze_control.tools.suite_nodes import (
    DRIVER,
    SUITE,
    NodeEntry,
    node_factories,
    refuse_a_second_driver,
    ros_arguments,
)
from gaze_msgs_py import contract
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.parameters import misplaced_sections
from gaze_msgs_py.runtime import (
    DEFAULT_EXECUTOR,
    EXECUTORS,
    die_with_supervisor,
    fifo_priority,
    loop_cpus,
    request_realtime_priority,
    run_nodes,
)
from gaze_sim.schema import SCHEMA, load_values

CONTAINER = "gaze_head"  # the process of several nodes (the loop's, where it holds the driver)
AUX_CONTAINER = "gaze_head_aux"  # the composed layout's other process
LOOP_NODES = ("gaze_sim", "state_estimator", "gaze_controller")  # a sample's way to its command
LAYOUTS = ("composed", "single", "isolated")
DEFAULT_LAYOUT = "composed"
# Real time: the loop's processes run SCHED_FIFO where permitted, as real-time drivers do; the
# rest of the machine then yields to a 1 kHz loop instead of delaying it by whole time slices.
DEFAULT_PRIORITY = 20
# A killed driver stays in the DDS graph until its participant's lease runs out (3 s for our
# children, gaze_msgs_py.discovery): a driver started again at once in its place must not take it
# for a second driver and refuse to run.
_RESPAWNED = "/**/gaze_sim:\n  ros__parameters:\n    driver_check_time: 0.0\n"
_RESPAWNED_ALONE = "/**/parameter_estimator:\n  ros__parameters:\n    initial_from_controller: true\n"
# The supervisor's SCHED_FIFO priority above the loop's (real time only): it sleeps until a child
# ends. At priority 1 it waited for whatever else ran real time: with two busy SCHED_FIFO 18
# processes (as the fault suite's monitor, recorder and trigger, 18-20, keep busy) a death was
# reported 1.1 s after the kill instead of 0.04-0.07 s.
_SUPERVISOR_ABOVE = 1
_WAKE_PERIOD = 1.0  # [s] at most between looks at the children (a pidfd wakes it at once)
_RESPAWN_LIMIT = 3  # restarts of one child within _RESPAWN_WINDOW s; one more death and the suite stops
_RESPAWN_WINDOW = 30.0
_USAGE_ERROR = 2  # the exit status of a node refused its parameters: it would fail again
DRIVER_CHECK_TIME = float(next(spec.default for spec in SCHEMA if spec.name == "driver_check_time"))


def processes(layout: str, entries: Sequence[NodeEntry] = SUITE) -> list[tuple[NodeEntry, ...]]:
    """The nodes of each process of a layout, in start order."""
    if layout == "composed":
        loop = tuple(entry for entry in entries if entry.name in LOOP_NODES)
        listeners = tuple(entry for entry in entries if entry.name not in LOOP_NODES)
        return [group for group in (loop, listeners) if group]
    if layout == "single":
        return [tuple(entries)]
    if layout == "isolated":
        return [(entry,) for entry in entries]
    raise ValueError(f"layout {layout!r} is not one of {', '.join(LAYOUTS)}")


def process_argv(group: Sequence[NodeEntry], params: Sequence[Path], lockstep: bool, executor: str,
                 priority: int = 0, namespace: str = contract.DEFAULT_NAMESPACE,
                 cpus: Sequence[int] = ()) -> list[str]:
    """The command line of a child: a node's own module alone, or this module holding several."""
    runtime = ["--executor", executor, "--realtime-priority", str(priority), "--cpus", ",".join(map(str, cpus))]
    if len(group) == 1:
        (entry,) = group
        return [sys.executable, "-m", entry.module, *runtime, *ros_arguments(entry, params, lockstep, namespace)]
    options = [a for path in params for a in ("--params", str(path))]
    return [sys.executable, "-m", "gaze_control.tools.bringup", "--in-process", "--namespace", namespace,
            "--nodes", ",".join(entry.name for entry in group), *runtime, *options,
            *(["--lockstep"] if lockstep else [])]


@dataclass
class Suite:
    """The suite's nodes as child processes (grouped by `layout`): start, watch, stop."""

    params: Sequence[Path]
    lockstep: bool = False
    executor: str = DEFAULT_EXECUTOR
    entries: Sequence[NodeEntry] = SUITE
    layout: str = "isolated"
    priority: int = 0  # SCHED_FIFO priority of the loop's processes (0: normal scheduling); the others one below
    namespace: str = contract.DEFAULT_NAMESPACE  # the head's

    def __post_init__(self) -> None:
        self.children: list[Child] = []
        self.groups = processes(self.layout, self.entries)
        self._restarts: dict[str, list[float]] = {}  # per child, the monotonic times it was started again

    def start(self, params: Sequence[Path] | None = None) -> None:
        """Start every process of the layout, in order (the driver's first).

        Each is in `children` as soon as it is started: a stop that interrupts the start stops those.
        """
        self.children = []
        for group in self.groups:
            self.children.append(self._start(group, params))

    def _start(self, group: Sequence[NodeEntry], params: Sequence[Path] | None = None, *,
               alone: bool = False) -> Child:
        name = group[0].name if len(group) == 1 else CONTAINER if group is self.groups[0] else AUX_CONTAINER
        # A node started again `alone` next to a running loop starts up just below the loop's
        # priority (and above the machine's other work): the head waits for it at 0 A.
        start_priority = max(1, self.priority - 1) if alone and self.priority else 0
        return start_child(name, self.argv(group, params or self.params), start_priority=start_priority)

    def argv(self, group: Sequence[NodeEntry], params: Sequence[Path]) -> list[str]:
        """The command line of the process of `group`."""
        # A process of listeners only yields to the loop's where they share a core.
        loop = any(entry.name in LOOP_NODES for entry in group)
        priority = self.priority if loop or self.priority == 0 else max(1, self.priority - 1)
        cpus = loop_cpus(loop) if self._pinned() else ()
        return process_argv(group, params, self.lockstep, self.executor, priority, self.namespace, cpus)

    def _pinned(self) -> bool:
        """Whether the loop's processes get a core of their own, the rest the others (runtime.loop_cpus).

        Composed: in real time a loop moved between the cores finds its caches cold. Isolated, in
        lockstep only: its serial chain (driver, state estimator, controller) on one core wakes no
        other core each hop (10 s runs side by side, load 2-3: 1,080 and 1,171 ticks/s pinned
        against 895 and 864), but in real time its three loop processes on one core were later
        than anywhere (15 s at load 9-11: 79-90 % late commands pinned, 42-53 % not). Not single:
        its one process on one core, its DDS threads with it, made 2,141 ticks/s against 2,429.
        """
        return self.layout == "composed" or (self.layout == "isolated" and self.lockstep)

    def may_respawn(self, dead: Child) -> bool:
        """Whether `dead` is to be started again: not after a usage error, nor a fourth time within the window."""
        recent = self._recent_restarts(dead, time.monotonic())
        return dead.process.returncode != _USAGE_ERROR and len(recent) < _RESPAWN_LIMIT

    def _recent_restarts(self, child: Child, now: float) -> list[float]:
        """The times `child` was started again within _RESPAWN_WINDOW before `now`."""
        return [t for t in self._restarts.get(child.name, []) if now - t < _RESPAWN_WINDOW]

    def respawn(self, dead: Child, scratch: Path) -> str:
        """Start `dead` again (the whole suite if it held the driver; `may_respawn` says whether to); what was done.

        `scratch` is a directory for the parameter file of the restarted driver.
        """
        now = time.monotonic()
        self._restarts[dead.name] = [*self._recent_restarts(dead, now), now]
        respawned = scratch / "respawned.yaml"
        respawned.write_text(_RESPAWNED)
        params = [*self.params, respawned]
        index = self.children.index(dead)
        driver = any(entry.name == "gaze_sim" for entry in self.groups[index])
        if (driver or self.lockstep) and len(self.groups) > 1:
            stop_children([child for child in self.children if child is not dead])
            self.start(params)
            why = "the driver's ticks start at 0" if driver else "lockstep pairs estimates by their count"
            return f"started the whole suite again ({why}): {self.describe()}"
        # A parameter estimator started again alone starts from the running controller's estimates:
        # its predecessor's died with it.
        seeded = scratch / "respawned_alone.yaml"
        seeded.write_text(_RESPAWNED_ALONE)
        self.children[index] = self._start(self.groups[index], [*params, seeded], alone=True)
        return f"started {dead.name} again (pid {self.children[index].process.pid})"

    def describe(self) -> str:
        """Each child with its pid, and the nodes it holds where it holds several."""
        return ", ".join(
            f"{child.name}{'' if len(group) == 1 else ' [' + ', '.join(e.name for e in group) + ']'} "
            f"(pid {child.process.pid})" for child, group in zip(self.children, self.groups))

    def dead_child(self, timeout: float = 0.0) -> Child | None:
        """The first child that has exited, waiting at most `timeout` s for one; None if none did."""
        return wait_for_exit(self.children, timeout) if timeout else first_exited(self.children)

    def stop(self) -> dict[str, int]:
        """Stop every child (the driver last); their exit codes by name."""
        return stop_children(self.children)


def run_in_process(params: Sequence[Path], lockstep: bool, executor: str,
                   entries: Sequence[NodeEntry] = SUITE, priority: int = 0,
                   namespace: str = contract.DEFAULT_NAMESPACE, cpus: str = "") -> int:
    """The nodes in this process on one executor until Ctrl-C/SIGTERM; the exit status."""
    factories = node_factories(params, lockstep=lockstep, entries=entries, namespace=namespace)
    runtime = ["--executor", executor, "--realtime-priority", str(priority), "--cpus", cpus]
    return run_nodes(factories, args=[sys.argv[0], *runtime], description="gaze suite")


class StopSignals:
    """SIGINT and SIGTERM to the supervisor: the first ends what it does (KeyboardInterrupt); later ones are noted.

    Both set explicitly: started with `&` from a script, SIGINT would be ignored. Once a stop has
    begun (`stopping`, also for a child's death) a signal raises nothing: a second Ctrl-C during
    the stop raised in the middle of it (a traceback, the children's order of stopping cut short);
    the stop goes on, the driver last, and a line says so.
    """

    def __init__(self) -> None:
        self.stopping = False
        signal.signal(signal.SIGINT, self._on_signal)
        signal.signal(signal.SIGTERM, self._on_signal)

    def _on_signal(self, signum: int, frame: object) -> None:
        if not self.stopping:
            self.stopping = True
            raise KeyboardInterrupt
        # os.write, not print: a handler that prints while the interrupted code prints fails (reentrant call).
        os.write(sys.stderr.fileno(), f"gaze-bringup: {signal.Signals(signum).name} again: already stopping "
                 "(the driver last)\n".encode())


def supervise(suite: Suite, respawn: bool = False, signals: StopSignals | None = None,
              awake_cpus: Sequence[int] = ()) -> int:
    """Start the suite's processes and watch them until one dies (for good) or we are stopped; the exit status.

    `awake_cpus`: CPUs kept from idling meanwhile (processes.keep_cpus_awake).
    """
    signals = signals or StopSignals()
    status = 0
    awake: list[Child] = []
    try:  # one try from the first child on: a stop during the start stops those started
        if awake_cpus:
            awake = keep_cpus_awake(awake_cpus)
            print(f"gaze-bringup: keeping CPUs {', '.join(map(str, awake_cpus))} awake (a SCHED_IDLE busy process "
                  f"on each: pids {', '.join(str(child.process.pid) for child in awake)})", flush=True)
        suite.start()
        mode = "lockstep" if suite.lockstep else "real time"
        print(f"gaze-bringup: started {suite.describe()} ({mode}, layout {suite.layout}) in namespace "
              f"{suite.namespace}", flush=True)
        if suite.priority:
            # Where the nodes run SCHED_FIFO, a death is seen, and a node started again, ahead of
            # everything else (the children start with normal scheduling: processes.start_child).
            supervisor = min(99, suite.priority + _SUPERVISOR_ABOVE)
            print(f"gaze-bringup: supervising with {request_realtime_priority(supervisor)}", flush=True)
        with tempfile.TemporaryDirectory(prefix="gaze_bringup_") as scratch:
            while True:
                while (dead := suite.dead_child(_WAKE_PERIOD)) is None:
                    pass
                what = f"gaze-bringup: {dead.name} exited with code {dead.process.returncode}" \
                    f"{exit_description(dead.process.returncode)}, pid {dead.process.pid}"
                if not (respawn and suite.may_respawn(dead)):
                    signals.stopping = True
                    print(f"{what}; stopping the rest" + ("" if not respawn else " (not started again: "
                          f"status {_USAGE_ERROR} or {_RESPAWN_LIMIT} restarts within {_RESPAWN_WINDOW:g} s)"),
                          file=sys.stderr, flush=True)
                    status = 1
                    break
                print(f"{what}; starting it again", file=sys.stderr, flush=True)  # reported before the restart takes
                print(f"gaze-bringup: {suite.respawn(dead, Path(scratch))}", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print("gaze-bringup: stopping", flush=True)
    finally:
        signals.stopping = True
        codes = suite.stop()
        for child in awake:
            child.process.kill()
            child.process.wait()
    print("gaze-bringup: stopped " + ", ".join(f"{n} ({c})" for n, c in codes.items()), flush=True)
    return status


def refuse_a_running_driver(check_time: float, namespace: str = contract.DEFAULT_NAMESPACE) -> None:
    """suite_nodes.refuse_a_second_driver on this domain, from a context of its own."""
    context = Context()
    rclpy.init(context=context, args=[])
    try:
        refuse_a_second_driver(context, check_time, namespace)
    finally:
        rclpy.try_shutdown(context=context)


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line; every parameter file must exist."""
    parser = argparse.ArgumentParser(prog="gaze-bringup", description=__doc__.splitlines()[0])
    parser.add_argument("--params", action="append", type=Path, required=True, metavar="FILE",
                        help="ROS 2 YAML parameter file; repeat it, later files override earlier ones")
    parser.add_argument("--lockstep", action="store_true", help="lockstep simulator (deterministic)")
    placement = parser.add_mutually_exclusive_group()
    placement.add_argument("--layout", choices=LAYOUTS, default=DEFAULT_LAYOUT,
                           help="nodes per child process: the loop's and the others' (composed, the default), "
                           "all in one (single) or one each (isolated)")
    placement.add_argument("--isolated", dest="layout", action="store_const", const="isolated",
                           help="one process per node (--layout isolated)")
    placement.add_argument("--in-process", action="store_true", help="all nodes in this process, one executor")
    parser.add_argument("--nodes", type=_node_names, default=SUITE, metavar="NAME,...",
                        help="with --in-process: only these nodes of the suite (a composed layout's container)")
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default=DEFAULT_EXECUTOR)
    add_namespace_option(parser, "the head the suite runs as")
    parser.add_argument("--without-driver", action="store_true",
                        help="all nodes but gaze_sim: the head's driver runs elsewhere (python -m gaze_sim.heads)")
    parser.add_argument("--respawn", action="store_true",
                        help="start a child that died again (the whole suite if it held the driver) instead of "
                        "stopping the rest")
    parser.add_argument("--realtime-priority", type=fifo_priority, default=DEFAULT_PRIORITY, metavar="N",
                        help=f"real time only: SCHED_FIFO priority of the node processes where permitted (default "
                        f"{DEFAULT_PRIORITY}; 0: normal scheduling). Lockstep always runs with normal scheduling")
    parser.add_argument("--keep-cpus-awake", action="store_true",
                        help="real time only: a busy process at SCHED_IDLE on each CPU, so that none idles (on a "
                        "virtual machine an idle CPU halts, and the loop woken there starts late); it yields to "
                        "every other task, but the CPUs read 100 %% busy")
    parser.add_argument("--cpus", default="", metavar="N,...",
                        help="with --in-process: run on these CPUs only (a container's, given by its bring-up)")
    options = parser.parse_args(argv)
    if options.keep_cpus_awake and (options.lockstep or options.in_process):
        parser.error("--keep-cpus-awake: real time only, with child processes (not with --lockstep or --in-process)")
    for path in options.params:
        if not path.is_file():
            parser.error(f"--params {path}: no such file")
        misplaced = misplaced_sections(path, [entry.name for entry in SUITE], options.namespace)
        if misplaced:
            parser.error(f"--params {path}: section(s) {', '.join(misplaced)} miss the nodes in {options.namespace} "
                         "(a name without a wildcard is absolute): write /**/NODE to address the node in any namespace")
    return options


def _node_names(text: str) -> tuple[NodeEntry, ...]:
    by_name = {entry.name: entry for entry in SUITE}
    unknown = [name for name in text.split(",") if name not in by_name]
    if unknown:
        raise argparse.ArgumentTypeError(f"unknown node(s) {unknown}; the suite's: {', '.join(by_name)}")
    return tuple(by_name[name] for name in text.split(","))


def _driver_check_time(params: Sequence[Path]) -> float:
    """The driver's `driver_check_time` of the parameter files (its default where they are bad: the driver says why)."""
    try:
        return float(load_values(*params)["driver_check_time"])
    except GazeError:
        return DRIVER_CHECK_TIME


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `gaze-bringup`."""
    options = parse_args(argv)
    params = [path.resolve() for path in options.params]
    die_with_supervisor()  # a container: from now on, also while it looks for a driver below
    # A composed layout's container looks again: discovery may not have shown its supervisor the driver yet.
    entries = tuple(entry for entry in options.nodes if not (options.without_driver and entry.name == DRIVER))
    # Lockstep runs flat out: at real-time priority it would take a whole core from everything else.
    priority = 0 if options.lockstep else options.realtime_priority
    if options.in_process:  # a container's signals come with its nodes (runtime.run_nodes)
        refused = _look_for_a_driver(entries, params, options.namespace)
        return refused if refused is not None else run_in_process(
            params, options.lockstep, options.executor, entries, priority, options.namespace, options.cpus)
    signals = StopSignals()  # from before the look for a driver (seconds): a stop then ends it there
    try:
        refused = _look_for_a_driver(entries, params, options.namespace)
        return refused if refused is not None else supervise(
            Suite(params, options.lockstep, options.executor, entries, layout=options.layout, priority=priority,
                  namespace=options.namespace), options.respawn, signals,
            awake_cpus=sorted(os.sched_getaffinity(0)) if options.keep_cpus_awake else ())
    except KeyboardInterrupt:  # supervise lets none out once it starts a child
        print("gaze-bringup: stopped before starting any node", flush=True)
        return 0


def _look_for_a_driver(entries: Sequence[NodeEntry], params: Sequence[Path], namespace: str) -> int | None:
    """Exit status 2 (said why) where a driver of the head runs already on this domain; None where none does.

    Only for the whole suite: not when started again in a dead driver's place (driver_check_time 0),
    where that one lingers in the graph.
    """
    check_time = _driver_check_time(params)
    if tuple(entries) != SUITE or check_time <= 0:
        return None
    print(f"gaze-bringup: looking for a running driver of {namespace} ({check_time:g} s)", flush=True)
    try:
        refuse_a_running_driver(check_time, namespace)
    except GazeError as error:
        print(f"gaze-bringup: {error}", file=sys.stderr)
        return 2
    return None


if __name__ == "__main__":
    sys.exit(main())
