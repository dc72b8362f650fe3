# Reference plant "3c" (docs/paper-reading.md): pan from the table there; tilt values are ours
# (same motor and gear, less inertia about the pitch axis, gravity as its unbalance torque,
# held at rest by the gear's Coulomb friction when unpowered).
# The simulated hardware only: the gaze_sim section, and the encoder in /** (the driver and the
# state estimator, whose measurement noise it gives, both read it); the sample time and what the
# suite's nodes know come from suite.yaml, given before this file. Later files override earlier ones.
/**:
  ros__parameters:
    pan:
      encoder_counts: 131072
      position_noise: 0.0
      # The head's limits, every node's: the driver's end stops and current saturation, the
      # controller's target clamps (position; max_rate for target rates) and current saturation.
      lower_limit: -1.5708
      upper_limit: 1.5708
      max_current: 10.0
      max_rate: 8.0
    tilt:
      encoder_counts: 131072
      position_noise: 0.0
      lower_limit: -0.7854
      upper_limit: 0.7854
      max_current: 10.0
      max_rate: 8.0
/**/gaze_sim:
  ros__parameters:
    pan:
      inertia: 0.026
      viscous_friction: 0.05
      spring: 0.2
      coulomb_friction: 0.15
      unbalance_torque: 0.10
      torque_constant: 0.51
    tilt:
      inertia: 0.015
      viscous_friction: 0.04
      spring: 0.05
      coulomb_friction: 0.15
      unbalance_torque: 0.12
      torque_constant: 0.51
