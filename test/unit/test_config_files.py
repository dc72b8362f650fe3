"""The suite's default parameter files are found in a checkout, in an installed prefix, or named by GAZE_CONFIG_DIR."""

from __future__ import annotations

from pathlib import Path

import pytest

from gaze_control.tools import config_files
from gaze_control.tools.config_files import ConfigNotFound, config_dir, config_file

from conftest import CONFIG

MODULE = Path("lib") / "python3.11" / "site-packages" / "gaze_control" / "tools" / "config_files.py"


def make_config(directory: Path) -> Path:
    directory.mkdir(parents=True)
    for name in config_files.MARKERS:
        (directory / name).write_text("{}\n")
    return directory


def test_a_checkout_uses_its_own_config_directory() -> None:
    assert config_dir(environment={}) == CONFIG
    assert config_file("head_5c.yaml") == CONFIG / "head_5c.yaml"


def test_an_installed_package_finds_the_share_directory_of_its_prefix(tmp_path: Path) -> None:
    share = make_config(tmp_path / "prefix" / "share" / "gaze_control" / "config")
    assert config_dir(module=tmp_path / "prefix" / MODULE, prefixes=[], environment={}) == share


def test_a_package_outside_its_prefix_finds_the_share_directory_of_the_interpreter(tmp_path: Path) -> None:
    share = make_config(tmp_path / "venv" / "share" / "gaze_control" / "config")
    module = tmp_path / "elsewhere" / MODULE
    assert config_dir(module=module, prefixes=[tmp_path / "venv"], environment={}) == share


def test_the_environment_overrides_everything(tmp_path: Path) -> None:
    chosen = make_config(tmp_path / "mine")
    assert config_dir(environment={"GAZE_CONFIG_DIR": str(chosen)}) == chosen


def test_a_wrong_environment_value_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigNotFound, match=rf"GAZE_CONFIG_DIR={tmp_path}: no suite.yaml and head_3c.yaml there"):
        config_dir(environment={"GAZE_CONFIG_DIR": str(tmp_path)})


def test_a_directory_without_every_marker_is_not_the_suites(tmp_path: Path) -> None:
    partial = tmp_path / "prefix" / "share" / "gaze_control" / "config"
    partial.mkdir(parents=True)
    (partial / "suite.yaml").write_text("{}\n")
    with pytest.raises(ConfigNotFound):
        config_dir(module=tmp_path / "prefix" / MODULE, prefixes=[], environment={})


def test_nothing_found_says_where_it_looked_and_what_to_do(tmp_path: Path) -> None:
    with pytest.raises(ConfigNotFound) as error:
        config_dir(module=tmp_path / "prefix" / MODULE, prefixes=[tmp_path / "venv"], environment={})
    message = str(error.value)
    assert str(tmp_path / "prefix" / "share" / "gaze_control" / "config") in message
    assert str(tmp_path / "venv" / "share" / "gaze_control" / "config") in message
    assert "GAZE_CONFIG_DIR" in message and "--params" in message


def test_a_missing_file_of_the_suite_is_named(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("GAZE_CONFIG_DIR", str(make_config(tmp_path / "mine")))
    with pytest.raises(ConfigNotFound, match="head_9c.yaml: no such parameter file"):
        config_file("head_9c.yaml")
