"""The built-in DDS runtime: :class:`payload_id.ros.runtime.Runtime` on cyclonedds-python.

It speaks the ROS 2 wire format as rmw_cyclonedds does, so ROS 2 tools on the same domain see
its topics:

- DDS topic ``rt`` + the fully qualified ROS name (``/arm`` + ``joint_states`` ->
  ``rt/arm/joint_states``), after ``from:=to`` remapping;
- DDS types named ``pkg::msg::dds_::Name_`` (:mod:`payload_id.ros.dds.types`), XCDR1 data
  representation on every reader and writer;
- QoS from :data:`payload_id.nodes.samples.TOPIC_QOS` (reliable, keep-last depth, volatile or
  transient local with a matching durability-service history, automatic liveliness,
  no auto-dispose), USER_DATA ``typehash=RIHS01_...;`` on readers and writers and
  ``enclave=/;`` on the participant;
- ``ROS_DOMAIN_ID`` (default 0);
- optionally (``discovery_info=...`` or ``PAYLOAD_ID_DDS_DISCOVERY_INFO``) the
  ``ros_discovery_info`` messages (rmw_dds_common/msg/ParticipantEntitiesInfo) through which
  ROS 2 tools learn node names (``ros2 node list``): ``"iron"`` for Iron/Jazzy and newer
  (16-byte Gid), ``"humble"`` for Humble (24-byte Gid). Off by default: the two generations
  are not wire compatible and this has not been tried against a real ROS 2 graph.

The 1 kHz message types (JointState, InertiaStamped) are encoded and decoded straight between
samples and CDR bytes by :mod:`payload_id.ros.dds.cdr` (checked against the validated
:mod:`payload_id.ros.convert` path, which every other type and anything unusual takes;
``PAYLOAD_ID_DDS_NO_FAST_CDR=1`` disables them): ~5 us instead of ~70-110 us per message.

One thread runs everything: :meth:`DdsRuntime.spin` waits on a cyclonedds WaitSet, takes the
samples of every subscription and runs their callbacks, then the due timers, so the callbacks of a
node never run concurrently. SIGINT/SIGTERM (when spinning in the main thread) make ``spin``
return normally. Publishers stay usable after ``spin`` returns (a node may publish its last
results); :meth:`DdsRuntime.close` waits briefly for acknowledgements and deletes the entities.

Loopback only: ``DdsRuntime(..., loopback=True)``, ``PAYLOAD_ID_DDS_LOOPBACK=1`` (or ROS 2's
``ROS_LOCALHOST_ONLY=1`` / ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) points ``CYCLONEDDS_URI``
at ``cyclonedds-loopback.xml`` before the participant is created; otherwise a
``CYCLONEDDS_URI`` the user set is respected.
"""
from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

from cyclonedds.core import (
    GuardCondition,
    InstanceState,
    ReadCondition,
    SampleState,
    ViewState,
    WaitSet,
)
from cyclonedds.domain import DomainParticipant
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from payload_id.nodes.samples import CONTROL_TOPIC_QOS, TOPIC_QOS
from payload_id.ros import convert
from payload_id.ros.acks import wait_in_slices
from payload_id.ros.args import RosArgsError, node_options, normalize_namespace
from payload_id.ros.dds import LOOPBACK_CONFIG
from payload_id.ros.dds.cdr import codec_for
from payload_id.ros.dds.typehash import user_data_entry
from payload_id.ros.dds.types import (
    DISCOVERY_TYPES,
    PARTICIPANT_ENTITIES_INFO_HASH,
    TYPE_HASHES,
    dds_type,
)

#: Environment variable that forces the loopback-only CycloneDDS configuration.
ENV_LOOPBACK = "PAYLOAD_ID_DDS_LOOPBACK"
#: Environment variable that enables ros_discovery_info: "humble" or "iron" (Iron, Jazzy, ...).
ENV_DISCOVERY_INFO = "PAYLOAD_ID_DDS_DISCOVERY_INFO"
#: DDS topic of the ROS graph discovery messages (no ``rt/`` prefix).
DISCOVERY_TOPIC = "ros_discovery_info"
#: Highest ROS_DOMAIN_ID (the DDSI port formula overflows 16 bits above it).
MAX_DOMAIN_ID = 232
#: QoS of topics missing from TOPIC_QOS (the rclpy default profile: reliable, depth 10).
DEFAULT_QOS = ("reliable", 10, "volatile")

try:  # cyclonedds-python's C layer: write / take CDR bytes (what DataWriter.write and
    # DataReader.take call around IdlStruct.serialize / deserialize); optional fast path
    from cyclonedds._clayer import ddspy_take as _ddspy_take  # type: ignore[attr-defined]
    from cyclonedds._clayer import ddspy_write as _ddspy_write  # type: ignore[attr-defined]
