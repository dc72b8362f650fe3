"""Recursive least squares with exponential forgetting and parameter projection (ROS-free).

Estimates the per-inertia parameters p = (d/J, c/J, k_m/J, tau_c/J, tau_u/J) of the regression
form of (7) (regression.py) and keeps them inside a box of physical parameters, after Goodwin &
Sin (the paper's [14]): an update that leaves the box is pulled back onto it.

Covariance wind-up: forgetting divides P by lambda at every update, so directions the data do not
excite grow without bound. We bound the trace instead of resetting on poor excitation: the
forgetting factor of one update is raised just enough that trace(P) stays <= max_covariance_trace.
Resetting would throw away what the well excited directions (the inertia, excited by every
saccade) already know; the bound keeps them and caps how far an unexcited direction can drift and
how large a burst can be once excitation returns. Rest samples, and windows accelerating too
little to tell J from encoder quantisation (smooth pursuit), never reach the RLS at all
(parameter_estimation.py), so that poor excitation neither forgets nor winds up.

Payload change: forgetting alone re-learns a changed inertia only as fast as old data fade
(lambda^n: a 0.026 -> 0.045 swap still left J_hat 5 % off after 3 s at lambda = 0.998). So the
RLS also watches its normalised a-priori errors; when their short-term mean says the model no
longer explains the data, P is reset to P0 (covariance resetting, Goodwin & Sin) and the estimate
re-converges from where it is, as fast as at start-up (~0.2 s). Forgetting is left for slow
drifts too small to be detected.

A reset is no licence to lower J yet: while every update since it ran at one sign of the
current (a saccade's acceleration at +I_max), I, sgn(phi_dot) and cos(phi) barely change, so a
lighter payload and an external torque pushing along fit the data alike, and from P0 the update
takes most of it as J (k_m/J has the largest regressor). Read as a lighter J the push promises
braking it will not have ((K + tau) / J against (K - tau) / J): a 1 N m step early in a -30 ->
+30 deg saccade took J_hat 15 % low within 10 ms and overshot 2.9 deg (3c; tools.bench.torque_steps
--estimated). So after a reset k_m/J is capped at its value before it (a constraint of the
projection below) until an update at the other sign of the current, where the two separate; the
Kalman filter's tau_d takes the push meanwhile. Measured: those steps 0.004 deg at most, the
worst over the saccade back to the braking's 0.103 (3c) / 0.061 (5c); the first saccade after a
swap to 0.5x the inertia 1.094 -> 1.202x, 0.003 -> 0.017 deg, later ones <= 0.009 deg (to 2.5x
unchanged: a heavier payload is not capped).
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields
from enum import Enum
from typing import NamedTuple

import numpy as np

from gaze_control.core.estimation.regression import RegressionSample, model_from_per_inertia, per_inertia_from_model
from gaze_control.core.model import MODEL_RANGES, PARAMETER_NAMES, TORQUE_CONSTANT, AxisModel
from gaze_msgs_py.ranges import Range, check_fields, out_of_range

__all__ = ["RLS_RANGES", "ParameterBounds", "RlsConfig", "RlsStatus", "RlsOutput", "RecursiveLeastSquares"]

_INERTIA = 2  # index of k_m/J in p
# Cap on one normalised squared error in the change statistic and the noise estimate.
_MAX_SQUARED_ERROR = 25.0
_FEASIBILITY_TOLERANCE = 1e-12


@dataclass(frozen=True)
class ParameterBounds:
    """The physical box [lower, upper] the estimates are projected into, per parameter of (5)."""

    lower: AxisModel
    upper: AxisModel

    def __post_init__(self) -> None:
        check_fields(self.lower, MODEL_RANGES, prefix="bounds.lower.")
        check_fields(self.upper, MODEL_RANGES, prefix="bounds.upper.")
        for name in PARAMETER_NAMES:
            low, high = getattr(self.lower, name), getattr(self.upper, name)
            if low > high:
                raise out_of_range(f"bounds.lower.{name}", low, f"<= bounds.upper.{name} = {high}")

    def clip(self, model: AxisModel) -> AxisModel:
        """The model with each parameter clipped into the box."""
        return AxisModel.from_sequence(
            np.clip(astuple(model), astuple(self.lower), astuple(self.upper)).tolist()
        )


@dataclass(frozen=True)
class RlsConfig:
    """k_m, the box and the RLS' tuning; checked against RLS_RANGES."""

    torque_constant: float  # k_m [N m/A], known (datasheet)
    bounds: ParameterBounds
    # Memory of 1/(1 - lambda) = 500 updates, about 1 s of saccades at T = 1 ms; a change of
    # the payload is caught faster by the change detection.
    forgetting_factor: float = 0.998
    # P0 = initial_covariance * I in p coordinates. P is relative to the noise variance of the
    # output, so it scales with 1/regressor^2: for (7) summed over 8 samples (17 bit, 1 ms) 0.02
    # is still a weak prior (start-up takes < 0.1 s) and the steady-state trace is ~0.003.
    initial_covariance: float = 0.02
    # The wind-up bound, >= trace(P0): an unexcited direction grows to no more than start-up
    # uncertainty, so the burst when excitation returns is no worse than the start-up transient.
    max_covariance_trace: float = 0.1
    # Converged: a change_window of updates since start or reset, and std(J_hat)/J_hat below this.
    convergence_tolerance: float = 0.01
    # A change is declared when the mean normalised squared a-priori error over about
    # change_window updates exceeds change_threshold (1 when the model fits). On the reference
    # plants it stays below 1.7 during saccades; a 3c <-> 5c swap passes 3 within 5 updates; an
    # external torque step of 0.3-1 N m reaches 2.4-2.9 (and may reset: the model did change).
    change_threshold: float = 3.0
    change_window: int = 50

    def __post_init__(self) -> None:
        check_fields(self, RLS_RANGES)
        initial_trace = len(PARAMETER_NAMES) * self.initial_covariance
        if not self.max_covariance_trace >= initial_trace:
            raise out_of_range(
                "max_covariance_trace", self.max_covariance_trace, f">= 5 * initial_covariance = {initial_trace:g}"
            )


