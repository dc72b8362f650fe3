"""Per-axis parameter estimation, section III: sample stream in, AxisModel estimate out (ROS-free).

Each sample k is the driver's (index k, measured position phi_k, current applied over
(t_{k-1}, t_k]). The estimator keeps the last three contiguous samples, decides whether the model
(7) holds over them and, if so, feeds one regression to the RLS (rls.py).

When (7) holds: only while the axis moves one way through the whole window. At rest the Coulomb
term of (2) is not tau_c sgn(phi_dot) but anything in [-tau_c, tau_c], and a window holding a
reversal mixes both signs. A window straddling a missing, repeated or invalid sample has no
second difference at all.

Outliers: one glitch of the encoder would enter up to summed_samples consecutive RLS updates, so
each single equation is checked first: a residual beyond outlier_gate standard deviations of the
recent residuals (under the current estimate) is refused with its window. Quantisation alone stays
below 3 of them; a payload swap raises the residuals by ~2.5 and moves their spread along. A glitch
spoils at most three equations, so many refusals in a row mean the plant changed beyond the gate:
then the gate starts over from the new residuals rather than lock the estimator out.

Excitation (conditional updating, Astrom & Wittenmark): a summed window reaches the RLS only if
its measured mean acceleration is at least the gate (excitation_gate; min_acceleration on a fine
encoder). J enters (7) only through the acceleration it resists, read off the encoder as a change
of speed; quantisation alone moves a window's mean by up to 2 q / (N T^2) = 12 rad/s^2 (17 bit,
1 ms, N = 8 samples), 383 rad/s^2 at 12 bits. So the window N grows with the encoder's count and
noise (window: 31 samples at 12 bits), which keeps that error within RESOLVED_ACCELERATION;
with 8 samples at 12 bits J_hat ended 17 % low and saccades overshot by up to 2.2 deg. Smooth
pursuit (0.5 Hz, +-20 deg: <= 3.4 rad/s^2) stays below that, yet each of its updates forgot: within
a few seconds the saccades' knowledge of J had faded (0.998^n) and J_hat drifted on the noise (+9 %
in 6 s). A refused window leaves estimate and covariance as they are, as at rest. Not psi' P psi:
it is novelty against a P that forgetting inflates while excitation is poor. Not a dead zone on
the error: it also stops learning in steady saccades and needs a noise level a wrong model
inflates. Not frozen or directional forgetting: they still feed these windows to the RLS, and
after a change-detection reset J would rest on them alone. The measured, not the predicted,
acceleration is tested, so that no initial guess can lock the estimator out; above the
quantisation bound, noise alone never passes, so the selection does not bias. Saccades accelerate
at ~110-200 rad/s^2: start-up and camera-swap re-convergence are unchanged (~1 % of their windows,
around current reversals, are dropped).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

import numpy as np

from gaze_control.core.estimation.regression import RegressionSample, per_inertia_from_model, regression_sample
from gaze_control.core.estimation.rls import RecursiveLeastSquares, RlsConfig, RlsOutput
from gaze_control.core.model import ENCODER_COUNTS, POSITION_NOISE, SAMPLE_TIME, AxisModel
from gaze_msgs_py.ranges import Range, check_fields

__all__ = ["ESTIMATOR_RANGES", "ParameterEstimatorConfig", "EstimatorStatus", "ParameterEstimate", "ParameterEstimator"]

_WINDOW = 3  # phi_k, phi_{k-1}, phi_{k-2} of (7)
# Residuals the outlier gate averages over (its memory), and sees before it gates at all.
_RESIDUAL_MEMORY = 100
_MAX_OUTLIERS_IN_ROW = 20
# [rad/s^2] the encoder's errors may move a window's mean acceleration by at most: about half of
# what the reference heads' saccades accelerate at (110-200 rad/s^2).
RESOLVED_ACCELERATION = 100.0


@dataclass(frozen=True)
class ParameterEstimatorConfig:
    """Initial model, RLS and the rules of which windows reach it; checked against ESTIMATOR_RANGES."""

    initial_model: AxisModel  # initial guesses, inside rls.bounds
    rls: RlsConfig  # torque constant, forgetting factor, covariance, bounds
    # Both intervals of a window must be travelled at least this fast [rad/s]. A reversal or a
    # stop inside an interval of length T leaves at most a_max T / 2 of mean speed (0.17 rad/s
    # for 340 rad/s^2 at 1 ms), so the default excludes them.
    min_speed: float = 0.3
    # Each RLS update is (7) summed over this many consecutive valid samples. The sum of second
    # differences telescopes to a change of velocity over the window, whose quantisation noise
    # does not grow with the window while the signal does: with 8 samples the position and
    # friction torques come out ~10x more accurate than from single samples (17-bit, 1 ms).
    summed_samples: int = 8
    outlier_gate: float = 8.0  # standard deviations of the single-equation residual
    # A summed window reaches the RLS only if its mean acceleration |sum of (7)'s outputs| /
    # summed_samples is at least this [rad/s^2] (module docstring, "Excitation"); 0 lets every
    # moving window through.
    min_acceleration: float = 20.0
    # The encoder as the driver declares it (shared with it and the state estimator): counts per
    # revolution and the std of its noise before quantisation [rad]. A coarse or noisy one
    # lengthens the window and raises the gate (window, excitation_gate).
    encoder_counts: int = 2**17
    position_noise: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self, ESTIMATOR_RANGES)

    def reading_error_bound(self) -> float:
        """What the encoder's errors move a window's sum of (7)'s second differences by, at most [rad].

        The sum telescopes to the change of two first differences: four readings, each within half
        a count of quantisation (2 q together) and, with noise, within 1.5 sigma each (6 sigma).
        """
        return 2.0 * (2.0 * math.pi / self.encoder_counts) + 6.0 * self.position_noise

    def window(self, sample_time: float) -> int:
        """Samples summed per RLS update: summed_samples, more where the encoder needs it.

        So many that the encoder's errors move the window's mean acceleration by at most
        RESOLVED_ACCELERATION: 8 at 14 to 20 bits, 16 at 13 and 31 at 12 bits (1 ms, no noise).
        """
        needed = self.reading_error_bound() / (RESOLVED_ACCELERATION * sample_time**2)
        return max(self.summed_samples, math.ceil(needed - 1e-9))

    def excitation_gate(self, sample_time: float) -> float:
        """The least mean acceleration of a window that reaches the RLS [rad/s^2] (module docstring).

        min_acceleration, or a quarter of what the encoder's errors can give the window at most,
        if more: the bound needs all four errors at their extremes at once, while a gate near the
        saccades' own acceleration selects windows by their noise (at the whole bound, ~100
        rad/s^2 on the 5c head's ~110: J_hat 11 % low at 12 bits; at a quarter, 1 %).
        """
        bound = self.reading_error_bound() / (self.window(sample_time) * sample_time**2)
        return max(self.min_acceleration, 0.25 * bound)


# The range of each number of ParameterEstimatorConfig (the RLS' are rls.RLS_RANGES); the parameter
# estimator node's schema takes its ranges from here.
ESTIMATOR_RANGES = {
    "min_speed": Range(1e-6, 100.0, "rad/s"),
    "summed_samples": Range(1, 1000, "samples", integer=True),
    "outlier_gate": Range(1.001, 1e6, "std"),
    "min_acceleration": Range(0.0, 1e4, "rad/s^2"),
    "encoder_counts": ENCODER_COUNTS,
    "position_noise": POSITION_NOISE,
}


class EstimatorStatus(Enum):
    """What the estimator did with a sample."""

    UPDATED = "updated"
    FILLING_HISTORY = "filling_history"  # not yet enough contiguous moving samples
    NOT_MOVING = "not_moving"  # too slow or reversing over the window: (2) does not hold
    NOT_EXCITED = "not_excited"  # the window accelerates too little to teach anything: RLS untouched
    REPEATED_SAMPLE = "repeated_sample"  # index seen already: ignored
    INVALID_INPUT = "invalid_input"  # NaN/inf position or current: ignored, history restarts
    OUTLIER = "outlier"  # the sample's equation is far off the model: refused with its window
    RLS_REJECTED = "rls_rejected"  # the RLS refused the regression (numerical failure)


@dataclass(frozen=True)
class ParameterEstimate:
    """The model estimate after one sample, with its diagnostics."""

    model: AxisModel
    status: EstimatorStatus
    converged: bool  # as of the last RLS update
    rls: RlsOutput | None  # this sample's RLS diagnostics; None when no regression ran

    @property
    def updated(self) -> bool:
        """The sample's window reached the RLS and updated the estimate."""
        return self.status is EstimatorStatus.UPDATED


