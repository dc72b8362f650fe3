"""The head's limits and encoder per joint: one list of specs each, declared alike by every node that needs them.

Position (the driver's end stops), current (I_max) and, for targets, the fastest rate. The driver
and the controller declare these same specs, read-only, and the YAML gives their values once,
under `/**` (config/head_*.yaml), so no two nodes can disagree, neither at start-up nor later.
Likewise the encoder: the driver, both estimators and the controller.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from gaze_msgs_py.parameters import ParameterSpec, Value
from gaze_msgs_py.ranges import out_of_range
from gaze_msgs_py.wire import ENCODER_COUNTS, POSITION_NOISE

# The driver's: its current saturation and end stops.
DRIVE_LIMITS = [
    ParameterSpec("max_current", 10.0, "I_max: the drive saturates the current to it, and so does every command",
                  "A", 1e-3, 1000.0, read_only=True),
    ParameterSpec("lower_limit", -1.5708, "lower position limit: the end stop; targets below are clamped", "rad",
                  -6.3, 6.3, read_only=True),
    ParameterSpec("upper_limit", 1.5708, "upper position limit: the end stop; targets above are clamped", "rad",
                  -6.3, 6.3, read_only=True),
]
# The controller's on top: a target rate beyond it is clamped (deg/s typed as rad/s, a runaway tracker).
RATE_LIMIT = ParameterSpec("max_rate", 8.0, "fastest target rate: faster ones are clamped, with a warning",
                           "rad/s", 1e-3, 100.0, read_only=True)

# The driver's encoder: its resolution and noise give the estimators' measurement noise and the
# least error the controller can see.
ENCODER = [
    ParameterSpec.ranged("encoder_counts", 2**17, "encoder counts per revolution (the driver's)", ENCODER_COUNTS,
                         read_only=True),
    ParameterSpec.ranged("position_noise", 0.0, "encoder noise std before quantisation (the driver's)",
                         POSITION_NOISE, read_only=True),
]


def check_position_limits(values: Mapping[str, Value], joints: Sequence[str]) -> None:
    """ParameterValueError unless each joint's lower limit is below its upper limit."""
    for joint in joints:
        lower, upper = float(values[f"{joint}.lower_limit"]), float(values[f"{joint}.upper_limit"])
        if not lower < upper:
            raise out_of_range(f"{joint}.lower_limit", lower, f"< {joint}.upper_limit = {upper} rad")
