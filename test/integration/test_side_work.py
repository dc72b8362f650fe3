"""Diagnostics made beside the loop (real time) are those made in it (lockstep), in order.

A node hands DiagnosticsOut its statuses, some as functions of copies; on a thread of their own
the messages come out the same and in the same order as at once, later changes of the caller's
state do not reach them, and after close() every message goes out at once.
"""

from __future__ import annotations

import sys
import threading
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node

from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor
from gaze_msgs_py.side_work import DiagnosticsOut, SideWork, Status

from rostest_helpers import spin_until

MESSAGES = 8  # and one after close(): within the depth of DIAGNOSTICS_QOS (10), none dropped unread


def _counted(name: str, count: int) -> Status:
    return name, DiagnosticStatus.OK, f"count {count}", {"count": count, "half": f"{count / 2:.1f}"}


def publish_all(context: Context, background: bool) -> list[tuple[int, list[tuple[str, str, list[tuple[str, str]]]]]]:
    """MESSAGES diagnostics through DiagnosticsOut; what a listener received (stamp, statuses)."""
    node = Node("side_work_test", context=context)
    listener = Node("side_work_listener", context=context)
    seen: list[tuple[int, list[tuple[str, str, list[tuple[str, str]]]]]] = []
    listener.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: seen.append((
        contract.stamp_to_ns(m.header.stamp),
        [(s.name, s.message, [(kv.key, kv.value) for kv in s.values]) for s in m.status])), contract.DIAGNOSTICS_QOS)
    publisher = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
    out = DiagnosticsOut(node, publisher, background=background)
    executor = make_executor("events", context)
    executor.add_node(node)
    executor.add_node(listener)
    try:
        spin_until(executor, lambda: node.count_subscribers(contract.DIAGNOSTICS) >= 1, what="the listener")
        state = {"count": 0}
        for k in range(MESSAGES):
            state["count"] = k
            out.publish(k * 1_000_000, [_counted("plain", k), partial(_counted, "composed later", state["count"])])
        state["count"] = -1  # the caller goes on: what was handed over stays
        out.close()
        out.publish(MESSAGES * 1_000_000, [_counted("after close", MESSAGES)])
        spin_until(executor, lambda: len(seen) == MESSAGES + 1, what=f"{MESSAGES + 1} diagnostics messages")
    finally:
        executor.shutdown()
        listener.destroy_node()
        node.destroy_node()
    return seen


def test_diagnostics_beside_the_loop_are_those_made_in_it_in_order(ros_context: Context) -> None:
    switching = sys.getswitchinterval()
    inline = publish_all(ros_context, background=False)
    threaded = publish_all(ros_context, background=True)
    assert sys.getswitchinterval() == switching  # as it was once the thread ended
    assert [stamp for stamp, _ in inline] == [k * 1_000_000 for k in range(MESSAGES + 1)]
    assert inline[3][1] == [("plain", "count 3", [("count", "3"), ("half", "1.5")]),
                            ("composed later", "count 3", [("count", "3"), ("half", "1.5")])]
    assert threaded == inline


def test_side_work_runs_on_its_own_thread_only_in_background(ros_context: Context) -> None:
    node = Node("side_work_threads", context=ros_context)
    try:
        threads: list[str] = []
        inline = SideWork(node, "inline", background=False)
        inline.do(lambda: threads.append(threading.current_thread().name))
        side = SideWork(node, "beside", background=True)
        side.do(lambda: threads.append(threading.current_thread().name))
        side.close()  # worked off before it returns
        side.do(lambda: threads.append(threading.current_thread().name))  # closed: at once
        assert threads == [threading.current_thread().name, "beside", threading.current_thread().name]
    finally:
        node.destroy_node()
