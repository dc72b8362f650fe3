# The cameras of the "5c" head: the 3c set (wide-angle stereo pair, tele camera) plus a stereo pair of
# medium focal length above it (read by the gaze_vision node, parameter cameras_file).
#
# Where the values come from (nominal values: a calibration replaces them):
# - Sensor: Sony IMX273, 1440 x 1080 px, 3.45 um pixels, for all five cameras (see cameras_3c.yaml).
# - fx = fy = focal length / pixel pitch: 4 mm -> 1159.4 px (63.7 deg wide), 8 mm -> 2318.8 px
#   (34.5 deg), 16 mm -> 4637.7 px (17.7 deg): three focal lengths an octave apart.
# - Principal point at the image centre (ROS pixel-centre convention).
# - Mounting: both pairs with a 0.12 m baseline, the medium pair 0.05 m above the tilt axis (a second
#   row of the camera bar), tele on the centre line as in 3c; tilt axis 0.08 m above the pan bearing.
# - Frames as in cameras_3c.yaml.
head:
  tilt_axis: [0.0, 0.0, 0.08]
  default_camera: tele
cameras:
  wide_left:
    translation: [0.03, 0.06, 0.0]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 1159.4
    fy: 1159.4
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
  wide_right:
    translation: [0.03, -0.06, 0.0]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 1159.4
    fy: 1159.4
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
  medium_left:
    translation: [0.03, 0.06, 0.05]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 2318.8
    fy: 2318.8
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
  medium_right:
    translation: [0.03, -0.06, 0.05]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 2318.8
    fy: 2318.8
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
  tele:
    translation: [0.05, 0.0, 0.0]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 4637.7
    fy: 4637.7
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
