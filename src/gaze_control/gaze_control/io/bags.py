"""Rosbag2 bags of the gaze head (rosbags): record live topics, play them back, read them.

Recording keeps the bytes as they came off the wire (raw subscriptions), so a bag holds exactly
what the nodes exchanged, with the QoS its publishers offered in the metadata as rosbag2 writes
it (format version 9, Jazzy's): `ros2 bag play` on a stock install replays the loop topics
transient local. MCAP storage by default, sqlite3 on request. The recorder puts what it has on
disk every half second (a closed MCAP chunk, a committed sqlite3 transaction): a recorder killed
mid-run leaves a bag that `repair` makes whole up to there.

Reading goes through rosbags' AnyReader with the Jazzy typestore, so bags recorded by
`ros2 bag record` read the same way. `read_messages` gives rosbags' dataclasses (arrays as numpy),
`read_ros_messages` rclpy's messages (what the nodes see: `gaze_msgs_py.contract` parses them).
"""

from __future__ import annotations

import importlib
import inspect
import math
import sqlite3
import struct
import time
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import lru_cache, partial
from pathlib import Path
from types import TracebackType
from typing import Final, NamedTuple, cast

import apsw
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.event_handler import QoSSubscriptionMatchedInfo, SubscriptionEventCallbacks
from rclpy.executors import Executor
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.subscription import Subscription
from rosbags.highlevel import AnyReader, AnyReaderError
from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import ReaderError, StoragePlugin, Writer, WriterError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.rosbag2.storage_mcap import DECOMPRESSORS, McapWriter
from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from gaze_control.io.recording_window import STALL_NS, RecordingWindow
from gaze_msgs_py import contract
from gaze_msgs_py.errors import GazeError, ParameterValueError

__all__ = [
    "BagError", "BagNotFound", "UnreadableBag", "UnknownTopic", "MissingMessages", "UnexpectedType",
    "STORAGES", "DEFAULT_STORAGE", "TYPESTORE", "MATCH_TIMEOUT",
    "BagRecorder", "TickAccount", "check_every_tick", "expected_ticks", "unknown_ends", "spin_until_quiet",
    "BagPlayer", "Remap", "remapped", "BagMessage", "BagTopic", "BagSummary",
    "record_topics", "playback_topics", "summarize", "read_raw", "read_messages", "read_ros_messages",
    "RepairedBag", "repair",
]

STORAGES: dict[str, StoragePlugin] = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
DEFAULT_STORAGE = "mcap"
_BAG_VERSION: Final = 9  # Jazzy's rosbag2 format: offered_qos_profiles as a YAML list
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)

# The recorder's readers keep all: DDS drops the oldest samples of a full keep-last reader, and
# a recorder stalled by load (hundreds of ms, the lockstep loop at several kHz) overflowed 1000.
_RECORD_DEPTH = 1000  # for the bag's metadata only: history is KEEP_ALL
# The lockstep simulator runs at most 64 ticks ahead of a recorder's acknowledgement
# (gaze_sim.node.RECORDER_WINDOW); acknowledging every 16 leaves it room to go on meanwhile, at
# a quarter of the acknowledgements (each a message both processes handle).
_ACK_EVERY = 16  # [samples]
# How long [s, wall time] a lockstep recorder holds its acknowledgements for a stamped loop topic
# without a matched publisher: below the simulator's stall_resync (5 s), past which it would stop
# waiting for the recorder; above the 2.6 s a loaded isolated suite once took to match.
MATCH_TIMEOUT = 4.0
_FLUSH_PERIOD = 0.5  # [s] of wall time between putting what was written on disk
_BEAT_PERIOD = 0.01  # [s] of wall time between heartbeats (its stalls: io.recording_window)
_STALLS_KEPT = 1000  # the recorder's latest stalls: only those after a head's last sample matter
_DRIVER = "gaze_sim"  # the node whose "driver" status says whether a head runs in real time
_EXPECTED_KEY = "gaze.expected_ticks:"  # + topic: the bag's custom data "first last" of a real-time window
# + topic: "tick ms": the recorder stalled for ms right after the topic's head's last sample, tick, came
_UNKNOWN_END_KEY = "gaze.unknown_end:"


# --- errors ------------------------------------------------------------------------------------

class BagError(GazeError):
    """A bag that cannot be written, read or used; the message names the bag."""


class BagNotFound(BagError):
    """No bag at the given path."""


class UnreadableBag(BagError):
    """Not a rosbag2 bag, or a damaged one (e.g. a truncated storage file)."""


class UnknownTopic(BagError, ValueError):
    """A topic asked for that the bag (or the contract, for recording) does not have."""


class MissingMessages(BagError):
    """The bag lacks messages a command needs (e.g. joint states for the estimator)."""


class UnexpectedType(BagError):
    """A topic of the bag has another message type than the contract's."""


# --- types and QoS -----------------------------------------------------------------------------

def type_name(message_class: type) -> str:
    """`sensor_msgs/msg/JointState` for rclpy's `sensor_msgs.msg.JointState`."""
    return f"{message_class.__module__.split('.')[0]}/msg/{message_class.__name__}"


@lru_cache(maxsize=None)
def message_class(name: str) -> type:
    """The rclpy class of a type name such as `sensor_msgs/msg/JointState`."""
    package, _, kind = name.rpartition("/")
    try:
        return getattr(importlib.import_module(package.replace("/", ".")), kind)
    except (ImportError, AttributeError, ValueError):
        raise BagError(f"message type {name} is not installed in this Python environment") from None


def _qos_time(duration: Duration) -> QosTime:
    return QosTime(*divmod(duration.nanoseconds, 1_000_000_000))


