"""Faults of the recorder, on real recorder processes over real DDS: stopped, killed, matched late.

- stopped (SIGSTOP) in lockstep: the simulator holds its loop back for it, the bag has every tick;
- killed (SIGKILL): `gaze-bag repair` makes its bag readable up to the last flush, MCAP and sqlite3;
- publishers it heard only after they had published: its summary names them.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_control.io.bags import MissingMessages, UnreadableBag, check_every_tick, read_ros_messages, summarize
from gaze_control.tools.bringup import Suite
from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import spin_until

BIN = Path(sys.executable).parent
TICKED = [contract.topic(name) for name in (contract.JOINT_STATES, contract.STATE_ESTIMATE, contract.CURRENT_COMMAND)]


def start_recorder(bag: Path, env: dict[str, str], *options: str) -> tuple[subprocess.Popen, Path]:
    log = bag.with_suffix(".log")
    process = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag), *options],
                               stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)
    return process, log


def stop_recorder(process: subprocess.Popen, log: Path) -> str:
    """SIGINT, its exit within 30 s; its output."""
    process.send_signal(signal.SIGINT)
    try:
        assert process.wait(timeout=30) == 0, log.read_text()
    finally:
        process.kill()
    return log.read_text()


# Failed 2 of about 5 full runs here (passes alone; cause open): in make faults until it is understood.
@pytest.mark.skipif(not os.environ.get("GAZE_REALTIME_TESTS"), reason="flaky in the full run: in make faults")
def test_a_recorder_stopped_for_a_second_in_lockstep_holds_the_loop_and_its_bag_has_every_tick(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", child_env["ROS_DOMAIN_ID"])  # the suite's processes
    run = tmp_path / "run.yaml"
    # Tick 0 once the recorder and the joint_states readers (two estimators, the watcher, the recorder) listen.
    run.write_text("/**/gaze_sim:\n  ros__parameters:\n    wait_for_recorders: 1\n    wait_for_subscribers: 4\n"
                   "    end_time: 2.0\n")
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env)
    suite = Suite([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml", run], lockstep=True, layout="composed")
    watcher = Node("watcher", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    ticks: list[int] = []
    watcher.create_subscription(JointState, contract.JOINT_STATES, lambda m: ticks.append(
        contract.sample_index(contract.stamp_to_ns(m.header.stamp), 1_000_000)), contract.LOOP_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(watcher)

    def spin_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        suite.start()
        spin_until(executor, lambda: len(ticks) > 300, timeout=60.0)  # the loop runs, the recorder with it
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            spin_for(0.5)  # what was in flight arrives
            held_at = ticks[-1]
            spin_for(1.0)
            stood_still = ticks[-1] == held_at
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        spin_until(executor, lambda: ticks[-1] >= 2000, timeout=120.0)  # end_time: the loop ran on
    finally:
        suite.stop()
        executor.shutdown()
        watcher.destroy_node()
        output = stop_recorder(recorder, log)
    assert stood_still, f"the loop went on from tick {held_at} to {ticks[-1]} while the recorder was stopped"
    assert "LOST" not in output, output
    assert check_every_tick(bag, 0.001, TICKED) == 2001  # ticks 0 .. 2000 (end_time), none missing
    first = next(read_ros_messages(bag, [contract.topic(contract.JOINT_STATES)])).message
    assert contract.stamp_to_ns(first.header.stamp) == 0


# Real time: how many samples DDS buffers for a stopped reader, and when the driver is heard, depend on
# the machine's load; `make faults` runs it (with GAZE_REALTIME_TESTS=1), `make test` stays deterministic.
@pytest.mark.skipif(not os.environ.get("GAZE_REALTIME_TESTS"), reason="real time: in make faults")
def test_a_recorder_stopped_for_a_second_in_real_time_reports_the_samples_it_lost(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", child_env["ROS_DOMAIN_ID"])
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env, "--topics", contract.JOINT_STATES, "--executor", "single")
    suite = Suite([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"], layout="composed")
    watcher = Node("watcher", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    ticks: list[int] = []
    watcher.create_subscription(JointState, contract.JOINT_STATES, lambda m: ticks.append(
        contract.sample_index(contract.stamp_to_ns(m.header.stamp), 1_000_000)), contract.LOOP_QOS)
    executor = make_executor("events", ros_context)
    executor.add_node(watcher)
    try:
        suite.start()
        # The recorder hears the driver, and so does the watcher.
        spin_until(executor, lambda: _salvageable(bag) > 200 and bool(ticks), timeout=60.0)
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            stopped_at = ticks[-1]
            # The driver ticks on; DDS buffers a few hundred samples for the stopped reader, not 1500.
            spin_until(executor, lambda: ticks[-1] > stopped_at + 1500, timeout=30.0)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        resumed_at = ticks[-1]
        spin_until(executor, lambda: ticks[-1] > resumed_at + 200, timeout=30.0)
    finally:
        suite.stop()
        executor.shutdown()
        watcher.destroy_node()
        output = stop_recorder(recorder, log)
    by_ticks = [line for line in output.splitlines() if "LOST samples (ticks never received)" in line]
    by_numbers = [line for line in output.splitlines() if "gaps in their publishers' sequence numbers" in line]
    states = contract.topic(contract.JOINT_STATES)
    assert by_ticks and by_ticks[0].endswith(f"{states} {by_ticks[0].rsplit(' ', 1)[1]}"), output
    assert int(by_ticks[0].rsplit(" ", 1)[1]) >= 500, output
    assert by_numbers and by_numbers[0].rsplit(" ", 1)[1] == by_ticks[0].rsplit(" ", 1)[1], output  # the same loss
    with pytest.raises(MissingMessages, match="lacks"):
        check_every_tick(bag, 0.001)


def _publish_and_wait(publisher: object, messages: list[JointState]) -> None:
    """Publish, acknowledged (= in the recorder's reader) every history depth.

    A keep-last writer overwrites what its reader has not acknowledged yet: a faster burst would lose samples.
    """
    depth = contract.LOOP_QOS.depth
    for start in range(0, len(messages), depth):
        for message in messages[start:start + depth]:
            publisher.publish(message)  # type: ignore[attr-defined]
        assert publisher.wait_for_all_acked(Duration(seconds=10))  # type: ignore[attr-defined]


def _salvageable(bag: Path) -> int:
    """How many messages a repair would find in the bag's storage file now (a copy, the recorder still writing)."""
    from gaze_control.io import bags

    files = sorted(bag.glob("*.mcap")) + sorted(bag.glob("*.db3"))
    if not files:
        return 0
    try:
        salvage = bags._salvage_mcap if files[0].suffix == ".mcap" else bags._salvage_sqlite
        return len(salvage(files[0]).messages)
    except UnreadableBag:
        return 0  # sqlite3 locked while it commits


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_of_a_recorder_killed_mid_run_is_repaired_up_to_its_last_flush(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, storage: str) -> None:
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env, "--storage", storage, "--topics", contract.JOINT_STATES)
    source = Node("source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    publisher = source.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
    sent = [contract.joint_states_message(k * 1_000_000, {"pan": contract.JointSample(0.001 * k, 0.1)})
            for k in range(300)]
    executor = make_executor("events", ros_context)
    executor.add_node(source)
    try:
        spin_until(executor, lambda: publisher.get_subscription_count() > 0, timeout=20.0)
        _publish_and_wait(publisher, sent[:200])
        deadline = time.monotonic() + 10.0
        while _salvageable(bag) < 200:  # the recorder puts what it has on disk every 0.5 s
            assert time.monotonic() < deadline, "the recorder did not put 200 messages on disk within 10 s"
            executor.spin_once(timeout_sec=0.05)
        _publish_and_wait(publisher, sent[200:])
        recorder.send_signal(signal.SIGKILL)
        recorder.wait(timeout=10)
    finally:
        recorder.kill()
        executor.shutdown()
        source.destroy_node()
    assert not (bag / "metadata.yaml").exists()
    with pytest.raises(UnreadableBag):
        summarize(bag)
    result = subprocess.run([str(BIN / "gaze-bag"), "repair", str(bag)], capture_output=True, text=True,
                            env=child_env, timeout=60)
    assert result.returncode == 0, result.stderr
    read = [m.message for m in read_ros_messages(bag)]
    assert 200 <= len(read) <= 300 and read == sent[:len(read)], result.stdout  # in order, none altered
    assert f"{len(read)} messages" in result.stdout
    assert summarize(bag).storage == storage and (tmp_path / "bag.damaged").is_dir()
    again = subprocess.run([str(BIN / "gaze-bag"), "repair", str(bag)], capture_output=True, text=True,
                           env=child_env, timeout=60)
    assert again.returncode == 2 and "nothing to repair" in again.stderr


def test_the_recorder_names_a_publisher_it_heard_only_after_it_had_published(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path) -> None:
    source = Node("source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    # Transient local, depth 10: of 25 published before the recorder, it gets the last 10.
    early = source.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
    for k in range(25):
        early.publish(contract.state_estimate_message(k * 1_000_000, {"pan": contract.JointEstimate(0.0, 0.0, 0.0)}))
    on_time = source.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env, "--topics", contract.STATE_ESTIMATE, contract.GAZE_TARGET,
                                   "--executor", "single")
    executor = make_executor("events", ros_context)
    executor.add_node(source)
    try:
        spin_until(executor, lambda: on_time.get_subscription_count() > 0 and early.get_subscription_count() > 0,
                   timeout=20.0)
        _publish_and_wait(on_time, [contract.gaze_target_message({"pan": contract.GazeTarget(0.1)})])
        assert early.wait_for_all_acked(Duration(seconds=10))
    finally:
        executor.shutdown()
        source.destroy_node()
        output = stop_recorder(recorder, log)
    assert len(list(read_ros_messages(bag, [contract.topic(contract.STATE_ESTIMATE)]))) == 10, output
    late = [line for line in output.splitlines() if "MATCHED LATE" in line]
    estimates = contract.topic(contract.STATE_ESTIMATE)
    assert late == [f"gaze-bag record: MATCHED LATE: a publisher of {estimates} had sent 15 sample(s) "
                    "before the recorder heard it; they are not in the bag"], output
