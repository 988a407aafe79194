"""payload_id.ros.convert: samples <-> ROS 2 messages of every family."""
from __future__ import annotations

import array
import math
from types import SimpleNamespace

import numpy as np
import pytest
from optional import require_extra

require_extra("bag")
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from payload_id.nodes.samples import (
    DiagnosticSample,
    HeaderSample,
    InertiaSample,
    LabelledMatrix,
    StateSample,
)
from payload_id.ros import convert
from payload_id.ros.convert import (
    ConversionError,
    MessageFamily,
    cyclonedds_family,
    normalize_msgtype,
    rosbags_family,
    stamp_to_time,
    time_to_stamp,
    to_message,
    to_sample,
)

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
JS, IS, FMA, DA = convert.SAMPLE_TYPES
HDR = convert.HEADER


def _rclpy_like_family() -> MessageFamily:
    """A stand-in for rclpy: plain attribute objects, array.array('d') for float64[] and
    bytes of length 1 for ``byte``, built from a dict of constructors as rclpy_runtime will."""
    def ctor(**fields):
        return SimpleNamespace(**fields)

    return MessageFamily(
        "rclpy-like", {name: ctor for name in convert.REQUIRED_TYPES},
        float64_seq=lambda v: array.array("d", v), byte=lambda v: bytes([v]))


FAMILIES = {
    "rosbags": rosbags_family(),
    "cyclonedds": cyclonedds_family(),
    "rclpy-like": _rclpy_like_family(),
}

MAX_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999

SAMPLES = [
    (JS, StateSample(1_500_000_000, ("joint_1",), (0.5,), (-1.25,), (50.0,), "base")),
    (JS, StateSample(0, ("eta_1", "eta_2"), (1e-3, -2e-3), (0.1, 0.2))),
    (JS, StateSample(MAX_STAMP, ("strain_1", "strain_2", "strain_3"), (1.0, 2.0, 3.0))),
    (JS, StateSample(7, ())),
    (JS, StateSample(8, ("a", "b"))),  # names only, no values
    (JS, StateSample(9, ("j",), (math.nan,), (math.inf,), (-math.inf,))),
    (IS, InertiaSample(123_456_789_012, 100.99, 199.68, "payload", 1.0, 2.0, 3.0, 4.0, 5.0,
                       (0.1, -0.2, 0.3))),
    (IS, InertiaSample(0, 0.0, 0.0)),
    (FMA, LabelledMatrix(("m_e", "J_e"), ("m_e", "J_e"), (4.0, 0.5, 0.5, 9.0))),
    (FMA, LabelledMatrix(("mode_2", "mode_3"), ("re", "im", "freq_hz", "damping", "mpc"),
                         tuple(float(i) for i in range(10)))),
    (FMA, LabelledMatrix((), ("x", "y", "z"), (1.0, 2.0, 3.0, 4.0, 5.0, 6.0))),
    (FMA, LabelledMatrix((), ("only",), (42.0,))),
    (FMA, LabelledMatrix((), (), ())),
    (FMA, LabelledMatrix(("r1", "r2"), (), ())),
    (FMA, LabelledMatrix(("a",), ("",), (1.0,))),  # an empty column label
    (DA, (DiagnosticSample(5_000_000_001, 1, "payload_id: order", "gap small", "sim",
                           (("order", "6"), ("sv_gap", "3.2e4"))),)),
    (DA, (DiagnosticSample(1, 0, "a", ""), DiagnosticSample(1, 2, "b", "bad", "", (("k", ""),)),
          DiagnosticSample(1, 3, "c", "stale"))),
    (HDR, HeaderSample(0, "/identifier")),
    (HDR, HeaderSample(MAX_STAMP, "")),
]


def _same(a, b):
    """Equality that treats NaN == NaN."""
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if hasattr(a, "__dataclass_fields__") and type(a) is type(b):
        return all(_same(getattr(a, f), getattr(b, f)) for f in a.__dataclass_fields__)
    return a == b


@pytest.mark.parametrize("family", sorted(FAMILIES))
@pytest.mark.parametrize("msgtype, sample", SAMPLES, ids=lambda x: str(x)[:40])
def test_round_trip(family, msgtype, sample):
    msg = to_message(msgtype, sample if msgtype != DA else list(sample), FAMILIES[family])
    back = to_sample(msgtype, msg)
    expected = sample
    assert _same(back, expected), (back, expected)


