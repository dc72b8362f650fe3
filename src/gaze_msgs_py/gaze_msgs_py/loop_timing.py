"""How a run kept time: ticks per second, late commands, loop latency (ROS-free, one computation).

The driver publishes joint_states of sample k at wall time w_k; the current command computed
from it (stamped t_k) arrives at r_k. Over (t_(k+delay), t_(k+delay+1)] that command acts, so the
driver needs it before it advances to tick k+1+delay, which it does right before it publishes
sample k+1+delay: the command is late when it is missing by w_(k+1+delay) or arrives after it.
The loop latency of sample k is r_k - w_k.

The same tally judges both views of a run: the driver's own (publish and arrival times it
stamps itself; its diagnostics carry the running totals, TimingCounters) and a recorder's
(receive times of /head/joint_states and /head/current_command in a bag).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from itertools import accumulate
from operator import sub


@dataclass(frozen=True)
class LoopTiming:
    """How a run (or a stretch of one) kept time."""

    ticks: int  # judged samples: those whose deadline lies in the run
    intervals: int  # sample periods from the first sample to the last
    wall_time: float  # [s] between the first and the last sample's time
    late: int  # of those ticks, the commands missing or after the deadline
    latency_p50: float  # [s] over the commands that arrived (within 0.5 %: binned); NaN without any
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


# Latencies are counted in bins 2 % wide (bin b: [_FLOOR * _RATIO**b, _FLOOR * _RATIO**(b+1)) s; bin 0
# takes all below, the last all above): running totals of a whole run are _BINS numbers, and the
# percentiles of any stretch are those of the difference of two such totals. A list, not a dict:
# the driver copies, subtracts and writes them out every report, on its loop's thread (with a
# dict of the few hundred bins in use that cost 0.1-0.5 ms a report).
_FLOOR = 1e-5  # [s]
_RATIO = 1.02
_LOG_RATIO = math.log(_RATIO)
_BINS = 600  # up to 10 us * 1.02**600: 1.5 s


def latency_bin(latency: float) -> int:
    """The bin of a latency [s] (a recorder may see a command before its sample: those go to bin 0)."""
    if latency <= _FLOOR * _RATIO:
        return 0
    return min(int(math.log(latency / _FLOOR) / _LOG_RATIO), _BINS - 1)


def bin_latency(index: int) -> float:
    """The latency [s] a bin stands for: its geometric centre (within 1 % of any latency in it)."""
    return _FLOOR * _RATIO ** (index + 0.5)


def percentile(histogram: Sequence[int], q: float) -> float:
    """The q-th percentile [s] of binned latencies (counts by bin), by nearest rank; NaN without any."""
    cumulative = list(accumulate(histogram))
    if not cumulative or cumulative[-1] <= 0:
        return math.nan
    rank = max(1, math.ceil(q / 100.0 * cumulative[-1]))
    return bin_latency(bisect_left(cumulative, rank))


def _highest(histogram: Sequence[int]) -> float:
    """The latency [s] of the highest bin in use; NaN without any."""
    used = next((index for index in range(len(histogram) - 1, -1, -1) if histogram[index]), None)
    return math.nan if used is None else bin_latency(used)


@dataclass(frozen=True)
class TimingCounters:
    """Running totals of a loop's timing since it began: what the driver's /diagnostics carries.

    Any stretch between two reports is their difference (`since`), so a report lost or heard
    late loses nothing: the next one has it all. `first_ns`/`last_ns`: wall times [ns] of the
    first and the last sample of the span the `intervals` sample periods cover.
    """

    ticks: int = 0
    late: int = 0
    intervals: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    histogram: tuple[int, ...] = (0,) * _BINS  # commands by latency bin

    def since(self, earlier: TimingCounters | None = None) -> LoopTiming:
        """The timing between `earlier` (None: the start) and these totals."""
        earlier = earlier or TimingCounters()
        start = earlier.last_ns if earlier.last_ns is not None else self.first_ns
        wall = 0.0 if start is None or self.last_ns is None else (self.last_ns - start) * 1e-9
        histogram = list(map(sub, self.histogram, earlier.histogram))
        return LoopTiming(self.ticks - earlier.ticks, self.intervals - earlier.intervals, wall,
                          self.late - earlier.late, percentile(histogram, 50.0), percentile(histogram, 99.0),
                          _highest(histogram))

    def as_values(self) -> dict[str, str]:
        """The totals as diagnostic key/values (`from_values` reads them back).

        `latency_bins`: "FIRST:COUNT,COUNT,..." from the first bin in use to the last.
        """
        used = [index for index, count in enumerate(self.histogram) if count]
        bins = f"{used[0]}:{','.join(map(str, self.histogram[used[0]:used[-1] + 1]))}" if used else ""
        return {
            "judged_ticks": str(self.ticks),
            "late_commands": str(self.late),
            "judged_intervals": str(self.intervals),
            "judged_first_ns": "" if self.first_ns is None else str(self.first_ns),
            "judged_last_ns": "" if self.last_ns is None else str(self.last_ns),
            "latency_bins": bins,
        }

    @classmethod
    def from_values(cls, values: Mapping[str, str]) -> TimingCounters | None:
        """The totals of a report's key/values; None where it carries none (or malformed ones)."""
        try:
            histogram = [0] * _BINS
            if values["latency_bins"]:
                first, _, counts = values["latency_bins"].partition(":")
                for offset, count in enumerate(counts.split(",")):
                    histogram[int(first) + offset] = int(count)
            return cls(int(values["judged_ticks"]), int(values["late_commands"]), int(values["judged_intervals"]),
                       int(values["judged_first_ns"]) if values["judged_first_ns"] else None,
                       int(values["judged_last_ns"]) if values["judged_last_ns"] else None, tuple(histogram))
        except (KeyError, ValueError, IndexError):
            return None


class TimingTally:
    """The judgement of loop_timing one sample at a time, as a running driver needs it.

    Judging a whole diagnostics period at once cost the driver's tick 0.45 ms every period
    (measured in the loop, against 0.03 ms for the rest of that tick's publishing): the tick that
    made the loop late. Judged as each deadline passes it costs a few microseconds a tick.
    """

    def __init__(self) -> None:
        self.ticks = 0
        self.late = 0
        self._histogram = [0] * _BINS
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
            self._histogram[latency_bin((arrived - published) * 1e-9)] += 1

    def span(self, first: int, last: int, intervals: int) -> None:
        """The wall times [ns] of the first and the last sample of the stretch, `intervals` sample periods apart."""
        self._first = first if self._first is None else self._first
        self._last, self._intervals = last, self._intervals + intervals

    def counters(self) -> TimingCounters:
        """The running totals so far (a copy: judging on does not change it)."""
        return TimingCounters(self.ticks, self.late, self._intervals, self._first, self._last, tuple(self._histogram))

    def result(self) -> LoopTiming:
        """The figures of the samples judged so far."""
        return self.counters().since()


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
