"""Round trips through real rosbag2 MCAP bags: payload_id.bag writer/reader against rosbags'
AnyReader and the mcap package, damaged files, and a writer killed with SIGKILL."""
from __future__ import annotations

import os
import re
import shutil
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import yaml
from optional import require_extra

require_extra("bag")
from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.interfaces import QosDurability, QosHistory, QosReliability  # noqa: E402
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from payload_id.bag.reader import BagReader, BagWarning, open_bag  # noqa: E402
from sqlite_bags import write_humble_db3  # noqa: E402
from payload_id.bag.writer import INFINITE_DURATION, BagError, BagWriter, qos_profile  # noqa: E402
from payload_id.nodes import samples  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types


# -- message factories (rosbags typestore objects) ------------------------------------------
def header(stamp_ns: int, frame: str = "") -> object:
    return T["std_msgs/msg/Header"](
        T["builtin_interfaces/msg/Time"](stamp_ns // 10**9, stamp_ns % 10**9), frame)


def joint_state(i: int) -> object:
    return T["sensor_msgs/msg/JointState"](
        header(i * 10**6, "base"), ["joint_1"], np.array([0.001 * i]),
        np.array([np.sin(0.01 * i)]), np.array([50.0 * np.sin(3.5e-3 * i)]))


def link_state(i: int) -> object:
    return T["sensor_msgs/msg/JointState"](
        header(i * 10**6), ["eta_1", "eta_2"], np.array([1e-3 * i, -2e-4 * i]),
        np.array([0.5, -0.25]), np.array([], dtype=np.float64))


def inertia(i: int, m: float = 100.0 + 1e-3, izz: float = 200.0 - 1e-3) -> object:
    vec = T["geometry_msgs/msg/Vector3"](0.0, 0.0, 0.0)
    return T["geometry_msgs/msg/InertiaStamped"](
        header(i * 10**6, "payload"), T["geometry_msgs/msg/Inertia"](m, vec, 0, 0, 0, 0, 0, izz))


def matrix(i: int) -> object:
    dims = [T["std_msgs/msg/MultiArrayDimension"]("m_e;J_e", 2, 4),
            T["std_msgs/msg/MultiArrayDimension"]("m_e;J_e", 2, 2)]
    layout = T["std_msgs/msg/MultiArrayLayout"](dims, 0)
    return T["std_msgs/msg/Float64MultiArray"](
        layout, np.array([1.5 + i, 0.25, 0.25, 4.0 + 1e-9 * i]))


def diagnostics(i: int) -> object:
    kv = T["diagnostic_msgs/msg/KeyValue"]
    status = T["diagnostic_msgs/msg/DiagnosticStatus"](
        1, "payload_id: identifier", "singular-value gap low", "sim",
        [kv("order", "6"), kv("gap", f"{3.25 + i:.6g}")])
    return T["diagnostic_msgs/msg/DiagnosticArray"](header(i * 10**6), [status])


SUITE = {  # absolute topic -> (type, factory, how many, stamp step [ns])
    "/joint_states": ("sensor_msgs/msg/JointState", joint_state, 600, 10**6),
    "/link_states": ("sensor_msgs/msg/JointState", link_state, 600, 10**6),
    "/payload/estimate": ("geometry_msgs/msg/InertiaStamped", inertia, 6, 10**8),
    "/payload/truth": ("geometry_msgs/msg/InertiaStamped", inertia, 1, 10**8),
    "/payload/covariance": ("std_msgs/msg/Float64MultiArray", matrix, 6, 10**8),
    "/payload/eigenvalues": ("std_msgs/msg/Float64MultiArray", matrix, 6, 10**8),
    "/diagnostics": ("diagnostic_msgs/msg/DiagnosticArray", diagnostics, 6, 10**8),
}
TOTAL = sum(v[2] for v in SUITE.values())


def suite_messages() -> list[tuple[str, int, bytes]]:
    """(topic, log time [ns], cdr) of the whole suite, sorted by log time, stable."""
    out = []
    for topic, (msgtype, make, n, step) in SUITE.items():
        for i in range(n):
            out.append((topic, 1_000_000_000 + i * step + 17,
                        bytes(TS.serialize_cdr(make(i), msgtype))))
    out.sort(key=lambda x: x[1])
    return out


def write_suite(path: Path, **kwargs: object) -> list[tuple[str, int, bytes]]:
    msgs = suite_messages()
    with BagWriter(path, **kwargs) as bag:
        for topic, (msgtype, _make, _n, _step) in SUITE.items():
            assert bag.add_topic(topic.lstrip("/") if topic != "/diagnostics" else topic,
                                 msgtype) == topic
        for k, (topic, stamp, cdr) in enumerate(msgs):
            if k % 2:
                bag.write(topic, stamp, cdr)  # raw CDR, as a DDS recorder stores it
            else:
                msgtype = SUITE[topic][0]
                bag.write_message(topic, stamp, TS.deserialize_cdr(cdr, msgtype))
    return msgs


def read_all(path: Path, **kwargs: object) -> tuple[BagReader, list]:
    reader = open_bag(path, **kwargs)
    return reader, list(reader.messages())


def mcap_file(bag: Path) -> Path:
    return bag / f"{bag.name}.mcap"


def chunk_counts(path: Path) -> list[tuple[int, int, int]]:
    """(chunk start offset, chunk record length, messages in it) from the mcap summary; the
    count comes from the chunk's message-index records (15 bytes + 16 per message each)."""
    with path.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    return [(ci.chunk_start_offset, ci.chunk_length,
             (ci.message_index_length - 15 * len(ci.message_index_offsets)) // 16)
            for ci in summary.chunk_indexes]


@pytest.fixture(scope="module")
def suite_bag(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list]:
    path = tmp_path_factory.mktemp("bags") / "suite"
    return path, write_suite(path, chunk_size=4096)


# -- round trips --------------------------------------------------------------------------------
def test_own_reader_round_trip_is_exact(suite_bag: tuple[Path, list]) -> None:
    path, written = suite_bag
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a complete bag must not warn
        reader, got = read_all(path)
    assert reader.report.ok and reader.report.complete
    assert reader.report.lost_bytes == 0 and reader.report.lost_messages == 0
    assert len(got) == TOTAL == 1225
    assert [(m.topic, m.log_time_ns, m.cdr) for m in got] == written
    times = [m.log_time_ns for m in got]
    assert times == sorted(times)
    info = reader.topics
    assert set(info) == set(SUITE)
    for topic, (msgtype, _make, n, _step) in SUITE.items():
        assert (info[topic].msgtype, info[topic].count, info[topic].expected_count) == (
            msgtype, n, n)
    js = info["/joint_states"].qos[0]
    assert (js.reliability, js.durability, js.history, js.depth) == (
        QosReliability.RELIABLE, QosDurability.VOLATILE, QosHistory.KEEP_LAST, 1000)
    est = info["/payload/estimate"].qos[0]
    assert (est.durability, est.depth) == (QosDurability.TRANSIENT_LOCAL, 1)
    # decoded values
    first_js = next(m for m in got if m.topic == "/joint_states").decode()
    assert list(first_js.name) == ["joint_1"]
    assert first_js.header.stamp.sec == 0 and first_js.header.frame_id == "base"
    last_js = [m for m in got if m.topic == "/joint_states"][-1].decode()
    assert last_js.position[0] == 0.001 * 599
    assert last_js.effort[0] == 50.0 * np.sin(3.5e-3 * 599)
    est_msg = [m for m in got if m.topic == "/payload/estimate"][3].decode()
    assert (est_msg.inertia.m, est_msg.inertia.izz) == (100.0 + 1e-3, 200.0 - 1e-3)
    cov = [m for m in got if m.topic == "/payload/covariance"][5].decode()
    assert [d.label for d in cov.layout.dim] == ["m_e;J_e", "m_e;J_e"]
    assert [(d.size, d.stride) for d in cov.layout.dim] == [(2, 4), (2, 2)]
    assert cov.data.tolist() == [6.5, 0.25, 0.25, 4.0 + 5e-9]
    diag = [m for m in got if m.topic == "/diagnostics"][2].decode()
    st = diag.status[0]
    assert (st.level, st.name, st.hardware_id) == (1, "payload_id: identifier", "sim")
    assert [(v.key, v.value) for v in st.values] == [("order", "6"), ("gap", "5.25")]


def test_anyreader_reads_the_same_bytes(suite_bag: tuple[Path, list]) -> None:
    path, written = suite_bag
    with AnyReader([path]) as reader:
        got = [(c.topic, t, bytes(raw)) for c, t, raw in reader.messages()]
        counts = {c.topic: c.msgcount for c in reader.connections}
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        link = [reader.deserialize(raw, c.msgtype) for c, _t, raw in reader.messages()
                if c.topic == "/link_states"]
    assert sorted(got, key=lambda x: (x[1], x[0])) == sorted(written, key=lambda x: (x[1], x[0]))
    assert counts == {t: v[2] for t, v in SUITE.items()}
    assert qos["/diagnostics"][0].depth == 1
    assert qos["/diagnostics"][0].deadline == INFINITE_DURATION
    assert len(link) == 600
    assert link[599].position.tolist() == [1e-3 * 599, -2e-4 * 599]
    assert link[599].effort.size == 0


def test_mcap_package_reads_the_same_bytes(suite_bag: tuple[Path, list]) -> None:
    path, written = suite_bag
    with mcap_file(path).open("rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        summary = reader.get_summary()
        got = [(ch.topic, msg.log_time, msg.data) for _s, ch, msg in reader.iter_messages()]
    assert header.profile == "ros2"
    assert summary is not None and summary.statistics.message_count == TOTAL
    assert len(summary.chunk_indexes) > 10  # 4 KiB chunks
    assert sum(c for _start, _length, c in chunk_counts(mcap_file(path))) == TOTAL
    assert all(ci.compression == "" for ci in summary.chunk_indexes)
    chans = {c.topic: c for c in summary.channels.values()}
    assert {c.message_encoding for c in chans.values()} == {"cdr"}
    assert summary.schemas[chans["/joint_states"].schema_id].name == "sensor_msgs/msg/JointState"
    assert summary.schemas[chans["/joint_states"].schema_id].encoding == "ros2msg"
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    by_name = {t["topic_metadata"]["name"]: t["topic_metadata"]
               for t in meta["topics_with_message_count"]}
    for topic, ch in chans.items():  # channel QoS string == metadata.yaml QoS string
        assert ch.metadata["offered_qos_profiles"] == by_name[topic]["offered_qos_profiles"]
    assert sorted(got, key=lambda x: (x[1], x[0])) == sorted(written, key=lambda x: (x[1], x[0]))


def test_chunk_record_parser_equals_the_mcap_record_classes(suite_bag: tuple[Path, list]
                                                            ) -> None:
    """The struct-based chunk parser (one pass, index-only and channel-filtered modes) gives
    the records the mcap package's ReadDataStream + record classes give, and the same verdict
    on a broken record."""
    from io import BytesIO

    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Message, Schema

    from payload_id.bag import reader as rd

    def reference(data: bytes) -> list:
        stream, out = ReadDataStream(BytesIO(data)), []
        while stream.count < len(data):
            op, length = stream.read1(), stream.read8()
            if op == 0x05:
                out.append(Message.read(stream, length))
            elif op == 0x03:
                out.append(Schema.read(stream))
            elif op == 0x04:
                out.append(Channel.read(stream))
            else:
                stream.read(length)
        return out

    path, written = suite_bag
    f = rd._McapFile(0, mcap_file(path))
    try:
        f.run_scan()
        assert f.scan.complete and not f.scan.problems
        n = 0
        for ref in f.scan.chunks:
            length, *_rest, data_at = rd._chunk_header(f.buf, ref.offset, f.size)
            raw = bytes(f.buf[data_at:ref.offset + 9 + length])
            recs, good, err = rd._parse_records(raw)
            assert err is None and good == len(raw)
            assert recs == reference(raw)
            index, _, _ = rd._parse_records(raw, index_only=True)
            assert [x if isinstance(x, (Schema, Channel)) else None for x in index] == \
                [x if isinstance(x, (Schema, Channel)) else None for x in recs]
            assert [x for x in index if type(x) is tuple] == \
                [(m.channel_id, m.log_time) for m in recs if isinstance(m, Message)]
            some = {1}
            assert rd._parse_records(raw, channels=some)[0] == \
                [r for r in recs if not isinstance(r, Message) or r.channel_id in some]
            assert f.load(ref, some) == sorted(
                (m for m in recs if isinstance(m, Message) and m.channel_id in some),
                key=lambda m: m.log_time)
            n += sum(isinstance(r, Message) for r in recs)
            if len(raw) > 40:  # a cut record: the same error position as before
                cut = rd._parse_records(raw[:-5])
                assert cut[2] is not None and "runs past" in cut[2] and cut[1] < len(raw)
        assert n == len(written)
    finally:
        f.close()
    # messages() with a topic filter: exactly the filtered full read
    with open_bag(path) as reader:
        every = [(m.topic, m.log_time_ns, m.cdr) for m in reader.messages()]
        some = [(m.topic, m.log_time_ns, m.cdr)
                for m in reader.messages(["/joint_states", "/diagnostics"])]
    assert some == [x for x in every if x[0] in ("/joint_states", "/diagnostics")]


def test_metadata_yaml_version_8_humble_format(suite_bag: tuple[Path, list]) -> None:
    path, _ = suite_bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 8
    assert meta["storage_identifier"] == "mcap"
    assert meta["relative_file_paths"] == ["suite.mcap"]
    assert meta["message_count"] == TOTAL
    assert meta["compression_mode"] == "" and meta["compression_format"] == ""
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    assert list(topics) == list(SUITE)
    for name, (msgtype, _m, n, _s) in SUITE.items():
        tm = topics[name]["topic_metadata"]
        assert topics[name]["message_count"] == n
        assert tm["type"] == msgtype and tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"].startswith("RIHS01_")
        # Humble: a YAML *string* holding a list of profiles with integer rmw enums
        assert isinstance(tm["offered_qos_profiles"], str)
        profiles = yaml.safe_load(tm["offered_qos_profiles"])
        rel, depth, dur = samples.TOPIC_QOS[name if name == "/diagnostics" else name[1:]]
        assert profiles == [{
            "history": 1, "depth": depth, "reliability": 1,
            "durability": {"volatile": 2, "transient_local": 1}[dur],
            "deadline": {"sec": 9223372036, "nsec": 854775807},
            "lifespan": {"sec": 9223372036, "nsec": 854775807},
            "liveliness": 1,
            "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
            "avoid_ros_namespace_conventions": False,
        }]
        assert rel == "reliable"
    first = min(t for _tp, t, _c in suite_messages())
    last = max(t for _tp, t, _c in suite_messages())
    assert meta["starting_time"]["nanoseconds_since_epoch"] == first
    assert meta["duration"]["nanoseconds"] == last - first
    # Humble's rosbag2_storage (0.15, metadata_io.cpp) decodes files[] for version >= 5 and has
    # no upper version limit; each entry needs path, starting_time, duration, message_count
    assert meta["files"] == [{"path": "suite.mcap", "message_count": TOTAL,
                              "starting_time": {"nanoseconds_since_epoch": first},
                              "duration": {"nanoseconds": last - first}}]
    # Humble's rosbag2_storage_mcap builds its topic list from the MCAP summary: every channel
    # needs its schema (else 'Could not find schema'), the type is the schema name, the
    # serialization format the message encoding, counts come from the statistics record
    with (path / "suite.mcap").open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and summary.statistics is not None
    for cid, ch in summary.channels.items():
        msgtype, _m, n, _s = SUITE[ch.topic]
        assert summary.schemas[ch.schema_id].name == msgtype
        assert summary.schemas[ch.schema_id].encoding == "ros2msg"
        assert ch.message_encoding == "cdr" and "offered_qos_profiles" in ch.metadata
        assert summary.statistics.channel_message_counts[cid] == n


def test_metadata_yaml_version_9_jazzy_format(tmp_path: Path) -> None:
    path = tmp_path / "v9"
    write_suite(path, version=9, chunk_size=8192)
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["version"] == 9
    tm = next(t["topic_metadata"] for t in meta["topics_with_message_count"]
              if t["topic_metadata"]["name"] == "/payload/estimate")
    assert isinstance(tm["offered_qos_profiles"], list)  # Jazzy: a YAML list, string enums
    assert tm["offered_qos_profiles"][0] == {
        "history": "keep_last", "depth": 1, "reliability": "reliable",
        "durability": "transient_local",
        "deadline": {"sec": 9223372036, "nsec": 854775807},
        "lifespan": {"sec": 9223372036, "nsec": 854775807},
        "liveliness": "automatic",
        "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
        "avoid_ros_namespace_conventions": False,
    }
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == TOTAL
        est = next(c for c in reader.connections if c.topic == "/payload/estimate")
        assert est.ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
    _reader, got = read_all(path)
    assert len(got) == TOTAL


def test_explicit_and_multiple_qos_profiles(tmp_path: Path) -> None:
    path = tmp_path / "qos"
    with BagWriter(path) as bag:
        bag.add_topic("a", "std_msgs/msg/String", qos=("best_effort", 5, "volatile"))
        bag.add_topic("b", "std_msgs/msg/String",
                      qos=[qos_profile("reliable", 7), qos_profile("best_effort", 3)])
        bag.add_topic("c", "std_msgs/msg/String")  # not a suite topic: ROS 2 default
    info = open_bag(path).topics
    assert [(q.reliability, q.depth) for q in info["/a"].qos] == [(QosReliability.BEST_EFFORT, 5)]
    assert [q.depth for q in info["/b"].qos] == [7, 3]
    assert [(q.reliability, q.depth) for q in info["/c"].qos] == [(QosReliability.RELIABLE, 10)]


def test_zstd_chunks_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "zstd"
    written = write_suite(path, compression="zstd", chunk_size=8192)
    with mcap_file(path).open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    assert sum(ci.compressed_size for ci in summary.chunk_indexes) < sum(
        ci.uncompressed_size for ci in summary.chunk_indexes)
    _reader, got = read_all(path)
    assert [(m.topic, m.log_time_ns, m.cdr) for m in got] == written
    with AnyReader([path]) as reader:
        assert sum(1 for _ in reader.messages()) == TOTAL


def test_rosbags_storage_reads_the_same(tmp_path: Path) -> None:
    path = tmp_path / "plain"
    written = write_suite(path, storage="rosbags")
    chunked = tmp_path / "chunked"
    write_suite(chunked)
    meta_a = (path / "metadata.yaml").read_text().replace("plain.mcap", "X")
    meta_b = (chunked / "metadata.yaml").read_text().replace("chunked.mcap", "X")
    assert meta_a == meta_b  # both storages produce identical rosbag2 metadata
    _reader, got = read_all(path)
    assert [(m.topic, m.log_time_ns, m.cdr) for m in got] == written


@pytest.mark.parametrize("version", [8, 9])
def test_sqlite3_bag_of_rosbags_writer_round_trip_is_exact(tmp_path: Path, version: int) -> None:
    """rosbags' own SQLite storage (its tables as Jazzy's: message definitions included)."""
    path = tmp_path / "sq"
    msgs = suite_messages()
    with Writer(path, version=version, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {t: w.add_connection(t, SUITE[t][0], typestore=TS) for t in SUITE}
        for topic, stamp, cdr in msgs:
            w.write(conns[topic], stamp, cdr)
    reader, got = read_all(path)
    assert [(m.topic, m.msgtype, m.log_time_ns, m.cdr) for m in got] == [
        (t, SUITE[t][0], s, c) for t, s, c in msgs]
    assert reader.report.ok and reader.report.lost_messages == 0
    assert {n: (t.msgtype, t.count, t.expected_count) for n, t in reader.topics.items()} == {
        t: (v[0], v[2], v[2]) for t, v in SUITE.items()}
    # the bag's own definitions (message_definitions table) decode, equal to Humble's layout
    assert set(reader.typestore.fielddefs) >= {"sensor_msgs/msg/JointState"}
    assert reader.standard_definition("sensor_msgs/msg/JointState")
    first = got[0].decode()
    assert (list(first.name), first.position.tolist()) == (["joint_1"], [0.0])
    # topic filter and time range, as for MCAP
    window = list(reader.messages("payload/estimate", start_ns=1_200_000_017,
                                  stop_ns=1_400_000_017))
    assert [m.log_time_ns for m in window] == [1_200_000_017, 1_300_000_017]
    reader.close()


def test_humble_sqlite3_bag_without_metadata_is_read_with_its_qos(tmp_path: Path) -> None:
    """Humble's table layout (no type hashes, no message definitions), as a recorder killed
    before writing metadata.yaml leaves it; ties in log time keep the insertion order."""
    qos_text = yaml.safe_dump([{
        "history": 1, "depth": 1000, "reliability": 1, "durability": 1,
        "deadline": {"sec": 9223372036, "nsec": 854775807},
        "lifespan": {"sec": 9223372036, "nsec": 854775807}, "liveliness": 1,
        "liveliness_lease_duration": {"sec": 9223372036, "nsec": 854775807},
        "avoid_ros_namespace_conventions": False}])
    msgs = suite_messages()
    tie = [("/link_states", msgs[0][1], msgs[1][2]), ("/joint_states", msgs[0][1], msgs[0][2])]
    bag = tmp_path / "killed"
    bag.mkdir()
    write_humble_db3(bag / "killed_0.db3",
                     [(t, SUITE[t][0], qos_text) for t in SUITE], [*tie, *reversed(msgs)])
    with pytest.warns(BagWarning, match="no metadata.yaml .* reading 1 .db3 file"):
        reader, got = read_all(bag)
    assert [(m.topic, m.log_time_ns) for m in got[:2]] == [(t, s) for t, s, _ in tie]
    assert sorted((m.topic, m.log_time_ns, m.cdr) for m in got[2:]) == sorted(msgs)
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    qos = reader.topics["/joint_states"].qos
    assert [(q.depth, q.reliability, q.durability) for q in qos] == [
        (1000, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL)]
    assert reader.report.lost_messages == 0 and reader.message_count == TOTAL + 2
    assert all(len(t.qos) == 1 for t in reader.topics.values())  # every topic has its own
    decoded = got[-1].decode()  # no definitions in the file: Humble's types decode it
    assert decoded.__msgtype__ == got[-1].msgtype
    reader.close()
    # the file alone opens without a warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        single, again = read_all(bag / "killed_0.db3")
    assert [m.cdr for m in again] == [m.cdr for m in got]
    single.close()


def test_sqlite3_bag_metadata_counts_and_unlisted_files(tmp_path: Path) -> None:
    bag = tmp_path / "sq"
    msgs = suite_messages()
    with Writer(bag, version=8, storage_plugin=StoragePlugin.SQLITE3) as w:
        conns = {t: w.add_connection(t, SUITE[t][0], typestore=TS) for t in SUITE}
        for topic, stamp, cdr in msgs:
            w.write(conns[topic], stamp, cdr)
    db = sqlite3.connect(bag / "sq.db3")  # messages lost after the metadata was written
    db.execute("DELETE FROM messages WHERE id > ?", (TOTAL - 5,))
    db.commit()
    db.close()
    write_humble_db3(bag / "stray.db3", [], [])
    with pytest.warns(BagWarning) as caught:
        reader, got = read_all(bag)
    text = str(caught[0].message)
    assert f"{TOTAL} messages recorded, {TOTAL - 5} readable" in text
    assert "holds .db3 file(s) metadata.yaml does not list: stray.db3" in text
    assert len(got) == TOTAL - 5 and reader.report.lost_messages == 5
    reader.close()


def _humble_suite_db3(path: Path) -> tuple[Path, list]:
    """The suite in a Humble .db3 file, rows inserted in a shuffled order (so that row order
    is not log-time order), and the messages in the order ros2 bag play gives them: by log
    time, ties in row order."""
    rows = suite_messages()
    np.random.default_rng(0).shuffle(rows)
    played = [rows[k] for k in sorted(range(len(rows)), key=lambda k: (rows[k][1], k))]
    return write_humble_db3(path, [(t, SUITE[t][0], "") for t in SUITE], rows), played


def _page_of(path: Path, name: str) -> int:
    """The root page number of table or index ``name``."""
    db = sqlite3.connect(path)
    try:
        return db.execute("SELECT rootpage FROM sqlite_master WHERE name = ?",
                          (name,)).fetchone()[0]
    finally:
        db.close()


def _overwrite_pages(path: Path, first: int, last: int, out: Path) -> Path:
    page = 4096
    data = bytearray(path.read_bytes())
    data[(first - 1) * page:last * page] = b"\xff" * ((last - first + 1) * page)
    out.write_bytes(bytes(data))
    return out


def test_damaged_sqlite3_file_gives_what_sqlite_reads_and_says_so(tmp_path: Path) -> None:
    """Table pages overwritten: the scan cannot count the table whole; what the table still
    yields comes back in log-time order (rows were inserted shuffled), the rest is named."""
    good, msgs = _humble_suite_db3(tmp_path / "good.db3")
    n_pages = good.stat().st_size // 4096
    damaged = _overwrite_pages(good, n_pages * 2 // 5, n_pages * 3 // 5, tmp_path / "damaged.db3")
    with pytest.warns(BagWarning, match=r"damaged.db3: SQLite cannot read the file whole "
                                        r"\(.*\); \d+ message\(s\) readable before the damage"):
        reader, got = read_all(damaged)
    assert 0 < len(got) < TOTAL and len(got) == reader.message_count == reader.report.messages
    assert {(m.topic, m.log_time_ns, m.cdr) for m in got} <= set(msgs)
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    rep = reader.report
    assert not rep.complete and rep.lost_bytes is None and rep.lost_messages is None
    assert "an unknown number of the" in rep.summary()
    reader.close()
    cut = tmp_path / "cut.db3"
    cut.write_bytes(good.read_bytes()[:4096 + 100])
    with pytest.raises(BagError, match="SQLite cannot read .*cut.db3"):
        open_bag(cut)


def test_a_damaged_timestamp_index_loses_nothing_and_is_reported(tmp_path: Path) -> None:
    """The scan counts through the table, so a broken index shows only when reading: the
    read goes on in row order from where it stopped, every message comes back in log-time
    order, and the report says what happened (it had said ok, with half the messages)."""
    good, msgs = _humble_suite_db3(tmp_path / "good.db3")
    root = _page_of(good, "timestamp_idx")
    damaged = _overwrite_pages(good, root, root, tmp_path / "index.db3")
    reader = open_bag(damaged)
    assert reader.report.ok  # nothing shows before reading
    with pytest.warns(BagWarning, match="index.db3: reading in log-time order failed at its "
                                        "start .*; the rest is read in row order"):
        got = list(reader.messages())
    assert [(m.topic, m.log_time_ns, m.cdr) for m in got] == msgs
    assert not reader.report.ok and reader.report.lost_messages == 0
    # a filtered and bounded read takes the same way (the problem was reported already)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        part = list(reader.messages("/payload/estimate", start_ns=1_200_000_017))
    assert [m.log_time_ns for m in part] == [1_000_000_017 + k * 10**8 for k in range(2, 6)]
    reader.close()


def test_an_unreadable_large_message_is_skipped_counted_and_named(tmp_path: Path) -> None:
    """Messages of 20 kB span overflow pages; one broken overflow chain loses that message
    only: the others come back, the lost one is counted and its row named."""
    big = [("/payload/eigenvalues", 1_000_000 + k, bytes([0, 1, 0, 0]) + bytes([k % 251]) * 20_000)
           for k in range(60)]
    good = write_humble_db3(tmp_path / "big.db3", [("/payload/eigenvalues",
                                                    "std_msgs/msg/Float64MultiArray", "")], big)
    data = bytearray(good.read_bytes())
    mid = len(data) // 4096 // 2
    data[mid * 4096:mid * 4096 + 4] = (0x7FFFFFFF).to_bytes(4, "big")  # next-overflow pointer
    damaged = tmp_path / "overflow.db3"
    damaged.write_bytes(bytes(data))
    with pytest.warns(BagWarning) as caught:
        reader, got = read_all(damaged)
    text = "\n".join(str(w.message) for w in caught)
    assert re.search(r"overflow.db3: (\d+) message\(s\) unreadable and skipped \(rows \d+", text)
    lost = len(big) - len(got)
    assert 1 <= lost <= 2 and reader.report.lost_messages == lost
    assert f"{lost} message(s) counted when the bag was opened could not be read" in text
    assert {(m.log_time_ns, m.cdr) for m in got} <= {(t, c) for _, t, c in big}
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    # reading again reports and counts nothing twice
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(list(reader.messages())) == len(got)
    assert reader.report.lost_messages == lost
    reader.close()


KILLED_WRITER = textwrap.dedent("""
    import os, sqlite3, sys
    sys.path.insert(0, sys.argv[1])
    from sqlite_bags import HUMBLE_TABLES
    db = sqlite3.connect(sys.argv[2], isolation_level=None)
    db.execute("PRAGMA journal_mode=" + sys.argv[3])
    # Humble's pragmas: synchronous OFF with journal_mode MEMORY, NORMAL with WAL
    db.execute("PRAGMA synchronous=" + ("NORMAL" if sys.argv[3] == "WAL" else "OFF"))
    db.execute("PRAGMA cache_size=" + sys.argv[4])  # 1: pages spill into the file mid-transaction
    for stmt in HUMBLE_TABLES:
        db.execute(stmt)
    db.execute("INSERT INTO topics (name, type, serialization_format, offered_qos_profiles) "
               "VALUES ('/joint_states', 'sensor_msgs/msg/JointState', 'cdr', '')")
    for k in range(40):
        if k % 10 == 0:
            db.execute("BEGIN")
        db.execute("INSERT INTO messages (timestamp, topic_id, data) VALUES (?, 1, ?)",
                   (k, bytes(4) + os.urandom(100)))
        if k % 10 == 9 and k < 30:
            db.execute("COMMIT")
    os._exit(0)  # killed inside the fourth transaction
""")


def _killed_writer(path: Path, journal_mode: str, cache_pages: int = 2000) -> None:
    subprocess.run([sys.executable, "-c", KILLED_WRITER, str(ROOT / "test"), str(path),
                    journal_mode, str(cache_pages)], check=True, timeout=60)


@pytest.mark.parametrize("journal_mode", ["WAL", "MEMORY"])
def test_sqlite3_recorder_killed_mid_transaction_gives_the_committed_messages(
        tmp_path: Path, journal_mode: str) -> None:
    """WAL (the 'resilient' preset: the committed transactions may all be in the -wal file)
    and MEMORY (Humble's default): the 30 committed messages, nothing else; a file without a
    -wal is opened immutable and nothing is created beside it."""
    path = tmp_path / "run1_0.db3"
    _killed_writer(path, journal_mode)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert ("run1_0.db3-wal" in before) == (journal_mode == "WAL")
    reader, got = read_all(path)
    assert [m.log_time_ns for m in got] == list(range(30)) and reader.report.ok
    reader.close()
    assert sorted(p.name for p in tmp_path.iterdir()) == before


@pytest.mark.parametrize("journal_mode", ["DELETE", "PERSIST"])
def test_a_hot_rollback_journal_is_an_error_that_says_what_to_do(tmp_path: Path,
                                                                 journal_mode: str) -> None:
    """A recorder killed inside a transaction with an on-disk journal: reading the file as it
    is could give the transaction's half-written pages; the error says how to roll it back,
    and doing so gives the 30 committed messages."""
    path = tmp_path / "run1_0.db3"
    _killed_writer(path, journal_mode, cache_pages=1)
    assert (tmp_path / "run1_0.db3-journal").read_bytes()[:1] != b"\0"  # hot: SQLite's test
    with pytest.raises(BagError, match=r"hot rollback journal \(run1_0.db3-journal\).*Copy "
                                       "run1_0.db3 and run1_0.db3-journal together"):
        open_bag(path)
    copy = tmp_path / "copy"  # what the message says to do
    copy.mkdir()
    for name in ("run1_0.db3", "run1_0.db3-journal"):
        shutil.copy(tmp_path / name, copy / name)
    sqlite3.connect(copy / "run1_0.db3").execute("PRAGMA quick_check").fetchall()
    reader, got = read_all(copy / "run1_0.db3")
    assert [m.log_time_ns for m in got] == list(range(30))
    reader.close()


def test_out_of_order_stamps_come_back_in_log_time_order(tmp_path: Path) -> None:
    path = tmp_path / "ooo"
    rng = np.random.default_rng(3)
    stamps = [int(s) for s in rng.permutation(2000) * 1000 + 5]
    with BagWriter(path, chunk_size=2048) as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        for s in stamps:
            bag.write_message("joint_states", s, joint_state(s // 1000))
    _reader, got = read_all(path)
    assert [m.log_time_ns for m in got] == sorted(stamps)
    assert [m.decode().position[0] for m in got[:3]] == [0.0, 0.001, 0.002]


def test_exception_inside_with_still_finalizes(tmp_path: Path) -> None:
    path = tmp_path / "exc"
    with pytest.raises(RuntimeError, match="boom"):
        with BagWriter(path) as bag:
            bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
            for i in range(10):
                bag.write_message("joint_states", i, joint_state(i))
            raise RuntimeError("boom")
    assert (path / "metadata.yaml").exists()
    reader, got = read_all(path)
    assert len(got) == 10 and reader.report.complete


# -- writer errors ------------------------------------------------------------------------------
def test_writer_errors(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="version must be 8"):
        BagWriter(tmp_path / "v", version=7)
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="exists already"):
        BagWriter(tmp_path / "exists")
    with BagWriter(tmp_path / "w") as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        with pytest.raises(BagError, match=r"/nope was not added .*added: /joint_states"):
            bag.write("nope", 0, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="already added"):
            bag.add_topic("/joint_states", "std_msgs/msg/String")
        with pytest.raises(BagError, match="has type sensor_msgs/msg/JointState, got a "
                                           "std_msgs/msg/String"):
            bag.write_message("joint_states", 0, T["std_msgs/msg/String"]("x"))
        with pytest.raises(BagError, match="stamp_ns"):
            bag.write("joint_states", -1, b"\x00\x01\x00\x00")
        with pytest.raises(BagError, match="at least the 4-byte"):
            bag.write("joint_states", 0, b"\x00")
        with pytest.raises(BagError, match="CDR encapsulation header"):
            bag.write("joint_states", 0, b"\x07\x01\x00\x00")
        with pytest.raises(BagError, match="stamp_ns"):
            bag.write("joint_states", 1.5, b"\x00\x01\x00\x00")
        bag.write("joint_states", np.int64(7), b"\x00\x01\x00\x00")  # numpy stamps are fine
        assert bag.counts == {"/joint_states": 1}
        with pytest.raises(BagError, match="not in the typestore"):
            bag.add_topic("x", "nope_msgs/msg/Nothing")


# -- reader errors and damaged bags -------------------------------------------------------------
def test_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(BagError, match="does not exist"):
        open_bag(tmp_path / "missing")
    (tmp_path / "empty_dir").mkdir()
    with pytest.raises(BagError, match="not a rosbag2 bag: it has no metadata.yaml and no "
                                       ".mcap or .db3 file"):
        open_bag(tmp_path / "empty_dir")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(BagError, match="not a bag"):
        open_bag(tmp_path / "notes.txt")
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "junk.mcap").write_bytes(b"this is not mcap at all")
    with pytest.raises(BagError, match="not an MCAP file"):
        open_bag(junk, warn=False)
    other = tmp_path / "other_storage"
    other.mkdir()
    (other / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": {
        "version": 5, "storage_identifier": "foo", "relative_file_paths": ["x.foo"]}}))
    with pytest.raises(BagError, match="storage 'foo'; only MCAP .* and SQLite"):
        open_bag(other)
    (junk / "junk.mcap").unlink()
    (junk / "junk.db3").write_bytes(b"this is not sqlite either" * 200)
    with pytest.raises(BagError, match="SQLite cannot read .*junk.db3 .*not an SQLite database"):
        open_bag(junk, warn=False)
    plain = tmp_path / "plain.db3"
    sqlite3.connect(plain).execute("CREATE TABLE notes(x TEXT)").connection.commit()
    with pytest.raises(BagError, match="without rosbag2's 'topics' and 'messages' tables "
                                       r"\(it has: notes\)"):
        open_bag(plain)
    both = tmp_path / "both"
    both.mkdir()
    write_humble_db3(both / "a.db3", [], [])
    (both / "b.mcap").write_bytes(b"")
    with pytest.raises(BagError, match="holds both .mcap and .db3"):
        open_bag(both)


def test_missing_topic_names_present_ones(suite_bag: tuple[Path, list]) -> None:
    reader = open_bag(suite_bag[0])
    with pytest.raises(BagError) as err:
        reader.messages(["/joint_states", "/nope"])
    text = str(err.value)
    assert "/nope" in text and "topics present:" in text
    assert "/joint_states (sensor_msgs/msg/JointState, 600 msgs)" in text
    assert "/diagnostics" in text
    assert len(list(reader.messages("joint_states"))) == 600  # relative name resolves


def test_empty_bag(tmp_path: Path) -> None:
    path = tmp_path / "empty"
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        bag.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
    reader, got = read_all(path)
    assert got == []
    assert {t: i.count for t, i in reader.topics.items()} == {"/joint_states": 0,
                                                               "/diagnostics": 0}
    assert reader.report.ok
    # a writer killed before anything reached the disk leaves a 0-byte .mcap
    dead = tmp_path / "dead"
    dead.mkdir()
    (dead / "dead.mcap").write_bytes(b"")
    with pytest.warns(BagWarning, match="0 bytes"):
        reader, got = read_all(dead)
    assert got == [] and reader.topics == {}


def test_metadata_missing_reads_mcap_with_warning(tmp_path: Path,
                                                   suite_bag: tuple[Path, list]) -> None:
    path = tmp_path / "nometa"
    shutil.copytree(suite_bag[0], path)
    (path / "metadata.yaml").unlink()
    with pytest.warns(BagWarning, match="no metadata.yaml"):
        reader, got = read_all(path)
    assert len(got) == TOTAL
    assert reader.topics["/payload/estimate"].count == 6
    assert reader.topics["/payload/estimate"].expected_count is None
    assert reader.topics["/payload/estimate"].qos[0].durability == QosDurability.TRANSIENT_LOCAL
    # the file itself is complete: nothing lost
    assert reader.report.complete and reader.report.lost_bytes == 0


@pytest.mark.parametrize("storage", ["chunked", "rosbags"])
@pytest.mark.parametrize("fraction", [0.002, 0.1, 0.37, 0.5, 0.81, 0.999])
def test_truncated_file_yields_readable_prefix(tmp_path: Path, suite_bag: tuple[Path, list],
                                               storage: str, fraction: float) -> None:
    if storage == "chunked":
        src, written = suite_bag
    else:
        src = tmp_path / "src"
        written = write_suite(src, storage="rosbags")
    data = mcap_file(src).read_bytes()
    cut = max(9, int(len(data) * fraction))
    path = tmp_path / "cut"
    path.mkdir()
    mcap_file(path).write_bytes(data[:cut])
    with pytest.warns(BagWarning, match="truncated"):
        reader, got = read_all(path)
    n = len(got)
    rep = reader.report
    assert not rep.complete
    assert rep.file_bytes == cut and 0 < rep.lost_bytes <= cut
    assert n <= TOTAL
    if fraction >= 0.1:
        assert n > 0
    # what comes back is exactly what was written, for a prefix of the file
    by_key = {(t, s): c for t, s, c in written}
    assert all(by_key[(m.topic, m.log_time_ns)] == m.cdr for m in got)
    assert [m.log_time_ns for m in got] == sorted(m.log_time_ns for m in got)
    # exactly the messages of the chunks that are complete before the cut (counted from the
    # mcap package's index of the intact file), plus some salvaged from the chunk cut in two
    complete = sum(c for start, length, c in chunk_counts(mcap_file(src)) if start + length <= cut)
    cut_chunk = sum(c for start, length, c in chunk_counts(mcap_file(src))
                    if start < cut < start + length)
    assert n - rep.salvaged_messages == complete
    assert 0 <= rep.salvaged_messages <= cut_chunk
    if storage == "chunked" and fraction >= 0.37:
        assert complete >= 0.3 * TOTAL  # many 4 KiB chunks: most of the prefix is whole


def test_corrupt_chunk_is_skipped_and_counted(tmp_path: Path,
                                              suite_bag: tuple[Path, list]) -> None:
    src, written = suite_bag
    data = bytearray(mcap_file(src).read_bytes())
    with mcap_file(src).open("rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    target = chunks[5]
    in_chunk = chunk_counts(mcap_file(src))[5][2]  # messages in that chunk, from its index
    middle = target.chunk_start_offset + target.chunk_length // 2
    data[middle:middle + 4] = bytes(b ^ 0xFF for b in data[middle:middle + 4])
    path = tmp_path / "corrupt"
    path.mkdir()
    (path / "metadata.yaml").write_text((src / "metadata.yaml").read_text().replace(
        "suite.mcap", "corrupt.mcap"))
    mcap_file(path).write_bytes(bytes(data))
    with pytest.warns(BagWarning, match="CRC mismatch"):
        reader, got = read_all(path)
    rep = reader.report
    assert 0 < in_chunk < 200
    assert len(got) == TOTAL - in_chunk
    assert rep.lost_messages == in_chunk
    assert rep.lost_bytes == target.chunk_length
    by_key = {(t, s): c for t, s, c in written}
    assert all(by_key[(m.topic, m.log_time_ns)] == m.cdr for m in got)

    # broken outer framing (the chunk's own length field): resynchronize on the next chunk
    data2 = bytearray(mcap_file(src).read_bytes())
    at = target.chunk_start_offset + 1
    data2[at:at + 8] = (2**40).to_bytes(8, "little")
    mcap_file(path).write_bytes(bytes(data2))
    with pytest.warns(BagWarning, match="resumed at the chunk"):
        reader, got = read_all(path)
    assert len(got) == TOTAL - in_chunk
    assert reader.report.lost_messages == in_chunk


def test_check_types_reports_wrong_types(tmp_path: Path) -> None:
    path = tmp_path / "wrong"
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", "std_msgs/msg/String")
        bag.add_topic("payload/estimate", "geometry_msgs/msg/InertiaStamped")
        bag.write_message("joint_states", 5, T["std_msgs/msg/String"]("not a joint state"))
    reader = open_bag(path)
    problems = reader.check_types(samples.TOPIC_TYPES)
    assert [str(p) for p in problems] == [
        "topic /joint_states: expected sensor_msgs/msg/JointState, found std_msgs/msg/String"]
    assert (problems[0].topic, problems[0].expected, problems[0].found) == (
        "/joint_states", "sensor_msgs/msg/JointState", "std_msgs/msg/String")
    assert len(reader.check_types(samples.TOPIC_TYPES, require_present=True)) == 6
    with pytest.raises(BagError, match="found std_msgs/msg/String"):
        reader.check_types({"joint_states": "sensor_msgs/JointState"}, strict=True)
    assert reader.check_types({"/payload/estimate": "geometry_msgs/InertiaStamped"}) == []


def test_flush_makes_prefix_readable_while_writing(tmp_path: Path) -> None:
    path = tmp_path / "live"
    snap = tmp_path / "snap"
    with BagWriter(path, chunk_size=1 << 20, flush_interval_s=None) as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        for i in range(250):
            bag.write_message("joint_states", i * 10**6, joint_state(i))
        before = mcap_file(path).stat().st_size
        bag.flush()
        snap.mkdir()
        shutil.copy(mcap_file(path), mcap_file(snap))
        for i in range(250, 300):
            bag.write_message("joint_states", i * 10**6, joint_state(i))
    assert before < 100  # only the MCAP header: the 1 MiB chunk was still open
    with pytest.warns(BagWarning):
        _reader, got = read_all(snap)
    assert len(got) == 250
    assert got[-1].decode().position[0] == 0.001 * 249


def readable_copy(src: Path, dst: Path) -> int:
    """Messages readable from a snapshot of the .mcap of a bag that is still being written."""
    shutil.rmtree(dst, ignore_errors=True)
    dst.mkdir()
    shutil.copy(mcap_file(src), mcap_file(dst))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BagWarning)
        return sum(1 for _ in open_bag(dst).messages())


def wait_until(predicate, timeout_s: float = 20.0) -> bool:
    """Poll ``predicate`` until true (guards against a hang; not a speed assertion)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.02)
    return predicate()


def test_flush_thread_writes_the_open_chunk_of_an_idle_writer(tmp_path: Path) -> None:
    path, snap = tmp_path / "idle", tmp_path / "snap"
    with BagWriter(path, chunk_size=1 << 20, flush_interval_s=0.05) as bag:
        bag.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray")
        for i in range(3):
            bag.write_message("/diagnostics", i, diagnostics(i))
        # nothing more is written: only the background flush can get these 3 to the disk
        assert wait_until(lambda: readable_copy(path, snap) == 3)
        bag.write_message("/diagnostics", 3, diagnostics(3))
        assert wait_until(lambda: readable_copy(path, snap) == 4)
    _reader, got = read_all(path)
    assert [m.log_time_ns for m in got] == [0, 1, 2, 3]


def test_split_bag_files_are_merged_in_log_time_order(tmp_path: Path) -> None:
    parts = []
    for k in range(2):
        part = tmp_path / f"part_{k}"
        with BagWriter(part, chunk_size=1024) as bag:
            bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
            for i in range(k, 400, 2):  # the two files interleave in time
                bag.write_message("joint_states", i * 1000, joint_state(i))
        parts.append(mcap_file(part))
    split = tmp_path / "split"
    split.mkdir()
    for k, src in enumerate(parts):
        shutil.copy(src, split / f"split_{k}.mcap")
    with pytest.warns(BagWarning, match="2 .mcap file"):
        reader, got = read_all(split)
    assert [m.log_time_ns for m in got] == [i * 1000 for i in range(400)]
    assert reader.topics["/joint_states"].count == 400


def test_rosbag2_message_compression_is_read(tmp_path: Path) -> None:
    path = tmp_path / "msgzstd"
    writer = Writer(path, version=8, storage_plugin=StoragePlugin.MCAP)
    writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conn = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=TS)
        raws = [bytes(TS.serialize_cdr(joint_state(i), "sensor_msgs/msg/JointState"))
                for i in range(20)]
        for i, raw in enumerate(raws):
            writer.write(conn, i, raw)
    _reader, got = read_all(path)
    assert [m.cdr for m in got] == raws
    # one message's zstd frame damaged: that message is skipped, named, and counted as lost;
    # the others are read (it had raised out of the iteration and lost them all)
    data = bytearray(mcap_file(path).read_bytes())
    frames = [i for i in range(len(data)) if data[i:i + 4] == b"\x28\xb5\x2f\xfd"]
    assert len(frames) == 20
    data[frames[7]:frames[7] + 4] = b"XXXX"
    mcap_file(path).write_bytes(bytes(data))
    reader = open_bag(path)
    with pytest.warns(BagWarning, match=r"1 message\(s\) could not be decompressed.*"
                                        r"/joint_states, log time 7 ns"):
        first = list(reader.messages())
    for got in (first, list(reader.messages())):  # counted and warned once, however often read
        assert [m.cdr for m in got] == raws[:7] + raws[8:]
        assert reader.report.lost_messages == 1 and reader.report.messages == 19
        assert sum("could not be decompressed" in p for p in reader.report.problems) == 1


def test_a_topic_not_stored_as_cdr_is_named(tmp_path: Path) -> None:
    """rosbag2 bags of ROS 2 messages are CDR; a channel in another encoding is reported
    (its bytes would otherwise be decoded as CDR: garbage or an opaque error)."""
    path = tmp_path / "json"
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        bag.write_message("joint_states", 1, joint_state(1))
    meta = (path / "metadata.yaml").read_text()
    assert meta.count("serialization_format: cdr") == 1
    (path / "metadata.yaml").write_text(meta.replace("serialization_format: cdr",
                                                     "serialization_format: json"))
    with pytest.warns(BagWarning, match=r"topic /joint_states is stored as 'json', not CDR"):
        reader = open_bag(path)
    assert reader.topics["/joint_states"].serialization_format == "json"


def test_an_unparseable_schema_is_reported_and_the_default_definition_decodes(
        tmp_path: Path) -> None:
    """rosbags reads "this is not a msg" as a field 'is' of an undefined type 'this': the schema
    is reported and Humble's definition decodes the (standard) bytes."""
    from mcap.writer import Writer as McapWriter

    path = tmp_path / "bad_schema.mcap"
    cdr = bytes(TS.serialize_cdr(joint_state(3), "sensor_msgs/msg/JointState"))
    with path.open("wb") as fh:
        w = McapWriter(fh)
        w.start(profile="ros2", library="test")
        sid = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", b"this is not a msg")
        cid = w.register_channel("/joint_states", "cdr", sid)
        w.add_message(cid, log_time=5, publish_time=5, data=cdr)
        w.finish()
    with pytest.warns(BagWarning, match=r"names undefined type\(s\) sensor_msgs/msg/this"):
        reader, got = read_all(path)
    assert list(got[0].decode().position) == list(joint_state(3).position)
    assert reader.standard_definition("sensor_msgs/msg/JointState")


def test_storage_files_metadata_does_not_list_are_named(tmp_path: Path) -> None:
    path = tmp_path / "bag"
    with BagWriter(path) as bag:
        bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
        bag.write_message("joint_states", 1, joint_state(1))
    shutil.copy(mcap_file(path), path / "stray.mcap")
    with pytest.warns(BagWarning, match=r"does not list: stray.mcap; not read"):
        _reader, got = read_all(path)
    assert len(got) == 1


# -- a writer killed with SIGKILL -------------------------------------------------------------
CHILD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {root!r})
    import numpy as np
    from rosbags.typesys import Stores, get_typestore
    from payload_id.bag.writer import BagWriter
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    bag = BagWriter({path!r}, storage={storage!r}, chunk_size=8192,
                    flush_interval_s={flush_interval_s!r})
    bag.open()
    bag.add_topic("joint_states", "sensor_msgs/msg/JointState")
    i = 0
    while True:
        stamp = i * 1000000
        msg = T["sensor_msgs/msg/JointState"](
            T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](stamp // 10**9,
                                                                      stamp % 10**9), ""),
            ["joint_1"], np.array([0.001 * i]), np.array([1.0]), np.array([2.0]))
        bag.write_message("joint_states", stamp, msg)
        i += 1
        if i % 1000 == 0:
            print(i, flush=True)
            if i >= {stop_after}:
                time.sleep(60)  # stay alive, mid-recording, until killed
