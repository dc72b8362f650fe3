"""What the estimator and controller nodes do alike with an incoming loop message.

A refused message is logged as a warning (the same text in every node) and then either dropped
(a joint_states sample: nothing was measured) or, for parameter estimates, replaced by NaN models:
the pairing of estimates with samples is by order (gaze_msgs_py.lockstep), so a refused message
must still be counted, and the cores refuse a NaN model and keep their last usable one.
"""

from __future__ import annotations

import math

from rclpy.impl.rcutils_logger import RcutilsLogger
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from gaze_control.core.model import AxisModel
from gaze_msgs_py import contract
from gaze_msgs_py.contract import JOINTS
from gaze_msgs_py.errors import InvalidMessage


def parse_sample(
    msg: JointState, sample_ns: int, logger: RcutilsLogger
) -> tuple[int, dict[str, contract.JointSample]] | None:
    """The sample index and joints of a joint_states message; None (logged) if it is refused."""
    try:
        samples = contract.parse_joint_states(msg)
    except InvalidMessage as error:
        logger.warning(f"joint states refused: {error}")
        return None
    return contract.sample_index(contract.stamp_to_ns(msg.header.stamp), sample_ns), samples


def parse_estimates_or_nan(msg: Float64MultiArray, logger: RcutilsLogger) -> dict[str, AxisModel]:
    """The model of each joint from a parameter_estimates message; NaN models (logged) if it is refused."""
    try:
        estimates = contract.parse_parameter_estimates(msg)
    except InvalidMessage as error:
        logger.warning(f"parameter estimates refused: {error}")
        estimates = {joint: (math.nan,) * len(contract.PARAMETERS) for joint in JOINTS}
    return {joint: AxisModel.from_sequence(values) for joint, values in estimates.items()}
