"""The encoder sweep of issue 12, item 1, without ROS: every resolution and noise level, several seeds.

    taskset -c 0 nice -n 19 python -m gaze_control.tools.bench.sweep [--bits 12-20] [--noise 0,1e-4,2e-4]
        [--seeds 8] [--params FILE ...] [--estimated] [--true-state]

The hybrid in the benchmark's ROS-free loop (SimulatedAxis -> KalmanFilter -> HybridController, the
true model, step targets, tools.bench.loop) on saccades between -A and +A for A = 10, 20 and 30 deg,
with the encoder changed in the driver, the filter and the controller alike, as the shared encoder
parameters change it in the suite. The driver's position noise differs by seed. A saccade fails beyond
1.05x the rest-to-rest bound, beyond 0.05 deg of overshoot, or unsettled (issue 12, item 1). Beside
each cell's fails, the yardstick: the fails an ideal hold would have, the sum over its saccades of the
chance that an axis held from the achievable settle time at the best point reads outside the band
once (SaccadeReport.hold_risk). A benchmark, not a test: it never fails on a number. About 2 s per
run of 9 saccades (12-20 bits, 3 noise levels, 8 seeds, 2 plants: 432 runs, 15 min on one core).
By default the loop runs on the true model, the suite on its estimate: a change that gains here must
be checked in the suite too (the bench's cases, driver seeds by the gaze_sim `seed` parameter).
Measured: process noise scaled down with the encoder's counts cut the fails here at 12-16 bits from
90 to 53 of 1440, and raised them in the suite at 12-13 bits, 2e-4 rad, from 16 to 29 of 48 (3c,
seeds 0-3). `--estimated` runs the loop as the suite does instead: the parameter estimator in it,
from the suite's initial guesses, paired with the samples as the nodes pair them, after the
experiments' warm-up (tools.experiments.plan.after_warm_up; 2.9 s more per run, about 3 s a run).
That is the one to judge an estimator change by. `--true-state` gives the controller the axis'
true position and velocity instead of the filter's (tau_d still the filter's): the control law
judged apart from the estimate. Seed 0 on 3c gave the suite's settle times and
overshoots to the ms (12 bits with 2e-4 rad, 13 and 17 bits without noise: 18 saccades); on 5c,
12 bits, -30 deg it settled 1 ms sooner (200 against 201 ms): compare counts of fails.
Measured (main's behaviour, --estimated --seeds 4, both plants, load 4-9): 74 of 1,296 saccades
fail, against 3.7 for the ideal hold; 12 bits 32 (with 2e-4 rad 22 of 48, 1e-4 rad 10), 13 bits 19
(2e-4 rad: 12); 14-20 bits 23, all with 2e-4 rad and all but one 1.05-1.06x within 0.05 deg.
With the Kalman filter on floats (same estimates to 1e-13): 78; the 4 more are one noise-free
saccade (5c, 13 bits, -30 deg, the same in every seed) that settles 1 ms later, 1.047 -> 1.052x.
What the 12-13 bit fails are made of, measured here at 12-14 bits with 2e-4 rad, --estimated,
4 seeds, both plants (40 of 144 fail, 22 at 12 bits, 12 at 13): given the true position and
velocity instead of the filter's (tau_d still the filter's), 13 fail, none beyond 1.06x (all 30 deg
or 20 deg at the 5 % margin); the true velocity alone 28; the true position alone 46; the true
model instead of the estimated one 29. So the 2-4x fails are the state estimate at the end of the
braking, position and velocity together. A trace (3c, 12 bits, seed 0, +10 deg, true model): the
estimate, 0.01-0.12 q off (q: a count) 2-5 counts out, runs 0.1-0.14 q ahead once the reading flips into the
last count; the line law, deadbeat near its origin, answers that with -5 A and then +10 A and puts
an axis that was stopping 0.04 q from the middle 0.23 q off it. Tried against those 40 (none
beyond the spread of 4 seeds; 12 seeds where marked, against 124 of 432 unchanged): terminal hold within
0.35 / 0.25 / 0.15 q instead of 0.5 q 28 / 33 / 37 (12 seeds: 116 / 114 of 432); the hold kept
at any speed once entered 33 (12 seeds: 126); the hold's current clipped within the stiction 46;
handover speed 0.2 / 0.5 rad/s 40 / 51; the inner law's lambda 0.2 / 0.08 instead of 0.12 32 / 37
(12 seeds: 0.2 118, 0.3 141); the quantisation part of the measurement noise scaled by the samples per count
at the estimated speed (capped 5 / 20 / 100) 38 / 48 / 48; dead reckoning on the model from
3 / 6 counts out 49 / 56 (true model: 30 against 29); the line law's acceleration within half a
count capped at 30 / 100 rad/s^2 80 / 45; and never reversing the motion there 36 (12 seeds 123;
true model 31).
With --true-state (the same 144, load 2-7) main failed 13, all 1.05-1.06x at 30 deg (and one 20):
time, not the landing (the axis rested within 0.01 q of the middle). The braking reserve costs it
(braking_safety_factor 0.82: ideally sqrt((1 + eta) / (2 eta)) = 1.053x). Braking the last
terminal_braking_distance at terminal_braking_safety_factor (the outer line moved out to meet it)
gave, true state / filter's state, 0.95 over 0.3 or 0.6 deg 1 / 33, 0 / 35; 0.95, 0.1 deg 3; 0.9,
0.1 deg 7 / 39; 0.999, 0.03 deg 6 / 29; 0.999, 0.05 deg 5 / 29; 0.98, 0.03 deg 7 / 32; kept 0.95,
0.04 deg: 5 / 34. The move outwards, (eta_t / eta - 1) d, is what a 1 N m step during the braking
overshoots by more (ROS-free, 17 bits, the step at every ms of the -30 -> +30 braking, worst: 3c
0.114 deg before, 0.138 at 0.95 / 0.3 deg, 0.190 at 0.6 deg, 0.116 kept; 5c 0.064, 0.072 kept), and
0.999 overshot a 13-bit 30 deg saccade into the next count (test_hybrid). Measured with it kept
(--estimated --seeds 4, both plants, load 3): 49 of 1,296 fail (78 before), 12 bits 25 (32), 13
bits 13 (23), 14-20 bits 11 (23), none without noise (4). Then, reverted: the saccade law closing
on its line over 2 samples instead of 1 within 2 counts of a target at rest (not deadbeat near the
line's origin): 26 of the 144 (34), but 12 seeds 114 -> 114 of 432 (seeds 100-111: 133 -> 110),
the whole sweep 49 -> 49, and 3c at 12 bits without noise overshot +10 deg by a count in every
seed (4 fails there, 0 before); over 3 samples 30 of 144, within 1 / 4 counts 37 / 32; with the
inner line's alpha also outside terminal_braking_distance 12 seeds 97 (seeds 100-111: 128).
Also tried, filter's state: the hold's velocity dead-reckoned on the model
from its entry 39 (34); handover speed 0.02 / 0.03 rad/s 41 / 38. What is left at 12-13 bits is the
landing: the filter's state brings the axis to rest with sd 0.20 q (12 bits) / 0.15 q (13) about
the aim, against 0.13 / 0.03 q given the true state (at 12 bits 0.5 q of that is 20 deg's aim on a
count boundary, harmless), where 0.13 q of noise needs it within about 0.05 q of the middle; the
filter's est - true at the handover to pursuit has sd 0.16 / 0.21 q.
On the estimate (ctrl8, the 144 above on the old law, 40 there): the reading's count taken as an
interval, the moment-matched update of a Gaussian truncated to the count, 44-45; its mean with the
old gain 50, its mean with the old covariance 41, it only on reading changes 40, a q^2/12 floor on
the prediction's spread 45; torque noise 0.05 / 0.01 / 0.005 with it 44 / 40 / 42 (0.005 on the
old filter 42); disturbance noise 1 / 20 40 / 42; a zero-velocity update while the model says the
axis sticks 43. Gated to encoders with at most 0.05 counts of noise it had cut, on the old law,
12-16 bits with 0 / 5e-6 / 5e-5 rad from 33 to 17 of 720 and the whole sweep from 82 to 70; with
the terminal braking it failed more (the whole sweep 57 against 49, the 8 more noise-free 12-bit
saccades at 2.8-3.0x; 12-16 bits with 0 / 5e-6 / 5e-5 rad 16 against 12 of 720): not kept. The
true state plus slowly varying errors (AR(1), 10 samples) on the old law: position 0.03 / 0.1 /
0.2 q 11 / 15 / 33, velocity 0.005 / 0.01 / 0.02 q a sample 14 / 27 / 50 (13 without): the
filter's 0.02 q a sample of velocity error at the landing is what costs the most, and a 1-2 %
inertia error at full braking alone gives that much.
The rest refinement (ctrl10, core.control.rest_refinement, kept): with the driver's position noise
at least 0.25 q the terminal hold, once the axis rests, takes its velocity as 0 (the filter's is
the readings' dither, which the law answered with currents past the stiction: the hold hunted
across a 13-bit boundary aim by up to a count), averages the filter's position, and when the mean
reading rules the aim out sends a one-sample pulse sized on the model's Coulomb friction. Measured
(--estimated --seeds 4, both plants, load 2-4): 49 -> 46 of 1,296 (12 bits 25 -> 25, 13 bits 13 ->
7, 14-20 bits 11 -> 14), quick judge 34 -> 28 of 144; variants, same sweep: verdicts on 20-sample
windows, 2.5 standard errors, whole moves 44 (quick 26); every 5 samples, 3, whole moves 43 (26);
0.7 of the offset (kept: whole moves swung across the aim in the unit test) 46 (28). The kept one
settling 4 samples, verdicts every 3: quick 26. In the suite (3c, 13 bits, 2e-4 rad, gaze_sim
seeds 0-3, lockstep) 7 -> 5 of 24, each saccade as here to the ms; the bench's cases without
encoder noise are unchanged to the digit (the refinement is off without it). The 14-20 bit changes
are the 1.05-1.06x band entries of other seeds: a change in the hold moves every later saccade of
a run (RLS, filter, noise draws), and those sit on the 1 ms margin. Enabled at 12 bits (0.13 q,
the staircase ripples 0.23 q) it failed more (quick judge 12 bits 19 -> 22): the hold's velocity
taken as 0 let an axis still creeping within its count (the held tau_d off by nearly tau_c) run
on, and one-count spans say nothing until a reading falls outside, which already fails. What fails
at 13 bits now is the landing (the line law's reversal after an overshoot of 0.5 q reads outside
on the near side: 1.13-1.16x) and far-side readings before the first verdict; at 12 bits the
estimate at the landing, as above.
The terminal line's noise reach (ctrl13, control.hybrid, kept): with noise sigma the terminal
braking reaches 5 sigma beyond terminal_braking_distance (2e-4 rad: 0.04 -> 0.097 deg), since a
reading shows the axis outside the band until it is a few sigma inside it; the 14-20 bit fails
were that, one noisy reading 1-2 ms before the band entry (3c seed 1 30+ at 17 bits: the axis
0.036 deg inside the band, read 0.057 deg out). 8 seeds, both plants, 14-20 bits: 2e-4 rad 51 ->
37 of 672 (reach 3 / 7 sigma: 37 / 35; the terminal distance itself 0.1 / 0.15 deg whatever the
noise 36 / 39), 1e-4 rad 8 -> 1; 12-13 bits as before within the seeds' spread (2e-4 rad 57 -> 56
of 192). --estimated --seeds 4, both plants (load 2.5-4.4): 46 -> 36 of 1,296 (12 bits 25 -> 27,
13 bits 7 -> 4, 14-20 bits 14 -> 5, noise-free 0 -> 0, bit-for-bit as before), quick judge 28 ->
25 of 144. The 12-bit fails, classified (2e-4 rad, seeds 0-3, 19 of 48 before): all are an axis
at rest too far from the middle of a one-count span (10 and 30 deg; first rest 0.17-0.37 q off,
one 0.115 q), where at 0.13 q of noise 0.1 q off already reads outside within the dwell 4 times
in 10: the landing must be within about 0.07 q, and the filter's position error on the final
approach has sd 0.21 q (0.15 q faster than 0.3 rad/s; lag-10 autocorrelation 0.4; true model and
a tenth of the process noise 0.15 q); given the true state the quick judge fails 6 of 144. A
count's flips, not its mean, place a slow axis: what is left wants a quantisation-aware update
in the filter at the landing (the reading's likelihood as rest_refinement.reading_moments has it).
Tried (ctrl14, not kept): a fit over the last 24 readings of a slow axis (at most 3 q a sample) of
a position and a velocity offset of the model's predicted path, with that exact likelihood, a
Gaussian prior and four Newton steps, on encoders under 0.3 q of noise: quick judge 25 -> 31 of
144 (--true-state 3), the position sd in the loop 0.18 -> 0.27 q, about 90 us a sample. The model's
path through the stop is stick-slip (Coulomb friction while the filter's friction sign is still 0,
one-sample +-10 A pulses, sticking) and departs from the true one by 0.21 q (median) over the
window with the true model too; given the true path's shape the fit reached 0.13 q over 24 samples
(the filter 0.145) and 0.10 over 48. A third (acceleration) offset, windows of 8-16, tau_d held or
zeroed, friction by the free velocity's sign: 0.18-0.36 q. So the readings of the last few dozen
samples cannot place the axis within 0.05-0.07 q without a stick-slip path model.
How much any estimator could (ctrl16, tools.bench.landing_bound, core.analysis.landing_bound): the
Cramer-Rao bound on the rest position from the readings of the true-state landing's last 40 / 80
samples, the path known but for a position and velocity offset, is 0.10 / 0.065 q at 12 bits with
2e-4 rad (0.19-0.21 / 0.11 q with an acceleration offset too), and a landing spread that much fails
16-19 % of the saccades: item 1 is out of reach there for any estimator on this approach (1e-4 rad:
0 %, the filter is what fails). The filter on the final approach (12 bits, 2e-4 rad, seeds 0-3, both
plants, 10 and 30 deg): position error sd 0.12-0.16 q and velocity error sd 0.018 q a sample from 6
counts out to rest, the axis resting 0.18 q rms from the middle (true state: 0.014 q); the 13-14
bit fails are braking errors of the same filter (14 bits, 3c seed 1, +30: the filter 0.56 q behind
at 1 q out, the axis 1.24 q past the aim, a far reading 16 ms later). Tried (ctrl16, not kept; 12
bits, 2e-4 rad, seeds 0-3, both plants: 19 of 48 fail, 0.18 q rms at rest on 10 and 30 deg): a
reading one count from the last taken as the boundary between them plus half the predicted move
(variance move^2 / 12 + sigma^2) when the move is under a count 26 (0.24 q), and a flip against the
motion as the boundary 28 (0.25 q): a flip the noise delays (2 sigma past the boundary, the old
count read) is then taken as the axis at it, 0.5 q off; the truncated-Gaussian update (the reading
as its count's interval, convolved with the noise; moment-matched ADF on every reading) on the
present law 19 (0.18 q), quick judge 26 of 144 (25); the saccade law's current low-passed while
unsaturated (half the step to the law's current each sample) 26 (0.22 q).
What keeps the filter from the bound is the model error its process noise must cover (ctrl16, same
cells, 8 seeds: 44 of 96 fail, 0.19 q rms at rest on 10 and 30 deg): on the true model 36 (0.19 q);
on the true model with torque_noise / disturbance_noise 0.005 / 1 instead of 0.02 / 5 20 (0.11 q),
0.002 / 0.2 17 (0.09 q), near the bound; on the estimator's model that Q fails more, 0.005 / 1 49
(0.21 q), 0.002 / 0.2 62 (0.37 q). The estimates compensate each other (J_hat 1-2 % high at 12
bits, tau_c_hat swinging 0-0.38 N m for 0.15 / 0.20): at 0.005 / 1 the true model with the
estimated J 27 (0.15 q), with the estimated tau_c 43 (0.25 q), the estimated model with the true J
67 (0.30 q), with the true tau_c 60 (0.33 q). The Q a quarter (torque) and a fifth (disturbance)
only below 3 / 1.5 rad/s (the final approach), the estimator's model: 53 / 54 (0.23 / 0.21 q).
So a landing near the bound wants a model good to about J's estimate error at the final
approach's currents (a torque-gain error state in the filter, or an RLS that places tau_c at 12
bits), then a process noise a quarter of today's.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from gaze_control.io.target_script import TargetScript, saccade_script
from gaze_control.tools.bench.baseline import references, step_move
from gaze_control.tools.bench.loop import LoopSetup, loop_setup, run_loop
from gaze_control.tools.bench.settings import AMPLITUDES, HOLD, JOINT, default_plants, load_average, suite_params
from gaze_control.tools.experiments import DWELL, SaccadeReport
from gaze_control.tools.experiments.plan import after_warm_up
from gaze_control.tools.experiments.saccades import saccade_reports

# Issue 12, item 1: the most a saccade may take over the bound, and overshoot [deg].
MAX_RATIO = 1.05
MAX_OVERSHOOT_DEG = 0.05


@dataclass(frozen=True)
class SweepCell:
    """One plant, encoder and noise level over every seed."""

    plant: str
    bits: int
    noise: float  # [rad]
    saccades: list[SaccadeReport]
    failing: list[tuple[int, SaccadeReport]]  # (seed, saccade)

    @property
    def expected_fails(self) -> float:
        """The ideal hold's fails: the sum of the saccades' hold_risk."""
        return sum(s.hold_risk for s in self.saccades)

    @property
    def worst_passing_ratio(self) -> float:
        """The largest ratio of a saccade that passed (the margin left on MAX_RATIO); NaN if none did."""
        failed = {id(s) for _, s in self.failing}
        return max((s.ratio for s in self.saccades if id(s) not in failed), default=math.nan)


def fails(saccade: SaccadeReport) -> bool:
    """Beyond item 1's limits: ratio, overshoot, or not settled."""
    return saccade.ratio > MAX_RATIO or saccade.overshoot_deg > MAX_OVERSHOOT_DEG or not saccade.settled


