"""Torque steps of issue 12, item 3, without ROS: a step of external torque at every ms of a saccade.

    taskset -c 0 nice -n 19 python -m gaze_control.tools.bench.torque_steps [--torque -1] [--every 1]
        [--until 260] [--amplitude 30] [--params FILE ...] [--estimated]

The hybrid in the benchmark's ROS-free loop (tools.bench.loop, as tools.bench.sweep) on the -A -> +A
saccade, the pan joint's external_torque stepping to `--torque` N m (default -1: pushing on
towards +A, the side that overshoots) at each time from the saccade's target on, every `--every` ms
up to `--until` ms, and once from the start (the constant torque). Per plant: the worst overshoot
over the step times and when, the overshoot at 120 ms (the bench's case), the step times beyond
item 3's 0.1 deg, and the constant torque's overshoot (item 3: at most 0.02 deg). A benchmark,
not a test: it never fails on a number. About 0.1 s a run on the true model, 0.6 s `--estimated`.

Measured (main at 888c061, 17 bits, -1 N m, load 2-3): on the true model the worst is 0.108 deg at
130 ms on 3c (0.0998 at 120 ms, the bench's and the suite's number to 4 digits), 0.067 at 177 ms on
5c; constant 0.006 / 0.001 deg. `--estimated` (the suite's way; every 5 ms): steps in the
full-current acceleration overshoot 2.9 deg (3c 0-55 ms, 5c 0-80 ms; the suite, `gaze-experiment
saccades --in-process --amplitudes 30 --torque-step 0.43:-1.0`, 2.940 deg on 3c, as here). The
cause is the RLS' covariance reset (rls.py, change_threshold): the step is declared a change of the
model, P goes back to P0, and the next updates, all at +I_max where I, sgn(phi_dot) and the
unbalance are constant, take the extra acceleration as J 15 % low (0.026 -> 0.022 within 10 ms), so
the braking line starts 8 deg late; the filter's tau_d, measured against that model, is ~0. With
change_threshold 24.9 (no reset) the early steps overshoot <= 0.01 deg and the worst is the
braking's again (3c 0.103 at 130 ms, 5c 0.061). A forward push read as a low J is the optimistic
reading for braking ((K + tau) / J against the true (K - tau) / J); read as a torque it is exact.
Since then the RLS caps k_m/J after a reset until the current changes sign (rls.py): `--estimated`,
every ms, 3c 0.116 deg at 129 ms (10 of 261 step times beyond 0.1 deg, all in 123-134 ms), 5c 0.061
at 175 ms; steps in the acceleration <= 0.004 deg. In the braking it is the reserve, not the
estimate: 1 N m is a fifth of k_m I_max, beyond the line's 18 % (braking_safety_factor 0.82). The
controller told the true tau_d (true model) from the step on overshoots at worst 0.028 deg (3c) /
0.015 (5c); told 2 ms after it 0.097 / 0.064, 5 ms after 0.108 / 0.067, as without: by 3 ms the
position and velocity estimates already have the drive at full current, and from then on no
estimate changes the current. Tried in the filter (not kept): a two-sided CUSUM on the normalised
innovations (drift 0.5, threshold 6) adding (1 N m)^2 to tau_d's variance on an alarm: worst
overshoot unchanged (3c 0.108, 5c 0.067), the worst settle after a step 1.95 -> 1.10x;
`--estimated` 3.29 deg at 40 ms (worse); item 1's quick sweep (12-14 bits, 2e-4 rad, --estimated, 4
seeds) 36 of 144 fail against 34. The filter's noise densities (true model, steps at 100-199 ms,
worst 3c / 5c; 0.108 / 0.067 as set, torque_noise 0.02, disturbance_noise 5): torque_noise 0.005 /
0.01 / 0.1 / 0.3 0.265 / 0.141 / 0.130 / 0.196 deg on 3c; disturbance_noise 2 / 10 0.127 / 0.111.
The line's reserve instead (true model): braking_safety_factor 0.80 worst 0.075 / 0.045 deg, 0.78
0.061 / 0.042, at 1.064 / 1.071x for the constant-torque saccade on 3c (1.058 at 0.82); the
terminal braking at 0.82 (off) 0.114 / 0.070.
What a ms of reaction is worth (3c, `--estimated`, the drive forced to -10 A from j samples after
a step at 129 ms): j = 0 / 1 / 2 0.031 / 0.053 / 0.067 deg, from 3 on 0.116 (the filter alone
reaches -10 A there); a step at 126 ms: 0.031 / 0.078 / 0.078, where one sample of -8.7 A after
-10 A (the velocity estimate lagging 0.05 rad/s) made it 0.113. The step's effect on the
readings is 0.4 counts after one sample and 1.6 after two, against innovations of 0.74 counts
std in the suite's filter: it cannot tell the step from noise in time. Hence the Kalman filter's
step test (core.estimation.step_detection), on a second filter predicting to 0.47 counts: with
it (ctrl12 at 7ec1a7f, every ms, load 2.5) 3c 0.097 deg at 132 ms, 0 of 261 beyond 0.1 deg (at
120 ms 0.031); 5c 0.081 at 181 ms (0.061 at 175 without), 0 of 261; constant 0.004 / 0.004. Steps
after the saccade, while the axis holds, overshoot 0.020-0.023 on 3c (0.050 without). Measured
against it on the 3c subset 100-160 ms every 2 ms (worst; beyond 0.1): threshold 9 0.105 (1),
16 0.097 (0); step_window 3 / 6 0.097 (0); blanking 5 0.108 (6 of 31); test torque noise 0.01
0.094 (0) but 0.081 at 120 ms; the test off near rest (|phi_dot_hat| < 0.5 / 0.2 rad/s) 0.108
(1), with worst ratios of 1.38x; requiring also l >= 1 / 3 of the suite's filter's own innovations
(not only their sign) 0.116 (5): it holds declarations back a sample. The overshoot at a step time
moves by 0.02-0.04 deg with anything that changes the warm-up (the estimator's path to its
model): compare whole scans, not single step times.
The test filter at its converged gain (ctrl15; KalmanFilter.step's extra cost of the test 12.6 ->
6.4 us a sample, load 2-3): with its full filter through the transients, as before, 3c 0.0970 deg
at 132 ms, 0 of 261, 0.0311 at 120 ms (as main); 5c 0.0586 at 186 ms, 0 of 261; constant 0.0037 /
0.0009; load 0.5-5.5. Tried: the steady state from the start, the test filter taking the suite's
filter's state after a gap, an outlier or a step and the test blanked meanwhile: 3c 0.127 deg at
130 ms, 8 of 261 beyond 0.1 (the warm-up's declarations moved a sample; 5c 0.078, 0 of 261).
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gaze_control.io.target_script import TargetScript
from gaze_control.tools.bench.baseline import references, step_move
from gaze_control.tools.bench.loop import LoopSetup, loop_setup, run_loop
from gaze_control.tools.bench.settings import JOINT, default_plants, load_average, suite_params
from gaze_control.tools.bench.sweep import saccade_plan
from gaze_control.tools.experiments import DWELL, SaccadeReport
from gaze_control.tools.experiments.saccades import saccade_reports

# Issue 12, item 3: the most a torque step during a saccade, and a constant torque, may overshoot [deg].
MAX_STEP_OVERSHOOT_DEG = 0.1
MAX_CONSTANT_OVERSHOOT_DEG = 0.02
BENCH_STEP_MS = 120  # tools.bench.cases: the step at 120 ms of the -30 -> +30 saccade


@dataclass(frozen=True)
class TorqueScan:
    """One plant's -A -> +A saccade with a torque step at each of `delays_ms` after its target."""

    plant: str
    delays_ms: list[int]
    stepped: list[SaccadeReport]  # one per delay
    constant: SaccadeReport  # the torque on from the start

    @property
    def worst(self) -> tuple[int, SaccadeReport]:
        """The delay [ms] and saccade of the largest overshoot."""
        return max(zip(self.delays_ms, self.stepped, strict=True), key=lambda pair: pair[1].overshoot_deg)

    def beyond(self, limit: float = MAX_STEP_OVERSHOOT_DEG) -> list[int]:
        """The delays [ms] whose saccade overshot more than `limit` [deg]."""
        return [d for d, s in zip(self.delays_ms, self.stepped, strict=True) if s.overshoot_deg > limit]


