"""Offline replay of a rosbag2 bag (MCAP or SQLite) through the identifier's node logic.

:func:`replay` reads ``joint_states`` and ``link_states`` (absolute names ``/joint_states``,
``/link_states``, or under ``namespace``) from a bag written by ``payload-id record``, by
``ros2 bag record`` (``-s mcap``, or Humble's default SQLite storage) or by
:class:`payload_id.bag.writer.BagWriter`, and feeds them to
:class:`payload_id.nodes.identifier.IdentifierNode` -- the class the live ``identifier``
executable hosts -- in synchronous mode (``background: false``), as fast as it can. The
messages are fed in header-stamp order (joint before link at equal stamps, bag order for equal
stamps on one topic), not in the bag's log-time (arrival) order: a bounded reorder buffer
(at most 2 x ``reorder_window`` messages) sorts them while streaming, so memory stays bounded on
long bags; a message more than ``reorder_window`` messages late is fed late and counted
(:attr:`ReplayResult.late`; the node counts it as out_of_order or duplicate).
With the same parameters the replay publishes exactly what the live identifier published.

Parameters: the ROS 2 params file ``params_file`` (default ``paper_full_states.yaml``; its
``/**`` and ``identifier`` sections, or ``/<ns>/identifier`` with ``namespace``), then the flat
``params`` overrides, then ``method`` (``identification.method``), as the live node resolves
them; ``background`` is always false.

What the replay also reads from the bag, when it is there: the live identifier's
``payload/estimate`` and ``payload/covariance`` (:attr:`ReplayResult.live`; compared window by
window by :meth:`ReplayResult.compare_live`) and its ``/diagnostics`` (the live status of every
window and the live final counters, used for the notes: a bag holding fewer measurements than
the live identifier received cannot reproduce every window).

Bad bags: not a bag -> :class:`payload_id.bag.writer.BagError` saying why; measurement topic
missing -> ``BagError`` naming the topics present (and the namespace to use when the bag has
them under one); truncated or partly corrupt bag -> the readable part is replayed, the reader
warns (:class:`payload_id.bag.reader.BagWarning`) with how much was lost, and
:attr:`ReplayResult.read_report` holds the numbers; a message that cannot be decoded or
converted (e.g. 3 positions for 2 names) -> skipped and counted in :attr:`ReplayResult.skipped`;
a message with channels that do not match the configured sensors -> rejected and counted by the
node (``counters["rejected"]``), as live.

JointState messages in little-endian plain CDR (what ROS 2 sends) are decoded by the DDS
runtime's codec (:class:`payload_id.ros.dds.cdr.JointStateCodec`), verified against rosbags'
deserializer + :func:`payload_id.ros.convert.to_sample` in test/test_record_replay.py and
test/test_convert.py; anything else (big endian, odd padding, invalid
UTF-8, inconsistent lengths) goes through rosbags and the conversion layer, which give the
error message.
"""
from __future__ import annotations

import gc
import json
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

import numpy as np

from payload_id.bag.reader import BagMessage, BagReader, BagWarning, ReadReport, open_bag
from payload_id.bag.writer import BagError, absolute_topic
from payload_id.config import DEFAULT_MSG_CONFIG
from payload_id.nodes.alignment import CLOCK_RESET_MESSAGES
from payload_id.nodes.samples import (
    TOPIC_COVARIANCE,
    TOPIC_DIAGNOSTICS,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_TYPES,
    DiagnosticSample,
    InertiaSample,
    LabelledMatrix,
    StateSample,
)
from payload_id.ros.dds.cdr import JointStateCodec
from payload_id.threads import STACK_KEY_PREFIX, numerical_stack

__all__ = [
    "DEFAULT_PARAMS_FILE",
    "DEFAULT_REORDER_WINDOW",
    "LiveComparison",
    "LiveWindow",
    "ReplayResult",
    "ReplayWindow",
    "decode_joint_state",
    "format_summary",
    "format_table",
    "identifier_params",
    "replay",
]

DEFAULT_PARAMS_FILE = DEFAULT_MSG_CONFIG
#: Reorder tolerance [messages] when sorting by header stamp (10 s of both topics at 1 kHz).
DEFAULT_REORDER_WINDOW = 20_000
_GC_THRESHOLD = 100_000  # generation-0 threshold of the cyclic GC during a replay
#: a measurement topic's header stamps this far below its newest (in arrival order), in
#: CLOCK_RESET_MESSAGES messages in a row (the node's rule), start a new timeline (a simulator
#: restarted while recording): far beyond any reordering
TIMELINE_JUMP_NS = 1_000_000_000
_JOINT_STATE = TOPIC_TYPES[TOPIC_JOINT_STATES]


