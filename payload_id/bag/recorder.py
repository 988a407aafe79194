"""Record the suite's topics from DDS into a rosbag2 MCAP bag (``payload-id record``).

:class:`Recorder` is a DDS participant of the built-in runtime's wire format (``rt/`` topics,
ROS 2 DDS type names, XCDR1, ``typehash=`` USER_DATA; see :mod:`payload_id.ros.dds.runtime`)
that subscribes to every suite topic (:data:`payload_id.nodes.samples.SUITE_TOPICS`:
``joint_states``, ``link_states``, ``payload/truth``, ``payload/estimate``,
``payload/covariance``, ``payload/eigenvalues`` and the absolute ``/diagnostics``), relative
names resolved against the namespace and remappings as for a node. Each received sample is
stored as the serialized CDR bytes that arrived on the wire (encapsulation header included,
never deserialized and re-serialized) with :class:`payload_id.bag.writer.BagWriter`, stamped
with its receive time (wall clock, ``time.time_ns()``) as log time, which is what
``ros2 bag record`` does. The header stamps inside the messages stay message (simulation)
time; :mod:`payload_id.bag.replay` orders by those.

QoS of the readers: reliable, keep-last ``depth`` (default 10000, deeper than the publishers'
1000 so a slow disk write does not overwrite unread samples); the latched result topics
(``payload/*``, ``/diagnostics``) are read transient local, so a recorder started late still gets
the last result of each. ``volatile=True`` reads them volatile instead, which also matches
volatile publishers (e.g. a ROS 2 ``diagnostic_aggregator`` on ``/diagnostics``) but loses the
latched history. metadata.yaml lists every topic with the QoS the suite's publishers offer
(:data:`payload_id.nodes.samples.TOPIC_QOS`), so ``ros2 bag play`` republishes them the same.

Stopping: :meth:`Recorder.run` returns on SIGINT/SIGTERM (main thread), after ``duration_s``
or :meth:`Recorder.stop`; :meth:`Recorder.close` then takes what the readers still hold,
writes it, and finalizes the bag (summary, footer, metadata.yaml) -- every received message is
in it. After SIGKILL the ``.mcap`` holds everything up to the last flushed chunk (chunks are
flushed when full and every ``flush_interval_s`` seconds); :func:`payload_id.bag.open_bag` and
``payload-id replay`` read that prefix with a warning.

Raw samples are taken with cyclonedds' C-layer ``ddspy_take`` (what ``DataReader.take`` calls
before deserializing); if that private API is missing, the recorder falls back to
``DataReader.take`` and ``IdlStruct.serialize()``, which gives the same bytes for the suite's
types (test/test_dds_types.py).
"""
from __future__ import annotations

import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

from payload_id.bag.writer import DEFAULT_CHUNK_SIZE, BagError, BagWriter
from payload_id.nodes.samples import SUITE_TOPICS, TOPIC_QOS, TOPIC_TYPES

__all__ = ["RECORDER_DEPTH", "RecordSummary", "Recorder", "SUITE_TOPICS", "resolve_suite_topics"]

#: History depth of the recorder's readers.
RECORDER_DEPTH = 10000
_TAKE_BATCH = 512
_MAX_WAIT_S = 0.1  # bound on one WaitSet wait, so a signal is handled promptly


@dataclass
class RecordSummary:
    """What a recording holds: ``counts`` (absolute topic -> messages written), ``types``
    (absolute topic -> ROS 2 type), ``stopped_by`` (``"SIGINT"``, ``"SIGTERM"``,
    ``"duration"``, ``"stop"``), ``wall_s`` (seconds recorded) and ``dropped`` (samples that
    were not CDR and were not written, per topic; normally empty)."""

    path: Path
    counts: dict[str, int]
    types: dict[str, str]
    stopped_by: str = ""
    wall_s: float = 0.0
    dropped: dict[str, int] = field(default_factory=dict)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def table(self) -> str:
        width = max([len(t) for t in self.counts] + [5])
        lines = [f"{'topic':<{width}}  {'type':<36}  messages"]
        for topic, n in self.counts.items():
            lines.append(f"{topic:<{width}}  {self.types.get(topic, ''):<36}  {n:>8}")
        lines.append(f"{'total':<{width}}  {'':<36}  {self.total:>8}")
        for topic, n in self.dropped.items():
            lines.append(f"dropped {n} non-CDR sample(s) on {topic}")
        return "\n".join(lines)


