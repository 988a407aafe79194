"""The identifier node: paired measurements -> windows -> ``identify`` -> results (no transport).

A runtime calls :meth:`IdentifierNode.on_state` for every ``joint_states`` / ``link_states``
sample and publishes the :class:`~payload_id.nodes.samples.Publication` list it returns;
:meth:`IdentifierNode.flush` at shutdown returns the final diagnostics.

Data path (:mod:`payload_id.nodes.alignment`): each message is checked against the configured
sensors (names, entry count, needed arrays; a mismatch rejects it, counted, with the reason in
the diagnostics), the two topics are paired by exact header stamp, and paired samples extend one
contiguous run of uniformly spaced clean samples. Gaps, duplicate or backwards stamps and NaN/inf
restart the run; nothing of them enters a window. Only message time is used, never wall time.

Triggers (``trigger``):

``burst_end`` (default)  the torque was above ``burst_threshold`` [N m] and has stayed at or
                         below it for ``burst_hold`` seconds: identify on the ``window`` seconds
                         ending at the burst's last active sample. A burst is only tracked if
                         the current run saw the torque at rest before it (so a run that starts
                         in the middle of a burst waits for the next one). Suits the paper's
                         repeated bursts; a continuous excitation never triggers it.
``hop``                  every ``hop`` seconds of message time (the first window ends ``window``
                         seconds after the first sample), identify on the last ``window``
                         seconds. Suits continuous excitations (chirp, multisine, PRBS).

A trigger whose window is not entirely inside the current clean run is a *dropped window*
(counted, WARN diagnostic). Every identified window publishes ``/diagnostics``;
``payload/estimate`` and ``payload/covariance`` are published only when the Estimate's status is
not ERROR (an ERROR estimate has no meaningful values), and for WARN only with ``publish_warn``
(default true); ``payload/eigenvalues`` whenever modes
were identified. Results are stamped with the window's last sample (window end). A rejected
message publishes an ERROR diagnostic with the reason (the first one, then at most one per
``hop`` seconds of message time); :meth:`IdentifierNode.flush` publishes the final counters,
with the numerical stack the estimates were computed on (``stack.python``, ``stack.numpy``,
``stack.scipy``, ``stack.blas``, ``stack.payload_id``).

``background`` (default true): ``identify`` runs in one worker thread so that a slow window does
not stall the reception (the measurement readers keep only 1000 samples); its results go out
with the next sample after they are ready or on the next :meth:`~IdentifierNode.poll` (the
hosts call it every 20 ms: :func:`payload_id.ros.runtime.host_identifier`), at the latest at
:meth:`~IdentifierNode.flush`. At most
``MAX_QUEUED_WINDOWS`` windows are outstanding; a further one waits (never dropped), so the
estimates are the same as with ``background: false``, whatever the speed of the input.
"""
from __future__ import annotations

import math
import time
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np

from payload_id.config import (
    IDENTIFICATION_PARAMETERS,
    PLANT_PARAMETERS,
    SENSOR_PARAMETERS,
    TIME_PARAMETERS,
    identifier_config_from_params,
)
from payload_id.identification.estimate import ERROR, OK, WARN, Estimate
from payload_id.identification.pipeline import (STAMP_STEP_TOLERANCE, IdentifierConfig, Window,
                                                identify, slowest_period)
from payload_id.nodes.alignment import (
    AlignmentCounters,
    ChannelMap,
    RunBuffer,
    StampPairer,
    finite,
)
from payload_id.nodes.params import ParameterError, ParameterSpec, resolve
from payload_id.nodes.samples import (
    TOPIC_COVARIANCE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EIGENVALUES,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    DiagnosticSample,
    InertiaSample,
    LabelledMatrix,
    Publication,
    StateSample,
)
from payload_id.threads import STACK_KEY_PREFIX, numerical_stack

TRIGGERS = ("burst_end", "hop")
LEVELS = {OK: 0, WARN: 1, ERROR: 2}
COVARIANCE_LABELS = ("mass", "inertia")
EIGENVALUE_COLUMNS = ("re", "im", "freq_hz", "damping", "mpc")
HARDWARE_ID = "payload_id"
#: background: windows waiting for or in the worker thread; a further window first waits for
#: the oldest one (back-pressure: windows are never dropped for lack of time, so a replay
#: gives the same estimates however fast it runs).
MAX_QUEUED_WINDOWS = 2
#: flush(): longest wait [s] for the windows still in the worker thread.
FLUSH_TIMEOUT_S = 30.0

