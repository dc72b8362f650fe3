"""gaze-experiment end to end in short forms: real nodes, real bags; reports checked against the bags."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gaze_control.core.analysis.saccade_metrics import SETTLE_BAND
from gaze_control.io.bags import read_ros_messages
from gaze_control.tools import experiments
from gaze_msgs_py import contract

from conftest import CONFIG

PARAMS_3C = [CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"]


def bag_series(bag: Path, topic: str) -> tuple[np.ndarray, np.ndarray]:
    """Sample times [s] and pan values straight from the bag (position, or effort for commands)."""
    rows = [(contract.stamp_to_ns(m.message.header.stamp) * 1e-9,
             m.message.effort[0] if topic == contract.CURRENT_COMMAND else m.message.position[0])
            for m in read_ros_messages(bag, [contract.topic(topic)])]
    times, values = zip(*rows)
    return np.array(times), np.array(values)


def check_against_bag(row: dict, bag: Path) -> None:
    """The settle time and overshoot of a report row, recomputed from the bag's joint states."""
    times, positions = bag_series(bag, contract.JOINT_STATES)
    goal = math.radians(row["amplitude_deg"]) * (1.0 if row["direction"] == "+" else -1.0)
    window = (times >= row["time"]) & (times < row["time"] + 0.4)
    error = positions[window] - goal
    outside = np.flatnonzero(np.abs(error) > SETTLE_BAND)
    settle_ms = (times[window][outside[-1]] + 1e-3 - row["time"]) * 1e3
    assert settle_ms == pytest.approx(row["settle_ms"], abs=1e-6)
    overshoot = max(0.0, float(np.max(error * math.copysign(1.0, goal))))
    assert math.degrees(overshoot) == pytest.approx(row["overshoot_deg"], abs=1e-9)


def test_saccades_from_the_command_line_in_processes(child_env: dict[str, str], tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "gaze_control.tools.experiments", "saccades", "--amplitudes", "10", "--modes", "hybrid",
         "--params", str(PARAMS_3C[0]), "--params", str(PARAMS_3C[1]),
         "--bag", str(tmp_path / "bags"), "--out", str(tmp_path / "report")],
        capture_output=True, text=True, env=child_env, timeout=240,
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "of sim time" in result.stderr  # the progress line
    report = json.loads((tmp_path / "report" / "saccades.json").read_text())
    rows = report[0]["saccades"]
    assert [(r["amplitude_deg"], r["direction"]) for r in rows] == [(10.0, "+"), (10.0, "-")]
    bag = tmp_path / "bags" / "saccades-head_3c-hybrid"
    for row in rows:
        check_against_bag(row, bag)
        assert row["overshoot_deg"] <= 0.05 and row["ratio"] <= 1.15
    assert report[0]["convergence_s"] is not None and report[0]["convergence_s"] < 2.0
    figures = report[0]["figures"]
    assert len(figures) == 4 and all((tmp_path / "report").exists() for _ in figures)
    assert "| head_3c | hybrid | 10 | + |" in (tmp_path / "report" / "saccades.md").read_text()


@pytest.mark.parametrize("name", ["sawtooth", "pursuit", "camera-swap"])
def test_the_other_experiments_in_process(
        domain_id: int, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, name: str) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))
    reports = experiments.run_all(name, PARAMS_3C, [math.radians(10.0)], ["hybrid"], tmp_path / "bags",
                                  tmp_path / "report", in_process=True, swap_to=CONFIG / "head_5c.yaml")
    report = reports[0]
    bag = tmp_path / "bags" / f"{name}-head_3c-hybrid"
    times, _ = bag_series(bag, contract.JOINT_STATES)
    assert np.all(np.diff(times) == pytest.approx(1e-3))  # every sample, none twice
    assert len(report.figures) == 4
    if name == "pursuit":
        assert report.pursuit_rms_deg is not None and report.pursuit_rms_deg <= 0.05
        assert report.mode_switches <= 2  # at most the catch-up saccade as the sine sets off from rest
    elif name == "sawtooth":
        assert report.mode_switches == 2 * 4  # one saccade each way per jump, four jumps
    else:
        swapped = [row for row in report.saccades if "->" in row.plant]
        assert swapped and all(row.overshoot_deg <= 0.5 for row in report.saccades)
        for row in report.saccades:
            check_against_bag(row.__dict__, bag)
