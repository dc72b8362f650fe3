"""The kill cases' numbers come from the recorder's bag, which says what it lacks, not from the lagging monitor.

The bags are written here with rosbags' Writer as `gaze-bag record` writes them (raw CDR from
rclpy's serializer, the real-time window in the custom data): a controller killed after its
command of sample 100, the driver's current 0 A from sample 106 (command_timeout), a new
controller driving from sample 250.
"""

from __future__ import annotations

import math
import types
from pathlib import Path

from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer

from gaze_control.io.bags import TYPESTORE
from gaze_control.tools import faults
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS

STATES, COMMANDS = contract.topic(contract.JOINT_STATES), contract.topic(contract.CURRENT_COMMAND)
KILLED_AFTER, ZERO_FROM, AGAIN_FROM, SAMPLES = 100, 106, 250, 1200


def applied(k: int) -> float:
    return 0.0 if ZERO_FROM <= k < AGAIN_FROM else -5.0 if k < ZERO_FROM else 0.3


def pan(k: int) -> float:
    """Into the saccade until the kill, then at the target once the new controller drives."""
    return faults.HOLD["pan"] - math.radians(0.05) * min(k, KILLED_AFTER) if k < AGAIN_FROM else faults.SACCADE["pan"]


def write_bag(path: Path, states: range, commands: list[int], window: tuple[int, int], lacking: set[int]) -> Path:
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.open()
    state_connection = writer.add_connection(STATES, "sensor_msgs/msg/JointState", typestore=TYPESTORE)
    command_connection = writer.add_connection(COMMANDS, "sensor_msgs/msg/JointState", typestore=TYPESTORE)
    for k in states:
        if k in lacking:
            continue
        samples = {"pan": contract.JointSample(pan(k), applied(k)),
                   "tilt": contract.JointSample(faults.SACCADE["tilt"], applied(k))}
        writer.write(state_connection, 2 * k, serialize_message(contract.joint_states_message(k * 1_000_000, samples)))
        if k in commands:
            message = contract.current_command_message(k * 1_000_000, dict.fromkeys(JOINTS, -5.0))
            writer.write(command_connection, 2 * k + 1, serialize_message(message))
    writer.set_custom_data(f"gaze.expected_ticks:{STATES}", f"{window[0]} {window[1]}")
    writer.close()
    return path


def harness() -> faults.Harness:
    """What `measure` asks of a harness beyond the trace: after the kill, commands flow and no child died."""
    live = faults.Trace(commands=10_000)
    fake = types.SimpleNamespace(trace=live, killed_at_command=True, dead=list,
                                 try_spin_until=lambda condition, timeout: True)
    return fake  # type: ignore[return-value]


def the_kill(respawn: bool) -> faults.Case:
    name = "SIGKILL gaze_controller" if respawn else "SIGKILL gaze_controller, no --respawn"
    return next(case for case in faults._cases() if case.name == name)


COMMANDED = [*range(KILLED_AFTER + 1), *range(AGAIN_FROM - 1, SAMPLES - 1)]


def test_the_time_to_0_a_comes_from_the_bag_where_the_monitor_lost_the_killed_nodes_last_messages(
        tmp_path: Path) -> None:
    # The monitor of the last session, 3,000 ticks behind: it lost the last four commands and the
    # samples from the kill to 160, so that its 0 A came 61 ticks after the trigger's sample, and it
    # could not know that it had lost any.
    monitor = faults.Trace()
    for k in [*range(KILLED_AFTER - 3), *range(161, SAMPLES)]:
        monitor.positions[k] = {"pan": pan(k), "tilt": faults.SACCADE["tilt"]}
        monitor.applied[k] = dict.fromkeys(JOINTS, applied(k))
    monitor.command_ticks = [k for k in COMMANDED if k < KILLED_AFTER - 3 or k > 160]
    case = the_kill(respawn=False)
    from_monitor = faults.measure(case, harness(), KILLED_AFTER + 1, case.target, monitor)
    assert from_monitor.time_to_zero_ms == 61.0 and from_monitor.lost == 0

    bag = write_bag(tmp_path / "bag", range(SAMPLES), COMMANDED, (0, SAMPLES - 1), set())
    trace = faults.bag_trace(bag)
    result = faults.measure(case, harness(), KILLED_AFTER + 1, case.target, trace, "the bag")
    assert result.time_to_zero_ms == 6.0 and result.lost == 0, result.note
    assert "measured from the bag: every tick from the fault on" in result.note
    assert f"its last message of sample {KILLED_AFTER}; 0 A from sample {ZERO_FROM}" in result.note
    assert faults._zero_within(6.0)(result)


def test_a_bag_that_lacks_samples_says_its_time_to_0_a_is_an_upper_bound_and_counts_its_ends(tmp_path: Path) -> None:
    # It lost samples 103-104 and the last 30 its window was due: all 32 counted, and the 0 A it
    # saw at 106 is exact only if 103-104 were not at 0 A already.
    bag = write_bag(tmp_path / "bag", range(SAMPLES - 30), COMMANDED, (0, SAMPLES - 1), {103, 104})
    case = the_kill(respawn=True)
    result = faults.measure(case, harness(), KILLED_AFTER + 1, case.target, faults.bag_trace(bag), "the bag")
    assert result.lost == 32
    assert f"it lacks 32 of the {SAMPLES - KILLED_AFTER - 1} ticks from the fault on" in result.note
    assert "0 A from sample 106 (an upper bound: 2 sample(s) before it missing)" in result.note
    # The respawned controller's return, in ticks of the record (not the monitor's wall clock, which lags).
    assert f"current again from sample {AGAIN_FROM}, 0.15 s after the last message" in result.note
    assert f"at the target from sample {AGAIN_FROM}, 0.15 s after it" in result.note