@pytest.mark.parametrize("msgtype, sample", SAMPLES, ids=lambda x: str(x)[:40])
def test_round_trip_through_cdr_across_families(msgtype, sample):
    """rosbags message -> CDR bytes -> cyclonedds message -> sample, and the reverse."""
    from payload_id.ros.dds.types import DDS_TYPES

    ros = to_message(msgtype, sample if msgtype != DA else list(sample), rosbags_family())
    data = bytes(TYPESTORE.serialize_cdr(ros, msgtype))
    assert _same(to_sample(msgtype, DDS_TYPES[msgtype].deserialize(data)), sample)
    cyc = to_message(msgtype, sample if msgtype != DA else list(sample), cyclonedds_family())
    assert cyc.serialize() == data
    assert _same(to_sample(msgtype, TYPESTORE.deserialize_cdr(cyc.serialize(), msgtype)), sample)


def test_family_value_representations():
    sample = StateSample(1, ("a",), (1.0,), (), (2.0,))
    ros = to_message(JS, sample, FAMILIES["rosbags"])
    assert isinstance(ros.position, np.ndarray) and ros.position.dtype == np.float64
    assert isinstance(ros.velocity, np.ndarray) and ros.velocity.shape == (0,)
    assert type(ros).__msgtype__ == "sensor_msgs/msg/JointState"
    cyc = to_message(JS, sample, FAMILIES["cyclonedds"])
    assert cyc.position == [1.0] and cyc.velocity == [] and type(cyc).__name__ == "JointState"
    rcl = to_message(DA, DiagnosticSample(1, 2, "n", "m"), FAMILIES["rclpy-like"])
    assert rcl.status[0].level == b"\x02"
    assert to_sample(DA, rcl)[0].level == 2


def test_stamp_fields():
    msg = to_message(JS, StateSample(12_345_678_901, ("a",)), FAMILIES["rosbags"])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_678_901)
    assert stamp_to_time(0) == (0, 0)
    assert stamp_to_time(np.int64(1_000_000_001)) == (1, 1)
    assert stamp_to_time(MAX_STAMP) == (2**31 - 1, 999_999_999)
    assert time_to_stamp(2, 5) == 2_000_000_005


def test_float64_multi_array_layout_is_documented_one():
    m = LabelledMatrix(("a", "b"), ("x", "y", "z"), tuple(float(i) for i in range(6)))
    msg = to_message(FMA, m, FAMILIES["cyclonedds"])
    dims = [(d.label, d.size, d.stride) for d in msg.layout.dim]
    assert dims == [("a;b", 2, 6), ("x;y;z", 3, 3)]
    assert msg.layout.data_offset == 0 and msg.data == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]
    unlabelled = to_message(FMA, LabelledMatrix((), ("x", "y"), (1.0, 2.0, 3.0, 4.0)),
                            FAMILIES["cyclonedds"])
    assert [(d.label, d.size, d.stride) for d in unlabelled.layout.dim] == [
        ("rows", 2, 4), ("x;y", 2, 2)]


def test_diagnostic_array_header_stamp_is_sample_stamp():
    msg = to_message(DA, DiagnosticSample(3_000_000_007, 1, "n", "m"), FAMILIES["rosbags"])
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 7)
    assert msg.header.frame_id == "" and len(msg.status) == 1


def test_msgtype_short_form_accepted():
    assert normalize_msgtype("sensor_msgs/JointState") == JS
    msg = to_message("sensor_msgs/JointState", StateSample(1, ("a",)), FAMILIES["cyclonedds"])
    assert to_sample("sensor_msgs/JointState", msg) == StateSample(1, ("a",))


# ------------------------------------------------------------------------------------------
# errors


@pytest.mark.parametrize("stamp, match", [
    (-1, "negative stamp -1"),
    (1.5, "integer nanoseconds"),
    (True, "integer nanoseconds"),
    (2**31 * 1_000_000_000, "int32 seconds"),
])
def test_bad_sample_stamps(stamp, match):
    for msgtype, sample in [(JS, StateSample(stamp, ())), (IS, InertiaSample(stamp, 1.0, 1.0)),
                            (DA, DiagnosticSample(stamp, 0, "n", "m"))]:
        with pytest.raises(ConversionError, match=match) as info:
            to_message(msgtype, sample, FAMILIES["cyclonedds"])
        assert "stamp_ns" in str(info.value) and msgtype in str(info.value)
        assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("sec, nanosec, match", [
    (-1, 0, r"JointState field 'header\.stamp\.sec': negative"),
    (0, 1_000_000_000, r"field 'header\.stamp\.nanosec': 1000000000 is outside"),
    (0, -1, r"field 'header\.stamp\.nanosec'"),
    (1.0, 0, r"field 'header\.stamp\.sec': expected an integer"),
])
def test_bad_message_stamps_name_the_field(sec, nanosec, match):
    msg = to_message(JS, StateSample(1, ("a",)), FAMILIES["rclpy-like"])
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    with pytest.raises(ConversionError, match=match):
        to_sample(JS, msg)


