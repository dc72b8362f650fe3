"""The pairing rule of parameter estimates with samples (message m holds the estimates after m * P)."""

from __future__ import annotations

import pytest

from gaze_msgs_py.lockstep import EstimatesPairing


def test_lockstep_waits_for_the_message_of_the_sample_and_pairs_by_order() -> None:
    pairing: EstimatesPairing[str] = EstimatesPairing(2, lockstep=True)
    assert pairing.for_sample(0) is None  # message 0 not there yet: wait
    pairing.add("after 0")
    assert pairing.for_sample(0) == "after 0" and pairing.for_sample(1) == "after 0"
    assert pairing.for_sample(2) is None
    pairing.add("after 2")
    pairing.add("after 4")
    assert pairing.for_sample(3) == "after 2" and pairing.for_sample(5) == "after 4"


def test_real_time_takes_the_newest_and_keeps_no_history() -> None:
    pairing: EstimatesPairing[int] = EstimatesPairing(1, lockstep=False)
    assert pairing.for_sample(0) is None
    for m in range(1000):
        pairing.add(m)
    assert pairing.for_sample(5000) == 999 and pairing.received == 1000
    assert len(pairing._received) == 1  # private on purpose: the point of the test is no growth


def test_a_period_below_one_sample_is_refused() -> None:
    with pytest.raises(ValueError, match="estimates_period must be >= 1"):
        EstimatesPairing(0, lockstep=True)