# The range of each number of RlsConfig; the parameter estimator node's schema takes its ranges from here.
RLS_RANGES = {
    "torque_constant": TORQUE_CONSTANT,
    "forgetting_factor": Range(0.9, 1.0),
    "initial_covariance": Range(1e-9, 1e6),
    "max_covariance_trace": Range(1e-9, 1e7),
    "convergence_tolerance": Range(1e-6, 0.99),
    # Below the cap on one squared error, which the change statistic could never exceed.
    "change_threshold": Range(1.001, _MAX_SQUARED_ERROR - 0.1),
    "change_window": Range(1, 100000, "updates", integer=True),
}


_MOST_PER_INERTIA = 1  # the row of _box_constraints that bounds k_m/J from above (J from below)


def _box_constraints(bounds: ParameterBounds, torque_constant: float) -> tuple[np.ndarray, np.ndarray]:
    """The physical box as A p <= b: with J = k_m / p[2] > 0, low <= p_i J <= high is linear in p."""
    rows: list[np.ndarray] = []
    limits: list[float] = []
    unit = np.eye(len(PARAMETER_NAMES))
    rows += [-unit[_INERTIA], unit[_INERTIA]]
    limits += [-torque_constant / bounds.upper.inertia, torque_constant / bounds.lower.inertia]
    for index, name in enumerate(PARAMETER_NAMES):
        if index == _INERTIA:
            continue
        low, high = getattr(bounds.lower, name), getattr(bounds.upper, name)
        rows += [
            low * unit[_INERTIA] - torque_constant * unit[index],
            torque_constant * unit[index] - high * unit[_INERTIA],
        ]
        limits += [0.0, 0.0]
    return np.array(rows), np.array(limits)


