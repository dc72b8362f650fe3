"""The wire contract of the gaze head: topic names, message types, QoS, joints, conversions.

Standard message types only, so a stock ROS 2 Jazzy install can publish, echo and record every
topic. Every node of the suite builds and reads its messages here; validation of what comes in
from outside (gaze targets, commands) lives here too, and its errors name the field and the
allowed range.

Stamps tie the loop together: joint_states of sample k carry t_k; every message computed from
that sample (state estimate, current command) carries the same t_k. The simulator's lockstep
mode matches commands to ticks by it. A gaze target stamped 0 acts at once; one stamped t_k acts
from sample k on (see TargetBook).
"""

from __future__ import annotations

import bisect
import math
from collections.abc import KeysView, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, TypeAlias, TypeVar

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from rclpy.exceptions import InvalidNamespaceException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.validate_namespace import validate_namespace
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, Float64MultiArray, Header, Int8MultiArray, MultiArrayDimension, MultiArrayLayout

from gaze_msgs_py.cdr import FixedArray, JointStateFields, encode_joint_state
from gaze_msgs_py.errors import InvalidMessage, InvalidName
from gaze_msgs_py.wire import MODEL_RANGES, StateLike
from gaze_msgs_py.wire import PARAMETERS as PARAMETERS  # re-exported: the wire order

if TYPE_CHECKING:
    import numpy as np

    # A number, or numpy's element-wise numbers (figures and analyses of recorded targets).
    Value = TypeVar("Value", float, np.ndarray)

# A loop message as a subscription hands it over: a JointState, or the fields of its raw bytes
# (gaze_msgs_py.cdr.decode_joint_state, what the loop's own nodes read); parse_* read both alike.
LoopMessage: TypeAlias = JointState | JointStateFields

JOINTS: tuple[str, ...] = ("pan", "tilt")

# Topic names resolve the ROS way: the head's topics are relative, so they live in the namespace
# of the node that uses them (`--ros-args -r __ns:=/left_head`, or a single-topic remap, moves
# them); every node of the suite runs in DEFAULT_NAMESPACE unless the user chose another. /clock
# and /diagnostics stay global, as ROS tools expect. Tools that need an absolute name (bags,
# recorders, CLIs) get it from `topic`.
DEFAULT_NAMESPACE = "/head"
JOINT_STATES = "joint_states"
CURRENT_COMMAND = "current_command"
GAZE_TARGET = "gaze_target"
STATE_ESTIMATE = "state_estimate"
PARAMETER_ESTIMATES = "parameter_estimates"
CONTROLLER_MODE = "controller_mode"
CLOCK = "/clock"
# The head as a vision system (issue 13; messages in gaze_msgs_py.vision_contract).
LOOK_AT = "look_at"
IMAGE_TARGET = "image_target"
GAZE_EVENTS = "gaze_events"
GAZE_SETTLED = "gaze_settled"
DIAGNOSTICS = "/diagnostics"
# A recorder's acknowledgement (std_msgs/Header: stamp = every loop sample up to it written,
# frame_id = the recorder): the lockstep simulator holds its loop back for it (gaze_sim.node).
RECORDED = "recorded"

# The loop's topics keep their last samples for late joiners (transient local): a node that
# matches after the lockstep simulator published a tick still receives it, so start-up order
# never stalls or changes a run. Publishing on them by hand needs
# `--qos-durability transient_local`.
LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# Lockstep: the stamped loop topics' writers (joint_states, state_estimate, current_command) keep
# more, so the simulator may run RECORDER_WINDOW ticks ahead of a recorder's acknowledgement
# (gaze_sim.node) with every sample the recorder has not received still there to resend: a window
# of 8 held the one-process loop 11 % of its wall time (2,931 holds in 30,000 ticks, load 2.5), one
# of 64 none. Depth is not compared when readers match: only what the writer keeps changes.
LOCKSTEP_LOOP_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=72,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# Targets come from anyone (`ros2 topic pub` defaults included): a volatile reader matches them all.
TARGET_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
# Lockstep: the driver's clock writer keeps as much as the loop's writers, for a recorder behind by
# up to the simulator's window (a slowed recorder lost 4 of 200 clocks with a depth of 1).
LOCKSTEP_CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOCKSTEP_LOOP_QOS.depth,
                                reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Events come in bursts (a saccade of both joints); a volatile reader matches `ros2 topic echo`.
EVENTS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE)
# Each acknowledgement supersedes the earlier ones: a lost one is made up by the next.
RECORDED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Latched: the last value for every late joiner (`ros2 topic echo --qos-durability transient_local`).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)

