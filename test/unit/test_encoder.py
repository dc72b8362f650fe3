"""What a quantising encoder reads near a resting target (core.encoder): span, near edge, risk of reading outside."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gaze_control.core.encoder import readable_span

BAND = math.radians(0.05)
COUNT_12 = 2.0 * math.pi / 4096  # 0.088 deg


@pytest.mark.parametrize(("goal_deg", "low", "high"), [
    (10.0, 113.5, 114.5),  # 113.78 counts: 114 alone reads within 0.05 deg
    (20.0, 226.5, 228.5),  # 227.56: 227 and 228
    (-10.0, -114.5, -113.5),
])
def test_the_span_is_that_of_the_counts_within_the_band(goal_deg: float, low: float, high: float) -> None:
    span = readable_span(math.radians(goal_deg), COUNT_12, BAND)
    assert span is not None
    assert (span.low / COUNT_12, span.high / COUNT_12) == pytest.approx((low, high), abs=1e-9)
    assert span.middle == pytest.approx(0.5 * (low + high) * COUNT_12, abs=1e-15)


def test_no_count_within_the_band_has_no_span() -> None:
    assert readable_span(math.radians(10.0), 2.0 * math.pi / 64, BAND) is None


def test_a_move_reads_in_the_band_at_the_span_s_near_edge() -> None:
    goal = math.radians(10.0)
    span = readable_span(goal, COUNT_12, BAND)
    assert span is not None
    # From below: the position must come within 0.025 deg (113.78 - 113.5 counts), not 0.05.
    assert math.degrees(span.near_edge_distance(goal, -goal)) == pytest.approx(0.0245, abs=1e-4)
    # From above: 114.5 - 113.78 counts, 0.063 deg: the reading is in the band before the position is.
    assert math.degrees(span.near_edge_distance(goal, 2.0 * goal)) == pytest.approx(0.0634, abs=1e-4)


def test_the_risk_of_a_reading_outside_is_that_of_the_noise_beyond_the_half_span() -> None:
    """12 bits, 2e-4 rad of noise, held at the middle of one count: 3.8 sigma to either edge."""
    goal, noise, samples = math.radians(10.0), 2e-4, 300
    span = readable_span(goal, COUNT_12, BAND)
    assert span is not None
    risk = span.outside_probability(noise, samples)
    rng = np.random.default_rng(7)
    readings = np.round((span.middle + noise * rng.standard_normal((4000, samples))) / COUNT_12) * COUNT_12
    seen = np.mean(np.any(np.abs(readings - goal) > BAND, axis=1))
    assert risk == pytest.approx(0.037, abs=0.002)
    assert seen == pytest.approx(risk, abs=4.0 * math.sqrt(risk * (1.0 - risk) / 4000))
    assert span.outside_probability(0.0, samples) == 0.0
    assert span.outside_probability(noise, 0) == 0.0
