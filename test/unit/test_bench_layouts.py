"""The layouts bench's reading of a run: the driver's last report, and a bag that lacks samples."""

from __future__ import annotations

import math
import os
import time
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

from gaze_control.tools.bench.layouts import (
    DRIVER_STATUS,
    DriverView,
    RunResult,
    _bag_late,
    cpu_seconds,
    node_processes_cpu,
)
from gaze_control.tools.processes import keep_cpus_awake
from gaze_msgs_py import contract
from gaze_msgs_py.loop_timing import LoopTiming, TimingTally

WALL0 = 1_000_000_000


def driver_reports(every: int, samples: int) -> list[dict[str, object]]:
    """A driver's report values every `every` samples; sample k's command 0.3 ms after it, every 50th late."""
    tally, reports = TimingTally(), []
    for k in range(1, samples):
        out = WALL0 + k * 1_000_000
        tally.judge(out, out + 2_000_000, out + (2_500_000 if k % 50 == 0 else 300_000))
        tally.span(out, out + 1_000_000, 1)
        if k % every == 0:
            reports.append({"tick": k, "overrun_fault": False, **tally.counters().as_values()})
    return reports


def message(values: dict[str, object], name: str = DRIVER_STATUS) -> DiagnosticArray:
    return contract.diagnostic_array(0, [contract.diagnostic_status(name, DiagnosticStatus.OK, "running", values)])


def test_the_driver_view_is_its_last_report_heard_whatever_was_lost_before() -> None:
    reports = driver_reports(every=100, samples=1001)
    heard, every_one = DriverView(), DriverView()
    for values in reports[::4] + [reports[-1]]:  # three of four lost
        heard.on_diagnostics(message(values))
    for values in reports:
        every_one.on_diagnostics(message(values))
    heard.on_diagnostics(message({"tick": 5}, name="head/gaze_controller: loop"))  # another node's status
    assert heard.timing == every_one.timing
    assert (heard.timing.ticks, heard.timing.late) == (1000, 20)
    assert heard.timing.ticks_per_second == 1000.0
    assert math.isclose(heard.timing.latency_p50, 3e-4, rel_tol=1e-2)
    assert heard.get("overrun_fault") == "False" and heard.get("missing") == "?"
    assert DriverView().timing.ticks == 0 and math.isnan(DriverView().cpu_per_tick)


def run(late: int, ticks: int, lacks: int) -> RunResult:
    return RunResult("isolated", "real time", LoopTiming(ticks, ticks, ticks * 1e-3, late, 3e-4, 6e-4, 1e-3),
                     DriverView(), "1.00, 1.00, 1.00", lacks)


def test_a_bag_that_lacks_samples_says_so_and_many_lacking_give_no_late_rate() -> None:
    assert _bag_late(run(12, 60_000, 0)) == "12 of 60000 (0.02 %)"
    assert _bag_late(run(12, 60_000, 5)) == "12 of 60000 (0.02 %), bag lacks 5 samples"
    assert _bag_late(run(9_000, 16_000, 44_000)) == "bag lacks 44000 samples: no late rate"


def test_the_node_processes_cpu_leaves_out_the_busy_processes_that_keep_cpus_awake() -> None:
    # They burn whatever the nodes leave: counted, the CPU per tick read 1.55 ms instead of 1.0.
    cpu = sorted(os.sched_getaffinity(0))[0]
    before = node_processes_cpu(os.getpid())
    (awake,) = keep_cpus_awake([cpu])
    try:
        deadline = time.monotonic() + 30.0
        while cpu_seconds(Path(f"/proc/{awake.process.pid}/stat")) < 0.3:  # it has run a while, whatever the load
            assert time.monotonic() < deadline, "the busy process got no 0.3 s of CPU in 30 s"
            time.sleep(0.05)
        assert os.sched_getscheduler(awake.process.pid) == os.SCHED_IDLE
        assert node_processes_cpu(os.getpid()) - before < 0.1
    finally:
        awake.process.kill()
        awake.process.wait()
