"""DDS types: CDR bytes equal to rosbags' and ROS 2 type hashes (REP 2011)."""
from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from optional import require_extra  # noqa: E402

require_extra("dds")
require_extra("bag")
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from rosbags.typesys.base import Nodetype  # noqa: E402

from payload_id.ros.dds import typehash  # noqa: E402
from payload_id.ros.dds.typehash import (  # noqa: E402
    FieldType,
    TypeDescriptionError,
    hash_type_description,
    parse_definition,
    parse_field_type,
    type_description,
    type_hash,
    user_data_entry,
)
from payload_id.ros.dds.types import (  # noqa: E402
    DDS_TYPES,
    DISCOVERY_TYPES,
    PARTICIPANT_ENTITIES_INFO_HASH,
    TYPE_HASHES,
    DiagnosticArray,
    DiagnosticStatus,
    Header,
    JointState,
    KeyValue,
    Time,
    dds_type,
    dds_type_name,
)

TYPESTORE = get_typestore(Stores.ROS2_HUMBLE)
JAZZY = get_typestore(Stores.ROS2_JAZZY)  # rmw_dds_common's Gid changed size after Humble

# ------------------------------------------------------------------------------------------
# random messages of both families, generated from the type descriptions


def _random_value(ftype: FieldType, rng: random.Random, depth: int = 0):
    """(cyclonedds value, rosbags value) for one field."""
    tid = ftype.type_id
    base, kind = tid % 48, tid // 48  # kind 0 scalar, 3 unbounded sequence
    assert kind in (0, 3), f"unexpected type id {tid} in our message set"

    def scalar():
        if base == 1:
            return _random_message(ftype.nested_type_name, rng, depth + 1)
        if base == 6:  # int32
            v = rng.randint(-2**31, 2**31 - 1)
        elif base == 7:  # uint32
            v = rng.randint(0, 2**32 - 1)
        elif base == 16:  # byte: cyclonedds-python packs `byte` signed, so only 0..127 encode
            v = rng.randint(0, 127)
        elif base == 11:  # float64
            v = rng.choice([0.0, -0.0, 1e-300, -2.5, 1e300, rng.uniform(-1e6, 1e6)])
        elif base == 17:  # string, lengths chosen to exercise alignment
            v = "".join(rng.choice("abcXYZ_é/ ") for _ in range(rng.randint(0, 9)))
        else:  # pragma: no cover - not in our message set
            raise AssertionError(base)
        return v, v

    if kind == 0:
        return scalar()
    n = rng.randint(0, 4)
    pairs = [scalar() for _ in range(n)]
    cyc = [p[0] for p in pairs]
    ros = [p[1] for p in pairs]
    if base == 11:
        ros = np.asarray(ros, dtype=np.float64)
    return cyc, ros


def _random_message(type_name: str, rng: random.Random, depth: int = 0):
    fields = typehash._default_registry()[type_name]
    cyc_kwargs, ros_kwargs = {}, {}
    for f in fields:
        cyc_kwargs[f.name], ros_kwargs[f.name] = _random_value(f.type, rng, depth)
    return DDS_TYPES[type_name](**cyc_kwargs), TYPESTORE.types[type_name](**ros_kwargs)


def _plain(msg):
    """Nested plain-Python structure of any message (dataclass) for comparisons."""
    if dataclasses.is_dataclass(msg):
        return {f.name: _plain(getattr(msg, f.name)) for f in dataclasses.fields(msg)
                # rosbags adds __msgtype__ and the constants as dataclass fields
                if not f.name.startswith("__") and not f.name.isupper()}
    if isinstance(msg, np.ndarray):
        return [float(v) for v in msg.tolist()]
    if isinstance(msg, (list, tuple)):
        return [_plain(v) for v in msg]
    return msg


@pytest.mark.parametrize("type_name", sorted(DDS_TYPES))
def test_cdr_bytes_equal_rosbags_and_decode_both_ways(type_name):
    rng = random.Random(type_name)
    for _ in range(25):
        cyc, ros = _random_message(type_name, rng)
        cyc_bytes = cyc.serialize()
        ros_bytes = bytes(TYPESTORE.serialize_cdr(ros, type_name))
        assert cyc_bytes == ros_bytes
        assert cyc_bytes[:4] == b"\x00\x01\x00\x00"  # CDR_LE: XCDR1 little endian
        back_cyc = DDS_TYPES[type_name].deserialize(ros_bytes)
        back_ros = TYPESTORE.deserialize_cdr(cyc_bytes, type_name)
        assert back_cyc == cyc
        assert _plain(back_ros) == _plain(ros)
        assert _plain(back_cyc) == _plain(back_ros)


