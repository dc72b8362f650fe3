"""Topic names resolve the ROS way: relative names in the head's namespace, /head by default, remaps honoured."""

from __future__ import annotations

import pytest
from rclpy.context import Context

from gaze_control.io.bags import UnknownTopic, record_topics, remapped
from gaze_control.nodes.controller_node import GazeController
from gaze_control.tools.bringup import process_argv, processes
from gaze_control.tools.suite_nodes import node_factories
from gaze_msgs_py import contract
from gaze_msgs_py.errors import InvalidName
from gaze_sim.node import GazeSim

from conftest import CONFIG

PARAMS = ["--params-file", str(CONFIG / "suite.yaml"), "--params-file", str(CONFIG / "head_3c.yaml")]


def test_the_head_topics_are_relative_and_the_global_ones_absolute() -> None:
    for name in contract.TOPIC_TYPES:
        assert name.startswith("/") == (name in (contract.CLOCK, contract.DIAGNOSTICS)), name
    assert contract.topic(contract.JOINT_STATES) == "/head/joint_states"
    assert contract.topic(contract.GAZE_TARGET, "left_head") == "/left_head/gaze_target"
    assert contract.topic(contract.CLOCK, "/left_head") == "/clock"
    assert contract.topic(contract.JOINT_STATES, "/") == "/joint_states"


@pytest.mark.parametrize("text, name", [("left_head", "/left_head"), ("/left_head", "/left_head"),
                                        ("/robot/left_head/", "/robot/left_head"), ("/", "/")])
def test_a_namespace_is_made_absolute(text: str, name: str) -> None:
    assert contract.namespace_name(text) == name


@pytest.mark.parametrize("text", ["left head", "/1head", "head//x", "head-1", ""])
def test_a_bad_namespace_is_refused_naming_what_is_allowed(text: str) -> None:
    if text == "":
        assert contract.namespace_name(text) == "/"  # the root namespace
        return
    with pytest.raises(InvalidName, match=f"namespace {text!r}: allowed: names of letters, digits and _"):
        contract.namespace_name(text)


def test_an_absolute_name_tells_its_head_and_contract_topic() -> None:
    assert contract.split_topic("/left_head/joint_states") == ("/left_head", "joint_states")
    assert contract.split_topic("/robot/right_head/gaze_target") == ("/robot/right_head", "gaze_target")
    assert contract.split_topic("/clock") == ("/", "/clock")
    assert contract.split_topic("/left_head/odometry") is None
    assert contract.contract_name("/left_head/state_estimate") == contract.STATE_ESTIMATE
    assert contract.contract_name("odometry") is None
    assert contract.topic_type("/right_head/controller_mode") is contract.TOPIC_TYPES[contract.CONTROLLER_MODE]
    assert contract.topic_qos("/right_head/gaze_target") is contract.TARGET_QOS
    with pytest.raises(KeyError, match="/head/odometry is not a topic of the contract"):
        contract.topic_type("/head/odometry")


def test_status_names_carry_the_namespace() -> None:
    assert contract.status_prefix("/left_head", "gaze_sim") == "left_head/gaze_sim"
    assert contract.status_prefix("/", "gaze_sim") == "gaze_sim"


def test_a_recording_takes_each_head_the_global_topics_once() -> None:
    both = record_topics(None, ["/left_head", "/right_head"])
    assert both.count(contract.CLOCK) == 1 and both.count(contract.DIAGNOSTICS) == 1
    assert {"/left_head/joint_states", "/right_head/joint_states"} <= set(both)
    assert record_topics(["joint_states", "/right_head/gaze_target"], ["/left_head"]) == [
        "/left_head/joint_states", "/right_head/gaze_target"]
    with pytest.raises(UnknownTopic, match="topic /left_head/odometry is not in the contract; recordable: "
                                           "/left_head/joint_states"):
        record_topics(["/left_head/odometry"], ["/left_head"])


@pytest.mark.parametrize("name, remaps, expected", [
    ("/left_head/joint_states", [("/left_head", "/head")], "/head/joint_states"),
    ("/left_head_2/joint_states", [("/left_head", "/head")], "/left_head_2/joint_states"),  # whole names only
    ("/left_head/joint_states", [("/left_head/joint_states", "/x")], "/x"),
    ("/clock", [("/left_head", "/head")], "/clock"),
    ("/a/joint_states", [("/a", "/b"), ("/b", "/c")], "/b/joint_states"),  # the first rule that matches
])
def test_a_bag_topic_is_remapped_by_topic_or_namespace(name: str, remaps: list[tuple[str, str]],
                                                      expected: str) -> None:
    assert remapped(name, remaps) == expected


def test_every_node_is_in_the_head_namespace_unless_the_user_chooses(ros_context: Context) -> None:
    nodes = [GazeSim(context=ros_context, cli_args=["--ros-args", *PARAMS]),
             GazeSim(context=ros_context, cli_args=["--ros-args", "-r", "__ns:=/left_head", *PARAMS]),
             GazeController(context=ros_context, cli_args=["--ros-args", "-r", "joint_states:=/elsewhere",
                                                           "-r", "/head/current_command:=/x/command", *PARAMS])]
    try:
        default, moved, remapped_node = nodes
        assert default.get_fully_qualified_name() == "/head/gaze_sim"
        assert default.resolve_topic_name(contract.JOINT_STATES) == "/head/joint_states"
        assert moved.get_fully_qualified_name() == "/left_head/gaze_sim"
        assert moved.resolve_topic_name(contract.CURRENT_COMMAND) == "/left_head/current_command"
        assert moved.resolve_topic_name(contract.CLOCK) == "/clock"
        assert contract.status_name(moved, "pan") == "left_head/gaze_sim: pan"
        assert remapped_node.resolve_topic_name(contract.JOINT_STATES) == "/elsewhere"  # relative rule
        assert remapped_node.resolve_topic_name(contract.CURRENT_COMMAND) == "/x/command"  # absolute rule
        assert remapped_node.resolve_topic_name(contract.GAZE_TARGET) == "/head/gaze_target"
    finally:
        for node in nodes:
            node.stop()
            node.destroy_node()


def test_every_layout_of_the_bringup_puts_every_node_in_the_namespace() -> None:
    params = [CONFIG / "suite.yaml"]
    def argv(layout: str) -> list[list[str]]:
        return [process_argv(group, params, True, "events", namespace="/left_head") for group in processes(layout)]

    assert all(line[line.index("--ros-args"):][1:3] == ["-r", "__ns:=/left_head"] for line in argv("isolated"))
    for layout in ("composed", "single"):  # containers hold several nodes: the namespace is their option
        assert all(line[line.index("--namespace") + 1] == "/left_head" for line in argv(layout))
    in_process = node_factories(params, lockstep=True, namespace="/left_head")
    assert all(factory.keywords["cli_args"][1:3] == ["-r", "__ns:=/left_head"] for factory in in_process)
