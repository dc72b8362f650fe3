"""config/: shared values once under `/**`, every node of the suite reads the same ones, genuine guesses."""

from __future__ import annotations

import pytest
import yaml

from gaze_control.nodes.controller_schema import SCHEMA as CONTROLLER_SCHEMA
from gaze_control.nodes.estimator_schema import PARAMETER_ESTIMATOR_SCHEMA, STATE_ESTIMATOR_SCHEMA
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.parameters import load_node_values
from gaze_sim.schema import SCHEMA as SIM_SCHEMA
from gaze_sim.schema import load_axis_configs

from conftest import CONFIG

SUITE = CONFIG / "suite.yaml"
PLANTS = ("head_3c", "head_5c")
MODEL = ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")
NODES = {"parameter_estimator": PARAMETER_ESTIMATOR_SCHEMA, "state_estimator": STATE_ESTIMATOR_SCHEMA,
         "gaze_controller": CONTROLLER_SCHEMA}


def values(node: str, plant: str) -> dict:
    return load_node_values(NODES[node], node, SUITE, CONFIG / f"{plant}.yaml")


def leaves(tree: object, prefix: str = "") -> list[str]:
    if not isinstance(tree, dict):
        return [prefix]
    return [name for key, value in tree.items() for name in leaves(value, f"{prefix}{key}.")]


def test_no_value_of_the_suite_is_written_twice() -> None:
    document = yaml.safe_load(SUITE.read_text())
    names = [name for section in document.values() for name in leaves(section["ros__parameters"])]
    assert len(names) == len(set(names)), sorted(name for name in names if names.count(name) > 1)


@pytest.mark.parametrize("plant", PLANTS)
def test_every_node_gets_the_same_shared_values(plant: str) -> None:
    per_node = {node: values(node, plant) for node in NODES}
    for joint in JOINTS:
        for name in ["torque_constant", *(f"initial.{p}" for p in MODEL)]:
            assert len({v[f"{joint}.{name}"] for v in per_node.values()}) == 1, (joint, name)
    assert len({v["sample_time"] for v in per_node.values()}) == 1
    assert len({v["estimates_period"] for v in per_node.values()}) == 1


@pytest.mark.parametrize("plant", PLANTS)
def test_the_controller_knows_the_simulated_drive(plant: str) -> None:
    controller = values("gaze_controller", plant)
    simulator = load_node_values(SIM_SCHEMA, "gaze_sim", SUITE, CONFIG / f"{plant}.yaml")
    for name in ["sample_time", "actuation_delay",
                 *(f"{j}.{n}" for j in JOINTS for n in ("max_current", "lower_limit", "upper_limit"))]:
        assert controller[name] == simulator[name], name


def test_the_initial_guesses_are_genuine_guesses() -> None:
    guesses = values("parameter_estimator", "head_3c")
    for plant in PLANTS:
        axes = load_axis_configs(SUITE, CONFIG / f"{plant}.yaml")
        for joint in JOINTS:
            for name in MODEL:
                assert guesses[f"{joint}.initial.{name}"] != getattr(axes[joint].plant, name), (plant, joint, name)
