"""What to run: the experiments' target scripts after the warm-up, one run per control mode."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gaze_control.io.target_script import (
    TargetScript,
    TargetStep,
    saccade_script,
    sawtooth_script,
    sine_script,
)
from gaze_msgs_py.contract import JOINTS, GazeTarget
from gaze_msgs_py.errors import GazeError

EXPERIMENTS = ("saccades", "sawtooth", "pursuit", "camera-swap")
DWELL = 0.4  # [s] a target is held this long
WARM_UP_AMPLITUDE = math.radians(10.0)
WARM_UP_CYCLES = 3


class ExperimentError(GazeError):
    """An experiment that cannot run or be analysed; the message says which and why."""


# --- what to run ---------------------------------------------------------------------------

@dataclass(frozen=True)
class Run:
    """One run of an experiment: a plant, a control mode, its parameter files and its script."""

    label: str  # e.g. "saccades-head_3c-hybrid"
    plant: str  # the name of the plant's params file
    mode: str  # control_mode
    params: tuple[Path, ...]
    script: TargetScript  # warm-up included
    measured_from: float  # [s] the experiment proper starts here
    swap_to: Path | None = None
    swap_time: float = 0.0
    encoder_counts: int | None = None  # both joints' encoder, for the driver, the estimators and the controller
    position_noise: float | None = None  # [rad], likewise
    torque_step: tuple[float, float] | None = None  # (sim time [s], pan's external torque [N m] from then)
    pursuit: Pursuit | None = None  # the pursuit experiment's sine


@dataclass(frozen=True)
class Pursuit:
    """The pursuit experiment's sine of pan, given as position plus rate frames."""

    amplitude: float = math.radians(20.0)  # [rad]
    frequency: float = 0.5  # [Hz]
    frame_period: float = 0.01  # [s] between the frames (a tracker's frame rate)
    periods: int = 3


@dataclass(frozen=True)
class Variation:
    """What a run changes beyond the parameter files (the cases of issue 12)."""

    encoder_counts: int | None = None
    position_noise: float | None = None  # [rad]
    torque_step: tuple[float, float] | None = None  # ([s] after the warm-up, [N m])
    pursuit: Pursuit | None = None


def warm_up() -> TargetScript:
    """Saccades of both joints between +-10 deg, then both parked at 0: excitation for the RLS."""
    steps = []
    t = 0.1
    for cycle in range(WARM_UP_CYCLES):
        for sign in (-1.0, 1.0):
            steps.append(TargetStep(t, {j: GazeTarget(sign * WARM_UP_AMPLITUDE) for j in JOINTS}))
            t += DWELL
    steps.append(TargetStep(t, {j: GazeTarget(0.0) for j in JOINTS}))
    return TargetScript(tuple(steps), t + DWELL)


def after_warm_up(script: TargetScript) -> tuple[TargetScript, float]:
    """The warm-up, then `script` shifted after it; and when the experiment proper starts [s]."""
    head = warm_up()
    steps = tuple(TargetStep(s.time + head.duration, s.targets) for s in script.steps)
    return TargetScript((*head.steps, *steps), head.duration + script.duration), head.duration


def experiment_script(name: str, amplitudes: Sequence[float], pursuit: Pursuit | None = None) -> TargetScript:
    """The targets of experiment `name` (pan only), from t = 0."""
    if name in ("saccades", "camera-swap"):
        repeat = 1 if name == "saccades" else 4
        return saccade_script("pan", [a for a in amplitudes for _ in range(repeat)], start=0.0, dwell=DWELL)
    if name == "sawtooth":
        return sawtooth_script("pan", start=0.0, rate=math.radians(20.0), jump=math.radians(20.0), teeth=4)
    sine = pursuit or Pursuit()
    return sine_script("pan", start=0.0, amplitude=sine.amplitude, frequency=sine.frequency, periods=sine.periods,
                       update_period=sine.frame_period)


def plan(name: str, params: Sequence[Path], amplitudes: Sequence[float], modes: Sequence[str],
         swap_to: Path | None, variation: Variation | None = None) -> list[Run]:
    """One run per control mode; the last parameter file names the plant."""
    plant = params[-1].stem
    change = variation or Variation()
    pursuit = change.pursuit if name == "pursuit" else None
    script, start = after_warm_up(experiment_script(name, amplitudes, pursuit))
    step = None if change.torque_step is None else (start + change.torque_step[0], change.torque_step[1])
    runs = []
    for mode in modes:
        swap_time = start + 1.0 if name == "camera-swap" else 0.0
        target_plant = swap_to if name == "camera-swap" else None
        runs.append(Run(f"{name}-{plant}-{mode}", plant, mode, tuple(params), script, start, target_plant, swap_time,
                        change.encoder_counts, change.position_noise, step, pursuit))
    return runs
