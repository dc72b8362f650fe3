"""Detection of a step of the disturbance torque tau_d (12) in a Kalman filter's innovations (ROS-free).

The filter models tau_d as a ramp (14) whose noise lets it follow a step of external torque in
about 60 ms; meanwhile its velocity lags the true one. During a saccade's braking that lag is
what overshoots: the line's reserve (1 - eta of the braking torque) is about 1 N m on the
reference plants, so a 1 N m push leaves no torque to win back a late start of full braking, and
each ms of it costs 0.02-0.05 deg (issue 12, item 3; tools.bench.torque_steps).

The generalised likelihood ratio test (Willsky and Jones, 1976). A step of tau_d by mu after the
correction of sample theta leaves in the innovations nu_k = rho_k mu + white noise of variance
S_k, k > theta, with the signature rho_k = C e_k|k-1 of the state error e per unit step:

    e_theta|theta = (0, 0, 1, 0),  e_k|k-1 = A e_k-1|k-1,  e_k|k = e_k|k-1 - K_k rho_k.

Per candidate theta, c = sum rho nu / S and E = sum rho^2 / S give the step's estimate
mu = c / E (variance 1 / E) and the test statistic l = c^2 / E, chi-square with one degree of
freedom without a step. A step is declared when l exceeds `threshold` at some theta within the
last `window` samples and 1 / E <= max_std^2: the filter is then told mu e_k|k, and 1 / E e e'
is added to its covariance, so that the next corrections mend the estimate's error quickly
instead of a second test declaring it a step of its own. After a step `blanking` samples pass
before the next.

The test reads the innovations of a second filter with smaller process noise (the test filter),
not those of the filter it corrects: at 17 bits the suite's filter predicts a reading to 0.74
counts, the test filter to 0.47, which is what lets a 1 N m step show within two samples (its
effect on the readings is 0.4 and then 1.6 counts). Mostly the test filter runs at its
steady-state gain (kalman._TestFilter): its signature rho_j, e_j|j of a step j samples old is then
a constant (Signature), and c and E of each candidate are one multiply-add each per sample (c of
age j is that of age j - 1 a sample earlier plus rho_j nu / S). While its gain varies (after its
start, a gap, an outlier, a step) each candidate's error is propagated with that sample's gain
(a Correction). The corrected filter's signature is tracked with its own gains, from its last
`window` corrections, only for a step about to be declared; both filters are corrected. A step
is declared only if the corrected filter's own innovations point the same way (c of the same sign).

A model error looks like a step too: an inertia estimate off by g gives a torque g k_m I that
appears when the current does (after a camera swap to half the inertia, 5 N m at full current).
The test filter follows it more slowly than the suite's filter, so it declares it again and again
in the same direction; within `repeat_window` samples of a step, one of the same sign is taken
for that and not declared (measured on the swap to 0.5x: the first saccade after it 3.3x the
bound without this rule, 1.25x with it, 1.20x with no test at all).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from itertools import islice
from typing import NamedTuple

__all__ = ["Correction", "Signature", "StepDetector", "TorqueStep", "signature"]

Vector = tuple[float, float, float, float]
_UNIT_STEP: Vector = (0.0, 0.0, 1.0, 0.0)  # tau_d off by one, phi, phi_dot and tau_d_dot right


class Correction(NamedTuple):
    """What one filter did at a sample: A's non-trivial rows, T, the gain K, nu and S."""

    a_rows: tuple[float, ...]  # A00 A01 A02 A10 A11 A12 A13 (kalman._Discrete)
    sample_time: float  # T: row 2 of A is (0, 0, 1, T), row 3 (0, 0, 0, 1)
    gain: Vector  # K
    innovation: float  # nu [rad]
    innovation_variance: float  # S [rad^2]


def _propagate(error: Vector, correction: Correction) -> tuple[Vector, float]:
    """e_k|k and rho_k from e_k-1|k-1 through one predict (A) and correct (K)."""
    a00, a01, a02, a10, a11, a12, a13 = correction.a_rows
    e0, e1, e2, e3 = error
    rho = a00 * e0 + a01 * e1 + a02 * e2
    predicted1 = a10 * e0 + a11 * e1 + a12 * e2 + a13 * e3
    predicted2 = e2 + correction.sample_time * e3
    k0, k1, k2, k3 = correction.gain
    return (rho - k0 * rho, predicted1 - k1 * rho, predicted2 - k2 * rho, e3 - k3 * rho), rho


@dataclass(frozen=True)
class Signature:
    """A filter at a constant gain: a unit step's rho_j and e_j|j after j = 1 .. window samples."""

    rhos: tuple[float, ...]  # rho_j [rad/(N m)]
    errors: tuple[Vector, ...]  # e_j|j

    @cached_property
    def squares(self) -> tuple[float, ...]:
        """rho_j^2."""
        return tuple(rho * rho for rho in self.rhos)


def signature(a_rows: tuple[float, ...], sample_time: float, gain: Vector, window: int) -> Signature:
    """The Signature of a filter of constant A (its rows, T) and K over `window` samples."""
    correction = Correction(a_rows, sample_time, gain, 0.0, 1.0)
    error, rhos, errors = _UNIT_STEP, [], []
    for _ in range(window):
        error, rho = _propagate(error, correction)
        rhos.append(rho)
        errors.append(error)
    return Signature(tuple(rhos), tuple(errors))


