"""Kinematics of the pan-tilt head and its cameras (ROS-free, numpy only).

Frames (REP 103/105 conventions):
  head_base   fixed; x forward, y left, z up; origin on the pan axis.
  pan         head_base turned by `pan` about z (positive: to the left).
  tilt        pan frame moved by `tilt_axis` (the tilt axis' origin) and turned by `tilt` about
              -y (positive: up); x is the direction the head looks at pan = tilt = 0.
  <camera>    the camera's optical frame, where its intrinsics hold: z along the optical axis,
              x right, y down in the image. The mounting (translation, roll-pitch-yaw) places the
              camera body (x forward, y left, z up) in the tilt frame; optical = body turned by
              the fixed rotation _BODY_TO_OPTICAL.

The pixel of a point p_c = (x, y, z) in a camera's optical frame is the pinhole projection
u = fx x / z + cx, v = fy y / z + cy (no distortion: the nominal lens).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from gaze_msgs_py.errors import GazeError

__all__ = [
    "Camera",
    "HeadGeometry",
    "KinematicsError",
    "Pose",
    "angles_to_pixel",
    "camera_pose",
    "geometry_from_mapping",
    "look_at",
    "pixel_ray",
    "project",
]

# Columns: the optical axes (x right, y down, z forward) in body coordinates (x fwd, y left, z up).
_BODY_TO_OPTICAL = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
_SOLVE_TOLERANCE = 1e-13  # [normalised image units] residual at which look_at stops
_SOLVE_ITERATIONS = 30
_JACOBIAN_STEP = 1e-7  # [rad] central differences; the residual, not the Jacobian, sets the accuracy


class KinematicsError(GazeError, ValueError):
    """A point or pixel the head cannot look at or project; the message says why."""


def rot_x(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll): the fixed-axis roll-pitch-yaw of URDF and tf2."""
    rotation: np.ndarray = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    return rotation


@dataclass(frozen=True)
class Pose:
    """A rigid transform: p_parent = rotation @ p_child + translation."""

    rotation: np.ndarray  # 3x3
    translation: np.ndarray  # 3

    def apply(self, point: Sequence[float] | np.ndarray) -> np.ndarray:
        """A child-frame point in the parent frame."""
        result: np.ndarray = self.rotation @ np.asarray(point, dtype=float) + self.translation
        return result

    def inverse_apply(self, point: Sequence[float] | np.ndarray) -> np.ndarray:
        """A parent-frame point in the child frame."""
        result: np.ndarray = self.rotation.T @ (np.asarray(point, dtype=float) - self.translation)
        return result

    def compose(self, child: Pose) -> Pose:
        """The pose of `child`'s frame (given in this one) in this pose's parent frame."""
        return Pose(self.rotation @ child.rotation, self.rotation @ child.translation + self.translation)


@dataclass(frozen=True)
class Camera:
    """One camera: name, mounting on the tilt frame, and pinhole intrinsics in pixels."""

    name: str
    translation: tuple[float, float, float]  # [m] optical centre in the tilt frame
    rotation_rpy: tuple[float, float, float]  # [rad] body in the tilt frame
    fx: float  # [px]
    fy: float  # [px]
    cx: float  # [px]
    cy: float  # [px]
    width: int  # [px]
    height: int  # [px]

    def __post_init__(self) -> None:
        for field in ("fx", "fy"):
            value = getattr(self, field)
            if not (math.isfinite(value) and value > 0.0):
                raise KinematicsError(f"camera {self.name}: {field} = {value} px; allowed: a finite number > 0")
        for field in ("width", "height"):
            value = getattr(self, field)
            if not (isinstance(value, int) and 0 < value <= 100_000):
                raise KinematicsError(f"camera {self.name}: {field} = {value!r}; allowed: an integer in [1, 100000] px")
        for field, limit in (("cx", self.width), ("cy", self.height)):
            value = getattr(self, field)
            if not (math.isfinite(value) and 0.0 <= value <= limit):
                raise KinematicsError(f"camera {self.name}: {field} = {value} px; allowed: [0, {limit}] px")
        numbers = (*self.translation, *self.rotation_rpy)
        if len(self.translation) != 3 or len(self.rotation_rpy) != 3 or not all(map(math.isfinite, numbers)):
            raise KinematicsError(f"camera {self.name}: translation and rotation_rpy must be 3 finite numbers each")

    @property
    def mounting(self) -> Pose:
        """The optical frame in the tilt frame."""
        return Pose(rpy(*self.rotation_rpy) @ _BODY_TO_OPTICAL, np.array(self.translation, dtype=float))

    @property
    def principal_point(self) -> tuple[float, float]:
        """(cx, cy) [px]: where the optical axis meets the image."""
        return (self.cx, self.cy)

    def in_image(self, u: float, v: float) -> bool:
        """Whether pixel (u, v) lies on the sensor."""
        return 0.0 <= u <= self.width and 0.0 <= v <= self.height