IDENTIFIER_OWN_PARAMETERS = [
    ParameterSpec("window", 1.8, "identification window length [s]", 1e-3, 1e5),
    ParameterSpec("hop", 1.8, "trigger hop: time [s] between windows", 1e-3, 1e5),
    ParameterSpec("trigger", "burst_end",
                  "when to identify: burst_end (the torque returned to zero after a burst) or "
                  "hop (every hop seconds)", choices=TRIGGERS),
    ParameterSpec("burst_threshold", 1e-3,
                  "burst_end: |torque| [N m] at or below which the torque counts as zero",
                  0.0, 1e9),
    ParameterSpec("burst_hold", 0.05,
                  "burst_end: time [s] the torque must stay zero before the burst has ended",
                  0.0, 1e5),
    ParameterSpec("buffer", 10.0,
                  "samples kept [s] (bounded memory); at least window + burst_hold", 1e-3, 1e5),
    ParameterSpec("max_gap", 1.0,
                  "longest time [s] (message time) a sample waits for its partner on the other "
                  "topic before it is dropped as unpaired", 1e-6, 1e5),
    ParameterSpec("frame_id", "", "header.frame_id of the estimates"),
    ParameterSpec("nominal_payload_mass", 100.0,
                  "payload mass [kg] the window length is checked against (one period of the "
                  "slowest flexible mode must fit in the window); not used to identify",
                  0.0, 1e7),
    ParameterSpec("nominal_payload_inertia", 200.0,
                  "payload inertia [kg m^2] of that check; not used to identify", 0.0, 1e8),
    ParameterSpec("publish_warn", True,
                  "publish WARN estimates on payload/estimate too (their reasons are in "
                  "/diagnostics); false: only OK estimates are published"),
    ParameterSpec("background", True,
                  "run identify() in a worker thread so samples keep being received meanwhile; "
                  "its results are published as soon as they are ready (next sample or the "
                  "host's 20 ms poll timer). false: identify inside the sample callback"),
]


@dataclass
class IdentifierCounters(AlignmentCounters):
    """:class:`AlignmentCounters` plus what happened to the windows.

    windows: identifications run. estimates: estimates published (status OK, or WARN with
        ``publish_warn``).
    errors: windows whose status was ERROR. warnings: windows whose status was WARN.
    dropped_windows: triggers whose window was not entirely inside one clean run (and, at
        flush, windows whose identification did not finish within the timeout).
    no_excitation: burst_end: stretches of ``buffer`` seconds with the torque at rest (each
        publishes one WARN diagnostic ``no excitation``).
    """

    windows: int = 0
    estimates: int = 0
    errors: int = 0
    warnings: int = 0
    dropped_windows: int = 0
    no_excitation: int = 0


def _fmt(x: Any) -> str:
    if isinstance(x, (bool, np.bool_)):
        return "true" if x else "false"
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    if isinstance(x, (float, np.floating)):
        return f"{float(x):.9g}"
    return str(x)


#: gaps in a row with one and the same stamp step that mean the publisher runs at another rate
RATE_MISMATCH_STEPS = 50


