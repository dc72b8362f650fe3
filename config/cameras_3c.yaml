# The cameras of the "3c" head: a wide-angle stereo pair and a tele camera on the tilt platform
# (read by the gaze_vision node, parameter cameras_file; format: gaze_control.core.vision.kinematics).
#
# Where the values come from (nominal values: a calibration replaces them):
# - Sensor: Sony IMX273, 1440 x 1080 px, 3.45 um pixels (1/2.9"), the sensor of common machine-vision
#   cameras of about 40 g (FLIR Blackfly S BFS-U3-16S2, Basler ace acA1440-220u).
# - fx = fy = focal length / pixel pitch: 4 mm lens -> 1159.4 px (63.7 x 49.9 deg field of view);
#   16 mm lens -> 4637.7 px (17.7 x 13.3 deg). Ratio 4 between wide and tele, as on MarVEye-type
#   multi-focal heads (wide for detection, tele for recognition).
# - Principal point at the image centre, (width - 1) / 2 and (height - 1) / 2 (ROS pixel-centre convention).
# - Mounting: stereo baseline 0.12 m (0.06 m either side, like common stereo heads), optical centres
#   0.03 m in front of the tilt axis; the tele camera on the centre line, its optical centre 0.05 m in
#   front of the tilt axis (longer lens), so it turns about axes through its own optical axis and
#   look-at with it has no parallax. Tilt axis 0.08 m above the pan bearing (head_base origin).
# - Frames: head_base x forward, y left, z up; translation [m] in the tilt frame (same axes at
#   pan = tilt = 0); rotation_rpy [rad] of the camera body (x along the optical axis) in the tilt frame.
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
  tele:
    translation: [0.05, 0.0, 0.0]
    rotation_rpy: [0.0, 0.0, 0.0]
    fx: 4637.7
    fy: 4637.7
    cx: 719.5
    cy: 539.5
    width: 1440
    height: 1080