@dataclass(frozen=True)
class HeadGeometry:
    """The head's chain and its cameras; `default_camera` is the one look-at centres by default."""

    tilt_axis: tuple[float, float, float]  # [m] origin of the tilt frame in the pan frame
    cameras: Mapping[str, Camera]
    default_camera: str

    def __post_init__(self) -> None:
        if not self.cameras:
            raise KinematicsError("a head needs at least one camera")
        if self.default_camera not in self.cameras:
            raise KinematicsError(f"default_camera {self.default_camera!r} is not one of {sorted(self.cameras)}")
        if len(self.tilt_axis) != 3 or not all(map(math.isfinite, self.tilt_axis)):
            raise KinematicsError(f"tilt_axis = {self.tilt_axis!r}; allowed: 3 finite numbers [m]")

    def camera(self, name: str) -> Camera:
        """The camera called `name`; KinematicsError listing the known ones otherwise."""
        try:
            return self.cameras[name]
        except KeyError:
            raise KinematicsError(f"unknown camera {name!r}; known: {', '.join(sorted(self.cameras))}") from None


def tilt_frame_pose(geometry: HeadGeometry, pan: float, tilt: float) -> Pose:
    """The tilt frame in head_base at joint angles (pan, tilt) [rad]."""
    pan_pose = Pose(rot_z(pan), np.zeros(3))
    return pan_pose.compose(Pose(rot_y(-tilt), np.array(geometry.tilt_axis, dtype=float)))


def camera_pose(geometry: HeadGeometry, camera: str, pan: float, tilt: float) -> Pose:
    """The optical frame of `camera` in head_base at joint angles (pan, tilt) [rad]."""
    return tilt_frame_pose(geometry, pan, tilt).compose(geometry.camera(camera).mounting)


