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


def humble_metadata(files: list[str], topics: Iterable[tuple[str, str, str]],
                    rows: list[tuple[str, int, bytes]]) -> dict:
    """metadata.yaml of Humble's rosbag2 (``BagMetadata``, version 5, bag_metadata.hpp) for
    an SQLite bag of one file holding ``rows``."""
    stamps = [t for _, t, _ in rows]
    start, duration = min(stamps), max(stamps) - min(stamps)
    counts: dict[str, int] = {}
    for topic, _, _ in rows:
        counts[topic] = counts.get(topic, 0) + 1
    return {"rosbag2_bagfile_information": {
        "version": 5, "storage_identifier": "sqlite3", "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start}, "message_count": len(rows),
        "topics_with_message_count": [
            {"topic_metadata": {"name": n, "type": t, "serialization_format": "cdr",
                                "offered_qos_profiles": q}, "message_count": counts.get(n, 0)}
            for n, t, q in topics],
        "compression_format": "", "compression_mode": "", "relative_file_paths": files,
        "files": [{"path": files[0], "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": len(rows)}]}}


def mcap_bag_as_db3(src, dst: Path) -> Path:
    """The bag ``src`` (an open :class:`payload_id.bag.reader.BagReader` of an MCAP bag)
    copied into a Humble SQLite bag ``dst`` (a new directory, ``<name>_0.db3`` and Humble's
    version-5 metadata.yaml): the same messages, log times and QoS profiles, inserted in
    log-time order as the recorder received them."""
    dst.mkdir()
    db3 = dst / f"{dst.name}_0.db3"
    qos = {item["topic_metadata"]["name"]: item["topic_metadata"]["offered_qos_profiles"]
           for item in src.metadata["topics_with_message_count"]}
    topics = [(t.name, t.msgtype, qos[t.name]) for t in src.topics.values()]
    rows = [(m.topic, m.log_time_ns, m.cdr) for m in src.messages()]
    write_humble_db3(db3, topics, rows)
    (dst / "metadata.yaml").write_text(yaml.safe_dump(
        humble_metadata([db3.name], topics, rows), sort_keys=False))
    return dst