def test_golden_bytes_by_hand():
    # Time(sec=1, nanosec=2): encapsulation CDR_LE, then two 4-byte little-endian integers.
    assert Time(sec=1, nanosec=2).serialize() == bytes.fromhex("00010000" "01000000" "02000000")
    # KeyValue("a", "bc"): string = uint32 length incl. NUL, bytes, NUL; next length 4-aligned.
    assert KeyValue(key="a", value="bc").serialize() == bytes.fromhex(
        "00010000" "02000000" "6100" "0000" "03000000" "626300")
    # JointState: float64 elements are 8-aligned relative to the CDR body (XCDR1); here the
    # double happens to start at body offset 32, so no padding precedes it.
    msg = JointState(header=Header(stamp=Time(sec=3, nanosec=4), frame_id=""), name=["j"],
                     position=[1.0], velocity=[], effort=[])
    assert msg.serialize() == bytes.fromhex(
        "00010000" "03000000" "04000000" "01000000" "00" "000000"  # stamp, frame_id "" + pad
        "01000000" "02000000" "6a00" "0000"  # name: 1 string "j"
        "01000000" "000000000000f03f"  # position: len 1 (body offset 28), 1.0 at offset 32
        "00000000" "00000000")  # velocity, effort: empty


def test_type_names_keyless_final_xcdr1():
    for ros_name, cls in DDS_TYPES.items():
        assert cls.__idl_typename__ == dds_type_name(ros_name)
        assert cls.__idl_annotations__.get("extensibility") == "final"
        cls.__idl__.populate()
        assert cls.__idl__.keyless is True  # no @key members
        assert cls.__idl__.default_version == 1  # XCDR1
    assert dds_type_name("sensor_msgs/msg/JointState") == "sensor_msgs::msg::dds_::JointState_"
    assert DDS_TYPES["builtin_interfaces/msg/Time"].__idl_typename__ == \
        "builtin_interfaces::msg::dds_::Time_"
    with pytest.raises(ValueError, match="pkg/msg/Name"):
        dds_type_name("JointState")
    with pytest.raises(KeyError, match="supported"):
        dds_type("nav_msgs/msg/Odometry")


def test_diagnostic_level_is_one_byte():
    ros = TYPESTORE.types["diagnostic_msgs/msg/DiagnosticStatus"](
        level=2, name="", message="", hardware_id="", values=[])
    cyc = DiagnosticStatus(level=2)
    assert cyc.serialize() == bytes(TYPESTORE.serialize_cdr(
        ros, "diagnostic_msgs/msg/DiagnosticStatus"))
    assert cyc.serialize()[4:5] == b"\x02"
    # empty array: stamp, frame_id "" (length 1, NUL, 3 pad bytes), status length 0
    assert DiagnosticArray().serialize() == bytes.fromhex(
        "00010000" "0000000000000000" "01000000" "00000000" "00000000")


# ------------------------------------------------------------------------------------------
# type descriptions and hashes


def _rosbags_spec(node) -> str:
    kind, detail = node
    if kind == Nodetype.BASE:
        name, bound = detail
        return f"{name}<={bound}" if bound else name
    if kind == Nodetype.NAME:
        return detail
    if kind == Nodetype.SEQUENCE:
        sub, bound = detail
        return _rosbags_spec(sub) + (f"[<={bound}]" if bound else "[]")
    if kind == Nodetype.ARRAY:
        sub, size = detail
        return _rosbags_spec(sub) + f"[{size}]"
    raise AssertionError(node)  # pragma: no cover


@pytest.mark.parametrize("type_name", sorted(typehash.MESSAGE_DEFINITIONS))
def test_definitions_match_rosbags_typestore(type_name):
    store = JAZZY if type_name.startswith("rmw_dds_common/") else TYPESTORE
    consts, fields = store.fielddefs[type_name]
    expected = tuple((name, parse_field_type(_rosbags_spec(node))) for name, node in fields)
    ours = tuple((f.name, f.type) for f in typehash._default_registry()[type_name])
    assert ours == expected


