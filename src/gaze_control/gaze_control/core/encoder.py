"""What a quantising encoder reads near a target at rest (ROS-free): the span that reads within a band.

An encoder of count q reads k q for a position (plus noise) in [k q - q/2, k q + q/2). The
readings within `band` of a target are the counts k_lo..k_hi, and the positions that read as one of
them span [k_lo q - q/2, k_hi q + q/2]: not the band itself. At 12 bits (q = 0.088 deg) and 10 deg
only count 114 lies within 0.05 deg of the target (113.78 q), so a reading is in the band once the
axis is within 0.025 deg on the near side; at 20 deg counts 227 and 228 do, and one is from 0.093
deg. The controller aims a resting target at the span's middle (control.hybrid.rest_aim); the
saccade analysis judges against the span: when an ideal move first reads in the band, and how
likely an axis held at the middle is to read outside it (noise of std sigma), its honest bounds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ReadableSpan", "readable_span"]


@dataclass(frozen=True)
class ReadableSpan:
    """The positions [rad] that read within a band of a target: [low, high]."""

    low: float
    high: float

    @property
    def middle(self) -> float:
        """The position farthest from a reading outside [rad]."""
        return 0.5 * (self.low + self.high)

    def near_edge_distance(self, target: float, start: float) -> float:
        """How far from `target` [rad] a move from `start` first reads within the band (may exceed it)."""
        return target - self.low if start < target else self.high - target

    def outside_probability(self, noise: float, samples: int) -> float:
        """Chance that an axis held at the middle reads outside at least once in `samples` readings.

        Noise of std `noise` [rad], independent per reading; 0 without noise.
        """
        if noise <= 0.0 or samples <= 0:
            return 0.0
        half_width = 0.5 * (self.high - self.low)
        per_sample = math.erfc(half_width / (noise * math.sqrt(2.0)))  # both sides: 2 Q(h / sigma)
        return -math.expm1(samples * math.log1p(-per_sample))


def readable_span(target: float, count: float, band: float) -> ReadableSpan | None:
    """The span of positions whose reading (counts of `count` [rad]) lies within `band` [rad] of `target`.

    None when no count lies within the band.
    """
    lowest, highest = math.ceil((target - band) / count), math.floor((target + band) / count)
    if lowest > highest:
        return None
    return ReadableSpan((lowest - 0.5) * count, (highest + 0.5) * count)
