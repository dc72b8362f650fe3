"""Parameter files read offline merge the way rclpy merges them: `/**`, the node's sections, several files.

Each case is also handed to a real rclpy Node, so the offline reader is checked against ROS itself.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.node import Node

from gaze_msgs_py.errors import GazeError, ParameterValueError
from gaze_msgs_py.parameters import ParameterSpec, addresses, load_node_values, misplaced_sections

SCHEMA = [ParameterSpec("x", 0, "x", "", -100, 100), ParameterSpec("y", 0, "y", "", -100, 100)]
NODE = "probe"
ROOT = "/"  # the probe node runs in the root namespace; the suite's nodes in /head

FILES = {
    "shared_then_node": "/**:\n  ros__parameters: {x: 1, y: 1}\nprobe:\n  ros__parameters: {x: 2}\n",
    "shared": "/**:\n  ros__parameters: {x: 3, y: 3}\n",
    "node": "probe:\n  ros__parameters: {x: 2}\n",
    "slash_node_then_wildcard": "/probe:\n  ros__parameters: {x: 5}\n/*:\n  ros__parameters: {x: 6}\n",
    "node_then_wildcard": "probe:\n  ros__parameters: {x: 2}\n/*:\n  ros__parameters: {x: 6}\n",
    "slash_node": "/probe:\n  ros__parameters: {x: 5}\n",
    "other_node": "other:\n  ros__parameters: {x: 9, z: 1}\n",
}

# (files in order, the values a node named `probe` gets)
CASES = [
    (["shared_then_node"], {"x": 2, "y": 1}),  # the node's section overrides /** after it
    (["shared_then_node", "shared"], {"x": 2, "y": 3}),  # a later /** changes /**, still before the node
    (["node", "shared"], {"x": 3, "y": 3}),  # /** first seen after the node's section: it wins
    (["shared", "node"], {"x": 2, "y": 3}),
    (["slash_node_then_wildcard"], {"x": 6, "y": 0}),
    (["node_then_wildcard", "slash_node"], {"x": 5, "y": 0}),  # `/probe` is a section of its own
    (["other_node", "node"], {"x": 2, "y": 0}),
]


def write(tmp_path: Path, names: list[str]) -> list[Path]:
    paths = []
    for name in names:
        path = tmp_path / f"{name}.yaml"
        path.write_text(FILES[name])
        paths.append(path)
    return paths


@pytest.mark.parametrize("names, expected", CASES)
def test_the_offline_values_are_those_the_node_gets(names: list[str], expected: dict[str, int],
                                                      tmp_path: Path, ros_context: Context) -> None:
    paths = write(tmp_path, names)
    assert load_node_values(SCHEMA, NODE, *paths, namespace=ROOT) == expected
    files = [argument for path in paths for argument in ("--params-file", str(path))]
    node = Node(NODE, context=ros_context, cli_args=["--ros-args", *files])
    try:
        node.declare_parameters("", [(spec.name, spec.default) for spec in SCHEMA])
        assert {spec.name: node.get_parameter(spec.name).value for spec in SCHEMA} == expected
    finally:
        node.destroy_node()


def test_a_float_written_without_a_dot_is_the_float_rclpy_reads(tmp_path: Path, ros_context: Context) -> None:
    """`3e-05` is a string to YAML 1.1 (PyYAML) but a float in a ROS 2 parameter file: read as ROS reads it."""
    schema = [ParameterSpec("noise", 1e-4, "noise", "rad", 0.0, 1.0),
              ParameterSpec("rate", 1.0, "rate", "Hz", 0.0, 1e4)]
    path = tmp_path / "floats.yaml"
    path.write_text("/**:\n  ros__parameters: {noise: 3e-05, rate: 1E3}\n")
    expected = {"noise": 3e-05, "rate": 1000.0}
    assert load_node_values(schema, NODE, path, namespace=ROOT) == expected
    node = Node(NODE, context=ros_context, cli_args=["--ros-args", "--params-file", str(path)])
    try:
        node.declare_parameters("", [(spec.name, spec.default) for spec in schema])
        assert {spec.name: node.get_parameter(spec.name).value for spec in schema} == expected
    finally:
        node.destroy_node()


@pytest.mark.parametrize("section, addressed", [("/**", True), ("probe", True), ("/probe", True), ("/*", True),
                                                ("/**/probe", True), ("other", False), ("/probe/x", False),
                                                ("probes", False)])
def test_which_sections_address_a_node(section: str, addressed: bool) -> None:
    assert addresses(section, NODE, ROOT) is addressed


def test_a_shared_section_gives_a_node_only_its_own_names(tmp_path: Path) -> None:
    path = tmp_path / "shared.yaml"
    path.write_text("/**:\n  ros__parameters: {x: 4, gain: 2.0}\n")
    assert load_node_values(SCHEMA, NODE, path, namespace=ROOT) == {"x": 4, "y": 0}


def test_an_unknown_name_in_the_nodes_section_is_a_typo(tmp_path: Path) -> None:
    path = tmp_path / "typo.yaml"
    path.write_text("probe:\n  ros__parameters: {xx: 4}\n")
    with pytest.raises(ParameterValueError, match=r"typo.yaml: probe: unknown parameter\(s\) xx"):
        load_node_values(SCHEMA, NODE, path, namespace=ROOT)


def test_a_bad_shared_value_names_the_file_and_the_section(tmp_path: Path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text("/**:\n  ros__parameters: {y: 1000}\n")
    with pytest.raises(ParameterValueError, match=r"bad.yaml: /\*\*: y = 1000 is out of range"):
        load_node_values(SCHEMA, NODE, path, namespace=ROOT)


@pytest.mark.parametrize("section, addressed", [("/**", True), ("/**/probe", True), ("/head/probe", True),
                                                ("/*/probe", True), ("probe", False), ("/probe", False),
                                                ("/left_head/probe", False)])
def test_which_sections_address_a_node_in_a_namespace(section: str, addressed: bool) -> None:
    assert addresses(section, NODE, "/head") is addressed


def test_a_section_that_misses_the_node_in_its_namespace_is_refused_not_ignored(
        tmp_path: Path, ros_context: Context) -> None:
    path = tmp_path / "root.yaml"
    path.write_text("probe:\n  ros__parameters: {x: 4}\n/**/probe:\n  ros__parameters: {y: 7}\n")
    node = Node(NODE, context=ros_context, namespace="/head", cli_args=["--ros-args", "--params-file", str(path)])
    try:
        node.declare_parameters("", [(spec.name, spec.default) for spec in SCHEMA])
        assert {spec.name: node.get_parameter(spec.name).value for spec in SCHEMA} == {"x": 0, "y": 7}  # rclpy: silent
    finally:
        node.destroy_node()
    with pytest.raises(GazeError, match=r"root.yaml: section 'probe' does not address /head/probe .* '/\*\*/probe'"):
        load_node_values(SCHEMA, NODE, path, namespace="/head")
    assert misplaced_sections(path, [NODE], "/head") == ["probe"]
    assert misplaced_sections(path, [NODE], "/") == []