TOPIC_TYPES = {
    JOINT_STATES: JointState,
    CURRENT_COMMAND: JointState,
    GAZE_TARGET: JointState,
    STATE_ESTIMATE: JointState,
    PARAMETER_ESTIMATES: Float64MultiArray,
    CONTROLLER_MODE: Int8MultiArray,
    CLOCK: Clock,
    DIAGNOSTICS: DiagnosticArray,
    LOOK_AT: PointStamped,
    IMAGE_TARGET: PointStamped,
    GAZE_EVENTS: DiagnosticArray,
    GAZE_SETTLED: Bool,
}

# The QoS each topic is published with.
TOPIC_QOS: dict[str, QoSProfile] = {
    JOINT_STATES: LOOP_QOS,
    CURRENT_COMMAND: LOOP_QOS,
    GAZE_TARGET: TARGET_QOS,
    STATE_ESTIMATE: LOOP_QOS,
    PARAMETER_ESTIMATES: LOOP_QOS,
    CONTROLLER_MODE: LOOP_QOS,
    CLOCK: CLOCK_QOS,
    DIAGNOSTICS: DIAGNOSTICS_QOS,
    LOOK_AT: TARGET_QOS,
    IMAGE_TARGET: TARGET_QOS,
    GAZE_EVENTS: EVENTS_QOS,
    GAZE_SETTLED: LATCHED_QOS,
}

# How far ahead of a node's clock a loop message's stamp may be (delivery jitter of /clock
# against the loop's topics); a later one is from another timeline and refused (StampGate).
MAX_STAMP_LEAD = 0.05  # [s]

# --- names ------------------------------------------------------------------------------------

def namespace_name(name: str) -> str:
    """`name` as an absolute ROS namespace (`left_head` -> `/left_head`); InvalidName if it is not one."""
    text = name if name.startswith("/") else f"/{name}"
    text = text.rstrip("/") or "/"
    try:
        validate_namespace(text)
    except InvalidNamespaceException:
        raise InvalidName(f"namespace {name!r}: allowed: names of letters, digits and _ (not leading with a "
                          "digit) separated by /, e.g. left_head") from None
    return text


