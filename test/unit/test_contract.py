"""The wire contract: conversions round-trip, bad input is refused with the field and range."""

from __future__ import annotations

import math
import re
from dataclasses import fields

import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.core.model import PARAMETER_NAMES, AxisModel
from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget, TargetBook
from gaze_msgs_py.errors import InvalidMessage

LIMITS = {"pan": (-1.5, 1.5), "tilt": (-0.7, 0.7)}


def target(names: list[str], position: list[float], velocity: list[float] | None = None) -> JointState:
    return JointState(name=names, position=position, velocity=velocity or [])


def test_a_target_takes_any_subset_in_any_order_and_rate_is_optional() -> None:
    targets, warnings = contract.parse_gaze_target(target(["tilt", "pan"], [0.1, -0.2], [0.5, 1.0]), LIMITS)
    assert targets == {"tilt": GazeTarget(0.1, 0.5), "pan": GazeTarget(-0.2, 1.0)} and not warnings
    targets, _ = contract.parse_gaze_target(target(["tilt"], [0.3]), LIMITS)
    assert targets == {"tilt": GazeTarget(0.3, 0.0)}


@pytest.mark.parametrize(
    "msg, expected",
    [
        (target(["roll"], [0.0]), r"unknown joint\(s\) \['roll'\]; allowed: \['pan', 'tilt'\]"),
        (target(["pan", "tilt"], [0.0]), r"position has 1 entries, expected 2 \(one per name\)"),
        (target(["pan"], [0.0], [1.0, 2.0]), r"velocity has 2 entries, expected 1 \(one per name\) or 0"),
        (target(["pan"], [math.nan]), r"position\[0\] is nan; allowed: a finite number"),
        (target(["pan"], [0.0], [math.inf]), r"velocity\[0\] is inf; allowed: a finite number"),
        (target(["tilt"], [0.9]), r"position\[0\] = 0.9000 rad is outside \[-0.7000, 0.7000\] rad for joint tilt"),
        (target(["pan", "pan"], [0.0, 0.1]), r"lists a joint twice"),
        (target([], []), r"name is empty"),
    ],
)
def test_bad_targets_are_refused_naming_the_field_and_range(msg: JointState, expected: str) -> None:
    with pytest.raises(InvalidMessage, match=expected):
        contract.parse_gaze_target(msg, LIMITS)


def test_target_book_keeps_the_last_valid_target_when_a_message_is_refused() -> None:
    book = TargetBook(LIMITS, {"pan": GazeTarget(0.0), "tilt": GazeTarget(0.0)})
    book.update(target(["pan"], [0.5]))
    with pytest.raises(InvalidMessage):
        book.update(target(["pan", "tilt"], [0.2, math.nan]))
    assert book.at(1_000_000) == {"pan": GazeTarget(0.5), "tilt": GazeTarget(0.0)}


def test_a_stamped_target_waits_for_its_sample_and_a_rate_makes_a_ramp_up_to_the_limit() -> None:
    book = TargetBook(LIMITS, {"pan": GazeTarget(0.0), "tilt": GazeTarget(0.0)})
    scheduled = target(["pan"], [1.0], [2.0])
    scheduled.header.stamp = contract.stamp_from_ns(100_000_000)
    book.update(scheduled)
    assert book.at(99_000_000)["pan"] == GazeTarget(0.0)
    assert book.at(100_000_000)["pan"] == GazeTarget(1.0, 2.0)
    assert book.at(150_000_000)["pan"].position == pytest.approx(1.1)
    assert book.at(500_000_000)["pan"] == GazeTarget(1.5, 0.0)  # held at the upper limit


def test_targets_waiting_for_their_stamps_are_bounded_and_one_more_is_refused_naming_the_field() -> None:
    book = TargetBook(LIMITS, {"pan": GazeTarget(0.0), "tilt": GazeTarget(0.0)})
    for k in range(contract.MAX_PENDING_TARGETS):
        ahead = target(["pan"], [0.001 * (k % 100)])
        ahead.header.stamp = contract.stamp_from_ns(10**15 - k)  # far ahead, in reverse order
        book.update(ahead)
    with pytest.raises(InvalidMessage, match=r"header.stamp: .*at most 1000"):
        book.update(target(["pan"], [0.5]))
    assert book.at(1_000_000)["pan"] == GazeTarget(0.0)  # none is due yet
    assert book.at(10**15 - 999)["pan"] == GazeTarget(0.099)  # the earliest stamp, k = 999, is due first
    book.update(target(["pan"], [0.5]))  # room again: taken