# -- results -----------------------------------------------------------------------------------
@dataclass(frozen=True)
class ReplayWindow:
    """One identified window: ``stamp_ns`` = its last sample (what ``payload/estimate`` and
    ``/diagnostics`` are stamped with), the full :class:`~payload_id.identification.estimate.
    Estimate`, the identification's wall time ``latency_ms``, and whether the node published
    ``payload/estimate`` for it (its rule: OK, or WARN with ``publish_warn``)."""

    stamp_ns: int
    estimate: Any = field(repr=False)
    latency_ms: float = math.nan
    published: bool = False

    @property
    def stamp(self) -> float:
        return self.stamp_ns / 1e9

    @property
    def status(self) -> str:
        return str(self.estimate.status)

    @property
    def mass(self) -> float:
        return float(self.estimate.mass)

    @property
    def inertia(self) -> float:
        return float(self.estimate.inertia)

    @property
    def sd_mass(self) -> float:
        return float(self.estimate.sd_mass)

    @property
    def sd_inertia(self) -> float:
        return float(self.estimate.sd_inertia)

    @property
    def covariance(self) -> np.ndarray:
        return np.asarray(self.estimate.covariance, dtype=float)

    @property
    def reasons(self) -> tuple[str, ...]:
        return tuple(self.estimate.reasons)

    @property
    def eigenvalues(self) -> np.ndarray:
        """Rows [re, im, freq_hz, damping, mpc] of every identified mode, as the node publishes
        them on ``payload/eigenvalues``."""
        return np.array([[m.eigenvalue.real, m.eigenvalue.imag, m.frequency_hz, m.damping,
                          m.mpc] for m in self.estimate.modes], dtype=float).reshape(-1, 5)

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {"stamp_ns": self.stamp_ns, "stamp": self.stamp}
        d.update(self.estimate.to_dict())
        d["latency_ms"] = self.latency_ms if math.isfinite(self.latency_ms) else None
        return d


@dataclass(frozen=True)
class LiveWindow:
    """What the live identifier published for one window, read back from the bag:
    ``payload/estimate`` (mass, inertia), the matching ``payload/covariance`` (``None`` if the
    counts of the two topics differ) and the status of its ``/diagnostics`` (``""`` if absent)."""

    stamp_ns: int
    mass: float
    inertia: float
    covariance: tuple[float, ...] | None = None
    status: str = ""


#: relative differences within which a replay on another numerical stack (numpy, scipy, BLAS)
#: than the live identifier's still gives the same estimates (:meth:`LiveComparison.verdict`):
#: mass and inertia, and the covariance entries (a second-order quantity, further off). Measured
#: on the reference bag: bags/README.md.
ESTIMATE_ROUNDING_RTOL = 1e-7
COVARIANCE_ROUNDING_RTOL = 1e-5


@dataclass(frozen=True)
class LiveComparison:
    """Replayed against live estimates, by window stamp.

    ``matched``: stamps found in both; ``replay_only`` / ``live_only``: stamps of estimates only
    one of them has; ``max_rel_diff``: largest relative difference over mass, inertia and (when
    recorded) the covariance entries of the matched windows, ``estimate_rel_diff`` /
    ``covariance_rel_diff`` its two parts; ``status_mismatches``: stamps whose live diagnostic
    status differs from the replayed one; ``live_stack`` / ``replay_stack``: the numerical
    stacks (:func:`payload_id.threads.numerical_stack`) of the live identifier (its final
    diagnostics; empty for bags recorded before it stated them) and of this replay.
    """

    matched: tuple[int, ...]
    replay_only: tuple[int, ...]
    live_only: tuple[int, ...]
    estimate_rel_diff: float
    covariance_rel_diff: float = 0.0
    status_mismatches: tuple[int, ...] = ()
    #: the methods the live identifier's window diagnostics name (bags recorded since the
    #: identifier publishes it) and the replay's method
    live_methods: tuple[str, ...] = ()
    replay_method: str = ""
    live_stack: tuple[tuple[str, str], ...] = ()
    replay_stack: tuple[tuple[str, str], ...] = ()
    #: matched windows whose live covariance / live diagnostic status the bag holds (a bag
    #: recorded without payload/covariance or /diagnostics compares the estimates alone)
    covariances_compared: int = 0
    statuses_compared: int = 0

    @property
    def max_rel_diff(self) -> float:
        return max(self.estimate_rel_diff, self.covariance_rel_diff)

    def _same_windows(self) -> bool:
        return (bool(self.matched) and not self.replay_only and not self.live_only
                and not self.status_mismatches)

    def equal(self, rtol: float = 1e-12) -> bool:
        """Same windows, same statuses, values within ``rtol``."""
        return self._same_windows() and self.max_rel_diff <= rtol

    def verdict(self, rtol: float = 1e-12) -> str:
        """``"equal"`` (:meth:`equal` at ``rtol``: bit for bit at the default), ``"rounding"``
        (the same windows and statuses, mass and inertia within
        :data:`ESTIMATE_ROUNDING_RTOL`, covariance entries within
        :data:`COVARIANCE_ROUNDING_RTOL`: what a replay on another numpy, scipy or BLAS than the
        live identifier's gives), or ``"different"``."""
        if self.equal(rtol):
            return "equal"
        if (self._same_windows() and self.estimate_rel_diff <= max(rtol, ESTIMATE_ROUNDING_RTOL)
                and self.covariance_rel_diff <= max(rtol, COVARIANCE_ROUNDING_RTOL)):
            return "rounding"
        return "different"

    def stack_differences(self) -> list[str]:
        """``"numpy 2.4.6 live, 2.5.5 here"`` for each part of the numerical stack that differs
        (empty when the live stack is unknown or the same)."""
        if not self.live_stack:
            return []
        live, mine = dict(self.live_stack), dict(self.replay_stack)
        return [f"{k} {live[k]} live, {mine.get(k, '?')} here" for k in live
                if live[k] != mine.get(k)]

    def summary(self, rtol: float = 1e-12) -> str:
        cov = (f"{self.covariance_rel_diff:.3g} in the covariance" if self.covariances_compared
               else "no live covariance in the bag")
        head = (f"replayed vs live estimates: {len(self.matched)} window(s) matched by stamp, "
                f"max relative difference {self.estimate_rel_diff:.3g} in mass and inertia, "
                f"{cov}")
        extra = []
        if self.matched and not self.statuses_compared:
            extra.append("no live window status in /diagnostics (statuses not compared)")
        if self.replay_only:
            extra.append(f"{len(self.replay_only)} only in the replay "
                         f"({_stamps(self.replay_only)})")
        if self.live_only:
            extra.append(f"{len(self.live_only)} only live ({_stamps(self.live_only)})")
        if self.status_mismatches:
            extra.append(f"status differs at {_stamps(self.status_mismatches)}")
        verdict = self.verdict(rtol)
        text = f"{head}; {'; '.join(extra) + '; ' if extra else ''}"
        if verdict == "equal":
            return text + f"EQUAL (rtol {rtol:g})"
        if verdict == "rounding":
            text += (f"EQUAL TO ROUNDING (mass and inertia within {self.estimate_rel_diff:.2g}, "
                     f"covariance within {self.covariance_rel_diff:.2g}; bit for bit needs the "
                     "live identifier's numerical stack")
            diff = self.stack_differences()
            if diff:
                return text + ": " + "; ".join(diff) + ")"
            if self.live_stack:
                return text + ": it was the same (another CPU or build of the same versions?))"
            return text + ": numpy, scipy, BLAS, payload_id; this bag does not record it)"
        text += f"DIFFERENT (rtol {rtol:g})"
        if self._same_windows() and self.stack_differences():
            text += " (" + "; ".join(self.stack_differences()) + ")"
        if self.live_methods and self.replay_method not in self.live_methods:
            live = ", ".join(self.live_methods)
            return text + (f"; the live identifier ran method {live}, this replay "
                           f"{self.replay_method}: replay with --method {self.live_methods[0]}")
        return text + "; the live identifier ran with other parameters?"


