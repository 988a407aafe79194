"""The node executables as child processes on the built-in DDS runtime, loopback only.

One place for what the demo, the benchmarks, the soak script and the process tests need to run
``simulator`` / ``identifier`` processes: the child environment (domain, loopback-only
cyclonedds config, this source tree on ``PYTHONPATH``, BLAS threads), the command line, ``-p``
arguments that keep ROS 2 static typing, the start with a log file, a bounded stop, the /proc
readings of a child, and one identifier + simulator run watched by a DDS monitor
(:func:`run_node_pair`, the benchmark's and the soak's).
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from payload_id.ros.dds import LOOPBACK_CONFIG
from payload_id.threads import BLAS_ENV

#: the directory that holds the ``payload_id`` package (put first on the children's path)
SOURCE_ROOT = Path(__file__).resolve().parent.parent.parent
#: ``python -m`` entry of the two node executables
NODE_MODULE = "payload_id.ros.executables"


def node_env(domain_id: int, *, blas_threads: int = 1,
             extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process: ``ROS_DOMAIN_ID``, DDS on loopback only (the shipped
    cyclonedds config, replacing any ``CYCLONEDDS_URI`` of the parent), this source tree first
    on ``PYTHONPATH``, ``blas_threads`` BLAS threads (0: as inherited), then ``extra``."""
    env = dict(os.environ)
    path = env.get("PYTHONPATH")
    env.update({"ROS_DOMAIN_ID": str(int(domain_id)), "PAYLOAD_ID_DDS_LOOPBACK": "1",
                "CYCLONEDDS_URI": LOOPBACK_CONFIG.as_uri(),
                "PYTHONPATH": str(SOURCE_ROOT) + (os.pathsep + path if path else "")})
    if blas_threads > 0:
        env.update({k: str(blas_threads) for k in BLAS_ENV})
    env.update(extra or {})
    return env


def param_args(values: Mapping[str, Any]) -> list[str]:
    """``-p name:=value`` arguments; floats keep their decimal point (ROS 2 parameters are
    statically typed: ``1`` would be an integer), booleans are ``true``/``false``."""
    out: list[str] = []
    for name, v in values.items():
        text = ("true" if v else "false") if isinstance(v, bool) else \
            repr(float(v)) if isinstance(v, float) else str(v)
        out += ["-p", f"{name}:={text}"]
    return out


def node_command(role: str, params_file: str | Path | None = None,
                 ros_args: Sequence[str] = (), program: Sequence[str] | None = None
                 ) -> list[str]:
    """``python -m payload_id.ros.executables ROLE --dds --loopback --ros-args
    [--params-file F] ROS_ARGS...``; ``program`` replaces ``python -m ... ROLE`` (an installed
    executable, e.g. ``<prefix>/lib/payload_id/identifier`` as ``ros2 run`` starts it)."""
    head = list(program) if program is not None else [sys.executable, "-m", NODE_MODULE, role]
    cmd = head + ["--dds", "--loopback", "--ros-args"]
    if params_file is not None:
        cmd += ["--params-file", str(params_file)]
    return cmd + list(ros_args)


def start_node(role: str, log_path: str | Path, params_file: str | Path | None = None,
               ros_args: Sequence[str] = (), *, env: Mapping[str, str] | None = None,
               cwd: str | Path | None = None, start_new_session: bool = False,
               program: Sequence[str] | None = None) -> subprocess.Popen:
    """Start ``node_command(role, params_file, ros_args, program)`` as a child: stdin and
    stdout on /dev/null, stderr (where the node logs) to ``log_path`` (truncated)."""
    with Path(log_path).open("w") as fh:
        return subprocess.Popen(node_command(role, params_file, ros_args, program), env=env,
                                cwd=None if cwd is None else str(cwd),
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=fh,
                                start_new_session=start_new_session)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT,
                 timeout_s: float = 15.0) -> int | None:
    """Send ``sig`` if ``proc`` still runs and wait ``timeout_s``; its exit status, or None
    when it had to be killed (SIGKILL)."""
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)
        return None


