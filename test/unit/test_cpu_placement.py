"""Where a real-time bring-up runs its processes: the `--cpus` option and the loop's core."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from gaze_control.tools.bringup import LOOP_NODES, Suite
from gaze_msgs_py.runtime import loop_cpus, parse_runtime_args, place_side_thread

AVAILABLE = sorted(os.sched_getaffinity(0))


def test_cpus_option_takes_a_list_and_names_the_cpus_there_are(capsys: pytest.CaptureFixture[str]) -> None:
    options, _ = parse_runtime_args(["node", "--cpus", str(AVAILABLE[0])], "")
    assert options.cpus == (AVAILABLE[0],)
    assert parse_runtime_args(["node", "--cpus", ""], "")[0].cpus == ()
    with pytest.raises(SystemExit):
        parse_runtime_args(["node", "--cpus", "9999"], "")
    assert f"CPU(s) [9999] not available; allowed: {AVAILABLE}" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_runtime_args(["node", "--cpus", "one"], "")
    assert "CPU numbers separated by commas" in capsys.readouterr().err


def test_the_loop_gets_the_last_cpu_and_the_listeners_the_rest() -> None:
    if len(AVAILABLE) < 2:
        assert loop_cpus(True) == loop_cpus(False) == ()
        return
    assert loop_cpus(True) == (AVAILABLE[-1],)
    assert loop_cpus(False) == tuple(AVAILABLE[:-1])


@pytest.mark.parametrize("layout", ["composed", "isolated", "single"])
@pytest.mark.parametrize("lockstep", [False, True])
def test_composed_is_placed_and_isolated_in_lockstep_only(layout: str, lockstep: bool) -> None:
    suite = Suite([], lockstep=lockstep, layout=layout)
    placed = []
    for group in suite.groups:
        argv = suite.argv(group, [])
        placed.append((any(entry.name in LOOP_NODES for entry in group), argv[argv.index("--cpus") + 1]))
    pinned = (layout == "composed" or (layout == "isolated" and lockstep)) and len(AVAILABLE) > 1
    rest = ",".join(map(str, AVAILABLE[:-1]))
    assert placed == [(loop, (str(AVAILABLE[-1]) if loop else rest) if pinned else "") for loop, _ in placed]
    assert any(loop for loop, _ in placed)


def _placed_in_a_thread(cpus: set[int], priority: int) -> tuple[str, set[int], int, int]:
    """place_side_thread in a new thread whose affinity (and, where permitted, SCHED_FIFO priority) is set first."""
    seen: list[tuple[str, set[int], int, int]] = []

    def side() -> None:
        os.sched_setaffinity(0, cpus)  # this thread only: as a loop's process placed by --cpus
        if priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        placed = place_side_thread()
        seen.append((placed, os.sched_getaffinity(0), os.sched_getscheduler(0), os.sched_getparam(0).sched_priority))

    thread = threading.Thread(target=side)
    thread.start()
    thread.join(timeout=10.0)
    assert seen, "the side thread did not report"
    return seen[0]


def test_a_side_thread_leaves_the_loops_cpu_to_the_loop() -> None:
    if len(AVAILABLE) < 2:
        assert _placed_in_a_thread({AVAILABLE[0]}, 0)[1] == {AVAILABLE[0]}
        return
    placed, cpus, _, _ = _placed_in_a_thread({AVAILABLE[-1]}, 0)
    assert cpus == set(AVAILABLE[:-1]), placed
    assert placed == f"CPU {', '.join(map(str, AVAILABLE[:-1]))}"
    assert _placed_in_a_thread(set(AVAILABLE), 0)[:2] == ("as the process", set(AVAILABLE))  # not placed: left so


def test_a_side_thread_runs_below_the_loops_realtime_priority() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO not permitted here")
    placed, _, policy, priority = _placed_in_a_thread(set(AVAILABLE), 5)
    assert (policy, priority) == (os.SCHED_FIFO, 4), placed
    assert placed.startswith("SCHED_FIFO priority 4")


_THREAD_PRIORITIES = """
import os, threading
from gaze_msgs_py.runtime import request_normal_scheduling, request_realtime_priority
release = threading.Event()
started = threading.Thread(target=release.wait, daemon=True)  # as an import's thread pool, there before
started.start()
print(request_realtime_priority(3))
def policies():
    return sorted({(os.sched_getscheduler(int(t)), os.sched_getparam(int(t)).sched_priority)
                   for t in os.listdir("/proc/self/task")})
print(policies())
request_normal_scheduling()
print(policies())
release.set()
"""


def test_realtime_priority_takes_the_threads_already_running_too() -> None:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(5))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    except OSError:
        pytest.skip("SCHED_FIFO not permitted here")
    # A process of its own: the test's must keep its normal scheduling.
    done = subprocess.run([sys.executable, "-c", _THREAD_PRIORITIES], capture_output=True, text=True, timeout=60,
                          check=True)
    said, policies, undone = done.stdout.splitlines()
    assert said == "SCHED_FIFO priority 3", done.stderr
    assert policies == str([(os.SCHED_FIFO, 3)]), "a thread that ran before the request kept its scheduling"
    assert undone == str([(os.SCHED_OTHER, 0)]), "request_normal_scheduling left a thread real time"
