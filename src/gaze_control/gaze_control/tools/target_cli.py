"""`gaze-target`: send the head one gaze target, and return once it was delivered.

    gaze-target --pan 10 --tilt -5 [--pan-rate 20] [--tilt-rate 0] [--radians] [--wait 5] [--readers N]
                [--print-ros2] [--namespace left_head]
    gaze-target --look-at X Y Z [--camera NAME] | --pixel U V --camera NAME   (tools/vision_target_cli.py)

Degrees and deg/s by default (converted to the contract's radians here, once), rad and rad/s
with --radians; to the head in --namespace (/head by default). It waits (at most --wait seconds)
until --readers subscribers on its gaze_target
matched and so did every reader the ROS graph shows (a recorder too: a recorded session holds
every target the head acted on), the counts unchanged for 1 s, publishes, and waits until every
matched reader acknowledged it. Under load, discovering a reader can take seconds: a script that
records gives --readers 2 (controller and recorder).
Limits are the controller's to check; here only that the numbers are finite. --print-ros2 prints
the same message as a `ros2 topic pub` line instead; note that a stock `ros2 topic pub --once`
waits for one matched subscription only (`-w 1`) and lingers 0.1 s (`--keep-alive`), so a
recorder that matches after the controller can miss it: give `-w` the number of readers.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.utilities import remove_ros_args

from gaze_control.tools.bag_cli import non_negative_number, ros_node
from gaze_control.tools.namespaces import add_namespace_option
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS, GazeTarget
from gaze_msgs_py.errors import GazeError


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text} is not a finite number")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The `gaze-target` command line."""
    parser = argparse.ArgumentParser(prog="gaze-target", description=__doc__.splitlines()[0])
    for joint in JOINTS:
        parser.add_argument(f"--{joint}", type=_finite, metavar="ANGLE", help=f"{joint} position [deg]")
        parser.add_argument(f"--{joint}-rate", type=_finite, default=0.0, metavar="RATE",
                            help=f"{joint} rate [deg/s] (default 0)")
    parser.add_argument("--radians", action="store_true", help="angles in rad and rates in rad/s")
    parser.add_argument("--wait", type=non_negative_number, default=5.0, metavar="SECONDS",
                        help="wait this long at most for a subscriber and its acknowledgement (default 5)")
    parser.add_argument("--readers", type=int, default=1, metavar="N",
                        help="wait for at least N matched readers (default 1; 2 with a recorder)")
    parser.add_argument("--print-ros2", action="store_true",
                        help="print the equivalent `ros2 topic pub` line instead of publishing")
    add_namespace_option(parser)
    return parser


def targets_from(options: argparse.Namespace) -> dict[str, GazeTarget]:
    """The targets in rad and rad/s; the one place where degrees become radians."""
    scale = 1.0 if options.radians else math.pi / 180.0
    return {joint: GazeTarget(getattr(options, joint) * scale, getattr(options, f"{joint}_rate") * scale)
            for joint in JOINTS if getattr(options, joint) is not None}


def ros2_command(targets: Mapping[str, GazeTarget], namespace: str = contract.DEFAULT_NAMESPACE) -> str:
    """The same target for `ros2 topic pub` on a stock install (the contract's QoS is its default)."""
    def numbers(values: Sequence[float]) -> str:
        return ", ".join(repr(round(value, 10)) for value in values)  # always with a point: YAML floats

    names = list(targets)
    body = (f"{{name: [{', '.join(names)}], position: [{numbers([targets[n].position for n in names])}], "
            f"velocity: [{numbers([targets[n].rate for n in names])}]}}")
    topic = contract.topic(contract.GAZE_TARGET, namespace)
    return f'ros2 topic pub --once {topic} sensor_msgs/msg/JointState "{body}"'


def describe(targets: Mapping[str, GazeTarget]) -> str:
    """The targets in words, in degrees and radians."""
    return ", ".join(f"{joint} {math.degrees(t.position):.3f} deg ({t.position:.4f} rad) "
                     f"at {math.degrees(t.rate):.3f} deg/s" for joint, t in targets.items())


class DeliveryError(GazeError):
    """The target reached no subscriber."""


# Readers of other processes enter the graph and match one by one, in milliseconds or, under
# load, seconds apart: the counts must hold still this long before the target goes out.
_SETTLE = 1.0  # [s]


def _wait_for_readers(node: Node, publisher: Publisher, topic: str, readers: int, deadline: float,
                      stop: Callable[[], bool]) -> None:
    """Until `readers` matched, every reader the graph shows matched, and both counts held still."""
    counts, since = (-1, -1), time.monotonic()
    while time.monotonic() < deadline and not stop():
        now_counts = (publisher.get_subscription_count(), node.count_subscribers(topic))
        if now_counts != counts:
            counts, since = now_counts, time.monotonic()
        matched, known = counts
        if matched >= max(readers, 1) and matched >= known and time.monotonic() - since >= _SETTLE:
            return
        time.sleep(0.01)


def deliver(message: object, wait: float, ros_args: Sequence[str], readers: int = 1, *,
            topic: str = contract.GAZE_TARGET, namespace: str = contract.DEFAULT_NAMESPACE) -> int:
    """Publish on `topic` of the head in `namespace` once every reader matched, wait for the acks; the readers."""
    with ros_node("gaze_target", ros_args, namespace) as (node, stop):
        publisher = node.create_publisher(type(message), topic, contract.TARGET_QOS)
        topic = publisher.topic_name  # resolved: in the node's namespace, remaps included
        deadline = time.monotonic() + wait
        _wait_for_readers(node, publisher, topic, readers, deadline, stop)
        if stop():
            raise DeliveryError("stopped before anybody subscribed; nothing sent")
        if publisher.get_subscription_count() == 0:
            raise DeliveryError(f"nobody subscribes {topic} (waited {wait:g} s): "
                                "is the suite running, with this ROS_DOMAIN_ID?")
        expected = max(readers, node.count_subscribers(topic))
        if publisher.get_subscription_count() < expected:
            print(f"gaze-target: warning: {publisher.get_subscription_count()} of {expected} reader(s) of "
                  f"{topic} matched within {wait:g} s; the others miss this target", file=sys.stderr)
        publisher.publish(message)
        acknowledge_within = max(1.0, deadline - time.monotonic())
        if not publisher.wait_for_all_acked(Duration(nanoseconds=round(acknowledge_within * 1e9))):
            raise DeliveryError(f"the target was not acknowledged on {topic} "
                                f"within {acknowledge_within:.1f} s")
        return publisher.get_subscription_count()


def main(argv: Sequence[str] | None = None) -> int:
    """`gaze-target`: send the target (or print the ros2 line); the exit code."""
    full = list(sys.argv if argv is None else argv)
    if {"--look-at", "--pixel"} & set(full):
        from gaze_control.tools.vision_target_cli import main as vision_target  # its own options

        return vision_target(full)
    parser = build_parser()
    options = parser.parse_args(remove_ros_args(full)[1:])
    targets = targets_from(options)
    if not targets:
        parser.error(f"give a target for at least one joint: {', '.join('--' + j for j in JOINTS)}")
    if options.print_ros2:
        print(ros2_command(targets, options.namespace))
        return 0
    try:
        subscribers = deliver(contract.gaze_target_message(targets), options.wait, full, options.readers,
                              namespace=options.namespace)
    except DeliveryError as error:
        print(f"gaze-target: error: {error}", file=sys.stderr)
        return 1
    print(f"sent {describe(targets)} to {subscribers} subscriber(s) of "
          f"{contract.topic(contract.GAZE_TARGET, options.namespace)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