# Published RIHS01 values (REP 2011 hashes as ROS 2 Iron+/Jazzy report them):
PUBLISHED = {
    # ros2/rmw_zenoh docs/design.md (key expression of demo_nodes_cpp's chatter topic)
    "std_msgs/msg/String":
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18",
    # `ros2 topic info /turtle1/cmd_vel --verbose` output in the ROS 2 documentation
    # (Understanding-ROS2-Topics tutorial, as mirrored by roscn/ros2_documentation)
    "geometry_msgs/msg/Twist":
        "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    # `ros2 topic info /joint_states --verbose` output (joint_state_broadcaster) in public notes
    "sensor_msgs/msg/JointState":
        "RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e",
    # eclipse-zenoh/zenoh-plugin-ros2dds src/ros_discovery.rs, ROS_DISCOVERY_INFO_TYPE_HASH
    # ("in Iron and Jazzy"): bounded strings, char[16] arrays, nested sequences
    "rmw_dds_common/msg/ParticipantEntitiesInfo":
        "RIHS01_91a0593bacdcc50ea9bdcf849a938b128412cc1ea821245c663bcd26f83c295e",
}


@pytest.mark.parametrize("type_name", sorted(PUBLISHED))
def test_hash_matches_published_value(type_name):
    registry = dict(typehash._default_registry())
    registry["geometry_msgs/msg/Twist"] = parse_definition(
        "geometry_msgs/msg/Vector3 linear\ngeometry_msgs/msg/Vector3 angular")
    assert type_hash(type_name, registry) == PUBLISHED[type_name]


def test_hash_json_form_is_rosidl_form():
    desc = type_description("std_msgs/msg/String")
    assert desc == {
        "type_description": {"type_name": "std_msgs/msg/String", "fields": [
            {"name": "data", "type": {"type_id": 17, "capacity": 0, "string_capacity": 0,
                                      "nested_type_name": ""}, "default_value": ""}]},
        "referenced_type_descriptions": [],
    }
    # default values do not change the hash
    desc["type_description"]["fields"][0]["default_value"] = "hello"
    assert hash_type_description(desc) == PUBLISHED["std_msgs/msg/String"]
    # references are sorted by name and transitive
    refs = type_description("diagnostic_msgs/msg/DiagnosticArray")["referenced_type_descriptions"]
    assert [r["type_name"] for r in refs] == [
        "builtin_interfaces/msg/Time", "diagnostic_msgs/msg/DiagnosticStatus",
        "diagnostic_msgs/msg/KeyValue", "std_msgs/msg/Header"]


def test_all_hashes_pinned():
    # Regression pins (computed by this implementation; JointState also matches PUBLISHED).
    assert TYPE_HASHES == {
        "builtin_interfaces/msg/Time":
            "RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
        "std_msgs/msg/Header":
            "RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
        "sensor_msgs/msg/JointState": PUBLISHED["sensor_msgs/msg/JointState"],
        "geometry_msgs/msg/Vector3":
            "RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
        "geometry_msgs/msg/Inertia":
            "RIHS01_2ddd5dab5c347825ba2e56c895ddccfd0b8efe53ae931bf67f905529930b4bd7",
        "geometry_msgs/msg/InertiaStamped":
            "RIHS01_766be45976252babf7f9d8ac4ae7c912a7ceccf71035622529f27518b695aa09",
        "std_msgs/msg/MultiArrayDimension":
            "RIHS01_5e773a60a4c7fc8a54985f307c7837aa2994252a126c301957a24e31282c9cbe",
        "std_msgs/msg/MultiArrayLayout":
            "RIHS01_4c66e6f78e740ac103a94cf63259f968e48c617e7699e829b63c21a5cb50dac6",
        "std_msgs/msg/Float64MultiArray":
            "RIHS01_1025ddc6b9552d191f89ef1a8d2f60f3d373e28b283d8891ddcc974e8c55397f",
        "diagnostic_msgs/msg/KeyValue":
            "RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42",
        "diagnostic_msgs/msg/DiagnosticStatus":
            "RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4",
        "diagnostic_msgs/msg/DiagnosticArray":
            "RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e",
    }


