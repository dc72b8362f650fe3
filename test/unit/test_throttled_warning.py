"""A loop in trouble says so once a second, with a count, not once a tick."""

from __future__ import annotations

from gaze_msgs_py.runtime import ThrottledWarning


class Logger:
    def __init__(self) -> None:
        self.lines: list[str] = []

    def warning(self, text: str) -> None:
        self.lines.append(text)


def test_a_warning_repeated_every_millisecond_gives_one_line_a_second_with_the_count() -> None:
    logger, now = Logger(), [0.0]
    warn = ThrottledWarning(logger, period=1.0, clock=lambda: now[0])  # type: ignore[arg-type]
    logged = []
    for tick in range(2500):
        now[0] = tick * 1e-3
        logged.append(warn(f"late at {tick}"))
    assert logger.lines == ["late at 0", "late at 1000 (1000 times in the last 1.0 s)",
                            "late at 2000 (1000 times in the last 1.0 s)"]
    assert sum(logged) == 3 and logged[0] and logged[1000] and logged[2000]


def test_a_rare_warning_is_logged_every_time_without_a_count() -> None:
    logger, now = Logger(), [0.0]
    warn = ThrottledWarning(logger, period=1.0, clock=lambda: now[0])  # type: ignore[arg-type]
    for t in (0.0, 5.0, 12.0):
        now[0] = t
        warn("timeout")
    assert logger.lines == ["timeout", "timeout", "timeout"]