except ImportError:  # pragma: no cover - other cyclonedds-python releases
    _ddspy_take = _ddspy_write = None
#: Environment variable that disables the fast CDR codecs (``=1``): every message then goes
#: through convert + IdlStruct (de)serialization, e.g. to compare or to rule the codecs out.
ENV_NO_FAST_CDR = "PAYLOAD_ID_DDS_NO_FAST_CDR"
_TAKE_MASK = int(SampleState.Any | ViewState.Any | InstanceState.Any)

_LOG_LEVELS = {"debug": 10, "info": 20, "warn": 30, "error": 40, "fatal": 50}
_TRUE = ("1", "true", "yes", "on")
_MAX_WAIT_S = 0.1  # bound on one WaitSet wait, so SIGINT/SIGTERM are handled promptly
_TAKE_BATCH = 256  # samples taken per subscription per spin iteration
_WRITE_BLOCKING_S = 10.0  # a reliable write blocks at most this long on a full history


class DdsRuntimeError(RuntimeError):
    """Misuse of the runtime (closed, bad QoS, ...)."""


# ---------------------------------------------------------------------------------------------
# names


def _valid_token(token: str) -> bool:
    return bool(token) and (token[0].isalpha() or token[0] == "_") and all(
        c.isalnum() or c == "_" for c in token) and token.isascii()


def validate_node_name(name: str) -> str:
    """A ROS 2 node name: letters, digits, ``_``, not starting with a digit."""
    if not isinstance(name, str) or not _valid_token(name):
        raise ValueError(f"invalid node name {name!r}: use letters, digits and '_', "
                         f"not starting with a digit")
    return name


