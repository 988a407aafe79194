"""Write rosbag2 SQLite bags (``.db3``) as ROS 2 Humble's ``ros2 bag record`` lays them out (a
helper for the tests).

The tables are those of Humble's ``rosbag2_storage_default_plugins`` sqlite_storage.cpp
(``SqliteStorage::initialize``, schema version 3): ``schema``, ``metadata``, ``topics``
(without Jazzy's ``type_description_hash``), ``messages`` and the timestamp index; no
``message_definitions`` (Humble's SQLite bags carry no types). Written with Python's
``sqlite3`` alone, independent of the reader under test and of rosbags.
"""
from __future__ import annotations

import sqlite3
from collections.abc import Iterable
from pathlib import Path

import yaml

HUMBLE_TABLES = (
    "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY,ros_distro TEXT NOT NULL);",
    "CREATE TABLE metadata(id INTEGER PRIMARY KEY,metadata_version INTEGER NOT NULL,"
    "metadata TEXT NOT NULL);",
    "CREATE TABLE topics(id INTEGER PRIMARY KEY,name TEXT NOT NULL,type TEXT NOT NULL,"
    "serialization_format TEXT NOT NULL,offered_qos_profiles TEXT NOT NULL);",
    "CREATE TABLE messages(id INTEGER PRIMARY KEY,topic_id INTEGER NOT NULL,"
    "timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
    "CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
)


def write_humble_db3(path: Path, topics: Iterable[tuple[str, str, str]],
                     rows: Iterable[tuple[str, int, bytes]]) -> Path:
    """``path`` (a new ``.db3`` file): ``topics`` (name, type, offered_qos_profiles YAML text)
    get ids 1, 2, ... in order; ``rows`` (topic, log time [ns], CDR) are inserted in the given
    order, as the recorder receives them."""
    db = sqlite3.connect(path)
    try:
        for stmt in HUMBLE_TABLES:
            db.execute(stmt)
        db.execute("INSERT INTO schema (schema_version, ros_distro) VALUES (3, 'humble')")
        ids = {}
        for name, msgtype, qos in topics:
            cur = db.execute("INSERT INTO topics (name, type, serialization_format, "
                             "offered_qos_profiles) VALUES (?, ?, 'cdr', ?)", (name, msgtype, qos))
            ids[name] = cur.lastrowid
        db.executemany("INSERT INTO messages (timestamp, topic_id, data) VALUES (?, ?, ?)",
                       ((t, ids[topic], cdr) for topic, t, cdr in rows))
        db.commit()
    finally:
        db.close()
    return path


def mcap_bag_as_db3(src, dst: Path) -> Path:
    """The bag ``src`` (an open :class:`payload_id.bag.reader.BagReader` of an MCAP bag)
    copied into a Humble SQLite bag ``dst`` (a new directory): the same messages, log times and
    QoS, and src's metadata.yaml with the storage entries changed, as ``ros2 bag convert``
    would leave it."""
    dst.mkdir()
    db3 = dst / f"{dst.name}_0.db3"
    qos = {item["topic_metadata"]["name"]: item["topic_metadata"]["offered_qos_profiles"]
           for item in src.metadata["topics_with_message_count"]}
    topics = [(t.name, t.msgtype, qos[t.name]) for t in src.topics.values()]
    write_humble_db3(db3, topics, ((m.topic, m.log_time_ns, m.cdr) for m in src.messages()))
    meta = dict(src.metadata)
    meta["storage_identifier"] = "sqlite3"
    meta["relative_file_paths"] = [db3.name]
    meta["files"] = [{**f, "path": db3.name} for f in meta.get("files", [])]
    (dst / "metadata.yaml").write_text(
        yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
    return dst
