"""What a lockstep tick costs per process layout, and in which process and thread the CPU goes.

    python -m gaze_control.tools.bench.lockstep [--seconds S] [--layout NAME ...]

Runs `gaze-bringup --lockstep` in each layout with this process recording (the runs of
gaze_control.tools.bench.layouts, without their real-time part: no real-time lock needed), and
prints the layouts' table (ticks/s, CPU per tick of the node processes, load average), then, per
layout, the CPU each process's threads took per tick over the middle of the run (Linux /proc):
the Python thread (the nodes' callbacks, rclpy and the DDS writes they make) apart from Fast DDS's
own threads (`dds.shm.*` receives from other processes, `dds.ev.*` runs its timers). The recorder
is this process ("bench").
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path

from gaze_control.tools.bench.layouts import LAYOUTS, RunResult, cpu_seconds, run_layout, table
from gaze_control.tools.bench.settings import load_average
from gaze_msgs_py.errors import GazeError

_POLL_PERIOD = 0.25  # [s] between looks at the processes' CPU times
_MIDDLE = (0.2, 0.9)  # the share of the run's samples compared: past the start, before the end

Snapshot = tuple[float, dict[tuple[str, str], float]]  # (monotonic time, CPU [s] by (process, thread kind))


def _descendants(pid: int) -> list[int]:
    """`pid` and every process below it (Linux /proc)."""
    found, queue = [], [pid]
    while queue:
        current = queue.pop()
        found.append(current)
        try:
            queue += [int(child) for child in Path(f"/proc/{current}/task/{current}/children").read_text().split()]
        except OSError:
            pass
    return found


def _label(pid: int, own: int) -> str:
    """A process's name in the table: the recorder (this process), a node's module, or a container's nodes."""
    if pid == own:
        return "bench (recorder)"
    argv = Path(f"/proc/{pid}/cmdline").read_text().split("\0")
    if "--nodes" in argv:
        return argv[argv.index("--nodes") + 1]
    module = argv[argv.index("-m") + 1] if "-m" in argv else argv[0]
    return module.rpartition(".")[2] if module.endswith("_node") else module


def _thread_kind(comm: str) -> str:
    """Fast DDS names its threads dds.<kind>.<port>; the rest (the Python thread and its helpers) is `python`."""
    return re.sub(r"\.\d+$", "", comm) if comm.startswith("dds.") else "python"


def snapshot(own: int) -> Snapshot:
    """The CPU time so far of each (process, thread kind) below this process, now."""
    totals: dict[tuple[str, str], float] = defaultdict(float)
    for pid in _descendants(own):
        try:
            label = _label(pid, own)
            if label.endswith("bringup"):
                continue  # the supervisor: asleep while the suite runs
            for task in Path(f"/proc/{pid}/task").iterdir():
                comm = (task / "comm").read_text().strip()
                totals[(label, _thread_kind(comm))] += cpu_seconds(task / "stat")
        except (OSError, IndexError, ValueError):
            continue  # ended meanwhile
    return time.monotonic(), dict(totals)


class CpuWatch:
    """Snapshots of the CPU times below this process, taken on a thread while a run goes on."""

    def __init__(self) -> None:
        self.snapshots: list[Snapshot] = []
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._watch, name="cpu watch", daemon=True)

    def __enter__(self) -> CpuWatch:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._done.set()
        self._thread.join()

    def _watch(self) -> None:
        own = os.getpid()
        while not self._done.wait(_POLL_PERIOD):
            self.snapshots.append(snapshot(own))

    def cpu_per_tick(self, ticks_per_second: float) -> dict[tuple[str, str], float]:
        """[s] of CPU per tick of each (process, thread kind), over the middle of the run's snapshots."""
        # While every process and thread of the suite is up (not starting, not stopping).
        most = max((len(cpu) for _, cpu in self.snapshots), default=0)
        running = [s for s in self.snapshots if len(s[1]) == most]
        if len(running) < 4 or not ticks_per_second > 0:
            return {}
        first, last = (running[min(len(running) - 1, int(share * len(running)))] for share in _MIDDLE)
        wall = last[0] - first[0]
        if wall <= 0.0:
            return {}
        return {key: (cpu - first[1].get(key, 0.0)) / wall / ticks_per_second for key, cpu in last[1].items()
                if key in first[1]}


def breakdown(name: str, per_tick: dict[tuple[str, str], float]) -> str:
    """One layout's CPU per tick by process and thread kind, as a Markdown table, largest first."""
    lines = [f"### {name}: CPU per tick by process and thread [us]", "",
             "| process | thread | CPU per tick [us] | share |", "|---|---|---|---|"]
    total = sum(per_tick.values())
    for (process, kind), seconds in sorted(per_tick.items(), key=lambda item: -item[1]):
        if seconds * 1e6 >= 0.5:
            lines.append(f"| {process} | {kind} | {seconds * 1e6:.0f} | {seconds / total:.1%} |")
    lines.append(f"| all | | {total * 1e6:.0f} | |")
    return "\n".join([*lines, ""])


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.lockstep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="sim time of each lockstep run")
    parser.add_argument("--layout", action="append", choices=sorted(LAYOUTS), metavar="NAME",
                        help="a layout of gaze_control.tools.bench.layouts (repeat); default: all of "
                        + ", ".join(LAYOUTS))
    return parser.parse_args(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the tables, 0; 2 on a suite error (printed)."""
    options = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    names = options.layout or list(LAYOUTS)
    print(f"load average at the start: {load_average()}", flush=True)
    results: list[RunResult] = []
    breakdowns: list[str] = []
    with tempfile.TemporaryDirectory(prefix="gaze_lockstep_bench_") as scratch:
        try:
            for name in names:
                with CpuWatch() as watch:
                    result = run_layout(name, LAYOUTS[name], options.seconds, Path(scratch), lockstep=True)
                results.append(result)
                rate = result.bag.ticks_per_second
                breakdowns.append(breakdown(name, watch.cpu_per_tick(rate if math.isfinite(rate) else 0.0)))
        except GazeError as error:
            print(f"lockstep: {error}", file=sys.stderr)
            return 2
    print(table(results), "", *breakdowns, sep="\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