def test_a_frame_between_samples_acts_at_the_next_one_and_ramps_from_its_own_stamp() -> None:
    book = TargetBook(LIMITS, {"pan": GazeTarget(0.0), "tilt": GazeTarget(0.0)})
    frame = target(["pan"], [0.2], [1.0])
    frame.header.stamp = contract.stamp_from_ns(33_333_333)  # a 30 Hz tracker's frame, between 1 ms samples
    book.update(frame)
    assert book.at(33_000_000)["pan"] == GazeTarget(0.0) and book.age_ns("pan", 33_000_000) == 0
    assert book.at(34_000_000)["pan"].position == pytest.approx(0.2 + 1.0 * 666_667e-9, abs=1e-15)
    assert book.age_ns("pan", 34_000_000) == 666_667
    assert book.age_ns("tilt", 34_000_000) == 0  # held from the start, never stamped


def test_clamping_moves_an_out_of_range_target_onto_the_limit_with_a_warning() -> None:
    book = TargetBook(LIMITS, {}, clamp=True)
    warnings = book.update(target(["pan"], [2.0]))
    assert book.at(0)["pan"] == GazeTarget(1.5) and "clamped to 1.5000" in warnings[0]


def test_joint_states_and_commands_round_trip_with_their_stamp() -> None:
    samples = {"pan": contract.JointSample(0.25, 1.5), "tilt": contract.JointSample(-0.1, 0.0)}
    msg = contract.joint_states_message(1_234_000_000, samples)
    assert contract.stamp_to_ns(msg.header.stamp) == 1_234_000_000
    assert contract.parse_joint_states(msg) == samples
    command = contract.current_command_message(5_000_000, {"tilt": -2.0})
    assert contract.parse_current_command(command) == {"tilt": -2.0}
    with pytest.raises(InvalidMessage, match=r"effort\[0\] is nan"):
        contract.parse_current_command(contract.current_command_message(0, {"pan": math.nan}))


def test_parameter_estimates_round_trip_with_labelled_layout() -> None:
    estimates = {"pan": (0.026, 0.05, 0.2, 0.15, 0.1), "tilt": (0.015, 0.04, 0.05, 0.15, 0.12)}
    msg = contract.parameter_estimates_message(estimates)
    assert [d.label for d in msg.layout.dim] == ["joint", "parameter"]
    assert contract.parse_parameter_estimates(msg) == estimates
    with pytest.raises(InvalidMessage, match="layout.dim"):
        contract.parse_parameter_estimates(Float64MultiArray(data=[1.0] * 10))


@pytest.mark.parametrize(("index", "value", "allowed"), [(0, 1e300, r"\[1e-06, 10\] kg m\^2"),
                                                          (6, -1.0, r"\[0, 100\] N m s/rad"),
                                                          (9, -1e3, r"\[-100, 100\] N m")])
