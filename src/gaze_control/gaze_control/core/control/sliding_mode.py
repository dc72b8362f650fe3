"""Sliding-mode control of one axis with the adaptive switching line, eqs. (22), (38), (39) (ROS-free).

    s = alpha (phi - phi_ref) + |phi_dot| phi_dot                                           (38)
    alpha = eta (2 / J_hat) (K - c_hat phi sgn(phi - phi_ref) - |tau_u_hat|),  K = k_m I_max  (39)

s = 0 is the trajectory that brakes at the constant rate alpha / 2 onto the target; eta < 1 keeps
a share of the torque in reserve for disturbances. The paper's law is (22) on (38), (39); the
hybrid controller uses `braking_switching_gain` and `line_reaching_acceleration` instead, which
brake along the line rather than chatter about it. Angles in rad, currents in A.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from gaze_control.core.model import AxisModel

__all__ = [
    "SwitchingGain",
    "braking_switching_gain",
    "line_reaching_acceleration",
    "sliding_mode_current",
    "sliding_variable",
    "switching_gain",
    "terminal_line_reaching_acceleration",
]


class SwitchingGain(NamedTuple):  # not a frozen dataclass: one a joint every sample, and a tuple is built 3x faster
    """The switching gain alpha and whether its floor was hit."""

    value: float  # alpha [rad/s^2]
    clamped: bool  # (39) fell below the floor (e.g. a spring or unbalance estimate beyond K)


def switching_gain(
    model: AxisModel,
    max_torque: float,
    *,
    position: float,
    target: float,
    safety_factor: float,
    min_fraction: float,
) -> SwitchingGain:
    """The switching gain alpha of (39), floored at min_fraction of the double integrator's time-optimal 2K/J_hat."""
    spring_torque = model.spring * position * math.copysign(1.0, position - target)
    bound = 2.0 / model.inertia * (max_torque - spring_torque - abs(model.unbalance_torque))
    return _floored(safety_factor * bound, min_fraction * 2.0 * max_torque / model.inertia)


def braking_switching_gain(
    model: AxisModel,
    max_torque: float,
    *,
    position: float,
    target: float,
    speed: float,
    safety_factor: float,
    min_fraction: float,
    friction_share: float = 1.0,
    disturbance: float = 0.0,
) -> SwitchingGain:
    """The switching gain alpha from the estimated braking torque, not from (39)'s bound of it.

    (29) neglects the friction f because it never hinders braking; counted as the help it is
    (tau_c + d |phi_dot|), and with h at its value -tau_u cos(phi) instead of its bound, the line
    moves towards the time-optimal one. alpha then falls with the speed while braking, which asks
    for a few per cent more than alpha / 2 and is what the safety factor must leave room for.
    The disturbance estimate tau_d (`disturbance`) counts only where it hinders braking: an error
    in J_hat shows in it as a torque that follows the current with the filter's lag, so at the
    switch it would still claim help that has just turned into hindrance; a real hindrance (an
    external torque pushing on towards the target) must be braked against, beyond eta's reserve.
    `friction_share` of the friction is counted: right after a payload change the estimator has
    seen only full-current acceleration, where J and tau_c are one direction of the data and
    their split is poor (measured on 3c -> 5c: J_hat 10 % low, tau_c_hat 0.56 for 0.20 N m);
    counting all of that tau_c_hat as help overshot the first saccade by 0.9 deg.
    """
    direction = math.copysign(1.0, position - target)
    helping = friction_share * (model.coulomb_friction + model.viscous_friction * abs(speed))
    hindering = (model.spring * position + model.unbalance_torque * math.cos(position)) * direction
    hindering += max(0.0, disturbance * direction)  # (12): tau_d acts like the spring and unbalance
    alpha = safety_factor * 2.0 / model.inertia * (max_torque + helping - hindering)
    return _floored(alpha, min_fraction * 2.0 * max_torque / model.inertia)


def _floored(alpha: float, floor: float) -> SwitchingGain:
    # A non-positive alpha would turn the line into one that never reaches the target.
    if not alpha >= floor:
        return SwitchingGain(floor, True)
    return SwitchingGain(alpha, False)


def sliding_variable(alpha: float, position_error: float, velocity: float) -> float:
    """The sliding variable s of (38) [rad^2/s^2], position_error = phi - phi_ref."""
    return alpha * position_error + abs(velocity) * velocity


def sliding_mode_current(sliding: float, max_current: float) -> float:
    """The saccade law u = -K sgn(s) (22), as a current [A]."""
    if sliding == 0.0:
        return 0.0
    return -math.copysign(max_current, sliding)


def line_reaching_acceleration(alpha: float, position_error: float, velocity: float, sample_time: float) -> float:
    """The constant acceleration [rad/s^2] over one sample after which s = 0 holds exactly.

    With q the velocity at the end of the sample, s(end) = |q| q + b q + c0 with b = alpha T / 2
    and c0 = alpha (e + T v / 2); s(end) rises strictly with q, so its one root is closed-form.
    Far from the line the result exceeds what the motor can give and saturates into (22); on the
    line it is the equivalent control, which slides without chattering.
    """
    b = 0.5 * alpha * sample_time
    c0 = alpha * (position_error + 0.5 * sample_time * velocity)
    end_velocity = -math.copysign(1.0, c0) * 0.5 * (math.sqrt(b * b + 4.0 * abs(c0)) - b)
    return (end_velocity - velocity) / sample_time


def terminal_line_reaching_acceleration(alpha: float, terminal_alpha: float, distance: float, position_error: float,
                                        velocity: float, sample_time: float) -> float:
    """`line_reaching_acceleration` onto a line that brakes at terminal_alpha / 2 within `distance` of the target.

    Beyond it the line brakes at alpha / 2 and meets the inner part at `distance`:
    |phi_dot| phi_dot = -alpha (e + sgn(e) c), c = (terminal_alpha / alpha - 1) distance, so its outer part
    is (38) moved out by c. The reserve a disturbance needs is what an overshoot from the braking
    still to come costs, v^2 / alpha over, which falls with the distance left: near the target a
    smaller reserve buys the sample or two a saccade loses to alpha's (sweep.py).
    """
    if terminal_alpha <= alpha or distance <= 0.0:
        return line_reaching_acceleration(alpha, position_error, velocity, sample_time)
    shift = math.copysign((terminal_alpha / alpha - 1.0) * distance, position_error)
    acceleration = line_reaching_acceleration(alpha, position_error + shift, velocity, sample_time)
    end_error = position_error + sample_time * (velocity + 0.5 * acceleration * sample_time)
    if end_error * position_error > 0.0 and abs(end_error) >= distance:
        return acceleration
    return line_reaching_acceleration(terminal_alpha, position_error, velocity, sample_time)
