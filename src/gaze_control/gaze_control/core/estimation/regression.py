"""The discrete plant model (7) as a linear regression, and the parameter mapping (8) (ROS-free).

The paper's form predicts the position,

    phi_k = -a1 phi_{k-1} - a2 phi_{k-2} + b2 I_bar_k - delta1 sgn(phi_{k-1} - phi_{k-2})
            - delta2 cos(phi_{k-2})                                                        (7)

with theta = (a1, a2, b2, delta1, delta2). I_bar_k is the mean of the currents applied over the
last two intervals: for a zero-order-hold current the exact double integrator has
(T^2 k_m / 2J)(I over (t_{k-1}, t_k] + I over (t_{k-2}, t_{k-1}]), so the literal b2 I_{k-2} is
exact only while the current stays constant (docs/paper-reading.md, "Readings").

The estimator uses the same equation moved to the second difference and divided by T^2:

    (phi_k - 2 phi_{k-1} + phi_{k-2}) / T^2
        = -(d/J) (phi_{k-1} - phi_{k-2})/T - (c/J) phi_{k-2} + (k_m/J) I_bar_k
          - (tau_c/J) sgn(phi_{k-1} - phi_{k-2}) - (tau_u/J) cos(phi_{k-2})

linear in the "per-inertia" parameters p = (d/J, c/J, k_m/J, tau_c/J, tau_u/J), an affine
re-parametrisation of theta: a1 + 2 = T d/J, a1 + a2 + 1 = T^2 c/J, b2 = T^2 k_m/J, ... Why not
theta itself: -phi_{k-1} and -phi_{k-2} are nearly collinear regressors (they differ by one
sample's travel) and the entries of theta span six decades, so the covariance of an RLS on
theta is ill-conditioned; p has entries of one order of magnitude and a box-shaped physical
constraint set (rls.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from gaze_control.core.model import AxisModel

__all__ = [
    "RegressionSample",
    "regression_sample",
    "theta_from_model",
    "model_from_theta",
    "per_inertia_from_model",
    "model_from_per_inertia",
]


class RegressionSample(NamedTuple):  # a tuple, not a frozen dataclass: one every moving sample
    """One equation y = regressor . p of the per-inertia form of (7)."""

    output: float  # second difference of the position over T^2 [rad/s^2]
    regressor: np.ndarray  # shape (5,), matches p = (d/J, c/J, k_m/J, tau_c/J, tau_u/J)


def regression_sample(
    positions: tuple[float, float, float], currents: tuple[float, float], *, sample_time: float
) -> RegressionSample:
    """(7) for one sample.

    positions = (phi_k, phi_{k-1}, phi_{k-2}) [rad]; currents = the applied currents reported with
    samples k and k-1 [A], i.e. those over (t_{k-1}, t_k] and (t_{k-2}, t_{k-1}].
    """
    position, previous, before = positions
    last_difference = previous - before
    mean_current = 0.5 * (currents[0] + currents[1])
    output = (position - 2.0 * previous + before) / sample_time**2
    regressor = np.array(
        [
            -last_difference / sample_time,
            -before,
            mean_current,
            -math.copysign(1.0, last_difference) if last_difference != 0.0 else 0.0,
            -math.cos(before),
        ]
    )
    return RegressionSample(output, regressor)


def theta_from_model(model: AxisModel, *, torque_constant: float, sample_time: float) -> np.ndarray:
    """The regression parameters theta = (a1, a2, b2, delta1, delta2) of the physical ones, (8)."""
    scale = sample_time / model.inertia
    return np.array(
        [
            scale * model.viscous_friction - 2.0,
            1.0 - scale * model.viscous_friction + scale * sample_time * model.spring,
            scale * sample_time * torque_constant,
            scale * sample_time * model.coulomb_friction,
            scale * sample_time * model.unbalance_torque,
        ]
    )


def model_from_theta(theta: np.ndarray, *, torque_constant: float, sample_time: float) -> AxisModel:
    """(8) solved for the physical parameters, with k_m known (docs/paper-reading.md)."""
    a1, a2, b2, delta1, delta2 = (float(v) for v in theta)
    inertia = torque_constant * sample_time**2 / b2
    return AxisModel(
        inertia=inertia,
        viscous_friction=(a1 + 2.0) * inertia / sample_time,
        spring=(a1 + a2 + 1.0) * inertia / sample_time**2,
        coulomb_friction=delta1 * inertia / sample_time**2,
        unbalance_torque=delta2 * inertia / sample_time**2,
    )


def per_inertia_from_model(model: AxisModel, *, torque_constant: float) -> np.ndarray:
    """The per-inertia parameters p = (d/J, c/J, k_m/J, tau_c/J, tau_u/J) the RLS estimates."""
    return np.array(
        [
            model.viscous_friction,
            model.spring,
            torque_constant,
            model.coulomb_friction,
            model.unbalance_torque,
        ]
    ) / model.inertia


def model_from_per_inertia(parameters: np.ndarray, *, torque_constant: float) -> AxisModel:
    """The physical parameters of p = (d/J, c/J, k_m/J, tau_c/J, tau_u/J), with k_m known."""
    inertia = torque_constant / float(parameters[2])
    d_over_j, c_over_j, _, tau_c_over_j, tau_u_over_j = parameters.tolist()
    return AxisModel(
        inertia=inertia,
        viscous_friction=d_over_j * inertia,
        spring=c_over_j * inertia,
        coulomb_friction=tau_c_over_j * inertia,
        unbalance_torque=tau_u_over_j * inertia,
    )
