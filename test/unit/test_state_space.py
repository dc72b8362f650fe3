"""State-space control (9), (17)-(21): pole placement, zero ramp error, and a closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.control.state_space import natural_frequency, state_space_current, state_space_gains
from gaze_control.core.model import AxisModel, disturbance_feedforward
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.plant import PlantParameters

TORQUE_CONSTANT = 0.51
PLANTS = {
    "3c": AxisModel(inertia=0.026, viscous_friction=0.05, spring=0.20, coulomb_friction=0.15, unbalance_torque=0.10),
    "5c": AxisModel(inertia=0.045, viscous_friction=0.07, spring=0.20, coulomb_friction=0.20, unbalance_torque=0.20),
}


def test_natural_frequency_is_eq_21() -> None:
    assert natural_frequency(0.04, 0.3, 1.25) == pytest.approx(4.6 / (0.3 * 1.25 * 0.2))


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_gains_place_the_poles_of_the_closed_loop(plant: str) -> None:
    """J s^2 + d s + c + k_m (k2 s + k1) must equal J (s^2 + 2 zeta omega s + omega^2) (20)."""
    model, omega, zeta = PLANTS[plant], 120.0, 1.3
    gains = state_space_gains(model, TORQUE_CONSTANT, omega, zeta)
    closed_loop = [model.inertia, model.viscous_friction + TORQUE_CONSTANT * gains.velocity_gain,
                   model.spring + TORQUE_CONSTANT * gains.position_gain]
    assert closed_loop == pytest.approx([model.inertia, 2 * zeta * omega * model.inertia, omega**2 * model.inertia])
    roots = np.roots(closed_loop)
    assert np.all(np.isreal(roots)) and np.all(roots.real < 0.0)  # zeta > 1: no overshoot


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_on_a_ramp_the_law_gives_exactly_the_spring_and_viscous_torque(plant: str) -> None:
    """(18): with phi = phi_ref and phi_dot = phi_dot_ref, (19) is (c phi + d phi_dot) / k_m."""
    model = PLANTS[plant]
    gains = state_space_gains(model, TORQUE_CONSTANT, 90.0, 1.2)
    position, rate = 0.3, -0.7
    current = state_space_current(
        gains, target_position=position, target_rate=rate, position=position, velocity=rate,
        disturbance_torque=0.0, torque_constant=TORQUE_CONSTANT, feedforward=0.0,
    )
    assert current == pytest.approx((model.spring * position + model.viscous_friction * rate) / TORQUE_CONSTANT)


def test_disturbance_terms_enter_as_torque_over_k_m() -> None:
    model = PLANTS["3c"]
    feedforward = disturbance_feedforward(model, TORQUE_CONSTANT, position=0.5, coulomb_direction=-1.0)
    assert feedforward == pytest.approx((-0.15 + 0.10 * math.cos(0.5)) / TORQUE_CONSTANT)
    gains = state_space_gains(model, TORQUE_CONSTANT, 90.0, 1.2)
    kwargs = dict(target_position=0.0, target_rate=0.0, position=0.0, velocity=0.0, torque_constant=TORQUE_CONSTANT)
    with_disturbance = state_space_current(gains, disturbance_torque=0.2, feedforward=feedforward, **kwargs)
    without = state_space_current(gains, disturbance_torque=0.0, feedforward=0.0, **kwargs)
    assert with_disturbance - without == pytest.approx(0.2 / TORQUE_CONSTANT + feedforward)


@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_closed_loop_tracks_a_ramp_without_steady_state_error(plant: str) -> None:
    """Against the simulated axis (one sample of delay, 17-bit encoder), true states and model."""
    model = PLANTS[plant]
    parameters = PlantParameters(*model.as_tuple(), torque_constant=TORQUE_CONSTANT)
    axis = SimulatedAxis(AxisConfig(parameters, 10.0, 2**17, 0.0, -1.6, 1.6), sample_time=1e-3, position=-0.2)
    zeta = 1.2
    gains = state_space_gains(model, TORQUE_CONSTANT, natural_frequency(model.inertia, 0.3, zeta), zeta)
    rate = math.radians(20.0)
    errors = []
    for k in range(600):
        target = -0.2 + rate * k * 1e-3
        direction = math.copysign(1.0, axis.velocity) if axis.velocity else 0.0
        current = state_space_current(
            gains, target_position=target, target_rate=rate, position=axis.position, velocity=axis.velocity,
            disturbance_torque=0.0, torque_constant=TORQUE_CONSTANT,
            feedforward=disturbance_feedforward(model, TORQUE_CONSTANT, axis.position, direction),
        )
        axis.advance(current)
        errors.append(axis.position - (target + rate * 1e-3))
    assert max(abs(e) for e in errors[400:]) < math.radians(0.005)
