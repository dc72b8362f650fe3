"""The fault suite's kill cases: which deaths stop the current, and the count of samples at 0 A."""

from __future__ import annotations

import pytest

from gaze_control.tools import faults
from gaze_control.tools.bringup import AUX_CONTAINER


@pytest.mark.parametrize(("name", "stops"), [("gaze_controller", True), ("state_estimator", True),
                                             ("parameter_estimator", False), (AUX_CONTAINER, False)])
def test_only_the_controller_or_state_estimator_dying_stops_the_current(name: str, stops: bool) -> None:
    # gaze_head_aux's death left the controller driving: waiting for its current to go to 0 A and flow
    # again waited out 30 s, and the head at its target 0.1 s after the kill was reported 30 s late.
    assert faults._stops_the_current(name) is stops


def test_zero_samples_counts_those_with_no_current_on_every_joint_since_the_tick() -> None:
    trace = faults.Trace()
    trace.applied = {9: {"pan": 0.0, "tilt": 0.0}, 10: {"pan": 0.0, "tilt": 0.0}, 11: {"pan": 0.0, "tilt": 0.2},
                     12: {"pan": 0.1, "tilt": 0.2}, 13: {"pan": 0.0, "tilt": 0.0}}
    assert faults.zero_samples(trace, 10) == 2