""")


def run_and_kill(path: Path, storage: str, stop_after: int,
                 flush_interval_s: float | None = None,
                 before_kill=lambda: True) -> int:
    """Run a recording child process, SIGKILL it once it reported ``stop_after`` messages
    written and ``before_kill()`` holds; returns the last reported count."""
    code = CHILD.format(root=str(ROOT), path=str(path), storage=storage, stop_after=stop_after,
                        flush_interval_s=flush_interval_s)
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    reported = 0
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            reported = int(line)
            if reported >= stop_after:
                break
        assert wait_until(before_kill)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    return reported


posix_only = pytest.mark.skipif(
    not hasattr(signal, "SIGKILL"),
    reason="kills the recorder mid-write with SIGKILL, which this OS does not have (Windows); "
           "Linux, where the suite runs, always has it")


@posix_only
def test_sigkill_leaves_readable_prefix(tmp_path: Path) -> None:
    path = tmp_path / "killed"
    reported = run_and_kill(path, "chunked", 5000)
    assert reported == 5000
    assert not (path / "metadata.yaml").exists()
    with pytest.warns(BagWarning) as record:
        reader, got = read_all(path)
    text = " ".join(str(w.message) for w in record)
    assert "no metadata.yaml" in text and "no MCAP footer" in text
    n = len(got)
    # every complete 8 KiB chunk is on disk: at most one chunk (< 8192/100 msgs) is missing
    assert 5000 - 82 <= n <= 5000
    assert [m.decode().position[0] for m in got] == [0.001 * i for i in range(n)]
    assert reader.topics["/joint_states"].count == n
    assert reader.report.lost_messages is None  # nothing on disk tells how many were sent


@posix_only
def test_sigkill_after_background_flush_loses_nothing(tmp_path: Path) -> None:
    path, snap = tmp_path / "killed_idle", tmp_path / "snap"
    reported = run_and_kill(path, "chunked", 3000, flush_interval_s=0.1,
                            before_kill=lambda: readable_copy(path, snap) == 3000)
    assert reported == 3000
    with pytest.warns(BagWarning, match="no MCAP footer"):
        reader, got = read_all(path)
    assert len(got) == 3000 and reader.report.lost_bytes == 0
    assert got[-1].decode().position[0] == 0.001 * 2999


@posix_only
def test_sigkill_with_rosbags_storage_loses_its_open_chunk(tmp_path: Path) -> None:
    """rosbags' own MCAP storage writes nothing until its 1 MiB chunk is full (measured: 9113
    such JointState messages); this is why BagWriter defaults to the chunked storage."""
    path = tmp_path / "killed_rosbags"
    run_and_kill(path, "rosbags", 5000)
    assert mcap_file(path).stat().st_size == 0
    with pytest.warns(BagWarning, match="0 bytes"):
        _reader, got = read_all(path)
    assert got == []
