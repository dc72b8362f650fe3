"""The joint-angle history of gaze_vision: interpolation at a capture stamp, and its edges."""

from __future__ import annotations

import math

import pytest

from gaze_control.core.vision.joint_history import JointHistory, OutsideHistory

MS = 1_000_000


def history() -> JointHistory:
    h = JointHistory(span=0.01, future_tolerance=0.002)
    for k in range(20):
        h.add(k * MS, 0.01 * k, -0.02 * k)
    return h


def test_between_samples_the_angles_are_interpolated() -> None:
    assert history().at(round(15.25 * MS)) == pytest.approx((0.1525, -0.305))
    assert history().at(15 * MS) == (0.15, -0.3)


def test_the_edges() -> None:
    h = history()
    assert h.at(21 * MS) == (0.19, -0.38)  # within the future tolerance: the newest
    with pytest.raises(OutsideHistory, match="after the newest joint state"):
        h.at(22 * MS + 1)
    with pytest.raises(OutsideHistory, match="before the oldest joint state kept"):
        h.at(8 * MS)  # the span keeps 9..19 ms
    with pytest.raises(OutsideHistory, match="no joint states received yet"):
        JointHistory(1.0).at(0)


def test_nan_and_repeated_samples_are_skipped() -> None:
    h = history()
    h.add(20 * MS, math.nan, 0.0)
    h.add(19 * MS, 5.0, 5.0)
    assert h.newest == (19 * MS, 0.19, -0.38)
