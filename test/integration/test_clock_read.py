"""runtime.clock_ns reads the node's clock as `now()` does: sim time when it runs on /clock, else ROS time."""

from __future__ import annotations

from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time

from gaze_msgs_py.runtime import clock_ns


def test_clock_ns_is_the_sim_time_now_reads(ros_context: Context) -> None:
    node = Node("clock_read_test", context=ros_context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    try:
        clock = node.get_clock()
        assert clock_ns(node) == clock.now().nanoseconds == 0  # no /clock yet
        clock.set_ros_time_override(Time(nanoseconds=1_234_567_891))
        assert clock_ns(node) == clock.now().nanoseconds == 1_234_567_891
    finally:
        node.destroy_node()


def test_clock_ns_follows_the_system_time_without_sim_time(ros_context: Context) -> None:
    node = Node("clock_read_wall", context=ros_context)
    try:
        before = node.get_clock().now().nanoseconds
        read = clock_ns(node)
        after = node.get_clock().now().nanoseconds
        assert 0 < before <= read <= after
    finally:
        node.destroy_node()
