"""What the readings can say about where a saccade comes to rest: the encoder sweep's information bound.

    taskset -c 0 nice -n 19 python -m gaze_control.tools.bench.landing_bound [--bits 12-13] [--noise 1e-4,2e-4]
        [--seeds 2] [--params FILE ...]

The sweep's loop (tools.bench.sweep: the estimators' model after the warm-up) with the controller
given the true state, so that each saccade lands as the hybrid would with a perfect estimate; on
that path, the Cramer-Rao bound on the rest position from the readings of the last 40 or 80
samples up to rest (core.analysis.landing_bound), for an estimator that knows the path but for a
position and a velocity offset (2) or also an acceleration offset (3, what a J_hat 1-2 % off or a
tau_d in motion is), and the share of landings that would then read outside the band in the dwell
after the 1.05x deadline (landing_fail_probability, aimed at the span's middle, the bound as the
spread). The encoder's noise must be > 0. A benchmark: it never fails on a number.
Measured (both plants, seeds 0-1, all 6 saccades, load 4-6): at 12 bits with 2e-4 rad (0.13
counts of noise) the median bound is 0.10 / 0.065 counts over 40 / 80 samples with position and
velocity unknown, 0.19-0.21 / 0.11 with the acceleration too, and a landing that spread fails 16-19 %
of the saccades (the ideal hold 2.3 %, the filter's 0.18-0.20 counts rms measured 40 %: 19 of 48);
13 bits 0.11 / 0.083 counts, 6-7 % (measured 8 %, 4 of 48); 14 bits 0.18 / 0.13 counts of a
finer count, 2 % (4 %); with 1e-4 rad 0 % at 12-14 bits (measured at 12 bits 17 %, 8 of 48).
So at 12 bits with 2e-4 rad no estimator gets item 1's 1.05x and 0.05 deg on every saccade from
these readings, and a good one would still fail about one in six: the last 0.5 counts, after the
reading flips into the target's count, are braked in about 3 ms on the reference plants and the
count's interior reads nothing, so only a slower approach (more samples by the near boundary, beyond
the 1.05x) would place the axis better. With 1e-4 rad the readings would do: there the filter is
what fails.
"""

from __future__ import annotations

import argparse
import math
import statistics
from collections.abc import Sequence
from pathlib import Path

from gaze_control.core.analysis.landing_bound import landing_fail_probability, rest_position_bound
from gaze_control.core.encoder import readable_span
from gaze_control.io.target_script import TargetScript
from gaze_control.tools.bench.baseline import references, step_move
from gaze_control.tools.bench.loop import LoopRecord, LoopSetup, loop_setup, run_loop
from gaze_control.tools.bench.settings import AMPLITUDES, JOINT, default_plants, load_average, suite_params
from gaze_control.tools.bench.sweep import MAX_RATIO, bit_range, saccade_plan, with_encoder
from gaze_control.tools.experiments import DWELL, SaccadeReport
from gaze_control.tools.experiments.saccades import saccade_reports

WINDOWS = (40, 80)  # samples up to rest the bound reads
_AT_REST = 5  # samples of an unchanged true position that make a rest


def rest_index(record: LoopRecord, start: int, end: int) -> int | None:
    """The first sample in [start, end) from which the true position stays put for _AT_REST samples."""
    x = record.true_positions
    for k in range(start + 1, end - _AT_REST):
        if all(x[j] == x[k] for j in range(k, k + _AT_REST)):
            return k
    return None


def saccade_bounds(setup: LoopSetup, record: LoopRecord, saccade: SaccadeReport, target: float,
                   count: float, noise: float) -> tuple[list[float], float, int] | None:
    """The bounds [counts] (per window, 2 then 3 unknowns), the span's half width and the dwell's samples left."""
    t = setup.sample_time
    start = round(saccade.time / t)
    end = start + round(DWELL / t)
    rest = rest_index(record, start + 10, min(end, len(record.true_positions)))
    span = readable_span(target, count, setup.controller.rest_tolerance)
    if rest is None or span is None:
        return None
    bounds = []
    for unknowns in (2, 3):
        for window in WINDOWS:
            first = max(start, rest - window)
            path = record.true_positions[first:rest + 1]
            bounds.append(rest_position_bound(path, rest - first, count, noise, unknowns=unknowns) / count)
    left = end - start - math.ceil(MAX_RATIO * saccade.minimum_ms * 1e-3 / t)
    return bounds, 0.5 * (span.high - span.low), left


def cell_lines(setup: LoopSetup, script: TargetScript, start: float, bits: int, noise: float, seeds: int) -> str:
    """One Markdown row: medians of the bounds over the cell's saccades, and the share of fails they imply."""
    cell = with_encoder(setup, 2**bits, noise)
    count = 2.0 * math.pi / 2**bits
    targets = references(script, step_move, setup.sample_time)
    rows: list[list[float]] = []
    fails = []
    for seed in range(seeds):
        record = run_loop(cell, cell.controller, targets, seed=seed, estimated=True, true_state=True)
        for saccade in saccade_reports(script, JOINT, record.samples(setup.sample_time), cell.axis,
                                       plant=setup.plant, mode="hybrid (true state)", after=start,
                                       sample_time=setup.sample_time, delay_samples=setup.delay_samples):
            target = targets[round(saccade.time / setup.sample_time) + 1].position
            found = saccade_bounds(setup, record, saccade, target, count, noise)
            if found is None:
                continue
            bounds, half_width, left = found
            rows.append(bounds)
            fails.append(landing_fail_probability(bounds[0] * count, half_width, noise, left))
    if not rows:
        return f"| {setup.plant} | {bits} | {noise:g} | 0 | | | | | |"
    medians = [statistics.median(r[i] for r in rows) for i in range(len(rows[0]))]
    return (f"| {setup.plant} | {bits} | {noise:g} | {len(rows)} | "
            + " | ".join(f"{m:.3f}" for m in medians) + f" | {100.0 * statistics.fmean(fails):.0f} % |")


def main(argv: Sequence[str] | None = None) -> None:
    """Print the bounds per plant, encoder and noise level."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.landing_bound",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--bits", type=bit_range, default=bit_range("12-13"),
                        help="encoder bits, LOW-HIGH (default 12-13)")
    parser.add_argument("--noise", type=lambda t: [float(v) for v in t.split(",")], default=[1e-4, 2e-4],
                        help="position noise levels [rad], > 0, comma-separated (default 1e-4,2e-4)")
    parser.add_argument("--seeds", type=int, default=2, help="driver noise seeds per cell (default 2)")
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="a plant's parameter file, read after config/suite.yaml (default: head_3c and head_5c)")
    options = parser.parse_args(argv)
    if any(noise <= 0.0 for noise in options.noise):
        parser.error("--noise levels must be > 0")
    print(f"Load average at the start: {load_average()}.", flush=True)
    script, start = saccade_plan(AMPLITUDES, estimated=True)
    print("| plant | bits | noise [rad] | saccades | "
          + " | ".join(f"bound {u} unknowns, {w} samples [counts]" for u in (2, 3) for w in WINDOWS)
          + f" | fails at the {WINDOWS[0]}-sample, 2-unknown bound |")
    print("|---|---|---|---|" + "---|" * (2 * len(WINDOWS) + 1))
    for plant in options.params or default_plants():
        setup = loop_setup([suite_params(), plant])
        for bits in options.bits:
            for noise in options.noise:
                print(cell_lines(setup, script, start, bits, noise, options.seeds), flush=True)
    print(f"Load average at the end: {load_average()}.")


if __name__ == "__main__":
    main()
