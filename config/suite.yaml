# What the suite's nodes know about the head and how they are tuned. The simulated plant lives in
# head_3c.yaml / head_5c.yaml (docs/paper-reading.md): give this file first, then a plant file.
#
# `/**` addresses every node, and each takes the names it declares; a node's own section below
# overrides it. The initial guesses are genuine: none is the value of either plant (inertia,
# friction and unbalance lie between 3c and 5c; the springs are guessed 50 % high on pan, 60 % on
# tilt), so every run shows the estimators converging.
/**:
  ros__parameters:
    sample_time: 0.001
    actuation_delay: 1
    estimates_period: 10
    pan:
      torque_constant: 0.51
      max_current: 10.0
      lower_limit: -1.5708
      upper_limit: 1.5708
      initial: {inertia: 0.035, viscous_friction: 0.06, spring: 0.3, coulomb_friction: 0.18, unbalance_torque: 0.15}
    tilt:
      torque_constant: 0.51
      max_current: 10.0
      lower_limit: -0.7854
      upper_limit: 0.7854
      initial: {inertia: 0.02, viscous_friction: 0.045, spring: 0.08, coulomb_friction: 0.18, unbalance_torque: 0.15}
/**/parameter_estimator:
  ros__parameters:
    pan:
      forgetting_factor: 0.998
    tilt:
      forgetting_factor: 0.998