def bag_qos(profile: QoSProfile) -> Qos:
    """A QoS profile as rosbag2 stores it (both sides number the policies as rmw does)."""
    return Qos(
        history=QosHistory(int(profile.history)),
        depth=profile.depth,
        reliability=QosReliability(int(profile.reliability)),
        durability=QosDurability(int(profile.durability)),
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness(int(profile.liveliness)),
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def _agreed(values: Iterable[object], allowed: Iterable[object]) -> object | None:
    distinct = set(values)
    return distinct.pop() if len(distinct) == 1 and distinct <= set(allowed) else None


def playback_qos(topic: str, offered: Sequence[Qos]) -> QoSProfile:
    """The QoS to republish a topic with: the recorded offers' reliability and durability.

    As rosbag2's player does, those carry over when every recorded publisher offered the same.
    History and depth are not told by discovery (recorded as unknown, 0), so they, and anything
    not agreed on, come from the contract for our topics (keep-last 10 for others).
    """
    fallback = contract.topic_qos(topic) if contract.contract_name(topic) else QoSProfile(depth=10)
    reliability = _agreed((q.reliability for q in offered), (QosReliability.RELIABLE, QosReliability.BEST_EFFORT))
    durability = _agreed((q.durability for q in offered), (QosDurability.TRANSIENT_LOCAL, QosDurability.VOLATILE))
    return QoSProfile(
        history=fallback.history,
        depth=fallback.depth,
        reliability=ReliabilityPolicy(reliability.value) if isinstance(reliability, QosReliability)
        else fallback.reliability,
        durability=DurabilityPolicy(durability.value) if isinstance(durability, QosDurability)
        else fallback.durability,
    )


def _recording_qos(topic: str) -> QoSProfile:
    qos = contract.topic_qos(topic)
    return QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=max(qos.depth, _RECORD_DEPTH),
                      reliability=qos.reliability, durability=qos.durability)


# --- recording ---------------------------------------------------------------------------------

def record_topics(topics: Sequence[str] | None, namespaces: Sequence[str] = (contract.DEFAULT_NAMESPACE,)) -> list[str]:
    """The absolute names of the topics to record, in order without repeats.

    By default every topic of the contract of each head in `namespaces` (the global ones once); a
    relative name is a contract topic of each of those heads, an absolute one that of its own.
    """
    names = list(contract.TOPIC_TYPES) if topics is None else list(topics)
    unknown = [name for name in names if contract.contract_name(name) is None]
    if unknown:
        raise UnknownTopic(f"topic {', '.join(unknown)} is not in the contract; recordable: "
                           f"{', '.join(contract.topic(name, namespaces[0]) for name in contract.TOPIC_TYPES)} "
                           "(or in another head's namespace)")
    return list(dict.fromkeys(contract.topic(name, namespace) for namespace in namespaces for name in names))


def _open_writer(path: Path, storage: str) -> Writer:
    if storage not in STORAGES:
        raise BagError(f"{path}: storage {storage!r} is not one of {', '.join(STORAGES)}")
    if path.exists():
        raise BagError(f"{path}: exists already; a bag is recorded into a new directory")
    writer = Writer(path, version=_BAG_VERSION, storage_plugin=STORAGES[storage])
    try:
        writer.open()
    except (WriterError, OSError) as error:
        raise BagError(f"{path}: cannot create the bag: {error}") from None
    return writer


