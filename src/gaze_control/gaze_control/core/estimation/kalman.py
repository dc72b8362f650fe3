"""State estimation, section IV: a Kalman filter for (phi, phi_dot, tau_d, tau_d_dot) (ROS-free).

Per sample k the filter gets the driver's index k, the measured position phi_k, the current
applied over (t_{k-1}, t_k] and the latest model estimate. It predicts x_{k-1} -> x_k with that
current less the feedforward (9), u_bar = I - I_ff (13), through A, B rebuilt from J_hat, c_hat,
d_hat (16), then corrects with phi_k. tau_d collects what the feedforward misses (12), modelled as
a ramp, tau_d_ddot = 0 (14).

Discretisation: (16) is the forward-difference (Euler) form. Its position row omits the T^2/2
acceleration term, which biases the velocity by a T / 2 (0.1 rad/s at full current on the 3c
head): 1.2-1.8 % RMS velocity error over saccades on the reference plants. We add the
second-order terms of the exact zero-order-hold discretisation, A = I + F T + F^2 T^2 / 2 and
B = (I T + F T^2 / 2) G, the rest being O(T^3): 0.2-0.3 %.

Robustness: a missing position (NaN) or missing samples (a gap in the index) are bridged by
predictions, one per sample; during a gap the current is unknown, so it is held and its
uncertainty added to P (_bridge). An innovation beyond innovation_gate standard deviations is an
outlier: the sample only predicts. After max_rejected_samples outliers in a row the filter
accepts the measurement again, with the initial uncertainty added, since then the state, not the
sensor, is what went wrong.

Arithmetic: the per-sample predict and correct run on Python floats, with the structure of A
(rows 2 and 3 are the ramp of tau_d), B (zero below the velocity) and Q (two 2x2 blocks) written
out: on 4 states, numpy's per-call overhead was most of the cost (issue 9: 37 us a joint per
sample). P is kept as its upper triangle. Rare paths (gaps, restarts) use numpy.

Tried against issue 12 (not kept; item 1's quick sweep, tools.bench.sweep --estimated --seeds 4
--bits 12-14 --noise 2e-4, 34 of 144 failing as is): this filter on the true model while the
controller keeps the estimated one 29, so the model error in the filter costs about 5 of them;
tau_d's variance raised by (g k_m delta_u)^2 at each change of u_bar (a relative torque-gain
error g, i.e. J_hat off, jumps tau_d where the current switches) g = 0.02 / 0.05: 35 / 50;
coulomb_speed_threshold 0.005 / 0.02 / 0.15 / 0.3 / 1 rad/s: 43 / 36 / 33 / 34 / 37. For torque
steps (item 3), a CUSUM on the innovations inflating tau_d's variance: tools.bench.torque_steps.

Torque steps: a step of tau_d is declared by a likelihood-ratio test on the innovations of a second
filter with smaller process noise (step_detection.py), and both filters are told its size at once.
That filter (_TestFilter) runs as a full KalmanFilter until its gain converged, then at that gain
in plain floats on this filter's A and B, until a sample that is not plain (a gap, an outlier, a
step, the model moved by more than _RESOLVE_TOLERANCE) hands it back. The test's cost a sample:
12.6 us as two full filters, 6.4 us so (steady state, load 2-3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum
from functools import cached_property
from typing import NamedTuple

import numpy as np

from gaze_control.core.estimation.step_detection import Correction, Signature, StepDetector, TorqueStep, signature
from gaze_control.core.model import (
    ENCODER_COUNTS,
    POSITION_NOISE,
    SAMPLE_TIME,
    TORQUE_CONSTANT,
    AxisModel,
    disturbance_feedforward,
)
from gaze_msgs_py.ranges import Range, check_fields

__all__ = [
    "KALMAN_RANGES",
    "KalmanConfig",
    "KalmanStatus",
    "StateEstimate",
    "InnovationPower",
    "KalmanFilter",
    "discrete_model",
    "process_noise",
    "feedforward_current",
]

_STATES = 4  # phi, phi_dot, tau_d, tau_d_dot of (13); C = (1, 0, 0, 0) of (14)
# The test filter's gain is taken as converged when no entry moved by more than this share in a
# sample: its Riccati recursion converges by about 2 % a sample on the reference plants, so the gain
# is then within 1e-3 of its steady state (test_step_detection).
_CONVERGED = 2e-5
# It leaves the steady state when J, d T or c T moved by more than this relative to J since then
# (the entries of A's velocity row, relative to 1).
_RESOLVE_TOLERANCE = 1e-3
# P as its upper triangle, row by row: P00 P01 P02 P03 P11 P12 P13 P22 P23 P33.
_UPPER = np.triu_indices(_STATES)
Triangle = tuple[float, ...]  # 10 entries


def _triangle(matrix: np.ndarray) -> Triangle:
    """The upper triangle of a symmetric 4x4 matrix, as floats."""
    return tuple(matrix[_UPPER].tolist())


def _matrix(triangle: Triangle) -> np.ndarray:
    """The symmetric 4x4 matrix of an upper triangle."""
    upper = np.zeros((_STATES, _STATES))
    upper[_UPPER] = triangle
    return upper + np.triu(upper, 1).T


@dataclass(frozen=True)
class _Discrete:
    """A, B and Q of one model: the arrays, and the floats of their non-zero entries."""

    model: AxisModel
    a: np.ndarray
    b: np.ndarray
    # Rows 0 and 1 of A (A03 = 0); rows 2 and 3 are (0, 0, 1, T) and (0, 0, 0, 1).
    a_rows: tuple[float, ...]  # A00 A01 A02 A10 A11 A12 A13
    b_rows: tuple[float, ...]  # B0, B1; B2 = B3 = 0
    q: tuple[float, ...]  # Q00 Q01 Q11 Q22 Q23 Q33; the rest 0


@dataclass(frozen=True)
class KalmanConfig:
    """Noise model, gates and initial uncertainty of the filter; checked against KALMAN_RANGES."""

    torque_constant: float  # k_m [N m/A]
    # The encoder as the driver declares it: counts per revolution and the std of its noise
    # before quantisation [rad]. They give the measurement noise (measurement_std).
    encoder_counts: int = 2**17
    position_noise: float = 0.0
    # Std of the position measurement [rad] if > 0: overrides what the encoder gives.
    measurement_noise: float = 0.0
    # White torque noise on the velocity [N m/sqrt(Hz)]: what no state models, e.g. Coulomb
    # friction switching at a reversal a sample before the filter's sgn does.
    torque_noise: float = 0.02
    # White noise driving tau_d_ddot [N m/s^2/sqrt(Hz)]: how fast tau_d may bend; 5 takes a
    # step of external torque to within 10 % in ~60 ms on the reference plants.
    disturbance_noise: float = 5.0
    # Below this |phi_dot_hat| [rad/s] sgn in (9) is taken as 0: near rest it is noise, and a
    # stuck axis feels anything in [-tau_c, tau_c], which tau_d takes up.
    coulomb_speed_threshold: float = 0.05
    innovation_gate: float = 6.0  # standard deviations of the innovation
    max_rejected_samples: int = 3
    # Samples over which the innovations are averaged to check measurement_std (innovation_ratio).
    innovation_window: int = 1000
    # Std of the error of the held current during missing samples [A]: I_max / sqrt(3), a
    # current anywhere in [-I_max, I_max], for I_max = 10 A.
    gap_current_uncertainty: float = 5.8
    max_gap_samples: int = 500  # a longer gap restarts the filter at the next measurement
    initial_velocity_std: float = 1.0  # [rad/s]
    initial_disturbance_std: float = 1.0  # [N m]
    initial_disturbance_rate_std: float = 10.0  # [N m/s]
    # Torque steps (step_detection.py): the GLR statistic that declares a step of tau_d (0: no
    # test), the candidate onsets, the largest std of its size that is declared, the samples
    # after one before the next, those after one in which another of the same sign is taken
    # for a model error, and the test filter's noise densities (as torque_noise and
    # disturbance_noise). 12: a 1 N m step in the braking declared 2-3 samples after it, at 17 bits.
    step_threshold: float = 12.0
    step_window: int = 4  # [samples]
    step_max_std: float = 0.5  # [N m]
    step_blanking: int = 10  # [samples]
    step_repeat_window: int = 100  # [samples] after a step in which one of the same sign is a model error
    test_torque_noise: float = 0.005  # [N m/sqrt(Hz)]
    test_disturbance_noise: float = 1.0  # [N m/s^2/sqrt(Hz)]

    def __post_init__(self) -> None:
        check_fields(self, KALMAN_RANGES)

    @cached_property  # read at every correction; the config is frozen
    def encoder_std(self) -> float:
        """Std of the encoder reading [rad]: one count / sqrt(12) of quantisation plus the noise."""
        count = 2.0 * math.pi / self.encoder_counts
        return math.sqrt(count**2 / 12.0 + self.position_noise**2)

    @cached_property
    def measurement_std(self) -> float:
        """Std of the position measurement the filter uses [rad]: the override, else the encoder's."""
        return self.measurement_noise if self.measurement_noise > 0.0 else self.encoder_std

    def test_filter(self) -> KalmanConfig:
        """The config of the filter whose innovations the step test reads: smaller noise, no test of its own."""
        return replace(self, torque_noise=self.test_torque_noise, disturbance_noise=self.test_disturbance_noise,
                       step_threshold=0.0)


