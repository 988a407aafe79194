"""``payload-id bench``: how fast payload_id identifies, streams and replays, against the
alternatives, measured in one process run.

Sections (each a function returning a JSON-ready dict; :func:`run_benchmark` runs them all):

1. ``latency``       ``identify()`` per window for the methods ``paper`` (OKID/ERA chain),
                     ``modal`` (modal stage) and ``ml`` (modal stage + ML refinement), against
                     window length, OKID observer order p (paper chain) and number of output
                     channels; first (cold) call; peak memory (tracemalloc).
2. ``alternatives``  mdof (SRIM, OKID-ERA) and nfoursid (N4SID) on the same windows, each
                     followed by the same payload least squares
                     (:func:`~payload_id.identification.extract_modes` on their realized A, C,
                     then :func:`~payload_id.identification.payload_equations` /
                     :func:`~payload_id.identification.solve_payload`); time ratios, eigenvalue
                     and payload errors side by side, noise-free and with noise.
3. ``streaming``     simulator step cost in-process (plant, node, message conversion), identifier
                     node logic per sample in-process, and real ``simulator`` + ``identifier``
                     processes over the built-in DDS runtime (loopback, random ROS_DOMAIN_ID in
                     100-200): identifier CPU share (/proc/<pid>/stat), dropped samples (its final
                     /diagnostics counters), end-to-end latency from the window-end stamp to the
                     receipt of the estimate, at several real_time_factors.
4. ``replay``        throughput of ``payload-id replay`` on the reference bag in ``bags/``.
5. ``growth``        exponent of time against window length and against p (log-log fit).

Every timing is the median with the interquartile range over repeated calls; the methods being
compared are called round-robin in the same loop, so a load change on a shared machine hits all
of them alike. BLAS threads: ``--blas-threads`` (default 1) limits the BLAS pools of this process
through threadpoolctl when it is installed, and is passed to the node processes as
OPENBLAS_NUM_THREADS / OMP_NUM_THREADS; the report records what was in effect.

mdof, nfoursid (and threadpoolctl) are optional benchmark dependencies (the ``bench`` extra),
imported only here, only when the section runs; a missing one is reported as not measured.

No timing is ever asserted by a test: ``test/test_bench_smoke.py`` runs ``--quick`` and checks the
files and their structure only.
"""
from __future__ import annotations

import argparse
import gc
import importlib
import importlib.util
import json
import math
import os
import platform
import random
import re
import subprocess
import sys
import time
import tracemalloc
import warnings
from dataclasses import asdict, dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from payload_id.arguments import nonnegative_int, positive_int
from payload_id.extras import install_hint
from payload_id.ros.processes import NodePair, cpu_seconds, node_env, run_node_pair, simulator_stop
from payload_id.ros.runtime import SIMULATION_STARTS

#: Truth of the benchmark windows (the paper's payload, Table 1).
TRUE_MASS, TRUE_INERTIA = 100.0, 200.0
DT = 1e-3
METHODS = ("paper", "modal", "ml", "frequency")
#: The issue's targets.
TARGET_MODAL_MS = 20.0
TARGET_REFINED_MS = 500.0
TARGET_SRIM_SPEEDUP = 3.0
TARGET_CPU_SHARE = 0.25
TARGET_REPLAY_X = 20.0
TARGET_TOTAL_S = 600.0
#: Two payload errors count as equal below this relative size (both at rounding level).
EQUAL_ERROR_FLOOR = 1e-6


@dataclass(frozen=True)
class Plan:
    """What one run measures (``FULL`` or ``QUICK``)."""

    name: str
    repeats: int
    windows: tuple[float, ...]
    orders: tuple[int, ...]
    gauges: tuple[int, ...]
    noise: float
    memory_windows: tuple[float, ...]
    alt_excitations: tuple[str, ...]
    alt_noise: tuple[float, ...]
    alt_seeds: int
    srim_horizons: tuple[int, ...]
    srim_full_horizon: int | None
    okid_era: tuple[int, int, int] | None       # (m = observer order = Markov count, no, nc)
    n4sid_rows: tuple[int, ...]
    mdof_defaults: bool
    sim_steps: int
    node_seconds: float
    dds_runs: tuple[tuple[float, float], ...]   # (real_time_factor, simulated seconds)
    bag_seconds: float = 30.0                   # generated bag when bags/ has no reference bag
    replay_repeats: int = 3                     # the first is cold (lazy imports, caches)
    replay_method: str = "modal"                # the reference bag's live identifier method
    dds_method: str = "ml"
    dds_noise: float = 0.05


FULL = Plan(
    name="full", repeats=7, windows=(0.5, 1.8, 5.0, 10.0), orders=(2, 4, 8, 16, 32, 64, 128),
    gauges=(1, 3, 6, 10), noise=0.05, memory_windows=(1.8, 10.0),
    alt_excitations=("paper", "prbs"), alt_noise=(0.0, 1e-3, 0.05), alt_seeds=5,
    srim_horizons=(2, 5, 10, 20, 50, 100), srim_full_horizon=20, okid_era=(30, 14, 15),
    n4sid_rows=(5, 10), mdof_defaults=True, sim_steps=5000, node_seconds=5.0,
    dds_runs=((1.0, 13.8), (2.0, 13.8), (5.0, 13.8), (10.0, 13.8), (0.0, 13.8)),
    bag_seconds=30.0)

QUICK = Plan(
    name="quick", repeats=2, windows=(0.5, 1.8), orders=(2, 4), gauges=(1,), noise=0.05,
    memory_windows=(1.8,), alt_excitations=("paper",), alt_noise=(0.0,), alt_seeds=1,
    srim_horizons=(2,), srim_full_horizon=None, okid_era=(30, 14, 15), n4sid_rows=(5,),
    mdof_defaults=False, sim_steps=300, node_seconds=0.5, dds_runs=((5.0, 3.0),),
    bag_seconds=2.6, replay_repeats=1)


# ---------------------------------------------------------------------------------------------
# small helpers


def _stats(seconds: Sequence[float]) -> dict[str, Any]:
    """Median, quartiles, min, max [ms] and count of a list of durations [s]."""
    a = np.asarray(seconds, dtype=float) * 1e3
    if a.size == 0:
        return {"n": 0, "median_ms": None, "p25_ms": None, "p75_ms": None, "min_ms": None,
                "max_ms": None}
    return {"n": int(a.size), "median_ms": float(np.median(a)),
            "p25_ms": float(np.percentile(a, 25)), "p75_ms": float(np.percentile(a, 75)),
            "min_ms": float(a.min()), "max_ms": float(a.max())}


def _num(x: Any) -> Any:
    """JSON-safe number (NaN/inf -> None)."""
    if x is None:
        return None
    try:
        f = float(x)
    except (TypeError, ValueError):
        return x
    return f if math.isfinite(f) else None


def _pct(value: float, truth: float) -> float | None:
    return _num(100.0 * (value / truth - 1.0)) if math.isfinite(value) else None


def time_round_robin(calls: dict[str, Callable[[], Any]], repeats: int, warmup: int = 1
                     ) -> dict[str, dict[str, Any]]:
    """Call every entry of ``calls`` ``warmup`` + ``repeats`` times, round-robin (so load drift on
    a shared machine hits each alike). Returns per name: ``stats`` of the timed calls, ``first_ms``
    (the first warm-up call), ``results`` (return values of the timed calls), ``seconds``.

    The cyclic garbage collector is off during the loop, as ``timeit`` turns it off (and one
    collection runs before the loop): a ``gc.collect()`` before every call, as here until
    2026-12-14, added
    0.4-0.9 ms to every call of a few ms (the paper window at 5 % noise: SRIM 1.66 -> 2.57 ms,
    the paper chain 1.68 -> 2.39 ms, the window checks alone 0.10 -> 0.51 ms), the allocator
    and caches refilling after the collection, not the method's work."""
    out = {k: {"seconds": [], "results": [], "first_ms": None} for k in calls}
    enabled = gc.isenabled()
    gc.collect()
    gc.disable()
    try:
        for r in range(warmup + repeats):
            for name, fn in calls.items():
                t0 = time.perf_counter()
                res = fn()
                el = time.perf_counter() - t0
                if r < warmup:
                    if r == 0:
                        out[name]["first_ms"] = el * 1e3
                    continue
                out[name]["seconds"].append(el)
                out[name]["results"].append(res)
    finally:
        if enabled:
            gc.enable()
    for v in out.values():
        v["stats"] = _stats(v["seconds"])
    return out


def _loglog_slope(x: Sequence[float], t: Sequence[float | None]) -> dict[str, Any]:
    """Exponent b of t ~ x^b: least squares over all points and between the two largest x."""
    pts = [(float(a), float(b)) for a, b in zip(x, t) if b is not None and b > 0 and a > 0]
    if len(pts) < 2:
        return {"all": None, "top": None, "points": len(pts)}
    lx = np.log([p[0] for p in pts])
    lt = np.log([p[1] for p in pts])
    slope = float(np.polyfit(lx, lt, 1)[0])
    top = float((lt[-1] - lt[-2]) / (lx[-1] - lx[-2]))
    return {"all": slope, "top": top, "points": len(pts),
            "range": [pts[0][0], pts[-1][0]]}


class _Log:
    def __init__(self, verbose: bool = True):
        self.verbose = verbose
        self.t0 = time.perf_counter()

    def __call__(self, msg: str) -> None:
        if self.verbose:
            print(f"[bench {time.perf_counter() - self.t0:6.1f} s] {msg}", file=sys.stderr,
                  flush=True)


# ---------------------------------------------------------------------------------------------
# machine and versions


def _version(dist: str) -> str | None:
    try:
        from importlib.metadata import version
        return version(dist)
    except Exception:  # noqa: BLE001 - not installed
        return None


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.lower().startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _mem_total_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 1024**2, 2)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _git_commit() -> str | None:
    root = Path(__file__).resolve().parent.parent
    if not (root / ".git").exists():
        return None
    try:
        out = subprocess.run(["git", "-C", str(root), "describe", "--always", "--dirty",
                              "--abbrev=12"], capture_output=True, text=True, timeout=10)
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


def blas_info() -> dict[str, Any]:
    """BLAS pools in this process (threadpoolctl) and the thread environment variables."""
    env = {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                          "MKL_NUM_THREADS")}
    try:
        import scipy.linalg  # noqa: F401 - load scipy's BLAS so that it is listed too
        from threadpoolctl import threadpool_info
        pools = [{"api": p.get("internal_api"), "threads": p.get("num_threads"),
                  "version": p.get("version"), "library": Path(p.get("filepath", "")).name}
                 for p in threadpool_info()]
    except ImportError:
        pools = None
    return {"env": env, "pools": pools, "threadpoolctl": pools is not None}


def cpu_times() -> tuple[int, int] | None:
    """(steal, total) jiffies of all CPUs from /proc/stat (None where there is none). Steal is
    the time the hypervisor ran other guests while this VM wanted the CPU: on a shared machine
    it slows every timing without showing in the load average."""
    try:
        with open("/proc/stat", encoding="ascii") as fh:
            fields = fh.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 9:
        return None
    values = [int(x) for x in fields[1:]]
    return values[7], sum(values[:8])  # user nice system idle iowait irq softirq steal


def steal_share(start: tuple[int, int] | None, end: tuple[int, int] | None) -> float | None:
    """Fraction of the CPU time between two :func:`cpu_times` readings that was stolen."""
    if start is None or end is None or end[1] <= start[1]:
        return None
    return (end[0] - start[0]) / (end[1] - start[1])


