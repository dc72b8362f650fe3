"""Parameters of the simulated driver `gaze_sim`: the one schema (names, units, ranges, text)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from gaze_control.core.model import DELAY_SAMPLES, SAMPLE_TIME
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.limits import DRIVE_LIMITS, ENCODER, check_position_limits
from gaze_msgs_py.parameters import ParameterSpec, Value, load_node_values, per_joint
from gaze_msgs_py.ranges import out_of_range
from gaze_sim.axis import AxisConfig
from gaze_sim.plant import PLANT_RANGES, PlantParameters

NODE_NAME = "gaze_sim"


def _plant(name: str, default: float, description: str) -> ParameterSpec:
    return ParameterSpec.ranged(name, default, description, PLANT_RANGES[name])


GLOBAL = [
    ParameterSpec.ranged("sample_time", 0.001, "sample time T of the driver", SAMPLE_TIME, read_only=True),
    ParameterSpec("lockstep", False, "advance a tick only when its command arrived (deterministic)", read_only=True),
    ParameterSpec.ranged("actuation_delay", 1, "samples between a command's sample and the interval it acts on",
                         DELAY_SAMPLES, read_only=True),
    ParameterSpec("command_timeout", 0.003, "a joint whose command is this much older than the one due gets 0 A",
                  "s", 0.0, 10.0),
    ParameterSpec("overrun_fault_ratio", 0.2, "real time: share of timed-out ticks (of the last 50) that "
                  "latches 0 A", "", 0.0, 1.0),
    ParameterSpec("overrun_recovery", 0.2, "real time: commands on time this long release the overrun fault",
                  "s", 0.0, 60.0),
    ParameterSpec("diagnostics_period", 0.5, "sim time between diagnostics", "s", 0.001, 60.0),
    ParameterSpec("clock_period", 0.01, "sim time between /clock messages (the loop itself runs on stamps)",
                  "s", 1e-4, 1.0),
    ParameterSpec("stall_warning", 2.0, "lockstep: wall time without the awaited command before a warning",
                  "s", 0.01, 3600.0),
    ParameterSpec("stall_resync", 5.0, "lockstep: wall time without the awaited command (once the loop ran) "
                  "after which the tick goes on without it (a lost message must not stop the loop for good)",
                  "s", 0.01, 3600.0),
    ParameterSpec("substeps", 4, "RK4 sub-steps per sample", "", 1, 100, read_only=True),
    ParameterSpec("seed", 0, "seed of the position noise", "", 0, 2**31 - 1, read_only=True),
    ParameterSpec("end_time", 0.0, "stop ticking at this sim time (0: never), so a scripted run ends at the "
                  "same tick every time", "s", 0.0, 1e6, read_only=True),
    ParameterSpec("driver_check_time", 2.0, "a driver that finds another one on its joint_states within this "
                  "wall time of its start refuses to run (later: an ERROR diagnostic)", "s", 0.0, 60.0,
                  read_only=True),
    ParameterSpec("wait_for_subscribers", 0, "hold tick 0 until this many joint_states readers matched "
                  "(a scripted run must not start before its recorder listens)", "", 0, 100, read_only=True),
    ParameterSpec("wait_for_recorders", 0, "lockstep: hold tick 0 until this many recorders matched on "
                  "/head/recorded (every recorder heard of holds the loop back until it has written the samples)",
                  "", 0, 100, read_only=True),
]

AXIS = [
    _plant("inertia", 0.026, "J, inertia about the axis (load side)"),
    _plant("viscous_friction", 0.05, "d, viscous friction coefficient"),
    _plant("spring", 0.2, "c, torsion-spring constant of the cables"),
    _plant("coulomb_friction", 0.15, "tau_c, Coulomb friction torque"),
    _plant("unbalance_torque", 0.1, "tau_u, unbalance torque amplitude (times cos(phi))"),
    _plant("external_torque", 0.0, "tau_ext, an unmodelled external torque (test input)"),
    _plant("torque_constant", 0.51, "k_m, motor torque constant (load side)"),
    *ENCODER,
    *DRIVE_LIMITS,
    ParameterSpec("initial_position", 0.0, "position at start-up", "rad", -6.3, 6.3, read_only=True),
]

SCHEMA = GLOBAL + per_joint(JOINTS, AXIS)

PLANT_FIELDS = tuple(PLANT_RANGES)  # the parameters of PlantParameters


def cross_check(values: Mapping[str, Value]) -> None:
    """The rules that span parameters: each joint's limits and initial position (ParameterValueError)."""
    check_position_limits(values, JOINTS)
    for joint in JOINTS:
        lower, upper = float(values[f"{joint}.lower_limit"]), float(values[f"{joint}.upper_limit"])
        initial = float(values[f"{joint}.initial_position"])
        if not lower <= initial <= upper:
            raise out_of_range(f"{joint}.initial_position", initial, f"[{lower}, {upper}] rad (the limits)")


def axis_config(values: Mapping[str, Value], joint: str) -> AxisConfig:
    """The joint's simulated axis: plant, saturation, encoder and limits."""
    plant = PlantParameters(**{name: float(values[f"{joint}.{name}"]) for name in PLANT_FIELDS})
    return AxisConfig(
        plant=plant,
        max_current=float(values[f"{joint}.max_current"]),
        encoder_counts=int(values[f"{joint}.encoder_counts"]),
        position_noise=float(values[f"{joint}.position_noise"]),
        lower_limit=float(values[f"{joint}.lower_limit"]),
        upper_limit=float(values[f"{joint}.upper_limit"]),
    )


def load_values(*param_files: Path | str) -> dict[str, Value]:
    """The simulator's parameters from ROS 2 YAML parameter files (later files override earlier).

    ROS-free, for tests and reports that need the true plant (e.g. its minimum saccade time).
    """
    checked = load_node_values(SCHEMA, NODE_NAME, *param_files)
    cross_check(checked)
    return checked


def load_axis_configs(*param_files: Path | str) -> dict[str, AxisConfig]:
    """Each joint's simulated axis from ROS 2 YAML parameter files (later files override earlier)."""
    values = load_values(*param_files)
    return {joint: axis_config(values, joint) for joint in JOINTS}
