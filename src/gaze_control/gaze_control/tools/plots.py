"""Figures in the manner of the paper's section VI from a recorded bag (ROS-free: bags are files).

Two layers: `read_bag` turns a rosbag2 recording (MCAP or sqlite3, from this suite or from
`ros2 bag record` on a stock Jazzy install) into per-joint numpy series in SI units on one time
axis; the figure functions draw them, converting to degrees only there:

  fig3_positions     measured position, gaze target (held), state estimate over time (Fig. 3)
  fig4_currents      applied and commanded motor current over time (Fig. 4)
  fig5_phase_plane   estimated velocity over position error, with the switching line (38)/(39) (Fig. 5)
  fig6_control_law   position and target over time, and which law is active (Fig. 6)
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import apsw
import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import Connection
from rosbags.rosbag2.errors import ReaderError
from rosbags.typesys import Stores, get_typestore

from gaze_control.core.control.hybrid import HybridConfig
from gaze_control.core.control.sliding_mode import switching_gain
from gaze_control.core.model import AxisModel
from gaze_msgs_py import contract
from gaze_msgs_py.errors import GazeError, InvalidMessage

__all__ = [
    "BagReadError",
    "BagSeries",
    "FigureReport",
    "Signal",
    "TargetSignal",
    "control_law_figure",
    "currents_figure",
    "phase_plane_figure",
    "positions_figure",
    "read_bag",
    "sliding_line",
    "write_figures",
]

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
EXPECTED_TYPES = {
    contract.JOINT_STATES: JOINT_STATE_TYPE,
    contract.CURRENT_COMMAND: JOINT_STATE_TYPE,
    contract.GAZE_TARGET: JOINT_STATE_TYPE,
    contract.STATE_ESTIMATE: JOINT_STATE_TYPE,
    contract.PARAMETER_ESTIMATES: "std_msgs/msg/Float64MultiArray",
    contract.CONTROLLER_MODE: "std_msgs/msg/Int8MultiArray",
}
# The controller's own defaults: the plotted line is the one it would draw with (39).
_CONTROLLER = HybridConfig()
_S_PER_NS = 1e-9


# What rosbags lets out on a truncated or damaged bag: its own errors for what it checks, and for
# what it does not, those of its sqlite3 layer (apsw) or of unpacking records and strings.
_UNREADABLE = (AnyReaderError, ReaderError, apsw.Error, struct.error, OverflowError, ValueError, OSError)


class BagReadError(GazeError):
    """A bag that cannot be read or lacks what a figure needs; the message names the file."""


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
        reference = self.position[held] + self.rate[held] * (times - self.time[held])
        return np.where(index >= 0, reference, np.nan)

    def path(self, end: float) -> Signal:
        """Corners of the reference up to `end` [s]: each target from its start to the next one's."""
        ends = np.append(self.time[1:], max(end, self.time[-1]))
        end_positions = self.position + self.rate * (ends - self.time)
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

    @property
    def joints(self) -> tuple[str, ...]:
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
    message: object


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


def read_bag(path: Path | str) -> BagSeries:
    """The contract topics of the bag at `path` (a rosbag2 directory, or its .mcap/.db3 file).

    Raises BagReadError naming the file when it is missing, unreadable or truncated, or has no
    /head/joint_states (every figure and the time axis rest on them).
    """
    path = Path(path)
    if not path.exists():
        raise BagReadError(f"{path}: no such bag (expected a rosbag2 directory or its .mcap/.db3 file)")
    logged, topics = _read_messages(path)
    if not logged.get(contract.JOINT_STATES):
        listed = ", ".join(sorted(topics)) or "none"
        raise BagReadError(f"{path}: has no messages on {contract.JOINT_STATES} (topics in the bag: {listed})")
    return _series(path, logged)