class BagRecorder:
    """Writes every message of `topics` that arrives at `node` into a new bag at `path`.

    The caller spins the node, on any executor. Each message is written in its callback, so a
    stop at any moment loses nothing that arrived; `close()` (also on leaving a `with` block,
    idempotent) writes the index and metadata.yaml, which make the bag readable. Call it in a
    `finally`, after `spin_until_quiet` where what is still in flight should go in too. A topic
    enters the bag with its first message, with the QoS its publishers offer then (the contract's
    where discovery does not tell).

    Samples lost on the way are counted: `missing` holds, per stamped loop topic, the sample
    indices between the first and the newest received that never came (a real-time recorder
    that stalled past what DDS buffers) and, for a head whose driver says it runs in real time,
    those due before the first and after the last (io.recording_window: call `end_window` when
    the recording is to end); `gaze-bag record` reports them, and the window goes into the bag's
    custom data, which `check_every_tick` holds the bag to. In lockstep nothing is
    lost: the recorder acknowledges on contract.RECORDED what it has written, and the simulator
    holds its loop back for it; no acknowledgement goes out before it has heard a publisher of
    each stamped topic it records (`_unheard`: at most `match_timeout`, then `unmatched` names
    the topic). Each publisher's samples are followed by their publication
    sequence numbers (the message info, on any executor: `_reader`): `late` names the publishers
    of the head's inputs (gaze targets, look-at and image targets) matched after they had
    published (their earlier samples never came), `sequence_gaps` the samples lost in between.

    Timestamps are receive times on the system clock (time.time_ns() in the callback), made
    strictly increasing so that readers, which order by time, keep the order of arrival.
    """

    def __init__(self, node: Node, path: Path | str, *, topics: Sequence[str] | None = None,
                 storage: str = DEFAULT_STORAGE, sample_ns: int = 1_000_000,
                 match_timeout: float = MATCH_TIMEOUT) -> None:
        self.path = Path(path)
        self.topics = record_topics(topics)
        self.counts: dict[str, int] = dict.fromkeys(self.topics, 0)
        self._node = node
        self._writer: Writer | None = _open_writer(self.path, storage)
        self._connections: dict[str, Connection] = {}
        self._last_timestamp = 0
        self._ticks = TickAccount(sample_ns)
        self._sequences = SequenceAccount()
        self._ticked = {topic for topic in self.topics if contract.contract_name(topic) in _TICKED_TOPICS}
        # Lockstep hold-back, per head: the stamp of the latest sample written of each stamped loop topic.
        self._ticked_by_head: dict[str, list[str]] = {}
        for topic in sorted(self._ticked):
            self._ticked_by_head.setdefault(_head_of(topic), []).append(topic)
        self._written_ns: dict[str, int] = {}
        self._ack_step_ns = _ACK_EVERY * sample_ns
        self._acknowledged_ns = dict.fromkeys(self._ticked_by_head, -_ACK_EVERY * sample_ns)
        # Acknowledgements wait for a publisher of each stamped topic (`_unheard`), at most match_timeout.
        self._match_timeout = match_timeout
        self._publishers: dict[str, int] = dict.fromkeys(self._ticked, 0)  # matched, by the matched events
        self._held_since: dict[str, float] = {}  # per head: when its acknowledgement first waited for a publisher
        self.unmatched: dict[str, float] = {}  # the topics given up on: how long [s] they were waited for
        # Before the subscriptions: each head's simulator must know of this recorder once it sees it listen.
        self._acks: dict[str, Publisher] = {
            head: node.create_publisher(Header, contract.topic(contract.RECORDED, head), contract.RECORDED_QOS)
            for head in self._ticked_by_head}
        self._flush_timer = node.create_timer(_FLUSH_PERIOD, self._flush, clock=Clock(clock_type=ClockType.STEADY_TIME))
        # Real time: each head's schedule, for the samples lost at either end (io.recording_window).
        self._windows = {head: RecordingWindow(sample_ns) for head in self._ticked_by_head}
        self._window_of = {topic: self._windows[_head_of(topic)] for topic in self._ticked}
        # The driver's own samples date its schedule (looked up once: _write runs for every message).
        self._schedule_topics = {t for t in self._ticked if contract.contract_name(t) == contract.JOINT_STATES}
        self._real_time: set[str] = set()  # the heads whose driver said it runs in real time
        self._driver_statuses = {f"{contract.status_prefix(head, _DRIVER)}: driver": head for head in self._windows}
        self._subscriptions: dict[str, Subscription] = {
            topic: node.create_subscription(contract.topic_type(topic), topic, self._reader(topic),
                                            _recording_qos(topic), raw=True,
                                            event_callbacks=SubscriptionEventCallbacks(
                                                matched=partial(self._on_matched, topic)))
            for topic in self.topics
        }
        self._status_sub = node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS, self._on_status,
                                                    contract.DIAGNOSTICS_QOS) if self._ticked else None
        # The heartbeat: a stall after a reader matched and before its first sample may have lost samples,
        # and so may one right after a head's last sample (io.recording_window).
        self._awaiting_first = set(self._ticked)
        self._matched: set[str] = set()
        self._last_beat_ns = time.monotonic_ns()
        self._stalls: deque[tuple[int, int]] = deque(maxlen=_STALLS_KEPT)
        self._beat_timer = node.create_timer(_BEAT_PERIOD, self._beat,
                                             clock=Clock(clock_type=ClockType.STEADY_TIME)) if self._ticked else None

    @property
    def received(self) -> int:
        """How many messages have been written so far, all topics together."""
        return sum(self.counts.values())

    def _write(self, topic: str, data: bytes) -> None:
        if self._writer is None:
            return  # closed while the executor still held this message
        timestamp = max(time.time_ns(), self._last_timestamp + 1)
        self._last_timestamp = timestamp
        connection = self._connections.get(topic) or self._add_connection(topic)
        self._writer.write(connection, timestamp, data)
        self.counts[topic] += 1
        if topic in self._ticked and (stamp := header_stamp_ns(data)) is not None:
            self._ticks.add_stamp(topic, round(stamp / self._ticks.sample_ns))
            arrival = time.monotonic_ns()
            if topic in self._awaiting_first:
                self._note_stall(arrival, [topic])
                self._awaiting_first.discard(topic)
            self._window_of[topic].arrived(stamp, arrival, topic in self._schedule_topics)
            self._acknowledge(topic, stamp)

    def _beat(self) -> None:
        """The recorder's heartbeat: its stalls; while a stamped topic awaits its first sample, the readers matched."""
        now = time.monotonic_ns()
        if now - self._last_beat_ns > STALL_NS:
            self._stalls.append((self._last_beat_ns, now))
        if self._awaiting_first:
            self._note_stall(now, list(self._awaiting_first))
            self._matched.update(t for t in self._awaiting_first if self._subscriptions[t].get_publisher_count())
        self._last_beat_ns = now
        for head in list(self._held_since):  # no sample comes while the loop waits for this recorder
            self._try_acknowledge(head)

    def _note_stall(self, now: int, topics: Sequence[str]) -> None:
        """A heartbeat missed since the last: for `topics` matched before it, their window starts at the last beat."""
        if now - self._last_beat_ns > STALL_NS:
            for topic in topics:
                if topic in self._matched:
                    self._window_of[topic].stall_from_ns.setdefault(topic, self._last_beat_ns)

    def _on_status(self, msg: DiagnosticArray) -> None:
        """A driver's status: whether its head runs in real time; the ticks its schedule gave up (the window's D)."""
        for status in msg.status:
            head = self._driver_statuses.get(status.name)
            if head is not None:
                values = contract.status_values(status)
                (self._real_time.add if values.get("mode") == "real time" else self._real_time.discard)(head)
                if values.get("dropped_ticks", "").isdigit():
                    self._windows[head].dropped = int(values["dropped_ticks"])

    def end_window(self) -> None:
        """The recording ends now: samples due later are not expected of it (a real-time head's window)."""
        stopped = time.monotonic_ns()
        for window in self._windows.values():
            window.stopped_ns = stopped

    def _expect_windows(self) -> dict[str, tuple[int, int]]:
        """Each real-time head's stamped topics' windows, now expected of the tick account."""
        windows = {}
        for topic, window in self._window_of.items():
            first = self._ticks.first(topic)
            expected = window.window(topic, first) if _head_of(topic) in self._real_time and first is not None \
                else None
            if expected is not None:
                windows[topic] = expected
                self._ticks.expect(topic, *expected)
        return windows

    def _reader(self, topic: str) -> Callable[..., None]:
        """The callback of `topic`'s reader: each sample with its message info, as either executor hands it over.

        rclpy gives message info to a callback of two parameters (Subscription.callback binds its
        signature): the single-threaded executor calls it with (message, info), rclpy 7.1.6's
        events executor with one (message, info) tuple. Taking both, the recorder has the
        publication sequence numbers on the default executor too, with its one reader per topic.
        """
        def take(*arguments: object) -> None:
            data, info = arguments if len(arguments) == 2 else cast(tuple[bytes, dict], arguments[0])
            self._write(topic, cast(bytes, data))
            sequence = cast(dict, info).get("publication_sequence_number")
            if sequence:  # 0 or None where the middleware does not number its samples
                self._sequences.add(topic, sequence, self._subscriptions[topic].get_publisher_count)

        setattr(take, "__signature__", _WITH_INFO)  # what rclpy reads to hand over message info
        return take

    def _on_matched(self, topic: str, info: QoSSubscriptionMatchedInfo) -> None:
        self._publishers[topic] = info.current_count
        if info.current_count:
            self.unmatched.pop(topic, None)  # heard after all: waited for again should it go
        if topic in self._ticked:
            self._try_acknowledge(_head_of(topic))

    def _acknowledge(self, topic: str, stamp: int) -> None:
        """A sample of `topic` stamped `stamp` is written: acknowledge the head's samples (every _ACK_EVERY)."""
        self._written_ns[topic] = stamp  # the latest, not the largest: a stamp from elsewhere holds until the next
        self._try_acknowledge(_head_of(topic))

    def _try_acknowledge(self, head: str) -> None:
        """Tell the head's lockstep simulator how far its stamped topics are written, if _ACK_EVERY samples on.

        An acknowledgement covers every stamped topic of the head recorded: not while one has no
        matched publisher, or has one that has not brought its first sample yet (it may come from
        the publisher's history). The simulator runs at most a few ticks ahead of the
        acknowledgement, within the loop writers' history: a publisher matched later (another
        process's, discovered after the driver's) still brings every sample from its first
        (`_unheard`, at most match_timeout).
        """
        ticked = self._ticked_by_head[head]
        written_ns = [self._written_ns[t] for t in ticked if t in self._written_ns]
        if not written_ns:
            return
        written = min(written_ns)
        if written < self._acknowledged_ns[head] + self._ack_step_ns or self._unheard(head, ticked):
            return
        self._held_since.pop(head, None)
        self._acknowledged_ns[head] = written
        self._acks[head].publish(Header(stamp=contract.stamp_from_ns(written),
                                        frame_id=self._node.get_fully_qualified_name()))

    def _unheard(self, head: str, ticked: Sequence[str]) -> bool:
        """Whether the head's acknowledgement waits for a topic's publisher or its first sample (match_timeout at most).

        Past match_timeout the topics still waited for are given up on (`unmatched`, an ERROR in
        the log): a loop run without one of them (a test's stand-in controller, no state
        estimator) must not be held until the simulator stops waiting for this recorder. A head
        that runs in real time is not held back by acknowledgements at all: nothing is waited for.
        """
        waiting = [t for t in ticked if t not in self.unmatched
                   and (not self._publishers[t] or t not in self._written_ns)]
        if not waiting or head in self._real_time:
            return False
        now = time.monotonic()
        since = self._held_since.setdefault(head, now)
        if now - since < self._match_timeout:
            return True
        for topic in waiting:
            self.unmatched[topic] = now - since
        self._node.get_logger().error(
            f"no publisher of {', '.join(waiting)} matched (or brought its first sample) within {now - since:.1f} s "
            f"of the recorder's first wish to acknowledge {head}'s samples: acknowledging without them; "
            "what they publish before the recorder hears them may be missing from the bag")
        return False

    def _flush(self) -> None:
        """Put what was written on disk: a killed recorder's bag then reaches up to here (see `repair`)."""
        storage = self._writer.storage if self._writer is not None else None
        if isinstance(storage, McapWriter):
            if storage.chunk.bio.tell():
                storage.close_chunk()
            storage.bio.flush()
        elif isinstance(storage, Sqlite3Writer):
            storage.conn.commit()

    @property
    def missing(self) -> dict[str, int]:
        """Per stamped loop topic: samples that never came (in real time those due at either end too)."""
        self._expect_windows()
        return self._ticks.missing()

    @property
    def unknown_ends(self) -> dict[str, tuple[int, int]]:
        """Per stamped topic of a real-time head whose end is unknown (io.recording_window): last tick, stall [ms]."""
        ends = {}
        for topic, window in self._window_of.items():
            stall = window.unknown_end(self._stalls) if _head_of(topic) in self._real_time else None
            if stall is not None:
                ends[topic] = (window.newest, (stall[1] - stall[0]) // 1_000_000)
        return ends

    @property
    def edges(self) -> dict[str, tuple[int, int]]:
        """Per stamped loop topic: of `missing`, those before the first received and after the last."""
        self._expect_windows()
        return {topic: self._ticks.edges(topic) for topic in self._ticked}

    @property
    def late(self) -> list[tuple[str, int]]:
        """(topic, samples never received) per publisher of an input topic first heard after it had published.

        The inputs only (_INPUT_TOPICS): each of their samples is a command the head acted on. The
        head's streams are recorded from when the recorder joined them (a recording started while
        the head runs gets none of their earlier samples), and what goes missing after that is
        counted: by the ticks of the stamped loop topics, by `sequence_gaps` for every topic.
        """
        return [(topic, count) for topic, count in self._sequences.late()
                if contract.contract_name(topic) in _INPUT_TOPICS]

    @property
    def sequence_gaps(self) -> dict[str, int]:
        """Per topic, the samples of its publishers lost between those received."""
        return self._sequences.gaps()

    def _add_connection(self, topic: str) -> Connection:
        assert self._writer is not None
        offered = [info.qos_profile for info in self._node.get_publishers_info_by_topic(topic)]
        connection = self._writer.add_connection(
            topic, type_name(contract.topic_type(topic)), typestore=TYPESTORE,
            offered_qos_profiles=[bag_qos(profile) for profile in offered or [contract.topic_qos(topic)]])
        self._connections[topic] = connection
        return connection

    def close(self) -> None:
        """Stop recording and write the index and metadata.yaml; idempotent."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        self._destroy_entities()
        for topic, (first, last) in self._expect_windows().items():
            writer.set_custom_data(f"{_EXPECTED_KEY}{topic}", f"{first} {last}")
        for topic, (tick, stall_ms) in self.unknown_ends.items():
            writer.set_custom_data(f"{_UNKNOWN_END_KEY}{topic}", f"{tick} {stall_ms}")
        writer.close()

    def _destroy_entities(self) -> None:
        """The recorder's subscriptions, timers and acknowledgement publishers off its node: nothing more arrives."""
        for subscription in [*self._subscriptions.values(), self._status_sub]:
            if subscription is not None:
                self._node.destroy_subscription(subscription)
        for timer in (self._flush_timer, self._beat_timer):
            if timer is not None:
                self._node.destroy_timer(timer)
        for ack in self._acks.values():
            self._node.destroy_publisher(ack)

    def __enter__(self) -> BagRecorder:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


def _head_of(topic: str) -> str:
    """The namespace of a head's absolute topic name."""
    found = contract.split_topic(topic)
    assert found is not None, topic  # record_topics kept contract topics only
    return found[0]


# The loop's topics with one message per sample, stamped t_k.
_TICKED_TOPICS = (contract.JOINT_STATES, contract.STATE_ESTIMATE, contract.CURRENT_COMMAND)
# The head's inputs from outside the loop: a sample lost before the recorder matched its publisher is a lost command.
_INPUT_TOPICS = (contract.GAZE_TARGET, contract.LOOK_AT, contract.IMAGE_TARGET)
# A reader callback's signature with message info (BagRecorder._reader).
_WITH_INFO = inspect.Signature([inspect.Parameter(name, inspect.Parameter.POSITIONAL_ONLY)
                                for name in ("data", "info")])


def header_stamp_ns(data: bytes) -> int | None:
    """The header stamp [ns] of a serialized stamped message (a JointState: the stamp leads it); None if not CDR.

    Read straight from the CDR bytes: the recorder need not deserialize the message.
    """
    if len(data) < 12 or data[1] not in (0, 1):
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return int(sec * 1_000_000_000 + nanosec)


class SequenceAccount:
    """Per topic, each publisher's run of publication sequence numbers (DDS numbers a writer's samples from 1).

    Message info does not say which publisher a sample is from: a sample continues the run whose
    last number precedes it directly; otherwise it starts a run of a new publisher while the
    topic has more publishers than runs, and else continues, with a gap, the nearest run below it.
    """

    def __init__(self) -> None:
        self._runs: dict[str, list[list[int]]] = {}  # per topic: [first, last, lost] per publisher

    def add(self, topic: str, sequence: int, publishers: Callable[[], int]) -> None:
        """Count sample number `sequence` of `topic`; `publishers()` tells how many publish it now."""
        runs = self._runs.setdefault(topic, [])
        for run in runs:
            if run[1] + 1 == sequence:
                run[1] = sequence
                return
        below = [run for run in runs if run[1] < sequence]
        if below and len(runs) >= publishers():
            run = max(below, key=lambda r: r[1])
            run[2] += sequence - run[1] - 1
            run[1] = sequence
        else:
            runs.append([sequence, sequence, 0])

    def late(self) -> list[tuple[str, int]]:
        """(topic, samples it had published before) per publisher whose first sample received was not its first."""
        return [(topic, run[0] - 1) for topic, runs in self._runs.items() for run in runs if run[0] > 1]

    def gaps(self) -> dict[str, int]:
        """Per topic, the samples lost between the first and the last received of each publisher."""
        return {topic: sum(run[2] for run in runs) for topic, runs in self._runs.items()}


class TickAccount:
    """Which samples k a stream of stamped loop messages covered (by stamp, repeats counted once).

    A topic may also be expected to cover [first, last] (`expect`: a real-time recording's window):
    samples missing before the first received and after the last then count too, and only those
    in the window count (what came after a recorder's stop is extra).
    """

    def __init__(self, sample_ns: int) -> None:
        self.sample_ns = sample_ns
        self._seen: dict[str, set[int]] = {}
        self._expected: dict[str, tuple[int, int]] = {}

    def expect(self, topic: str, first: int, last: int) -> None:
        """`topic` must cover samples `first` to `last`."""
        self._expected[topic] = (first, last)

    def add(self, topic: str, data: bytes) -> None:
        """Count the serialized message `data` of `topic` by its header stamp (not CDR: no tick)."""
        stamp = header_stamp_ns(data)
        if stamp is not None:
            self.add_stamp(topic, round(stamp / self.sample_ns))

    def add_stamp(self, topic: str, index: int) -> None:
        """Count sample `index` of `topic` as received."""
        self._seen.setdefault(topic, set()).add(index)

    def first(self, topic: str) -> int | None:
        """The first sample of `topic` received, if any."""
        seen = self._seen.get(topic)
        return min(seen) if seen else None

    def ticks(self, topic: str) -> int:
        """How many distinct samples of `topic` came."""
        return len(self._seen.get(topic, ()))

    def missing(self) -> dict[str, int]:
        """Per topic, the samples that never came: between its first and newest, or in [first, last] where expected."""
        return {topic: sum(b - a + 1 for a, b in self.gaps(topic)) for topic in {*self._seen, *self._expected}}

    def edges(self, topic: str) -> tuple[int, int]:
        """Of the missing samples of `topic`, those before its first received and after its last (where expected)."""
        expected, seen = self._expected.get(topic), self._within(topic)
        if expected is None:
            return 0, 0
        if not seen:
            return expected[1] - expected[0] + 1, 0
        return seen[0] - expected[0], expected[1] - seen[-1]

    def gaps(self, topic: str) -> list[tuple[int, int]]:
        """The runs [first, last] of missing samples of `topic`; where expected, within [first, last] and its ends."""
        expected, seen = self._expected.get(topic), self._within(topic)
        if expected is not None and not seen:
            return [expected]
        runs = [(a + 1, b - 1) for a, b in zip(seen, seen[1:]) if b - a > 1]
        if expected is not None:
            runs = ([(expected[0], seen[0] - 1)] if expected[0] < seen[0] else []) + runs \
                + ([(seen[-1] + 1, expected[1])] if expected[1] > seen[-1] else [])
        return runs

    def _within(self, topic: str) -> list[int]:
        """The samples of `topic` received, in order; where expected, those in [first, last] only."""
        expected = self._expected.get(topic)
        seen = self._seen.get(topic, set())
        return sorted(seen if expected is None else (k for k in seen if expected[0] <= k <= expected[1]))


def check_every_tick(bag: Path | str, sample_time: float,
                     topics: Sequence[str] = (contract.topic(contract.JOINT_STATES),)) -> int:
    """The number of ticks of the bag; MissingMessages naming the gaps if a tick lacks its sample.

    A report from a bag with holes would score the holes (slow or unsettled saccades): it must
    not be made from one at all. A real-time recording's bag says which ticks were due while it
    recorded (its custom data, BagRecorder): those missing before its first or after its last
    sample are holes too.
    """
    account = TickAccount(round(sample_time * 1e9))
    for topic, _, message in read_ros_messages(bag, list(topics)):
        stamped = cast(JointState, message)  # every topic it is asked for is stamped (JointState-like)
        account.add_stamp(topic, contract.sample_index(contract.stamp_to_ns(stamped.header.stamp), account.sample_ns))
    for topic, (first, last) in expected_ticks(bag).items():
        if topic in topics:
            account.expect(topic, first, last)  # a real-time recording's ends: what it lost there too
    for topic, (tick, stall_ms) in unknown_ends(bag).items():
        if topic in topics:
            raise MissingMessages(f"{bag}: {topic} may lack samples after its last, tick {tick}: the recorder stalled "
                                  f"for {stall_ms} ms right after it and no more came (the driver ended meanwhile)")
    for topic in topics:
        gaps = account.gaps(topic)
        if gaps:
            lost = sum(b - a + 1 for a, b in gaps)
            shown = ", ".join(f"{a}..{b}" for a, b in gaps[:5]) + (" ..." if len(gaps) > 5 else "")
            raise MissingMessages(f"{bag}: {topic} lacks {lost} sample(s) in {len(gaps)} gap(s): ticks {shown}")
    return account.ticks(topics[0])


def expected_ticks(bag: Path | str) -> dict[str, tuple[int, int]]:
    """Per topic, the first and last sample a real-time recording was due to get (its window; BagRecorder)."""
    return _custom_pairs(bag, _EXPECTED_KEY)


def unknown_ends(bag: Path | str) -> dict[str, tuple[int, int]]:
    """Per topic of a real-time recording whose end is not known: its last tick and the stall after it [ms]."""
    return _custom_pairs(bag, _UNKNOWN_END_KEY)


def _custom_pairs(bag: Path | str, prefix: str) -> dict[str, tuple[int, int]]:
    """The bag's custom data under `prefix` + topic, each two integers, by topic."""
    metadata = Path(bag) / "metadata.yaml"
    try:
        custom = (yaml.safe_load(metadata.read_text()) or {}).get("rosbag2_bagfile_information", {}).get("custom_data")
    except (OSError, yaml.YAMLError, AttributeError) as error:
        raise UnreadableBag(f"{bag}: {metadata.name} unreadable: {error}") from None
    pairs = {}
    for key, value in (custom or {}).items():
        if key.startswith(prefix):
            first, second = value.split()
            pairs[key[len(prefix):]] = (int(first), int(second))
    return pairs


def spin_until_quiet(executor: Executor, recorder: BagRecorder, *, quiet: float = 0.2, limit: float = 5.0) -> None:
    """Spin until no message came for `quiet` s (at most `limit` s).

    On a stop, what DDS has already delivered to the recorder's readers is written too, not dropped with them.
    """
    deadline = time.monotonic() + limit
    last_count, last_change = recorder.received, time.monotonic()
    while time.monotonic() - last_change < quiet and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=quiet / 4)
        if recorder.received != last_count:
            last_count, last_change = recorder.received, time.monotonic()


