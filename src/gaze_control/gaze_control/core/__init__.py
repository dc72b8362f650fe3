"""The paper's math, free of ROS: numpy and scipy only.

Where each equation of the paper lives:

| equation | what | function |
|---|---|---|
| (5) | plant torque balance | `gaze_sim.plant` (the simulator's truth); `core.model.AxisModel` holds its parameters |
| (7) | discrete model as a linear regression | `core.estimation.regression.regression_sample` |
| (8) | regression parameters <-> physical ones | `core.estimation.regression.model_from_theta`, `theta_from_model` |
| (9) | disturbance feedforward current I_ff | `core.control.state_space.disturbance_feedforward`, `core.estimation.kalman.feedforward_current` |
| III | RLS with forgetting and projection (unnumbered in the paper) | `core.estimation.rls.RecursiveLeastSquares` |
| (10) | I = I_ff + I_fb + I_ref | `core.control.hybrid.HybridController.step` |
| (12)-(16) | disturbance model and Kalman filter of (phi, phi_dot, tau_d, tau_d_dot) | `core.estimation.kalman.KalmanFilter`, `discrete_model` |
| (17)-(21) | state-space pursuit law, gains, omega_0 | `core.control.state_space.state_space_current`, `state_space_gains`, `natural_frequency` |
| (22) | sliding-mode saccade current | `core.control.sliding_mode.sliding_mode_current` |
| (25), (26), (38) | sliding variable s = alpha e1 + abs(e2) e2 | `core.control.sliding_mode.sliding_variable` |
| (39) | switching gain alpha | `core.control.sliding_mode.switching_gain`, `braking_switching_gain` |
| V-C | hysteresis switch between the laws | `core.control.hybrid.SaccadeSwitch`, `HybridController` |
| VI | minimum rest-to-rest time (the bound) | `core.analysis.minimum_time.minimum_time` |
| VI | settle time, overshoot, current switches | `core.analysis.saccade_metrics.saccade_metrics` |
"""
