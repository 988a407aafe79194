"""Read rosbag2 bags (MCAP, or SQLite), including the damaged ones a crash leaves behind.

:func:`open_bag` accepts a bag directory (``metadata.yaml`` + ``.mcap`` files), a directory with
only ``.mcap`` files (the writer died before writing ``metadata.yaml``) or a single ``.mcap``
file; the same for rosbag2's SQLite storage (``.db3`` files, ``storage_identifier: sqlite3``,
the default of ``ros2 bag record`` on Humble), which is read with Python's ``sqlite3``.
:meth:`BagReader.messages` yields :class:`BagMessage` (topic, type, log time [ns], raw CDR
bytes) in log-time order across all files.

Why not rosbags' or mcap's readers: rosbags' MCAP reader refuses a file without its footer
("File end magic is invalid"), which is every file of a writer killed with SIGKILL, and the
``mcap`` package's readers raise ``EndOfFile`` at the cut (the non-seeking reader, in log-time
order, raises before yielding anything). This reader walks the record framing itself
(opcode + uint64 length, MCAP spec) with mmap, and uses the ``mcap`` package's record classes
to decode schema, channel and message records. It keeps what can be verified, skips what
cannot, and accounts for it in :class:`ReadReport`:

- truncated file (cut mid-record or mid-chunk, no summary/footer): every complete chunk before
  the cut is read; complete records at the start of the cut chunk are salvaged;
- corrupt chunk (CRC mismatch, bad compression data, broken record framing): the chunk is
  skipped (records before the break are salvaged only when the chunk carries no CRC), the
  number of lost messages is taken from the chunk's message-index records, and the reader
  resynchronizes on the next plausible chunk header if the outer framing itself is broken;
- every problem is listed in :attr:`BagReader.report` and announced once with
  :func:`warnings.warn` (category :class:`BagWarning`) when the bag is opened.

A ``.db3`` file is read by :mod:`payload_id.bag.db3` as rosbag2's SQLite storage lays it out
(Humble's sqlite_storage.cpp; Jazzy's ``message_definitions`` give the bag's own types): a file
SQLite cannot read at all, or one with a hot rollback journal, is an error; damage met while
reading (a broken index or page) is a :class:`BagWarning` and a problem in the report, the
read goes on past it, and the messages the scan counted but could not be read are counted
lost.

Without a CRC (rosbags' own MCAP writer stores CRC 0) a flipped byte inside a message payload
cannot be detected; files written by :class:`payload_id.bag.writer.BagWriter` (chunked
storage) carry CRC-32 per chunk.
"""
from __future__ import annotations

import heapq
import mmap
import os
import re
import struct
import warnings
import zlib
from collections import defaultdict
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from types import TracebackType
from typing import Any, Callable

import yaml
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile
from mcap.records import Channel, Message, Schema
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from payload_id.bag.db3 import SQLITE_INT_MAX as _SQLITE_INT_MAX
from payload_id.bag.db3 import Db3File
from payload_id.bag.writer import BagError, absolute_topic, cdr_header_ok

__all__ = [
    "BagError",
    "BagMessage",
    "BagReader",
    "BagWarning",
    "ReadReport",
    "TopicInfo",
    "TypeMismatch",
    "open_bag",
]

MAGIC = b"\x89MCAP0\r\n"
_OP_HEADER, _OP_FOOTER, _OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE = 0x01, 0x02, 0x03, 0x04, 0x05
_OP_CHUNK, _OP_MESSAGE_INDEX, _OP_STATISTICS = 0x06, 0x07, 0x0B
_KNOWN_OPS = set(range(0x01, 0x10))
_COMPRESSIONS = ("", "zstd", "lz4")
_CHUNK_FIXED = struct.Struct("<QQQII")  # start, end, uncompressed size, crc, len(compression)


class BagWarning(UserWarning):
    """A bag was read only in part, or its metadata disagrees with its storage."""


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag.

    ``count``: messages that can be read from the storage; ``expected_count``: what
    metadata.yaml says was recorded (``None`` without metadata.yaml). ``qos``: offered QoS
    profiles (rosbags ``Qos``), from metadata.yaml or else the MCAP channel metadata.
    """

    name: str
    msgtype: str
    count: int
    qos: tuple[Qos, ...] = ()
    expected_count: int | None = None
    serialization_format: str = "cdr"


@dataclass(frozen=True)
class BagMessage:
    """One stored message: ``log_time_ns`` [ns] and its serialized CDR bytes (with the 4-byte
    encapsulation header), exactly as they were written."""

    topic: str
    msgtype: str
    log_time_ns: int
    cdr: bytes = field(repr=False)
    _decoder: Callable[[bytes, str], Any] | None = field(default=None, repr=False, compare=False)

    def decode(self) -> Any:
        """Deserialize into a rosbags message object (types from the bag's own schemas, else
        ROS 2 Humble's definitions)."""
        if self._decoder is None:
            store = get_typestore(Stores.ROS2_HUMBLE)
            return store.deserialize_cdr(self.cdr, self.msgtype)
        return self._decoder(self.cdr, self.msgtype)


@dataclass(frozen=True)
class TypeMismatch:
    """A topic whose stored type is not the expected one (``found`` None: topic absent)."""

    topic: str
    expected: str
    found: str | None

    def __str__(self) -> str:
        found = self.found if self.found is not None else "no such topic in the bag"
        return f"topic {self.topic}: expected {self.expected}, found {found}"


@dataclass
class ReadReport:
    """What could and could not be read.

    ``file_bytes``: size of all storage files; ``valid_bytes``: bytes in records that were read
    and verified whole (a salvaged partial chunk counts as lost); ``salvaged_messages``:
    messages recovered from a truncated or unverifiable chunk; ``lost_messages``: messages
    known to be unreadable (from message indexes of skipped chunks, or metadata.yaml counts),
    ``None`` when nothing tells; ``complete``: every file ended with a valid footer (an MCAP
    file) or was read whole by SQLite (a ``.db3`` file).
    """

    file_bytes: int = 0
    valid_bytes: int = 0
    messages: int = 0
    salvaged_messages: int = 0
    lost_messages: int | None = None
    complete: bool = True
    problems: list[str] = field(default_factory=list)

    #: False when a damaged SQLite file is part of the bag: SQLite does not say which of its
    #: pages it could not read, so the unreadable bytes are unknown
    bytes_known: bool = True

    @property
    def lost_bytes(self) -> int | None:
        """Bytes of the storage files that yielded nothing verified (``None``: unknown)."""
        return self.file_bytes - self.valid_bytes if self.bytes_known else None

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        lost = "unknown" if self.lost_messages is None else str(self.lost_messages)
        lost_bytes = (f"{self.lost_bytes} of {self.file_bytes}" if self.bytes_known
                      else f"an unknown number of the {self.file_bytes}")
        head = (f"{self.messages} messages readable ({self.salvaged_messages} salvaged), "
                f"{lost_bytes} bytes unreadable, "
                f"messages known lost: {lost}")
        return head + "".join(f"\n  - {p}" for p in self.problems)


# -- low level: one MCAP file ------------------------------------------------------------------
class _Corrupt(Exception):
    pass


@dataclass
class _ChunkRef:
    file: int
    offset: int  # of the chunk record (opcode byte)
    start_ns: int
    end_ns: int
    partial: bool = False
    inner_limit: int | None = None  # parse only this many uncompressed bytes (salvage)


@dataclass
class _FileScan:
    path: Path
    size: int = 0
    valid: int = 0
    complete: bool = False
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=lambda: defaultdict(int))
    chunks: list[_ChunkRef] = field(default_factory=list)
    loose: list[tuple[int, int]] = field(default_factory=list)  # (offset, log_time) top level
    salvaged: int = 0
    lost_messages: int = 0
    stats_message_count: int | None = None
    problems: list[str] = field(default_factory=list)
    bytes_known: bool = True  # False: a damaged .db3 file (see ReadReport.bytes_known)


