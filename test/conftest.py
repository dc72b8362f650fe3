"""Shared test fixtures: a private ROS domain and Context per test, spinning until a condition.

Each test claims a ROS_DOMAIN_ID nobody else on this machine holds (an flock on a file per
domain, released when the test ends), so concurrent test runs never hear each other, and no test
leaves a process of its own running for the next ones (a suite left at real-time priority starves
every later test).
"""

from __future__ import annotations

import fcntl
import itertools
import os
import signal
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

from gaze_msgs_py.discovery import use_short_lease

if TYPE_CHECKING:
    from rclpy.context import Context

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
# The tests' own participants announce themselves as the suite's do (every 0.5 s, not Fast DDS's
# 3 s): another driver on the domain is then found within driver_check_time.
use_short_lease(os.environ)

REPO = Path(__file__).resolve().parents[1]
CONFIG = REPO / "config"
_LOCK_DIR = Path(os.environ.get("GAZE_DOMAIN_LOCKS", "/tmp/gaze_head_domain_locks"))
# 0 is everybody's default; ids above 101 are spread over so many ports that some clash.
_DOMAINS = range(1, 101)
_TESTS_SEEN = itertools.count()


def _running_children() -> list[int]:
    """This process's children that still run (zombies have ended)."""
    children = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except (FileNotFoundError, ProcessLookupError, IndexError):
            continue
        if int(fields[1]) == os.getpid() and fields[0] != "Z":
            children.append(int(stat.parent.name))
    return children


@pytest.fixture(autouse=True)
def no_process_left_behind() -> Iterator[None]:
    """After each test, kill what it started and did not stop (its children die with it), and say so."""
    yield
    left = _running_children()
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + 5.0
    while _running_children() and time.monotonic() < deadline:
        time.sleep(0.05)
    if left:
        warnings.warn(f"the test left {len(left)} process(es) running (pids {left}): killed", stacklevel=1)


@pytest.fixture
def domain_id() -> Iterator[int]:
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    # Consecutive tests take different domains: nothing left of one test reaches the next.
    start = (os.getpid() + next(_TESTS_SEEN)) % len(_DOMAINS)
    for offset in range(len(_DOMAINS)):
        candidate = _DOMAINS[(start + offset) % len(_DOMAINS)]
        handle = open(_LOCK_DIR / f"{candidate}.lock", "w")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            yield candidate
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
            handle.close()
        return
    pytest.fail("no free ROS_DOMAIN_ID in 1..100: too many test runs at once")


@pytest.fixture
def ros_context(domain_id: int) -> Iterator[Context]:
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    yield context
    rclpy.try_shutdown(context=context)


@pytest.fixture
def child_env(domain_id: int) -> dict[str, str]:
    """The environment for a child process that must share this test's domain.

    The test run is its supervisor: a bring-up or node started with it dies with pytest, also when
    pytest is killed, instead of running on unsupervised and loading the machine.
    """
    from gaze_msgs_py.runtime import SUPERVISOR_ENV

    return {**os.environ, "ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
            SUPERVISOR_ENV: str(os.getpid())}