def topic(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """The absolute name of the contract topic `name` in the head `namespace` ("/head/joint_states").

    A global topic (/clock, /diagnostics) stays what it is.
    """
    if name.startswith("/"):
        return name
    base = namespace_name(namespace)
    return f"{base.rstrip('/')}/{name}"


def split_topic(absolute: str) -> tuple[str, str] | None:
    """(namespace, contract name) of an absolute name of a contract topic; None for any other topic.

    `/left_head/joint_states` -> ("/left_head", "joint_states"); `/clock` -> ("/", "/clock").
    """
    if absolute in TOPIC_TYPES:
        return "/", absolute
    head, _, name = absolute.rpartition("/")
    if name not in TOPIC_TYPES or not absolute.startswith("/"):
        return None
    return head or "/", name


def contract_name(name: str) -> str | None:
    """The contract's name of a topic given by its contract name or its absolute name in any head; None if foreign."""
    found = split_topic(name) if name.startswith("/") else ("", name)
    return found[1] if found is not None and found[1] in TOPIC_TYPES else None


def topic_type(name: str) -> type:
    """The message type of a contract topic (see contract_name); KeyError for a foreign topic."""
    return TOPIC_TYPES[_known(name)]


def loop_writer_qos(lockstep: bool) -> QoSProfile:
    """The QoS of a writer of a loop topic (joint_states, state_estimate, current_command, controller_mode).

    controller_mode is not stamped, so no recorder acknowledges it, but in lockstep its samples
    are as many as the stamped ones': with LOOP_QOS's 10 a slowed recorder lost 43 of 2,000.
    """
    return LOCKSTEP_LOOP_QOS if lockstep else LOOP_QOS


def clock_writer_qos(lockstep: bool) -> QoSProfile:
    """The QoS of the driver's /clock writer (LOCKSTEP_CLOCK_QOS in lockstep)."""
    return LOCKSTEP_CLOCK_QOS if lockstep else CLOCK_QOS


def topic_qos(name: str) -> QoSProfile:
    """The QoS of a contract topic (see contract_name); KeyError for a foreign topic."""
    return TOPIC_QOS[_known(name)]


def _known(name: str) -> str:
    found = contract_name(name)
    if found is None:
        raise KeyError(f"{name} is not a topic of the contract")
    return found


def status_prefix(namespace: str, node_name: str) -> str:
    """The start of a node's diagnostic status names: `head/gaze_sim`, so two heads' are told apart."""
    return f"{namespace_name(namespace).rstrip('/')}/{node_name}".lstrip("/")


def status_name(node: Node, item: str) -> str:
    """The name of one of `node`'s diagnostic statuses: `head/gaze_sim: pan`."""
    return f"{status_prefix(node.get_namespace(), node.get_name())}: {item}"


MODE_STATE_SPACE = 0  # pursuit
MODE_SLIDING = 1  # saccade


# --- time -------------------------------------------------------------------------------------

def stamp_from_ns(nanoseconds: int) -> Time:
    """A ROS time stamp from nanoseconds."""
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def stamp_to_ns(stamp: Time) -> int:
    """Nanoseconds from a ROS time stamp."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def periodic_sample(index: int, period: float, sample_ns: int) -> bool:
    """Whether sample `index` is one of those every `period` [s] (at least every sample), counted from sample 0.

    So periodic diagnostics go out at the same samples on every run.
    """
    return index % samples_per(period, sample_ns) == 0


def samples_per(period: float, sample_ns: int) -> int:
    """Every how many samples the periodic samples of `period` [s] come (periodic_sample: index % it == 0).

    A loop node reads it once per parameter change, not per sample.
    """
    return max(1, round(period * 1e9 / sample_ns))


def sample_index(stamp_ns: int, sample_ns: int) -> int:
    """The index k of the sample stamped t_k = k T, T = `sample_ns`: the nearest sample.

    A stamp a little off the grid (e.g. one that went through float seconds) still names its
    sample; a half-way stamp counts for the later one. Integer arithmetic, exact for any stamp.
    The one rule of every node, the simulator and the tools.
    """
    return (stamp_ns + sample_ns // 2) // sample_ns


def clock_message(nanoseconds: int) -> Clock:
    """The /clock message for sim time `nanoseconds`."""
    return Clock(clock=stamp_from_ns(nanoseconds))


# --- validation helpers ----------------------------------------------------------------------

def _check_names(names: Sequence[str], allowed: Sequence[str], topic: str) -> None:
    key = (tuple(names), tuple(allowed))
    if key in _GOOD_NAMES:
        return  # the loop's messages name the same joints every sample
    unknown = [name for name in names if name not in allowed]
    if unknown:
        raise InvalidMessage(f"{topic}: name has unknown joint(s) {unknown}; allowed: {list(allowed)}")
    if len(set(names)) != len(names):
        raise InvalidMessage(f"{topic}: name lists a joint twice: {list(names)}")
    if len(_GOOD_NAMES) < 64:  # a flood of odd name lists is not kept
        _GOOD_NAMES.add(key)


_GOOD_NAMES: set[tuple[tuple[str, ...], tuple[str, ...]]] = set()  # (names, allowed) that passed _check_names


def _check_array(
    values: Sequence[float], field: str, count: int, topic: str, *, optional: bool, finite: bool = True
) -> tuple[float, ...]:
    # The codec's tuples hold floats already (struct "d"); a message's arrays and lists are converted.
    values = values if type(values) is tuple else tuple(map(float, values))
    if optional and not values:
        return (0.0,) * count
    if len(values) != count:
        expected = f"{count} (one per name)" + (" or 0" if optional else "")
        raise InvalidMessage(f"{topic}: {field} has {len(values)} entries, expected {expected}")
    # A sum of finite values is finite (or overflows: then each is looked at), one of NaN or inf is not.
    for name_index, value in enumerate(values if finite and not math.isfinite(sum(values)) else ()):
        if not math.isfinite(value):
            raise InvalidMessage(f"{topic}: {field}[{name_index}] is {value}; allowed: a finite number")
    return values


def _check_joint_fields(
    msg: LoopMessage, topic: str, fields: Sequence[str], *, finite: bool = True
) -> list[tuple[float, ...]]:
    """A loop message's names checked against JOINTS, then each of its `fields`, in that order.

    All fields are required, one entry per name. The field's name is both the attribute read and the
    one the error names, so the two cannot disagree.
    """
    _check_names(msg.name, JOINTS, topic)
    count = len(msg.name)
    arrays = [getattr(msg, field) for field in fields]
    # The loop's messages, as the codec reads them: float tuples of the right length, all finite
    # (one sum). Anything else is judged field by field, in order, by _check_array.
    if all(type(a) is tuple and len(a) == count for a in arrays) and (
            not finite or math.isfinite(sum(map(sum, arrays)))):
        return arrays
    return [_check_array(a, field, count, topic, optional=False, finite=finite) for a, field in zip(arrays, fields)]


# --- which loop message to take: resynchronisation ------------------------------------------

@dataclass(frozen=True)
class Admission:
    """What a StampGate made of one message: the joints to take (empty: refused, and why)."""

    joints: frozenset[str]
    refused: str = ""  # "", "empty", "repeated", "late", "future"


class StampGate:
    """Which loop messages a node takes: each joint's next sample once, none from the future.

    A joint's message is taken when its sample index k is later than the last one taken for that
    joint (samples may be lost in real time, so any later one will do); a second message of the
    same sample carrying other joints is taken for those. Refused, and counted by reason: an
    empty joint list, a repeat, a late (out of order) sample, and a sample more than `max_lead`
    ahead of the node's clock (another head on the domain, a replayed bag, a clock jump). Without
    a clock (None: none received yet), a jump of more than `max_lead` past the newest sample taken
    is refused until a second message within `max_lead` after it confirms the new timeline. A
    last sample that the clock later shows to be from the future is forgotten, so one bad message
    can never make the node refuse the genuine ones after it (the loop resynchronises).
    """

    def __init__(self, max_lead: int) -> None:
        if max_lead < 1:
            raise ValueError(f"max_lead must be >= 1 samples, got {max_lead}")
        self.max_lead = max_lead
        self.refused: dict[str, int] = {"empty": 0, "repeated": 0, "late": 0, "future": 0}
        self._last: dict[str, int] = {}
        self._newest: int | None = None  # max(self._last.values()), kept as they change
        self._unconfirmed_jump: int | None = None

    @property
    def newest(self) -> int | None:
        """The newest sample index taken, for any joint."""
        return self._newest

    def admit(self, index: int, joints: Sequence[str], clock_index: int | None) -> Admission:
        """Judge the message of sample `index` carrying `joints`; the taken ones are the joints' last.

        `clock_index` is the node's clock as a sample index (None: no clock yet).
        """
        verdict = self._judge(index, joints, clock_index)
        if verdict.refused:
            self.refused[verdict.refused] += 1
        else:
            for joint in verdict.joints:
                self._last[joint] = index
            if self._newest is None or index > self._newest:
                self._newest = index
        return verdict

    def _judge(self, index: int, joints: Sequence[str], clock_index: int | None) -> Admission:
        if not joints:
            return Admission(frozenset(), "empty")
        if clock_index is not None:
            limit = clock_index + self.max_lead
            if index > limit:
                return Admission(frozenset(), "future")
            if self._newest is not None and self._newest > limit:  # rarely: copied only then
                self._last = {j: k for j, k in self._last.items() if k <= limit}
                self._newest = max(self._last.values(), default=None)
        last = self._last
        if self._newest is None or index > self._newest:
            # Later than every joint's last: the loop's every sample, whose verdict is one of a few.
            if clock_index is not None:  # no jump to confirm either (the clock bounds it)
                self._unconfirmed_jump = None
                return _taken(tuple(joints))
            fresh = frozenset(joints)
        else:
            fresh = frozenset(j for j in joints if index > last.get(j, index - 1))
        if not fresh:
            newest = max(self._last[j] for j in joints)
            return Admission(frozenset(), "repeated" if index == newest else "late")
        latest = None if clock_index is not None else self.newest
        if latest is not None and index > latest + self.max_lead:
            confirmed = self._unconfirmed_jump is not None and 0 < index - self._unconfirmed_jump <= self.max_lead
            if not confirmed:
                self._unconfirmed_jump = index
                return Admission(frozenset(), "future")
        self._unconfirmed_jump = None
        return Admission(fresh)


def _taken(joints: tuple[str, ...]) -> Admission:
    """The verdict that takes `joints` (immutable: the same object for every sample of them)."""
    verdict = _TAKEN.get(joints)
    if verdict is None:
        verdict = Admission(frozenset(joints))
        if len(_TAKEN) < 64:  # the loop's few joint lists; a flood of odd ones is not kept
            _TAKEN[joints] = verdict
    return verdict


_TAKEN: dict[tuple[str, ...], Admission] = {}


# --- joint states (driver -> estimators) -------------------------------------------------------

class JointSample(NamedTuple):
    """One joint of one sample: the measured position and the current applied up to it.

    A tuple, as JointEstimate: a frozen dataclass took 0.1-0.2 us more to build, six of them a tick.
    """

    position: float  # [rad]
    applied_current: float  # [A], over the interval ending at this sample


def joint_states_message(stamp_ns: int, samples: Mapping[str, JointSample]) -> JointState:
    """The joint_states message of one sample, positions in `position`, applied currents in `effort`."""
    return _joint_state(stamp_ns, *_joint_states_fields(samples))


def joint_states_cdr(stamp_ns: int, samples: Mapping[str, JointSample]) -> bytes:
    """joint_states_message serialized, for the loop's publishers (gaze_msgs_py.cdr: a fifth of rclpy's cost)."""
    names, arrays = _joint_states_fields(samples)
    return encode_joint_state(stamp_ns, names, **arrays)


def _joint_states_fields(samples: Mapping[str, JointSample]) -> tuple[list[str], dict[str, list[float]]]:
    names = list(samples)
    return names, {"position": [samples[n].position for n in names],
                   "effort": [samples[n].applied_current for n in names]}


def _joint_state(stamp_ns: int, names: list[str], arrays: Mapping[str, Sequence[float]]) -> JointState:
    """A JointState of these fields (the others empty)."""
    return _stamped(JointState(name=names, **arrays), stamp_ns)


# Beyond these no head reads: a value past them is a fault of the reading, like NaN.
_IMPOSSIBLE_POSITION = 100.0  # [rad]
_IMPOSSIBLE_CURRENT = 1e4  # [A]


def parse_joint_states(msg: LoopMessage) -> dict[str, JointSample]:
    """The sample's joints; values may be NaN/inf (an encoder fault): the estimators bridge them.

    An impossible value (1e300) is such a fault too, and becomes NaN.
    """
    positions, efforts = _check_joint_fields(msg, JOINT_STATES, ("position", "effort"), finite=False)
    return {n: JointSample(p if abs(p) <= _IMPOSSIBLE_POSITION else math.nan,
                           e if abs(e) <= _IMPOSSIBLE_CURRENT else math.nan)
            for n, p, e in zip(msg.name, positions, efforts)}


# --- current command (controller -> driver) -----------------------------------------------------

def current_command_message(stamp_ns: int, currents: Mapping[str, float]) -> JointState:
    """The current command of one sample, currents [A] by joint in `effort`."""
    return _joint_state(stamp_ns, *_current_command_fields(currents))


def current_command_cdr(stamp_ns: int, currents: Mapping[str, float]) -> bytes:
    """current_command_message serialized, for the loop's publishers."""
    names, arrays = _current_command_fields(currents)
    return encode_joint_state(stamp_ns, names, **arrays)


