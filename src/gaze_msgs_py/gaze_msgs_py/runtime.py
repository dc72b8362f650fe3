"""Running nodes: one executor, clean shutdown, a clear error for bad parameters.

Every node of the suite runs through `run_nodes`, alone (`python -m ...`) or several in one
process. Signals are handled here rather than by rclpy, so that on Ctrl-C or SIGTERM the context
is still alive while each node's `stop()` zeroes its currents. The handlers are installed
explicitly: a process started with `&` from a script inherits SIGINT ignored. A process started
by a supervisor (gaze-bringup) dies with it, however it ends.
"""

from __future__ import annotations

import argparse
import ctypes
import faulthandler
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from types import FrameType

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
from rclpy.task import Future
from rclpy.utilities import remove_ros_args

from gaze_msgs_py.discovery import use_short_lease
from gaze_msgs_py.errors import GazeError

EXECUTORS: dict[str, Callable[..., Executor]] = {"single": SingleThreadedExecutor, "events": EventsExecutor}
# Measured here (the bench's driver rates): lockstep in one process 10k ticks/s (events) vs 2.4k (single);
# real time at 1 kHz across processes 0.16 % late commands (events) vs 11.6 % (single).
DEFAULT_EXECUTOR = "events"

NodeFactory = Callable[..., Node]

SUPERVISOR_ENV = "GAZE_SUPERVISOR_PID"  # set by gaze_control.tools.processes.start_child
_PR_SET_PDEATHSIG = 1  # <linux/prctl.h>
# Our own signal for "the supervisor died": the nodes zero their outputs and the process ends at
# once, without the orderly teardown a SIGTERM gets (nobody waits for it, and it must be gone fast).
ORPHANED_SIGNAL = signal.SIGUSR1
# The CPUs this process may use before it places itself (request_cpus): a side thread goes to the others.
_START_CPUS = frozenset(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else frozenset()
# Looked up once: a forked child of a process with threads (DDS has them) must not load libraries.
_prctl = ctypes.CDLL(None, use_errno=True).prctl if sys.platform.startswith("linux") else None


def signal_on_parent_death(signum: int = ORPHANED_SIGNAL) -> None:
    """`signum` to this process when its parent ends (Linux; kept across exec, SIGKILL included).

    Safe between fork and exec (a child's `preexec_fn`): the default action of the signal ends a
    child still importing, before any handler of ours exists.
    """
    if _prctl is not None:
        _prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)


def die_with_supervisor() -> int | None:
    """The supervisor's pid, if a supervisor started us; we get ORPHANED_SIGNAL when it ends.

    PR_SET_PDEATHSIG (Linux) delivers the signal when the parent goes, SIGKILL included; should
    the parent be gone already (it died while we started), we end now. The spin loop checks our
    parent too (the watchdog where prctl is not available).
    """
    text = os.environ.get(SUPERVISOR_ENV)
    if not text:
        return None
    supervisor = int(text)
    signal_on_parent_death()
    if os.getppid() != supervisor:
        sys.exit(f"the supervisor (pid {supervisor}) is gone: not starting")
    return supervisor


# Fast DDS 2.14 can deadlock while it destroys a participant: destroy_participant waits in
# set_listener for a discovery callback that waits for the participant's lock. Seen here: a node
# stuck 30 min in destroy_node at 40 % CPU, its supervisor long gone.
TEARDOWN_DEADLINE = 5.0  # s


@contextmanager
def teardown_deadline(seconds: float = TEARDOWN_DEADLINE) -> Iterator[None]:
    """Within the block, the process ends after `seconds` with every thread's traceback on stderr.

    A deadlock inside DDS holds the GIL, so no Python handler or thread runs again; faulthandler's
    watchdog is a C thread that needs no GIL. For the same reason the supervisor's death now kills
    outright (SIGKILL): our handler of ORPHANED_SIGNAL could not run either.
    """
    if os.environ.get(SUPERVISOR_ENV):
        signal_on_parent_death(signal.SIGKILL)
    faulthandler.dump_traceback_later(seconds, exit=True)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


def make_executor(kind: str, context: Context | None = None) -> Executor:
    """A new executor of `kind` (one of EXECUTORS), or GazeError naming the kinds there are."""
    if kind not in EXECUTORS:
        raise GazeError(f"executor {kind!r} is not one of {', '.join(EXECUTORS)}")
    return EXECUTORS[kind](context=context)


def clock_ns(node: Node) -> int:
    """`node.get_clock().now().nanoseconds`, without building a Time (a loop node reads it every sample).

    Measured here: 1.0 us against 3.1 us for `now()`, five reads a tick in the suite. Unlike `now()`
    it does not hold the handle (`with handle`, 0.45 us a read): that only guards against
    `destroy_when_not_in_use()`, which nothing calls on a node's clock (rclpy 7.1.6 never destroys
    it; the node keeps it, and the reference read here keeps it alive).
    """
    return node.get_clock().handle.get_now().nanoseconds


