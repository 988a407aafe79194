"""Fast XCDR1 codecs for the two 1 kHz message types (JointState, InertiaStamped).

The simulator publishes ``joint_states``, ``link_states`` and ``payload/truth`` every step and
the identifier reads the first two. Going through :func:`payload_id.ros.convert.to_message`
(validated construction of the cyclonedds ``IdlStruct``) and cyclonedds-python's generic
``IdlStruct.serialize`` / ``deserialize`` costs about 40 us per message and direction, which
capped the simulator at a few times real time and made the identifier spend most of its CPU
time on decoding. These codecs produce and parse the CDR bytes directly:

- A *layout* is everything but the numbers: frame_id, names and array lengths (JointState),
  frame_id (InertiaStamped). Per layout, the constant byte segments (strings, sequence lengths,
  alignment padding) and one precompiled :class:`struct.Struct` for the whole message are built
  once; a message then costs one ``Struct.pack`` / ``unpack_from`` (~2 us).
- Encoding validates a layout once, when it is first seen: the sample goes through the full
  validated path (:func:`payload_id.ros.convert.to_message` and ``IdlStruct.serialize``) and the
  fast bytes must equal those bytes exactly, else the layout is marked slow. Per message only
  what ``struct`` does not check itself is checked (stamp an ``int`` >= 0); anything unusual
  (another sample class, a stamp beyond int32 seconds, a value that is not a number) returns
  ``None`` and the caller takes the validated path, which raises the proper
  :class:`~payload_id.ros.convert.ConversionError`.
- Decoding handles untrusted input: a message is decoded fast only if its constant segments are
  byte for byte those of a known layout, its length is exactly the layout's, and its stamp is
  valid (sec >= 0, nanosec < 1e9). Otherwise :meth:`decode` parses it field by field with bounds
  checks (any padding content, any layout), learns the layout, and returns ``None`` for
  anything it cannot vouch for (big-endian data, truncated or malformed bytes, invalid UTF-8,
  bad stamp, mismatched array lengths), so the caller falls back to cyclonedds'
  ``deserialize`` + :func:`payload_id.ros.convert.to_sample`, which reject it with a message.

Byte layout (XCDR1, little endian; what cyclonedds-python and rosbags produce): 4-byte
encapsulation header ``00 01 00 00``; offsets below are relative to the end of the header.
Strings are a uint32 length (including the NUL) + bytes + NUL, aligned to 4; sequences a uint32
count aligned to 4, then (only if the sequence is not empty) its float64 values aligned to 8.
"""
from __future__ import annotations

import struct
from typing import Any, Callable

from payload_id.nodes.samples import InertiaSample, StateSample

__all__ = ["CDR_LE_HEADER", "InertiaStampedCodec", "JointStateCodec", "codec_for"]

#: Encapsulation header of XCDR1 little-endian data (CDR_LE, options 0).
CDR_LE_HEADER = b"\x00\x01\x00\x00"
_NS_PER_S = 1_000_000_000
_INT32_MAX = 2**31 - 1
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_MAX_LAYOUTS = 64  # bounded caches (a stream has one or two layouts)


def _cdr_string(text: str, offset: int) -> tuple[bytes, int]:
    """(padding to 4 + length + bytes + NUL, new offset) of a CDR string at ``offset``."""
    raw = text.encode("utf-8") + b"\x00"
    pad = -offset % 4
    out = b"\x00" * pad + _U32.pack(len(raw)) + raw
    return out, offset + len(out)


class _Layout:
    """Constant segments + the Struct of one message layout."""

    __slots__ = ("key", "struct", "segments", "size", "counts", "verified")

    def __init__(self, key: Any, fmt: str, segments: tuple[bytes, ...], counts: tuple[int, ...]):
        self.key = key
        self.struct = struct.Struct(fmt)
        self.segments = segments
        self.size = self.struct.size  # includes the 4-byte header
        self.counts = counts
        self.verified: bool | None = None  # encoding: None = not yet checked


def _pad4(n: int) -> int:
    return n + (-n % 4)