def rss_kb(pid: int) -> int | None:
    """Resident set size [kB] of a process (``VmRSS`` of /proc/<pid>/status); None if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    """utime + stime [s] of a process, all its threads (/proc/<pid>/stat); None if gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


__all__ = ["NODE_MODULE", "SOURCE_ROOT", "NodePair", "cpu_seconds", "node_command", "node_env",
           "param_args", "rss_kb", "run_node_pair", "start_node", "stop_process"]


_STOPPED = re.compile(r"stopped after (\d+) steps(?:.*?real-time factor ([\d.]+))?")


def simulator_stop(log: str) -> tuple[int | None, float | None]:
    """(steps, achieved real-time factor) from the simulator's last ``stopped after N steps
    ... real-time factor R`` log line (payload_id.ros.executables); None where absent."""
    found = _STOPPED.findall(log)
    if not found:
        return None, None
    steps, rtf = found[-1]
    return int(steps), (float(rtf) if rtf else None)


def _read(path: Path) -> str:
    try:
        return path.read_text(errors="replace")
    except OSError:
        return ""


@dataclass
class NodePair:
    """What :func:`run_node_pair` collected, filled in as the run goes (complete up to the point
    where an exception stopped it). Times: ``time.time()`` of receipt for ``estimates`` and
    ``diags``, ``time.monotonic()`` for ``t0`` / ``t_run``."""
    #: (receipt time, stamp_ns, mass, izz) of every ``payload/estimate``
    estimates: list[tuple[float, int, float, float]] = field(default_factory=list)
    #: (receipt time, DiagnosticStatus) of every ``/diagnostics`` status
    diags: list[tuple[float, Any]] = field(default_factory=list)
    monitor: Any = None
    identifier: subprocess.Popen | None = None
    simulator: subprocess.Popen | None = None
    t0: float | None = None        # monitor created, before its subscriptions and the nodes
    t_run: float | None = None     # run loop begins (simulator started / seen stepping)
    simulator_finished: bool | None = None  # by itself, before the run limit
    simulator_rc: int | None = None
    identifier_rc: int | None = None
    wall_s: float | None = None    # t0 to the end of the final-diagnostics wait

    def finals(self) -> list[dict[str, str]]:
        """Values of the identifier's final diagnostics (``final: true``), oldest first."""
        return [dict(d.values) for _, d in self.diags if dict(d.values).get("final") == "true"]


