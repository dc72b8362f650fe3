"""The head's recent joint angles, to know where it looked when an image was captured (ROS-free)."""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque

from gaze_msgs_py.errors import GazeError

__all__ = ["JointHistory", "OutsideHistory"]


class OutsideHistory(GazeError, ValueError):
    """A stamp before the oldest kept sample, or too far after the newest."""


def _stamp(sample: tuple[int, float, float]) -> int:
    return sample[0]


class JointHistory:
    """(pan, tilt) by stamp over the last `span` [s]; linear interpolation between samples.

    A stamp after the newest sample by at most `future_tolerance` [s] gets the newest angles (a
    detection stamped by a clock a little ahead); further ahead, or before the oldest, it is refused.
    """

    def __init__(self, span: float, future_tolerance: float = 0.05) -> None:
        self._span_ns = round(span * 1e9)
        self._future_ns = round(future_tolerance * 1e9)
        self._samples: deque[tuple[int, float, float]] = deque()

    def add(self, stamp_ns: int, pan: float, tilt: float) -> None:
        """A sample; non-finite angles (an encoder fault) and repeated or older stamps are skipped."""
        if not (math.isfinite(pan) and math.isfinite(tilt)):
            return
        if self._samples and stamp_ns <= self._samples[-1][0]:
            return
        self._samples.append((stamp_ns, pan, tilt))
        while self._samples[0][0] < stamp_ns - self._span_ns:
            self._samples.popleft()

    @property
    def newest(self) -> tuple[int, float, float] | None:
        """(stamp_ns, pan, tilt) of the newest sample."""
        return self._samples[-1] if self._samples else None

    def at(self, stamp_ns: int) -> tuple[float, float]:
        """(pan, tilt) [rad] at `stamp_ns`; OutsideHistory saying which way it misses."""
        if not self._samples:
            raise OutsideHistory("no joint states received yet")
        oldest, newest = self._samples[0][0], self._samples[-1][0]
        if stamp_ns > newest:
            if stamp_ns - newest > self._future_ns:
                raise OutsideHistory(f"stamp {stamp_ns * 1e-9:.4f} s is {(stamp_ns - newest) * 1e-9:.3f} s after "
                                     f"the newest joint state ({newest * 1e-9:.4f} s)")
            return self._samples[-1][1], self._samples[-1][2]
        if stamp_ns < oldest:
            raise OutsideHistory(f"stamp {stamp_ns * 1e-9:.4f} s is before the oldest joint state kept "
                                 f"({oldest * 1e-9:.4f} s)")
        # Bisection on the deque itself (its stamps increase): not an array of all its stamps per call.
        index = bisect_left(self._samples, stamp_ns, key=_stamp)
        if self._samples[index][0] == stamp_ns:
            return self._samples[index][1], self._samples[index][2]
        (t0, pan0, tilt0), (t1, pan1, tilt1) = self._samples[index - 1], self._samples[index]
        w = (stamp_ns - t0) / (t1 - t0)
        return pan0 + w * (pan1 - pan0), tilt0 + w * (tilt1 - tilt0)
