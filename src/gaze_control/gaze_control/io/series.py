"""Bags as series: the contract topics of a rosbag2 recording as per-joint numpy series (SI units).

`read_bag` turns a recording (MCAP or sqlite3, from this suite or from `ros2 bag record` on a
stock Jazzy install) into one `BagSeries` on one time axis, the sample clock; the figures
(`gaze_control.tools.plots`) and the experiments' analysis read it. The bag is read through
`gaze_control.io.bags` (one reader, one set of errors).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gaze_control.core.model import AxisModel
from gaze_control.io.bags import MissingMessages, UnexpectedType, read_messages, summarize
from gaze_msgs_py import contract
from gaze_msgs_py.errors import InvalidMessage

__all__ = ["BagSeries", "Signal", "TargetSignal", "read_bag"]

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
EXPECTED_TYPES = {
    contract.JOINT_STATES: JOINT_STATE_TYPE,
    contract.CURRENT_COMMAND: JOINT_STATE_TYPE,
    contract.GAZE_TARGET: JOINT_STATE_TYPE,
    contract.STATE_ESTIMATE: JOINT_STATE_TYPE,
    contract.PARAMETER_ESTIMATES: "std_msgs/msg/Float64MultiArray",
    contract.CONTROLLER_MODE: "std_msgs/msg/Int8MultiArray",
}
_S_PER_NS = 1e-9
# A message as rosbags decodes it: a dataclass with the fields of the ROS type, which the contract's
# parsers read as they read rclpy's messages.
Message = Any


# --- the data layer (SI units) -----------------------------------------------------------------

@dataclass(frozen=True)
class Signal:
    """Samples of one quantity of one joint: time [s] since the bag's first message, value [SI]."""

    time: np.ndarray
    value: np.ndarray  # one row per sample (a vector per sample for the parameter estimates)


@dataclass(frozen=True)
class TargetSignal:
    """The gaze targets of one joint in the order they take effect; each holds until the next.

    A target with a rate is a ramp from the time it takes effect, as the controller's TargetBook
    reads it (the clamp at the joint limits is not applied here: the limits are not in the bag).
    """

    time: np.ndarray  # [s] from which each target holds
    position: np.ndarray  # [rad]
    rate: np.ndarray  # [rad/s]

    def at(self, times: np.ndarray) -> np.ndarray:
        """The reference [rad] at `times` [s]; NaN before the first target."""
        index = np.searchsorted(self.time, times, side="right") - 1
        held = np.clip(index, 0, None)
        reference = contract.ramp_position(self.position[held], self.rate[held], (times - self.time[held]) * 1e9)
        return np.where(index >= 0, reference, np.nan)

    def path(self, end: float) -> Signal:
        """Corners of the reference up to `end` [s]: each target from its start to the next one's."""
        ends = np.append(self.time[1:], max(end, self.time[-1]))
        end_positions = contract.ramp_position(self.position, self.rate, (ends - self.time) * 1e9)
        corners = np.column_stack([self.time, ends]).ravel()
        return Signal(corners, np.column_stack([self.position, end_positions]).ravel())


@dataclass(frozen=True)
class BagSeries:
    """What the figures need from one bag, per joint, SI units, one time axis."""

    path: Path
    span: tuple[float, float]  # [s] the first and the last joint_states sample
    origin: float  # [s] the sample clock (sim time) at t = 0 of every Signal
    measured_position: dict[str, Signal]  # joint_states position [rad]
    applied_current: dict[str, Signal]  # joint_states effort [A], over the interval ending at the stamp
    commanded_current: dict[str, Signal]  # current_command effort [A], from its stamp on
    estimated_position: dict[str, Signal]  # state_estimate position [rad]
    estimated_velocity: dict[str, Signal]  # state_estimate velocity [rad/s]
    targets: dict[str, TargetSignal]
    parameter_estimates: dict[str, Signal]  # rows of contract.PARAMETERS
    controller_mode: dict[str, Signal]  # contract.MODE_STATE_SPACE / MODE_SLIDING
    refused: dict[str, int] = field(default_factory=dict)  # topic -> messages that break the contract
    namespace: str = contract.DEFAULT_NAMESPACE  # the head's, whose topics these are

    @property
    def joints(self) -> tuple[str, ...]:
        """The joints of the joint states, in their order."""
        return tuple(self.measured_position)

    def has(self, series: str, joint: str) -> bool:
        """Whether the series named `series` (a field of this class) holds data of `joint`."""
        return joint in getattr(self, series)

    def final_model(self, joint: str) -> AxisModel:
        """The last parameter estimates of the joint: what the adaptation ended on."""
        return AxisModel.from_sequence(tuple(self.parameter_estimates[joint].value[-1]))


