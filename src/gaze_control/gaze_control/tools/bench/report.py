"""The benchmark's Markdown: header, saccade tables, rate and timing sections."""

from __future__ import annotations

import math
import os
import platform
from collections.abc import Sequence
from datetime import datetime
from importlib.metadata import version
from pathlib import Path

import numpy as np

from gaze_control.tools.bench.loop import LoopSetup
from gaze_control.tools.bench.rates import Rate, _spread
from gaze_control.tools.bench.runs import ExperimentResults
from gaze_control.tools.bench.settings import JOINT, MICROSECONDS, QUICK, Scale, load_average, suite_params
from gaze_control.tools.bench.timing import Timing
from gaze_control.tools.experiments import RunReport, SaccadeReport, markdown


def _cpu_model() -> str:
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return platform.processor() or "unknown CPU"
    return next((line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")), "unknown CPU")


def header(scale: Scale, plants: Sequence[Path]) -> str:
    """Machine, versions, plants, amplitudes and load average."""
    return "\n".join([
        f"# gaze-head benchmark{' (--quick)' if scale is QUICK else ''}, {datetime.now():%Y-%m-%d %H:%M}",
        "",
        f"- machine: nproc {os.cpu_count()}, {_cpu_model()}; {platform.platform()}",
        f"- Python {platform.python_version()}, numpy {np.__version__}, ruckig {version('ruckig')}",
        f"- plants: {', '.join(p.stem for p in plants)} (each after {suite_params().name}); joint {JOINT}; "
        f"A = {', '.join(f'{math.degrees(a):g}' for a in scale.amplitudes)} deg",
        f"- load average (1, 5, 15 min) at the start: {load_average()}. One run on shared cores: other work on the "
        "machine shows in every wall-clock number below.",
        "",
    ])


def saccade_table(rows: Sequence[SaccadeReport]) -> str:
    """The rows in the experiments' own table format (without the notes it writes under a run's table)."""
    table, _notes = markdown([RunReport("baseline", "", "", "", None, saccades=list(rows))]).split("\n\n", 1)
    return table + "\n"


def side_by_side(rows: Sequence[SaccadeReport]) -> str:
    """One line per saccade, one column per mode: settle time over the minimum / overshoot [deg].

    "> " marks a saccade that had not settled by the next target.
    """
    modes = list(dict.fromkeys(s.mode for s in rows))
    cells = {(s.plant, s.amplitude_deg, s.direction, s.mode):
             f"{'' if s.settled else '> '}{s.ratio:.2f} / {s.overshoot_deg:.3f}" for s in rows}
    saccades = list(dict.fromkeys((s.plant, s.amplitude_deg, s.direction) for s in rows))
    lines = ["| plant | A [deg] | dir | " + " | ".join(modes) + " |", "|---" * (3 + len(modes)) + "|"]
    lines += [f"| {plant} | {amplitude:g} | {direction} | "
              + " | ".join(cells.get((plant, amplitude, direction, m), "-") for m in modes) + " |"
              for plant, amplitude, direction in saccades]
    return "\n".join(lines) + "\n"


def saccade_section(results: ExperimentResults, baseline_rows: Sequence[SaccadeReport], kept: bool) -> str:
    """The experiments' saccade tables, the baseline's, and both side by side."""
    ros_rows = [s for r in results.reports for s in r.saccades]
    bags = "bags kept" if kept else "bags in a temporary directory, removed at the end; --out keeps them"
    return "\n".join([
        "## Saccades between -A and +A (settled: within +-0.05 deg and staying; minimum: bang-bang bound "
        "of the true plant)",
        "",
        "### The `saccades` experiment: real nodes over DDS, lockstep, each in its own process, RLS estimates "
        f"converged on warm-up saccades; computed from the bags ({bags})",
        "",
        markdown(results.reports),
        "### Baseline: ruckig's time-optimal trajectory, tracked; ROS-free closed loop",
        "",
        "SimulatedAxis (1 sample of actuation delay, 17-bit encoder) -> KalmanFilter -> HybridController -> "
        "drive, sample by sample, with the TRUE model (no RLS). Per saccade ruckig plans rest to rest with jerk "
        "unlimited, velocity limit = the peak speed of the bang-bang minimum-time move and acceleration limit "
        "= (k_m I_max - tau_c - |tau_u| - c A - d v_max) / J, what full current leaves at the worst point of "
        "the move while accelerating (braking is helped by friction); position and rate every sample are the "
        "gaze target. ruckig+state_space: the paper's state-space law (state_space mode, lambda 0.3, no "
        "prediction). ruckig+inner: the hybrid's stiff inner law (lambda 0.12, prediction over the delay), "
        "kept in pursuit. hybrid (ROS-free): the hybrid on step targets in this same loop, the like-for-like "
        "reference for both. The state-space law takes position and rate, no acceleration: it lags an "
        "accelerating reference by about a / omega_0^2 and runs past the goal by about as much as it brakes.",
        "",
        saccade_table(baseline_rows),
        "### Side by side: settle time / minimum time, overshoot [deg]",
        "",
        side_by_side([*ros_rows, *baseline_rows]),
    ])


def rate_section(results: ExperimentResults, driver: Sequence[Rate], timings: Sequence[Timing]) -> str:
    """The lockstep rates: driver only, whole suite in processes and in one, cores alone."""
    per_sample = sum(t.mean for t in timings if t.case == "all samples"
                     and t.step in ("SimulatedAxis.advance", "ParameterEstimator.update", "KalmanFilter.step"))
    per_sample += next(t.mean for t in timings if t.step == "HybridController.step hybrid" and t.case == "pursuit")
    rates = [
        *driver,
        Rate("whole suite: driver, both estimators, controller, target script, bag recorder (events executor)",
             "5 (a node each; script + recorder)", _spread(results.multi_process_rates)),
        Rate("whole suite, as above", "1", f"{results.in_process_rate:.0f}"),
        Rate("cores only, no ROS: 2 joints x (advance + update + Kalman step + hybrid step), from the means below",
             "-", f"{1.0 / (2.0 * per_sample):.0f}"),
    ]
    lines = ["## Lockstep ticks per second (1 tick = 1 ms of sim time)", "",
             "Driver-only rows: the driver alone answered by the open-loop pulse commander (transport and "
             "simulator only), sim time reached over wall time. Whole suite: from each experiment run's bag, "
             "joint-state stamps over receive times.", "",
             "| loop | processes | ticks/s |", "|---|---|---|"]
    lines += [f"| {r.loop} | {r.processes} | {r.ticks_per_second} |" for r in rates]
    same = "identical" if results.deterministic else "NOT identical"
    lines += ["", f"The in-process run's saccades are {same} to those of the same run in separate processes.", ""]
    return "\n".join(lines)


def timing_section(timings: Sequence[Timing], overhead: float, setup: LoopSetup) -> str:
    """The compute time table of the core steps."""
    lines = ["## Compute time per sample of each core step (one call per sample and joint)", "",
             f"Inputs recorded from the ROS-free hybrid loop on {setup.plant} (the saccades above), replayed on "
             "fresh instances; perf_counter around each call, garbage collector on as in the nodes. "
             f"An empty call measures {overhead * MICROSECONDS:.2f} us, included below.", "",
             "| step | samples | calls | mean [us] | median [us] | p99 [us] |", "|---|---|---|---|---|---|"]
    lines += [f"| {t.step} | {t.case} | {t.calls} | {t.mean * MICROSECONDS:.1f} | {t.median * MICROSECONDS:.1f} | "
              f"{t.p99 * MICROSECONDS:.1f} |" for t in timings]
    return "\n".join(lines) + "\n"
