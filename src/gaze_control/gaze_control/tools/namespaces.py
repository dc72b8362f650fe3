"""The `--namespace` option every tool of the suite shares: which head it talks to."""

from __future__ import annotations

import argparse

from gaze_msgs_py import contract
from gaze_msgs_py.errors import InvalidName


def namespace_argument(text: str) -> str:
    """Argument type: a ROS namespace (`left_head` or `/left_head`), as an absolute one."""
    try:
        return contract.namespace_name(text)
    except InvalidName as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_namespace_option(parser: argparse.ArgumentParser, what: str = "the head to talk to") -> None:
    """`--namespace NAME` (default the contract's /head)."""
    parser.add_argument("--namespace", type=namespace_argument, default=contract.DEFAULT_NAMESPACE, metavar="NAME",
                        help=f"{what}: its ROS namespace (default {contract.DEFAULT_NAMESPACE})")