# The range of each field of KalmanConfig; the state estimator node's schema takes its ranges from here.
KALMAN_RANGES = {
    "torque_constant": TORQUE_CONSTANT,
    "encoder_counts": ENCODER_COUNTS,
    "position_noise": POSITION_NOISE,
    "measurement_noise": Range(0.0, 1.0, "rad"),  # 0: the encoder's (measurement_std)
    "torque_noise": Range(1e-9, 1e3, "N m/sqrt(Hz)"),
    "disturbance_noise": Range(1e-9, 1e6, "N m/s^2/sqrt(Hz)"),
    "coulomb_speed_threshold": Range(1e-9, 100.0, "rad/s"),
    "innovation_gate": Range(1e-3, 1e3, "std"),
    "max_rejected_samples": Range(1, 1000, "samples", integer=True),
    "gap_current_uncertainty": Range(1e-9, 1e3, "A"),
    "max_gap_samples": Range(1, 10**7, "samples", integer=True),
    "innovation_window": Range(1, 10**7, "samples", integer=True),
    "initial_velocity_std": Range(0.0, None, "rad/s", low_open=True),
    "initial_disturbance_std": Range(0.0, None, "N m", low_open=True),
    "initial_disturbance_rate_std": Range(0.0, None, "N m/s", low_open=True),
    "step_threshold": Range(0.0, 1e6, ""),  # 0: no step test
    "step_window": Range(1, 1000, "samples", integer=True),
    "step_max_std": Range(0.0, None, "N m", low_open=True),
    "step_blanking": Range(0, 10**6, "samples", integer=True),
    "step_repeat_window": Range(0, 10**6, "samples", integer=True),
    "test_torque_noise": Range(1e-9, 1e3, "N m/sqrt(Hz)"),
    "test_disturbance_noise": Range(1e-9, 1e6, "N m/s^2/sqrt(Hz)"),
}