class _EquationWindow:
    """The last `size` equations of (7), oldest first, and their sum (each regressor a row of one array).

    The sum is the one a loop over the equations from zero gives, bit for bit: one reduction of the
    rows in order instead of a numpy addition per equation (a window of 8 to 31, every sample).
    Each regressor is written twice, `size` rows apart, so that the window is always one slice.
    """

    def __init__(self, size: int, width: int) -> None:
        self._outputs: deque[float] = deque(maxlen=size)
        self._size = size
        self._regressors = np.zeros((2 * size, width))
        self._next = 0  # the row the next equation goes to: once the window is full, the oldest

    def __len__(self) -> int:
        return len(self._outputs)

    def append(self, equation: RegressionSample) -> None:
        """The newest equation; past `size` the oldest goes."""
        self._outputs.append(equation.output)
        self._regressors[self._next] = self._regressors[self._next + self._size] = equation.regressor
        self._next = (self._next + 1) % self._size

    def clear(self) -> None:
        """No equation any more."""
        self._outputs.clear()
        self._next = 0

    def summed(self) -> RegressionSample:
        """The sum of the equations (all `size` of them: call it on a full window)."""
        rows = self._regressors[self._next:self._next + self._size]  # oldest first
        return RegressionSample(sum(self._outputs), np.add.reduce(rows, axis=0, initial=0.0))


