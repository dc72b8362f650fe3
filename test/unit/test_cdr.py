"""The loop's raw CDR codec (gaze_msgs_py.cdr) against rclpy's own serializer: same messages, same refusals."""

from __future__ import annotations

import math
import random
import struct
from collections.abc import Sequence

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from gaze_msgs_py import cdr, contract
from gaze_msgs_py.cdr import JointStateFields
from gaze_msgs_py.errors import InvalidMessage

SPECIAL = [0.0, -0.0, 1.0, -2.5, math.nan, math.inf, -math.inf, 1e300, -1e300, 5e-324, 1.7976931348623157e308]
NAMES = ["pan", "tilt", "", "roll", "Schwenk-ä", "俯仰", "x" * 300, "pan pan"]


def bits(values: Sequence[float]) -> list[bytes]:
    """Values compared bit for bit (NaN equals NaN, -0.0 is not 0.0)."""
    return [struct.pack("<d", v) for v in values]


def same(a: JointStateFields, b: JointStateFields) -> bool:
    return (a.stamp_ns, list(a.name)) == (b.stamp_ns, list(b.name)) and all(
        bits(getattr(a, f)) == bits(getattr(b, f)) for f in ("position", "velocity", "effort"))


def random_message(rng: random.Random) -> JointState:
    """0-3 names, arrays of 0-4 values each (not necessarily one per name), any stamp and frame."""
    msg = JointState(name=rng.sample(NAMES, rng.randint(0, 3)),
                     position=[rng.choice(SPECIAL + [rng.uniform(-10, 10)]) for _ in range(rng.randint(0, 4))],
                     velocity=[rng.choice(SPECIAL + [rng.uniform(-10, 10)]) for _ in range(rng.randint(0, 4))],
                     effort=[rng.choice(SPECIAL + [rng.uniform(-10, 10)]) for _ in range(rng.randint(0, 4))])
    msg.header.stamp.sec = rng.choice([0, 1, 2**31 - 1, -(2**31), rng.randint(0, 10**6)])
    msg.header.stamp.nanosec = rng.choice([0, 999_999_999, rng.randint(0, 999_999_999)])
    msg.header.frame_id = rng.choice(["", "base", "ü" * rng.randint(1, 9)])
    return msg


MESSAGES = [random_message(random.Random(seed)) for seed in range(300)]


@pytest.mark.parametrize("index", range(len(MESSAGES)))
def test_what_rclpy_serializes_decodes_to_its_fields_and_encodes_back_to_what_rclpy_reads(index: int) -> None:
    msg = MESSAGES[index]
    expected = cdr.fields_of(msg)
    assert same(cdr.decode_joint_state(serialize_message(msg), "t"), expected)
    encoded = cdr.encode_joint_state(expected.stamp_ns, expected.name, expected.position, expected.velocity,
                                     expected.effort)
    assert same(cdr.fields_of(deserialize_message(encoded, JointState)), expected)
    assert same(cdr.decode_joint_state(encoded, "t"), expected)  # a second time: the shape's one-unpack path
    assert same(cdr.decode_joint_state(encoded, "t"), expected)


@pytest.mark.parametrize("index", range(0, len(MESSAGES), 10))
def test_a_truncated_buffer_is_refused_at_every_length_naming_a_field(index: int) -> None:
    fields = cdr.fields_of(MESSAGES[index])
    fields = JointStateFields(fields.stamp_ns, fields.name, fields.position, fields.velocity, fields.effort)
    whole = cdr.encode_joint_state(fields.stamp_ns, fields.name, fields.position, fields.velocity, fields.effort)
    cdr.decode_joint_state(whole, "t")
    for length in range(len(whole)):
        with pytest.raises(InvalidMessage, match=r"^t: (not a serialized JointState|(header\.\w+|name(\[\d+\])?|"
                                                 r"position|velocity|effort) needs \d+ bytes)"):
            cdr.decode_joint_state(whole[:length], "t")
    assert same(cdr.decode_joint_state(whole + b"\x00" * 7, "t"), fields)  # trailing bytes are ignored, as by rclpy


def test_corrupted_buffers_are_taken_or_refused_exactly_as_rclpy_does() -> None:
    rng = random.Random(7)
    taken = refused = 0
    for trial in range(3000):
        data = bytearray(serialize_message(MESSAGES[trial % len(MESSAGES)]))
        for _ in range(rng.randint(1, 3)):
            data[rng.randrange(2, len(data))] = rng.choice([0, 1, 0x7F, 0xFF, rng.randrange(256)])
        try:
            theirs: JointStateFields | None = cdr.fields_of(deserialize_message(bytes(data), JointState))
        except Exception:  # rclpy's refusal, whatever it raises
            theirs = None
        try:
            ours: JointStateFields | None = cdr.decode_joint_state(bytes(data), "t")
        except InvalidMessage:
            ours = None
        assert (ours is None) == (theirs is None), bytes(data).hex()
        if ours is not None and theirs is not None:
            assert same(ours, theirs), bytes(data).hex()
            taken += 1
        else:
            refused += 1
    assert taken > 100 and refused > 100  # both kinds were tried


