"""Minimum rest-to-rest time of one axis under |I| <= I_max, for the plant of eq. (5) (ROS-free).

The bound a saccade is judged against. While the axis moves one way the Coulomb sign of (5) is
fixed and the time-optimal control is bang-bang with one switch: full current towards the
target, then full current against it until the axis stops exactly on the target. The switch
is found in the phase plane (phi, phi_dot): the run-up is integrated forwards from rest at the
start, the braking arc backwards in time from rest on the target, and the switch is where the
two curves cross (two integrations, instead of one braking integration per trial switch time).
The arcs are integrated by DOP853 (scipy's coefficients and step control, rtol 1e-10) written out
for the two states in plain floats: scipy's solve_ivp spends ten times its arithmetic on numpy
calls for so small a system, and this runs at every saccade start.
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections.abc import Callable
from dataclasses import dataclass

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
_TIME_TOLERANCE = 1e-12  # [s], of when an arc passes a position (band_entry_time)

# DOP853 (Hairer, Norsett & Wanner; scipy.integrate.DOP853's table, checked against it by the tests): per
# stage the nonzero (stage, a) of its row of A, the weights B and the two error estimators (whose
# weight of the last stage is 0); the system is autonomous, C is unused. Not imported from scipy:
# scipy.integrate took 0.4 s of each node process's start.
_STAGE_ROWS: list[list[tuple[int, float]]] = [
    [(0, 0.05260015195876773)],
    [(0, 0.0197250569845379), (1, 0.0591751709536137)],
    [(0, 0.02958758547680685), (2, 0.08876275643042054)],
    [(0, 0.2413651341592667), (2, -0.8845494793282861), (3, 0.924834003261792)],
    [(0, 0.037037037037037035), (3, 0.17082860872947386), (4, 0.12546768756682242)],
    [(0, 0.037109375), (3, 0.17025221101954405), (4, 0.06021653898045596), (5, -0.017578125)],
    [(0, 0.03709200011850479), (3, 0.17038392571223998), (4, 0.10726203044637328), (5, -0.015319437748624402),
     (6, 0.008273789163814023)],
    [(0, 0.6241109587160757), (3, -3.3608926294469414), (4, -0.868219346841726), (5, 27.59209969944671),
     (6, 20.154067550477894), (7, -43.48988418106996)],
    [(0, 0.47766253643826434), (3, -2.4881146199716677), (4, -0.590290826836843), (5, 21.230051448181193),
     (6, 15.279233632882423), (7, -33.28821096898486), (8, -0.020331201708508627)],
    [(0, -0.9371424300859873), (3, 5.186372428844064), (4, 1.0914373489967295), (5, -8.149787010746927),
     (6, -18.52006565999696), (7, 22.739487099350505), (8, 2.4936055526796523), (9, -3.0467644718982196)],
    [(0, 2.273310147516538), (3, -10.53449546673725), (4, -2.0008720582248625), (5, -17.9589318631188),
     (6, 27.94888452941996), (7, -2.8589982771350235), (8, -8.87285693353063), (9, 12.360567175794303),
     (10, 0.6433927460157636)],
]
_WEIGHTS: list[tuple[int, float]] = [
    (0, 0.054293734116568765), (5, 4.450312892752409), (6, 1.8915178993145003), (7, -5.801203960010585),
    (8, 0.3111643669578199), (9, -0.1521609496625161), (10, 0.20136540080403034), (11, 0.04471061572777259),
]
_ERROR_3: list[tuple[int, float]] = [
    (0, -0.18980075407240762), (5, 4.450312892752409), (6, 1.8915178993145003), (7, -5.801203960010585),
    (8, -0.4226823213237919), (9, -0.1521609496625161), (10, 0.20136540080403034), (11, 0.02265179219836082),
]
_ERROR_5: list[tuple[int, float]] = [
    (0, 0.01312004499419488), (5, -1.2251564463762044), (6, -0.4957589496572502), (7, 1.6643771824549864),
    (8, -0.35032884874997366), (9, 0.3341791187130175), (10, 0.08192320648511571), (11, -0.022355307863886294),
]
_ERROR_EXPONENT = -1.0 / 8.0  # the error estimator is of order 7
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
_MIN_STEP = 1e-15  # [s]: an arc whose steps shrink below it (non-finite dynamics) ends there, unreached
# Steps of one arc: ~10 for a saccade; a stiff model (J/d of microseconds) would take millions.
_MAX_STEPS = 5000

_Derivative = Callable[[float, float], tuple[float, float]]  # (phi, phi_dot) -> d/dt (phi, phi_dot)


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
    if (arcs.braking.state(move.duration - move.switch_time)[0] - edge) * direction >= 0.0:  # in the band at the switch
        return arcs.run_up.time_at(edge)
    # The braking arc runs backwards from the stop: its time is the time left to the end of the move.
    return move.duration - arcs.braking.time_at(edge)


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
    run_up: _Arc  # (phi, phi_dot) at t [s] after the start
    braking: _Arc  # (phi, phi_dot) at s [s] before the stop


def _bang_bang(
    model: AxisModel, torque_constant: float, max_current: float, start: float, target: float, external_torque: float
) -> _Arcs:
    """The time-optimal move (start != target), found in the phase plane.

    The run-up from rest at the start under full current and the braking arc run backwards in time
    from rest on the target under full counter-current: the switch is where the two curves cross
    in (phi, phi_dot). One integration each, then a Newton solve of where they cross.
    """
    _check_inputs(model, torque_constant, max_current, start, target, external_torque)
    # Plain floats: numpy scalars (a model read from a bag, say) would make every step several times slower.
    model = AxisModel.from_sequence(model.as_tuple())
    torque_constant, max_current, start, target, external_torque = (
        float(v) for v in (torque_constant, max_current, start, target, external_torque))
    direction = math.copysign(1.0, target - start)
    inertia = model.inertia

    def run_up_derivative(position: float, velocity: float) -> tuple[float, float]:
        torque = axis_torque(model, torque_constant, direction * max_current, position, velocity, direction,
                             external_torque)
        return velocity, torque / inertia

    def backward_braking_derivative(position: float, velocity: float) -> tuple[float, float]:
        torque = axis_torque(model, torque_constant, -direction * max_current, position, velocity, direction,
                             external_torque)
        return -velocity, -torque / inertia

    if run_up_derivative(start, 0.0)[1] * direction <= 0.0:
        raise UnreachableTargetError(f"full current cannot break the axis away from {start} rad towards {target} rad")
    if backward_braking_derivative(target, 0.0)[1] * direction <= 0.0:
        raise UnreachableTargetError(f"full counter-current cannot stop the axis on {target} rad")
    run_up = _Arc(run_up_derivative, start, target, direction)
    if not run_up.reached:
        raise UnreachableTargetError(f"full current cannot move the axis from {start} rad to {target} rad")
    braking = _Arc(backward_braking_derivative, target, start, direction)
    if not braking.reached:
        raise UnreachableTargetError(
            f"full counter-current cannot hold the axis on the way from {start} rad to {target} rad (braked back"
            " from the target, it comes to rest short of the start): no one-switch move")
    switch_time, braking_time = _crossing(run_up, braking)
    peak_velocity = run_up.state(switch_time)[1]
    return _Arcs(MinimumTimeMove(switch_time + braking_time, switch_time, peak_velocity), run_up, braking)


class _Arc:
    """One arc of the move, from rest at `position` until it passes `end` or comes to rest again.

    `direction` is the sign of phi_dot along it (backwards in time it runs away from `direction`).
    Keeps each accepted step's start; the state at any time is one step from the last start before it.
    """

    def __init__(self, derivative: _Derivative, position: float, end: float, direction: float) -> None:
        self._derivative = derivative
        self.times: list[float] = []
        self.positions: list[float] = []
        self.velocities: list[float] = []
        self._slopes: list[tuple[float, float]] = []
        self.reached = self._integrate(position, end, direction)

    def _integrate(self, position: float, end: float, direction: float) -> bool:
        """Step until `end` is passed (True) or phi_dot stops (False); the last point is past the end."""
        way = math.copysign(1.0, end - position)
        t, x, v = 0.0, position, 0.0
        slope = self._derivative(x, v)
        h = _initial_step(self._derivative, x, v, slope)
        rejected = False
        for _ in range(_MAX_STEPS):
            if t >= _TIME_HORIZON:
                return False
            x_new, v_new, kx, kv = _dop853_step(self._derivative, x, v, slope, h)
            error = _error_norm(x, v, x_new, v_new, kx, kv, h)
            if not error < 1.0:  # NaN too
                h *= max(_MIN_FACTOR, _SAFETY * error**_ERROR_EXPONENT) if math.isfinite(error) else _MIN_FACTOR
                rejected = True
                if h < _MIN_STEP:
                    return False
                continue
            self._keep(t, x, v, slope)
            factor = _MAX_FACTOR if error == 0.0 else min(_MAX_FACTOR, _SAFETY * error**_ERROR_EXPONENT)
            t, x, v, slope = t + h, x_new, v_new, (kx[-1], kv[-1])
            h *= min(1.0, factor) if rejected else factor
            rejected = False
            if v * direction <= 0.0:
                return False
            if (x - end) * way >= 0.0:
                self._keep(t, x, v, slope)
                return True
        raise UnreachableTargetError(f"the arc from {position} rad takes more than {_MAX_STEPS} integration steps"
                                     " (a stiff model)")

    def _keep(self, t: float, x: float, v: float, slope: tuple[float, float]) -> None:
        self.times.append(t)
        self.positions.append(x)
        self.velocities.append(v)
        self._slopes.append(slope)

    def state(self, t: float) -> tuple[float, float]:
        """(phi, phi_dot) at `t`, within the arc."""
        i = max(bisect_right(self.times, t) - 1, 0)
        if i == len(self.times) - 1 or t == self.times[i]:
            return self.positions[i], self.velocities[i]
        x, v, _, _ = _dop853_step(self._derivative, self.positions[i], self.velocities[i], self._slopes[i],
                                  t - self.times[i])
        return x, v

    def time_at(self, position: float) -> float:
        """When the arc passes `position` [s], to 1e-12 s (phi is monotone along it; clipped to its span)."""
        way = math.copysign(1.0, self.positions[-1] - self.positions[0])
        i = bisect_right([p * way for p in self.positions], position * way)
        if i == 0 or i == len(self.times):
            return self.times[min(i, len(self.times) - 1)]
        low, high = self.times[i - 1], self.times[i]
        while high - low > _TIME_TOLERANCE:
            middle = 0.5 * (low + high)
            if (self.state(middle)[0] - position) * way < 0.0:
                low = middle
            else:
                high = middle
        return 0.5 * (low + high)

    def slope(self, t: float) -> tuple[tuple[float, float], tuple[float, float]]:
        """(phi, phi_dot) at `t` and its time derivative."""
        x, v = self.state(t)
        return (x, v), self._derivative(x, v)


def _dop853_step(derivative: _Derivative, x: float, v: float, slope: tuple[float, float],
                 h: float) -> tuple[float, float, list[float], list[float]]:
    """One DOP853 step of size h from (x, v): the new state and the stages' derivatives (the last at it)."""
    kx, kv = [slope[0]], [slope[1]]
    for row in _STAGE_ROWS:
        sx = sv = 0.0
        for j, a in row:
            sx += a * kx[j]
            sv += a * kv[j]
        dx, dv = derivative(x + h * sx, v + h * sv)
        kx.append(dx)
        kv.append(dv)
    sx = sv = 0.0
    for j, b in _WEIGHTS:
        sx += b * kx[j]
        sv += b * kv[j]
    x_new, v_new = x + h * sx, v + h * sv
    dx, dv = derivative(x_new, v_new)
    kx.append(dx)
    kv.append(dv)
    return x_new, v_new, kx, kv


