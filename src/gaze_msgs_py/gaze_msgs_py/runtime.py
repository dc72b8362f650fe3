"""Running nodes: one executor, clean shutdown, a clear error for bad parameters.

Every node of the suite runs through `run_nodes`, alone (`python -m ...`) or several in one
process. Signals are handled here rather than by rclpy, so that on Ctrl-C or SIGTERM the context
is still alive while each node's `stop()` zeroes its currents.
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Callable, Sequence
from types import FrameType

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from gaze_msgs_py.errors import GazeError

EXECUTORS: dict[str, Callable[..., Executor]] = {"single": SingleThreadedExecutor, "events": EventsExecutor}
# Measured here (bench_loop): lockstep in one process 10k ticks/s (events) vs 2.4k (single);
# real time at 1 kHz across processes 0.16 % late commands (events) vs 11.6 % (single).
DEFAULT_EXECUTOR = "events"

NodeFactory = Callable[..., Node]


def make_executor(kind: str, context: Context | None = None) -> Executor:
    """A new executor of `kind` (one of EXECUTORS), or GazeError naming the kinds there are."""
    if kind not in EXECUTORS:
        raise GazeError(f"executor {kind!r} is not one of {', '.join(EXECUTORS)}")
    return EXECUTORS[kind](context=context)


def stop_node(node: Node) -> None:
    """The node's own last words (e.g. zero current), where it has any."""
    stop = getattr(node, "stop", None)
    if callable(stop):
        stop()


class _StopRequest:
    """Set by SIGINT/SIGTERM; the spin loop checks it (raising inside a callback would be lost)."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.requested = True


def parse_runtime_args(args: Sequence[str] | None, description: str) -> tuple[argparse.Namespace, list[str]]:
    """Our own options (before --ros-args) and the full argument list for rclpy."""
    full = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--executor", choices=sorted(EXECUTORS), default=DEFAULT_EXECUTOR,
                        help=f"rclpy executor (default {DEFAULT_EXECUTOR})")
    options = parser.parse_args(remove_ros_args(full)[1:])
    return options, full


def run_nodes(factories: Sequence[NodeFactory], args: Sequence[str] | None = None, description: str = "") -> int:
    """Build the nodes, spin them on one executor until Ctrl-C/SIGTERM, stop them cleanly."""
    options, full = parse_runtime_args(args, description)
    rclpy.init(args=full, signal_handler_options=SignalHandlerOptions.NO)
    stop = _StopRequest()
    signal.signal(signal.SIGINT, stop)
    signal.signal(signal.SIGTERM, stop)
    nodes: list[Node] = []
    executor = make_executor(options.executor)
    status = 0
    try:
        for factory in factories:
            nodes.append(factory())
            executor.add_node(nodes[-1])
        # spin_once in a Python loop, not spin(): the events executor's spin() stays in C++ and
        # would never return to look at the stop request.
        while not stop.requested and executor.context.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (GazeError, InvalidParameterValueException, InvalidParameterTypeException) as error:
        print(f"error: {error}", file=sys.stderr)
        status = 2
    finally:
        for node in nodes:
            stop_node(node)
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return status
