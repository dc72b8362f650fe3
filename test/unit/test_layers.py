"""The import contract of the layers: core is ROS-free, nodes never reach into the simulator or the tools."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import gaze_control
import gaze_sim

PACKAGE = Path(gaze_control.__file__).parent

# Top-level names (or dotted prefixes) a layer must not import, directly or lazily inside a function.
FORBIDDEN = {
    "core": ("rclpy", "rosbags", "matplotlib", "gaze_sim", "gaze_control.nodes", "gaze_control.io",
             "gaze_control.tools", "gaze_msgs_py.contract", "gaze_msgs_py.parameters", "gaze_msgs_py.runtime",
             "sensor_msgs", "std_msgs", "diagnostic_msgs", "rosgraph_msgs", "builtin_interfaces"),
    "nodes": ("gaze_sim", "gaze_control.tools", "gaze_control.io", "matplotlib"),
    "io": ("gaze_sim", "gaze_control.tools", "gaze_control.nodes", "matplotlib"),
}


def imported_modules(path: Path) -> list[str]:
    """Every module an `import` or `from ... import` of the file names, at any depth."""
    names: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.extend(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module is not None and node.level == 0:
            names.append(node.module)
            names.extend(f"{node.module}.{alias.name}" for alias in node.names)
    return names


def violations(layer: str) -> list[str]:
    found = []
    for path in sorted((PACKAGE / layer).rglob("*.py")):
        for name in imported_modules(path):
            for forbidden in FORBIDDEN[layer]:
                if name == forbidden or name.startswith(forbidden + "."):
                    found.append(f"{path.relative_to(PACKAGE)} imports {name}")
    return found


@pytest.mark.parametrize("layer", sorted(FORBIDDEN))
def test_a_layer_imports_nothing_it_must_not(layer: str) -> None:
    assert (PACKAGE / layer).is_dir()
    assert violations(layer) == []


def test_the_simulator_shares_only_the_ros_free_core_of_gaze_control() -> None:
    simulator = Path(gaze_sim.__file__).parent
    found = [f"{path.name} imports {name}" for path in sorted(simulator.rglob("*.py"))
             for name in imported_modules(path)
             if name.startswith("gaze_control") and not name.startswith("gaze_control.core")]
    assert found == []


def test_the_checker_sees_a_forbidden_import(tmp_path: Path) -> None:
    module = tmp_path / "m.py"
    module.write_text("def f():\n    from rclpy.node import Node\n    import gaze_sim.plant\n")
    assert imported_modules(module) == ["rclpy.node", "rclpy.node.Node", "gaze_sim.plant"]


def test_importing_every_core_module_loads_no_ros_and_no_plotting() -> None:
    modules = sorted(
        "gaze_control." + ".".join(path.relative_to(PACKAGE).with_suffix("").parts)
        for path in (PACKAGE / "core").rglob("*.py"))
    modules = [m.removesuffix(".__init__") for m in modules]
    code = (
        "import sys\n"
        + "".join(f"import {name}\n" for name in modules)
        + "bad = sorted(m for m in sys.modules if m.split('.')[0] in ('rclpy', 'matplotlib', 'gaze_sim', 'rosbags'))\n"
        + "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