def test_mismatched_joint_arrays_rejected_both_ways():
    with pytest.raises(ConversionError, match="position has 1 values for 2 names"):
        to_message(JS, StateSample(1, ("a", "b"), (1.0,)), FAMILIES["rosbags"])
    msg = to_message(JS, StateSample(1, ("a", "b")), FAMILIES["rclpy-like"])
    msg.effort = array.array("d", [1.0, 2.0, 3.0])
    with pytest.raises(ConversionError, match="effort has 3 values for 2 names"):
        to_sample(JS, msg)
    msg.effort = [[1.0, 2.0]]
    with pytest.raises(ConversionError, match="1-D"):
        to_sample(JS, msg)
    msg.effort = ["x"]
    with pytest.raises(ConversionError, match="field 'effort'"):
        to_sample(JS, msg)


def test_missing_field_is_named():
    with pytest.raises(ConversionError, match="no field 'header.stamp.sec'"):
        to_sample(JS, SimpleNamespace(header=SimpleNamespace(frame_id="")))
    with pytest.raises(ConversionError, match="no field 'inertia.com.x'"):
        to_sample(IS, SimpleNamespace(
            header=SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id=""),
            inertia=SimpleNamespace(m=1.0, izz=1.0, ixx=0.0, iyy=0.0, ixy=0.0, ixz=0.0,
                                    iyz=0.0)))


def test_wrong_sample_kind_and_unknown_types():
    with pytest.raises(ConversionError, match="expected a StateSample, got InertiaSample"):
        to_message(JS, InertiaSample(1, 1.0, 1.0), FAMILIES["cyclonedds"])
    with pytest.raises(ConversionError, match="no sample conversion for 'nav_msgs/msg/Odometry'"):
        to_message("nav_msgs/msg/Odometry", StateSample(1, ()), FAMILIES["cyclonedds"])
    with pytest.raises(ConversionError, match="no sample conversion"):
        to_sample("std_msgs/msg/String", object())
    with pytest.raises(ConversionError, match="not a ROS 2 message type"):
        to_sample("JointState", object())


@pytest.mark.parametrize("matrix, match", [
    (LabelledMatrix(("a",), ("x",), (1.0, 2.0)), "2 values for 1 row labels x 1 column"),
    (LabelledMatrix((), ("x", "y"), (1.0, 2.0, 3.0)), "not a whole number of rows of 2"),
    (LabelledMatrix((), (), (1.0,)), "no column labels"),
    (LabelledMatrix(("a;b",), ("x",), (1.0,)), "must not contain ';'"),
    (LabelledMatrix(("a",), ("x;y",), (1.0,)), "must not contain ';'"),
    (LabelledMatrix(("rows",), ("x",), (1.0,)), "indistinguishable"),
])
def test_bad_matrices(matrix, match):
    with pytest.raises(ConversionError, match=match):
        to_message(FMA, matrix, FAMILIES["rosbags"])


def _fma(dims, data, offset=0):
    return SimpleNamespace(
        layout=SimpleNamespace(
            dim=[SimpleNamespace(label=l, size=s, stride=st) for l, s, st in dims],
            data_offset=offset),
        data=data)


@pytest.mark.parametrize("msg, match", [
    (_fma([("rows", 2, 2)], [1.0, 2.0]), "expected 2 dimensions"),
    (_fma([("rows", 1, 2), ("x;y", 2, 2)], [1.0, 2.0], offset=1), "data_offset'.*must be 0"),
    (_fma([("rows", 1, 3), ("x;y", 2, 2)], [1.0, 2.0]), "not row-major"),
    (_fma([("rows", 2, 4), ("x;y", 2, 2)], [1.0, 2.0]), "2 values for a 2 x 2 layout"),
    (_fma([("a;b;c", 2, 4), ("x;y", 2, 2)], [0.0] * 4), r"dim\[0\]\.label'.*3 ';'-separated"),
    (_fma([("rows", 1, 2), ("x", 2, 2)], [1.0, 2.0]), r"dim\[1\]\.label'.*1 ';'-separated"),
    (_fma([("rows", 0, 0), ("x", 0, 0)], []), r"label 'x' given for size 0"),
    (_fma([("rows", -1, 0), ("", 0, 0)], []), "does not fit uint32"),
])
def test_bad_float64_multi_arrays(msg, match):
    with pytest.raises(ConversionError, match=match):
        to_sample(FMA, msg)


