"""sensor_msgs/JointState (and the parameter estimates' Float64MultiArray) as the bytes DDS carries (CDR, XCDR1).

For the loop's raw subscriptions and publishers.

rclpy's conversion between a message's C struct and its Python object is most of what a loop
message costs in Python (profiled, composed lockstep: 8 % of the loop process in converting
taken JointStates, 6 % in converting published ones); a subscription created with `raw=True`
hands over the serialized bytes instead, and `Publisher.publish` takes bytes as they are. This
module reads and writes those bytes with `struct`.

Read: what rclpy's deserializer (Fast CDR) accepts, field by field: a little-endian CDR
encapsulation (0x0001, what Fast DDS writes on this machine's byte order) is read here, bounds
checked, and anything else (big endian, XCDR2) goes through `rclpy.serialization`, so none is
refused that rclpy takes. Strings end at their first NUL and undecodable UTF-8 is replaced, as in
rclpy; trailing bytes are ignored; padding bytes are skipped, never checked (Fast DDS leaves them
uninitialised). A buffer that ends inside a field or declares more elements than it holds is an
InvalidMessage naming the field, never another exception. The values themselves (NaN, joint
names, lengths) are for the contract's parse_* functions to judge, alike for both kinds of input.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from dataclasses import dataclass

from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from gaze_msgs_py.errors import InvalidMessage

_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR (XCDR1), little endian, no options
_ORIGIN = 4  # alignment counts from the end of the encapsulation header
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_ARRAY_FIELDS = ("position", "velocity", "effort")


@dataclass(frozen=True, slots=True)
class JointStateFields:
    """The fields of a JointState the loop reads (frame_id is skipped), as plain Python values.

    It has a JointState's field names, so the contract's parse_* functions read either. Tuples:
    one decoded message may be handed to several readers (node_inputs.joint_states_of).
    """

    stamp_ns: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def fields_of(msg: JointState) -> JointStateFields:
    """The fields of a JointState object (as the decoder gives them)."""
    stamp = msg.header.stamp
    return JointStateFields(stamp.sec * 1_000_000_000 + stamp.nanosec, tuple(msg.name), tuple(msg.position),
                            tuple(msg.velocity), tuple(msg.effort))


def decode_joint_state(data: bytes, topic: str) -> JointStateFields:
    """The JointState in serialized `data` (as a raw subscription takes it); InvalidMessage naming the broken field."""
    if data[:2] != _CDR_LE[:2]:
        return _decode_by_rclpy(data, topic)
    known = _BY_SIZE.get(len(data))
    fields = known.read(data) if known is not None else None
    if fields is None:
        fields = _read(data, topic)
        _learn(fields, len(data))
    return fields


def _read(data: bytes, topic: str) -> JointStateFields:
    """Field by field, bounds checked (a shape not seen before, frame_id set, trailing bytes, odd padding)."""
    reader = _Reader(data, topic)
    sec, nanosec = reader.unpack(_STAMP, 4, "header.stamp")
    reader.string("header.frame_id")
    (count,) = reader.unpack(_U32, 4, "name")
    reader.fits(count, 4, "name")  # each string takes at least its length
    names = tuple(reader.string(f"name[{index}]") for index in range(count))
    position, velocity, effort = (reader.doubles(field) for field in _ARRAY_FIELDS)
    return JointStateFields(sec * 1_000_000_000 + nanosec, names, position, velocity, effort)


def _decode_by_rclpy(data: bytes, topic: str) -> JointStateFields:
    """Another encapsulation (big endian, XCDR2): rclpy's deserializer, its refusal an InvalidMessage."""
    try:
        msg = deserialize_message(data, JointState)
    except Exception as error:  # rclpy raises RMWError, and others on garbage; all mean the same here
        kind = data[:2].hex() if len(data) >= 2 else "none"
        raise InvalidMessage(f"{topic}: not a serialized JointState (CDR encapsulation {kind}): {error}") from None
    return fields_of(msg)