def _error_norm(x: float, v: float, x_new: float, v_new: float, kx: list[float], kv: list[float], h: float) -> float:
    """The error norm of the step, scipy's DOP853 one: < 1 accepts it."""
    scale_x = _ATOL + max(abs(x), abs(x_new)) * _RTOL
    scale_v = _ATOL + max(abs(v), abs(v_new)) * _RTOL
    e5x = sum(e * kx[j] for j, e in _ERROR_5) / scale_x
    e5v = sum(e * kv[j] for j, e in _ERROR_5) / scale_v
    e3x = sum(e * kx[j] for j, e in _ERROR_3) / scale_x
    e3v = sum(e * kv[j] for j, e in _ERROR_3) / scale_v
    err5, err3 = e5x * e5x + e5v * e5v, e3x * e3x + e3v * e3v
    if err5 == 0.0 and err3 == 0.0:
        return 0.0
    return abs(h) * err5 / math.sqrt((err5 + 0.01 * err3) * 2.0)


def _initial_step(derivative: _Derivative, x: float, v: float, slope: tuple[float, float]) -> float:
    """The first step from (x, v), scipy's select_initial_step (Hairer, Norsett & Wanner II.4)."""
    scale_x, scale_v = _ATOL + abs(x) * _RTOL, _ATOL + abs(v) * _RTOL
    d0 = math.hypot(x / scale_x, v / scale_v) / math.sqrt(2.0)
    d1 = math.hypot(slope[0] / scale_x, slope[1] / scale_v) / math.sqrt(2.0)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    dx, dv = derivative(x + h0 * slope[0], v + h0 * slope[1])
    d2 = math.hypot((dx - slope[0]) / scale_x, (dv - slope[1]) / scale_v) / math.sqrt(2.0) / h0
    h1 = max(1e-6, h0 * 1e-3) if max(d1, d2) <= 1e-15 else (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, _TIME_HORIZON)


