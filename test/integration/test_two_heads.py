"""Two heads on one ROS domain: left_head (plant 3c) and right_head (plant 5c), one lockstep clock.

Real nodes over real DDS in one process: each head's full suite in its namespace, both drivers in
one TickGroup (the first publishes the one /clock), different saccades at the same time, and a
bag of both heads recorded alongside. A second simulator's /clock on the domain is an ERROR.
"""

from __future__ import annotations

import gc
import math
import re
import subprocess
import sys
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from sensor_msgs.msg import JointState

from gaze_control.io.bags import (
    TYPESTORE,
    BagRecorder,
    read_ros_messages,
    record_topics,
    spin_until_quiet,
    summarize,
)
from gaze_control.io.target_script import TargetScript, TargetStep, saccade_script
from gaze_control.tools.suite_nodes import SUITE
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.errors import GazeError
from gaze_msgs_py.runtime import make_executor
from gaze_sim.node import GazeSim
from gaze_sim.schema import load_axis_configs
from gaze_sim.tick_group import TickGroup

from closed_loop import OWN_READERS, InProcessHead, saccade_rows
from conftest import CONFIG
from rostest_helpers import Commander, spin_until

HEADS = {"/left_head": "3c", "/right_head": "5c"}
WARM_UP = 1.3  # [s] of 20 deg saccades: the estimators converge from the initial guesses
DWELL = 0.4


def script(amplitudes_deg: tuple[float, ...]) -> TargetScript:
    """Warm-up saccades, a move to 0, then saccades of `amplitudes_deg` (each +A and -A)."""
    warm = saccade_script("pan", [math.radians(20.0)], start=0.1, dwell=DWELL)
    tests = saccade_script("pan", [math.radians(a) for a in amplitudes_deg], start=0.0, dwell=DWELL)
    offset = warm.duration + DWELL
    park = TargetStep(warm.duration, {"pan": GazeTarget(0.0)})
    shifted = tuple(TargetStep(step.time + offset, step.targets) for step in tests.steps)
    return TargetScript((*warm.steps, park, *shifted), tests.duration + offset)


AMPLITUDES = {"/left_head": (10.0, 25.0), "/right_head": (15.0, 30.0)}  # [deg], different targets at once
SCRIPTS = {namespace: script(amplitudes) for namespace, amplitudes in AMPLITUDES.items()}


def params(plant: str) -> list[Path]:
    return [CONFIG / "suite.yaml", CONFIG / f"head_{plant}.yaml"]


def head_namespaces(node: Node, topic: str, publishers: bool) -> set[str]:
    infos = node.get_publishers_info_by_topic(topic) if publishers else node.get_subscriptions_info_by_topic(topic)
    return {info.node_namespace for info in infos if info.node_name != "two_heads_bag"}


def test_two_heads_on_one_domain_each_reach_their_own_targets(ros_context: Context, tmp_path: Path) -> None:
    group = TickGroup()
    executor = make_executor("events", ros_context)
    bag = tmp_path / "both"
    bag_node = Node("two_heads_bag", context=ros_context)  # in the root namespace: it records both heads
    recorder = BagRecorder(bag_node, bag, topics=record_topics(None, list(HEADS)))
    executor.add_node(bag_node)
    heads = {namespace: InProcessHead(ros_context, params(plant), SCRIPTS[namespace], executor=executor,
                                      namespace=namespace, tick_group=group,
                                      extra_readers=1)  # the bag
             for namespace, plant in HEADS.items()}
    try:
        spin_until(executor, lambda: all(head.scheduler.finished for head in heads.values()), timeout=300.0)
        for head in heads.values():
            head.sim.stop()
        spin_until_quiet(executor, recorder)
        recorder.close()
        graph = {namespace: {topic: (head_namespaces(bag_node, contract.topic(topic, namespace), True),
                                     head_namespaces(bag_node, contract.topic(topic, namespace), False))
                             for topic in (contract.JOINT_STATES, contract.CURRENT_COMMAND, contract.GAZE_TARGET,
                                           contract.STATE_ESTIMATE, contract.PARAMETER_ESTIMATES)}
                 for namespace in HEADS}
        refused = {namespace: (head.state_estimator._input.counts, head.controller._input.counts)
                   for namespace, head in heads.items()}
        ticks = {namespace: head.sim.tick for namespace, head in heads.items()}
    finally:
        for head in heads.values():
            head.close()
        bag_node.destroy_node()

    # One clock: both heads ticked together; each head's topics are its own nodes' only.
    assert len(set(ticks.values())) == 1, ticks
    for namespace, topics in graph.items():
        for topic, (publishers, subscribers) in topics.items():
            assert publishers == {namespace} and subscribers == {namespace}, (namespace, topic, publishers, subscribers)
    for namespace, (state_input, control_input) in refused.items():
        assert state_input["foreign"] == 0 and control_input["foreign"] == 0, (namespace, refused[namespace])
        assert state_input["future"] == 0 and control_input["future"] == 0, (namespace, refused[namespace])

    # Each head reaches its own targets with the usual saccade quality (against its own plant).
    for namespace, plant in HEADS.items():
        pan = load_axis_configs(CONFIG / f"head_{plant}.yaml")["pan"]
        rows = saccade_rows(heads[namespace].recording, SCRIPTS[namespace], "pan", pan, after=WARM_UP + DWELL)
        amplitudes = AMPLITUDES[namespace]
        assert {(row.amplitude_deg, row.direction) for row in rows} == {(a, d) for a in amplitudes for d in "+-"}
        for row in rows:
            assert row.overshoot_deg <= 0.05 and row.ratio <= 1.15, (namespace, row)

    # The bag holds both heads, each head's topics with that head's data only.
    summary = summarize(bag)
    for namespace, head in heads.items():
        states = contract.topic(contract.JOINT_STATES, namespace)
        assert (summary.topic(states) is not None and summary.topic(contract.topic(contract.CURRENT_COMMAND, namespace))
                is not None), [topic.name for topic in summary.topics]
        recorded = {contract.stamp_to_ns(m.message.header.stamp) // 1_000_000: tuple(m.message.position)
                    for m in read_ros_messages(bag, [states]) if isinstance(m.message, JointState)}
        own = {k: tuple(head.recording.positions[k].values()) for k in head.recording.positions}
        assert recorded and all(own.get(k) == position for k, position in recorded.items()), namespace
    left, right = (heads[namespace].recording.positions for namespace in HEADS)
    assert any(left[k] != right[k] for k in left.keys() & right.keys())  # two plants, two scripts


