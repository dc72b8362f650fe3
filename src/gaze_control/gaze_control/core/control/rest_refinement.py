"""Where a resting axis sits within its encoder's counts, and the pulse that moves it to its aim (ROS-free).

An axis that comes to rest is stuck by static friction wherever the landing left it, and a
noisy encoder (noise sigma before quantisation to counts q) then reads it, sample after sample,
as a spread of counts whose mean is a smooth function of the true position: averaged over n
samples the readings place the axis far more finely than one reading does once sigma is a
sizeable share of q (13 bits with 2e-4 rad: sigma = 0.26 q, and 20 samples place an axis on a
count boundary within 0.07 q). The Kalman filter's position follows the readings with a DC gain
of 1, so the mean of its estimates over the window stands for the mean of the readings.
`rest_offset` says how far the axis sits from its aim when the readings rule the aim out;
`pulse_current` is the one-sample current pulse, beyond the current that holds the axis, after
which Coulomb friction alone (the model's tau_c) stops the axis that far on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from gaze_control.core.encoder import ReadableSpan
from gaze_control.core.model import AxisModel

__all__ = ["Pulse", "RestRefinement", "pulse_current", "reading_moments", "rest_offset"]

_SPREAD = 6.0  # [sigma] counts farther than this from the position are never read
_BISECTIONS = 20
# Noise [counts] from which the mean reading follows the position closely: its ripple about the
# position, the staircase's first harmonic, is exp(-2 pi^2 sigma^2 / q^2) q / pi: 0.09 q at 0.25 q,
# 0.23 q at 0.13 q (12 bits with 2e-4 rad), where averaging a resting axis' readings says little
# and zeroing the hold's velocity let an axis still creeping on within its count go on (sweep.py).
_DITHER = 0.25


def reading_moments(position: float, count: float, noise: float) -> tuple[float, float]:
    """Mean [rad] and variance [rad^2] of the reading of an axis at `position`: noise `noise` [rad], then counts.

    The reading is k `count` with probability Phi(((k + 1/2) q - x) / sigma) - Phi(((k - 1/2) q - x) / sigma).
    """
    if noise >= count:  # the staircase is smoothed out: within 1e-6 q of the position
        return position, noise**2 + count**2 / 12.0
    low = math.floor((position - _SPREAD * noise) / count - 0.5)
    high = math.ceil((position + _SPREAD * noise) / count + 0.5)
    scale = noise * math.sqrt(2.0)
    below = 0.5 * math.erfc(((low - 0.5) * count - position) / -scale) if noise > 0.0 else 0.0
    mean = second = 0.0
    for k in range(low, high + 1):
        edge = (k + 0.5) * count - position
        upto = (0.5 * math.erfc(-edge / scale) if noise > 0.0 else float(edge > 0.0))
        p = upto - below
        below = upto
        mean += p * k * count
        second += p * (k * count) ** 2
    return mean, max(0.0, second - mean * mean)


def _outside(span: ReadableSpan, offset: float, noise: float) -> float:
    """The chance that one reading of an axis `offset` [rad] from the span's middle falls outside it."""
    half = 0.5 * (span.high - span.low)
    scale = noise * math.sqrt(2.0)
    return 0.5 * (math.erfc((half - offset) / scale) + math.erfc((half + offset) / scale))


def rest_offset(mean: float, samples: int, span: ReadableSpan, count: float, noise: float,
                confidence: float) -> float:
    """How far [rad] a resting axis sits from the middle of `span` (its aim), or 0 if it may be there.

    `mean` [rad] is the mean of `samples` readings (or estimates). The positions whose mean
    reading lies within `confidence` standard errors of it are those the readings allow, an
    interval since the mean reading rises with the position; if the aim is not in it and its
    middle would read outside the span at least twice as often as the aim, the offset is that
    middle less the aim. No noise: 0 (the readings say nothing).
    """
    if noise <= 0.0 or samples <= 0:
        return 0.0
    aim = span.middle

    def excess(x: float, side: float) -> float:  # rises with x: the mean reading, less a side's bound
        expected, variance = reading_moments(x, count, noise)
        return expected - mean + side * confidence * math.sqrt(variance / samples)

    if excess(aim, 1.0) >= 0.0 >= excess(aim, -1.0):
        return 0.0
    reach = 0.5 * (span.high - span.low) + count
    low, high = _root(lambda x: excess(x, 1.0), aim - reach, aim + reach), _root(
        lambda x: excess(x, -1.0), aim - reach, aim + reach)
    offset = 0.5 * (low + high) - aim
    return offset if _outside(span, offset, noise) > 2.0 * _outside(span, 0.0, noise) else 0.0


def _root(rising: Callable[[float], float], low: float, high: float) -> float:
    """Where `rising` crosses 0 in [low, high] (an end if it does not), to a millionth of the interval."""
    for _ in range(_BISECTIONS):
        middle = 0.5 * (low + high)
        if rising(middle) < 0.0:
            low = middle
        else:
            high = middle
    return 0.5 * (low + high)


@dataclass(frozen=True)
class Pulse:
    """A one-sample current pulse beyond the holding current, and how long the axis then coasts."""

    current: float  # [A], signed
    coast_samples: int  # until Coulomb friction has stopped it, by the model


