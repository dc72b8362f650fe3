"""The head as a vision system in the full lockstep loop (real nodes over DDS, gaze_vision included).

Look-at centres the point on the chosen camera within 0.5 px once settled (the parallax of the
offset wide camera solved); the visual-pursuit experiment's targets; bad targets refused with a
warning event; camera_info latched.
"""

from __future__ import annotations

import math

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import CameraInfo, JointState
from std_msgs.msg import Bool

from gaze_control.core.analysis.saccade_metrics import SETTLE_BAND
from gaze_control.core.vision.kinematics import angles_to_pixel
from gaze_control.io.target_script import TargetScheduler
from gaze_control.nodes.vision_schema import load_cameras
from gaze_control.nodes.vision_targets_node import VisionTargets
from gaze_control.tools import visual_pursuit
from gaze_control.tools.experiments.plan import warm_up
from gaze_msgs_py import contract, vision_contract

from conftest import CONFIG
from rostest_helpers import spin_until

PARAMS = (CONFIG / "suite.yaml", CONFIG / "head_3c.yaml")
HOLD = 0.3  # [s] after gaze_settled rose, the head is measured


class LookAtProbe(Node):
    """Sends one look-at point at `at` [s] of sim time; records the joint angles and gaze_settled."""

    def __init__(self, frame: str, point: tuple[float, float, float], at: float, **kwargs: object) -> None:
        super().__init__("gaze_look_at_probe", namespace=contract.DEFAULT_NAMESPACE, **kwargs)
        self._message = vision_contract.point_target_message(frame, point)
        self._at = at
        self.sent_at: float | None = None
        self.settled_at: float | None = None
        self.now = 0.0
        self.angles = (math.nan, math.nan)
        self._pub = self.create_publisher(PointStamped, contract.LOOK_AT, contract.TARGET_QOS)
        self.create_subscription(JointState, contract.JOINT_STATES, self._on_sample, contract.LOOP_QOS)
        self.create_subscription(Bool, contract.GAZE_SETTLED, self._on_settled, contract.LATCHED_QOS)
        self._fallen = False

    def _on_sample(self, msg: JointState) -> None:
        self.now = contract.stamp_to_ns(msg.header.stamp) * 1e-9
        self.angles = tuple(msg.position)  # type: ignore[assignment]
        if self.sent_at is None and self.now >= self._at:
            self._pub.publish(self._message)
            self.sent_at = self.now

    def _on_settled(self, msg: Bool) -> None:
        if self.sent_at is None or self.settled_at is not None:
            return
        self._fallen = self._fallen or not msg.data
        if self._fallen and msg.data:
            self.settled_at = self.now

    @property
    def done(self) -> bool:
        return self.settled_at is not None and self.now >= self.settled_at + HOLD


@pytest.mark.parametrize(("camera", "point"), [
    ("tele", (2.0, 0.5, 0.4)),
    ("wide_left", (1.5, -0.3, 0.2)),  # 0.06 m beside the axis: atan2 alone would miss by 2.3 deg
])
def test_a_look_at_point_lands_on_the_principal_point_within_half_a_pixel(
        ros_context, camera: str, point: tuple[float, float, float]) -> None:  # noqa: ANN001
    script = warm_up()
    probe = LookAtProbe("head_base", point, script.duration, context=ros_context)
    nodes = [TargetScheduler(script, context=ros_context), probe]
    nodes += visual_pursuit.suite_nodes(ros_context, PARAMS, [Parameter("look_at_camera", value=camera)], 5)
    try:
        visual_pursuit.run_loop(ros_context, nodes, end_time=script.duration + 2.0, done=lambda: probe.done,
                                wall_timeout=600.0)
    finally:
        for node in nodes:
            node.destroy_node()
    assert probe.settled_at is not None, "gaze_settled did not rise within 2 s of the look-at point"
    geometry = load_cameras("cameras_3c.yaml")
    u, v = angles_to_pixel(geometry, camera, *probe.angles, point)
    cam = geometry.camera(camera)
    assert math.hypot(u - cam.cx, v - cam.cy) <= 0.5, (u, v, probe.angles)


