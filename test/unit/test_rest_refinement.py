"""The terminal hold's refinement of a resting axis within its encoder's counts (core.control.rest_refinement)."""

from __future__ import annotations

import math

import pytest

from gaze_control.core.control.hybrid import HybridConfig, HybridController, Target
from gaze_control.core.control.rest_refinement import pulse_current, reading_moments, rest_offset
from gaze_control.core.encoder import readable_span
from gaze_control.core.estimation.kalman import KalmanConfig, KalmanFilter
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.plant import PlantParameters

COUNT = 2.0 * math.pi / 2**13  # q of 13 bits [rad]
NOISE = 2e-4  # [rad]: 0.26 q
BAND = math.radians(0.05)
PLANT_3C = PlantParameters(0.026, 0.05, 0.20, 0.15, 0.10, 0.51)
_WARM_UP = 100  # [samples]


def test_without_noise_the_reading_is_the_count() -> None:
    assert reading_moments(10.2 * COUNT, COUNT, 0.0) == (pytest.approx(10.0 * COUNT), pytest.approx(0.0, abs=1e-18))


def test_the_mean_reading_on_a_count_boundary_is_the_boundary_and_spreads_over_both_counts() -> None:
    mean, variance = reading_moments(10.5 * COUNT, COUNT, NOISE)
    assert mean == pytest.approx(10.5 * COUNT, abs=1e-12)
    assert variance == pytest.approx(0.25 * COUNT**2, rel=3e-3)  # and a little from the next counts


def test_the_mean_reading_rises_with_the_position_and_follows_it_once_the_noise_exceeds_a_count() -> None:
    means = [reading_moments(i * COUNT / 10, COUNT, NOISE)[0] for i in range(100, 121)]
    assert all(b > a for a, b in zip(means, means[1:], strict=False))
    spread = 4.0 * COUNT**2 + COUNT**2 / 12
    assert reading_moments(3.3 * COUNT, COUNT, 2.0 * COUNT) == (3.3 * COUNT, pytest.approx(spread))


@pytest.mark.parametrize("offset_counts", [-0.4, -0.25, 0.25, 0.4])
def test_a_mean_the_aim_cannot_explain_places_the_axis_near_where_it_is(offset_counts: float) -> None:
    span = readable_span(10.3 * COUNT, COUNT, BAND)  # counts 10 and 11 read within the band: the middle 10.5 q
    assert span is not None
    truth = span.middle + offset_counts * COUNT
    mean = reading_moments(truth, COUNT, NOISE)[0]
    assert rest_offset(mean, 200, span, COUNT, NOISE, 2.5) == pytest.approx(offset_counts * COUNT, abs=0.05 * COUNT)


def test_a_mean_the_aim_explains_or_no_noise_gives_no_offset() -> None:
    span = readable_span(10.3 * COUNT, COUNT, BAND)
    assert span is not None
    near = reading_moments(span.middle + 0.05 * COUNT, COUNT, NOISE)[0]
    assert rest_offset(near, 20, span, COUNT, NOISE, 2.5) == 0.0
    assert rest_offset(span.middle + 0.4 * COUNT, 20, span, COUNT, 0.0, 2.5) == 0.0


@pytest.mark.parametrize("distance", [-3e-4, 1e-4, 4e-4])
def test_the_pulse_moves_a_stuck_axis_the_distance_by_the_model(distance: float) -> None:
    # Coulomb friction only: the torques the closed form leaves out are absent.
    plant = PlantParameters(0.026, 0.0, 0.0, 0.15, 0.0, 0.51)
    pulse = pulse_current(true_model(plant), 0.51, distance, 1e-3, 10.0)
    assert pulse is not None
    axis = SimulatedAxis(AxisConfig(plant, 10.0, 2**17, 0.0, -1.5708, 1.5708), sample_time=1e-3, delay_samples=1)
    for current in [pulse.current] + [0.0] * (pulse.coast_samples + 3):
        axis.advance(current)
    assert axis.velocity == 0.0
    assert axis.position == pytest.approx(distance, rel=0.02)


def test_no_pulse_without_friction_to_stop_it_or_beyond_the_current_limit() -> None:
    assert pulse_current(true_model(PLANT_3C.with_changes(coulomb_friction=0.0)), 0.51, 1e-4, 1e-3, 10.0) is None
    assert pulse_current(true_model(PLANT_3C), 0.51, 1e-2, 1e-3, 10.0) is None


def _hold(position_noise: float, start_offset: float, samples: int = 200) -> tuple[float, float]:
    """An axis at rest `start_offset` [rad] from a target's aim on a count boundary: (|offset| at the end, max |I|).

    `position_noise` is what the controller is told; the encoder has NOISE.
    """
    target = 10.3 * COUNT  # counts 10 and 11 read within the band: aimed at their boundary
    span = readable_span(target, COUNT, BAND)
    assert span is not None
    config = HybridConfig(encoder_counts=2**13, position_noise=position_noise)
    controller = HybridController(config)
    axis = SimulatedAxis(AxisConfig(PLANT_3C, 10.0, 2**13, NOISE, -1.5708, 1.5708), sample_time=1e-3,
                         delay_samples=1, position=span.middle + start_offset, seed=3)
    kalman = KalmanFilter(KalmanConfig(torque_constant=0.51, encoder_counts=2**13, position_noise=NOISE),
                          sample_time=1e-3)
    model = true_model(PLANT_3C)
    for k in range(_WARM_UP):  # the filter settles on the resting axis first (stiction holds it at 0 A)
        kalman.step(k, axis.measure(), 0.0, model)
        axis.advance(0.0)
    previous = [0.0]
    peak = 0.0
    for k in range(_WARM_UP, _WARM_UP + samples):
        state = kalman.step(k, axis.measure(), axis.applied_current, model)
        output = controller.step(Target(target), state, model, torque_constant=0.51, max_current=10.0,
                                 previous_commands=previous)
        previous = [output.current]
        peak = max(peak, abs(output.current))
        axis.advance(output.current)
    return abs(axis.position - span.middle), peak


@pytest.mark.parametrize("offset_counts", [-0.4, -0.3, 0.3, 0.45])
def test_the_hold_moves_a_resting_axis_off_its_aim_towards_it(offset_counts: float) -> None:
    left, _ = _hold(NOISE, offset_counts * COUNT)
    assert left < 0.15 * COUNT


def test_without_the_encoder_noise_declared_the_hold_does_not_refine() -> None:
    # The same axis and noise as above, the controller told of no noise: it hunts, and this seed leaves it off.
    left, _ = _hold(0.0, -0.3 * COUNT)
    assert left > 0.3 * COUNT