def _decompress(compression: str, data: bytes, size: int | None) -> bytes:
    """Whole chunk when ``size`` is given (checked), else as much as a truncated stream holds."""
    if compression == "":
        out = data
    elif compression == "zstd":
        import zstandard

        if size is not None:
            out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        else:
            out = zstandard.ZstdDecompressor().decompressobj().decompress(data)
    elif compression == "lz4":
        import lz4.frame

        if size is not None:
            out = lz4.frame.decompress(data)
        else:
            out = lz4.frame.LZ4FrameDecompressor().decompress(data)
    else:
        raise _Corrupt(f"unsupported chunk compression {compression!r}")
    if size is not None and len(out) != size:
        raise _Corrupt(f"chunk decompressed to {len(out)} bytes, header says {size}")
    return out


_RECORD_HEAD = struct.Struct("<BQ")     # opcode, record length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


def _parse_records(data: bytes, limit: int | None = None, *, index_only: bool = False,
                   channels: set[int] | None = None
                   ) -> tuple[list[Any], int, str | None]:
    """Parse the records inside a chunk; returns (records, bytes parsed, error or None).

    Message records are read with one precompiled struct (the MCAP message layout: channel id
    u16, sequence u32, log time u64, publish time u64, data); schema and channel records (a few
    per file) with the ``mcap`` package's record classes. ``index_only``: a message becomes the
    tuple ``(channel_id, log_time)`` (the index pass needs no payload); ``channels``: messages
    on other channel ids are framed and checked but not returned."""
    end = len(data) if limit is None else min(limit, len(data))
    out: list[Any] = []
    append = out.append
    head = _RECORD_HEAD.unpack_from
    msg_head = _MESSAGE_HEAD.unpack_from
    good = 0
    while good < end:
        if end - good < 9:
            return out, good, f"{end - good} stray bytes at the end"
        opcode, length = head(data, good)
        nxt = good + 9 + length
        if nxt > end:
            return out, good, (f"record (opcode 0x{opcode:02x}) of {length} bytes at "
                               f"{good} runs past the {end} bytes available")
        if opcode == _OP_MESSAGE:
            if length < 22:
                return out, good, f"message record of {length} bytes (< 22) at {good}"
            channel_id, sequence, log_time, publish_time = msg_head(data, good + 9)
            if channels is None or channel_id in channels:
                if index_only:
                    append((channel_id, log_time))
                else:
                    append(Message(channel_id=channel_id, log_time=log_time,
                                   data=data[good + 31:nxt], publish_time=publish_time,
                                   sequence=sequence))
        elif opcode == _OP_SCHEMA or opcode == _OP_CHANNEL:
            stream = ReadDataStream(BytesIO(data[good + 9:end]))
            try:
                rec = Schema.read(stream) if opcode == _OP_SCHEMA else Channel.read(stream)
            except (EndOfFile, struct.error, UnicodeDecodeError, ValueError) as exc:
                return out, good, f"unparseable record at {good}: {exc!r}"
            if stream.count != length:
                return out, good, f"record (opcode 0x{opcode:02x}) at {good} has broken fields"
            append(rec)
        good = nxt
    return out, good, None


def _chunk_header(buf: Any, pos: int, size: int) -> tuple[int, int, int, int, str, int, int]:
    """Parse a chunk record header at ``pos`` (opcode byte): returns (record length, start,
    end, uncompressed size, crc, compression, data offset); raises _Corrupt if inconsistent."""
    if size - pos < 9 + _CHUNK_FIXED.size:
        raise _Corrupt("chunk header cut off")
    (length,) = struct.unpack_from("<Q", buf, pos + 1)
    start, end, usize, crc, clen = _CHUNK_FIXED.unpack_from(buf, pos + 9)
    if clen > 8:
        raise _Corrupt(f"chunk compression name of {clen} bytes")
    p = pos + 9 + _CHUNK_FIXED.size
    if size - p < clen + 8:
        raise _Corrupt("chunk header cut off")
    try:
        comp = bytes(buf[p:p + clen]).decode()
    except UnicodeDecodeError:
        raise _Corrupt("chunk compression name is not text") from None
    if comp not in _COMPRESSIONS:
        raise _Corrupt(f"unknown chunk compression {comp!r}")
    (csize,) = struct.unpack_from("<Q", buf, p + clen)
    if _CHUNK_FIXED.size + clen + 8 + csize != length:
        raise _Corrupt(f"chunk record length {length} does not match its data size {csize}")
    if start > end or usize > 2**40:
        raise _Corrupt("chunk time range or size is implausible")
    return length, start, end, usize, crc, comp, p + clen + 8


