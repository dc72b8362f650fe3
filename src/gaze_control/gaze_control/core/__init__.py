"""The paper's math, free of ROS: numpy and scipy only.

Each config checks its fields against one table of ranges (`HYBRID_RANGES`, `KALMAN_RANGES`,
`RLS_RANGES`, `ESTIMATOR_RANGES`, and `core.model`'s shared ones); the node schemas are built from
the same tables.

Where each equation of the paper lives:

| equation | what | function |
|---|---|---|
| (5) | torque balance of one axis | `core.model.axis_torque`, `current_for_torque`; parameters `core.model.AxisModel` |
| (7) | discrete model as a linear regression | `core.estimation.regression.regression_sample` |
| (8) | regression parameters <-> physical ones | `core.estimation.regression.model_from_theta`, `theta_from_model` |
| (9) | disturbance feedforward current I_ff | `core.model.disturbance_feedforward` |
| III | RLS with forgetting and projection (unnumbered in the paper) | `core.estimation.rls.RecursiveLeastSquares` |
| (10) | I = I_ff + I_fb + I_ref | `core.control.hybrid.HybridController.step` |
| (12)-(16) | Kalman filter, disturbance model | `core.estimation.kalman.KalmanFilter`, `discrete_model` |
| (17)-(21) | state-space pursuit law and gains | `core.control.state_space.state_space_current`, `state_space_gains` |
| (22) | sliding-mode saccade current | `core.control.sliding_mode.sliding_mode_current` |
| (25), (26), (38) | sliding variable s = alpha e1 + abs(e2) e2 | `core.control.sliding_mode.sliding_variable` |
| (39) | switching gain alpha | `core.control.sliding_mode.switching_gain`, `braking_switching_gain` |
| V-C | hysteresis switch between the laws | `core.control.hybrid.SaccadeSwitch`, `HybridController` |
| VI | minimum rest-to-rest time (the bound) | `core.analysis.minimum_time.minimum_time` |
| VI | settle time, overshoot, current switches | `core.analysis.saccade_metrics.saccade_metrics` |
| VI, ours | readings within the band: entry as read, ideal hold's risk | `core.encoder.readable_span` |
"""
