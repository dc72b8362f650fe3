"""Allowed ranges of numbers and the one check of them (ROS-free, so the cores use it too).

A `Range` is plain data: the cores check their configs against a table of them, and the node
parameter schemas (gaze_msgs_py.parameters) are built from the same tables, so a range is written
once. Every refusal names the field, the value and what is allowed, in one style.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from gaze_msgs_py.errors import ParameterValueError

__all__ = ["Range", "check_fields", "out_of_range"]


def out_of_range(
    name: str, value: object, allowed: str, error: type[ParameterValueError] = ParameterValueError
) -> ParameterValueError:
    """The error for `name` = `value` outside `allowed`: the one message style of every check."""
    return error(f"{name} = {value!r} is out of range: allowed {allowed}")


@dataclass(frozen=True)
class Range:
    """Finite numbers between `low` and `high` (None: unbounded), each end closed unless marked open."""

    low: float | None
    high: float | None
    unit: str = ""
    low_open: bool = False
    high_open: bool = False
    integer: bool = False

    def __str__(self) -> str:
        unit = f" {self.unit}" if self.unit else ""
        kind = "integers in " if self.integer else ""
        if self.low is not None and self.high is not None:
            opening, closing = "(" if self.low_open else "[", ")" if self.high_open else "]"
            return f"{kind}{opening}{self.low:g}, {self.high:g}{closing}{unit}"
        if self.low is not None:
            return f"{kind}{'>' if self.low_open else '>='} {self.low:g}{unit}"
        if self.high is not None:
            return f"{kind}{'<' if self.high_open else '<='} {self.high:g}{unit}"
        return f"{kind}any finite number{unit}"

    def contains(self, value: object) -> bool:
        """Whether `value` is a finite number (an integer if required) within the range; never a bool."""
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            return False
        if self.integer and not isinstance(value, int):
            return False
        if not math.isfinite(value):
            return False
        if self.low is not None and (value <= self.low if self.low_open else value < self.low):
            return False
        return self.high is None or (value < self.high if self.high_open else value <= self.high)

    def check(self, name: str, value: object, error: type[ParameterValueError] = ParameterValueError) -> None:
        """Raise `error` (a ParameterValueError) naming field, value and range unless the range holds `value`."""
        if not self.contains(value):
            raise out_of_range(name, value, str(self), error)


def check_fields(
    config: object,
    ranges: Mapping[str, Range],
    *,
    prefix: str = "",
    error: type[ParameterValueError] = ParameterValueError,
) -> None:
    """Check each field of `config` named in `ranges` against its range; errors name `prefix` + field."""
    for name, allowed in ranges.items():
        allowed.check(prefix + name, getattr(config, name), error)