def test_visual_pursuit_centres_a_new_object_and_follows_a_sweep(
        domain_id: int, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain_id))  # its own domain: two test runs at once stalled on domain 0
    run = visual_pursuit.VisualRun(PARAMS, CONFIG / "cameras_3c.yaml",
                                   tuple(visual_pursuit.default_segments(["new", "sweep"])))
    log, path = visual_pursuit.execute(run, None, wall_timeout=600.0)
    reports = {r.name: r for r in visual_pursuit.analyse(log, path, run)}
    new = reports["new object 15 deg"]
    assert new.frames_lost == 0 and new.frames_by_camera.get("wide_left", 0) >= 1  # seen first in the wide camera
    assert new.settled_after is not None and new.settled_after <= new.settle_bound, new
    # centred: within the settle band of a target that came from one wide-camera detection (its noise, 3 sigma)
    geometry = load_cameras("cameras_3c.yaml")
    tele, wide = geometry.camera("tele"), geometry.camera("wide_left")
    centred = SETTLE_BAND * tele.fx + 3 * run.tracker.pixel_noise * tele.fx / wide.fx
    assert new.error_at_settled_px is not None and new.error_at_settled_px <= centred, new
    sweep = reports["sweep 20 deg/s"]
    assert sweep.frames_lost == 0
    assert sweep.rms_px <= 2.0, sweep
    saccades = [e for e in log.events if e.kind == "saccade_started" and e.joint == "pan"]
    assert len(saccades) >= 3  # the warm-up's and one per new object


class Listener(Node):
    def __init__(self, **kwargs: object) -> None:
        super().__init__("gaze_vision_listener", namespace=contract.DEFAULT_NAMESPACE, **kwargs)
        self.targets: list[JointState] = []
        self.refusals: list[str] = []
        self.infos: dict[str, CameraInfo] = {}
        self.create_subscription(JointState, contract.GAZE_TARGET, self.targets.append, contract.TARGET_QOS)
        self.create_subscription(DiagnosticArray, contract.GAZE_EVENTS, self._on_events, contract.EVENTS_QOS)
        for name in ("tele", "wide_left", "wide_right"):
            self.create_subscription(CameraInfo, vision_contract.camera_info_topic(name),
                                     lambda m, n=name: self.infos.__setitem__(n, m), contract.LATCHED_QOS)

    def _on_events(self, msg: DiagnosticArray) -> None:
        self.refusals += [e.values["reason"] for e in vision_contract.parse_gaze_events(msg)
                          if e.kind == "target_refused"]


BAD = [
    (contract.LOOK_AT, "head_base", (math.nan, 0.0, 1.0), "point.x is nan"),
    (contract.LOOK_AT, "nowhere", (1.0, 0.0, 0.0), "unknown camera 'nowhere'"),
    (contract.LOOK_AT, "head_base", (-2.0, 0.1, 0.08), "needs pan = 177"),
    (contract.IMAGE_TARGET, "tele", (700.0, 500.0, -1.0), "behind camera tele"),
    (contract.IMAGE_TARGET, "tele", (5000.0, 500.0, 0.0), "outside the 1440 x 1080 image"),
    (contract.IMAGE_TARGET, "head_base", (700.0, 500.0, 0.0), "unknown camera 'head_base'"),
]


def test_bad_targets_are_refused_with_a_reason_and_camera_info_is_latched(ros_context) -> None:  # noqa: ANN001
    vision = VisionTargets(context=ros_context)
    source = Node("gaze_vision_source", context=ros_context, namespace=contract.DEFAULT_NAMESPACE)
    joint_states = source.create_publisher(JointState, contract.JOINT_STATES, contract.LOOP_QOS)
    publishers = {topic: source.create_publisher(PointStamped, topic, contract.TARGET_QOS)
                  for topic in (contract.LOOK_AT, contract.IMAGE_TARGET)}
    listener = Listener(context=ros_context)  # after gaze_vision published camera_info: latched
    executor = rclpy.executors.SingleThreadedExecutor(context=ros_context)
    for node in (vision, source, listener):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: len(listener.infos) == 3 and all(
            p.get_subscription_count() > 0 for p in publishers.values()) and joint_states.get_subscription_count())
        joint_states.publish(contract.joint_states_message(
            1_000_000, {j: contract.JointSample(0.0, 0.0) for j in contract.JOINTS}))
        spin_until(executor, lambda: vision._history.newest is not None)
        for topic, frame, point, _ in BAD:
            publishers[topic].publish(vision_contract.point_target_message(frame, point))
        spin_until(executor, lambda: len(listener.refusals) == len(BAD))
        publishers[contract.LOOK_AT].publish(vision_contract.point_target_message("tele", (0.0, 0.0, 3.0)))
        spin_until(executor, lambda: len(listener.targets) == 1)
    finally:
        executor.shutdown()
        for node in (vision, source, listener):
            node.destroy_node()
    for _, _, _, expected in BAD:  # the two topics' callbacks interleave: any order
        assert sum(expected in reason for reason in listener.refusals) == 1, (expected, listener.refusals)
    assert listener.targets[0].position == pytest.approx([0.0, 0.0], abs=1e-12)  # already centred
    info = listener.infos["tele"]
    assert (info.width, info.height) == (1440, 1080)
    assert list(info.k) == pytest.approx([4637.7, 0.0, 719.5, 0.0, 4637.7, 539.5, 0.0, 0.0, 1.0])
    assert info.header.frame_id == "tele"
