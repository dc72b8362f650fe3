"""A real-time recording's window (io.recording_window) when the driver resynchronised its schedule.

A driver far behind its wall-clock schedule gives the missed ticks up and starts the schedule
again from now; its stamps go on without a gap. The recorder must neither take those ticks for
lost samples nor move the driver's schedule: each sample after the resync arrives D ticks later
than the old schedule says.
"""

from __future__ import annotations

from gaze_control.io.recording_window import STALL_NS, RecordingWindow

T = 1_000_000  # [ns] a tick
T0 = 5_000_000_000  # [ns, monotonic] when tick 0 was due
D = 1_900  # ticks given up by one resync


def _resynchronised(window: RecordingWindow, told: bool) -> int:
    """Samples 0..3999 on time, a resync of D ticks after 2000 (said in the driver's status if `told`); the last."""
    for k in range(4000):
        if k == 2000 and told:
            window.dropped = D
        window.arrived(k * T, T0 + (k + (D if k >= 2000 else 0)) * T + 100_000, schedule=True)
    return 3999


def test_a_resynchronised_schedule_loses_no_sample_and_keeps_the_drivers_end() -> None:
    window = RecordingWindow(T)
    newest = _resynchronised(window, told=True)
    arrival = T0 + (newest + D) * T + 100_000
    window.stopped_ns = arrival + 10 * T  # stopped 10 ticks after the newest sample: it was due up to there
    assert window.window("joint_states", 0) == (0, newest)
    assert window.offset_ns == T0 + 100_000
    # The driver ended meanwhile; the recorder stalled 1 s earlier, long before the newest sample was due:
    # that hides nothing.
    window.stopped_ns = arrival + 10 * STALL_NS
    assert window.unknown_end([(arrival - 1_000 * T, arrival - 1_000 * T + 2 * STALL_NS)]) is None
    # A stall right after the newest sample does hide the end.
    stall = (arrival + T, arrival + 3 * STALL_NS)
    assert window.unknown_end([stall]) == stall


def test_without_the_drivers_word_a_resync_would_make_an_earlier_stall_an_unknown_end() -> None:
    # What the recorder did before it read `dropped_ticks`: the newest sample due D ticks early.
    window = RecordingWindow(T)
    newest = _resynchronised(window, told=False)
    arrival = T0 + (newest + D) * T + 100_000
    window.stopped_ns = arrival + 10 * STALL_NS
    early = (arrival - 1_000 * T, arrival - 1_000 * T + 2 * STALL_NS)
    assert window.unknown_end([early]) == early