def _metric_projection(point: np.ndarray, metric: np.ndarray, rows: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """The x minimising (x - point)' metric^-1 (x - point) subject to rows x <= limits, by active sets.

    Starts from the unconstrained point, adds the most violated constraint and drops one whose
    multiplier turns negative; five unknowns and ten constraints settle in a few iterations.
    """
    active: list[int] = []
    projected = point
    for _ in range(2 * len(limits)):
        projected = point
        if active:
            a = rows[active]
            multipliers = np.linalg.lstsq(a @ metric @ a.T, a @ point - limits[active], rcond=None)[0]
            if np.any(multipliers < 0.0):
                del active[int(np.argmin(multipliers))]
                continue
            projected = point - metric @ a.T @ multipliers
        violation = rows @ projected - limits
        worst = int(np.argmax(violation))
        if violation[worst] <= _FEASIBILITY_TOLERANCE * (1.0 + abs(limits[worst])):
            break
        active.append(worst)
    return projected


class RlsStatus(Enum):
    """What the RLS did with a regression."""

    UPDATED = "updated"
    INVALID_INPUT = "invalid_input"  # NaN or inf in the sample: ignored
    NUMERICAL_FAILURE = "numerical_failure"  # the update would have produced NaN/inf: discarded


@dataclass(frozen=True)
class RlsOutput:
    """The estimate after one regression, with its diagnostics."""

    model: AxisModel
    status: RlsStatus
    prediction_error: float  # a-priori error of the output [rad/s^2]; 0 when not updated
    excitation: float  # psi' P psi: the sample's weight against what is known; ~0 teaches nothing
    covariance_trace: float
    inertia_relative_std: float  # std(J_hat)/J_hat from P and the noise variance; inf before data
    change_statistic: float  # mean normalised squared a-priori error, ~1 while the model fits
    reset: bool  # a parameter change was detected and P reset to P0 before this update
    projected: bool  # the update left the box and was pulled back
    converged: bool

    @property
    def updated(self) -> bool:
        """The regression updated the estimate."""
        return self.status is RlsStatus.UPDATED


class _Step(NamedTuple):  # not a frozen dataclass: built at every update, and a tuple is built 3x faster
    """A candidate update, committed only when all of it is finite."""

    parameters: np.ndarray
    covariance: np.ndarray
    model: AxisModel
    error: float
    excitation: float  # psi' P psi with P before this update (and before a reset)
    squared_error: float  # normalised by the noise variance; 1 when unknown
    reset: bool
    projected: bool
    inertia_cap: float | None  # the most k_m/J may be after this update; None: no cap (module docstring)
    current_signs: frozenset[float]  # of the current in the updates under the cap

    def is_finite(self) -> bool:
        return bool(
            math.isfinite(self.error)
            and math.isfinite(self.excitation)
            and np.isfinite(self.parameters).all()
            and np.isfinite(self.covariance).all()
            and (self.covariance.diagonal() > 0.0).all()
        )


class RecursiveLeastSquares:
    """RLS of the per-inertia parameters with forgetting, trace bound, projection and reset (module docstring)."""

    def __init__(self, config: RlsConfig, initial_model: AxisModel) -> None:
        for field in fields(AxisModel):
            value = getattr(initial_model, field.name)
            low, high = getattr(config.bounds.lower, field.name), getattr(config.bounds.upper, field.name)
            if not low <= value <= high:
                raise out_of_range(f"initial_model.{field.name}", value, f"[{low}, {high}] (bounds)")
        self.config = config
        self._initial_covariance = config.initial_covariance * np.eye(len(PARAMETER_NAMES))
        self._parameters = per_inertia_from_model(initial_model, torque_constant=config.torque_constant)
        self._covariance = self._initial_covariance.copy()
        self._constraints, self._limits = _box_constraints(config.bounds, config.torque_constant)
        self._model = initial_model
        self._noise_variance = 0.0  # of the output, from the a-priori errors
        self._updates = 0
        self._updates_since_reset = 0
        self._change_statistic = 1.0
        self._inertia_cap: float | None = None
        self._current_signs: frozenset[float] = frozenset()

    @property
    def model(self) -> AxisModel:
        """The latest estimate."""
        return self._model

    def update(self, sample: RegressionSample) -> RlsOutput:
        """One regression of (7) (summed): the update, or why there was none."""
        if not (math.isfinite(sample.output) and np.isfinite(sample.regressor).all()):
            return self._output(RlsStatus.INVALID_INPUT)
        with np.errstate(all="ignore"):  # an overflow is reported in the output, not warned about
            step = self._step(sample)
        if not step.is_finite():
            return self._output(RlsStatus.NUMERICAL_FAILURE, step)
        self._commit(step)
        return self._output(RlsStatus.UPDATED, step)

    def _step(self, sample: RegressionSample) -> _Step:
        lam = self.config.forgetting_factor
        regressor = sample.regressor
        error = sample.output - float(regressor @ self._parameters)
        excitation = float(regressor @ self._covariance @ regressor)
        squared_error = self._normalized_squared_error(error, excitation)
        reset = self._change_detected(squared_error)
        covariance = self._initial_covariance if reset else self._covariance
        cap, signs = self._next_inertia_cap(reset, float(regressor[_INERTIA]))
        gain_direction = covariance @ regressor
        gain = gain_direction / (lam + float(regressor @ gain_direction))
        covariance = covariance - gain[:, np.newaxis] * gain_direction  # np.outer, not its Python wrapper
        covariance = 0.5 * (covariance + covariance.T)
        # Bounded trace: forget only as far as the trace bound allows (module docstring).
        covariance /= max(lam, float(covariance.trace()) / self.config.max_covariance_trace)
        parameters, model, projected = self._project(self._parameters + gain * error, covariance, cap)
        return _Step(parameters, covariance, model, error, excitation, squared_error, reset, projected, cap, signs)

    def _next_inertia_cap(self, reset: bool, current: float) -> tuple[float | None, frozenset[float]]:
        """The cap on k_m/J after this update and the current's signs seen under it (module docstring)."""
        cap = float(self._parameters[_INERTIA]) if reset else self._inertia_cap
        if cap is None:
            return None, frozenset()
        signs = (frozenset() if reset else self._current_signs) | {math.copysign(1.0, current)}
        return (None, frozenset()) if len(signs) > 1 else (cap, signs)

    def _normalized_squared_error(self, error: float, excitation: float) -> float:
        # The a-priori error has variance sigma^2 (1 + psi' P psi / lambda).
        if self._noise_variance <= 0.0:
            return 1.0
        squared = error * error / (1.0 + excitation / self.config.forgetting_factor)
        return squared / self._noise_variance

    def _change_detected(self, squared_error: float) -> bool:
        # Not before the statistic has seen a window of updates since start or the last reset.
        if self._updates_since_reset < self.config.change_window:
            return False
        return self._next_statistic(squared_error) > self.config.change_threshold

    def _next_statistic(self, squared_error: float) -> float:
        # Clipped: a short burst of large errors moves it by at most (25 - 1)/change_window each.
        clipped = min(squared_error, _MAX_SQUARED_ERROR)
        return self._change_statistic + (clipped - self._change_statistic) / self.config.change_window

    def _project(self, parameters: np.ndarray, covariance: np.ndarray,
                 cap: float | None = None) -> tuple[np.ndarray, AxisModel, bool]:
        """Goodwin & Sin: the point of the box nearest to the update in the metric of P^-1.

        Clipping each parameter alone would leave the RLS believing in a move it did not make
        along the directions P correlates with the clipped one; the metric projection moves the
        correlated parameters consistently.
        """
        limits = self._limits
        if cap is not None and cap < limits[_MOST_PER_INERTIA]:  # the cap tightens the box's bound on k_m/J
            limits = limits.copy()
            limits[_MOST_PER_INERTIA] = cap
        if (self._constraints @ parameters <= limits).all():
            return parameters, model_from_per_inertia(parameters, torque_constant=self.config.torque_constant), False
        projected = _metric_projection(parameters, covariance, self._constraints, limits)
        # Round-off (or, in a degenerate case, no solution) leaves the last step to a clip.
        model = self.config.bounds.clip(model_from_per_inertia(projected, torque_constant=self.config.torque_constant))
        return per_inertia_from_model(model, torque_constant=self.config.torque_constant), model, True

    def _commit(self, step: _Step) -> None:
        self._parameters, self._covariance, self._model = step.parameters, step.covariance, step.model
        self._inertia_cap, self._current_signs = step.inertia_cap, step.current_signs
        self._updates += 1
        if step.reset:
            self._updates_since_reset = 0
            self._change_statistic = 1.0
        else:
            self._updates_since_reset += 1
            self._change_statistic = self._next_statistic(step.squared_error)
        self._track_noise(step)

    def _track_noise(self, step: _Step) -> None:
        # A plain mean over the first updates, then the parameters' memory; clipped like the
        # change statistic so that outliers and a payload change do not inflate it much.
        squared = step.error * step.error / (1.0 + step.excitation / self.config.forgetting_factor)
        if self._noise_variance > 0.0:
            squared = min(squared, _MAX_SQUARED_ERROR * self._noise_variance)
        weight = max(1.0 - self.config.forgetting_factor, 1.0 / self._updates)
        self._noise_variance += weight * (squared - self._noise_variance)

    def _inertia_relative_std(self) -> float:
        if self._updates == 0:
            return math.inf
        variance = self._noise_variance * self._covariance[_INERTIA, _INERTIA]
        return math.sqrt(variance) / float(self._parameters[_INERTIA])

    def _output(self, status: RlsStatus, step: _Step | None = None) -> RlsOutput:
        relative_std = self._inertia_relative_std()
        return RlsOutput(
            model=self._model,
            status=status,
            prediction_error=step.error if step is not None and math.isfinite(step.error) else 0.0,
            excitation=step.excitation if step is not None and math.isfinite(step.excitation) else 0.0,
            covariance_trace=float(self._covariance.trace()),
            inertia_relative_std=relative_std,
            change_statistic=self._change_statistic,
            reset=step is not None and step.reset and status is RlsStatus.UPDATED,
            projected=step is not None and step.projected and status is RlsStatus.UPDATED,
            converged=self._updates_since_reset >= self.config.change_window
            and relative_std <= self.config.convergence_tolerance,
        )