def _script(amplitude: float, estimated: bool) -> tuple[TargetScript, float, float]:
    """The saccade script, when the experiment proper starts and when the -A -> +A target acts [s]."""
    script, start = saccade_plan((amplitude,), estimated)
    upward = next(s.time for s in script.steps if s.time >= start and s.targets.get(JOINT, None) is not None
                  and s.targets[JOINT].position == amplitude)
    return script, start, upward


def _saccade(setup: LoopSetup, script: TargetScript, upward: float, step: tuple[int, float] | None,
             estimated: bool) -> SaccadeReport:
    """The -A -> +A saccade of one run, the torque stepping at `step` (sample, N m)."""
    # Up to the return target: the saccade's window ends there.
    end = round((upward + DWELL) / setup.sample_time)
    targets = references(script, step_move, setup.sample_time)[:end]
    record = run_loop(setup, setup.controller, targets, estimated=estimated, torque_step=step)
    reports = saccade_reports(script, JOINT, record.samples(setup.sample_time), setup.axis, plant=setup.plant,
                              mode="hybrid (ROS-free)", after=upward - 1e-9, before=upward + 1e-9,
                              sample_time=setup.sample_time, delay_samples=setup.delay_samples)
    return reports[0]


def torque_scan(setup: LoopSetup, torque: float, delays_ms: Sequence[int], amplitude: float = math.radians(30.0),
                estimated: bool = False) -> TorqueScan:
    """The saccade with the step at each delay after its target, and with the torque constant."""
    script, _, upward = _script(amplitude, estimated)
    at = round(upward / setup.sample_time)
    stepped = [_saccade(setup, script, upward, (at + round(d * 1e-3 / setup.sample_time), torque), estimated)
               for d in delays_ms]
    constant = _saccade(setup, script, upward, (0, torque), estimated)
    return TorqueScan(setup.plant, list(delays_ms), stepped, constant)