def test_bad_diagnostics():
    fam = FAMILIES["cyclonedds"]
    with pytest.raises(ConversionError, match="level 4 is not one of"):
        to_message(DA, DiagnosticSample(1, 4, "n", "m"), fam)
    with pytest.raises(ConversionError, match="at least one"):
        to_message(DA, [], fam)
    with pytest.raises(ConversionError, match="share one header stamp"):
        to_message(DA, [DiagnosticSample(1, 0, "a", ""), DiagnosticSample(2, 0, "b", "")], fam)
    with pytest.raises(ConversionError, match="expected DiagnosticSample items"):
        to_message(DA, [StateSample(1, ())], fam)
    with pytest.raises(ConversionError, match=r"values\[0\]: expected a \(key, value\) pair"):
        to_message(DA, DiagnosticSample(1, 0, "a", "", values=(("k",),)), fam)  # type: ignore
    msg = to_message(DA, DiagnosticSample(1, 0, "a", ""), FAMILIES["rclpy-like"])
    msg.status[0].level = b"\x00\x01"
    with pytest.raises(ConversionError, match=r"status\[0\]\.level'.*one byte"):
        to_sample(DA, msg)


def test_message_family_validation():
    with pytest.raises(ValueError, match="lacks constructors for .*sensor_msgs/msg/JointState"):
        MessageFamily("partial", {"builtin_interfaces/msg/Time": SimpleNamespace})
    ctors = {name: SimpleNamespace for name in convert.REQUIRED_TYPES}
    ctors["std_msgs/msg/Header"] = "not callable"
    with pytest.raises(ValueError, match="not callable"):
        MessageFamily("bad", ctors)

    def strict(**fields):  # a constructor that rejects a field, as rclpy's asserts would
        raise AssertionError("The 'frame_id' field must be of type 'str'")

    ok = {name: SimpleNamespace for name in convert.REQUIRED_TYPES}
    ok["std_msgs/msg/Header"] = strict
    with pytest.raises(ConversionError, match="std_msgs/msg/Header: strict.*frame_id"):
        to_message(JS, StateSample(1, ()), MessageFamily("strict", ok))


def test_rosbags_family_from_other_store():
    fam = rosbags_family(get_typestore(Stores.ROS2_JAZZY))
    msg = to_message(IS, InertiaSample(1, 2.0, 3.0), fam)
    assert to_sample(IS, msg) == InertiaSample(1, 2.0, 3.0)
    assert fam.name == "rosbags"


# ---------------------------------------------------------------------------------------------
# the DDS runtime's fast CDR codecs (payload_id.ros.dds.cdr) against this layer


def _fast_codec_cases():
    rng = np.random.default_rng(7)
    cases = [(m, s) for m, s in SAMPLES if m in (JS, IS)]
    for _ in range(40):  # random layouts: names (non-ASCII too), array presence, frame ids
        n = int(rng.integers(0, 5))
        names = tuple("".join(rng.choice(list("abé_1"), int(rng.integers(0, 8))))
                      for _ in range(n))
        arrays = [tuple(rng.normal(size=n).tolist()) if rng.random() < 0.6 else ()
                  for _ in range(3)]
        cases.append((JS, StateSample(int(rng.integers(0, 2**62)) % MAX_STAMP, names, *arrays,
                                      "".join(rng.choice(list("fé"), int(rng.integers(0, 6)))))))
    return cases


def test_fast_cdr_codecs_give_the_bytes_and_samples_of_the_validated_path():
    pytest.importorskip("cyclonedds")
    from payload_id.ros.dds.cdr import codec_for
    from payload_id.ros.dds.types import DDS_TYPES

    enc = {t: codec_for(t) for t in (JS, IS)}
    dec = {t: codec_for(t) for t in (JS, IS)}
    for msgtype, sample in _fast_codec_cases():
        data = enc[msgtype].encode(sample)
        ros = to_message(msgtype, sample, rosbags_family())
        expected = bytes(TYPESTORE.serialize_cdr(ros, msgtype))
        assert data == expected.ljust((len(expected) + 3) & ~3, b"\0"), sample
        assert data == to_message(msgtype, sample, cyclonedds_family()).serialize()
        for codec in (dec[msgtype], codec_for(msgtype)):  # known layout, and a fresh codec
            assert _same(codec.decode(data), sample), sample
        assert _same(to_sample(msgtype, DDS_TYPES[msgtype].deserialize(data)), sample)


