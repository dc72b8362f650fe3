"""Hybrid adaptive control of one axis: saccades by sliding mode, pursuit by state space (ROS-free).

One `HybridController` per axis, one `step` per sample. At sample k it gets the state estimate for
t_k and the currents it already sent that have not acted yet (with the default one sample of
actuation delay: command_{k-1}, acting over (t_k, t_k+1]); the current it returns acts over
(t_k+1, t_k+2].

Control modes:
  paper         the paper read literally: V-C hysteresis on |phi_ref - phi_hat|, sliding mode
                (22)/(38)/(39) on the present estimate, state-space (17)-(21) with sgn(phi_dot_hat).
  state_space   the paper's baseline, state-space control only.
  sliding_mode  the paper's sliding mode only.
  hybrid        (default) the paper's structure made to work with a delayed actuator:
                - the state is predicted over the delay with the estimated model and the known
                  commands in flight, so each law acts on the state its current will meet;
                - the saccade law aims at the switching line (38) one sample ahead and saturates
                  into (22) only while the line is out of reach, so it brakes along the line with
                  the equivalent current instead of chattering around it, down to rest; within
                  terminal_braking_distance of the target the line brakes with less reserve
                  (sliding_mode.terminal_line_reaching_acceleration), where a torque step has
                  little braking left to spoil;
                - alpha counts friction as the braking help it is (sliding_mode.braking_switching_gain),
                  which moves the line towards the time-optimal one;
                - pursuit takes over only once error AND relative speed are small, i.e. in a state
                  the stiff inner state-space law holds without overshoot;
                - Coulomb feedforward follows a softened sign of the motion the law asks for, not
                  sgn(phi_dot_hat), whose sign is noise at rest;
                - a target given frame by frame as position plus rate is followed along the curve
                  the frames sample (ReferenceCurve), with its acceleration fed forward, J_hat
                  phi_ddot_ref / k_m, in the pursuit law (19).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum, IntEnum
from typing import NamedTuple

from gaze_control.core.control.rest_refinement import RestRefinement
from gaze_control.core.control.sliding_mode import (
    SwitchingGain,
    braking_switching_gain,
    sliding_mode_current,
    sliding_variable,
    switching_gain,
    terminal_line_reaching_acceleration,
)
from gaze_control.core.control.state_space import (
    StateSpaceGains,
    natural_frequency,
    state_space_current,
    state_space_gains,
)
from gaze_control.core.encoder import ReadableSpan, readable_span
from gaze_control.core.model import (
    DELAY_SAMPLES,
    ENCODER_COUNTS,
    POSITION_NOISE,
    SAMPLE_TIME,
    AxisModel,
    axis_torque,
    current_for_torque,
    disturbance_feedforward,
)
from gaze_msgs_py.errors import ParameterValueError
from gaze_msgs_py.ranges import Range, check_fields, out_of_range
from gaze_msgs_py.wire import StateLike

__all__ = [
    "ActiveLaw",
    "AxisState",
    "ControlMode",
    "ControlOutput",
    "ControllerConfigError",
    "HYBRID_RANGES",
    "HybridConfig",
    "HybridController",
    "ReferenceCurve",
    "rest_aim",
    "SaccadeSwitch",
    "StateLike",
    "Target",
    "predict_state",
]


# The terminal hold's refinement of a resting axis (rest_refinement.RestRefinement): samples the
# hold's damping gets to stop the axis, samples between verdicts, standard errors of a verdict,
# the share of the offset a pulse moves, pulses per target, and the speed beyond which the hold
# lets go, in handover speeds.
_REST_SETTLE = 6
_REST_WINDOW = 5
_REST_CONFIDENCE = 3.0
_REST_SHARE = 0.7
_REST_PULSES = 5
_REST_SPEED_FACTOR = 3.0
# How far [position-noise sigmas] beyond terminal_braking_distance the terminal line reaches with a
# noisy encoder (HybridController._terminal_distance).
_TERMINAL_NOISE_REACH = 5.0


class ControllerConfigError(ParameterValueError):
    """A controller configuration value outside its allowed range."""


class ControlMode(str, Enum):
    """Which laws the controller runs (module docstring)."""

    HYBRID = "hybrid"
    PAPER = "paper"
    STATE_SPACE = "state_space"
    SLIDING_MODE = "sliding_mode"


class ActiveLaw(IntEnum):
    """The law that produced a command; its value is the wire's controller mode."""

    PURSUIT = 0  # state-space control
    SACCADE = 1  # sliding-mode control