# --- reading -----------------------------------------------------------------------------------

class BagMessage(NamedTuple):
    """One message read from a bag: topic, receive time [ns] and the message (raw bytes or decoded)."""

    topic: str
    timestamp_ns: int
    message: object


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag: name, type, message count and the QoS its publishers offered."""

    name: str
    type: str
    count: int
    offered_qos: tuple[Qos, ...]


@dataclass(frozen=True)
class BagSummary:
    """What a bag holds: storage, time span and topics."""

    path: Path
    storage: str
    start_ns: int  # of the first message (0 without messages)
    duration_ns: int  # from the first message to the last
    topics: tuple[BagTopic, ...]

    @property
    def message_count(self) -> int:
        """How many messages the bag holds, all topics together."""
        return sum(topic.count for topic in self.topics)

    def topic(self, name: str) -> BagTopic | None:
        """The topic called `name`, or None when the bag has none."""
        return next((topic for topic in self.topics if topic.name == name), None)


# What rosbags lets out on a damaged bag: its own errors for what it checks, and for what it does
# not, those of its sqlite3 layer (apsw) or of unpacking records and strings.
_READ_ERRORS = (AnyReaderError, ReaderError, apsw.Error, struct.error, OverflowError, OSError, ValueError, KeyError,
                IndexError)


@contextmanager
def _open(bag: Path | str) -> Iterator[AnyReader]:
    """An open AnyReader; every failure to read, now or while iterating, as UnreadableBag."""
    path = Path(bag)
    if not path.exists():
        raise BagNotFound(f"{path}: no such bag (a rosbag2 directory, or its .mcap/.db3 file)")
    try:
        reader = AnyReader([path], default_typestore=TYPESTORE)
        reader.open()
    except _READ_ERRORS as error:
        raise UnreadableBag(f"{path}: not a readable rosbag2 bag ({_contents(path)}): {error}") from None
    try:
        yield reader
    except BagError:
        raise
    except _READ_ERRORS as error:
        raise UnreadableBag(f"{path}: damaged bag: {error}") from None
    finally:
        reader.close()


def _contents(path: Path) -> str:
    """What a bad bag holds, for its error message (a killed recorder leaves no metadata.yaml)."""
    if path.is_file():
        return f"a {path.stat().st_size} byte file"
    files = ", ".join(f"{file.name} {file.stat().st_size} bytes" for file in sorted(path.iterdir()) if file.is_file())
    return f"files: {files}" if files else "an empty directory"


def _storage(path: Path) -> str:
    suffixes = {file.suffix for file in ([path] if path.is_file() else path.iterdir())}
    return next((name for name, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")) if suffix in suffixes), "unknown")


def summarize(bag: Path | str) -> BagSummary:
    """Topics, types, counts, recorded QoS, time span and storage of a bag."""
    path = Path(bag)
    with _open(path) as reader:
        topics = tuple(
            BagTopic(name, info.msgtype or "(several types)", info.msgcount,
                     tuple(qos for c in info.connections if isinstance(c.ext, ConnectionExtRosbag2)
                           for qos in c.ext.offered_qos_profiles))
            for name, info in reader.topics.items())
        count = reader.message_count
        start = reader.start_time if count else 0
        duration = max(0, reader.end_time - 1 - reader.start_time) if count else 0  # end_time is past the last
    return BagSummary(path, _storage(path), start, duration, topics)


def _connections(reader: AnyReader, path: Path, topics: Sequence[str] | None) -> list[Connection]:
    if topics is None:
        return list(reader.connections)
    unknown = [topic for topic in topics if topic not in reader.topics]
    if unknown:
        present = ", ".join(sorted(reader.topics)) or "no topics at all"
        raise UnknownTopic(f"{path}: has no topic {', '.join(unknown)}; it has {present}")
    return [connection for connection in reader.connections if connection.topic in topics]


Decode = Callable[[AnyReader, Connection, bytes], object]


def _read(bag: Path | str, topics: Sequence[str] | None, decode: Decode) -> Iterator[BagMessage]:
    path = Path(bag)
    with _open(path) as reader:
        connections = _connections(reader, path, topics)
        if connections:  # AnyReader reads every topic for an empty selection
            for connection, timestamp, data in reader.messages(connections=connections):
                yield BagMessage(connection.topic, timestamp, decode(reader, connection, data))


def read_raw(bag: Path | str, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
    """(topic, timestamp [ns], serialized bytes) in time order; all topics by default."""
    return _read(bag, topics, lambda reader, connection, data: bytes(data))


def read_messages(bag: Path | str, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
    """(topic, timestamp [ns], message) in time order, messages as rosbags' dataclasses."""
    return _read(bag, topics, lambda reader, connection, data: reader.deserialize(data, connection.msgtype))