def _hand_made(encapsulation: bytes, order: str, double_alignment: int, names: Sequence[str | bytes],
               arrays: Sequence[Sequence[float]]) -> bytes:
    """A JointState in CDR written independently of gaze_msgs_py.cdr (stamp 5 s 7 ns, frame_id 'f')."""
    body = bytearray(struct.pack(f"{order}iI", 5, 7))

    def put(data: bytes, alignment: int) -> None:
        body.extend(b"\xaa" * (-len(body) % alignment) + data)  # padding left as garbage, as rclpy leaves it

    def string(text: str | bytes) -> None:
        data = (text if isinstance(text, bytes) else text.encode()) + b"\x00"
        put(struct.pack(f"{order}I", len(data)) + data, 4)

    string("f")
    put(struct.pack(f"{order}I", len(names)), 4)
    for name in names:
        string(name)
    for values in arrays:
        put(struct.pack(f"{order}I", len(values)), 4)
        if values:
            put(struct.pack(f"{order}{len(values)}d", *values), double_alignment)
    return encapsulation + bytes(body)


@pytest.mark.parametrize("encapsulation, order, alignment", [
    (b"\x00\x01\x00\x00", "<", 8),  # XCDR1 little endian: read here
    (b"\x00\x00\x00\x00", ">", 8),  # big endian: through rclpy
    (b"\x00\x07\x00\x00", "<", 4),  # XCDR2 (doubles aligned to 4): through rclpy
])
def test_every_encapsulation_rclpy_reads_is_read(encapsulation: bytes, order: str, alignment: int) -> None:
    data = _hand_made(encapsulation, order, alignment, ["pan", "tilt"], [[0.1, -0.2], [], [1.5, 2.5]])
    assert deserialize_message(data, JointState).name == ["pan", "tilt"]
    assert same(cdr.decode_joint_state(data, "t"),
                JointStateFields(5_000_000_007, ["pan", "tilt"], [0.1, -0.2], [], [1.5, 2.5]))


def test_names_end_at_their_first_nul_and_bad_utf8_is_replaced_as_rclpy_reads_them() -> None:
    data = _hand_made(b"\x00\x01\x00\x00", "<", 8, [b"pan\x00tilt", b"\xff\xfeok", b"tilt"], [[], [], []])
    names = cdr.decode_joint_state(data, "t").name
    assert list(names) == list(deserialize_message(data, JointState).name) and names[0] == "pan" and names[2] == "tilt"


def test_an_unknown_encapsulation_and_a_huge_count_are_invalid_messages_not_crashes() -> None:
    good = cdr.encode_joint_state(0, ["pan"], [0.0])
    with pytest.raises(InvalidMessage, match=r"^joint_states: not a serialized JointState \(CDR encapsulation 0101\)"):
        cdr.decode_joint_state(b"\x01" + good[1:], contract.JOINT_STATES)
    huge = good[:20] + struct.pack("<I", 2**32 - 1) + good[24:]  # the names' count
    with pytest.raises(InvalidMessage, match=r"^joint_states: name needs 17179869180 bytes at byte 24"):
        cdr.decode_joint_state(huge, contract.JOINT_STATES)


BAD_LOOP_MESSAGES = [
    JointState(name=["roll"], position=[0.0], effort=[0.0]),
    JointState(name=["pan", "pan"], position=[0.0, 0.0], velocity=[0.0, 0.0], effort=[0.0, 0.0]),
    JointState(name=["pan", "tilt"], position=[0.0], effort=[0.0, 0.0]),
    JointState(name=["pan"], position=[math.nan], velocity=[0.0], effort=[1e300]),
    JointState(name=["pan"], position=[math.inf], velocity=[math.nan], effort=[-math.inf]),
    JointState(name=["tilt"], position=[0.1], velocity=[], effort=[0.2]),
    JointState(name=[], position=[], effort=[]),
    JointState(name=["tilt", "pan"], position=[0.1, 0.2], velocity=[0.3, 0.4], effort=[0.5, 0.6]),
]


@pytest.mark.parametrize("msg", BAD_LOOP_MESSAGES)
@pytest.mark.parametrize("parse", [contract.parse_joint_states, contract.parse_current_command,
                                   contract.parse_state_estimate])
