"""Faults of the recorder, on real recorder processes over real DDS: stopped, killed, matched late.

- stopped (SIGSTOP) in lockstep: the simulator holds its loop back for it, the bag has every tick;
- killed (SIGKILL): `gaze-bag repair` makes its bag readable up to the last flush, MCAP and sqlite3;
- publishers of targets it heard only after they had published: its summary names them, on either executor.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gaze_control.io.bags import MissingMessages, UnreadableBag, check_every_tick, read_ros_messages, summarize
from gaze_control.tools.bringup import Suite
from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor

from conftest import CONFIG
from rostest_helpers import interrupt, on_the_suite_domain, spin_until

BIN = Path(sys.executable).parent
TICKED = [contract.topic(name) for name in (contract.JOINT_STATES, contract.STATE_ESTIMATE, contract.CURRENT_COMMAND)]


def start_recorder(bag: Path, env: dict[str, str], *options: str) -> tuple[subprocess.Popen, Path]:
    log = bag.with_suffix(".log")
    process = subprocess.Popen([str(BIN / "gaze-bag"), "record", "--out", str(bag), *options],
                               stdout=log.open("w"), stderr=subprocess.STDOUT, env=env)
    return process, log


def stop_recorder(process: subprocess.Popen, log: Path) -> str:
    """SIGINT, its exit within 30 s; its output."""
    assert interrupt(process, log) == 0, log.read_text()
    return log.read_text()


DRIVER_STATUS = "head/gaze_sim: driver"


class Watcher:
    """The test's own reader of the head's joint states (their ticks) and of the driver's statuses.

    `holding()`: it acknowledges every tick on /head/recorded, as a recorder does, so the lockstep
    loop never runs more than a few ticks ahead of it and it misses none (a reader that does not
    hold the loop loses samples once it falls `depth` behind: in a loaded pytest process it once
    counted too few of them while the loop ran to its end before the recorder was stopped).
    """

    def __init__(self, context: Context) -> None:
        self.node = Node("watcher", context=context, namespace=contract.DEFAULT_NAMESPACE)
        self.ticks: list[int] = []
        self.driver: list[DiagnosticStatus] = []  # the driver's statuses, in order
        self._acks: Publisher | None = None
        self.node.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self.node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: self.driver.extend(
            s for s in m.status if s.name == DRIVER_STATUS), contract.DIAGNOSTICS_QOS)
        self.executor = make_executor("events", context)
        self.executor.add_node(self.node)

    def holding(self) -> None:
        """From now on the watcher holds the lockstep loop back like a recorder."""
        self._acks = self.node.create_publisher(Header, contract.RECORDED, contract.RECORDED_QOS)

    def _on_sample(self, msg: JointState) -> None:
        self.ticks.append(contract.sample_index(contract.stamp_to_ns(msg.header.stamp), 1_000_000))
        if self._acks is not None:
            self._acks.publish(Header(stamp=msg.header.stamp, frame_id="watcher"))

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> None:
        """Spin until `condition()` holds (fail past `timeout` s)."""
        spin_until(self.executor, condition, timeout=timeout)


@pytest.fixture
def watcher(ros_context: Context, child_env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Iterator[Watcher]:
    """The watcher, on the domain the suite's processes use too."""
    with on_the_suite_domain(lambda: Watcher(ros_context), child_env, monkeypatch) as watching:
        yield watching


def _waiting_for_the_recorder(status: DiagnosticStatus) -> float:
    """How long [s] the driver's status says it has waited for a recorder other than the watcher (0: it has not)."""
    match = re.fullmatch(r"waiting ([0-9.]+) s for recorder\(s\) (.*)", status.message)
    return float(match[1]) if match and match[2] != "watcher" else 0.0


def _tick(status: DiagnosticStatus) -> int:
    return int(next(value.value for value in status.values if value.key == "tick"))