def test_every_node_of_an_in_process_head_outlives_a_garbage_collection(ros_context: Context) -> None:
    """Each of its own readers stays: once one (gaze_vision) was dropped, and the driver waited for it for good."""
    head = InProcessHead(ros_context, params("3c"), SCRIPTS["/left_head"], namespace="/left_head")
    try:
        assert {node.get_name() for node in head.nodes} >= {entry.name for entry in SUITE}
        gc.collect()
        spin_until(head.executor, lambda: head.sim._state_pub.get_subscription_count() == OWN_READERS
                   and head.sim.tick > 0, timeout=30.0)
    finally:
        head.close()


def test_a_second_simulator_publishing_clock_on_the_domain_is_an_error(ros_context: Context) -> None:
    files = ["--params-file", str(CONFIG / "suite.yaml"), "--params-file", str(CONFIG / "head_3c.yaml")]
    first = GazeSim(context=ros_context, cli_args=["--ros-args", "-r", "__ns:=/left_head", *files])
    second = GazeSim(context=ros_context, cli_args=["--ros-args", "-r", "__ns:=/right_head", *files])
    watcher = Node("clock_watch", context=ros_context)
    errors: list[str] = []
    watcher.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: errors.extend(
        f"{s.name}: {s.message}" for s in m.status if s.level == DiagnosticStatus.ERROR), contract.DIAGNOSTICS_QOS)
    executor = make_executor("events", ros_context)
    for node in (first, second, watcher):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: "left_head/gaze_sim: driver: another node publishes /clock: /right_head/gaze_sim"
                   in errors and "right_head/gaze_sim: driver: another node publishes /clock: /left_head/gaze_sim"
                   in errors, timeout=30.0)
    finally:
        for node in (first, second):
            node.stop()
        executor.shutdown()
        for node in (first, second, watcher):
            node.destroy_node()


