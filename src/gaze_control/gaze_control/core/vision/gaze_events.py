"""Gaze events and the settled flag, from the controller's state at each sample (ROS-free).

Per joint and sample the detector sees what the controller sees: the target that holds (position
and rate), the state estimate (phi_hat, phi_dot_hat) and the joint limits. It reports

  saccade_started  the first sample at which |phi_ref - phi_hat| exceeds eps_u (the threshold of
                   V-C) while no saccade runs, or the target jumps during one: joint, from, to,
                   amplitude, minimum_time (of the current estimates, given by the caller);
  saccade_done     once the error has entered the settle band and stayed there for `hold` [s],
                   with the relative speed below `settle_speed`; stamped with the sample it
                   entered the band at: settle_time (from the start sample to it, the
                   saccade_metrics definition), overshoot beyond the target;
  pursuit_started  the target starts moving (its rate leaves 0);
  limit_reached    phi_hat comes within `limit_margin` of a joint limit (again after leaving it);

and `settled`: every joint within the settle band of its target and not moving relative to it.
The stamp of an event is the sample it describes, in ns.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

from gaze_control.core.analysis.saccade_metrics import SETTLE_BAND
from gaze_msgs_py.errors import ParameterValueError

__all__ = ["EventConfig", "GazeEvent", "GazeEventDetector", "JointSample"]

SACCADE_STARTED = "saccade_started"
SACCADE_DONE = "saccade_done"
PURSUIT_STARTED = "pursuit_started"
LIMIT_REACHED = "limit_reached"
TARGET_CLAMPED = "target_clamped"
TARGET_REFUSED = "target_refused"
FAULT = "fault"
KINDS = (SACCADE_STARTED, SACCADE_DONE, PURSUIT_STARTED, TARGET_CLAMPED, TARGET_REFUSED, LIMIT_REACHED, FAULT)

_UNSETTLE_FACTOR = 3.0  # a settled joint is unsettled above this multiple of settle_speed
MinimumTime = Callable[[str, float, float], float]  # (joint, from, to) -> [s]


@dataclass(frozen=True)
class EventConfig:
    """Thresholds; every value is checked on construction."""

    sample_time: float = 0.001  # T [s]
    saccade_threshold: float = math.radians(1.0)  # eps_u [rad]
    settle_band: float = SETTLE_BAND  # [rad], the report's band
    settle_speed: float = 0.02  # [rad/s] below it (relative to the target's rate) a joint is "not moving"
    hold: float = 0.02  # [s] in band this long before saccade_done is reported
    limit_margin: float = math.radians(0.5)  # [rad]

    def __post_init__(self) -> None:
        for name in ("sample_time", "saccade_threshold", "settle_band", "settle_speed", "hold", "limit_margin"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ParameterValueError(f"{name} = {value}; allowed: a finite number > 0")


@dataclass(frozen=True)
class GazeEvent:
    """One event: what happened, at which sample, to which joint, with its numbers (SI units)."""

    kind: str  # one of KINDS
    stamp_ns: int  # the sample the event describes
    joint: str  # "" for an event of the whole head
    message: str
    values: Mapping[str, float | str] = field(default_factory=dict)


class JointSample(NamedTuple):
    """What the controller had for one joint at one sample (a tuple: one a joint is built every sample)."""

    target_position: float  # phi_ref [rad]
    target_rate: float  # phi_dot_ref [rad/s]
    position: float  # phi_hat [rad]
    velocity: float  # phi_dot_hat [rad/s]
    lower_limit: float  # [rad]
    upper_limit: float  # [rad]


@dataclass
class _Saccade:
    start_ns: int
    start: float
    goal: float
    direction: float
    overshoot: float = 0.0
    entered_ns: int | None = None  # first sample of the current stay in band


class _JointDetector:
    def __init__(self, joint: str, config: EventConfig) -> None:
        self.joint = joint
        self.config = config
        self.saccade: _Saccade | None = None
        self.moving_target = False
        self.at_limit = False
        self.settled = False

    def step(self, stamp_ns: int, s: JointSample, minimum_time: MinimumTime) -> list[GazeEvent]:
        c = self.config
        events: list[GazeEvent] = []
        error = s.position - s.target_position
        relative_speed = s.velocity - s.target_rate
        in_band = abs(error) <= c.settle_band
        # Hysteresis on the speed: near rest the estimated speed is noise around a few hundredths of a rad/s.
        speed_limit = c.settle_speed * (_UNSETTLE_FACTOR if self.settled else 1.0)
        self.settled = in_band and abs(relative_speed) < speed_limit
        jumped = self.saccade is not None and abs(s.target_position - self.saccade.goal) > c.saccade_threshold
        # A target that jumps during a saccade starts the next one; onto the head, the saccade goes on.
        if (self.saccade is None or jumped) and abs(error) > c.saccade_threshold:
            events.append(self._start(stamp_ns, s, minimum_time))
        if self.saccade is not None:
            events += self._follow(stamp_ns, s, error, in_band)
        moving = s.target_rate != 0.0
        if moving and not self.moving_target:
            events.append(GazeEvent(PURSUIT_STARTED, stamp_ns, self.joint,
                                    f"{self.joint}: target moves at {math.degrees(s.target_rate):.2f} deg/s",
                                    {"rate": s.target_rate, "position": s.target_position}))
        self.moving_target = moving
        limit = self._limit(stamp_ns, s)
        if limit is not None:
            events.append(limit)
        return events

    def _start(self, stamp_ns: int, s: JointSample, minimum_time: MinimumTime) -> GazeEvent:
        amplitude = s.target_position - s.position
        self.saccade = _Saccade(stamp_ns, s.position, s.target_position, math.copysign(1.0, amplitude))
        bound = minimum_time(self.joint, s.position, s.target_position)
        return GazeEvent(SACCADE_STARTED, stamp_ns, self.joint,
                         f"{self.joint}: saccade of {math.degrees(amplitude):.2f} deg "
                         f"(minimum time {bound * 1e3:.1f} ms)",
                         {"from": s.position, "to": s.target_position, "amplitude": amplitude, "minimum_time": bound})

    def _follow(self, stamp_ns: int, s: JointSample, error: float, in_band: bool) -> list[GazeEvent]:
        saccade = self.saccade
        assert saccade is not None
        saccade.goal = s.target_position  # a ramp target moves on
        saccade.overshoot = max(saccade.overshoot, error * saccade.direction)
        if not in_band:
            saccade.entered_ns = None
            return []
        if saccade.entered_ns is None:
            saccade.entered_ns = stamp_ns
        held = (stamp_ns - saccade.entered_ns) * 1e-9 >= self.config.hold - 0.5 * self.config.sample_time
        if not (held and self.settled):
            return []
        self.saccade = None
        settle_time = (saccade.entered_ns - saccade.start_ns) * 1e-9
        return [GazeEvent(SACCADE_DONE, saccade.entered_ns, self.joint,
                          f"{self.joint}: settled in {settle_time * 1e3:.1f} ms, overshoot "
                          f"{math.degrees(saccade.overshoot):.3f} deg",
                          {"settle_time": settle_time, "overshoot": saccade.overshoot, "to": saccade.goal,
                           "reported_at": stamp_ns * 1e-9})]

    def _limit(self, stamp_ns: int, s: JointSample) -> GazeEvent | None:
        margin = self.config.limit_margin
        near = s.position <= s.lower_limit + margin or s.position >= s.upper_limit - margin
        if near and not self.at_limit:
            self.at_limit = True
            limit = s.lower_limit if s.position <= s.lower_limit + margin else s.upper_limit
            return GazeEvent(LIMIT_REACHED, stamp_ns, self.joint,
                             f"{self.joint} at {math.degrees(s.position):.2f} deg, limit "
                             f"{math.degrees(limit):.2f} deg", {"position": s.position, "limit": limit})
        if s.lower_limit + 2 * margin < s.position < s.upper_limit - 2 * margin:  # left it: the next counts
            self.at_limit = False
        return None


class GazeEventDetector:
    """One detector per joint; `step` once per sample with every joint's JointSample."""

    def __init__(self, joints: Sequence[str], config: EventConfig | None = None) -> None:
        self.config = config or EventConfig()
        self._joints = {joint: _JointDetector(joint, self.config) for joint in joints}

    @property
    def settled(self) -> bool:
        """Every joint within the settle band of its target and not moving relative to it."""
        return all(d.settled for d in self._joints.values())

    def step(self, stamp_ns: int, samples: Mapping[str, JointSample], minimum_time: MinimumTime) -> list[GazeEvent]:
        """The events of the sample stamped `stamp_ns`.

        `minimum_time(joint, from, to)` [s] is called once per saccade_started.
        """
        return [event for joint, detector in self._joints.items() if joint in samples
                for event in detector.step(stamp_ns, samples[joint], minimum_time)]
