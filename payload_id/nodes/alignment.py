"""From two JointState streams to a contiguous, uniformly sampled record (no transport).

The identifier receives ``joint_states`` and ``link_states`` separately. This module

1. checks every message against the sensor configuration (:class:`ChannelMap`): entry names
   and count, and the arrays the configured channels need;
2. pairs the two topics by header stamp (exact integer ns), never by arrival order
   (:class:`StampPairer`): a stamp waits in a bounded pending map until its partner arrives;
3. appends paired samples to a ring buffer of one contiguous run (:class:`RunBuffer`): a stamp
   step that is not one sample period, a duplicate or backwards stamp, or a NaN/inf value
   restarts the run, so no identification window ever contains one of them.

Counting rules (:class:`AlignmentCounters`) are exact and documented per field.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Callable, Sequence

import numpy as np

from payload_id.model.sensors import JOINT_NAME, JOINT_TOPIC, SensorSet
from payload_id.nodes.samples import StateSample

_PLAN_CACHE_MAX = 16
#: consecutive messages far (> max_gap) before the last paired stamp that mean a clock reset
CLOCK_RESET_MESSAGES = 10


@dataclass
class AlignmentCounters:
    """What happened to the incoming samples (all counts since start).

    received_joint / received_link: messages received on each topic.
    rejected: messages whose names, entry count or arrays do not match the configured sensors
        (discarded; their partner is then counted in ``unpaired`` and the hole in ``gaps``).
    duplicates: messages whose stamp was already received on the same topic. An identical copy
        is ignored; a copy with different values excludes the stamp and restarts the run.
    out_of_order: messages stamped before the last paired stamp (discarded, run restarts).
    unpaired: messages dropped because their partner on the other topic never arrived (a later
        stamp was paired first, or they waited longer than ``max_gap``).
    paired: stamp pairs accepted into the run (finite, on the sample grid).
    nonfinite: stamp pairs with NaN/inf in a configured channel or the torque (excluded, run
        restarts after them).
    gaps: steps between consecutive paired stamps that are not one sample period.
    missing_samples: samples missing in those gaps (round(step / dt) - 1 each, >= 0).
    splits: times the contiguous run restarted (for any reason above).
    clock_resets: times the publisher's clock jumped back (``CLOCK_RESET_MESSAGES`` messages in
        a row stamped more than ``max_gap`` before the last paired stamp: a restarted simulator,
        a looped bag): the pairing starts over on the new timeline instead of discarding
        everything that follows as out of order.
    """

    received_joint: int = 0
    received_link: int = 0
    rejected: int = 0
    duplicates: int = 0
    out_of_order: int = 0
    unpaired: int = 0
    paired: int = 0
    nonfinite: int = 0
    gaps: int = 0
    missing_samples: int = 0
    splits: int = 0
    clock_resets: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: int(getattr(self, f.name)) for f in fields(self)}


# (source 0 = joint / 1 = link, field, index in that field, offset subtracted)
_Getter = tuple[int, str, int, float]


class ChannelMap:
    """Which message entry/field carries each configured channel, and message validation.

    Rows are built in the configured sensor order; the encoder channel is the deviation
    dtheta = position(joint_1) - ``theta0`` [rad]; the torque is effort(joint_1) [N m].
    ``link_states`` entries may come in any order but must be exactly the configured ones.
    """

    def __init__(self, sensors: SensorSet, theta0: float):
        self.sensors = sensors
        self.theta0 = float(theta0)
        self.joint_names: tuple[str, ...] = (JOINT_NAME,)
        link: list[str] = []
        for c in sensors.channels:
            topic, entry, _ = c.message_slot
            if topic != JOINT_TOPIC and entry not in link:
                link.append(entry)
        self.link_names: tuple[str, ...] = tuple(link)
        self._link_set = frozenset(link)
        slots = [c.message_slot for c in sensors.channels]
        self.joint_fields = tuple(sorted({f for t, _, f in slots if t == JOINT_TOPIC}))
        self.link_fields = tuple(sorted({f for t, _, f in slots if t != JOINT_TOPIC}))
        self._plans: dict[tuple[str, ...], list[_Getter]] = {}
        self._plan(self.link_names)

    def _plan(self, link_names: tuple[str, ...]) -> list[_Getter]:
        plan = self._plans.get(link_names)
        if plan is None:
            where = {n: i for i, n in enumerate(link_names)}
            plan = []
            for c in self.sensors.channels:
                topic, entry, fld = c.message_slot
                if topic == JOINT_TOPIC:
                    plan.append((0, fld, 0, self.theta0 if c.kind == "encoder" else 0.0))
                else:
                    plan.append((1, fld, where[entry], 0.0))
            if len(self._plans) >= _PLAN_CACHE_MAX:
                self._plans.pop(next(iter(self._plans)))
            self._plans[link_names] = plan
        return plan

    def check_joint(self, s: StateSample) -> str | None:
        """None if ``s`` fits the configuration, else the reason it is rejected."""
        if tuple(s.names) != self.joint_names:
            return (f"joint_states names {list(s.names)} do not match the configured "
                    f"{list(self.joint_names)} (one joint, the hub)")
        if len(s.effort) != 1:
            return f"joint_states has {len(s.effort)} effort values for 1 name (the torque)"
        for fld in self.joint_fields:
            if len(getattr(s, fld)) != 1:
                return (f"joint_states has {len(getattr(s, fld))} {fld} values for 1 name, "
                        f"the configured sensors need {fld}")
        return None

    def check_link(self, s: StateSample) -> str | None:
        """None if ``s`` fits the configuration, else the reason it is rejected."""
        names = tuple(s.names)
        if names != self.link_names and (len(names) != len(self.link_names)
                                          or frozenset(names) != self._link_set):
            return (f"link_states has {len(names)} entries {list(names)}; the configured "
                    f"sensors expect {len(self.link_names)}: {list(self.link_names)} (parameters "
                    "sensors.names/kinds/modes/positions must match the publisher's)")
        for fld in self.link_fields:
            n = len(getattr(s, fld))
            if n != len(names):
                return (f"link_states has {n} {fld} values for {len(names)} entries; the "
                        f"configured sensors need {fld}")
        return None

    def row(self, joint: StateSample, link: StateSample) -> tuple[float, list[float]]:
        """(tau [N m], channel values in sensor order) of a validated pair."""
        plan = self._plan(tuple(link.names))
        src = (joint, link)
        return joint.effort[0], [getattr(src[w], f)[i] - off for w, f, i, off in plan]


class RunBuffer:
    """Ring buffer of the current contiguous run: stamps [ns] and rows [tau, y_1..y_m].

    ``count`` is the absolute index of the next sample; samples ``run_start .. count-1`` form
    the run (the last ``capacity`` of them are kept).
    """

    def __init__(self, capacity: int, n_channels: int):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = int(capacity)
        self._stamps = np.zeros(self.capacity, dtype=np.int64)
        self._rows = np.zeros((self.capacity, n_channels + 1))
        self.count = 0
        self.run_start = 0

    @property
    def run_length(self) -> int:
        return min(self.count - self.run_start, self.capacity)

    def append(self, stamp: int, tau: float, values: Sequence[float]) -> int:
        """Store one sample; returns its absolute index."""
        i = self.count % self.capacity
        self._stamps[i] = stamp
        r = self._rows[i]
        r[0] = tau
        r[1:] = values
        self.count += 1
        return self.count - 1

    def split(self) -> None:
        """Start a new run at the next sample."""
        self.run_start = self.count

    def holds(self, first: int, last: int) -> bool:
        """True if absolute indices first..last are all in the current run and the buffer."""
        return (first >= self.run_start and last < self.count and first <= last
                and self.count - first <= self.capacity)

    def window(self, first: int, last: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(stamps [ns] (K,), tau (K,), y (m, K)) of absolute indices first..last."""
        if not self.holds(first, last):
            raise IndexError(f"samples {first}..{last} are not in the current run")
        idx = np.arange(first, last + 1) % self.capacity
        rows = self._rows[idx]
        return self._stamps[idx], rows[:, 0].copy(), rows[:, 1:].T.copy()