def test_the_contract_judges_decoded_bytes_as_it_judges_the_message(msg: JointState, parse: object) -> None:
    def outcome(value: object) -> str:
        try:
            return repr(parse(value))  # type: ignore[operator]
        except InvalidMessage as error:
            return f"refused: {error}"

    assert outcome(cdr.decode_joint_state(serialize_message(msg), "t")) == outcome(msg)


def test_the_contract_builders_serialized_are_their_messages() -> None:
    samples = {"pan": contract.JointSample(0.25, -1.0), "tilt": contract.JointSample(math.nan, 2.0)}
    estimates = {"tilt": contract.JointEstimate(0.1, 0.2, 0.3)}
    for built, serialized in [
        (contract.joint_states_message(7_000_123, samples), contract.joint_states_cdr(7_000_123, samples)),
        (contract.current_command_message(9, {"pan": 1.5}), contract.current_command_cdr(9, {"pan": 1.5})),
        (contract.state_estimate_message(0, estimates), contract.state_estimate_cdr(0, estimates)),
    ]:
        assert same(cdr.decode_joint_state(serialized, "t"), cdr.fields_of(built))  # the stamp included


def _estimates(rng: random.Random) -> dict[str, tuple[float, ...]]:
    """Estimates of every joint, each parameter in its range (the fault values are the test's own)."""
    return {joint: tuple(rng.uniform(0.01, 0.5) for _ in contract.PARAMETERS) for joint in contract.JOINTS}


def _outcome(parse: object, data: object) -> object:
    try:
        return parse(data)  # type: ignore[operator]
    except InvalidMessage as error:
        return f"InvalidMessage: {error}"


def test_the_parameter_estimates_bytes_are_what_rclpy_serializes_and_read_back_as_rclpy_reads_them() -> None:
    """Encoded: rclpy reads the same message (only padding differs, zeros here). Read: as the message object path."""
    rng = random.Random(7)
    for _ in range(50):
        estimates = _estimates(rng)
        msg = contract.parameter_estimates_message(estimates)
        data = contract.parameter_estimates_cdr(estimates)
        by_rclpy = deserialize_message(data, type(msg))
        assert by_rclpy.layout == msg.layout and bits(by_rclpy.data) == bits(msg.data)
        assert len(data) == len(serialize_message(msg))
        # rclpy's bytes carry uninitialised padding: read all the same
        assert contract.parse_parameter_estimates_cdr(serialize_message(msg)) == estimates
        assert contract.parse_parameter_estimates_cdr(data) == contract.parse_parameter_estimates(msg) == estimates


@pytest.mark.parametrize("value", [math.nan, math.inf, 1e300, -1.0, 0.0])
def test_refused_parameter_estimates_are_refused_alike_as_bytes_and_as_messages(value: float) -> None:
    estimates = _estimates(random.Random(3))
    estimates["tilt"] = (value, *estimates["tilt"][1:])
    msg = contract.parameter_estimates_message(estimates)
    expected = _outcome(contract.parse_parameter_estimates, msg)
    assert str(expected).startswith("InvalidMessage") or value == 0.0 and isinstance(expected, dict)
    assert _outcome(contract.parse_parameter_estimates_cdr, contract.parameter_estimates_cdr(estimates)) == expected
    assert _outcome(contract.parse_parameter_estimates_cdr, serialize_message(msg)) == expected


def test_foreign_layouts_and_garbage_as_parameter_estimates_are_refused_as_rclpy_reads_them() -> None:
    """Another layout, other strides or data_offset, another length: rclpy reads them, the contract judges."""
    from std_msgs.msg import Float64MultiArray, MultiArrayDimension

    estimates = _estimates(random.Random(5))
    good = contract.parameter_estimates_message(estimates)
    variants = [Float64MultiArray(data=[0.1] * 10), Float64MultiArray(layout=good.layout, data=[0.1] * 9)]
    for change in ("stride", "data_offset", "label"):
        variant = contract.parameter_estimates_message(estimates)
        if change == "stride":
            variant.layout.dim[0].stride = 7
        elif change == "data_offset":
            variant.layout.data_offset = 3
        else:
            variant.layout.dim = [MultiArrayDimension(label="joints", size=2, stride=10), variant.layout.dim[1]]
        variants.append(variant)
    for msg in variants:
        assert _outcome(contract.parse_parameter_estimates_cdr, serialize_message(msg)) == _outcome(
            contract.parse_parameter_estimates, msg)
    data = contract.parameter_estimates_cdr(estimates)
    for broken in (b"", data[:3], data[:60], b"\x00\x01\x00\x00" + b"\xff" * 12):
        outcome = _outcome(contract.parse_parameter_estimates_cdr, broken)
        assert str(outcome).startswith("InvalidMessage: parameter_estimates"), outcome
