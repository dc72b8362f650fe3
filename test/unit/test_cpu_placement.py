"""Where a real-time bring-up runs its processes: the `--cpus` option and the loop's core."""

from __future__ import annotations

import os

import pytest

from gaze_control.tools.bringup import LOOP_NODES, Suite
from gaze_msgs_py.runtime import loop_cpus, parse_runtime_args

AVAILABLE = sorted(os.sched_getaffinity(0))


def test_cpus_option_takes_a_list_and_names_the_cpus_there_are(capsys: pytest.CaptureFixture[str]) -> None:
    options, _ = parse_runtime_args(["node", "--cpus", str(AVAILABLE[0])], "")
    assert options.cpus == (AVAILABLE[0],)
    assert parse_runtime_args(["node", "--cpus", ""], "")[0].cpus == ()
    with pytest.raises(SystemExit):
        parse_runtime_args(["node", "--cpus", "9999"], "")
    assert f"CPU(s) [9999] not available; allowed: {AVAILABLE}" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        parse_runtime_args(["node", "--cpus", "one"], "")
    assert "CPU numbers separated by commas" in capsys.readouterr().err


def test_the_loop_gets_the_last_cpu_and_the_listeners_the_rest() -> None:
    if len(AVAILABLE) < 2:
        assert loop_cpus(True) == loop_cpus(False) == ()
        return
    assert loop_cpus(True) == (AVAILABLE[-1],)
    assert loop_cpus(False) == tuple(AVAILABLE[:-1])


@pytest.mark.parametrize("layout", ["composed", "isolated", "single"])
@pytest.mark.parametrize("lockstep", [False, True])
def test_the_composed_layout_is_placed_in_real_time_only(layout: str, lockstep: bool) -> None:
    suite = Suite([], lockstep=lockstep, layout=layout)
    placed = []
    for group in suite.groups:
        argv = suite.argv(group, [])
        placed.append((any(entry.name in LOOP_NODES for entry in group), argv[argv.index("--cpus") + 1]))
    pinned = not lockstep and layout == "composed" and len(AVAILABLE) > 1
    rest = ",".join(map(str, AVAILABLE[:-1]))
    assert placed == [(loop, (str(AVAILABLE[-1]) if loop else rest) if pinned else "") for loop, _ in placed]
    assert any(loop for loop, _ in placed)
