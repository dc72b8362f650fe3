"""The bang-bang bound of the true plant (5): the numbers of docs/paper-reading.md, an independent check.

Its speed is a benchmark line (gaze_control.tools.bench: "the bound, one call"), not a test.
"""

from __future__ import annotations

import math
import random

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.integrate._ivp import dop853_coefficients as scipy_table

import gaze_control.core.analysis.minimum_time as module
from gaze_control.core.analysis.minimum_time import (
    UnreachableTargetError,
    achievable_settle_time,
    band_entry_time,
    minimum_time,
    minimum_time_move,
)
from gaze_control.core.model import AxisModel, axis_torque
from gaze_sim.plant import AxisPlant, PlantParameters

TORQUE_CONSTANT = 0.51
MAX_CURRENT = 10.0
PLANTS = {
    "3c": AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.20, coulomb_friction=0.15, unbalance_torque=0.10),
    "5c": AxisModel(inertia=0.045, viscous_friction=0.07, spring=0.20, coulomb_friction=0.20, unbalance_torque=0.20),
}


@pytest.mark.parametrize(
    "plant, start_deg, target_deg, expected_ms",
    [
        ("3c", 0, 10, 59.7),
        ("3c", 0, 20, 84.5),
        ("3c", 0, 30, 103.4),
        ("3c", 0, 60, 146.2),
        ("3c", -10, 10, 84.4),
        ("3c", -20, 20, 119.1),
        ("3c", -30, 30, 145.6),
        ("5c", 0, 10, 78.8),
        ("5c", 0, 20, 111.5),
        ("5c", 0, 30, 136.6),
        ("5c", 0, 60, 193.4),
        ("5c", -10, 10, 111.3),
        ("5c", -20, 20, 157.2),
        ("5c", -30, 30, 192.3),
    ],
)
def test_matches_the_paper_notes(plant: str, start_deg: float, target_deg: float, expected_ms: float) -> None:
    start, target = math.radians(start_deg), math.radians(target_deg)
    duration = minimum_time(PLANTS[plant], TORQUE_CONSTANT, MAX_CURRENT, start, target)
    assert duration * 1e3 == pytest.approx(expected_ms, abs=0.1)


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("amplitude_deg", [10, 30])
def test_the_two_directions_differ_by_less_than_1_5_ms(plant: str, amplitude_deg: float) -> None:
    a = math.radians(amplitude_deg)
    up = minimum_time(PLANTS[plant], TORQUE_CONSTANT, MAX_CURRENT, -a, a)
    down = minimum_time(PLANTS[plant], TORQUE_CONSTANT, MAX_CURRENT, a, -a)
    assert 0.0 < abs(up - down) < 1.5e-3


def test_a_double_integrator_gives_the_closed_form() -> None:
    inertia, distance = 0.03, 0.4
    model = AxisModel(inertia, 0.0, 0.0, 0.0, 0.0)
    closed_form = 2.0 * math.sqrt(distance * inertia / (TORQUE_CONSTANT * MAX_CURRENT))
    duration = minimum_time(model, TORQUE_CONSTANT, MAX_CURRENT, 0.1, 0.1 + distance)
    assert duration == pytest.approx(closed_form, rel=1e-6)


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_the_bang_bang_move_stops_on_the_target_in_the_simulated_plant(plant: str) -> None:
    """Independent of the phase-plane solve: play the move into the plant integrator of gaze_sim."""
    model = PLANTS[plant]
    start, target = math.radians(20), math.radians(-15)
    move = minimum_time_move(model, TORQUE_CONSTANT, MAX_CURRENT, start, target)
    simulated = AxisPlant(PlantParameters(*model.as_tuple(), torque_constant=TORQUE_CONSTANT), position=start)
    step = 1e-5
    direction = math.copysign(1.0, target - start)
    simulated.step(direction * MAX_CURRENT, move.switch_time)
    assert simulated.velocity == pytest.approx(move.peak_velocity, rel=1e-4)
    elapsed = move.switch_time
    while simulated.velocity * direction > 0.0:
        simulated.step(-direction * MAX_CURRENT, step)
        elapsed += step
    assert elapsed == pytest.approx(move.duration, abs=2 * step)
    assert simulated.position == pytest.approx(target, abs=1e-5)


