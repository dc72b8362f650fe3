"""The layout bench's recorder keeps off the loop's CPU while it measures, and goes back after."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from gaze_control.tools.bench.layouts import off_the_loop_cpu
from gaze_msgs_py.runtime import loop_cpus


def _masks() -> dict[int, set[int]]:
    return {int(task.name): os.sched_getaffinity(int(task.name)) for task in Path("/proc/self/task").iterdir()}


@pytest.mark.skipif(not hasattr(os, "sched_getaffinity") or len(os.sched_getaffinity(0)) < 2
                    or not Path("/proc/self/task").is_dir(), reason="needs Linux and two CPUs")
def test_every_thread_of_the_recorder_leaves_the_loop_cpu_and_returns_afterwards() -> None:
    release = threading.Event()
    helper = threading.Thread(target=release.wait)  # stands in for a DDS thread started before the block
    helper.start()
    try:
        before = _masks()
        with off_the_loop_cpu() as placed:
            inside = _masks()
        assert placed == f"CPU {', '.join(map(str, loop_cpus(False)))}"
        assert helper.native_id in inside and threading.get_native_id() in inside
        assert all(mask == set(loop_cpus(False)) for mask in inside.values()), inside
        assert loop_cpus(True)[0] not in set().union(*inside.values())
        after = _masks()
        assert all(after[tid] == mask for tid, mask in before.items() if tid in after)
    finally:
        release.set()
        helper.join()