@dataclass(frozen=True)
class HybridConfig:
    """Tuning of one axis' controller; every value is checked against HYBRID_RANGES on construction."""

    control_mode: ControlMode = ControlMode.HYBRID
    sample_time: float = 0.001  # T [s]
    delay_samples: int = 1  # actuation delay the prediction covers [samples] (hybrid)
    saccade_threshold: float = math.radians(1.0)  # eps_u of V-C [rad] (paper, sliding_mode)
    # eps_u of the hybrid [rad]: its saccade law is the faster one down to steps of about a settle
    # band (a linear law took 1.8-2.2x the bound for 0.4-1 deg), so it starts saccades from there.
    inner_saccade_threshold: float = math.radians(0.06)
    pursuit_threshold: float = math.radians(0.02)  # eps_l of V-C [rad]
    handover_speed: float = 0.05  # |phi_dot - phi_dot_ref| below which pursuit may take over [rad/s] (hybrid)
    switching_safety_factor: float = 0.85  # eta of (39): the share of the braking torque the line uses (paper)
    # eta of the hybrid's braking line (braking_switching_gain). The share it leaves is the reserve
    # for a torque the estimates do not hold yet: 1 N m stepping on late in the braking of a 60 deg
    # saccade (a fifth of k_m I_max on the reference heads) has the drive brake at full current
    # within 3 ms, so what overshoots is what the reserve lacks (measured, true model: eta 0.85
    # 0.25 deg, 0.84 0.17, 0.83 0.15, 0.82 0.07), for 1 % more settle time (1.037 -> 1.047x).
    braking_safety_factor: float = 0.82
    # eta of the braking line within terminal_braking_distance of a target (hybrid,
    # terminal_line_reaching_acceleration): the last 0.04 deg braked at 0.95 of the estimated torque
    # take the sample the 30 deg saccades lost at 1.05-1.06x (sweep.py: given the true state, 13 -> 5
    # of 144 fail at 12-14 bits); the outer line moves out by 0.0063 deg for it. 0.999 overshot a
    # 13-bit 30 deg saccade into the next count (test_hybrid); a 1 N m step late in the braking
    # overshoots 0.116 deg at worst over the step's time on 3c (0.114 before, 0.081 at 120 ms).
    terminal_braking_safety_factor: float = 0.95
    # [rad]; with encoder noise the terminal part reaches 5 sigma farther (HybridController).
    terminal_braking_distance: float = math.radians(0.04)
    min_switching_gain_fraction: float = 0.05  # floor of alpha, as a fraction of 2 K / J_hat
    damping: float = 1.2  # zeta of (20), (21)
    pursuit_inertia_scale: float = 0.3  # lambda of (21) [s/sqrt(kg m^2)] (paper, state_space)
    inner_inertia_scale: float = 0.12  # lambda of (21) for the stiff inner law [s/sqrt(kg m^2)] (hybrid)
    coulomb_sign_width: float = 0.02  # speed over which the Coulomb feedforward fades in [rad/s] (hybrid)
    friction_braking_share: float = 0.5  # share of the estimated friction alpha counts as braking help (hybrid)
    # Counts per revolution of the joint's encoder, the driver's (hybrid): one count q is the least
    # position error the loop can see, so the thresholds are at least a few of it and a target at
    # rest is held where the readings within rest_tolerance are safest (rest_aim, HybridController "Encoder").
    encoder_counts: int = 2**17
    # How close to a target at rest its readings must stay [rad] (hybrid): the suite's settle band
    # (core.analysis.saccade_metrics.SETTLE_BAND). The axis is aimed at the middle of the readings
    # within it (rest_aim), where position noise is least likely to show one outside.
    rest_tolerance: float = math.radians(0.05)
    # Std of the encoder's position noise [rad], the driver's (hybrid): with noise, the terminal
    # hold averages the readings of the resting axis and moves it to its aim (rest_refinement).
    position_noise: float = 0.0

    def __post_init__(self) -> None:
        try:
            ControlMode(self.control_mode)
        except ValueError:
            modes = ", ".join(m.value for m in ControlMode)
            raise out_of_range("control_mode", self.control_mode, f"one of {modes}", ControllerConfigError) from None
        object.__setattr__(self, "control_mode", ControlMode(self.control_mode))
        check_fields(self, HYBRID_RANGES, error=ControllerConfigError)
        for name in ("saccade_threshold", "inner_saccade_threshold"):
            if not self.pursuit_threshold < getattr(self, name):
                allowed = f"< {name} = {getattr(self, name):g} rad"
                raise out_of_range("pursuit_threshold", self.pursuit_threshold, allowed, ControllerConfigError)