def pulse_current(model: AxisModel, torque_constant: float, distance: float, sample_time: float,
                  max_current: float) -> Pulse | None:
    """The pulse that moves a stuck, balanced axis `distance` [rad] on, by the model; None if it cannot.

    During the pulse the axis accelerates at a1 = (k_m I - tau_c) / J, after it Coulomb friction
    decelerates it at a2 = tau_c / J: distance = a1 T^2 / 2 + (a1 T)^2 / (2 a2), solved for a1
    (spring and viscous friction left out: over a few ms they are a few % of it). None without
    Coulomb friction in the model (nothing would stop the axis) or beyond `max_current` [A].
    """
    if model.coulomb_friction <= 0.0 or distance == 0.0:
        return None
    braking = model.coulomb_friction / model.inertia  # a2
    t2 = sample_time * sample_time
    quadratic, linear = t2 / (2.0 * braking), t2 / 2.0
    acceleration = (-linear + math.sqrt(linear * linear + 4.0 * quadratic * abs(distance))) / (2.0 * quadratic)
    current = (model.inertia * acceleration + model.coulomb_friction) / torque_constant
    if current > max_current:
        return None
    coast = math.ceil(acceleration * sample_time / braking / sample_time)
    return Pulse(math.copysign(current, distance), coast)


class RestRefinement:
    """The terminal hold's refinement of one target at rest: settle, average, correct, and again.

    Fed every sample the hold holds (HybridController). For `settle` samples after the hold
    begins or a pulse was sent the hold's damping (or Coulomb friction, after a pulse) stops the
    axis; then the estimates are averaged, with the hold's velocity taken as 0 (a stuck axis: the
    filter's velocity is the readings' noise, which the law would answer with currents beyond
    the stiction, and the axis would hunt), and every `window` samples `rest_offset` decides on a
    pulse, to move `share` of the offset: the coast is as long as friction less the holding
    current's error makes it (a tenth of tau_c off, a tenth farther), and a share converges
    where the whole would swing across the aim. At most `max_pulses` for one aim. While it runs
    the hold stays on as long as the estimate stays within the span and half a count of the aim
    and slower than `speed` (or coasts after a pulse).
    """

    def __init__(self, count: float, noise: float, *, settle: int, window: int, confidence: float,
                 share: float, max_pulses: int, speed: float) -> None:
        self._count, self._noise = count, noise
        self._settle, self._window, self._confidence, self._share = settle, window, confidence, share
        self._max_pulses, self._speed = max_pulses, speed
        self._aim: float | None = None  # of the hold running, None outside one
        self._settled = False  # the hold's first settling is over
        self._wait = 0  # samples left before averaging
        self._coast = 0  # samples left of a pulse's coast
        self._sum = 0.0
        self._samples = 0
        self._pulsed_aim: float | None = None  # the aim the pulses were counted for
        self._pulses = 0

    @property
    def enabled(self) -> bool:
        """Only readings the noise dithers across counts place a resting axis within its count (_DITHER)."""
        return self._noise >= _DITHER * self._count

    @property
    def settled(self) -> bool:
        """Past the hold's first settling: it takes the velocity as 0 (the axis sticks, or coasts after a pulse)."""
        return self._aim is not None and self._settled

    def stop(self) -> None:
        """The hold has ended (a new target, or the axis left)."""
        self._aim = None

    def holds(self, aim: float, span: ReadableSpan, position: float, velocity: float) -> bool:
        """Whether the hold of `aim` stays on for an estimate at `position` [rad], `velocity` [rad/s]."""
        if self._aim != aim:
            return False
        reach = 0.5 * (span.high - span.low) + 0.5 * self._count
        return abs(position - aim) <= reach and (self._coast > 0 or abs(velocity) < self._speed)

    def step(self, aim: float, span: ReadableSpan, position: float, model: AxisModel, torque_constant: float,
             sample_time: float, max_current: float) -> float:
        """One sample of the hold of `aim` with the estimate at `position` [rad]: the pulse to add [A], mostly 0."""
        if self._aim != aim:
            self._aim, self._settled, self._coast = aim, False, 0
            if self._pulsed_aim != aim:
                self._pulsed_aim, self._pulses = aim, 0
            self._restart(self._settle)
        self._coast = max(0, self._coast - 1)
        if self._wait > 0:
            self._wait -= 1
            return 0.0
        self._settled = True
        self._sum += position - aim
        self._samples += 1
        if self._samples % self._window or self._pulses >= self._max_pulses:
            return 0.0
        offset = rest_offset(aim + self._sum / self._samples, self._samples, span, self._count, self._noise,
                             self._confidence)
        move = -self._share * offset
        pulse = pulse_current(model, torque_constant, move, sample_time, max_current) if offset else None
        if pulse is None:
            return 0.0  # averaged on: more samples, a finer verdict
        self._pulses += 1
        self._coast = pulse.coast_samples + 2  # the delay and the sample it acts over
        self._restart(self._coast + self._settle)
        return pulse.current

    def _restart(self, wait: int) -> None:
        self._wait = wait
        self._sum, self._samples = 0.0, 0
