"""Parameter schemas: checks name the field and range; the YAML files in config/ are valid."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from gaze_msgs_py.errors import ParameterValueError
from gaze_msgs_py.parameters import ParameterSpec, check_values
from gaze_sim.schema import SCHEMA, load_values

from conftest import CONFIG

INERTIA = ParameterSpec("pan.inertia", 0.026, "J", "kg m^2", 1e-6, 10.0)


def test_a_float_spec_accepts_integers_and_refuses_out_of_range_naming_it() -> None:
    assert INERTIA.check(1) == 1.0
    with pytest.raises(ParameterValueError, match=r"pan.inertia = -1.0 is out of range: allowed \[1e-06, 10\] kg m\^2"):
        INERTIA.check(-1.0)
    with pytest.raises(ParameterValueError, match=r"pan.inertia = nan is out of range"):
        INERTIA.check(math.nan)
    with pytest.raises(ParameterValueError, match=r"pan.inertia: expected a float, got 'x'"):
        INERTIA.check("x")


def test_choices_are_enforced() -> None:
    spec = ParameterSpec("control_mode", "hybrid", "law", choices=("hybrid", "state_space"))
    with pytest.raises(ParameterValueError, match="control_mode = 'pid' is out of range: allowed one of hybrid, "):
        spec.check("pid")


def test_unknown_names_are_refused() -> None:
    with pytest.raises(ParameterValueError, match=r"unknown parameter\(s\) pan.inertai"):
        check_values(SCHEMA, {"pan.inertai": 0.1})


def test_every_config_file_is_valid_for_the_simulator() -> None:
    files = sorted(CONFIG.glob("head_*.yaml"))
    assert len(files) >= 2
    for path in files:
        load_values(path)


def test_later_files_override_earlier(tmp_path: Path) -> None:
    override = tmp_path / "override.yaml"
    override.write_text("/**/gaze_sim:\n  ros__parameters:\n    pan:\n      inertia: 0.03\n")
    assert load_values(CONFIG / "head_3c.yaml", override)["pan.inertia"] == 0.03
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/gaze_sim:\n  ros__parameters:\n    pan:\n      upper_limit: -2.0\n")
    with pytest.raises(ParameterValueError, match=r"pan.lower_limit = .* allowed < pan.upper_limit = -2.0"):
        load_values(CONFIG / "head_3c.yaml", bad)
