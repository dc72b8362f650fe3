"""The suite's benchmark (`python -m gaze_control.tools.bench`): see `cli` for what it measures."""
