# Reference plant "3c" (paper-notes.md): pan from the notes' table; tilt values are ours
# (same motor and gear, less inertia about the pitch axis, gravity as its unbalance torque,
# held at rest by the gear's Coulomb friction when unpowered).
# Later files given to gaze-bringup override earlier ones.
# The head's limits are the driver's and every node's (`/**`): the simulator's end stops and
# current saturation, the controller's target clamps (position, rate) and current saturation.
/**:
  ros__parameters:
    pan: {lower_limit: -1.5708, upper_limit: 1.5708, max_current: 10.0, max_rate: 8.0}
    tilt: {lower_limit: -0.7854, upper_limit: 0.7854, max_current: 10.0, max_rate: 8.0}
gaze_sim:
  ros__parameters:
    sample_time: 0.001
    pan:
      inertia: 0.026
      viscous_friction: 0.05
      spring: 0.2
      coulomb_friction: 0.15
      unbalance_torque: 0.10
      torque_constant: 0.51
      encoder_counts: 131072
      position_noise: 0.0
    tilt:
      inertia: 0.015
      viscous_friction: 0.04
      spring: 0.05
      coulomb_friction: 0.15
      unbalance_torque: 0.12
      torque_constant: 0.51
      encoder_counts: 131072
      position_noise: 0.0
