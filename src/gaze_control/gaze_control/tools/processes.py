"""Child processes of the suite: their command lines, environment, supervision and stopping."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from contextlib import suppress
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from gaze_msgs_py.discovery import use_short_lease
from gaze_msgs_py.runtime import ORPHANED_SIGNAL, SUPERVISOR_ENV, request_normal_scheduling, signal_on_parent_death

# The ROS wheels re-exec Python with these set; a child must bootstrap its own environment.
_WHEELS_MARKER = "_ROS_WHEELS_BOOTSTRAP_COMPLETE"


def child_environment(base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment for a child process of ours.

    Under the ROS wheels, LD_LIBRARY_PATH was extended by the bootstrapper for this venv: the
    child gets it back without this venv's entries and without the marker, so it bootstraps
    itself (also from another environment). On a stock ROS install nothing changes. Discovery
    stays on this machine unless the user chose otherwise, and a killed child leaves the graph
    within seconds (gaze_msgs_py.discovery).
    """
    env = dict(os.environ if base is None else base)
    if env.pop(_WHEELS_MARKER, None) is not None:
        prefix = str(Path(sys.prefix).resolve())
        kept = [part for part in env.get("LD_LIBRARY_PATH", "").split(os.pathsep)
                if part and not str(Path(part).resolve()).startswith(prefix)]
        if kept:
            env["LD_LIBRARY_PATH"] = os.pathsep.join(kept)
        else:
            env.pop("LD_LIBRARY_PATH", None)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    use_short_lease(env)
    # Our own supervisor is not the child's: start_child names us; any other child has none.
    env.pop(SUPERVISOR_ENV, None)
    return env


@dataclass
class Child:
    """A started child process of the suite, by node name."""

    name: str
    process: subprocess.Popen[bytes]

    @property
    def running(self) -> bool:
        """Whether the process has not exited yet."""
        return self.process.poll() is None


def start_child(name: str, argv: Sequence[str], env: Mapping[str, str] | None = None,
                start_priority: int = 0) -> Child:
    """Start a child in its own session, told our pid so that it dies with us.

    Its own session: a Ctrl-C on the terminal reaches the supervisor only, which then stops the
    children in order (so the driver zeroes its current last). Out of the terminal's reach, the
    child dies with us however we end (SIGKILL included), from its fork on, while it still imports
    too; gaze_msgs_py.runtime.die_with_supervisor, called by every node process, checks it again.
    With `start_priority` it starts SCHED_FIFO at that priority where permitted, so that its
    start-up does not wait behind the machine's other work; without, with normal scheduling
    whatever ours is (a node chooses its own once it runs).
    """
    environment = child_environment(env)
    supervisor = os.getpid()
    environment[SUPERVISOR_ENV] = str(supervisor)
    process = subprocess.Popen(list(argv), env=environment, start_new_session=True,
                               preexec_fn=lambda: _in_child(supervisor, start_priority))
    return Child(name, process)


# What keeps a CPU awake: a busy loop, at SCHED_IDLE (it runs only when nothing else on its CPU wants to).
_BUSY_LOOP = "while True:\n    pass\n"


def keep_cpus_awake(cpus: Sequence[int]) -> list[Child]:
    """A busy SCHED_IDLE process on each of `cpus`, dying with us: none of those CPUs ever idles.

    On a virtual machine an idle CPU halts (an exit to the hypervisor) and a 1 kHz loop woken
    there starts late and with cold caches; every other task, of any policy, preempts these at once.
    """
    supervisor = os.getpid()
    return [Child(f"awake-cpu{cpu}", subprocess.Popen(
        [sys.executable, "-S", "-c", _BUSY_LOOP], env=child_environment(), start_new_session=True,
        preexec_fn=partial(_awake_child, supervisor, cpu))) for cpu in cpus]


def _awake_child(supervisor: int, cpu: int) -> None:
    """In the forked child of keep_cpus_awake: die with the supervisor, on `cpu` only, at SCHED_IDLE."""
    _die_with(supervisor, signal.SIGKILL)
    os.sched_setaffinity(0, {cpu})
    os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))


def _in_child(supervisor: int, start_priority: int) -> None:
    """In the forked child: die with the supervisor from the start, also while still importing."""
    _die_with(supervisor, ORPHANED_SIGNAL)
    if start_priority:
        with suppress(PermissionError):  # not permitted: normal scheduling, as without start_priority
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(start_priority))
            return
    request_normal_scheduling()


def _die_with(supervisor: int, signum: int) -> None:
    """In a forked child: `signum` when the supervisor ends; ended now if it already has (between fork and prctl)."""
    signal_on_parent_death(signum)
    if os.getppid() != supervisor:
        os._exit(1)


def stop_children(children: Sequence[Child], timeout: float = 10.0) -> dict[str, int]:
    """SIGTERM to each (last first), SIGKILL to those still there after `timeout`; their exit codes.

    SIGTERM, not SIGINT: a child still importing when the stop comes (its handler not yet
    installed) then just ends, where SIGINT would print a KeyboardInterrupt traceback.
    """
    for child in reversed(children):
        if child.running:
            child.process.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + timeout
    for child in children:
        try:
            child.process.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            child.process.send_signal(signal.SIGKILL)
    for child in children:
        child.process.wait()
    return {child.name: child.process.returncode for child in children}


def exit_description(returncode: int) -> str:
    """" (killed by SIGKILL)" for a negative exit code, "" otherwise."""
    if returncode >= 0:
        return ""
    try:
        return f" (killed by {signal.Signals(-returncode).name})"
    except ValueError:
        return f" (killed by signal {-returncode})"


def first_exited(children: Sequence[Child]) -> Child | None:
    """The first child that has exited, if any."""
    return next((child for child in children if not child.running), None)


def wait_for_exit(children: Sequence[Child], timeout: float) -> Child | None:
    """The first child that has exited, waiting at most `timeout` s for one; None if none did.

    Blocked on the children's pidfds, not polling: the kernel wakes the caller when one ends, so
    a supervisor may wait at a priority above the loop's without costing it a single wake-up.
    """
    dead = first_exited(children)
    if dead is not None or not children:
        return dead
    pidfds = [os.pidfd_open(child.process.pid) for child in children]  # not reaped yet: poll() reaps
    try:
        select.select(pidfds, [], [], timeout)
    finally:
        for pidfd in pidfds:
            os.close(pidfd)
    return first_exited(children)
