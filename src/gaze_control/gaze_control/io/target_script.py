"""Scripts of gaze targets in sim time, and the node that hands them to the controller.

Each target is published `lead` seconds of sim time before it is due, stamped with the sample it
is due at (the TargetBook rule of the contract), so that in lockstep it acts at the same sample on
every run. The paper's scripts (VI): saccades between -A and +A, the sawtooth of Fig. 6, a sine
for smooth pursuit.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Unpack

from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_msgs_py import contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace


@dataclass(frozen=True)
class TargetStep:
    """The gaze targets that hold from sim time `time` on."""

    time: float  # [s] sim time from which the targets hold
    targets: Mapping[str, GazeTarget]


@dataclass(frozen=True)
class TargetScript:
    """A scripted experiment's targets, in time order, and how long it runs."""

    steps: tuple[TargetStep, ...]
    duration: float  # [s] sim time the script runs

    def __post_init__(self) -> None:
        times = [step.time for step in self.steps]
        if times != sorted(times):
            raise ValueError("target steps must be in time order")
        if times and times[0] < 0.0:
            raise ValueError(f"target steps must not be before t = 0 s, got {times[0]} s")


def saccade_script(joint: str, amplitudes: Sequence[float], *, start: float, dwell: float) -> TargetScript:
    """Per amplitude A [rad]: a move to -A, then -A -> +A, then +A -> -A, each held `dwell` s."""
    steps = []
    t = start
    for amplitude in amplitudes:
        for position in (-amplitude, amplitude, -amplitude):
            steps.append(TargetStep(t, {joint: GazeTarget(position)}))
            t += dwell
    return TargetScript(tuple(steps), t)


def sawtooth_script(joint: str, *, start: float, rate: float, jump: float, teeth: int,
                    update_period: float = 0.01) -> TargetScript:
    """Ramps at `rate` [rad/s] over `jump` [rad], then a jump back by `jump` (Fig. 6).

    The ramp is published as position plus rate every `update_period`, as a tracker would.
    """
    ramp_time = abs(jump / rate)
    steps = []
    for tooth in range(teeth):
        t0 = start + tooth * ramp_time
        for k in range(round(ramp_time / update_period)):
            t = t0 + k * update_period
            steps.append(TargetStep(t, {joint: GazeTarget(-jump / 2 + rate * (t - t0), rate)}))
    return TargetScript(tuple(steps), start + teeth * ramp_time + 0.3)


def sine_script(joint: str, *, start: float, amplitude: float, frequency: float, periods: int,
                update_period: float = 0.01) -> TargetScript:
    """The target `amplitude` * sin(2 pi f t) as position plus rate every `update_period` (smooth pursuit)."""
    omega = 2.0 * math.pi * frequency
    count = round(periods / frequency / update_period)
    steps = tuple(
        TargetStep(start + k * update_period, {joint: GazeTarget(
            amplitude * math.sin(omega * k * update_period), amplitude * omega * math.cos(omega * k * update_period))})
        for k in range(count)
    )
    return TargetScript(steps, start + periods / frequency)


class TargetScheduler(Node):
    """Publishes a script's targets ahead of time, driven by the simulator's joint states."""

    def __init__(self, script: TargetScript, *, lead: float = 0.05, sample_time: float = 0.001,
                 **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__("gaze_target_script", **in_head_namespace(kwargs))
        if script.steps and round(script.steps[0].time / sample_time) == 0:
            raise ValueError("a scripted target cannot be due at sample 0: a stamp of 0 means 'at once'")
        self._script = script
        self._lead_ns = round(lead * 1e9)
        self._sample_ns = round(sample_time * 1e9)
        self._next = 0
        self.now_ns = 0
        self._pub = self.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)

    @property
    def has_listener(self) -> bool:
        """Whether the controller (or anyone) subscribes to the gaze targets."""
        return self._pub.get_subscription_count() > 0

    @property
    def finished(self) -> bool:
        """Whether the script's sim time has run out."""
        return self.now_ns >= round(self._script.duration * 1e9)

    def _on_sample(self, msg: JointState) -> None:
        self.now_ns = contract.stamp_to_ns(msg.header.stamp)
        steps = self._script.steps
        while self._next < len(steps) and self._due_ns(steps[self._next]) <= self.now_ns + self._lead_ns:
            step = steps[self._next]
            self._pub.publish(contract.gaze_target_message(step.targets, self._due_ns(step)))
            self._next += 1

    def _due_ns(self, step: TargetStep) -> int:
        return round(step.time * 1e9 / self._sample_ns) * self._sample_ns
