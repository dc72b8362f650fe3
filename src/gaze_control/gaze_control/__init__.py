"""Estimators, hybrid adaptive controller, bring-up and experiments for the gaze head.

Layers (each imports only those above it; `test/unit/test_layers.py` proves it):

- `core`: the paper's math, numpy/scipy only (estimation, control, analysis).
- `nodes`: rclpy nodes and their parameter schemas, thin adapters around `core`; never `gaze_sim`.
- `io`: files and scripts: rosbag2 bags (one reader, one set of errors), a bag as series, target scripts.
- `tools`: command-line tools, bring-up, experiments, benchmark, figures.
"""