def test_an_external_torque_helping_the_move_shortens_it() -> None:
    model = PLANTS["3c"]
    plain = minimum_time(model, TORQUE_CONSTANT, MAX_CURRENT, 0.0, 0.3)
    helped = minimum_time(model, TORQUE_CONSTANT, MAX_CURRENT, 0.0, 0.3, external_torque=-0.5)
    assert helped < plain


def test_no_move_takes_no_time() -> None:
    assert minimum_time(PLANTS["3c"], TORQUE_CONSTANT, MAX_CURRENT, 0.2, 0.2) == 0.0


def test_a_motor_too_weak_to_break_away_is_refused() -> None:
    heavy_unbalance = AxisModel(0.026, 0.05, 0.2, 0.15, unbalance_torque=6.0)
    with pytest.raises(UnreachableTargetError, match="break the axis away"):
        minimum_time(heavy_unbalance, TORQUE_CONSTANT, MAX_CURRENT, 0.0, 0.2)


def test_a_spring_the_motor_cannot_stretch_that_far_is_refused() -> None:
    stiff = AxisModel(0.026, 0.05, spring=20.0, coulomb_friction=0.15, unbalance_torque=0.0)
    with pytest.raises(UnreachableTargetError, match="cannot move the axis"):
        minimum_time(stiff, TORQUE_CONSTANT, MAX_CURRENT, 0.0, 0.6)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"torque_constant": 0.0}, "torque_constant must be finite and > 0"),
        ({"max_current": math.nan}, "max_current must be finite and > 0"),
        ({"target": math.inf}, "target must be finite"),
    ],
)
def test_bad_inputs_are_refused_by_name(kwargs: dict[str, float], message: str) -> None:
    args = {"torque_constant": TORQUE_CONSTANT, "max_current": MAX_CURRENT, "start": 0.0, "target": 0.1} | kwargs
    with pytest.raises(ValueError, match=message):
        minimum_time(PLANTS["3c"], **args)


def test_band_entry_of_a_double_integrator_is_the_braking_time_over_the_band_before_the_end() -> None:
    inertia, torque_constant, max_current, band = 0.02, 0.5, 4.0, math.radians(0.05)
    acceleration = torque_constant * max_current / inertia
    double_integrator = AxisModel(inertia, 0.0, 0.0, 0.0, 0.0)
    entry = band_entry_time(double_integrator, torque_constant, max_current, 0.0, 0.3, band)
    duration = 2.0 * math.sqrt(0.3 / acceleration)
    assert entry == pytest.approx(duration - math.sqrt(2.0 * band / acceleration), abs=1e-7)
    # A step within the band is settled at once; one within twice the band enters it while accelerating.
    assert band_entry_time(double_integrator, torque_constant, max_current, 0.0, 0.5 * band, band) == 0.0
    assert band_entry_time(double_integrator, torque_constant, max_current, 0.0, 1.5 * band, band) == pytest.approx(
        math.sqrt(2.0 * 0.5 * band / acceleration), abs=1e-7)


@pytest.mark.parametrize("amplitude_deg", [10.0, 20.0, 30.0])
def test_the_achievable_settle_time_is_band_entry_on_the_grid_after_the_delay(amplitude_deg: float) -> None:
    model, band, sample_time = AxisModel(0.026, 0.05, 0.2, 0.15, 0.1), math.radians(0.05), 1e-3
    start, goal = -math.radians(amplitude_deg), math.radians(amplitude_deg)
    entry = band_entry_time(model, 0.51, 10.0, start, goal, band)
    achievable = achievable_settle_time(model, 0.51, 10.0, start, goal, sample_time=sample_time, delay_samples=1,
                                        band=band)
    assert entry < achievable - sample_time <= entry + sample_time
    # What the issue calls the honest bound: a few per cent below the rest-to-rest one.
    assert 0.97 < achievable / minimum_time(model, 0.51, 10.0, start, goal) < 1.0


def _random_move(rng: random.Random) -> tuple[AxisModel, float, float, float, float, float]:
    """A plant of any plausible size (weak motors and strong springs too) and a step within +-1.5 rad."""
    model = AxisModel(10 ** rng.uniform(-3.0, -0.5), rng.uniform(0.0, 0.5), rng.uniform(0.0, 2.0),
                      rng.uniform(0.0, 0.5), rng.uniform(-1.0, 1.0))
    external_torque = rng.choice([0.0, rng.uniform(-2.0, 2.0)])
    return (model, rng.uniform(0.1, 1.0), rng.uniform(1.0, 15.0), rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5),
            external_torque)


