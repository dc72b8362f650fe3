"""Bags over real DDS: record what the graph carries, read it back three ways, play it again."""

from __future__ import annotations

import array
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.executors import Executor
from rclpy.node import Node
from rosbags.interfaces import QosDurability, QosReliability

from gaze_control.io.bags import BagRecorder, read_messages, read_ros_messages, summarize
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget, JointSample
from gaze_msgs_py.runtime import make_executor

from rostest_helpers import spin_until

BIN = Path(sys.executable).parent
# The head's topics by the absolute names a bag keeps.
STATES, ESTIMATES, COMMAND, TARGET, STATE, MODE = (contract.topic(name) for name in (
    contract.JOINT_STATES, contract.PARAMETER_ESTIMATES, contract.CURRENT_COMMAND, contract.GAZE_TARGET,
    contract.STATE_ESTIMATE, contract.CONTROLLER_MODE))
# Published before the recorder exists: it gets them only through transient local durability.
EARLY = [(STATES, contract.joint_states_message(k * 1_000_000, {"pan": JointSample(0.01 * k, 0.5)}))
         for k in range(3)] + [
    (ESTIMATES, contract.parameter_estimates_message(
        {"pan": (0.026, 0.05, 0.2, 0.15, 0.1), "tilt": (0.015, 0.04, 0.05, 0.15, 0.12)}))]
LIVE = [
    (contract.CLOCK, contract.clock_message(3_000_000)),
    (STATES, contract.joint_states_message(3_000_000, {"pan": JointSample(0.03, 0.5),
                                                      "tilt": JointSample(-0.2, -1.5)})),
    (COMMAND, contract.current_command_message(3_000_000, {"pan": 1.25, "tilt": -0.5})),
    (TARGET, contract.gaze_target_message({"pan": GazeTarget(0.1745, 0.2), "tilt": GazeTarget(-0.0873)})),
    (STATE, contract.state_estimate_message(3_000_000, {"pan": contract.JointEstimate(0.03, 1.1, 0.02)})),
    (MODE, contract.controller_mode_message({"pan": contract.MODE_SLIDING, "tilt": contract.MODE_STATE_SPACE})),
    (contract.DIAGNOSTICS, contract.diagnostic_array(3_000_000, [contract.diagnostic_status(
        "test: pan", b"\x01", "a warning", {"value": 1.5})])),
]


def plain(message: object, shape: object) -> object:
    """Any reader's message as nested dicts and lists, walking the fields of the rclpy message `shape`."""
    if hasattr(shape, "get_fields_and_field_types"):
        fields = shape.get_fields_and_field_types()
        return {name: plain(getattr(message, name), getattr(shape, name)) for name in fields}
    if isinstance(shape, bytes):  # a ROS `byte`: bytes in rclpy, an int elsewhere
        return message[0] if isinstance(message, bytes) else int(message)
    if isinstance(shape, (list, tuple, array.array, np.ndarray)):
        if len(message) != len(shape):
            return ("length", len(message))
        return [plain(value, item) for value, item in zip(message, shape)]
    return message


def plain_by_topic(messages: Sequence[tuple[str, object]], shapes: Sequence[tuple[str, object]]) -> dict:
    """Each topic's messages made plain with the fields of the rclpy messages sent on it."""
    sent = by_topic(shapes)
    return {topic: [plain(m, shape) for m, shape in zip(read, sent.get(topic, []))] + [len(read)]
            for topic, read in by_topic(messages).items()}


class Publishers:
    """One publisher per contract topic of the head /head, with the contract's QoS, by absolute name."""

    def __init__(self, node: Node) -> None:
        self.by_topic = {contract.topic(topic): node.create_publisher(kind, topic, contract.TOPIC_QOS[topic])
                         for topic, kind in contract.TOPIC_TYPES.items()}

    def publish(self, topic: str, message: object) -> None:
        self.by_topic[topic].publish(message)

    def matched(self, topics: Sequence[str]) -> bool:
        return all(self.by_topic[topic].get_subscription_count() > 0 for topic in topics)


