"""Sliding-mode control (22), (38), (39): the switching gain, the line, and reaching it."""

from __future__ import annotations

import math

import pytest

from gaze_control.core.control.sliding_mode import (
    SwitchingGain,
    braking_switching_gain,
    line_reaching_acceleration,
    sliding_mode_current,
    sliding_variable,
    switching_gain,
    terminal_line_reaching_acceleration,
)
from gaze_control.core.model import AxisModel

MODEL = AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.20, coulomb_friction=0.15, unbalance_torque=0.10)
MAX_TORQUE = 0.51 * 10.0


def gain(position: float, target: float, model: AxisModel = MODEL, safety_factor: float = 0.9) -> SwitchingGain:
    return switching_gain(
        model, MAX_TORQUE, position=position, target=target, safety_factor=safety_factor, min_fraction=0.05
    )


def test_switching_gain_is_eq_39_with_its_safety_factor() -> None:
    alpha = gain(position=0.3, target=-0.2)
    expected = 0.9 * 2.0 / 0.026 * (MAX_TORQUE - 0.20 * 0.3 * 1.0 - 0.10)
    assert alpha.value == pytest.approx(expected) and not alpha.clamped


def test_the_spring_raises_alpha_where_it_helps_braking() -> None:
    """Moving up towards a target above phi > 0, the spring pulls back: it helps to brake (29)."""
    braking_helped = gain(position=0.3, target=0.4).value
    braking_hindered = gain(position=0.3, target=0.2).value
    assert braking_helped > braking_hindered


@pytest.mark.parametrize("unbalance", [6.0, math.nan])
def test_alpha_is_floored_and_reported_when_39_is_not_positive(unbalance: float) -> None:
    alpha = gain(position=0.0, target=0.1, model=AxisModel(0.026, 0.05, 0.2, 0.15, unbalance))
    assert alpha.clamped and alpha.value == pytest.approx(0.05 * 2 * MAX_TORQUE / 0.026)


def test_the_braking_gain_counts_friction_as_help_and_the_rest_at_its_value() -> None:
    position, target, speed = 0.3, -0.2, 4.0
    braking = braking_switching_gain(
        MODEL, MAX_TORQUE, position=position, target=target, speed=speed, safety_factor=0.9, min_fraction=0.05
    )
    helping = 0.15 + 0.05 * speed
    hindering = 0.20 * position + 0.10 * math.cos(position)
    assert braking.value == pytest.approx(0.9 * 2.0 / 0.026 * (MAX_TORQUE + helping - hindering))
    assert braking.value > gain(position=position, target=target).value


def test_the_braking_gain_is_floored_too() -> None:
    braking = braking_switching_gain(
        AxisModel(0.026, 0.05, 0.2, 0.15, 8.0), MAX_TORQUE, position=0.0, target=-0.1, speed=0.0,
        safety_factor=0.9, min_fraction=0.05,
    )
    assert braking.clamped and braking.value > 0.0


def test_sliding_variable_is_zero_on_the_braking_parabola() -> None:
    alpha, velocity = 300.0, 2.0
    assert sliding_variable(alpha, -velocity**2 / alpha, velocity) == pytest.approx(0.0)
    assert sliding_variable(alpha, -0.1, 0.0) < 0.0 < sliding_variable(alpha, 0.1, 0.0)


@pytest.mark.parametrize("sliding, expected", [(2.0, -10.0), (-1e-9, 10.0), (0.0, 0.0)])
def test_sliding_mode_current_is_eq_22(sliding: float, expected: float) -> None:
    assert sliding_mode_current(sliding, 10.0) == expected


@pytest.mark.parametrize(
    "position_error, velocity",
    [(-0.3, 0.0), (-0.3, 6.0), (0.2, -5.5), (1e-5, -0.05), (-2e-6, 1e-3), (0.0, 0.0), (0.01, 3.0)],
)
def test_line_reaching_acceleration_lands_on_the_line_after_one_sample(position_error: float, velocity: float) -> None:
    alpha, sample_time = 340.0, 1e-3
    acceleration = line_reaching_acceleration(alpha, position_error, velocity, sample_time)
    end_error = position_error + velocity * sample_time + 0.5 * acceleration * sample_time**2
    end_velocity = velocity + acceleration * sample_time
    assert sliding_variable(alpha, end_error, end_velocity) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "position_error, velocity",
    [(-0.3, 6.0), (0.2, -5.5), (-2e-3, 0.9), (-4e-4, 0.5), (3e-4, -0.4), (-1e-5, 0.05), (0.0, 0.0)],
)
def test_the_terminal_line_brakes_harder_within_its_distance_and_meets_the_moved_line_beyond(
        position_error: float, velocity: float) -> None:
    """|v| v = -alpha_t e within the distance, -alpha (e + sgn(e) c) beyond: one line, continuous at the distance."""
    alpha, terminal_alpha, distance, sample_time = 280.0, 340.0, 5e-4, 1e-3
    shift = (terminal_alpha / alpha - 1.0) * distance
    acceleration = terminal_line_reaching_acceleration(alpha, terminal_alpha, distance, position_error, velocity,
                                                       sample_time)
    end_error = position_error + velocity * sample_time + 0.5 * acceleration * sample_time**2
    end_velocity = velocity + acceleration * sample_time
    if abs(end_error) >= distance:
        landed = sliding_variable(alpha, end_error + math.copysign(shift, end_error), end_velocity)
    else:
        landed = sliding_variable(terminal_alpha, end_error, end_velocity)
    assert landed == pytest.approx(0.0, abs=1e-9)
    assert sliding_variable(alpha, distance + shift, 0.0) == pytest.approx(sliding_variable(terminal_alpha, distance,
                                                                                            0.0))


def test_without_a_terminal_part_the_terminal_line_is_38() -> None:
    assert terminal_line_reaching_acceleration(340.0, 340.0, 1e-3, -0.01, 1.0, 1e-3) == line_reaching_acceleration(
        340.0, -0.01, 1.0, 1e-3)
    assert terminal_line_reaching_acceleration(340.0, 400.0, 0.0, -0.01, 1.0, 1e-3) == line_reaching_acceleration(
        340.0, -0.01, 1.0, 1e-3)


def test_far_from_the_line_the_reaching_acceleration_exceeds_the_motor() -> None:
    """So that, saturated, it is the bang of (22) in the reaching phase."""
    max_acceleration = MAX_TORQUE / MODEL.inertia
    assert line_reaching_acceleration(340.0, -0.3, 0.5, 1e-3) > max_acceleration