class IdentifierNode:
    """Node logic of the identifier. ``params``: flat dotted names -> raw values; raises
    :class:`~payload_id.nodes.params.ParameterError` naming the parameter."""

    NAME = "identifier"
    PARAMETERS: list[ParameterSpec] = (PLANT_PARAMETERS + SENSOR_PARAMETERS
                                       + IDENTIFICATION_PARAMETERS + TIME_PARAMETERS
                                       + IDENTIFIER_OWN_PARAMETERS)
    OUTPUT_TOPICS = (TOPIC_ESTIMATE, TOPIC_COVARIANCE, TOPIC_EIGENVALUES, TOPIC_DIAGNOSTICS)
    #: the runtime passes the node's fully qualified name (``full_name``): its status is
    #: named after it
    NAMED = True

    def __init__(self, params: Mapping[str, Any] | None = None, full_name: str | None = None):
        p = resolve(self.PARAMETERS, dict(params or {}))
        self.params = p
        #: the node's fully qualified ROS name (``/arm1/identifier``); its /diagnostics status
        #: is named after it (:func:`diagnostic_status_name`), so that identifiers in several
        #: namespaces are separate entries on the one global topic
        self.full_name = full_name or "/" + self.NAME
        self.config: IdentifierConfig = identifier_config_from_params(p)
        rate = p["sample_rate"]
        self.rate = rate
        self.dt_ns = int(round(1e9 / rate))
        self._tol_ns = max(1, int(STAMP_STEP_TOLERANCE * 1e9 / rate))
        self.window_samples = int(round(p["window"] * rate))
        if self.window_samples < 2:
            raise ParameterError("window", f"{p['window']} s is fewer than 2 samples at "
                                           f"{rate} Hz")
        era_need = self.config.era_alpha + self.config.era_beta + 2
        if self.window_samples < era_need:
            raise ParameterError("identification.era_alpha", (
                f"era_alpha + era_beta + 2 = {era_need} samples do not fit in the window "
                f"({self.window_samples} samples): every window would fail; lower "
                "identification.era_alpha/era_beta or lengthen window"))
        slowest = slowest_period(self.config)  # at the nominal payload (config.prior_payload)
        if p["window"] < slowest:
            raise ParameterError("window", f"{p['window']} s is shorter than one period of the "
                                           f"slowest flexible mode ({slowest:.4g} s with the "
                                           f"nominal payload {p['nominal_payload_mass']:g} kg, "
                                           f"{p['nominal_payload_inertia']:g} kg m^2): the "
                                           "window cannot resolve that mode")
        self.hop_ns = max(1, int(round(p["hop"] * 1e9)))
        self.trigger: str = p["trigger"]
        self.threshold: float = p["burst_threshold"]
        self.hold_ns = int(round(p["burst_hold"] * 1e9))
        hold_samples = int(math.ceil(p["burst_hold"] * rate))
        capacity = int(round(p["buffer"] * rate))
        if capacity < self.window_samples + hold_samples + 1:
            raise ParameterError("buffer", f"{p['buffer']} s keeps {capacity} samples; it must "
                                           f"hold window + burst_hold = "
                                           f"{self.window_samples + hold_samples + 1} samples")
        self.frame_id: str = p["frame_id"]
        self.publish_warn: bool = p["publish_warn"]
        self.channels = ChannelMap(self.config.sensors, self.config.plant.working_point)
        self.counters = IdentifierCounters()
        self.buffer = RunBuffer(capacity, len(self.config.sensors))
        horizon_ns = int(round(p["max_gap"] * 1e9))
        max_pending = 2 * int(math.ceil(p["max_gap"] * rate)) + 64
        self._horizon_ns = horizon_ns
        self.pairer = StampPairer(self.counters, horizon_ns, max_pending, self._consume,
                                  self._split, self._clock_reset)
        self.last_estimate: Estimate | None = None
        self.last_level: int | None = None
        self.last_rejection = ""
        self._last_stamp: int | None = None  # last consumed (paired) stamp
        self._out: list[Publication] = []
        # burst_end state
        self._armed = False
        self._in_burst = False
        self._last_active = -1
        self._last_active_stamp = 0
        self._quiet_from: int | None = None  # burst_end: stamp since which no burst was seen
        self._quiet_ns = max(int(round(p["buffer"] * 1e9)), 1)
        # hop state
        self._due: int | None = None
        self._reject_diag_stamp: int | None = None
        # stream health: a constant wrong stamp step (sample_rate mismatch), unpaired streams
        self._newest: list[int | None] = [None, None]  # newest stamp per topic
        self._odd_step: tuple[int, int] = (0, 0)  # (step [ns], consecutive gaps of that step)
        self.rate_mismatch_ns: int | None = None  # the publisher's step, once seen
        self._unpaired_reported = 0
        self._health_diag_stamp: int | None = None
        # background identification: FIFO of (future, window end, window start)
        self.background: bool = p["background"]
        self._executor: ThreadPoolExecutor | None = None
        self._jobs: deque[tuple[Future, int, int]] = deque()

    # -- runtime contract ----------------------------------------------------------------------

    def on_state(self, topic: str, sample: StateSample) -> list[Publication]:
        """One ``joint_states`` or ``link_states`` sample; returns what to publish."""
        c = self.counters
        if topic == TOPIC_JOINT_STATES:
            c.received_joint += 1
            slot, reason = 0, self.channels.check_joint(sample)
        elif topic == TOPIC_LINK_STATES:
            c.received_link += 1
            slot, reason = 1, self.channels.check_link(sample)
        else:
            raise ValueError(f"identifier does not subscribe to {topic!r}")
        if self._jobs and self._jobs[0][0].done():
            self._collect()
        if reason is not None:
            c.rejected += 1
            self.last_rejection = reason
            self._rejection_diagnostic(int(sample.stamp_ns), reason)
        else:
            s = int(sample.stamp_ns)
            if self._newest[slot] is None or s > self._newest[slot]:
                self._newest[slot] = s
            self.pairer.add(slot, sample)
            if c.unpaired - self._unpaired_reported >= self.window_samples:
                self._unpaired_diagnostic(s)
        if not self._out:
            return []
        out, self._out = self._out, []
        return out

    def poll(self) -> list[Publication]:
        """Results of background windows that are ready (for a runtime with a timer)."""
        self._collect()
        out, self._out = self._out, []
        return out

    def flush(self, timeout_s: float = FLUSH_TIMEOUT_S) -> list[Publication]:
        """Results of the windows still being identified (waits up to ``timeout_s``), then the
        final diagnostics: counters and the state of the last window."""
        c = self.counters
        self.pairer.finish()  # no partner will arrive for the pending stamps now
        self._collect(wait_s=timeout_s)
        while self._jobs:  # did not finish in time
            self._jobs.popleft()[0].cancel()
            c.dropped_windows += 1
        if self._executor is not None:
            self._executor.shutdown(wait=False)
            self._executor = None
        if self.last_level is None:
            level = 1
            msg = "final: no identification window completed"
        else:
            level = self.last_level
            last = self.last_estimate
            msg = (f"final: {c.windows} window(s), {c.estimates} estimate(s), "
                   f"{c.dropped_windows} dropped; last "
                   + (self._summary(last) if last is not None else "window failed"))
        health = self._health_summary()
        if health:
            level = max(level, 1)
            msg += f"; input lost: {health}"
        stamp = self._last_stamp if self._last_stamp is not None else 0
        values = [("final", "true")] + self._counter_values()
        if self.last_estimate is not None:
            values += self._estimate_values(self.last_estimate)
        # the versions behind the estimates' last bits: a replay tells rounding from a change
        values += [(f"{STACK_KEY_PREFIX}{k}", v) for k, v in numerical_stack().items()]
        self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(stamp, level, msg, values)))
        out, self._out = self._out, []
        return out

    # -- alignment callbacks -------------------------------------------------------------------

    def _split(self) -> None:
        self.counters.splits += 1
        self.buffer.split()
        self._armed = False
        if self._in_burst:
            self._in_burst = False
            self._drop_window(self._last_stamp or 0, "the run was split during a burst")

    def _clock_reset(self) -> None:
        """The publisher's clock jumped back (restarted simulator, looped bag): new timeline."""
        stamp = self._last_stamp or 0
        self._split()
        self._last_stamp = None
        self._due = None
        self._quiet_from = None
        self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
            stamp, 1, f"clock jumped back by more than max_gap = {self._horizon_ns * 1e-9:g} s "
            "(publisher restarted or bag looped): identification starts over on the new "
            "timeline", [("status", "CLOCK_RESET")] + self._counter_values())))

    def _consume(self, stamp: int, joint: StateSample, link: StateSample, ok: bool) -> None:
        c = self.counters
        last = self._last_stamp
        self._last_stamp = stamp
        if last is not None:
            step = stamp - last
            if abs(step - self.dt_ns) > self._tol_ns:
                c.gaps += 1
                c.missing_samples += max(0, int(round(step / self.dt_ns)) - 1)
                self._check_step(stamp, step)
                self._split()
                if step > self._horizon_ns:  # a long silence: a new hop schedule, not a
                    self._due = None          # dropped window per missed hop
            elif self._odd_step[1]:
                self._odd_step = (0, 0)  # a regular step: lost messages, not another rate
        if not ok:  # stamp received twice on one topic
            self._split()
            return
        tau, values = self.channels.row(joint, link)
        if not finite(tau, values):
            c.nonfinite += 1
            self._split()
            return
        index = self.buffer.append(stamp, tau, values)
        c.paired += 1
        if self.trigger == "hop":
            self._hop(stamp, index)
        else:
            self._burst(stamp, index, tau)

    # -- triggers ------------------------------------------------------------------------------

    def _hop(self, stamp: int, index: int) -> None:
        if self._due is None:
            self._due = stamp + (self.window_samples - 1) * self.dt_ns
        if stamp + self._tol_ns < self._due:
            return
        missed = (stamp + self._tol_ns - self._due) // self.hop_ns  # triggers with no sample
        if missed:
            self._drop_window(stamp, f"{missed} trigger(s) fell in a gap")  # one WARN for all
            self.counters.dropped_windows += missed - 1
        self._due += (missed + 1) * self.hop_ns
        self._window(index)

    def _burst(self, stamp: int, index: int, tau: float) -> None:
        active = abs(tau) > self.threshold
        if active or self._quiet_from is None:
            self._quiet_from = stamp
        elif stamp - self._quiet_from >= self._quiet_ns:
            self._quiet_from = stamp  # at most one such WARN per `buffer` seconds
            self.counters.no_excitation += 1
            self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
                stamp, 1, f"no excitation: |torque| has stayed at or below burst_threshold = "
                f"{self.threshold:g} N m for {self._quiet_ns * 1e-9:g} s; nothing to identify",
                [("status", "NO_EXCITATION")] + self._counter_values())))
        if not self._armed:
            self._armed = not active
            return
        if active:
            self._in_burst = True
            self._last_active = index
            self._last_active_stamp = stamp
        elif self._in_burst and stamp - self._last_active_stamp >= self.hold_ns:
            self._in_burst = False
            self._window(self._last_active)

    def _drop_window(self, stamp: int, why: str) -> None:
        c = self.counters
        c.dropped_windows += 1
        msg = f"window dropped: {why}"
        self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
            stamp, 1, msg, [("status", "DROPPED")] + self._counter_values())))

    def _window(self, last: int) -> None:
        first = last - self.window_samples + 1
        if not self.buffer.holds(first, last):
            kept_from = max(self.buffer.run_start, self.buffer.count - self.buffer.capacity)
            have = max(0, last - kept_from + 1)
            if first < 0 and self.buffer.run_start == 0:
                # nothing broke the run: the stream (a bag, a node started mid-burst) began
                # less than one window before this burst ended
                why = (f"the window of {self.window_samples} samples reaches back before the "
                       f"first sample received, {have} samples earlier: the stream began less "
                       "than one window before this burst ended")
            else:
                why = (f"the clean run holds {have} of the {self.window_samples} samples of the "
                       "window (gap, duplicate, out-of-order or NaN inside it)")
            self._drop_window(self._last_stamp or 0, why)
            return
        stamps, tau, y = self.buffer.window(first, last)
        # seconds from the window's first stamp, in integers first: epoch stamps (1.7e9 s) in
        # float seconds keep only 2.4e-7 s, which is 0.24 % of a step at 10 kHz
        win = Window((stamps - stamps[0]) * 1e-9, tau, y, self.config.sensors.names)
        end, start = int(stamps[-1]), int(stamps[0])
        if not self.background:
            est, latency_ms = run_identify(win, self.config)
            self._publish_estimate(est, end, start, latency_ms)
            return
        self._collect()
        while len(self._jobs) >= MAX_QUEUED_WINDOWS:  # back-pressure, never drop a window
            fut, j_end, j_start = self._jobs.popleft()
            est, latency_ms = _result(fut)
            self._publish_estimate(est, j_end, j_start, latency_ms)
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix="identify")
        self._jobs.append((self._executor.submit(run_identify, win, self.config), end, start))

    def _collect(self, wait_s: float | None = None) -> None:
        """Publish finished background windows in order; ``wait_s``: wait that long in all."""
        deadline = None if wait_s is None else time.monotonic() + wait_s
        while self._jobs:
            fut, end, start = self._jobs[0]
            if deadline is None:
                if not fut.done():
                    return
                timeout = None
            else:
                timeout = max(0.0, deadline - time.monotonic())
            try:
                est, latency_ms = _result(fut, timeout)
            except FutureTimeout:
                return
            self._jobs.popleft()
            self._publish_estimate(est, end, start, latency_ms)

    # -- publications --------------------------------------------------------------------------

    def _publish_estimate(self, est: Estimate, end: int, start: int, latency_ms: float) -> None:
        # the window was identified in seconds from its first stamp: state its span in stamp
        # time (what replay's JSON and a library user read)
        est.t_start, est.t_end = start * 1e-9, end * 1e-9
        c = self.counters
        c.windows += 1
        level = LEVELS[est.status]
        c.errors += level == 2
        c.warnings += level == 1
        self.last_estimate, self.last_level = est, level
        out = self._out
        if est.status == OK or (est.status == WARN and self.publish_warn):
            c.estimates += 1
            out.append(Publication(TOPIC_ESTIMATE, InertiaSample(
                end, float(est.mass), float(est.inertia), self.frame_id)))
            cov = np.asarray(est.covariance, dtype=float)
            out.append(Publication(TOPIC_COVARIANCE, LabelledMatrix(
                COVARIANCE_LABELS, COVARIANCE_LABELS, tuple(cov.ravel().tolist()))))
        if est.modes:
            rows = tuple(f"mode_{i}" for i in range(1, len(est.modes) + 1))
            data = []
            for m in est.modes:
                data += [float(m.eigenvalue.real), float(m.eigenvalue.imag),
                         float(m.frequency_hz), float(m.damping), float(m.mpc)]
            out.append(Publication(TOPIC_EIGENVALUES,
                                   LabelledMatrix(rows, EIGENVALUE_COLUMNS, tuple(data))))
        values = (self._estimate_values(est)
                  + [("window_start", _fmt(start * 1e-9)), ("window_end", _fmt(end * 1e-9)),
                     ("latency_ms", f"{latency_ms:.3f}")] + self._counter_values())
        out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(end, level, self._summary(est),
                                                             values)))

    def _health_due(self, stamp: int) -> bool:
        """Stream-health WARNs: the first, then at most once per ``buffer`` of message time."""
        last = self._health_diag_stamp
        if last is not None and abs(stamp - last) < self._quiet_ns:
            return False
        self._health_diag_stamp = stamp
        return True

    def _check_step(self, stamp: int, step: int) -> None:
        """RATE_MISMATCH_STEPS gaps in a row of one and the same step: the publisher's rate is
        not ``sample_rate`` (every sample starts a new run, no window can form)."""
        prev, n = self._odd_step
        n = n + 1 if abs(step - prev) <= self._tol_ns else 1
        self._odd_step = (step, n)
        if n < RATE_MISMATCH_STEPS:
            return
        self.rate_mismatch_ns = step
        if self._health_due(stamp):
            self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
                stamp, 1, f"the stamps step by {step * 1e-6:.6g} ms, but sample_rate "
                f"{self.rate:g} Hz expects {self.dt_ns * 1e-6:.6g} ms: every sample starts a new "
                f"run and no window can form (set sample_rate to the publisher's "
                f"{1e9 / step:.6g} Hz?)", [("status", "RATE_MISMATCH")] + self._counter_values())))

    def _unpaired_diagnostic(self, stamp: int) -> None:
        """WARN when a window's worth of messages more found no partner on the other topic."""
        c = self.counters
        if not self._health_due(stamp):
            return
        self._unpaired_reported = c.unpaired
        j, k = self._newest
        apart = (f"; newest joint_states stamp {j * 1e-9:.6g} s, link_states {k * 1e-9:.6g} s "
                 f"({abs(j - k) * 1e-9:.3g} s apart)") if j is not None and k is not None else ""
        self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
            stamp, 1, f"{c.unpaired} message(s) dropped unpaired: their partner on the other "
            f"topic never arrived{apart} (messages lost, the topics' stamps from two clocks, a "
            "restarted publisher, or a topic stopped?)",
            [("status", "UNPAIRED")] + self._counter_values())))

    def _health_summary(self) -> str:
        """What the final diagnostic adds when data were lost to stream problems."""
        c = self.counters
        received = c.received_joint + c.received_link
        parts = []
        if received and c.unpaired > 0.01 * received:
            parts.append(f"{c.unpaired} of {received} messages unpaired (their partner on the "
                         "other topic never arrived)")
        if self.rate_mismatch_ns is not None:
            parts.append(f"stamp step {self.rate_mismatch_ns * 1e-6:.6g} ms, sample_rate expects "
                         f"{self.dt_ns * 1e-6:.6g} ms")
        return "; ".join(parts)

    def _rejection_diagnostic(self, stamp: int, reason: str) -> None:
        """ERROR diagnostic for a rejected message: the first, then at most once per hop."""
        last = self._reject_diag_stamp
        if last is not None and abs(stamp - last) < self.hop_ns:
            return
        self._reject_diag_stamp = stamp
        msg = f"rejected input ({self.counters.rejected} message(s) so far): {reason}"
        self._out.append(Publication(TOPIC_DIAGNOSTICS, self._diag(
            stamp, 2, msg, [("status", "REJECTED"), ("last_rejection", reason)]
            + self._counter_values())))

    @staticmethod
    def _summary(est: Estimate) -> str:
        head = est.status
        if math.isfinite(est.mass) and math.isfinite(est.inertia):
            head += (f": mass {est.mass:.6g} kg (SD {est.sd_mass:.3g}), inertia "
                     f"{est.inertia:.6g} kg m^2 (SD {est.sd_inertia:.3g})")
        if est.reasons:
            head += ("; " if ":" in head else ": ") + "; ".join(est.reasons)
        return head

    @staticmethod
    def _estimate_values(est: Estimate) -> list[tuple[str, str]]:
        q = est.quality
        vals = [("status", est.status), ("method", est.method), ("order", _fmt(est.order)),
                ("sv_gap", _fmt(q.get("sv_gap", math.nan))),
                ("fit", _fmt(q.get("okid_fit", math.nan))),
                ("relative_sd", _fmt(q.get("relative_sd", math.nan))),
                ("mass", _fmt(est.mass)), ("inertia", _fmt(est.inertia)),
                ("sd_mass", _fmt(est.sd_mass)), ("sd_inertia", _fmt(est.sd_inertia)),
                ("n_samples", _fmt(est.n_samples))]
        for key in ("condition", "frequency_mismatch", "input_persistency", "tau_rms",
                    "outlier_samples", "outlier_energy_share"):
            if key in q:
                vals.append((key, _fmt(q[key])))
        return vals

    def _counter_values(self) -> list[tuple[str, str]]:
        c = self.counters
        vals = [(f.name, str(getattr(c, f.name))) for f in fields(c)]
        vals.append(("pending", str(self.pairer.pending)))
        if self.last_rejection:
            vals.append(("last_rejection", self.last_rejection))
        return vals

    @property
    def status_name(self) -> str:
        """The name of this node's /diagnostics status (:func:`diagnostic_status_name`)."""
        return diagnostic_status_name(self.full_name)

    def _diag(self, stamp: int, level: int, message: str,
              values: list[tuple[str, str]]) -> DiagnosticSample:
        seen: dict[str, str] = {}
        for k, v in values:  # first occurrence wins, keys unique
            seen.setdefault(k, v)
        return DiagnosticSample(max(0, int(stamp)), int(level), self.status_name,
                                message, HARDWARE_ID, tuple(seen.items()))