def _current_command_fields(currents: Mapping[str, float]) -> tuple[list[str], dict[str, list[float]]]:
    names = list(currents)
    return names, {"effort": [float(currents[n]) for n in names]}


def parse_current_command(msg: LoopMessage) -> dict[str, float]:
    """Currents [A] by joint, or InvalidMessage naming the field that breaks the contract."""
    (efforts,) = _check_joint_fields(msg, CURRENT_COMMAND, ("effort",))
    return dict(zip(msg.name, efforts))


# --- gaze target (user -> controller) ---------------------------------------------------------

@dataclass(frozen=True)
class GazeTarget:
    """A joint's gaze target: a position and the rate at which it moves on (a ramp)."""

    position: float  # [rad]
    rate: float = 0.0  # [rad/s]


def ramp_position(position: Value, rate: Value, elapsed_ns: Value) -> Value:
    """Where a target [rad] with a rate [rad/s] stands `elapsed_ns` after the sample it took effect at.

    The ramp of TargetBook, before any joint limit; element-wise on arrays.
    """
    return position + rate * elapsed_ns * 1e-9


def gaze_target_message(targets: Mapping[str, GazeTarget], stamp_ns: int = 0) -> JointState:
    """The gaze_target message; a stamp of 0 means at once, a later stamp from that sample on."""
    names = list(targets)
    return _stamped(JointState(
        name=names,
        position=[targets[n].position for n in names],
        velocity=[targets[n].rate for n in names],
    ), stamp_ns)