def project(camera: Camera, point: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The pixel (u, v) of a point in the camera's optical frame; KinematicsError behind it."""
    x, y, z = (float(c) for c in point)
    if not z > 0.0:
        raise KinematicsError(f"the point ({x:.4g}, {y:.4g}, {z:.4g}) m is behind camera {camera.name} (z <= 0)")
    return (camera.fx * x / z + camera.cx, camera.fy * y / z + camera.cy)


def pixel_ray(camera: Camera, u: float, v: float) -> np.ndarray:
    """The unit ray of pixel (u, v) in the camera's optical frame (inverse pinhole)."""
    ray = np.array([(u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy, 1.0])
    unit: np.ndarray = ray / np.linalg.norm(ray)
    return unit


def angles_to_pixel(geometry: HeadGeometry, camera: str, pan: float, tilt: float,
                    point: Sequence[float] | np.ndarray) -> tuple[float, float]:
    """The pixel at which `camera` sees a head_base point at joint angles (pan, tilt)."""
    local = camera_pose(geometry, camera, pan, tilt).inverse_apply(point)
    return project(geometry.camera(camera), local)


def _normalised(geometry: HeadGeometry, camera: str, angles: np.ndarray, point: np.ndarray) -> np.ndarray:
    x, y, z = camera_pose(geometry, camera, float(angles[0]), float(angles[1])).inverse_apply(point)
    return np.array([x / z, y / z]) if z > 0.0 else np.array([math.inf, math.inf])


def _initial_angles(geometry: HeadGeometry, camera: Camera, point: np.ndarray, target: np.ndarray) -> np.ndarray:
    """The atan2 angles of the point from the tilt axis, less those of the target pixel's ray.

    Exact for a camera on the axes, a start for Newton's method otherwise.
    """
    ray = camera.mounting.rotation @ np.array([target[0], target[1], 1.0])
    relative = point - np.array(geometry.tilt_axis)
    pan = math.atan2(relative[1], relative[0]) - math.atan2(ray[1], ray[0])
    elevation = math.atan2(relative[2], math.hypot(relative[0], relative[1]))
    tilt = elevation - math.atan2(ray[2], math.hypot(ray[0], ray[1]))
    return np.array([pan, tilt])


def look_at(geometry: HeadGeometry, camera: str, point: Sequence[float] | np.ndarray,
            pixel: tuple[float, float] | None = None) -> tuple[float, float]:
    """The (pan, tilt) [rad] at which `camera` sees the head_base `point` at `pixel`.

    `pixel` defaults to the principal point: the point on the camera's optical axis.

    An offset camera turns about axes that do not pass through its optical centre, so the angles
    depend on the distance (parallax): they solve the two image equations u(pan, tilt) = u*,
    v(pan, tilt) = v* by Newton's method from the atan2 guess (central-difference Jacobian; the
    residual sets the accuracy, about 1e-13 in normalised image units).
    """
    cam = geometry.camera(camera)
    p = np.asarray(point, dtype=float)
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise KinematicsError(f"look-at point {point!r}: allowed: 3 finite numbers [m]")
    u, v = cam.principal_point if pixel is None else pixel
    target = np.array([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy])
    angles = _initial_angles(geometry, cam, p, target)
    for _ in range(_SOLVE_ITERATIONS):
        residual = _normalised(geometry, camera, angles, p) - target
        if not np.all(np.isfinite(residual)):
            break
        if np.max(np.abs(residual)) < _SOLVE_TOLERANCE:
            return (float(angles[0]), float(angles[1]))
        jacobian = np.empty((2, 2))
        for column in range(2):
            step = np.zeros(2)
            step[column] = _JACOBIAN_STEP
            jacobian[:, column] = (_normalised(geometry, camera, angles + step, p)
                                   - _normalised(geometry, camera, angles - step, p)) / (2 * _JACOBIAN_STEP)
        try:
            angles = angles - np.linalg.solve(jacobian, residual)
        except np.linalg.LinAlgError:
            break
    raise KinematicsError(f"camera {camera} cannot look at ({p[0]:.4g}, {p[1]:.4g}, {p[2]:.4g}) m in head_base: "
                          "too close to the head for the camera's offset, or behind it")


_CAMERA_FIELDS = ("translation", "rotation_rpy", "fx", "fy", "cx", "cy", "width", "height")


def _triple(values: object, field: str) -> tuple[float, float, float]:
    if not isinstance(values, (list, tuple)) or len(values) != 3:
        raise KinematicsError(f"{field} = {values!r}; allowed: 3 numbers")
    try:
        x, y, z = (float(v) for v in values)
    except (TypeError, ValueError):
        raise KinematicsError(f"{field} = {values!r}; allowed: 3 numbers") from None
    return (x, y, z)


def _number(entry: Mapping[str, object], field: str, name: str) -> float:
    value = entry[field]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise KinematicsError(f"cameras.{name}.{field} = {value!r}; allowed: a number")
    return float(value)


def _camera_from_mapping(name: str, entry: object) -> Camera:
    if not isinstance(entry, Mapping):
        raise KinematicsError(f"cameras.{name}: expected a mapping with {', '.join(_CAMERA_FIELDS)}")
    missing = [field for field in _CAMERA_FIELDS if field not in entry]
    unknown = sorted(set(entry) - set(_CAMERA_FIELDS))
    if missing or unknown:
        raise KinematicsError(f"cameras.{name}: missing {missing}, unknown {unknown}; "
                              f"fields: {', '.join(_CAMERA_FIELDS)}")
    width, height = entry["width"], entry["height"]
    if not isinstance(width, int) or not isinstance(height, int):
        raise KinematicsError(f"cameras.{name}: width = {width!r}, height = {height!r}; allowed: integers [px]")
    return Camera(name, _triple(entry["translation"], f"cameras.{name}.translation"),
                  _triple(entry["rotation_rpy"], f"cameras.{name}.rotation_rpy"), _number(entry, "fx", name),
                  _number(entry, "fy", name), _number(entry, "cx", name), _number(entry, "cy", name), width, height)


def geometry_from_mapping(document: Mapping[str, object]) -> HeadGeometry:
    """The head of a cameras file (config/cameras_*.yaml), already parsed.

    `head` has `tilt_axis` and `default_camera`; `cameras` one entry per camera (fields of Camera).
    """
    head, cameras = document.get("head"), document.get("cameras")
    if not isinstance(head, Mapping) or not isinstance(cameras, Mapping):
        raise KinematicsError("a cameras file has two mappings: head (tilt_axis, default_camera) and cameras")
    if "tilt_axis" not in head or "default_camera" not in head:
        raise KinematicsError("head: needs tilt_axis (3 numbers [m]) and default_camera (a camera's name)")
    return HeadGeometry(_triple(head["tilt_axis"], "head.tilt_axis"),
                        {str(n): _camera_from_mapping(str(n), e) for n, e in cameras.items()},
                        str(head["default_camera"]))