def read_ros_messages(bag: Path | str, topics: Sequence[str] | None = None) -> Iterator[BagMessage]:
    """(topic, timestamp [ns], message) in time order, messages as rclpy's (contract.parse_* reads them)."""
    def decode(reader: AnyReader, connection: Connection, data: bytes) -> object:
        return deserialize_message(bytes(data), message_class(connection.msgtype))

    return _read(bag, topics, decode)


# --- repairing ---------------------------------------------------------------------------------

@dataclass(frozen=True)
class _Salvaged:
    """What a damaged bag's storage file still holds: topics with type and QoS, and messages in file order."""

    topics: dict[int, tuple[str, str, list[Qos]]]  # by connection id: name, type, offered QoS
    messages: list[tuple[int, int, bytes]]  # connection id, receive time [ns], serialized message
    end: str  # where reading stopped, for the report


@dataclass(frozen=True)
class RepairedBag:
    """A bag made whole again: where, where the damaged one went, and how far its file could be read."""

    path: Path
    damaged: Path
    counts: dict[str, int]
    end: str


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _mcap_string(data: bytes, offset: int) -> tuple[str, int]:
    (size,) = struct.unpack_from("<I", data, offset)
    return data[offset + 4:offset + 4 + size].decode(), offset + 4 + size


def _mcap_records(data: bytes, offset: int, end: int) -> Iterator[tuple[int, bytes]]:
    """(opcode, content) of the whole records in data[offset:end]; stops before an incomplete one."""
    while offset + 9 <= end:
        opcode, size = struct.unpack_from("<BQ", data, offset)
        if offset + 9 + size > end:
            return
        yield opcode, data[offset + 9:offset + 9 + size]
        offset += 9 + size


