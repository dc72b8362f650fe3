"""`gaze-bringup`: start every node of the suite, watch them, stop them cleanly (no launch files).

    gaze-bringup --params config/head_3c.yaml [--params more.yaml ...] [--lockstep] [--in-process]

Each node runs as its own process with `--ros-args --params-file FILE ...` (later files override
earlier ones), or with --in-process all in this process on one executor. A child that dies is
reported with its exit code and the rest are stopped; Ctrl-C stops all, the driver last, so the
head's current is zero when it goes.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gaze_control.tools.processes import Child, first_exited, start_child, stop_children
from gaze_control.tools.suite_nodes import SUITE, NodeEntry, node_factories, ros_arguments
from gaze_msgs_py.runtime import DEFAULT_EXECUTOR, EXECUTORS, run_nodes


@dataclass
class Suite:
    """The suite's nodes as child processes: start, watch, stop."""

    params: Sequence[Path]
    lockstep: bool = False
    executor: str = DEFAULT_EXECUTOR
    entries: Sequence[NodeEntry] = SUITE

    def __post_init__(self) -> None:
        self.children: list[Child] = []

    def start(self) -> None:
        """Start every node as a child process, in SUITE order."""
        for entry in self.entries:
            argv = [sys.executable, "-m", entry.module, "--executor", self.executor,
                    *ros_arguments(entry, self.params, self.lockstep)]
            self.children.append(start_child(entry.name, argv))

    def dead_child(self) -> Child | None:
        """The first child that has exited, if any."""
        return first_exited(self.children)

    def stop(self) -> dict[str, int]:
        """Stop the children (last first); their exit codes by name."""
        return stop_children(self.children)


def run_in_process(params: Sequence[Path], lockstep: bool, executor: str) -> int:
    """Run every node in this process on one executor; the exit code."""
    factories = node_factories(params, lockstep=lockstep)
    return run_nodes(factories, args=[sys.argv[0], "--executor", executor], description="gaze suite")


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def supervise(suite: Suite) -> int:
    """Start the suite, wait for Ctrl-C, SIGTERM or a dead child, then stop it; the exit code."""
    signal.signal(signal.SIGTERM, _interrupt)
    suite.start()
    names = ", ".join(f"{child.name} (pid {child.process.pid})" for child in suite.children)
    print(f"gaze-bringup: started {names} ({'lockstep' if suite.lockstep else 'real time'})", flush=True)
    status = 0
    try:
        while (dead := suite.dead_child()) is None:
            time.sleep(0.1)
        print(f"gaze-bringup: {dead.name} exited with code {dead.process.returncode}; stopping the rest",
              file=sys.stderr, flush=True)
        status = 1
    except KeyboardInterrupt:
        print("gaze-bringup: stopping", flush=True)
    finally:
        codes = suite.stop()
    print("gaze-bringup: stopped " + ", ".join(f"{n} ({c})" for n, c in codes.items()), flush=True)
    return status


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The `gaze-bringup` command line."""
    parser = argparse.ArgumentParser(prog="gaze-bringup", description=__doc__.splitlines()[0])
    parser.add_argument("--params", action="append", type=Path, required=True, metavar="FILE",
                        help="ROS 2 YAML parameter file; repeat it, later files override earlier ones")
    parser.add_argument("--lockstep", action="store_true", help="lockstep simulator (deterministic)")
    parser.add_argument("--in-process", action="store_true", help="all nodes in this process, one executor")
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default=DEFAULT_EXECUTOR)
    options = parser.parse_args(argv)
    for path in options.params:
        if not path.is_file():
            parser.error(f"--params {path}: no such file")
    return options


def main(argv: Sequence[str] | None = None) -> int:
    """`gaze-bringup`: the suite as child processes, or in this process with --in-process; the exit code."""
    options = parse_args(argv)
    params = [path.resolve() for path in options.params]
    if options.in_process:
        return run_in_process(params, options.lockstep, options.executor)
    return supervise(Suite(params, options.lockstep, options.executor))


if __name__ == "__main__":
    sys.exit(main())