class _Reader:
    """Reads the body of one little-endian XCDR1 buffer front to back, each field bounds checked."""

    __slots__ = ("_data", "_end", "_offset", "_topic")

    def __init__(self, data: bytes, topic: str) -> None:
        self._data = data
        self._end = len(data)
        self._offset = _ORIGIN
        self._topic = topic

    def fits(self, count: int, size: int, field: str) -> None:
        """InvalidMessage unless `count` items of `size` bytes fit in what is left."""
        if self._offset + count * size > self._end:
            raise InvalidMessage(f"{self._topic}: {field} needs {count * size} bytes at byte {self._offset}, the "
                                 f"message has {self._end} bytes: truncated or not a JointState")

    def _align(self, alignment: int) -> None:
        self._offset += -(self._offset - _ORIGIN) % alignment

    def unpack(self, layout: struct.Struct, alignment: int, field: str) -> tuple:
        """The values of `layout` at the next offset aligned to `alignment`."""
        self._align(alignment)
        self.fits(1, layout.size, field)
        values = layout.unpack_from(self._data, self._offset)
        self._offset += layout.size
        return values

    def string(self, field: str) -> str:
        """A CDR string: its length (the NUL included), its bytes; up to the first NUL, as rclpy reads it."""
        (length,) = self.unpack(_U32, 4, field)
        self.fits(length, 1, field)
        raw = self._data[self._offset:self._offset + length]
        self._offset += length
        end = raw.find(b"\x00")
        return (raw if end < 0 else raw[:end]).decode("utf-8", "replace")

    def doubles(self, field: str) -> tuple[float, ...]:
        """A sequence of float64: its count, then (if any) the values aligned to 8."""
        (count,) = self.unpack(_U32, 4, field)
        if count == 0:
            return ()  # no element, no alignment (as Fast CDR writes and reads it)
        self._align(8)
        self.fits(count, 8, field)
        values = _doubles(count).unpack_from(self._data, self._offset)
        self._offset += 8 * count
        return values


def _doubles(count: int) -> struct.Struct:
    layout = _DOUBLES.get(count)
    if layout is None:
        layout = struct.Struct(f"<{count}d")
        if len(_DOUBLES) < 64:  # the loop's few shapes; a foreign flood of odd lengths is not kept
            _DOUBLES[count] = layout
    return layout


_DOUBLES: dict[int, struct.Struct] = {}


# --- writing ------------------------------------------------------------------------------------

def encode_joint_state(stamp_ns: int, names: Sequence[str], position: Sequence[float] = (),
                       velocity: Sequence[float] = (), effort: Sequence[float] = ()) -> bytes:
    """The serialized JointState (frame_id empty), as `Publisher.publish` sends bytes: what rclpy writes.

    One struct pack: the layout of each shape (names, array lengths) is built once, its fixed
    bytes (counts, names, padding as zeros) packed as strings between the stamp and the values.
    """
    key = (tuple(names), len(position), len(velocity), len(effort))
    layout = _LAYOUTS.get(key) or _layout(key)
    head, before_position, before_velocity, before_effort = layout.fixed
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return layout.struct.pack(head, sec, nanosec, before_position, *position, before_velocity, *velocity,
                              before_effort, *effort)


@dataclass(frozen=True)
class _Layout:
    """One shape of message (names, array lengths, empty frame_id) as one struct."""

    struct: struct.Struct
    fixed: tuple[bytes, ...]  # the encapsulation; frame_id to position's count; velocity's; effort's
    names: tuple[str, ...]
    lengths: tuple[int, int, int]

    def read(self, data: bytes) -> JointStateFields | None:
        """The fields of `data` if it is of this shape byte for byte (its fixed bytes, zero padding); else None.

        What _read would make of the same bytes, in one unpack.
        """
        values = self.struct.unpack(data)
        head, before_position, before_velocity, before_effort = self.fixed
        p, v, e = self.lengths
        if (values[0] != head or values[3] != before_position or values[4 + p] != before_velocity
                or values[5 + p + v] != before_effort):
            return None
        return JointStateFields(values[1] * 1_000_000_000 + values[2], self.names, values[4:4 + p],
                                values[5 + p:5 + p + v], values[6 + p + v:6 + p + v + e])


_LAYOUTS: dict[tuple[tuple[str, ...], int, int, int], _Layout] = {}
# A layout by the size of its messages: the last shape read of that size, tried first on the next.
_BY_SIZE: dict[int, _Layout] = {}


