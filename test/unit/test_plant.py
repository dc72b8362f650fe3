"""The integrator of eq. (5) against closed-form solutions and the stick condition."""

from __future__ import annotations

import math

import pytest

from gaze_sim.plant import AxisPlant, PlantParameters

T = 1e-3


def run(plant: AxisPlant, current: float, seconds: float) -> None:
    for _ in range(round(seconds / T)):
        plant.step(current, T)


def frictionless(**changes: float) -> PlantParameters:
    base = dict(inertia=0.026, viscous_friction=0.0, spring=0.0, coulomb_friction=0.0,
                unbalance_torque=0.0, torque_constant=0.51)
    base.update(changes)
    return PlantParameters(**base)


@pytest.mark.parametrize("current", [10.0, -3.0, 0.5])
def test_double_integrator_matches_the_parabola(current: float) -> None:
    p = frictionless()
    plant = AxisPlant(p, position=0.1, velocity=-0.2)
    run(plant, current, 0.3)
    acceleration = p.torque_constant * current / p.inertia
    t = 0.3
    assert plant.position == pytest.approx(0.1 - 0.2 * t + 0.5 * acceleration * t * t, abs=1e-9)
    assert plant.velocity == pytest.approx(-0.2 + acceleration * t, abs=1e-9)


@pytest.mark.parametrize("inertia, damping, stiffness", [(0.026, 0.05, 0.2), (0.045, 0.5, 30.0), (0.01, 0.02, 80.0)])
def test_damped_oscillator_matches_the_closed_form(inertia: float, damping: float, stiffness: float) -> None:
    p = frictionless(inertia=inertia, viscous_friction=damping, spring=stiffness)
    x0 = 0.3
    plant = AxisPlant(p, position=x0)
    run(plant, 0.0, 0.5)
    wn = math.sqrt(stiffness / inertia)
    zeta = damping / (2.0 * math.sqrt(stiffness * inertia))
    wd = wn * math.sqrt(1.0 - zeta * zeta)
    t = 0.5
    envelope = x0 * math.exp(-zeta * wn * t)
    expected = envelope * (math.cos(wd * t) + zeta * wn / wd * math.sin(wd * t))
    assert plant.position == pytest.approx(expected, abs=1e-7)  # far below one encoder count (4.8e-5 rad)


def test_coulomb_friction_stops_the_axis_in_closed_form_and_it_sticks() -> None:
    p = frictionless(coulomb_friction=0.15)
    v0 = 2.0
    plant = AxisPlant(p, velocity=v0)
    stop_time = p.inertia * v0 / p.coulomb_friction  # constant deceleration tau_c / J
    run(plant, 0.0, 0.5)
    assert stop_time < 0.5
    assert plant.velocity == 0.0
    assert plant.position == pytest.approx(p.inertia * v0 * v0 / (2.0 * p.coulomb_friction), abs=1e-9)


def test_axis_at_rest_sticks_while_the_other_torques_stay_within_coulomb_friction() -> None:
    p = PlantParameters(0.026, 0.05, 0.2, 0.15, 0.10, 0.51)
    plant = AxisPlant(p)
    # k_m I - tau_u cos(0) = 0.51 * 0.49 - 0.1 = 0.1499 N m < tau_c
    run(plant, 0.49, 0.2)
    assert (plant.position, plant.velocity) == (0.0, 0.0)
    run(plant, 0.50, 0.01)  # 0.155 N m > tau_c: it breaks away
    assert plant.velocity > 0.0


def test_axis_comes_to_rest_where_the_spring_cannot_beat_friction() -> None:
    p = PlantParameters(0.026, 0.05, 0.2, 0.15, 0.0, 0.51)
    plant = AxisPlant(p, position=0.0)
    run(plant, 5.0, 0.05)
    run(plant, 0.0, 3.0)
    assert plant.velocity == 0.0
    assert abs(p.spring * plant.position) <= p.coulomb_friction


def test_parameters_are_validated() -> None:
    with pytest.raises(ValueError, match=r"inertia = 0.0 is out of range: allowed \[1e-06, 10\] kg m\^2"):
        frictionless(inertia=0.0)
    with pytest.raises(ValueError, match=r"coulomb_friction = -0.1 is out of range: allowed \[0, 100\] N m"):
        frictionless(coulomb_friction=-0.1)
    with pytest.raises(ValueError, match="spring = nan is out of range"):
        frictionless(spring=math.nan)