@dataclass(frozen=True)
class _Logged:
    log_ns: int  # when the recorder received it
    message: Message


class _SampleClock:
    """Maps the recorder's log time onto the clock of the header stamps (sim time in simulation).

    Messages without a stamp (parameter estimates, controller mode) and gaze targets stamped 0
    (`ros2 topic pub`) have only the log time, i.e. the recorder's clock (wall time unless it ran
    with --use-sim-time). joint_states carry the sample time t_k in the stamp and were logged
    when they arrived, so each is a pair (log, stamp); between pairs the offset stamp - log is
    interpolated (a lockstep run advances sim time at whatever rate the loop allows, so a single
    offset would drift), beyond the first and last pair their offset holds.
    """

    def __init__(self, log_ns: np.ndarray, stamp_ns: np.ndarray) -> None:
        self._log0 = int(log_ns[0])
        self._offset0 = int(stamp_ns[0] - log_ns[0])
        # Relative to the first pair, so float64 keeps ns resolution on epoch-sized numbers.
        self._log = (log_ns - self._log0).astype(float)
        self._offset = (stamp_ns - log_ns - self._offset0).astype(float)

    def to_stamp_ns(self, log_ns: int) -> int:
        drift = np.interp(float(log_ns - self._log0), self._log, self._offset)
        return log_ns + self._offset0 + int(round(drift))


def read_bag(path: Path | str, namespace: str = contract.DEFAULT_NAMESPACE) -> BagSeries:
    """The contract topics of the head in `namespace` of the bag at `path` (a rosbag2 directory, or its .mcap/.db3).

    A bag of several heads holds each under its namespace; this reads one. Raises the bag errors
    of `gaze_control.io.bags`, naming the file: BagNotFound, UnreadableBag (damaged or truncated),
    UnexpectedType (a contract topic of another type), MissingMessages (no joint states of the head:
    every figure and the time axis rest on them).
    """
    path = Path(path)
    names = {contract.topic(name, namespace): name for name in EXPECTED_TYPES}
    logged, topics = _read_messages(path, names)
    if not logged.get(contract.JOINT_STATES):
        listed = ", ".join(sorted(topics)) or "none"
        raise MissingMessages(f"{path}: has no messages on {contract.topic(contract.JOINT_STATES, namespace)} "
                              f"(topics in the bag: {listed})")
    return _series(path, logged, namespace)


def _read_messages(path: Path, names: dict[str, str]) -> tuple[dict[str, list[_Logged]], frozenset[str]]:
    """The messages of the bag's topics among `names` (absolute -> contract name), by contract name."""
    summary = summarize(path)
    wanted = [topic for topic in summary.topics if topic.name in names]
    for topic in wanted:
        expected = EXPECTED_TYPES[names[topic.name]]
        if topic.type != expected:
            raise UnexpectedType(f"{path}: {topic.name} has type {topic.type}, expected {expected}")
    logged: dict[str, list[_Logged]] = {}
    for message in read_messages(path, [topic.name for topic in wanted]):
        logged.setdefault(names[message.topic], []).append(_Logged(message.timestamp_ns, message.message))
    return logged, frozenset(topic.name for topic in summary.topics)


def _series(path: Path, logged: dict[str, list[_Logged]], namespace: str) -> BagSeries:
    clock = _clock_from_joint_states(logged[contract.JOINT_STATES])
    times = {topic: [_sample_time_ns(topic, entry, clock) for entry in entries] for topic, entries in logged.items()}
    origin = min(min(values) for values in times.values())
    seconds = {topic: (np.array(values, dtype=np.int64) - origin) * _S_PER_NS for topic, values in times.items()}

    def messages(topic: str) -> list[tuple[float, Message]]:
        return list(zip(seconds.get(topic, ()), (entry.message for entry in logged.get(topic, ()))))

    refused: dict[str, int] = {}
    targets = _targets(messages(contract.GAZE_TARGET), refused)
    estimates = _parameter_estimates(messages(contract.PARAMETER_ESTIMATES), refused)
    modes = _controller_modes(messages(contract.CONTROLLER_MODE), refused)
    samples = seconds[contract.JOINT_STATES]
    return BagSeries(
        path=path,
        span=(float(samples.min()), float(samples.max())),
        origin=origin * _S_PER_NS,
        measured_position=_joint_field(messages(contract.JOINT_STATES), "position"),
        applied_current=_joint_field(messages(contract.JOINT_STATES), "effort"),
        commanded_current=_joint_field(messages(contract.CURRENT_COMMAND), "effort"),
        estimated_position=_joint_field(messages(contract.STATE_ESTIMATE), "position"),
        estimated_velocity=_joint_field(messages(contract.STATE_ESTIMATE), "velocity"),
        targets=targets,
        parameter_estimates=estimates,
        controller_mode=modes,
        refused={contract.topic(topic, namespace): count for topic, count in refused.items()},
        namespace=namespace,
    )