def test_a_recorder_stopped_for_a_second_in_lockstep_holds_the_loop_and_its_bag_has_every_tick(
        watcher: Watcher, child_env: dict[str, str], tmp_path: Path) -> None:
    run = tmp_path / "run.yaml"
    # Tick 0 once both recorders (the bag's, the watcher) and the joint_states readers (two estimators,
    # gaze_vision, the watcher, the recorder) listen. The stall is reported at once, and not given
    # up on within the test's time (the resync would drop the stopped recorder).
    run.write_text("/**/gaze_sim:\n  ros__parameters:\n    wait_for_recorders: 2\n    wait_for_subscribers: 5\n"
                   "    end_time: 2.0\n    stall_warning: 0.2\n    stall_resync: 600.0\n")
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env)
    suite = Suite([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml", run], lockstep=True, layout="composed")
    watcher.holding()
    try:
        suite.start()
        watcher.spin_until(lambda: bool(watcher.ticks) and watcher.ticks[-1] >= 300, timeout=60.0)
        before = len(watcher.driver)
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            # The driver says it has waited for the stopped recorder, for a second, at one tick.
            watcher.spin_until(lambda: any(_waiting_for_the_recorder(s) >= 1.0 for s in watcher.driver[before:]),
                               timeout=60.0)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        held = [s for s in watcher.driver[before:] if _waiting_for_the_recorder(s) >= 1.0]
        seen_while_held = watcher.ticks[-1]
        watcher.spin_until(lambda: watcher.ticks[-1] >= 2000, timeout=120.0)  # end_time: the loop ran on
    finally:
        # The recorder first, while the writers live: it drains what they still hold for it (under
        # load it once lacked the last 3 ticks when the suite had stopped before it).
        try:
            output = stop_recorder(recorder, log)
        finally:
            suite.stop()
    assert {_tick(s) for s in held} == {seen_while_held}, [(s.message, _tick(s)) for s in held]
    assert 300 <= seen_while_held < 2000
    assert "LOST" not in output, output
    assert check_every_tick(bag, 0.001, TICKED) == 2001  # ticks 0 .. 2000 (end_time), none missing
    first = next(read_ros_messages(bag, [contract.topic(contract.JOINT_STATES)])).message
    assert contract.stamp_to_ns(first.header.stamp) == 0


# Real time: how many samples DDS buffers for a stopped reader, and when the driver is heard, depend on
# the machine's load; `make faults` runs it (with GAZE_REALTIME_TESTS=1), `make test` stays deterministic.
@pytest.mark.skipif(not os.environ.get("GAZE_REALTIME_TESTS"), reason="real time: in make faults")
def test_a_recorder_stopped_for_a_second_in_real_time_reports_the_samples_it_lost(
        watcher: Watcher, child_env: dict[str, str], tmp_path: Path) -> None:
    bag = tmp_path / "bag"
    recorder, log = start_recorder(bag, child_env, "--topics", contract.JOINT_STATES)  # the default executor
    suite = Suite([CONFIG / "suite.yaml", CONFIG / "head_3c.yaml"], layout="composed")
    ticks = watcher.ticks
    try:
        suite.start()
        # The recorder hears the driver, and so does the watcher.
        watcher.spin_until(lambda: _salvageable(bag) > 200 and bool(ticks), timeout=60.0)
        os.kill(recorder.pid, signal.SIGSTOP)
        try:
            stopped_at = ticks[-1]
            # The driver ticks on; DDS buffers a few hundred samples for the stopped reader, not 1500.
            watcher.spin_until(lambda: ticks[-1] > stopped_at + 1500, timeout=30.0)
        finally:
            os.kill(recorder.pid, signal.SIGCONT)
        resumed_at = ticks[-1]
        watcher.spin_until(lambda: ticks[-1] > resumed_at + 200, timeout=30.0)
    finally:
        suite.stop()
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


def _record_while(bag: Path, env: dict[str, str], options: list[str], source: Node, publishers: list[Publisher],
                  publish: Callable[[], None]) -> str:
    """`gaze-bag record OPTIONS` while `publish()` runs, once every one of `publishers` (of `source`) matched it.

    `source` is destroyed, the recorder stopped; its output.
    """
    recorder, log = start_recorder(bag, env, *options)
    executor = make_executor("events", source.context)
    executor.add_node(source)
    try:
        spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in publishers), timeout=20.0)
        publish()
    finally:
        executor.shutdown()
        source.destroy_node()
        output = stop_recorder(recorder, log)
    return output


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


@pytest.mark.parametrize("executor", ["events", "single"])
def test_the_recorder_names_a_target_publisher_it_heard_only_after_it_had_published(
        ros_context: Context, child_env: dict[str, str], tmp_path: Path, executor: str) -> None:
    """On the default (events) executor too: by the publication sequence numbers of its one reader.

    Early: 5 targets sent before the recorder runs, the 6th once it matched (its first, number 6).
    Waited: a `gaze-target` process, which waits for every reader the graph shows: not named. A
    state-estimate stream it joined late (25 sent, the last 10 kept for it) is not named either:
    the head's streams are recorded from when the recorder joined them.
    """
    source = Node("source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    early = source.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
    for k in range(5):
        early.publish(contract.gaze_target_message({"pan": contract.GazeTarget(0.01 * k)}))
    stream = source.create_publisher(JointState, contract.STATE_ESTIMATE, contract.LOOP_QOS)
    for k in range(25):
        stream.publish(contract.state_estimate_message(k * 1_000_000, {"pan": contract.JointEstimate(0.0, 0.0, 0.0)}))
    bag = tmp_path / "bag"
    targets, estimates = contract.topic(contract.GAZE_TARGET), contract.topic(contract.STATE_ESTIMATE)

    def publish() -> None:
        _publish_and_wait(early, [contract.gaze_target_message({"pan": contract.GazeTarget(0.1)})])
        assert stream.wait_for_all_acked(Duration(seconds=10))
        waited = subprocess.run([str(BIN / "gaze-target"), "--pan", "3", "--wait", "60"], env=child_env,
                                capture_output=True, text=True, timeout=120)
        assert waited.returncode == 0, waited.stderr

    output = _record_while(bag, child_env, ["--topics", contract.GAZE_TARGET, contract.STATE_ESTIMATE,
                                            "--executor", executor], source, [early, stream], publish)
    assert [round(m.message.position[0], 4) for m in read_ros_messages(bag, [targets])] == [0.1, 0.0524], output
    assert len(list(read_ros_messages(bag, [estimates]))) == 10, output
    late = [line for line in output.splitlines() if "MATCHED LATE" in line]
    assert late == [f"gaze-bag record: MATCHED LATE: a publisher of {targets} had sent 5 sample(s) "
                    "before the recorder heard it; they are not in the bag"], output
