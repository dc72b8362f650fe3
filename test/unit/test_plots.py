"""Figures from bags: the data layer, the switching line, the PNGs and the CLI's errors.

The bags are written here with rosbags' Writer from a simulated run: both axes of the 3c head
(gaze_sim's SimulatedAxis) under a bang-bang law on the switching line with a PD law near the
target, recorded the way `ros2 bag record` would: log times on a wall clock while the lockstep
simulation runs at twice real time.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from gaze_control.core.model import AxisModel
from gaze_control.io.bags import UnexpectedType, UnreadableBag
from gaze_control.io.series import TargetSignal, read_bag
from gaze_control.tools.plot_cli import main
from gaze_control.tools.plots import phase_plane_figure, positions_figure, sliding_line
from gaze_msgs_py import contract
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.plant import PlantParameters

TYPES = get_typestore(Stores.ROS2_JAZZY)
JointState = TYPES.types["sensor_msgs/msg/JointState"]
Header = TYPES.types["std_msgs/msg/Header"]
Time = TYPES.types["builtin_interfaces/msg/Time"]
Float64MultiArray = TYPES.types["std_msgs/msg/Float64MultiArray"]
Int8MultiArray = TYPES.types["std_msgs/msg/Int8MultiArray"]
MultiArrayLayout = TYPES.types["std_msgs/msg/MultiArrayLayout"]
MultiArrayDimension = TYPES.types["std_msgs/msg/MultiArrayDimension"]

SAMPLE_NS = 1_000_000  # T = 1 ms of sim time
WALL_PER_SAMPLE_NS = 500_000  # lockstep at twice real time
WALL_START_NS = 1_760_000_000_000_000_000  # the recorder's clock: wall time
SAMPLES = 400
TORQUE_CONSTANT, MAX_CURRENT = 0.51, 10.0
PLANTS = {
    "pan": PlantParameters(0.026, 0.05, 0.20, 0.15, 0.10, TORQUE_CONSTANT),
    "tilt": PlantParameters(0.015, 0.04, 0.05, 0.15, 0.12, TORQUE_CONSTANT),
}
START = {"pan": math.radians(-10.0), "tilt": 0.0}
INITIAL_GUESS = (0.035, 0.06, 0.2, 0.18, 0.15)
PAN_HAND_TARGET_SAMPLE = 20  # +10 deg by hand (stamp 0), logged between joint_states 20 and 21
PAN_SCRIPTED_TARGET_SAMPLE = 200  # back to -10 deg, stamped t_200
REFUSED_TARGET_SAMPLE = 120
TILT_TARGETS = ((50, math.radians(-5.0), 0.0), (250, math.radians(-5.0), 0.2))  # sample, position, rate
SACCADE_THRESHOLD, PURSUIT_THRESHOLD = math.radians(1.0), math.radians(0.05)
ESTIMATES_EVERY = 10  # samples


@dataclass
class Recording:
    """What a run put on the wire, as (topic, log time, message), plus the truths to check against."""

    records: list[tuple[str, int, object]] = field(default_factory=list)
    measured: dict[str, list[float]] = field(default_factory=lambda: {j: [] for j in contract.JOINTS})
    modes: dict[str, list[int]] = field(default_factory=lambda: {j: [] for j in contract.JOINTS})
    final_estimates: dict[str, tuple[float, ...]] = field(default_factory=dict)

    def add(self, topic: str, sample: int, latency_ns: int, message: object) -> None:
        self.records.append((topic, WALL_START_NS + sample * WALL_PER_SAMPLE_NS + latency_ns, message))


def stamp(sample: int) -> Header:
    ns = sample * SAMPLE_NS
    return Header(stamp=Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000), frame_id="")


def joint_state(header: Header, names: Iterable[str], **fields: list[float]) -> object:
    arrays = {key: np.array(fields.get(key, []), dtype=np.float64) for key in ("position", "velocity", "effort")}
    return JointState(header=header, name=list(names), **arrays)


def estimates_message(values: dict[str, tuple[float, ...]]) -> object:
    width = len(contract.PARAMETERS)
    dims = [MultiArrayDimension(label="joint", size=len(contract.JOINTS), stride=width * len(contract.JOINTS)),
            MultiArrayDimension(label="parameter", size=width, stride=width)]
    data = np.array([v for joint in contract.JOINTS for v in values[joint]], dtype=np.float64)
    return Float64MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0), data=data)


def mode_message(modes: dict[str, int]) -> object:
    dims = [MultiArrayDimension(label="joint", size=len(contract.JOINTS), stride=len(contract.JOINTS))]
    data = np.array([modes[joint] for joint in contract.JOINTS], dtype=np.int8)
    return Int8MultiArray(layout=MultiArrayLayout(dim=dims, data_offset=0), data=data)


def converging_estimates(plant: PlantParameters, sample: int) -> tuple[float, ...]:
    true = (plant.inertia, plant.viscous_friction, plant.spring, plant.coulomb_friction, plant.unbalance_torque)
    weight = math.exp(-sample / 60.0)
    return tuple(t + (g - t) * weight for t, g in zip(true, INITIAL_GUESS))


def control(plant: PlantParameters, error: float, velocity: float, rate: float, saccade: bool) -> float:
    if saccade:  # (22) on the switching line, alpha of a double integrator with some reserve
        alpha = 0.85 * 2.0 * TORQUE_CONSTANT * MAX_CURRENT / plant.inertia
        return -math.copysign(MAX_CURRENT, alpha * error + abs(velocity) * velocity)
    return -(300.0 * error + 6.0 * (velocity - rate)) / TORQUE_CONSTANT


def target_at(joint: str, sample: int, targets: dict[str, tuple[int, float, float]]) -> float:
    since, position, rate = targets[joint]
    return position + rate * (sample - since) * SAMPLE_NS * 1e-9


def simulate() -> Recording:
    axes = {j: SimulatedAxis(AxisConfig(PLANTS[j], MAX_CURRENT, 2**17, 0.0, -1.5, 1.5), sample_time=1e-3,
                             position=START[j]) for j in contract.JOINTS}
    held = {j: (0, START[j], 0.0) for j in contract.JOINTS}
    saccade = {j: False for j in contract.JOINTS}
    applied = {j: 0.0 for j in contract.JOINTS}
    run = Recording()
    for k in range(SAMPLES):
        measured = {j: axes[j].measure() for j in contract.JOINTS}
        run.add(contract.JOINT_STATES, k, 0, joint_state(stamp(k), contract.JOINTS, position=list(measured.values()),
                                                         effort=list(applied.values())))
        _targets_of_sample(run, k, held)
        run.add(contract.STATE_ESTIMATE, k, 20_000, joint_state(
            stamp(k), contract.JOINTS, position=list(measured.values()),
            velocity=[axes[j].velocity for j in contract.JOINTS], effort=[0.0, 0.0]))
        if k % ESTIMATES_EVERY == 0:
            run.final_estimates = {j: converging_estimates(PLANTS[j], k) for j in contract.JOINTS}
            run.add(contract.PARAMETER_ESTIMATES, k, 30_000, estimates_message(run.final_estimates))
        commands = {}
        for j in contract.JOINTS:
            error = measured[j] - target_at(j, k, held)
            saccade[j] = abs(error) > SACCADE_THRESHOLD or (saccade[j] and abs(error) >= PURSUIT_THRESHOLD)
            commands[j] = control(PLANTS[j], error, axes[j].velocity, held[j][2], saccade[j])
            run.measured[j].append(measured[j])
            run.modes[j].append(int(saccade[j]))
        run.add(contract.CURRENT_COMMAND, k, 40_000, joint_state(stamp(k), commands, effort=list(commands.values())))
        run.add(contract.CONTROLLER_MODE, k, 45_000, mode_message({j: int(saccade[j]) for j in contract.JOINTS}))
        applied = {j: axes[j].advance(commands[j]) for j in contract.JOINTS}
    return run


def _targets_of_sample(run: Recording, k: int, held: dict[str, tuple[int, float, float]]) -> None:
    if k == PAN_HAND_TARGET_SAMPLE:  # `ros2 topic pub`: stamp 0, acts when it arrives
        run.add(contract.GAZE_TARGET, k, 100_000, joint_state(Header(stamp=Time(sec=0, nanosec=0), frame_id=""),
                                                             ["pan"], position=[math.radians(10.0)]))
        held["pan"] = (k + 1, math.radians(10.0), 0.0)
    if k == REFUSED_TARGET_SAMPLE:  # a typo: the controller refuses the whole message, and so does the plot
        run.add(contract.GAZE_TARGET, k, 100_000, joint_state(stamp(0), ["pan", "roll"], position=[0.0, 0.0]))
    if k == PAN_SCRIPTED_TARGET_SAMPLE - 30:  # handed over ahead of time, stamped with the sample it acts from
        run.add(contract.GAZE_TARGET, k, 100_000, joint_state(stamp(PAN_SCRIPTED_TARGET_SAMPLE), ["pan"],
                                                             position=[math.radians(-10.0)], velocity=[0.0]))
    if k == PAN_SCRIPTED_TARGET_SAMPLE:
        held["pan"] = (k, math.radians(-10.0), 0.0)
    for sample, position, rate in TILT_TARGETS:
        if k == sample:
            run.add(contract.GAZE_TARGET, k, 100_000, joint_state(stamp(k), ["tilt"], position=[position],
                                                                 velocity=[rate]))
            held["tilt"] = (k, position, rate)


def write_bag(path: Path, run: Recording, *, storage: StoragePlugin = StoragePlugin.MCAP, version: int = 9,
              topics: Iterable[str] = contract.TOPIC_TYPES) -> Path:
    kept = [record for record in run.records if record[0] in set(topics)]
    with Writer(path, version=version, storage_plugin=storage) as writer:
        connections = {}
        for topic, log_ns, message in kept:
            if topic not in connections:
                connections[topic] = writer.add_connection(contract.topic(topic), message.__msgtype__, typestore=TYPES)
            writer.write(connections[topic], log_ns, TYPES.serialize_cdr(message, message.__msgtype__))
    return path


@pytest.fixture(scope="module")
def run() -> Recording:
    return simulate()


@pytest.fixture(scope="module")
def mcap_bag(run: Recording, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_bag(tmp_path_factory.mktemp("bags") / "saccades", run)


# --- the data layer ------------------------------------------------------------------------------

def test_samples_are_on_the_stamps_clock_from_the_first_message(run: Recording, mcap_bag: Path) -> None:
    series = read_bag(mcap_bag)
    expected_time = np.arange(SAMPLES) * SAMPLE_NS * 1e-9
    for joint in contract.JOINTS:
        position = series.measured_position[joint]
        np.testing.assert_allclose(position.time, expected_time, atol=1e-12)
        np.testing.assert_array_equal(position.value, run.measured[joint])
        np.testing.assert_array_equal(series.controller_mode[joint].value, run.modes[joint])
    assert series.joints == contract.JOINTS
    assert series.span == pytest.approx((0.0, (SAMPLES - 1) * 1e-3))
    # one sample of delay: the command of sample k acts over (t_k+1, t_k+2], reported at t_k+2
    for joint in contract.JOINTS:
        commanded = series.commanded_current[joint].value
        np.testing.assert_allclose(series.applied_current[joint].value[2:],
                                   np.clip(commanded[:-2], -MAX_CURRENT, MAX_CURRENT))
    assert series.commanded_current["pan"].value[PAN_HAND_TARGET_SAMPLE] == MAX_CURRENT  # the saccade's start


def test_unstamped_messages_get_the_sim_time_of_their_log_time(mcap_bag: Path) -> None:
    """The wall clock runs at half the sim rate here: a single offset would be off by 0.2 s."""
    series = read_bag(mcap_bag)
    estimates = series.parameter_estimates["pan"]
    samples = np.arange(0, SAMPLES, ESTIMATES_EVERY)
    # logged 30 us of wall time after joint_states k: 60 us of sim time after t_k
    np.testing.assert_allclose(estimates.time, samples * 1e-3 + 60e-6, atol=1e-9)
    mode_times = series.controller_mode["tilt"].time
    np.testing.assert_allclose(mode_times[:-1], np.arange(SAMPLES - 1) * 1e-3 + 90e-6, atol=1e-9)
    # after the last joint_states the last offset holds: wall time counts 1:1
    assert mode_times[-1] == pytest.approx((SAMPLES - 1) * 1e-3 + 45e-6, abs=1e-9)


def test_targets_hold_from_their_stamp_or_from_when_a_hand_target_arrived(mcap_bag: Path) -> None:
    series = read_bag(mcap_bag)
    pan = series.targets["pan"]
    # by hand: logged 100 us (wall) after joint_states 20, i.e. 0.2 ms of sim time after t_20
    np.testing.assert_allclose(pan.time, [0.0202, 0.200], atol=1e-9)
    np.testing.assert_allclose(np.degrees(pan.position), [10.0, -10.0])
    tilt = series.targets["tilt"]
    np.testing.assert_allclose(tilt.time, [0.050, 0.250], atol=1e-12)
    np.testing.assert_allclose(tilt.rate, [0.0, 0.2])
    assert series.refused == {contract.topic(contract.GAZE_TARGET): 1}


def test_the_target_signal_holds_steps_and_ramps() -> None:
    target = TargetSignal(time=np.array([1.0, 2.0, 3.0]), position=np.array([0.1, -0.1, 0.0]),
                          rate=np.array([0.0, 0.0, 0.5]))
    np.testing.assert_allclose(target.at(np.array([0.5, 1.0, 1.99, 2.0, 3.5])), [np.nan, 0.1, 0.1, -0.1, 0.25])
    path = target.path(end=4.0)
    np.testing.assert_allclose(path.time, [1.0, 2.0, 2.0, 3.0, 3.0, 4.0])
    np.testing.assert_allclose(path.value, [0.1, 0.1, -0.1, -0.1, 0.0, 0.5])


def test_parameter_estimates_come_per_joint_in_the_contracts_order(run: Recording, mcap_bag: Path) -> None:
    series = read_bag(mcap_bag)
    for joint in contract.JOINTS:
        assert series.final_model(joint) == AxisModel.from_sequence(run.final_estimates[joint])
        np.testing.assert_allclose(series.parameter_estimates[joint].value[0], INITIAL_GUESS)


def test_a_sqlite3_bag_of_version_8_reads_the_same(run: Recording, mcap_bag: Path, tmp_path: Path) -> None:
    sqlite_bag = write_bag(tmp_path / "sqlite", run, storage=StoragePlugin.SQLITE3, version=8)
    from_sqlite, from_mcap = read_bag(sqlite_bag), read_bag(mcap_bag)
    for joint in contract.JOINTS:
        np.testing.assert_array_equal(from_sqlite.estimated_velocity[joint].value,
                                      from_mcap.estimated_velocity[joint].value)
        np.testing.assert_array_equal(from_sqlite.targets[joint].time, from_mcap.targets[joint].time)


# --- the figures ---------------------------------------------------------------------------------

def test_figures_show_degrees_and_the_held_target(mcap_bag: Path) -> None:
    series = read_bag(mcap_bag)
    lines = {line.get_label(): line for line in positions_figure(series, "pan").axes[0].get_lines()}
    np.testing.assert_allclose(lines["measured"].get_ydata(), np.degrees(series.measured_position["pan"].value))
    np.testing.assert_allclose(lines["target"].get_ydata(), [10.0, 10.0, -10.0, -10.0])
    np.testing.assert_allclose(lines["target"].get_xdata(), [0.0202, 0.2, 0.2, series.span[1]])


@pytest.mark.parametrize(("torque_constant", "max_current"), [(0.51, 10.0), (0.4, 6.0)])
def test_the_switching_line_is_eq_39_with_the_last_inertia_estimate(
    run: Recording, mcap_bag: Path, torque_constant: float, max_current: float
) -> None:
    series = read_bag(mcap_bag)
    figure = phase_plane_figure(series, "pan", torque_constant=torque_constant, max_current=max_current)
    line = next(line for line in figure.axes[0].get_lines() if line.get_label().startswith("$s = 0$"))
    inertia, *_, unbalance = run.final_estimates["pan"]
    alpha = 0.85 * 2.0 / inertia * (torque_constant * max_current - abs(unbalance))  # eta of the controller
    errors = np.radians(line.get_xdata())
    np.testing.assert_allclose(np.radians(line.get_ydata()), -np.sign(errors) * np.sqrt(alpha * np.abs(errors)))
    assert f"$\\alpha$ = {math.degrees(alpha):.0f} deg/s$^2$" in line.get_label()
    assert errors.min() == pytest.approx(math.radians(-20.0), abs=1e-3)  # the saccade's start


def test_alpha_falls_with_the_inertia() -> None:
    light, heavy = (sliding_line(AxisModel(j, 0.05, 0.2, 0.15, 0.1), 5.1, np.array([-0.1]))[0] for j in (0.026, 0.045))
    assert light / heavy == pytest.approx(0.045 / 0.026)


def test_gaze_plot_writes_every_figure_of_a_full_bag(mcap_bag: Path, tmp_path: Path,
                                                      capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(mcap_bag), "--out", str(tmp_path / "figures")]) == 0
    out, err = capsys.readouterr()
    assert "left out 1 message(s) on /head/gaze_target that break the contract" in err
    printed = out.split()
    expected = {f"{name}_{joint}.png" for joint in contract.JOINTS
                for name in ("fig3_positions", "fig4_currents", "fig5_phase_plane", "fig6_control_law")}
    assert {Path(p).name for p in printed} == expected
    for path in map(Path, printed):
        assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 20_000


def test_figures_whose_topics_are_missing_are_skipped_and_said_so(
    run: Recording, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = write_bag(tmp_path / "open_loop", run, topics=[contract.JOINT_STATES, contract.CURRENT_COMMAND])
    assert main([str(bag), "--out", str(tmp_path / "figures"), "--joints", "tilt"]) == 0
    out, err = capsys.readouterr()
    assert sorted(Path(p).name for p in out.split()) == ["fig3_positions_tilt.png", "fig4_currents_tilt.png"]
    assert "skipped fig5_phase_plane_tilt: the bag has no tilt data on /head/state_estimate" in err
    assert "skipped fig6_control_law_tilt: the bag has no tilt data on /head/controller_mode" in err


# --- bad input -----------------------------------------------------------------------------------

def truncated(bag: Path, suffix: str) -> Path:
    (data,) = bag.glob(f"*{suffix}")
    data.write_bytes(data.read_bytes()[: data.stat().st_size // 2])
    return bag


@pytest.mark.parametrize("storage", [StoragePlugin.MCAP, StoragePlugin.SQLITE3])
def test_a_truncated_bag_is_a_clear_error(run: Recording, tmp_path: Path, storage: StoragePlugin,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "cut", run, storage=storage)
    truncated(bag, ".mcap" if storage is StoragePlugin.MCAP else ".db3")
    with pytest.raises(UnreadableBag, match="cut: not a readable rosbag2 bag"):
        read_bag(bag)
    assert main([str(bag), "--out", str(tmp_path / "figures")]) == 2
    assert f"{bag}: not a readable rosbag2 bag" in capsys.readouterr().err


def test_a_bag_without_joint_states_names_what_is_missing(run: Recording, tmp_path: Path,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / "no_states", run, topics=[contract.CURRENT_COMMAND, contract.GAZE_TARGET])
    assert main([str(bag), "--out", str(tmp_path / "figures")]) == 2
    err = capsys.readouterr().err
    assert f"{bag}: has no messages on /head/joint_states" in err and "/head/gaze_target" in err


def test_a_contract_topic_of_another_type_is_a_clear_error(run: Recording, tmp_path: Path) -> None:
    String = TYPES.types["std_msgs/msg/String"]
    states = next(message for topic, _, message in run.records if topic == contract.JOINT_STATES)
    with Writer(tmp_path / "wrong", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msgtype, message in [(contract.JOINT_STATES, "sensor_msgs/msg/JointState", states),
                                        (contract.CONTROLLER_MODE, "std_msgs/msg/String", String(data="sliding"))]:
            connection = writer.add_connection(contract.topic(topic), msgtype, typestore=TYPES)
            writer.write(connection, WALL_START_NS, TYPES.serialize_cdr(message, msgtype))
    with pytest.raises(UnexpectedType, match="/head/controller_mode has type std_msgs/msg/String, expected "
                                             "std_msgs/msg/Int8MultiArray"):
        read_bag(tmp_path / "wrong")


def test_unknown_joints_are_refused(mcap_bag: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main([str(mcap_bag), "--out", str(tmp_path), "--joints", "pan,roll"]) == 2
    assert "['roll']" in capsys.readouterr().err


def test_the_console_script_ends_with_exit_code_2_and_no_traceback(tmp_path: Path) -> None:
    script = Path(sys.executable).with_name("gaze-plot")
    missing = tmp_path / "no_such_bag"
    result = subprocess.run([str(script), str(missing), "--out", str(tmp_path / "figures")], capture_output=True,
                            text=True, timeout=60, env={**os.environ, "MPLBACKEND": "Agg"}, check=False)
    assert result.returncode == 2
    assert f"{missing}: no such bag" in result.stderr and "Traceback" not in result.stderr