class _McapFile:
    """Scans one MCAP file once (index pass) and loads chunks on demand."""

    def __init__(self, index: int, path: Path) -> None:
        self.index = index
        self.path = path
        self.scan = _FileScan(path)
        with path.open("rb") as fh:  # the mmap keeps its own handle
            self.size = os.fstat(fh.fileno()).st_size
            self.buf: Any = (mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ)
                             if self.size else b"")
        self.scan.size = self.size

    def close(self) -> None:
        if isinstance(self.buf, mmap.mmap):
            self.buf.close()

    # -- index pass --------------------------------------------------------------------------
    def run_scan(self) -> _FileScan:
        s, buf, size = self.scan, self.buf, self.size
        if size == 0:
            s.complete = False
            s.problems.append(f"{self.path.name}: file is empty (0 bytes); nothing was flushed "
                              "before the writer stopped")
            return s
        if bytes(buf[:min(8, size)]) != MAGIC[:min(8, size)]:
            raise BagError(f"{self.path} is not an MCAP file (its first bytes are "
                           f"{bytes(buf[:8])!r}, expected {MAGIC!r})")
        if size < 8:
            s.problems.append(f"{self.path.name}: file ends inside the MCAP magic ({size} bytes)")
            return s
        pos = 8
        s.valid = 8
        pending_lost: list[int] | None = None  # counts message indexes after a skipped chunk
        while True:
            if pos == size:
                s.problems.append(f"{self.path.name}: truncated at byte {size}: no MCAP footer "
                                  "(the writer did not finish; summary and index missing)")
                break
            if size - pos < 9:
                s.problems.append(f"{self.path.name}: truncated inside a record header at byte "
                                  f"{pos} of {size}")
                break
            opcode = buf[pos]
            (length,) = struct.unpack_from("<Q", buf, pos + 1)
            end = pos + 9 + length
            if opcode not in _KNOWN_OPS and opcode < 0x80:
                pos = self._resync(pos, f"invalid record opcode 0x{opcode:02x}")
                if pos < 0:
                    break
                continue
            if end > size:
                # A record running past the end is a cut file, unless its header is corrupt
                # (a chunk whose length disagrees with its data size, or any record followed by
                # an intact chunk): then skip to that chunk.
                if opcode == _OP_CHUNK:
                    corrupt = not self._consistent_cut_chunk(pos)
                else:
                    corrupt = self._find_chunk(pos + 1) >= 0
                if corrupt:
                    pos = self._resync(pos, f"record (opcode 0x{opcode:02x}) claims "
                                            f"{9 + length} bytes")
                    if pos < 0:
                        break
                    continue
                if opcode == _OP_CHUNK:
                    self._salvage_partial_chunk(pos)
                s.problems.append(
                    f"{self.path.name}: truncated at byte {size}: record (opcode 0x{opcode:02x})"
                    f" at byte {pos} needs {9 + length} bytes, only {size - pos} present")
                break
            if opcode != _OP_MESSAGE_INDEX and pending_lost is not None:
                s.lost_messages += max(pending_lost[0], 0)
                pending_lost = None
            if opcode == _OP_CHUNK:
                try:
                    ok = self._scan_chunk(pos)
                except _Corrupt as exc:
                    pos = self._resync(pos, f"broken chunk header ({exc})")
                    if pos < 0:
                        break
                    continue
                if not ok[0]:
                    pending_lost = [-ok[1]]  # salvaged messages are not lost
                else:
                    s.valid += 9 + length
            elif opcode == _OP_MESSAGE_INDEX:
                if pending_lost is not None and length >= 6:
                    (rec_len,) = struct.unpack_from("<I", buf, pos + 11)
                    pending_lost[0] += rec_len // 16
                s.valid += 9 + length
            elif opcode == _OP_FOOTER:
                s.valid += 9 + length
                if bytes(buf[end:end + 8]) == MAGIC:
                    s.valid += 8
                    s.complete = True
                    if end + 8 != size:
                        s.problems.append(f"{self.path.name}: {size - end - 8} bytes after the "
                                          "closing magic ignored")
                else:
                    s.problems.append(f"{self.path.name}: footer not followed by the MCAP magic")
                break
            else:
                try:
                    self._scan_top_record(opcode, pos, length)
                except _Corrupt as exc:
                    pos = self._resync(pos, str(exc))
                    if pos < 0:
                        break
                    continue
                s.valid += 9 + length
            pos = end
        if pending_lost is not None:
            s.lost_messages += max(pending_lost[0], 0)
        return s

    def _scan_top_record(self, opcode: int, pos: int, length: int) -> None:
        s = self.scan
        body = bytes(self.buf[pos + 9:pos + 9 + length])
        if opcode in (_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE):
            recs, good, err = _parse_records(bytes(self.buf[pos:pos + 9 + length]))
            if err is not None or not recs:
                raise _Corrupt(f"top-level record at byte {pos}: {err}")
            rec = recs[0]
            if isinstance(rec, Schema):
                s.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                s.channels[rec.id] = rec
            else:
                ch = s.channels.get(rec.channel_id)
                if ch is None or (ch.message_encoding == "cdr" and not cdr_header_ok(rec.data)):
                    raise _Corrupt(f"top-level message record at byte {pos} has an unknown "
                                   "channel or no CDR header")
                s.loose.append((pos, rec.log_time))
                s.counts[rec.channel_id] += 1
        elif opcode == _OP_STATISTICS and length >= 8:
            (s.stats_message_count,) = struct.unpack_from("<Q", body, 0)

    def _register(self, recs: list[Any], ref: _ChunkRef) -> int:
        """Schemas, channels and the (channel_id, log_time) of every message of one chunk."""
        s = self.scan
        times = []
        counts = s.counts
        for rec in recs:
            if type(rec) is tuple:
                counts[rec[0]] += 1
                times.append(rec[1])
            elif isinstance(rec, Schema):
                s.schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                s.channels[rec.id] = rec
            else:  # a Message record
                counts[rec.channel_id] += 1
                times.append(rec.log_time)
        if times:
            ref.start_ns, ref.end_ns = min(times), max(times)
            s.chunks.append(ref)
        return len(times)

    def _scan_chunk(self, pos: int) -> tuple[bool, int]:
        """Index one complete chunk record; returns (verified, salvaged message count)."""
        s = self.scan
        length, start, end, usize, crc, comp, data_at = _chunk_header(self.buf, pos, self.size)
        data = bytes(self.buf[data_at:pos + 9 + length])
        where = f"{self.path.name}: chunk at byte {pos}"
        try:
            raw = _decompress(comp, data, usize)
        except Exception as exc:  # zstd/lz4 raise their own error types
            s.problems.append(f"{where} skipped: cannot decompress ({exc})")
            return False, 0
        if crc and zlib.crc32(raw) != crc:
            s.problems.append(f"{where} skipped: CRC mismatch (data corrupted)")
            return False, 0
        recs, good, err = _parse_records(raw, index_only=True)
        ref = _ChunkRef(self.index, pos, start, end)
        if err is None:
            self._register(recs, ref)
            return True, 0
        if crc:
            s.problems.append(f"{where} skipped: {err}")
            return False, 0
        ref.inner_limit, ref.partial = good, True
        n = self._register(recs, ref)
        s.salvaged += n
        s.problems.append(f"{where} is corrupt ({err}); {n} messages before the damage salvaged "
                          "(chunk has no CRC, they are unverified)")
        return False, n

    def _salvage_partial_chunk(self, pos: int) -> None:
        s = self.scan
        try:
            length, start, end, usize, crc, comp, data_at = _chunk_header(
                self.buf, pos, 2**63)
            raw = _decompress(comp, bytes(self.buf[data_at:self.size]), None)
        except Exception as exc:
            s.problems.append(f"{self.path.name}: cut chunk at byte {pos} unreadable ({exc})")
            return
        recs, good, _err = _parse_records(raw, index_only=True)
        ref = _ChunkRef(self.index, pos, start, end, partial=True, inner_limit=good)
        n = self._register(recs, ref)
        s.salvaged += n
        if n:
            s.problems.append(f"{self.path.name}: {n} complete messages salvaged from the cut "
                              f"chunk at byte {pos} (unverified: its CRC covers the whole chunk)")

    def _consistent_cut_chunk(self, pos: int) -> bool:
        """True if the chunk header at ``pos`` is self-consistent (so the file was cut)."""
        try:
            _chunk_header(self.buf, pos, 2**63)
        except (_Corrupt, struct.error):
            return self.size - pos < 9 + _CHUNK_FIXED.size + 8 + 8  # header itself cut
        return True

    def _find_chunk(self, start: int) -> int:
        """Offset of the next plausible, complete chunk record at or after ``start``; -1."""
        buf, size = self.buf, self.size
        p = start
        while True:
            p = buf.find(b"\x06", p)
            if p < 0:
                return -1
            try:
                length, *_ = _chunk_header(buf, p, size)
                if p + 9 + length <= size:
                    return p
            except _Corrupt:
                pass
            p += 1

    def _resync(self, pos: int, reason: str) -> int:
        """Skip corrupt bytes at ``pos`` to the next plausible chunk record; -1 if none."""
        s, size = self.scan, self.size
        p = self._find_chunk(pos + 1)
        if p < 0:
            s.problems.append(f"{self.path.name}: {reason} at byte {pos}; no readable chunk "
                              f"follows, {size - pos} bytes skipped")
        else:
            s.problems.append(f"{self.path.name}: {reason} at byte {pos}; resumed at the "
                              f"chunk at byte {p} ({p - pos} bytes skipped)")
        return p

    # -- message pass --------------------------------------------------------------------------
    def load(self, ref: _ChunkRef, channels: set[int] | None = None) -> list[Message]:
        """The chunk's messages in log-time order (ties in chunk order); ``channels``: only
        those on these channel ids."""
        length, start, end, usize, crc, comp, data_at = _chunk_header(
            self.buf, ref.offset, 2**63)
        stop = min(ref.offset + 9 + length, self.size)
        raw = _decompress(comp, bytes(self.buf[data_at:stop]), None if ref.partial else usize)
        recs, _good, _err = _parse_records(raw, ref.inner_limit, channels=channels)
        return sorted((r for r in recs if isinstance(r, Message)), key=_log_time)

    def load_loose(self, offset: int) -> list[Message]:
        (length,) = struct.unpack_from("<Q", self.buf, offset + 1)
        recs, _good, _err = _parse_records(bytes(self.buf[offset:offset + 9 + length]))
        return [r for r in recs if isinstance(r, Message)]


