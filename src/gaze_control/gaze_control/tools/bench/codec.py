"""Per-message cost of the loop's JointState on the wire: gaze_msgs_py.cdr against rclpy's conversions.

    python -m gaze_control.tools.bench.codec [--number N]

For each loop topic's message (2 joints): reading it (a raw subscription's bytes decoded by
gaze_msgs_py.cdr, against `rclpy.serialization.deserialize_message`, which does the conversion a
typed subscription does) and writing it (encoded to bytes, against building the message and
`serialize_message`, the conversion `publish` does). The contract's validation after either is the
same code and not timed. Wall-clock microseconds, with the load average beside.
"""

from __future__ import annotations

import argparse
import os
import sys
import timeit
from collections.abc import Callable, Sequence

from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from gaze_msgs_py import cdr, contract

_STAMP = 1_234_000_000
_SAMPLES = {"pan": contract.JointSample(0.1, 1.5), "tilt": contract.JointSample(-0.2, -2.0)}
_ESTIMATES = {"pan": contract.JointEstimate(0.1, 0.5, 0.01), "tilt": contract.JointEstimate(-0.2, -0.3, 0.02)}
_CURRENTS = {"pan": 1.5, "tilt": -2.0}

# topic: (build the message, encode it with the codec)
CASES: dict[str, tuple[Callable[[], JointState], Callable[[], bytes]]] = {
    contract.JOINT_STATES: (lambda: contract.joint_states_message(_STAMP, _SAMPLES),
                            lambda: contract.joint_states_cdr(_STAMP, _SAMPLES)),
    contract.STATE_ESTIMATE: (lambda: contract.state_estimate_message(_STAMP, _ESTIMATES),
                              lambda: contract.state_estimate_cdr(_STAMP, _ESTIMATES)),
    contract.CURRENT_COMMAND: (lambda: contract.current_command_message(_STAMP, _CURRENTS),
                               lambda: contract.current_command_cdr(_STAMP, _CURRENTS)),
}


def _us(call: Callable[[], object], number: int) -> float:
    return min(timeit.repeat(call, number=number, repeat=5)) / number * 1e6


def codec_table(number: int) -> str:
    """The costs as a Markdown table [us per message]."""
    lines = ["| topic | read: cdr / rclpy [us] | write: cdr / rclpy (build + serialize) [us] |", "|---|---|---|"]
    for topic, (build, encode) in CASES.items():
        data = encode()
        read_cdr = _us(lambda: cdr.decode_joint_state(data, topic), number)
        read_rclpy = _us(lambda: deserialize_message(data, JointState), number)
        write_cdr = _us(encode, number)
        write_rclpy = _us(lambda: serialize_message(build()), number)
        lines.append(f"| {topic} | {read_cdr:.2f} / {read_rclpy:.2f} | {write_cdr:.2f} / {write_rclpy:.2f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Print the table and the load average."""
    parser = argparse.ArgumentParser(prog="python -m gaze_control.tools.bench.codec",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--number", type=int, default=20000, help="calls per timing (best of 5)")
    options = parser.parse_args(argv)
    print(codec_table(options.number))
    print(f"load average: {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