def resolve_suite_topics(topics: Iterable[str] | None, node_name: str = "recorder",
                         namespace: str = "", remappings: Sequence[tuple[str, str]] = ()
                         ) -> list[tuple[str, str, str]]:
    """``[(suite name, fully qualified name, type)]`` of the topics to record.

    ``topics``: suite names (``joint_states``), fully qualified names (``/arm/joint_states``)
    or ``None`` for all of them. A name that is no suite topic raises :class:`BagError` listing
    the suite topics.
    """
    from payload_id.ros.dds.runtime import resolve_topic_name

    table = []
    for rel in SUITE_TOPICS:
        try:
            fq = resolve_topic_name(rel, node_name, namespace, remappings)
        except ValueError as exc:
            raise BagError(f"topic {rel}: {exc}") from None
        table.append((rel, fq, TOPIC_TYPES[rel]))
    if topics is None:
        return table
    wanted: list[tuple[str, str, str]] = []
    for name in topics:
        hit = [row for row in table if name in (row[0], row[1], row[0].lstrip("/"))]
        if not hit:
            known = ", ".join(f"{rel} ({fq})" for rel, fq, _ in table)
            raise BagError(f"{name!r} is not a suite topic; record any of: {known}")
        if hit[0] not in wanted:
            wanted.append(hit[0])
    return wanted


class _Channel:
    def __init__(self, rel: str, fq: str, msgtype: str, reader: Any, condition: Any,
                 take: Callable[[int], list[bytes]]):
        self.rel, self.fq, self.msgtype = rel, fq, msgtype
        self.reader, self.condition, self.take = reader, condition, take


def _raw_taker(reader: Any, mask: int) -> Callable[[int], list[bytes]]:
    """``take(n) -> [cdr bytes]`` of a DataReader, without deserializing when possible."""
    try:
        from cyclonedds._clayer import ddspy_take  # type: ignore[attr-defined]

        ref = reader._ref
    except (ImportError, AttributeError):  # pragma: no cover - other cyclonedds releases
        ddspy_take = None

    if ddspy_take is not None:
        def take(n: int) -> list[bytes]:
            ret = ddspy_take(ref, mask, n)
            if isinstance(ret, int):
                from cyclonedds.core import DDSException

                raise DDSException(ret, f"while taking from {reader!r}")
            return [data for data, info in ret if info.valid_data]
        return take

    def take_serialized(n: int) -> list[bytes]:  # pragma: no cover - fallback
        from cyclonedds.core import InvalidSample

        return [s.serialize() for s in reader.take(N=n) if not isinstance(s, InvalidSample)]
    return take_serialized


