"""What the ROS-free code must agree on with the wire: the order of values in the array messages.

The cores' `AxisModel` keeps its fields in this order (a test proves it), so a model goes onto
/head/parameter_estimates as `as_tuple()` and comes back with `from_sequence`.
"""

from __future__ import annotations

__all__ = ["PARAMETERS"]

# The five parameters of eq. (5) per joint on /head/parameter_estimates, and in every array of them.
PARAMETERS: tuple[str, ...] = ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")
