"""Work a loop node does beside its loop's ticks, and its diagnostics spread over them.

SideWork: a job that would hold a tick for long (a gaze event's minimum time, 3-13 ms) is queued in
real time and worked off, in the order they came, on a thread that runs one below the loop's
SCHED_FIFO priority and off its CPU (runtime.place_side_thread), waking at most every
`_BATCH_PERIOD`; while any such thread runs, the process's switch interval is short, so the loop
gets Python (the GIL) back within `_SWITCH_INTERVAL`. In lockstep a job runs at once, in the loop,
so that a run stays reproducible message for message. The job's inputs are the caller's to copy: it
runs later, while the loop goes on. DiagnosticsOut: a loop node's diagnostics messages (see there).
"""

from __future__ import annotations

import queue
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from functools import partial

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.publisher import Publisher

from gaze_msgs_py import contract
from gaze_msgs_py.runtime import place_side_thread

# While a side thread works, the loop's thread gets Python back within this [s] (default 5 ms).
_SWITCH_INTERVAL = 2e-4
# A side thread wakes at most this often [s], and then works off all queued: handing Python
# over to it and back every tick would cost the loop more than the jobs themselves.
_BATCH_PERIOD = 0.01

Job = Callable[[], None]
# Run on the side thread before its first job (after it is placed); returns what to run after its last.
Prepare = Callable[[], Job]
# One diagnostic status as contract.diagnostic_status takes it: name, level, message, values.
Status = tuple[str, bytes, str, Mapping[str, object]]
# A status, or one that takes work to compose as a function of copies, called beside the loop.
StatusSource = Status | Callable[[], Status]


class _SwitchInterval:
    """The short switch interval while any side thread of the process runs; the one from before after the last."""

    def __init__(self) -> None:
        self._threads = 0
        self._before = sys.getswitchinterval()

    def started(self) -> None:
        if self._threads == 0:
            self._before = sys.getswitchinterval()
            sys.setswitchinterval(min(self._before, _SWITCH_INTERVAL))
        self._threads += 1

    def ended(self) -> None:
        self._threads -= 1
        if self._threads == 0:
            sys.setswitchinterval(self._before)


_SWITCHING = _SwitchInterval()


class SideWork:
    """`node`'s jobs, in order: on a thread named `name` with `background`, else at once (lockstep)."""

    def __init__(self, node: Node, name: str, *, background: bool, prepare: Prepare | None = None) -> None:
        self._node = node
        self._name = name
        self._prepare = prepare
        self._jobs: queue.SimpleQueue[Job | None] | None = None
        self._closed = False
        if background:
            self._jobs = queue.SimpleQueue()
            _SWITCHING.started()
            self._thread = threading.Thread(target=self._work, name=name, daemon=True)
            self._thread.start()

    @property
    def background(self) -> bool:
        """Whether the jobs run on a thread of their own."""
        return self._jobs is not None

    def do(self, job: Job) -> None:
        """Run `job` now (lockstep, or once closed) or queue it for the thread."""
        if self._jobs is None or self._closed:
            job()
        else:
            self._jobs.put(job)

    def close(self) -> None:
        """Work off the jobs queued so far (background only) and end the thread; later jobs run at once."""
        if self._jobs is not None and not self._closed:
            self._closed = True
            self._jobs.put(None)
            self._thread.join(timeout=1.0)
            _SWITCHING.ended()

    def _work(self) -> None:
        assert self._jobs is not None
        placed = place_side_thread()  # below the loop, off its CPU: a long job must not hold a tick
        if placed != "as the process":
            self._node.get_logger().info(f"{self._name} thread: {placed}")
        finish = self._prepare() if self._prepare is not None else None
        try:
            self._work_off(self._jobs)
        finally:
            if finish is not None:
                finish()

    def _work_off(self, jobs: queue.SimpleQueue[Job | None]) -> None:
        while (job := jobs.get()) is not None:
            while job is not None:
                try:
                    job()
                except Exception as error:  # the work must not end with one bad job
                    if not self._node.context.ok():
                        return  # shutting down: nothing to publish to
                    self._node.get_logger().error(f"{self._name}: {type(error).__name__}: {error}")
                try:
                    job = jobs.get_nowait()
                except queue.Empty:
                    break
            else:
                return  # close() while jobs were queued: they are done
            time.sleep(_BATCH_PERIOD)


class DiagnosticsOut:
    """A node's /diagnostics messages; in real time those of its loop spread over the next ticks, a piece a tick.

    Built and published at once, a diagnostics message cost its tick 0.1-0.4 ms (the three loop
    nodes of the composed layout on the same tick, where bursts of late commands began 2-10 times
    as often as by chance). On a thread of the loop's process the same work took Python (the GIL)
    from the loop on the same ticks: side by side, no fewer late commands, and as many bursts there.
    So the tick composes the statuses' texts; each status's message, then the publish, is a piece
    that a later tick does after its own work (`step`). In lockstep, and for messages from outside
    the loop (`spread=False`: start-up, stalls, timers, stop, when no tick may come), at once.
    """

    def __init__(self, publisher: Publisher, *, spread: bool) -> None:
        self._publisher = publisher
        self._spread = spread
        self._pieces: deque[Job] = deque()

    def publish(self, stamp_ns: int, statuses: Sequence[StatusSource], *, spread: bool) -> None:
        """The diagnostics message stamped `stamp_ns` with these statuses (their values are not to change).

        `spread`: sent from a tick (in real time then spread over the next ones), not from outside
        the loop. One message is in pieces at a time: the one before goes out now (a message every
        tick, as from a fault, costs its tick as before, and nothing piles up).
        """
        self.flush()
        built: list[DiagnosticStatus] = []
        self._pieces.extend(partial(_build, built, status) for status in statuses)
        self._pieces.append(partial(self._send, stamp_ns, built))
        if not (spread and self._spread):
            self.flush()

    def step(self) -> None:
        """One piece of the messages queued (a loop node calls it once a tick, after its own work)."""
        if self._pieces:
            self._pieces.popleft()()

    def flush(self) -> None:
        """Every message queued, out now."""
        while self._pieces:
            self._pieces.popleft()()

    def _send(self, stamp_ns: int, statuses: list[DiagnosticStatus]) -> None:
        self._publisher.publish(contract.diagnostic_array(stamp_ns, statuses))


def _build(built: list[DiagnosticStatus], status: StatusSource) -> None:
    built.append(contract.diagnostic_status(*(status() if callable(status) else status)))
