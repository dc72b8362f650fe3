"""gaze_vision's history of the head's angles survives a joint state from the future (another head, a replay)."""

from __future__ import annotations

import rclpy
from rclpy.context import Context
from rclpy.node import Node
from sensor_msgs.msg import JointState

from gaze_control.nodes.vision_targets_node import VisionTargets
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import JOINTS

from rostest_helpers import spin_until


def test_a_joint_state_from_the_future_does_not_take_the_place_of_the_heads_own(ros_context: Context) -> None:
    from geometry_msgs.msg import PointStamped

    vision = VisionTargets(context=ros_context)
    source = Node("vision_history_source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    states = source.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
    look_at = source.create_publisher(PointStamped, contract.LOOK_AT, contract.TARGET_QOS)
    targets: list[JointState] = []
    source.create_subscription(JointState, contract.GAZE_TARGET, targets.append, contract.TARGET_QOS)
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    for node in (vision, source):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: states.get_subscription_count() > 0 and look_at.get_subscription_count() > 0)
        now = vision.get_clock().now().nanoseconds
        for stamp, pan in ((now - 20_000_000, 0.1), (now + 1000 * 10**9, -0.5), (now - 10_000_000, 0.1)):
            states.publish(contract.joint_states_message(stamp, {j: contract.JointSample(pan if j == "pan" else 0.0,
                                                                                          0.0) for j in JOINTS}))
        spin_until(executor, lambda: vision._history.newest is not None and vision._history.newest[0] >= now - 10**7,
                   what="the third joint state taken (or the future one in its place)")
        # 3 m along the centred camera's axis at the newest pose: a target where the head looks.
        look_at.publish(vision_contract.point_target_message("tele", (0.0, 0.0, 3.0)))
        spin_until(executor, lambda: bool(targets), what="gaze_vision's target")
    finally:
        executor.shutdown()
        vision.destroy_node()
        source.destroy_node()
    pan = targets[0].position[list(targets[0].name).index("pan")]
    assert abs(pan - 0.1) < 1e-6, f"the target is at pan {pan:.4f} rad: the history took the future pose (-0.5)"