def _learn(fields: JointStateFields, size: int) -> None:
    """Remember the shape of a message read field by field, if its size is its shape's (no trailing bytes)."""
    key = (tuple(fields.name), len(fields.position), len(fields.velocity), len(fields.effort))
    layout = _LAYOUTS.get(key) or _layout(key)
    if layout.struct.size == size and (size in _BY_SIZE or len(_BY_SIZE) < 64):
        _BY_SIZE[size] = layout


def _layout(key: tuple[tuple[str, ...], int, int, int]) -> _Layout:
    """The layout of one shape: a struct whose fixed strings are the bytes between the stamp and the values."""
    names, position, velocity, effort = key
    lengths = (position, velocity, effort)
    formats, fixed = ["<4siI"], [_CDR_LE]
    segment = bytearray()
    offset = 8  # after the stamp, from the origin

    def put(data: bytes, alignment: int = 1) -> None:
        nonlocal offset
        padding = -offset % alignment
        segment.extend(b"\x00" * padding + data)
        offset += padding + len(data)

    put(_string(""), 4)  # header.frame_id
    put(_U32.pack(len(names)), 4)
    for text in names:
        put(_string(text), 4)
    for count in lengths:
        put(_U32.pack(count), 4)
        if count:
            put(b"", 8)
        formats.append(f"{len(segment)}s{count}d")
        fixed.append(bytes(segment))
        segment.clear()
        offset += 8 * count
    layout = _Layout(struct.Struct("".join(formats)), tuple(fixed), names, lengths)
    if len(_LAYOUTS) < 64:  # the loop's few shapes
        _LAYOUTS[key] = layout
    return layout


def _string(text: str) -> bytes:
    data = text.encode("utf-8") + b"\x00"
    return _U32.pack(len(data)) + data


# --- the parameter estimates' Float64MultiArray ---------------------------------------------------

def _estimates_segments(dims: Sequence[tuple[str, int, int]], count: int) -> tuple[bytes, tuple[tuple[int, int], ...]]:
    """The bytes before the data of a Float64MultiArray of these dims (data_offset 0, `count` values), zero padded.

    With the spans of them that are not padding: Fast DDS leaves its padding uninitialised.
    """
    head, spans = bytearray(_CDR_LE + _U32.pack(len(dims))), []
    start = 0
    for label, size, stride in dims:
        text = label.encode("utf-8") + b"\x00"
        head += _U32.pack(len(text)) + text
        padding = -(len(head) - _ORIGIN) % 4
        spans.append((start, len(head)))
        head += b"\x00" * padding
        start = len(head)
        head += struct.pack("<II", size, stride)
    head += _U32.pack(0) + _U32.pack(count)  # data_offset, the data's count
    spans.append((start, len(head)))
    head += b"\x00" * (-(len(head) - _ORIGIN) % 8)
    return bytes(head), tuple(spans)


class FixedArray:
    """Float64MultiArrays of one layout (dims, data_offset 0, `count` values): written and read in one struct call."""

    def __init__(self, dims: Sequence[tuple[str, int, int]], count: int) -> None:
        self._head, spans = _estimates_segments(dims, count)
        self._values = struct.Struct(f"<{count}d")
        # Read: the head's bytes but its padding ("x"), then the values, in one unpack.
        formats, end = ["<"], 0
        for start, stop in spans:
            formats.append(f"{start - end}x{stop - start}s")
            end = stop
        formats.append(f"{len(self._head) - end}x{count}d")
        self._read = struct.Struct("".join(formats))
        self._fixed = tuple(self._head[start:stop] for start, stop in spans)
        self.size = len(self._head) + self._values.size

    def encode(self, values: Sequence[float]) -> bytes:
        """The serialized message of `values` (as many as the layout has), padding zeroed."""
        return self._head + self._values.pack(*values)

    def decode(self, data: bytes) -> tuple[float, ...] | None:
        """The values, if `data` is a little-endian message of this layout (padding not looked at); else None."""
        if len(data) != self.size:
            return None
        fields = self._read.unpack(data)
        fixed = len(self._fixed)
        return fields[fixed:] if fields[:fixed] == self._fixed else None
