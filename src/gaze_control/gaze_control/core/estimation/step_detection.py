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
effect on the readings is 0.4 and then 1.6 counts). Both filters run on the same samples; the
signature of each is tracked with its own gains, and both are corrected. A step is declared only
if the corrected filter's own innovations point the same way (c of the same sign).

A model error looks like a step too: an inertia estimate off by g gives a torque g k_m I that
appears when the current does (after a camera swap to half the inertia, 5 N m at full current).
The test filter follows it more slowly than the suite's filter, so it declares it again and again
in the same direction; within `repeat_window` samples of a step, one of the same sign is taken
for that and not declared (measured on the swap to 0.5x: the first saccade after it 3.3x the
bound without this rule, 1.25x with it, 1.20x with no test at all).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

__all__ = ["Correction", "StepDetector", "TorqueStep"]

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


@dataclass(slots=True)
class _Onset:
    """One candidate theta: the test filter's error per unit step, c, E and l."""

    error: Vector = _UNIT_STEP
    correlation: float = 0.0  # c [1/(N m)]
    energy: float = 0.0  # E [1/(N m)^2]
    statistic: float = 0.0  # l = c^2 / E

    def add(self, test: Correction) -> None:
        """One more sample of the test filter."""
        self.error, rho = _propagate(self.error, test)
        self.correlation += rho * test.innovation / test.innovation_variance
        self.energy += rho * rho / test.innovation_variance
        if self.energy > 0.0:
            self.statistic = self.correlation * self.correlation / self.energy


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
    _onsets: list[_Onset] = field(default_factory=list)
    # The corrected filter's last `window` samples: its signature is needed only for a step
    # about to be declared, so it is computed then (half the cost of every sample).
    _history: list[Correction] = field(default_factory=list)
    _quiet: int = 0  # samples left of the blanking
    _since: int = 0  # samples since the last step
    _last_sign: float = 0.0  # of the last step's size

    def reset(self) -> None:
        """Forget the candidates: a sample either filter did not correct breaks their signatures."""
        self._onsets.clear()
        self._history.clear()

    def update(self, test: Correction, estimate: Correction) -> TorqueStep | None:
        """One corrected sample of both filters; the step declared at it, if any."""
        self._history.append(estimate)
        del self._history[:-self.window]
        min_energy = 1.0 / self.max_std**2
        best: tuple[int, _Onset] | None = None
        for age, onset in zip(range(len(self._onsets), 0, -1), self._onsets, strict=True):
            onset.add(test)
            if onset.energy >= min_energy and (best is None or onset.statistic > best[1].statistic):
                best = age, onset
        self._quiet = max(0, self._quiet - 1)
        self._since += 1
        step = None
        if best is not None and best[1].statistic > self.threshold and self._quiet == 0:
            step = self._declared(*best)
        if step is not None:
            self._onsets.clear()
            self._quiet = self.blanking
            if self._since <= self.repeat_window and step.size * self._last_sign > 0.0:
                step = None  # the same again: a model error the filter cannot follow, not a step
            else:
                self._since, self._last_sign = 0, math.copysign(1.0, step.size)
        self._onsets.append(_Onset())
        del self._onsets[:-self.window]
        return step

    def _declared(self, age: int, onset: _Onset) -> TorqueStep | None:
        """The step of a candidate beyond the threshold, if the corrected filter agrees and it is finite.

        Agrees: its own innovations point the same way (c of the same sign). Finite: a degenerate S
        could make it not.
        """
        error, own, own_energy = _UNIT_STEP, 0.0, 0.0
        for estimate in self._history[-age:]:
            error, rho = _propagate(error, estimate)
            own += rho * estimate.innovation / estimate.innovation_variance
            own_energy += rho * rho / estimate.innovation_variance
        if not own * onset.correlation > 0.0:
            return None
        step = TorqueStep(onset.correlation / onset.energy, 1.0 / onset.energy, onset.statistic, age, onset.error,
                          error, own / own_energy, own * own / own_energy)
        finite = all(math.isfinite(v) for v in (step.size, step.variance, *step.test_error, *step.estimate_error))
        return step if finite else None