def scan_row(scan: TorqueScan) -> str:
    """One Markdown row of a plant's scan."""
    delay, worst = scan.worst
    at_bench = dict(zip(scan.delays_ms, scan.stepped, strict=True)).get(BENCH_STEP_MS)
    bench = "" if at_bench is None else f"{at_bench.overshoot_deg:.4f}"
    beyond = scan.beyond()
    return (f"| {scan.plant} | {worst.overshoot_deg:.4f} at {delay} ms | {bench} | {len(beyond)} of "
            f"{len(scan.delays_ms)}{': ' + ', '.join(map(str, beyond)) if beyond else ''} | "
            f"{max(s.ratio for s in scan.stepped):.3f} | {scan.constant.overshoot_deg:.4f} | "
            f"{scan.constant.ratio:.3f} |")


HEADER = ("| plant | worst overshoot [deg] at step time | at 120 ms | step times beyond "
          f"{MAX_STEP_OVERSHOOT_DEG} deg [ms] | worst ratio | constant torque: overshoot [deg] | its ratio |\n"
          "|---|---|---|---|---|---|---|")


def main(argv: Sequence[str] | None = None) -> None:
    """Run the scan on each plant and print its row."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.torque_steps",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--torque", type=float, default=-1.0, help="the external torque [N m] (default -1)")
    parser.add_argument("--every", type=int, default=1, help="ms between step times (default 1)")
    parser.add_argument("--until", type=int, default=260, help="the last step time [ms after the target] (260)")
    parser.add_argument("--amplitude", type=float, default=30.0, help="A [deg] of the -A -> +A saccade (30)")
    parser.add_argument("--estimated", action="store_true",
                        help="run on the parameter estimator's model after the warm-up, as the suite does")
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="a plant's parameter file, read after config/suite.yaml (default: head_3c and head_5c)")
    options = parser.parse_args(argv)
    print(f"Load average at the start: {load_average()}.", flush=True)
    print(HEADER, flush=True)
    delays = list(range(0, options.until + 1, options.every))
    for plant in options.params or default_plants():
        setup = loop_setup([suite_params(), plant])
        scan = torque_scan(setup, options.torque, delays, math.radians(options.amplitude), options.estimated)
        print(scan_row(scan), flush=True)
    print(f"Load average at the end: {load_average()}.")


if __name__ == "__main__":
    main()