def record_known_messages(context: Context, bag: Path, storage: str = "mcap") -> None:
    """EARLY before the recorder starts, then LIVE one at a time, each once the last was written."""
    source = Node("source", context=context, namespace=contract.DEFAULT_NAMESPACE)
    recorder_node = Node("recorder", context=context, namespace=contract.DEFAULT_NAMESPACE)
    executor = make_executor("events", context)
    publishers = Publishers(source)
    try:
        for topic, message in EARLY:
            publishers.publish(topic, message)
        with BagRecorder(recorder_node, bag, storage=storage) as recorder:
            for node in (source, recorder_node):
                executor.add_node(node)
            spin_until(executor, lambda: recorder.received == len(EARLY), timeout=10.0)
            spin_until(executor, lambda: publishers.matched([topic for topic, _ in LIVE]), timeout=10.0)
            for index, (topic, message) in enumerate(LIVE, start=len(EARLY) + 1):
                publishers.publish(topic, message)
                spin_until(executor, lambda: recorder.received == index, timeout=10.0)
    finally:
        executor.shutdown()
        source.destroy_node()
        recorder_node.destroy_node()


def by_topic(messages: Sequence[tuple[str, object]]) -> dict[str, list[object]]:
    grouped: dict[str, list[object]] = {}
    for topic, message in messages:
        grouped.setdefault(topic, []).append(message)
    return grouped


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_recording_reads_back_the_same_messages_in_order_with_their_qos(
        ros_context: Context, tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "bag"
    record_known_messages(ros_context, bag, storage)

    read = [(m.topic, m.message) for m in read_ros_messages(bag)]
    assert by_topic(read) == by_topic(EARLY + LIVE)
    assert read[len(EARLY):] == LIVE  # written one after the other: the bag keeps that order
    as_dataclasses = [(m.topic, m.message) for m in read_messages(bag)]
    assert [(t, plain(m, shape)) for (t, m), (_, shape) in zip(as_dataclasses, read)] == \
        [(t, plain(m, m)) for t, m in read]

    summary = summarize(bag)
    assert summary.storage == storage and summary.message_count == len(EARLY + LIVE)
    loop_qos = summary.topic(contract.topic(contract.JOINT_STATES)).offered_qos
    reliable_latched = (QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)
    assert [(q.reliability, q.durability) for q in loop_qos] == [reliable_latched]
    target_qos = summary.topic(contract.topic(contract.GAZE_TARGET)).offered_qos
    assert [(q.reliability, q.durability) for q in target_qos] == [(QosReliability.RELIABLE, QosDurability.VOLATILE)]
    metadata = (bag / "metadata.yaml").read_text()
    assert "offered_qos_profiles" in metadata and "durability: transient_local" in metadata


def test_the_mcap_library_reads_the_same_messages_as_rclpy_sent(ros_context: Context, tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    record_known_messages(ros_context, bag)
    with (bag / "bag.mcap").open("rb") as stream:
        decoded = [(channel, message) for _, channel, _, message in
                   make_reader(stream, decoder_factories=[DecoderFactory()]).iter_decoded_messages(log_time_order=True)]
    sent = EARLY + LIVE
    assert plain_by_topic([(c.topic, m) for c, m in decoded], sent) == plain_by_topic(sent, sent)
    joint_states = next(channel for channel, _ in decoded if channel.topic == contract.topic(contract.JOINT_STATES))
    assert "durability: transient_local" in joint_states.metadata["offered_qos_profiles"]


def publish_and_record(executor: Executor, publishers: Publishers, recorder: BagRecorder,
                       messages: Sequence[tuple[str, object]]) -> None:
    expected = recorder.received + len(messages)
    for topic, message in messages:
        publishers.publish(topic, message)
    spin_until(executor, lambda: recorder.received == expected, timeout=10.0)


def record_in_two_parts(context: Context, bag: Path, pause: float) -> None:
    """LIVE[:3], a pause of `pause` s, LIVE[3:]: a bag with a gap for the player to reproduce."""
    source = Node("source", context=context, namespace=contract.DEFAULT_NAMESPACE)
    recorder_node = Node("recorder", context=context, namespace=contract.DEFAULT_NAMESPACE)
    executor = make_executor("events", context)
    publishers = Publishers(source)
    try:
        with BagRecorder(recorder_node, bag, topics=[topic for topic, _ in LIVE]) as recorder:
            for node in (source, recorder_node):
                executor.add_node(node)
            spin_until(executor, lambda: publishers.matched([topic for topic, _ in LIVE]), timeout=10.0)
            publish_and_record(executor, publishers, recorder, LIVE[:3])
            pause_end = time.monotonic() + pause
            spin_until(executor, lambda: time.monotonic() >= pause_end, timeout=pause + 5.0)
            publish_and_record(executor, publishers, recorder, LIVE[3:])
    finally:
        executor.shutdown()
        source.destroy_node()
        recorder_node.destroy_node()


def test_play_republishes_a_bag_into_live_subscribers_with_the_recorded_pause_over_rate(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    recorded_pause, rate = 0.6, 4.0
    record_in_two_parts(ros_context, bag, recorded_pause)
    played = [(t, m) for t, m in LIVE if t != contract.CLOCK]  # /clock only when asked for
    listener = Node("listener", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    received: list[tuple[float, str, object]] = []
    for topic, kind in contract.TOPIC_TYPES.items():
        listener.create_subscription(kind, topic, lambda m, t=contract.topic(topic): received.append(
            (time.monotonic(), t, m)), contract.TOPIC_QOS[topic])
    executor = make_executor("events", ros_context)
    executor.add_node(listener)
    # discovery of a new process takes from 0.1 s to a few s here: wait for the listener, not a guess
    player = subprocess.Popen([str(BIN / "gaze-bag"), "play", str(bag), "--rate", str(rate), "--wait", "20"],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=child_env)
    try:
        spin_until(executor, lambda: len(received) >= len(played), timeout=20.0)
        stdout, stderr = player.communicate(timeout=20)
    finally:
        player.kill()
        executor.shutdown()
        listener.destroy_node()
    assert player.returncode == 0, stderr
    assert "played 6 messages" in stdout
    assert by_topic([(t, m) for _, t, m in received]) == by_topic(played)
    first_part = [when for when, t, _ in received if t in {topic for topic, _ in LIVE[:3]}]
    second_part = [when for when, t, _ in received if t in {topic for topic, _ in LIVE[3:]}]
    pause = min(second_part) - max(first_part)
    # rate 4 makes 0.15 s of it; the unscaled pause would be 0.6 s
    assert recorded_pause / rate / 2 <= pause < 0.75 * recorded_pause, pause


def test_gaze_bag_record_stopped_by_sigint_leaves_a_complete_bag(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    log = tmp_path / "record.log"
    recorder = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag)],
                                stdout=log.open("w"), stderr=subprocess.STDOUT, env=child_env)
    source = Node("source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    publishers = Publishers(source)
    executor = make_executor("events", ros_context)
    executor.add_node(source)
    try:
        spin_until(executor, lambda: publishers.matched([contract.DIAGNOSTICS]), timeout=20.0)
        # a peer that publishes and dies before the recording stops
        target = subprocess.run([str(BIN / "gaze-target"), "--pan", "10", "--tilt", "-5", "--wait", "20"],
                                capture_output=True, text=True, env=child_env, timeout=30)
        assert target.returncode == 0, target.stderr
        sent = [(contract.DIAGNOSTICS, contract.diagnostic_array(k * 1_000_000, [contract.diagnostic_status(
            "test", b"\x00", f"burst {k}", {})])) for k in range(200)]
        for topic, message in sent:
            publishers.publish(topic, message)
        # acknowledged = in the recorder's reader: from here on, only the recorder can lose them
        assert publishers.by_topic[contract.DIAGNOSTICS].wait_for_all_acked(Duration(seconds=10))
    finally:
        recorder.send_signal(signal.SIGINT)
        status = recorder.wait(timeout=20)
        executor.shutdown()
        source.destroy_node()
    assert status == 0, log.read_text()
    read = [(m.topic, m.message) for m in read_ros_messages(bag)]
    assert [(t, m) for t, m in read if t == contract.DIAGNOSTICS] == sent
    targets = [m for t, m in read if t == contract.topic(contract.GAZE_TARGET)]
    assert len(targets) == 1 and list(targets[0].position) == pytest.approx([0.174533, -0.087266], abs=1e-6)
    assert "recorded 201 messages" in log.read_text()