def _chunk_records(content: bytes) -> bytes:
    """The records of an MCAP chunk, decompressed and checked (ValueError if damaged)."""
    _, _, size, crc = struct.unpack_from("<QQQI", content, 0)
    compression, offset = _mcap_string(content, 28)
    (length,) = struct.unpack_from("<Q", content, offset)
    records = DECOMPRESSORS[compression](content[offset + 8:offset + 8 + length], size)
    if len(records) != size or (crc and zlib.crc32(records) != crc):
        raise ValueError("chunk does not check out")
    return records


@dataclass
class _McapContents:
    """What an MCAP file's records declare and hold, as they are read: schemas, channels, messages."""

    schemas: dict[int, str] = field(default_factory=dict)
    topics: dict[int, tuple[str, str, list[Qos]]] = field(default_factory=dict)
    messages: list[tuple[int, int, bytes]] = field(default_factory=list)

    def take(self, opcode: int, content: bytes) -> None:
        """One record outside the chunks' framing; the records the salvage does not need are passed over."""
        if opcode == 0x03:  # schema: id, name, encoding, data
            (key,) = struct.unpack_from("<H", content, 0)
            self.schemas[key] = _mcap_string(content, 2)[0]
        elif opcode == 0x04:  # channel: id, schema id, topic, encoding, metadata
            key, schema = struct.unpack_from("<HH", content, 0)
            topic, offset = _mcap_string(content, 4)
            _, offset = _mcap_string(content, offset)
            (size,) = struct.unpack_from("<I", content, offset)
            metadata = content[offset + 4:offset + 4 + size]
            self.topics[key] = (topic, self.schemas.get(schema, ""), _metadata_qos(metadata))
        elif opcode == 0x05:  # message: channel id, sequence, log time, publish time, data
            channel, _, log_time = struct.unpack_from("<HIQ", content, 0)
            self.messages.append((channel, log_time, content[22:]))