def parse_gaze_target(
    msg: LoopMessage, limits: Mapping[str, tuple[float, float]], *, clamp: bool = False,
    max_rates: Mapping[str, float] | None = None,
) -> tuple[dict[str, GazeTarget], list[str]]:
    """Targets by joint (any subset, any order), and warnings about clamped positions and rates.

    A position beyond the joint's limits, or a rate faster than its `max_rates` entry, is
    refused, or with `clamp` moved onto the limit (and reported in the warnings); a position
    beyond a full turn is no target at all (garbage, 1e300) and always refused. Everything else
    that breaks the contract raises InvalidMessage.
    """
    _check_names(msg.name, list(limits), GAZE_TARGET)
    count = len(msg.name)
    if count == 0:
        raise InvalidMessage(f"{GAZE_TARGET}: name is empty; allowed joints: {list(limits)}")
    positions = _check_array(msg.position, "position", count, GAZE_TARGET, optional=False)
    rates = _check_array(msg.velocity, "velocity", count, GAZE_TARGET, optional=True)
    targets: dict[str, GazeTarget] = {}
    warnings: list[str] = []
    for index, (name, position, rate) in enumerate(zip(msg.name, positions, rates)):
        lower, upper = limits[name]
        if not lower <= position <= upper:
            allowed = f"[{lower:.4f}, {upper:.4f}] rad for joint {name}"
            if not clamp or abs(position) > 2.0 * math.pi:
                raise InvalidMessage(f"{GAZE_TARGET}: position[{index}] = {position:.4f} rad is outside {allowed}")
            clamped = min(max(position, lower), upper)
            warnings.append(f"{GAZE_TARGET}: position[{index}] = {position:.4f} rad is outside {allowed}; "
                            f"clamped to {clamped:.4f}")
            position = clamped
        max_rate = math.inf if max_rates is None else max_rates[name]
        if abs(rate) > max_rate:
            allowed = f"[{-max_rate:.4f}, {max_rate:.4f}] rad/s for joint {name}"
            if not clamp:
                raise InvalidMessage(f"{GAZE_TARGET}: velocity[{index}] = {rate:.4g} rad/s is outside {allowed}")
            warnings.append(f"{GAZE_TARGET}: velocity[{index}] = {rate:.4g} rad/s is outside {allowed}; "
                            f"clamped to {math.copysign(max_rate, rate):.4f}")
            rate = math.copysign(max_rate, rate)
        targets[name] = GazeTarget(position, rate)
    return targets, warnings


