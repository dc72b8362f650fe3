"""The suite's benchmark: saccades of every mode and of a time-optimal baseline, loop rates, compute times.

    python -m gaze_control.tools.bench [--params FILE ...] [--out DIR] [--quick]

Measured in one run and printed as Markdown (a benchmark, not a test: it never fails on a number):

1. saccades between -A and +A on each plant: the `saccades` experiment (real nodes over DDS,
   lockstep, report from the bags) for the hybrid, paper and state_space modes; beside it a
   baseline outside the paper, a time-optimal trajectory of `ruckig` limited to what the plant
   can do, tracked by a state-space law in a ROS-free closed loop on `SimulatedAxis` with the
   Kalman filter and the true model (and, as the like-for-like control, the hybrid in that loop);
2. lockstep ticks per second: the driver against a pulse commander (transport and simulator
   only) and the whole suite, from the bags of the experiment runs, with the nodes in
   their own processes and all in one;
3. the whole suite in each process layout of `gaze-bringup` (composed, single, isolated), real time at
   1 kHz and lockstep: ticks/s, late commands, latency percentiles, from the bags and from the
   driver's diagnostics (`gaze_msgs_py.loop_timing`), with the load average;
4. the per-sample compute time of each core step, replaying the inputs of a closed-loop run, and
   that of one call of the bound (minimum_time_move); the Kalman step back to back and right after
   a sleep (what waking costs a real-time tick);
5. the cases of issue 12 (encoders, small steps, torque steps, camera swaps, fast pursuit) on the
   first plant, every mode, both ratios (`cases`; not with --quick).

Every plant file is read after config/suite.yaml (the suite's tuning), as the experiments do.
"""


from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path

from gaze_control.io.target_script import saccade_script
from gaze_control.tools.bench.baseline import HYBRID_LOOP, baseline, bound_call_line
from gaze_control.tools.bench.cases import cases_section, run_cases
from gaze_control.tools.bench.layouts import layout_runs, layout_section
from gaze_control.tools.bench.loop import loop_setup
from gaze_control.tools.bench.rates import driver_rates
from gaze_control.tools.bench.report import header, rate_section, saccade_section, timing_section
from gaze_control.tools.bench.runs import run_experiments
from gaze_control.tools.bench.settings import (
    FULL,
    HOLD,
    JOINT,
    QUICK,
    Scale,
    default_plants,
    load_average,
    suite_params,
)
from gaze_control.tools.bench.timing import core_timings, timer_overhead, wake_penalty_line
from gaze_control.tools.experiments import DWELL, SaccadeReport
from gaze_msgs_py.errors import GazeError


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line; every plant file must exist."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="a plant's parameter file, read after config/suite.yaml (default: head_3c and head_5c)")
    parser.add_argument("--out", type=Path, help="keep the experiments' bags and reports here (default: a temporary "
                        "directory, removed at the end)")
    parser.add_argument("--quick", action="store_true", help="one plant, one amplitude, fewer calls (smoke test)")
    parser.add_argument("--cases", choices=("all", "none", "only"), default=None,
                        help="the cases of issue 12: with the rest (default), not at all (default with --quick), "
                        "or only them")
    options = parser.parse_args(argv)
    options.params = [p.resolve() for p in (options.params or default_plants())]
    for path in options.params:
        if not path.is_file():
            parser.error(f"{path}: no such file")
    return options


def bench(plants: Sequence[Path], scale: Scale, work: Path, *, keep: bool, cases: str = "all") -> None:
    """Measure everything and print the report (bags and reports under `work`)."""
    print(header(scale, plants), flush=True)
    if cases == "only":
        print(cases_section(run_cases(plants[0], work / "cases")))
        print(f"Load average at the end: {load_average()}.")
        return
    setups = [loop_setup([suite_params(), plant]) for plant in plants]
    script = saccade_script(JOINT, scale.amplitudes, start=HOLD, dwell=DWELL)
    baseline_rows: list[SaccadeReport] = []
    hybrid_loops = []
    for setup in setups:
        rows, records = baseline(setup, script)
        baseline_rows += rows
        hybrid_loops.append(records[HYBRID_LOOP])
    timings = core_timings(setups[0], hybrid_loops[0], scale.replays)
    overhead = timer_overhead()
    driver = driver_rates(plants[0], scale)
    results = run_experiments(plants, scale.amplitudes, work)
    print(saccade_section(results, baseline_rows, keep))
    print(rate_section(results, driver, timings))
    print(layout_section(layout_runs(scale.real_time_seconds, scale.lockstep_seconds, work / "layouts")))
    print(timing_section(timings, overhead, setups[0]))
    print(wake_penalty_line(setups[0], hybrid_loops[0]))
    print(bound_call_line(setups[-1].axis, setups[-1].plant), f"Load average: {load_average()}.\n")
    if cases == "all":
        print(cases_section(run_cases(plants[0], work / "cases")))
    print(f"Load average at the end: {load_average()}.")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: 0 on success, 2 on a suite error (printed)."""
    options = parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    plants = options.params[:1] if options.quick else options.params
    scale = QUICK if options.quick else FULL
    cases = options.cases or ("none" if options.quick else "all")
    try:
        if options.out is not None:
            bench(plants, scale, options.out, keep=True, cases=cases)
        else:
            with tempfile.TemporaryDirectory(prefix="gaze_bench_") as work:
                bench(plants, scale, Path(work), keep=False, cases=cases)
    except GazeError as error:
        print(f"gaze_control.tools.bench: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
