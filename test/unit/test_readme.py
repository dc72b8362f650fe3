"""The README documents every parameter of every node schema."""

from __future__ import annotations

from conftest import REPO
from gaze_sim.schema import AXIS, GLOBAL


def test_every_simulator_parameter_is_in_the_readme_table() -> None:
    readme = (REPO / "README.md").read_text()
    for spec in GLOBAL:
        assert f"| `{spec.name}` |" in readme
    for spec in AXIS:
        assert f"| `<joint>.{spec.name}` |" in readme
