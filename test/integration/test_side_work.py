"""Diagnostics spread over the loop's ticks (real time) are those made at once (lockstep), in order.

A node hands DiagnosticsOut its statuses, some as functions of copies; spread, a message goes out
after one step per status and one more, the same as at once; a message published while another is
in pieces sends that one first; one published from outside the loop goes out at once. A SideWork
runs its jobs on its own thread only in background, and at once after close().
"""

from __future__ import annotations

import threading
from functools import partial

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rclpy.context import Context
from rclpy.node import Node

from gaze_msgs_py import contract
from gaze_msgs_py.runtime import make_executor
from gaze_msgs_py.side_work import DiagnosticsOut, SideWork, Status

from rostest_helpers import spin_until

Received = tuple[int, list[tuple[str, str, list[tuple[str, str]]]]]


def _counted(name: str, count: int) -> Status:
    return name, DiagnosticStatus.OK, f"count {count}", {"count": count, "half": f"{count / 2:.1f}"}


def publish_all(context: Context, spread: bool) -> tuple[list[Received], list[int]]:
    """Four messages through DiagnosticsOut, stepped as a loop would; what a listener received, and when."""
    node = Node("side_work_test", context=context)
    listener = Node("side_work_listener", context=context)
    seen: list[Received] = []
    listener.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, lambda m: seen.append((
        contract.stamp_to_ns(m.header.stamp),
        [(s.name, s.message, [(kv.key, kv.value) for kv in s.values]) for s in m.status])), contract.DIAGNOSTICS_QOS)
    sent: list[int] = []  # the messages sent after each step
    publisher = node.create_publisher(DiagnosticArray, contract.DIAGNOSTICS, contract.DIAGNOSTICS_QOS)
    original = publisher.publish
    publisher.publish = lambda msg: (sent.append(len(sent)), original(msg))[1]  # type: ignore[method-assign]
    out = DiagnosticsOut(publisher, spread=spread)
    executor = make_executor("events", context)
    executor.add_node(node)
    executor.add_node(listener)
    sent_by_step: list[int] = []
    try:
        spin_until(executor, lambda: node.count_subscribers(contract.DIAGNOSTICS) >= 1, what="the listener")
        out.publish(1_000_000, [_counted("plain", 1), partial(_counted, "composed later", 1)], spread=True)
        for _ in range(4):  # two statuses and the publish: out after the third step
            out.step()
            sent_by_step.append(len(sent))
        out.publish(2_000_000, [_counted("plain", 2)], spread=True)
        out.publish(3_000_000, [_counted("plain", 3)], spread=True)  # the one before goes out first
        sent_by_step.append(len(sent))
        out.publish(4_000_000, [_counted("outside the loop", 4)], spread=False)
        sent_by_step.append(len(sent))
        spin_until(executor, lambda: len(seen) == 4, what="4 diagnostics messages")
    finally:
        executor.shutdown()
        listener.destroy_node()
        node.destroy_node()
    return seen, sent_by_step


def test_diagnostics_spread_over_ticks_are_those_made_at_once_in_order(ros_context: Context) -> None:
    at_once, sent_at_once = publish_all(ros_context, spread=False)
    spread, sent_spread = publish_all(ros_context, spread=True)
    assert [stamp for stamp, _ in at_once] == [1_000_000, 2_000_000, 3_000_000, 4_000_000]
    assert at_once[0][1] == [("plain", "count 1", [("count", "1"), ("half", "0.5")]),
                             ("composed later", "count 1", [("count", "1"), ("half", "0.5")])]
    assert spread == at_once
    assert sent_at_once == [1, 1, 1, 1, 3, 4]
    assert sent_spread == [0, 0, 1, 1, 2, 4]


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