def _read_messages(path: Path) -> tuple[dict[str, list[_Logged]], frozenset[str]]:
    # A bag without embedded definitions (older rosbag2 versions) is read with Jazzy's types.
    typestore = get_typestore(Stores.ROS2_JAZZY)
    try:
        with AnyReader([path], default_typestore=typestore) as reader:
            topics = frozenset(c.topic for c in reader.connections)
            wanted = [c for c in reader.connections if c.topic in EXPECTED_TYPES]
            _check_types(path, wanted)
            logged: dict[str, list[_Logged]] = {}
            for connection, log_ns, raw in reader.messages(connections=wanted):
                message = reader.deserialize(raw, connection.msgtype)
                logged.setdefault(connection.topic, []).append(_Logged(log_ns, message))
            return logged, topics
    except _UNREADABLE as err:
        raise BagReadError(f"{path}: cannot read the bag ({type(err).__name__}: {err})") from None


def _check_types(path: Path, connections: Iterable[Connection]) -> None:
    for connection in connections:
        expected = EXPECTED_TYPES[connection.topic]
        if connection.msgtype != expected:
            raise BagReadError(f"{path}: {connection.topic} has type {connection.msgtype}, expected {expected}")


def _series(path: Path, logged: dict[str, list[_Logged]]) -> BagSeries:
    clock = _clock_from_joint_states(logged[contract.JOINT_STATES])
    times = {topic: [_sample_time_ns(topic, entry, clock) for entry in entries] for topic, entries in logged.items()}
    origin = min(min(values) for values in times.values())
    seconds = {topic: (np.array(values, dtype=np.int64) - origin) * _S_PER_NS for topic, values in times.items()}

    def messages(topic: str) -> list[tuple[float, object]]:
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
        refused=refused,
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


def _joint_field(messages: Sequence[tuple[float, object]], field_name: str) -> dict[str, Signal]:
    """One JointState field per joint; a message whose field is empty (unused) adds nothing."""
    samples: dict[str, list[tuple[float, float]]] = {}
    for time, message in messages:
        values = getattr(message, field_name)
        if len(values) != len(message.name):
            continue
        for name, value in zip(message.name, values):
            samples.setdefault(name, []).append((time, float(value)))
    return {name: Signal(*(np.array(column) for column in zip(*rows))) for name, rows in samples.items()}


def _targets(messages: Sequence[tuple[float, object]], refused: dict[str, int]) -> dict[str, TargetSignal]:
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


def _parameter_estimates(messages: Sequence[tuple[float, object]], refused: dict[str, int]) -> dict[str, Signal]:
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


def _controller_modes(messages: Sequence[tuple[float, object]], refused: dict[str, int]) -> dict[str, Signal]:
    valid = [(time, message.data) for time, message in messages if len(message.data) == len(contract.JOINTS)]
    if len(valid) != len(messages):
        refused[contract.CONTROLLER_MODE] = len(messages) - len(valid)
    if not valid:
        return {}
    times = np.array([time for time, _ in valid])
    modes = np.array([np.asarray(data, dtype=int) for _, data in valid])
    return {joint: Signal(times, modes[:, index]) for index, joint in enumerate(contract.JOINTS)}


# --- the switching line (SI) -------------------------------------------------------------------

def sliding_line(model: AxisModel, max_torque: float, position_errors: np.ndarray) -> tuple[float, np.ndarray]:
    """alpha [rad/s^2] of (39) and the velocities [rad/s] on s = alpha e + |v| v = 0 at the errors [rad].

    (39) changes with the position by c_hat |phi| (its spring term); the line is drawn for
    phi = phi_ref = 0, where that term vanishes, so it shows what J_hat and tau_u_hat make of it.
    """
    alpha = switching_gain(
        model,
        max_torque,
        position=0.0,
        target=0.0,
        safety_factor=_CONTROLLER.switching_safety_factor,
        min_fraction=_CONTROLLER.min_switching_gain_fraction,
    ).value
    return alpha, -np.sign(position_errors) * np.sqrt(alpha * np.abs(position_errors))


# --- the figures (degrees from here on) --------------------------------------------------------

_REFERENCE = {"color": "black", "linewidth": 1.0, "label": "target"}
_MEASURED = {"color": "tab:blue", "linewidth": 1.2}
_ESTIMATED = {"color": "tab:green", "linewidth": 0.9, "linestyle": "--", "label": "state estimate"}


