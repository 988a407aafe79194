"""``payload-id demo``: the paper scenario as two ROS 2 nodes over the built-in DDS runtime.

What runs (all on this machine, DDS confined to 127.0.0.1 by the shipped
``cyclonedds-loopback.xml``, on a random ROS_DOMAIN_ID in [100, 232] unless ``--domain-id``):

- ``simulator`` (a child process, ``python -m payload_id.ros.executables simulator --dds
  --loopback``): the paper's flexible manipulator (Table 1, linearized Eq. 12 unless
  ``--nonlinear``) at 1 kHz, the paper's burst tau = 50 sin(3.5 t) for 1.8 s every 5 s, 5 %
  Gaussian measurement noise, the payload changing from 100 kg / 200 kg m^2 to 150 / 300 at
  10 s (a capture event), 20 s of simulated time at ``--real-time-factor`` (default 4);
- ``identifier`` (a second child): pairs the samples by stamp and identifies (m_e, J_e) on every
  burst with the accurate method (``ml`` when available: maximum-likelihood output-error
  refinement of a noise-robust modal estimate, whose SD is at the Cramér–Rao bound);
- this process: a DDS participant that subscribes to ``payload/truth``, ``/diagnostics`` (one
  status per window: estimate, SD, status, reasons), ``payload/estimate`` and
  ``payload/progress``, and prints every estimate beside the truth with its uncertainty and
  status, then the identifier's final counters (samples received / lost).

It ends by itself: after the simulator has finished and the identifier has consumed the last
sample, the identifier is stopped with SIGINT (it publishes its final diagnostics and exits 0).
Ctrl-C (or SIGTERM) stops everything the same way, prints what was received and exits 0. The
children run in their own sessions (a terminal's Ctrl-C reaches only this process, which
forwards one SIGINT) and watch this process (``PAYLOAD_ID_PARENT_PID``): if it is killed,
they stop too. Exit status: 0 when both nodes ran and exited cleanly and at least one window
was identified, 1 otherwise (with the nodes' logs), 2 on bad options.

A ROS 2 machine can watch on the same host: ``RMW_IMPLEMENTATION=rmw_cyclonedds_cpp
ROS_DOMAIN_ID=<printed id> CYCLONEDDS_URI=<the loopback config> ros2 topic echo
/payload/estimate`` (the config parses in CycloneDDS 0.10, which Humble's rmw_cyclonedds links).
"""
from __future__ import annotations

import argparse
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from payload_id.arguments import finite_float, nonnegative_float, nonnegative_int, positive_float
from payload_id.extras import install_hint
from payload_id.ros.processes import node_env, param_args, simulator_stop, start_node, stop_process

__all__ = ["DemoResult", "default_method", "register", "run_demo"]

#: Stop a child this long after SIGINT before it is killed [s].
STOP_TIMEOUT_S = 15.0
#: After the simulator finished: wait at most this long for the identifier to consume [s].
DRAIN_TIMEOUT_S = 10.0
#: After SIGINT: wait at most this long for the identifier's final diagnostics [s].
FINAL_TIMEOUT_S = 10.0
_PACKAGE_ROOT = Path(__file__).resolve().parent.parent
_PREFERRED_METHODS = ("ml", "modal", "paper")


def default_method() -> str:
    """The most accurate identification method this installation has."""
    from payload_id.identification.pipeline import METHODS

    return next((m for m in _PREFERRED_METHODS if m in METHODS), METHODS[0])


