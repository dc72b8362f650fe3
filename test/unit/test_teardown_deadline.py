"""A process stuck in its teardown ends anyway: a deadlock that holds the GIL cannot keep it alive."""

from __future__ import annotations

import subprocess
import sys
import time

# ctypes.PyDLL keeps the GIL through the call, as a deadlocked DDS teardown does: no Python
# handler or thread runs until it returns (30 s here, far past the deadline).
_STUCK_TEARDOWN = """
import ctypes
from gaze_msgs_py.runtime import teardown_deadline
with teardown_deadline(0.5):
    ctypes.PyDLL(None).sleep(30)
"""


def test_a_teardown_that_holds_the_gil_ends_at_its_deadline_with_the_tracebacks() -> None:
    started = time.monotonic()
    result = subprocess.run([sys.executable, "-c", _STUCK_TEARDOWN], capture_output=True, text=True, timeout=20)
    elapsed = time.monotonic() - started
    assert result.returncode == 1, result.stderr
    assert elapsed < 15, f"the stuck teardown ended only after {elapsed:.1f} s"
    assert "Timeout (0:00:00.5" in result.stderr and "<string>" in result.stderr, result.stderr


def test_a_teardown_within_its_deadline_leaves_the_process_alone() -> None:
    script = ("import time\nfrom gaze_msgs_py.runtime import teardown_deadline\n"
              "with teardown_deadline(0.3):\n    pass\ntime.sleep(0.8)\nprint('still here')")
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=20)
    assert result.returncode == 0 and "still here" in result.stdout, result.stderr