# The range of each field of HybridConfig; the controller node's schema takes its ranges from here.
HYBRID_RANGES = {
    "sample_time": SAMPLE_TIME,
    "delay_samples": DELAY_SAMPLES,
    "saccade_threshold": Range(1e-6, math.pi, "rad"),
    "inner_saccade_threshold": Range(1e-6, math.pi, "rad"),
    "pursuit_threshold": Range(1e-7, math.pi, "rad"),
    "handover_speed": Range(1e-6, 100.0, "rad/s"),
    "switching_safety_factor": Range(1e-3, 0.999),
    "braking_safety_factor": Range(1e-3, 0.999),
    "terminal_braking_safety_factor": Range(1e-3, 0.999),
    "terminal_braking_distance": Range(0.0, math.pi, "rad"),
    "min_switching_gain_fraction": Range(1e-4, 0.999),
    "damping": Range(1.001, 10.0),
    "pursuit_inertia_scale": Range(1e-3, 100.0, "s/sqrt(kg m^2)"),
    "inner_inertia_scale": Range(1e-3, 100.0, "s/sqrt(kg m^2)"),
    "coulomb_sign_width": Range(0.0, 10.0, "rad/s"),
    "friction_braking_share": Range(0.0, 1.0),
    "encoder_counts": ENCODER_COUNTS,
    "rest_tolerance": Range(0.0, math.pi, "rad"),
    "position_noise": POSITION_NOISE,
}


# Target, AxisState and ControlOutput are tuples, not frozen dataclasses: several are built a joint
# every sample, and a tuple is built 3x faster (1.4 against 4-5 us for ten fields, loaded machine).
class Target(NamedTuple):
    """The gaze target of one axis at one sample."""

    position: float  # phi_ref [rad]
    rate: float = 0.0  # phi_dot_ref [rad/s]
    # [s] since the instant position and rate were given for (a frame's stamp, between samples
    # too); position has been moved on by rate * age along the ramp (hybrid: ReferenceCurve).
    age: float = 0.0


class AxisState(NamedTuple):
    """State (estimate) of one axis at one sample instant."""

    position: float  # phi_hat [rad]
    velocity: float  # phi_dot_hat [rad/s]
    disturbance_torque: float = 0.0  # tau_d_hat of (12) [N m]


class ControlOutput(NamedTuple):
    """One sample's command and what produced it."""

    current: float  # command [A], within [-max_current, max_current], never NaN
    mode: ActiveLaw  # law that produced it
    sliding_variable: float  # s of (38) [rad^2/s^2] for the state the laws acted on (0 on fallback)
    alpha: float  # switching gain of (38) [rad/s^2] (0 on fallback)
    saturated: bool  # the law asked for more than max_current
    alpha_clamped: bool  # alpha fell below its floor and was raised to it
    stale_model: bool  # the model given was unusable, the last usable one was used
    fallback: bool  # inputs unusable: the safe 0 A was returned