def _salvage_mcap(file: Path) -> _Salvaged:
    """Read an MCAP file record by record, chunks unpacked, up to its last whole record."""
    data = file.read_bytes()
    if not data.startswith(_MCAP_MAGIC):
        raise UnreadableBag(f"{file}: not an MCAP file (no magic)")
    contents = _McapContents()
    chunks = 0
    for opcode, content in _mcap_records(data, len(_MCAP_MAGIC), len(data)):
        if opcode == 0x06:
            try:
                records = _chunk_records(content)
            except (ValueError, KeyError, struct.error):
                break  # a damaged chunk: what follows it cannot be trusted either
            chunks += 1
            for inner, record in _mcap_records(records, 0, len(records)):
                contents.take(inner, record)
        elif opcode == 0x02:  # the footer: the file was whole after all
            break
        else:
            contents.take(opcode, content)
    return _Salvaged(contents.topics, contents.messages, f"{chunks} whole chunk(s) of {file.name}")


def _metadata_qos(metadata: bytes) -> list[Qos]:
    """The offered QoS profiles of a channel's metadata map (rosbag2 keeps them there)."""
    offset = 0
    while offset < len(metadata):
        key, offset = _mcap_string(metadata, offset)
        value, offset = _mcap_string(metadata, offset)
        if key == "offered_qos_profiles":
            return parse_qos(value)
    return []


def _salvage_sqlite(file: Path) -> _Salvaged:
    """What the committed transactions of a sqlite3 bag hold (sqlite rolls back a killed writer's last)."""
    try:
        database = sqlite3.connect(file)
        try:
            topics = {key: (name, kind, parse_qos(qos or ""))
                      for key, name, kind, qos in database.execute(
                          "SELECT id, name, type, offered_qos_profiles FROM topics")}
            messages = [(key, stamp, bytes(data)) for key, stamp, data in database.execute(
                "SELECT topic_id, timestamp, data FROM messages ORDER BY id")]
        finally:
            database.close()
    except (sqlite3.Error, ReaderError) as error:
        raise UnreadableBag(f"{file}: not a readable sqlite3 bag: {error}") from None
    return _Salvaged(topics, messages, f"the committed transactions of {file.name}")


