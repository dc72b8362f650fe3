"""The hybrid controller in the full loop: real nodes over DDS, lockstep simulator, estimators.

Every run starts from the initial guesses of config/suite.yaml, lets the estimators converge on
warm-up saccades, then runs the paper's experiments. Settled: within +-0.05 deg and staying.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.context import Context
from rclpy.parameter import Parameter

from gaze_control.io.target_script import TargetScript, TargetStep, saccade_script, sawtooth_script, sine_script
from gaze_msgs_py.contract import GazeTarget
from gaze_sim.schema import load_axis_configs

from closed_loop import InProcessHead, Recording, saccade_rows
from conftest import CONFIG

WARM_UP = saccade_script("pan", [math.radians(20.0)], start=0.1, dwell=0.4)  # 1.3 s of saccades
DWELL = 0.4


def params(plant: str) -> list:
    return [CONFIG / "suite.yaml", CONFIG / f"head_{plant}.yaml"]


def after_warm_up(script: TargetScript) -> TargetScript:
    """The warm-up saccades, a move to 0, then `script` shifted behind them."""
    offset = WARM_UP.duration + DWELL
    park = TargetStep(WARM_UP.duration, {"pan": GazeTarget(0.0)})
    shifted = tuple(TargetStep(step.time + offset, step.targets) for step in script.steps)
    return TargetScript((*WARM_UP.steps, park, *shifted), script.duration + offset)


def run(
        ros_context: Context, plant: str, script: TargetScript, mode: str = "hybrid") -> tuple[InProcessHead,
        Recording]:
    overrides = {"gaze_controller": [Parameter("control_mode", value=mode)]}
    head = InProcessHead(ros_context, params(plant), script, overrides=overrides)
    try:
        return head, head.run()
    finally:
        head.close()


def paper_saccades(plant: str) -> TargetScript:
    return after_warm_up(saccade_script("pan", [math.radians(a) for a in (10.0, 20.0, 30.0)], start=0.0,
                                        dwell=DWELL))


@pytest.mark.parametrize("plant", ["3c", "5c"])
def test_saccades_are_fast_and_overshoot_free(ros_context: Context, plant: str) -> None:
    script = paper_saccades(plant)
    head, recording = run(ros_context, plant, script)
    pan = load_axis_configs(CONFIG / f"head_{plant}.yaml")["pan"]
    rows = [row for row in saccade_rows(recording, script, "pan", pan,
                                        after=WARM_UP.duration + DWELL) if row.amplitude_deg in (10.0, 20.0, 30.0)]
    assert {(row.amplitude_deg, row.direction) for row in rows} == {(a, d) for a in (10.0, 20.0, 30.0) for d in "+-"}
    for row in rows:
        assert row.overshoot_deg <= 0.05, row
        assert row.ratio <= 1.15, row


def test_state_space_control_shows_the_papers_finding(ros_context: Context) -> None:
    """Too slow for small saccades, overshooting for large ones (the gains cannot suit both)."""
    script = paper_saccades("3c")
    head, recording = run(ros_context, "3c", script, mode="state_space")
    pan = load_axis_configs(CONFIG / "head_3c.yaml")["pan"]
    rows = saccade_rows(recording, script, "pan", pan, after=WARM_UP.duration + DWELL)
    small = [row for row in rows if row.amplitude_deg == 10.0]
    large = [row for row in rows if row.amplitude_deg == 30.0]
    assert min(row.ratio for row in small) > 1.5
    assert max(row.overshoot_deg for row in large) > 0.5


def test_smooth_pursuit_of_a_sine_stays_in_pursuit_with_a_small_error(ros_context: Context) -> None:
    sine = sine_script("pan", start=0.0, amplitude=math.radians(20.0), frequency=0.5, periods=2)
    script = after_warm_up(sine)
    head, recording = run(ros_context, "3c", script)
    sine_start = WARM_UP.duration + DWELL
    first_period_end = sine_start + 2.0
    ticks = [k for k in sorted(recording.positions) if first_period_end <= k * 1e-3 < script.duration - 0.01]
    omega = 2.0 * math.pi * 0.5
    errors = [recording.positions[k]["pan"] - math.radians(20.0) * math.sin(omega * (k * 1e-3 - sine_start))
              for k in ticks]
    assert math.degrees(math.sqrt(np.mean(np.square(errors)))) <= 0.05
    # The sine sets off at 1.1 rad/s from rest: one catch-up saccade of ~15 ms, then pursuit only.
    modes_during_sine = recording.modes[round(sine_start * 1000) + 100:]
    assert all(mode["pan"] == 0 for mode in modes_during_sine)


def test_the_sawtooth_gives_one_saccade_per_jump_and_pursuit_on_the_ramps(ros_context: Context) -> None:
    sawtooth = sawtooth_script("pan", start=0.0, rate=math.radians(20.0), jump=math.radians(20.0), teeth=3)
    script = after_warm_up(sawtooth)
    head, recording = run(ros_context, "3c", script)
    start = round((WARM_UP.duration + DWELL) * 1000)
    modes = [mode["pan"] for mode in recording.modes[start - 1:]]
    switches_on = sum(1 for a, b in zip(modes, modes[1:]) if (a, b) == (0, 1))
    switches_off = sum(1 for a, b in zip(modes, modes[1:]) if (a, b) == (1, 0))
    # The first tooth starts with a jump from the parked 0 to -10 deg, then one per tooth after.
    assert switches_on == switches_off == 3, modes
    ramp_middles = [start + round(1000 * (tooth + 0.5)) for tooth in range(3)]
    assert all(modes[k - start + 1] == 0 for k in ramp_middles)


def test_a_camera_swap_mid_run_is_taken_up_without_large_overshoot(ros_context: Context) -> None:
    saccades = saccade_script("pan", [math.radians(20.0)] * 6, start=0.1, dwell=DWELL)
    head = InProcessHead(ros_context, params("3c"), saccades)
    five_c = load_axis_configs(CONFIG / "head_5c.yaml")["pan"]
    try:
        head.run(until=1.4)
        swap = [Parameter(f"pan.{name}", value=getattr(five_c.plant, name)) for name in
                ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")]
        assert all(result.successful for result in head.sim.set_parameters(swap))
        swap_time = head.sim.now_ns * 1e-9
        recording = head.run()
    finally:
        head.close()
    rows = saccade_rows(recording, saccades, "pan", five_c, after=swap_time)
    late = [row for row in rows if row.time >= swap_time + 3.0]
    assert len(rows) >= 10 and len(late) >= 5
    for row in rows:
        assert row.overshoot_deg <= 0.5, row
    for row in late:
        assert row.overshoot_deg <= 0.05 and row.ratio <= 1.15, row


def test_the_whole_loop_is_bit_for_bit_reproducible(domain_id: int) -> None:
    """Simulator, both estimators and the controller, with noise: two runs record the same data."""
    import rclpy
    from rclpy.context import Context

    script = saccade_script("pan", [math.radians(15.0)], start=0.1, dwell=0.3)
    noise = {"gaze_sim": [Parameter("pan.position_noise", value=1e-4), Parameter("seed", value=3)]}
    recordings = []
    for _ in range(2):
        context = Context()
        rclpy.init(context=context, domain_id=domain_id)
        head = InProcessHead(context, params("3c"), script, overrides=noise)
        try:
            recordings.append(head.run())
        finally:
            head.close()
            rclpy.try_shutdown(context=context)
    first, second = recordings
    assert len(first.positions) == len(second.positions) > 900
    assert first.positions == second.positions and first.commands == second.commands
    assert first.states == second.states and first.estimates == second.estimates


def test_a_tilt_target_past_the_limit_ends_at_the_limit_not_beyond(ros_context) -> None:  # noqa: ANN001
    """Issue 10: tilt was driven to 60 deg, 15 deg past its limit (the controller had its own)."""
    script = TargetScript((TargetStep(0.1, {"tilt": GazeTarget(math.radians(60.0))}),), 1.2)
    head, recording = run(ros_context, "3c", script)
    upper = load_axis_configs(CONFIG / "head_3c.yaml")["tilt"].upper_limit
    tilt = [recording.positions[k]["tilt"] for k in sorted(recording.positions)]
    count = 2.0 * math.pi / 131072
    assert max(tilt) <= upper + count
    assert abs(tilt[-1] - upper) <= 0.001, math.degrees(tilt[-1])  # the clamped target, reached