@pytest.mark.parametrize("spec, expected", [
    ("float64", FieldType(11)),
    ("string", FieldType(17)),
    ("byte", FieldType(16)),
    ("char", FieldType(3)),
    ("bool", FieldType(15)),
    ("string<=8", FieldType(21, 0, 8)),
    ("float64[3]", FieldType(59, 3)),
    ("float64[<=5]", FieldType(107, 5)),
    ("float64[]", FieldType(155)),
    ("string[]", FieldType(161)),
    ("string<=4[<=2]", FieldType(117, 2, 4)),
    ("std_msgs/msg/Header", FieldType(1, 0, 0, "std_msgs/msg/Header")),
    ("diagnostic_msgs/msg/KeyValue[]", FieldType(145, 0, 0, "diagnostic_msgs/msg/KeyValue")),
])
def test_field_type_ids_follow_field_type_msg(spec, expected):
    assert parse_field_type(spec) == expected


@pytest.mark.parametrize("bad", ["float65", "Header", "float64<=3", "string[x]", ""])
def test_bad_field_specs_raise(bad):
    with pytest.raises(TypeDescriptionError):
        parse_field_type(bad)


def test_definition_parsing_skips_constants_and_comments():
    fields = parse_definition("# c\nbyte OK=0\nbyte level  # the level\nstring name\n"
                              "string<=8 bounded\nint32[<=3] few\nint32 X = 5")
    assert [f.name for f in fields] == ["level", "name", "bounded", "few"]
    assert [f.name for f in parse_definition("")] == ["structure_needs_at_least_one_member"]
    with pytest.raises(TypeDescriptionError, match="no definition"):
        type_hash("nope/msg/Nope")
    with pytest.raises(TypeDescriptionError, match="referenced type"):
        type_hash("a/msg/A", {"a/msg/A": parse_definition("b/msg/B x")})


@pytest.mark.parametrize("generation, store, size", [("iron", JAZZY, 16),
                                                     ("humble", TYPESTORE, 24)])
def test_discovery_types_match_rosbags(generation, store, size):
    gid_t, node_t, info_t = DISCOVERY_TYPES[generation]
    assert info_t.__idl_typename__ == "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_"
    gid = bytes(range(size))  # cyclonedds decodes uint8 arrays as bytes
    cyc = info_t(gid=gid_t(data=gid), node_entities_info_seq=[
        node_t(node_namespace="/arm", node_name="identifier",
               reader_gid_seq=[gid_t(data=bytes([7] * size))],
               writer_gid_seq=[gid_t(data=bytes([8] * size)), gid_t(data=bytes([9] * size))])])
    rgid = store.types["rmw_dds_common/msg/Gid"]
    ros = store.types["rmw_dds_common/msg/ParticipantEntitiesInfo"](
        gid=rgid(data=np.arange(size, dtype=np.uint8)),
        node_entities_info_seq=[store.types["rmw_dds_common/msg/NodeEntitiesInfo"](
            node_namespace="/arm", node_name="identifier",
            reader_gid_seq=[rgid(data=np.full(size, 7, dtype=np.uint8))],
            writer_gid_seq=[rgid(data=np.full(size, 8, dtype=np.uint8)),
                            rgid(data=np.full(size, 9, dtype=np.uint8))])])
    data = cyc.serialize()
    assert data == bytes(store.serialize_cdr(ros, "rmw_dds_common/msg/ParticipantEntitiesInfo"))
    assert len(data) == 4 + size + 4 + (4 + 5 + 3) + (4 + 11 + 1) + 4 + size + 4 + 2 * size
    assert info_t.deserialize(data) == cyc
    published = PUBLISHED["rmw_dds_common/msg/ParticipantEntitiesInfo"]
    assert PARTICIPANT_ENTITIES_INFO_HASH == published


def test_user_data_entry():
    rihs = PUBLISHED["std_msgs/msg/String"]
    assert user_data_entry(rihs) == f"typehash={rihs};".encode()
    with pytest.raises(ValueError, match="RIHS01"):
        user_data_entry("RIHS01_abc")
