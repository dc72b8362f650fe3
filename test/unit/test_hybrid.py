"""Hybrid controller: acceptance in closed loop against the simulated axis, switching, safety, API.

Closed loops run the SimulatedAxis of gaze_sim (one sample of actuation delay, 17-bit encoder) on
the 3c and 5c pan plants, with either the true states and parameters ("true") or the Kalman
filter's states from the measured positions and parameters off by about 1 % ("kalman", standing
in for converged RLS estimates). Settled: within +-0.05 deg of the target and staying there.
"""

from __future__ import annotations

import math
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from itertools import pairwise

import pytest

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.core.control.hybrid import (
    ActiveLaw,
    AxisState,
    ControllerConfigError,
    ControlMode,
    ControlOutput,
    HybridConfig,
    HybridController,
    ReferenceCurve,
    SaccadeSwitch,
    StateLike,
    Target,
    predict_state,
    rest_aim,
)
from gaze_control.core.estimation.kalman import KalmanConfig, KalmanFilter
from gaze_control.core.model import AxisModel
from gaze_control.tools.true_plant import true_model
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.plant import PlantParameters

SAMPLE_TIME = 1e-3
MAX_CURRENT = 10.0
TORQUE_CONSTANT = 0.51
SETTLE_BAND = math.radians(0.05)
PLANTS = {
    "3c": PlantParameters(0.026, 0.05, 0.20, 0.15, 0.10, TORQUE_CONSTANT),
    "5c": PlantParameters(0.045, 0.07, 0.20, 0.20, 0.20, TORQUE_CONSTANT),
}
# "Converged" estimates: each parameter off by about 1 %, in mixed directions.
ESTIMATE_ERRORS = (1.01, 0.99, 1.01, 0.99, 1.01)
STATE_SOURCES = ["true", "kalman"]

Reference = Callable[[int], Target]


@dataclass
class Trace:
    positions: list[float]  # true position at t_{k+1}, after the command of sample k was queued
    outputs: list[ControlOutput]

    @property
    def modes(self) -> list[ActiveLaw]:
        return [o.mode for o in self.outputs]


def run_loop(
    plant_name: str, reference: Reference, samples: int, *, start: float, states: str = "true",
    config: HybridConfig | None = None, external_torque: float = 0.0,
) -> Trace:
    plant = PLANTS[plant_name].with_changes(external_torque=external_torque)
    controller = HybridController(config or HybridConfig())
    axis = SimulatedAxis(
        AxisConfig(plant, MAX_CURRENT, 2**17, 0.0, -1.5708, 1.5708),
        sample_time=SAMPLE_TIME, delay_samples=controller.config.delay_samples, position=start,
    )
    if states == "true":
        model = true_model(plant)
    else:
        model = AxisModel(*(v * e for v, e in zip(true_model(plant).as_tuple(), ESTIMATE_ERRORS, strict=True)))
    # An external torque is unmodelled either way: no parameter of the model holds it.
    observe = _state_source(states, axis, model)
    previous = [0.0] * controller.config.delay_samples
    trace = Trace([], [])
    for k in range(samples):
        output = controller.step(
            reference(k), observe(k), model,
            torque_constant=TORQUE_CONSTANT, max_current=MAX_CURRENT, previous_commands=previous,
        )
        previous = [*previous[1:], output.current] if previous else []
        axis.advance(output.current)
        trace.positions.append(axis.position)
        trace.outputs.append(output)
    return trace


def _state_source(states: str, axis: SimulatedAxis, model: AxisModel) -> Callable[[int], StateLike]:
    """Per sample k: the true state, or the Kalman estimate from phi_k and the current applied before."""
    if states == "true":
        return lambda k: AxisState(axis.position, axis.velocity)
    kalman = KalmanFilter(KalmanConfig(torque_constant=TORQUE_CONSTANT), sample_time=SAMPLE_TIME)
    return lambda k: kalman.step(k, axis.measure(), axis.applied_current, model)


@dataclass(frozen=True)
class SaccadeResult:
    settle_time: float  # [s] from the sample that saw the new target
    minimum_time: float  # [s] of the true plant
    overshoot: float  # [rad] beyond the target, in the direction of the move
    sign_switches_until_settled: int  # of the commanded current
    sign_switches: int  # of the commanded current over the whole run after the step


