"""`gaze-target --look-at` and `--pixel`: send the head a point to look at, or a pixel to centre.

    gaze-target --look-at X Y Z [--camera NAME] [--wait 5] [--print-ros2] [--namespace NAME]
    gaze-target --pixel U V --camera NAME [--depth D] [--wait 5] [--print-ros2] [--namespace NAME]

--look-at: a point [m] in head_base (x forward, y left, z up), or with --camera in that camera's
optical frame (z along its axis, x right, y down), published on look_at of the head (/head/look_at); gaze_vision
centres it on its look_at_camera. --pixel: the pixel (u, v) of an object seen by camera NAME now
(stamp 0), with its depth along the optical axis if known, published on its image_target.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from geometry_msgs.msg import PointStamped
from rclpy.utilities import remove_ros_args

from gaze_control.tools.namespaces import add_namespace_option
from gaze_control.tools.target_cli import DeliveryError, _finite, deliver
from gaze_msgs_py import contract, vision_contract


def build_parser() -> argparse.ArgumentParser:
    """The options of the look-at and pixel forms."""
    parser = argparse.ArgumentParser(prog="gaze-target", description=__doc__.splitlines()[0])
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--look-at", nargs=3, type=_finite, metavar=("X", "Y", "Z"), help="a point [m]")
    what.add_argument("--pixel", nargs=2, type=_finite, metavar=("U", "V"), help="a pixel [px] of --camera")
    parser.add_argument("--camera", help="the camera's frame (look-at) or image (pixel)")
    parser.add_argument("--depth", type=_finite, default=0.0,
                        help="pixel: depth along the optical axis [m] (0: unknown)")
    parser.add_argument("--wait", type=_finite, default=5.0, metavar="SECONDS",
                        help="wait this long at most for a subscriber and its acknowledgement (default 5)")
    parser.add_argument("--print-ros2", action="store_true", help="print the equivalent `ros2 topic pub` line")
    add_namespace_option(parser)
    return parser


def message_from(options: argparse.Namespace) -> tuple[str, PointStamped]:
    """The topic and the message of the options."""
    if options.look_at is not None:
        frame = options.camera or vision_contract.HEAD_BASE
        return contract.LOOK_AT, vision_contract.point_target_message(frame, tuple(options.look_at))
    return contract.IMAGE_TARGET, vision_contract.point_target_message(options.camera,
                                                                       (*options.pixel, options.depth))


def ros2_command(topic: str, message: PointStamped) -> str:
    """The same message for `ros2 topic pub` on a stock install."""
    p = message.point
    body = f"{{header: {{frame_id: {message.header.frame_id}}}, point: {{x: {p.x!r}, y: {p.y!r}, z: {p.z!r}}}}}"
    return f'ros2 topic pub --once {topic} geometry_msgs/msg/PointStamped "{body}"'


def main(argv: Sequence[str] | None = None) -> int:
    """Send one look-at point or pixel target."""
    full = list(sys.argv if argv is None else argv)
    parser = build_parser()
    options = parser.parse_args(remove_ros_args(full)[1:])
    if options.pixel is not None and not options.camera:
        parser.error("--pixel needs --camera NAME: the image the pixel is in")
    if options.depth < 0.0:
        parser.error(f"--depth {options.depth}: allowed >= 0 m (0: unknown)")
    topic, message = message_from(options)
    if options.print_ros2:
        print(ros2_command(contract.topic(topic, options.namespace), message))
        return 0
    try:
        subscribers = deliver(message, max(options.wait, 0.0), full, topic=topic, namespace=options.namespace)
    except DeliveryError as error:
        print(f"gaze-target: error: {error}", file=sys.stderr)
        return 1
    p = message.point
    print(f"sent ({p.x:g}, {p.y:g}, {p.z:g}) in {message.header.frame_id} to {subscribers} subscriber(s) of "
          f"{contract.topic(topic, options.namespace)}")
    return 0