class _Sample(NamedTuple):  # not a frozen dataclass: one per sample, and a tuple is built 3x faster
    k: int  # the sample index
    position: float
    applied_current: float


class ParameterEstimator:
    """The parameter estimator of one axis: `update` once per driver sample (module docstring)."""

    def __init__(self, config: ParameterEstimatorConfig, *, sample_time: float) -> None:
        SAMPLE_TIME.check("sample_time", sample_time)
        self.config = config
        self.sample_time = sample_time
        self._rls = RecursiveLeastSquares(config.rls, config.initial_model)
        self._history: deque[_Sample] = deque(maxlen=_WINDOW)
        self._window = config.window(sample_time)
        self._parameters = per_inertia_from_model(config.initial_model, torque_constant=config.rls.torque_constant)
        self._gate = config.excitation_gate(sample_time)
        self._equations = _EquationWindow(self._window, len(self._parameters))
        self._residual_variance = 0.0
        self._residuals_seen = 0
        self._outliers_in_row = 0
        self._converged = False
        # The estimates of samples that did not update, by status, until the next update (immutable: shared).
        self._unchanged: dict[EstimatorStatus, ParameterEstimate] = {}

    @property
    def model(self) -> AxisModel:
        """The latest estimate."""
        return self._rls.model

    def update(self, index: int, position: float, applied_current: float) -> ParameterEstimate:
        """One driver sample: index k, phi_k [rad], current applied over (t_{k-1}, t_k] [A]."""
        status = self._record(index, position, applied_current)
        if status is not None:
            return self._estimate(status)
        if len(self._equations) < self._window:
            return self._estimate(EstimatorStatus.FILLING_HISTORY)
        summed = self._equations.summed()
        if abs(summed.output) < self._gate * self._window:
            return self._estimate(EstimatorStatus.NOT_EXCITED)
        result = self._rls.update(summed)
        if not result.updated:
            return self._estimate(EstimatorStatus.RLS_REJECTED, result)
        self._parameters = per_inertia_from_model(result.model, torque_constant=self.config.rls.torque_constant)
        self._converged = result.converged
        self._unchanged.clear()
        return self._estimate(EstimatorStatus.UPDATED, result)

    def _record(self, index: int, position: float, applied_current: float) -> EstimatorStatus | None:
        """Add the sample to the history and, while (7) holds, its equation; None if it did."""
        if self._history and index == self._history[-1].k:
            return EstimatorStatus.REPEATED_SAMPLE
        if not (math.isfinite(position) and math.isfinite(applied_current)):
            self._restart()
            return EstimatorStatus.INVALID_INPUT
        if self._history and index != self._history[-1].k + 1:
            self._restart()  # a gap, or the driver's counter restarted
        self._history.append(_Sample(index, position, applied_current))
        if len(self._history) < _WINDOW:
            return EstimatorStatus.FILLING_HISTORY
        if not self._moving():
            self._equations.clear()
            return EstimatorStatus.NOT_MOVING
        before, previous, latest = self._history
        equation = regression_sample(
            (latest.position, previous.position, before.position),
            (latest.applied_current, previous.applied_current),
            sample_time=self.sample_time,
        )
        if self._is_outlier(equation):
            self._equations.clear()
            return EstimatorStatus.OUTLIER
        self._equations.append(equation)
        return None

    def _is_outlier(self, equation: RegressionSample) -> bool:
        residual = equation.output - float(equation.regressor @ self._parameters)
        squared = residual * residual
        gating = self._residuals_seen >= _RESIDUAL_MEMORY
        if gating and squared > self.config.outlier_gate**2 * self._residual_variance:
            self._outliers_in_row += 1
            if self._outliers_in_row < _MAX_OUTLIERS_IN_ROW:
                return True
            self._residuals_seen = 0  # start over (module docstring)
        self._outliers_in_row = 0
        self._residuals_seen += 1
        weight = max(1.0 / _RESIDUAL_MEMORY, 1.0 / self._residuals_seen)
        self._residual_variance += weight * (squared - self._residual_variance)
        return False

    def _restart(self) -> None:
        self._history.clear()
        self._equations.clear()

    def _moving(self) -> bool:
        """Both intervals travelled one way at >= min_speed, so sgn(phi_dot) is fixed, (2)."""
        before, previous, latest = self._history
        first = previous.position - before.position
        second = latest.position - previous.position
        min_travel = self.config.min_speed * self.sample_time
        return first * second > 0.0 and min(abs(first), abs(second)) >= min_travel

    def _estimate(self, status: EstimatorStatus, rls: RlsOutput | None = None) -> ParameterEstimate:
        if rls is not None:
            return ParameterEstimate(model=self._rls.model, status=status, converged=self._converged, rls=rls)
        known = self._unchanged.get(status)
        if known is None:
            known = self._unchanged[status] = ParameterEstimate(self._rls.model, status, self._converged, None)
        return known