def raw_publish(publisher: Publisher) -> Callable[[bytes], None]:
    """`publisher.publish` of a serialized message, without its per-call hold of the handle and type checks.

    Measured here: 0.6 against 1.2 us a message (four a tick in the loop). Only for a publisher used
    on the executor's thread, which is also where it is destroyed (the hold guards a destruction from
    another thread); once destroyed, a call raises RCLError ("publisher pointer is invalid").
    """
    return publisher.handle.publish_raw


def matched_publishers(subscription: Subscription) -> Callable[[], int]:
    """The publishers matched with `subscription` now, as the middleware counts them (0.6 us a call here).

    Not the matched events' count: Fast DDS matches a writer on its discovery thread and sends a
    transient-local writer's history at once, and an executor runs a ready subscription before a
    ready event, so a new publisher's first message is taken while that count still says one
    (make faults, the plausible parameter estimates: 4 of 6 runs). Without the handle's hold
    (2.7 us a call), as in `raw_publish`: only for the subscription's own callbacks.
    """
    return subscription.handle.get_publisher_count


def stop_node(node: Node) -> None:
    """The node's own last words (e.g. zero current), where it has any."""
    stop = getattr(node, "stop", None)
    if callable(stop):
        stop()


class ThrottledWarning:
    """A recurring warning as one line a `period` at most, with how often it came since the last.

    A loop in trouble repeats the same complaint every tick; its log must stay readable.
    """

    def __init__(self, logger: RcutilsLogger, period: float = 1.0,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self._logger = logger
        self._period = period
        self._clock = clock
        self._last_line: float | None = None
        self._unreported = 0

    def __call__(self, text: str) -> bool:
        """Count the event; log it if the last line is `period` old. Whether it was logged."""
        self._unreported += 1
        now = self._clock()
        if self._last_line is not None and now - self._last_line < self._period:
            return False
        if self._last_line is not None and self._unreported > 1:
            text += f" ({self._unreported} times in the last {now - self._last_line:.1f} s)"
        self._logger.warning(text)
        self._last_line, self._unreported = now, 0
        return True


class _StopRequest:
    """Set by SIGINT/SIGTERM: completes a future the executor spins on, so it returns at once."""

    def __init__(self) -> None:
        self.requested = False
        self.orphaned = False
        self.future = Future()

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True
        self.orphaned = self.orphaned or signum == ORPHANED_SIGNAL
        if not self.future.done():
            self.future.set_result(signum)


def parse_runtime_args(args: Sequence[str] | None, description: str) -> tuple[argparse.Namespace, list[str]]:
    """Our own options (before --ros-args) and the full argument list for rclpy."""
    full = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default=DEFAULT_EXECUTOR,
                        help=f"rclpy executor (default {DEFAULT_EXECUTOR})")
    parser.add_argument("--realtime-priority", type=fifo_priority, default=0, metavar="N",
                        help="SCHED_FIFO priority 1-99 for this process's threads where permitted (0: normal)")
    parser.add_argument("--cpus", type=_cpu_list, default=(), metavar="N,...",
                        help="run this process's threads on these CPUs only (default: any)")
    return parser.parse_args(remove_ros_args(full)[1:]), full