def _played(model: AxisModel, torque_constant: float, max_current: float, start: float, switch_time: float,
            direction: float, external_torque: float) -> tuple[float, float]:
    """Where and when the move switched at `switch_time` stops, integrated forwards (independent of the solver)."""

    def dynamics(sign: float) -> object:
        def f(_t: float, y: np.ndarray) -> list[float]:
            torque = axis_torque(model, torque_constant, sign * max_current, y[0], y[1], direction, external_torque)
            return [y[1], torque / model.inertia]
        return f

    def stops(_t: float, y: np.ndarray) -> float:
        return float(y[1] * direction)

    stops.terminal = True  # type: ignore[attr-defined]
    run_up = solve_ivp(dynamics(direction), (0.0, switch_time), [start, 0.0], method="DOP853", rtol=1e-12,
                       atol=1e-14)
    braking = solve_ivp(dynamics(-direction), (0.0, 60.0), run_up.y[:, -1], method="DOP853", rtol=1e-12,
                        atol=1e-14, events=stops)
    return float(braking.y_events[0][0][0]), switch_time + float(braking.t_events[0][0])


def test_random_moves_stop_on_their_target_or_are_refused() -> None:
    """The crossing of the two arcs is the switch: played forwards, the move stops on the target at its duration.

    Where no one-switch move exists (full counter-current cannot stop or hold the axis on the way) it is
    refused; the shooting solver this replaced returned a wrong number there (a duration of 0, or a
    switch at 1e-9 s). Against that solver (bisection to 1e-9 s) the durations agreed to 5e-10 s.
    """
    rng, refused = random.Random(9), 0
    for _ in range(80):
        model, torque_constant, max_current, start, target, external_torque = _random_move(rng)
        try:
            move = minimum_time_move(model, torque_constant, max_current, start, target,
                                     external_torque=external_torque)
        except UnreachableTargetError:
            refused += 1
            continue
        direction = math.copysign(1.0, target - start)
        stop, duration = _played(model, torque_constant, max_current, start, move.switch_time, direction,
                                 external_torque)
        assert duration == pytest.approx(move.duration, abs=1e-9)
        assert stop == pytest.approx(target, abs=1e-8 * max(1.0, abs(move.peak_velocity)))
        assert move.peak_velocity * direction > 0.0
    assert 0 < refused < 40


def test_a_counter_current_too_weak_to_stop_on_the_target_is_refused() -> None:
    """An external torque pushing on past the target beyond k_m I_max: no stop there."""
    with pytest.raises(UnreachableTargetError, match="cannot stop the axis on"):
        minimum_time(PLANTS["3c"], TORQUE_CONSTANT, MAX_CURRENT, 0.0, 0.3, external_torque=-6.0)


def test_a_counter_current_too_weak_to_hold_the_axis_on_the_way_is_refused() -> None:
    """Spring and unbalance pull towards the target harder than full counter-current holds, short of it.

    Run back from the target, the braking arc comes to rest at -0.865 rad, short of the start: braking
    there needs the axis moving already, and every one-switch move overshoots.
    """
    pulled = AxisModel(0.03, 0.02, spring=1.0, coulomb_friction=0.3, unbalance_torque=-0.36)
    with pytest.raises(UnreachableTargetError, match="cannot hold the axis on the way from -1.3 rad"):
        minimum_time(pulled, 0.76, 1.0, -1.3, -0.77)


def test_the_dop853_table_is_scipys() -> None:
    """The coefficients written out in the module are those of scipy's DOP853, every digit."""
    stages = scipy_table.N_STAGES
    rows = [[0.0] * s for s in range(1, stages)]
    for row, nonzero in zip(rows, module._STAGE_ROWS, strict=True):
        for j, a in nonzero:
            row[j] = a
    assert rows == [scipy_table.A[s, :s].tolist() for s in range(1, stages)]
    for nonzero, column in ((module._WEIGHTS, scipy_table.B), (module._ERROR_3, scipy_table.E3),
                            (module._ERROR_5, scipy_table.E5)):
        full = [0.0] * len(column)
        for j, value in nonzero:
            full[j] = value
        assert full == column.tolist()