# Targets stamped ahead wait in the book until their sample. Scripts hand them over 50 ms ahead
# (at most 50 at 1 kHz); a flood stamped far ahead must not grow it without bound (10 kHz for 5 s
# left 50,000 waiting, each insert sorting them all).
MAX_PENDING_TARGETS = 1000


class TargetBook:
    """The gaze target of each joint: the last valid one; a refused message changes nothing.

    A target's header stamp says from when on it holds: 0 (what `ros2 topic pub` sends) means at
    once; a later stamp waits for the first sample at or after it, so a scripted experiment can
    hand its targets over ahead of time and still have them act at the same sample on every run.
    A target with a rate is a ramp: from its stamp (exactly, between samples too), its position
    moves on at that rate (a tracker publishing at frame rate is followed between frames) until
    it meets a joint limit.
    """

    def __init__(self, limits: Mapping[str, tuple[float, float]], initial: Mapping[str, GazeTarget],
                 *, clamp: bool = False, max_rates: Mapping[str, float] | None = None) -> None:
        self._limits = dict(limits)
        self._max_rates = None if max_rates is None else dict(max_rates)
        self._clamp = clamp
        self._pending: list[tuple[int, dict[str, GazeTarget]]] = []
        self._held: dict[str, tuple[GazeTarget, int | None]] = {j: (t, None) for j, t in initial.items()}

    @property
    def held(self) -> KeysView[str]:
        """The joints the book has a target for (given or held)."""
        return self._held.keys()

    def hold(self, joint: str, target: GazeTarget) -> None:
        """Hold `target` for a joint that has none yet (one first seen after the others)."""
        self._held.setdefault(joint, (target, None))

    def update(self, msg: LoopMessage) -> list[str]:
        """Take the message's targets (InvalidMessage if it is refused); return its warnings."""
        targets, warnings = parse_gaze_target(msg, self._limits, clamp=self._clamp, max_rates=self._max_rates)
        stamp_ns = msg.stamp_ns if isinstance(msg, JointStateFields) else stamp_to_ns(msg.header.stamp)
        if len(self._pending) >= MAX_PENDING_TARGETS:
            raise InvalidMessage(f"header.stamp: {stamp_ns * 1e-9:.3f} s, but {len(self._pending)} targets already "
                                 f"wait for their stamps (at most {MAX_PENDING_TARGETS}, the latest for "
                                 f"{self._pending[-1][0] * 1e-9:.3f} s)")
        bisect.insort(self._pending, (stamp_ns, targets), key=lambda entry: entry[0])
        return warnings

    def at(self, stamp_ns: int) -> dict[str, GazeTarget]:
        """The targets that hold at the sample stamped `stamp_ns`."""
        while self._pending and self._pending[0][0] <= stamp_ns:
            start, targets = self._pending.pop(0)
            self._held.update({j: (t, start or stamp_ns) for j, t in targets.items()})
        # A target at rest holds as it is (most samples): no call for it.
        return {joint: target if target.rate == 0.0 or since is None else self._ramp(joint, target, since, stamp_ns)
                for joint, (target, since) in self._held.items()}

    def age_ns(self, joint: str, stamp_ns: int) -> int:
        """How long before the sample stamped `stamp_ns` the joint's held target holds from [ns].

        Its stamp, exactly, not the sample it took effect at: a frame's position and rate are of
        its stamp, and the ramp moves it on from there (0 for a target not yet taken).
        """
        since = self._held[joint][1] if joint in self._held else None
        return 0 if since is None else stamp_ns - since

    def _ramp(self, joint: str, target: GazeTarget, since: int, stamp_ns: int) -> GazeTarget:
        lower, upper = self._limits[joint]
        position = ramp_position(target.position, target.rate, stamp_ns - since)
        if not lower <= position <= upper:
            return GazeTarget(min(max(position, lower), upper), 0.0)
        return GazeTarget(position, target.rate)