def expand_topic_name(name: str, node_name: str, namespace: str = "") -> str:
    """Fully qualified ROS 2 name of ``name`` for a node: relative names join the namespace,
    ``~`` is the node's own name, absolute names stay. Raises ``ValueError`` on invalid names."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"invalid topic name {name!r}: empty")
    ns = normalize_namespace(namespace)
    if name.startswith("~"):
        rest = name[1:]
        if rest and not rest.startswith("/"):
            raise ValueError(f"invalid topic name {name!r}: '~' must be followed by '/'")
        full = f"{ns}/{validate_node_name(node_name)}{rest}"
    elif name.startswith("/"):
        full = name
    else:
        full = f"{ns}/{name}"
    if full.endswith("/") or "//" in full:
        raise ValueError(f"invalid topic name {name!r}: empty token (trailing or double '/')")
    for token in full[1:].split("/"):
        if not _valid_token(token):
            raise ValueError(
                f"invalid topic name {name!r}: token {token!r} must be letters, digits and '_' "
                f"and not start with a digit")
    return full


def resolve_topic_name(name: str, node_name: str, namespace: str = "",
                       remappings: Iterable[tuple[str, str]] = ()) -> str:
    """Expand ``name`` and apply the first remap rule whose expanded ``from`` matches (rcl)."""
    expanded = expand_topic_name(name, node_name, namespace)
    for source, target in remappings:
        if expand_topic_name(source, node_name, namespace) == expanded:
            return expand_topic_name(target, node_name, namespace)
    return expanded


def dds_topic_name(fully_qualified: str) -> str:
    """``/arm/joint_states`` -> ``rt/arm/joint_states`` (the ROS 2 topic prefix on DDS)."""
    if not fully_qualified.startswith("/"):
        raise ValueError(f"not a fully qualified ROS name: {fully_qualified!r}")
    return "rt" + fully_qualified


# ---------------------------------------------------------------------------------------------
# environment


def domain_id_from_env(env: Mapping[str, str] | None = None) -> int:
    """``ROS_DOMAIN_ID`` (unset or empty: 0); ``ValueError`` if not an integer in [0, 232]."""
    env = os.environ if env is None else env
    text = env.get("ROS_DOMAIN_ID", "").strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise ValueError(f"ROS_DOMAIN_ID={text!r} is not an integer") from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise ValueError(f"ROS_DOMAIN_ID={value} is outside [0, {MAX_DOMAIN_ID}]")
    return value


def loopback_requested(loopback: bool | None = None,
                       env: Mapping[str, str] | None = None) -> bool:
    """True if ``loopback`` is True, ``PAYLOAD_ID_DDS_LOOPBACK`` is 1/true/yes/on, or the ROS 2
    variables ask for a localhost-only graph (``ROS_LOCALHOST_ONLY=1`` up to Iron,
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` from Jazzy)."""
    env = os.environ if env is None else env
    return (bool(loopback)
            or env.get(ENV_LOOPBACK, "").strip().lower() in _TRUE
            or env.get("ROS_LOCALHOST_ONLY", "").strip() == "1"
            or env.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "").strip().upper() == "LOCALHOST")


def configure_cyclonedds_uri(loopback: bool | None = None,
                             env: dict[str, str] | None = None) -> str | None:
    """Set ``CYCLONEDDS_URI`` to the loopback config if loopback is requested; return the URI
    in effect (``None``: CycloneDDS defaults). Must run before the first participant of the
    process is created on a domain."""
    env = os.environ if env is None else env  # type: ignore[assignment]
    if loopback_requested(loopback, env):
        env["CYCLONEDDS_URI"] = LOOPBACK_CONFIG.as_uri()
    return env.get("CYCLONEDDS_URI") or None


_IRON_NAMES = ("iron", "jazzy", "kilted", "rolling")
_OFF_NAMES = ("", "0", "false", "no", "off")


def discovery_info_mode(value: bool | str | None = None,
                        env: Mapping[str, str] | None = None) -> str | None:
    """``"iron"``, ``"humble"`` or ``None`` (off) from an argument or, if ``None``, from
    ``PAYLOAD_ID_DDS_DISCOVERY_INFO``. Turning it on names the ROS 2 generation: the two
    layouts differ on the wire (Humble's Gid is 24 bytes, Iron's 16), so a bare "1"/"true"
    (or ``True``) is refused rather than guessed."""
    env = os.environ if env is None else env
    if value is None:
        value = env.get(ENV_DISCOVERY_INFO, "")
    if value is False:
        return None
    text = "" if value is True else str(value).strip().lower()
    if value is not True and text in _OFF_NAMES:
        return None
    if text in _IRON_NAMES:
        return "iron"
    if text == "humble":
        return "humble"
    raise ValueError(f"discovery info {value!r}: name the ROS 2 generation, 'humble' (24-byte "
                     f"Gid) or 'iron' (Iron, Jazzy and newer: 16-byte Gid), or 0 to disable")


# ---------------------------------------------------------------------------------------------
# QoS


def _check_qos(qos: tuple[str, int, str], topic: str) -> tuple[str, int, str]:
    try:
        reliability, depth, durability = qos
    except (TypeError, ValueError):
        raise DdsRuntimeError(f"topic {topic!r}: QoS must be (reliability, depth, durability), "
                              f"got {qos!r}") from None
    if reliability not in ("reliable", "best_effort"):
        raise DdsRuntimeError(f"topic {topic!r}: reliability {reliability!r} is not "
                              f"'reliable' or 'best_effort'")
    if isinstance(depth, bool) or not isinstance(depth, int) or depth < 1:
        raise DdsRuntimeError(f"topic {topic!r}: history depth must be an integer >= 1, "
                              f"got {depth!r}")
    if durability not in ("volatile", "transient_local"):
        raise DdsRuntimeError(f"topic {topic!r}: durability {durability!r} is not "
                              f"'volatile' or 'transient_local'")
    return reliability, depth, durability


def endpoint_qos(qos: tuple[str, int, str], type_hash: str | None, *, writer: bool,
                 topic: str = "?") -> Qos:
    """The cyclonedds QoS rmw_cyclonedds would give a ROS 2 endpoint with this profile."""
    reliability, depth, durability = _check_qos(qos, topic)
    policies: list[Any] = [
        Policy.Reliability.Reliable(max_blocking_time=duration(seconds=_WRITE_BLOCKING_S))
        if reliability == "reliable" else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth),
        Policy.Liveliness.Automatic(lease_duration=duration(infinite=True)),
        Policy.DataRepresentation(use_cdrv0_representation=True),  # XCDR1 only
    ]
    if durability == "transient_local":
        policies += [
            Policy.Durability.TransientLocal,
            Policy.DurabilityService(cleanup_delay=0, history=Policy.History.KeepLast(depth),
                                     max_samples=-1, max_instances=-1,
                                     max_samples_per_instance=-1),
        ]
    else:
        policies.append(Policy.Durability.Volatile)
    if writer:
        policies.append(Policy.WriterDataLifecycle(autodispose=False))
    if type_hash:
        policies.append(Policy.Userdata(data=user_data_entry(type_hash)))
    return Qos(*policies)


# ---------------------------------------------------------------------------------------------
# entities


def _fast_cdr_enabled() -> bool:
    return (_ddspy_write is not None
            and os.environ.get(ENV_NO_FAST_CDR, "").strip().lower() not in _TRUE)


def _padded(data: bytes) -> bytes:
    return data.ljust((len(data) + 3) & ~3, b"\0")


class DdsPublisher:
    """A ROS 2 publisher: converts samples with :func:`payload_id.ros.convert.to_message`.

    JointState and InertiaStamped samples (the 1 kHz topics) are encoded straight to CDR bytes
    by :mod:`payload_id.ros.dds.cdr` and written with cyclonedds' C layer; the first sample of
    every layout is checked against the validated path (same bytes), and anything the codec
    does not vouch for goes through ``to_message`` (which raises ``ConversionError``)."""

    def __init__(self, runtime: "DdsRuntime", topic: str, fq_name: str, msgtype: str,
                 writer: DataWriter):
        self.topic = topic
        self.fq_name = fq_name
        self.msgtype = msgtype
        self._runtime = runtime
        self._writer: DataWriter | None = writer
        self._family = convert.cyclonedds_family()
        self.published = 0
        self._codec = None
        if _fast_cdr_enabled() and getattr(writer, "_use_version_2", None) is False:
            self._codec = codec_for(msgtype, self._same_as_validated)
            self._ref = writer._ref

    def _same_as_validated(self, sample: Any, data: bytes) -> bool:
        try:
            msg = convert.to_message(self.msgtype, sample, self._family)
            return _padded(msg.serialize(use_version_2=False)) == data
        except Exception:  # noqa: BLE001 - invalid sample: the validated path raises later
            return False

    def publish(self, sample: Any) -> None:
        """Convert ``sample`` to its ROS 2 message and write it."""
        writer = self._live_writer()
        codec = self._codec
        if codec is not None:
            data = codec.encode(sample)
            if data is not None:
                ret = _ddspy_write(self._ref, data)
                if ret < 0:
                    from cyclonedds.core import DDSException

                    raise DDSException(ret, f"while writing on {self.fq_name!r}")
                self.published += 1
                return
        writer.write(convert.to_message(self.msgtype, sample, self._family))
        self.published += 1

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Block until every matched reliable reader acknowledged all samples; True if so.
        While the runtime spins, in slices (:func:`payload_id.ros.acks.wait_in_slices`), giving
        up once SIGINT/SIGTERM or :meth:`DdsRuntime.shutdown` stopped the spin."""
        writer = self._live_writer()
        rt = self._runtime
        return wait_in_slices(lambda s: bool(writer.wait_for_acks(duration(seconds=s))),
                              timeout_s, lambda: rt._spinning and rt._shutdown.is_set())

    def matched_subscriptions(self) -> int:
        """Number of matched readers right now."""
        return int(self._live_writer().get_publication_matched_status().current_count)

    def wait_for_subscriptions(self, count: int = 1, timeout_s: float = 10.0) -> bool:
        """Wait until at least ``count`` readers matched; True if they did within the timeout."""
        deadline = time.monotonic() + timeout_s
        while self.matched_subscriptions() < count:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.01)
        return True

    def _live_writer(self) -> DataWriter:
        if self._writer is None:
            raise DdsRuntimeError(f"publisher on {self.fq_name!r}: the runtime is closed")
        return self._writer

    def _close(self) -> None:
        self._writer = None


class DdsSubscription:
    """A ROS 2 subscription; its callback gets samples from :func:`convert.to_sample`.

    JointState and InertiaStamped messages are taken as CDR bytes and decoded by
    :mod:`payload_id.ros.dds.cdr` when their layout is one the codec knows byte for byte;
    everything else (other layouts, padding, malformed data) goes through cyclonedds'
    ``deserialize`` and the validating :func:`convert.to_sample`."""

    def __init__(self, topic: str, fq_name: str, msgtype: str, reader: DataReader,
                 condition: ReadCondition, callback: Callable[[Any], None]):
        self.topic = topic
        self.fq_name = fq_name
        self.msgtype = msgtype
        self.callback = callback
        self.received = 0
        self.rejected = 0
        self._reader: DataReader | None = reader
        self._condition = condition
        self._data_type = reader.topic.data_type
        self._codec = codec_for(msgtype) if (_fast_cdr_enabled()
                                             and _ddspy_take is not None) else None
        self._ref = reader._ref if self._codec is not None else None

    def matched_publications(self) -> int:
        if self._reader is None:
            return 0
        return int(self._reader.get_subscription_matched_status().current_count)

    def _take(self, limit: int) -> list[Any]:
        """Up to ``limit`` valid samples: CDR bytes (fast codec) or deserialized messages."""
        if self._reader is None:
            return []
        if self._codec is not None:
            ret = _ddspy_take(self._ref, _TAKE_MASK, limit)
            if isinstance(ret, int):
                from cyclonedds.core import DDSException

                raise DDSException(ret, f"while taking from {self.fq_name!r}")
            return [data for data, info in ret if info.valid_data]
        return [s for s in self._reader.take(N=limit) if isinstance(s, self._data_type)]

    def _to_sample(self, item: Any) -> Any:
        """The sample of one taken item; raises ``convert.ConversionError``."""
        if self._codec is not None:
            sample = self._codec.decode(item)
            if sample is not None:
                return sample
            try:
                item = self._data_type.deserialize(item)
            except Exception as exc:  # noqa: BLE001 - malformed CDR from the wire
                raise convert.ConversionError(
                    f"{self.msgtype}: cannot deserialize {len(item)} bytes: "
                    f"{type(exc).__name__}: {exc}") from exc
        return convert.to_sample(self.msgtype, item)

    def _close(self) -> None:
        self._reader = None
        self._condition = None  # type: ignore[assignment]


class DdsTimer:
    """A periodic timer run by :meth:`DdsRuntime.spin` (rcl semantics: missed periods are
    skipped, not queued)."""

    def __init__(self, period_s: float, callback: Callable[[], None], now: float):
        if isinstance(period_s, bool) or not isinstance(period_s, (int, float)) \
                or not math.isfinite(period_s) or period_s <= 0:
            raise ValueError(f"timer period must be a finite number > 0 s, got {period_s!r}")
        self.period_s = float(period_s)
        self.callback = callback
        self.next_due = now + self.period_s
        self.calls = 0
        self._canceled = False

    def cancel(self) -> None:
        self._canceled = True

    def is_canceled(self) -> bool:
        return self._canceled

    def reset(self) -> None:
        """Restart: the next call is one period from now (also re-arms a canceled timer)."""
        self._canceled = False
        self.next_due = time.monotonic() + self.period_s

    def time_until_next_call(self) -> float | None:
        return None if self._canceled else max(0.0, self.next_due - time.monotonic())

    def _advance(self, now: float) -> None:
        self.next_due += self.period_s
        if self.next_due <= now:  # behind: skip the missed periods
            missed = math.floor((now - self.next_due) / self.period_s) + 1
            self.next_due += missed * self.period_s


@dataclass(frozen=True)
class _DomainRecord:
    uri: str | None


_DOMAINS: dict[int, _DomainRecord] = {}
_DOMAINS_LOCK = threading.Lock()


class DdsRuntime:
    """:class:`payload_id.ros.runtime.Runtime` on cyclonedds (one DDS participant per node).

    Parameters: ``node_name`` and ``namespace`` (``""`` or ``/ns``), ``params`` (raw
    parameter overrides, flat dotted names), ``remappings`` (``(from, to)`` rules, first match
    wins), ``domain_id`` (default ``ROS_DOMAIN_ID`` or 0), ``loopback`` (see module doc),
    ``log_level``, ``enclave``, ``qos`` (topic -> (reliability, depth, durability); default
    :data:`TOPIC_QOS`), ``app_args`` (kept for :meth:`from_args`), ``discovery_info``
    (see module doc; default ``PAYLOAD_ID_DDS_DISCOVERY_INFO``, else off).

    SIGINT/SIGTERM are handled only while :meth:`spin` runs in the main thread; outside it
    they keep their previous behaviour (``KeyboardInterrupt`` for SIGINT).
    """

    def __init__(self, node_name: str, namespace: str = "", *,
                 params: Mapping[str, Any] | None = None,
                 remappings: Sequence[tuple[str, str]] = (),
                 domain_id: int | None = None,
                 loopback: bool | None = None,
                 log_level: str = "info",
                 enclave: str = "/",
                 qos: Mapping[str, tuple[str, int, str]] | None = None,
                 app_args: Sequence[str] = (),
                 discovery_info: bool | str | None = None):
        self.node_name = validate_node_name(node_name)
        self.namespace = normalize_namespace(namespace)
        self.params: dict[str, Any] = dict(params or {})
        self.remappings = tuple((str(a), str(b)) for a, b in remappings)
        for source, target in self.remappings:  # validate early, with the rule in the message
            try:
                expand_topic_name(source, self.node_name, self.namespace)
                expand_topic_name(target, self.node_name, self.namespace)
            except ValueError as exc:
                raise ValueError(f"remapping {source}:={target}: {exc}") from None
        if log_level not in _LOG_LEVELS:
            raise ValueError(f"log level {log_level!r} is not one of {list(_LOG_LEVELS)}")
        self.log_level = log_level
        self.app_args = tuple(app_args)
        self.qos_table = dict({**TOPIC_QOS, **CONTROL_TOPIC_QOS} if qos is None else qos)
        self.domain_id = domain_id_from_env() if domain_id is None else int(domain_id)
        if not 0 <= self.domain_id <= MAX_DOMAIN_ID:
            raise ValueError(f"domain id {self.domain_id} is outside [0, {MAX_DOMAIN_ID}]")
        # checked before any DDS entity exists: a bad value must not announce a participant
        discovery = discovery_info_mode(discovery_info)
        self.cyclonedds_uri = configure_cyclonedds_uri(loopback)
        self._note_domain_config()

        participant_qos = Qos(Policy.Userdata(data=f"enclave={enclave};".encode()))
        self._participant: DomainParticipant | None = DomainParticipant(
            self.domain_id, qos=participant_qos)
        self._guard = GuardCondition(self._participant)
        self._waitset = WaitSet(self._participant)
        self._waitset.attach(self._guard)
        self._topics: dict[str, Topic] = {}
        self._publishers: list[DdsPublisher] = []
        self._subscriptions: list[DdsSubscription] = []
        self._timers: list[DdsTimer] = []
        self._shutdown = threading.Event()
        self._spinning = False
        self._closed = False
        self.signal_received: int | None = None
        self.discovery_info = discovery
        self._discovery_writer: DataWriter | None = None
        if self.discovery_info:
            self._create_discovery_writer()

    # -- construction helpers ---------------------------------------------------------------

    @classmethod
    def from_args(cls, argv: Sequence[str] | None, default_node_name: str, *,
                  default_namespace: str = "", **kwargs: Any) -> "DdsRuntime":
        """A runtime configured by a ROS 2 command line (``--ros-args -r __node:=...``);
        ``argv`` without the program name (default ``sys.argv[1:]``). The executable's own
        arguments are in :attr:`app_args`."""
        argv = sys.argv[1:] if argv is None else argv
        opts = node_options(argv, default_node_name, default_namespace)
        kwargs.setdefault("log_level", opts.log_level)
        return cls(opts.node_name, opts.namespace, params=opts.params,
                   remappings=opts.remappings, enclave=opts.enclave,
                   app_args=opts.app_args, **kwargs)

    def _note_domain_config(self) -> None:
        # CycloneDDS reads CYCLONEDDS_URI once per domain and process: warn if a second runtime
        # in this process asks for another configuration on the same domain.
        with _DOMAINS_LOCK:
            record = _DOMAINS.get(self.domain_id)
            if record is None:
                _DOMAINS[self.domain_id] = _DomainRecord(self.cyclonedds_uri)
            elif record.uri != self.cyclonedds_uri:
                self.log("warn", f"domain {self.domain_id} already runs with CYCLONEDDS_URI="
                                 f"{record.uri!r} in this process; {self.cyclonedds_uri!r} "
                                 f"has no effect")

    # -- Runtime protocol -------------------------------------------------------------------

    @property
    def fully_qualified_name(self) -> str:
        """``/namespace/node_name`` (``/node_name`` in the root namespace)."""
        return f"{self.namespace}/{self.node_name}"

    def count_publishers(self, topic: str) -> int:
        """Publishers matched by this node's subscriptions on ``topic`` (0 if none)."""
        fq = self.resolve(topic)
        return sum(s.matched_publications() for s in self._subscriptions if s.fq_name == fq)

    def resolve(self, topic: str) -> str:
        """Fully qualified ROS name of ``topic`` for this node (namespace + remappings)."""
        return resolve_topic_name(topic, self.node_name, self.namespace, self.remappings)

    def create_publisher(self, topic: str, msgtype: str,
                         qos: tuple[str, int, str] | None = None) -> DdsPublisher:
        msgtype = convert.normalize_msgtype(msgtype)
        fq, dds_topic, profile = self._endpoint(topic, msgtype, qos)
        writer = DataWriter(self._live_participant(), dds_topic,
                            qos=endpoint_qos(profile, TYPE_HASHES.get(msgtype), writer=True,
                                             topic=fq))
        pub = DdsPublisher(self, topic, fq, msgtype, writer)
        self._publishers.append(pub)
        self._publish_discovery_info()
        self.log("debug", f"publisher {fq} [{msgtype}] qos={profile}")
        return pub

    def create_subscription(self, topic: str, msgtype: str, callback: Callable[[Any], None],
                            qos: tuple[str, int, str] | None = None) -> DdsSubscription:
        if not callable(callback):
            raise TypeError(f"subscription to {topic!r}: callback is not callable")
        msgtype = convert.normalize_msgtype(msgtype)
        fq, dds_topic, profile = self._endpoint(topic, msgtype, qos)
        reader = DataReader(self._live_participant(), dds_topic,
                            qos=endpoint_qos(profile, TYPE_HASHES.get(msgtype), writer=False,
                                             topic=fq))
        condition = ReadCondition(reader, SampleState.Any | ViewState.Any | InstanceState.Any)
        self._waitset.attach(condition)
        sub = DdsSubscription(topic, fq, msgtype, reader, condition, callback)
        self._subscriptions.append(sub)
        self._publish_discovery_info()
        self.log("debug", f"subscription {fq} [{msgtype}] qos={profile}")
        return sub

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> DdsTimer:
        if not callable(callback):
            raise TypeError("timer callback is not callable")
        self._check_open()
        timer = DdsTimer(period_s, callback, time.monotonic())
        self._timers.append(timer)
        self._guard.set(True)  # a spinning loop recomputes its wait
        return timer

    def spin(self) -> None:
        """Run callbacks until :meth:`shutdown` or SIGINT/SIGTERM; returns normally."""
        self._check_open()
        if self._spinning:
            raise DdsRuntimeError("spin() is already running")
        self._spinning = True
        previous = self._install_signal_handlers()
        try:
            while not self._shutdown.is_set():
                self.spin_once(_MAX_WAIT_S)
        finally:
            self._restore_signal_handlers(previous)
            self._spinning = False

    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Wait up to ``timeout_s`` for work, run what is ready; returns the callbacks run."""
        self._check_open()
        now = time.monotonic()
        wait = max(0.0, timeout_s)
        dues = [t.next_due for t in self._timers if not t.is_canceled()]
        if dues:
            wait = min(wait, max(0.0, min(dues) - now))
        if wait > 0 and not self._shutdown.is_set():
            self._waitset.wait(duration(seconds=wait))
        self._guard.set(False)
        ran = 0
        for sub in list(self._subscriptions):
            if self._shutdown.is_set():
                return ran
            ran += self._dispatch(sub)
        ran += self._run_due_timers()
        return ran

    def shutdown(self) -> None:
        """Make :meth:`spin` return (thread-safe; publishers stay usable until close)."""
        self._shutdown.set()
        if not self._closed:
            try:
                self._guard.set(True)
            except Exception:  # pragma: no cover - guard already deleted
                pass

    def ok(self) -> bool:
        """False once shut down or closed."""
        return not self._shutdown.is_set() and not self._closed

    def log(self, level: str, message: str) -> None:
        """Write ``[LEVEL] [stamp] [logger]: message`` to stderr (rcutils console format)."""
        if level not in _LOG_LEVELS:
            raise ValueError(f"log level {level!r} is not one of {list(_LOG_LEVELS)}")
        if _LOG_LEVELS[level] < _LOG_LEVELS[self.log_level]:
            return
        logger = ".".join([p for p in self.namespace.split("/") if p] + [self.node_name])
        sys.stderr.write(f"[{level.upper()}] [{time.time():.9f}] [{logger}]: {message}\n")
        sys.stderr.flush()

    def close(self, linger_s: float = 1.0) -> None:
        """Wait up to ``linger_s`` for readers to acknowledge what was published, then delete
        every DDS entity. Idempotent."""
        if self._closed:
            return
        self.shutdown()
        deadline = time.monotonic() + max(0.0, linger_s)
        for pub in self._publishers:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            try:
                pub.wait_for_acks(remaining)
            except Exception:  # pragma: no cover - best effort during teardown
                pass
        if self._discovery_writer is not None:  # the node leaves the ROS graph
            try:
                self._publish_discovery_info(with_node=False)
                self._discovery_writer.wait_for_acks(duration(seconds=0.2))
            except Exception:  # pragma: no cover - best effort during teardown
                pass
            self._discovery_writer = None
        self._closed = True
        for pub in self._publishers:
            pub._close()
        for sub in self._subscriptions:
            sub._close()
        self._publishers.clear()
        self._subscriptions.clear()
        self._timers.clear()
        self._topics.clear()
        self._waitset = None  # type: ignore[assignment]
        self._guard = None  # type: ignore[assignment]
        self._participant = None

    def __enter__(self) -> "DdsRuntime":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- internals --------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise DdsRuntimeError(f"node {self.node_name!r}: the runtime is closed")

    def _live_participant(self) -> DomainParticipant:
        self._check_open()
        assert self._participant is not None
        return self._participant

    def _endpoint(self, topic: str, msgtype: str,
                  qos: tuple[str, int, str] | None) -> tuple[str, Topic, tuple[str, int, str]]:
        fq = self.resolve(topic)
        profile = _check_qos(qos if qos is not None else self.qos_table.get(topic, DEFAULT_QOS),
                             fq)
        try:
            data_type = dds_type(msgtype)
        except KeyError as exc:
            raise DdsRuntimeError(f"topic {fq!r}: {exc.args[0]}") from None
        name = dds_topic_name(fq)
        existing = self._topics.get(name)
        if existing is not None:
            if existing.data_type is not data_type:
                raise DdsRuntimeError(
                    f"topic {fq!r} is already used with type "
                    f"{existing.data_type.__idl_typename__!r}, not {msgtype!r}")
            return fq, existing, profile
        dds_topic = Topic(self._live_participant(), name, data_type)
        self._topics[name] = dds_topic
        return fq, dds_topic, profile

    def _create_discovery_writer(self) -> None:
        gid_type, node_type, info_type = DISCOVERY_TYPES[self.discovery_info]  # type: ignore
        topic = Topic(self._live_participant(), DISCOVERY_TOPIC, info_type)
        qos = endpoint_qos(("reliable", 1, "transient_local"),
                           PARTICIPANT_ENTITIES_INFO_HASH if self.discovery_info == "iron"
                           else None, writer=True, topic=DISCOVERY_TOPIC)
        self._discovery_types = (gid_type, node_type, info_type)
        self._discovery_writer = DataWriter(self._live_participant(), topic, qos=qos)
        self._publish_discovery_info()

    def _gid(self, entity: Any) -> Any:
        gid_type = self._discovery_types[0]
        data = list(entity.get_guid().bytes)
        return gid_type(data=data + [0] * (24 - len(data)) if self.discovery_info == "humble"
                        else data)

    def _publish_discovery_info(self, with_node: bool = True) -> None:
        """Publish rmw_dds_common/msg/ParticipantEntitiesInfo for this participant."""
        if self._discovery_writer is None:
            return
        _, node_type, info_type = self._discovery_types
        nodes = []
        if with_node:
            nodes.append(node_type(
                node_namespace=self.namespace or "/", node_name=self.node_name,
                reader_gid_seq=[self._gid(s._reader) for s in self._subscriptions
                                if s._reader is not None],
                writer_gid_seq=[self._gid(p._writer) for p in self._publishers
                                if p._writer is not None]))
        self._discovery_writer.write(info_type(gid=self._gid(self._live_participant()),
                                               node_entities_info_seq=nodes))

    def _dispatch(self, sub: DdsSubscription) -> int:
        ran = 0
        for msg in sub._take(_TAKE_BATCH):
            try:
                sample = sub._to_sample(msg)
            except convert.ConversionError as exc:
                sub.rejected += 1
                if sub.rejected <= 10 or sub.rejected % 1000 == 0:
                    self.log("warn", f"{sub.fq_name}: dropped message #{sub.rejected} that "
                                     f"cannot be converted: {exc}")
                continue
            sub.received += 1
            sub.callback(sample)
            ran += 1
            if self._shutdown.is_set():
                break
        return ran

    def _run_due_timers(self) -> int:
        ran = 0
        now = time.monotonic()
        due = sorted((t for t in self._timers if not t.is_canceled() and t.next_due <= now),
                     key=lambda t: t.next_due)
        for timer in due:
            if self._shutdown.is_set() or timer.is_canceled():
                break
            timer._advance(now)
            timer.calls += 1
            timer.callback()
            ran += 1
        return ran

    def _install_signal_handlers(self) -> dict[int, Any]:
        if threading.current_thread() is not threading.main_thread():
            return {}
        previous = {}

        def handler(signum: int, frame: Any) -> None:
            self.signal_received = signum
            self.shutdown()

        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                previous[sig] = signal.signal(sig, handler)
            except (ValueError, OSError):  # pragma: no cover - not the main interpreter
                pass
        return previous

    @staticmethod
    def _restore_signal_handlers(previous: dict[int, Any]) -> None:
        for sig, old in previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


__all__ = [
    "DEFAULT_QOS", "DdsPublisher", "DdsRuntime", "DdsRuntimeError", "DdsSubscription",
    "DdsTimer", "ENV_DISCOVERY_INFO", "ENV_LOOPBACK", "RosArgsError",
    "configure_cyclonedds_uri", "dds_topic_name", "discovery_info_mode", "domain_id_from_env",
    "endpoint_qos", "expand_topic_name", "loopback_requested",
    "resolve_topic_name", "validate_node_name",
]
