"""Minimum rest-to-rest time of one axis under |I| <= I_max, for the plant of eq. (5) (ROS-free).

The bound a saccade is judged against. While the axis moves one way the Coulomb sign of (5) is
fixed and the time-optimal control is bang-bang with one switch: full current towards the
target, then full current against it until the axis stops exactly on the target. The switch
time is found by shooting: integrate the run-up once (dense output); for a trial switch time
integrate the braking arc to its stop, and bisect on where it stops.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.integrate import OdeSolution, solve_ivp
from scipy.optimize import brentq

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
_SWITCH_TIME_TOLERANCE = 1e-9  # [s]
_TIME_HORIZON = 60.0  # [s], only ends an integration that would otherwise never stop

_Dynamics = Callable[[float, np.ndarray], list[float]]


class UnreachableTargetError(GazeError, ValueError):
    """Full current cannot take the axis from rest at the start to rest at the target."""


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
    _check_inputs(model, torque_constant, max_current, start, target, external_torque)
    if start == target:
        return MinimumTimeMove(0.0, 0.0, 0.0)
    direction = math.copysign(1.0, target - start)
    dynamics = _axis_dynamics(model, torque_constant, max_current, direction, external_torque)

    def run_up_dynamics(t: float, y: np.ndarray) -> list[float]:
        return dynamics(t, y, direction)

    def braking_dynamics(t: float, y: np.ndarray) -> list[float]:
        return dynamics(t, y, -direction)

    if run_up_dynamics(0.0, np.array([start, 0.0]))[1] * direction <= 0.0:
        raise UnreachableTargetError(f"full current cannot break the axis away from {start} rad towards {target} rad")
    run_up, run_up_end = _run_up_past(run_up_dynamics, start, target, direction)

    def stop_after(switch_time: float) -> tuple[float, float]:
        """Where the axis stops [rad] and how long it brakes [s] when switching at `switch_time`."""
        position, velocity = run_up(switch_time)
        if velocity * direction <= 0.0:
            return float(position), 0.0
        return _brake(braking_dynamics, float(position), float(velocity), direction)

    switch_time = brentq(
        lambda t: (stop_after(t)[0] - target) * direction, 0.0, run_up_end, xtol=_SWITCH_TIME_TOLERANCE
    )
    _, braking_time = stop_after(switch_time)
    return MinimumTimeMove(switch_time + braking_time, switch_time, float(run_up(switch_time)[1]))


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
    move = minimum_time_move(model, torque_constant, max_current, start, target, external_torque=external_torque)
    direction = math.copysign(1.0, target - start)
    edge = target - direction * band
    dynamics = _axis_dynamics(model, torque_constant, max_current, direction, external_torque)
    run_up, _ = _run_up_past(lambda t, y: dynamics(t, y, direction), start, target, direction)
    switch_position, switch_velocity = (float(v) for v in run_up(move.switch_time))
    if (switch_position - edge) * direction >= 0.0:
        return float(brentq(lambda t: float(run_up(t)[0]) - edge, 0.0, move.switch_time, xtol=1e-12))
    braking = solve_ivp(
        lambda t, y: dynamics(t, y, -direction), (0.0, move.duration - move.switch_time),
        [switch_position, switch_velocity], method="DOP853", rtol=_RTOL, atol=_ATOL, dense_output=True,
    ).sol
    return move.switch_time + float(
        brentq(lambda t: float(braking(t)[0]) - edge, 0.0, move.duration - move.switch_time, xtol=1e-12))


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


def _run_up_past(dynamics: _Dynamics, start: float, target: float, direction: float) -> tuple[OdeSolution, float]:
    """Full current from rest at `start` until the target is passed: (dense solution, end time)."""

    def passes_target(_t: float, y: np.ndarray) -> float:
        return float((y[0] - target) * direction)

    def stops(_t: float, y: np.ndarray) -> float:
        return float(y[1] * direction)

    passes_target.terminal = True  # type: ignore[attr-defined]
    stops.terminal = True  # type: ignore[attr-defined]
    stops.direction = -1.0  # type: ignore[attr-defined]  # the speed starts at 0: only a fall is a stop
    solution = solve_ivp(
        dynamics,
        (0.0, _TIME_HORIZON),
        [start, 0.0],
        method="DOP853",
        rtol=_RTOL,
        atol=_ATOL,
        dense_output=True,
        events=(passes_target, stops),
    )
    if solution.t_events[0].size == 0:
        raise UnreachableTargetError(f"full current cannot move the axis from {start} rad to {target} rad")
    return solution.sol, float(solution.t[-1])


def _brake(dynamics: _Dynamics, position: float, velocity: float, direction: float) -> tuple[float, float]:
    """Full counter-current from (position, velocity) until the axis stops: (stop position, time)."""

    def stops(_t: float, y: np.ndarray) -> float:
        return float(y[1] * direction)

    stops.terminal = True  # type: ignore[attr-defined]
    solution = solve_ivp(
        dynamics, (0.0, _TIME_HORIZON), [position, velocity], method="DOP853", rtol=_RTOL, atol=_ATOL, events=stops
    )
    return float(solution.y_events[0][0][0]), float(solution.t_events[0][0])
