"""The fault suite's kill cases: which deaths stop the current, and the count of samples at 0 A."""

from __future__ import annotations

import faulthandler
import math
import signal
import subprocess
import sys
import types

import pytest

from gaze_control.tools import faults
from gaze_control.tools.bringup import AUX_CONTAINER
from gaze_control.tools.processes import Child, wait_for_exit


@pytest.mark.parametrize(("name", "stops"), [("gaze_controller", True), ("state_estimator", True),
                                             ("parameter_estimator", False), (AUX_CONTAINER, False)])
def test_only_the_controller_or_state_estimator_dying_stops_the_current(name: str, stops: bool) -> None:
    # gaze_head_aux's death left the controller driving: waiting for its current to go to 0 A and flow
    # again waited out 30 s, and the head at its target 0.1 s after the kill was reported 30 s late.
    assert faults._stops_the_current(name) is stops


def test_zero_samples_counts_those_with_no_current_on_every_joint_since_the_tick() -> None:
    trace = faults.Trace()
    trace.applied = {9: {"pan": 0.0, "tilt": 0.0}, 10: {"pan": 0.0, "tilt": 0.0}, 11: {"pan": 0.0, "tilt": 0.2},
                     12: {"pan": 0.1, "tilt": 0.2}, 13: {"pan": 0.0, "tilt": 0.0}}
    assert faults.zero_samples(trace, 10) == 2


def test_a_kill_is_mid_saccade_only_between_its_start_and_its_target() -> None:
    # The monitor's own trace of the saccade from HOLD (+10 deg) to SACCADE (-10 deg): a kill
    # timed by what the monitor had seen landed after it (the verdict then said "(not mid-saccade)").
    trace = faults.Trace()
    for k, pan_deg in ((100, 10.0), (130, 5.1), (190, -10.0)):
        trace.positions[k] = {"pan": math.radians(pan_deg), "tilt": faults.HOLD["tilt"]}
        trace.applied[k] = {"pan": -10.0 if k == 130 else 0.0, "tilt": 0.0}
    under_way, note = faults._mid_saccade(trace, 130)
    assert under_way and "4.9 deg into the 20 deg saccade at 10.0 A" in note
    assert not faults._mid_saccade(trace, 100)[0]  # not yet moving
    assert not faults._mid_saccade(trace, 190)[0]  # at the target
    assert not faults._mid_saccade(trace, 150)[0]  # no sample of it in the trace
    # Where the monitor lacks the sample (it fell behind; a stopped suite's last ones never come), the trigger's.
    under_way, note = faults._mid_saccade(trace, 150, (150, math.radians(3.0)))
    assert under_way and "7.0 deg into the 20 deg saccade by the trigger's sample 150" in note
    # A killed controller's last command is for the sample before the trigger's: that one tells too.
    under_way, note = faults._mid_saccade(trace, 149, (150, math.radians(3.0)))
    assert under_way and "landed at sample 149" in note
    assert not faults._mid_saccade(trace, 148, (150, math.radians(3.0)))[0]  # further off: unknown


def test_a_sigterm_ends_the_run_at_the_next_spin_once() -> None:
    # Raised in the signal handler, the SystemExit could land in a callback inside rclpy's events
    # executor, which swallowed it: `timeout 90 gaze-faults ...` ran on for 12 minutes.
    harness = types.SimpleNamespace(executor_errors=0)
    faults._on_terminate(signal.SIGTERM, None)
    with pytest.raises(SystemExit) as stop:
        faults.Harness._spin(harness, lambda: None)  # type: ignore[arg-type]
    assert stop.value.code == 128 + signal.SIGTERM
    faults.Harness._spin(harness, lambda: None)  # type: ignore[arg-type]  # the stop on the way out spins on
    faulthandler.cancel_dump_traceback_later()  # the watchdog it armed would end this test run


def test_a_way_out_that_stalls_after_a_sigterm_is_ended_with_every_threads_stack() -> None:
    # Once a run sat idle for 5 min after a `timeout`'s SIGTERM; now the C watchdog ends it.
    stalls = ("import os, signal, time\n"
              "from gaze_control.tools import faults\n"
              "faults._TERMINATE_GRACE = 0.5\n"
              "signal.signal(signal.SIGTERM, faults._on_terminate)\n"
              "os.kill(os.getpid(), signal.SIGTERM)\n"
              "time.sleep(60)\n")  # a stall that never reaches the harness's next spin
    result = subprocess.run([sys.executable, "-c", stalls], capture_output=True, text=True, timeout=30)
    assert result.returncode == 1, result.stderr
    assert "Timeout (0:00:00.500000)!" in result.stderr  # faulthandler's report
    assert 'File "<string>", line 6 in <module>' in result.stderr  # where it stalled: the sleep


def test_the_supervisor_wakes_when_a_child_ends_and_names_it() -> None:
    # Blocked on the children's pidfds: the supervisor runs above the loop's priority without waking
    # it by polling, and a death is taken at once (with a 20 ms poll at SCHED_FIFO 1 it waited, 1.1 s,
    # for two busy SCHED_FIFO 18 processes).
    lasting = Child("lasting", subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"]))
    brief = Child("brief", subprocess.Popen([sys.executable, "-c", "pass"]))
    try:
        assert wait_for_exit([lasting], 0.05) is None  # nothing ended: None after the timeout
        dead = wait_for_exit([lasting, brief], 30.0)
        assert dead is brief and dead.process.returncode == 0
        assert wait_for_exit([lasting, brief], 30.0) is brief  # still the one that ended (reaped once)
    finally:
        lasting.process.kill()
        lasting.process.wait()
        brief.process.wait()