class KalmanStatus(Enum):
    """What the filter did with a sample."""

    CORRECTED = "corrected"  # predicted and corrected with the measurement
    GATED = "gated"  # the measurement was an outlier: predicted only
    MISSING_POSITION = "missing_position"  # NaN/inf position: predicted only
    INITIALIZED = "initialized"  # (re)started at the measured position, at rest
    REPEATED_SAMPLE = "repeated_sample"  # index seen already: nothing changed
    OUT_OF_ORDER = "out_of_order"  # index older than the last one: ignored
    UNINITIALIZED = "uninitialized"  # no valid position and model yet: the state is all zeros


class StateEstimate(NamedTuple):  # not a frozen dataclass: two a sample, and a tuple is built 3x faster
    """The filter's estimate after one sample, with its diagnostics."""

    position: float  # phi_hat [rad]
    velocity: float  # phi_dot_hat [rad/s]
    disturbance_torque: float  # tau_d_hat [N m], positive when it brakes positive motion (12)
    disturbance_torque_rate: float  # [N m/s]
    status: KalmanStatus
    innovation: float  # phi_k - phi_hat_k|k-1 [rad]; 0 when not measured
    normalized_innovation: float  # innovation / its standard deviation
    predictions: int  # prediction steps this sample took (1, or 1 + missing samples)
    invalid_current: bool  # NaN/inf current: the last valid one was held
    invalid_model: bool  # NaN/inf or J <= 0: the last valid model was used

    @property
    def gated(self) -> bool:
        """The measurement was refused as an outlier."""
        return self.status is KalmanStatus.GATED


