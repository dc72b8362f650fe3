"""`gaze-estimate`: the parameter estimator run offline over a bag's joint states.

    gaze-estimate BAG [--params FILE ...] [--every SECONDS]

The same core as the `parameter_estimator` node (one ParameterEstimator per joint), configured
from the `parameter_estimator` section of the given parameter files (later override earlier;
the schema's defaults without any). Sample k is the joint states message stamped k T. It prints
the estimates every --every seconds of sample time, and the final ones.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import cast

from sensor_msgs.msg import JointState

from gaze_control.core.estimation.parameter_estimation import ParameterEstimate, ParameterEstimator
from gaze_control.core.model import AxisModel
from gaze_control.io.bags import BagMessage, MissingMessages, UnknownTopic, read_ros_messages
from gaze_control.nodes.estimator_schema import (
    PARAMETER_ESTIMATOR_SCHEMA,
    check_parameter_estimator,
    parameter_estimator_config,
)
from gaze_control.nodes.parameter_estimator_node import NODE_NAME
from gaze_control.tools.bag_cli import positive_number
from gaze_control.tools.namespaces import add_namespace_option
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import GazeError, InvalidMessage
from gaze_msgs_py.parameters import Value, load_node_values

HEADER = (f"{'t [s]':>8}  {'joint':<5}  {'J [kg m^2]':>11}  {'d [Nms/rad]':>11}  {'c [Nm/rad]':>10}  "
          f"{'tau_c [N m]':>11}  {'tau_u [N m]':>11}  converged")


def load_estimator_values(param_files: Sequence[Path], namespace: str = contract.DEFAULT_NAMESPACE) -> dict[str, Value]:
    """The values the parameter estimator of the head in `namespace` gets from the files, checked against its schema."""
    values = load_node_values(PARAMETER_ESTIMATOR_SCHEMA, NODE_NAME, *param_files, namespace=namespace)
    check_parameter_estimator(values)
    return values


@dataclass(frozen=True)
class EstimateRow:
    """One printed line: the estimates of one joint at one time, and whether they converged."""

    time: float  # [s] of the sample
    joint: str
    model: AxisModel
    converged: bool

    def format(self) -> str:
        """The row as a line of the table under HEADER."""
        m = self.model
        return (f"{self.time:8.3f}  {self.joint:<5}  {m.inertia:11.5f}  {m.viscous_friction:11.5f}  {m.spring:10.5f}  "
                f"{m.coulomb_friction:11.5f}  {m.unbalance_torque:11.5f}  {'yes' if self.converged else 'no'}")


class OfflineEstimation:
    """The estimators of both joints fed sample by sample, as the node feeds them."""

    def __init__(self, values: dict[str, Value]) -> None:
        self.sample_ns = round(float(values["sample_time"]) * 1e9)
        self.estimators = {joint: ParameterEstimator(parameter_estimator_config(values, joint),
                                                     sample_time=self.sample_ns * 1e-9) for joint in JOINTS}
        self.last: dict[str, ParameterEstimate] = {}
        self.last_index: int | None = None
        self.samples = 0
        self.refused: list[str] = []

    def feed(self, stamp_ns: int, samples: dict[str, contract.JointSample]) -> bool:
        """One joint states sample; False for a repeat of the last one (the node answers it once)."""
        index = contract.sample_index(stamp_ns, self.sample_ns)
        if index == self.last_index:
            return False
        self.last_index = index
        self.samples += 1
        for joint, sample in samples.items():
            self.last[joint] = self.estimators[joint].update(index, sample.position, sample.applied_current)
        return True

    def rows(self) -> list[EstimateRow]:
        """The latest estimates of each joint, stamped with their sample's time."""
        time = (self.last_index or 0) * self.sample_ns * 1e-9
        return [EstimateRow(time, joint, estimate.model, estimate.converged) for joint, estimate in self.last.items()]


def run(bag: Path, values: dict[str, Value], every: float, emit: Callable[[str], None] = print,
        namespace: str = contract.DEFAULT_NAMESPACE) -> OfflineEstimation:
    """Feed the joint states of the head in `namespace` to the estimators, printing the table every `every` s."""
    estimation = OfflineEstimation(values)
    topic = contract.topic(contract.JOINT_STATES, namespace)
    every_ns = round(every * 1e9)
    next_print = 0
    for message in _joint_states(bag, topic):
        msg = cast(JointState, message.message)  # read_ros_messages decodes into the topic's rclpy type
        try:
            samples = contract.parse_joint_states(msg)
        except InvalidMessage as error:
            estimation.refused.append(str(error))
            continue
        stamp = contract.stamp_to_ns(msg.header.stamp)
        if estimation.feed(stamp, samples) and stamp >= next_print:
            if next_print == 0:  # the header once the bag proved readable
                emit(HEADER)
            next_print = (stamp // every_ns + 1) * every_ns
            _emit_rows(emit, estimation.rows())
    if estimation.samples == 0:
        raise MissingMessages(f"{bag}: no valid {topic} message; gaze-estimate needs the "
                              "driver's joint states")
    return estimation


def _joint_states(bag: Path, topic: str) -> Iterator[BagMessage]:
    try:
        yield from read_ros_messages(bag, [topic])
    except UnknownTopic:
        raise MissingMessages(f"{bag}: has no {topic}; gaze-estimate needs the driver's "
                              "joint states (record them with gaze-bag record)") from None


def _emit_rows(emit: Callable[[str], None], rows: Iterable[EstimateRow]) -> None:
    for row in rows:
        emit(row.format())


def build_parser() -> argparse.ArgumentParser:
    """The `gaze-estimate` command line."""
    parser = argparse.ArgumentParser(prog="gaze-estimate", description=__doc__.splitlines()[0])
    parser.add_argument("bag", type=Path, help="a bag with the head's joint_states (directory or .mcap/.db3 file)")
    parser.add_argument("--params", type=Path, action="append", default=[], metavar="FILE",
                        help="ROS 2 parameter file with a parameter_estimator section (repeatable)")
    parser.add_argument("--every", type=positive_number, default=0.5, metavar="SECONDS",
                        help="print the estimates every this many seconds of sample time (default 0.5)")
    add_namespace_option(parser, "the head whose joint states to read (a bag may hold several)")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """`gaze-estimate`: print the estimates over the bag; the exit code."""
    options = build_parser().parse_args(sys.argv[1:] if argv is None else list(argv)[1:])
    try:
        values = load_estimator_values(options.params, options.namespace)
        estimation = run(options.bag, values, options.every, namespace=options.namespace)
    except GazeError as error:
        print(f"gaze-estimate: error: {error}", file=sys.stderr)
        return 2
    print(f"\nfinal estimates after {estimation.samples} samples of {options.bag}:")
    print(HEADER)
    _emit_rows(print, estimation.rows())
    if estimation.refused:
        print(f"note: {len(estimation.refused)} joint states refused; the first: {estimation.refused[0]}",
              file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