def saccade(plant_name: str, start: float, goal: float, *, states: str = "true",
            config: HybridConfig | None = None, external_torque: float = 0.0,
            hold: int = 100, after: int = 500) -> SaccadeResult:
    """Hold `start` for `hold` samples, then step the target to `goal`."""
    trace = run_loop(
        plant_name, lambda k: Target(start if k < hold else goal), hold + after,
        start=start, states=states, config=config, external_torque=external_torque,
    )
    errors = [p - goal for p in trace.positions[hold:]]
    direction = math.copysign(1.0, goal - start)
    outside = [i for i, e in enumerate(errors) if abs(e) > SETTLE_BAND]
    # errors[i] is the position (i + 1) samples after the step
    settle_time = (outside[-1] + 2) * SAMPLE_TIME if outside else SAMPLE_TIME
    currents = [o.current for o in trace.outputs[hold:]]
    return SaccadeResult(
        settle_time=settle_time,
        minimum_time=minimum_time(
            true_model(PLANTS[plant_name]), TORQUE_CONSTANT, MAX_CURRENT, start, goal, external_torque=external_torque
        ),
        overshoot=max(0.0, max(e * direction for e in errors)),
        sign_switches_until_settled=sign_switches(currents[: round(settle_time / SAMPLE_TIME)]),
        sign_switches=sign_switches(currents),
    )


def sign_switches(currents: list[float]) -> int:
    nonzero = [c for c in currents if c != 0.0]
    return sum(1 for a, b in pairwise(nonzero) if (a > 0.0) != (b > 0.0))


def mode_changes(modes: list[ActiveLaw]) -> list[tuple[int, ActiveLaw]]:
    return [(k, b) for k, (a, b) in enumerate(pairwise(modes), start=1) if a != b]


# ---------------------------------------------------------------- acceptance in closed loop


@pytest.mark.parametrize("states", STATE_SOURCES)
@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("amplitude_deg", [10, 20, 30])
@pytest.mark.parametrize("direction", [1, -1], ids=["up", "down"])
def test_saccades_are_fast_and_clean(states: str, plant: str, amplitude_deg: float, direction: int) -> None:
    amplitude = math.radians(amplitude_deg)
    result = saccade(plant, -direction * amplitude, direction * amplitude, states=states)
    assert result.overshoot <= SETTLE_BAND
    assert result.settle_time <= 1.15 * result.minimum_time
    assert result.sign_switches_until_settled == 1  # accelerate, brake: no chattering


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("step_deg", [0.1, 0.2, 0.5, 1.0])
def test_small_steps_are_saccades_too(plant: str, step_deg: float) -> None:
    result = saccade(plant, 0.0, math.radians(step_deg), states="kalman")
    assert result.overshoot <= SETTLE_BAND
    assert result.settle_time <= 1.3 * result.minimum_time


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("external_torque", [0.5, -0.5])
def test_an_unmodelled_torque_is_taken_up_by_the_disturbance_estimate(plant: str, external_torque: float) -> None:
    """A tenth of the motor's torque that no parameter explains: tau_d_hat of the Kalman filter."""
    amplitude = math.radians(30.0)
    result = saccade(plant, amplitude, -amplitude, states="kalman", external_torque=external_torque)
    assert result.overshoot <= SETTLE_BAND
    assert result.settle_time <= 1.15 * result.minimum_time


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("external_torque", [1.0, -1.0])
@pytest.mark.parametrize("direction", [1, -1], ids=["up", "down"])
def test_a_constant_torque_that_hinders_braking_is_braked_against(
    plant: str, external_torque: float, direction: int
) -> None:
    """A fifth of the motor's torque: once tau_d_hat holds it, the switching line counts it."""
    amplitude = math.radians(30.0)
    result = saccade(plant, -direction * amplitude, direction * amplitude, states="kalman",
                     external_torque=external_torque)
    assert result.overshoot <= math.radians(0.02)
    assert result.settle_time <= 1.15 * result.minimum_time


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize("delay_samples", [0, 3])
def test_the_prediction_covers_other_actuation_delays(plant: str, delay_samples: int) -> None:
    amplitude = math.radians(20.0)
    result = saccade(plant, -amplitude, amplitude, config=HybridConfig(delay_samples=delay_samples))
    assert result.overshoot <= SETTLE_BAND
    assert result.settle_time <= (1.15 * result.minimum_time) + delay_samples * SAMPLE_TIME


