"""The experiments judge saccades against the plant the simulator ran, whatever its file is called."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from gaze_control.core.analysis.minimum_time import minimum_time
from gaze_control.tools.experiments.analysis import true_axis
from gaze_control.tools.true_plant import true_model

from conftest import CONFIG

A = math.radians(10.0)


def bound_ms(params: list[Path]) -> float:
    axis = true_axis(params, "pan")
    return minimum_time(true_model(axis.plant), axis.plant.torque_constant, axis.max_current, -A, A) * 1e3


@pytest.mark.parametrize("plant, expected_ms", [("head_3c", 84.4), ("head_5c", 111.3)])
def test_the_bound_is_that_of_the_given_plant_file_under_any_name(plant: str, expected_ms: float,
                                                                   tmp_path: Path) -> None:
    renamed = shutil.copy(CONFIG / f"{plant}.yaml", tmp_path / "my_platform.yaml")
    assert bound_ms([CONFIG / "suite.yaml", renamed]) == pytest.approx(expected_ms, abs=0.05)
    assert bound_ms([CONFIG / "suite.yaml", renamed]) == bound_ms([CONFIG / "suite.yaml", CONFIG / f"{plant}.yaml"])


def test_a_plant_given_in_a_later_file_overrides_the_earlier_one(tmp_path: Path) -> None:
    override = tmp_path / "heavier.yaml"
    override.write_text("/**/gaze_sim:\n  ros__parameters:\n    pan:\n      inertia: 0.045\n")
    assert true_axis([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml", override], "pan").plant.inertia == 0.045
