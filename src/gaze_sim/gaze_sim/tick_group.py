"""Several heads' simulated drivers on one lockstep clock.

Each head keeps its own driver node (its namespace, plant, limits, diagnostics); the group makes
them tick together: tick k+1 comes for every head once every head's command of tick k arrived, and
the first head's driver publishes the one /clock of all. So the sample stamps of all heads are
those of the one clock, each head's nodes take them (StampGate), and a run stays deterministic.
A head whose command is late resyncs itself (stall_resync); a head whose driver still waits for
its readers holds every head at tick 0, and the drivers' diagnostics say which head and what for.
"""

from __future__ import annotations

from typing import Protocol

from gaze_msgs_py.errors import GazeError


class Driver(Protocol):
    """What the group needs of a head's driver (gaze_sim.node.GazeSim)."""

    def advance(self) -> None:
        """The next tick, with the commands the driver holds."""

    def get_fully_qualified_name(self) -> str:
        """The node's name with its namespace."""


class TickGroup:
    """The drivers of several heads in one process: one tick, one clock."""

    def __init__(self) -> None:
        self._members: list[Driver] = []
        self._ready: set[int] = set()  # id() of the members whose command of this tick is there

    def join(self, driver: Driver) -> bool:
        """Add a head's driver; whether it owns the clock (the first one does)."""
        if any(member.get_fully_qualified_name() == driver.get_fully_qualified_name() for member in self._members):
            raise GazeError(f"{driver.get_fully_qualified_name()} is in the tick group already: one driver per head")
        self._members.append(driver)
        return len(self._members) == 1

    @property
    def clock_owner(self) -> Driver:
        """The driver that publishes /clock."""
        return self._members[0]

    def waiting_for(self, driver: Driver) -> list[str]:
        """The members the present tick waits for, once `driver`'s command of it is in (else none)."""
        if id(driver) not in self._ready:
            return []
        return [member.get_fully_qualified_name() for member in self._members if id(member) not in self._ready]

    def ready(self, driver: Driver) -> None:
        """`driver` has the command of the present tick; every head advances once all have theirs."""
        self._ready.add(id(driver))
        if len(self._ready) < len(self._members):
            return
        self._ready.clear()
        for member in self._members:
            member.advance()
