"""A quantised reading as an interval: the moments of a Gaussian conditioned on it (ROS-free).

An encoder reads k q when the position plus its noise lies in [k q - q/2, k q + q/2). Taken as a
measurement with white noise of variance q^2/12 + sigma^2, a run of equal readings pulls the
estimate to the count's centre, wherever in the count the axis is (at 12 bits: stopped 0.1-0.2 of
a count off, the estimate at the centre). Conditioning instead on the reading's interval, as in
Curry's filter for quantised measurements (R. E. Curry, "Estimation and Control with Quantized
Measurements", 1970): y = phi + n ~ N(phi_hat, P_00 + sigma^2) before the reading; after it, y is
that Gaussian truncated to the interval, whose mean and variance have closed forms; the state,
jointly Gaussian with y, moves by the Kalman gain times the mean's shift, and its covariance by
the gain times the variance's change. Inside the interval and far from its ends a reading adds
nothing (set membership); near an end, or at a count change, it pins the estimate.
"""

from __future__ import annotations

import math

__all__ = ["truncated_normal_moments"]

_SQRT_HALF = math.sqrt(0.5)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
# Beyond this many standard deviations from the mean, an interval's far side is treated by the
# tail's asymptote (mean a + 1/a, variance 1/a^2, relative error ~ 2/a^2): erfc underflows at ~37.
_ASYMPTOTE = 30.0


def _pdf(x: float) -> float:
    return _INV_SQRT_2PI * math.exp(-0.5 * x * x) if math.isfinite(x) else 0.0


def _pdf_moment(x: float, pdf: float) -> float:
    return x * pdf if math.isfinite(x) else 0.0  # x phi(x) -> 0 at +-inf


def _standard_moments(low: float, high: float) -> tuple[float, float]:
    """Mean and variance of N(0, 1) conditioned on [low, high], with low + high >= 0."""
    if low > _ASYMPTOTE:  # an interval narrower than that tail's spread is about uniform
        return min(low + 1.0 / low, 0.5 * (low + high)), min(1.0 / (low * low), (high - low) ** 2 / 12.0)
    if low > 0.0:  # both ends in the upper tail: differences of erfc, not of numbers near 1
        mass = 0.5 * (math.erfc(low * _SQRT_HALF) - math.erfc(high * _SQRT_HALF))
    else:
        mass = 0.5 * (math.erf(high * _SQRT_HALF) - math.erf(low * _SQRT_HALF))
    p_low, p_high = _pdf(low), _pdf(high)
    mean = (p_low - p_high) / mass
    variance = 1.0 + (_pdf_moment(low, p_low) - _pdf_moment(high, p_high)) / mass - mean * mean
    return mean, max(variance, 0.0)


def truncated_normal_moments(mean: float, variance: float, low: float, high: float) -> tuple[float, float]:
    """Mean and variance of N(mean, variance) conditioned on lying in [low, high] (variance > 0, low < high)."""
    std = math.sqrt(variance)
    a, b = (low - mean) / std, (high - mean) / std
    mirrored = a + b < 0.0  # work on the side where the interval's middle is at or above the mean
    if mirrored:
        a, b = -b, -a
    standard_mean, standard_variance = _standard_moments(a, b)
    if mirrored:
        standard_mean = -standard_mean
    return mean + std * standard_mean, variance * standard_variance