def repair(bag: Path | str) -> RepairedBag:
    """Make a bag whose recorder was killed (no metadata.yaml, no MCAP summary) readable again.

    Its storage file is read record by record up to its last whole MCAP chunk (or its last
    committed sqlite3 transaction), and those messages are written into a new, complete bag at
    `bag`; the damaged one is kept next to it as `<bag>.damaged`. A readable bag is refused.
    """
    path = Path(bag)
    file = _damaged_storage(path)
    salvaged = _salvage_mcap(file) if file.suffix == ".mcap" else _salvage_sqlite(file)
    damaged = path.with_name(path.name + ".damaged")
    if damaged.exists():
        raise BagError(f"{damaged}: exists already (from an earlier repair); move it away first")
    staging = path.with_name(f".{path.name}.repairing")  # the new bag inside, so that its file has the bag's name
    staging.mkdir()
    counts = _write_salvaged(staging / path.name, "mcap" if file.suffix == ".mcap" else "sqlite3", salvaged, path)
    path.rename(damaged)
    (staging / path.name).rename(path)
    staging.rmdir()
    return RepairedBag(path, damaged, counts, salvaged.end)


def _damaged_storage(path: Path) -> Path:
    """The storage file of the bag directory `path`, if the bag needs a repair (else a BagError saying why not)."""
    if not path.is_dir():
        raise BagNotFound(f"{path}: no such bag directory")
    if (path / "metadata.yaml").exists():
        try:
            summarize(path)
        except BagError:
            pass
        else:
            raise BagError(f"{path}: is readable as it is; nothing to repair")
    files = sorted(path.glob("*.mcap")) or sorted(path.glob("*.db3"))
    if not files:
        raise UnreadableBag(f"{path}: no .mcap or .db3 storage file to repair ({_contents(path)})")
    return files[0]


def _write_salvaged(target: Path, storage: str, salvaged: _Salvaged, source: Path) -> dict[str, int]:
    """A new bag at `target` of the salvaged messages of the bag `source`; how many of each topic it got."""
    writer = _open_writer(target, storage)
    counts: dict[str, int] = {}
    try:
        connections = {}
        for key, (topic, kind, qos) in salvaged.topics.items():
            try:
                connections[key] = writer.add_connection(topic, kind, typestore=TYPESTORE, offered_qos_profiles=qos)
            except (WriterError, KeyError, ValueError) as error:
                raise UnreadableBag(f"{source}: topic {topic} of type {kind!r} cannot be written again: "
                                    f"{error}") from None
        for key, stamp, data in salvaged.messages:
            if key in connections:
                writer.write(connections[key], stamp, data)
                counts[connections[key].topic] = counts.get(connections[key].topic, 0) + 1
    finally:
        writer.close()
    return counts


# --- playing -----------------------------------------------------------------------------------

StopCheck = Callable[[], bool]


def _wait_until(deadline: float, should_stop: StopCheck) -> bool:
    """Wait for the monotonic time `deadline`; False if a stop came first."""
    while not should_stop():
        remaining = deadline - time.monotonic()
        if remaining <= 0.0:
            return True
        time.sleep(min(remaining, 0.05))
    return False


def playback_topics(summary: BagSummary, topics: Sequence[str] | None) -> list[BagTopic]:
    """The bag's topics to play: those asked for, or all but /clock (which would fight the simulator's clock)."""
    if topics is None:
        return [topic for topic in summary.topics if topic.name != contract.CLOCK]
    unknown = [name for name in topics if summary.topic(name) is None]
    if unknown:
        present = ", ".join(topic.name for topic in summary.topics) or "no topics at all"
        raise UnknownTopic(f"{summary.path}: has no topic {', '.join(unknown)}; it has {present}")
    return [topic for topic in summary.topics if topic.name in topics]


Remap = tuple[str, str]  # (from, to): a topic, or a namespace and everything in it


def remapped(name: str, remaps: Sequence[Remap]) -> str:
    """`name` after the first of `remaps` that matches it: (/left_head, /head) moves /left_head/joint_states."""
    for source, target in remaps:
        if name == source or name.startswith(source.rstrip("/") + "/"):
            return target.rstrip("/") + name[len(source.rstrip("/")):] if name != source else target
    return name


class BagPlayer:
    """Republishes a bag's messages (their recorded bytes) on `node`, timed as recorded / `rate`.

    Topics as `playback_topics` chooses them, each under its recorded name after `remaps` (a bag of
    /left_head played to /head). Publishing needs no spinning: the caller runs `play_once` in its
    own thread.
    """

    def __init__(self, node: Node, bag: Path | str, *, topics: Sequence[str] | None = None,
                 rate: float = 1.0, remaps: Sequence[Remap] = ()) -> None:
        if not (math.isfinite(rate) and rate > 0.0):
            raise ParameterValueError(f"rate = {rate!r} is out of range: allowed > 0")
        self.summary = summarize(bag)
        self.rate = rate
        self.publishers: dict[str, Publisher] = {
            topic.name: node.create_publisher(message_class(topic.type), remapped(topic.name, remaps),
                                              playback_qos(topic.name, topic.offered_qos))
            for topic in playback_topics(self.summary, topics)
        }

    def wait_for_subscribers(self, timeout: float, should_stop: StopCheck) -> list[str]:
        """Wait until every topic has a matched subscriber (at most `timeout` s); the topics without."""
        deadline = time.monotonic() + timeout
        while self._without_subscribers() and time.monotonic() < deadline:
            if not _wait_until(min(deadline, time.monotonic() + 0.02), should_stop):
                break
        return self._without_subscribers()

    def _without_subscribers(self) -> list[str]:
        return [publisher.topic_name for publisher in self.publishers.values()
                if publisher.get_subscription_count() == 0]

    def play_once(self, should_stop: StopCheck) -> int:
        """One pass through the bag; the number of messages published (fewer after a stop)."""
        published = 0
        start_wall: float | None = None
        first = 0
        for message in read_raw(self.summary.path, list(self.publishers)):
            if start_wall is None:
                start_wall, first = time.monotonic(), message.timestamp_ns
            if not _wait_until(start_wall + (message.timestamp_ns - first) * 1e-9 / self.rate, should_stop):
                break
            self.publishers[message.topic].publish(message.message)
            published += 1
        return published

    def wait_for_acks(self, timeout: float) -> bool:
        """Wait until the reliable subscribers acknowledged everything (before the process ends)."""
        deadline = time.monotonic() + timeout

        def left() -> Duration:
            return Duration(nanoseconds=max(0, round((deadline - time.monotonic()) * 1e9)))

        return all(publisher.wait_for_all_acked(left()) for publisher in self.publishers.values())
