"""Parameter schemas of the `parameter_estimator` and `state_estimator` nodes, and their core configs.

One place for the names and the conversion of values into the cores' configs; the ranges and
units of the cores' fields come from the cores' own tables (KALMAN_RANGES, RLS_RANGES, ...).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from gaze_control.core import model
from gaze_control.core.estimation.kalman import KALMAN_RANGES, KalmanConfig
from gaze_control.core.estimation.parameter_estimation import ESTIMATOR_RANGES, ParameterEstimatorConfig
from gaze_control.core.estimation.rls import RLS_RANGES, ParameterBounds, RlsConfig
from gaze_control.core.model import PARAMETER_NAMES, AxisModel
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.limits import ENCODER
from gaze_msgs_py.parameters import ParameterSpec, Value, per_joint

_KALMAN_DEFAULTS = KalmanConfig(torque_constant=0.51)
_INITIAL = {"inertia": 0.035, "viscous_friction": 0.06, "spring": 0.2, "coulomb_friction": 0.18,
            "unbalance_torque": 0.15}
_LOWER = {"inertia": 0.002, "viscous_friction": 0.0, "spring": 0.0, "coulomb_friction": 0.0,
          "unbalance_torque": -2.0}
_UPPER = {"inertia": 0.5, "viscous_friction": 1.0, "spring": 5.0, "coulomb_friction": 2.0, "unbalance_torque": 2.0}


def _model_specs(prefix: str, defaults: Mapping[str, float], what: str) -> list[ParameterSpec]:
    return [ParameterSpec.ranged(f"{prefix}.{name}", defaults[name], f"{what} {name}", model.MODEL_RANGES[name])
            for name in PARAMETER_NAMES]


def _rls(name: str, default: Value, description: str) -> ParameterSpec:
    return ParameterSpec.ranged(name, default, description, RLS_RANGES[name])


def _estimator(name: str, default: Value, description: str) -> ParameterSpec:
    return ParameterSpec.ranged(name, default, description, ESTIMATOR_RANGES[name])


def _kalman(name: str, description: str) -> ParameterSpec:
    return ParameterSpec.ranged(name, getattr(_KALMAN_DEFAULTS, name), description, KALMAN_RANGES[name])


SAMPLE_TIME = ParameterSpec.ranged("sample_time", 0.001, "sample time T of the driver", model.SAMPLE_TIME,
                                   read_only=True)
DIAGNOSTICS_PERIOD = ParameterSpec("diagnostics_period", 0.5, "sim time between diagnostics", "s", 0.001, 60.0)
# 10 samples: the estimates move on a time scale of seconds, and a message fewer per sample is
# about a tenth of the loop's cost (gaze_control.tools.bench). Every node reads the same default.
PUBLISH_PERIOD = ParameterSpec("estimates_period", 10, "publish the parameter estimates every this many samples",
                               "samples", 1, 100000, read_only=True)
TORQUE_CONSTANT = ParameterSpec.ranged("torque_constant", 0.51, "k_m, motor torque constant (datasheet)",
                                       model.TORQUE_CONSTANT)
INITIAL_MODEL = _model_specs("initial", _INITIAL, "initial guess of")

PARAMETER_ESTIMATOR_AXIS = [
    TORQUE_CONSTANT,
    *INITIAL_MODEL,
    *_model_specs("lower", _LOWER, "lower bound of"),
    *_model_specs("upper", _UPPER, "upper bound of"),
    _rls("forgetting_factor", 0.998, "RLS exponential forgetting factor"),
    _rls("initial_covariance", 0.02, "RLS P0 = this * I (relative to output noise)"),
    _rls("max_covariance_trace", 0.1, "bound on trace(P) against wind-up (>= 5 * initial_covariance)"),
    _rls("convergence_tolerance", 0.01, "converged when std(J_hat)/J_hat is below this"),
    _rls("change_threshold", 3.0, "normalised a-priori error that declares a payload change"),
    _rls("change_window", 50, "updates averaged by the change detection"),
    _estimator("min_speed", 0.3, "update only while the axis moves at least this fast"),
    _estimator("summed_samples", 8, "consecutive samples of (7) summed into one RLS update, at least "
               "(more for a coarse or noisy encoder: 16 at 13 bits, 31 at 12)"),
    _estimator("outlier_gate", 8.0, "a single equation beyond this many residual std is refused"),
    _estimator("min_acceleration", 20.0, "update only on windows accelerating at least this much on average, "
               "so smooth pursuit keeps what saccades taught (0: every moving window); more for a coarse encoder"),
    *ENCODER,
]
# Set by gaze-bringup --respawn for an estimator started again next to a running controller: the
# dead one's estimates died with it, and at rest nothing would excite the new one off its guesses.
INITIAL_FROM_CONTROLLER = ParameterSpec(
    "initial_from_controller", False, "start each joint from the running controller's estimates (its "
    "estimate.* diagnostics) instead of the initial guesses: no sample is used and no estimate published "
    "before they come (or seed_timeout passes)", read_only=True)
# A few of the controller's diagnostics periods: its statuses come every 0.5 s of sim time.
SEED_TIMEOUT = ParameterSpec("seed_timeout", 3.0, "with initial_from_controller: wall time to wait for the "
                             "controller's estimates before starting from the initial guesses (a warning)", "s",
                             0.1, 60.0, read_only=True)
PARAMETER_ESTIMATOR_SCHEMA = [SAMPLE_TIME, PUBLISH_PERIOD, DIAGNOSTICS_PERIOD, INITIAL_FROM_CONTROLLER, SEED_TIMEOUT,
                              *per_joint(JOINTS, PARAMETER_ESTIMATOR_AXIS)]

STATE_ESTIMATOR_AXIS = [
    TORQUE_CONSTANT,
    *INITIAL_MODEL,
    *ENCODER,
    _kalman("measurement_noise", "position measurement noise std; 0: from encoder_counts and position_noise"),
    _kalman("innovation_window", "samples over which the innovations check the measurement noise"),
    ParameterSpec("innovation_warning_ratio", 3.0, "warn when the mean squared innovation exceeds its "
                  "expected variance this many times (measurement noise set too small)", "", 1.0, 1e6),
    _kalman("torque_noise", "white torque noise on the velocity"),
    _kalman("disturbance_noise", "white noise driving tau_d_ddot"),
    _kalman("coulomb_speed_threshold", "below this |phi_dot_hat| the Coulomb feedforward (9) is 0"),
    _kalman("innovation_gate", "outlier gate on the innovation"),
    _kalman("step_threshold", "GLR statistic that declares a step of tau_d (the torque-step test; 0: off)"),
    _kalman("max_rejected_samples", "gated samples in a row before the filter accepts the measurement again"),
    _kalman("gap_current_uncertainty", "std of the held current through missing samples"),
    _kalman("max_gap_samples", "a longer gap restarts the filter"),
]
STATE_ESTIMATOR_SCHEMA = [
    SAMPLE_TIME, DIAGNOSTICS_PERIOD,
    ParameterSpec("lockstep", False, "wait for the parameter estimates of each sample (deterministic loop)",
                  read_only=True),
    replace(PUBLISH_PERIOD, description="the parameter estimator's estimates_period (for lockstep pairing)"),
    *per_joint(JOINTS, STATE_ESTIMATOR_AXIS),
]


def _model(values: Mapping[str, Value], joint: str, prefix: str) -> AxisModel:
    return AxisModel(*(float(values[f"{joint}.{prefix}.{name}"]) for name in PARAMETER_NAMES))


def initial_model(values: Mapping[str, Value], joint: str) -> AxisModel:
    """The joint's initial guess of the model."""
    return _model(values, joint, "initial")