def positions_figure(series: BagSeries, joint: str) -> Figure:
    """Fig. 3: measured position and the gaze target (held) over time, and the state estimate."""
    figure, axes = _time_figure(series, joint, "positions and targets", "position [deg]")
    _draw_target(axes, series, joint)
    _plot_degrees(axes, series.measured_position[joint], label="measured", **_MEASURED)
    if joint in series.estimated_position:
        _plot_degrees(axes, series.estimated_position[joint], **_ESTIMATED)
    axes.legend(loc="best", fontsize="small")
    return figure


def currents_figure(series: BagSeries, joint: str) -> Figure:
    """Fig. 4: the current the controller commanded and the current the motor received."""
    figure, axes = _time_figure(series, joint, "motor current", "current [A]")
    if joint in series.commanded_current:
        commanded = series.commanded_current[joint]
        # A command stamped t_k is computed from sample k and holds from then on ...
        axes.step(commanded.time, commanded.value, where="post", color="black", linestyle="--",
                  linewidth=0.9, label="commanded")
    applied = series.applied_current[joint]
    # ... the applied current reported at t_k acted over the interval ending at t_k.
    axes.step(applied.time, applied.value, where="pre", label="applied", **_MEASURED)
    axes.legend(loc="best", fontsize="small")
    return figure


def phase_plane_figure(
    series: BagSeries, joint: str, *, torque_constant: float = 0.51, max_current: float = 10.0
) -> Figure:
    """Fig. 5: estimated velocity over position error, and the switching line of (38)/(39).

    The line uses the bag's last parameter estimates and K = k_m I_max (`torque_constant` [N m/A]
    and `max_current` [A], which the bag does not hold).
    """
    errors, velocities = _phase_trajectory(series, joint)
    model = series.final_model(joint)
    grid = np.linspace(np.nanmin(np.append(errors, 0.0)), np.nanmax(np.append(errors, 0.0)), 401)
    alpha, line = sliding_line(model, torque_constant * max_current, grid)

    figure = Figure(figsize=(6.4, 4.8), layout="constrained")
    axes = figure.subplots()
    line_label = (rf"$s = 0$: $\alpha$ = {math.degrees(alpha):.0f} deg/s$^2$ "
                  rf"($\hat{{J}}$ = {model.inertia:.4f} kg m$^2$)")
    axes.plot(np.degrees(grid), np.degrees(line), color="black", linewidth=1.0, label=line_label)
    axes.plot(np.degrees(errors), np.degrees(velocities), label="phase trajectory", **_MEASURED)
    axes.axhline(0.0, color="grey", linewidth=0.5)
    axes.axvline(0.0, color="grey", linewidth=0.5)
    axes.set(xlabel=r"position error $\hat\varphi - \varphi_{ref}$ [deg]",
             ylabel=r"velocity $\dot{\hat\varphi}$ [deg/s]",
             title=f"{joint}: sliding surface and phase trajectory ({series.path.name})")
    axes.grid(True, linewidth=0.3)
    axes.legend(loc="best", fontsize="small")
    return figure


def _phase_trajectory(series: BagSeries, joint: str) -> tuple[np.ndarray, np.ndarray]:
    """Estimated position error [rad] and velocity [rad/s] from the first target on.

    A target jump beyond eps_u of V-C starts a saccade, i.e. a new trajectory: the arrays break
    there (NaN), so no line joins one saccade's end to the next one's start. Smaller changes
    (a pursuit ramp) go on.
    """
    position = series.estimated_position[joint]
    reference = series.targets[joint].at(position.time)
    known = np.isfinite(reference)
    errors = position.value[known] - reference[known]
    velocities = series.estimated_velocity[joint].value[known]
    jumps = np.flatnonzero(np.abs(np.diff(reference[known])) > _CONTROLLER.saccade_threshold) + 1
    return np.insert(errors, jumps, np.nan), np.insert(velocities, jumps, np.nan)


