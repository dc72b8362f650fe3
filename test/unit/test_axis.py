"""The simulated drive around the plant: delay, saturation, limits, encoder."""

from __future__ import annotations

import math

import pytest

from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.plant import PlantParameters
from gaze_sim.schema import load_axis_configs

from conftest import CONFIG

PLANT = PlantParameters(0.026, 0.0, 0.0, 0.0, 0.0, 0.51)
CONFIG_IDEAL = AxisConfig(PLANT, max_current=10.0, encoder_counts=2**17, position_noise=0.0,
                          lower_limit=-1.0, upper_limit=1.0)


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_a_command_acts_after_the_configured_delay(delay: int) -> None:
    axis = SimulatedAxis(CONFIG_IDEAL, sample_time=1e-3, delay_samples=delay)
    applied = [axis.advance(1.0 if k == 0 else 0.0) for k in range(6)]
    assert applied == [1.0 if k == delay else 0.0 for k in range(6)]


def test_current_is_saturated_and_reported() -> None:
    axis = SimulatedAxis(CONFIG_IDEAL, sample_time=1e-3, delay_samples=0)
    assert axis.advance(25.0) == 10.0 and axis.saturated
    assert axis.advance(-25.0) == -10.0
    assert axis.advance(3.0) == 3.0 and not axis.saturated
    assert axis.advance(math.nan) == 0.0


def test_current_pushing_beyond_a_limit_is_cut_but_current_back_is_not() -> None:
    axis = SimulatedAxis(CONFIG_IDEAL, sample_time=1e-3, delay_samples=0, position=1.0)
    axis.measure()
    assert axis.advance(2.0) == 0.0 and axis.limit_active
    assert axis.advance(-2.0) == -2.0 and not axis.limit_active


def test_encoder_quantises_to_whole_counts() -> None:
    axis = SimulatedAxis(CONFIG_IDEAL, sample_time=1e-3, position=0.123456789)
    q = 2.0 * math.pi / 2**17
    reading = axis.measure()
    assert reading / q == pytest.approx(round(reading / q), abs=1e-9)
    assert abs(reading - 0.123456789) <= q / 2


def test_noise_is_reproducible_from_the_seed() -> None:
    noisy = CONFIG_IDEAL.with_changes(position_noise=1e-3)
    first = SimulatedAxis(noisy, sample_time=1e-3, seed=7)
    second = SimulatedAxis(noisy, sample_time=1e-3, seed=7)
    other = SimulatedAxis(noisy, sample_time=1e-3, seed=8)
    readings = [first.measure() for _ in range(50)]
    assert readings == [second.measure() for _ in range(50)]
    assert readings != [other.measure() for _ in range(50)]


@pytest.mark.parametrize("name", ["head_3c.yaml", "head_5c.yaml"])
def test_reference_plants_load_and_hold_the_notes_pan_values(name: str) -> None:
    configs = load_axis_configs(CONFIG / name)
    pan = configs["pan"]
    expected = {"head_3c.yaml": (0.026, 0.05, 0.15, 0.10), "head_5c.yaml": (0.045, 0.07, 0.20, 0.20)}[name]
    plant = pan.plant
    assert (plant.inertia, plant.viscous_friction, plant.coulomb_friction, plant.unbalance_torque) == expected
    assert (plant.spring, plant.torque_constant, pan.max_current, pan.encoder_counts) == (0.2, 0.51, 10.0, 2**17)
    for config in configs.values():
        # The motor must beat every disturbance (37), and the unpowered tilt must hold by friction.
        p = config.plant
        assert p.coulomb_friction + abs(p.unbalance_torque) + p.spring * 1.0 < p.torque_constant * config.max_current
    tilt = configs["tilt"].plant
    assert abs(tilt.unbalance_torque) < tilt.coulomb_friction


def test_an_axis_driven_into_an_end_stop_stops_there() -> None:
    """Full current towards the limit, then braking current beyond it: the stop holds the axis."""
    axis = SimulatedAxis(CONFIG_IDEAL, sample_time=1e-3, delay_samples=0, position=0.9)
    hits = []
    for _ in range(200):
        axis.measure()
        axis.advance(10.0)
        hits.append(axis.end_stop_hit)
        assert axis.position <= CONFIG_IDEAL.upper_limit
    assert any(hits) and axis.position == CONFIG_IDEAL.upper_limit and axis.velocity == 0.0
    axis.measure()
    axis.advance(-10.0)  # back from the stop: free again
    assert not axis.end_stop_hit and axis.position < CONFIG_IDEAL.upper_limit
