"""Figures in the manner of the paper's section VI from a recorded bag (ROS-free: bags are files).

The data comes from `gaze_control.io.series.read_bag` (per-joint numpy series in SI units on one
time axis); the figure functions draw them, converting to degrees only there:

  fig3_positions     measured position, gaze target (held), state estimate over time (Fig. 3)
  fig4_currents      applied and commanded motor current over time (Fig. 4)
  fig5_phase_plane   estimated velocity over position error, with the switching line (38)/(39) (Fig. 5)
  fig6_control_law   position and target over time, and which law is active (Fig. 6)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from gaze_control.core.control.hybrid import HybridConfig
from gaze_control.core.control.sliding_mode import switching_gain
from gaze_control.core.model import AxisModel
from gaze_control.io.series import BagSeries, Signal
from gaze_msgs_py import contract

__all__ = [
    "FigureReport",
    "control_law_figure",
    "currents_figure",
    "phase_plane_figure",
    "positions_figure",
    "sliding_line",
    "write_figures",
]

# The controller's own defaults: the plotted line is the one it would draw with (39).
_CONTROLLER = HybridConfig()


# --- the switching line (SI) -------------------------------------------------------------------

def sliding_line(model: AxisModel, max_torque: float, position_errors: np.ndarray) -> tuple[float, np.ndarray]:
    """Alpha [rad/s^2] of (39) and the velocities [rad/s] on s = alpha e + |v| v = 0 at the errors [rad].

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

_REFERENCE: dict[str, Any] = {"color": "black", "linewidth": 1.0, "label": "target"}
_MEASURED: dict[str, Any] = {"color": "tab:blue", "linewidth": 1.2}
_ESTIMATED: dict[str, Any] = {"color": "tab:green", "linewidth": 0.9, "linestyle": "--", "label": "state estimate"}


def positions_figure(series: BagSeries, joint: str) -> Figure:
    """Fig. 3: measured position and the gaze target (held) over time, and the state estimate."""
    figure, axes = _time_figure(series, joint, "positions and targets", "position [deg]")
    _draw_target(axes, series, joint)
    _plot_degrees(axes, series.measured_position[joint], {**_MEASURED, "label": "measured"})
    if joint in series.estimated_position:
        _plot_degrees(axes, series.estimated_position[joint], _ESTIMATED)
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
    _plot_degrees(axes, series.measured_position[joint], {**_MEASURED, "label": "measured"})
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


def _plot_degrees(axes: Axes, signal: Signal, style: Mapping[str, Any]) -> None:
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
    """The PNGs written, and why each figure left out was."""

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
            missing = [contract.topic(_SOURCES[name], series.namespace) for name in spec.needs
                       if not series.has(name, joint)]
            if missing:
                skipped.append(f"{spec.name}_{joint}: the bag has no {joint} data on {', '.join(missing)}")
                continue
            path = out_dir / f"{spec.name}_{joint}.png"
            spec.draw(series, joint).savefig(path, dpi=150)
            written.append(path)
    return FigureReport(written, skipped)
