"""`gaze-plot BAG --out DIR`: the paper's figures (Figs. 3-6) from a recorded bag, one PNG each.

Writes every figure the bag's topics allow, says which it skipped and why, and prints the paths
of the PNGs; --namespace picks the head in a bag of several. A bag that is missing, truncated or
without the head's joint_states ends with a message naming the file and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from gaze_control.io.bags import BagError, MissingMessages
from gaze_control.io.series import read_bag
from gaze_control.tools.namespaces import add_namespace_option
from gaze_control.tools.plots import write_figures
from gaze_msgs_py import contract

EXIT_BAD_INPUT = 2


def main(argv: Sequence[str] | None = None) -> int:
    """`gaze-plot`: write the figures the bag allows and print their paths; the exit code."""
    args = _parser().parse_args(argv)
    try:
        series = read_bag(args.bag, args.namespace)
        joints = _chosen_joints(args.joints, series.joints, args.bag, args.namespace)
    except BagError as err:
        print(f"gaze-plot: error: {err}", file=sys.stderr)
        return EXIT_BAD_INPUT
    for topic, count in series.refused.items():
        print(f"gaze-plot: note: left out {count} message(s) on {topic} that break the contract", file=sys.stderr)
    report = write_figures(
        series, args.out, joints, torque_constant=args.torque_constant, max_current=args.max_current
    )
    for reason in report.skipped:
        print(f"gaze-plot: skipped {reason}", file=sys.stderr)
    for path in report.written:
        print(path)
    return 0


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gaze-plot", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="rosbag2 directory (MCAP or sqlite3), or its .mcap/.db3 file")
    parser.add_argument("--out", type=Path, required=True, help="directory for the PNGs (created if missing)")
    add_namespace_option(parser, "the head whose topics to draw (a bag may hold several)")
    parser.add_argument("--joints", default=",".join(contract.JOINTS),
                        help="comma-separated joints to draw (default: %(default)s)")
    parser.add_argument("--torque-constant", type=_positive, default=0.51,
                        help="k_m [N m/A] for the switching line's K = k_m I_max (default: %(default)s)")
    parser.add_argument("--max-current", type=_positive, default=10.0,
                        help="I_max [A] for the switching line's K = k_m I_max (default: %(default)s)")
    return parser


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def _chosen_joints(text: str, recorded: Sequence[str], bag: Path, namespace: str) -> list[str]:
    chosen = [name.strip() for name in text.split(",") if name.strip()]
    unknown = [name for name in chosen if name not in recorded]
    if unknown or not chosen:
        raise MissingMessages(f"{bag}: --joints {text!r}: {contract.topic(contract.JOINT_STATES, namespace)} has "
                              f"joints {list(recorded)}, "
                           f"not {unknown or 'an empty list'}")
    return chosen


if __name__ == "__main__":
    sys.exit(main())