@dataclass(frozen=True)
class TorqueStep:
    """A declared step of tau_d, and what each filter's state is told."""

    size: float  # mu [N m], positive when it brakes positive motion (as tau_d)
    variance: float  # 1 / E [N m^2]
    statistic: float  # l
    age: int  # samples since theta
    test_error: Vector  # e_k|k per unit step of the test filter
    estimate_error: Vector  # e_k|k per unit step of the corrected filter
    estimate_size: float  # mu from the corrected filter's own innovations
    estimate_statistic: float  # l from them


@dataclass
class StepDetector:
    """The GLR test over the last `window` candidate onsets (module docstring)."""

    threshold: float  # on l
    window: int  # candidate onsets [samples]
    max_std: float  # [N m] of mu, at most, to declare
    blanking: int  # samples after a step before the next may be declared
    repeat_window: int = 0  # samples after a step in which one of the same sign is not declared
    # c and E of the candidates, the youngest first (age 1, 2, ..); None after a reset: the sample
    # that follows it starts the first candidate.
    _correlations: list[float] | None = None
    _energies: list[float] = field(default_factory=list)
    _errors: list[Vector] = field(default_factory=list)  # e_k|k of each, while the test filter's gain varies
    # The corrected filter's last `window` samples: its signature is needed only for a step
    # about to be declared, so it is computed then.
    _history: deque[Correction] = field(default_factory=deque)
    _quiet: int = 0  # samples left of the blanking
    _since: int = 0  # samples since the last step
    _last_sign: float = 0.0  # of the last step's size

    def reset(self) -> None:
        """Forget the candidates: a sample either filter did not correct breaks their signatures."""
        self._correlations, self._errors = None, []
        self._history.clear()

    def update(self, innovation: float, innovation_variance: float, test: Signature | Correction,
               estimate: Correction) -> TorqueStep | None:
        """One corrected sample: the test filter's nu, S and gain, the corrected filter's sample; the step.

        The test filter's gain: constant (its Signature; S may still vary), or this sample's
        (a Correction), which propagates each candidate's error. The candidates are forgotten
        whenever the gain stops being constant (a gap, an outlier, a step).
        """
        history = self._history
        history.append(estimate)
        if len(history) > self.window:
            history.popleft()
        self._quiet = max(0, self._quiet - 1)
        self._since += 1
        previous = self._correlations
        if previous is None:
            self._correlations, self._energies, self._errors = [], [], []
            return None
        # The candidate `age` samples old: c and E of age - 1 at the last sample, plus rho_age nu / S and rho_age^2 / S.
        rhos: Sequence[float]
        squares: Sequence[float]
        errors: Sequence[Vector]
        if isinstance(test, Correction):
            propagated = [_propagate(error, test) for error in (_UNIT_STEP, *self._errors[:self.window - 1])]
            errors = self._errors = [error for error, _ in propagated]
            rhos = [rho for _, rho in propagated]
            squares = [rho * rho for rho in rhos]
        else:
            rhos, squares, errors = test.rhos, test.squares, test.errors
        scaled, inverse = innovation / innovation_variance, 1.0 / innovation_variance
        correlations = [rho * scaled + c for rho, c in zip(rhos, (0.0, *previous), strict=False)]
        energies = [square * inverse + e for square, e in zip(squares, (0.0, *self._energies), strict=False)]
        self._correlations, self._energies = correlations, energies
        if self._quiet:
            return None
        min_energy = 1.0 / self.max_std**2
        statistics = [c * c / e if e >= min_energy else 0.0 for c, e in zip(correlations, energies, strict=True)]
        best = max(statistics)
        if not best > self.threshold:
            return None
        age = statistics.index(best) + 1
        step = self._declared(age, correlations[age - 1], energies[age - 1], errors[age - 1])
        if step is None:
            return None
        self._correlations, self._energies, self._errors = [], [], []
        self._quiet = self.blanking
        if self._since <= self.repeat_window and step.size * self._last_sign > 0.0:
            return None  # the same again: a model error the filter cannot follow, not a step
        self._since, self._last_sign = 0, math.copysign(1.0, step.size)
        return step

    def _declared(self, age: int, correlation: float, energy: float, test_error: Vector) -> TorqueStep | None:
        """The step of a candidate beyond the threshold, if the corrected filter agrees and it is finite.

        Agrees: its own innovations point the same way (c of the same sign). Finite: a degenerate S
        could make it not.
        """
        error, own, own_energy = _UNIT_STEP, 0.0, 0.0
        for estimate in islice(self._history, len(self._history) - age, None):
            error, rho = _propagate(error, estimate)
            own += rho * estimate.innovation / estimate.innovation_variance
            own_energy += rho * rho / estimate.innovation_variance
        if not own * correlation > 0.0:
            return None
        step = TorqueStep(correlation / energy, 1.0 / energy, correlation * correlation / energy, age, test_error,
                          error, own / own_energy, own * own / own_energy)
        finite = all(math.isfinite(v) for v in (step.size, step.variance, *step.test_error, *step.estimate_error))
        return step if finite else None
