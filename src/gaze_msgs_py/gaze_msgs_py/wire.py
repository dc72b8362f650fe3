"""What the ROS-free code must agree on with the wire: the order of values in the array messages.

The cores' `AxisModel` keeps its fields in this order (a test proves it), so a model goes onto
/head/parameter_estimates as `as_tuple()` and comes back with `from_sequence`.
"""

from __future__ import annotations

from typing import Protocol

from gaze_msgs_py.ranges import Range

__all__ = ["ENCODER_COUNTS", "MODEL_RANGES", "PARAMETERS", "POSITION_NOISE", "StateLike"]

# The five parameters of eq. (5) per joint on /head/parameter_estimates, and in every array of them.
PARAMETERS: tuple[str, ...] = ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")
# What each of them may be: the cores and the node schemas check against these, the parameter
# estimator's estimates stay within them (its bounds lie inside), and a message of estimates
# outside them is no camera head's (contract.parse_parameter_estimates refuses it).
MODEL_RANGES = {
    "inertia": Range(1e-6, 10.0, "kg m^2"),
    "viscous_friction": Range(0.0, 100.0, "N m s/rad"),
    "spring": Range(0.0, 100.0, "N m/rad"),
    "coulomb_friction": Range(0.0, 100.0, "N m"),
    "unbalance_torque": Range(-100.0, 100.0, "N m"),
}

# The driver's encoder, which the cores that read its positions are configured with: the ranges
# of the parameters gaze_msgs_py.limits.ENCODER declares alike in every such node.
ENCODER_COUNTS = Range(4, 2**30, "counts", integer=True)  # counts per revolution
POSITION_NOISE = Range(0.0, 0.1, "rad")  # std of the reading's noise before quantisation


class StateLike(Protocol):
    """One joint's state estimate as /head/state_estimate carries it and the controller reads it.

    kalman.StateEstimate, hybrid.AxisState and contract.JointEstimate all are one.
    """

    @property
    def position(self) -> float:
        """The position estimate phi_hat [rad]."""
        ...

    @property
    def velocity(self) -> float:
        """The velocity estimate phi_dot_hat [rad/s]."""
        ...

    @property
    def disturbance_torque(self) -> float:
        """The disturbance torque estimate tau_d_hat of (12) [N m]."""
        ...