#: the status names of bags recorded before the identifier named its status after its fully
#: qualified name: the bare node name (what diagnostic_updater uses by default)
LEGACY_STATUS_NAME = "identifier: payload estimate"


def diagnostic_status_name(full_name: str) -> str:
    """``"/arm1/identifier: payload estimate"`` for ``/arm1/identifier``: diagnostic_updater's
    naming with its ``use_fqn`` option (``<fully qualified node name>: <task>``), the form that
    keeps identifiers in several namespaces apart on the global ``/diagnostics``."""
    return f"{full_name}: payload estimate"


def _result(fut: Future, timeout: float | None = None) -> tuple[Estimate, float]:
    """The (Estimate, latency) of a finished job; a crashed job becomes an ERROR Estimate."""
    try:
        return fut.result(timeout=timeout)
    except FutureTimeout:
        raise
    except BaseException as exc:  # noqa: BLE001 - run_identify catches Exception already
        est = Estimate()
        est.flag(ERROR, f"identification failed: {type(exc).__name__}: {exc}")
        return est, math.nan


def run_identify(window: Window, config: IdentifierConfig) -> tuple[Estimate, float]:
    """(``identify(window, config)``, its wall time [ms]); an exception becomes an ERROR
    Estimate with the reason, so a node keeps running."""
    t0 = time.perf_counter()
    try:
        est = identify(window, config)
    except Exception as exc:  # noqa: BLE001 - reported in the diagnostics
        est = Estimate(method=config.method)
        est.flag(ERROR, f"identification failed: {type(exc).__name__}: {exc}")
    return est, (time.perf_counter() - t0) * 1e3


__all__ = ["IDENTIFIER_OWN_PARAMETERS", "IdentifierCounters", "IdentifierNode", "TRIGGERS",
           "run_identify"]
