"""The cases of issue 12 in one table: encoders, small steps, torque steps, camera swaps, fast pursuit.

Each case is one `gaze-experiment` run per mode (hybrid, and the paper's literal law and the
state-space baseline for comparison), all nodes in one process, lockstep, judged from the bag.
Per saccade both ratios: to the rest-to-rest bang-bang bound and to what an ideal bang-bang
scores with the loop's one sample of delay, the settle band and the 1 ms grid (achievable).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml

from gaze_control.tools.bench.settings import MODES, suite_params
from gaze_control.tools.experiments import Pursuit, RunReport, Variation, run_all
from gaze_msgs_py.parameters import load_yaml

# The plant file's fields a camera swap scales (inertia, and friction to match).
SCALED_FIELDS = ("inertia", "viscous_friction", "coulomb_friction")
SWAP_SCALES = (0.5, 2.5)
DEG = math.pi / 180.0


@dataclass(frozen=True)
class Case:
    """One row group of the table: an experiment with its variation."""

    name: str
    experiment: str  # saccades, camera-swap, pursuit
    amplitudes: tuple[float, ...]  # [rad]
    variation: Variation = Variation()
    plant_changes: tuple[tuple[str, float], ...] = ()  # gaze_sim pan fields set in an extra file
    swap_scale: float | None = None  # camera-swap: the plant scaled by this


def default_cases() -> list[Case]:
    """The issue's cases, each at the corners of its range."""
    big = (10 * DEG, 20 * DEG, 30 * DEG)
    cases = [Case(f"encoder {bits} bit, noise {noise:g} rad", "saccades", big, Variation(2**bits, noise))
             for bits, noise in ((12, 0.0), (12, 2e-4), (13, 2e-4), (14, 1e-4), (17, 2e-4), (20, 0.0), (20, 2e-4))]
    cases.append(Case("small steps 0.1-1 deg", "saccades", (0.05 * DEG, 0.1 * DEG, 0.25 * DEG, 0.5 * DEG)))
    cases.append(Case("torque step 1 N m at 120 ms of the -30 -> +30 saccade", "saccades", (30 * DEG,),
                      Variation(torque_step=(0.52, -1.0))))
    cases.append(Case("constant torque 1 N m", "saccades", (30 * DEG,), plant_changes=(("external_torque", -1.0),)))
    cases += [Case(f"camera swap to {scale:g}x inertia and friction", "camera-swap", (20 * DEG,), swap_scale=scale)
              for scale in SWAP_SCALES]
    for amplitude, frequency in ((20.0, 1.0), (10.0, 2.0)):
        for frame_rate in (1000.0, 30.0):
            pursuit = Pursuit(amplitude * DEG, frequency, 1.0 / frame_rate, max(3, math.ceil(1.5 * frequency)))
            cases.append(Case(f"pursuit {frequency:g} Hz +-{amplitude:g} deg, targets at {frame_rate:g} Hz",
                              "pursuit", (amplitude * DEG,), Variation(pursuit=pursuit)))
    return cases


def _plant_file(plant: Path, work: Path, name: str, changes: dict[str, float], scale: float = 1.0) -> Path:
    """A copy of the plant file with pan's (and, scaled, tilt's) fields changed."""
    document = load_yaml(plant.read_text())
    joints = document["/**/gaze_sim"]["ros__parameters"]
    for joint, values in joints.items():
        if not isinstance(values, dict):
            continue
        for field in SCALED_FIELDS:
            values[field] = values[field] * scale
        if joint == "pan":
            values.update(changes)
    path = work / f"{plant.stem}_{name}.yaml"
    path.write_text(yaml.safe_dump(document))
    return path


def run_case(case: Case, plant: Path, work: Path, modes: Sequence[str] = MODES) -> list[RunReport]:
    """Every mode of one case on one plant; bags and reports under work/<case index>."""
    work.mkdir(parents=True, exist_ok=True)
    params = [suite_params(), plant]
    if case.plant_changes:
        params = [suite_params(), _plant_file(plant, work, "changed", dict(case.plant_changes))]
    swap_to = None if case.swap_scale is None else _plant_file(plant, work, f"x{case.swap_scale:g}", {},
                                                                case.swap_scale)
    return run_all(case.experiment, params, case.amplitudes, modes, work / "bags", work / "report",
                   in_process=True, swap_to=swap_to, variation=case.variation)


def _saccade_rows(case: Case, reports: Sequence[RunReport]) -> list[str]:
    rows = []
    for report in reports:
        # The first saccade after a swap is judged apart from the later ones (targets 0.1 / 0.02 deg).
        first_after_swap = True
        for s in report.saccades:
            note = ""
            if "->" in s.plant:
                note, first_after_swap = ("first after the swap" if first_after_swap else "later"), False
            settle = f"{s.settle_ms:.0f}" if s.settled else f"> {s.settle_ms:.0f}"
            rows.append(f"| {case.name} | {s.plant} {note} | {s.mode} | {s.amplitude_deg:g} {s.direction} | {settle} | "
                        f"{s.minimum_ms:.1f} | {s.achievable_ms:.0f} | {s.ratio:.3f} | {s.achievable_ratio:.3f} | "
                        f"{s.overshoot_deg:.3f} | {100.0 * s.hold_risk:.1f} |")
    return rows


def _pursuit_rows(case: Case, reports: Sequence[RunReport]) -> list[str]:
    return [f"| {case.name} | {r.plant} | {r.mode} | pursuit | RMS to the sine {r.pursuit_sine_rms_deg:.4f} deg, "
            f"to the ramps between frames {r.pursuit_rms_deg:.4f} deg | | | | | | |" for r in reports
            if r.pursuit_sine_rms_deg is not None and r.pursuit_rms_deg is not None]


def cases_section(results: Sequence[tuple[Case, list[RunReport]]]) -> str:
    """One table of every case, mode and saccade (or pursuit error)."""
    lines = [
        "## The cases of issue 12 (real nodes in one process, lockstep, from the bags)",
        "",
        "ratio: settle time over the rest-to-rest bang-bang bound of the true plant (minimum); ratio to "
        "achievable: over what an ideal bang-bang scores when measured the same way (band entry on the 1 ms "
        "grid, one sample of actuation delay; in the band as read: once the reading is, which at a coarse "
        "encoder is nearer or farther than the band, core.encoder). Overshoot on the recorded encoder "
        "positions. Ideal hold: the chance that an axis held from the achievable settle time at the best "
        "point (the middle of the readings within the band) reads outside the band once before the next "
        "target, from the encoder's noise alone; above 0 no controller can promise every saccade. The "
        "README's saccade table shows the ratio to the rest-to-rest bound.",
        "",
        "| case | plant | mode | A [deg] dir | settle [ms] | minimum [ms] | achievable [ms] | ratio | "
        "ratio to achievable | overshoot [deg] | ideal hold reads outside [%] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case, reports in results:
        lines += _pursuit_rows(case, reports) if case.experiment == "pursuit" else _saccade_rows(case, reports)
    return "\n".join(lines) + "\n"


def run_cases(plant: Path, work: Path, cases: Sequence[Case] | None = None,
              modes: Sequence[str] = MODES) -> list[tuple[Case, list[RunReport]]]:
    """Every case on `plant`, in order."""
    return [(case, run_case(case, plant, work / f"case{index:02d}", modes))
            for index, case in enumerate(cases or default_cases())]