def discrete_model(model: AxisModel, *, torque_constant: float, sample_time: float) -> tuple[np.ndarray, np.ndarray]:
    """A, B of (16) from (14), with the second-order terms of the zero-order hold (docstring)."""
    inertia = model.inertia
    f = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-model.spring / inertia, -model.viscous_friction / inertia, -1.0 / inertia, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    g = np.array([0.0, torque_constant / inertia, 0.0, 0.0])
    half_step = 0.5 * sample_time * f
    a = np.eye(_STATES) + sample_time * f @ (np.eye(_STATES) + half_step)
    b = sample_time * (g + half_step @ g)
    return a, b


def feedforward_current(
    model: AxisModel, *, position: float, velocity: float, torque_constant: float, speed_threshold: float
) -> float:
    """I_ff of (9), with sgn(phi_dot) taken as 0 below speed_threshold."""
    direction = math.copysign(1.0, velocity) if abs(velocity) >= speed_threshold else 0.0
    return disturbance_feedforward(model, torque_constant, position, direction)


def _ramp_noise(density: float, sample_time: float) -> np.ndarray:
    """Discrete covariance of (x, x_dot) driven by white x_ddot of the given density."""
    t = sample_time
    return density**2 * np.array([[t**3 / 3.0, t**2 / 2.0], [t**2 / 2.0, t]])


def process_noise(config: KalmanConfig, inertia: float, sample_time: float) -> np.ndarray:
    """Q of (15): the torque noise on (phi, phi_dot), the disturbance noise on (tau_d, tau_d_dot)."""
    noise = np.zeros((_STATES, _STATES))
    noise[:2, :2] = _ramp_noise(config.torque_noise / inertia, sample_time)
    noise[2:, 2:] = _ramp_noise(config.disturbance_noise, sample_time)
    return noise