def with_encoder(setup: LoopSetup, counts: int, noise: float) -> LoopSetup:
    """The setup with the driver's encoder changed, and the estimators and controller told (the shared parameters)."""
    return replace(setup, axis=setup.axis.with_changes(encoder_counts=counts, position_noise=noise),
                   kalman=replace(setup.kalman, encoder_counts=counts, position_noise=noise),
                   estimator=replace(setup.estimator, encoder_counts=counts, position_noise=noise),
                   controller=replace(setup.controller, encoder_counts=counts, position_noise=noise))


def saccade_plan(amplitudes: Sequence[float], estimated: bool) -> tuple[TargetScript, float]:
    """The saccades between -A and +A of each amplitude, and when they start [s]: after the warm-up if `estimated`."""
    if estimated:
        return after_warm_up(saccade_script(JOINT, amplitudes, start=0.0, dwell=DWELL))
    return saccade_script(JOINT, amplitudes, start=HOLD, dwell=DWELL), 0.0


def sweep_cell(setup: LoopSetup, bits: int, noise: float, seeds: int,
               amplitudes: Sequence[float] = AMPLITUDES, estimated: bool = False,
               true_state: bool = False) -> SweepCell:
    """The saccades of every seed on one plant with a `bits`-bit encoder and `noise` [rad].

    `estimated`: on the parameter estimator's model after the experiments' warm-up (module docstring).
    `true_state`: the controller gets the true position and velocity (tools.bench.loop.run_loop).
    """
    script, start = saccade_plan(amplitudes, estimated)
    cell_setup = with_encoder(setup, 2**bits, noise)
    targets = references(script, step_move, setup.sample_time)
    saccades: list[SaccadeReport] = []
    failing: list[tuple[int, SaccadeReport]] = []
    for seed in range(seeds):
        record = run_loop(cell_setup, cell_setup.controller, targets, seed=seed, estimated=estimated,
                          true_state=true_state)
        reports = saccade_reports(script, JOINT, record.samples(setup.sample_time), cell_setup.axis,
                                  plant=setup.plant, mode="hybrid (ROS-free)", after=start,
                                  sample_time=setup.sample_time, delay_samples=setup.delay_samples)
        saccades += reports
        failing += [(seed, s) for s in reports if fails(s)]
    return SweepCell(setup.plant, bits, noise, saccades, failing)