def fifo_priority(text: str) -> int:
    """A SCHED_FIFO priority (argparse type): 1-99, or 0 for normal scheduling."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 99:
        raise argparse.ArgumentTypeError(f"{text!r}: allowed 1 to 99 (SCHED_FIFO), or 0 (normal scheduling)")
    return value


def _cpu_list(text: str) -> tuple[int, ...]:
    try:
        cpus = tuple(int(part) for part in text.split(",") if part)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: CPU numbers separated by commas, e.g. 1 or 0,1") from None
    available = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    unknown = [cpu for cpu in cpus if available and cpu not in available]
    if unknown:
        raise argparse.ArgumentTypeError(f"CPU(s) {unknown} not available; allowed: {available}")
    return cpus


def loop_cpus(loop: bool) -> tuple[int, ...]:
    """Where a real-time composed bring-up places a process: the loop on the last CPU, the other on the rest.

    Measured here (2 cores, load 6-10, composed layout, 15 s runs): late commands 34-40 % unpinned,
    8-13 % pinned, and CPU per tick 1.55 -> 1.26 ms: a loop left to the scheduler is moved between
    the cores (its caches cold on the new one) and shares a core with its listeners. Empty (any
    CPU) on a machine of one CPU, or where affinity is not supported.
    """
    if not hasattr(os, "sched_getaffinity"):
        return ()
    cpus = sorted(os.sched_getaffinity(0))
    if len(cpus) < 2:
        return ()
    return (cpus[-1],) if loop else tuple(cpus[:-1])


def request_cpus(cpus: Sequence[int]) -> str:
    """Run this process (and the threads it starts from now on) on `cpus` only; what happened, to be logged."""
    if not cpus:
        return "any CPU"
    try:
        os.sched_setaffinity(0, cpus)
    except (OSError, AttributeError) as error:
        return f"any CPU: CPUs {list(cpus)} not permitted ({error})"
    return f"CPU {', '.join(map(str, cpus))}"


def place_side_thread() -> str:
    """Put the calling thread (a helper of a loop's process) where it cannot hold up the loop's thread.

    A SCHED_FIFO thread is not preempted by another of its priority: a helper thread at the loop's
    priority on the loop's CPU ran its 3-13 ms jobs to the end while the loop's timer had fired
    (that was most of the composed layout's late commands in saccades). Here the helper runs one
    below the process's SCHED_FIFO priority, so the loop preempts it and gets the GIL back within the
    switch interval, and, when the process was placed on some of this machine's CPUs, on the others.
    What happened, to be logged.
    """
    done = []
    try:
        if os.sched_getscheduler(0) == os.SCHED_FIFO:
            priority = os.sched_getparam(0).sched_priority
            if priority > 1:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority - 1))
                done.append(f"SCHED_FIFO priority {priority - 1}")
        elsewhere = sorted(_START_CPUS - os.sched_getaffinity(0))
        if elsewhere:
            os.sched_setaffinity(0, elsewhere)
            done.append(f"CPU {', '.join(map(str, elsewhere))}")
    except (OSError, AttributeError) as error:
        done.append(f"left as it was ({error})")
    return ", ".join(done) or "as the process"


def request_realtime_priority(priority: int) -> str:
    """Run this process (its threads, and those it starts from now on) SCHED_FIFO at `priority`, if permitted.

    What a real-time control loop does on Linux (ros2_control does the same): other work on the
    machine then waits for the loop rather than the loop for it. Returns what happened, to be
    logged; without the permission the process runs on with normal scheduling.

    The threads the imports started (rclpy's, a BLAS pool) are set too, so that none of a
    real-time process's threads waits behind the real-time load: a process killed with SIGKILL is
    reported to its parent only once its last thread has run to its exit.
    """
    if priority == 0:
        return "normal scheduling"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as error:
        return f"normal scheduling: SCHED_FIFO {priority} not permitted ({error})"
    for thread in _other_threads():
        with suppress(ProcessLookupError):  # it ended meanwhile
            os.sched_setscheduler(thread, os.SCHED_FIFO, os.sched_param(priority))
    return f"SCHED_FIFO priority {priority}"


def request_normal_scheduling() -> None:
    """Every thread of this process back at normal scheduling (SCHED_OTHER): request_realtime_priority undone.

    Also what a child forked from a real-time process runs first (a preexec_fn): it has one thread there.
    """
    for thread in [0, *_other_threads()]:
        with suppress(ProcessLookupError, PermissionError):  # ended meanwhile; or not ours to set
            os.sched_setscheduler(thread, os.SCHED_OTHER, os.sched_param(0))


def _other_threads() -> list[int]:
    """The ids of this process's threads but the calling one (none known without /proc)."""
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task") if int(tid) != threading.get_native_id()]
    except OSError:
        return []


def run_nodes(factories: Sequence[NodeFactory], args: Sequence[str] | None = None, description: str = "") -> int:
    """Build the nodes, spin them on one executor until Ctrl-C/SIGTERM, stop them cleanly."""
    options, full = parse_runtime_args(args, description)
    supervisor = die_with_supervisor()
    stop = _StopRequest()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    signal.signal(ORPHANED_SIGNAL, stop)
    scheduling = request_realtime_priority(options.realtime_priority)  # before rclpy starts its threads
    placement = request_cpus(options.cpus)
    use_short_lease(os.environ)  # started by hand too, before DDS reads its profiles
    rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Node] = []
    executor = make_executor(options.executor)
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        if options.realtime_priority or options.cpus:
            nodes[0].get_logger().info(f"this process runs with {scheduling} on {placement}")
        # Not spin(): the events executor's spin() stays in C++ and never returns. Not spin_once()
        # in a loop either: back in Python after every callback costs about a tenth of a tick.
        # Spinning on the stop future returns on a signal or every 0.1 s to look at the supervisor.
        while not stop.requested and executor.context.ok():
            executor.spin_until_future_complete(stop.future, timeout_sec=0.1)
            if supervisor is not None and os.getppid() != supervisor:
                stop.orphaned = True
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (GazeError, InvalidParameterValueException, InvalidParameterTypeException) as error:
        print(f"error: {error}", file=sys.stderr)
        status = 2
    finally:
        _stop_all(nodes, executor, stop.orphaned)
    return status


def _stop_all(nodes: Sequence[Node], executor: Executor, orphaned: bool) -> None:
    """Each node's last words, then the teardown: at once if the supervisor is gone, else within its deadline."""
    for node in nodes:
        stop_node(node)
    if orphaned:
        print("the supervisor is gone: outputs zeroed, ending now", file=sys.stderr, flush=True)
        os._exit(1)
    with teardown_deadline():
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