class StampPairer:
    """Pairs ``joint_states`` and ``link_states`` by exact stamp and feeds a consumer in order.

    ``consume(stamp, joint, link, ok)`` is called once per completed stamp pair, in increasing
    stamp order; ``ok`` is False for a stamp that was received twice on one topic with
    different values (it must not enter a window). An identical second copy of a message (a
    redelivery) is counted in ``duplicates`` and otherwise ignored. ``split()`` is called when a
    differing duplicate or a backwards stamp arrives after its stamp was paired. Pending stamps
    wait at most ``horizon_ns`` (message time, against the newest stamp seen) and at most
    ``max_pending`` of them are kept.

    Messages stamped more than ``horizon_ns`` before the last paired stamp are held back: when
    ``CLOCK_RESET_MESSAGES`` of them arrive in a row, the publisher's clock jumped back (a
    restarted simulator, a looped bag): the pending stamps are dropped (unpaired), ``reset()``
    is called and the pairing starts over with the held messages (counted in
    ``clock_resets``). When a message on the old timeline comes first, the held ones were stale
    and are discarded as out of order, as is any message less late than ``horizon_ns``.
    """

    def __init__(self, counters: AlignmentCounters, horizon_ns: int, max_pending: int,
                 consume: Callable[[int, StateSample, StateSample, bool], None],
                 split: Callable[[], None], reset: Callable[[], None] | None = None):
        self.counters = counters
        self.horizon_ns = int(horizon_ns)
        self.max_pending = int(max_pending)
        self._consume = consume
        self._split = split
        self._reset = reset
        self._pending: dict[int, list] = {}  # stamp -> [joint, link, ok]
        self._behind: list[tuple[int, StateSample]] = []  # stamps far before last_paired
        self._last_pair: tuple[StateSample | None, StateSample | None] = (None, None)
        self.last_paired: int | None = None
        self.newest: int | None = None

    @property
    def pending(self) -> int:
        return len(self._pending)

    def add(self, slot: int, sample: StateSample) -> None:
        """A validated message; ``slot`` 0 = joint_states, 1 = link_states."""
        c = self.counters
        s = int(sample.stamp_ns)
        last = self.last_paired
        if last is not None and s < last - self.horizon_ns:
            self._behind.append((slot, sample))
            if len(self._behind) < CLOCK_RESET_MESSAGES:
                return
            behind, self._behind = self._behind, []
            c.clock_resets += 1
            self.drain()
            self.last_paired = self.newest = None
            if self._reset is not None:
                self._reset()
            else:
                self._split()
            for args in behind:
                self.add(*args)
            return
        if self._behind:  # stale messages, not a new clock
            c.out_of_order += len(self._behind)
            self._behind = []
            self._split()
        if last is not None and s <= last:
            if s == last:
                c.duplicates += 1
                if _same(sample, self._last_pair[slot]):  # a second copy: ignored
                    return
            else:
                c.out_of_order += 1
            self._split()
            return
        if self.newest is None or s > self.newest:
            self.newest = s
        entry = self._pending.get(s)
        if entry is None:
            entry = [None, None, True]
            entry[slot] = sample
            self._pending[s] = entry
            self._evict_stale()
            return
        if entry[slot] is not None:
            c.duplicates += 1
            if not _same(sample, entry[slot]):  # two values for one stamp: neither trusted
                entry[2] = False
            return
        entry[slot] = sample
        del self._pending[s]
        self._evict_before(s)
        self.last_paired = s
        self._last_pair = (entry[0], entry[1])
        self._consume(s, entry[0], entry[1], entry[2])

    def _drop(self, stamp: int) -> None:
        entry = self._pending.pop(stamp)
        self.counters.unpaired += (entry[0] is not None) + (entry[1] is not None)

    def _evict_before(self, s: int) -> None:
        pending = self._pending
        while pending:
            first = next(iter(pending))
            if first >= s:
                break
            self._drop(first)

    def _evict_stale(self) -> None:
        pending = self._pending
        limit = (self.newest or 0) - self.horizon_ns
        while pending:
            first = next(iter(pending))
            if first >= limit and len(pending) <= self.max_pending:
                break
            self._drop(first)

    def drain(self) -> int:
        """Drop every pending stamp (counted as unpaired); returns how many were dropped."""
        n = len(self._pending)
        for s in list(self._pending):
            self._drop(s)
        return n

    def finish(self) -> None:
        """The end of the stream: the pending stamps' partners will not come (unpaired), and
        messages held back as possibly a new clock were too few to be one (out of order)."""
        self.drain()
        if self._behind:
            self.counters.out_of_order += len(self._behind)
            self._behind = []


def _same(a: StateSample | None, b: StateSample | None) -> bool:
    """True if two messages are copies of each other (NaN equal to NaN: a redelivered message
    with a NaN in it is still a copy)."""
    return a == b or (a is not None and b is not None and repr(a) == repr(b))


def finite(tau: float, values: list[float]) -> bool:
    """True if the torque and every channel value are finite."""
    isf = math.isfinite
    return isf(tau) and all(map(isf, values))


__all__ = ["AlignmentCounters", "ChannelMap", "RunBuffer", "StampPairer", "finite"]