def control_law_figure(series: BagSeries, joint: str) -> Figure:
    """Fig. 6: position and target over time, and (second axis) the active control law."""
    figure, axes = _time_figure(series, joint, "active control law", "position [deg]")
    _draw_target(axes, series, joint)
    _plot_degrees(axes, series.measured_position[joint], label="measured", **_MEASURED)
    mode = series.controller_mode[joint]
    law_axes = axes.twinx()
    law_axes.step(mode.time, mode.value, where="post", color="tab:red", linewidth=1.0, label="active law")
    law_axes.set_yticks([contract.MODE_STATE_SPACE, contract.MODE_SLIDING], ["state space", "sliding mode"])
    law_axes.set_ylim(-0.25, 1.25)
    law_axes.tick_params(axis="y", colors="tab:red")
    handles = axes.get_legend_handles_labels()
    law_handles = law_axes.get_legend_handles_labels()
    axes.legend(handles[0] + law_handles[0], handles[1] + law_handles[1], loc="best", fontsize="small")
    return figure


def _time_figure(series: BagSeries, joint: str, title: str, ylabel: str) -> tuple[Figure, Axes]:
    figure = Figure(figsize=(6.4, 3.6), layout="constrained")
    axes = figure.subplots()
    axes.set(xlabel="time [s]", ylabel=ylabel, title=f"{joint}: {title} ({series.path.name})", xlim=series.span)
    axes.grid(True, linewidth=0.3)
    return figure, axes


def _plot_degrees(axes: Axes, signal: Signal, **style: object) -> None:
    axes.plot(signal.time, np.degrees(signal.value), **style)


def _draw_target(axes: Axes, series: BagSeries, joint: str) -> None:
    if joint in series.targets:
        path = series.targets[joint].path(series.span[1])
        axes.plot(path.time, np.degrees(path.value), **_REFERENCE)


# --- all figures of a bag ----------------------------------------------------------------------

# Where each series of BagSeries comes from, for the reasons a figure is skipped.
_SOURCES = {
    "measured_position": f"{contract.JOINT_STATES} position",
    "applied_current": f"{contract.JOINT_STATES} effort",
    "commanded_current": f"{contract.CURRENT_COMMAND} effort",
    "estimated_position": f"{contract.STATE_ESTIMATE} position",
    "estimated_velocity": f"{contract.STATE_ESTIMATE} velocity",
    "targets": contract.GAZE_TARGET,
    "parameter_estimates": contract.PARAMETER_ESTIMATES,
    "controller_mode": contract.CONTROLLER_MODE,
}


@dataclass(frozen=True)
class _FigureSpec:
    name: str  # file stem; the joint is appended
    needs: tuple[str, ...]  # BagSeries fields that must hold the joint
    draw: Callable[[BagSeries, str], Figure]


@dataclass(frozen=True)
class FigureReport:
    written: list[Path]
    skipped: list[str]  # why a figure was not drawn


def write_figures(
    series: BagSeries,
    out_dir: Path | str,
    joints: Sequence[str] = contract.JOINTS,
    *,
    torque_constant: float = 0.51,
    max_current: float = 10.0,
) -> FigureReport:
    """One PNG per figure and joint in `out_dir`, for each figure whose topics the bag holds."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    phase_plane = partial(phase_plane_figure, torque_constant=torque_constant, max_current=max_current)
    specs = (
        _FigureSpec("fig3_positions", ("measured_position",), positions_figure),
        _FigureSpec("fig4_currents", ("applied_current",), currents_figure),
        _FigureSpec("fig5_phase_plane", ("estimated_position", "estimated_velocity", "targets",
                                         "parameter_estimates"), phase_plane),
        _FigureSpec("fig6_control_law", ("measured_position", "controller_mode"), control_law_figure),
    )
    written: list[Path] = []
    skipped: list[str] = []
    for joint in joints:
        for spec in specs:
            missing = [_SOURCES[name] for name in spec.needs if not series.has(name, joint)]
            if missing:
                skipped.append(f"{spec.name}_{joint}: the bag has no {joint} data on {', '.join(missing)}")
                continue
            path = out_dir / f"{spec.name}_{joint}.png"
            spec.draw(series, joint).savefig(path, dpi=150)
            written.append(path)
    return FigureReport(written, skipped)