class Recorder:
    """Records the suite topics of one DDS domain into a new bag at ``path``.

    ``topics``: subset of the suite topics (default all, see :func:`resolve_suite_topics`);
    ``namespace`` / ``remappings`` / ``node_name``: resolve relative names as for a node;
    ``version``: rosbag2 bag version (8 Humble, 9 Jazzy); ``compression``: ``"zstd"`` MCAP chunk
    compression or ``None``; ``domain_id``: default ``ROS_DOMAIN_ID``; ``loopback``: confine DDS
    to 127.0.0.1 (see :func:`payload_id.ros.dds.runtime.loopback_requested`); ``volatile``: see
    the module doc; ``clock``: receive-time source [ns] (default ``time.time_ns``).

    Use as a context manager or call :meth:`open` and :meth:`close`.
    """

    def __init__(self, path: str | Path, *, topics: Iterable[str] | None = None,
                 namespace: str = "", remappings: Sequence[tuple[str, str]] = (),
                 node_name: str = "recorder", version: int = 8,
                 compression: str | None = None, domain_id: int | None = None,
                 loopback: bool | None = None, volatile: bool = False,
                 depth: int = RECORDER_DEPTH, chunk_size: int = DEFAULT_CHUNK_SIZE,
                 flush_interval_s: float | None = 1.0, enclave: str = "/",
                 clock: Callable[[], int] = time.time_ns):
        from payload_id.ros.args import normalize_namespace

        self.path = Path(path)
        self.node_name = node_name
        self.namespace = normalize_namespace(namespace)
        self.remappings = tuple(remappings)
        self.topics = resolve_suite_topics(topics, node_name, self.namespace, self.remappings)
        if not isinstance(depth, int) or isinstance(depth, bool) or depth < 1:
            raise BagError(f"depth must be an integer >= 1, got {depth!r}")
        self.depth = depth
        self.volatile = volatile
        self.domain_id = domain_id
        self.loopback = loopback
        self.enclave = enclave
        self.clock = clock
        if compression not in (None, "zstd"):
            raise BagError(f"compression must be None or 'zstd', got {compression!r}")
        self.bag = BagWriter(self.path, version=version,
                             compression="zstd" if compression else None,
                             chunk_size=chunk_size, flush_interval_s=flush_interval_s)
        self._participant: Any = None
        self._waitset: Any = None
        self._guard: Any = None
        self._channels: list[_Channel] = []
        self._stop = threading.Event()
        self._stopped_by = ""
        self._dropped: dict[str, int] = {}
        self._t0 = 0.0
        self._summary: RecordSummary | None = None

    # -- lifecycle ---------------------------------------------------------------------------
    def open(self) -> Recorder:
        """Create the bag, then the DDS participant and one reader per topic."""
        from cyclonedds.core import (
            GuardCondition,
            InstanceState,
            ReadCondition,
            SampleState,
            ViewState,
            WaitSet,
        )
        from cyclonedds.domain import DomainParticipant
        from cyclonedds.qos import Policy, Qos
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from payload_id.ros.dds.runtime import (
            configure_cyclonedds_uri,
            dds_topic_name,
            domain_id_from_env,
            endpoint_qos,
        )
        from payload_id.ros.dds.types import TYPE_HASHES, dds_type

        domain = domain_id_from_env() if self.domain_id is None else int(self.domain_id)
        self.domain_id = domain
        configure_cyclonedds_uri(self.loopback)
        self.bag.open()
        try:
            for rel, fq, msgtype in self.topics:
                self.bag.add_topic(fq, msgtype, qos=TOPIC_QOS.get(rel, ("reliable", 10,
                                                                         "volatile")))
            self._participant = DomainParticipant(
                domain, qos=Qos(Policy.Userdata(data=f"enclave={self.enclave};".encode())))
            self._waitset = WaitSet(self._participant)
            self._guard = GuardCondition(self._participant)
            self._waitset.attach(self._guard)
            mask = SampleState.Any | ViewState.Any | InstanceState.Any
            for rel, fq, msgtype in self.topics:
                reliability, _, durability = TOPIC_QOS.get(rel, ("reliable", 10, "volatile"))
                if self.volatile:
                    durability = "volatile"
                topic = Topic(self._participant, dds_topic_name(fq), dds_type(msgtype))
                reader = DataReader(self._participant, topic, qos=endpoint_qos(
                    (reliability, self.depth, durability), TYPE_HASHES.get(msgtype),
                    writer=False, topic=fq))
                cond = ReadCondition(reader, mask)
                self._waitset.attach(cond)
                self._channels.append(_Channel(rel, fq, msgtype, reader, cond,
                                               _raw_taker(reader, mask)))
        except BaseException:
            self._delete_dds()
            self.bag.close()
            raise
        self._t0 = time.monotonic()
        return self

    def close(self) -> RecordSummary:
        """Write what the readers still hold, finalize the bag, delete the DDS entities.
        Idempotent; returns the summary."""
        if self._summary is not None:
            return self._summary
        try:
            if self._participant is not None:
                while self.spin_once(0.0):  # drain
                    pass
        finally:
            self._delete_dds()
            self.bag.close()
        self._summary = RecordSummary(self.path, self.bag.counts, self.bag.topics,
                                      self._stopped_by, time.monotonic() - self._t0,
                                      dict(self._dropped))
        return self._summary

    def __enter__(self) -> Recorder:
        return self.open()

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _delete_dds(self) -> None:
        self._channels = []
        self._waitset = None
        self._guard = None
        self._participant = None  # deleting the participant deletes its readers

    # -- recording ---------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far per absolute topic."""
        return self.bag.counts

    def matched_publications(self) -> dict[str, int]:
        """Matched publishers per absolute topic right now."""
        return {ch.fq: int(ch.reader.get_subscription_matched_status().current_count)
                for ch in self._channels}

    def spin_once(self, timeout_s: float = _MAX_WAIT_S) -> int:
        """Wait up to ``timeout_s`` for samples, write what arrived; returns messages written."""
        from cyclonedds.util import duration

        if self._participant is None:
            raise BagError(f"recorder of {self.path} is not open")
        if timeout_s > 0 and not self._stop.is_set():
            self._waitset.wait(duration(seconds=timeout_s))
        self._guard.set(False)
        written = 0
        for ch in self._channels:
            while True:
                batch = ch.take(_TAKE_BATCH)
                if not batch:
                    break
                stamp = self.clock()
                for cdr in batch:
                    try:
                        self.bag.write(ch.fq, stamp, cdr)
                    except BagError:  # not CDR: never stored, counted
                        self._dropped[ch.fq] = self._dropped.get(ch.fq, 0) + 1
                        continue
                    written += 1
                if len(batch) < _TAKE_BATCH:
                    break
        return written

    def stop(self, reason: str = "stop") -> None:
        """Make :meth:`run` return (thread-safe and signal-safe)."""
        if not self._stopped_by:
            self._stopped_by = reason
        self._stop.set()
        guard = self._guard
        if guard is not None:
            try:
                guard.set(True)
            except Exception:  # pragma: no cover - being deleted
                pass

    def run(self, duration_s: float | None = None) -> str:
        """Record until SIGINT/SIGTERM (handled when called in the main thread), ``duration_s``
        seconds of wall time, or :meth:`stop`; returns why it stopped."""
        previous: dict[int, Any] = {}
        if threading.current_thread() is threading.main_thread():
            def handler(signum: int, frame: Any) -> None:
                self.stop(signal.Signals(signum).name)

            for sig in (signal.SIGINT, signal.SIGTERM):
                previous[sig] = signal.signal(sig, handler)
        deadline = None if duration_s is None else time.monotonic() + duration_s
        try:
            while not self._stop.is_set():
                wait = _MAX_WAIT_S
                if deadline is not None:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        self.stop("duration")
                        break
                    wait = min(wait, left)
                self.spin_once(wait)
        finally:
            for sig, old in previous.items():
                signal.signal(sig, old if old is not None else signal.SIG_DFL)
        return self._stopped_by


