"""Parameter schema of the `gaze_vision` node, the cameras file it reads, and its core configs."""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import yaml

from gaze_control.core.vision.kinematics import HeadGeometry, KinematicsError, geometry_from_mapping
from gaze_control.core.vision.target_motion import TargetMotionConfig
from gaze_control.nodes.controller_schema import AXIS
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import ParameterValueError
from gaze_msgs_py.parameters import ParameterSpec, Value, load_yaml, per_joint

NODE_NAME = "gaze_vision"
CONFIG_DIR = Path(__file__).resolve().parents[4] / "config"  # a relative cameras_file is looked up here
_MOTION = TargetMotionConfig()
# The joint limits have the controller's names, so one `/**` section of a YAML file sets both.
_LIMITS = [spec for spec in AXIS if spec.name in ("lower_limit", "upper_limit")]

SCHEMA = [
    ParameterSpec("cameras_file", "cameras_3c.yaml",
                  "the head's cameras (config/cameras_*.yaml format); relative: in the repository's config/",
                  read_only=True),
    ParameterSpec("look_at_camera", "", "the camera whose optical axis look-at and image targets centre "
                  "(empty: the file's default_camera)"),
    ParameterSpec("target_distance", 2.0, "distance assumed for a detection without depth (point.z = 0)", "m",
                  0.05, 1000.0),
    ParameterSpec("pixel_noise", 0.5, "standard deviation of a detection's pixel", "px", 0.01, 100.0),
    ParameterSpec("gate", _MOTION.gate, "a detection this far from the prediction is a new object (a saccade)",
                  "rad", 1e-4, math.pi),
    ParameterSpec("lost_after", _MOTION.lost_after, "after this long without detections the next is a new object",
                  "s", 1e-3, 60.0),
    ParameterSpec("acceleration_density", _MOTION.acceleration_density,
                  "spectral density of the target's angular acceleration (Kalman process noise)", "rad^2/s^3",
                  1e-6, 1e4),
    ParameterSpec("max_adaptation", _MOTION.max_adaptation,
                  "the process noise is raised up to this factor while the innovations are too large (1: off)", "",
                  1.0, 1e6),
    ParameterSpec("compensate_latency", True, "turn a detection with the joint angles at its capture stamp and "
                  "date its target there (false: the angles and time of its arrival)"),
    ParameterSpec("history", 1.0, "joint angles kept for detections this old", "s", 0.05, 10.0),
    *per_joint(JOINTS, _LIMITS),
]


def motion_config(values: Mapping[str, Value]) -> TargetMotionConfig:
    """The target motion estimator's config."""
    return TargetMotionConfig(acceleration_density=float(values["acceleration_density"]),
                              gate=float(values["gate"]), lost_after=float(values["lost_after"]),
                              max_adaptation=float(values["max_adaptation"]))


def cameras_path(name: str) -> Path:
    """The cameras file `name`: as given if absolute, else in the repository's config/."""
    path = Path(name)
    return path if path.is_absolute() else CONFIG_DIR / path


def load_cameras(name: str | Path) -> HeadGeometry:
    """The head of a cameras file; ParameterValueError naming the file and the field otherwise."""
    path = cameras_path(str(name))
    try:
        document = load_yaml(path.read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ParameterValueError(f"cameras_file {path}: not a readable YAML file: {error}") from None
    if not isinstance(document, Mapping):
        raise ParameterValueError(f"cameras_file {path}: expected the mappings head and cameras")
    try:
        return geometry_from_mapping(document)
    except KinematicsError as error:
        raise ParameterValueError(f"cameras_file {path}: {error}") from None


def check(values: Mapping[str, Value]) -> None:
    """Rules across parameters: a known camera, ordered limits."""
    geometry = load_cameras(str(values["cameras_file"]))
    if values["look_at_camera"]:
        try:
            geometry.camera(str(values["look_at_camera"]))
        except KinematicsError as error:
            raise ParameterValueError(f"look_at_camera: {error}") from None
    for joint in JOINTS:
        if not float(values[f"{joint}.lower_limit"]) < float(values[f"{joint}.upper_limit"]):
            raise ParameterValueError(f"{joint}.lower_limit must be below {joint}.upper_limit")
