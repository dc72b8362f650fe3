"""`make demo`: the paper's saccade experiment on the 3c and 5c heads, for the three controllers.

Each run brings the suite up in the lockstep simulator (separate processes), converges the
estimators, runs the saccades, records a bag and reports from it; one table for both heads.
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from gaze_control.tools.config_files import config_dir
from gaze_control.tools.experiments import markdown, run_all, write_report
from gaze_msgs_py.errors import GazeError


def main(argv: Sequence[str] | None = None) -> int:
    """`make demo`: run the saccade experiments and write bags, report and figures; the exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path.cwd() / "out" / "demo",
                        help="bags, report and figures (default: out/demo here)")
    parser.add_argument("--in-process", action="store_true")
    options = parser.parse_args(argv)
    shutil.rmtree(options.out, ignore_errors=True)
    reports = []
    try:
        config = config_dir()
        for plant in ("head_3c", "head_5c"):
            reports += run_all("saccades", [config / "suite.yaml", config / f"{plant}.yaml"],
                               [math.radians(a) for a in (10.0, 20.0, 30.0)], ["hybrid", "paper", "state_space"],
                               options.out / "bags", options.out / "report", in_process=options.in_process)
    except GazeError as error:
        print(f"demo: {error}", file=sys.stderr)
        return 2
    md, js = write_report(reports, options.out / "report", "saccades")
    print(markdown(reports))
    print(f"report: {md} and {js}\nfigures: {options.out / 'report' / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
