"""Soak run: simulator + identifier processes at 1 kHz for N minutes; their memory over time.

    python benchmarks/soak.py [--minutes 10] [--interval 5] [--out benchmarks/results]
                              [--method modal] [--noise 0.05] [--linear] [--domain N]
                              [--work DIR] [--rss-limit-mb 10]

Starts the ``identifier`` and the ``simulator`` executables as two processes over the built-in
DDS runtime, confined to loopback (``--loopback``, ``PAYLOAD_ID_DDS_LOOPBACK=1`` and
``CYCLONEDDS_URI`` = the shipped ``cyclonedds-loopback.xml``; nothing leaves 127.0.0.1), on
``ROS_DOMAIN_ID`` ``--domain`` (default: random in 201-230). The simulator runs the paper's
scenario (params file ``paper_full_states.yaml``: Table 1 plant, nonlinear unless ``--linear``,
bursts tau = 50 sin(3.5 t) for 1.8 s of every 5 s, ``--noise`` x RMS measurement noise) at
real_time_factor 1 (1 kHz) for ``--minutes`` of simulated time, with the default flow control;
the identifier uses ``--method``. Every ``--interval`` seconds the script reads ``VmRSS`` of
both processes from /proc/<pid>/status (and their CPU time from /proc/<pid>/stat); a DDS
monitor in this process collects ``payload/estimate`` and ``/diagnostics``. At the end the
identifier is stopped with SIGINT and its final diagnostics give the sample counters.

Writes ``soak.json`` (every number) and ``soak.md`` (the report) to ``--out``: date, machine,
versions, configuration, RSS start / after the first window / end / max and growth of each
process with a least-squares slope, the RSS series, samples sent / received / paired / lost,
windows and estimates with their errors against the simulated payload, and the target
"identifier RSS growth < --rss-limit-mb" met or not. Exit status 0 when the run completed
(whether or not the target was met), 1 when a process failed or the counters are missing.
RSS launch = the first sample after the simulator started stepping (both processes have
imported everything by then); start = the first sample after the first estimate arrived (the
first ``identify()`` of a process loads scipy code paths and LAPACK work space once, ~30 MB
with method modal, reported as ``first_window_mb``); growth = end - start.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import re
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from payload_id.ros.processes import (  # noqa: E402 - after the path line
    NodePair,
    cpu_seconds,
    node_env,
    rss_kb,
    run_node_pair,
    simulator_stop,
)

PARAMS_FILE = ROOT / "msg_configs" / "paper_full_states.yaml"
MASS, INERTIA = 100.0, 200.0  # the params file's payload (constant in the soak)
BURST_PERIOD_S, WINDOW_S, HOLD_S = 5.0, 1.8, 0.05
RATE_HZ = 1000.0
STOP_TIMEOUT_S = 20.0


def _slope_mb_per_min(points: list[tuple[float, float]]) -> float | None:
    """Least-squares slope [MB/min] of (wall s, kB) points."""
    if len(points) < 3:
        return None
    n = len(points)
    mt = sum(t for t, _ in points) / n
    mv = sum(v for _, v in points) / n
    den = sum((t - mt) ** 2 for t, _ in points)
    if den <= 0:
        return None
    return sum((t - mt) * (v - mv) for t, v in points) / den / 1024 * 60


def _rss_summary(series: list[dict[str, Any]], role: str, warm_t: float | None
                 ) -> dict[str, Any]:
    """RSS numbers of one process. launch = the first sample after the simulator started
    stepping; start = the first sample after the first estimate arrived (the first identify()
    loads code paths and buffers once: start - launch); growth = end - start."""
    pts = [(s["t_s"], s[f"{role}_kb"]) for s in series if s.get(f"{role}_kb") is not None]
    if not pts:
        return {"samples": 0}
    warm = [(t, v) for t, v in pts if warm_t is not None and t >= warm_t] or pts
    launch, start, end = pts[0][1], warm[0][1], pts[-1][1]
    peak = max(v for _, v in warm)
    return {"samples": len(pts), "launch_mb": launch / 1024, "start_mb": start / 1024,
            "start_at_s": warm[0][0], "end_mb": end / 1024, "max_mb": peak / 1024,
            "max_incl_first_window_mb": max(v for _, v in pts) / 1024,
            "first_window_mb": (start - launch) / 1024,
            "growth_mb": (end - start) / 1024, "max_growth_mb": (peak - start) / 1024,
            "slope_mb_per_min": _slope_mb_per_min(warm),
            "slope_last_half_mb_per_min": _slope_mb_per_min(warm[len(warm) // 2:])}


def _ints(d: dict[str, str]) -> dict[str, int]:
    return {k: int(v) for k, v in d.items() if re.fullmatch(r"-?\d+", str(v))}


def _median(xs: list[float]) -> float | None:
    xs = sorted(xs)
    if not xs:
        return None
    n = len(xs)
    return xs[n // 2] if n % 2 else 0.5 * (xs[n // 2 - 1] + xs[n // 2])


def run_soak(args: argparse.Namespace) -> dict[str, Any]:
    from payload_id.benchmarks import machine_info

    domain = args.domain if args.domain is not None else random.randint(201, 230)
    env = node_env(domain)
    work = Path(args.work) if args.work else Path(os.environ.get("TMPDIR", "/tmp")) / (
        f"payload_id_soak_{os.getpid()}")
    work.mkdir(parents=True, exist_ok=True)
    duration = float(args.minutes) * 60.0
    result: dict[str, Any] = {
        "machine": machine_info(),
        "config": {"minutes": args.minutes, "simulated_s": duration, "rate_hz": RATE_HZ,
                   "real_time_factor": 1.0, "method": args.method, "noise": args.noise,
                   "plant": "linear" if args.linear else "nonlinear",
                   "params_file": PARAMS_FILE.name, "interval_s": args.interval,
                   "domain": domain, "loopback": True, "flow_control": "default (500)",
                   "rss_limit_mb": args.rss_limit_mb, "logs": str(work)},
        "notes": [],
    }
    series: list[dict[str, Any]] = []
    first_estimate_t: float | None = None
    next_sample: float | None = None
    stopped_sampled = False
    ok = True

    def sample(pair: NodePair, phase: str) -> float | None:
        """RSS and CPU of both processes every --interval s while the simulator runs, and
        once (the identifier's) right after it stopped."""
        nonlocal first_estimate_t, next_sample, stopped_sampled
        ident, sim = pair.identifier.pid, pair.simulator.pid
        now = time.monotonic()
        if phase == "drain":
            if not stopped_sampled:
                stopped_sampled = True
                series.append({"t_s": now - pair.t_run, "identifier_kb": rss_kb(ident),
                               "simulator_kb": None, "identifier_cpu_s": cpu_seconds(ident),
                               "simulator_cpu_s": None, "estimates": len(pair.estimates)})
            return None
        if next_sample is None:
            next_sample = now
        if now >= next_sample:
            series.append({"t_s": now - pair.t_run, "identifier_kb": rss_kb(ident),
                           "simulator_kb": rss_kb(sim), "identifier_cpu_s": cpu_seconds(ident),
                           "simulator_cpu_s": cpu_seconds(sim),
                           "estimates": len(pair.estimates)})
            next_sample += args.interval
        if first_estimate_t is None and pair.estimates:
            first_estimate_t = time.monotonic() - pair.t_run
        return next_sample - time.monotonic()

    pair = NodePair()
    try:
        run_node_pair(
            pair, domain=domain, env=env, params_file=PARAMS_FILE,
            identifier_args=["-p", f"identification.method:={args.method}",
                             "--log-level", "info"],
            simulator_args=["-p", f"duration:={duration!r}", "-p", "real_time_factor:=1.0",
                            "-p", f"noise_level:={float(args.noise)!r}", "-p", "seed:=1",
                            "-p", f"linear:={'true' if args.linear else 'false'}",
                            "-p", "wait_for_subscribers:=1", "--log-level", "info"],
            identifier_log=work / "identifier.log", simulator_log=work / "simulator.log",
            monitor_name="soak_monitor", cwd=ROOT, wait_for_stepping_s=120.0,
            watch_identifier=True, run_limit_s=duration * 1.5 + 120.0, on_tick=sample,
            spin_s=0.1, drain_s=1.5, drain_spin_s=0.05, stop_timeout_s=STOP_TIMEOUT_S)
    except RuntimeError as exc:
        result["notes"].append(str(exc))
        ok = False
    if pair.t_run is not None:
        result["startup_s"] = pair.t_run - pair.t0
    if pair.simulator_finished is not None:
        if not pair.simulator_finished:
            result["notes"].append("the simulator did not finish in time; stopped with SIGINT")
            ok = False
        result["simulator_rc"] = pair.simulator_rc
    if pair.wall_s is not None:
        result["identifier_rc"] = pair.identifier_rc
        result["wall_s"] = pair.wall_s
    estimates, diags = pair.estimates, [d for _, d in pair.diags]
    result["machine"]["load_average_end"] = (list(os.getloadavg())
                                             if hasattr(os, "getloadavg") else None)

    # -- memory
    result["rss"] = {role: _rss_summary(series, role, first_estimate_t)
                     for role in ("identifier", "simulator")}
    result["rss"]["first_window_at_s"] = first_estimate_t
    result["rss"]["series"] = series
    # -- samples and windows
    sim_text = (work / "simulator.log").read_text(errors="replace") \
        if (work / "simulator.log").exists() else ""
    steps, sim_rtf = simulator_stop(sim_text)
    finals = pair.finals()
    final = _ints(finals[-1]) if finals else {}
    if not final:
        result["notes"].append("no final diagnostics from the identifier")
        ok = False
    samples: dict[str, Any] = {"simulator_steps": steps,
                               "achieved_real_time_factor": sim_rtf}
    for key in ("received_joint", "received_link", "paired", "unpaired", "gaps",
                "missing_samples", "out_of_order", "duplicates", "rejected", "nonfinite",
                "pending"):
        samples[key] = final.get(key)
    samples["lost"] = (steps - final["paired"]) if steps is not None and "paired" in final \
        else None
    result["samples"] = samples
    expected = 0
    k = 0
    while steps is not None and k * BURST_PERIOD_S + WINDOW_S + HOLD_S <= steps / RATE_HZ:
        expected += 1
        k += 1
    errors = [100.0 * max(abs(mm - MASS) / MASS, abs(j - INERTIA) / INERTIA)
              for _, _, mm, j in estimates]
    latency = [float(dict(d.values)["latency_ms"]) for d in diags
               if "latency_ms" in dict(d.values) and "final" not in dict(d.values)]
    result["windows"] = {
        "expected": expected, "windows": final.get("windows"),
        "estimates": final.get("estimates"), "estimates_received": len(estimates),
        "dropped_windows": final.get("dropped_windows"), "errors": final.get("errors"),
        "warnings": final.get("warnings"),
        "max_error_pct": max(errors) if errors else None,
        "mean_error_pct": sum(errors) / len(errors) if errors else None,
        "identify_ms_median": _median(latency), "identify_ms_max": max(latency) if latency
        else None}
    ident = result["rss"]["identifier"]
    growth = ident.get("growth_mb")
    result["target"] = {
        "name": f"identifier RSS growth after the first window < {args.rss_limit_mb:g} MB",
        "measured_mb": growth,
        "met": None if growth is None else bool(growth < args.rss_limit_mb)}
    result["ok"] = ok
    return result


def _f(x: Any, fmt: str = ".2f") -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return format(x, fmt) if isinstance(x, float) else str(x)


def render_markdown(r: dict[str, Any]) -> str:
    mach, cfg = r["machine"], r["config"]
    versions = ", ".join(f"{k} {v}" for k, v in mach["versions"].items() if v)
    lines = [
        "# payload_id soak run",
        "",
        f"`benchmarks/soak.py --minutes {cfg['minutes']:g}`, {mach['date']}; "
        f"{_f(r.get('wall_s'), '.0f')} s wall in all (start-up {_f(r.get('startup_s'), '.1f')} "
        "s). Written by `benchmarks/soak.py`; every number is in `soak.json`.",
        "",
        f"- Machine: {mach['nproc']} CPU(s) usable, {mach['cpu_model']}, "
        f"{mach.get('memory_gib')} GiB RAM; {mach['platform']}; load average at start "
        f"{', '.join(f'{x:.2f}' for x in mach.get('load_average') or [])}, at the end "
        f"{', '.join(f'{x:.2f}' for x in mach.get('load_average_end') or [])} "
        "(other work on the machine shows here)",
        f"- Python {mach['python']}; {versions}; payload_id {mach.get('payload_id_commit')}",
        f"- Run: simulator + identifier processes over the built-in DDS runtime, loopback only "
        f"(ROS_DOMAIN_ID {cfg['domain']}); {cfg['plant']} Table 1 plant, {cfg['rate_hz']:g} Hz, "
        f"real_time_factor 1, {cfg['simulated_s']:g} s simulated; bursts 50 sin(3.5 t) for "
        f"1.8 s of every 5 s; noise {cfg['noise']:g} x RMS; identifier method {cfg['method']}; "
        f"flow control {cfg['flow_control']}; RSS (VmRSS, /proc/<pid>/status) every "
        f"{cfg['interval_s']:g} s.",
        "",
        "## Target",
        "",
        "| target | measured | met |",
        "|---|---|---|",
    ]
    t = r["target"]
    met = {True: "**yes**", False: "**no**", None: "not measured"}[t["met"]]
    lines.append(f"| {t['name']} | {_f(t['measured_mb'])} MB (end - start; the one-time cost "
                 f"of the first window, {_f(r['rss']['identifier'].get('first_window_mb'))} MB, "
                 f"not included) | {met} |")
    lines += ["", "## Memory (RSS)", "",
              "launch = first sample after the simulator started stepping (both processes have "
              "imported everything); start = first sample after the first estimate arrived: "
              "the first identify() loads scipy code paths and BLAS/LAPACK work space once "
              "('first window' = start - launch); growth = end - start; slope = least squares "
              "from start on (and over the last half of the run).", "",
              "| process | samples | launch MB | first window MB | start MB | end MB | max MB "
              "| growth MB (end - start) | max - start MB | slope MB/min (last half) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for role in ("identifier", "simulator"):
        s = r["rss"][role]
        if not s.get("samples"):
            lines.append(f"| {role} | 0 | - | - | - | - | - | - | - | - |")
            continue
        lines.append(
            f"| {role} | {s['samples']} | {_f(s['launch_mb'])} | {_f(s['first_window_mb'])} | "
            f"{_f(s['start_mb'])} | {_f(s['end_mb'])} | {_f(s['max_mb'])} | "
            f"{_f(s['growth_mb'])} | {_f(s['max_growth_mb'])} | "
            f"{_f(s.get('slope_mb_per_min'), '.3f')} "
            f"({_f(s.get('slope_last_half_mb_per_min'), '.3f')}) |")
    series = r["rss"]["series"]
    if series:
        step = max(1, len(series) // 12)
        picked = series[::step]
        if picked[-1] is not series[-1]:
            picked.append(series[-1])
        lines += ["", "RSS over the run (every "
                  f"{step * r['config']['interval_s']:g} s):", "",
                  "| wall s | identifier MB | simulator MB | estimates so far |",
                  "|---|---|---|---|"]
        for s in picked:
            ik, sk = s.get("identifier_kb"), s.get("simulator_kb")
            lines.append(f"| {s['t_s']:.0f} | {_f(ik / 1024 if ik else None)} | "
                         f"{_f(sk / 1024 if sk else None)} | {s['estimates']} |")
    sm, w = r["samples"], r["windows"]
    lines += ["", "## Samples and windows", "",
              f"- Simulator: {_f(sm['simulator_steps'])} steps, achieved real-time factor "
              f"{_f(sm['achieved_real_time_factor'])}.",
              f"- Identifier: received {_f(sm['received_joint'])} joint_states and "
              f"{_f(sm['received_link'])} link_states, paired {_f(sm['paired'])}, "
              f"**lost {_f(sm['lost'])}** (steps - paired); gaps {_f(sm['gaps'])}, missing "
              f"{_f(sm['missing_samples'])}, unpaired {_f(sm['unpaired'])}, out of order "
              f"{_f(sm['out_of_order'])}, duplicates {_f(sm['duplicates'])}, rejected "
              f"{_f(sm['rejected'])}, pending at the end {_f(sm['pending'])}.",
              f"- Windows: {_f(w['windows'])} identified of {w['expected']} bursts, "
              f"{_f(w['estimates'])} estimates published ({w['estimates_received']} received "
              f"by the monitor), {_f(w['dropped_windows'])} dropped, {_f(w['errors'])} ERROR, "
              f"{_f(w['warnings'])} WARN; estimate error against the simulated payload "
              f"(max of mass, inertia) max {_f(w['max_error_pct'], '.3f')} %, mean "
              f"{_f(w['mean_error_pct'], '.3f')} %; identify() per window median "
              f"{_f(w['identify_ms_median'], '.1f')} ms, max {_f(w['identify_ms_max'], '.1f')} "
              "ms."]
    if r.get("notes"):
        lines += ["", "## Notes", ""] + [f"- {n}" for n in r["notes"]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="simulated minutes (1 kHz)")
    ap.add_argument("--interval", type=float, default=5.0, help="RSS sampling period [s]")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results"),
                    help="directory for soak.json and soak.md")
    ap.add_argument("--method", default="modal", help="identification method")
    ap.add_argument("--noise", type=float, default=0.05, help="noise level (x RMS)")
    ap.add_argument("--linear", action="store_true", help="linearized plant")
    ap.add_argument("--domain", type=int, default=None, help="ROS_DOMAIN_ID (0-232)")
    ap.add_argument("--work", default=None, help="directory for the node logs")
    ap.add_argument("--rss-limit-mb", type=float, default=10.0,
                    help="target: identifier RSS growth below this [MB]")
    args = ap.parse_args(argv)
    if not args.minutes > 0 or not args.interval > 0:
        ap.error("--minutes and --interval must be > 0")
    result = run_soak(args)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "soak.json").write_text(json.dumps(result, indent=1, default=str) + "\n")
    (out / "soak.md").write_text(render_markdown(result))
    ident = result["rss"]["identifier"]
    print(f"soak {args.minutes:g} min: identifier RSS {_f(ident.get('start_mb'))} -> "
          f"{_f(ident.get('end_mb'))} MB (max {_f(ident.get('max_mb'))}, growth "
          f"{_f(ident.get('growth_mb'))} MB); lost {_f(result['samples']['lost'])}; windows "
          f"{_f(result['windows']['windows'])}/{result['windows']['expected']}; "
          f"wrote {out / 'soak.md'} and soak.json")
    return 0 if result["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
