"""The command-line tools on bad bags and bad arguments: exit code 2, a message naming what, no traceback.

Bags here are written with rosbags itself (no DDS), as a stock `ros2 bag record` would leave them.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer

from gaze_control.io.bags import STORAGES, TYPESTORE, read_ros_messages, summarize
from gaze_control.tools import bag_cli, estimate_cli, target_cli
from gaze_msgs_py import contract

BIN = Path(sys.executable).parent
JOINT_STATE = "sensor_msgs/msg/JointState"


def joint_state(stamp_ns: int, positions: dict[str, float]) -> object:
    types = TYPESTORE.types
    stamp = types["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9)
    return types[JOINT_STATE](header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=""), name=list(positions),
                              position=np.array(list(positions.values())), velocity=np.array([], dtype=float),
                              effort=np.zeros(len(positions)))


def write_bag(path: Path, topic: str, count: int, storage: str = "mcap") -> Path:
    """`count` joint states on `topic`, sample k stamped k ms, received k ms after 1 s."""
    with Writer(path, version=9, storage_plugin=STORAGES[storage]) as writer:
        connection = writer.add_connection(contract.topic(topic), JOINT_STATE, typestore=TYPESTORE)
        for k in range(count):
            data = TYPESTORE.serialize_cdr(joint_state(k * 1_000_000, {"pan": 0.0, "tilt": 0.0}), JOINT_STATE)
            writer.write(connection, 10**9 + k * 1_000_000, data)
    return path


@pytest.fixture
def joint_states_bag(tmp_path: Path) -> Path:
    return write_bag(tmp_path / "joint_states", contract.JOINT_STATES, 2000)


@pytest.fixture
def truncated_bag(tmp_path: Path) -> Path:
    bag = write_bag(tmp_path / "truncated", contract.JOINT_STATES, 500)
    storage_file = bag / "truncated.mcap"
    os.truncate(storage_file, storage_file.stat().st_size // 2)
    return bag


def run_main(
        main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    try:
        status = main(argv)
    except SystemExit as exit_:  # argparse
        status = exit_.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_info_lists_topics_types_counts_duration_and_storage(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for storage in STORAGES:
        bag = write_bag(tmp_path / storage, contract.JOINT_STATES, 11, storage)
        status, out, _ = run_main(bag_cli.main, ["gaze-bag", "info", str(bag)], capsys)
        assert status == 0
        assert f"storage:  {storage}" in out and "duration: 0.010 s" in out and "messages: 11" in out
        assert f"{contract.JOINT_STATES}  {JOINT_STATE}       11" in out
        assert [m.message.header.stamp.nanosec for m in read_ros_messages(bag)] == [k * 1_000_000 for k in range(11)]


@pytest.mark.parametrize("command", [
    [bag_cli.main, "gaze-bag", "info"],
    [bag_cli.main, "gaze-bag", "play"],
    [estimate_cli.main, "gaze-estimate"],
])
def test_a_missing_bag_is_named(tmp_path: Path, capsys: pytest.CaptureFixture[str], command: list[object]) -> None:
    main, *argv = command
    status, _, err = run_main(main, [*argv, str(tmp_path / "nowhere")], capsys)
    assert status == 2
    assert f"{tmp_path / 'nowhere'}: no such bag" in err


@pytest.mark.parametrize("command", [[bag_cli.main, "gaze-bag", "info"], [estimate_cli.main, "gaze-estimate"]])
def test_a_truncated_mcap_file_is_named_as_unreadable(
        truncated_bag: Path, capsys: pytest.CaptureFixture[str], command: list[object]) -> None:
    main, *argv = command
    status, _, err = run_main(main, [*argv, str(truncated_bag)], capsys)
    assert status == 2
    assert f"{truncated_bag}: not a readable rosbag2 bag" in err and "truncated.mcap" in err


def test_a_recording_that_never_closed_is_named_by_its_missing_metadata(
        truncated_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (truncated_bag / "metadata.yaml").unlink()  # what a SIGKILLed recorder leaves
    status, _, err = run_main(bag_cli.main, ["gaze-bag", "info", str(truncated_bag)], capsys)
    assert status == 2 and "metadata" in err and str(truncated_bag) in err


def test_an_unknown_topic_is_named_with_those_there_are(
        joint_states_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["gaze-bag", "play", str(joint_states_bag), "--topics", "/head/nope"]
    status, _, err = run_main(bag_cli.main, argv, capsys)
    assert status == 2
    assert f"{joint_states_bag}: has no topic /head/nope; it has {contract.topic(contract.JOINT_STATES)}" in err
    status, _, err = run_main(bag_cli.main, ["gaze-bag", "record", "--out", "x", "--topics", "/head/nope"], capsys)
    assert status == 2 and "topic /head/nope is not in the contract; recordable: /head/joint_states" in err


def test_gaze_estimate_needs_joint_states(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "targets", contract.GAZE_TARGET, 3)
    status, out, err = run_main(estimate_cli.main, ["gaze-estimate", str(bag)], capsys)
    assert status == 2 and out == ""
    states = contract.topic(contract.JOINT_STATES)
    assert f"{bag}: has no {states}; gaze-estimate needs the driver's joint states" in err


def test_gaze_estimate_prints_a_table_every_period_of_sample_time(
        joint_states_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run_main(estimate_cli.main, ["gaze-estimate", str(joint_states_bag), "--every", "0.5"], capsys)
    assert status == 0
    times = [line.split()[0] for line in out.splitlines() if line.strip().endswith((" no", " yes"))]
    assert times == ["0.000", "0.000", "0.500", "0.500", "1.000", "1.000", "1.500", "1.500", "1.999", "1.999"]
    assert "final estimates after 2000 samples" in out


def test_gaze_estimate_names_a_bad_parameter_file(
        joint_states_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, _, err = run_main(estimate_cli.main, ["gaze-estimate", str(joint_states_bag), "--params",
                                                  str(tmp_path / "none.yaml")], capsys)
    assert status == 2 and f"{tmp_path / 'none.yaml'}: no such parameter file" in err
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**/parameter_estimator:\n  ros__parameters:\n    pan:\n      forgetting_factor: 2.0\n")
    status, _, err = run_main(estimate_cli.main, ["gaze-estimate", str(joint_states_bag), "--params", str(bad)], capsys)
    assert status == 2
    assert f"{bad}: /**/parameter_estimator: pan.forgetting_factor = 2.0 is out of range: allowed [0.9, 1]" in err


@pytest.mark.parametrize("argv", [
    [bag_cli.main, "gaze-bag", "play", "bag", "--rate", "0"],
    [bag_cli.main, "gaze-bag", "play", "bag", "--rate", "nan"],
    [bag_cli.main, "gaze-bag", "record"],
    [bag_cli.main, "gaze-bag", "record", "--out", "x", "--storage", "rosbag1"],
    [bag_cli.main, "gaze-bag", "record", "--out", "x", "--priority", "100"],
    [target_cli.main, "gaze-target", "--pan", "nan"],
    [target_cli.main, "gaze-target", "--tilt-rate", "5"],
    [target_cli.main, "gaze-target", "--pan", "1", "--wait", "-1"],
    [estimate_cli.main, "gaze-estimate", "bag", "--every", "0"],
])
def test_bad_arguments_exit_2_with_usage(argv: list, capsys: pytest.CaptureFixture[str]) -> None:
    main, *args = argv
    status, _, err = run_main(main, args, capsys)
    assert status == 2 and "usage:" in err


def test_gaze_target_prints_the_equivalent_ros2_line_in_radians(capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run_main(target_cli.main, ["gaze-target", "--pan", "10", "--tilt", "-5", "--pan-rate", "20",
                                                "--print-ros2"], capsys)
    assert status == 0
    assert out.strip() == ('ros2 topic pub --once /head/gaze_target sensor_msgs/msg/JointState '
                           '"{name: [pan, tilt], position: [0.1745329252, -0.0872664626], '
                           'velocity: [0.3490658504, 0.0]}"')


def test_the_installed_commands_report_bad_bags_without_a_traceback(truncated_bag: Path, tmp_path: Path) -> None:
    for argv in ([str(BIN / "gaze-bag"), "info", str(tmp_path / "nowhere")],
                 [str(BIN / "gaze-estimate"), str(truncated_bag)]):
        result = subprocess.run(argv, capture_output=True, text=True, timeout=30)
        assert result.returncode == 2, result.stderr
        assert "Traceback" not in result.stderr and "error:" in result.stderr
    assert summarize(write_bag(tmp_path / "fine", contract.JOINT_STATES, 1)).message_count == 1


def test_a_bag_with_a_missing_tick_is_refused_for_a_report(tmp_path) -> None:  # noqa: ANN001
    """Issue 10 item 4: a report checks that every tick has its sample, and fails loudly if not."""
    from gaze_control.io.bags import MissingMessages, TickAccount, check_every_tick
    from gaze_msgs_py import contract

    bag = tmp_path / "holes"
    ticks = [k for k in range(50) if k not in (20, 21, 22, 40)]
    _write_joint_states(bag, ticks)
    with pytest.raises(MissingMessages, match=r"lacks 4 sample\(s\) in 2 gap\(s\): ticks 20..22, 40..40"):
        check_every_tick(bag, 0.001)
    complete = tmp_path / "complete"
    _write_joint_states(complete, range(50))
    assert check_every_tick(complete, 0.001) == 50
    account = TickAccount(1_000_000)  # the recorder's count, from the serialized bytes
    from rclpy.serialization import serialize_message
    for k in ticks:
        account.add(contract.JOINT_STATES, serialize_message(contract.joint_states_message(
            k * 1_000_000, {"pan": contract.JointSample(0.0, 0.0)})))
    assert account.missing() == {contract.JOINT_STATES: 4}


def _write_joint_states(bag, ticks) -> None:  # noqa: ANN001
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import Writer

    from gaze_control.io.bags import TYPESTORE
    from gaze_msgs_py import contract

    with Writer(bag, version=9) as writer:
        connection = writer.add_connection(contract.topic(contract.JOINT_STATES), "sensor_msgs/msg/JointState",
                                           typestore=TYPESTORE)
        for k in ticks:
            msg = contract.joint_states_message(k * 1_000_000, {"pan": contract.JointSample(0.0, 0.0)})
            writer.write(connection, k * 1_000_000 + 1, serialize_message(msg))
