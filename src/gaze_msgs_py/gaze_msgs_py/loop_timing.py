"""How a run kept time: ticks per second, late commands, loop latency (ROS-free, one computation).

The driver publishes joint_states of sample k at wall time w_k; the current command computed
from it (stamped t_k) arrives at r_k. Over (t_(k+delay), t_(k+delay+1)] that command acts, so the
driver needs it before it advances to tick k+1+delay, which it does right before it publishes
sample k+1+delay: the command is late when it is missing by w_(k+1+delay) or arrives after it.
The loop latency of sample k is r_k - w_k.

The same function reads both views of a run: the driver's own (publish and arrival times it
stamps itself, gaze_sim's diagnostics) and a recorder's (receive times of /head/joint_states and
/head/current_command in a bag).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass


@dataclass(frozen=True)
class LoopTiming:
    """How a run (or a stretch of one) kept time."""

    ticks: int  # judged samples: those whose deadline lies in the run
    intervals: int  # sample periods from the first sample to the last
    wall_time: float  # [s] between the first and the last sample's time
    late: int  # of those ticks, the commands missing or after the deadline
    latency_p50: float  # [s] over the commands that arrived; NaN without any
    latency_p99: float  # [s]
    latency_max: float  # [s]

    @property
    def ticks_per_second(self) -> float:
        """Sample periods per wall second."""
        return self.intervals / self.wall_time if self.wall_time > 0.0 else math.nan

    @property
    def late_rate(self) -> float:
        """Late commands over judged samples."""
        return self.late / self.ticks if self.ticks else math.nan

    def as_values(self) -> dict[str, str]:
        """The figures as diagnostic key/values (latencies in ms)."""
        return {
            "ticks_per_second": f"{self.ticks_per_second:.1f}",
            "judged_ticks": str(self.ticks),
            "late_commands": str(self.late),
            "late_rate": f"{self.late_rate:.5f}",
            "latency_p50_ms": f"{self.latency_p50 * 1e3:.3f}",
            "latency_p99_ms": f"{self.latency_p99 * 1e3:.3f}",
            "latency_max_ms": f"{self.latency_max * 1e3:.3f}",
        }


def percentile(sorted_values: list[float], q: float) -> float:
    """The q-th percentile by linear interpolation between ranks (numpy's default rule)."""
    if not sorted_values:
        return math.nan
    position = (len(sorted_values) - 1) * q / 100.0
    below = math.floor(position)
    above = min(below + 1, len(sorted_values) - 1)
    return sorted_values[below] + (sorted_values[above] - sorted_values[below]) * (position - below)


class TimingTally:
    """The judgement of loop_timing one sample at a time, as a running driver needs it.

    Judging a whole diagnostics period at once cost the driver's tick 0.45 ms every period
    (measured in the loop, against 0.03 ms for the rest of that tick's publishing): the tick that
    made the loop late. Judged as each deadline passes it costs a few microseconds a tick.
    """

    def __init__(self) -> None:
        self.ticks = 0
        self.late = 0
        self._latencies: list[float] = []
        self._first: int | None = None  # (wall time [ns]) of the first sample judged
        self._last: int | None = None
        self._intervals = 0

    def judge(self, published: int, deadline: int, arrived: int | None) -> None:
        """One sample: out at `published` [ns], its command due by `deadline` [ns], in at `arrived` (None: never).

        The deadline is the publish time of sample k+1+delay.
        """
        self.ticks += 1
        if arrived is None or arrived > deadline:
            self.late += 1
        if arrived is not None:
            self._latencies.append((arrived - published) * 1e-9)

    def span(self, first: int, last: int, intervals: int) -> None:
        """The wall times [ns] of the first and the last sample of the stretch, `intervals` sample periods apart."""
        self._first = first if self._first is None else self._first
        self._last, self._intervals = last, self._intervals + intervals

    def result(self) -> LoopTiming:
        """The figures of the samples judged so far."""
        latencies = sorted(self._latencies)
        wall = 0.0 if self._first is None or self._last is None else (self._last - self._first) * 1e-9
        return LoopTiming(self.ticks, self._intervals, wall, self.late, percentile(latencies, 50.0),
                          percentile(latencies, 99.0), latencies[-1] if latencies else math.nan)


def loop_timing(samples: Mapping[int, int], commands: Mapping[int, int], delay: int) -> LoopTiming:
    """The timing of a run from its samples' and their commands' times.

    `samples`: sample index -> wall time [ns] its joint_states went out (or were received);
    `commands`: sample index -> wall time [ns] the command stamped with it arrived. Judged are the
    samples that went out after the first command came, as the driver judges them (before any
    controller answers there is nothing to time; a recorder that matched the commander late
    lacks its first commands and gets a burst of them from the commander's history, which the
    driver had in time): every such sample k whose deadline k+1+delay is itself a sample of the
    run; a gap in the samples (a recorder that lost some) leaves those out.
    """
    if delay < 0:
        raise ValueError(f"delay must be >= 0 samples, got {delay}")
    tally = TimingTally()
    if not samples or not commands:
        return tally.result()
    answered = min(commands.values())
    timed = [index for index, seen in samples.items() if seen > answered]
    if not timed:
        return tally.result()
    first, last = min(timed), max(samples)
    for index in range(first, last - delay):
        deadline = samples.get(index + 1 + delay)
        published = samples.get(index)
        if deadline is not None and published is not None:
            tally.judge(published, deadline, commands.get(index))
    tally.span(samples[first], samples[last], last - first)
    return tally.result()
