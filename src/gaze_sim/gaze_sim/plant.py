"""One axis of the head: the plant of eq. (5), integrated accurately within each sample.

    J * phi_dd = k_m * I - d * phi_d - c * phi - tau_c * sgn(phi_d) - tau_u * cos(phi) - tau_ext   (5)

Coulomb friction sticks: an axis at rest stays at rest while the other torques stay within
[-tau_c, tau_c]. Motion is integrated with RK4 sub-steps; a sub-step in which the velocity
changes sign is cut at the zero crossing (found by bisection), where the stick condition is
evaluated again. ROS-free: numpy is not even needed. The torque of (5) is the one of the
cores (gaze_control.core.model.axis_torque), so the estimated and the true model cannot drift apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from gaze_control.core.model import MODEL_RANGES, TORQUE_CONSTANT, axis_torque
from gaze_msgs_py.ranges import Range, check_fields

# A velocity this small after a zero crossing counts as rest.
_REST_VELOCITY = 1e-12
_BISECTION_STEPS = 40


@dataclass(frozen=True)
class PlantParameters:
    """True physical parameters of one axis (load side, SI units)."""

    inertia: float  # J [kg m^2]
    viscous_friction: float  # d [N m s/rad]
    spring: float  # c [N m/rad]
    coulomb_friction: float  # tau_c [N m]
    unbalance_torque: float  # tau_u [N m]
    torque_constant: float  # k_m [N m/A]
    external_torque: float = 0.0  # tau_ext [N m], an unmodelled disturbance (test input)

    def __post_init__(self) -> None:
        check_fields(self, PLANT_RANGES)

    def with_changes(self, **changes: float) -> PlantParameters:
        """A copy with the given parameters changed (checked like any other)."""
        return replace(self, **changes)


# The range of each plant parameter: the cores' model ranges, and the simulator's schema takes them from here.
PLANT_RANGES = {
    **MODEL_RANGES,
    "external_torque": Range(-100.0, 100.0, "N m"),
    "torque_constant": TORQUE_CONSTANT,
}


def _rk4(
    p: PlantParameters, position: float, velocity: float, current: float, direction: float, h: float, k1v: float
) -> tuple[float, float]:
    """One RK4 step of (5) from (position, velocity), whose acceleration k1v the caller has already.

    While moving, sgn(phi_d) is held at `direction` for the whole step: the step is cut where the
    velocity crosses zero, so the sign never changes inside one.
    """
    km, external, inertia = p.torque_constant, p.external_torque, p.inertia
    k1x = velocity
    k2x = velocity + 0.5 * h * k1v
    k2v = axis_torque(p, km, current, position + 0.5 * h * k1x, k2x, direction, external) / inertia
    k3x = velocity + 0.5 * h * k2v
    k3v = axis_torque(p, km, current, position + 0.5 * h * k2x, k3x, direction, external) / inertia
    k4x = velocity + h * k3v
    k4v = axis_torque(p, km, current, position + h * k3x, k4x, direction, external) / inertia
    return (
        position + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x),
        velocity + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v),
    )


class AxisPlant:
    """State (position, velocity) of one axis and its integration under a held current."""

    def __init__(
        self, parameters: PlantParameters, *, position: float = 0.0, velocity: float = 0.0, substeps: int = 4
    ) -> None:
        if substeps < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        self.parameters = parameters
        self.position = float(position)
        self.velocity = float(velocity)
        self.substeps = substeps

    @property
    def stuck(self) -> bool:
        """At rest, held by static friction or about to break away."""
        return self.velocity == 0.0

    def step(self, current: float, duration: float) -> None:
        """Advance by `duration` [s] with `current` [A] held constant (zero-order hold)."""
        h = duration / self.substeps
        for _ in range(self.substeps):
            remaining = h
            # A sub-step can hold several events (stop, stick, break away); each cuts it.
            for _ in range(4):
                remaining = self._advance(current, remaining)
                if remaining <= 0.0:
                    break

    def _advance(self, current: float, h: float) -> float:
        """Integrate up to h seconds; return the part of h left after a velocity zero crossing."""
        p = self.parameters
        if self.velocity == 0.0:
            # At rest: all torques but friction, which static friction balances up to tau_c.
            torque = axis_torque(p, p.torque_constant, current, self.position, 0.0, 0.0, p.external_torque)
            if abs(torque) <= p.coulomb_friction:
                return 0.0  # sticking: static friction balances the rest for this whole sub-step
            direction = math.copysign(1.0, torque)
        else:
            direction = math.copysign(1.0, self.velocity)
        # The acceleration at the start, once for the step and every trial step of the bisection.
        k1v = axis_torque(p, p.torque_constant, current, self.position, self.velocity, direction,
                          p.external_torque) / p.inertia
        position, velocity = _rk4(p, self.position, self.velocity, current, direction, h, k1v)
        if velocity * direction > 0.0:
            self.position, self.velocity = position, velocity
            return 0.0
        crossing = self._zero_crossing(current, direction, h, k1v)
        self.position, _ = _rk4(p, self.position, self.velocity, current, direction, crossing, k1v)
        self.velocity = 0.0
        return h - crossing

    def _zero_crossing(self, current: float, direction: float, h: float, k1v: float) -> float:
        """Time within (0, h] at which the velocity reaches zero, by bisection on the RK4 step."""
        p = self.parameters
        low, high = 0.0, h
        for _ in range(_BISECTION_STEPS):
            middle = 0.5 * (low + high)
            _, velocity = _rk4(p, self.position, self.velocity, current, direction, middle, k1v)
            if velocity * direction > _REST_VELOCITY:
                low = middle
            else:
                high = middle
        return high

