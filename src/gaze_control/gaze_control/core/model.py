"""The model of one axis, eq. (5): its parameters, its torque and the feedforward (9) (ROS-free).

    J * phi_dd = k_m * I - d * phi_d - c * phi - tau_c * sgn(phi_d) - tau_u * cos(phi) - tau_ext   (5)

One implementation of the torque serves the simulator's plant (gaze_sim.plant, the truth), the
estimated model's prediction and its inverse in the controller, and the minimum-time bound. The
ranges of the parameters, of k_m, T and the actuation delay are here once too: the cores check
against them, and the node schemas (and the simulator's) are built from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

from gaze_msgs_py.ranges import Range
from gaze_msgs_py.wire import ENCODER_COUNTS, MODEL_RANGES, PARAMETERS, POSITION_NOISE

__all__ = [
    "DELAY_SAMPLES",
    "ENCODER_COUNTS",
    "MODEL_RANGES",
    "PARAMETER_NAMES",
    "POSITION_NOISE",
    "SAMPLE_TIME",
    "TORQUE_CONSTANT",
    "AxisModel",
    "AxisParameters",
    "axis_torque",
    "current_for_torque",
    "disturbance_feedforward",
]

# Order of the five parameters on the wire (/head/parameter_estimates) and in every array: the
# field order of AxisModel.
PARAMETER_NAMES = PARAMETERS

# Any plausible head, true or estimated: initial guesses, the estimators' bounds, the simulated plant.
TORQUE_CONSTANT = Range(1e-6, 100.0, "N m/A")  # k_m
SAMPLE_TIME = Range(1e-4, 0.1, "s")  # T of the driver, shared by every node
DELAY_SAMPLES = Range(0, 10, "samples", integer=True)  # actuation delay of the driver


@dataclass(frozen=True)
class AxisModel:
    """Parameters of eq. (5) for one axis, SI units; k_m is known and configured separately."""

    inertia: float  # J [kg m^2]
    viscous_friction: float  # d [N m s/rad]
    spring: float  # c [N m/rad]
    coulomb_friction: float  # tau_c [N m]
    unbalance_torque: float  # tau_u [N m]

    def as_tuple(self) -> tuple[float, float, float, float, float]:
        """The parameters in PARAMETER_NAMES order."""
        # Not dataclasses.astuple: that deep-copies, and this runs several times per sample.
        return (self.inertia, self.viscous_friction, self.spring, self.coulomb_friction, self.unbalance_torque)

    @classmethod
    def from_sequence(cls, values: list[float] | tuple[float, ...]) -> AxisModel:
        """The model of five values in PARAMETER_NAMES order (ValueError for another count)."""
        if len(values) != len(PARAMETER_NAMES):
            raise ValueError(f"an axis model has {len(PARAMETER_NAMES)} parameters, got {len(values)}")
        return cls(*(float(v) for v in values))

    def is_valid(self) -> bool:
        """Finite, with a positive inertia: usable by the state estimator and the controllers."""
        # Spelt out rather than all(map(...)) over as_tuple(): several calls per sample, a third of the time.
        isfinite = math.isfinite
        return (isfinite(self.inertia) and isfinite(self.viscous_friction) and isfinite(self.spring)
                and isfinite(self.coulomb_friction) and isfinite(self.unbalance_torque) and self.inertia > 0.0)


class AxisParameters(Protocol):
    """What eq. (5) reads of a model: AxisModel (estimated) and gaze_sim's PlantParameters (true) both are one."""

    @property
    def viscous_friction(self) -> float:
        """The viscous friction coefficient d [N m s/rad]."""
        ...

    @property
    def spring(self) -> float:
        """The spring constant c [N m/rad]."""
        ...

    @property
    def coulomb_friction(self) -> float:
        """The Coulomb friction torque tau_c [N m]."""
        ...

    @property
    def unbalance_torque(self) -> float:
        """The unbalance torque amplitude tau_u [N m]."""
        ...


def axis_torque(
    model: AxisParameters,
    torque_constant: float,
    current: float,
    position: float,
    velocity: float,
    coulomb_direction: float,
    external_torque: float = 0.0,
) -> float:
    """J phi_dd of (5) [N m]; coulomb_direction stands for sgn(phi_dot) (in [-1, 1]).

    With velocity and coulomb_direction 0 it is the torque that static friction has to hold at rest.
    The order of the terms is the simulator's: it fixes the rounding of every lockstep run.
    """
    return (
        torque_constant * current
        - model.spring * position
        - model.unbalance_torque * math.cos(position)
        - external_torque
        - model.viscous_friction * velocity
        - model.coulomb_friction * coulomb_direction
    )


def current_for_torque(
    model: AxisParameters,
    torque_constant: float,
    torque: float,
    position: float,
    velocity: float,
    coulomb_direction: float,
    external_torque: float = 0.0,
) -> float:
    """(5) inverted: the current [A] for which axis_torque is `torque` [N m] (= J phi_dd)."""
    return (torque - axis_torque(model, torque_constant, 0.0, position, velocity, coulomb_direction,
                                 external_torque)) / torque_constant


def disturbance_feedforward(
    model: AxisModel, torque_constant: float, position: float, coulomb_direction: float
) -> float:
    """I_ff (9) [A]; coulomb_direction in [-1, 1] stands for sgn(phi_dot), which callers may soften."""
    return (
        model.coulomb_friction * coulomb_direction + model.unbalance_torque * math.cos(position)
    ) / torque_constant
