"""Several heads on one ROS domain in lockstep: their simulated drivers in one process, on one clock.

    python -m gaze_sim.heads --head left_head config/suite.yaml config/head_3c.yaml \
                             --head right_head config/suite.yaml config/head_5c.yaml

Each head gets the stock driver node `gaze_sim` in its namespace with its own parameter files (as
`ros2 run gaze_sim gaze_sim --ros-args -r __ns:=/left_head --params-file ...` would), lockstep on;
a TickGroup advances all heads together and the first head's driver publishes the one /clock.
Each head's other nodes run as usual: `gaze-bringup --lockstep --namespace left_head --without-driver`.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from functools import partial
from pathlib import Path

from gaze_msgs_py import contract
from gaze_msgs_py.errors import InvalidName
from gaze_msgs_py.runtime import NodeFactory, run_nodes
from gaze_sim.node import GazeSim
from gaze_sim.tick_group import TickGroup


def head_arguments(namespace: str, params: Sequence[Path]) -> list[str]:
    """The `--ros-args` of one head's driver: its namespace, its files, lockstep."""
    files = [argument for path in params for argument in ("--params-file", str(path))]
    return ["--ros-args", "-r", f"__ns:={namespace}", *files, "-p", "lockstep:=true"]


def drivers(heads: Sequence[tuple[str, Sequence[Path]]], group: TickGroup | None = None) -> list[NodeFactory]:
    """One driver factory per head (namespace, parameter files), all in one tick group; the first owns /clock."""
    group = group or TickGroup()
    return [partial(GazeSim, tick_group=group, cli_args=head_arguments(namespace, params))
            for namespace, params in heads]


def _head(values: list[str]) -> tuple[str, list[Path]]:
    namespace, *files = values
    try:
        name = contract.namespace_name(namespace)
    except InvalidName as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    missing = [path for path in files if not Path(path).is_file()]
    if missing:
        raise argparse.ArgumentTypeError(f"--head {namespace}: no such parameter file {missing[0]}")
    return name, [Path(path).resolve() for path in files]


def main(argv: Sequence[str] | None = None) -> int:
    """Run the drivers of every --head until Ctrl-C/SIGTERM; the exit status."""
    full = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(prog="gaze_sim.heads", description=__doc__.splitlines()[0])
    parser.add_argument("--head", dest="heads", action="append", nargs="+", required=True,
                        metavar=("NAMESPACE", "FILE"), help="a head: its namespace, then its parameter files")
    parser.add_argument("--executor", default="events")
    options, _ = parser.parse_known_args(full[1:])
    try:
        heads = [_head(values) for values in options.heads]
    except argparse.ArgumentTypeError as error:
        parser.error(str(error))
    namespaces = [namespace for namespace, _ in heads]
    if len(set(namespaces)) != len(namespaces):
        parser.error(f"--head: a namespace twice in {namespaces}; one driver per head")
    return run_nodes(drivers(heads), args=[full[0], "--executor", options.executor],
                     description=__doc__.splitlines()[0])


if __name__ == "__main__":
    sys.exit(main())
