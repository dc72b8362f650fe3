"""Motion of a visual target in joint space, from detections at frame rate (ROS-free).

A detection gives the gaze direction (pan, tilt) [rad] that centres the object, at the capture
time of its image. Per joint a constant-velocity Kalman filter (white-acceleration model,
state x = (phi_ref, phi_dot_ref)) turns these into the position-plus-rate target the controller
follows between frames. A detection farther than `gate` from the prediction, or the first one
after `lost_after` without any, is a new object: the filter restarts there at rest, so the head
makes a saccade to it rather than a pursuit. While the innovations are larger than the filter
expects (a running mean of the normalised innovation squared above 1), the target accelerates more
than q allows and q is raised by that factor, up to `max_adaptation` (adaptive process noise).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gaze_msgs_py.errors import GazeError, ParameterValueError

__all__ = ["TargetMotionConfig", "TargetMotionEstimate", "TargetMotionEstimator", "TargetMotionError"]


_NIS_WEIGHT = 0.2  # of the newest detection in the running mean of the NIS (about 5 frames)


class TargetMotionError(GazeError, ValueError):
    """A detection the estimator cannot use (not finite, or older than the last one)."""


@dataclass(frozen=True)
class TargetMotionConfig:
    """Tuning; every value is checked on construction."""

    # q: spectral density of the target's angular acceleration [rad^2/s^3]. Small q smooths 0.5 px of
    # tele noise at 30 Hz (q T^3 ~ r) at the price of lag on accelerating targets, which the adaptation
    # below takes back; measured in the visual-pursuit experiment (3c, before the adaptation): sweep at
    # 20 deg/s 1.4 px RMS with 1e-3, 2.2 px with 1e-2, 2.9 px with 2.
    acceleration_density: float = 1e-3
    gate: float = math.radians(2.0)  # innovation [rad] beyond which a detection is a new object
    lost_after: float = 0.3  # [s] without detections: the next one is a new object
    max_adaptation: float = 100.0  # q is raised up to this factor while the innovations are too large
    initial_rate_std: float = 1.0  # [rad/s] uncertainty of the rate of a new object

    def __post_init__(self) -> None:
        for name in ("acceleration_density", "gate", "lost_after", "initial_rate_std"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterValueError(f"{name} = {value}; allowed: a finite number > 0")
        if not (math.isfinite(self.max_adaptation) and self.max_adaptation >= 1.0):
            raise ParameterValueError(f"max_adaptation = {self.max_adaptation}; allowed: a finite number >= 1")


@dataclass(frozen=True)
class TargetMotionEstimate:
    """The filtered target at the detection's capture time."""

    stamp: float  # [s] capture time
    position: tuple[float, float]  # (pan, tilt) [rad]
    rate: tuple[float, float]  # [rad/s]
    new_object: bool  # this detection restarted the filter (first, gated out, or after a loss)
    innovation: float  # [rad] distance of the detection from the prediction (0 for a new object)


class TargetMotionEstimator:
    """Two decoupled constant-velocity Kalman filters, pan and tilt, sharing one gate."""

    def __init__(self, config: TargetMotionConfig | None = None) -> None:
        self.config = config or TargetMotionConfig()
        self._stamp: float | None = None
        self._x = np.zeros((2, 2))  # row per joint: (position, rate)
        self._p = np.zeros((2, 2, 2))  # covariance per joint
        self._nis = np.ones(2)  # running mean of the normalised innovation squared, per joint (1 if the model fits)

    def reset(self) -> None:
        """Forget the object: the next detection is a new one."""
        self._stamp = None

    def update(self, stamp: float, direction: tuple[float, float], measurement_std: float) -> TargetMotionEstimate:
        """Fuse the detection `direction` (pan, tilt) [rad] captured at `stamp` [s]; noise std [rad]."""
        z = np.asarray(direction, dtype=float)
        if z.shape != (2,) or not np.all(np.isfinite(z)) or not math.isfinite(stamp):
            raise TargetMotionError(f"detection at {stamp} s with direction {direction}: allowed: finite numbers")
        if not (math.isfinite(measurement_std) and measurement_std > 0.0):
            raise TargetMotionError(f"measurement_std = {measurement_std} rad; allowed: a finite number > 0")
        r = measurement_std**2
        if self._stamp is not None and stamp < self._stamp:
            raise TargetMotionError(f"detection at {stamp:.6f} s is older than the last one ({self._stamp:.6f} s)")
        if self._stamp is None or stamp - self._stamp > self.config.lost_after:
            return self._restart(stamp, z, r)
        dt = stamp - self._stamp
        f = np.array([[1.0, dt], [0.0, 1.0]])
        # Adaptive process noise (after Mehra): while the innovations are larger than the filter
        # expects, the target accelerates more than q allows; q is raised by their mean excess.
        scale = np.clip(self._nis, 1.0, self.config.max_adaptation)
        q = self.config.acceleration_density * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
        predicted_x = self._x @ f.T
        predicted_p = f @ self._p @ f.T + scale[:, None, None] * q
        innovation = z - predicted_x[:, 0]
        distance = float(np.hypot(*innovation))
        if distance > self.config.gate:
            return self._restart(stamp, z, r)
        for joint in range(2):
            p = predicted_p[joint]
            s = p[0, 0] + r  # innovation variance, H = (1, 0)
            self._nis[joint] = (1.0 - _NIS_WEIGHT) * self._nis[joint] + _NIS_WEIGHT * innovation[joint] ** 2 / s
            gain = p[:, 0] / s
            self._x[joint] = predicted_x[joint] + gain * innovation[joint]
            self._p[joint] = p - np.outer(gain, p[0, :])
        self._stamp = stamp
        return self._estimate(False, distance)

    def _restart(self, stamp: float, z: np.ndarray, r: float) -> TargetMotionEstimate:
        self._stamp = stamp
        self._x = np.column_stack([z, np.zeros(2)])
        self._p = np.array([np.diag([r, self.config.initial_rate_std**2])] * 2)
        self._nis = np.ones(2)
        return self._estimate(True, 0.0)

    def _estimate(self, new_object: bool, innovation: float) -> TargetMotionEstimate:
        assert self._stamp is not None
        return TargetMotionEstimate(self._stamp, (float(self._x[0, 0]), float(self._x[1, 0])),
                                    (float(self._x[0, 1]), float(self._x[1, 1])), new_object, innovation)
