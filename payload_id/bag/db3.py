"""One file of rosbag2's SQLite storage (``.db3``), read with Python's ``sqlite3``.

The layout is that of Humble's ``rosbag2_storage_default_plugins`` sqlite_storage.cpp
(``initialize``): tables ``topics`` (id, name, type, serialization_format,
offered_qos_profiles; the QoS column from schema version 2 on) and ``messages`` (id, topic_id,
timestamp, data) with an index on timestamp; Jazzy adds ``message_definitions`` (topic_type,
encoding, encoded_message_definition), used when present. Messages come in (timestamp, row id)
order, the order ``ros2 bag play`` plays a file (``prepare_for_reading``).

The file is opened read-only and, when no write-ahead log or journal lies beside it, as
immutable: SQLite then creates no ``-shm``/``-wal`` file beside the recording and needs no
write access to its directory. A bag whose recorder was killed in WAL mode (the ``resilient``
storage preset) leaves a ``-wal`` file holding the last transactions: it is read through it
(SQLite needs to create a ``-shm`` file beside it). A file that a recorder is still writing
(without a log) is read as it stands; pages it rewrites meanwhile show as damage (below). A hot
rollback journal (a recorder killed
inside a transaction with ``journal_mode`` DELETE, TRUNCATE or PERSIST; Humble's default keeps
the journal in memory) must be rolled back first, which needs write access: that is an error
saying how.

Damage is met where it is: the scan when opening counts the messages through the table; a
read in timestamp order that fails (a damaged index page, a damaged overflow page of a large
message) goes on in row order from where it stopped, fetching every remaining message by its
row id and skipping only those that cannot be read. Every such event is reported through the
``problem`` callback, and the reader compares what it read with the scan's counts, so nothing
is dropped silently.
"""
from __future__ import annotations

import sqlite3
from array import array
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from payload_id.bag.writer import BagError

#: SQLite integers are signed 64-bit
SQLITE_INT_MAX = 2**63 - 1

#: problem(text): a read problem met while iterating (the caller reports it once)
ProblemSink = Callable[[str], None]


@dataclass(frozen=True)
class Db3Topic:
    """One row of ``topics``; ``definition``: (encoding, text) from ``message_definitions``
    (Jazzy on), ``None`` when the file carries none (Humble)."""

    id: int
    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: str
    definition: tuple[str, str] | None = None


@dataclass
class Db3Scan:
    """What opening the file found: ``counts`` per topic id (through the table), ``complete``
    (False: SQLite could not count the table whole; ``counts`` then holds the rows before the
    damage), the problems met."""

    topics: list[Db3Topic] = field(default_factory=list)
    counts: dict[int, int] = field(default_factory=dict)
    complete: bool = True
    problems: list[str] = field(default_factory=list)