def register(subparsers: Any) -> None:
    """Add the ``demo`` subcommand."""
    from payload_id.config import DEFAULT_MSG_CONFIG

    p = subparsers.add_parser(
        "demo", help="the paper scenario over two DDS processes (simulator -> identifier), "
                     "estimates printed beside the truth",
        description="The paper scenario as two ROS 2 nodes (simulator, identifier) over the "
                    "built-in DDS runtime on the loopback interface; every estimate is printed "
                    "beside the truth with its uncertainty and status. About 10 s.")
    p.add_argument("--duration", type=positive_float, default=20.0, help="simulated time [s] (20)")
    p.add_argument("--change-at", type=finite_float, default=10.0,
                   help="time [s] at which the payload changes (10; < 0: never)")
    p.add_argument("--mass", type=nonnegative_float, default=None,
                   help="initial payload mass [kg] (params file: 100)")
    p.add_argument("--inertia", type=nonnegative_float, default=None,
                   help="initial payload inertia [kg m^2] (params file: 200)")
    p.add_argument("--new-mass", type=nonnegative_float, default=150.0,
                   help="mass after the change (150)")
    p.add_argument("--new-inertia", type=nonnegative_float, default=300.0,
                   help="inertia after the change (300)")
    p.add_argument("--noise", type=nonnegative_float, default=0.05,
                   help="measurement noise SD as a fraction of each channel's RMS (0.05)")
    p.add_argument("--seed", type=nonnegative_int, default=0, help="noise seed")
    p.add_argument("--method", default=None,
                   help="identification method (default: the most accurate available, "
                        f"{default_method()!r})")
    p.add_argument("--compare", metavar="METHOD", default=None,
                   help="also run a second identifier with METHOD (e.g. paper: the paper's own "
                        "OKID/ERA chain) on the same measurements, printed beside")
    p.add_argument("--real-time-factor", type=nonnegative_float, default=4.0,
                   help="simulation speed, 1 = wall clock, 0 = as fast as the identifier "
                        "consumes (4)")
    p.add_argument("--nonlinear", action="store_true",
                   help="simulate the nonlinear plant (Eq. 9): the linearized identifier then "
                        "flags the model mismatch")
    p.add_argument("--params-file", default=DEFAULT_MSG_CONFIG,
                   help="msg_configs file or path (paper_full_states.yaml; "
                        "paper_strain_gauges.yaml: encoder + gyro + 3 strain gauges)")
    p.add_argument("--domain-id", type=int, default=None,
                   help="ROS_DOMAIN_ID (default: random in [100, 232])")
    p.add_argument("--timeout", type=positive_float, default=110.0,
                   help="stop everything after this many wall seconds (110)")
    p.set_defaults(func=cmd_demo)


@dataclass
class WindowResult:
    """One identified window as the demo received it (from /diagnostics)."""

    end_s: float
    status: str
    level: int
    mass: float
    inertia: float
    sd_mass: float
    sd_inertia: float
    truth: tuple[float, float] | None
    message: str
    latency_ms: float = math.nan
    method: str = ""

    def errors(self) -> tuple[float, float]:
        """Relative errors (mass, inertia) against the truth (NaN without truth)."""
        if self.truth is None:
            return math.nan, math.nan
        return (self.mass / self.truth[0] - 1.0, self.inertia / self.truth[1] - 1.0)


@dataclass
class DemoResult:
    windows: list[WindowResult] = field(default_factory=list)
    compared: list[WindowResult] = field(default_factory=list)  # --compare METHOD
    final: dict[str, str] | None = None
    finals: dict[str, dict[str, str]] = field(default_factory=dict)  # per method
    estimates_received: int = 0
    sim_steps: int | None = None
    sim_rtf: float | None = None
    exit_codes: dict[str, int | None] = field(default_factory=dict)
    interrupted: bool = False
    timed_out: bool = False
    wall_s: float = 0.0
    method: str = ""
    compare: str | None = None


class _Truth:
    """Piecewise-constant truth timeline from payload/truth (every change, by stamp)."""

    def __init__(self) -> None:
        self.changes: list[tuple[int, float, float]] = []
        self.last_stamp = -1

    def add(self, sample: Any) -> tuple[int, float, float] | None:
        value = (float(sample.mass), float(sample.izz))
        self.last_stamp = max(self.last_stamp, int(sample.stamp_ns))
        if not self.changes or self.changes[-1][1:] != value:
            if self.changes and sample.stamp_ns < self.changes[-1][0]:
                return None  # out of order: ignore
            self.changes.append((int(sample.stamp_ns), *value))
            return self.changes[-1]
        return None

    def at(self, stamp_ns: int) -> tuple[float, float] | None:
        value = None
        for stamp, mass, inertia in self.changes:
            if stamp <= stamp_ns:
                value = (mass, inertia)
        if value is None and self.changes:
            value = self.changes[0][1:]
        return value