def _stamps(stamps: Sequence[int], n: int = 5) -> str:
    text = ", ".join(f"{s * 1e-9:.3f} s" for s in stamps[:n])
    return text + (", ..." if len(stamps) > n else "")


@dataclass
class ReplayResult:
    """Everything a replay produced.

    ``windows``: every identified window in order (including ERROR ones, which the node does
    not publish an estimate for); ``counters``: the node's counters at the end (received_joint,
    paired, rejected, gaps, windows, dropped_windows, ...); ``messages``: measurement messages
    fed to the node; ``skipped``: messages that could not be decoded or converted, with
    ``skip_reasons`` (reason -> count) and ``skip_first`` (reason -> log time [ns] of its first
    message); ``timelines``: log times [ns] at which the header stamps started over (a restarted
    simulator: each timeline is reordered and fed on its own, in arrival order, as the live node
    received them); ``late``: messages fed after a later stamp (beyond the
    reorder window); ``diagnostics``: every diagnostic the node published (incl. the final
    one); ``live``: the live identifier's estimates found in the bag; ``live_status``: window
    stamp -> live diagnostic status; ``live_final``: the live final diagnostic values;
    ``live_methods``: the methods named by the live window diagnostics;
    ``read_report``: what the bag reader could not read; ``notes``: hints about the input;
    ``wall_s``: replay wall time; ``span_s``: header-stamp span of the fed messages.
    """

    bag: Path
    topics: dict[str, str]
    params: dict[str, Any]
    #: the identification method the replay ran (the node's resolved configuration)
    method: str = ""
    windows: list[ReplayWindow] = field(default_factory=list)
    counters: dict[str, int] = field(default_factory=dict)
    messages: int = 0
    skipped: int = 0
    skip_reasons: dict[str, int] = field(default_factory=dict)
    skip_first: dict[str, int] = field(default_factory=dict)  # reason -> first log time [ns]
    late: int = 0
    timelines: list[int] = field(default_factory=list)  # log time [ns] where each later starts
    diagnostics: list[DiagnosticSample] = field(default_factory=list)
    live: list[LiveWindow] = field(default_factory=list)
    live_status: dict[int, str] = field(default_factory=dict)
    live_final: dict[str, str] = field(default_factory=dict)
    live_methods: set[str] = field(default_factory=set)
    read_report: ReadReport = field(default_factory=ReadReport)
    notes: list[str] = field(default_factory=list)
    wall_s: float = 0.0
    span_s: float = 0.0

    def skip(self, reason: str, log_time_ns: int) -> None:
        """Count one message left out for ``reason`` (the first one's log time is kept)."""
        self.skip_reasons[reason] = self.skip_reasons.get(reason, 0) + 1
        self.skip_first.setdefault(reason, int(log_time_ns))

    @property
    def dropped(self) -> list[tuple[int, str]]:
        """(stamp [ns], reason) of every window the node dropped (its DROPPED diagnostics)."""
        return [(d.stamp_ns, d.message.removeprefix("window dropped: "))
                for d in self.diagnostics if dict(d.values).get("status") == "DROPPED"]

    @property
    def estimates(self) -> list[ReplayWindow]:
        """The windows the node published an estimate for (:attr:`ReplayWindow.published`)."""
        return [w for w in self.windows if w.published]

    @property
    def speed(self) -> float:
        """Message time replayed per wall time (x real time)."""
        return self.span_s / self.wall_s if self.wall_s > 0 else math.inf

    @property
    def messages_per_s(self) -> float:
        return self.messages / self.wall_s if self.wall_s > 0 else math.inf

    def compare_live(self) -> LiveComparison | None:
        """Compare the replayed estimates with the live ones in the bag (``None``: the bag
        holds no live estimates)."""
        if not self.live:
            return None
        live = {w.stamp_ns: w for w in self.live}
        mine = {w.stamp_ns: w for w in self.estimates}
        matched = sorted(set(live) & set(mine))
        worst_est = worst_cov = 0.0
        n_cov = 0
        for s in matched:
            a, b = mine[s], live[s]
            worst_est = max(worst_est, _rel(a.mass, b.mass), _rel(a.inertia, b.inertia))
            if b.covariance is not None:
                n_cov += 1
                for x, y in zip(a.covariance.ravel().tolist(), b.covariance):
                    worst_cov = max(worst_cov, _rel(x, y))
        status = {w.stamp_ns: w.status for w in self.windows}
        compared = [s for s in self.live_status if s in status]
        mismatch = sorted(s for s in compared if status[s] != self.live_status[s])
        live_stack = tuple((k.removeprefix(STACK_KEY_PREFIX), v)
                           for k, v in self.live_final.items() if k.startswith(STACK_KEY_PREFIX))
        return LiveComparison(tuple(matched), tuple(sorted(set(mine) - set(live))),
                              tuple(sorted(set(live) - set(mine))), worst_est, worst_cov,
                              tuple(mismatch), tuple(sorted(self.live_methods)), self.method,
                              live_stack, tuple(numerical_stack().items()), n_cov,
                              len(compared))

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (NaN/inf -> None)."""
        cmp = self.compare_live()
        rep = self.read_report
        return _clean({
            "bag": str(self.bag),
            "topics": dict(self.topics),
            "params": {k: v for k, v in self.params.items()},
            "method": self.method,
            "windows": [w.to_dict() for w in self.windows],
            "counters": dict(self.counters),
            "messages": self.messages,
            "skipped": self.skipped,
            "skip_reasons": dict(self.skip_reasons),
            "skip_first_log_time_ns": dict(self.skip_first),
            "dropped_windows": [{"stamp_s": s * 1e-9, "reason": why}
                                for s, why in self.dropped],
            "late": self.late,
            "timeline_restarts_log_time_ns": list(self.timelines),
            "live": None if cmp is None else {
                "estimates": len(self.live), "matched": len(cmp.matched),
                "replay_only_stamps_ns": list(cmp.replay_only),
                "live_only_stamps_ns": list(cmp.live_only),
                "status_mismatch_stamps_ns": list(cmp.status_mismatches),
                "max_rel_diff": cmp.max_rel_diff, "estimate_rel_diff": cmp.estimate_rel_diff,
                "covariance_rel_diff": cmp.covariance_rel_diff, "equal": cmp.equal(),
                "verdict": cmp.verdict(), "live_stack": dict(cmp.live_stack),
                "replay_stack": dict(cmp.replay_stack)},
            "read": {"complete": rep.complete, "messages": rep.messages,
                     "salvaged_messages": rep.salvaged_messages,
                     "lost_messages": rep.lost_messages, "lost_bytes": rep.lost_bytes,
                     "file_bytes": rep.file_bytes, "problems": list(rep.problems)},
            "notes": list(self.notes),
            "timing": {"wall_s": self.wall_s, "span_s": self.span_s,
                       "x_real_time": self.speed, "messages_per_s": self.messages_per_s},
        })

    def write_json(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        return path


def _rel(x: float, y: float) -> float:
    if x == y:  # also equal infinities
        return 0.0
    if not (math.isfinite(x) and math.isfinite(y)):
        return math.inf
    return abs(x - y) / max(abs(x), abs(y))


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj


# -- fast JointState decoding --------------------------------------------------------------------
#: The one JointState CDR codec of the package (the DDS runtime's, :mod:`payload_id.ros.dds.cdr`).
_DECODER = JointStateCodec()


def decode_joint_state(cdr: bytes) -> StateSample | None:
    """A ``sensor_msgs/msg/JointState`` in little-endian plain CDR -> :class:`StateSample`, or
    ``None`` if the bytes are anything else or inconsistent (then use rosbags and
    :func:`payload_id.ros.convert.to_sample`, which say what is wrong).

    :meth:`payload_id.ros.dds.cdr.JointStateCodec.decode`: a message with a known layout (same
    frame_id, names and array lengths) is read with one precompiled struct; any other is parsed
    field by field and its layout remembered. Up to 3 bytes of final padding are accepted."""
    return _DECODER.decode(cdr)


def _slow_sample(msg: BagMessage) -> Any:
    from payload_id.ros import convert

    return convert.to_sample(msg.msgtype or _JOINT_STATE, msg.decode())


# -- parameters ----------------------------------------------------------------------------------
def identifier_params(params_file: str | Path | None = DEFAULT_PARAMS_FILE,
                      params: Mapping[str, Any] | None = None, *, method: str | None = None,
                      namespace: str = "") -> dict[str, Any]:
    """The raw (flat dotted) identifier parameters of a replay: ``params_file`` sections for
    the identifier, then ``params``, then ``method``; ``background`` false."""
    from payload_id.config import find_msg_config, load_params_file

    raw: dict[str, Any] = {}
    if params_file:
        raw.update(load_params_file(find_msg_config(str(params_file)), "identifier",
                                    namespace))
    raw.update(dict(params or {}))
    if method is not None:
        raw["identification.method"] = method
    raw["background"] = False
    return raw


# -- replay --------------------------------------------------------------------------------------
def _namespace_of(bag_topics: Sequence[str], leaf: str) -> list[str]:
    return sorted({t[: -len(leaf) - 1] for t in bag_topics
                   if t.endswith("/" + leaf) and t != "/" + leaf})


def _check_topics(reader: BagReader, joint: str, link: str, namespace: str) -> None:
    topics = reader.topics
    missing = [t for t in (joint, link) if t not in topics]
    present = ", ".join(f"{t.name} ({t.msgtype}, {t.count} msgs)"
                        for t in topics.values()) or "none"
    if missing:
        hint = ""
        spaces = _namespace_of(list(topics), TOPIC_JOINT_STATES)
        if spaces:
            hint = (f" (the bag has joint_states under namespace {', '.join(spaces)}: pass "
                    f"--namespace {spaces[0]})")
        elif namespace and any(t in topics for t in ("/joint_states", "/link_states")):
            hint = " (the bag has them in the root namespace: drop --namespace)"
        raise BagError(f"bag {reader.path} has no topic {' and no topic '.join(missing)}"
                       f"{hint}; topics present: {present}")
    reader.check_types({joint: _JOINT_STATE, link: _JOINT_STATE}, strict=True)
    foreign = [f"{t} ({topics[t].serialization_format!r})" for t in (joint, link)
               if topics[t].serialization_format != "cdr"]
    if foreign:
        raise BagError(f"bag {reader.path}: {', '.join(foreign)} not stored as CDR, the only "
                       "serialization ROS 2 bags of these messages use; nothing to replay")
    empty = [t for t in (joint, link) if topics[t].count == 0]
    if empty:
        raise BagError(f"bag {reader.path}: no readable message on {', '.join(empty)}; "
                       f"topics present: {present}")


def _optional(reader: BagReader, name: str, msgtype: str) -> str | None:
    """``name`` if the bag has readable messages of ``msgtype`` on it, else ``None``."""
    info = reader.topics.get(name)
    if info is None or info.count == 0:
        return None
    parts = info.msgtype.split("/")
    found = f"{parts[0]}/msg/{parts[1]}" if len(parts) == 2 else info.msgtype
    return name if found == msgtype else None


def replay(bag_path: str | Path, params: Mapping[str, Any] | None = None, *,
           params_file: str | Path | None = DEFAULT_PARAMS_FILE, method: str | None = None,
           namespace: str = "", reorder_window: int = DEFAULT_REORDER_WINDOW,
           typestore: Any = None) -> ReplayResult:
    """Replay ``bag_path`` (bag directory, ``.mcap`` or ``.db3`` file) through the identifier
    node logic.

    ``params``: flat dotted parameter overrides (``{"identification.method": "modal"}``),
    applied after ``params_file`` (``None``: defaults only); ``method``: shortcut for
    ``identification.method``; ``namespace``: the bag's topics are ``<namespace>/joint_states``
    etc. (and params-file sections ``<namespace>/identifier`` apply). Raises
    :class:`BagError` for a file that is not a bag or lacks the measurement topics, and
    :class:`payload_id.nodes.params.ParameterError` for invalid parameters.
    """
    from payload_id.config import fully_qualified_name
    from payload_id.nodes.identifier import IdentifierNode
    from payload_id.ros.args import normalize_namespace
    from payload_id.threads import single_blas_thread

    if not isinstance(reorder_window, int) or reorder_window < 1:
        raise ValueError(f"reorder_window must be an integer >= 1, got {reorder_window!r}")
    ns = normalize_namespace(namespace)
    raw = identifier_params(params_file, params, method=method, namespace=ns)
    # invalid parameters fail before the bag is read; named as the live node in namespace ns
    node = IdentifierNode(raw, full_name=fully_qualified_name(IdentifierNode.NAME, ns))
    joint = absolute_topic(TOPIC_JOINT_STATES, ns or "/")
    link = absolute_topic(TOPIC_LINK_STATES, ns or "/")
    t0 = time.perf_counter()  # the replay's wall time includes opening (indexing) the bag
    caught: list[warnings.WarningMessage] = []
    threshold = gc.get_threshold()
    try:
        # The reorder buffer holds tens of thousands of samples; with the default generation-0
        # threshold (700 allocations) the cyclic GC rescans them all the time (~30 % of the
        # replay's CPU time). The messages create no reference cycles, so collect rarely.
        gc.set_threshold(max(threshold[0], _GC_THRESHOLD), *threshold[1:])
        with warnings.catch_warnings(record=True) as caught, single_blas_thread():
            # one BLAS thread, as the identifier executable: the live estimates' exact bits
            warnings.simplefilter("always", BagWarning)
            result = _replay_bag(node, bag_path, raw, joint, link, ns, reorder_window,
                                 typestore)
    finally:
        gc.set_threshold(*threshold)
        for w in caught:  # the reader's warnings, re-issued at the caller of replay()
            if issubclass(w.category, BagWarning):
                warnings.warn(w.message, stacklevel=2)
            else:
                warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    result.wall_s = time.perf_counter() - t0
    _notes(result, node)
    return result


def _replay_bag(node: Any, bag_path: str | Path, raw: dict[str, Any], joint: str, link: str,
                ns: str, reorder_window: int, typestore: Any) -> ReplayResult:
    with open_bag(bag_path, typestore=typestore) as reader:
        _check_topics(reader, joint, link, ns)
        est_topic = _optional(reader, absolute_topic(TOPIC_ESTIMATE, ns or "/"),
                              TOPIC_TYPES[TOPIC_ESTIMATE])
        cov_topic = _optional(reader, absolute_topic(TOPIC_COVARIANCE, ns or "/"),
                              TOPIC_TYPES[TOPIC_COVARIANCE])
        diag_topic = _optional(reader, TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS])
        wanted = [t for t in (joint, link, est_topic, cov_topic, diag_topic) if t]
        result = ReplayResult(Path(bag_path), {"joint_states": joint, "link_states": link},
                              dict(raw), node.config.method)
        standard = reader.standard_definition(_JOINT_STATE)
        if not standard:
            result.notes.append(f"the bag's schema of {_JOINT_STATE} differs from ROS 2 "
                                "Humble's: its messages are decoded with the bag's schema")
        _run(node, reader.messages(wanted), joint, link, est_topic, cov_topic, diag_topic,
             reorder_window, result, fast=standard)
        result.read_report = reader.report
    return result


def _run(node: Any, messages: Iterator[BagMessage], joint: str, link: str,
         est_topic: str | None, cov_topic: str | None, diag_topic: str | None,
         window: int, result: ReplayResult, fast: bool = True) -> None:
    """``fast``: decode the measurements with the fixed-layout codec (the bag's JointState
    schema is Humble's), else with the bag's schema (rosbags). The live identifier's statuses
    are those named as the replaying node's (:func:`diagnostic_status_name`), or as bags
    recorded before that naming named them (:data:`LEGACY_STATUS_NAME`)."""
    from payload_id.nodes.identifier import LEGACY_STATUS_NAME

    status_names = {node.status_name, LEGACY_STATUS_NAME}
    slots = {joint: 0, link: 1}
    rel = (TOPIC_JOINT_STATES, TOPIC_LINK_STATES)
    # Reorder buffer: collect up to 2 * window messages, sort (timsort: linear on the nearly
    # sorted input), feed the first window of them. A message is fed in stamp order unless
    # more than `window` messages with later stamps arrived before it.
    # CLOCK_RESET_MESSAGES stamps in a row far below their topic's newest start a new timeline
    # (fewer are stale messages, fed as they are): its messages are held until the other topic
    # has started over too, then the old timeline is fed to its end and the held messages become
    # the pending ones (sorting both timelines together would interleave them).
    pending: list[tuple[int, int, int, StateSample]] = []
    held: list[tuple[int, int, int, StateSample]] | None = None
    tentative: list[list[tuple[int, int, int, StateSample]]] = [[], []]
    newest: list[int | None] = [None, None]  # per topic, in arrival order
    jumped = [False, False]
    seq = 0
    first: int | None = None
    last = -1
    span_ns = 0  # of the timelines already fed
    live_est: list[InertiaSample] = []
    live_cov: list[LabelledMatrix] = []
    counters = node.counters
    windows = result.windows
    diagnostics = result.diagnostics
    on_state = node.on_state

    def feed(items: list[tuple[int, int, int, StateSample]]) -> None:
        nonlocal first, last
        if items and first is None:
            first = items[0][0]
        late = 0
        for stamp, slot, _, sample in items:
            if stamp < last:
                late += 1
            else:
                last = stamp
            before = counters.windows
            pubs = on_state(rel[slot], sample)
            if pubs:
                _collect(node, pubs, counters.windows - before, windows, diagnostics)
        result.late += late
        result.messages += len(items)

    def new_timeline() -> None:
        nonlocal pending, held, first, last, span_ns
        pending.sort()
        feed(pending)
        if first is not None:
            span_ns += last - first
        first, last = None, -1
        pending, held = held or [], None
        for k in (0, 1):  # a topic that did not start over keeps its old newest stamp
            if jumped[k]:
                newest[k] = max((p[0] for p in pending if p[1] == k), default=None)
        jumped[:] = [False, False]

    # one codec per topic: each sees one layout, so every message takes the fast path
    decoders = (JointStateCodec().decode, JointStateCodec().decode) if fast else \
        ((lambda cdr: None),) * 2
    for msg in messages:
        slot = slots.get(msg.topic)
        if slot is not None:
            sample = decoders[slot](msg.cdr)
            if sample is None:
                try:
                    sample = _slow_sample(msg)
                except Exception as exc:  # rosbags or conversion: skip, count, say why
                    result.skipped += 1
                    result.skip(f"{msg.topic}: {type(exc).__name__}: {exc}", msg.log_time_ns)
                    continue
            stamp = sample.stamp_ns
            item = (stamp, slot, seq, sample)
            seq += 1
            if jumped[slot]:
                held.append(item)
                if len(held) >= 2 * window:  # the other topic does not start over
                    new_timeline()
                continue
            top = newest[slot]
            if top is not None and stamp < top - TIMELINE_JUMP_NS:
                run = tentative[slot]
                run.append(item)
                if len(run) < CLOCK_RESET_MESSAGES:
                    continue
                jumped[slot] = True
                if held is None:
                    held = []
                    result.timelines.append(msg.log_time_ns)
                held.extend(run)
                tentative[slot] = []
                if jumped[1 - slot]:
                    new_timeline()
                continue
            if tentative[slot]:  # stale messages, not a new clock: fed as they are
                pending.extend(tentative[slot])
                tentative[slot] = []
            if top is None or stamp > top:
                newest[slot] = stamp
            pending.append(item)
            if len(pending) >= 2 * window:
                pending.sort()
                feed(pending[:window])
                del pending[:window]
        elif msg.topic == est_topic:
            s = _side_sample(msg, result)
            if isinstance(s, InertiaSample):
                live_est.append(s)
        elif msg.topic == cov_topic:
            s = _side_sample(msg, result)
            if isinstance(s, LabelledMatrix):
                live_cov.append(s)
        elif msg.topic == diag_topic:
            s = _side_sample(msg, result)
            for d in s if isinstance(s, tuple) else ():
                if d.name not in status_names:
                    continue
                values = dict(d.values)
                if values.get("final") == "true":
                    result.live_final = values
                elif "window_end" in values and "status" in values:
                    result.live_status[d.stamp_ns] = values["status"]
                    if "method" in values:
                        result.live_methods.add(values["method"])
    for run in tentative:  # too few to be a new clock
        pending.extend(run)
    if held is not None:  # only one topic started over
        new_timeline()
    pending.sort()
    feed(pending)
    before = counters.windows
    final = node.flush()
    _collect(node, final, counters.windows - before, windows, diagnostics)
    result.span_s = (span_ns + (last - first if first is not None else 0)) * 1e-9
    result.counters = {k: int(v) for k, v in vars(counters).items()}
    covs = live_cov if len(live_cov) == len(live_est) else None
    result.live = [LiveWindow(e.stamp_ns, e.mass, e.izz,
                              tuple(covs[i].data) if covs is not None else None,
                              result.live_status.get(e.stamp_ns, ""))
                   for i, e in enumerate(live_est)]


def _side_sample(msg: BagMessage, result: ReplayResult) -> Any:
    from payload_id.ros import convert

    try:
        return convert.to_sample(msg.msgtype, msg.decode())
    except Exception as exc:  # a broken live result must not stop the replay
        result.skip(f"{msg.topic}: {type(exc).__name__}: {exc}", msg.log_time_ns)
        return None


def _collect(node: Any, pubs: list[Any], new_windows: int, windows: list[ReplayWindow],
             diagnostics: list[DiagnosticSample]) -> None:
    """Record the windows identified during one node call from its publications."""
    ends = []
    published = False
    for p in pubs:
        published = published or p.topic == TOPIC_ESTIMATE
        if p.topic == TOPIC_DIAGNOSTICS:
            diagnostics.append(p.sample)
            values = dict(p.sample.values)
            if "window_end" in values:
                ends.append((p.sample.stamp_ns, values.get("latency_ms", "nan")))
    if new_windows <= 0:
        return
    if new_windows != 1 or len(ends) != 1:  # synchronous mode identifies one window per call
        warnings.warn(RuntimeWarning(
            f"{new_windows} window(s) and {len(ends)} window diagnostic(s) from one sample; "
            "only the last window is reported (the identifier's contract changed?)"),
            stacklevel=2)
        if not ends:
            return
    stamp, latency = ends[-1]
    try:
        lat = float(latency)
    except ValueError:
        lat = math.nan
    windows.append(ReplayWindow(int(stamp), node.last_estimate, lat, published))


def _notes(result: ReplayResult, node: Any) -> None:
    c, notes = result.counters, result.notes
    if result.skipped:
        notes.append(f"{result.skipped} measurement message(s) could not be decoded or "
                     "converted and were skipped")
    if c.get("rejected"):
        notes.append(f"the identifier rejected {c['rejected']} message(s): "
                     f"{node.last_rejection}")
    if result.late:
        notes.append(f"{result.late} message(s) arrived more than the reorder window late and "
                     "were fed out of stamp order")
    if c.get("paired", 0) == 0 and result.messages and not c.get("rejected") \
            and not result.skipped and not c.get("clock_resets"):
        notes.append("no joint_states/link_states pair shared a header stamp: the topics do not "
                     "come from one synchronized source")
    elif c.get("gaps", 0) and not result.windows:
        notes.append(f"{c['gaps']} gap(s) in the stamps and no window: does sample_rate "
                     f"({node.rate:g} Hz) match the bag's stamp spacing?")
    if result.timelines:
        notes.append(f"the header stamps started over {len(result.timelines)} time(s) (a "
                     "restarted simulator?): each timeline was fed on its own, in the order "
                     "recorded; the identifier counted "
                     f"{c.get('clock_resets', 0)} clock reset(s)")
    f = result.live_final
    if f:
        for key, topic in (("received_joint", "joint_states"), ("received_link", "link_states")):
            live_n = int(f.get(key, "0") or 0)
            mine = c.get(key, 0)
            if live_n > mine:
                notes.append(f"the live identifier received {live_n} {topic} message(s), the "
                             f"bag holds {mine}: windows using the missing samples cannot be "
                             "reproduced")


# -- presentation --------------------------------------------------------------------------------
def _pm() -> str:
    enc = getattr(sys.stdout, "encoding", None) or "ascii"
    try:
        "±".encode(enc)
        return "±"
    except (UnicodeEncodeError, LookupError):
        return "+-"


def format_table(result: ReplayResult, *, reasons: bool = True, width: int = 110) -> str:
    """Window end, mass ± SD, inertia ± SD, status (and the live comparison) as text; the
    reasons of a window that is not OK below it, wrapped at ``width``."""
    pm = _pm()
    live = {w.stamp_ns: w for w in result.live}

    def val(v: float, sd: float) -> str:
        if not math.isfinite(v):
            return f"{'n/a':>10}{'':>13}"
        return f"{v:10.4f} {pm} {sd:<10.3g}" if math.isfinite(sd) else f"{v:10.4f} {pm} {'n/a':<10}"

    head = (f"{'window end [s]':>14}  {'mass [kg]':<23}  {'inertia [kg m^2]':<23}  "
            f"{'status':<6}" + ("  live" if live else ""))
    lines = [head, "-" * len(head)]
    for w in result.windows:
        row = (f"{w.stamp:14.3f}  {val(w.mass, w.sd_mass):<23}  "
               f"{val(w.inertia, w.sd_inertia):<23}  {w.status:<6}")
        if live:
            lw = live.get(w.stamp_ns)
            if lw is None:
                row += "  " + ("replay only" if w.published else "-")
            elif not w.published:
                row += "  live only"
            else:
                d = max(_rel(w.mass, lw.mass), _rel(w.inertia, lw.inertia))
                row += "  equal" if d == 0 else f"  rel. diff {d:.2g}"
        lines.append(row)
        if reasons and w.reasons and w.status != "OK":
            import textwrap

            for r in w.reasons:  # whole, wrapped: the reason is the diagnosis
                lines += textwrap.wrap(r, width, initial_indent=f"{'':16}- ",
                                       subsequent_indent=f"{'':18}", break_on_hyphens=False)
    if not result.windows:
        lines.append(f"{'':>14}  (no window identified)")
    return "\n".join(lines)


def format_summary(result: ReplayResult) -> str:
    c = result.counters
    n_est = len(result.estimates)
    lines = [
        f"messages: {result.messages} fed ({c.get('received_joint', 0)} joint_states, "
        f"{c.get('received_link', 0)} link_states), {result.skipped} skipped (undecodable), "
        f"{c.get('rejected', 0)} rejected by the identifier, {c.get('paired', 0)} paired",
        f"windows: {len(result.windows)} identified ({n_est} estimate(s), "
        f"{c.get('errors', 0)} ERROR, {c.get('warnings', 0)} WARN), "
        f"{c.get('dropped_windows', 0)} dropped; gaps {c.get('gaps', 0)}, out of order "
        f"{c.get('out_of_order', 0)}, duplicates {c.get('duplicates', 0)}, unpaired "
        f"{c.get('unpaired', 0)}",
    ]
    cmp = result.compare_live()
    if cmp is not None:
        lines.append(cmp.summary())
    for reason, n in list(result.skip_reasons.items())[:5]:
        first = result.skip_first.get(reason)
        lines.append(f"skipped {n}x: {reason}"
                     + (f" (first at log time {first} ns)" if first is not None else ""))
    dropped = result.dropped
    for stamp, why in dropped[:5]:
        lines.append(f"dropped window at {stamp * 1e-9:.3f} s: {why}")
    if len(dropped) > 5:
        lines.append(f"... and {len(dropped) - 5} more dropped window(s)")
    lines += [f"note: {n}" for n in result.notes]
    lines.append(f"replayed {result.span_s:.3f} s of message time in {result.wall_s:.3f} s: "
                 f"{result.speed:.1f}x real time, {result.messages_per_s:.0f} messages/s")
    return "\n".join(lines)
