"""What the benchmark measures and on which plants: the default files, modes, amplitudes and scales."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from gaze_control.tools.config_files import config_file
from gaze_msgs_py.errors import GazeError

MODES = ("hybrid", "paper", "state_space")
JOINT = "pan"  # the experiments move pan; tilt is parked
AMPLITUDES = tuple(math.radians(a) for a in (10.0, 20.0, 30.0))
HOLD = 0.1  # [s] at rest before the first target: the Kalman filter settles on the resting axis
MICROSECONDS = 1e6


def suite_params() -> Path:
    """config/suite.yaml, the suite's tuning every plant file is read after."""
    return config_file("suite.yaml")


def load_average() -> str:
    """The 1, 5 and 15 min load averages, as printed beside every wall-clock number."""
    return ", ".join(f"{v:.2f}" for v in os.getloadavg())


def default_plants() -> tuple[Path, ...]:
    """The two reference plants."""
    return config_file("head_3c.yaml"), config_file("head_5c.yaml")


class BenchError(GazeError):
    """A benchmark run that cannot produce its numbers."""


@dataclass(frozen=True)
class Scale:
    """How much of everything one run measures (full, or --quick for a smoke test)."""

    amplitudes: tuple[float, ...]  # [rad]
    replays: int  # closed-loop recordings replayed per core step for its timing
    driver_seconds: float  # [s] wall time of each driver-only loop
    real_time_seconds: float  # [s] wall time of each layout's real-time run
    lockstep_seconds: float  # [s] sim time of each layout's lockstep run


FULL = Scale(AMPLITUDES, replays=5, driver_seconds=5.0, real_time_seconds=60.0, lockstep_seconds=10.0)
QUICK = Scale(AMPLITUDES[:1], replays=2, driver_seconds=2.0, real_time_seconds=5.0, lockstep_seconds=2.0)
