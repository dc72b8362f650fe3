"""Compute time per sample of each core step, replaying the inputs of a closed-loop run."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import TypeVar

import numpy as np

from gaze_control.core.control.hybrid import ControlMode, ControlOutput, HybridController, Target
from gaze_control.core.estimation.kalman import KalmanFilter, StateEstimate
from gaze_control.core.estimation.parameter_estimation import ParameterEstimator
from gaze_control.tools.bench.loop import LoopRecord, LoopSetup, new_axis

T = TypeVar("T")


def timed_calls(function: Callable[..., T], arguments: Iterable[Sequence[object]]) -> tuple[list[float], list[T]]:
    """The wall time [s] of each call, perf_counter around it alone, and its result."""
    durations, results = [], []
    clock = time.perf_counter_ns
    for args in arguments:
        began = clock()
        result = function(*args)
        durations.append((clock() - began) * 1e-9)
        results.append(result)
    return durations, results


@dataclass(frozen=True)
class Timing:
    """Statistics of one core step's call times over one class of samples."""

    step: str
    case: str
    mean: float  # [s]
    median: float  # [s]
    p99: float  # [s]
    calls: int


def timing(step: str, case: str, durations: Sequence[float]) -> Timing:
    """The mean, median and 99th percentile of `durations`."""
    values = np.asarray(durations)
    return Timing(step, case, float(values.mean()), float(np.median(values)), float(np.percentile(values, 99.0)),
                  values.size)


def _replayed(replays: int, make: Callable[[], Callable[..., T]],
              arguments: Sequence[Sequence[object]]) -> tuple[list[float], list[T]]:
    """Every replay on a fresh instance: the steps keep state, and it must be the recorded one's."""
    durations: list[float] = []
    results: list[T] = []
    for _ in range(replays):
        d, r = timed_calls(make(), arguments)
        durations += d
        results += r
    return durations, results


def _split(step: str, durations: Sequence[float], labels: Sequence[str]) -> list[Timing]:
    return [timing(step, label, [d for d, case in zip(durations, labels, strict=True) if case == label])
            for label in sorted(set(labels))]


ControllerStep = Callable[[Target, StateEstimate, tuple[float, ...]], ControlOutput]


def _controller_step(setup: LoopSetup, mode: ControlMode) -> ControllerStep:
    controller = HybridController(replace(setup.controller, control_mode=mode))
    model, plant = setup.model, setup.axis.plant

    def step(target: Target, state: StateEstimate, in_flight: tuple[float, ...]) -> ControlOutput:
        return controller.step(target, state, model, torque_constant=plant.torque_constant,
                               max_current=setup.axis.max_current, previous_commands=in_flight)

    return step


def core_timings(setup: LoopSetup, record: LoopRecord, replays: int) -> list[Timing]:
    """Each core step fed the recorded inputs of a closed-loop run, `replays` times over."""
    samples = [(k, p, i) for k, (p, i) in enumerate(zip(record.measured, record.applied, strict=True))]
    rows = [timing("SimulatedAxis.advance", "all samples",
                   _replayed(replays, lambda: new_axis(setup).advance, [(c,) for c in record.commands])[0])]
    durations, estimates = _replayed(
        replays, lambda: ParameterEstimator(setup.estimator, sample_time=setup.sample_time).update, samples)
    rows += [timing("ParameterEstimator.update", "all samples", durations),
             timing("ParameterEstimator.update", "RLS-updating samples",
                    [d for d, e in zip(durations, estimates, strict=True) if e.updated])]
    durations, _ = _replayed(replays, lambda: KalmanFilter(setup.kalman, sample_time=setup.sample_time).step,
                             [(*s, setup.model) for s in samples])
    rows.append(timing("KalmanFilter.step", "all samples", durations))
    controller_inputs = list(zip(record.targets, record.states, record.in_flight, strict=True))
    for mode in ControlMode:
        durations, outputs = _replayed(replays, partial(_controller_step, setup, mode), controller_inputs)
        rows += _split(f"HybridController.step {mode.value}", durations, [o.mode.name.lower() for o in outputs])
    return rows


def timer_overhead(calls: int = 20000) -> float:
    """Mean time [s] the measurement adds to a call: that of an empty one."""
    return float(np.mean(timed_calls(lambda: None, [()] * calls)[0]))


WAKE_PAUSE = 6e-4  # [s]: about what a 1 kHz tick sleeps when its work takes 0.4 ms


def median_after(work: Callable[[], object], pause: Callable[[], object], calls: int) -> float:
    """The median wall time [s] of `work()` called right after `pause()`, `calls` times."""
    durations, _ = timed_calls(work, _after_pauses(pause, calls))
    return float(np.median(durations))


def _after_pauses(pause: Callable[[], object], calls: int) -> Iterator[tuple[()]]:
    """No arguments, `calls` times, each after `pause()` (timed_calls takes the next outside its timing)."""
    for _ in range(calls):
        pause()
        yield ()


def wake_penalty(setup: LoopSetup, record: LoopRecord, calls: int = 2000) -> tuple[float, float]:
    """The Kalman step's median time [s] back to back, and right after a WAKE_PAUSE sleep.

    The same call, the same inputs (the recorded run's, in order): what differs is what happened
    to the core meanwhile. A real-time tick wakes from such a sleep every period; on this shared
    machine others run in the gap and its caches are cold when it comes back (issue 9, item 2).
    """
    samples = [(k, p, i, setup.model) for k, (p, i) in enumerate(zip(record.measured, record.applied, strict=True))]
    medians = []
    for pause in (lambda: None, partial(time.sleep, WAKE_PAUSE)):
        kalman = KalmanFilter(setup.kalman, sample_time=setup.sample_time)
        feed = iter(samples * (calls // len(samples) + 1))
        medians.append(median_after(lambda: kalman.step(*next(feed)), pause, calls))
    return medians[0], medians[1]


def wake_penalty_line(setup: LoopSetup, record: LoopRecord) -> str:
    """The wake penalty as the bench prints it."""
    back, woken = wake_penalty(setup, record)
    return (f"KalmanFilter.step back to back {back * 1e6:.1f} us, right after a {WAKE_PAUSE * 1e3:.1f} ms sleep "
            f"{woken * 1e6:.1f} us ({woken / back:.1f}x): what every operation of a real-time tick pays for waking "
            f"(load average {', '.join(f'{v:.2f}' for v in os.getloadavg())}).\n")
