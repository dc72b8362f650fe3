"""The paper's experiments (section VI) on the simulated head, from one command.

    gaze-experiment saccades [--params FILE ...] [--bag DIR] [--out DIR] [--amplitudes 10,20,30]
                             [--modes hybrid,paper,state_space] [--in-process]
    gaze-experiment sawtooth | pursuit | camera-swap [--swap-to FILE]
    cases of issue 12: [--encoder-counts N] [--position-noise RAD] [--torque-step TIME:NM]
                       pursuit [--frequency HZ] [--amplitudes DEG] [--frame-rate HZ]
    gaze-experiment visual-pursuit [...]   (tools/visual_pursuit.py, its own options)

Each run brings the suite up on the lockstep simulator (its own processes unless --in-process),
lets the estimators converge on warm-up saccades of both joints from their initial guesses,
runs the script of targets, records every topic of the contract to a rosbag2 bag and stops
everything. The report (Markdown and JSON) and the figures are computed from the bag.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from gaze_control.core.control.hybrid import ControlMode
from gaze_control.tools.config_files import config_file
from gaze_control.tools.experiments.plan import EXPERIMENTS, Pursuit, Variation
from gaze_control.tools.experiments.report import markdown, write_report
from gaze_control.tools.experiments.run import run_all
from gaze_control.tools.namespaces import add_namespace_option
from gaze_msgs_py.errors import GazeError


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    """The command line, checked: files exist, amplitudes in (0, 60] deg, known modes."""
    parser = argparse.ArgumentParser(prog="gaze-experiment", description=__doc__.splitlines()[0])
    parser.add_argument("name", choices=EXPERIMENTS)
    parser.add_argument("--params", action="append", type=Path, metavar="FILE",
                        help="parameter files (default config/suite.yaml config/head_3c.yaml); "
                        "the last names the plant")
    parser.add_argument("--bag", type=Path, default=Path("out/bags"), help="directory for the bags")
    parser.add_argument("--out", type=Path, default=Path("out/report"), help="directory for the report and figures")
    parser.add_argument("--amplitudes", default=None,
                        help="saccade amplitudes A [deg], comma separated (default 10,20,30); pursuit: the sine's")
    parser.add_argument("--modes", default=None, help="controller modes, comma separated (saccades: all three)")
    parser.add_argument("--swap-to", type=Path, default=None,
                        help="camera-swap: the plant to swap to (default config/head_5c.yaml)")
    parser.add_argument("--in-process", action="store_true", help="all nodes in this process")
    add_namespace_option(parser, "the head the experiment's suite runs as")
    parser.add_argument("--encoder-counts", type=int, metavar="N",
                        help="every joint's encoder counts per revolution, for the driver, the estimators and "
                        "the controller")
    parser.add_argument("--position-noise", type=float, metavar="RAD",
                        help="every joint's encoder noise std before quantisation [rad], likewise")
    parser.add_argument("--torque-step", metavar="TIME:NM",
                        help="from TIME [s] after the warm-up on, an external torque of NM [N m] on pan")
    parser.add_argument("--frequency", type=float, default=0.5, help="pursuit: the sine's frequency [Hz]")
    parser.add_argument("--frame-rate", type=float, default=100.0,
                        help="pursuit: targets (position plus rate) per second [Hz]; the ramp between frames")
    options = parser.parse_args(argv)
    options.amplitudes_given = options.amplitudes is not None
    options.amplitudes = options.amplitudes or "10,20,30"
    try:
        options.params = options.params or [config_file("suite.yaml"), config_file("head_3c.yaml")]
        options.swap_to = options.swap_to or config_file("head_5c.yaml")
    except GazeError as error:
        parser.error(str(error))
    for path in [*options.params, options.swap_to]:
        if not path.is_file():
            parser.error(f"{path}: no such file")
    try:
        options.amplitudes = [math.radians(float(a)) for a in options.amplitudes.split(",")]
    except ValueError:
        parser.error(f"--amplitudes {options.amplitudes!r}: expected degrees like 10,20,30")
    if any(not 0.0 < a <= math.radians(60.0) for a in options.amplitudes):
        parser.error("--amplitudes: each A must be in (0, 60] deg")
    options.variation = _variation(parser, options)
    default_modes = "hybrid,paper,state_space" if options.name == "saccades" else "hybrid"
    options.modes = (options.modes or default_modes).split(",")
    known = [m.value for m in ControlMode]
    if any(mode not in known for mode in options.modes):
        parser.error(f"--modes {','.join(options.modes)}: each one of {', '.join(known)}")
    return options




def _variation(parser: argparse.ArgumentParser, options: argparse.Namespace) -> Variation:
    """The cases' flags, checked: ranges as the driver's schema has them."""
    if options.encoder_counts is not None and not 4 <= options.encoder_counts <= 2**30:
        parser.error(f"--encoder-counts {options.encoder_counts}: must be in [4, 2^30]")
    if options.position_noise is not None and not 0.0 <= options.position_noise <= 0.1:
        parser.error(f"--position-noise {options.position_noise}: must be in [0, 0.1] rad")
    step = None
    if options.torque_step is not None:
        try:
            at, torque = (float(v) for v in options.torque_step.split(":"))
        except ValueError:
            parser.error(f"--torque-step {options.torque_step!r}: expected TIME:NM, e.g. 0.52:1.0")
        if not (math.isfinite(at) and at >= 0.0 and abs(torque) <= 100.0):
            parser.error(f"--torque-step {options.torque_step}: TIME >= 0 s and |NM| <= 100 N m")
        step = (at, torque)
    if not 0.0 < options.frequency <= 10.0:
        parser.error(f"--frequency {options.frequency}: must be in (0, 10] Hz")
    if not 1.0 <= options.frame_rate <= 1000.0:
        parser.error(f"--frame-rate {options.frame_rate}: must be in [1, 1000] Hz")
    amplitude = options.amplitudes[0] if options.name == "pursuit" and options.amplitudes_given else math.radians(20.0)
    periods = max(3, math.ceil(1.5 * options.frequency))
    pursuit = Pursuit(amplitude, options.frequency, 1.0 / options.frame_rate, periods)
    return Variation(options.encoder_counts, options.position_noise, step, pursuit)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of gaze-experiment: 0 on success, 2 on a suite error (printed)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["visual-pursuit"]:
        from gaze_control.tools.visual_pursuit import main as visual_pursuit  # imports the experiments

        return visual_pursuit(argv[1:])
    options = parse_args(argv)
    try:
        reports = run_all(options.name, options.params, options.amplitudes, options.modes, options.bag,
                          options.out, in_process=options.in_process, swap_to=options.swap_to,
                          variation=options.variation, namespace=options.namespace)
    except GazeError as error:
        print(f"gaze-experiment: {error}", file=sys.stderr)
        return 2
    md, js = write_report(reports, options.out, options.name)
    print(markdown(reports))
    print(f"report: {md} and {js}; figures under {options.out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