def _crossing(run_up: _Arc, braking: _Arc) -> tuple[float, float]:
    """(t, s) with run_up(t) = braking(s): the switch time and the braking time [s].

    Both arcs span the way from the start to the target with phi monotone, the run-up from below
    the braking arc (phi_dot 0 at the start) to above it (phi_dot 0 on the target), so they cross
    once. The first guess is the crossing of the polygons through their integration steps.
    """
    t, s = _polygon_crossing(run_up, braking)
    t_end, s_end = run_up.times[-1], braking.times[-1]
    for _ in range(_NEWTON_ITERATIONS):
        (p_a, v_a), (_, a_a) = run_up.slope(t)
        (p_b, v_b), (_, a_b) = braking.slope(s)
        # d/dt run_up = (v_a, a_a), d/ds braking = (-v_b, a_b): Newton on run_up(t) - braking(s) = 0.
        determinant = -v_a * a_b - v_b * a_a
        r_p, r_v = p_a - p_b, v_a - v_b
        dt = -(-a_b * r_p - v_b * r_v) / determinant
        ds = -(v_a * r_v - a_a * r_p) / determinant
        t = min(max(t + dt, 0.0), t_end)
        s = min(max(s + ds, 0.0), s_end)
        if abs(dt) + abs(ds) <= _CROSSING_TOLERANCE:
            return t, s
    raise UnreachableTargetError(f"the run-up and the braking arc did not meet in {_NEWTON_ITERATIONS} Newton steps")