class Db3File:
    """A ``.db3`` file opened for reading (see the module docstring); ``size``: bytes of the
    file and of its write-ahead log."""

    def __init__(self, path: Path) -> None:
        self.path = path
        wal = path.with_name(path.name + "-wal")
        journal = path.with_name(path.name + "-journal")
        if _hot_journal(journal):
            raise BagError(
                f"{path} has a hot rollback journal ({journal.name}): its recorder stopped "
                "inside a transaction, which SQLite rolls back before the file can be read, "
                f"and that needs write access. Copy {path.name} and {journal.name} together "
                "into a writable directory, open the copy once read-write (python3 -c \"import "
                f"sqlite3; sqlite3.connect('{path.name}').execute('PRAGMA quick_check')\"), "
                "then read the copy")
        self.uses_wal = wal.exists() and wal.stat().st_size > 0
        self.size = path.stat().st_size + (wal.stat().st_size if self.uses_wal else 0)
        mode = "mode=ro" if self.uses_wal else "mode=ro&immutable=1"
        try:
            self.db = sqlite3.connect(f"{path.resolve().as_uri()}?{mode}", uri=True,
                                      check_same_thread=False)
        except sqlite3.Error as exc:
            raise BagError(f"cannot open {path} as an SQLite database: {exc}") from None
        self.scan = Db3Scan()

    def close(self) -> None:
        self.db.close()

    # -- opening ---------------------------------------------------------------------------
    def run_scan(self) -> Db3Scan:
        s = self.scan
        try:
            tables = {row[0] for row in self.db.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table'")}
        except sqlite3.DatabaseError as exc:
            if self.uses_wal:
                raise BagError(
                    f"SQLite cannot read {self.path} through its write-ahead log "
                    f"({self.path.name}-wal; {exc}): reading it needs a {self.path.name}-shm "
                    "file beside it, so a bag on a read-only file system must be copied to a "
                    "writable directory first") from None
            raise BagError(f"SQLite cannot read {self.path} ({exc}): not an SQLite database, "
                           "or damaged where it lists its tables") from None
        if not {"topics", "messages"} <= tables:
            raise BagError(f"{self.path} is an SQLite database without rosbag2's 'topics' and "
                           f"'messages' tables (it has: {', '.join(sorted(tables)) or 'none'})")
        try:
            s.topics = self._read_topics("message_definitions" in tables)
        except sqlite3.DatabaseError as exc:
            raise BagError(f"SQLite cannot read the topics of {self.path} ({exc})") from None
        try:
            for topic_id, n in self.db.execute(
                    "SELECT topic_id, COUNT(*) FROM messages GROUP BY topic_id"):
                s.counts[topic_id] = n
        except sqlite3.DatabaseError as exc:
            s.complete = False
            s.counts = self._count_readable()
            s.problems.append(f"{self.path.name}: SQLite cannot read the file whole ({exc}); "
                              f"{sum(s.counts.values())} message(s) readable before the "
                              "damage, in row order, are given")
        return s

    def _read_topics(self, with_definitions: bool) -> list[Db3Topic]:
        definitions: dict[str, tuple[str, str]] = {}
        if with_definitions:
            for msgtype, encoding, text in self.db.execute(
                    "SELECT topic_type, encoding, encoded_message_definition "
                    "FROM message_definitions ORDER BY id"):
                definitions.setdefault(str(msgtype), (str(encoding), str(text)))
        columns = {row[1] for row in self.db.execute("PRAGMA table_info(topics)")}
        qos = "offered_qos_profiles" if "offered_qos_profiles" in columns else "''"
        return [Db3Topic(int(tid), str(name), str(msgtype), str(fmt), str(profiles or ""),
                         definitions.get(str(msgtype)))
                for tid, name, msgtype, fmt, profiles in self.db.execute(
                    f"SELECT id, name, type, serialization_format, {qos} FROM topics "
                    "ORDER BY id")]

    def _count_readable(self) -> dict[int, int]:
        """Messages per topic id that the table itself yields, in row order, up to the first
        unreadable page (the timestamp index is not used: it may be what is damaged)."""
        counts: dict[int, int] = defaultdict(int)
        try:
            for (topic_id,) in self.db.execute("SELECT topic_id FROM messages NOT INDEXED"):
                counts[topic_id] += 1
        except sqlite3.DatabaseError:
            pass
        return dict(counts)

    # -- reading ---------------------------------------------------------------------------
    def rows(self, topic_ids: set[int] | None, lo: int, hi: int, problem: ProblemSink
             ) -> Iterator[tuple[int, int, int, bytes]]:
        """(timestamp [ns], row id, topic id, data) with lo <= timestamp < hi, in (timestamp,
        row id) order; ``topic_ids`` None: all. Streams through the timestamp index; after a
        read error, or on a file whose scan was not complete, the rest comes in row order by
        row id (:meth:`_salvage`)."""
        where = "timestamp >= ? AND timestamp < ?"
        args: list[int] = [max(lo, -SQLITE_INT_MAX - 1), min(hi, SQLITE_INT_MAX)]
        if topic_ids is not None:
            where += f" AND topic_id IN ({', '.join('?' * len(topic_ids))})"
            args += sorted(topic_ids)
        after: tuple[int, int] | None = None
        if self.scan.complete:
            try:
                for row in self.db.execute(f"SELECT timestamp, id, topic_id, data FROM messages "
                                           f"WHERE {where} ORDER BY timestamp, id", args):
                    after = (row[0], row[1])
                    yield row
                return
            except sqlite3.DatabaseError as exc:
                at = "at its start" if after is None else f"after log time {after[0]} ns"
                problem(f"{self.path.name}: reading in log-time order failed {at} ({exc}); "
                        "the rest is read in row order")
        yield from self._salvage(where, args, after, problem)

    def _salvage(self, where: str, args: list[int], after: tuple[int, int] | None,
                 problem: ProblemSink) -> Iterator[tuple[int, int, int, bytes]]:
        """The rows after ``after`` (timestamp, row id), found by walking the table itself
        (keys only, so memory is 16 bytes per message) and fetched one by one by row id."""
        stamps = array("q")
        ids = array("q")
        try:
            for t, rid in self.db.execute(f"SELECT timestamp, id FROM messages NOT INDEXED "
                                          f"WHERE {where}", args):
                stamps.append(t)
                ids.append(rid)
        except sqlite3.DatabaseError as exc:
            if self.scan.complete:  # an incomplete scan already said where the table ends
                problem(f"{self.path.name}: the messages table is unreadable after row "
                        f"{max(ids, default=0)} ({exc}); later messages are lost")
        t_arr = np.frombuffer(stamps, dtype=np.int64) if stamps else np.zeros(0, np.int64)
        id_arr = np.frombuffer(ids, dtype=np.int64) if ids else np.zeros(0, np.int64)
        del stamps, ids
        if after is not None:
            keep = (t_arr > after[0]) | ((t_arr == after[0]) & (id_arr > after[1]))
            t_arr, id_arr = t_arr[keep], id_arr[keep]
        order = np.lexsort((id_arr, t_arr))
        failed: list[int] = []
        first_error = ""
        for k in order:
            rid = int(id_arr[k])
            try:
                got = self.db.execute("SELECT topic_id, data FROM messages WHERE id = ?",
                                      (rid,)).fetchone()
            except sqlite3.DatabaseError as exc:
                failed.append(rid)
                first_error = first_error or str(exc)
                continue
            if got is not None:
                yield int(t_arr[k]), rid, got[0], got[1]
        if failed:
            problem(f"{self.path.name}: {len(failed)} message(s) unreadable and skipped (rows "
                    f"{_ranges(failed)}; {first_error})")


def _hot_journal(path: Path) -> bool:
    """Whether SQLite would roll ``path`` (a rollback journal) back: it exists and its first
    byte is not zero (SQLite's own test, pager.c hasHotJournal; a journal whose header is
    zeroed, as PERSIST leaves it after a commit, is not hot)."""
    try:
        with path.open("rb") as fh:
            return fh.read(1) not in (b"", b"\0")
    except OSError:
        return False


def _ranges(ids: list[int], most: int = 4) -> str:
    """'3, 7-9, 12' for the sorted ids (the first ``most`` runs, then '...')."""
    runs: list[list[int]] = []
    for i in sorted(ids):
        if runs and i == runs[-1][1] + 1:
            runs[-1][1] = i
        else:
            runs.append([i, i])
    text = [f"{a}" if a == b else f"{a}-{b}" for a, b in runs[:most]]
    return ", ".join(text) + (", ..." if len(runs) > most else "")
