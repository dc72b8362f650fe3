"""The wire contract of the head as a vision system: camera info, look-at and image targets, gaze events.

Topics (names and QoS in gaze_msgs_py.contract; in the head's namespace, /head by default):
  /head/cameras/<name>/camera_info  sensor_msgs/CameraInfo, latched: the camera's nominal intrinsics
                                    (frame_id = the camera's name, its optical frame).
  /head/look_at                     geometry_msgs/PointStamped: a point [m]; frame_id `head_base` or a
                                    camera's name (the point in that camera's optical frame at the stamp).
  /head/image_target                geometry_msgs/PointStamped: a detection; frame_id the camera,
                                    point.x, point.y the pixel (u, v), point.z the depth along the
                                    optical axis [m] if known (0: unknown), stamp the image's capture time.
                                    A stamp of 0 means "now" on both target topics.
  /head/gaze_events                 diagnostic_msgs/DiagnosticArray, one status per event:
                                    header.stamp  the sample the event describes;
                                    status.name   the kind (saccade_started, saccade_done, pursuit_started,
                                                  target_clamped, target_refused, limit_reached, fault);
                                    hardware_id   the joint, or `head`; level OK, WARN (clamped, refused,
                                                  limit) or ERROR (fault); message  for humans;
                                    values        key/value pairs in SI units (rad, s), floats as repr():
                                                  saccade_started: from, to, amplitude, minimum_time;
                                                  saccade_done: settle_time, overshoot, to, reported_at;
                                                  pursuit_started: rate, position; limit_reached:
                                                  position, limit; others: reason; always `source`, the node.
  /head/gaze_settled                std_msgs/Bool, latched, sent on change: every joint within the
                                    settle band of its target and not moving relative to it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from sensor_msgs.msg import CameraInfo

from gaze_msgs_py import contract
from gaze_msgs_py.errors import InvalidMessage

HEAD_BASE = "head_base"
HEAD = "head"  # hardware_id of an event of the whole head
EVENT_LEVELS = {"saccade_started": DiagnosticStatus.OK, "saccade_done": DiagnosticStatus.OK,
                "pursuit_started": DiagnosticStatus.OK, "target_clamped": DiagnosticStatus.WARN,
                "target_refused": DiagnosticStatus.WARN, "limit_reached": DiagnosticStatus.WARN,
                "fault": DiagnosticStatus.ERROR}


def camera_info_topic(camera: str) -> str:
    """cameras/<camera>/camera_info, relative: in the head's namespace."""
    return f"cameras/{camera}/camera_info"


def camera_info_message(camera: str, fx: float, fy: float, cx: float, cy: float, width: int, height: int) -> CameraInfo:
    """Pinhole intrinsics without distortion (plumb_bob, all zero), R = I, P = [K | 0]."""
    return CameraInfo(
        header=contract.stamp_header(0, camera), width=width, height=height, distortion_model="plumb_bob",
        d=[0.0] * 5, k=[fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0], r=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p=[fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    )


@dataclass(frozen=True)
class PointTarget:
    """A look-at point or an image detection, checked: finite numbers, a frame named."""

    frame: str
    stamp_ns: int  # 0: now
    point: tuple[float, float, float]


# [m, or px] A coordinate beyond this is garbage, no object the head can look at: a look-at point of
# 1e300 in every field is a direction all the same (45 deg of pan), and drove the head there.
MAX_COORDINATE = 1e6


def parse_point_target(msg: PointStamped, topic: str) -> PointTarget:
    """The message's frame, stamp and point; InvalidMessage naming the field otherwise."""
    frame = msg.header.frame_id.strip()
    if not frame:
        raise InvalidMessage(f"{topic}: header.frame_id is empty; allowed: {HEAD_BASE} or a camera's name")
    point = (float(msg.point.x), float(msg.point.y), float(msg.point.z))
    for axis, value in zip("xyz", point):
        if not math.isfinite(value) or abs(value) > MAX_COORDINATE:
            raise InvalidMessage(f"{topic}: point.{axis} is {value}; allowed: a finite number within "
                                 f"+-{MAX_COORDINATE:g}")
    return PointTarget(frame, contract.stamp_to_ns(msg.header.stamp), point)


def point_target_message(frame: str, point: tuple[float, float, float], stamp_ns: int = 0) -> PointStamped:
    """The PointStamped of a look-at point or an image detection."""
    msg = PointStamped(header=contract.stamp_header(stamp_ns, frame))
    msg.point.x, msg.point.y, msg.point.z = (float(c) for c in point)
    return msg


@dataclass(frozen=True)
class GazeEventRecord:
    """An event as read back from /head/gaze_events."""

    kind: str
    stamp_ns: int
    joint: str
    message: str
    values: Mapping[str, str]

    def number(self, key: str) -> float:
        """A numeric value of the event (SI units)."""
        return float(self.values[key])


def gaze_event_message(kind: str, stamp_ns: int, joint: str, message: str, values: Mapping[str, object],
                       source: str) -> DiagnosticArray:
    """One event; floats keep full precision (repr), so a settle time reads back exactly."""
    if kind not in EVENT_LEVELS:
        raise InvalidMessage(f"{contract.GAZE_EVENTS}: kind {kind!r}; allowed: {', '.join(EVENT_LEVELS)}")
    pairs = [KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v)) for k, v in values.items()]
    pairs.append(KeyValue(key="source", value=source))
    status = DiagnosticStatus(level=EVENT_LEVELS[kind], name=kind, message=message, hardware_id=joint or HEAD,
                              values=pairs)
    return DiagnosticArray(header=contract.stamp_header(stamp_ns), status=[status])


def parse_gaze_events(msg: DiagnosticArray) -> list[GazeEventRecord]:
    """The events of one message (one per status; foreign statuses are skipped)."""
    stamp = contract.stamp_to_ns(msg.header.stamp)
    return [GazeEventRecord(s.name, stamp, "" if s.hardware_id == HEAD else s.hardware_id, s.message,
                            contract.status_values(s))
            for s in msg.status if s.name in EVENT_LEVELS]