# --- state estimate (state estimator -> controller) ---------------------------------------------

class JointEstimate(NamedTuple):
    """One joint of the state estimate: position, velocity and disturbance torque (a tuple: JointSample)."""

    position: float  # [rad]
    velocity: float  # [rad/s]
    disturbance_torque: float  # tau_d [N m]


def state_estimate_message(stamp_ns: int, estimates: Mapping[str, StateLike]) -> JointState:
    """The state_estimate message: position, velocity and disturbance torque (in `effort`) by joint."""
    return _joint_state(stamp_ns, *_state_estimate_fields(estimates))


def state_estimate_cdr(stamp_ns: int, estimates: Mapping[str, StateLike]) -> bytes:
    """state_estimate_message serialized, for the loop's publishers."""
    names, arrays = _state_estimate_fields(estimates)
    return encode_joint_state(stamp_ns, names, **arrays)


def _state_estimate_fields(estimates: Mapping[str, StateLike]) -> tuple[list[str], dict[str, list[float]]]:
    names = list(estimates)
    return names, {"position": [estimates[n].position for n in names],
                   "velocity": [estimates[n].velocity for n in names],
                   "effort": [estimates[n].disturbance_torque for n in names]}


def parse_state_estimate(msg: LoopMessage) -> dict[str, JointEstimate]:
    """The state estimate by joint, or InvalidMessage naming the field that breaks the contract."""
    positions, velocities, torques = _check_joint_fields(msg, STATE_ESTIMATE, ("position", "velocity", "effort"))
    return {n: JointEstimate(p, v, t) for n, p, v, t in zip(msg.name, positions, velocities, torques)}


# --- parameter estimates (parameter estimator -> state estimator, controller) -------------------

# PARAMETERS (from gaze_msgs_py.wire, ROS-free so the cores share it): the order of each joint's five values.


# The layout of a parameter_estimates message: (label, size, stride) of each dim.
_ESTIMATES_DIMS = (("joint", len(JOINTS), len(JOINTS) * len(PARAMETERS)),
                   ("parameter", len(PARAMETERS), len(PARAMETERS)))
# Its serialized form (gaze_msgs_py.cdr): the loop's nodes publish and take the bytes, not a message object.
_ESTIMATES_CDR = FixedArray(_ESTIMATES_DIMS, len(JOINTS) * len(PARAMETERS))


def _estimates_data(estimates: Mapping[str, Sequence[float]]) -> list[float]:
    """The values of a parameter_estimates message, JOINTS then PARAMETERS order; InvalidMessage if incomplete."""
    missing = [joint for joint in JOINTS if joint not in estimates]
    if missing:
        raise InvalidMessage(f"{PARAMETER_ESTIMATES}: estimates missing for joint(s) {missing}")
    data = [float(v) for joint in JOINTS for v in estimates[joint]]
    width = len(PARAMETERS)
    if len(data) != width * len(JOINTS):
        raise InvalidMessage(f"{PARAMETER_ESTIMATES}: each joint has {width} parameters {list(PARAMETERS)}")
    return data


def parameter_estimates_message(estimates: Mapping[str, Sequence[float]]) -> Float64MultiArray:
    """All joints of the contract, in JOINTS order, each with PARAMETERS in order."""
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label=label, size=size, stride=stride)
                                   for label, size, stride in _ESTIMATES_DIMS])
    return Float64MultiArray(layout=layout, data=_estimates_data(estimates))


