"""Kinematics of the head's cameras against hand-computed numbers, and round trips."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from gaze_control.core.vision.kinematics import (
    Camera,
    HeadGeometry,
    KinematicsError,
    angles_to_pixel,
    camera_pose,
    geometry_from_mapping,
    look_at,
    pixel_ray,
    project,
)

CONFIG = Path(__file__).resolve().parents[2] / "config"
FX = 1000.0


def camera(name: str, translation: tuple[float, float, float], rpy: tuple[float, float, float] = (0.0, 0.0, 0.0),
           fx: float = FX) -> Camera:
    return Camera(name, translation, rpy, fx, fx, 320.0, 240.0, 640, 480)


def head(*cameras: Camera, tilt_axis: tuple[float, float, float] = (0.0, 0.0, 0.08)) -> HeadGeometry:
    return HeadGeometry(tilt_axis, {c.name: c for c in cameras}, cameras[0].name)


def load(name: str) -> HeadGeometry:
    return geometry_from_mapping(yaml.safe_load((CONFIG / name).read_text()))


# --- hand-computed poses and pixels ---------------------------------------------------------------

def test_the_optical_frame_at_rest_looks_along_x_with_image_x_to_the_right() -> None:
    geometry = head(camera("c", (0.05, 0.0, 0.0)))
    pose = camera_pose(geometry, "c", 0.0, 0.0)
    np.testing.assert_allclose(pose.translation, [0.05, 0.0, 0.08], atol=1e-15)
    np.testing.assert_allclose(pose.rotation[:, 2], [1.0, 0.0, 0.0], atol=1e-15)  # optical z = forward
    np.testing.assert_allclose(pose.rotation[:, 0], [0.0, -1.0, 0.0], atol=1e-15)  # image x = right
    np.testing.assert_allclose(pose.rotation[:, 1], [0.0, 0.0, -1.0], atol=1e-15)  # image y = down
    # 0.1 m to the left and 0.2 m up, 2 m ahead: u = 320 - 1000 * 0.05, v = 240 - 1000 * 0.1
    assert angles_to_pixel(geometry, "c", 0.0, 0.0, [2.05, 0.1, 0.28]) == pytest.approx((270.0, 140.0), abs=1e-9)


def test_pan_turns_left_and_tilt_turns_up() -> None:
    geometry = head(camera("c", (0.05, 0.0, 0.0)))
    left = camera_pose(geometry, "c", math.pi / 2, 0.0)
    np.testing.assert_allclose(left.translation, [0.0, 0.05, 0.08], atol=1e-15)
    np.testing.assert_allclose(left.rotation[:, 2], [0.0, 1.0, 0.0], atol=1e-15)
    up = camera_pose(geometry, "c", 0.0, math.radians(30.0))
    np.testing.assert_allclose(up.translation, [0.05 * math.cos(math.pi / 6), 0.0, 0.08 + 0.025], atol=1e-15)
    np.testing.assert_allclose(up.rotation[:, 2], [math.cos(math.pi / 6), 0.0, 0.5], atol=1e-15)


def test_a_mounting_yaw_turns_the_optical_axis() -> None:
    geometry = head(camera("c", (0.0, 0.0, 0.0), (0.0, 0.0, math.radians(10.0))))
    axis = camera_pose(geometry, "c", math.radians(-10.0), 0.0).rotation[:, 2]
    np.testing.assert_allclose(axis, [1.0, 0.0, 0.0], atol=1e-15)


def test_pixel_ray_of_hand_computed_pixels() -> None:
    c = camera("c", (0.0, 0.0, 0.0))
    np.testing.assert_allclose(pixel_ray(c, 320.0, 240.0), [0.0, 0.0, 1.0])
    np.testing.assert_allclose(pixel_ray(c, 1320.0, 240.0), [math.sqrt(0.5), 0.0, math.sqrt(0.5)])  # 45 deg right
    assert project(c, [0.3, -0.4, 2.0]) == pytest.approx((470.0, 40.0), abs=1e-12)
    with pytest.raises(KinematicsError, match="behind camera c"):
        project(c, [0.0, 0.0, -1.0])


# --- look-at with parallax --------------------------------------------------------------------

def test_a_camera_on_the_axes_looks_at_by_atan2() -> None:
    geometry = head(camera("c", (0.05, 0.0, 0.0)))
    pan, tilt = look_at(geometry, "c", [1.0, 1.0, 0.08 + math.sqrt(2.0)])
    assert (pan, tilt) == pytest.approx((math.pi / 4, math.pi / 4), abs=1e-12)


def test_a_camera_beside_the_pan_axis_turns_by_the_parallax() -> None:
    # optical axis 0.06 m left of the pan axis: it passes through (2, 0) when -2 sin(pan) = 0.06
    geometry = head(camera("left", (0.03, 0.06, 0.0)))
    assert look_at(geometry, "left", [2.0, 0.0, 0.08]) == pytest.approx((-math.asin(0.03), 0.0), abs=1e-12)


def test_a_camera_above_the_tilt_axis_tilts_by_the_parallax() -> None:
    # optical axis 0.05 m above the tilt axis: through (1.5, 0.08 m height) when -1.5 sin(tilt) = 0.05
    geometry = head(camera("high", (0.03, 0.0, 0.05)))
    assert look_at(geometry, "high", [1.5, 0.0, 0.08]) == pytest.approx((0.0, -math.asin(0.05 / 1.5)), abs=1e-12)


def test_look_at_an_off_centre_pixel() -> None:
    # a point 90 deg to the left must appear 1000 px (45 deg) right of centre: the axis turns to 135 deg
    geometry = head(camera("c", (0.0, 0.0, 0.0)))
    angles = look_at(geometry, "c", [0.0, 3.0, 0.08], pixel=(1320.0, 240.0))
    assert angles == pytest.approx((0.75 * math.pi, 0.0), abs=1e-12)


def test_a_point_the_offset_camera_cannot_reach_is_refused() -> None:
    geometry = head(camera("left", (0.0, 0.3, 0.0)))
    with pytest.raises(KinematicsError, match="cannot look at"):
        look_at(geometry, "left", [0.1, 0.0, 0.08])


def test_a_nan_point_is_refused() -> None:
    with pytest.raises(KinematicsError, match="3 finite numbers"):
        look_at(head(camera("c", (0.0, 0.0, 0.0))), "c", [math.nan, 0.0, 1.0])


# --- round trips on the configured heads ------------------------------------------------------

@pytest.mark.parametrize("config", ["cameras_3c.yaml", "cameras_5c.yaml"])
def test_pixel_ray_angles_pixel_round_trip(config: str) -> None:
    geometry = load(config)
    rng = np.random.default_rng(13)
    for name, cam in geometry.cameras.items():
        for _ in range(20):
            pan, tilt = rng.uniform(-1.2, 1.2), rng.uniform(-0.6, 0.6)
            u, v = rng.uniform(0, cam.width), rng.uniform(0, cam.height)
            distance = rng.uniform(0.5, 20.0)
            point = camera_pose(geometry, name, pan, tilt).apply(pixel_ray(cam, u, v) * distance)
            assert angles_to_pixel(geometry, name, pan, tilt, point) == pytest.approx((u, v), abs=1e-9)
            # the angles that put the point on that pixel are the ones it was seen at
            assert look_at(geometry, name, point, pixel=(u, v)) == pytest.approx((pan, tilt), abs=1e-9)
            # and centring it lands its image on the principal point
            centred = look_at(geometry, name, point)
            assert angles_to_pixel(geometry, name, *centred, point) == pytest.approx(cam.principal_point, abs=1e-9)


def test_the_configured_heads() -> None:
    three, five = load("cameras_3c.yaml"), load("cameras_5c.yaml")
    assert sorted(three.cameras) == ["tele", "wide_left", "wide_right"]
    assert set(five.cameras) == set(three.cameras) | {"medium_left", "medium_right"}
    assert three.default_camera == five.default_camera == "tele"
    tele = three.camera("tele")
    assert math.degrees(2 * math.atan(tele.width / 2 / tele.fx)) == pytest.approx(17.65, abs=0.01)


@pytest.mark.parametrize(("patch", "match"), [
    ({"fx": -1.0}, "fx = -1.0 px"),
    ({"width": 0}, "width = 0"),
    ({"cx": 5000.0}, r"cx = 5000.0 px; allowed: \[0, 1440\]"),
])
def test_a_bad_camera_is_refused_naming_the_field(patch: dict[str, float], match: str) -> None:
    document = yaml.safe_load((CONFIG / "cameras_3c.yaml").read_text())
    document["cameras"]["tele"].update(patch)
    with pytest.raises(KinematicsError, match=match):
        geometry_from_mapping(document)


def test_an_unknown_camera_is_named_with_the_known_ones() -> None:
    with pytest.raises(KinematicsError, match="unknown camera 'nope'; known: tele, wide_left, wide_right"):
        load("cameras_3c.yaml").camera("nope")
