"""How good a saccade was, from sampled data (ROS-free): settle time, overshoot, current switches."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

SETTLE_BAND = math.radians(0.05)  # "settled": within +-0.05 deg of the target and staying


@dataclass(frozen=True)
class SaccadeMetrics:
    """How one saccade went, against the settle band."""

    settle_time: float  # [s] from the sample the target acted at to the first sample of staying in band
    overshoot: float  # [rad] beyond the target in the direction of the move (>= 0)
    sign_switches_until_settled: int  # of the commanded current
    sign_switches: int  # of the commanded current over the whole window
    settled: bool  # in band at the end of the window


def sign_switches(currents: Sequence[float]) -> int:
    """Changes of sign of the current, zeros skipped."""
    signs = [math.copysign(1.0, c) for c in currents if c != 0.0]
    return sum(1 for a, b in zip(signs, signs[1:]) if a != b)


def saccade_metrics(times: Sequence[float], positions: Sequence[float], currents: Sequence[float], *,
                    start: float, goal: float, step_time: float, band: float = SETTLE_BAND) -> SaccadeMetrics:
    """The saccade from `start` to `goal` whose target acted at `step_time` [s].

    `times`, `positions` [rad] and `currents` [A] are the samples of the window after the step
    (up to the next one), in order.
    """
    t = np.asarray(times)
    error = np.asarray(positions) - goal
    direction = math.copysign(1.0, goal - start)
    outside = np.flatnonzero(np.abs(error) > band)
    settled = bool(outside.size == 0 or outside[-1] < t.size - 1)
    sample_time = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if outside.size == 0:
        settle_time = 0.0
    else:
        settle_time = float(t[outside[-1]] + sample_time - step_time)
    settled_index = int(np.searchsorted(t, step_time + settle_time))
    return SaccadeMetrics(
        settle_time=settle_time,
        overshoot=max(0.0, float(np.max(error * direction))),
        sign_switches_until_settled=sign_switches(list(currents)[:settled_index]),
        sign_switches=sign_switches(currents),
        settled=settled,
    )
