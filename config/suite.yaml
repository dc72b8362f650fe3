# The suite's own nodes: what a user knows about the head (datasheet k_m, rough guesses) and the
# tuning. The simulated plant lives in head_3c.yaml / head_5c.yaml; give both to gaze-bringup.
parameter_estimator:
  ros__parameters:
    sample_time: 0.001
    pan:
      torque_constant: 0.51
      initial: {inertia: 0.035, viscous_friction: 0.06, spring: 0.2, coulomb_friction: 0.18, unbalance_torque: 0.15}
      forgetting_factor: 0.998
    tilt:
      torque_constant: 0.51
      initial: {inertia: 0.02, viscous_friction: 0.045, spring: 0.05, coulomb_friction: 0.18, unbalance_torque: 0.15}
      forgetting_factor: 0.998
state_estimator:
  ros__parameters:
    sample_time: 0.001
    pan:
      torque_constant: 0.51
      initial: {inertia: 0.035, viscous_friction: 0.06, spring: 0.2, coulomb_friction: 0.18, unbalance_torque: 0.15}
    tilt:
      torque_constant: 0.51
      initial: {inertia: 0.02, viscous_friction: 0.045, spring: 0.05, coulomb_friction: 0.18, unbalance_torque: 0.15}
