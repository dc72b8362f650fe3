"""The plumbing bench runs the suite's message pattern to its end, in one process and with a remote reader."""

from __future__ import annotations

import math

import pytest

from gaze_control.tools.bench.plumbing import run


@pytest.mark.parametrize("remote", [False, True])
def test_the_plumbing_bench_runs_every_tick_and_gives_figures(
        domain_id: int, monkeypatch: pytest.MonkeyPatch, remote: bool) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    per_tick, rate = run(300, remote)  # returns once the driver's 300th command came
    assert math.isfinite(per_tick) and per_tick > 0.0
    assert math.isfinite(rate) and rate > 0.0
