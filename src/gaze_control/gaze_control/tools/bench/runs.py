"""The `saccades` experiment runs of the benchmark: every plant and mode over DDS, and one run in one process."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from gaze_control.tools.bench.rates import bag_timing
from gaze_control.tools.bench.settings import MODES, suite_params
from gaze_control.tools.experiments import RunReport, run_all


@dataclass(frozen=True)
class ExperimentResults:
    """The benchmark's experiment runs and the lockstep rates read from their bags."""

    reports: list[RunReport]  # nodes in their own processes, every plant and mode
    in_process: RunReport  # the first plant's hybrid run again, all nodes in one process
    multi_process_rates: list[float]  # [ticks/s] of each of `reports`
    in_process_rate: float  # [ticks/s]

    @property
    def deterministic(self) -> bool:
        """The in-process run gave the multi-process run's saccades exactly (lockstep's promise)."""
        twin = next(r for r in self.reports if r.label == self.in_process.label)
        return twin.saccades == self.in_process.saccades


def run_experiments(plants: Sequence[Path], amplitudes: Sequence[float], work: Path) -> ExperimentResults:
    """Every plant and mode in separate processes, then the first plant's hybrid run in one process."""
    reports = []
    for plant in plants:
        reports += run_all("saccades", [suite_params(), plant], amplitudes, MODES, work / "bags", work / "report",
                           in_process=False)
    [in_process] = run_all("saccades", [suite_params(), plants[0]], amplitudes, ["hybrid"], work / "bags-in-process",
                           work / "report-in-process", in_process=True)
    return ExperimentResults(reports, in_process, [bag_timing(Path(r.bag)).ticks_per_second for r in reports],
                             bag_timing(Path(in_process.bag)).ticks_per_second)