@pytest.mark.parametrize("states", STATE_SOURCES)
@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_smooth_pursuit_of_a_sine_stays_in_state_space_control(states: str, plant: str) -> None:
    amplitude, omega = math.radians(20.0), 2.0 * math.pi * 0.5

    def sine(k: int) -> Target:
        t = k * SAMPLE_TIME
        return Target(amplitude * math.sin(omega * t), amplitude * omega * math.cos(omega * t))

    samples = 4000
    trace = run_loop(plant, sine, samples, start=0.0, states=states)
    # positions[k] is at t_{k+1}: compare with the target there.
    errors = [trace.positions[k] - sine(k + 1).position for k in range(2000, samples - 1)]
    rms = math.sqrt(sum(e * e for e in errors) / len(errors))
    assert rms <= SETTLE_BAND
    # From rest the sine's rate is caught up with by a short saccade; then pursuit only.
    assert ActiveLaw.SACCADE not in trace.modes[100:]


def framed_sine(amplitude: float, frequency: float, frame_samples: int) -> Reference:
    """A tracker's frames of amplitude * sin(2 pi f t): position plus rate, a ramp in between."""
    omega = 2.0 * math.pi * frequency

    def target(k: int) -> Target:
        frame = k // frame_samples * frame_samples * SAMPLE_TIME
        age = k % frame_samples * SAMPLE_TIME
        rate = amplitude * omega * math.cos(omega * frame)
        return Target(amplitude * math.sin(omega * frame) + rate * age, rate)

    return target


@pytest.mark.parametrize("plant", sorted(PLANTS))
@pytest.mark.parametrize(("amplitude_deg", "frequency", "limit_deg"), [(20.0, 1.0, 0.02), (10.0, 2.0, 0.05)])
@pytest.mark.parametrize("frame_samples", [1, 10, 33], ids=["1kHz", "100Hz", "30Hz"])
def test_pursuit_follows_the_sine_the_frames_sample_with_acceleration_feedforward(
    plant: str, amplitude_deg: float, frequency: float, limit_deg: float, frame_samples: int
) -> None:
    amplitude, omega = math.radians(amplitude_deg), 2.0 * math.pi * frequency
    trace = run_loop(plant, framed_sine(amplitude, frequency, frame_samples), 3000, start=0.0, states="kalman")
    # positions[k] is at t_{k+1}; the error is to the sine itself, not to the ramps between frames.
    errors = [trace.positions[k] - amplitude * math.sin(omega * (k + 1) * SAMPLE_TIME) for k in range(1000, 2999)]
    assert math.degrees(math.sqrt(sum(e * e for e in errors) / len(errors))) <= limit_deg
    if frame_samples <= 10:  # at 30 Hz the extrapolation over a frame may err beyond eps_u at 2 Hz
        assert ActiveLaw.SACCADE not in trace.modes[1000:]


def test_the_reference_curve_recovers_the_acceleration_of_framed_motion_and_drops_it_on_a_jump() -> None:
    curve = ReferenceCurve(SAMPLE_TIME, math.radians(1.0))
    acceleration, frames = 12.0, 20  # a parabola phi = a t^2 / 2 in frames of 20 samples

    def parabola(k: int) -> Target:
        start = k // frames * frames * SAMPLE_TIME
        return Target(acceleration * start**2 / 2.0 + acceleration * start * (k % frames) * SAMPLE_TIME,
                      acceleration * start)

    for k in range(1, 101):
        curve.update(parabola(k))
    assert curve.bend(0.0)[2] == pytest.approx(acceleration)
    age = 0.0  # k = 100 starts a frame: the bend grows from 0 along the parabola
    assert curve.bend(0.005)[:2] == pytest.approx((acceleration * (age + 0.005) ** 2 / 2.0, acceleration * 0.005))
    curve.update(Target(1.0, 0.0))  # a saccade target far off the ramp
    assert curve.bend(0.005) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("span", [0.0, -0.005])  # the last frame's instant again, or before it