_QOS_CACHE: dict[str, tuple[Qos, ...]] = {}


class _Db3File:
    """A ``.db3`` file (:class:`payload_id.bag.db3.Db3File`) in the shape of an MCAP file's
    scan: a channel per row of ``topics``, a schema per message type (encoding 'none' when the
    file carries no definition, as Humble's: the default typestore decodes it)."""

    def __init__(self, index: int, path: Path) -> None:
        self.index = index
        self.path = path
        self.file = Db3File(path)
        self.size = self.file.size
        self.scan = _FileScan(path, size=self.size)

    def close(self) -> None:
        self.file.close()

    def run_scan(self) -> _FileScan:
        s = self.scan
        if self.size == 0:
            s.problems.append(f"{self.path.name}: file is empty (0 bytes); nothing was written "
                              "before the writer stopped")
            return s
        found = self.file.run_scan()
        schema_ids: dict[str, int] = {}
        for topic in found.topics:
            if topic.msgtype not in schema_ids:
                encoding, text = topic.definition or ("none", "")
                sid = schema_ids[topic.msgtype] = len(schema_ids) + 1
                s.schemas[sid] = Schema(id=sid, name=topic.msgtype, encoding=encoding,
                                        data=text.encode())
            s.channels[topic.id] = Channel(
                id=topic.id, schema_id=schema_ids[topic.msgtype], topic=topic.name,
                message_encoding=topic.serialization_format,
                metadata=({"offered_qos_profiles": topic.offered_qos_profiles}
                          if topic.offered_qos_profiles else {}))
        s.counts.update(found.counts)
        s.problems.extend(found.problems)
        s.complete = found.complete
        s.bytes_known = found.complete
        s.valid = self.size if found.complete else 0
        return s


