"""Helpers for the estimation tests (importable: test/ is on pytest's pythonpath).

The reference pan axes and their true models, the saccade excitation that drives the simulated
axis in the Kalman filter and parameter estimator tests, the smooth-pursuit target of the pursuit
test, and the torque errors by which an estimated model is judged against the truth.
"""

from __future__ import annotations

import math

import numpy as np

from gaze_control.core.model import AxisModel
from gaze_sim.axis import AxisConfig, SimulatedAxis
from gaze_sim.schema import load_axis_configs

from conftest import CONFIG


def pan_axis(plant: str) -> AxisConfig:
    """The pan axis of config/head_<plant>.yaml."""
    return load_axis_configs(CONFIG / f"head_{plant}.yaml")["pan"]


AMPLITUDES = np.radians([8.0, 16.0, 25.0, 12.0, 20.0])
DWELL = 0.3  # [s] per target


def saccade_command(axis: SimulatedAxis, time: float) -> float:
    """Bang-bang saccades between +-A on the true state.

    The sign of a switching curve at 60 % of full braking, towards the target of the moment (A cycling
    through AMPLITUDES, DWELL each).
    """
    n = int(time / DWELL)
    target = AMPLITUDES[n % len(AMPLITUDES)] * (1.0 if n % 2 else -1.0)
    plant, max_current = axis.config.plant, axis.config.max_current
    alpha = 0.6 * 2.0 * plant.torque_constant * max_current / plant.inertia
    s = alpha * (axis.position - target) + abs(axis.velocity) * axis.velocity
    # A boundary layer of 0.2 deg keeps the hold at the target from chattering at full current.
    return -max_current * max(-1.0, min(1.0, s / (alpha * math.radians(0.2))))


def sine_target(
    time: float, *, amplitude: float = math.radians(20.0), frequency: float = 0.5
) -> tuple[float, float]:
    """Smooth pursuit: position [rad] and rate [rad/s] of amplitude * sin(2 pi f t)."""
    omega = 2.0 * math.pi * frequency
    return amplitude * math.sin(omega * time), amplitude * omega * math.cos(omega * time)


def torque_errors(estimate: AxisModel, truth: AxisModel) -> tuple[float, float]:
    """Worst friction torque error for 0.5..5 rad/s and position torque error for |phi| <= 30 deg [N m]."""
    speed, position = np.linspace(0.5, 5.0, 46), np.radians(np.linspace(-30.0, 30.0, 61))
    friction = (estimate.coulomb_friction - truth.coulomb_friction) + (
        estimate.viscous_friction - truth.viscous_friction
    ) * speed
    position_torque = (estimate.spring - truth.spring) * position + (
        estimate.unbalance_torque - truth.unbalance_torque
    ) * np.cos(position)
    return float(np.max(np.abs(friction))), float(np.max(np.abs(position_torque)))