def test_a_head_still_waiting_for_its_readers_holds_the_group_and_both_drivers_say_why(ros_context: Context) -> None:
    """The left head's driver waits for a second reader: the right one, its command in, waits for the left."""
    files = ["--params-file", str(CONFIG / "suite.yaml"), "--params-file", str(CONFIG / "head_3c.yaml")]
    group = TickGroup()
    readers = {"/left_head": 2, "/right_head": 1}  # of the joint states; each head has its commander
    drivers = {namespace: GazeSim(context=ros_context, tick_group=group, cli_args=[
        "--ros-args", "-r", f"__ns:={namespace}", *files, "-p", "lockstep:=true", "-p", "stall_warning:=0.2",
        "-p", "stall_resync:=0.4", "-p", f"wait_for_subscribers:={count}"]) for namespace, count in readers.items()}
    commanders = [Commander(ros_context, lambda t, s: {"pan": 0.0, "tilt": 0.0}, namespace) for namespace in HEADS]
    watcher = Node("group_watch", context=ros_context)
    said: dict[str, str] = {}
    watcher.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: said.update(
        (s.name, s.message) for s in m.status if s.name.endswith("gaze_sim: driver")), contract.DIAGNOSTICS_QOS)
    executor = make_executor("events", ros_context)
    for node in (*drivers.values(), *(c.node for c in commanders), watcher):
        executor.add_node(node)
    late_reader: Node | None = None
    try:
        def waited(namespace: str, why: str) -> float:  # [s], as the driver's status says
            match = re.fullmatch(rf"waiting ([0-9.]+) s {why}.*", said.get(f"{namespace}/gaze_sim: driver", ""))
            return float(match[1]) if match else 0.0

        # Longer than stall_resync: the right head waits for the left, it does not resync itself.
        spin_until(executor, lambda: waited("left_head", "to start") > 0.0
                   and waited("right_head", "for the tick group") >= 1.0, timeout=30.0)
        assert said["left_head/gaze_sim: driver"].endswith(
            "s to start (tick 0): 1 of 2 readers of /left_head/joint_states, 0 of 0 recorders"), said
        assert said["right_head/gaze_sim: driver"].endswith("s for the tick group: /left_head/gaze_sim"), said
        assert drivers["/right_head"].tick == 0 and drivers["/right_head"]._resynced_ticks == 0
        # The reader comes: the left head starts, and both tick on together.
        late_reader = Node("late_reader", context=ros_context, namespace="/left_head")
        late_reader.create_subscription(JointState, contract.JOINT_STATES, lambda m: None, contract.LOOP_QOS)
        executor.add_node(late_reader)
        spin_until(executor, lambda: min(driver.tick for driver in drivers.values()) >= 100, timeout=30.0)
        assert drivers["/left_head"].tick == drivers["/right_head"].tick
    finally:
        executor.shutdown()
        for node in (*drivers.values(), *(c.node for c in commanders), watcher,
                     *([late_reader] if late_reader else [])):
            node.destroy_node()


def test_a_tick_group_is_for_lockstep_only(ros_context: Context) -> None:
    files = ["--params-file", str(CONFIG / "head_3c.yaml")]
    with pytest.raises(GazeError, match="a tick group drives heads in lockstep only"):
        GazeSim(context=ros_context, tick_group=TickGroup(), cli_args=["--ros-args", *files])


def test_a_stock_namespace_remap_of_gaze_sim_puts_its_topics_under_it(
        ros_context: Context, child_env: dict[str, str]) -> None:
    """`ros2 run gaze_sim gaze_sim --ros-args -r __ns:=/left_head --params-file ...`, as a process of its own."""
    files = ["--params-file", str(CONFIG / "suite.yaml"), "--params-file", str(CONFIG / "head_3c.yaml")]
    driver = subprocess.Popen([sys.executable, "-m", "gaze_sim.node", "--ros-args", "-r", "__ns:=/left_head", *files],
                              env=child_env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    watcher = Node("namespace_watch", context=ros_context)
    samples: list[JointState] = []
    watcher.create_subscription(JointState, "/left_head/joint_states", samples.append, contract.LOOP_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(watcher)
    try:
        spin_until(executor, lambda: len(samples) >= 10, timeout=30.0)

        def nodes() -> set[tuple[str, str]]:  # of the driver's topics, this watcher left out
            topics = ("/left_head/joint_states", "/left_head/current_command")
            infos = [info for topic in topics for info in watcher.get_publishers_info_by_topic(topic)
                     + watcher.get_subscriptions_info_by_topic(topic)]
            return {(info.node_namespace, info.node_name) for info in infos if info.node_name != "namespace_watch"}

        # the graph names a node once its discovery data came (a moment after its topics' data)
        spin_until(executor, lambda: nodes() == {("/left_head", "gaze_sim")}, timeout=30.0)
        assert watcher.count_publishers("/head/joint_states") == 0
        assert watcher.count_publishers(contract.CLOCK) == 1  # /clock stays global
    finally:
        driver.terminate()
        _, stderr = driver.communicate(timeout=20)
        executor.shutdown()
        watcher.destroy_node()
    assert driver.returncode == 0, stderr


def test_a_bag_of_one_head_plays_into_another_by_a_namespace_remap(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "left"
    target = contract.gaze_target_message({"pan": GazeTarget(0.2)})
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection("/left_head/gaze_target", "sensor_msgs/msg/JointState", typestore=TYPESTORE)
        writer.write(connection, 1_000_000_000, serialize_message(target))
    listener = Node("default_head", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    received: list[JointState] = []
    listener.create_subscription(JointState, contract.GAZE_TARGET, received.append, contract.TARGET_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(listener)
    player = subprocess.Popen([sys.executable, "-m", "gaze_control.tools.bag_cli", "play", str(bag),
                               "--remap", "/left_head", "/head", "--wait", "20"],
                              env=child_env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        spin_until(executor, lambda: len(received) == 1, timeout=30.0)
        stdout, stderr = player.communicate(timeout=30)
    finally:
        player.kill()
        executor.shutdown()
        listener.destroy_node()
    assert player.returncode == 0, stderr
    assert list(received[0].position) == [0.2] and "played 1 messages" in stdout
