"""Which parameter estimates belong to which sample: the loop's pairing rule (ROS-free).

/head/parameter_estimates carries no stamp (Float64MultiArray), so the rule is by order: the
parameter estimator answers samples k = 0, P, 2P, ... (P = estimates_period) with one message
each, in order, over a reliable, transient-local topic. Message m therefore holds the estimates
computed from samples 0..m*P, and a consumer at sample k uses message k // P. In lockstep it
waits for that message, so every run pairs the same samples with the same estimates; in real
time it takes the newest it has.
"""

from __future__ import annotations

from typing import Generic, TypeVar

Estimates = TypeVar("Estimates")


class EstimatesPairing(Generic[Estimates]):
    """The parameter estimates a consumer holds, paired with samples by the rule above."""

    def __init__(self, period: int, *, lockstep: bool) -> None:
        if period < 1:
            raise ValueError(f"estimates_period must be >= 1 samples, got {period}")
        self.period = period
        self.lockstep = lockstep
        self._received: list[Estimates] = []
        self._first_kept = 0  # message number of _received[0]

    @property
    def received(self) -> int:
        """How many estimates messages have come in so far."""
        return self._first_kept + len(self._received)

    def add(self, estimates: Estimates) -> None:
        """Take the next estimates message (real time keeps only the newest)."""
        self._received.append(estimates)
        if not self.lockstep and len(self._received) > 1:
            # Real time uses the newest only: keep no history.
            del self._received[0]
            self._first_kept += 1

    def for_sample(self, index: int) -> Estimates | None:
        """The estimates to use at sample `index`; None: wait (lockstep) or none yet (real time)."""
        wanted = index // self.period
        if wanted >= self.received:
            if self.lockstep or not self._received:
                return None
            return self._received[-1]
        if wanted < self._first_kept:
            return self._received[0]
        # Older messages are never asked for again: samples come in order.
        drop = wanted - self._first_kept
        del self._received[:drop]
        self._first_kept = wanted
        return self._received[0]