def test_a_frame_stamped_no_later_than_the_last_one_leaves_the_reference_curve_without_a_bend(span: float) -> None:
    curve = ReferenceCurve(SAMPLE_TIME, math.radians(1.0))
    for k in range(1, 80):  # frames of 20 samples, the rate rising 0.02 rad/s a frame
        curve.update(Target(0.0, 0.02 * (k // 20), (k % 20) * SAMPLE_TIME))
    # The next frame comes on time, 20 samples on, but stamped `span` after the last frame's instant.
    curve.update(Target(0.0, 0.08, 20 * SAMPLE_TIME - span))
    assert curve.bend(0.005) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("aged", [True, False])
def test_the_reference_curve_takes_the_frames_instants_not_the_samples_they_act_at(aged: bool) -> None:
    curve = ReferenceCurve(SAMPLE_TIME, math.radians(1.0))
    acceleration, frame_period = 12.0, 1.0 / 30.0  # a parabola in 30 Hz frames, due between the 1 ms samples
    for k in range(1, 400):
        frame = math.floor(k * SAMPLE_TIME / frame_period + 1e-9)
        since = k * SAMPLE_TIME - frame * frame_period  # the frame's age at sample k
        start = frame * frame_period
        curve.update(Target(acceleration * start**2 / 2.0 + acceleration * start * since, acceleration * start,
                            since if aged else 0.0))
    if aged:
        assert curve.bend(0.0)[2] == pytest.approx(acceleration, rel=1e-9)
    else:  # the intervals of 33 or 34 samples for 33.3 ms give it wrong by a per cent or more
        assert abs(curve.bend(0.0)[2] / acceleration - 1.0) > 0.009


@pytest.mark.parametrize("states", STATE_SOURCES)
@pytest.mark.parametrize("plant", sorted(PLANTS))
def test_a_sawtooth_gives_one_saccade_per_jump_and_pursuit_on_the_ramps(states: str, plant: str) -> None:
    rate, low, period = math.radians(20.0), math.radians(-10.0), 1000  # ramps of 20 deg/s, jumps of 20 deg

    def sawtooth(k: int) -> Target:
        return Target(low + rate * (k % period) * SAMPLE_TIME, rate)

    trace = run_loop(plant, sawtooth, 3500, start=low, states=states)
    changes = mode_changes(trace.modes)
    for jump in (1000, 2000, 3000):
        near = [(k, mode) for k, mode in changes if jump <= k < jump + period]
        assert [mode for _, mode in near] == [ActiveLaw.SACCADE, ActiveLaw.PURSUIT]
        assert near[0][0] == jump and near[1][0] - jump < 200
    ramp_errors = [
        abs(trace.positions[k] - sawtooth(k + 1).position)
        for k in range(3500 - 1) if 300 <= k % period < 990
    ]
    assert max(ramp_errors) <= SETTLE_BAND


@pytest.mark.parametrize("mode", [ControlMode.PAPER, ControlMode.STATE_SPACE, ControlMode.SLIDING_MODE])
def test_the_paper_laws_stay_bounded_near_the_target(mode: ControlMode) -> None:
    """Kept for comparison, not tuned to pass the acceptance: they must only stay near the goal."""
    goal = math.radians(10.0)
    trace = run_loop("3c", lambda k: Target(goal), 700, start=-goal, config=HybridConfig(control_mode=mode))
    assert max(abs(p - goal) for p in trace.positions[-100:]) < math.radians(0.5)
    assert all(abs(o.current) <= MAX_CURRENT for o in trace.outputs)


# ---------------------------------------------------------------- modes, switch and prediction


def test_the_hysteresis_switches_on_above_eps_u_and_off_below_eps_l() -> None:
    switch = SaccadeSwitch(saccade_threshold=0.02, pursuit_threshold=0.005)
    assert [switch.update(e) for e in (0.01, 0.03, 0.01, 0.006, 0.004, 0.01)] == [
        False, True, True, True, False, False,
    ]


def test_with_a_handover_speed_the_saccade_ends_only_once_the_axis_is_slow() -> None:
    switch = SaccadeSwitch(saccade_threshold=0.02, pursuit_threshold=0.005, handover_speed=0.1)
    assert switch.update(0.03)
    assert switch.update(0.001, relative_speed=0.5)
    assert not switch.update(0.001, relative_speed=0.05)


@pytest.mark.parametrize(
    "mode, expected",
    [(ControlMode.STATE_SPACE, ActiveLaw.PURSUIT), (ControlMode.SLIDING_MODE, ActiveLaw.SACCADE)],
)
def test_single_law_modes_never_switch(mode: ControlMode, expected: ActiveLaw) -> None:
    controller = HybridController(HybridConfig(control_mode=mode))
    for target in (0.0, 0.5, 0.0):
        assert step(controller, Target(target)).mode is expected


def test_prediction_follows_the_commands_over_the_delay() -> None:
    """Frictionless double integrator: exact kinematics under the held currents."""
    model = AxisModel(0.02, 0.0, 0.0, 0.0, 0.0)
    predicted = predict_state(AxisState(0.1, 2.0), model, 0.5, [4.0, -2.0], 1e-3)
    a1, a2 = 0.5 * 4.0 / 0.02, 0.5 * -2.0 / 0.02
    velocity = 2.0 + (a1 + a2) * 1e-3
    position = 0.1 + 2.0 * 2e-3 + a1 * (0.5e-6 + 1e-6) + a2 * 0.5e-6
    assert (predicted.position, predicted.velocity) == pytest.approx((position, velocity))


def test_prediction_keeps_an_axis_at_rest_within_stiction() -> None:
    model = AxisModel(0.02, 0.05, 0.0, 0.15, 0.0)
    assert predict_state(AxisState(0.1, 0.0), model, 0.5, [0.2], 1e-3) == AxisState(0.1, 0.0)


def test_hybrid_uses_the_commands_in_flight_and_the_paper_law_does_not() -> None:
    state, target = AxisState(0.0, 0.0), Target(0.0001)
    hybrid = [step(HybridController(), target, state, previous=[c]).current for c in (-1.0, 1.0)]
    paper = [
        step(HybridController(HybridConfig(control_mode=ControlMode.PAPER)), target, state, previous=[c]).current
        for c in (-1.0, 1.0)
    ]
    assert hybrid[0] != hybrid[1] and paper[0] == paper[1]


# ---------------------------------------------------------------- safety: saturation, no NaN


AT_REST = AxisState(0.0, 0.0)


def step(
    controller: HybridController, target: Target, state: AxisState = AT_REST,
    model: AxisModel | None = None, *, previous: list[float] | None = None, max_current: float = MAX_CURRENT,
    torque_constant: float = TORQUE_CONSTANT,
) -> ControlOutput:
    return controller.step(
        target, state, model or true_model(PLANTS["3c"]), torque_constant=torque_constant,
        max_current=max_current, previous_commands=[0.0] if previous is None else previous,
    )


@pytest.mark.parametrize(
    "mode, asks_for_more",
    [(ControlMode.HYBRID, True), (ControlMode.STATE_SPACE, True), (ControlMode.PAPER, False),
     (ControlMode.SLIDING_MODE, False)],
)
def test_every_output_is_saturated(mode: ControlMode, asks_for_more: bool) -> None:
    """The literal (22) is the bang -I_max sgn(s) itself; the other laws ask for more and are cut."""
    controller = HybridController(HybridConfig(control_mode=mode))
    output = step(controller, Target(0.8), AxisState(0.0, -3.0), max_current=2.0)
    assert output.current == 2.0 and output.saturated is asks_for_more


@pytest.mark.parametrize(
    "target, state, model, torque_constant",
    [
        (Target(math.nan), AxisState(0.0, 0.0), None, TORQUE_CONSTANT),
        (Target(0.1, math.inf), AxisState(0.0, 0.0), None, TORQUE_CONSTANT),
        (Target(0.1), AxisState(math.nan, 0.0), None, TORQUE_CONSTANT),
        (Target(0.1), AxisState(0.0, 0.0, math.nan), None, TORQUE_CONSTANT),
        (Target(0.1), AxisState(0.0, 0.0), AxisModel(math.nan, 0.0, 0.0, 0.0, 0.0), TORQUE_CONSTANT),
        (Target(0.1), AxisState(0.0, 0.0), AxisModel(-0.02, 0.0, 0.0, 0.0, 0.0), TORQUE_CONSTANT),
        (Target(0.1), AxisState(0.0, 0.0), None, math.nan),
        (Target(0.1), AxisState(1e300, 1e300), None, TORQUE_CONSTANT),
    ],
    ids=["nan-target", "inf-rate", "nan-position", "nan-disturbance", "nan-inertia", "negative-inertia",
         "nan-torque-constant", "overflowing-state"],
)
@pytest.mark.parametrize("mode", list(ControlMode))
def test_unusable_inputs_give_the_safe_zero_and_say_so(
    mode: ControlMode, target: Target, state: AxisState, model: AxisModel | None, torque_constant: float
) -> None:
    output = step(HybridController(HybridConfig(control_mode=mode)), target, state, model,
                  torque_constant=torque_constant)
    assert output.current == 0.0 and output.fallback
    assert all(math.isfinite(v) for v in (output.current, output.sliding_variable, output.alpha))


def test_an_unusable_model_after_a_usable_one_reuses_the_last_usable_one() -> None:
    controller = HybridController()
    good = step(controller, Target(0.0001), AxisState(0.0, 0.0))
    again = step(controller, Target(0.0001), AxisState(0.0, 0.0), AxisModel(0.0, 0.0, 0.0, 0.0, 0.0))
    assert again.stale_model and not again.fallback and again.current == good.current


def test_negative_friction_estimates_are_not_fed_forward() -> None:
    negative = AxisModel(0.026, -0.5, 0.2, -0.3, 0.1)
    floored = AxisModel(0.026, 0.0, 0.2, 0.0, 0.1)
    state, target = AxisState(0.0, 0.3), Target(0.0002, 0.3)
    assert step(HybridController(), target, state, negative).current == step(
        HybridController(), target, state, floored
    ).current


def test_a_clamped_alpha_is_reported() -> None:
    huge_unbalance = AxisModel(0.026, 0.05, 0.2, 0.15, 8.0)
    output = step(HybridController(), Target(-0.5), AxisState(0.0, 0.0), huge_unbalance)
    assert output.alpha_clamped and output.alpha > 0.0 and output.mode is ActiveLaw.SACCADE


def test_a_wrong_number_of_commands_in_flight_is_refused() -> None:
    with pytest.raises(ValueError, match="previous_commands must hold delay_samples=1 currents, got 2"):
        step(HybridController(), Target(0.0), previous=[0.0, 0.0])


# ---------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    "changes, message",
    [
        ({"sample_time": 0.0}, r"sample_time = 0.0 is out of range: allowed \[0.0001, 0.1\] s"),
        ({"delay_samples": -1}, r"delay_samples = -1 is out of range: allowed integers in \[0, 10\] samples"),
        ({"delay_samples": 1.5}, r"delay_samples = 1.5 is out of range: allowed integers in \[0, 10\] samples"),
        ({"switching_safety_factor": 1.0}, r"switching_safety_factor = 1.0 is out of range: allowed \[0.001, 0.999\]"),
        ({"damping": 1.0}, r"damping = 1.0 is out of range: allowed \[1.001, 10\]"),
        ({"inner_inertia_scale": math.nan}, r"inner_inertia_scale = nan is out of range: allowed \[0.001, 100\] s/"),
        ({"pursuit_threshold": 0.03, "saccade_threshold": 0.02},
         r"pursuit_threshold = 0.03 is out of range: allowed < saccade_threshold = 0.02 rad"),
        ({"control_mode": "fuzzy"}, r"control_mode = 'fuzzy' is out of range: allowed one of hybrid, paper, "),
    ],
)
def test_bad_configuration_is_refused_naming_field_value_and_range(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ControllerConfigError, match=message):
        HybridConfig(**changes)  # type: ignore[arg-type]


def test_control_mode_is_accepted_by_its_name() -> None:
    assert HybridConfig(control_mode="paper").control_mode is ControlMode.PAPER  # type: ignore[arg-type]


def test_the_core_imports_no_ros() -> None:
    code = (
        "import sys, gaze_control.core.control.hybrid, gaze_control.core.analysis.minimum_time; "
        "assert not any(m.startswith('rclpy') for m in sys.modules), 'rclpy imported'"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


# ---------------------------------------------------------------- a coarse encoder


def test_at_rest_within_half_a_count_the_law_holds_its_current_while_tau_d_drifts() -> None:
    """Stiction holds the axis and tau_d_hat is unobservable there: the terminal hold takes it as it was."""
    model, count = true_model(PLANTS["3c"]), 2.0 * math.pi / 4096
    goal = round(math.radians(10.0) / count) * count
    hold = 0.26  # [A] about what holds the axis there: in flight, it keeps the predicted state at rest

    def currents(config: HybridConfig) -> list[float]:
        controller = HybridController(config)
        return [controller.step(Target(math.radians(10.0)), AxisState(goal + 0.3 * count, 0.0, torque), model,
                                torque_constant=TORQUE_CONSTANT, max_current=MAX_CURRENT,
                                previous_commands=[hold]).current for torque in (0.0, 0.05, 0.1)]

    held = currents(HybridConfig(encoder_counts=4096))
    assert held[0] == held[1] == held[2]
    followed = currents(HybridConfig())  # 17 bits: 0.3 of a 12-bit count is many counts off
    assert followed[2] - followed[0] == pytest.approx(0.1 / TORQUE_CONSTANT, rel=0.2)


def coarse_encoder_readings(plant: str, counts: int, noise: float, goal: float) -> list[float]:
    """Encoder readings of -goal -> +goal at k = 100 and back at k = 700: encoder, filter and controller at `counts`."""
    axis = SimulatedAxis(AxisConfig(PLANTS[plant], MAX_CURRENT, counts, noise, -1.5708, 1.5708),
                         sample_time=SAMPLE_TIME, delay_samples=1, position=-goal)
    kalman = KalmanFilter(KalmanConfig(torque_constant=TORQUE_CONSTANT, encoder_counts=counts, position_noise=noise),
                          sample_time=SAMPLE_TIME)
    controller = HybridController(HybridConfig(encoder_counts=counts))
    model = true_model(PLANTS[plant])
    readings, previous = [], [0.0]
    for k in range(1200):
        target = Target(-goal if k < 100 or k >= 700 else goal)
        reading = axis.measure()
        state = kalman.step(k, reading, axis.applied_current, model)
        output = controller.step(target, state, model, torque_constant=TORQUE_CONSTANT, max_current=MAX_CURRENT,
                                 previous_commands=previous)
        previous = [output.current]
        axis.advance(output.current)
        readings.append(reading)
    return readings


@pytest.mark.parametrize(("plant", "counts", "noise", "goal_deg"), [
    ("3c", 4096, 0.0, 30.0), ("5c", 4096, 0.0, 30.0),
    # Aimed at the nearest count, 0.015 deg beyond the target, the axis overshot into the next one.
    ("3c", 8192, 0.0, 30.0), ("5c", 8192, 0.0, 30.0),
    # The nearest count to 30 deg is 0.015 deg above it and the next one out of the band: held at
    # that count's centre, the noise read it 2.7 % of the samples (on 3c the hold still hunts: 1.3x).
    ("5c", 8192, 2e-4, 30.0),
])
def test_a_coarse_encoder_reads_every_saccade_to_rest_in_the_band(plant: str, counts: int, noise: float,
                                                                   goal_deg: float) -> None:
    """12 and 13 bits (a count of 0.088, 0.044 deg) without noise; 13 bits with 2e-4 rad of noise."""
    goal = math.radians(goal_deg)
    readings = coarse_encoder_readings(plant, counts, noise, goal)
    bound = minimum_time(true_model(PLANTS[plant]), TORQUE_CONSTANT, MAX_CURRENT, -goal, goal)
    for start, sign in ((100, 1.0), (700, -1.0)):
        errors = [sign * (r - sign * goal) for r in readings[start:start + 600]]
        assert max(errors) <= SETTLE_BAND  # overshoot, as read
        outside = [k for k, e in enumerate(errors) if abs(e) > SETTLE_BAND]
        assert outside[-1] + 1 <= 1.06 * bound / SAMPLE_TIME  # settled for good, as read


@pytest.mark.parametrize(("counts", "goal_deg", "aim_counts"), [
    (4096, 10.0, 114.0),  # 113.8 counts: 114 alone is within 0.05 deg, its centre
    (4096, 20.0, 227.5),  # 227.6: 227 (-0.049 deg) and 228 (+0.039): their boundary
    (8192, 10.0, 227.5),  # 227.6: 227 and 228 again (a 13-bit count is half a 12-bit one)
    (8192, 20.0, 455.0),  # 455.1: 454, 455, 456: the middle one's centre
    (8192, 30.0, 682.5),  # 682.7: 682 and 683; the nearest, 683, leaves an overshoot half a count
    (64, 10.0, 2.0),  # no count within 0.05 deg: the nearest
])
def test_a_target_at_rest_is_aimed_at_the_middle_of_the_readings_within_the_tolerance(
        counts: int, goal_deg: float, aim_counts: float) -> None:
    count, tolerance = 2.0 * math.pi / counts, math.radians(0.05)
    aim = rest_aim(math.radians(goal_deg), count, tolerance)
    assert aim / count == pytest.approx(aim_counts, abs=1e-9)
    assert rest_aim(-math.radians(goal_deg), count, tolerance) == pytest.approx(-aim, abs=1e-15)


@pytest.mark.parametrize(("distance_deg", "speed", "differs"), [
    (0.09, 0.4, True),  # within the extra reach: braked on the terminal line
    (0.2, 1.0, True),  # beyond it: the outer line, moved out to meet the longer terminal part
    (0.07, 0.3, False),  # within the inner threshold once predicted over the delay: pursuit either way
])
def test_with_encoder_noise_the_terminal_line_reaches_five_sigma_farther(distance_deg: float, speed: float,
                                                                         differs: bool) -> None:
    """A reading shows the axis outside the band until it is a few sigma inside: those are braked harder too.

    The braking of a noisy encoder's controller is that of a noise-free one whose
    terminal_braking_distance is 5 sigma longer (2e-4 rad: 0.04 -> 0.097 deg).
    """
    noise, goal = 2e-4, math.radians(30.0)
    noisy = HybridController(HybridConfig(position_noise=noise))
    longer = HybridController(HybridConfig(terminal_braking_distance=math.radians(0.04) + 5.0 * noise))
    state = AxisState(goal - math.radians(distance_deg), speed)
    outputs = [step(c, Target(goal), state) for c in (noisy, longer, HybridController())]
    assert not outputs[0].saturated
    assert outputs[0].current == outputs[1].current
    assert (outputs[0].current != outputs[2].current) is differs


# ---------------------------------------------------------------- a torque step


def test_a_torque_step_late_in_the_braking_overshoots_at_most_a_tenth_of_a_degree() -> None:
    """1 N m pushing on 120 ms into -30 -> +30 deg on 3c, 25 ms before the end: the line's reserve must brake it.

    The drive is at full current within a few samples of the step, so what decides is the reserve
    braking_safety_factor leaves (0.85: 0.25 deg). Kalman filter, true model (tau_d takes the step).
    """
    plant, goal = PLANTS["3c"], math.radians(30.0)
    axis = SimulatedAxis(AxisConfig(plant, MAX_CURRENT, 2**17, 0.0, -1.5708, 1.5708), sample_time=SAMPLE_TIME,
                         delay_samples=1, position=-goal)
    kalman = KalmanFilter(KalmanConfig(torque_constant=TORQUE_CONSTANT), sample_time=SAMPLE_TIME)
    controller, model = HybridController(), true_model(plant)
    readings, previous = [], [0.0]
    for k in range(500):
        if k == 220:
            axis.reconfigure(AxisConfig(plant.with_changes(external_torque=-1.0), MAX_CURRENT, 2**17, 0.0,
                                        -1.5708, 1.5708))
        reading = axis.measure()
        state = kalman.step(k, reading, axis.applied_current, model)
        output = controller.step(Target(-goal if k < 100 else goal), state, model, torque_constant=TORQUE_CONSTANT,
                                 max_current=MAX_CURRENT, previous_commands=previous)
        previous = [output.current]
        axis.advance(output.current)
        readings.append(reading)
    assert max(readings) - goal <= math.radians(0.1)
    assert abs(readings[-1] - goal) <= SETTLE_BAND