def _type_refs(spec: Any) -> Iterator[str]:
    """The message type names a rosbags field spec refers to (through arrays and sequences)."""
    kind, rest = spec
    name = getattr(kind, "name", "")
    if name == "NAME":
        yield rest
    elif name in ("ARRAY", "SEQUENCE"):
        yield from _type_refs(rest[0])


def _log_time(m: Message) -> int:
    return m.log_time


# -- the bag -----------------------------------------------------------------------------------
@dataclass
class _Stored:
    """What the storage files hold for one topic."""

    encoding: str = "cdr"
    types: set[str] = field(default_factory=set)
    count: int = 0
    qos: tuple[Qos, ...] = ()


#: storage file suffix -> rosbag2 storage identifier, and back
_SUFFIX_STORAGE = {".mcap": "mcap", ".db3": "sqlite3"}
_STORAGE_SUFFIX = {v: k for k, v in _SUFFIX_STORAGE.items()}


def _natural_key(path: Path) -> tuple[Any, ...]:
    return tuple(int(t) if t.isdigit() else t for t in re.split(r"(\d+)", path.name))


def _normalize_msgtype(name: str) -> str:
    parts = name.split("/")
    return f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else name


class BagReader:
    """An opened bag; use as a context manager or call :meth:`close`.

    ``path``: bag directory, directory of ``.mcap`` (or ``.db3``) files, or one such file.
    ``typestore``: rosbags typestore used by :meth:`BagMessage.decode` for types whose
    definition the bag does not carry (default ROS 2 Humble).
    """

    def __init__(self, path: str | os.PathLike[str], *, typestore: Any = None,
                 warn: bool = True) -> None:
        self.path = Path(path)
        self.metadata: dict[str, Any] | None = None
        self.report = ReadReport()
        self._default_store = typestore
        self._files: list[Any] = []  # _McapFile or _Db3File, one per storage file
        #: (file, topic id) -> messages of a .db3 file that a whole read could not return
        self._db3_missing: dict[tuple[int, int], int] = {}
        self._storage = "mcap"
        self._compression_mode = ""
        #: messages whose per-message compression could not be undone: (file, record offset,
        #: index) -> where and why; counted once in the report however often they are read
        self._undecompressed: dict[tuple[int, int, int], str] = {}
        self._undecompressed_problem: str | None = None
        try:
            self._open()
        except BaseException:
            self.close()
            raise
        if warn and self.report.problems:
            warnings.warn(BagWarning(f"bag {self.path} read only in part: "
                                     f"{self.report.summary()}"), stacklevel=3)

    # -- opening -------------------------------------------------------------------------------
    def _storage_paths(self) -> list[Path]:
        p = self.path
        if not p.exists():
            raise BagError(f"{p} does not exist")
        if p.is_file():
            if p.suffix not in _SUFFIX_STORAGE:
                raise BagError(f"{p} is not a bag: expected a bag directory, a .mcap file or a "
                               ".db3 file")
            self._storage = _SUFFIX_STORAGE[p.suffix]
            return [p]
        meta_path = p / "metadata.yaml"
        found = {storage: sorted(p.glob(f"*{suffix}"), key=_natural_key)
                 for suffix, storage in _SUFFIX_STORAGE.items()}
        if not meta_path.exists():
            kinds = [storage for storage, files in found.items() if files]
            if not kinds:
                raise BagError(f"{p} is not a rosbag2 bag: it has no metadata.yaml and no "
                               ".mcap or .db3 file")
            if len(kinds) > 1:
                raise BagError(f"{p} has no metadata.yaml and holds both .mcap and .db3 "
                               "files; open one storage file directly")
            self._storage = kinds[0]
            files = found[self._storage]
            self.report.problems.append(
                f"no metadata.yaml in {p} (the writer did not close the bag); reading "
                f"{len(files)} {_STORAGE_SUFFIX[self._storage]} file(s) directly: "
                f"{', '.join(m.name for m in files)}")
            return files
        self.metadata = self._read_metadata(meta_path)
        info = self.metadata
        storage = info.get("storage_identifier", "")
        if storage not in _STORAGE_SUFFIX:
            raise BagError(f"{p} uses storage {storage!r}; only MCAP ('mcap') and SQLite "
                           "('sqlite3') bags are supported")
        self._storage = storage
        mode = str(info.get("compression_mode", "") or "").lower()
        if mode == "file":
            raise BagError(f"{p} uses rosbag2 file compression "
                           f"({info.get('compression_format')}); decompress it first "
                           "(ros2 bag convert) or record with MCAP chunk compression")
        self._compression_mode = "" if mode in ("", "none") else mode
        listed = [p / Path(str(x)).name for x in info.get("relative_file_paths", [])]
        present = [x for x in listed if x.exists()]
        missing = [x.name for x in listed if not x.exists()]
        if not present:
            raise BagError(f"{p}: metadata.yaml lists storage files {[x.name for x in listed]} "
                           "but none exists")
        if missing:
            self.report.problems.append(f"storage files listed in metadata.yaml are missing: "
                                        f"{', '.join(missing)}")
        unlisted = [m.name for m in found[storage] if m not in listed]
        if unlisted:
            self.report.problems.append(
                f"{p} holds {_STORAGE_SUFFIX[storage]} file(s) metadata.yaml does not list: "
                f"{', '.join(unlisted)}; not read (a bag of its own? open that file directly "
                "to read it)")
        return present

    def _read_metadata(self, meta_path: Path) -> dict[str, Any]:
        try:
            doc = yaml.safe_load(meta_path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
            raise BagError(f"cannot read {meta_path}: {exc}") from None
        info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
        if not isinstance(info, dict):
            raise BagError(f"{meta_path} has no 'rosbag2_bagfile_information' mapping; it is "
                           "not rosbag2 metadata")
        version = info.get("version")
        if not isinstance(version, int):
            raise BagError(f"{meta_path}: 'version' missing or not an integer ({version!r})")
        if version > 9:
            self.report.problems.append(f"metadata.yaml version {version} is newer than 9; "
                                        "read as version 9")
        return info

    def _open(self) -> None:
        paths = self._storage_paths()
        storage_file = _McapFile if self._storage == "mcap" else _Db3File
        for i, p in enumerate(paths):
            try:
                f = storage_file(i, p)
            except OSError as exc:
                raise BagError(f"cannot open {p}: {exc}") from None
            self._files.append(f)
            f.run_scan()
        rep = self.report
        for f in self._files:
            s = f.scan
            rep.file_bytes += s.size
            rep.valid_bytes += s.valid
            rep.salvaged_messages += s.salvaged
            rep.complete = rep.complete and s.complete
            rep.bytes_known = rep.bytes_known and s.bytes_known
            rep.problems.extend(s.problems)
        rep.messages = sum(sum(f.scan.counts.values()) for f in self._files)
        lost_known = sum(f.scan.lost_messages for f in self._files)
        self._topics = self._build_topics()
        expected = None
        if self.metadata is not None:
            expected = self.metadata.get("message_count")
        elif all(f.scan.stats_message_count is not None for f in self._files) and self._files:
            expected = sum(int(f.scan.stats_message_count or 0) for f in self._files)
        if isinstance(expected, int):
            rep.lost_messages = max(expected - rep.messages, lost_known)
            if expected != rep.messages:
                rep.problems.append(f"{expected} messages recorded, {rep.messages} readable")
        elif lost_known or not rep.complete:
            rep.lost_messages = lost_known if lost_known else None
        else:
            rep.lost_messages = 0
        self._build_typestore()

    def _build_topics(self) -> dict[str, TopicInfo]:
        """Topics from metadata.yaml (type, recorded count, QoS) merged with what the MCAP
        channels hold (schema type, readable count, channel QoS)."""
        problems = self.report.problems
        stored: dict[str, _Stored] = {}
        for f in self._files:
            s = f.scan
            for cid, ch in s.channels.items():
                st = stored.setdefault(ch.topic, _Stored(encoding=ch.message_encoding))
                schema = s.schemas.get(ch.schema_id)
                if schema is not None:
                    st.types.add(schema.name)
                st.count += s.counts.get(cid, 0)
                if not st.qos and "offered_qos_profiles" in ch.metadata:
                    st.qos = self._parse_qos(ch.metadata["offered_qos_profiles"], ch.topic,
                                             "the MCAP channel")
            for cid in sorted(set(s.counts) - set(s.channels)):
                problems.append(f"{f.path.name}: {s.counts[cid]} messages on channel (topic) "
                                f"id {cid}, whose channel record (topics row) is missing; they "
                                "cannot be attributed to a topic and are skipped")
                self.report.messages -= s.counts[cid]
        recorded: dict[str, dict[str, Any]] = {}
        for item in (self.metadata or {}).get("topics_with_message_count", []) or []:
            try:
                recorded[str(item["topic_metadata"]["name"])] = item
            except (KeyError, TypeError):
                problems.append(f"malformed topic entry in metadata.yaml: {item!r}")
        topics: dict[str, TopicInfo] = {}
        for name in [*recorded, *(t for t in stored if t not in recorded)]:
            st = stored.get(name, _Stored())
            if len(st.types) > 1:
                problems.append(f"topic {name} carries several types: {sorted(st.types)}")
            item = recorded.get(name)
            if item is None:
                topics[name] = TopicInfo(name, next(iter(st.types), ""), st.count, st.qos,
                                         None, st.encoding)
                continue
            tm = item["topic_metadata"]
            msgtype = str(tm.get("type", "")) or next(iter(st.types), "")
            if st.types and st.types != {msgtype}:
                problems.append(f"topic {name}: metadata.yaml says {msgtype}, storage schema "
                                f"says {', '.join(sorted(st.types))}")
            qos = self._parse_qos(tm.get("offered_qos_profiles") or [], name, "metadata.yaml")
            expected = item.get("message_count")
            fmt = str(tm.get("serialization_format", "cdr"))
            topics[name] = TopicInfo(name, msgtype, st.count, qos or st.qos,
                                     expected if isinstance(expected, int) else None,
                                     fmt if st.encoding == "cdr" else st.encoding)
            if fmt != st.encoding and name in stored:
                problems.append(f"topic {name}: metadata.yaml says serialization format "
                                f"{fmt!r}, the MCAP channel says {st.encoding!r}")
        for t in topics.values():
            if t.serialization_format != "cdr":
                problems.append(f"topic {t.name} is stored as {t.serialization_format!r}, not "
                                "CDR: its messages cannot be decoded as ROS 2 messages")
        return topics

    def _parse_qos(self, text: Any, topic: str, where: str) -> tuple[Qos, ...]:
        # bag version 8 stores the profiles as YAML text, the same for most topics: parse each
        # distinct text once (Qos is an immutable named tuple)
        if isinstance(text, str):
            cached = _QOS_CACHE.get(text)
            if cached is not None:
                return cached
        try:
            out = tuple(parse_qos(text))
        except Exception as exc:  # rosbags raises ReaderError, KeyError or TypeError
            self.report.problems.append(f"topic {topic}: unreadable offered_qos_profiles in "
                                        f"{where} ({exc!r})")
            return ()
        if isinstance(text, str):
            if len(_QOS_CACHE) > 256:
                _QOS_CACHE.clear()
            _QOS_CACHE[text] = out
        return out

    def _build_typestore(self) -> None:
        """Types from the bag's own ros2msg schemas, completed by the default typestore."""
        default = self._default_store or get_typestore(Stores.ROS2_HUMBLE)
        typs: dict[str, Any] = {}
        for f in self._files:
            for sch in f.scan.schemas.values():
                if sch.encoding != "ros2msg" or sch.name in typs:
                    continue
                try:
                    typs.update(get_types_from_msg(sch.data.decode(), sch.name))
                except Exception as exc:  # a bad schema must not stop reading the bytes
                    self.report.problems.append(f"schema of {sch.name} unparseable ({exc}); "
                                                "decoding uses the default definitions")
        known = set(default.fielddefs)
        while True:  # a type whose fields name an undefined type cannot decode anything
            broken = {name: missing for name, (_, fields) in typs.items()
                      if (missing := sorted(ref for _, spec in fields for ref in _type_refs(spec)
                                            if ref not in typs and ref not in known))}
            if not broken:
                break
            for name, missing in broken.items():
                del typs[name]
                self.report.problems.append(
                    f"schema of {name} in the bag names undefined type(s) {', '.join(missing)} "
                    "(unparseable?); decoding it uses the default definition")
        store = get_typestore(Stores.EMPTY)
        try:
            store.register(typs)
        except Exception as exc:
            self.report.problems.append(f"message definitions in the bag conflict ({exc}); "
                                        "decoding uses the default definitions")
            store = get_typestore(Stores.EMPTY)
        own = store

        def decode(cdr: bytes, msgtype: str) -> Any:
            chosen = own if msgtype in own.fielddefs else default
            return chosen.deserialize_cdr(cdr, msgtype)

        self._store = own if typs else default
        self._default_types = default
        self._decode = decode

    def standard_definition(self, msgtype: str) -> bool:
        """Whether the bag decodes ``msgtype`` with ROS 2 Humble's own field layout (its schema
        is absent, or defines the same fields in the same order): a fixed-layout decoder may
        then read the bytes; otherwise only the bag's schema can."""
        own = self._store.fielddefs.get(msgtype)
        return own is None or own == self._default_types.fielddefs.get(msgtype)

    # -- public API ----------------------------------------------------------------------------
    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Absolute topic name -> :class:`TopicInfo`, in metadata.yaml order."""
        return dict(self._topics)

    @property
    def message_count(self) -> int:
        """Readable messages over all topics."""
        return sum(t.count for t in self._topics.values())

    @property
    def typestore(self) -> Any:
        """Typestore built from the bag's own message definitions (or the default one)."""
        return self._store

    def resolve_topics(self, topics: Iterable[str] | str | None) -> set[str] | None:
        """Absolute names of ``topics`` (relative names resolved against ``/``); raises
        :class:`BagError` naming the topics present when one is missing."""
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        wanted = {absolute_topic(t) for t in topics}
        missing = sorted(wanted - set(self._topics))
        if missing:
            present = ", ".join(f"{t.name} ({t.msgtype}, {t.count} msgs)"
                                for t in self._topics.values()) or "none"
            raise BagError(f"topic(s) {', '.join(missing)} not in bag {self.path}; topics "
                           f"present: {present}")
        return wanted

    def messages(self, topics: Iterable[str] | str | None = None, *,
                 start_ns: int | None = None, stop_ns: int | None = None
                 ) -> Iterator[BagMessage]:
        """Yield stored messages in log-time order (ties in file order).

        ``topics``: names to keep (default all); ``start_ns`` <= log time < ``stop_ns`` [ns].
        """
        wanted = self.resolve_topics(topics)
        return self._iter(wanted, start_ns, stop_ns)

    def _iter(self, wanted: set[str] | None, start_ns: int | None, stop_ns: int | None
              ) -> Iterator[BagMessage]:
        lo = -1 if start_ns is None else start_ns
        hi = 2**64 if stop_ns is None else stop_ns
        topic_type = {n: t.msgtype for n, t in self._topics.items()}
        unzstd = None
        if self._compression_mode == "message":
            import zstandard

            unzstd = zstandard.ZstdDecompressor().decompress
        decoder = self._decode

        units: list[tuple[int, int, int, _ChunkRef | None]] = []
        ids: dict[int, set[int] | None] = {}  # per file: the channel ids to parse
        for f in self._files:
            if not any(wanted is None or ch.topic in wanted for ch in f.scan.channels.values()):
                continue
            ids[f.index] = None if wanted is None else {
                cid for cid, ch in f.scan.channels.items() if ch.topic in wanted}
            for ref in f.scan.chunks:
                if ref.end_ns >= lo and ref.start_ns < hi:
                    units.append((ref.start_ns, f.index, ref.offset, ref))
            for off, t in f.scan.loose:
                if lo <= t < hi:
                    units.append((t, f.index, off, None))
        units.sort(key=lambda u: (u[0], u[1], u[2]))
        before = len(self._undecompressed)
        try:
            if self._storage == "sqlite3":
                yield from self._merge_db3(wanted, lo, hi, topic_type, unzstd, decoder)
            else:
                yield from self._merge(units, ids, wanted, lo, hi, topic_type, unzstd, decoder)
        finally:
            if len(self._undecompressed) > before:
                self._report_undecompressed(len(self._undecompressed) - before)

    def _uncompressed(self, unzstd: Callable[[bytes], bytes], data: bytes,
                      key: tuple[int, int, int], where: Callable[[], str]) -> bytes | None:
        """A message's bytes with its per-message compression undone; ``None`` when that
        fails, noted under ``key`` (file, record, index) with ``where()`` it is, for
        :meth:`_report_undecompressed`."""
        try:
            return unzstd(data)
        except Exception as exc:  # noqa: BLE001 - zstandard.ZstdError and kin
            self._undecompressed.setdefault(key, f"{where()}: {exc}")
            return None

    def _report_undecompressed(self, new: int) -> None:
        """Count the newly found undecompressable messages as lost (not readable) and keep one
        problem line for all of them."""
        rep, bad = self.report, list(self._undecompressed.values())
        rep.lost_messages = (rep.lost_messages or 0) + new
        rep.messages -= new
        if self._undecompressed_problem in rep.problems:
            rep.problems.remove(self._undecompressed_problem)
        n = len(bad)
        problem = (f"{n} message(s) could not be decompressed and were skipped (metadata.yaml "
                   f"says per-message compression); first: {bad[0]}"
                   + (f"; last: {bad[-1]}" if n > 1 else ""))
        rep.problems.append(problem)
        self._undecompressed_problem = problem
        warnings.warn(BagWarning(problem), stacklevel=3)

    def _merge(self, units, ids, wanted, lo, hi, topic_type, unzstd, decoder
               ) -> Iterator[BagMessage]:
        """The messages of ``units`` (chunks and loose records) merged into log-time order."""
        heap: list[tuple[int, int, int, int, BagMessage]] = []
        i = 0
        n_units = len(units)
        while i < n_units or heap:
            while i < n_units and (not heap or units[i][0] <= heap[0][0]):
                _, fidx, off, ref = units[i]
                i += 1
                f = self._files[fidx]
                try:
                    msgs = f.load_loose(off) if ref is None else f.load(ref, ids[fidx])
                except Exception as exc:
                    warnings.warn(BagWarning(f"{f.path.name}: data at byte {off} became "
                                             f"unreadable while iterating ({exc})"), stacklevel=2)
                    continue
                batch = []
                for k, m in enumerate(msgs):
                    ch = f.scan.channels.get(m.channel_id)
                    if ch is None or (wanted is not None and ch.topic not in wanted):
                        continue
                    if not lo <= m.log_time < hi:
                        continue
                    data = m.data if unzstd is None else self._uncompressed(
                        unzstd, m.data, (fidx, off, k), lambda: (
                            f"{f.path.name}: message {k} of the record at byte {off} "
                            f"({ch.topic}, log time {m.log_time} ns)"))
                    if data is None:
                        continue
                    bm = BagMessage(ch.topic, topic_type.get(ch.topic, ""), m.log_time, data,
                                    decoder)
                    batch.append((m.log_time, fidx, off, k, bm))
                # batch is in (log time, file, offset, k) order; when nothing is pending and
                # the next unit starts after its last message, the heap would hand it out as
                # it is: yield it directly (the common case, chunks in time order)
                if not heap and batch and (i >= n_units or units[i][0] > batch[-1][0]):
                    for item in batch:
                        yield item[4]
                    continue
                for item in batch:
                    heapq.heappush(heap, item)
            if heap:
                yield heapq.heappop(heap)[4]

    def _merge_db3(self, wanted, lo, hi, topic_type, unzstd, decoder) -> Iterator[BagMessage]:
        """The messages of the ``.db3`` files merged into log-time order (ties: file order,
        then row id; within one file the order ``ros2 bag play`` plays it). A read over the
        whole time range is checked against the counts of the scan: what could not be read is
        reported and counted lost."""

        def rows(f: _Db3File, topic_ids: set[int] | None) -> Iterator[tuple[Any, ...]]:
            for t, row, topic_id, data in f.file.rows(topic_ids, lo, hi, self._read_problem):
                yield t, f.index, row, topic_id, data

        streams = []
        requested: dict[int, set[int]] = {}
        for f in self._files:
            channels = f.scan.channels
            topic_ids = {cid for cid, ch in channels.items()
                         if wanted is None or ch.topic in wanted}
            if topic_ids:
                requested[f.index] = topic_ids
                streams.append(rows(f, None if wanted is None else topic_ids))
        read: dict[tuple[int, int], int] = defaultdict(int)
        for t, fidx, row, topic_id, data in heapq.merge(*streams):
            f = self._files[fidx]
            ch = f.scan.channels.get(topic_id)
            if ch is None:  # counted when the bag was opened
                continue
            read[fidx, topic_id] += 1
            data = bytes(data) if unzstd is None else self._uncompressed(
                unzstd, bytes(data), (fidx, row, 0), lambda: (
                    f"{f.path.name}: message row {row} ({ch.topic}, log time {t} ns)"))
            if data is None:
                continue
            yield BagMessage(ch.topic, topic_type.get(ch.topic, ""), t, data, decoder)
        if lo < 0 and hi >= _SQLITE_INT_MAX:
            self._account_db3(requested, read)

    def _read_problem(self, text: str) -> None:
        """A problem met while reading a ``.db3`` file: reported (once) and warned."""
        rep = self.report
        if text in rep.problems:
            return
        rep.problems.append(text)
        rep.complete = False
        rep.bytes_known = False
        warnings.warn(BagWarning(text), stacklevel=4)

    def _account_db3(self, requested: dict[int, set[int]], read: dict[tuple[int, int], int]
                     ) -> None:
        """After a read of the whole time range: messages the scan counted but the read did
        not return are lost (each counted once, however often the bag is read)."""
        rep = self.report
        for fidx, topic_ids in requested.items():
            f = self._files[fidx]
            missing = {}
            for tid in topic_ids:
                gone = f.scan.counts.get(tid, 0) - read.get((fidx, tid), 0)
                new = gone - self._db3_missing.get((fidx, tid), 0)
                if new > 0:
                    self._db3_missing[fidx, tid] = gone
                    missing[f.scan.channels[tid].topic] = gone
                    rep.lost_messages = (rep.lost_messages or 0) + new
                    rep.messages -= new
            if missing:
                self._read_problem(
                    f"{f.path.name}: {sum(missing.values())} message(s) counted when the bag "
                    "was opened could not be read ("
                    + ", ".join(f"{n} on {topic}" for topic, n in sorted(missing.items())) + ")")

    def check_types(self, expected: Mapping[str, str], *, require_present: bool = False,
                    strict: bool = False) -> list[TypeMismatch]:
        """Compare stored types with ``expected`` (topic -> ``pkg/msg/Name``; relative topic
        names resolved against ``/``). Topics absent from the bag are reported only with
        ``require_present``. ``strict``: raise :class:`BagError` listing every mismatch."""
        out: list[TypeMismatch] = []
        for topic, msgtype in expected.items():
            name = absolute_topic(topic)
            want = _normalize_msgtype(msgtype)
            info = self._topics.get(name)
            if info is None:
                if require_present:
                    out.append(TypeMismatch(name, want, None))
            elif _normalize_msgtype(info.msgtype) != want:
                out.append(TypeMismatch(name, want, info.msgtype))
        if strict and out:
            raise BagError(f"bag {self.path} has unexpected message types: "
                           + "; ".join(str(m) for m in out))
        return out

    def close(self) -> None:
        for f in self._files:
            f.close()
        self._files = []

    def __enter__(self) -> BagReader:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def open_bag(path: str | os.PathLike[str], *, typestore: Any = None,
             warn: bool = True) -> BagReader:
    """Open a bag for reading (see :class:`BagReader`); problems are warned about once."""
    return BagReader(path, typestore=typestore, warn=warn)
