"""The one loop-timing computation: known late commands and latencies, from numbers and from a bag."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer

from gaze_control.io.bags import TYPESTORE
from gaze_control.tools.bench.rates import bag_timing
from gaze_msgs_py import contract
from gaze_msgs_py.loop_timing import TimingCounters, TimingTally, bin_latency, latency_bin, loop_timing, percentile

SAMPLE_NS = 1_000_000
WALL0 = 1_760_000_000_000_000_000
SAMPLES = 1000
LATE = {100, 101, 500}  # their commands come 2.5 ms after their sample: after the deadline (delay 1)
MISSING = {700}  # never answered


def published(k: int) -> int:
    return WALL0 + k * SAMPLE_NS  # real time: one sample a millisecond


def latency_ns(k: int) -> int:
    return 2_500_000 if k in LATE else 200_000 + (k % 10) * 10_000  # 0.20 .. 0.29 ms on time


def synthetic() -> tuple[dict[int, int], dict[int, int]]:
    samples = {k: published(k) for k in range(SAMPLES)}
    commands = {k: published(k) + latency_ns(k) for k in range(SAMPLES) if k not in MISSING}
    return samples, commands


def expected_latencies() -> list[float]:
    # Sample 0 went out before any command came; the last delay + 1 have no deadline inside the run.
    judged = range(1, SAMPLES - 2)
    return sorted(latency_ns(k) * 1e-9 for k in judged if k not in MISSING)


def nearest_rank(values: list[float], q: float) -> float:
    return values[max(1, math.ceil(q / 100.0 * len(values))) - 1]


def test_known_late_and_missing_commands_are_counted_and_the_percentiles_are_those_of_the_latencies() -> None:
    samples, commands = synthetic()
    timing = loop_timing(samples, commands, delay=1)
    assert timing.ticks == SAMPLES - 3
    assert timing.late == len(LATE) + len(MISSING)
    assert timing.late_rate == pytest.approx(4 / 997)
    assert timing.ticks_per_second == pytest.approx(1000.0)
    latencies = expected_latencies()
    # Binned 2 % wide: each figure within 1 % of the latency it stands for.
    assert timing.latency_max == pytest.approx(2.5e-3, rel=1e-2)
    assert timing.latency_p50 == pytest.approx(nearest_rank(latencies, 50.0), rel=1e-2)
    assert 0.2e-3 <= timing.latency_p50 <= 0.29e-3
    assert timing.latency_p99 == pytest.approx(nearest_rank(latencies, 99.0), rel=1e-2)


def test_a_command_just_on_its_deadline_is_on_time_and_one_after_it_is_late() -> None:
    samples = {k: k * SAMPLE_NS for k in range(10)}
    on_time = {k: (k + 2) * SAMPLE_NS for k in range(10)}  # exactly when sample k+2 goes out
    assert loop_timing(samples, on_time, delay=1).late == 0
    after = {k: (k + 2) * SAMPLE_NS + 1 for k in range(10)}
    # Judged from sample 3, the first out after the first command came: 3 .. 7.
    assert loop_timing(samples, after, delay=1).late == loop_timing(samples, after, delay=1).ticks == 5
    assert loop_timing(samples, after, delay=2).late == 0


def test_judged_one_sample_at_a_time_as_the_driver_does_the_figures_are_those_of_the_whole_run() -> None:
    samples, commands = synthetic()
    tally = TimingTally()
    for k in range(1, SAMPLES - 2):  # sample k judged once sample k+2 (its deadline, delay 1) is out
        tally.judge(samples[k], samples[k + 2], commands.get(k))
        tally.span(samples[k], samples[k + 1], 1)
    by_steps, whole = tally.result(), loop_timing(samples, commands, delay=1)
    assert (by_steps.ticks, by_steps.late) == (whole.ticks, whole.late) == (SAMPLES - 3, 4)
    assert (by_steps.latency_p50, by_steps.latency_p99, by_steps.latency_max) == (
        whole.latency_p50, whole.latency_p99, whole.latency_max)
    assert by_steps.ticks_per_second == pytest.approx(1000.0)
    assert TimingTally().result().ticks == 0 and math.isnan(TimingTally().result().latency_p99)


def test_the_percentiles_are_nearest_ranks_of_the_binned_latencies() -> None:
    values = [1e-4, 2e-4, 4e-4, 8e-4]
    histogram = [0] * (latency_bin(1.0) + 1)
    for value in values:
        histogram[latency_bin(value)] += 1
    assert percentile(histogram, 50.0) == bin_latency(latency_bin(2e-4)) == pytest.approx(2e-4, rel=1e-2)
    assert percentile(histogram, 100.0) == pytest.approx(8e-4, rel=1e-2)
    assert percentile(histogram, 0.0) == pytest.approx(1e-4, rel=1e-2)
    assert math.isnan(percentile([], 99.0)) and math.isnan(percentile([0, 0], 50.0))
    assert latency_bin(-1e-3) == latency_bin(0.0) == 0  # a recorder that heard the command first


def driver_reports(samples: dict[int, int], commands: dict[int, int], every: int) -> list[TimingCounters]:
    """The running totals a driver reports every `every` samples, judging as it does."""
    tally, reports = TimingTally(), []
    for k in range(1, SAMPLES - 2):
        tally.judge(samples[k], samples[k + 2], commands.get(k))
        tally.span(samples[k], samples[k + 1], 1)
        if k % every == 0:
            reports.append(tally.counters())
    return [*reports, tally.counters()]


def test_the_running_totals_lose_nothing_when_reports_are_lost_and_read_back_from_their_values() -> None:
    samples, commands = synthetic()
    reports = driver_reports(samples, commands, every=100)
    whole = loop_timing(samples, commands, delay=1)
    alone = reports[-1].since()  # the last report alone has the whole run
    assert (alone.ticks, alone.late, alone.latency_p50, alone.latency_p99, alone.latency_max) == (
        whole.ticks, whole.late, whole.latency_p50, whole.latency_p99, whole.latency_max)
    assert alone.ticks_per_second == pytest.approx(1000.0)
    heard = [TimingCounters.from_values(r.as_values()) for r in reports[::3]]  # two of three reports lost
    assert heard == reports[::3]
    first, last = heard[1], heard[-1]
    assert first is not None and last is not None
    stretch = last.since(first)  # samples 401 .. the end: of the late ones 500 and 700
    assert (stretch.ticks, stretch.late) == (whole.ticks - 400, 2)
    assert stretch.ticks_per_second == pytest.approx(1000.0)
    assert TimingCounters.from_values({"judged_ticks": "3"}) is None


def test_samples_lost_by_a_recorder_are_left_out_not_counted_late() -> None:
    samples, commands = synthetic()
    del samples[300]  # deadline of 299 and the sample 300 itself gone
    timing = loop_timing(samples, commands, delay=1)
    assert timing.ticks == SAMPLES - 3 - 2 and timing.late == len(LATE) + len(MISSING)


def write_bag(path: Path, samples: dict[int, int], commands: dict[int, int]) -> None:
    records = [(t, contract.JOINT_STATES, contract.joint_states_message(
        k * SAMPLE_NS, {j: contract.JointSample(0.0, 0.0) for j in contract.JOINTS})) for k, t in samples.items()]
    records += [(t, contract.CURRENT_COMMAND, contract.current_command_message(
        k * SAMPLE_NS, dict.fromkeys(contract.JOINTS, 1.0))) for k, t in commands.items()]
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {topic: writer.add_connection(contract.topic(topic), "sensor_msgs/msg/JointState",
                                                    typestore=TYPESTORE)
                       for topic in (contract.JOINT_STATES, contract.CURRENT_COMMAND)}
        for time_ns, topic, message in sorted(records, key=lambda record: record[0]):
            writer.write(connections[topic], time_ns, serialize_message(message))


def test_a_bag_with_known_late_samples_gives_the_known_numbers(tmp_path: Path) -> None:
    samples, commands = synthetic()
    write_bag(tmp_path / "bag", samples, commands)
    assert bag_timing(tmp_path / "bag") == loop_timing(samples, commands, delay=1)
    timing = bag_timing(tmp_path / "bag")
    assert (timing.ticks, timing.late, timing.latency_max) == (997, 4, pytest.approx(2.5e-3, rel=1e-2))


HEARD = 300  # the first command the late-matched recorder hears
HISTORY = 10  # the commander's history: commands HEARD .. HEARD+9 reach the recorder in one burst
HOLD_NS = 90_000_000  # the loop held back for the recorder meanwhile (its acknowledgement waits for commands)


def late_matched_recording() -> tuple[dict[int, int], dict[int, int]]:
    """A lockstep run whose recorder matched the commander late, as in an isolated run's bag (issue 9).

    The recorder has no command before HEARD; it gets the commander's history in a burst
    HOLD_NS after sample HEARD+9, while the loop waits for it; from then on all come in time.
    The driver had every command in time.
    """
    held = HEARD + HISTORY
    samples = {k: published(k) + (HOLD_NS if k >= held else 0) for k in range(SAMPLES)}
    commands = {k: published(held - 1) + HOLD_NS - 2_000_000 + (k - HEARD) * 10_000 for k in range(HEARD, held)}
    commands |= {k: samples[k] + 200_000 for k in range(held, SAMPLES)}
    return samples, commands


def test_a_bag_whose_recorder_heard_the_commander_late_judges_from_the_first_command_heard_as_the_driver(
        tmp_path: Path) -> None:
    # The driver judges the samples it published after the first command came; a bag, the samples its recorder
    # received after the first command it received: commands it could not hear are not late ones (issue 9).
    samples, commands = late_matched_recording()
    write_bag(tmp_path / "bag", samples, commands)
    timing = bag_timing(tmp_path / "bag")
    assert (timing.late, timing.ticks) == (0, SAMPLES - 2 - (HEARD + HISTORY))
    assert timing.ticks_per_second == pytest.approx(1000.0)
    driver = TimingTally()  # the driver heard command 0 before it published sample 1
    for k in range(1, SAMPLES - 2):
        driver.judge(samples[k], samples[k + 2], samples[k] + 200_000)
    assert driver.result().late == timing.late == 0


def test_without_any_command_nothing_is_judged_as_the_driver_does() -> None:
    samples, _ = synthetic()
    timing = loop_timing(samples, {}, delay=1)
    assert timing.ticks == timing.late == 0 and math.isnan(timing.late_rate)
