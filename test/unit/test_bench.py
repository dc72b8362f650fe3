"""The benchmark's ROS-free parts: the ruckig baseline's reference, its closed loop, the timing function.

Smoke tests: they check that the pieces do what the benchmark says they do, never how fast.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from gaze_control.core.control.hybrid import Target
from gaze_control.io.target_script import saccade_script
from gaze_control.tools.bench.baseline import (
    HYBRID_LOOP,
    VARIANTS,
    Limits,
    baseline,
    reachable_limits,
    time_optimal_move,
)
from gaze_control.tools.bench.loop import LoopSetup, loop_setup, run_loop
from gaze_control.tools.bench.report import saccade_table
from gaze_control.tools.bench.settings import HOLD
from gaze_control.tools.bench.sweep import MAX_RATIO, fails, sweep_cell, sweep_table, with_encoder
from gaze_control.tools.bench.timing import median_after, timed_calls, timing, wake_penalty, wake_penalty_line
from gaze_control.tools.experiments import DWELL, SaccadeReport
from gaze_control.tools.experiments.plan import warm_up

from conftest import CONFIG

SAMPLE_TIME = 1e-3
AMPLITUDE = math.radians(10.0)


@pytest.fixture(scope="module")
def setup_3c() -> LoopSetup:
    return loop_setup([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"])


@pytest.mark.parametrize("start, goal", [(-AMPLITUDE, AMPLITUDE), (AMPLITUDE, -AMPLITUDE), (0.0, -3 * AMPLITUDE)])
def test_the_trajectory_keeps_its_limits_and_ends_at_rest_on_the_target(start: float, goal: float) -> None:
    limits = Limits(velocity=5.0, acceleration=150.0)  # the velocity limit binds on the long move
    move = time_optimal_move(start, goal, limits)
    targets = [move(k * SAMPLE_TIME) for k in range(1000)]
    positions = np.array([t.position for t in targets])
    rates = np.array([t.rate for t in targets])
    assert np.max(np.abs(rates)) <= limits.velocity * (1 + 1e-9)
    assert np.max(np.abs(np.diff(rates))) / SAMPLE_TIME <= limits.acceleration * (1 + 1e-6)
    assert np.all(np.diff(positions) * math.copysign(1.0, goal - start) >= 0.0)  # no overshoot of its own
    assert targets[-1].position == goal and targets[-1].rate == 0.0


def test_the_limits_are_within_what_full_current_gives(setup_3c: LoopSetup) -> None:
    axis = setup_3c.axis
    limits = reachable_limits(axis, -AMPLITUDE, AMPLITUDE)
    full_current = axis.plant.torque_constant * axis.max_current / axis.plant.inertia
    assert 0.5 * full_current < limits.acceleration < full_current
    assert 0.0 < limits.velocity < math.sqrt(full_current * 2 * AMPLITUDE)  # bang-bang over 2A without friction


def test_every_variant_of_the_baseline_loop_settles_its_saccades(setup_3c: LoopSetup) -> None:
    script = saccade_script("pan", [AMPLITUDE], start=HOLD, dwell=DWELL)
    rows, records = baseline(setup_3c, script)
    assert sorted({row.mode for row in rows}) == sorted(v.mode for v in VARIANTS)
    assert len(rows) == 2 * len(VARIANTS)  # -A -> +A and back, per variant
    assert all(row.settled for row in rows)
    assert all(len(record.commands) == round(script.duration / SAMPLE_TIME) for record in records.values())


def test_the_timing_function_returns_positive_times_and_the_results() -> None:
    durations, results = timed_calls(lambda x: 2 * x, [(k,) for k in range(100)])
    assert results == [2 * k for k in range(100)]
    assert all(d > 0.0 for d in durations)
    summary = timing("double", "all", durations)
    assert summary.calls == 100 and 0.0 < summary.mean <= summary.p99


def test_the_wake_penalty_times_the_kalman_step_both_ways_and_says_so(setup_3c: LoopSetup) -> None:
    _, records = baseline(setup_3c, saccade_script("pan", [AMPLITUDE], start=HOLD, dwell=DWELL))
    record = records[HYBRID_LOOP]
    calls = []
    assert median_after(lambda: calls.append(1), lambda: calls.append(0), 5) > 0.0
    assert calls == [0, 1] * 5  # each call right after its pause
    back, woken = wake_penalty(setup_3c, record, calls=50)
    assert 0.0 < back < 0.1 and 0.0 < woken < 0.1
    line = wake_penalty_line(setup_3c, record)
    assert "KalmanFilter.step back to back" in line and "right after a 0.6 ms sleep" in line


def test_baseline_rows_print_in_the_experiments_table_format() -> None:
    row = SaccadeReport("head_3c", "ruckig+inner", "pan", 1.0, 10.0, "+", 112.0, 84.4, 1.327, 0.363, 4, True, 83.0)
    table = saccade_table([row])
    assert table.splitlines()[2] == "| head_3c | ruckig+inner | 10 | + | 112 | 84.4 | 1.327 | 83 | 1.349 | 0.363 | 4 |"


def test_the_encoder_sweep_counts_what_fails_and_draws_the_noise_by_seed(setup_3c: LoopSetup) -> None:
    fine = sweep_cell(setup_3c, 17, 0.0, 1, (AMPLITUDE,))
    assert len(fine.saccades) == 2 and not fine.failing and fine.expected_fails == 0.0
    assert fine.worst_passing_ratio <= MAX_RATIO
    # 12 bits with 2e-4 rad: the noise differs by seed, so the seeds' saccades differ.
    coarse = sweep_cell(setup_3c, 12, 2e-4, 2, (AMPLITUDE,))
    assert len(coarse.saccades) == 4 and coarse.expected_fails > 0.0
    assert [s.settle_ms for s in coarse.saccades[:2]] != [s.settle_ms for s in coarse.saccades[2:]]
    assert [s for _, s in coarse.failing] == [s for s in coarse.saccades if fails(s)]
    assert sweep_table([fine, coarse]).count("| head_3c |") == 2
    # The encoder as the shared parameters give it: the driver, both estimators and the controller.
    new = with_encoder(setup_3c, 2**13, 2e-4)
    assert (new.axis.encoder_counts, new.controller.encoder_counts, new.kalman.encoder_counts) == (2**13,) * 3
    assert (new.axis.position_noise, new.controller.position_noise, new.estimator.position_noise) == (2e-4,) * 3


def test_the_estimated_sweep_runs_on_the_estimators_model_after_the_warm_up(setup_3c: LoopSetup) -> None:
    targets = [Target(0.0)] * 20 + [Target(AMPLITUDE)] * 80
    true, estimated = run_loop(setup_3c, setup_3c.controller, targets), run_loop(
        setup_3c, setup_3c.controller, targets, estimated=True)
    # From the suite's initial guesses (J 35 % high): the same state, another current.
    assert true.commands[20:] != estimated.commands[20:] and true.measured[:22] == estimated.measured[:22]
    cell = sweep_cell(setup_3c, 17, 0.0, 1, (AMPLITUDE,), estimated=True)
    assert len(cell.saccades) == 2 and all(s.time > warm_up().duration for s in cell.saccades)
    assert not cell.failing  # converged in the warm-up: 1.03x


def test_a_saccade_fails_beyond_the_ratio_the_overshoot_or_unsettled() -> None:
    good = SaccadeReport("p", "hybrid", "pan", 0.5, 10.0, "+", 100.0, 96.0, 100.0 / 96.0, 0.04, 1, True)
    assert not fails(good)
    assert fails(replace(good, ratio=1.051))
    assert fails(replace(good, overshoot_deg=0.051))
    assert fails(replace(good, settled=False))
