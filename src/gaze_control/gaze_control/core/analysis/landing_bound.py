"""How well any estimator can know where an axis comes to rest, from its encoder readings (ROS-free).

A reading is the position plus Gaussian noise sigma, rounded to counts q. Its Fisher information
about the position, `reading_information`, is sum_k p_k'(x)^2 / p_k(x) over the counts k it can
read: large near a count boundary (where the noise flips the reading), about nothing in the middle
of a count once sigma is well below q. `rest_position_bound` adds it up along a path that comes to
rest and gives the Cramer-Rao bound on the rest position for an estimator that knows the path's
shape exactly but for offsets in position, velocity and (optionally) acceleration, i.e. for the
model errors a real estimator has (tau_d, a J_hat 1-2 % off). No unbiased estimator does better,
so a controller that must land within the bound's spread of a count's middle cannot do it reliably
from the readings alone (tools.bench.landing_bound, issue 12 item 1 at 12 bits).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["reading_information", "rest_position_bound", "landing_fail_probability"]

_SPREAD = 8.0  # [sigma] counts farther than this from the position are never read


def reading_information(position: float, count: float, noise: float) -> float:
    """Fisher information [1/rad^2] of one reading about `position` [rad]: noise `noise` [rad], counts of `count`.

    Reading k q with probability p_k = Phi(((k + 1/2) q - x) / sigma) - Phi(((k - 1/2) q - x) / sigma).
    Infinite without noise (a boundary pins the position); noise > 0 required.
    """
    if noise <= 0.0:
        raise ValueError("reading_information needs noise > 0")
    low = math.floor((position - _SPREAD * noise) / count)
    high = math.ceil((position + _SPREAD * noise) / count)
    total = 0.0
    for k in range(low, high + 1):
        lower, upper = ((k - 0.5) * count - position) / noise, ((k + 0.5) * count - position) / noise
        p = 0.5 * (math.erfc(-upper / math.sqrt(2.0)) - math.erfc(-lower / math.sqrt(2.0)))
        if p <= 1e-300:
            continue
        density = (math.exp(-0.5 * lower * lower) - math.exp(-0.5 * upper * upper)) / (noise * math.sqrt(2.0 * math.pi))
        total += density * density / p
    return total


def rest_position_bound(positions: Sequence[float], rest_index: int, count: float, noise: float, *,
                        unknowns: int = 2) -> float:
    """The Cramer-Rao bound [rad, one std] on the rest position of a path read up to `rest_index`.

    `positions` [rad] are the true positions of the samples read (the last one at `rest_index`
    within them, where the axis has come to rest). The estimator knows the path but for a
    polynomial offset in the time before rest with `unknowns` coefficients (1: position; 2: and
    velocity; 3: and acceleration); after rest the offset stays. Infinite if the readings cannot
    tell the offsets apart.
    """
    if not 1 <= unknowns <= 3:
        raise ValueError("unknowns must be 1, 2 or 3")
    info = np.array([reading_information(x, count, noise) for x in positions])
    before = np.minimum(np.arange(len(positions)) - rest_index, 0).astype(float)  # samples before rest, <= 0
    basis = np.stack([before**j / math.factorial(j) for j in range(unknowns)])
    fisher = (basis * info) @ basis.T
    try:
        covariance = np.linalg.inv(fisher)
    except np.linalg.LinAlgError:
        return math.inf
    return math.sqrt(covariance[0, 0]) if covariance[0, 0] > 0.0 else math.inf


def landing_fail_probability(spread: float, half_width: float, noise: float, samples: int, points: int = 801) -> float:
    """The chance that an axis resting at N(0, spread^2) [rad] from the middle of a span reads outside it.

    The span is +-`half_width` [rad] about its middle (core.encoder.ReadableSpan: a reading is
    outside it exactly when the position plus noise is); `samples` readings with noise `noise`
    [rad]. The failing share of landings for a controller that knows the rest position to `spread`
    and aims at the middle.
    """
    offsets = np.linspace(-6.0 * spread, 6.0 * spread, points) if spread > 0.0 else np.zeros(1)
    weights = np.exp(-0.5 * (offsets / spread) ** 2) if spread > 0.0 else np.ones(1)
    weights /= weights.sum()
    scale = noise * math.sqrt(2.0)
    erfc = np.vectorize(math.erfc)
    per_sample = 0.5 * (erfc((half_width - offsets) / scale) + erfc((half_width + offsets) / scale))
    fails = -np.expm1(samples * np.log1p(-np.minimum(per_sample, 1.0 - 1e-16)))
    return float(np.sum(weights * fails))
