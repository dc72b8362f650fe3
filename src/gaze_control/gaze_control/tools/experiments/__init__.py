"""The paper's experiments (section VI) on the simulated head: plan, run, analyse, report.

`plan` makes the runs (target scripts after the warm-up), `run` executes them on the lockstep
suite and records their bags, `analysis` computes each run's report from its bag, `saccades` is
the one saccade analysis (also the benchmark's and the tests'), `report` writes the reports as
Markdown and JSON, `cli` is `gaze-experiment`.
"""

from gaze_control.tools.experiments.analysis import RunReport, analyse
from gaze_control.tools.experiments.cli import main
from gaze_control.tools.experiments.plan import DWELL, EXPERIMENTS, ExperimentError, Pursuit, Run, Variation, plan
from gaze_control.tools.experiments.report import markdown, write_report
from gaze_control.tools.experiments.run import execute, run_all
from gaze_control.tools.experiments.saccades import SaccadeReport, Samples, saccade_reports

__all__ = [
    "DWELL", "EXPERIMENTS", "ExperimentError", "Pursuit", "Run", "RunReport", "SaccadeReport", "Samples", "Variation",
    "analyse",
    "execute", "main", "markdown", "plan", "run_all", "saccade_reports", "write_report",
]
