"""Parameter schemas of the `parameter_estimator` and `state_estimator` nodes, and the core configs
built from their values (one place for names, units, ranges and the conversion into the cores)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import replace

from gaze_control.core.estimation.kalman import KalmanConfig
from gaze_control.core.estimation.parameter_estimation import ParameterEstimatorConfig
from gaze_control.core.estimation.rls import ParameterBounds, RlsConfig
from gaze_control.core.model import PARAMETER_NAMES, AxisModel
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.parameters import ParameterSpec, Value, per_joint

_UNITS = {"inertia": "kg m^2", "viscous_friction": "N m s/rad", "spring": "N m/rad",
          "coulomb_friction": "N m", "unbalance_torque": "N m"}
_INITIAL = {"inertia": 0.035, "viscous_friction": 0.06, "spring": 0.2, "coulomb_friction": 0.18,
            "unbalance_torque": 0.15}
_LOWER = {"inertia": 0.002, "viscous_friction": 0.0, "spring": 0.0, "coulomb_friction": 0.0,
          "unbalance_torque": -2.0}
_UPPER = {"inertia": 0.5, "viscous_friction": 1.0, "spring": 5.0, "coulomb_friction": 2.0, "unbalance_torque": 2.0}
_RANGE = {"inertia": (1e-6, 10.0), "viscous_friction": (0.0, 100.0), "spring": (0.0, 100.0),
          "coulomb_friction": (0.0, 100.0), "unbalance_torque": (-100.0, 100.0)}


def _model_specs(prefix: str, defaults: Mapping[str, float], what: str) -> list[ParameterSpec]:
    return [ParameterSpec(f"{prefix}.{name}", defaults[name], f"{what} {name}", _UNITS[name], *_RANGE[name])
            for name in PARAMETER_NAMES]


SAMPLE_TIME = ParameterSpec("sample_time", 0.001, "sample time T of the driver", "s", 1e-4, 0.1, read_only=True)
DIAGNOSTICS_PERIOD = ParameterSpec("diagnostics_period", 0.5, "sim time between diagnostics", "s", 0.001, 60.0)
# 10 samples: the estimates move on a time scale of seconds, and a message fewer per sample is
# about a tenth of the loop's cost (gaze_control.tools.bench). Every node reads the same default.
PUBLISH_PERIOD = ParameterSpec("estimates_period", 10, "publish the parameter estimates every this many samples",
                               "samples", 1, 100000, read_only=True)
TORQUE_CONSTANT = ParameterSpec("torque_constant", 0.51, "k_m, motor torque constant (datasheet)", "N m/A",
                                1e-6, 100.0)
INITIAL_MODEL = _model_specs("initial", _INITIAL, "initial guess of")

PARAMETER_ESTIMATOR_AXIS = [
    TORQUE_CONSTANT,
    *INITIAL_MODEL,
    *_model_specs("lower", _LOWER, "lower bound of"),
    *_model_specs("upper", _UPPER, "upper bound of"),
    ParameterSpec("forgetting_factor", 0.998, "RLS exponential forgetting factor", "", 0.9, 1.0),
    ParameterSpec("initial_covariance", 0.02, "RLS P0 = this * I (relative to output noise)", "", 1e-9, 1e6),
    ParameterSpec("max_covariance_trace", 0.1, "bound on trace(P) against wind-up (>= 5 * initial_covariance)",
                  "", 1e-9, 1e7),
    ParameterSpec("convergence_tolerance", 0.01, "converged when std(J_hat)/J_hat is below this", "", 1e-6, 0.99),
    ParameterSpec("change_threshold", 3.0, "normalised a-priori error that declares a payload change", "",
                  1.001, 24.9),
    ParameterSpec("change_window", 50, "updates averaged by the change detection", "updates", 1, 100000),
    ParameterSpec("min_speed", 0.3, "update only while the axis moves at least this fast", "rad/s", 1e-6, 100.0),
    ParameterSpec("summed_samples", 8, "consecutive samples of (7) summed into one RLS update", "samples", 1, 1000),
    ParameterSpec("outlier_gate", 8.0, "a single equation beyond this many residual std is refused", "std",
                  1.001, 1e6),
    ParameterSpec("min_acceleration", 20.0, "update only on windows accelerating at least this much on average, "
                  "so smooth pursuit keeps what saccades taught (0: every moving window)", "rad/s^2", 0.0, 1e4),
]
PARAMETER_ESTIMATOR_SCHEMA = [SAMPLE_TIME, PUBLISH_PERIOD, DIAGNOSTICS_PERIOD,
                              *per_joint(JOINTS, PARAMETER_ESTIMATOR_AXIS)]

_KALMAN_DEFAULTS = KalmanConfig(torque_constant=0.51)
STATE_ESTIMATOR_AXIS = [
    TORQUE_CONSTANT,
    *INITIAL_MODEL,
    ParameterSpec("measurement_noise", _KALMAN_DEFAULTS.measurement_noise, "position measurement noise std",
                  "rad", 1e-12, 1.0),
    ParameterSpec("torque_noise", _KALMAN_DEFAULTS.torque_noise, "white torque noise on the velocity",
                  "N m/sqrt(Hz)", 1e-9, 1e3),
    ParameterSpec("disturbance_noise", _KALMAN_DEFAULTS.disturbance_noise, "white noise driving tau_d_ddot",
                  "N m/s^2/sqrt(Hz)", 1e-9, 1e6),
    ParameterSpec("coulomb_speed_threshold", _KALMAN_DEFAULTS.coulomb_speed_threshold,
                  "below this |phi_dot_hat| the Coulomb feedforward (9) is 0", "rad/s", 1e-9, 100.0),
    ParameterSpec("innovation_gate", _KALMAN_DEFAULTS.innovation_gate, "outlier gate on the innovation",
                  "std", 1e-3, 1e3),
    ParameterSpec("max_rejected_samples", _KALMAN_DEFAULTS.max_rejected_samples,
                  "gated samples in a row before the filter accepts the measurement again", "samples", 1, 1000),
    ParameterSpec("gap_current_uncertainty", _KALMAN_DEFAULTS.gap_current_uncertainty,
                  "std of the held current through missing samples", "A", 1e-9, 1e3),
    ParameterSpec("max_gap_samples", _KALMAN_DEFAULTS.max_gap_samples,
                  "a longer gap restarts the filter", "samples", 1, 10**7),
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
    return _model(values, joint, "initial")


def parameter_estimator_config(values: Mapping[str, Value], joint: str) -> ParameterEstimatorConfig:
    """The core's config; ParameterValueError (naming the field) where values contradict each other."""
    v = {name: values[f"{joint}.{name}"] for name in
         ("torque_constant", "forgetting_factor", "initial_covariance", "max_covariance_trace",
          "convergence_tolerance", "change_threshold", "change_window", "min_speed", "summed_samples",
          "outlier_gate", "min_acceleration")}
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
                                    min_acceleration=float(v["min_acceleration"]))


def kalman_config(values: Mapping[str, Value], joint: str) -> KalmanConfig:
    names = ("torque_constant", "measurement_noise", "torque_noise", "disturbance_noise", "coulomb_speed_threshold",
             "innovation_gate", "max_rejected_samples", "gap_current_uncertainty", "max_gap_samples")
    return KalmanConfig(**{name: values[f"{joint}.{name}"] for name in names})


def check_parameter_estimator(values: Mapping[str, Value]) -> None:
    for joint in JOINTS:
        parameter_estimator_config(values, joint)


def check_state_estimator(values: Mapping[str, Value]) -> None:
    for joint in JOINTS:
        kalman_config(values, joint)
