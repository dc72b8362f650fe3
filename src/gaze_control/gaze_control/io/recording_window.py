"""Which ticks a real-time recording must hold, ends included.

Gaps between the samples a recorder got are counted by their stamps alone; samples lost before
the first it got or after the last leave no gap. In real time the driver publishes sample k at
t0 + (k + D) T on its wall-clock schedule (gaze_sim.node), D the ticks it has given up so far by
resynchronising (a driver far behind its schedule starts it again from now; its stamps go on
without a gap, so those ticks are no samples, and none is lost), so the schedule says which
samples were due. t0 is read off the samples themselves: the earliest arrival relative to its
stamp and D (min over arrival - (k + D) T) lies within the best delivery latency of the schedule.
D comes from the driver's diagnostics (`dropped_ticks`); without it every sample after a resync
would look D ticks late, and the schedule would have the driver's newest sample due D T early.

- The start: a recorder that stalled (its own heartbeat stood still for more than STALL_NS) after
  its reader had matched, before the topic's first sample came, may have lost what was published
  meanwhile (a keep-last writer overwrites what a reader does not acknowledge): the window starts
  where the stall began. Without such a stall the first sample received is the first the writer
  sent it (what it published before it matched the reader was never the recorder's to get).
- The end: the recorder's stop (what was in flight still comes in), or the newest sample of the
  head where that is earlier (a driver that ended before the stop published no more). That end
  is not known where the recorder stalled right after the newest sample was due (its heartbeat
  stood still from before it would have got the next one until after that one was due): the
  driver may have published more meanwhile and ended, and those are lost without a trace. The
  window then ends at the newest sample all the same, and `unknown_end` says so (the recorder
  reports it and writes it into the bag, whose check refuses it).

In lockstep the schedule is the loop's, not the wall clock's, and the recorder holds the loop
back: no window is kept there.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

STALL_NS = 50_000_000  # [ns] of a recorder's heartbeat standing still that count as a stall


@dataclass
class RecordingWindow:
    """One head's real-time schedule as the recorder saw it, in monotonic ns, and each topic's window."""

    sample_ns: int
    stall_from_ns: dict[str, int] = field(default_factory=dict)  # per topic: a stall before its first sample
    offset_ns: int | None = None  # t0 of the driver's schedule: min over arrival - stamp - dropped T
    dropped: int = 0  # D: the ticks the driver gave up by resynchronising its schedule, as it last said
    newest: int = -1  # the newest sample of any topic of the head
    newest_arrival_ns: int = 0  # when it arrived
    stopped_ns: int | None = None  # when the recorder stopped listening

    def arrived(self, stamp_ns: int, arrival_ns: int, schedule: bool) -> None:
        """A sample stamped `stamp_ns` arrived at `arrival_ns`; `schedule`: it is the driver's own (joint states)."""
        if stamp_ns // self.sample_ns >= self.newest:
            self.newest, self.newest_arrival_ns = stamp_ns // self.sample_ns, arrival_ns
        offset = arrival_ns - stamp_ns - self.dropped * self.sample_ns
        if schedule and (self.offset_ns is None or offset < self.offset_ns):
            self.offset_ns = offset

    def _due(self, now_ns: int) -> int:
        """The sample due at monotonic `now_ns` by the driver's schedule (offset_ns known)."""
        assert self.offset_ns is not None
        return (now_ns - self.offset_ns) // self.sample_ns - self.dropped

    def window(self, topic: str, first_received: int) -> tuple[int, int] | None:
        """The first and last sample `topic` must have in the bag; None without a schedule."""
        if self.offset_ns is None or self.newest < 0:
            return None
        first = first_received
        if (stalled := self.stall_from_ns.get(topic)) is not None:
            first = min(first, max(0, self._due(stalled - 1) + 1))  # the first due after the stall began
        last = self.newest
        if self.stopped_ns is not None:
            last = min(last, self._due(self.stopped_ns))
        return (first, last) if first <= last else None

    def unknown_end(self, stalls: Sequence[tuple[int, int]]) -> tuple[int, int] | None:
        """The stall (from, to) [monotonic ns] that hides whether samples after the newest were lost; or None.

        Only where the head's samples ended before the recorder's stop (else its stop is the end).
        `stalls`: when the recorder's heartbeat stood still for more than STALL_NS.
        """
        if self.offset_ns is None or self.newest < 0:
            return None
        stopped = self.stopped_ns if self.stopped_ns is not None else max((b for _, b in stalls), default=0)
        if self._due(stopped) <= self.newest + STALL_NS // self.sample_ns:
            return None  # it stopped listening right after: what came later is not its to get
        due = self.offset_ns + (self.newest + self.dropped) * self.sample_ns
        return next(((a, b) for a, b in stalls if b > due and a < self.newest_arrival_ns + STALL_NS), None)