class JointStateCodec:
    """``sensor_msgs/msg/JointState`` <-> :class:`StateSample`, XCDR1 bytes."""

    msgtype = "sensor_msgs/msg/JointState"

    def __init__(self, check: Callable[[Any, bytes], bool] | None = None):
        """``check(sample, data)``: validates a layout's first encoding (see module doc)."""
        self._check = check
        self._enc: dict[tuple, _Layout] = {}
        self._dec: _Layout | None = None  # the layout of the last decoded message
        self._dec_by_prefix: dict[bytes, _Layout] = {}

    # -- layouts ---------------------------------------------------------------------------

    @staticmethod
    def _build(frame_id: str, names: tuple[str, ...], counts: tuple[int, int, int]) -> _Layout:
        # after the header: sec, nanosec (8 bytes), then frame_id, names, 3 float64 sequences
        seg, off = _cdr_string(frame_id, 8)
        pad = -off % 4
        seg = seg + b"\x00" * pad + _U32.pack(len(names))
        off += pad + 4
        for name in names:
            s, off = _cdr_string(name, off)
            seg += s
        fmt = ["<4siI"]
        segments = []
        for n in counts:
            pad = -off % 4
            seg += b"\x00" * pad + _U32.pack(n)
            off += pad + 4
            if n:  # float64 alignment (not emitted for an empty sequence)
                pad = -off % 8
                seg += b"\x00" * pad
                off += pad
            segments.append(seg)
            fmt.append(f"{len(seg)}s{n}d")
            off += 8 * n
            seg = b""
        return _Layout((frame_id, names, counts), "".join(fmt), tuple(segments), counts)

    # -- encoding ----------------------------------------------------------------------------

    def encode(self, sample: Any) -> bytes | None:
        """CDR bytes of ``sample``, or None: use the validated path (see module doc)."""
        if type(sample) is not StateSample:
            return None
        stamp = sample.stamp_ns
        if type(stamp) is not int or stamp < 0:
            return None
        pos, vel, eff = sample.position, sample.velocity, sample.effort
        key = (sample.frame_id, sample.names, (len(pos), len(vel), len(eff)))
        try:
            lay = self._enc.get(key)
        except TypeError:  # unhashable names (a list): validated path
            return None
        if lay is None:
            if not isinstance(sample.frame_id, str) or not isinstance(sample.names, tuple) \
                    or not all(isinstance(n, str) for n in sample.names):
                return None
            if len(self._enc) >= _MAX_LAYOUTS:
                self._enc.pop(next(iter(self._enc)))
            lay = self._enc[key] = self._build(*key)
        sec, nanosec = divmod(stamp, _NS_PER_S)
        if sec > _INT32_MAX:
            return None
        s0, s1, s2 = lay.segments
        try:
            data = lay.struct.pack(CDR_LE_HEADER, sec, nanosec, s0, *pos, s1, *vel, s2, *eff)
        except (struct.error, OverflowError):  # a value that is not a (finite-size) number
            return None
        if lay.verified is None:
            lay.verified = self._check is None or bool(self._check(sample, data))
        return data if lay.verified else None

    # -- decoding ----------------------------------------------------------------------------

    def decode(self, data: bytes) -> StateSample | None:
        """The sample of trusted-layout bytes, or None (caller: validated slow path).

        Up to 3 bytes after the last field (the final CDR padding to 4, as some writers
        send and store it) are accepted and ignored."""
        lay = self._dec
        if lay is None or not 0 <= len(data) - lay.size <= 3 \
                or data[12:12 + len(lay.segments[0])] != lay.segments[0]:
            lay = self._lookup(data)
            if lay is None:
                return self._decode_general(data)
        try:
            v = lay.struct.unpack_from(data)
        except struct.error:
            return None
        s0, s1, s2 = lay.segments
        n0, n1, n2 = lay.counts
        i1 = 4 + n0
        i2 = i1 + 1 + n1
        if v[0] != CDR_LE_HEADER or v[3] != s0 or v[i1] != s1 or v[i2] != s2:
            return self._decode_general(data)
        sec, nanosec = v[1], v[2]
        if sec < 0 or nanosec >= _NS_PER_S:
            return None
        self._dec = lay
        frame_id, names, _ = lay.key
        return StateSample(sec * _NS_PER_S + nanosec, names, v[4:i1], v[i1 + 1:i2],
                           v[i2 + 1:], frame_id)

    def _lookup(self, data: bytes) -> _Layout | None:
        n = len(data)
        for prefix, lay in self._dec_by_prefix.items():
            if 0 <= n - lay.size <= 3 and data[12:12 + len(prefix)] == prefix:
                return lay
        return None

    def _decode_general(self, data: bytes) -> StateSample | None:
        """Field-by-field parse with bounds checks; learns the layout if the padding is zero."""
        try:
            if len(data) < 12 or data[:2] != CDR_LE_HEADER[:2]:
                return None
            buf = memoryview(data)[4:]
            end = len(buf)
            sec, nanosec = _STAMP.unpack_from(buf, 0)
            if sec < 0 or nanosec >= _NS_PER_S:
                return None
            off = 8
            frame_id, off = _read_string(buf, off, end)
            count, off = _read_u32(buf, off, end)
            if count > end:  # each name needs >= 5 bytes
                return None
            names = []
            for _ in range(count):
                name, off = _read_string(buf, off, end)
                names.append(name)
            arrays = []
            for _ in range(3):
                n, off = _read_u32(buf, off, end)
                if n:
                    off += -off % 8
                if n and (n != len(names) or off + 8 * n > end):
                    return None  # must be empty or one value per name
                if off > end:
                    return None
                arrays.append(struct.unpack_from(f"<{n}d", buf, off))
                off += 8 * n
            if not 0 <= end - off <= 3:  # at most the final padding after the last field
                return None
        except (struct.error, ValueError, UnicodeDecodeError):
            return None
        names_t = tuple(names)
        lay = self._build(frame_id, names_t, tuple(len(a) for a in arrays))  # type: ignore[arg-type]
        if 0 <= len(data) - lay.size <= 3 \
                and data[12:12 + len(lay.segments[0])] == lay.segments[0]:
            if len(self._dec_by_prefix) >= _MAX_LAYOUTS:
                self._dec_by_prefix.pop(next(iter(self._dec_by_prefix)))
            self._dec_by_prefix[lay.segments[0]] = lay
        return StateSample(sec * _NS_PER_S + nanosec, names_t, arrays[0], arrays[1], arrays[2],
                           frame_id)


