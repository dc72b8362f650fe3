"""The estimated model of one axis: what the estimators produce and the controllers consume (ROS-free)."""

from __future__ import annotations

import math
from dataclasses import dataclass

# Order of the five parameters on the wire (/head/parameter_estimates) and in every array.
PARAMETER_NAMES = ("inertia", "viscous_friction", "spring", "coulomb_friction", "unbalance_torque")


@dataclass(frozen=True)
class AxisModel:
    """Parameters of eq. (5) for one axis, SI units; k_m is known and configured separately."""

    inertia: float  # J [kg m^2]
    viscous_friction: float  # d [N m s/rad]
    spring: float  # c [N m/rad]
    coulomb_friction: float  # tau_c [N m]
    unbalance_torque: float  # tau_u [N m]

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        # Not dataclasses.astuple: that deep-copies, and this runs several times per sample.
        return (self.inertia, self.viscous_friction, self.spring, self.coulomb_friction, self.unbalance_torque)

    @classmethod
    def from_sequence(cls, values: "list[float] | tuple[float, ...]") -> AxisModel:
        if len(values) != len(PARAMETER_NAMES):
            raise ValueError(f"an axis model has {len(PARAMETER_NAMES)} parameters, got {len(values)}")
        return cls(*(float(v) for v in values))

    def is_valid(self) -> bool:
        """Finite, with a positive inertia: usable by the state estimator and the controllers."""
        return all(math.isfinite(v) for v in self.as_tuple()) and self.inertia > 0.0
