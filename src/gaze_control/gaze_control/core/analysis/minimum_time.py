"""Minimum rest-to-rest time of one axis under |I| <= I_max, for the plant of eq. (5) (ROS-free).

The bound a saccade is judged against. While the axis moves one way the Coulomb sign of (5) is
fixed and the time-optimal control is bang-bang with one switch: full current towards the
target, then full current against it until the axis stops exactly on the target. The switch
is found in the phase plane (phi, phi_dot): the run-up is integrated forwards from rest at the
start, the braking arc backwards in time from rest on the target, and the switch is where the
two curves cross (two integrations, instead of one braking integration per trial switch time).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp
from scipy.optimize import OptimizeResult, brentq

from gaze_control.core.model import AxisModel, axis_torque
from gaze_msgs_py.errors import GazeError

__all__ = [
    "MinimumTimeMove",
    "UnreachableTargetError",
    "achievable_settle_time",
    "band_entry_time",
    "minimum_time",
    "minimum_time_move",
]

_RTOL = 1e-10
_ATOL = 1e-12
_TIME_HORIZON = 60.0  # [s], only ends an integration that would otherwise never stop
_CROSSING_TOLERANCE = 1e-14  # [s], of the last Newton step in switch time plus braking time
_NEWTON_ITERATIONS = 30

_Dynamics = Callable[[float, np.ndarray], list[float]]


class UnreachableTargetError(GazeError, ValueError):
    """Full current cannot take the axis from rest at the start to rest at the target with one switch."""


@dataclass(frozen=True)
class MinimumTimeMove:
    """The time-optimal bang-bang move from rest to rest."""

    duration: float  # [s], rest to rest
    switch_time: float  # [s] after the start, when the current reverses
    peak_velocity: float  # [rad/s], at the switch


def minimum_time(
    model: AxisModel,
    torque_constant: float,
    max_current: float,
    start: float,
    target: float,
    *,
    external_torque: float = 0.0,
) -> float:
    """Minimum rest-to-rest time [s] from `start` to `target` [rad] with |I| <= max_current [A]."""
    return minimum_time_move(
        model, torque_constant, max_current, start, target, external_torque=external_torque
    ).duration


def minimum_time_move(
    model: AxisModel,
    torque_constant: float,
    max_current: float,
    start: float,
    target: float,
    *,
    external_torque: float = 0.0,
) -> MinimumTimeMove:
    """The bang-bang move behind `minimum_time`, with its switch time and peak velocity."""
    if start == target:
        _check_inputs(model, torque_constant, max_current, start, target, external_torque)
        return MinimumTimeMove(0.0, 0.0, 0.0)
    return _bang_bang(model, torque_constant, max_current, start, target, external_torque).move


def band_entry_time(
    model: AxisModel,
    torque_constant: float,
    max_current: float,
    start: float,
    target: float,
    band: float,
    *,
    external_torque: float = 0.0,
) -> float:
    """When the minimum-time move first comes within `band` [rad] of the target [s after its start].

    The move is monotone and ends at rest on the target, so it stays in the band from then on.
    """
    if abs(target - start) <= band:
        return 0.0
    arcs = _bang_bang(model, torque_constant, max_current, start, target, external_torque)
    move, direction = arcs.move, math.copysign(1.0, target - start)
    edge = target - direction * band
    braking_time = move.duration - move.switch_time
    if (float(arcs.braking(braking_time)[0]) - edge) * direction >= 0.0:  # in the band at the switch
        return float(brentq(lambda t: float(arcs.run_up(t)[0]) - edge, 0.0, move.switch_time, xtol=1e-12))
    # The braking arc runs backwards from the stop: its time is the time left to the end of the move.
    return move.duration - float(brentq(lambda s: float(arcs.braking(s)[0]) - edge, 0.0, braking_time, xtol=1e-12))


def achievable_settle_time(
    model: AxisModel,
    torque_constant: float,
    max_current: float,
    start: float,
    target: float,
    *,
    sample_time: float,
    delay_samples: int,
    band: float,
    external_torque: float = 0.0,
) -> float:
    """The settle time [s] an ideal bang-bang scores when measured as the loop's saccades are.

    Band entry on the sample grid, from the sample that saw the target: the move starts
    delay_samples later, and the first sample in the band is the first one at or after its entry
    (saccade_metrics counts to the end of the last sample outside). The honest bound beside the
    rest-to-rest one: below it only by luck of the grid.
    """
    entry = band_entry_time(model, torque_constant, max_current, start, target, band, external_torque=external_torque)
    return (delay_samples + math.ceil(entry / sample_time - 1e-9)) * sample_time


def _axis_dynamics(
    model: AxisModel, torque_constant: float, max_current: float, direction: float, external_torque: float
) -> Callable[[float, np.ndarray, float], list[float]]:
    """(5) moving in `direction` (the Coulomb sign) under sign * max_current: d/dt (phi, phi_dot)."""

    def dynamics(_t: float, y: np.ndarray, sign: float) -> list[float]:
        torque = axis_torque(model, torque_constant, sign * max_current, y[0], y[1], direction, external_torque)
        return [y[1], torque / model.inertia]

    return dynamics


def _check_inputs(
    model: AxisModel, torque_constant: float, max_current: float, start: float, target: float, external_torque: float
) -> None:
    if not model.is_valid():
        raise ValueError(f"model must be finite with inertia > 0, got {model}")
    for name, value in (("torque_constant", torque_constant), ("max_current", max_current)):
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value}")
    for name, value in (("start", start), ("target", target), ("external_torque", external_torque)):
        if not math.isfinite(value):
            raise ValueError(f"{name} must be finite, got {value}")


@dataclass(frozen=True)
class _Arcs:
    """The move and its two arcs: the run-up in time from the start, the braking arc in time back from the stop."""

    move: MinimumTimeMove
    run_up: OdeSolution  # (phi, phi_dot) at t [s] after the start
    braking: OdeSolution  # (phi, phi_dot) at s [s] before the stop


def _bang_bang(
    model: AxisModel, torque_constant: float, max_current: float, start: float, target: float, external_torque: float
) -> _Arcs:
    """The time-optimal move (start != target), found in the phase plane.

    The run-up from rest at the start under full current and the braking arc run backwards in time
    from rest on the target under full counter-current: the switch is where the two curves cross
    in (phi, phi_dot). One integration each, then a Newton solve of the crossing on their dense outputs.
    """
    _check_inputs(model, torque_constant, max_current, start, target, external_torque)
    direction = math.copysign(1.0, target - start)
    dynamics = _axis_dynamics(model, torque_constant, max_current, direction, external_torque)

    def run_up_dynamics(t: float, y: np.ndarray) -> list[float]:
        return dynamics(t, y, direction)

    def backward_braking_dynamics(t: float, y: np.ndarray) -> list[float]:
        velocity, acceleration = dynamics(t, y, -direction)
        return [-velocity, -acceleration]

    if run_up_dynamics(0.0, np.array([start, 0.0]))[1] * direction <= 0.0:
        raise UnreachableTargetError(f"full current cannot break the axis away from {start} rad towards {target} rad")
    if backward_braking_dynamics(0.0, np.array([target, 0.0]))[1] * direction <= 0.0:
        raise UnreachableTargetError(f"full counter-current cannot stop the axis on {target} rad")
    run_up = _integrate(run_up_dynamics, start, target, direction)
    if run_up.t_events[0].size == 0:
        raise UnreachableTargetError(f"full current cannot move the axis from {start} rad to {target} rad")
    braking = _integrate(backward_braking_dynamics, target, start, direction)
    if braking.t_events[0].size == 0:
        raise UnreachableTargetError(
            f"full counter-current cannot hold the axis at {float(braking.y[0][-1])} rad, on the way from {start} rad"
            f" to {target} rad: no one-switch move")
    switch_time, braking_time = _crossing(run_up, braking, run_up_dynamics, backward_braking_dynamics)
    peak_velocity = float(run_up.sol(switch_time)[1])
    return _Arcs(MinimumTimeMove(switch_time + braking_time, switch_time, peak_velocity), run_up.sol, braking.sol)


def _integrate(dynamics: _Dynamics, position: float, end: float, direction: float) -> OptimizeResult:
    """From rest at `position` until `end` is passed (event 0) or the axis stops again (event 1), dense.

    `direction` is the sign of phi_dot along the arc (backwards in time it runs away from `direction`).
    """
    way = math.copysign(1.0, end - position)

    def passes_end(_t: float, y: np.ndarray) -> float:
        return float((y[0] - end) * way)

    def stops(_t: float, y: np.ndarray) -> float:
        return float(y[1] * direction)

    passes_end.terminal = True  # type: ignore[attr-defined]
    stops.terminal = True  # type: ignore[attr-defined]
    stops.direction = -1.0  # type: ignore[attr-defined]  # the speed starts at 0: only a fall is a stop
    return solve_ivp(
        dynamics,
        (0.0, _TIME_HORIZON),
        [position, 0.0],
        method="DOP853",
        rtol=_RTOL,
        atol=_ATOL,
        dense_output=True,
        events=(passes_end, stops),
    )


def _crossing(run_up: OptimizeResult, braking: OptimizeResult, run_up_dynamics: _Dynamics,
              braking_dynamics: _Dynamics) -> tuple[float, float]:
    """(t, s) with run_up(t) = braking(s): the switch time and the braking time [s].

    Both arcs span the way from the start to the target with phi monotone, the run-up from below
    the braking arc (phi_dot 0 at the start) to above it (phi_dot 0 on the target), so they cross
    once. The first guess is the crossing of the polygons through their integration steps.
    """
    t, s = _polygon_crossing(run_up, braking)
    for _ in range(_NEWTON_ITERATIONS):
        (p_a, v_a), (p_b, v_b) = run_up.sol(t), braking.sol(s)
        a_a = run_up_dynamics(t, np.array([p_a, v_a]))[1]
        a_b = braking_dynamics(s, np.array([p_b, v_b]))[1]
        # d/dt run_up = (v_a, a_a), d/ds braking = (-v_b, a_b): Newton on run_up(t) - braking(s) = 0.
        determinant = -v_a * a_b - v_b * a_a
        r_p, r_v = p_a - p_b, v_a - v_b
        dt = -(-a_b * r_p - v_b * r_v) / determinant
        ds = -(v_a * r_v - a_a * r_p) / determinant
        t = min(max(t + dt, 0.0), float(run_up.t[-1]))
        s = min(max(s + ds, 0.0), float(braking.t[-1]))
        if abs(dt) + abs(ds) <= _CROSSING_TOLERANCE:
            return float(t), float(s)
    raise RuntimeError(f"the run-up and the braking arc did not meet in {_NEWTON_ITERATIONS} Newton steps")


def _polygon_crossing(run_up: OptimizeResult, braking: OptimizeResult) -> tuple[float, float]:
    """Where the polygons through the arcs' integration steps cross: (t, s), a guess of _crossing."""
    direction = math.copysign(1.0, run_up.y[0][-1] - run_up.y[0][0])
    # Both as phi_dot over phi increasing along the move; the braking arc runs back from the target.
    x_a, x_b = run_up.y[0] * direction, braking.y[0][::-1] * direction
    v_b_at_a = np.interp(x_a, x_b, braking.y[1][::-1] * direction)
    gap = run_up.y[1] * direction - v_b_at_a  # < 0 at the start, > 0 at the target
    i = int(np.argmax(gap > 0.0))
    fraction = gap[i - 1] / (gap[i - 1] - gap[i])
    t = run_up.t[i - 1] + fraction * (run_up.t[i] - run_up.t[i - 1])
    x = x_a[i - 1] + fraction * (x_a[i] - x_a[i - 1])
    s = np.interp(x, x_b, braking.t[::-1])
    return float(t), float(s)