def _read_u32(buf: memoryview, off: int, end: int) -> tuple[int, int]:
    off += -off % 4
    if off + 4 > end:
        raise ValueError("truncated")
    return _U32.unpack_from(buf, off)[0], off + 4


def _read_string(buf: memoryview, off: int, end: int) -> tuple[str, int]:
    n, off = _read_u32(buf, off, end)
    if n < 1 or off + n > end or buf[off + n - 1] != 0:
        raise ValueError("bad string")
    text = bytes(buf[off:off + n - 1]).decode("utf-8")
    if "\x00" in text:
        raise ValueError("NUL inside a string")
    return text, off + n


_INERTIA_FIELDS = 10  # m, com.x, com.y, com.z, ixx, ixy, ixz, iyy, iyz, izz


class InertiaStampedCodec:
    """``geometry_msgs/msg/InertiaStamped`` <-> :class:`InertiaSample`, XCDR1 bytes."""

    msgtype = "geometry_msgs/msg/InertiaStamped"

    def __init__(self, check: Callable[[Any, bytes], bool] | None = None):
        self._check = check
        self._layouts: dict[str, _Layout] = {}
        self._dec: _Layout | None = None

    @staticmethod
    def _build(frame_id: str) -> _Layout:
        seg, off = _cdr_string(frame_id, 8)
        pad = -off % 8
        seg += b"\x00" * pad
        return _Layout(frame_id, f"<4siI{len(seg)}s{_INERTIA_FIELDS}d", (seg,), ())

    def _layout(self, frame_id: str) -> _Layout:
        lay = self._layouts.get(frame_id)
        if lay is None:
            if len(self._layouts) >= _MAX_LAYOUTS:
                self._layouts.pop(next(iter(self._layouts)))
            lay = self._layouts[frame_id] = self._build(frame_id)
        return lay

    def encode(self, sample: Any) -> bytes | None:
        if type(sample) is not InertiaSample:
            return None
        stamp = sample.stamp_ns
        if type(stamp) is not int or stamp < 0 or not isinstance(sample.frame_id, str):
            return None
        sec, nanosec = divmod(stamp, _NS_PER_S)
        if sec > _INT32_MAX:
            return None
        lay = self._layout(sample.frame_id)
        s = sample
        try:
            x, y, z = s.com
            data = lay.struct.pack(CDR_LE_HEADER, sec, nanosec, lay.segments[0], s.mass, x, y, z,
                                   s.ixx, s.ixy, s.ixz, s.iyy, s.iyz, s.izz)
        except (struct.error, OverflowError, TypeError, ValueError):
            return None
        if lay.verified is None:
            lay.verified = self._check is None or bool(self._check(sample, data))
        return data if lay.verified else None

    def decode(self, data: bytes) -> InertiaSample | None:
        lay = self._dec
        if lay is None or len(data) != lay.size or data[12:12 + len(lay.segments[0])] \
                != lay.segments[0]:
            try:
                if len(data) < 12 or data[:4] != CDR_LE_HEADER:
                    return None
                buf = memoryview(data)[4:]
                frame_id, _ = _read_string(buf, 8, len(buf))
            except (struct.error, ValueError, UnicodeDecodeError):
                return None
            lay = self._layout(frame_id)
            if len(data) != lay.size:
                return None
        try:
            v = lay.struct.unpack_from(data)
        except struct.error:
            return None
        if v[0] != CDR_LE_HEADER or v[3] != lay.segments[0]:
            return None  # non-zero padding: the validated path
        sec, nanosec = v[1], v[2]
        if sec < 0 or nanosec >= _NS_PER_S:
            return None
        self._dec = lay
        m, x, y, z, ixx, ixy, ixz, iyy, iyz, izz = v[4:]
        return InertiaSample(sec * _NS_PER_S + nanosec, m, izz, lay.key, ixx, iyy, ixy, ixz, iyz,
                             (x, y, z))


_CODECS = {JointStateCodec.msgtype: JointStateCodec,
           InertiaStampedCodec.msgtype: InertiaStampedCodec}


def codec_for(msgtype: str, check: Callable[[Any, bytes], bool] | None = None) -> Any:
    """A new codec for ``msgtype`` (``pkg/msg/Name``), or None if it has no fast codec."""
    cls = _CODECS.get(msgtype)
    return None if cls is None else cls(check)
