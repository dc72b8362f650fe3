"""`gaze-bag`: record, play and inspect rosbag2 bags of the gaze head.

    gaze-bag record --out DIR [--namespace NAME ...] [--topics T ...] [--storage mcap|sqlite3]
                    [--executor events|single] [--priority N] [--match-timeout SECONDS]
    gaze-bag play DIR [--topics T ...] [--remap FROM TO ...] [--rate R] [--loop] [--wait SECONDS]
    gaze-bag info DIR
    gaze-bag repair DIR

`record` writes the contract's topics (all by default) of the head in --namespace (/head by
default; repeat it for several heads, and a relative --topics name is taken in each) as they
arrive until Ctrl-C, SIGTERM or SIGHUP, then closes the bag: nothing received is lost. The bag
keeps the absolute names it saw. Its summary names what never came: samples of the loop's ticks
(in real time also those due before the first and after the last it got, by the driver's schedule,
from a stall before its first sample to its stop, and an end it cannot know, where it stalled
right after a driver's last sample; the bag keeps both for check_every_tick), gaps in each
publisher's samples, and publishers of the head's inputs (gaze, look-at and image targets) it
matched only after they had published (both by the samples' publication sequence numbers, on
either executor). In lockstep each head's simulator waits for it, and it acknowledges nothing
until it has heard a publisher of each stamped loop topic it records (at most
bags.MATCH_TIMEOUT s: one never heard is named), so it loses nothing; in real time `--priority`
runs it SCHED_FIFO (where permitted), so that it keeps up with a loop that runs at such a
priority itself. A recorder
killed outright (SIGKILL, power) leaves a bag without its index: `repair` makes it whole up to
the last half second or so before the kill.
`play` republishes a bag's messages with their recorded timing divided by R and the recorded QoS;
/clock only when asked for by --topics; --remap moves a topic or a whole namespace (`--remap
/left_head /head`; not FROM:=TO, which ROS takes for its own remap rule of one whole name).
A bad bag, topic or argument ends with a message naming it and exit code 2.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from datetime import datetime, timezone
from pathlib import Path
from types import FrameType

import rclpy
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

from gaze_control.io.bags import (
    DEFAULT_STORAGE,
    MATCH_TIMEOUT,
    STORAGES,
    BagPlayer,
    BagRecorder,
    BagSummary,
    Remap,
    playback_topics,
    record_topics,
    repair,
    spin_until_quiet,
    summarize,
)
from gaze_control.tools.namespaces import namespace_argument
from gaze_msgs_py import contract
from gaze_msgs_py.discovery import use_short_lease
from gaze_msgs_py.errors import GazeError, InvalidName
from gaze_msgs_py.runtime import (
    DEFAULT_EXECUTOR,
    EXECUTORS,
    fifo_priority,
    make_executor,
    request_realtime_priority,
    teardown_deadline,
)

_STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # SIGHUP: the terminal went away


class StopRequest:
    """Set by a stop signal; the loops check it (an exception raised inside rclpy would be lost)."""

    def __init__(self) -> None:
        self.requested = False

    def handle(self, signum: int, frame: FrameType | None) -> None:
        """Signal handler: note the request."""
        self.requested = True

    def __call__(self) -> bool:
        """Whether a stop was requested."""
        return self.requested


@contextmanager
def ros_node(name: str, ros_args: Sequence[str],
             namespace: str = contract.DEFAULT_NAMESPACE) -> Iterator[tuple[Node, StopRequest]]:
    """A node in the head's `namespace` in a fresh rclpy context, our own stop-signal handling, clean shutdown."""
    use_short_lease(os.environ)  # a killed recorder leaves the graph within seconds
    rclpy.init(args=list(ros_args), signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    for stop_signal in _STOP_SIGNALS:
        signal.signal(stop_signal, stop.handle)
    node = Node(name, namespace=namespace)
    try:
        yield node, stop
    finally:
        with teardown_deadline():
            node.destroy_node()
            rclpy.try_shutdown()


def record(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """`gaze-bag record`: write the topics into a new bag until stopped; the exit code."""
    topics = record_topics(options.topics, options.namespaces or [contract.DEFAULT_NAMESPACE])  # refused before start
    if options.priority:
        print(f"gaze-bag record: {request_realtime_priority(options.priority)}", flush=True)  # before rclpy's threads
    with ros_node("gaze_bag_recorder", ros_args) as (node, stop):
        executor = make_executor(options.executor)
        with BagRecorder(node, options.out, topics=topics, storage=options.storage,
                         match_timeout=options.match_timeout) as recorder:
            executor.add_node(node)
            print(f"recording {len(topics)} topics to {options.out} ({options.storage}); Ctrl-C stops",
                  flush=True)
            try:
                # spin_once in a loop: the events executor's spin() never returns to Python.
                while not stop.requested and executor.context.ok():
                    executor.spin_once(timeout_sec=0.1)
                recorder.end_window()  # what is still in flight goes in, but nothing due later is expected
                spin_until_quiet(executor, recorder)
            finally:
                executor.shutdown()
        counts = ", ".join(f"{topic} {count}" for topic, count in recorder.counts.items() if count)
        print(f"recorded {recorder.received} messages to {options.out}" + (f": {counts}" if counts else ""))
        report_losses(recorder)
    return 0


def report_losses(recorder: BagRecorder) -> None:
    """What the recorder knows it never received, on stderr: lost ticks and samples, late publishers."""
    lost = {topic: count for topic, count in recorder.missing.items() if count}
    if lost:
        print("gaze-bag record: LOST samples (ticks never received): "
              + ", ".join(f"{topic} {count}" for topic, count in lost.items()), file=sys.stderr)
    edges = {topic: ends for topic, ends in recorder.edges.items() if any(ends)}
    if edges:
        print("gaze-bag record: of those, before the first / after the last received (real time, due while it "
              "recorded): " + ", ".join(f"{topic} {before}/{after}" for topic, (before, after) in edges.items()),
              file=sys.stderr)
    for topic, (tick, stall_ms) in recorder.unknown_ends.items():
        print(f"gaze-bag record: UNKNOWN END of {topic}: it stalled for {stall_ms} ms right after its last sample "
              f"(tick {tick}) and no more came; what the driver published meanwhile, before it ended, may be lost "
              "and is not counted", file=sys.stderr)
    gaps = {topic: count for topic, count in recorder.sequence_gaps.items() if count}
    if gaps:
        print("gaze-bag record: LOST samples (gaps in their publishers' sequence numbers): "
              + ", ".join(f"{topic} {count}" for topic, count in gaps.items()), file=sys.stderr)
    for topic, waited in recorder.unmatched.items():
        print(f"gaze-bag record: NO PUBLISHER of {topic} was heard within {waited:.1f} s of the head's first samples; "
              "the lockstep loop was let go on without it, so its samples before the recorder heard it may be "
              "missing", file=sys.stderr)
    for topic, count in recorder.late:
        print(f"gaze-bag record: MATCHED LATE: a publisher of {topic} had sent {count} sample(s) before the "
              "recorder heard it; they are not in the bag", file=sys.stderr)


def repair_bag(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """`gaze-bag repair`: make a killed recorder's bag readable again; the exit code."""
    repaired = repair(options.bag)
    counts = ", ".join(f"{topic} {count}" for topic, count in repaired.counts.items())
    print(f"repaired {repaired.path} from {repaired.end}: {sum(repaired.counts.values())} messages"
          + (f" ({counts})" if counts else "") + f"; the damaged bag is kept as {repaired.damaged}")
    return 0


def play(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """`gaze-bag play`: publish the bag's messages as recorded (`--rate`, `--loop`) until stopped; the exit code."""
    playback_topics(summarize(options.bag), options.topics)  # refused before anything starts
    with ros_node("gaze_bag_player", ros_args) as (node, stop):
        remaps: list[Remap] = [(source, target) for source, target in options.remaps or ()]
        player = BagPlayer(node, options.bag, topics=options.topics, rate=options.rate, remaps=remaps)
        lonely = player.wait_for_subscribers(options.wait, stop)
        if lonely and not stop.requested:
            print(f"note: no subscriber on {', '.join(lonely)} after {options.wait:g} s; playing anyway",
                  file=sys.stderr)
        played = 0
        while not stop.requested:
            count = player.play_once(stop)
            played += count
            if not options.loop or count == 0:
                break
        if not player.wait_for_acks(timeout=5.0):
            print("note: not every subscriber acknowledged the last messages within 5 s", file=sys.stderr)
    print(f"played {played} messages of {options.bag} on {len(player.publishers)} topics")
    return 0


def _utc(nanoseconds: int) -> str:
    return datetime.fromtimestamp(nanoseconds * 1e-9, tz=timezone.utc).isoformat(timespec="milliseconds")


def format_summary(summary: BagSummary) -> str:
    """The `gaze-bag info` text: path, storage, time span and each topic with type, count and QoS."""
    lines = [
        f"bag:      {summary.path}",
        f"storage:  {summary.storage}",
        f"duration: {summary.duration_ns * 1e-9:.3f} s",
        f"start:    {_utc(summary.start_ns)} ({summary.start_ns * 1e-9:.9f} s since the epoch)",
        f"messages: {summary.message_count}",
    ]
    width = max([len(topic.name) for topic in summary.topics] + [5])
    type_width = max([len(topic.type) for topic in summary.topics] + [4])
    lines.append(f"{'topic':<{width}}  {'type':<{type_width}}  {'count':>7}  offered QoS")
    for topic in summary.topics:
        qos = "; ".join(sorted({f"{q.reliability.name}, {q.durability.name}".lower() for q in topic.offered_qos}))
        lines.append(f"{topic.name:<{width}}  {topic.type:<{type_width}}  {topic.count:>7}  {qos or '-'}")
    return "\n".join(lines)


def info(options: argparse.Namespace, ros_args: Sequence[str]) -> int:
    """`gaze-bag info`: print the bag's summary; the exit code."""
    print(format_summary(summarize(options.bag)))
    return 0


def positive_number(text: str) -> float:
    """Argument type: a finite number > 0."""
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"{text} is not a positive number")
    return value


def non_negative_number(text: str) -> float:
    """Argument type: a finite number >= 0."""
    value = float(text)
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text} is not a number >= 0")
    return value


def remap_rule(text: str) -> str:
    """Argument type: one side of `--remap FROM TO`, a topic or namespace, made absolute."""
    try:
        return contract.namespace_name(text)
    except InvalidName as error:
        raise argparse.ArgumentTypeError(f"{text!r}: {error}") from None


def build_parser() -> argparse.ArgumentParser:
    """The `gaze-bag` command line: record, play and info."""
    parser = argparse.ArgumentParser(prog="gaze-bag", description=__doc__.splitlines()[0])
    commands = parser.add_subparsers(dest="command", required=True)
    recorder = commands.add_parser("record", help="record live topics into a new bag")
    recorder.add_argument("--out", type=Path, required=True, help="the bag directory to create")
    recorder.add_argument("--topics", nargs="+", metavar="TOPIC", help="default: every topic of the contract")
    recorder.add_argument("--namespace", dest="namespaces", action="append", type=namespace_argument, metavar="NAME",
                          help=f"a head to record (repeatable; default {contract.DEFAULT_NAMESPACE})")
    recorder.add_argument("--storage", choices=sorted(STORAGES), default=DEFAULT_STORAGE)
    recorder.add_argument("--executor", choices=sorted(EXECUTORS), default=DEFAULT_EXECUTOR,
                          help=f"rclpy executor (default {DEFAULT_EXECUTOR}: 18,000 messages/s here; single: 2,700/s)")
    recorder.add_argument("--priority", type=fifo_priority, default=0, metavar="N",
                          help="run SCHED_FIFO at this priority where permitted (0, the default: normal scheduling)")
    recorder.add_argument("--match-timeout", type=non_negative_number, default=MATCH_TIMEOUT, metavar="SECONDS",
                          help="lockstep: hold the loop back this long at most for a publisher of each stamped loop "
                          f"topic recorded (default {MATCH_TIMEOUT:g}; keep it below the driver's stall_resync)")
    recorder.set_defaults(run=record)
    player = commands.add_parser("play", help="republish a bag's messages")
    player.add_argument("bag", type=Path, help="the bag directory (or its .mcap/.db3 file)")
    player.add_argument("--topics", nargs="+", metavar="TOPIC", help="default: every topic of the bag but /clock")
    player.add_argument("--remap", dest="remaps", action="append", type=remap_rule, nargs=2, metavar=("FROM", "TO"),
                        help="play a topic, or a namespace with its topics, under another name (repeatable)")
    player.add_argument("--rate", type=positive_number, default=1.0, help="speed factor on the recorded timing")
    player.add_argument("--loop", action="store_true", help="play again and again until Ctrl-C")
    player.add_argument("--wait", type=non_negative_number, default=5.0, metavar="SECONDS",
                        help="wait this long at most for a subscriber on every topic (default 5)")
    player.set_defaults(run=play)
    inspector = commands.add_parser("info", help="topics, types, counts, duration, storage")
    inspector.add_argument("bag", type=Path, help="the bag directory (or its .mcap/.db3 file)")
    inspector.set_defaults(run=info)
    repairer = commands.add_parser("repair", help="make a killed recorder's bag readable (up to its last chunk)")
    repairer.add_argument("bag", type=Path, help="the bag directory; the damaged one is kept as DIR.damaged")
    repairer.set_defaults(run=repair_bag)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Our options before --ros-args; the whole command line goes to rclpy."""
    full = list(sys.argv if argv is None else argv)
    options = build_parser().parse_args(remove_ros_args(full)[1:])
    try:
        return options.run(options, full)
    except GazeError as error:
        print(f"gaze-bag {options.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
