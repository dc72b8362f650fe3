"""What a quantising encoder's reading says about the position: an interval, not a point (ROS-free).

The driver reads y = round((phi + n) / q) q, n ~ N(0, sigma^2): the reading says that phi + n lies in
[y - q/2, y + q/2], nothing more. Taken as a point measurement y of variance q^2/12 + sigma^2 (the
filter of section IV), it is biased where it matters: when the reading has just flipped into a new
count, phi is at the count's edge, half a count from y, and while the axis rests within a count the
reading carries no news, yet every sample pulls the estimate to y. With a Gaussian prior of phi,
N(m, p), the pre-quantisation reading z = phi + n is N(m, s^2), s^2 = p + sigma^2, and the
posterior of the state given z in the interval has exact moments from those of z truncated to it
(`truncated_moments`): the filter's update with them is the moment-matched (assumed density)
update. It tends to the ordinary one when s >> q (fast motion or a noisy encoder), to a clamp of
the prediction into the count when s << q, and a flip makes it a measurement of the edge crossed.
The Kalman filter uses it for a quiet encoder only (kalman module docstring, Quantisation).
"""

from __future__ import annotations

import math

__all__ = ["truncated_moments"]

_SQRT_HALF = math.sqrt(0.5)
_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)
# Beyond this many std the Gaussian tail is taken as its exponential limit: exp(-z^2 / 2) and the
# difference of erfc values lose their digits further out.
_TAIL = 8.0


def _exponential_tail(distance: float, width: float, std: float) -> tuple[float, float]:
    """Mean offset from the near edge and variance of a Gaussian tail `distance` [rad] beyond the mean.

    On [0, width] the density exp(-(d + u)^2 / 2 s^2) is nearly exp(-lambda u): a truncated
    exponential, its rate from the tail's mean, s (1/a - 2/a^3) for a = d / s (the Mills ratio).
    """
    alpha = distance / std
    rate = 1.0 / (std * (1.0 / alpha - 2.0 / alpha**3))
    span = rate * width
    if span > 300.0:  # exp(-span) is below any digit of the result
        return 1.0 / rate, 1.0 / rate**2
    growth = math.expm1(span)
    mean = 1.0 / rate - width / growth
    variance = 1.0 / rate**2 - width**2 * (growth + 1.0) / growth**2
    return mean, max(variance, 0.0)


def truncated_moments(mean: float, std: float, low: float, high: float) -> tuple[float, float]:
    """Mean and variance of N(mean, std^2) truncated to [low, high] (std > 0, low < high)."""
    alpha, beta = (low - mean) / std, (high - mean) / std
    if alpha < -_TAIL and beta > _TAIL:  # both bounds beyond the tails: nothing is cut (to 1e-15)
        return mean, std**2
    if alpha > _TAIL:
        offset, variance = _exponential_tail(low - mean, high - low, std)
        return low + offset, variance
    if beta < -_TAIL:
        offset, variance = _exponential_tail(mean - high, high - low, std)
        return high - offset, variance
    # Z = Phi(beta) - Phi(alpha) from the tail each bound lies in, so that no digits cancel.
    if alpha > 0.0:
        mass = 0.5 * (math.erfc(alpha * _SQRT_HALF) - math.erfc(beta * _SQRT_HALF))
    elif beta < 0.0:
        mass = 0.5 * (math.erfc(-beta * _SQRT_HALF) - math.erfc(-alpha * _SQRT_HALF))
    else:
        mass = 1.0 - 0.5 * (math.erfc(-alpha * _SQRT_HALF) + math.erfc(beta * _SQRT_HALF))
    density_low = _INV_SQRT_2PI * math.exp(-0.5 * alpha * alpha)
    density_high = _INV_SQRT_2PI * math.exp(-0.5 * beta * beta)
    shift = (density_low - density_high) / mass
    spread = (alpha * density_low - beta * density_high) / mass
    return mean + std * shift, std**2 * max(1.0 + spread - shift * shift, 0.0)
