"""The keyword arguments of rclpy's `Node` that every node of the suite passes through, typed."""

from __future__ import annotations

from typing import TypedDict

from rclpy.context import Context
from rclpy.parameter import Parameter

from gaze_msgs_py.contract import DEFAULT_NAMESPACE


class NodeOptions(TypedDict, total=False):
    """`Node.__init__`'s keyword arguments (rclpy 7.1), for `**kwargs: Unpack[NodeOptions]`."""

    context: Context | None
    cli_args: list[str] | None
    namespace: str | None
    use_global_arguments: bool
    enable_rosout: bool
    start_parameter_services: bool
    parameter_overrides: list[Parameter] | None
    allow_undeclared_parameters: bool
    automatically_declare_parameters_from_overrides: bool
    enable_logger_service: bool


def in_head_namespace(options: NodeOptions) -> NodeOptions:
    """`options` with the head's default namespace where the caller gave none.

    Every node of the suite and of its tools is in the head's namespace (its topics are relative);
    a `__ns:=` remap on the command line still moves it, as it moves any ROS node.
    """
    placed = options.copy()
    placed["namespace"] = options.get("namespace") or DEFAULT_NAMESPACE
    return placed