def record(path: str | Path, *, duration_s: float | None = None,
           out: Any = None, **kwargs: Any) -> RecordSummary:
    """Open a :class:`Recorder`, run it until a signal or ``duration_s``, close it; print the
    counts to ``out`` (default stdout; ``False``: silent). ``kwargs`` go to :class:`Recorder`."""
    rec = Recorder(path, **kwargs)
    previous: dict[int, Any] = {}
    if threading.current_thread() is threading.main_thread():
        # a signal while the participant is being created stops the recording right away
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(
                sig, lambda signum, frame: rec.stop(signal.Signals(signum).name))
    stream = sys.stdout if out is None else out
    try:
        rec.open()
        if stream:
            print(f"recording {len(rec.topics)} topic(s) on ROS_DOMAIN_ID {rec.domain_id} into "
                  f"{rec.path}: " + ", ".join(fq for _, fq, _ in rec.topics), file=stream,
                  flush=True)
        rec.run(duration_s)
    finally:
        # a second signal while closing must not leave a bag without metadata.yaml
        for sig in previous:
            signal.signal(sig, signal.SIG_IGN)
        try:
            matched = rec.matched_publications() if stream else {}
        except Exception:  # noqa: BLE001 - only for the hint below
            matched = {}
        try:
            summary = rec.close()
        finally:
            for sig, old in previous.items():
                signal.signal(sig, old if old is not None else signal.SIG_DFL)
    if stream:
        print(f"stopped ({summary.stopped_by}) after {summary.wall_s:.1f} s; wrote "
              f"{summary.total} message(s) to {summary.path}", file=stream)
        print(summary.table(), file=stream, flush=True)
        if summary.total == 0 and any(matched.values()):
            print("warning: nothing was recorded, although publishers matched ("
                  + ", ".join(f"{t}: {n}" for t, n in matched.items() if n)
                  + "): they sent nothing while the recorder ran", file=sys.stderr, flush=True)
        elif summary.total == 0:
            print(f"warning: nothing was recorded: no publisher of these topics was seen on "
                  f"ROS_DOMAIN_ID {rec.domain_id}. Are the nodes running on this domain, in "
                  f"this namespace, and with the same --loopback choice (a loopback-only "
                  f"process does not discover one on the network)?", file=sys.stderr,
                  flush=True)
    return summary