def parameter_estimates_cdr(estimates: Mapping[str, Sequence[float]]) -> bytes:
    """parameter_estimates_message serialized (zero padding), for the loop's publisher: no conversion in rclpy."""
    return _ESTIMATES_CDR.encode(_estimates_data(estimates))


def parse_parameter_estimates_cdr(data: bytes) -> dict[str, tuple[float, ...]]:
    """parse_parameter_estimates of a serialized message (as a raw subscription takes it); InvalidMessage likewise.

    The loop's own layout is read in one unpack; any other (or another encapsulation) goes through rclpy.
    """
    values = _ESTIMATES_CDR.decode(data)
    if values is not None:
        return _estimates_by_joint(values)
    try:
        msg = deserialize_message(data, Float64MultiArray)
    except Exception as error:  # rclpy raises RMWError, and others on garbage; all mean the same here
        raise InvalidMessage(f"{PARAMETER_ESTIMATES}: not a serialized Float64MultiArray: {error}") from None
    return parse_parameter_estimates(msg)


def parse_parameter_estimates(msg: Float64MultiArray) -> dict[str, tuple[float, ...]]:
    """Parameters by joint (PARAMETERS order), or InvalidMessage naming the layout or field that is wrong."""
    width = len(PARAMETERS)
    dims = [(d.label, d.size) for d in msg.layout.dim]
    if dims != [("joint", len(JOINTS)), ("parameter", width)]:
        raise InvalidMessage(
            f"{PARAMETER_ESTIMATES}: layout.dim is {dims}, expected [('joint', {len(JOINTS)}), ('parameter', {width})]"
        )
    return _estimates_by_joint(msg.data)


def _estimates_by_joint(values: Sequence[float]) -> dict[str, tuple[float, ...]]:
    """A parameter_estimates message's data by joint, each value finite and in its MODEL_RANGES; else InvalidMessage."""
    width = len(PARAMETERS)
    data = _check_array(values, "data", width * len(JOINTS), PARAMETER_ESTIMATES, optional=False)
    # Finite is not enough: a model of 1e300 inertia, taken as usable, drove the head at full current.
    for index, value in enumerate(data):
        joint, name = JOINTS[index // width], PARAMETERS[index % width]
        if not MODEL_RANGES[name].contains(value):
            raise InvalidMessage(f"{PARAMETER_ESTIMATES}: data[{index}] ({joint} {name}) is {value!r}; "
                                 f"allowed: {MODEL_RANGES[name]}")
    return {joint: tuple(data[i * width:(i + 1) * width]) for i, joint in enumerate(JOINTS)}


# --- controller mode ---------------------------------------------------------------------------

def controller_mode_message(modes: Mapping[str, int]) -> Int8MultiArray:
    """Per joint in JOINTS order: MODE_STATE_SPACE (0) or MODE_SLIDING (1)."""
    layout = MultiArrayLayout(dim=[MultiArrayDimension(label="joint", size=len(JOINTS), stride=len(JOINTS))])
    return Int8MultiArray(layout=layout, data=[int(modes[joint]) for joint in JOINTS])


# --- diagnostics -------------------------------------------------------------------------------

def diagnostic_status(
    name: str, level: bytes, message: str, values: Mapping[str, object], hardware_id: str = "gaze_head"
) -> DiagnosticStatus:
    """One diagnostic status; each value goes out as its `str`."""
    return DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
    )


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """A diagnostic status's values by key (as diagnostic_status wrote them)."""
    return {kv.key: kv.value for kv in status.values}


def diagnostic_array(stamp_ns: int, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """The diagnostics message of the sample stamped `stamp_ns`."""
    return _stamped(DiagnosticArray(status=list(statuses)), stamp_ns)


StampedMessage = TypeVar("StampedMessage", JointState, DiagnosticArray)


def _stamped(msg: StampedMessage, stamp_ns: int) -> StampedMessage:
    """`msg` with its header stamped in place.

    The loop builds several messages a sample, and a header or stamp passed to a generated
    constructor costs a default one built and dropped first.
    """
    stamp = msg.header.stamp
    stamp.sec, stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    return msg


def stamp_header(stamp_ns: int, frame_id: str = "") -> Header:
    """A header stamped `stamp_ns`, in frame `frame_id`."""
    return Header(stamp=stamp_from_ns(stamp_ns), frame_id=frame_id)