def _polygon_crossing(run_up: _Arc, braking: _Arc) -> tuple[float, float]:
    """Where the polygons through the arcs' integration steps cross: (t, s), a guess of _crossing."""
    direction = math.copysign(1.0, run_up.positions[-1] - run_up.positions[0])
    # Both as phi_dot over phi increasing along the move; the braking arc runs back from the target.
    x_b = [p * direction for p in reversed(braking.positions)]
    v_b = [v * direction for v in reversed(braking.velocities)]
    s_b = list(reversed(braking.times))
    previous: tuple[float, float, float] | None = None
    for t, p, v in zip(run_up.times, run_up.positions, run_up.velocities, strict=True):
        x = p * direction
        gap = v * direction - _interpolate(x, x_b, v_b)  # < 0 at the start, > 0 at the target
        if gap > 0.0 and previous is not None:
            t0, x0, gap0 = previous
            fraction = gap0 / (gap0 - gap)
            crossing = x0 + fraction * (x - x0)
            return t0 + fraction * (t - t0), _interpolate(crossing, x_b, s_b)
        previous = (t, x, gap)
    raise UnreachableTargetError("the run-up does not pass above the braking arc")  # it ends on the target, moving


def _interpolate(x: float, xs: list[float], ys: list[float]) -> float:
    """The piecewise linear ys(xs) at x (xs increasing), constant beyond the ends."""
    i = bisect_right(xs, x)
    if i == 0:
        return ys[0]
    if i == len(xs):
        return ys[-1]
    w = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + w * (ys[i] - ys[i - 1])