def _clock_from_joint_states(entries: Sequence[_Logged]) -> _SampleClock:
    log_ns = np.array([e.log_ns for e in entries], dtype=np.int64)
    stamp_ns = np.array([contract.stamp_to_ns(e.message.header.stamp) for e in entries], dtype=np.int64)
    return _SampleClock(log_ns, stamp_ns)


def _sample_time_ns(topic: str, entry: _Logged, clock: _SampleClock) -> int:
    """The header stamp where there is one; the log time, mapped onto the stamps' clock, otherwise.

    On the loop topics a stamp of 0 is the real t_0 (the simulator starts there); on a gaze
    target it means "at once" (`ros2 topic pub`), i.e. when it arrived.
    """
    header = getattr(entry.message, "header", None)
    if header is None:
        return clock.to_stamp_ns(entry.log_ns)
    stamp = contract.stamp_to_ns(header.stamp)
    if topic == contract.GAZE_TARGET and stamp == 0:
        return clock.to_stamp_ns(entry.log_ns)
    return stamp


def _joint_field(messages: Sequence[tuple[float, Message]], field_name: str) -> dict[str, Signal]:
    """One JointState field per joint; a message whose field is empty (unused) adds nothing."""
    samples: dict[str, list[tuple[float, float]]] = {}
    for time, message in messages:
        values = getattr(message, field_name)
        if len(values) != len(message.name):
            continue
        for name, value in zip(message.name, values):
            samples.setdefault(name, []).append((time, float(value)))
    return {name: Signal(*(np.array(column) for column in zip(*rows))) for name, rows in samples.items()}


def _targets(messages: Sequence[tuple[float, Message]], refused: dict[str, int]) -> dict[str, TargetSignal]:
    # The controller refuses a whole message that breaks the contract; so does the plot. Limits
    # are unknown here, so none are applied.
    unbounded = {joint: (-math.inf, math.inf) for joint in contract.JOINTS}
    rows: dict[str, list[tuple[float, float, float]]] = {}
    for time, message in sorted(messages, key=lambda entry: entry[0]):
        try:
            targets, _ = contract.parse_gaze_target(message, unbounded)
        except InvalidMessage:
            refused[contract.GAZE_TARGET] = refused.get(contract.GAZE_TARGET, 0) + 1
            continue
        for joint, target in targets.items():
            rows.setdefault(joint, []).append((time, target.position, target.rate))
    return {joint: TargetSignal(*(np.array(column) for column in zip(*entries))) for joint, entries in rows.items()}


def _parameter_estimates(messages: Sequence[tuple[float, Message]], refused: dict[str, int]) -> dict[str, Signal]:
    rows: dict[str, list[tuple[float, tuple[float, ...]]]] = {}
    for time, message in messages:
        try:
            estimates = contract.parse_parameter_estimates(message)
        except InvalidMessage:
            refused[contract.PARAMETER_ESTIMATES] = refused.get(contract.PARAMETER_ESTIMATES, 0) + 1
            continue
        for joint, values in estimates.items():
            rows.setdefault(joint, []).append((time, values))
    return {joint: Signal(np.array([t for t, _ in entries]), np.array([v for _, v in entries]))
            for joint, entries in rows.items()}


def _controller_modes(messages: Sequence[tuple[float, Message]], refused: dict[str, int]) -> dict[str, Signal]:
    valid = [(time, message.data) for time, message in messages if len(message.data) == len(contract.JOINTS)]
    if len(valid) != len(messages):
        refused[contract.CONTROLLER_MODE] = len(messages) - len(valid)
    if not valid:
        return {}
    times = np.array([time for time, _ in valid])
    modes = np.array([np.asarray(data, dtype=int) for _, data in valid])
    return {joint: Signal(times, modes[:, index]) for index, joint in enumerate(contract.JOINTS)}