class _TestFilter:
    """The filter whose innovations the step test reads (module docstring).

    A KalmanFilter of the test noise (`full`) while its gain varies (after its start, a gap, an
    outlier, a step, a change of the model). Once converged, the same predict and correct at that
    gain in plain floats (`steady`), until a sample that is not plain hands the full filter back
    the state with the covariance it had converged to.
    """

    def __init__(self, config: KalmanConfig, sample_time: float) -> None:
        self.full = KalmanFilter(config.test_filter(), sample_time=sample_time)
        self.full._keeps_corrections = True  # its corrections are what the test reads
        self.config = self.full.config
        self.sample_time = sample_time
        self.steady = False
        self.signature: Signature | Correction | None = None  # the steady state's, or the last correction's
        self.innovation_variance = 0.0  # S of the last corrected sample
        # The steady-state gain, S, its gate and the corrected covariance, and the model they are of.
        self._gain: tuple[float, ...] = (0.0,) * _STATES
        self._gate = 0.0  # [rad] on the innovation
        self._posterior: Triangle = (0.0,) * 10
        self._s = 0.0
        self._solved_for: AxisModel | None = None
        self._last_gain: tuple[float, ...] = (0.0,) * _STATES  # of the full filter, at its last correction
        # While steady: the state, the last sample, its current and the model last seen.
        self._state = [0.0] * _STATES
        self._index = 0
        self._current = 0.0
        self._discrete: _Discrete | None = None

    def step(self, index: int, position: float, applied_current: float, model: AxisModel,
             discrete: _Discrete | None, current: float) -> float | None:
        """One sample (as KalmanFilter.step), `discrete` and `current` the corrected filter's; nu if corrected."""
        if self.steady and discrete is not None and index == self._index + 1 and math.isfinite(position):
            if discrete is not self._discrete:
                self._discrete = discrete
                if self._moved(discrete.model):  # the full filter converges to the new steady state
                    self._full_step(index, position, applied_current, model)
                    return None  # the gain no longer constant: the candidates are forgotten
            innovation = self._advance(discrete, current, position)
            if innovation is not None:
                self._index, self._current = index, current
                self.innovation_variance = self._s
                return innovation
        return self._full_step(index, position, applied_current, model)

    def add_step(self, size: float, variance: float, error: tuple[float, ...]) -> None:
        """A declared step: to the full filter, whose covariance it changes."""
        self._hand_over()
        self.full._add_step(size, variance, error)

    def _advance(self, discrete: _Discrete, current: float, position: float) -> float | None:
        """Predict x = A x + B u_bar, nu = phi - C x, x += K nu at the steady-state gain; None for an outlier."""
        a00, a01, a02, a10, a11, a12, a13 = discrete.a_rows
        b0, b1 = discrete.b_rows
        x0, x1, x2, x3 = self._state
        cfg = self.config
        u = current - feedforward_current(discrete.model, position=x0, velocity=x1, torque_constant=cfg.torque_constant,
                                          speed_threshold=cfg.coulomb_speed_threshold)
        predicted0 = a00 * x0 + a01 * x1 + a02 * x2 + b0 * u
        innovation = position - predicted0
        if not abs(innovation) <= self._gate:
            return None
        k0, k1, k2, k3 = self._gain
        self._state = [predicted0 + k0 * innovation,
                       a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3 + b1 * u + k1 * innovation,
                       x2 + self.sample_time * x3 + k2 * innovation,
                       x3 + k3 * innovation]
        return innovation

    def _full_step(self, index: int, position: float, applied_current: float, model: AxisModel) -> float | None:
        self._hand_over()
        full = self.full
        full.step(index, position, applied_current, model)
        correction = full._correction
        if correction is None:
            return None
        self.innovation_variance = correction.innovation_variance
        gain, last = correction.gain, self._last_gain
        self.signature = correction
        self._last_gain = gain
        if all(abs(k - k_last) <= _CONVERGED * abs(k) for k, k_last in zip(gain, last, strict=True)):
            assert full._discrete is not None
            cfg, s = self.config, correction.innovation_variance
            self._gain, self._posterior, self._solved_for = gain, full._covariance, full._discrete.model
            self._s, self._gate = s, cfg.innovation_gate * math.sqrt(s)
            self.signature = signature(correction.a_rows, self.sample_time, gain, cfg.step_window)
            self.steady, self._state, self._index, self._current = True, list(full._state), index, full._current
        return correction.innovation

    def _hand_over(self) -> None:
        """The steady state to the full filter, with the steady-state covariance."""
        if self.steady:
            full = self.full
            full._state, full._covariance = list(self._state), self._posterior
            full._last_index, full._current, full._rejected_in_row = self._index, self._current, 0
            self.steady = False

    def _moved(self, model: AxisModel) -> bool:
        solved = self._solved_for
        if solved is None:
            return True
        t, inertia = self.sample_time, solved.inertia
        return (abs(model.inertia - inertia) > _RESOLVE_TOLERANCE * inertia
                or abs(model.viscous_friction - solved.viscous_friction) * t > _RESOLVE_TOLERANCE * inertia
                or abs(model.spring - solved.spring) * t > _RESOLVE_TOLERANCE * inertia)


class InnovationPower:
    """Exponential averages of the squared innovation and of its variance expected by the filter.

    Their ratio tests measurement_std online: with too small a measurement noise the filter trusts
    each reading, P stays small and the innovations exceed their predicted spread many times over
    (a 14-bit encoder taken for 17 bits: about 60x). Gated samples count as at the gate, so that a
    glitch weighs no more than an outlier; their share is kept too, since with too small a noise
    many samples are gated (a 14-bit encoder with 1e-4 rad of noise taken for 17 bits: 40 %).
    """

    def __init__(self, window: int) -> None:
        self._weight = 1.0 / window
        self._window = window
        self._count = 0
        self._observed = 0.0
        self._expected = 0.0
        self._gated = 0.0

    def add(self, squared_innovation: float, expected_variance: float, *, gated: bool = False) -> None:
        """One measured sample: nu^2 [rad^2], its variance P_00 + R expected by the filter, gated or not."""
        self._count += 1
        self._observed += self._weight * (squared_innovation - self._observed)
        self._expected += self._weight * (expected_variance - self._expected)
        self._gated += self._weight * (float(gated) - self._gated)

    @property
    def gated_share(self) -> float:
        """Share of the recent samples gated as outliers; NaN until `window` samples were added."""
        return self._gated if self._count >= self._window else math.nan

    @property
    def ratio(self) -> float:
        """Observed over expected innovation power; NaN until `window` samples were added."""
        if self._count < self._window or self._expected <= 0.0:
            return math.nan
        return self._observed / self._expected


