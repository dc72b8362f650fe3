"""The experiments' report as Markdown and JSON."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path

from gaze_control.tools.experiments.analysis import RunReport


def markdown(reports: Sequence[RunReport]) -> str:
    """The saccade table of every run, then one line per run (convergence, pursuit, modes, bag)."""
    lines = ["| plant | mode | A [deg] | dir | settle [ms] | minimum [ms] | ratio | achievable [ms] | "
             "ratio to achievable | overshoot [deg] | current sign switches |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for report in reports:
        for s in report.saccades:
            settle = f"{s.settle_ms:.0f}" if s.settled else f"> {s.settle_ms:.0f} (not settled)"
            lines.append(f"| {s.plant} | {s.mode} | {s.amplitude_deg:g} | {s.direction} | {settle} | "
                         f"{s.minimum_ms:.1f} | {s.ratio:.3f} | {s.achievable_ms:.0f} | {s.achievable_ratio:.3f} | "
                         f"{s.overshoot_deg:.3f} | {s.sign_switches} |")
    extra = []
    for report in reports:
        convergence = "not within the run" if report.convergence_s is None else f"{report.convergence_s:.2f} s"
        line = f"- {report.label}: estimates converged (pan J within 3 %) at {convergence}"
        if report.reconvergence_s is not None:
            line += f", again {report.reconvergence_s:.2f} s after the camera swap"
        if report.pursuit_rms_deg is not None:
            line += f"; pursuit RMS error after the first period {report.pursuit_rms_deg:.4f} deg to the ramps"
            if report.pursuit_sine_rms_deg is not None:
                line += f", {report.pursuit_sine_rms_deg:.4f} deg to the sine"
        if report.mode_switches is not None:
            line += f"; controller mode changes {report.mode_switches}"
        extra.append(line + f"; bag {report.bag}")
    return "\n".join(lines + [""] + extra) + "\n"


def write_report(reports: Sequence[RunReport], out: Path, name: str) -> tuple[Path, Path]:
    """`name`.md and `name`.json in `out`; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    md, js = out / f"{name}.md", out / f"{name}.json"
    md.write_text(f"# gaze-experiment {name}\n\n" + markdown(reports))
    js.write_text(json.dumps([asdict(r) for r in reports], indent=2))
    return md, js