def cell_row(cell: SweepCell) -> str:
    """One Markdown row: fails against the yardstick, the worst passing ratio, the failing saccades."""
    overshoot = max(s.overshoot_deg for s in cell.saccades)
    which = ", ".join(f"seed {seed} {s.amplitude_deg:g}{s.direction} {s.ratio:.2f}x {s.overshoot_deg:.3f} deg"
                      for seed, s in cell.failing)
    return (f"| {cell.plant} | {cell.bits} | {cell.noise:g} | {len(cell.failing)} / {len(cell.saccades)} | "
            f"{cell.expected_fails:.1f} | {cell.worst_passing_ratio:.4f} | {overshoot:.3f} | {which} |")


def sweep_table(cells: Sequence[SweepCell]) -> str:
    """The table of every cell and the totals."""
    lines = [
        "| plant | bits | noise [rad] | failing saccades | ideal hold's fails | worst passing ratio | "
        "max overshoot [deg] | failing (seed, A dir, ratio, overshoot) |",
        "|---|---|---|---|---|---|---|---|",
        *(cell_row(cell) for cell in cells),
    ]
    total = sum(len(c.failing) for c in cells)
    saccades = sum(len(c.saccades) for c in cells)
    expected = sum(c.expected_fails for c in cells)
    worst = max((c.worst_passing_ratio for c in cells if not math.isnan(c.worst_passing_ratio)), default=math.nan)
    lines.append(f"\nFailing: {total} of {saccades} saccades (the ideal hold: {expected:.1f}); "
                 f"worst passing ratio {worst:.4f}.")
    return "\n".join(lines)


