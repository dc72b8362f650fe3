"""State-space control of one axis, eqs. (17)-(21) of the paper (ROS-free); I_ff (9) is core.model's.

Pure functions of the latest estimates: the controller computes the gains for every new model
estimate (hybrid.HybridController), so a camera swap that changes J_hat changes the loop with it.
Currents in A, angles in rad, SI throughout.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from gaze_control.core.model import AxisModel

__all__ = [
    "StateSpaceGains",
    "natural_frequency",
    "state_space_current",
    "state_space_gains",
]


class StateSpaceGains(NamedTuple):  # a tuple: built a joint every pursuit sample
    """The gains of the state-space law (18)-(21) for one model estimate."""

    natural_frequency: float  # omega_0 [rad/s]
    position_gain: float  # k1 [A/rad]
    velocity_gain: float  # k2 [A s/rad]
    position_reference_gain: float  # w1 [A/rad]
    rate_reference_gain: float  # w2 [A s/rad]


def natural_frequency(inertia: float, inertia_scale: float, damping: float) -> float:
    """omega_0 = 4.6 / (lambda zeta sqrt(J_hat)) [rad/s] (21): heavier payloads get a softer loop."""
    return 4.6 / (inertia_scale * damping * math.sqrt(inertia))


def state_space_gains(
    model: AxisModel, torque_constant: float, natural_frequency: float, damping: float
) -> StateSpaceGains:
    """k1, k2 by pole placement (20) and w1, w2 for a ramp without steady-state error (18)."""
    position_gain = (model.inertia * natural_frequency**2 - model.spring) / torque_constant
    velocity_gain = (2.0 * damping * natural_frequency * model.inertia - model.viscous_friction) / torque_constant
    return StateSpaceGains(
        natural_frequency=natural_frequency,
        position_gain=position_gain,
        velocity_gain=velocity_gain,
        position_reference_gain=position_gain + model.spring / torque_constant,
        rate_reference_gain=velocity_gain + model.viscous_friction / torque_constant,
    )


def state_space_current(
    gains: StateSpaceGains,
    *,
    target_position: float,
    target_rate: float,
    position: float,
    velocity: float,
    disturbance_torque: float,
    torque_constant: float,
    feedforward: float,
) -> float:
    """u_k of (19) [A], unsaturated: reference (17), state feedback, tau_d_hat and I_ff compensation."""
    reference = gains.position_reference_gain * target_position + gains.rate_reference_gain * target_rate
    feedback = gains.position_gain * position + gains.velocity_gain * velocity
    return reference - feedback + disturbance_torque / torque_constant + feedforward
