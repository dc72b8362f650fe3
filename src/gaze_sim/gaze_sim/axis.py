"""One simulated motor/encoder axis as a driver sees it, sample by sample (ROS-free).

What the plant of eq. (5) does not model but a real drive does: current saturation, an actuation
delay of whole samples, position limits that cut current pushing further out, hard end stops at
those limits (the axis stops there, whatever the current), and an encoder that quantises (plus
optional Gaussian noise). The node and the closed-loop tests run this same class.

Timing, per sample k at t_k = k * T:
  measure()          -> encoder reading of phi(t_k)
  advance(command_k) -> the current applied over (t_k, t_k+1] is command_{k-delay}, saturated and
                        limit-cut; the plant is integrated over the interval; that applied
                        current is returned (the driver reports it with sample k+1).
"""

from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, replace
from functools import cached_property
from typing import TypedDict, Unpack

from gaze_sim.plant import AxisPlant, PlantParameters


@dataclass(frozen=True)
class AxisConfig:
    """One axis of the simulated head: its plant, current limit, encoder, noise and position limits."""

    plant: PlantParameters
    max_current: float  # I_max [A]
    encoder_counts: int  # counts per revolution
    position_noise: float  # std of the measurement noise [rad], before quantisation
    lower_limit: float  # [rad]
    upper_limit: float  # [rad]

    @cached_property  # read twice a sample by SimulatedAxis
    def encoder_resolution(self) -> float:
        """One encoder count [rad]."""
        return 2.0 * math.pi / self.encoder_counts

    def with_changes(self, **changes: Unpack[AxisChanges]) -> AxisConfig:
        """A copy with the named fields changed."""
        return replace(self, **changes)


class AxisChanges(TypedDict, total=False):
    """The fields of an AxisConfig that `with_changes` may replace, each with its type."""

    plant: PlantParameters
    max_current: float
    encoder_counts: int
    position_noise: float
    lower_limit: float
    upper_limit: float


def saturate(current: float, max_current: float) -> float:
    """The current clipped to [-max_current, max_current]."""
    return max(-max_current, min(max_current, current))


def limit_cut(current: float, position: float, lower_limit: float, upper_limit: float) -> float:
    """Zero a current that pushes the axis further beyond a position limit."""
    if (position >= upper_limit and current > 0.0) or (position <= lower_limit and current < 0.0):
        return 0.0
    return current


class SimulatedAxis:
    """One simulated joint: delay line, saturation, limit cut, the plant of eq. (5) and the encoder."""

    def __init__(
        self,
        config: AxisConfig,
        *,
        sample_time: float,
        delay_samples: int = 1,
        seed: int = 0,
        position: float = 0.0,
        substeps: int = 4,
    ) -> None:
        if sample_time <= 0.0:
            raise ValueError(f"sample_time must be > 0 s, got {sample_time}")
        if delay_samples < 0:
            raise ValueError(f"delay_samples must be >= 0, got {delay_samples}")
        self.config = config
        self.sample_time = sample_time
        self._plant = AxisPlant(config.plant, position=position, substeps=substeps)
        self._pending: deque[float] = deque([0.0] * delay_samples)
        self._rng = random.Random(seed)
        self.applied_current = 0.0  # over the last interval
        self.saturated = False  # the last applied current was clipped to max_current
        self.limit_active = False  # the last applied current was cut by a position limit
        self.end_stop_hit = False  # the axis ran into an end stop over the last interval
        self._last_measurement = self.measure()

    @property
    def position(self) -> float:
        """True position [rad] (for tests and ground truth; a driver only has measure())."""
        return self._plant.position

    @property
    def velocity(self) -> float:
        """True velocity [rad/s]."""
        return self._plant.velocity

    def reconfigure(self, config: AxisConfig) -> None:
        """New parameters (a camera swap), effective from the next advance()."""
        self.config = config
        self._plant.parameters = config.plant

    def measure(self) -> float:
        """Encoder reading of the present position: noise, then quantisation to whole counts."""
        noisy = self._plant.position
        if self.config.position_noise > 0.0:
            noisy += self._rng.gauss(0.0, self.config.position_noise)
        q = self.config.encoder_resolution
        self._last_measurement = round(noisy / q) * q
        return self._last_measurement

    def advance(self, command: float) -> float:
        """Queue `command` [A], apply the one due now over one sample; return the applied current."""
        self._pending.append(command)
        return self.apply(self._pending.popleft())

    def apply(self, due: float) -> float:
        """Apply `due` [A] over one sample, bypassing the delay line (the caller chose it by stamp)."""
        due = due if math.isfinite(due) else 0.0
        cfg = self.config
        clipped = saturate(due, cfg.max_current)
        # An axis at a stop reads within half a count of the limit: that counts as at the limit.
        margin = 0.5 * cfg.encoder_resolution
        applied = limit_cut(clipped, self._last_measurement, cfg.lower_limit + margin, cfg.upper_limit - margin)
        self.saturated = clipped != due
        self.limit_active = applied != clipped
        self._plant.step(applied, self.sample_time)
        self.end_stop_hit = self._end_stop()
        self.applied_current = applied
        return applied

    def _end_stop(self) -> bool:
        """A hard stop at each position limit: an axis that reached it rests there (an inelastic hit)."""
        plant, cfg = self._plant, self.config
        stopped_at = min(max(plant.position, cfg.lower_limit), cfg.upper_limit)
        if stopped_at == plant.position:
            return False
        plant.position, plant.velocity = stopped_at, 0.0
        return True

    def clear_pending(self) -> None:
        """Drop queued commands (shutdown, timeout): nothing already sent may act later."""
        self._pending = deque([0.0] * len(self._pending))