def run_node_pair(pair: NodePair, *, domain: int, env: Mapping[str, str],
                  params_file: str | Path | None, identifier_args: Sequence[str],
                  simulator_args: Sequence[str], identifier_log: Path, simulator_log: Path,
                  run_limit_s: float, monitor_name: str = "pair_monitor",
                  cwd: str | Path | None = None,
                  after_identifier: Callable[[NodePair], None] | None = None,
                  wait_for_stepping_s: float | None = None,
                  watch_identifier: bool = False,
                  programs: Mapping[str, Sequence[str]] | None = None,
                  on_tick: Callable[[NodePair, str], float | None] | None = None,
                  spin_s: float = 0.02, drain_s: float = 1.0, drain_spin_s: float = 0.02,
                  stop_timeout_s: float = 15.0, final_timeout_s: float = 10.0) -> NodePair:
    """One identifier + simulator pair over the built-in DDS runtime (loopback), watched by a
    DDS monitor in this process that collects ``payload/estimate`` and ``/diagnostics`` into
    ``pair``.

    Starts the identifier (``identifier_args``, log ``identifier_log``), calls
    ``after_identifier(pair)``, starts the simulator; with ``wait_for_stepping_s`` waits that
    long at most for :data:`~payload_id.ros.runtime.SIMULATION_STARTS` in its log
    (RuntimeError if a node exits or it does not come). Then, while the simulator runs and
    for at most ``run_limit_s``: ``on_tick(pair, "run")`` (the callers' periodic sampling;
    it returns the longest wait [s] until it wants the next call, or None), with ``watch_identifier`` a RuntimeError if the
    identifier exited, and a monitor spin of at most ``spin_s``. Then stops the simulator
    (SIGINT, ``stop_timeout_s``), drains for ``drain_s`` (``on_tick(pair, "drain")`` before
    each spin of ``drain_spin_s``), stops the identifier and waits ``final_timeout_s`` at most
    for its final diagnostics. Whatever happens, no child outlives the call and the monitor is
    closed; exceptions propagate with ``pair`` filled in so far. ``programs`` maps a role
    (``"identifier"``, ``"simulator"``) to the command that replaces ``python -m`` for it
    (:func:`node_command`)."""
    from payload_id.nodes.samples import TOPIC_DIAGNOSTICS, TOPIC_ESTIMATE, TOPIC_TYPES
    from payload_id.ros.dds.runtime import DdsRuntime
    from payload_id.ros.runtime import SIMULATION_STARTS

    unknown = set(programs or {}) - {"identifier", "simulator"}
    if unknown:
        raise ValueError(f"programs: no such role {sorted(unknown)} (identifier, simulator)")

    def start(role: str, args: Sequence[str], log: Path) -> subprocess.Popen:
        return start_node(role, log, params_file, args, env=env, cwd=cwd,
                          program=(programs or {}).get(role))

    pair.monitor = monitor = DdsRuntime(monitor_name, domain_id=domain, loopback=True,
                                        log_level="warn")
    pair.t0 = time.monotonic()
    procs: list[subprocess.Popen] = []
    try:
        monitor.create_subscription(
            TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE],
            lambda e: pair.estimates.append((time.time(), e.stamp_ns, e.mass, e.izz)))
        monitor.create_subscription(
            TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
            lambda arr: pair.diags.extend((time.time(), d) for d in arr))
        pair.identifier = ident = start("identifier", identifier_args, identifier_log)
        procs.append(ident)
        if after_identifier is not None:
            after_identifier(pair)
        pair.simulator = sim = start("simulator", simulator_args, simulator_log)
        procs.append(sim)
        if wait_for_stepping_s is not None:
            # until the simulator steps (both processes have imported everything by then)
            deadline = time.monotonic() + wait_for_stepping_s
            while SIMULATION_STARTS not in _read(simulator_log):
                monitor.spin_once(0.1)
                for name, p, log in (("identifier", ident, identifier_log),
                                     ("simulator", sim, simulator_log)):
                    if p.poll() is not None:
                        raise RuntimeError(f"{name} exited with {p.returncode} at start:\n"
                                           + _read(log)[-3000:])
                if time.monotonic() > deadline:
                    raise RuntimeError(f"the simulator did not start within "
                                       f"{wait_for_stepping_s:g} s")
        pair.t_run = time.monotonic()
        limit = pair.t_run + run_limit_s  # it may run behind the wall clock; never hang
        while sim.poll() is None and time.monotonic() < limit:
            wait = on_tick(pair, "run") if on_tick is not None else None
            if watch_identifier and ident.poll() is not None:
                raise RuntimeError(f"the identifier exited with {ident.returncode} during the "
                                   "run:\n" + _read(identifier_log)[-3000:])
            monitor.spin_once(spin_s if wait is None else min(spin_s, max(0.0, wait)))
        pair.simulator_finished = sim.poll() is not None
        pair.simulator_rc = stop_process(sim, signal.SIGINT, stop_timeout_s)
        t_end = time.monotonic() + drain_s
        while time.monotonic() < t_end:  # the last samples and the last window
            wait = on_tick(pair, "drain") if on_tick is not None else None
            monitor.spin_once(drain_spin_s if wait is None else min(drain_spin_s,
                                                                    max(0.0, wait)))
        pair.identifier_rc = stop_process(ident, signal.SIGINT, stop_timeout_s)
        t_end = time.monotonic() + final_timeout_s
        while time.monotonic() < t_end and not pair.finals():
            monitor.spin_once(0.05)
        pair.wall_s = time.monotonic() - pair.t0
    finally:
        try:
            for p in procs:
                if p.poll() is None:
                    p.kill()
            for p in procs:
                try:
                    p.wait(timeout=5)
                except subprocess.TimeoutExpired:  # SIGKILLed: only a zombie reaper is late
                    pass
        finally:
            monitor.close()
    return pair
