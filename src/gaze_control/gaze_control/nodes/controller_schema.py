"""Parameter schema of the `gaze_controller` node and the core configs built from its values."""

from __future__ import annotations

from collections.abc import Mapping

from gaze_control.core.control.hybrid import HYBRID_RANGES, ControlMode, HybridConfig
from gaze_control.core.model import DELAY_SAMPLES
from gaze_control.nodes.estimator_schema import (
    DIAGNOSTICS_PERIOD,
    INITIAL_MODEL,
    PUBLISH_PERIOD,
    SAMPLE_TIME,
    TORQUE_CONSTANT,
)
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.limits import DRIVE_LIMITS, ENCODER, RATE_LIMIT, check_position_limits
from gaze_msgs_py.parameters import ParameterSpec, Value, per_joint

NODE_NAME = "gaze_controller"
_DEFAULTS = HybridConfig()


def _tuning(name: str, description: str) -> ParameterSpec:
    return ParameterSpec.ranged(name, getattr(_DEFAULTS, name), description, HYBRID_RANGES[name])


# Tuning shared by both joints, with HybridConfig's field names and ranges.
TUNING = [
    _tuning("saccade_threshold", "eps_u of V-C (paper, sliding_mode): a larger error starts a saccade"),
    _tuning("inner_saccade_threshold", "hybrid: eps_u, a larger error starts a saccade"),
    _tuning("pursuit_threshold", "eps_l of V-C: below it pursuit control takes over (< saccade_threshold)"),
    _tuning("handover_speed", "hybrid: pursuit takes over only below this relative speed"),
    _tuning("switching_safety_factor", "eta of (39): share of the braking torque the switching line uses (paper, "
            "sliding_mode)"),
    _tuning("braking_safety_factor", "hybrid: eta of its braking line; the rest is the reserve for a torque step"),
    _tuning("terminal_braking_safety_factor", "hybrid: eta of its braking line within terminal_braking_distance"),
    _tuning("terminal_braking_distance", "hybrid: how near the target the braking line uses "
            "terminal_braking_safety_factor"),
    _tuning("min_switching_gain_fraction", "floor of alpha as a fraction of 2 K / J_hat"),
    _tuning("damping", "zeta of (20), (21), > 1"),
    _tuning("pursuit_inertia_scale", "lambda of (21) for the paper's and state_space modes"),
    _tuning("inner_inertia_scale", "lambda of (21) for the hybrid mode's stiff inner law"),
    _tuning("coulomb_sign_width", "hybrid: speed over which the Coulomb feedforward fades in"),
    _tuning("friction_braking_share",
            "hybrid: share of the estimated friction the switching line counts as braking help"),
    _tuning("rest_tolerance", "hybrid: a target at rest is aimed at the middle of the encoder readings within this"),
]

AXIS = [
    TORQUE_CONSTANT,
    *DRIVE_LIMITS,
    RATE_LIMIT,
    *INITIAL_MODEL,
    # The encoder's resolution and noise: where a resting axis is held and refined (HybridConfig).
    *ENCODER,
]

SCHEMA = [
    SAMPLE_TIME, DIAGNOSTICS_PERIOD,
    ParameterSpec("lockstep", False, "wait for the parameter estimates of each sample (deterministic loop)",
                  read_only=True),
    PUBLISH_PERIOD,
    ParameterSpec("control_mode", ControlMode.HYBRID.value,
                  "hybrid (ours), paper (the paper's law taken literally), state_space, sliding_mode",
                  choices=tuple(mode.value for mode in ControlMode)),
    ParameterSpec.ranged("actuation_delay", 1, "samples between a command's sample and its action (the driver's)",
                         DELAY_SAMPLES, read_only=True),
    ParameterSpec("state_timeout", 0.005, "an older state estimate gives 0 A and a diagnostic", "s", 1e-3, 10.0),
    *TUNING,
    *per_joint(JOINTS, AXIS),
]


def hybrid_config(values: Mapping[str, Value], joint: str) -> HybridConfig:
    """The core's config of `joint`; ControllerConfigError (a ParameterValueError) names a bad field."""
    return HybridConfig(
        control_mode=ControlMode(values["control_mode"]),
        sample_time=float(values["sample_time"]),
        delay_samples=int(values["actuation_delay"]),
        encoder_counts=int(values[f"{joint}.encoder_counts"]),
        position_noise=float(values[f"{joint}.position_noise"]),
        **{spec.name: float(values[spec.name]) for spec in TUNING},
    )


def check(values: Mapping[str, Value]) -> None:
    """The rules that span parameters: the core's config and each joint's limits (ParameterValueError)."""
    for joint in JOINTS:
        hybrid_config(values, joint)
    check_position_limits(values, JOINTS)