def test_parameter_estimates_outside_the_models_ranges_are_refused_naming_joint_parameter_and_range(
        index: int, value: float, allowed: str) -> None:
    estimates = {"pan": [0.026, 0.05, 0.2, 0.15, 0.1], "tilt": [0.015, 0.04, 0.05, 0.15, 0.12]}
    joint, name = ("pan", "tilt")[index // 5], contract.PARAMETERS[index % 5]
    estimates[joint][index % 5] = value  # finite: a model of 1e300 inertia was taken and drove the head at 10 A
    message = rf"data\[{index}\] \({joint} {name}\) is {re.escape(repr(value))}; allowed: {allowed}"
    with pytest.raises(InvalidMessage, match=message):
        contract.parse_parameter_estimates(contract.parameter_estimates_message(estimates))


def test_the_wire_order_of_parameters_is_the_field_order_of_the_model() -> None:
    assert contract.PARAMETERS is PARAMETER_NAMES  # one tuple, not two that happen to agree
    assert tuple(field.name for field in fields(AxisModel)) == contract.PARAMETERS
    model = AxisModel(1.0, 2.0, 3.0, 4.0, 5.0)
    assert model.as_tuple() == tuple(getattr(model, name) for name in contract.PARAMETERS)


@pytest.mark.parametrize(
    ("stamp_ns", "index"),
    [(0, 0), (7_000_000, 7), (6_999_999, 7), (7_000_001, 7), (7_499_999, 7), (7_500_000, 8), (6_500_000, 7),
     (int(1025 * 0.001 * 1e9), 1025)],  # 1024999999 ns: sample 1025 once its time went through float seconds
)
def test_a_stamp_names_the_nearest_sample(stamp_ns: int, index: int) -> None:
    assert contract.sample_index(stamp_ns, 1_000_000) == index


def test_controller_mode_is_one_int_per_joint_in_contract_order() -> None:
    msg = contract.controller_mode_message({"tilt": contract.MODE_SLIDING, "pan": contract.MODE_STATE_SPACE})
    assert list(msg.data) == [0, 1] and msg.layout.dim[0].label == "joint"


def test_a_stamp_gate_takes_each_joints_next_sample_once() -> None:
    gate = contract.StampGate(max_lead=5)
    assert gate.admit(0, ["pan", "tilt"], 0).joints == {"pan", "tilt"}
    assert gate.admit(1, ["pan"], 1).joints == {"pan"}
    assert gate.admit(1, ["tilt"], 1).joints == {"tilt"}  # same stamp, the other joint: taken
    assert gate.admit(1, ["pan", "tilt"], 1).refused == "repeated"
    assert gate.admit(0, ["pan"], 1).refused == "late"
    assert gate.admit(2, [], 2).refused == "empty"
    assert gate.admit(2, ["pan", "tilt"], 2).joints == {"pan", "tilt"}
    assert gate.refused == {"empty": 1, "repeated": 1, "late": 1, "future": 0}


def test_a_message_from_the_future_is_refused_and_the_loop_goes_on() -> None:
    gate = contract.StampGate(max_lead=5)
    assert gate.admit(10, ["pan"], 10).joints == {"pan"}
    assert gate.admit(1_000_000, ["pan"], 10).refused == "future"  # by the clock
    assert gate.admit(11, ["pan"], 11).joints == {"pan"}  # the genuine next sample
    assert gate.admit(14, ["pan"], 11).joints == {"pan"}  # a gap within the lead: samples lost
    assert gate.refused["future"] == 1


def test_without_a_clock_a_jump_needs_a_second_message_to_confirm_it() -> None:
    gate = contract.StampGate(max_lead=5)
    assert gate.admit(10, ["pan"], None).joints == {"pan"}
    assert gate.admit(500, ["pan"], None).refused == "future"  # one stray message
    assert gate.admit(11, ["pan"], None).joints == {"pan"}
    assert gate.admit(900, ["pan"], None).refused == "future"
    assert gate.admit(901, ["pan"], None).joints == {"pan"}  # a new timeline (a restarted driver)


def test_a_sample_taken_before_the_clock_ran_is_forgotten_once_the_clock_shows_it_was_from_the_future() -> None:
    gate = contract.StampGate(max_lead=5)
    assert gate.admit(10**6, ["pan", "tilt"], None).joints == {"pan", "tilt"}  # the first message: foreign
    assert gate.admit(3, ["pan", "tilt"], 3).joints == {"pan", "tilt"}  # the clock tells: resynchronised
    assert gate.admit(4, ["pan", "tilt"], 4).joints == {"pan", "tilt"}


def test_a_target_rate_beyond_the_rate_limit_is_refused_or_clamped_with_a_warning() -> None:
    rates = {"pan": 8.0, "tilt": 8.0}
    with pytest.raises(InvalidMessage, match=r"velocity\[0\] = 1000 rad/s is outside \[-8.0000, 8.0000\] rad/s"):
        contract.parse_gaze_target(target(["pan"], [0.1], [1e3]), LIMITS, max_rates=rates)
    book = TargetBook(LIMITS, {}, clamp=True, max_rates=rates)
    warnings = book.update(target(["pan"], [0.1], [-1e3]))
    assert book.at(0)["pan"] == GazeTarget(0.1, -8.0) and "clamped to -8.0000" in warnings[0]


def test_an_impossible_joint_state_reading_is_a_fault_like_nan() -> None:
    msg = contract.joint_states_message(0, {"pan": contract.JointSample(1e300, 1e300),
                                            "tilt": contract.JointSample(0.5, 2.0)})
    samples = contract.parse_joint_states(msg)
    assert math.isnan(samples["pan"].position) and math.isnan(samples["pan"].applied_current)
    assert samples["tilt"] == contract.JointSample(0.5, 2.0)


def test_a_target_beyond_a_full_turn_is_refused_even_when_clamping() -> None:
    book = TargetBook(LIMITS, {}, clamp=True)
    with pytest.raises(InvalidMessage, match=r"rad is outside \[-1.5000, 1.5000\] rad for joint pan$"):
        book.update(target(["pan"], [1e300]))


@pytest.mark.parametrize("value", [1e300, -1e7, math.nan])
def test_a_look_at_point_of_garbage_coordinates_is_refused_naming_the_field_and_range(value: float) -> None:
    from gaze_msgs_py import vision_contract

    # Finite is not enough: a point of 1e300 in every field is a direction (45 deg of pan) and drove the head there.
    msg = vision_contract.point_target_message(vision_contract.HEAD_BASE, (value, value, value))
    with pytest.raises(InvalidMessage, match=r"look_at: point.x is .*; allowed: a finite number within \+-1e\+06"):
        vision_contract.parse_point_target(msg, contract.LOOK_AT)
    far = vision_contract.point_target_message(vision_contract.HEAD_BASE, (1e6, -1e6, 0.0))
    assert vision_contract.parse_point_target(far, contract.LOOK_AT).point == (1e6, -1e6, 0.0)