def _float(values: dict[str, str], key: str) -> float:
    try:
        return float(values.get(key, "nan"))
    except ValueError:
        return math.nan


def _pct(x: float) -> str:
    return f"{x * 100:+8.3f} %" if math.isfinite(x) else "      n/a"


def _pm(v: float, sd: float, width: int = 9) -> str:
    if not math.isfinite(v):
        return " " * (width - 3) + "n/a" + " " * 11
    return f"{v:{width}.3f} ± {sd:<8.3g}"


def _child_env(domain_id: int) -> dict[str, str]:
    # two nodes share this machine's cores: one BLAS thread each (node_env)
    return node_env(domain_id, extra={"PAYLOAD_ID_PARENT_PID": str(os.getpid()),
                                      "PYTHONUNBUFFERED": "1"})


def _node_args(params: dict[str, Any]) -> list[str]:
    return ["--log-level", "info", *param_args(params)]


def _stop(proc: subprocess.Popen, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
    """SIGINT, wait, then SIGKILL; the exit code (None if it had to be killed)."""
    return stop_process(proc, signal.SIGINT, timeout_s)


def _log_tail(path: Path, lines: int = 15) -> str:
    try:
        text = path.read_text(errors="replace").splitlines()
    except OSError:
        return ""
    return "\n".join("    " + ln for ln in text[-lines:])


def run_demo(args: argparse.Namespace, out: Any = None) -> DemoResult:
    """Run the two-process demo with the options of :func:`register`; print to ``out``."""
    from payload_id.config import find_msg_config, load_params_file
    from payload_id.nodes.samples import (
        CONTROL_TOPIC_TYPES,
        TOPIC_DIAGNOSTICS,
        TOPIC_ESTIMATE,
        TOPIC_PROGRESS,
        TOPIC_TRUTH,
        TOPIC_TYPES,
    )

    out = out or sys.stdout

    def say(text: str = "") -> None:
        print(text, file=out, flush=True)

    method = args.method or default_method()
    params_file = find_msg_config(args.params_file).resolve()
    sim_defaults = load_params_file(params_file, "simulator")
    domain = args.domain_id if args.domain_id is not None \
        else random.SystemRandom().randint(100, 232)
    rtf = float(args.real_time_factor)
    sim_params: dict[str, Any] = {
        "linear": not args.nonlinear, "duration": float(args.duration),
        "real_time_factor": rtf, "noise_level": float(args.noise), "seed": int(args.seed),
        "payload.change_time": float(args.change_at) if args.change_at >= 0 else -1.0,
        "payload.new_mass": float(args.new_mass), "payload.new_inertia": float(args.new_inertia),
        "wait_for_subscribers": 1,
    }
    if args.mass is not None:
        sim_params["payload.mass"] = float(args.mass)
    if args.inertia is not None:
        sim_params["payload.inertia"] = float(args.inertia)
    id_params: dict[str, Any] = {"identification.method": method}
    compare = args.compare if args.compare and args.compare != method else None
    identifiers = {"identifier": (method, id_params, [])}
    if compare:
        # same measurement topics and flow control, own namespace for its results
        ns = f"/{compare}"
        identifiers["identifier_" + compare] = (
            compare, {"identification.method": compare},
            ["-r", f"__node:=identifier_{compare}", "-r", f"__ns:={ns}",
             "-r", "joint_states:=/joint_states", "-r", "link_states:=/link_states",
             "-r", "payload/progress:=/payload/progress",
             "-r", f"/diagnostics:={ns}/diagnostics"])
        sim_params["wait_for_subscribers"] = 2
    m0 = sim_params.get("payload.mass", sim_defaults.get("payload.mass", 100.0))
    j0 = sim_params.get("payload.inertia", sim_defaults.get("payload.inertia", 200.0))

    result = DemoResult()
    stop = {"signal": None}

    def on_signal(signum: int, frame: Any) -> None:
        stop["signal"] = signum

    old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    logdir = Path(tempfile.mkdtemp(prefix="payload_id_demo_"))
    procs: dict[str, subprocess.Popen] = {}
    monitor = None
    t_start = time.monotonic()
    try:
        say("payload_id demo: flexible manipulator payload identification, two ROS 2 nodes over "
            "DDS (loopback only)")
        change = (f"changes to {args.new_mass:g} kg / {args.new_inertia:g} kg m^2 at "
                  f"{args.change_at:g} s" if args.change_at >= 0 else "does not change")
        say(f"  plant: paper Table 1, {'nonlinear (Eq. 9)' if args.nonlinear else 'linearized (Eq. 12)'}"
            f"; sensors: {params_file.name}; 1 kHz; burst tau = 50 sin(3.5 t) for 1.8 s every 5 s")
        say(f"  payload {m0:g} kg / {j0:g} kg m^2, {change}; noise {args.noise * 100:g} % of each "
            f"channel's RMS; {args.duration:g} s simulated at real-time factor {rtf:g}")
        also = f" (and {compare!r} for comparison)" if compare else ""
        say(f"  identifier: method {method!r}{also}; ROS_DOMAIN_ID={domain}")
        env = _child_env(domain)
        # children first (no DDS thread exists yet in this process when it forks)
        children = [(name, "identifier", params, extra)
                    for name, (_, params, extra) in identifiers.items()]
        children.append(("simulator", "simulator", sim_params, []))
        for name, role, params, extra in children:
            procs[name] = start_node(role, logdir / f"{name}.log", params_file,
                                     [*_node_args(params), *extra], env=env,
                                     cwd=_PACKAGE_ROOT, start_new_session=True)
        say("  started " + ", ".join(f"{name} (pid {proc.pid})" for name, proc in procs.items()))
        say()

        from payload_id.ros.dds.runtime import DdsRuntime
        from payload_id.ros.runtime import LEFT_STAMP

        monitor = DdsRuntime(f"demo_monitor_{os.getpid()}", domain_id=domain, loopback=True,
                             log_level="warn")
        truth = _Truth()
        progress: dict[str, int] = {}  # identifier node name -> consumed-before stamp
        estimates: list[Any] = []

        def on_truth(sample: Any) -> None:
            change = truth.add(sample)
            if change is not None and len(truth.changes) > 1:
                say(f"  -- t = {change[0] / 1e9:7.3f} s  payload changed to {change[1]:g} kg, "
                    f"{change[2]:g} kg m^2 (capture event)")

        header_printed = {"done": False}
        tag_width = max(len("method"), len(method), len(compare or ""))

        def on_diagnostics(method_name: str, statuses: Any) -> None:
            tag = f"{method_name:>{tag_width}s}  " if compare else ""
            for d in statuses:
                values = dict(d.values)
                if values.get("final") == "true":
                    result.finals[method_name] = values
                    if method_name == method:
                        result.final = values
                    continue
                if "window_end" not in values:
                    say(f"  {tag}[{['OK', 'WARN', 'ERROR', 'STALE'][d.level]}] {d.message}")
                    continue
                end = _float(values, "window_end")
                w = WindowResult(end, values.get("status", "?"), int(d.level),
                                 _float(values, "mass"), _float(values, "inertia"),
                                 _float(values, "sd_mass"), _float(values, "sd_inertia"),
                                 truth.at(int(round(end * 1e9))), d.message,
                                 _float(values, "latency_ms"), method_name)
                (result.windows if method_name == method
                 else result.compared).append(w)
                if not header_printed["done"]:
                    header_printed["done"] = True
                    say(f"  {'method'.rjust(tag_width) + '  ' if compare else ''}window end   mass [kg] ± SD       "
                        "truth    error     inertia [kg m^2] ± SD  truth    error     status")
                em, ej = w.errors()
                tm, tj = w.truth if w.truth else (math.nan, math.nan)
                say(f"  {tag}{w.end_s:8.3f} s {_pm(w.mass, w.sd_mass)} {tm:7.2f} {_pct(em)}   "
                    f"{_pm(w.inertia, w.sd_inertia)} {tj:7.2f} {_pct(ej)}   {w.status}")
                if w.level > 0:
                    say(f"  {' ' * len(tag)}           reason: {_short(w.message)}")

        q_deep = ("reliable", 100, "transient_local")
        monitor.create_subscription(TOPIC_TRUTH, TOPIC_TYPES[TOPIC_TRUTH], on_truth,
                                    qos=("reliable", 1000, "transient_local"))
        monitor.create_subscription(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                                    lambda ds: on_diagnostics(method, ds), qos=q_deep)
        if compare:
            monitor.create_subscription(f"/{compare}/diagnostics",
                                        TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                                        lambda ds: on_diagnostics(compare, ds), qos=q_deep)
        monitor.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE],
                                    estimates.append, qos=q_deep)
        def on_progress(header: Any) -> None:
            if header.stamp_ns < LEFT_STAMP:  # an identifier's consumption progress
                name = header.frame_id.rsplit("/", 1)[-1]
                progress[name] = max(progress.get(name, 0), header.stamp_ns)

        monitor.create_subscription(TOPIC_PROGRESS, CONTROL_TOPIC_TYPES[TOPIC_PROGRESS],
                                    on_progress, qos=("reliable", 100, "transient_local"))

        deadline = t_start + float(args.timeout)
        sim = procs["simulator"]
        idents = [procs[name] for name in identifiers]
        phase, phase_deadline = "run", None
        while True:
            monitor.spin_once(0.05)
            now = time.monotonic()
            if stop["signal"] is not None:
                result.interrupted = True
                say(f"\n  interrupted ({signal.Signals(stop['signal']).name}): stopping the nodes")
                break
            if now > deadline:
                result.timed_out = True
                say(f"\n  timeout after {args.timeout:g} s: stopping the nodes")
                break
            if phase != "final" and any(p.poll() is not None for p in idents):
                say("\n  an identifier exited early (status "
                    f"{[p.returncode for p in idents]})")
                break
            if phase == "run" and sim.poll() is not None:
                phase, phase_deadline = "drain", now + DRAIN_TIMEOUT_S
            if phase == "drain":
                # the identifier has consumed every sample, or nothing more is coming
                last = truth.last_stamp
                if (last >= 0 and all(progress.get(n, 0) > last for n in identifiers)) \
                        or now > phase_deadline or sim.returncode != 0:
                    phase, phase_deadline = "final", now + FINAL_TIMEOUT_S
                    for p in idents:
                        p.send_signal(signal.SIGINT)
            if phase == "final" and (len(result.finals) == len(idents)
                                     or now > phase_deadline):
                if all(p.poll() is not None for p in idents) or now > phase_deadline:
                    break
        # stop whatever still runs: the simulator first, then (once they have taken what is
        # in their queues) the identifiers, which publish their final diagnostics on SIGINT
        result.exit_codes["simulator"] = _stop(sim)
        end = time.monotonic() + 3.0
        while time.monotonic() < end and any(p.poll() is None for p in idents) \
                and not all(progress.get(n, 0) > truth.last_stamp for n in identifiers):
            monitor.spin_once(0.05)
        for name in identifiers:
            result.exit_codes[name] = _stop(procs[name])
        result.exit_codes = {name: result.exit_codes[name] for name in procs}  # start order
        end = time.monotonic() + 3.0
        while len(result.finals) < len(idents) and time.monotonic() < end:
            monitor.spin_once(0.05)
        result.estimates_received = len(estimates)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                _stop(proc, 5.0)
        if monitor is not None:
            monitor.close(0.0)
        for s, h in old_handlers.items():
            signal.signal(s, h)
    result.wall_s = time.monotonic() - t_start

    result.method, result.compare = method, compare
    sim_log = (logdir / "simulator.log").read_text(errors="replace") \
        if (logdir / "simulator.log").exists() else ""
    steps, rtf = simulator_stop(sim_log)
    result.sim_steps = steps
    if rtf is not None:
        result.sim_rtf = rtf
    _summary(result, method, args, say)
    if _ok(result):
        shutil.rmtree(logdir, ignore_errors=True)
    else:  # keep the nodes' logs and show their ends
        for name in result.exit_codes:
            say(f"  {name} log ({logdir / (name + '.log')}):\n"
                f"{_log_tail(logdir / (name + '.log'))}")
    return result


