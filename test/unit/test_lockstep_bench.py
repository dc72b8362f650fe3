"""The lockstep bench's CPU split: thread kinds by Fast DDS's names, CPU per tick over the run's middle."""

from __future__ import annotations

import pytest

from gaze_control.tools.bench.lockstep import CpuWatch, _thread_kind, breakdown


def test_fast_dds_threads_are_grouped_by_kind_and_the_rest_is_python() -> None:
    assert _thread_kind("dds.shm.54915") == "dds.shm"
    assert _thread_kind("dds.ev.0") == "dds.ev"
    assert _thread_kind("dds.shm.wdog") == "dds.shm.wdog"
    assert _thread_kind("python") == _thread_kind("gaze events") == "python"


def test_cpu_per_tick_is_the_cpu_over_the_middle_of_the_running_snapshots_per_tick() -> None:
    watch = CpuWatch()
    loop, dds = ("loop", "python"), ("loop", "dds.ev")
    # Starting (one thread kind), then ten snapshots 1 s apart: the loop's thread takes 0.5 s a second,
    # its event thread 0.1 s; then stopping. At 1,000 ticks/s: 500 us and 100 us a tick.
    watch.snapshots.append((-1.0, {loop: 0.0}))
    watch.snapshots += [(float(t), {loop: 0.5 * t, dds: 0.1 * t}) for t in range(10)]
    watch.snapshots.append((11.0, {loop: 9.9}))
    per_tick = watch.cpu_per_tick(1000.0)
    assert per_tick[loop] == pytest.approx(500e-6) and per_tick[dds] == pytest.approx(100e-6)
    assert watch.cpu_per_tick(0.0) == {}  # no rate, no figures
    table = breakdown("composed", per_tick)
    assert "| loop | python | 500 | 83.3% |" in table and "| all | | 600 | |" in table