def test_fast_cdr_decoder_refuses_what_it_cannot_vouch_for():
    """Untrusted input: anything unusual returns None, so the runtime takes the validated path
    (cyclonedds deserialize + to_sample), which rejects it with a message."""
    pytest.importorskip("cyclonedds")
    from payload_id.ros.dds.cdr import codec_for

    js = codec_for(JS)
    good = StateSample(1_000_000_123, ("eta_1", "eta_2"), (1.0, 2.0), (3.0, 4.0))
    data = js.encode(good)
    assert js.decode(data) == good  # layout now known: the fast path
    bad_nsec = data[:8] + (1_000_000_000).to_bytes(4, "little") + data[12:]
    assert js.decode(bad_nsec) is None
    with pytest.raises(ConversionError, match="nanosec"):
        from payload_id.ros.dds.types import DDS_TYPES

        to_sample(JS, DDS_TYPES[JS].deserialize(bad_nsec))
    negative = data[:4] + (-1).to_bytes(4, "little", signed=True) + data[8:]
    assert js.decode(negative) is None
    assert js.decode(data[:-8]) is None  # truncated
    assert js.decode(b"\x00\x00\x00\x00" + data[4:]) is None  # big-endian: validated path
    # one value for two names (a layout the fast path never saw)
    short = codec_for(JS).encode(StateSample(5, ("a",), (1.0,)))
    mismatched = short[:16] + (2).to_bytes(4, "little") + short[20:]
    assert js.decode(mismatched) is None
    # non-zero padding bytes (legal CDR): decoded field by field, same sample
    padded = bytearray(data)
    frame_end = 12 + 4 + 1  # length + "" + NUL of the empty frame_id
    padded[frame_end:frame_end + 3] = b"\xff\xff\xff"
    assert js.decode(bytes(padded)) == good
    inertia = codec_for(IS)
    sample = InertiaSample(3, 100.0, 200.0, "p")
    raw = inertia.encode(sample)
    assert inertia.decode(raw) == sample
    assert inertia.decode(raw[:-1]) is None
    assert inertia.decode(raw[:8] + (2**31).to_bytes(4, "little") + raw[12:]) is None


def test_fast_cdr_encoder_defers_invalid_samples_to_the_validated_path():
    pytest.importorskip("cyclonedds")
    from payload_id.ros.dds.cdr import codec_for

    calls = []

    def check(sample, data):
        calls.append(sample)
        try:
            return to_message(JS, sample, cyclonedds_family()).serialize() == data
        except ConversionError:
            return False

    js = codec_for(JS, check)
    assert js.encode(StateSample(-1, ("a",))) is None  # negative stamp
    assert js.encode(StateSample(True, ("a",))) is None  # bool stamp
    assert js.encode(StateSample(MAX_STAMP + 1, ("a",))) is None  # beyond int32 seconds
    assert js.encode(StateSample(1, ("a",), ("x",))) is None  # not a number
    assert js.encode(InertiaSample(1, 1.0, 1.0)) is None  # wrong sample kind
    bad = StateSample(1, ("a", "b"), (1.0,))  # 1 position for 2 names: checked once, refused
    assert js.encode(bad) is None and js.encode(StateSample(2, ("a", "b"), (5.0,))) is None
    ok = StateSample(1, ("a",), (1.0,))
    assert js.encode(ok) is not None and js.encode(StateSample(2, ("a",), (2.0,))) is not None
    assert [c.stamp_ns for c in calls] == [1, 1]  # one check per layout, not per message


def test_fast_joint_state_decoder_accepts_the_final_padding_only():
    """Up to 3 bytes after the last field (CDR padding to 4, as some writers store it) are
    ignored, on the fast path and field by field; 4 or more are not this layout: None. The bag
    replay uses this codec (one JointState decoder in the package)."""
    from payload_id.bag.replay import decode_joint_state
    from payload_id.ros.dds.cdr import JointStateCodec

    enc = JointStateCodec()
    sample = StateSample(1_000_000_123, ("eta_1", "eta_2"), (1.0, 2.0), (3.0, 4.0), (), "f")
    data = enc.encode(sample)
    for k in range(4):
        padded = data + b"\0" * k
        for codec in (JointStateCodec(), enc):  # field by field (fresh), then the fast path
            assert codec.decode(padded) == sample, k
            assert codec.decode(padded) == sample, k
        assert decode_joint_state(padded) == sample
    for codec in (JointStateCodec(), enc):
        assert codec.decode(data + b"\0" * 4) is None
        assert codec.decode(data[:-1]) is None
