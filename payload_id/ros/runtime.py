"""The contract between node logic and a runtime, and the hosting loops written once.

A runtime (``payload_id.ros.rclpy_runtime`` on ROS 2, ``payload_id.ros.dds.runtime`` without it)
implements :class:`Runtime`. It converts between ROS 2 messages and the samples of
:mod:`payload_id.nodes.samples` (via :mod:`payload_id.ros.convert`), applies the QoS of
``samples.TOPIC_QOS`` (and ``samples.CONTROL_TOPIC_QOS``), and resolves relative topic names
against its namespace and remappings. :func:`host_simulator` and :func:`host_identifier` are the
only place where a node is wired to topics, so every runtime behaves the same.

Flow control (``payload/progress``, :data:`payload_id.nodes.samples.TOPIC_PROGRESS`)
-------------------------------------------------------------------------------------
A reliable DDS reader acknowledges a sample when it is in the reader's queue, not when the
application has taken it: the measurement readers keep the last 1000 samples, so a publisher
that only waits for acknowledgements overwrites unread samples whenever the reader's callback
thread is starved (another process or thread holding the CPU or the GIL) for longer than the
queue lasts. No DDS mechanism tells a writer what a remote reader has *consumed* (a KEEP_ALL
reader with resource limits blocks the writer only inside one process in CycloneDDS). So the
consumer says it: :func:`host_identifier` publishes on ``payload/progress`` a std_msgs/Header
whose stamp means "every joint_states / link_states sample stamped before this has been taken
and handed to the node" (stamp 0: ready, subscriptions matched, nothing consumed yet) and whose
frame_id is the node's fully qualified name, at the latest every :data:`PROGRESS_EVERY` samples,
every :data:`POLL_PERIOD_S` seconds when it changed and every :data:`PROGRESS_REFRESH_S`
seconds anyway; on exit it publishes
:data:`LEFT_STAMP` ("gone"). :func:`host_simulator` never runs more than ``node.max_backlog``
samples (default 500, half the reader queue) ahead of the slowest consumer that reports
progress, at every ``real_time_factor``: at 0 it then runs exactly as fast as the consumers
take the data, above 0 it falls behind the wall clock (logged) instead of overwriting unread
samples. Plain subscribers (``ros2 topic echo``, a recorder) do not report and do not slow it
down. A consumer that makes no progress for ``node.wait_timeout`` seconds while the simulator
waits for it is dropped with a warning.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Callable, Protocol

from payload_id.nodes.simulator import DEFAULT_DISCOVERY_QUIET_S
from payload_id.nodes.samples import (
    CONTROL_TOPIC_TYPES,
    TOPIC_DIAGNOSTICS,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_PROGRESS,
    TOPIC_TYPES,
    HeaderSample,
    Publication,
    StateSample,
)

#: A consumer reports its progress at the latest after this many samples per topic.
PROGRESS_EVERY = 100
#: host_identifier: period [s] of the timer that calls ``node.poll()`` (background results go
#: out promptly) and reports a changed progress.
POLL_PERIOD_S = 0.02
#: A consumer repeats its progress report at least this often [s] (a report lost or overwritten
#: in a reader's queue must not leave a simulator waiting).
PROGRESS_REFRESH_S = 0.5
#: ``payload/progress`` stamp of a consumer that left (the largest builtin_interfaces/Time).
LEFT_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999
#: Default bound [samples] on how far the simulator runs ahead of a reporting consumer.
DEFAULT_MAX_BACKLOG = 500
#: Simulator timer period floor [s]: faster schedules publish several steps per tick (every
#: wake-up costs ~0.1 ms of CPU on a small VM; the samples keep their simulation stamps).
MIN_TICK_S = 5e-3
#: Simulator at real_time_factor > 0: behind the wall-clock schedule by more than this [s]
#: (CPU or a slow consumer), the schedule restarts from now instead of bursting to catch up.
MAX_CATCH_UP_S = 0.25
#: Simulator: how often [s] the start-up wait and a stalled flow control are re-checked.
WAIT_POLL_S = 0.01
#: Simulator start-up: after the measurement subscribers matched, wait at most this long [s]
#: for a progress-reporting consumer to announce itself ready (its readers then have matched
#: the simulator's writers too, so not even the first sample is treated as history).
SETTLE_S = 0.5
#: The simulator logs this (info or warn) on every path into its first step; tools that watch
#: its log for the start (the soak, the benchmark) look for it.
SIMULATION_STARTS = "starting the simulation"


class SamplePublisher(Protocol):
    def publish(self, sample: Any) -> None:
        """Convert ``sample`` to its ROS 2 message and publish it."""

    def wait_for_acks(self, timeout_s: float) -> bool:
        """Block until every matched reliable reader acknowledged; True if they did."""


class Runtime(Protocol):
    """What a node host needs from a transport.

    Optional (used when present): ``count_publishers(topic) -> int`` (matched publishers of
    this node's subscription on ``topic``), ``fully_qualified_name`` (``/ns/node``), and on
    publishers ``matched_subscriptions() -> int``. Timers returned by :meth:`create_timer` have
    ``cancel()`` and ``reset()`` (rclpy and the DDS runtime both do).
    """

    node_name: str
    params: dict[str, Any]  # raw parameter overrides (flat dotted names) from params files / -p

    def create_publisher(self, topic: str, msgtype: str) -> SamplePublisher: ...

    def create_subscription(self, topic: str, msgtype: str,
                            callback: Callable[[Any], None]) -> Any: ...

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Any: ...

    def spin(self) -> None:
        """Run callbacks until :meth:`shutdown` or SIGINT/SIGTERM."""

    def shutdown(self) -> None: ...

    def log(self, level: str, message: str) -> None:
        """level: 'debug' | 'info' | 'warn' | 'error'."""


class _Outputs:
    """The node's publishers; with ``log_windows`` each window's diagnostic (its estimate and
    status, or why there is none) is also logged, so a node run without ROS 2 tools shows its
    results in its log (INFO when OK, WARN otherwise)."""

    def __init__(self, runtime: Runtime, topics: list[str], log_windows: bool = False):
        self.publishers = {t: runtime.create_publisher(t, TOPIC_TYPES[t]) for t in topics}
        self._log = runtime.log if log_windows else None

    def publish(self, publications: list[Publication]) -> None:
        for pub in publications:
            self.publishers[pub.topic].publish(pub.sample)
            if self._log is not None and pub.topic == TOPIC_DIAGNOSTICS:
                d = pub.sample  # a DiagnosticSample: the node publishes one status at a time
                if any(k == "window_end" for k, _ in d.values):
                    self._log("info" if d.level == 0 else "warn", d.message)


def _matched_subscriptions(pub: Any) -> int | None:
    """Matched readers of a runtime publisher, or None if the runtime cannot say."""
    counter = getattr(pub, "matched_subscriptions", None)
    if counter is None:
        inner = getattr(pub, "publisher", None)  # an rclpy Publisher inside a wrapper
        counter = getattr(inner, "get_subscription_count", None)
    if counter is None:
        return None
    try:
        return int(counter())
    except Exception:  # noqa: BLE001 - a runtime that cannot tell: do not wait on it
        return None


def _count_publishers(runtime: Any, topic: str) -> int | None:
    counter = getattr(runtime, "count_publishers", None)
    if counter is None:
        return None
    try:
        return int(counter(topic))
    except Exception:  # noqa: BLE001 - a runtime that cannot tell
        return None


def _consumer_name(runtime: Any) -> str:
    try:
        name = getattr(runtime, "fully_qualified_name", None)
    except Exception:  # noqa: BLE001 - a property that fails: fall back to the node name
        name = None
    return str(name or "/" + str(getattr(runtime, "node_name", "identifier")))


# ---------------------------------------------------------------------------------------------
# simulator


@dataclass
class SimulatorStats:
    """What :func:`host_simulator` did: steps published, wall time from the first step [s],
    the real-time factor achieved, and the wall time [s] spent waiting for slow consumers."""

    steps: int = 0
    wall_s: float = 0.0
    achieved_rtf: float = math.nan
    flow_wait_s: float = 0.0
    consumers: tuple[str, ...] = ()


class _Consumer:
    __slots__ = ("consumed", "base", "changed")

    def __init__(self, consumed: int, base: int, now: float):
        self.consumed = consumed  # every sample stamped before this [ns] was consumed
        self.base = base  # the first stamp it can receive (joined then) [ns]
        self.changed = now


class _FlowControl:
    """Bounds the simulator's lead over the consumers that report ``payload/progress``.

    A consumer whose progress publisher has matched but that has not reported yet (it is
    starting) counts as one that has consumed nothing since it matched."""

    PENDING_CHECK_S = 0.02  # how often the matched progress publishers are counted

    def __init__(self, runtime: Any, max_backlog: int, period_ns: float, stall_timeout_s: float):
        self.runtime = runtime
        self.max_backlog = int(max_backlog)
        self.period_ns = float(period_ns)
        self.stall_timeout_s = float(stall_timeout_s)
        self.consumers: dict[str, _Consumer] = {}
        self.seen: set[str] = set()
        self.last_stamp: int | None = None  # stamp of the last published step
        self.on_change: Callable[[], None] | None = None
        self._stalled_since: float | None = None
        self.waited_s = 0.0
        self._sub: Any = None
        self._pending = 0  # matched progress publishers that have not reported
        self._pending_base: int | None = None  # first stamp they may have received
        self._pending_checked = -math.inf
        self._ignored = 0
        self._dropped: dict[str, int] = {}  # consumers given up on -> their last stamp
        if self.max_backlog > 0:
            self._sub = runtime.create_subscription(
                TOPIC_PROGRESS, CONTROL_TOPIC_TYPES[TOPIC_PROGRESS], self._on_progress)

    def _next_stamp(self) -> int:
        return 0 if self.last_stamp is None else self.last_stamp + int(round(self.period_ns))

    def _matched_progress_publishers(self) -> int | None:
        counter = getattr(self._sub, "matched_publications", None)
        if counter is not None:
            try:
                return int(counter())
            except Exception:  # noqa: BLE001
                return None
        return _count_publishers(self.runtime, TOPIC_PROGRESS)

    def _update_pending(self, now: float, force: bool = False) -> None:
        if self._sub is None or (not force and now - self._pending_checked
                                 < self.PENDING_CHECK_S):
            return
        self._pending_checked = now
        matched = self._matched_progress_publishers()
        pending = 0 if matched is None else max(0, matched - len(self.consumers)
                                                - self._ignored)
        if pending and self._pending_base is None:
            self._pending_base = self._next_stamp()
        elif not pending:
            self._pending_base = None
        self._pending = pending

    def _on_progress(self, sample: HeaderSample) -> None:
        now = time.monotonic()
        name, stamp = sample.frame_id, int(sample.stamp_ns)
        consumer = self.consumers.get(name)
        if name in self._dropped:  # given up on: back only once it makes progress again
            if stamp == self._dropped[name]:
                return
            del self._dropped[name]
            self._ignored = max(0, self._ignored - 1)
        if stamp >= LEFT_STAMP:
            if self.consumers.pop(name, None) is not None:
                self.runtime.log("info", f"flow control: {name} left")
        elif consumer is None or stamp == 0:  # new, or (re)started
            base = self._pending_base if self._pending_base is not None else self._next_stamp()
            self.consumers[name] = _Consumer(stamp, base, now)
            if name not in self.seen:
                self.seen.add(name)
                self.runtime.log("info", f"flow control: {name} reports its progress; running "
                                         f"at most {self.max_backlog} samples ahead of it")
        elif stamp != consumer.consumed:
            consumer.consumed, consumer.changed = stamp, now
        self._update_pending(now, force=True)
        if self.on_change is not None:
            self.on_change()

    def _backlog_since(self, start: int) -> int:
        if self.last_stamp is None or start > self.last_stamp:
            return 0
        return int((self.last_stamp - start) / self.period_ns + 1e-6) + 1

    def backlog(self, consumer: _Consumer) -> int:
        """Published samples the consumer has not consumed yet."""
        return self._backlog_since(max(consumer.consumed, consumer.base))

    def credit(self, want: int) -> int:
        """How many of ``want`` steps may be published now (0: wait for progress)."""
        self._update_pending(time.monotonic())
        backlogs = [self.backlog(c) for c in self.consumers.values()]
        if self._pending and self._pending_base is not None:
            backlogs.append(self._backlog_since(self._pending_base))
        if not backlogs:
            self._stalled(False)
            return want
        allowed = max(0, min(want, self.max_backlog - max(backlogs)))
        self._stalled(allowed == 0)
        return allowed

    def _stalled(self, stalled: bool) -> None:
        now = time.monotonic()
        if stalled and self._stalled_since is None:
            self._stalled_since = now
        elif not stalled and self._stalled_since is not None:
            self.waited_s += now - self._stalled_since
            self._stalled_since = None

    def drop_stalled(self) -> bool:
        """Stop waiting for consumers that made no progress for ``stall_timeout_s`` while the
        simulator waited for them; True if any was dropped."""
        if self._stalled_since is None:
            return False
        now = time.monotonic()
        waited = now - self._stalled_since
        dropped = False
        for name, c in list(self.consumers.items()):
            if now - max(c.changed, self._stalled_since) > self.stall_timeout_s \
                    and self.backlog(c) >= self.max_backlog:
                del self.consumers[name]
                self._dropped[name] = c.consumed
                self._ignored += 1  # still matched: not a pending one either
                dropped = True
                self.runtime.log("warn", f"flow control: {name} consumed nothing for "
                                         f"{self.stall_timeout_s:g} s; no longer waiting for it")
        if self._pending and waited > self.stall_timeout_s:
            self.runtime.log("warn", f"flow control: {self._pending} matched progress "
                                     f"publisher(s) never reported within "
                                     f"{self.stall_timeout_s:g} s; no longer waiting for them")
            self._ignored += self._pending
            self._pending, self._pending_base = 0, None
            dropped = True
        return dropped


def host_simulator(runtime: Runtime, node: Any) -> SimulatorStats:
    """Publish ``node.step()`` on a wall-clock schedule of ``node.real_time_factor``.

    - Start: with ``node.wait_for_subscribers = n > 0``, the first step waits (at most
      ``node.wait_timeout`` s, re-checked every :data:`WAIT_POLL_S` inside ``spin``, so
      signals work) until joint_states and link_states each have n matched subscribers, then
      up to :data:`SETTLE_S` for a progress-reporting consumer to say it is ready, and
      until no output topic has gained or lost a matched subscriber for
      ``node.discovery_quiet`` s (default
      :data:`~payload_id.nodes.simulator.DEFAULT_DISCOVERY_QUIET_S`). A subscriber's readers
      match one by one (SEDP): a recorder matched on joint_states may match payload/truth a
      few ms later, and at a high real_time_factor its first truth samples would otherwise go
      out before it listens; a reader created later than the quiet time still misses them.
    - ``real_time_factor > 0``: step k is due at ``k * period_s / real_time_factor`` wall
      seconds after the first; a timer (period ``max(period_s / rtf, MIN_TICK_S)``) publishes
      every due step, so the average rate is exact; behind by more than
      :data:`MAX_CATCH_UP_S` the schedule restarts from now (logged).
    - ``real_time_factor == 0``: as fast as the flow control allows, ``node.ack_every`` steps
      per burst; while no consumer reports progress, each burst then waits for the readers'
      acknowledgements (that bounds only what is in flight, not what is unread).
    - Flow control (module doc): never more than ``node.max_backlog`` samples ahead of the
      slowest consumer reporting on ``payload/progress`` (0 disables it).

    Stops the runtime when ``node.done``. Returns :class:`SimulatorStats`.
    """
    rtf = float(node.real_time_factor)
    period_s = float(node.period_s)
    ack_every = int(getattr(node, "ack_every", 100))
    wait_count = int(getattr(node, "wait_for_subscribers", 0))
    wait_timeout = float(getattr(node, "wait_timeout", 30.0))
    quiet_s = float(getattr(node, "discovery_quiet", DEFAULT_DISCOVERY_QUIET_S))
    flow = _FlowControl(runtime, getattr(node, "max_backlog", DEFAULT_MAX_BACKLOG),
                        period_s * 1e9, wait_timeout)
    outputs = _Outputs(runtime, list(node.OUTPUT_TOPICS))
    measurement = [k for k, t in enumerate(outputs.publishers)
                   if t in (TOPIC_JOINT_STATES, TOPIC_LINK_STATES)]  # start-up wait: indices
    stats = SimulatorStats()
    state: dict[str, Any] = {"t0": None, "k0": 0, "timer": None, "first": None,
                             "behind_logged": False, "watchdog": None}

    def publish_steps(n: int) -> None:
        for _ in range(n):
            if node.done:
                return
            pubs = node.step()
            outputs.publish(pubs)
            if pubs:
                flow.last_stamp = getattr(pubs[0].sample, "stamp_ns", flow.last_stamp)
            stats.steps += 1

    def finish_if_done() -> bool:
        if node.done:
            runtime.shutdown()
            return True
        return False

    def realtime_tick() -> None:
        if finish_if_done():
            return
        now = time.monotonic()
        if state["t0"] is None:
            state["t0"], state["first"] = now, now
        due = int((now - state["t0"]) * rtf / period_s) + 1 - (stats.steps - state["k0"])
        max_burst = max(1, int(MAX_CATCH_UP_S * rtf / period_s))
        if due > max_burst:  # far behind: restart the schedule from now
            if not state["behind_logged"]:
                state["behind_logged"] = True
                why = ("waiting for a slow consumer" if flow._stalled_since is not None
                       else "the CPU cannot keep up")
                runtime.log("warn", f"running behind real_time_factor {rtf:g} ({why}); "
                                    "the simulation continues slower")
            state["t0"] = now
            state["k0"] = stats.steps
        # a timer never fires early, so at least one step per tick (rounding of `due`)
        n = flow.credit(max(1, due))
        if n == 0 and flow.drop_stalled():
            n = flow.credit(max(1, due))
        publish_steps(n)
        finish_if_done()

    def burst_tick() -> None:
        if finish_if_done():
            return
        if state["first"] is None:
            state["first"] = time.monotonic()
        n = flow.credit(ack_every)
        if n == 0:
            state["timer"].cancel()  # re-armed by the next progress report (or the watchdog)
            if state["watchdog"] is None:
                state["watchdog"] = runtime.create_timer(0.5, watchdog)
            return
        publish_steps(n)
        if not flow.consumers:  # nobody reports progress: at least bound what is in flight
            for p in outputs.publishers.values():
                p.wait_for_acks(5.0)
        finish_if_done()

    def resume() -> None:
        timer = state["timer"]
        if timer is not None and rtf == 0 and timer.is_canceled() \
                and flow.credit(ack_every) > 0:
            timer.reset()

    def watchdog() -> None:
        if flow.drop_stalled():
            resume()

    def start() -> None:
        if rtf > 0:
            state["timer"] = runtime.create_timer(max(period_s / rtf, MIN_TICK_S), realtime_tick)
        else:
            state["timer"] = runtime.create_timer(1e-4, burst_tick)
            flow.on_change = resume

    if wait_count > 0:
        def output_counts() -> list[int | None]:
            return [_matched_subscriptions(p) for p in outputs.publishers.values()]

        t_wait = time.monotonic()
        wait = {"deadline": t_wait + wait_timeout, "matched_at": None, "timer": None,
                "all_counts": output_counts(), "changed_at": t_wait, "changes": 0}

        def wait_tick() -> None:
            now = time.monotonic()
            all_counts = output_counts()
            matched = all(all_counts[k] is None or all_counts[k] >= wait_count
                          for k in measurement)
            if matched and wait["matched_at"] is None:
                wait["matched_at"] = now
            if all_counts != wait["all_counts"]:
                wait["all_counts"], wait["changed_at"] = all_counts, now
                wait["changes"] += 1
            ready = (matched and now - wait["changed_at"] >= quiet_s
                     and (flow.max_backlog <= 0 or flow.consumers
                          or now - wait["matched_at"] >= SETTLE_S))
            if not ready and now < wait["deadline"]:
                return
            wait["timer"].cancel()
            if ready:
                who = (f"; ready: {', '.join(sorted(flow.consumers))}" if flow.consumers else "")
                runtime.log("info", f"{wait_count} subscriber(s) matched on the measurement "
                                    f"topics{who}; {SIMULATION_STARTS}")
            elif not matched:
                runtime.log("warn", f"fewer than {wait_count} subscriber(s) on the measurement "
                                    f"topics after {wait_timeout:g} s; {SIMULATION_STARTS} "
                                    "anyway")
            elif wait["changes"] and now - wait["changed_at"] < quiet_s:
                runtime.log("warn", f"subscriptions to the output topics still changing after "
                                    f"{wait_timeout:g} s; {SIMULATION_STARTS} anyway")
            else:  # matched; wait_timeout ended the settling (discovery, a ready consumer)
                runtime.log("info", f"{wait_count} subscriber(s) matched on the measurement "
                                    f"topics; {SIMULATION_STARTS} at wait_timeout "
                                    f"{wait_timeout:g} s without waiting longer for discovery to "
                                    "settle or for a progress-reporting consumer to be ready")
            start()

        wait["timer"] = runtime.create_timer(WAIT_POLL_S, wait_tick)
    else:
        runtime.log("info", f"{SIMULATION_STARTS} (wait_for_subscribers 0: without waiting "
                            "for subscribers; a subscriber gets only the samples published "
                            "after discovery matched it, even one started first: "
                            "-p wait_for_subscribers:=1 loses none)")
        start()
    runtime.spin()
    if state["first"] is not None:
        stats.wall_s = time.monotonic() - state["first"]
        if stats.wall_s > 0:
            stats.achieved_rtf = stats.steps * period_s / stats.wall_s
    flow._stalled(False)
    stats.flow_wait_s = flow.waited_s
    stats.consumers = tuple(sorted(flow.seen))
    return stats


# ---------------------------------------------------------------------------------------------
# identifier


class _Progress:
    """The consumer side of the flow control: publishes ``payload/progress``."""

    def __init__(self, runtime: Any):
        self.runtime = runtime
        self.name = _consumer_name(runtime)
        self.publisher = runtime.create_publisher(TOPIC_PROGRESS,
                                                  CONTROL_TOPIC_TYPES[TOPIC_PROGRESS])
        self.last = {TOPIC_JOINT_STATES: None, TOPIC_LINK_STATES: None}
        self.counts = {TOPIC_JOINT_STATES: 0, TOPIC_LINK_STATES: 0}
        self.reported_count = 0
        self.reported: int | None = None
        self.reported_at = -math.inf
        self.ready = False

    def consumed(self, topic: str, stamp: int) -> None:
        self.last[topic] = int(stamp)
        self.counts[topic] += 1
        if self.ready and self.counts[topic] - self.reported_count >= PROGRESS_EVERY:
            self.report()

    def value(self) -> int:
        stamps = [s for s in self.last.values() if s is not None]  # topics that carry data
        return min(stamps) + 1 if stamps else 0

    def report(self, stamp: int | None = None) -> None:
        value = self.value() if stamp is None else stamp
        self.reported = value
        self.reported_at = time.monotonic()
        self.reported_count = max(self.counts.values())
        try:
            self.publisher.publish(HeaderSample(min(max(0, value), LEFT_STAMP), self.name))
        except Exception as exc:  # noqa: BLE001 - flow control must never stop the node
            self.runtime.log("debug", f"progress not published: {exc}")

    def tick(self) -> None:
        if not self.ready:
            counts = [_count_publishers(self.runtime, t)
                      for t in (TOPIC_JOINT_STATES, TOPIC_LINK_STATES)]
            if any(c is None or c > 0 for c in counts):  # a publisher matched our readers
                self.ready = True
                self.report()
            return
        if self.value() != self.reported \
                or time.monotonic() - self.reported_at >= PROGRESS_REFRESH_S:
            self.report()


def host_identifier(runtime: Runtime, node: Any) -> None:
    """Feed ``joint_states``/``link_states`` to the node; publish what it returns.

    A timer every :data:`POLL_PERIOD_S` seconds publishes ``node.poll()`` (results of
    background identification, if the node has ``poll``) and reports the consumption progress
    on ``payload/progress`` (module doc); at the end ``node.flush()`` is published."""
    outputs = _Outputs(runtime, list(node.OUTPUT_TOPICS), log_windows=True)
    progress = _Progress(runtime)
    poll = getattr(node, "poll", None)

    def on(topic: str) -> Callable[[StateSample], None]:
        def callback(sample: StateSample) -> None:
            outputs.publish(node.on_state(topic, sample))
            progress.consumed(topic, sample.stamp_ns)
        return callback

    def tick() -> None:
        if poll is not None:
            outputs.publish(poll())
        progress.tick()

    for topic in (TOPIC_JOINT_STATES, TOPIC_LINK_STATES):
        runtime.create_subscription(topic, TOPIC_TYPES[topic], on(topic))
    runtime.create_timer(POLL_PERIOD_S, tick)
    try:
        runtime.spin()
    finally:
        try:
            outputs.publish(node.flush())
        finally:
            progress.report(LEFT_STAMP)