def machine_info() -> dict[str, Any]:
    try:
        affinity = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        affinity = None
    return {
        "date": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC"),
        "nproc": affinity or os.cpu_count(), "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(), "memory_gib": _mem_total_gib(),
        "platform": platform.platform(), "python": platform.python_version(),
        "versions": {d: _version(d) for d in ("numpy", "scipy", "cyclonedds", "rosbags", "mcap",
                                              "mdof", "nfoursid", "pandas", "threadpoolctl")},
        "payload_id_commit": _git_commit(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


def _limit_blas(threads: int) -> tuple[Any, str]:
    """Limit this process's BLAS pools; returns (keep-alive handle, note)."""
    if threads <= 0:
        return None, "left as found"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None, (f"threadpoolctl not installed: could not limit to {threads} in this "
                      "process (set OPENBLAS_NUM_THREADS before starting to control it)")
    import scipy.linalg  # noqa: F401 - make scipy's own BLAS copy visible to the limit
    return threadpool_limits(limits=threads, user_api="blas"), f"limited to {threads}"


# ---------------------------------------------------------------------------------------------
# windows


def _excitation(kind: str):
    from payload_id.simulation import PaperBurst, Prbs

    if kind == "paper":
        return PaperBurst(period=5.0)  # the simulator's default: the 1.8 s burst every 5 s
    if kind == "prbs":
        return Prbs(amplitude=20.0, bit_time=0.01, seed=0)
    raise ValueError(kind)


def _record(sensors, kind: str, seconds: float):
    from payload_id.model import PAPER_PLANT, ManipulatorModel
    from payload_id.simulation import simulate

    return simulate(ManipulatorModel(PAPER_PLANT), sensors, _excitation(kind), seconds, DT)


def _windows(rec, seconds: float, noise: float, seeds: Sequence[int]):
    from payload_id.identification import Window
    from payload_id.simulation import add_noise

    n = int(round(seconds / DT))
    out = []
    for s in seeds:
        y, _ = add_noise(rec.y[:, :n], noise, s)
        out.append(Window(rec.t[:n], rec.tau[:n], y, rec.sensors.names))
    return out


def _config(sensors, method: str, **kw):
    from payload_id.identification import IdentifierConfig
    from payload_id.model import PAPER_PLANT

    return IdentifierConfig(PAPER_PLANT, sensors, method=method, **kw)


def _true_flexible_omegas() -> list[float]:
    from payload_id.model import PAPER_PLANT, ManipulatorModel

    return [float(w) for w in ManipulatorModel(PAPER_PLANT).natural_frequencies[1:]]


def _omega_errors(omegas: Sequence[float], truth: Sequence[float]) -> list[float | None]:
    """Relative error [%] of the identified frequency nearest to each true flexible one."""
    out: list[float | None] = []
    for w in truth:
        if not omegas:
            out.append(None)
            continue
        near = min(omegas, key=lambda o: abs(o - w))
        out.append(_num(100.0 * (near / w - 1.0)))
    return out


def _est_summary(est) -> dict[str, Any]:
    # paper chain: the identified oscillating modes; modal/ml: the model's modes at the estimate
    # (their notes say so), which is what those methods imply for the eigenvalues
    flex = [m.omega for m in est.modes if not m.rigid and (est.method != "paper" or not m.notes)]
    return {"status": est.status, "mass": float(est.mass), "inertia": float(est.inertia),
            "mass_err_pct": _pct(est.mass, TRUE_MASS),
            "inertia_err_pct": _pct(est.inertia, TRUE_INERTIA), "omegas": flex}


# ---------------------------------------------------------------------------------------------
# 1. identification latency


def _timed_methods(windows, configs: dict[str, Any], repeats: int) -> dict[str, dict[str, Any]]:
    """Round-robin timing of identify() per method; the windows are cycled through."""
    from payload_id.identification import identify

    counters = {k: 0 for k in configs}

    def call(name):
        def fn():
            w = windows[counters[name] % len(windows)]
            counters[name] += 1
            return identify(w, configs[name])
        return fn

    res = time_round_robin({k: call(k) for k in configs}, repeats)
    out = {}
    for name, r in res.items():
        last = r["results"][-1]
        row = {"time": r["stats"], "first_ms": r["first_ms"], **_est_summary(last),
               "statuses": sorted({e.status for e in r["results"]})}
        if name == "ml":
            row["ml_iterations"] = [int(e.quality.get("ml_iterations", -1))
                                    for e in r["results"]]
            refine = [e.quality.get("seconds", math.nan) - e.quality.get("modal_seconds", math.nan)
                      for e in r["results"]]
            refine = [x for x in refine if math.isfinite(x)]
            row["refine_only"] = _stats(refine)
        out[name] = row
    return out


def bench_latency(plan: Plan, log: _Log) -> dict[str, Any]:
    from payload_id.model import full_state_sensors, strain_gauge_sensors

    full = full_state_sensors(2)
    result: dict[str, Any] = {
        "setup": {"plant": "paper (Table 1), linear", "sensors": list(full.names),
                  "excitation": "tau = 50 sin(3.5 t) for 1.8 s of every 5 s, from rest",
                  "noise": plan.noise, "repeats": plan.repeats, "dt": DT}}
    rec = _record(full, "paper", max(plan.windows + plan.memory_windows))

    # -- window length
    rows = []
    for T in plan.windows:
        log(f"latency: window {T} s")
        wins = _windows(rec, T, plan.noise, [1])
        cfgs = {m: _config(full, m) for m in METHODS}
        rows.append({"window_s": T, "samples": wins[0].n_samples,
                     "methods": _timed_methods(wins, cfgs, plan.repeats)})
    result["window_length"] = rows
    result["cold_first_call_ms"] = {m: rows[0]["methods"][m]["first_ms"] for m in METHODS}

    # -- observer order p (paper chain; a single sinusoid is persistently exciting of order 2
    # only, so the sweep uses a PRBS window)
    prbs = _record(full, "prbs", 1.8)
    wins = _windows(prbs, 1.8, 0.0, [0])
    rows = []
    for p in plan.orders:
        log(f"latency: observer order p = {p}")
        res = _timed_methods(wins, {"paper": _config(full, "paper", observer_order=p)},
                             plan.repeats)
        rows.append({"p": p, "regressors": 1 * p * (1 + len(full)), **res["paper"]})
    result["observer_order"] = {"setup": {"excitation": "PRBS +-20 N m, 10 ms bits, 1.8 s",
                                          "noise": 0.0, "method": "paper"}, "rows": rows}

    # -- number of output channels: encoder + gyro + k strain gauges, and the full states
    sets = [(f"encoder+gyro+{k} strain", strain_gauge_sensors(
        tuple(float(x) for x in (np.linspace(0.1, 0.7, k) if k > 1 else [0.1])))) for k in
        plan.gauges]
    sets.append(("full states (theta, eta, rates)", full))
    rows = []
    for label, sensors in sorted(sets, key=lambda s: len(s[1])):
        log(f"latency: {len(sensors)} channels ({label})")
        r = _record(sensors, "paper", 1.8)
        wins = _windows(r, 1.8, plan.noise, [1])
        cfgs = {m: _config(sensors, m) for m in METHODS}
        rows.append({"channels": len(sensors), "sensors": label,
                     "methods": _timed_methods(wins, cfgs, plan.repeats)})
    result["channels"] = {"setup": {"window_s": 1.8, "noise": plan.noise}, "rows": rows}

    # -- peak memory (tracemalloc traces numpy's buffers; BLAS work space is not traced)
    from payload_id.identification import identify

    mem = []
    for T in plan.memory_windows:
        w = _windows(rec, T, plan.noise, [1])[0]
        row = {"window_s": T}
        for m in METHODS:
            cfg = _config(full, m)
            identify(w, cfg)  # caches warm
            tracemalloc.start()
            try:
                tracemalloc.reset_peak()
                base = tracemalloc.get_traced_memory()[0]
                identify(w, cfg)
                peak = tracemalloc.get_traced_memory()[1] - base
            finally:
                tracemalloc.stop()
            row[m] = round(peak / 2**20, 3)
        mem.append(row)
    result["peak_memory_mib"] = mem
    return result


# ---------------------------------------------------------------------------------------------
# 2. alternatives


def _payload_from_realization(a: np.ndarray, c: np.ndarray, model, cd, cv, ca
                              ) -> dict[str, Any]:
    """The paper chain's back end on someone else's realization: modes, then Eq. 47-54."""
    from payload_id.identification import extract_modes, payload_equations, solve_payload

    modes = extract_modes(a, c, DT, cd, cv, ca, 2.0)
    flex = [m for m in modes if not m.rigid and not m.notes]
    out = {"omegas": [m.omega for m in flex], "mass": math.nan, "inertia": math.nan}
    if flex:
        xi, d = zip(*[payload_equations(model, m.eigenvalue, m.psi) for m in flex])
        fit = solve_payload(np.vstack(xi), np.concatenate(d))
        out["mass"], out["inertia"] = fit.mass, fit.inertia
    return out


#: the rigid-mode frequency limit [rad/s] of both back ends on third-party realizations (the
#: IdentifierConfig default)
ALT_RIGID_FREQUENCY = 2.0
#: suffix of the third-party rows whose payload comes from the realization's frequencies
FREQUENCY_LS = " + frequency LS"


def _srim_name(horizon: int, frequency_ls: bool) -> str:
    """The report's name of an mdof SRIM (A,C) configuration with its back end."""
    return f"mdof SRIM h={horizon} (A,C)" + (FREQUENCY_LS if frequency_ls else "")


def _is_srim_ac(name: str) -> bool:
    """An SRIM configuration of the target comparison (A and C realized, either back end)."""
    return name.startswith("mdof SRIM") and "(A,C)" in name


class _Alternatives:
    """The third-party identifications, each ending in one of payload_id's two payload back ends.

    Every one gets the data scaled as the paper chain scales it (torque and each channel to unit
    RMS), and the realization is rescaled to physical units before the modal extraction. The
    mode-shape back end (:meth:`_payload`) is the paper chain's (Eq. 47-54 on A and C); the
    frequency back end (:meth:`frequency_payload`) is the fast method's (its mode bands and
    payload equations on the eigenvalues of A alone), which a realization whose mode shapes
    are off under noise needs as much as the fast method does."""

    def __init__(self, sensors):
        from payload_id.identification.robust import _omega_band, output_error_model
        from payload_id.model import PAPER_PLANT, ManipulatorModel

        self.model = ManipulatorModel(PAPER_PLANT)
        self.cd, self.cv, self.ca = sensors.output_matrices(self.model)
        self.oe_model = output_error_model(PAPER_PLANT, sensors, DT)
        self.bands = [_omega_band(self.oe_model, j, ALT_RIGID_FREQUENCY)
                      for j in range(1, self.oe_model.n_dof)]
        self.names = list(sensors.names)
        self.missing: dict[str, str] = {}
        try:
            self.mdof = importlib.import_module("mdof")
        except ImportError as exc:
            self.mdof = None
            self.missing["mdof"] = f"not installed ({exc}); {install_hint('bench')}"
        try:
            self.nfoursid = importlib.import_module("nfoursid.nfoursid")
            self.pd = importlib.import_module("pandas")
        except ImportError as exc:
            self.nfoursid = None
            self.missing["nfoursid"] = f"not installed ({exc}); {install_hint('bench')}"

    @staticmethod
    def _scaled(window):
        from payload_id.identification.pipeline import unit_rms

        u, ys, _, ysc = unit_rms(window.tau, window.y)
        return u, ys, ysc

    def _finish(self, a, c, ysc):
        return self._payload(a, np.asarray(c) * ysc[:, None])

    def _payload(self, a, c):
        return _payload_from_realization(np.asarray(a, float), np.asarray(c, float), self.model,
                                         self.cd, self.cv, self.ca)

    def frequency_payload(self, a) -> dict[str, Any]:
        """The fast method's payload from a realization's eigenvalues (steps 1 and 4 of
        :mod:`payload_id.identification.frequency`): each flexible mode's band takes the
        realized oscillating eigenvalue in it whose damping is nearest the model's, and the
        payload solves the frequency equations (equal weights; with two frequencies for the two
        unknowns the weights do not matter). Eigenvalues do not depend on the output scaling."""
        from payload_id.identification.frequency import (FrequencyMethodError, PayloadEquations,
                                                         assign_modes)

        lam = np.log(np.linalg.eigvals(np.asarray(a, float)).astype(complex)) / DT
        omegas = assign_modes(lam, self.bands, ALT_RIGID_FREQUENCY, math.pi / DT,
                              self.oe_model.zeta)
        out = {"omegas": sorted(omegas.values()), "mass": math.nan, "inertia": math.nan}
        try:
            theta, _, _ = PayloadEquations.build(self.oe_model, omegas,
                                                 {j: 1.0 for j in omegas}, None).solve()
        except (FrequencyMethodError, np.linalg.LinAlgError, ValueError):
            return out  # fewer than two frequencies, or no positive payload fits them
        out["mass"], out["inertia"] = float(theta[0]), float(theta[1])
        return out

    def mdof_system(self, window, frequency_ls: bool = False, **options):
        """mdof.system on the scaled window, then the mode-shape back end or, with
        ``frequency_ls``, the frequency back end."""
        u, ys, ysc = self._scaled(window)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            real = self.mdof.system(u, ys, dt=DT, **options)
        a, _, c, _ = real
        if frequency_ls:
            return self.frequency_payload(a)
        return self._finish(a, c, ysc)

    def n4sid(self, window, rows: int):
        u, ys, ysc = self._scaled(window)
        cols = ["tau"] + self.names
        df = self.pd.DataFrame(np.column_stack([u[0], ys.T]), columns=cols)
        n4 = self.nfoursid.NFourSID(df, output_columns=self.names, input_columns=["tau"],
                                    num_block_rows=rows)
        n4.subspace_identification()
        ss, _ = n4.system_identification(rank=6)
        return self._finish(ss.a, ss.c, ysc)


def _alt_methods(plan: Plan, alts: _Alternatives, full) -> dict[str, tuple[str, Callable]]:
    """name -> (parameters, fn(window) -> summary)."""
    from payload_id.identification import identify

    out: dict[str, tuple[str, Callable]] = {}
    for m in METHODS:
        cfg = _config(full, m)
        out[f"payload_id {m}"] = (
            {"paper": "OKID p = 1 (auto), ERA alpha = beta = 40, order 6",
             "modal": "defaults", "ml": "defaults (modal stage + ML)",
             "frequency": "defaults (subspace start h = 4, variable projection)"}[m],
            lambda w, cfg=cfg: _est_summary(identify(w, cfg)))
    if alts.mdof is not None:
        for h in plan.srim_horizons:
            out[_srim_name(h, False)] = (
                f"method='srim', horizon={h}, order=6, find='AC'; mode-shape back end",
                lambda w, h=h: alts.mdof_system(w, method="srim", horizon=h, order=6, find="AC"))
        for h in plan.srim_horizons:
            out[_srim_name(h, True)] = (
                f"method='srim', horizon={h}, order=6, find='AC'; frequency back end",
                lambda w, h=h: alts.mdof_system(w, True, method="srim", horizon=h, order=6,
                                                find="AC"))
        if plan.srim_full_horizon:
            h = plan.srim_full_horizon
            out[f"mdof SRIM h={h} (A,B,C,D)"] = (
                f"method='srim', horizon={h}, order=6, find='ABCD'",
                lambda w, h=h: alts.mdof_system(w, method="srim", horizon=h, order=6))
        if plan.okid_era:
            m_, no, nc = plan.okid_era
            out[f"mdof OKID-ERA m={m_}"] = (
                f"method='okid-era', m={m_}, horizon={no}, nc={nc}, order=6",
                lambda w: alts.mdof_system(w, method="okid-era", m=m_, horizon=no, nc=nc,
                                           order=6))
    if alts.nfoursid is not None:
        for i in plan.n4sid_rows:
            out[f"nfoursid N4SID i={i}"] = (f"num_block_rows={i}, rank=6",
                                            lambda w, i=i: alts.n4sid(w, i))
    return out


def _summarize_alt(results: list[dict[str, Any]], truth_w: list[float]) -> dict[str, Any]:
    me = [_pct(r["mass"], TRUE_MASS) for r in results]
    je = [_pct(r["inertia"], TRUE_INERTIA) for r in results]
    phys = [r for r in results if math.isfinite(r["mass"]) and math.isfinite(r["inertia"])
            and r["mass"] > 0 and r["inertia"] > 0]
    w_err = np.array([[abs(e) if e is not None else np.nan
                       for e in _omega_errors(r["omegas"], truth_w)] for r in results])

    def med_abs(v):
        a = [abs(x) for x in v if x is not None]
        return _num(float(np.median(a))) if a else None

    def max_abs(v):
        a = [abs(x) for x in v if x is not None]
        return _num(float(np.max(a))) if a else None

    # the worse of the two payload errors, per run; a non-physical estimate counts as infinite
    worst = [max(abs(a), abs(b)) if (a is not None and b is not None and r in phys) else math.inf
             for a, b, r in zip(me, je, results)]
    return {"runs": len(results), "physical": len(phys),
            "mass_err_pct_median_abs": med_abs(me), "inertia_err_pct_median_abs": med_abs(je),
            "mass_err_pct_max_abs": max_abs(me), "inertia_err_pct_max_abs": max_abs(je),
            "payload_err_pct_median": _num(float(np.median(worst))) if worst else None,
            "omega_err_pct_median_abs": [
                _num(float(np.nanmedian(w_err[:, j]))) if np.isfinite(w_err[:, j]).any() else None
                for j in range(w_err.shape[1])],
            "last": {"mass": _num(results[-1]["mass"]), "inertia": _num(results[-1]["inertia"]),
                     "omegas": [round(float(w), 4) for w in results[-1]["omegas"]][:8]}}


def _mdof_markov_check(alts: _Alternatives, full) -> dict[str, Any] | None:
    """mdof's OKID Markov parameters against the true ones (noise-free PRBS, linear plant)."""
    if alts.mdof is None:
        return None
    from payload_id.identification import okid
    from payload_id.model import PAPER_PLANT, ManipulatorModel, discrete_state_space

    rec = _record(full, "prbs", 1.8)
    true = discrete_state_space(ManipulatorModel(PAPER_PLANT), full, DT).markov_parameters(12)
    markov = importlib.import_module("mdof.markov")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = np.moveaxis(markov.okid(rec.tau[None, :], rec.y, m=20), 2, 0)
    ours = okid(rec.tau[None, :], rec.y, 10, 12, direct_feedthrough=True).markov

    def rel(est):
        return [_num(float(np.linalg.norm(est[k] - true[k]) / np.linalg.norm(true[k])))
                for k in range(1, 8)]

    return {"setup": "noise-free PRBS window, 1.8 s; mdof markov.okid(m=20) vs payload_id okid "
                     "(p = 10); relative error of Y_1..Y_7",
            "mdof": rel(h), "payload_id": rel(ours)}


def bench_alternatives(plan: Plan, log: _Log) -> dict[str, Any]:
    from payload_id.model import full_state_sensors

    full = full_state_sensors(2)
    alts = _Alternatives(full)
    methods = _alt_methods(plan, alts, full)
    truth_w = _true_flexible_omegas()
    conditions = []
    for kind in plan.alt_excitations:
        rec = _record(full, kind, 1.8)
        for noise in plan.alt_noise:
            log(f"alternatives: {kind} excitation, noise {noise:g}")
            seeds = [0] if noise == 0 else list(range(1, plan.alt_seeds + 1))
            wins = _windows(rec, 1.8, noise, seeds)
            # every seed timed equally often (a seed that costs more must not weigh more)
            reps = -(-plan.repeats // len(seeds)) * len(seeds)
            calls = {}
            counters = {k: 0 for k in methods}
            for name, (_, fn) in methods.items():
                def call(name=name, fn=fn):
                    w = wins[counters[name] % len(wins)]
                    counters[name] += 1
                    try:
                        return fn(w)
                    except Exception as exc:  # noqa: BLE001 - a failing tool is a result
                        return {"mass": math.nan, "inertia": math.nan, "omegas": [],
                                "error": f"{type(exc).__name__}: {exc}"}
                calls[name] = call
            timed = time_round_robin(calls, reps)
            rows = {}
            for name, r in timed.items():
                # accuracy over distinct noise realisations only
                res = r["results"][:len(seeds)]
                row = {"params": methods[name][0], "time": r["stats"], "first_ms": r["first_ms"],
                       **_summarize_alt(res, truth_w)}
                errs = [x.get("error") for x in res if x.get("error")]
                if errs:
                    row["error"] = errs[0]
                rows[name] = row
            conditions.append({"excitation": kind, "noise": noise, "seeds": len(seeds),
                               "repeats": reps, "methods": rows})
    out: dict[str, Any] = {
        "setup": {"window_s": 1.8, "sensors": list(full.names),
                  "true_omegas": truth_w, "truth": [TRUE_MASS, TRUE_INERTIA],
                  "back_end": "extract_modes(A, C) -> payload_equations -> solve_payload "
                              "(the paper chain's mode-shape least squares, all non-rigid "
                              "oscillating modes)",
                  "frequency_back_end": f"rows '{FREQUENCY_LS.strip()}': the eigenvalues of A -> "
                                        "the fast method's mode bands (assign_modes) -> its "
                                        "payload equations (PayloadEquations.solve, equal "
                                        "weights, no rigid inertia)",
                  "scaling": "torque and every channel scaled to unit RMS before the "
                             "realization (as the paper chain does), C rescaled after"},
        "conditions": conditions, "missing": alts.missing}
    if plan.mdof_defaults and alts.mdof is not None:
        log("alternatives: mdof SRIM with its defaults (one call)")
        w = _windows(_record(full, "paper", 1.8), 1.8, 0.0, [0])[0]
        t0 = time.perf_counter()
        res = alts.mdof_system(w)  # method srim, horizon min(300, nt), order 20, find ABCD
        el = time.perf_counter() - t0
        out["mdof_defaults"] = {"params": "mdof.system(u, y, dt) defaults: method='srim', "
                                          "horizon=300, order=20, find='ABCD'",
                                "window": "paper, noise-free", "seconds": el,
                                **_summarize_alt([res], truth_w)}
    out["mdof_markov_check"] = _mdof_markov_check(alts, full)
    out["srim_comparison"] = _srim_verdict(conditions)
    if alts.mdof is not None and plan.srim_horizons:
        configs = {_srim_name(h, f): (h, f) for h in plan.srim_horizons for f in (False, True)}

        def fastest(noise):  # the fastest SRIM configuration on the paper window at this noise
            c = next(c for c in conditions if c["excitation"] == "paper" and c["noise"] == noise)
            return configs[min((k for k in c["methods"] if k in configs),
                               key=lambda k: c["methods"][k]["time"]["median_ms"])]

        log("alternatives: where the time goes (paper excitation, noise-free)")
        try:
            out["split"] = _time_split(plan, alts, full, *fastest(0.0))
        except Exception as exc:  # noqa: BLE001 - a failing tool is a result, keep the rest
            out["split"] = {"error": f"{type(exc).__name__}: {exc}"}
        log("alternatives: where the fast method's time goes (paper excitation, highest noise)")
        try:
            noise = max(plan.alt_noise)
            out["frequency_split"] = _frequency_split(plan, alts, full, *fastest(noise), noise)
        except Exception as exc:  # noqa: BLE001 - a failing tool is a result, keep the rest
            out["frequency_split"] = {"error": f"{type(exc).__name__}: {exc}"}
    return out


SMALL_HANKEL = (5, 8)   # (alpha, beta) of the small-Hankel variant in the 3x budget split


def _time_split(plan: Plan, alts: _Alternatives, full, horizon: int,
                frequency_ls: bool) -> dict[str, Any]:
    """What a 3x speed-up over SRIM would have to fit into, measured on one noise-free paper
    window, round-robin: SRIM's realization alone (``horizon``: the fastest configuration of
    the tables on this window, with the frequency back end when ``frequency_ls``), the
    mode-shape back end alone (on SRIM's realization: the same 6-state A, C as ours), the
    frequency back end alone, SRIM's configuration whole, the whole paper chain, its two
    factorizations as implemented (numpy's SVD-based least squares for OKID, Eq. 26; the thin
    SVD of the block Hankel matrix for ERA, Eq. 31) on this window's own matrices, and the chain
    with a small Hankel matrix (:data:`SMALL_HANKEL`), with its noise-free mass error and status.
    ``needed_ms`` = SRIM's configuration / 3; ``left_ms`` = what would remain of it for our
    validation, OKID and ERA once the mode-shape back end (which the paper chain pays) is paid;
    ``floor_ms`` = that back end + the two factorizations (what this implementation of the chain
    cannot go below without replacing them)."""
    from payload_id.identification import identify
    from payload_id.identification.era import hankel
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.okid import observer_regressor
    from payload_id.identification.pipeline import realize
    from payload_id.model import PAPER_PLANT

    w = _windows(_record(full, "paper", 1.8), 1.8, 0.0, [0])[0]
    cfg = _config(full, "paper")
    # the chain's own scaled data and Markov parameters (pipeline.realize, as identify runs it);
    # SRIM gets the same unit-RMS data (pipeline.unit_rms, as _Alternatives._scaled)
    front = realize(w, cfg, Estimate())
    if front is None:
        raise RuntimeError("the paper chain cannot realize the noise-free benchmark window")
    u, ys, ysc = front.u, front.ys, front.y_scale
    options = {"method": "srim", "horizon": horizon, "order": 6, "find": "AC"}

    def srim_realization():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return alts.mdof.system(u, ys, dt=DT, **options)

    a, _, c, _ = srim_realization()
    p, df = front.okid.observer_order, cfg.direct_feedthrough
    regressor = observer_regressor(u, ys, p, df).T
    target = ys[:, p:].T
    h0 = hankel(front.okid.markov, cfg.era_alpha, cfg.era_beta)
    # a smaller Hankel matrix also shrinks the SVD (the paper's 5 x 5, widened to beta = 8 so
    # that the model order and the gap above it exist with one input)
    small = cfg.replace(era_alpha=SMALL_HANKEL[0], era_beta=SMALL_HANKEL[1])
    chains = {}
    for name, cf in (("paper_chain", cfg), ("paper_chain_small_hankel", small)):
        est = identify(w, cf)
        chains[name] = {"status": est.status, "reasons": list(est.reasons),
                        "mass_err_pct": _pct(est.mass, PAPER_PLANT.payload_mass)}
    timed = time_round_robin({
        "srim_realization": srim_realization,
        "back_end": lambda: alts._finish(a, c, ysc),
        "frequency_back_end": lambda: alts.frequency_payload(a),
        "srim_total": lambda: alts.mdof_system(w, frequency_ls, **options),
        "paper_chain": lambda: identify(w, cfg),
        "okid_least_squares": lambda: np.linalg.lstsq(regressor, target, rcond=None),
        "era_svd": lambda: np.linalg.svd(h0, full_matrices=False),
        "paper_chain_small_hankel": lambda: identify(w, small)}, max(plan.repeats, 15))
    med = {k: v["stats"]["median_ms"] for k, v in timed.items()}
    needed = med["srim_total"] / TARGET_SRIM_SPEEDUP
    floor = med["back_end"] + med["okid_least_squares"] + med["era_svd"]
    return {"srim": _srim_name(horizon, frequency_ls), "window": "paper, noise 0",
            "time": {k: v["stats"] for k, v in timed.items()},
            "era": [cfg.era_alpha, cfg.era_beta], "model_order": cfg.expected_order,
            "hankel_shape": list(h0.shape), "regressor_shape": list(regressor.shape),
            "needed_ms": needed, "left_ms": needed - med["back_end"],
            "floor_ms": floor, "small_hankel": list(SMALL_HANKEL), "chains": chains}


def _frequency_split(plan: Plan, alts: _Alternatives, full, horizon: int, frequency_ls: bool,
                     noise: float) -> dict[str, Any]:
    """Where the fast method's time goes on the paper window at ``noise`` (seed 1), round-robin
    with SRIM (``horizon``, ``frequency_ls``: the fastest configuration of the tables on that
    window) and its back end on the same window: the whole method, its window checks,
    the subspace start, one variable-projection pass from the start (with the window's basis set
    up, as the first pass does), the payload solve and the forced-response test at the method's
    own result. ``needed_ms`` = SRIM's round-robin time / 3; ``floor_ms`` = the window checks,
    the start and one pass back to back (what any window costs before the pass that confirms
    the frequencies); ``passes`` = the passes the method ran on this window."""
    from payload_id.identification import identify
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.frequency import (PayloadEquations, WindowBasis,
                                                     fit_frequencies, forced_response_test,
                                                     frequency_stage, subspace_eigenvalues)
    from payload_id.identification.pipeline import check_window
    from payload_id.identification.robust import output_error_model

    w = _windows(_record(full, "paper", 1.8), 1.8, noise, [1])[0]
    cfg = _config(full, "frequency")
    model = output_error_model(cfg.plant, cfg.sensors, DT)
    u, y = w.tau, w.y
    order = 2 * model.n_dof
    res = frequency_stage(model, u, y, cfg.rigid_frequency)
    started = res.started
    last = WindowBasis(model, u, model.n_dof - 1)
    last.columns([res.fit.basis_omegas[j] for j in sorted(res.fit.basis_omegas)])
    options = {"method": "srim", "horizon": horizon, "order": 6, "find": "AC"}
    calls = {
        "srim_total": lambda: alts.mdof_system(w, frequency_ls, **options),
        "frequency": lambda: identify(w, cfg),
        "window_checks": lambda: check_window(w, cfg, Estimate(method="frequency"),
                                              observer=False),
        "subspace_start": lambda: subspace_eigenvalues(u, y, DT, order),
        "one_pass": lambda: fit_frequencies(WindowBasis(model, u, model.n_dof - 1), y, started),
        "payload_solve": lambda: PayloadEquations.build(model, res.fit.omegas, res.fit.sd,
                                                        res.fit.kappa).solve(),
        "forced_response_test": lambda: forced_response_test(last, y, res.fit, res.theta,
                                                             res.covariance)}
    reps = max(plan.repeats, 15)
    mixed = time_round_robin(calls, reps)
    # each call back to back with itself: warm caches, so the parts add up to the whole
    alone = {k: time_round_robin({k: fn}, reps)[k] for k, fn in calls.items()}
    bb = {k: v["stats"]["median_ms"] for k, v in alone.items()}
    return {"srim": _srim_name(horizon, frequency_ls), "window": f"paper, noise {noise:g}, seed 1",
            "round_robin": {k: v["stats"] for k, v in mixed.items()},
            "back_to_back": {k: v["stats"] for k, v in alone.items()}, "passes": res.passes,
            "needed_ms": mixed["srim_total"]["stats"]["median_ms"] / TARGET_SRIM_SPEEDUP,
            "floor_ms": bb["window_checks"] + bb["subspace_start"] + bb["one_pass"]}


def _live_verdict(rep: dict[str, Any]) -> str:
    """yes / to rounding (another numerical stack than the bag's) / no (replay section)."""
    if rep.get("live_verdict") == "rounding":
        return (f"to rounding ({_f(rep['live_max_rel_diff'])} relative: another numerical "
                "stack or payload_id than the one that made the bag)")
    return _f(rep["equal_to_live"])


def _frequency_split_lines(fs: dict[str, Any] | None) -> list[str]:
    """The report's paragraph on where the fast method's time goes (:func:`_frequency_split`)."""
    if not fs:
        return []
    if "error" in fs:
        return [f"The split of the fast method's time failed: {fs['error']}.", ""]
    rr, bb = fs["round_robin"], fs["back_to_back"]
    med = {k: v["median_ms"] for k, v in bb.items()}
    n, floor = fs["passes"], fs["floor_ms"]
    parts = floor + (n - 1) * med["one_pass"] + med["payload_solve"] \
        + med["forced_response_test"]
    verdict = "more than" if floor > fs["needed_ms"] else "within"
    rows = [[f"{fs['srim']}, realization and its back end (the reference)"],
            [f"payload_id frequency, the whole method ({n} variable-projection passes here)"],
            ["of it: the window checks"], ["of it: the subspace start"],
            ["of it: one variable-projection pass (columns, projections, Fisher information)"],
            ["of it: the payload solve (characteristic equations, Gauss-Newton)"],
            ["of it: the forced-response test"]]
    keys = ["srim_total", "frequency", "window_checks", "subspace_start", "one_pass",
            "payload_solve", "forced_response_test"]
    for row, key in zip(rows, keys):
        row += [_ms(rr[key]), _ms(bb[key])]
    slower = sum(rr[k]["median_ms"] > bb[k]["median_ms"] for k in keys)
    if slower == len(keys):
        mixed = ("round-robin every part is slower (caches shared with the other calls), and "
                 "the comparison with SRIM above uses that")
    else:
        mixed = (f"round-robin {slower} of the {len(keys)} parts are slower than back to back, "
                 "and the comparison with SRIM above uses the round-robin times")
    then = ("before the second pass that settles the frequencies, the payload and the checks"
            if n >= 2 else "before the payload and the checks")
    L = [f"**Where the fast method's time goes** ({fs['window']}; {rr['frequency']['n']} timed "
         "calls each, all parts round-robin with SRIM as in the tables above, and each part "
         "back to back with itself):", ""]
    L += _table(["part", "round-robin", "back to back"], rows)
    L += ["", f"3x faster than {fs['srim']} on this window means the fast method in "
              f"{_f(fs['needed_ms'])} ms (SRIM's round-robin time / 3). Even back to back, with "
              f"warm caches, the window checks, the start and a single pass take {_f(floor)} ms: "
              f"{verdict} that budget {then}. With {n} pass(es) the parts add up to "
              f"{_f(parts)} ms of the whole method's {_f(med['frequency'])} ms back to back (the "
              "rest: the consistency check between the passes, the rigid inertia, the model's "
              f"modes at the estimate and the estimate's bookkeeping); {mixed}.", ""]
    return L


def _chain_text(chain: dict[str, Any]) -> str:
    """'status, noise-free mass error x %' of a paper-chain variant in the 3x split."""
    err = chain["mass_err_pct"]
    text = f"{chain['status']}, noise-free mass error " + ("-" if err is None else f"{_f(err)} %")
    return text + (f" ({chain['reasons'][0]})" if chain["status"] != "OK" and chain["reasons"]
                   else "")


def _noisy_srim_text(sv: dict[str, Any] | None) -> str:
    """What the noisy conditions of the SRIM comparison say about accuracy, from its rows."""
    rows = [r for r in (sv or {}).get("rows", []) if r.get("noise")]
    if not rows:
        return ""
    reached = [r for r in rows if r.get("srim_as_accurate")]
    if not reached:
        return ("Under noise no SRIM (A,C) configuration reaches the accuracy of the fastest "
                "payload_id method that is at least as accurate as SRIM, in any noisy condition "
                "(tables above), so there the target is the time ratio to the fastest SRIM "
                "configuration alone (the target row).")
    return ("Under noise an SRIM (A,C) configuration is as accurate as the fastest payload_id "
            "method at least as accurate as SRIM in " + ", ".join(
                f"{r['excitation']}, noise {r['noise']:g}" for r in reached) + " (tables above).")


def _err_text(e: Any) -> str:
    """A payload error [%] for the SRIM comparison (None: no physical estimate)."""
    if e is None:
        return "no physical estimate"
    return f"{_f(e)} %" + (" (rounding level)" if e < 100 * EQUAL_ERROR_FLOOR else "")


def _none_as_accurate(r: dict[str, Any]) -> str:
    if r.get("srim_most_accurate_err_pct") is None:
        return "no SRIM (A,C) configuration gives a physical estimate"
    return (f"no SRIM (A,C) configuration reaches its accuracy (most accurate "
            f"{r.get('srim_most_accurate')}: {_err_text(r.get('srim_most_accurate_err_pct'))})")


def _srim_verdict(conditions: list[dict[str, Any]]) -> dict[str, Any]:
    """Per condition, the payload_id methods against the SRIM (A,C) configurations, two ways:

    A. against the *fastest* SRIM configuration: ours = the fastest payload_id method whose
       payload error is equal or smaller (physical estimate); ratio t_SRIM / t_ours;
    B. against the *cheapest SRIM configuration as accurate as ours*: for the same ours, the
       fastest SRIM configuration whose error is equal or smaller than ours (none: said so).

    Errors below ``EQUAL_ERROR_FLOOR`` count as equal (both at rounding level). The target
    (strict reading) is met in a condition when ours is >= 3x faster than the SRIM
    configuration compared *and* at least as accurate: in A by construction of ours, in B only
    when the two errors are equal. The target is met when A is met in every condition (the
    fastest SRIM configuration is the hardest to be 3x faster than)."""
    rows = []
    floor = 100 * EQUAL_ERROR_FLOOR  # errors below this are rounding: equal

    def err(v):  # for comparisons
        e = v.get("payload_err_pct_median")
        return math.inf if e is None else max(e, floor)

    def raw(v):  # for the report (None: no physical estimate)
        return _num(v.get("payload_err_pct_median"))

    def ms(v):
        return v["time"]["median_ms"]

    for c in conditions:
        methods = c["methods"]
        srim = [(k, v) for k, v in methods.items() if _is_srim_ac(k)]
        ours_all = [(k, v) for k, v in methods.items() if k.startswith("payload_id")]
        if not srim or not ours_all:
            continue
        fast_k, fast_v = min(srim, key=lambda kv: ms(kv[1]))
        full_k = next((k for k in methods if k.startswith("mdof SRIM") and "(A,B,C,D)" in k),
                      None)
        row: dict[str, Any] = {
            "excitation": c["excitation"], "noise": c["noise"],
            "srim_fastest": fast_k, "srim_fastest_ms": ms(fast_v),
            "srim_fastest_err_pct": raw(fast_v),
            "srim_full": full_k, "srim_full_ms": ms(methods[full_k]) if full_k else None}
        # A: the fastest of ours that is at least as accurate as the fastest SRIM
        fit = [(k, v) for k, v in ours_all if math.isfinite(err(v)) and err(v) <= err(fast_v)]
        if fit:
            k, v = min(fit, key=lambda kv: ms(kv[1]))
            row.update({"ours": k, "ours_ms": ms(v), "ours_err_pct": raw(v),
                        "speedup_vs_fastest": ms(fast_v) / ms(v),
                        "speedup_vs_full": ms(methods[full_k]) / ms(v) if full_k else None})
        else:
            # none of ours is as accurate: report the most accurate one beside it
            k, v = min(ours_all, key=lambda kv: (err(kv[1]), ms(kv[1])))
            row.update({"ours": None, "ours_best": k, "ours_ms": ms(v),
                        "ours_err_pct": raw(v), "speedup_vs_fastest": None,
                        "speedup_vs_full": None})
        row["met_vs_fastest"] = bool(row["speedup_vs_fastest"] is not None
                                     and row["speedup_vs_fastest"] >= TARGET_SRIM_SPEEDUP)
        # B: the cheapest SRIM configuration as accurate as ours (ours: A's choice, else the
        # most accurate payload_id method)
        ours_k = row["ours"] or row["ours_best"]
        ours_v = methods[ours_k]
        as_good = [(k2, v2) for k2, v2 in srim if err(v2) <= err(ours_v)]
        if as_good:
            k2, v2 = min(as_good, key=lambda kv: ms(kv[1]))
            ratio = ms(v2) / ms(ours_v)
            row.update({"srim_as_accurate": k2, "srim_as_accurate_ms": ms(v2),
                        "srim_as_accurate_err_pct": raw(v2),
                        "speedup_vs_as_accurate": ratio,
                        "met_vs_as_accurate": bool(ratio >= TARGET_SRIM_SPEEDUP
                                                   and err(ours_v) <= err(v2))})
        else:
            row.update({"srim_as_accurate": None, "srim_as_accurate_ms": None,
                        "speedup_vs_as_accurate": None, "met_vs_as_accurate": None})
        # C: against the most accurate SRIM configuration (what SRIM's best accuracy costs)
        best_k, best_v = min(srim, key=lambda kv: (err(kv[1]), ms(kv[1])))
        row.update({"srim_most_accurate": best_k, "srim_most_accurate_ms": ms(best_v),
                    "srim_most_accurate_err_pct": raw(best_v),
                    "speedup_vs_most_accurate": ms(best_v) / ms(ours_v),
                    "as_accurate_as_most_accurate": bool(err(ours_v) <= err(best_v))})
        row["met"] = row["met_vs_fastest"]
        rows.append(row)
    return {"rule": f"per condition, against the fastest mdof SRIM (A,C) configuration: the "
                    f"fastest payload_id method with a physical estimate and an equal or smaller "
                    f"payload error (payload error = the worse of mass and inertia, median over "
                    f"the seeds; errors below {100 * EQUAL_ERROR_FLOOR:g} % count as equal; no "
                    f"physical estimate = infinite), ratio t_SRIM / t_ours; beside it, the "
                    f"cheapest SRIM (A,C) configuration whose error is equal to or smaller than "
                    f"that method's (or: none reaches it); and the ratio to the most accurate "
                    f"SRIM (A,C) configuration (what SRIM's best accuracy costs). Met (strict) "
                    f"when t_SRIM / t_ours >= {TARGET_SRIM_SPEEDUP:g} against the fastest SRIM "
                    f"configuration, at equal or better accuracy, in every condition",
            "rows": rows, "met": bool(rows) and all(r["met"] for r in rows)}


# ---------------------------------------------------------------------------------------------
# 3. streaming


def _params_file() -> Path:
    from payload_id.config import DEFAULT_MSG_CONFIG, find_msg_config

    return find_msg_config(DEFAULT_MSG_CONFIG)


def _node_params(node: str, **overrides: Any) -> dict[str, Any]:
    from payload_id.config import load_params_file

    raw = load_params_file(_params_file(), node)
    raw.update(overrides)
    return raw


def _per_call_us(fn: Callable[[], Any], n: int) -> float:
    gc.collect()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def bench_step_costs(plan: Plan, log: _Log) -> dict[str, Any]:
    """Simulator and identifier per-sample costs in this process, no transport."""
    from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors
    from payload_id.simulation.plant import Plant

    full = full_state_sensors(2)
    model = ManipulatorModel(PAPER_PLANT)
    n = plan.sim_steps
    out: dict[str, Any] = {"steps": n}
    for linear in (True, False):
        tag = "linear" if linear else "nonlinear"
        log(f"streaming: simulator step cost ({tag})")
        plant = Plant(model, full, DT, linear=linear)
        tau = iter(50.0 * np.sin(3.5 * DT * np.arange(10 * n)))
        out[f"plant_step_us_{tag}"] = _per_call_us(lambda: plant.step(next(tau)), n)
        try:
            from payload_id.nodes.simulator import SimulatorNode

            node = SimulatorNode(_node_params("simulator", linear=linear, noise_level=0.05))
            out[f"node_step_us_{tag}"] = _per_call_us(node.step, n)
        except Exception as exc:  # noqa: BLE001 - the node API may be changing
            out[f"node_step_us_{tag}"] = None
            out.setdefault("notes", []).append(f"SimulatorNode.step: {type(exc).__name__}: {exc}")
    # ROS 2 message conversion of one step's three publications (the DDS runtime's path)
    try:
        from payload_id.nodes.simulator import SimulatorNode
        from payload_id.nodes.samples import TOPIC_TYPES
        from payload_id.ros import convert

        family = convert.cyclonedds_family()
        node = SimulatorNode(_node_params("simulator", linear=True))
        pubs = [node.step() for _ in range(n)]
        it = iter(pubs)

        def conv():
            for p in next(it):
                convert.to_message(TOPIC_TYPES[p.topic], p.sample, family)
        out["to_message_us_per_step"] = _per_call_us(conv, n)
    except Exception as exc:  # noqa: BLE001 - cyclonedds missing or the API changed
        out["to_message_us_per_step"] = None
        out.setdefault("notes", []).append(f"message conversion: {type(exc).__name__}: {exc}")
    # identifier node logic per paired sample, identify() included (background off)
    try:
        from payload_id.nodes.identifier import IdentifierNode
        from payload_id.nodes.simulator import SimulatorNode

        secs = max(plan.node_seconds, 0.2)
        sim = SimulatorNode(_node_params("simulator", linear=True, noise_level=0.05))
        msgs = []
        for _ in range(int(round(secs / DT))):
            msgs.extend(p for p in sim.step() if p.topic in ("joint_states", "link_states"))
        log(f"streaming: identifier node logic on {secs:g} s of samples")
        node = IdentifierNode(_node_params("identifier", background=False,
                                           **{"identification.method": plan.dds_method}))
        gc.collect()
        t0 = time.process_time()
        w0 = time.perf_counter()
        for p in msgs:
            node.on_state(p.topic, p.sample)
        node.flush()
        cpu = time.process_time() - t0
        wall = time.perf_counter() - w0
        c = node.counters
        out["identifier_node"] = {"seconds_of_data": secs, "samples": len(msgs) // 2,
                                  "windows": c.windows, "cpu_s": cpu, "wall_s": wall,
                                  "us_per_paired_sample": cpu / max(1, len(msgs) // 2) * 1e6,
                                  "cpu_share_at_1khz": cpu / secs,
                                  "method": plan.dds_method}
    except Exception as exc:  # noqa: BLE001
        out["identifier_node"] = None
        out.setdefault("notes", []).append(f"IdentifierNode: {type(exc).__name__}: {exc}")
    return out


_LOG_STAMP = re.compile(r"^\[(\w+)\] \[(\d+(?:\.\d+)?)\] \[[^\]]*\]: (.*)$")


def _log_events(path: Path) -> list[tuple[float, str]]:
    out = []
    try:
        for line in path.read_text(errors="replace").splitlines():
            m = _LOG_STAMP.match(line)
            if m:
                out.append((float(m.group(2)), m.group(3)))
    except OSError:
        pass
    return out


_HOLD_S = 0.05  # burst_hold [s of message time] of the shipped configuration


def _busy_intervals(diags: list[tuple[float, Any]], start: float, rate: float
                    ) -> list[tuple[float, float]]:
    """Wall-time intervals in which the identifier ran identify() (from its diagnostics)."""
    out = []
    for _, d in diags:
        v = dict(d.values)
        if "latency_ms" in v and "window_end" in v and "final" not in v:
            try:
                trig = start + (float(v["window_end"]) + _HOLD_S) / DT / rate
                out.append((trig, trig + float(v["latency_ms"]) / 1e3))
            except ValueError:
                continue
    return sorted(out)


def _free_interval(start: float, stop: float, busy: list[tuple[float, float]],
                   margin: float = 0.1, shortest: float = 1.0) -> tuple[float, float] | None:
    """The longest part of [start, stop] outside ``busy``, shrunk by ``margin`` at both ends."""
    best, t = None, start
    for a, b in busy + [(stop, stop)]:
        if a > t and (best is None or a - t > best[1] - best[0]):
            best = (t, min(a, stop))
        t = max(t, b)
    if best is None or best[1] - best[0] - 2 * margin < shortest:
        return None
    return best[0] + margin, best[1] - margin


def dds_run(rtf: float, duration: float, method: str, noise: float, blas: int, workdir: Path,
            domain: int, log: _Log) -> dict[str, Any]:
    """One simulator + identifier pair over the built-in DDS runtime; see the module doc."""
    env = node_env(domain, blas_threads=blas)
    workdir.mkdir(parents=True, exist_ok=True)
    id_log, sim_log = workdir / f"identifier_rtf{rtf:g}.log", workdir / f"simulator_rtf{rtf:g}.log"
    series: list[tuple[float, float | None, float | None]] = []
    result: dict[str, Any] = {"real_time_factor": rtf, "simulated_s": duration,
                              "nominal_rate_hz": 1000.0 * rtf if rtf > 0 else None,
                              "method": method, "noise": noise, "domain": domain}

    def idle(pair: NodePair) -> None:
        # idle: the identifier finished importing and waits for samples
        ident, monitor = pair.identifier, pair.monitor
        t_launch = time.monotonic()
        hist: list[tuple[float, float]] = []
        while time.monotonic() - t_launch < 40:
            monitor.spin_once(0.1)
            cpu = cpu_seconds(ident.pid)
            if ident.poll() is not None or cpu is None:
                raise RuntimeError(f"identifier exited early: {id_log.read_text()[-2000:]}")
            hist.append((time.monotonic(), cpu))
            old = [h for h in hist if h[0] <= hist[-1][0] - 1.0]
            if time.monotonic() - t_launch > 1.5 and old and hist[-1][1] - old[-1][1] <= 0.02:
                break
        c0, w0 = cpu_seconds(ident.pid), time.monotonic()
        while time.monotonic() - w0 < 1.0:
            monitor.spin_once(0.1)
        c1, w1 = cpu_seconds(ident.pid), time.monotonic()
        result["identifier_idle_share"] = (c1 - c0) / (w1 - w0)

    def sample(pair: NodePair, phase: str) -> None:
        series.append((time.time(), cpu_seconds(pair.identifier.pid),
                       cpu_seconds(pair.simulator.pid) if phase == "run" else None))

    pair = run_node_pair(
        NodePair(), domain=domain, env=env, params_file=_params_file(),
        identifier_args=["-p", f"identification.method:={method}", "--log-level", "info"],
        simulator_args=[
            "-p", "linear:=true", "-p", f"duration:={float(duration)}",
            "-p", f"real_time_factor:={float(rtf)}", "-p", f"noise_level:={float(noise)}",
            "-p", "seed:=1", "-p", "wait_for_subscribers:=1", "--log-level", "info"],
        identifier_log=id_log, simulator_log=sim_log, monitor_name="bench_monitor",
        run_limit_s=40 + (duration / rtf if rtf > 0 else 120), after_identifier=idle,
        on_tick=sample, spin_s=0.02, drain_s=1.0, drain_spin_s=0.02)
    if not pair.simulator_finished:
        result["notes"] = ["the simulator did not finish in time; stopped"]
    estimates, diags = pair.estimates, pair.diags

    # -- the simulator's own account: when it started stepping and how many steps it made
    events = _log_events(sim_log)
    start = next((t for t, msg in events if SIMULATION_STARTS in msg), None)
    stop_ev = next(((t, msg) for t, msg in events if "stopped after" in msg), None)
    steps = simulator_stop(stop_ev[1])[0] if stop_ev else None
    result["steps"] = steps
    final = pair.finals()
    counters = final[-1] if final else {}
    result["final_counters"] = {k: v for k, v in counters.items()
                                if k not in ("final",) and not k.startswith("x0")}
    ints = {k: int(v) for k, v in counters.items() if re.fullmatch(r"-?\d+", str(v))}
    if steps is not None and "paired" in ints:
        result["dropped_samples"] = steps - ints["paired"]
        result["lost_in_transport"] = {t: steps - ints[f"received_{t}"]
                                       for t in ("joint", "link") if f"received_{t}" in ints}
    result["counters_nonzero"] = {k: ints[k] for k in (
        "gaps", "missing_samples", "unpaired", "rejected", "duplicates", "out_of_order",
        "nonfinite", "dropped_windows", "errors", "pending") if ints.get(k)}
    if start is None or stop_ev is None or not steps:
        result["notes"] = result.get("notes", []) + [
            "the simulator log has no start/stop line: rates, CPU share and latency not measured"]
        return result
    wall = stop_ev[0] - start
    rate = steps / wall
    result.update({"wall_s": wall, "achieved_rate_hz": rate})
    ts = np.array([s[0] for s in series])
    ident_cpu = np.array([np.nan if s[1] is None else s[1] for s in series])
    ok = np.isfinite(ident_cpu)
    if ok.sum() >= 2:
        a, b = np.interp([start, stop_ev[0]], ts[ok], ident_cpu[ok])
        result["identifier_cpu_share"] = (b - a) / wall
        result["identifier_us_per_sample"] = (b - a) / steps * 1e6
        # ingest alone: the longest stretch without an identification running (trigger =
        # window end + burst_hold, mapped to wall time; busy for its latency_ms)
        free = _free_interval(start, stop_ev[0], _busy_intervals(diags, start, rate))
        if free is not None:
            a, b = np.interp(free, ts[ok], ident_cpu[ok])
            result["identifier_cpu_share_ingest_only"] = (b - a) / (free[1] - free[0])
            result["ingest_only_interval_s"] = free[1] - free[0]
    sim_cpu = np.array([np.nan if s[2] is None else s[2] for s in series])
    ok = np.isfinite(sim_cpu) & (ts <= stop_ev[0])
    if ok.sum() >= 2:
        a = np.interp(start, ts[ok], sim_cpu[ok])
        result["simulator_cpu_share"] = (sim_cpu[ok][-1] - a) / (ts[ok][-1] - start)
    # -- latency: the window-end sample k was published at about start + k / rate
    hold = _HOLD_S
    lat, after, flushed = [], [], 0
    for recv, stamp, _, _ in estimates:
        if recv > stop_ev[0] + 0.5:
            # published by the identifier's shutdown flush, not while streaming: a result that
            # is ready after the last sample goes out only with the next sample or at shutdown
            flushed += 1
            continue
        k = stamp / 1e9 / DT
        published = start + k / rate
        lat.append(recv - published)
        after.append(recv - published - hold / DT / rate)
    result["estimates"] = len(estimates)
    result["estimates_flushed_at_shutdown"] = flushed
    ends = [1.8 + 5.0 * i for i in range(int(duration // 5) + 2)
            if 1.8 + 5.0 * i + hold <= duration]
    result["windows_expected"] = len(ends)
    result["estimate_errors_pct"] = [[_pct(m_, TRUE_MASS), _pct(j_, TRUE_INERTIA)]
                                     for _, _, m_, j_ in estimates]
    result["latency_end_to_end"] = _stats(lat)
    result["latency_after_trigger"] = _stats(after)
    compute = [float(dict(d.values)["latency_ms"]) / 1e3 for _, d in diags
               if "latency_ms" in dict(d.values) and "final" not in dict(d.values)]
    result["identify_compute"] = _stats(compute)
    result["identify_compute_ms_each"] = [round(c * 1e3, 1) for c in compute]
    return result


def bench_dds(plan: Plan, blas: int, workdir: Path, log: _Log) -> dict[str, Any]:
    if importlib.util.find_spec("cyclonedds") is None:
        return {"not_measured": f"cyclonedds is not importable ({install_hint('dds')})"}
    runs = []
    domains = random.sample(range(100, 201), len(plan.dds_runs))
    for (rtf, dur), dom in zip(plan.dds_runs, domains):
        log(f"streaming: DDS processes, real_time_factor {rtf:g}, {dur:g} s simulated")
        try:
            runs.append(dds_run(rtf, dur, plan.dds_method, plan.dds_noise, blas, workdir, dom,
                                log))
        except Exception as exc:  # noqa: BLE001 - a failed run is reported, the rest goes on
            runs.append({"real_time_factor": rtf, "simulated_s": dur,
                         "error": f"{type(exc).__name__}: {exc}"})
    paced = [r for r in runs if r.get("real_time_factor", 0) > 0 and "achieved_rate_hz" in r]
    sustained = [r for r in paced if r.get("dropped_samples") == 0
                 and r["achieved_rate_hz"] >= 0.95 * r["nominal_rate_hz"]]
    best = max(sustained, key=lambda r: r["achieved_rate_hz"], default=None)
    flow = next((r for r in runs if r.get("real_time_factor") == 0 and "achieved_rate_hz" in r),
                None)
    return {"setup": {"params_file": _params_file().name, "method": plan.dds_method,
                      "noise": plan.dds_noise, "plant": "linear", "loopback": True,
                      "trigger": "burst_end (default), bursts end at 1.8 + 5 k s"},
            "runs": runs,
            "highest_sustained_rate_hz": best["achieved_rate_hz"] if best else None,
            "highest_sustained_rtf": best["real_time_factor"] if best else None,
            "flow_controlled_rate_hz": flow["achieved_rate_hz"] if flow else None,
            "flow_controlled_dropped": flow.get("dropped_samples") if flow else None}


# ---------------------------------------------------------------------------------------------
# 4. replay


def _reference_bag() -> Path | None:
    import payload_id

    # the source tree's bags/ (an editable install), else bags/ in the working directory (the
    # clone a non-editable install was made from)
    for bags in (Path(payload_id.__file__).resolve().parent.parent / "bags", Path("bags")):
        metas = sorted(bags.glob("**/metadata.yaml")) if bags.is_dir() else []
        if metas:
            return metas[0].parent
    return None


def _generate_bag(path: Path, seconds: float, noise: float) -> Path:
    """A bag of what the simulator node publishes (joint_states, link_states, payload/truth at
    1 kHz), written with payload_id's BagWriter; log time = stamp."""
    from rosbags.typesys import Stores, get_typestore

    from payload_id.bag import BagWriter
    from payload_id.nodes.samples import TOPIC_TYPES
    from payload_id.nodes.simulator import SimulatorNode
    from payload_id.ros import convert

    ts = get_typestore(Stores.ROS2_HUMBLE)
    family = convert.rosbags_family(ts)
    sim = SimulatorNode(_node_params("simulator", linear=True, duration=seconds,
                                     noise_level=noise, seed=3))
    with BagWriter(path) as bag:
        for topic, msgtype in TOPIC_TYPES.items():
            if topic in sim.OUTPUT_TOPICS:
                bag.add_topic("/" + topic, msgtype)
        while not sim.done:
            for pub in sim.step():
                msgtype = TOPIC_TYPES[pub.topic]
                cdr = ts.serialize_cdr(convert.to_message(msgtype, pub.sample, family), msgtype)
                bag.write("/" + pub.topic, pub.sample.stamp_ns, bytes(cdr))
    return path


def bench_replay(plan: Plan, bag: Path | None, workdir: Path, log: _Log) -> dict[str, Any]:
    """:func:`payload_id.bag.replay.replay` (what ``payload-id replay`` runs) in this process:
    measurement messages per second and message time per wall time."""
    if importlib.util.find_spec("payload_id.bag.replay") is None:
        return {"not_measured": "payload_id.bag.replay does not exist (no `payload-id replay`)"}
    for dep in ("rosbags", "mcap"):
        if importlib.util.find_spec(dep) is None:
            return {"not_measured": f"{dep} is not importable ({install_hint('bag')})"}
    from payload_id.bag.replay import replay

    source = "given with --bag" if bag else "reference bag in bags/"
    bag = bag or _reference_bag()
    if bag is None:
        source = (f"generated: no reference bag in bags/; {plan.bag_seconds:g} s of the simulator "
                  f"node's samples (linear plant, noise {plan.dds_noise:g}) written with "
                  "payload_id's BagWriter")
        log(f"replay: writing a {plan.bag_seconds:g} s bag")
        t0 = time.perf_counter()
        bag = _generate_bag(workdir / "generated_bag", plan.bag_seconds, plan.dds_noise)
        written = time.perf_counter() - t0
    else:
        written = None
    log(f"replay: {bag} ({plan.replay_repeats} run(s), method {plan.replay_method})")
    walls = []
    for _ in range(max(1, plan.replay_repeats)):
        gc.collect()
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = replay(bag, {"identification.method": plan.replay_method})
        walls.append(time.perf_counter() - t0)
    # throughput: the median of the warm runs (the first pays lazy imports and caches once per
    # process); the cold run is reported beside it
    warm = walls[1:] or walls
    wall = float(np.median(warm))
    est = res.estimates
    cmp = res.compare_live()
    return {"bag": Path(bag).name, "source": source, "write_seconds": written,
            "method": plan.replay_method, "messages": res.messages, "span_s": res.span_s,
            "runs": len(walls), "cold_wall_s": walls[0], "wall_s": wall,
            "identify_s": sum(w.latency_ms for w in res.windows) * 1e-3,
            "windows": len(res.windows), "estimates": len(est),
            "messages_per_s": res.messages / wall, "x_real_time": res.span_s / wall,
            "x_real_time_cold": res.span_s / walls[0],
            "equal_to_live": None if cmp is None else bool(cmp.equal()),
            "live_verdict": None if cmp is None else cmp.verdict(),
            "live_max_rel_diff": None if cmp is None else cmp.max_rel_diff,
            "counters": {k: v for k, v in res.counters.items() if v},
            "notes": list(res.notes)}


# ---------------------------------------------------------------------------------------------
# 5. growth and targets


def bench_growth(latency: dict[str, Any]) -> dict[str, Any]:
    rows = latency.get("window_length", [])
    out = {"window_length": {
        m: _loglog_slope([r["window_s"] for r in rows],
                         [r["methods"][m]["time"]["median_ms"] for r in rows]) for m in METHODS}}
    p_rows = latency.get("observer_order", {}).get("rows", [])
    out["observer_order_paper"] = _loglog_slope([r["p"] for r in p_rows],
                                                [r["time"]["median_ms"] for r in p_rows])
    ch = latency.get("channels", {}).get("rows", [])
    out["channels"] = {m: _loglog_slope([r["channels"] for r in ch],
                                        [r["methods"][m]["time"]["median_ms"] for r in ch])
                       for m in METHODS}
    return out


def _target(name: str, measured: str, met: bool | None, value: Any = None) -> dict[str, Any]:
    return {"target": name, "measured": measured, "met": met, "value": _num(value)
            if not isinstance(value, (list, dict)) else value}


def evaluate_targets(result: dict[str, Any]) -> list[dict[str, Any]]:
    t: list[dict[str, Any]] = []
    lat = result.get("latency") or {}
    row = next((r for r in lat.get("window_length", []) if abs(r["window_s"] - 1.8) < 1e-9), None)
    if row:
        mo, ml = row["methods"]["modal"]["time"], row["methods"]["ml"]["time"]
        t.append(_target(f"modal stage < {TARGET_MODAL_MS:g} ms per 1.8 s window",
                         f"median {mo['median_ms']:.1f} ms (IQR {mo['p25_ms']:.1f}-"
                         f"{mo['p75_ms']:.1f}, min {mo['min_ms']:.1f}, n = {mo['n']})",
                         mo["median_ms"] < TARGET_MODAL_MS, mo["median_ms"]))
        t.append(_target(f"refined stage (ml, incl. modal) < {TARGET_REFINED_MS:g} ms per 1.8 s "
                         "window", f"median {ml['median_ms']:.1f} ms (IQR {ml['p25_ms']:.1f}-"
                         f"{ml['p75_ms']:.1f}, min {ml['min_ms']:.1f}, n = {ml['n']})",
                         ml["median_ms"] < TARGET_REFINED_MS, ml["median_ms"]))
    else:
        t.append(_target("modal / refined latency per 1.8 s window", "not measured", None))
    alt = result.get("alternatives") or {}
    sv = alt.get("srim_comparison")
    if sv and sv["rows"]:
        parts = []
        for r in sv["rows"]:
            cond = f"{r['excitation']}, noise {r['noise']:g}"
            if r.get("speedup_vs_fastest") is None:
                a = (f"no payload_id method as accurate as {r['srim_fastest']} "
                     f"({_err_text(r['srim_fastest_err_pct'])})")
            else:
                a = (f"{r['ours']} {r['speedup_vs_fastest']:.2f}x vs {r['srim_fastest']} "
                     f"({_f(r['ours_ms'])} vs {_f(r['srim_fastest_ms'])} ms; payload error "
                     f"{_err_text(r['ours_err_pct'])} vs {_err_text(r['srim_fastest_err_pct'])})")
            if r.get("srim_as_accurate"):
                b = (f"vs the cheapest SRIM as accurate, {r['srim_as_accurate']}: "
                     f"{r['speedup_vs_as_accurate']:.2f}x")
            else:
                b = _none_as_accurate(r)
            if r.get("srim_most_accurate") and r["srim_most_accurate"] != r.get("srim_as_accurate"):
                b += (f"; vs the most accurate SRIM, {r['srim_most_accurate']} "
                      f"({_f(r['srim_most_accurate_ms'])} ms): {r['speedup_vs_most_accurate']:.2f}x"
                      f"{', ours more accurate' if r['as_accurate_as_most_accurate'] else ''}")
            parts.append(f"{cond}: {a}; {b}")
        sp = alt.get("split")
        if sp and "error" not in sp:
            back = _f(sp["time"]["back_end"]["median_ms"])
            share = f"{back} ms of it for" if sp["left_ms"] > 0 else f"less than the {back} ms of"
            parts.append(f"budget for 3x (noise-free paper window, against {sp['srim']}): "
                         f"{_f(sp['needed_ms'])} ms for the whole paper chain, {share} the "
                         f"mode-shape back end it pays; that back end with the OKID least "
                         f"squares and the ERA Hankel SVD as implemented take "
                         f"{_f(sp['floor_ms'])} ms")
        fs = alt.get("frequency_split")
        if fs and "error" not in fs:
            parts.append(f"budget for 3x, fast method ({fs['window']}, against {fs['srim']}): "
                         f"{_f(fs['needed_ms'])} ms "
                         f"for the fast method, whose window checks, start and first pass alone "
                         f"take {_f(fs['floor_ms'])} ms (back to back)")
        ratios = [r["speedup_vs_fastest"] for r in sv["rows"] if r.get("speedup_vs_fastest")]
        worst = min(ratios) if len(ratios) == len(sv["rows"]) else 0.0
        t.append(_target(f">= {TARGET_SRIM_SPEEDUP:g}x faster than mdof SRIM at equal or better "
                         "accuracy (strict: against the fastest SRIM configuration, ours at least "
                         "as accurate, every condition)", "; ".join(parts), sv["met"], worst))
    else:
        why = (alt.get("missing") or {}).get("mdof", "mdof section not run")
        t.append(_target(f">= {TARGET_SRIM_SPEEDUP:g}x faster than mdof SRIM", f"not measured: "
                         f"{why}", None))
    dds = (result.get("streaming") or {}).get("dds") or {}
    run1 = next((r for r in dds.get("runs", []) if r.get("real_time_factor") == 1.0), None)
    if run1 and "identifier_cpu_share" in run1:
        share = run1["identifier_cpu_share"]
        drops = run1.get("dropped_samples")
        keeps = drops == 0 and run1["achieved_rate_hz"] >= 950
        t.append(_target(f"identifier keeps up with 1 kHz using < {100 * TARGET_CPU_SHARE:g} % "
                         "of one core", f"{100 * share:.1f} % of one core over the run ("
                         f"{100 * run1.get('identifier_cpu_share_ingest_only', math.nan):.1f} % "
                         f"while only receiving), {drops} dropped of {run1['steps']} samples, "
                         f"simulator at {run1['achieved_rate_hz']:.0f} Hz",
                         bool(keeps and share < TARGET_CPU_SHARE), share))
    else:
        why = dds.get("not_measured") or (run1 or {}).get("error") or "no real_time_factor 1 run"
        t.append(_target("identifier keeps up with 1 kHz using < 25 % of one core",
                         f"not measured: {why}", None))
    rep = result.get("replay") or {}
    if "x_real_time" in rep:
        t.append(_target(f"replay >= {TARGET_REPLAY_X:g}x real time",
                         f"{rep['x_real_time']:.1f}x real time, {rep['messages_per_s']:.0f} "
                         f"measurement messages/s (first run in the process "
                         f"{rep['x_real_time_cold']:.1f}x; bag: {rep['source'].split(':')[0]}, "
                         f"{rep['span_s']:.1f} s, method {rep['method']})",
                         rep["x_real_time"] >= TARGET_REPLAY_X, rep["x_real_time"]))
    else:
        t.append(_target(f"replay >= {TARGET_REPLAY_X:g}x real time",
                         f"not measured: {rep.get('not_measured', 'section not run')}", None))
    total = result.get("total_seconds")
    if total is not None and result.get("plan", {}).get("name") == "full":
        t.append(_target(f"the whole benchmark < {TARGET_TOTAL_S / 60:g} min on this machine",
                         f"{total / 60:.2f} min ({total:.0f} s)", total < TARGET_TOTAL_S, total))
    return t


# ---------------------------------------------------------------------------------------------
# the run and the report


def run_benchmark(plan: Plan = FULL, out: Path | None = None, blas_threads: int = 1,
                  sections: Sequence[str] = ("latency", "alternatives", "streaming", "replay"),
                  bag: Path | None = None, verbose: bool = True,
                  workdir: Path | None = None) -> dict[str, Any]:
    """Run the selected sections; write ``bench.json`` and ``bench.md`` into ``out``.

    ``workdir``: where the node logs and a generated bag go (default: a temporary directory,
    removed at the end)."""
    import tempfile

    if workdir is None:
        with tempfile.TemporaryDirectory(prefix="payload_id_bench_") as tmp:
            return run_benchmark(plan, out, blas_threads, sections, bag, verbose, Path(tmp))
    log = _Log(verbose)
    t_start = time.perf_counter()
    out = Path(out) if out is not None else Path("benchmarks") / "results"
    out.mkdir(parents=True, exist_ok=True)
    keep, blas_note = _limit_blas(blas_threads)
    result: dict[str, Any] = {
        "plan": asdict(plan), "sections": list(sections), "machine": machine_info(),
        "blas": {**blas_info(), "requested_threads": blas_threads, "applied": blas_note},
        "command": "payload-id bench" + (" --quick" if plan.name == "quick" else ""),
        "seconds": {}}
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)

    result["steal"] = {}

    def section(name: str, fn: Callable[[], Any]) -> None:
        t0 = time.perf_counter()
        cpu0 = cpu_times()
        try:
            result[name] = fn()
        except Exception as exc:  # noqa: BLE001 - report what failed, keep the other sections
            import traceback

            result[name] = {"error": f"{type(exc).__name__}: {exc}",
                            "traceback": traceback.format_exc()[-3000:]}
            log(f"{name} FAILED: {exc}")
        result["seconds"][name] = time.perf_counter() - t0
        result["steal"][name] = steal_share(cpu0, cpu_times())

    if "latency" in sections:
        section("latency", lambda: bench_latency(plan, log))
    if "alternatives" in sections:
        section("alternatives", lambda: bench_alternatives(plan, log))
    if "streaming" in sections:
        def streaming():
            s = {"step_costs": bench_step_costs(plan, log)}
            s["dds"] = bench_dds(plan, blas_threads, workdir, log)
            return s
        section("streaming", streaming)
    if "replay" in sections:
        section("replay", lambda: bench_replay(plan, bag, workdir, log))
    if isinstance(result.get("latency"), dict) and "window_length" in result["latency"]:
        result["growth"] = bench_growth(result["latency"])
    result["total_seconds"] = time.perf_counter() - t_start
    result["machine"]["load_average_end"] = (list(os.getloadavg()) if hasattr(os, "getloadavg")
                                             else None)
    result["targets"] = evaluate_targets(result)
    result["not_measured"] = not_measured(result)
    if keep is not None:
        keep.restore_original_limits()
    (out / "bench.json").write_text(json.dumps(_jsonable(result), indent=1, allow_nan=False)
                                    + "\n")
    (out / "bench.md").write_text(render_markdown(result))
    log(f"wrote {out / 'bench.md'} and {out / 'bench.json'} ({result['total_seconds']:.0f} s)")
    return result


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return _num(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def not_measured(result: dict[str, Any]) -> list[str]:
    out = []
    for name in ("latency", "alternatives", "streaming", "replay"):
        if name not in result:
            out.append(f"{name}: section not selected")
        elif isinstance(result[name], dict) and "error" in result[name]:
            out.append(f"{name}: failed: {result[name]['error']}")
    alt = result.get("alternatives") or {}
    for tool, why in (alt.get("missing") or {}).items():
        out.append(f"alternatives: {tool} {why}")
    if isinstance(alt, dict) and "conditions" in alt and "mdof_defaults" not in alt:
        out.append("alternatives: mdof with its defaults (not in this plan; ~6 s per call)")
    if isinstance(alt, dict) and "conditions" in alt:
        out.append("alternatives: mdof OKID-ERA with its default m = min(1000, nt) (a 7001 x 1800 "
                   "pseudo-inverse per call): not run; m is set explicitly")
    st = result.get("streaming") or {}
    dds = st.get("dds") or {}
    if "not_measured" in dds:
        out.append(f"streaming over DDS: {dds['not_measured']}")
    for r in dds.get("runs", []):
        if "error" in r:
            out.append(f"streaming run rtf {r['real_time_factor']:g}: {r['error']}")
        for n in r.get("notes", []):
            out.append(f"streaming run rtf {r['real_time_factor']:g}: {n}")
    for n in (st.get("step_costs") or {}).get("notes", []):
        out.append(f"streaming step costs: {n}")
    rep = result.get("replay") or {}
    if "not_measured" in rep:
        out.append(f"replay: {rep['not_measured']}")
    return out


# -- markdown ---------------------------------------------------------------------------------


def _f(x: Any, digits: int = 3) -> str:
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, bool):
        return "yes" if x else "no"
    x = float(x)
    if not math.isfinite(x):
        return "-"
    if x == 0:
        return "0"
    if abs(x) >= 100:
        return f"{x:.0f}"
    return f"{x:.{digits}g}"


def _ms(s: dict[str, Any] | None) -> str:
    if not s or s.get("median_ms") is None:
        return "-"
    return f"{_f(s['median_ms'])} ({_f(s['p25_ms'])}-{_f(s['p75_ms'])})"


def _table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_f(c) if not isinstance(c, str) else c for c in r) + " |"
            for r in rows]
    return out


def render_markdown(r: dict[str, Any]) -> str:
    m = r["machine"]
    b = r["blas"]
    L: list[str] = ["# payload_id benchmarks", ""]
    L.append(f"`{r['command']}` ({r['plan']['name']} plan), {m['date']}, "
             f"{r['total_seconds']:.0f} s in all. Written by `payload_id/benchmarks.py`; "
             "the numbers below are `bench.json`.")
    L.append("")
    L.append(f"- Machine: {m['nproc']} CPU(s) usable ({m['cpu_count']} online), {m['cpu_model']}, "
             f"{m['memory_gib']} GiB RAM; {m['platform']}; load average at start "
             f"{', '.join(f'{x:.2f}' for x in (m['load_average'] or []))}, at the end "
             f"{', '.join(f'{x:.2f}' for x in (m.get('load_average_end') or []))} (1, 5, 15 min; "
             "other work on the machine shows here)")
    steal = {k: v for k, v in (r.get("steal") or {}).items() if v is not None}
    if steal:
        L.append(f"- CPU steal (time the hypervisor gave other guests, as a share of all "
                 f"{m['nproc']} CPUs' time, so up to {m['nproc']}x that on the one CPU a "
                 "single-threaded section uses; it slows every timing without showing in the "
                 "load average): " + ", ".join(
                     f"{k} {100 * v:.1f} %" for k, v in steal.items()))
    vers = ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v)
    L.append(f"- Python {m['python']}; {vers}; payload_id {m['payload_id_commit'] or '?'}")
    pools = b.get("pools")
    pool_s = ", ".join(f"{p['api']} {p['version']} ({p['library']}): {p['threads']} thread(s)"
                       for p in pools) if pools else "threadpoolctl not installed"
    env_s = ", ".join(f"{k}={v}" for k, v in b["env"].items() if v) or "no thread variables set"
    L.append(f"- BLAS in this process: {b['applied']}; pools {pool_s}; environment {env_s}; "
             f"node processes get OPENBLAS_NUM_THREADS={b['requested_threads']}")
    L.append("- Timings: median (interquartile range) of repeated calls, methods called "
             "round-robin in one loop. Times in ms unless stated.")
    L.append("")
    L.append("## Targets")
    L.append("")
    L += _table(["target", "measured", "met"],
                [[t["target"], t["measured"], "n/a" if t["met"] is None else
                  ("**yes**" if t["met"] else "**no**")] for t in r["targets"]])
    L.append("")
    lat = r.get("latency") or {}
    if "window_length" in lat:
        s = lat["setup"]
        L.append("## 1. Identification latency per window")
        L.append("")
        L.append(f"{s['plant']}; sensors {', '.join(s['sensors'])}; {s['excitation']}; "
                 f"noise {s['noise']:g} x RMS per channel; {s['repeats']} timed calls after one "
                 "warm-up. `ml` includes its modal stage; `ml refine` is the refinement alone.")
        L.append("")
        rows = []
        for w in lat["window_length"]:
            ms = w["methods"]
            rows.append([f"{w['window_s']:g}", w["samples"], _ms(ms["paper"]["time"]),
                         _ms(ms["modal"]["time"]), _ms(ms["ml"]["time"]),
                         _ms(ms["ml"].get("refine_only")), _ms(ms["frequency"]["time"]),
                         str((ms["ml"].get("ml_iterations") or ["-"])[-1]),
                         " / ".join(",".join(ms[k]["statuses"]) for k in METHODS),
                         " / ".join(_f(ms[k]["mass_err_pct"]) for k in METHODS)])
        L += _table(["window s", "samples", "paper", "modal", "ml", "ml refine", "frequency",
                     "ml iterations", f"status {'/'.join(METHODS)}",
                     f"mass error % {'/'.join(METHODS)}"], rows)
        L.append("")
        cold = lat["cold_first_call_ms"]
        L.append("First call of each method in the process, in the order "
                 f"{', '.join(cold)} (cold caches: mode-shape integrals, output-error model; a "
                 "method called later reuses what an earlier one filled, so only the first is "
                 "a cold start): " + ", ".join(f"{k} {_f(v)} ms" for k, v in cold.items()) + ".")
        L.append("")
        oo = lat["observer_order"]
        L.append(f"### Against the OKID observer order p (paper chain; "
                 f"{oo['setup']['excitation']}, noise-free)")
        L.append("")
        L.append("The paper's single sinusoid is persistently exciting of order 2 only, so the "
                 "chain refuses p > 2 on it (ERROR, input persistency); the sweep uses a PRBS.")
        L.append("")
        L += _table(["p", "OKID unknowns", "time", "status", "mass error %"],
                    [[x["p"], x["regressors"], _ms(x["time"]), ",".join(x["statuses"]),
                      _f(x["mass_err_pct"])] for x in oo["rows"]])
        L.append("")
        ch = lat["channels"]
        L.append(f"### Against the number of output channels (1.8 s paper window, noise "
                 f"{ch['setup']['noise']:g})")
        L.append("")
        L += _table(["channels", "sensors", *METHODS, f"status {'/'.join(METHODS)}"],
                    [[x["channels"], x["sensors"],
                      *(_ms(x["methods"][k]["time"]) for k in METHODS),
                      " / ".join(",".join(x["methods"][k]["statuses"]) for k in METHODS)]
                     for x in ch["rows"]])
        L.append("")
        L.append("### Peak memory per call (tracemalloc: numpy and Python allocations, MiB)")
        L.append("")
        L += _table(["window s", *METHODS],
                    [[f"{x['window_s']:g}", *(x.get(k, "-") for k in METHODS)]
                     for x in lat["peak_memory_mib"]])
        L.append("")
    elif "error" in lat:
        L += ["## 1. Identification latency per window", "", f"FAILED: {lat['error']}", ""]
    alt = r.get("alternatives") or {}
    if "conditions" in alt:
        s = alt["setup"]
        L.append("## 2. Alternatives on the same windows")
        L.append("")
        L.append(f"1.8 s windows, sensors {', '.join(s['sensors'])}, true flexible frequencies "
                 f"{', '.join(f'{w:.4f}' for w in s['true_omegas'])} rad/s, payload "
                 f"{s['truth'][0]:g} kg / {s['truth'][1]:g} kg m^2. Every third-party "
                 f"realization goes through one of payload_id's back ends: {s['back_end']}; "
                 + (f"{s['frequency_back_end']}; " if s.get("frequency_back_end") else "")
                 + f"{s['scaling']}. "
                 "Errors: median of |error| over the noise seeds (one window noise-free); "
                 "'physical' counts estimates with m > 0 and J > 0. ω errors of `modal`/`ml` "
                 "are the model's frequencies at their estimate (only ω2 is identified by "
                 "`modal`).")
        L.append("")
        for c in alt["conditions"]:
            srim = [k for k in c["methods"] if _is_srim_ac(k)]
            ref = min(srim, key=lambda k: c["methods"][k]["time"]["median_ms"]) if srim else None
            t_ref = c["methods"][ref]["time"]["median_ms"] if ref else None
            L.append(f"### {c['excitation']} excitation, noise {c['noise']:g} "
                     f"({c['seeds']} noise seed(s), {c['repeats']} timed calls)")
            L.append("")
            rows = []
            for name, v in c["methods"].items():
                t = v["time"]["median_ms"]
                w = v["omega_err_pct_median_abs"]
                rows.append([name, _ms(v["time"]), _f(t / t_ref) if (t and t_ref) else "-",
                             _f(w[0]), _f(w[1]), _f(v["mass_err_pct_median_abs"]),
                             _f(v["inertia_err_pct_median_abs"]),
                             f"{v['physical']}/{v['runs']}", v.get("error", "")[:60]])
            L += _table(["method", "time", f"time / {ref or 'SRIM'} (the fastest SRIM)",
                         "ω2 err %", "ω3 err %",
                         "mass err %", "inertia err %", "physical", "failure"], rows)
            L.append("")
        L.append("Parameters, set explicitly: " + "; ".join(
            f"{k}: `{v['params']}`" for k, v in alt["conditions"][0]["methods"].items()) + ".")
        L.append("")
        sv = alt.get("srim_comparison")
        if sv:
            L.append("### Against mdof SRIM (the target)")
            L.append("")
            L.append(f"Rule: {sv['rule']}.")
            L.append("")
            rows = []
            full_name = next((x["srim_full"] for x in sv["rows"] if x.get("srim_full")), None)
            for x in sv["rows"]:
                if x.get("srim_as_accurate"):
                    b_cfg, b_ms = x["srim_as_accurate"], x["srim_as_accurate_ms"]
                    b_err = _err_text(x["srim_as_accurate_err_pct"])
                    b_ratio = x["speedup_vs_as_accurate"]
                else:
                    b_cfg, b_ms, b_err, b_ratio = _none_as_accurate(x), None, None, None
                rows.append([f"{x['excitation']}, noise {x['noise']:g}", x["srim_fastest"],
                             x["srim_fastest_ms"], _err_text(x["srim_fastest_err_pct"]),
                             x.get("ours") or f"none ({x.get('ours_best')} is the most accurate)",
                             x.get("ours_ms"), _err_text(x.get("ours_err_pct")),
                             x.get("speedup_vs_fastest"), x["met_vs_fastest"], b_cfg, b_ms, b_err,
                             b_ratio, x.get("srim_most_accurate"),
                             x.get("srim_most_accurate_ms"),
                             _err_text(x.get("srim_most_accurate_err_pct")),
                             x.get("speedup_vs_most_accurate"),
                             x.get("as_accurate_as_most_accurate")]
                        + ([x.get("speedup_vs_full")] if full_name else []))
            L += _table(["condition", "fastest SRIM (A,C)", "ms", "payload error",
                         "fastest payload_id as accurate", "ms", "payload error", "speed-up",
                         "met (strict)", "cheapest SRIM (A,C) as accurate as it", "ms",
                         "payload error", "speed-up", "most accurate SRIM (A,C)", "ms",
                         "payload error", "speed-up", "ours as accurate"]
                        + ([f"speed-up vs {full_name}"] if full_name else []), rows)
            L.append("")
        sp = alt.get("split")
        if sp and "error" in sp:
            L.append(f"The split of the 3x budget failed: {sp['error']}.")
            L.append("")
        elif sp:
            tm = sp["time"]
            L.append(f"**What 3x would have to fit into** ({sp['window']}, {sp['srim']}, "
                     f"round-robin, {tm['paper_chain']['n']} timed calls each):")
            L.append("")
            L += _table(["part", "time"], [
                ["SRIM realization (mdof.system)", _ms(tm["srim_realization"])],
                ["mode-shape back end (modes + payload least squares: the paper chain pays it, "
                 "and the SRIM rows without" + FREQUENCY_LS + ")", _ms(tm["back_end"])],
                ["frequency back end (eigenvalues + frequency equations: the SRIM rows"
                 + FREQUENCY_LS + ")",
                 _ms(tm["frequency_back_end"]) if "frequency_back_end" in tm else "-"],
                [f"{sp['srim']} (realization + its back end)", _ms(tm["srim_total"])],
                ["payload_id paper chain (validation, OKID, ERA, back end, checks)",
                 _ms(tm["paper_chain"])],
                [f"of it: the OKID least squares alone "
                 f"({' x '.join(map(str, sp['regressor_shape']))} regressor)",
                 _ms(tm["okid_least_squares"])],
                [f"of it: the ERA Hankel SVD alone ({' x '.join(map(str, sp['hankel_shape']))})",
                 _ms(tm["era_svd"])]])
            L.append("")
            ours_front = tm["paper_chain"]["median_ms"] - tm["back_end"]["median_ms"]
            if sp["left_ms"] > 0:
                budget = (f"after the back end that leaves {_f(sp['left_ms'])} ms for the window "
                          f"checks, OKID and ERA, which take {_f(ours_front)} ms")
            else:
                budget = (f"the mode-shape back end alone ({_f(tm['back_end']['median_ms'])} "
                          "ms) already uses all of it, so no method that ends in the paper's "
                          "payload least squares can be 3x faster than SRIM (our window checks, "
                          f"OKID and ERA take {_f(ours_front)} ms on top)")
            L.append(f"3x faster than {sp['srim']} means the paper chain in "
                     f"{_f(sp['needed_ms'])} ms; "
                     f"{budget}. {_noisy_srim_text(sv)}")
            verdict = ("more than" if sp["floor_ms"] > sp["needed_ms"] else "within")
            al, be = sp["era"]
            sal, sbe = sp["small_hankel"]
            small_ms = tm["paper_chain_small_hankel"]["median_ms"]
            L.append("")
            L.append(f"The back end, the OKID least squares and the SVD of the alpha = {al}, "
                     f"beta = {be} Hankel matrix, as implemented (numpy's SVD-based lstsq, "
                     f"the full thin SVD), take {_f(sp['floor_ms'])} ms together: {verdict} "
                     f"the {_f(sp['needed_ms'])} ms budget. Cheaper factorizations exist "
                     "(QR for the least squares, only the leading singular triplets); they "
                     "would not remove the mode-shape back end. A smaller Hankel matrix also "
                     "shrinks the "
                     f"SVD: with alpha = {sal}, beta = {sbe} (the paper's 5 x 5, widened so "
                     f"that order {sp['model_order']} exists with one input) the chain takes "
                     f"{_f(small_ms)} ms (SRIM's time / its time = "
                     f"{_f(tm['srim_total']['median_ms'] / small_ms)}); "
                     f"{_chain_text(sp['chains']['paper_chain_small_hankel'])} (alpha = {al}, "
                     f"beta = {be}: {_chain_text(sp['chains']['paper_chain'])}).")
            L.append("")
        L += _frequency_split_lines(alt.get("frequency_split"))
        md = alt.get("mdof_defaults")
        if md:
            L.append(f"mdof with its defaults ({md['params']}) on the noise-free paper window: "
                     f"{md['seconds']:.2f} s for one call; mass error "
                     f"{_f(md['mass_err_pct_median_abs'])} %, inertia error "
                     f"{_f(md['inertia_err_pct_median_abs'])} %, identified ω "
                     f"{md['last']['omegas']} rad/s (order 20: spurious modes enter the payload "
                     "least squares).")
            L.append("")
        mk = alt.get("mdof_markov_check")
        if mk:
            L.append(f"mdof's OKID Markov parameters ({mk['setup']}): mdof "
                     f"{', '.join(_f(x) for x in mk['mdof'])}; payload_id "
                     f"{', '.join(_f(x) for x in mk['payload_id'])}." + (
                         " mdof recovers Y_1 exactly and Y_2 onwards wrongly: in mdof 0.0.23 the "
                         "loop of Eq. 29 in `mdof.markov.okid` (`for i in range(k-1)`) drops "
                         "the last term of the sum, so its OKID-ERA results above are wrong even "
                         "on noise-free data." if (mk["mdof"][1] or 0) > 1e-6 else ""))
            L.append("")
    elif "error" in alt:
        L += ["## 2. Alternatives", "", f"FAILED: {alt['error']}", ""]
    st = r.get("streaming") or {}
    if st and "error" not in st:
        L.append("## 3. Streaming")
        L.append("")
        sc = st.get("step_costs") or {}
        L.append(f"In this process, per step (mean of {sc.get('steps')} steps, µs): plant "
                 f"linear {_f(sc.get('plant_step_us_linear'))}, nonlinear "
                 f"{_f(sc.get('plant_step_us_nonlinear'))}; SimulatorNode.step (plant, noise, "
                 f"three samples) linear {_f(sc.get('node_step_us_linear'))}, nonlinear "
                 f"{_f(sc.get('node_step_us_nonlinear'))}; conversion of one step's three "
                 f"samples to ROS 2 messages {_f(sc.get('to_message_us_per_step'))}.")
        idn = sc.get("identifier_node")
        if idn:
            L.append("")
            L.append(f"IdentifierNode logic alone (no transport, method {idn['method']}, "
                     f"identify inline): {_f(idn['us_per_paired_sample'])} µs CPU per paired "
                     f"sample over {idn['seconds_of_data']:g} s of 1 kHz data with "
                     f"{idn['windows']} window(s) = {_f(100 * idn['cpu_share_at_1khz'])} % of "
                     "one core at 1 kHz.")
        L.append("")
        dds = st.get("dds") or {}
        if "runs" in dds:
            s = dds["setup"]
            L.append(f"Real processes over the built-in DDS runtime (loopback; params file "
                     f"{s['params_file']}, identifier method {s['method']}, simulator noise "
                     f"{s['noise']:g}, {s['plant']} plant, trigger {s['trigger']}). CPU share = "
                     "utime + stime of the process (all threads, /proc/<pid>/stat) between the "
                     "simulator's first and last step, divided by that wall time. Dropped = "
                     "simulator steps - samples the identifier paired (its final /diagnostics "
                     "counters). 'ingest only': the same over the longest stretch in which no "
                     "identification runs (from the diagnostics' window_end and latency_ms). "
                     "Latency: estimate receipt minus the wall time the "
                     "window-end sample was published (start + k / achieved rate); 'after "
                     "trigger' subtracts the 50 ms burst_hold the trigger waits by design; "
                     "identify() per window is the identifier's own latency_ms diagnostic (wall "
                     "time in its worker thread; the first window of a process pays the cold "
                     "caches).")
            L.append("")
            rows = []
            for x in dds["runs"]:
                if "error" in x or "achieved_rate_hz" not in x:
                    rows.append([_f(x["real_time_factor"]), "-", "-", "-", "-", "-", "-", "-",
                                 "-", "-", x.get("error", "; ".join(x.get("notes", [])))[:80]])
                    continue
                rows.append([
                    _f(x["real_time_factor"]) if x["real_time_factor"] > 0 else "0 (acks)",
                    _f(x["nominal_rate_hz"]), _f(x["achieved_rate_hz"]),
                    f"{x['steps']}", f"{x.get('dropped_samples')}",
                    _f(100 * x.get("identifier_cpu_share", math.nan)) + " / "
                    + _f(100 * x.get("identifier_cpu_share_ingest_only", math.nan)),
                    _f(100 * x.get("simulator_cpu_share", math.nan)),
                    f"{x.get('estimates')}/{x.get('windows_expected')}"
                    + (f" ({x['estimates_flushed_at_shutdown']} at shutdown)"
                       if x.get("estimates_flushed_at_shutdown") else ""),
                    _ms(x.get("latency_end_to_end")) + " / " + _ms(x.get("latency_after_trigger")),
                    ", ".join(_f(c) for c in x.get("identify_compute_ms_each", [])),
                    ", ".join(f"{k}={v}" for k, v in x.get("counters_nonzero", {}).items())])
            L += _table(["real_time_factor", "nominal Hz", "achieved Hz", "steps", "dropped",
                         "identifier CPU % all / ingest only", "simulator CPU %",
                         "estimates/windows", "latency end-to-end / after trigger (ms)",
                         "identify() per window (ms)", "non-zero counters"], rows)
            L.append("")
            L.append(f"Highest real-time-paced rate sustained without drops: "
                     f"{_f(dds.get('highest_sustained_rate_hz'))} Hz (real_time_factor "
                     f"{_f(dds.get('highest_sustained_rtf'))}); flow-controlled "
                     f"(real_time_factor 0, the simulator waits for acknowledgements): "
                     f"{_f(dds.get('flow_controlled_rate_hz'))} Hz, "
                     f"{dds.get('flow_controlled_dropped')} dropped. A real_time_factor the "
                     "simulator cannot keep is not a drop: its timer skips periods, so it "
                     "publishes fewer samples per second, all of them delivered.")
            L.append("")
        elif "not_measured" in dds:
            L += [f"DDS streaming not measured: {dds['not_measured']}", ""]
    rep = r.get("replay") or {}
    L.append("## 4. Replay")
    L.append("")
    if "x_real_time" in rep:
        L.append(f"`payload_id.bag.replay.replay()` (what `payload-id replay` runs), method "
                 f"{rep['method']}, in this process; bag: {rep['source']}. "
                 f"{rep['messages']} measurement messages, {rep['span_s']:.2f} s of message time, "
                 f"in {rep['wall_s']:.2f} s (median of the {max(1, rep['runs'] - 1)} warm run(s); "
                 f"opening and indexing the bag included) = {rep['messages_per_s']:.0f} "
                 f"messages/s, **{rep['x_real_time']:.1f}x real time**; the first run in the "
                 f"process {rep['cold_wall_s']:.2f} s ({rep['x_real_time_cold']:.1f}x). "
                 f"{rep['windows']} window(s), {rep['estimates']} estimate(s), identify() "
                 f"{rep['identify_s']:.2f} s of it; replayed estimates equal to the live ones "
                 f"in the bag: {_live_verdict(rep)}.")
        if rep.get("write_seconds") is not None:
            L.append("")
            L.append(f"Writing the generated bag took {rep['write_seconds']:.2f} s (not part of "
                     "the replay time).")
    else:
        L.append(f"Not measured: {rep.get('not_measured', rep.get('error', 'not run'))}.")
    L.append("")
    g = r.get("growth")
    if g:
        L.append("## 5. How cost grows")
        L.append("")
        L.append("Exponent b of time ~ x^b, least squares on log-log over all points, and "
                 "between the two largest x (the asymptotic end, fixed costs matter less).")
        L.append("")
        rows = [[f"window length, {k}", _f(v["all"]), _f(v["top"]),
                 f"{_f(v.get('range', [None])[0])}-{_f(v.get('range', [None, None])[-1])} s"]
                for k, v in g["window_length"].items()]
        v = g["observer_order_paper"]
        rows.append(["observer order p, paper", _f(v["all"]), _f(v["top"]),
                     f"p {_f(v.get('range', [None])[0])}-{_f(v.get('range', [None, None])[-1])}"])
        rows += [[f"output channels, {k}", _f(v["all"]), _f(v["top"]),
                  f"{_f(v.get('range', [None])[0])}-{_f(v.get('range', [None, None])[-1])}"]
                 for k, v in g["channels"].items()]
        L += _table(["against", "b (all points)", "b (two largest)", "range"], rows)
        L.append("")
        its = [(w["window_s"], (w["methods"]["ml"].get("ml_iterations") or [None])[-1])
               for w in (r.get("latency") or {}).get("window_length", [])]
        if len({n for _, n in its if n is not None}) > 1:
            L.append("`ml` iterates until it converges, and the windows took different numbers "
                     "of iterations (" + ", ".join(f"{n} at {s:g} s" for s, n in its) + "), so "
                     "its exponents mix the cost per iteration with the iteration count.")
            L.append("")
    L.append("## Not measured")
    L.append("")
    L += [f"- {x}" for x in r["not_measured"]] or ["- nothing"]
    L.append("")
    L.append("Section wall times: " + ", ".join(f"{k} {v:.0f} s" for k, v in r["seconds"].items())
             + ".")
    L.append("")
    return "\n".join(L)


# ---------------------------------------------------------------------------------------------
# command line


def cmd_bench(args: argparse.Namespace) -> int:
    plan = QUICK if args.quick else FULL
    if args.repeats:
        plan = Plan(**{**asdict(plan), "repeats": args.repeats})
    sections = [s for s in ("latency", "alternatives", "streaming", "replay")
                if s not in (args.skip or [])]
    if args.out is None:
        args.out = str(Path("benchmarks") / "results" / ("quick" if args.quick else ""))
    result = run_benchmark(plan, Path(args.out), blas_threads=args.blas_threads,
                           sections=sections, bag=Path(args.bag) if args.bag else None,
                           verbose=not args.silent,
                           workdir=Path(args.work) if args.work else None)
    for t in result["targets"]:
        flag = "n/a" if t["met"] is None else ("met" if t["met"] else "NOT met")
        print(f"[{flag:>7}] {t['target']}: {t['measured']}")
    print(f"wrote {Path(args.out) / 'bench.md'} and {Path(args.out) / 'bench.json'}")
    return 0


def register(subparsers) -> None:
    """Add ``bench`` to the ``payload-id`` command line."""
    b = subparsers.add_parser(
        "bench", help="benchmark identification, alternatives, streaming and replay",
        description="Measure identification latency, the alternatives (mdof, nfoursid), "
                    "streaming over DDS and replay in one run; write bench.md and bench.json.")
    b.add_argument("--quick", action="store_true",
                   help="a tiny configuration (< 1 min) that exercises every section")
    b.add_argument("--out", default=None,
                   help="directory for bench.md and bench.json (default benchmarks/results; "
                        "with --quick benchmarks/results/quick, so that a quick run never "
                        "replaces the committed full report)")
    b.add_argument("--repeats", type=positive_int, default=None, help="timed calls per point")
    b.add_argument("--blas-threads", type=nonnegative_int, default=1,
                   help="BLAS threads (threadpoolctl in this process, OPENBLAS_NUM_THREADS for "
                        "the node processes); 0 = leave as found (default 1)")
    b.add_argument("--skip", action="append",
                   choices=("latency", "alternatives", "streaming", "replay"),
                   help="skip a section (repeatable)")
    b.add_argument("--bag", default=None, help="bag directory for the replay section "
                                               "(default: the first one under bags/)")
    b.add_argument("--work", default=None,
                   help="keep the node logs and a generated bag in this directory (default: a "
                        "temporary directory, removed)")
    b.add_argument("--silent", action="store_true", help="no progress lines on stderr")
    b.set_defaults(func=cmd_bench)


__all__ = ["FULL", "QUICK", "Plan", "bench_alternatives", "bench_dds", "bench_latency",
           "bench_replay", "bench_step_costs", "dds_run", "evaluate_targets", "machine_info",
           "register", "render_markdown", "run_benchmark", "time_round_robin"]
