"""The torque-step scan of issue 12, item 3 (tools.bench.torque_steps) and run_loop's torque_step."""

from __future__ import annotations

import math

import pytest

from gaze_control.io.target_script import saccade_script
from gaze_control.tools.bench.baseline import references, step_move
from gaze_control.tools.bench.loop import LoopSetup, loop_setup, run_loop
from gaze_control.tools.bench.settings import HOLD, JOINT
from gaze_control.tools.bench.torque_steps import HEADER, scan_row, torque_scan
from gaze_control.tools.experiments import DWELL

from conftest import CONFIG


@pytest.fixture(scope="module")
def setup_3c() -> LoopSetup:
    return loop_setup([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"])


def test_a_torque_step_changes_the_run_from_its_sample_on_only(setup_3c: LoopSetup) -> None:
    script = saccade_script(JOINT, (math.radians(10.0),), start=HOLD, dwell=DWELL)
    targets = references(script, step_move, setup_3c.sample_time)[:700]
    plain = run_loop(setup_3c, setup_3c.controller, targets)
    assert run_loop(setup_3c, setup_3c.controller, targets, torque_step=None).measured == plain.measured
    stepped = run_loop(setup_3c, setup_3c.controller, targets, torque_step=(550, -1.0))
    # The torque acts over (t_550, t_551]: the reading at 551 is the first it can move.
    assert stepped.measured[:551] == plain.measured[:551]
    assert stepped.measured[551:] != plain.measured[551:]


def test_the_scan_judges_the_saccade_per_step_time_and_with_the_torque_constant(setup_3c: LoopSetup) -> None:
    # 120 ms is the bench's case, in the braking; 380 ms is after the saccade settled.
    scan = torque_scan(setup_3c, -1.0, [120, 380])
    assert [s.direction for s in scan.stepped] == ["+", "+"]
    late = scan.stepped[1]
    assert scan.worst[0] == 120 and scan.worst[1].overshoot_deg > late.overshoot_deg
    assert scan.beyond(limit=late.overshoot_deg) == [120]
    assert scan.constant.settled and scan.constant.overshoot_deg < scan.worst[1].overshoot_deg
    row = scan_row(scan)
    assert row.startswith("| head_3c |") and row.count("|") == HEADER.splitlines()[0].count("|")
