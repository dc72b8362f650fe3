"""Node `gaze_vision`: look-at points and image detections become ordinary gaze targets.

Subscribes /head/look_at and /head/image_target (geometry_msgs/PointStamped, fields in
gaze_msgs_py.vision_contract) and /head/joint_states (its own history of the head's angles);
publishes /head/gaze_target, each camera's latched /head/cameras/<name>/camera_info, and a
target_refused event on /head/gaze_events (with a warning) for an unknown frame, NaN, a point
behind the camera, a pixel outside the image, a stamp outside the history or angles beyond the
joint limits.

A look-at point (in head_base, or in a camera's optical frame at the stamp) is centred on the
`look_at_camera` at once: a target with rate 0, the parallax of an offset camera solved.
A detection is turned into a direction with the joint angles at its capture stamp (interpolated),
so the image's latency does not become an error; the target motion estimator (constant-velocity
Kalman filter per joint) makes a position-plus-rate target of it, stamped with the capture time:
the controller's TargetBook moves it on at its rate from there, which also covers the latency.
A detection beyond the gate, or after a loss, is a new object: a target at rest, a saccade.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from typing import Unpack

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, JointState

from gaze_control.core.vision.joint_history import JointHistory, OutsideHistory
from gaze_control.core.vision.kinematics import Camera, KinematicsError, camera_pose, look_at, pixel_ray
from gaze_control.core.vision.target_motion import TargetMotionError, TargetMotionEstimator
from gaze_control.nodes.node_inputs import joint_states_of
from gaze_control.nodes.vision_schema import NODE_NAME, SCHEMA, check, load_cameras, motion_config
from gaze_msgs_py import contract, vision_contract
from gaze_msgs_py.contract import GazeTarget
from gaze_msgs_py.errors import GazeError, InvalidMessage
from gaze_msgs_py.node_options import NodeOptions, in_head_namespace
from gaze_msgs_py.parameters import Value, declare_schema
from gaze_msgs_py.runtime import clock_ns, run_nodes
from gaze_msgs_py.vision_contract import HEAD_BASE, PointTarget

_MAX_LEAD_NS = round(contract.MAX_STAMP_LEAD * 1e9)


class TargetRefused(GazeError, ValueError):
    """A look-at point or detection that cannot become a gaze target; the message says why."""


class VisionTargets(Node):
    """Look-at points and image detections in, gaze targets out."""

    def __init__(self, **kwargs: Unpack[NodeOptions]) -> None:
        super().__init__(NODE_NAME, **in_head_namespace(kwargs))
        self._values = declare_schema(self, SCHEMA, self._apply, check)
        self._geometry = load_cameras(str(self._values["cameras_file"]))
        self._history = JointHistory(float(self._values["history"]))
        self._motion = TargetMotionEstimator(motion_config(self._values))
        self.detections = 0  # used, for tests and tools
        self.refused = 0
        self._target_pub = self.create_publisher(JointState, contract.GAZE_TARGET, contract.TARGET_QOS)
        self._events_pub = self.create_publisher(DiagnosticArray, contract.GAZE_EVENTS, contract.EVENTS_QOS)
        self._info_pubs = []
        for name, camera in self._geometry.cameras.items():
            publisher = self.create_publisher(CameraInfo, vision_contract.camera_info_topic(name), contract.LATCHED_QOS)
            publisher.publish(vision_contract.camera_info_message(name, camera.fx, camera.fy, camera.cx, camera.cy,
                                                                  camera.width, camera.height))
            self._info_pubs.append(publisher)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_joint_states, contract.LOOP_QOS, raw=True)
        self.create_subscription(PointStamped, contract.LOOK_AT, self._on_look_at, contract.TARGET_QOS)
        self.create_subscription(PointStamped, contract.IMAGE_TARGET, self._on_image_target, contract.TARGET_QOS)

    def _apply(self, values: Mapping[str, Value], changed: set[str]) -> None:
        self._values = dict(values)
        if changed & {"gate", "lost_after", "acceleration_density", "max_adaptation"}:
            self._motion = TargetMotionEstimator(motion_config(values))

    @property
    def _centred_camera(self) -> str:
        return str(self._values["look_at_camera"]) or self._geometry.default_camera

    # --- inputs ---------------------------------------------------------------------------------

    def _on_joint_states(self, msg: bytes) -> None:
        try:
            fields, samples = joint_states_of(msg)
        except InvalidMessage:
            return  # the estimators report bad joint states; here a gap in the history
        # A stamp from the future (another head, a replay, a clock jump) would become the newest
        # sample, and the history skips every genuine one older than it: refused by the clock, as the
        # loop nodes' StampGate does; one taken before the clock ran is forgotten once it does.
        now = clock_ns(self)
        ahead = now + _MAX_LEAD_NS
        if now > 0 and fields.stamp_ns > ahead:
            self.get_logger().warning(f"{contract.JOINT_STATES}: refused a sample "
                                      f"{(fields.stamp_ns - now) * 1e-9:.3f} s ahead of this node's clock",
                                      throttle_duration_sec=1.0)
            return
        newest = self._history.newest
        if now > 0 and newest is not None and newest[0] > ahead:
            self._history = JointHistory(float(self._values["history"]))
        if "pan" in samples and "tilt" in samples:
            self._history.add(fields.stamp_ns, samples["pan"].position,
                              samples["tilt"].position)

    def _on_look_at(self, msg: PointStamped) -> None:
        try:
            target = vision_contract.parse_point_target(msg, contract.LOOK_AT)
            point = self._in_head_base(target, contract.LOOK_AT)
            angles = self._centre(point, contract.LOOK_AT)
        except (InvalidMessage, TargetRefused) as error:
            self._refuse(str(error))
            return
        self._motion.reset()  # a later detection is a new object
        self._publish({"pan": GazeTarget(angles[0]), "tilt": GazeTarget(angles[1])}, 0)

    def _on_image_target(self, msg: PointStamped) -> None:
        topic = contract.IMAGE_TARGET
        try:
            target = vision_contract.parse_point_target(msg, topic)
            camera = self._camera(target.frame, topic)
            u, v, depth = target.point
            if not camera.in_image(u, v):
                raise TargetRefused(f"{topic}: pixel ({u:.1f}, {v:.1f}) is outside the {camera.width} x "
                                    f"{camera.height} image of camera {camera.name}")
            if depth < 0.0:
                raise TargetRefused(f"{topic}: point.z = {depth} m: behind camera {camera.name}; "
                                    "allowed: a depth > 0, or 0 for unknown")
            ray = pixel_ray(camera, u, v)
            local = ray / ray[2] * depth if depth > 0.0 else ray * float(self._values["target_distance"])
            compensate = bool(self._values["compensate_latency"])
            at = PointTarget(camera.name, target.stamp_ns if compensate else 0, tuple(local))
            angles = self._centre(self._in_head_base(at, topic), topic)
            stamp = self._stamp_or_newest(at.stamp_ns)
            estimate = self._motion.update(stamp * 1e-9, angles, float(self._values["pixel_noise"]) / camera.fx)
        except (InvalidMessage, TargetRefused, TargetMotionError) as error:
            self._refuse(str(error))
            return
        self.detections += 1
        targets = {joint: GazeTarget(estimate.position[i], estimate.rate[i]) for i, joint in enumerate(("pan", "tilt"))}
        self._publish(targets, stamp if compensate else 0)

    # --- geometry -------------------------------------------------------------------------------

    def _camera(self, name: str, topic: str) -> Camera:
        try:
            return self._geometry.camera(name)
        except KinematicsError as error:
            raise TargetRefused(f"{topic}: header.frame_id: {error}") from None

    def _stamp_or_newest(self, stamp_ns: int) -> int:
        newest = self._history.newest
        return stamp_ns if stamp_ns or newest is None else newest[0]

    def _in_head_base(self, target: PointTarget, topic: str) -> np.ndarray:
        if target.frame == HEAD_BASE:
            return np.array(target.point)
        self._camera(target.frame, topic)
        try:
            pan, tilt = self._history.at(self._stamp_or_newest(target.stamp_ns))
        except OutsideHistory as error:
            raise TargetRefused(f"{topic}: the head's pose at the stamp is unknown: {error}") from None
        return camera_pose(self._geometry, target.frame, pan, tilt).apply(target.point)

    def _centre(self, point: np.ndarray, topic: str) -> tuple[float, float]:
        camera = self._centred_camera
        try:
            angles = look_at(self._geometry, camera, point)
        except KinematicsError as error:
            raise TargetRefused(f"{topic}: {error}") from None
        for joint, angle in zip(("pan", "tilt"), angles):
            lower, upper = float(self._values[f"{joint}.lower_limit"]), float(self._values[f"{joint}.upper_limit"])
            if not lower <= angle <= upper:
                raise TargetRefused(f"{topic}: centring ({point[0]:.3f}, {point[1]:.3f}, {point[2]:.3f}) m on "
                                    f"{camera} needs {joint} = {math.degrees(angle):.2f} deg, beyond its limits "
                                    f"[{math.degrees(lower):.2f}, {math.degrees(upper):.2f}] deg")
        return angles

    # --- outputs --------------------------------------------------------------------------------

    def _publish(self, targets: Mapping[str, GazeTarget], stamp_ns: int) -> None:
        self._target_pub.publish(contract.gaze_target_message(targets, stamp_ns))

    def _refuse(self, reason: str) -> None:
        self.refused += 1
        self.get_logger().warning(f"target refused: {reason}")
        newest = self._history.newest
        self._events_pub.publish(vision_contract.gaze_event_message(
            "target_refused", newest[0] if newest else 0, "", reason, {"reason": reason}, NODE_NAME))


def main(args: list[str] | None = None) -> None:
    """Run the node alone."""
    sys.exit(run_nodes([VisionTargets], args=args, description=__doc__.splitlines()[0]))


if __name__ == "__main__":
    main()