class SaccadeSwitch:
    """Hysteresis of V-C on the position error, optionally also requiring a small relative speed."""

    def __init__(self, saccade_threshold: float, pursuit_threshold: float, handover_speed: float = math.inf) -> None:
        self.saccade_threshold = saccade_threshold
        self.pursuit_threshold = pursuit_threshold
        self.handover_speed = handover_speed
        self.saccade = False

    def update(self, position_error: float, relative_speed: float = 0.0) -> bool:
        """Feed |phi_ref - phi| [rad] and |phi_dot - phi_dot_ref| [rad/s]; True while a saccade runs."""
        error = abs(position_error)
        if error > self.saccade_threshold:
            self.saccade = True
        elif error < self.pursuit_threshold and abs(relative_speed) < self.handover_speed:
            self.saccade = False
        return self.saccade


def predict_state(
    state: StateLike, model: AxisModel, torque_constant: float, currents: Sequence[float], sample_time: float
) -> AxisState:
    """The state after `currents` [A] were each held for one sample, by the estimated model (5).

    Coulomb friction is taken implicitly (it opposes the velocity at the end of the step and
    cannot reverse it), so a state at rest stays at rest under a current within the stiction.
    """
    position, velocity = state.position, state.velocity
    stiction_step = model.coulomb_friction * sample_time / model.inertia
    for current in currents:
        torque = axis_torque(model, torque_constant, current, position, velocity, 0.0, state.disturbance_torque)
        free_velocity = velocity + torque * sample_time / model.inertia
        new_velocity = free_velocity - math.copysign(min(abs(free_velocity), stiction_step), free_velocity)
        position += 0.5 * (velocity + new_velocity) * sample_time
        velocity = new_velocity
    return AxisState(position, velocity, state.disturbance_torque)


def rest_aim(target: float, count: float, tolerance: float) -> float:
    """Where to hold an axis whose target rests at `target` [rad], read by an encoder of count `count` [rad].

    The positions that read within `tolerance` of the target span [k_lo q - q / 2, k_hi q + q / 2]
    (core.encoder.readable_span), and its middle is the farthest from a reading outside: the centre
    of a count, or the boundary of two. Held at the nearest count's
    centre instead, position noise shows a reading outside once that centre is within a few sigma
    of the span's end (13 bits, a count of 0.044 deg, and 2e-4 rad of noise read outside a 0.05 deg
    band 2.7 % of the samples there, against 0.006 % at the middle), and without noise an overshoot
    has as little as half a count to spend (13 bits, -30 deg: aimed at -683, the axis read -684).
    Without noise the axis comes to rest on either side of a boundary aim, half a count from
    either reading, where the terminal hold keeps the law from hunting across it
    (HybridController). No count within tolerance: the nearest one.
    """
    span = readable_span(target, count, tolerance)
    return round(target / count) * count if span is None else span.middle


def _current_for_acceleration(
    model: AxisModel, torque_constant: float, state: StateLike, acceleration: float, sample_time: float
) -> float:
    """The current [A] that gives `acceleration` from `state` over the next sample, by model (5)."""
    mid_velocity = state.velocity + 0.5 * acceleration * sample_time
    coulomb_direction = _soft_sign(mid_velocity, 0.0)
    return current_for_torque(model, torque_constant, model.inertia * acceleration, state.position, mid_velocity,
                              coulomb_direction, state.disturbance_torque)


def _soft_sign(value: float, width: float) -> float:
    if width <= 0.0:
        return math.copysign(1.0, value) if value != 0.0 else 0.0
    return max(-1.0, min(1.0, value / width))


def _finite(*values: float) -> bool:
    return all(map(math.isfinite, values))  # no generator: three calls a sample


def _usable(model: AxisModel) -> AxisModel | None:
    """The model with friction estimates floored at 0 (a negative one would push the wrong way)."""
    if not model.is_valid():
        return None
    if model.viscous_friction >= 0.0 and model.coulomb_friction >= 0.0:
        return model
    return AxisModel(
        model.inertia,
        max(0.0, model.viscous_friction),
        model.spring,
        max(0.0, model.coulomb_friction),
        model.unbalance_torque,
    )


class _Situation(NamedTuple):
    """What the laws act on: state and target when the new current starts to act (hybrid), or now."""

    state: StateLike
    target: Target
    position_error: float  # e1 of (25) [rad]
    line_velocity: float  # e2 of (25): phi_dot, or phi_dot - phi_dot_ref in the target's frame [rad/s]
    gain: SwitchingGain
    acceleration: float = 0.0  # phi_ddot_ref [rad/s^2] (hybrid)