def bit_range(text: str) -> list[int]:
    """Encoder bits from a command line's LOW-HIGH (or one number), both ends included."""
    low, _, high = text.partition("-")
    return list(range(int(low), int(high or low) + 1))


def main(argv: Sequence[str] | None = None) -> None:
    """Run the sweep and print its table."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.sweep",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--bits", type=bit_range, default=bit_range("12-20"),
                        help="encoder bits, LOW-HIGH (default 12-20)")
    parser.add_argument("--noise", type=lambda t: [float(v) for v in t.split(",")], default=[0.0, 1e-4, 2e-4],
                        help="position noise levels [rad], comma-separated (default 0,1e-4,2e-4)")
    parser.add_argument("--seeds", type=int, default=8, help="driver noise seeds per cell (default 8)")
    parser.add_argument("--estimated", action="store_true",
                        help="run on the parameter estimator's model after the warm-up, as the suite does")
    parser.add_argument("--true-state", action="store_true",
                        help="give the controller the axis' true position and velocity instead of the filter's "
                        "(tau_d still the filter's): the control law judged apart from the estimate")
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="a plant's parameter file, read after config/suite.yaml (default: head_3c and head_5c)")
    options = parser.parse_args(argv)
    print(f"Load average at the start: {load_average()}.", flush=True)
    print("Model: " + ("the parameter estimator's, after the warm-up (--estimated)." if options.estimated
                       else "the true plant's."), flush=True)
    print("State: " + ("the true position and velocity, the filter's tau_d (--true-state)." if options.true_state
                       else "the Kalman filter's."), flush=True)
    cells = []
    for plant in options.params or default_plants():
        setup = loop_setup([suite_params(), plant])
        for bits in options.bits:
            for noise in options.noise:
                cells.append(sweep_cell(setup, bits, noise, options.seeds, estimated=options.estimated,
                                            true_state=options.true_state))
                print(cell_row(cells[-1]), flush=True)
    print()
    print(sweep_table(cells))
    print(f"Load average at the end: {load_average()}.")


if __name__ == "__main__":
    main()