class KalmanFilter:
    """The state estimator of one axis: `step` once per driver sample (module docstring)."""

    def __init__(self, config: KalmanConfig, *, sample_time: float) -> None:
        SAMPLE_TIME.check("sample_time", sample_time)
        self.config = config
        self.sample_time = sample_time
        self._state = [0.0] * _STATES
        self._covariance: Triangle = (0.0,) * 10
        self._initialized = False
        self._last_index: int | None = None
        self._model: AxisModel | None = None
        self._current = 0.0  # last valid applied current, held through gaps
        self._rejected_in_row = 0
        self._innovation_power = InnovationPower(config.innovation_window)
        self._invalid_current = self._invalid_model = False  # of the present sample, for _estimate
        self._last_estimate = self._estimate(KalmanStatus.UNINITIALIZED)
        # A, B and Q of the model last used: estimates change slowly, most samples reuse them.
        self._discrete: _Discrete | None = None
        self._correction: Correction | None = None  # of the present sample, for the step test
        self._test_filter = _TestFilter(config, sample_time) if config.step_threshold > 0.0 else None
        # Whether _update keeps its Correction: only the step test reads it (this filter's and the
        # test filter's own full filter, _TestFilter), so without one a sample builds none.
        self._keeps_corrections = self._test_filter is not None
        self._steps = StepDetector(config.step_threshold, config.step_window, config.step_max_std,
                                   config.step_blanking, config.step_repeat_window)
        self.last_step: TorqueStep | None = None  # the last step of tau_d declared
        self.detected_steps = 0

    @property
    def innovation_ratio(self) -> float:
        """Mean squared innovation over the variance the filter expects; NaN until a window is full.

        About 1 when measurement_std is right, far above when the sensor is noisier than assumed.
        """
        return self._innovation_power.ratio

    @property
    def gated_share(self) -> float:
        """Share of the recent measurements gated as outliers (about 0 when the noise is right)."""
        return self._innovation_power.gated_share

    def step(self, index: int, position: float, applied_current: float, model: AxisModel) -> StateEstimate:
        """One driver sample: index k, phi_k [rad], current over (t_{k-1}, t_k] [A], model estimate."""
        if self._last_index is not None and index <= self._last_index:
            status = KalmanStatus.REPEATED_SAMPLE if index == self._last_index else KalmanStatus.OUT_OF_ORDER
            return self._last_estimate._replace(status=status, innovation=0.0, normalized_innovation=0.0,
                                                predictions=0)
        self._invalid_model = not self._accept_model(model)
        self._invalid_current = not math.isfinite(applied_current)
        current = self._current if self._invalid_current else applied_current
        gap = 0 if self._last_index is None else index - self._last_index - 1
        self._last_index = index
        self._correction = None
        estimate = self._advance(gap, position, current)
        self._current = current
        if self._test_filter is not None:
            estimate = self._test_for_step(estimate, index, position, applied_current, model)
        self._last_estimate = estimate
        return estimate

    def _test_for_step(self, estimate: StateEstimate, index: int, position: float, applied_current: float,
                       model: AxisModel) -> StateEstimate:
        """The step test on a sample both filters corrected; a declared step corrects both (step_detection)."""
        test_filter = self._test_filter
        assert test_filter is not None
        innovation = test_filter.step(index, position, applied_current, model, self._discrete, self._current)
        if self._correction is None or innovation is None or test_filter.signature is None or estimate.predictions != 1:
            self._steps.reset()  # a gap, an outlier or a restart: the signatures no longer hold
            return estimate
        step = self._steps.update(innovation, test_filter.innovation_variance, test_filter.signature, self._correction)
        if step is None:
            return estimate
        test_filter.add_step(step.size, step.variance, step.test_error)
        self._add_step(step.size, step.variance, step.estimate_error)
        self.last_step = step
        self.detected_steps += 1
        return self._estimate(estimate.status, estimate.innovation, estimate.normalized_innovation,
                              estimate.predictions)

    def _add_step(self, size: float, variance: float, error: tuple[float, ...]) -> None:
        """The step's effect on the state and its uncertainty: x += mu e, P += var(mu) e e'."""
        self._state = [x + size * e for x, e in zip(self._state, error, strict=True)]
        direction = np.array(error)
        self._covariance = _triangle(_matrix(self._covariance) + variance * np.outer(direction, direction))

    def _accept_model(self, model: AxisModel) -> bool:
        if not model.is_valid():
            return False
        self._model = model
        return True

    def _advance(self, gap: int, position: float, current: float) -> StateEstimate:
        measured = math.isfinite(position)
        if self._model is None or (not self._initialized and not measured):
            return self._estimate(KalmanStatus.UNINITIALIZED)
        if gap > self.config.max_gap_samples and not measured:
            self._initialized = False
            self._state = [0.0] * _STATES
            return self._estimate(KalmanStatus.UNINITIALIZED)
        if not self._initialized or gap > self.config.max_gap_samples:
            self._initialize(position)
            return self._estimate(KalmanStatus.INITIALIZED)
        if gap > 0:
            self._bridge(gap)
        self._predict(current)
        if not measured:
            return self._estimate(KalmanStatus.MISSING_POSITION, predictions=gap + 1)
        return self._correct(position, predictions=gap + 1)

    def _initialize(self, position: float) -> None:
        self._state = [position, 0.0, 0.0, 0.0]
        self._covariance = self._initial_covariance()
        self._initialized = True
        self._rejected_in_row = 0

    def _initial_covariance(self) -> Triangle:
        cfg = self.config
        stds = (cfg.measurement_std, cfg.initial_velocity_std, cfg.initial_disturbance_std,
                cfg.initial_disturbance_rate_std)
        return _triangle(np.diag(np.square(stds)))

    def _bridge(self, gap: int) -> None:
        """Predict through missing samples with the last current held.

        The current really applied is unknown but, like any drive command, not white noise: we
        model its error over the gap as an offset plus a ramp (a switch halfway, say), each of
        std gap_current_uncertainty. Their responses g = sum A^j B w_j add sigma_u^2 g g' to P;
        two of them leave position and velocity both uncertain after the first measurement, so
        the next few measurements correct the velocity instead of being gated as outliers.
        """
        offset_response = np.zeros(_STATES)
        ramp_response = np.zeros(_STATES)
        for j in range(gap):
            a, b = self._predict(self._current)
            offset_response = a @ offset_response + b
            ramp_response = a @ ramp_response + b * (2.0 * (j + 0.5) / gap - 1.0)
        responses = np.outer(offset_response, offset_response) + np.outer(ramp_response, ramp_response)
        self._covariance = _triangle(_matrix(self._covariance) + self.config.gap_current_uncertainty**2 * responses)

    def _predict(self, current: float) -> tuple[np.ndarray, np.ndarray]:
        """x_k|k-1 = A x + B u_bar, u_bar = I - I_ff (9), (13), (15); P = A P A' + Q; returns A, B."""
        assert self._model is not None
        cfg, model = self.config, self._model
        discrete = self._discretized(model)
        a00, a01, a02, a10, a11, a12, a13 = discrete.a_rows
        b0, b1 = discrete.b_rows
        q00, q01, q11, q22, q23, q33 = discrete.q
        t = self.sample_time
        x0, x1, x2, x3 = self._state
        u = current - feedforward_current(model, position=x0, velocity=x1, torque_constant=cfg.torque_constant,
                                          speed_threshold=cfg.coulomb_speed_threshold)
        state = [a00 * x0 + a01 * x1 + a02 * x2 + b0 * u,
                 a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3 + b1 * u,
                 x2 + t * x3,
                 x3]
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = self._covariance
        # M = A P, the entries of it that A P A' needs.
        m00 = a00 * p00 + a01 * p01 + a02 * p02
        m01 = a00 * p01 + a01 * p11 + a02 * p12
        m02 = a00 * p02 + a01 * p12 + a02 * p22
        m03 = a00 * p03 + a01 * p13 + a02 * p23
        m10 = a10 * p00 + a11 * p01 + a12 * p02 + a13 * p03
        m11 = a10 * p01 + a11 * p11 + a12 * p12 + a13 * p13
        m12 = a10 * p02 + a11 * p12 + a12 * p22 + a13 * p23
        m13 = a10 * p03 + a11 * p13 + a12 * p23 + a13 * p33
        m23 = p23 + t * p33
        covariance = (m00 * a00 + m01 * a01 + m02 * a02 + q00,
                      m00 * a10 + m01 * a11 + m02 * a12 + m03 * a13 + q01,
                      m02 + t * m03,
                      m03,
                      m10 * a10 + m11 * a11 + m12 * a12 + m13 * a13 + q11,
                      m12 + t * m13,
                      m13,
                      p22 + t * p23 + t * m23 + q22,
                      m23 + q23,
                      p33 + q33)
        # One sum is non-finite when any term is (an overflow of the sum itself needs values near 1e308).
        if math.isfinite(sum(state) + sum(covariance)):
            self._state, self._covariance = state, covariance
        return discrete.a, discrete.b

    def _discretized(self, model: AxisModel) -> _Discrete:
        """A, B of (16) and the process noise for `model`, computed once per distinct model."""
        if self._discrete is None or (self._discrete.model is not model and self._discrete.model != model):
            a, b = discrete_model(model, torque_constant=self.config.torque_constant, sample_time=self.sample_time)
            q = process_noise(self.config, model.inertia, self.sample_time)
            self._discrete = _Discrete(model, a, b, (*a[0, :3].tolist(), *a[1].tolist()), tuple(b[:2].tolist()),
                                       tuple(q[[0, 0, 1, 2, 2, 3], [0, 1, 1, 2, 3, 3]].tolist()))
        return self._discrete

    def _correct(self, position: float, *, predictions: int) -> StateEstimate:
        innovation = position - self._state[0]
        innovation_variance = self._covariance[0] + self.config.measurement_std**2
        normalized = innovation / math.sqrt(innovation_variance)
        if abs(normalized) > self.config.innovation_gate:
            # Clipped at the gate, so that a glitch weighs like an outlier, not like its size.
            self._innovation_power.add(self.config.innovation_gate**2 * innovation_variance, innovation_variance,
                                       gated=True)
            if self._rejected_in_row < self.config.max_rejected_samples:
                self._rejected_in_row += 1
                return self._estimate(KalmanStatus.GATED, innovation, normalized, predictions)
            # Outliers in a row: the state is off, not the sensor. Re-acquire with the initial
            # uncertainty rather than creep towards the measurements with the small gain of P.
            self._covariance = _triangle(_matrix(self._covariance) + _matrix(self._initial_covariance()))
            innovation_variance = self._covariance[0] + self.config.measurement_std**2
        else:
            self._innovation_power.add(innovation**2, innovation_variance)
        self._rejected_in_row = 0
        self._update(innovation, innovation_variance)
        return self._estimate(KalmanStatus.CORRECTED, innovation, normalized, predictions)

    def _update(self, innovation: float, innovation_variance: float) -> None:
        """The correction: x += K nu, P -= K P[0, :], K = P[:, 0] / S (C = (1, 0, 0, 0))."""
        p00, p01, p02, p03, p11, p12, p13, p22, p23, p33 = self._covariance
        s = innovation_variance
        k0, k1, k2, k3 = p00 / s, p01 / s, p02 / s, p03 / s
        if self._keeps_corrections:
            assert self._discrete is not None
            self._correction = Correction(self._discrete.a_rows, self.sample_time, (k0, k1, k2, k3), innovation, s)
        x0, x1, x2, x3 = self._state
        self._state = [x0 + k0 * innovation, x1 + k1 * innovation, x2 + k2 * innovation, x3 + k3 * innovation]
        self._covariance = (p00 - k0 * p00, p01 - k0 * p01, p02 - k0 * p02, p03 - k0 * p03,
                            p11 - k1 * p01, p12 - k1 * p02, p13 - k1 * p03,
                            p22 - k2 * p02, p23 - k2 * p03,
                            p33 - k3 * p03)

    def _estimate(
        self, status: KalmanStatus, innovation: float = 0.0, normalized: float = 0.0, predictions: int = 0
    ) -> StateEstimate:
        position, velocity, disturbance, disturbance_rate = self._state
        # In field order, not by keyword: a NamedTuple's keywords took 4.1 against 1.5 us (two a sample).
        return StateEstimate(position, velocity, disturbance, disturbance_rate, status, innovation, normalized,
                             predictions, self._invalid_current, self._invalid_model)
