"""Parameter schema of the `gaze_controller` node and the core configs built from its values."""

from __future__ import annotations

import math
from collections.abc import Mapping

from gaze_control.core.control.hybrid import ControlMode, HybridConfig
from gaze_control.nodes.estimator_schema import (
    DIAGNOSTICS_PERIOD,
    INITIAL_MODEL,
    PUBLISH_PERIOD,
    SAMPLE_TIME,
    TORQUE_CONSTANT,
)
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.limits import DRIVE_LIMITS, RATE_LIMIT, check_position_limits
from gaze_msgs_py.parameters import ParameterSpec, Value, per_joint

NODE_NAME = "gaze_controller"
_DEFAULTS = HybridConfig()

# Tuning shared by both joints, with HybridConfig's field names; the core checks their ranges.
TUNING = [
    ParameterSpec("saccade_threshold", _DEFAULTS.saccade_threshold, "eps_u of V-C: a larger error starts a saccade",
                  "rad", 1e-6, math.pi),
    ParameterSpec("pursuit_threshold", _DEFAULTS.pursuit_threshold,
                  "eps_l of V-C: below it pursuit control takes over (< saccade_threshold)", "rad", 1e-7, math.pi),
    ParameterSpec("handover_speed", _DEFAULTS.handover_speed,
                  "hybrid: pursuit takes over only below this relative speed", "rad/s", 1e-6, 100.0),
    ParameterSpec("switching_safety_factor", _DEFAULTS.switching_safety_factor,
                  "eta of (39): share of the braking torque the switching line uses", "", 1e-3, 0.999),
    ParameterSpec("min_switching_gain_fraction", _DEFAULTS.min_switching_gain_fraction,
                  "floor of alpha as a fraction of 2 K / J_hat", "", 1e-4, 0.999),
    ParameterSpec("damping", _DEFAULTS.damping, "zeta of (20), (21), > 1", "", 1.001, 10.0),
    ParameterSpec("pursuit_inertia_scale", _DEFAULTS.pursuit_inertia_scale,
                  "lambda of (21) for the paper's and state_space modes", "s/sqrt(kg m^2)", 1e-3, 100.0),
    ParameterSpec("inner_inertia_scale", _DEFAULTS.inner_inertia_scale,
                  "lambda of (21) for the hybrid mode's stiff inner law", "s/sqrt(kg m^2)", 1e-3, 100.0),
    ParameterSpec("coulomb_sign_width", _DEFAULTS.coulomb_sign_width,
                  "hybrid: speed over which the Coulomb feedforward fades in", "rad/s", 0.0, 10.0),
    ParameterSpec("friction_braking_share", _DEFAULTS.friction_braking_share,
                  "hybrid: share of the estimated friction the switching line counts as braking help", "", 0.0, 1.0),
]

AXIS = [
    TORQUE_CONSTANT,
    *DRIVE_LIMITS,
    RATE_LIMIT,
    *INITIAL_MODEL,
]

SCHEMA = [
    SAMPLE_TIME, DIAGNOSTICS_PERIOD,
    ParameterSpec("lockstep", False, "wait for the parameter estimates of each sample (deterministic loop)",
                  read_only=True),
    PUBLISH_PERIOD,
    ParameterSpec("control_mode", ControlMode.HYBRID.value,
                  "hybrid (ours), paper (the paper's law taken literally), state_space, sliding_mode",
                  choices=tuple(mode.value for mode in ControlMode)),
    ParameterSpec("actuation_delay", 1, "samples between a command's sample and its action (the driver's)",
                  "samples", 0, 10, read_only=True),
    ParameterSpec("state_timeout", 0.005, "an older state estimate gives 0 A and a diagnostic", "s", 1e-3, 10.0),
    *TUNING,
    *per_joint(JOINTS, AXIS),
]


def hybrid_config(values: Mapping[str, Value]) -> HybridConfig:
    """The core's config; ControllerConfigError (a ParameterValueError) names a bad field."""
    return HybridConfig(
        control_mode=ControlMode(values["control_mode"]),
        sample_time=float(values["sample_time"]),
        delay_samples=int(values["actuation_delay"]),
        **{spec.name: float(values[spec.name]) for spec in TUNING},
    )


def check(values: Mapping[str, Value]) -> None:
    hybrid_config(values)
    check_position_limits(values, JOINTS)