def parameter_estimator_config(values: Mapping[str, Value], joint: str) -> ParameterEstimatorConfig:
    """The core's config; ParameterValueError (naming the field) where values contradict each other."""
    v = {name: values[f"{joint}.{name}"] for name in
         ("torque_constant", "forgetting_factor", "initial_covariance", "max_covariance_trace",
          "convergence_tolerance", "change_threshold", "change_window", "min_speed", "summed_samples",
          "outlier_gate", "min_acceleration", "encoder_counts", "position_noise")}
    rls = RlsConfig(
        torque_constant=float(v["torque_constant"]),
        bounds=ParameterBounds(lower=_model(values, joint, "lower"), upper=_model(values, joint, "upper")),
        forgetting_factor=float(v["forgetting_factor"]),
        initial_covariance=float(v["initial_covariance"]),
        max_covariance_trace=float(v["max_covariance_trace"]),
        convergence_tolerance=float(v["convergence_tolerance"]),
        change_threshold=float(v["change_threshold"]),
        change_window=int(v["change_window"]),
    )
    return ParameterEstimatorConfig(initial_model=initial_model(values, joint), rls=rls,
                                    min_speed=float(v["min_speed"]), summed_samples=int(v["summed_samples"]),
                                    outlier_gate=float(v["outlier_gate"]),
                                    min_acceleration=float(v["min_acceleration"]),
                                    encoder_counts=int(v["encoder_counts"]), position_noise=float(v["position_noise"]))


def kalman_config(values: Mapping[str, Value], joint: str) -> KalmanConfig:
    """The joint's Kalman filter config; ParameterValueError names a bad field."""
    def number(name: str) -> float:
        return float(values[f"{joint}.{name}"])

    return KalmanConfig(
        torque_constant=number("torque_constant"),
        encoder_counts=int(values[f"{joint}.encoder_counts"]),
        position_noise=number("position_noise"),
        measurement_noise=number("measurement_noise"),
        torque_noise=number("torque_noise"),
        disturbance_noise=number("disturbance_noise"),
        coulomb_speed_threshold=number("coulomb_speed_threshold"),
        innovation_gate=number("innovation_gate"),
        step_threshold=number("step_threshold"),
        max_rejected_samples=int(values[f"{joint}.max_rejected_samples"]),
        gap_current_uncertainty=number("gap_current_uncertainty"),
        max_gap_samples=int(values[f"{joint}.max_gap_samples"]),
        innovation_window=int(values[f"{joint}.innovation_window"]),
    )


def check_parameter_estimator(values: Mapping[str, Value]) -> None:
    """The rules that span parameters of the parameter estimator (ParameterValueError)."""
    for joint in JOINTS:
        parameter_estimator_config(values, joint)


def check_state_estimator(values: Mapping[str, Value]) -> None:
    """The rules that span parameters of the state estimator (ParameterValueError)."""
    for joint in JOINTS:
        kalman_config(values, joint)