def _short(text: str, limit: int = 150) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _ok(result: DemoResult) -> bool:
    codes_ok = bool(result.exit_codes) and all(c == 0 for c in result.exit_codes.values())
    return codes_ok and not result.timed_out and (result.interrupted or bool(result.windows))


def _summary(result: DemoResult, method: str, args: argparse.Namespace, say: Any) -> None:
    say()
    f = result.final
    if result.sim_steps is not None:
        rtf = f", real-time factor {result.sim_rtf:.2f}" if result.sim_rtf else ""
        say(f"  simulator: {result.sim_steps} steps published (joint_states + link_states + "
            f"payload/truth each){rtf}")
    if f is not None:
        def n(key: str) -> int:
            try:
                return int(f.get(key, "0"))
            except ValueError:
                return 0

        paired = n("paired")
        lost = (result.sim_steps - paired) if result.sim_steps is not None else None
        say(f"  identifier: received {n('received_joint')} joint_states + {n('received_link')} "
            f"link_states, paired {paired}; lost {lost if lost is not None else '?'} "
            f"(gaps {n('gaps')}, missing {n('missing_samples')}, unpaired {n('unpaired')}, "
            f"rejected {n('rejected')}, duplicates {n('duplicates')}, out of order "
            f"{n('out_of_order')}, non-finite {n('nonfinite')})")
        say(f"              {n('windows')} window(s): {n('estimates')} estimate(s), "
            f"{n('warnings')} WARN, {n('errors')} ERROR, {n('dropped_windows')} dropped; "
            f"{result.estimates_received} payload/estimate message(s) received here")
    else:
        say("  identifier: no final diagnostics received")
    for name, windows in ((method, result.windows), (result.compare, result.compared)):
        if not name:
            continue
        errs = [max(abs(e) for e in w.errors()) for w in windows
                if all(math.isfinite(e) for e in w.errors())]
        failed = sum(w.level >= 2 for w in windows)
        text = (f"largest error {max(errs) * 100:.3f} % over {len(errs)} estimate(s)" if errs
                else "no estimate")
        say(f"  accuracy ({name!r}, {args.noise * 100:g} % noise): {text}"
            + (f", {failed} window(s) ERROR" if failed else ""))
    if not result.compare:
        say("  methods: 'ml' (maximum likelihood, SD at the Cramér–Rao bound) and 'modal' are "
            "the noise-robust ones; the paper's own chain\n"
            "    ('paper': OKID/ERA eigenvalues + payload least squares) is exact on noise-free "
            "data but ERROR or far off at 5 % noise:\n"
            "    `payload-id demo --compare paper` runs it beside, `payload-id sensitivity` "
            "tabulates it against the noise level;\n"
            "    'frequency' is the fast one (3-10 ms a window, linear model only: "
            "`--compare frequency`).")
    codes = ", ".join(f"{k} {'killed' if v is None else v}" for k, v in
                      result.exit_codes.items())
    say(f"  nodes stopped ({codes}); {result.wall_s:.1f} s wall")


def cmd_demo(args: argparse.Namespace) -> int:
    """``payload-id demo``: 0 on a clean run (also after Ctrl-C), 1 on failure, 2 bad options
    or a missing extra (the ranges of the numeric options are argparse's, payload_id.arguments)."""
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        print(f"error: --domain-id {args.domain_id} is outside [0, 232]", file=sys.stderr)
        return 2
    from payload_id.identification.pipeline import METHODS

    for option, value in (("--method", args.method), ("--compare", args.compare)):
        if value is not None and value not in METHODS:
            print(f"error: {option} {value!r} is not one of {list(METHODS)}", file=sys.stderr)
            return 2
    try:
        import cyclonedds  # noqa: F401
    except ImportError:
        print(f"error: the demo needs cyclonedds ({install_hint('dds')}); "
              "`payload-id demo-inprocess` runs without it", file=sys.stderr)
        return 2
    try:
        result = run_demo(args)
    except Exception as exc:  # noqa: BLE001 - a config error etc.: say it, no traceback
        from payload_id.config import ConfigError

        if isinstance(exc, (ConfigError, FileNotFoundError, ValueError)):
            print(f"error: {exc}", file=sys.stderr)
            return 2
        raise
    return 0 if _ok(result) else 1