class _LawOutput(NamedTuple):
    current: float  # [A], unsaturated
    law: ActiveLaw
    sliding_variable: float
    gain: SwitchingGain


class ReferenceCurve:
    """The motion a target stream samples, frame by frame, beyond the ramp between frames (hybrid).

    A tracker publishes position and rate at its frame rate, and the target is a ramp in between,
    which lags a curving motion by a tau^2 / 2 after tau into a frame. The rates of successive
    frames give the acceleration (their change over the interval, that of mid-interval) and its
    change the jerk, so the acceleration at the new frame and the curve the ramp should bend along.
    Rates, not positions, and the frames' own instants (now less Target.age), not the samples they
    act at: a frame falls between samples (30 Hz on a 1 ms grid), and the intervals between the
    samples, 33 or 34, would alternate the acceleration by 3 %. Only within a stream of frames
    (intervals of about the same length): the first frame of a motion from a hold is a step of the
    rate. A target that jumps off the ramp (a new saccade target) has none; nor does one whose
    rate stopped changing for two frame intervals. The bend is extrapolated at most one interval
    ahead of its frame.
    """

    def __init__(self, sample_time: float, jump: float) -> None:
        self._sample_time = sample_time
        self._jump = jump
        self._last: Target | None = None  # at the sample the present frame began
        self._since = 0  # samples since the present frame began
        self._interval = 0  # samples between the last two frames
        self._span = 0.0  # [s] between the last two frames' instants
        self._mid_acceleration: float | None = None  # [rad/s^2] over the last interval
        self._acceleration = 0.0  # [rad/s^2] at the present frame's instant
        self._jerk = 0.0  # [rad/s^3]

    def update(self, target: Target) -> None:
        """Feed the target of this sample (position, rate as the ramp gives them, and its age)."""
        self._since += 1
        last = self._last
        if last is None or target.rate != last.rate:
            in_stream = last is not None and abs(self._since - self._interval) <= max(1, self._interval // 2)
            span = self._since * self._sample_time - target.age + (0.0 if last is None else last.age)
            # A frame stamped at or before the last one's instant (a repeated or out-of-order stamp)
            # has no interval to fit over.
            if last is not None and in_stream and span >= 0.5 * self._sample_time:
                self._fit(last, target, span)
            else:
                self._forget()
            self._interval, self._since, self._span = self._since, 0, span
            self._last = target
        elif self._since > 2 * self._interval:
            self._forget()

    def _forget(self) -> None:
        self._mid_acceleration = None
        self._acceleration = self._jerk = 0.0

    def _fit(self, last: Target, now: Target, interval: float) -> None:
        # The frames' own positions: each ramp moved its frame on by rate * age.
        moved = (now.position - now.rate * now.age) - (last.position - last.rate * last.age)
        if abs(moved - 0.5 * (last.rate + now.rate) * interval) >= self._jump:
            self._forget()
            return
        mid = (now.rate - last.rate) / interval
        self._jerk = 0.0 if self._mid_acceleration is None else (mid - self._mid_acceleration) / interval
        self._acceleration = mid + 0.5 * self._jerk * interval
        self._mid_acceleration = mid

    def bend(self, lead: float) -> tuple[float, float, float]:
        """Position [rad] and rate [rad/s] beyond the ramp, and phi_ddot_ref [rad/s^2], `lead` [s] from now."""
        # From the frame's arrival, not its instant: bending over a tracker's latency too (40 ms, more
        # than a frame interval) extrapolates a fitted acceleration that far and swings (2.5-5.6 px
        # RMS on the vision sweep against 1.4).
        age = min(self._since * self._sample_time + lead, self._span)
        a, j = self._acceleration, self._jerk
        return a * age**2 / 2.0 + j * age**3 / 6.0, a * age + j * age**2 / 2.0, a + j * age


class HybridController:
    """The per-axis controller: config once, then `step` every sample.

    Encoder (hybrid): positions within one count q read the same, so the estimate of a resting
    axis is the count's centre whatever the true position in it, and a 12-bit count (0.088 deg)
    is wider than a settle band. Hence: a target at rest is aimed at where the encoder reads it
    best, the middle of the readings within rest_tolerance of it (rest_aim); eps_u is at
    least 2 q and eps_l at least q / 2, so that one count of error does not start a saccade and
    pursuit can take over at all; and once pursuit holds the axis within half a count at rest
    (the terminal hold), the position error is taken as 0 and tau_d as its value on entry. There
    stiction holds whatever the law asks within tau_c, no motion shows, and tau_d, unobservable,
    drifts on its ramp state (14) (measured: 1.2 N m/s) until the law breaks the axis loose; the
    law keeps its damping, so the axis comes to rest wherever in the count it is.
    """

    def __init__(self, config: HybridConfig | None = None) -> None:
        self.config = config or HybridConfig()
        cfg = self.config
        self._literal = cfg.control_mode is not ControlMode.HYBRID
        self._count = 2.0 * math.pi / cfg.encoder_counts  # q [rad]
        # Half a count and a millionth: an aim on a count boundary is half a count from either reading.
        self._hold_error = 0.5 * self._count * (1.0 + 1e-6)
        self._switch = SaccadeSwitch(
            cfg.saccade_threshold if self._literal else max(cfg.inner_saccade_threshold, 2.0 * self._count),
            cfg.pursuit_threshold if self._literal else max(cfg.pursuit_threshold, self._hold_error),
            math.inf if self._literal else cfg.handover_speed,
        )
        self._held_disturbance: float | None = None  # tau_d_hat [N m] of the terminal hold, None outside it
        self._span: ReadableSpan | None = None  # the readings within rest_tolerance of a target at rest
        self._refinement = RestRefinement(self._count, cfg.position_noise, settle=_REST_SETTLE, window=_REST_WINDOW,
                                          confidence=_REST_CONFIDENCE, share=_REST_SHARE, max_pulses=_REST_PULSES,
                                          speed=_REST_SPEED_FACTOR * cfg.handover_speed)
        self._inertia_scale = cfg.pursuit_inertia_scale if self._literal else cfg.inner_inertia_scale
        # A noisy reading can still show the axis outside the band until it is a few sigma inside it,
        # so the band entry is the approach's last band + a few sigma, and braking those at the
        # terminal rate too brings it forward: 2e-4 rad (0.0115 deg) of noise, 0.04 -> 0.097 deg,
        # fails at 14-20 bits 51 -> 36 of 672 (sweep.py); without noise the line is unchanged.
        self._terminal_distance = cfg.terminal_braking_distance + _TERMINAL_NOISE_REACH * cfg.position_noise
        self._last_usable_model: AxisModel | None = None
        self._reference = ReferenceCurve(cfg.sample_time, cfg.saccade_threshold)
        self._gains: tuple[AxisModel, float, StateSpaceGains] | None = None  # the pursuit gains of the last model
        # The last target at rest: its position, the readable span and the aim there (rest_aim).
        self._rest: tuple[float, ReadableSpan | None, Target] | None = None

    def reset(self) -> None:
        """Forget the hysteresis state, the last usable model and the target's curve (e.g. after a camera swap)."""
        self._switch.saccade = False
        self._held_disturbance = None
        self._refinement.stop()
        self._last_usable_model = None
        self._reference = ReferenceCurve(self.config.sample_time, self.config.saccade_threshold)

    def step(
        self,
        target: Target,
        state: StateLike,
        model: AxisModel,
        *,
        torque_constant: float,
        max_current: float,
        previous_commands: Sequence[float],
    ) -> ControlOutput:
        """One sample. previous_commands: the last `delay_samples` commands sent, oldest first [A]."""
        if len(previous_commands) != self.config.delay_samples:
            raise ValueError(
                f"previous_commands must hold delay_samples={self.config.delay_samples} currents, "
                f"got {len(previous_commands)}"
            )
        usable = _usable(model)
        stale = usable is None and self._last_usable_model is not None
        self._last_usable_model = usable or self._last_usable_model
        model_used = self._last_usable_model
        inputs_ok = (
            _finite(target.position, target.rate, state.position, state.velocity, state.disturbance_torque)
            and _finite(torque_constant, max_current, *previous_commands)
            and torque_constant > 0.0
            and max_current > 0.0
        )
        if model_used is None or not inputs_ok:
            return _safe_output(self._switch.saccade)
        cfg = self.config
        if not self._literal:
            self._reference.update(target)
            if target.rate == 0.0:  # at rest: where the encoder reads it best (class docstring)
                rest = self._rest
                if rest is None or rest[0] != target.position:  # a target holds for many samples
                    rest = self._rest = (target.position, readable_span(target.position, self._count,
                                                                        cfg.rest_tolerance),
                                         Target(rest_aim(target.position, self._count, cfg.rest_tolerance)))
                if self._refinement.enabled:
                    self._span = rest[1]
                target = rest[2]
        out = self._control(target, state, model_used, torque_constant, max_current, previous_commands)
        if not _finite(out.current, out.sliding_variable, out.gain.value):
            return _safe_output(self._switch.saccade)
        # In field order (current, mode, sliding_variable, alpha, saturated, alpha_clamped, stale_model,
        # fallback), not by keyword: a NamedTuple's keywords take about three times as long.
        return ControlOutput(max(-max_current, min(max_current, out.current)), out.law, out.sliding_variable,
                             out.gain.value, abs(out.current) > max_current, out.gain.clamped, stale, False)

    def _control(
        self,
        target: Target,
        state: StateLike,
        model: AxisModel,
        torque_constant: float,
        max_current: float,
        previous_commands: Sequence[float],
    ) -> _LawOutput:
        now = self._situation(target, state, model, torque_constant * max_current, torque_constant, previous_commands)
        sliding = sliding_variable(now.gain.value, now.position_error, now.line_velocity)  # (38)
        law = self._choose_law(now.position_error, now.line_velocity)
        if law is ActiveLaw.SACCADE:
            current = self._saccade_current(now, model, torque_constant, max_current, sliding)
        else:
            held, pulse = self._terminal_hold(now, model, torque_constant, max_current)
            current = self._pursuit_current(held, model, torque_constant) + pulse
        if law is ActiveLaw.SACCADE:
            self._held_disturbance = None
        return _LawOutput(current, law, sliding, now.gain)

    def _terminal_hold(self, now: _Situation, model: AxisModel, torque_constant: float,
                       max_current: float) -> tuple[_Situation, float]:
        """Pursuit of a target at rest, within half a count of it and slow: e = 0, tau_d held (class docstring).

        With a noisy encoder the hold also refines where the axis rests (RestRefinement): the
        situation the law acts on, and a pulse to add to its current [A].
        """
        aim, state = now.target.position, now.state
        at_rest = not self._literal and now.target.rate == 0.0
        span = self._span if at_rest and self._refinement.enabled else None
        resting = at_rest and (
            (abs(now.position_error) <= self._hold_error and abs(state.velocity) < self.config.handover_speed)
            or (span is not None and self._refinement.holds(aim, span, state.position, state.velocity)))
        if not resting:
            self._held_disturbance = None
            self._refinement.stop()
            return now, 0.0
        if self._held_disturbance is None:
            self._held_disturbance = state.disturbance_torque
        pulse = 0.0
        if span is not None:
            pulse = self._refinement.step(aim, span, state.position, model, torque_constant,
                                          self.config.sample_time, max_current)
        velocity = 0.0 if span is not None and self._refinement.settled else state.velocity
        held = _Situation(AxisState(aim, velocity, self._held_disturbance), now.target, 0.0, now.line_velocity,
                          now.gain, now.acceleration)  # not _replace: 2-3x as long
        return held, pulse

    def _situation(
        self,
        target: Target,
        state: StateLike,
        model: AxisModel,
        max_torque: float,
        torque_constant: float,
        previous_commands: Sequence[float],
    ) -> _Situation:
        cfg = self.config
        if self._literal:
            gain = switching_gain(  # (39)
                model,
                max_torque,
                position=state.position,
                target=target.position,
                safety_factor=cfg.switching_safety_factor,
                min_fraction=cfg.min_switching_gain_fraction,
            )
            return _Situation(state, target, state.position - target.position, state.velocity, gain)
        # The current computed now starts to act once the commands in flight have: predict to then.
        predicted = predict_state(state, model, torque_constant, previous_commands, cfg.sample_time)
        # Ahead to when the current acts, along the curve the frames sample, not along the ramp.
        lead = cfg.delay_samples * cfg.sample_time
        bend, bend_rate, acceleration = self._reference.bend(lead)
        ahead = Target(target.position + target.rate * lead + bend, target.rate + bend_rate)
        gain = braking_switching_gain(
            model,
            max_torque,
            position=predicted.position,
            target=ahead.position,
            speed=predicted.velocity,
            safety_factor=cfg.braking_safety_factor,
            min_fraction=cfg.min_switching_gain_fraction,
            friction_share=cfg.friction_braking_share,
            disturbance=predicted.disturbance_torque,
        )
        # The line is drawn in the target's frame, so that a ramping target is met at its speed.
        return _Situation(predicted, ahead, predicted.position - ahead.position, predicted.velocity - ahead.rate, gain,
                          acceleration)

    def _choose_law(self, position_error: float, relative_speed: float) -> ActiveLaw:
        mode = self.config.control_mode
        if mode is ControlMode.STATE_SPACE:
            return ActiveLaw.PURSUIT
        if mode is ControlMode.SLIDING_MODE:
            return ActiveLaw.SACCADE
        return ActiveLaw.SACCADE if self._switch.update(position_error, relative_speed) else ActiveLaw.PURSUIT

    def _saccade_current(
        self, now: _Situation, model: AxisModel, torque_constant: float, max_current: float, sliding: float
    ) -> float:
        if self._literal:
            return sliding_mode_current(sliding, max_current)  # (22)
        cfg = self.config
        sample_time = cfg.sample_time
        terminal_alpha = now.gain.value * cfg.terminal_braking_safety_factor / cfg.braking_safety_factor
        acceleration = terminal_line_reaching_acceleration(
            now.gain.value, terminal_alpha, self._terminal_distance, now.position_error, now.line_velocity,
            sample_time)
        return _current_for_acceleration(model, torque_constant, now.state, acceleration, sample_time)

    def _pursuit_gains(self, model: AxisModel, torque_constant: float) -> StateSpaceGains:
        """(18), (20), (21) for `model`: computed once per model object (a model holds for estimates_period samples)."""
        cached = self._gains
        if cached is not None and cached[0] is model and cached[1] == torque_constant:
            return cached[2]
        damping = self.config.damping
        omega = natural_frequency(model.inertia, self._inertia_scale, damping)  # (21)
        gains = state_space_gains(model, torque_constant, omega, damping)  # (18), (20)
        self._gains = (model, torque_constant, gains)
        return gains

    def _pursuit_current(self, now: _Situation, model: AxisModel, torque_constant: float) -> float:
        cfg = self.config
        gains = self._pursuit_gains(model, torque_constant)
        omega = gains.natural_frequency
        if self._literal:
            coulomb_direction = _soft_sign(now.state.velocity, 0.0)  # sgn(phi_dot_hat) of (19)
        else:
            # The motion the law asks for (target rate plus the loop's closing speed): unlike
            # phi_dot_hat it has a sign at rest, the one stiction resists.
            asked_velocity = now.target.rate - omega / (2.0 * cfg.damping) * now.position_error
            coulomb_direction = _soft_sign(asked_velocity, cfg.coulomb_sign_width)
        return state_space_current(  # (19)
            gains,
            target_position=now.target.position,
            target_rate=now.target.rate,
            position=now.state.position,
            velocity=now.state.velocity,
            disturbance_torque=now.state.disturbance_torque,
            torque_constant=torque_constant,
            feedforward=disturbance_feedforward(model, torque_constant, now.state.position, coulomb_direction)  # (9)
            + model.inertia * now.acceleration / torque_constant,
        )


def _safe_output(saccade: bool) -> ControlOutput:
    return ControlOutput(
        current=0.0,
        mode=ActiveLaw.SACCADE if saccade else ActiveLaw.PURSUIT,
        sliding_variable=0.0,
        alpha=0.0,
        saturated=False,
        alpha_clamped=False,
        stale_model=False,
        fallback=True,
    )
