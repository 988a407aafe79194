"""Monte Carlo runner: N noisy runs x noise levels x sensor sets x methods, with Eq. 57 metrics.

``run_monte_carlo(MonteCarloConfig(runs=100, noise_levels=(0.05,), sensor_sets=("full",)))``

* Scenarios are :func:`payload_id.evaluation.accuracy.scenarios` (the paper plant of Table 1,
  tau = 50 sin(3.5 t) for 1.8 s at 1 kHz, starting at rest): sensor set "full" is
  ``paper_full`` (all six states), "strain" is ``paper_strain`` (encoder + gyro + strain gauges at
  0.1 / 0.4 / 0.7 m). The noise is white Gaussian with SD = level x RMS of each noise-free
  channel over the window (:func:`payload_id.simulation.add_noise`).
* Run i uses the noise generator ``numpy.random.default_rng(seed + i)`` for every noise level,
  sensor set and method: the methods see *the same* noisy window (paired comparison, as the
  paper's "same data"), and the noise levels share the noise shape (common random numbers).
  Tuning of the baselines uses seeds >= 10**6 (:data:`~payload_id.identification.baselines.TUNING_SEEDS`);
  a run whose seed falls there is refused.
* Methods: ``paper`` (the paper's chain, pipeline.identify), ``modal`` and ``ml``
  (:mod:`payload_id.identification.robust`, :mod:`payload_id.identification.refine`; via
  :func:`payload_id.evaluation.accuracy.run_method`), ``rls``, ``apsa``, ``batch_ls``
  (:mod:`payload_id.identification.baselines`, tuned settings unless given).
* Reproducible bit for bit: every run is a pure function of (case, seed); BLAS is limited to one
  thread while the runs execute (threadpoolctl, when installed) so the numbers do not depend on
  the thread count, and the results are collected in run order whatever the number of worker
  processes (``workers``, multiprocessing). Wall and CPU times are recorded but kept out of
  :meth:`MonteCarloResult.to_dict` with ``timings=False``, the part that is reproducible.
* Progress: a one-line bar on stderr, shown when stderr is a terminal or when forced
  (``progress=True``); ``progress=False`` silences it.
* Metrics per (case, method): AMV, MAD, SD (1/N), RSD, bias, SD / CRLB
  (:mod:`payload_id.evaluation.metrics`). The CRLB of each case comes from
  :meth:`payload_id.evaluation.accuracy.Scenario.bound`: the x0-nuisance bound for every
  method that estimates or removes the window's initial state (paper, modal, ml, frequency, and
  the baselines with their default ``initial_state="estimate"``); the known-x0 (at rest) bound for a
  baseline run with ``initial_state="rest"`` (its causal filter then assumes the window starts
  at rest) -- :func:`bound_kind`, recorded per case in ``bounds``.
* JSON: :meth:`MonteCarloResult.save` / :func:`load_results`.
"""
from __future__ import annotations

import json
import math
import multiprocessing
import os
import platform
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from payload_id.evaluation.metrics import metrics_to_dict, paper_metrics

SCHEMA = "payload_id.montecarlo/1"
ALL_METHODS = ("paper", "modal", "ml", "frequency", "rls", "apsa", "batch_ls")
BASELINES = ("rls", "apsa", "batch_ls")
SENSOR_SETS = {"full": "paper_full", "strain": "paper_strain"}
#: the CRLB each method's SD is compared with (see the module docstring; a baseline run with
#: ``initial_state="rest"`` is compared with the "known" bound instead, :func:`bound_kind`)
BOUND_FOR_METHOD = {"paper": "nuisance", "modal": "nuisance", "ml": "nuisance",
                    "rls": "nuisance", "apsa": "nuisance", "batch_ls": "nuisance"}
METHOD_LABELS = {"paper": "paper chain (proposed)", "modal": "modal stage", "ml": "ML (refined)",
                 "frequency": "frequency (fast)", "rls": "RLS", "apsa": "APSA",
                 "batch_ls": "batch LS"}


@dataclass(frozen=True)
class MonteCarloConfig:
    """runs: N per case; seed: run i uses default_rng(seed + i); noise_levels: fractions of each
    channel's RMS; sensor_sets: keys of :data:`SENSOR_SETS`; methods: subset of
    :data:`ALL_METHODS`; workers: 1 (in process) or more processes; baseline_settings:
    {sensor_set: {method: settings dict}} overriding the tuned ones."""

    runs: int = 100
    seed: int = 0
    noise_levels: tuple[float, ...] = (0.05,)
    sensor_sets: tuple[str, ...] = ("full",)
    methods: tuple[str, ...] = ALL_METHODS
    workers: int = 1
    baseline_settings: Mapping[str, Mapping[str, Any]] | None = None

    def __post_init__(self) -> None:
        from payload_id.identification.baselines import TUNING_SEEDS

        if not isinstance(self.runs, int) or self.runs < 1:
            raise ValueError(f"runs must be an integer >= 1, got {self.runs!r}")
        if not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        lo, hi = TUNING_SEEDS[0], TUNING_SEEDS[-1]
        if self.seed <= hi and self.seed + self.runs - 1 >= lo:
            raise ValueError(f"seeds {self.seed}..{self.seed + self.runs - 1} overlap the baseline "
                             f"tuning seeds {lo}..{hi}: choose another seed")
        for lv in self.noise_levels:
            if not (isinstance(lv, (int, float)) and math.isfinite(lv) and lv >= 0):
                raise ValueError(f"noise levels must be finite fractions >= 0, got {lv!r}")
        bad = [s for s in self.sensor_sets if s not in SENSOR_SETS]
        if bad or not self.sensor_sets:
            raise ValueError(f"sensor sets {bad or '()'} unknown: choose from {list(SENSOR_SETS)}")
        badm = [m for m in self.methods if m not in ALL_METHODS]
        if badm or not self.methods:
            raise ValueError(f"methods {badm or '()'} unknown: choose from {list(ALL_METHODS)}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1:
            raise ValueError(f"workers must be an integer >= 1, got {self.workers!r}")

    @property
    def seeds(self) -> list[int]:
        return [self.seed + i for i in range(self.runs)]

    def cases(self) -> list[tuple[str, float]]:
        return [(s, float(lv)) for s in self.sensor_sets for lv in self.noise_levels]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["noise_levels"] = list(self.noise_levels)
        d["sensor_sets"] = list(self.sensor_sets)
        d["methods"] = list(self.methods)
        d["baseline_settings"] = resolved_baseline_settings(self)
        return d


def resolved_baseline_settings(config: MonteCarloConfig) -> dict[str, dict[str, Any]]:
    """{sensor_set: {method: settings dict}} actually used (tuned unless overridden)."""
    from payload_id.identification.baselines import TUNED

    out = {}
    for s in config.sensor_sets:
        per = {m: json.loads(json.dumps(TUNED[s]["settings"][m])) for m in BASELINES}
        if config.baseline_settings and s in config.baseline_settings:
            for m, d in config.baseline_settings[s].items():
                per[m] = json.loads(json.dumps(d))
        out[s] = {m: per[m] for m in BASELINES if m in config.methods}
    return out


def bound_kind(method: str, baseline_settings: Mapping[str, Any] | None = None) -> str:
    """"nuisance" (the method estimates or removes the window's initial state) or "known" (a
    baseline whose regression assumes the window starts at rest, ``initial_state="rest"``)."""
    if method in BASELINES and baseline_settings is not None:
        if baseline_settings.get("regression", {}).get("initial_state", "estimate") == "rest":
            return "known"
    return BOUND_FOR_METHOD.get(method, "nuisance")


# --------------------------------------------------------------------------------------------
# one run
# --------------------------------------------------------------------------------------------
_SCENARIO_CACHE: dict = {}   # (sensor set, noise level) -> Scenario
_CASE_CACHE: dict = {}       # sensor set -> noise-free Window (the same for every noise level)
_BOUND_CACHE: dict = {}      # (sensor set, kind) -> (sd_m, sd_J) of the CRLB at _BOUND_REF_LEVEL
#: noise level at which the CRLB is computed once per (sensor set, kind), then scaled (_crlb)
_BOUND_REF_LEVEL = 1.0


def case_scenario(sensor_set: str, noise: float):
    """The :class:`~payload_id.evaluation.accuracy.Scenario` of a case."""
    from payload_id.evaluation.accuracy import scenarios

    return replace(scenarios(noise)[SENSOR_SETS[sensor_set]], noise=float(noise))


def _clean(sensor_set: str, noise: float):
    """(scenario of the case, its noise-free window). The window is simulated once per sensor
    set: :meth:`Scenario.clean` does not use the noise level."""
    key = (sensor_set, float(noise))
    sc = _SCENARIO_CACHE.get(key)
    if sc is None:
        sc = _SCENARIO_CACHE[key] = case_scenario(sensor_set, noise)
    w = _CASE_CACHE.get(sensor_set)
    if w is None:
        w = sc.clean()[0]
        for a in (w.t, w.tau, w.y):  # shared by every level and seed: nobody may write to it
            a.flags.writeable = False
        _CASE_CACHE[sensor_set] = w
    return sc, w


def noisy_window(sensor_set: str, noise: float, seed: int):
    """The noisy window every method sees in run ``seed`` of a case."""
    from payload_id.identification.pipeline import Window
    from payload_id.simulation.noise import add_noise

    sc, w = _clean(sensor_set, noise)
    y, _ = add_noise(w.y, noise, np.random.default_rng(seed))
    return sc, Window(w.t, w.tau, y, w.channels)


def run_one_method(method: str, window, config, baseline_settings: Mapping[str, Any] | None = None):
    """One :class:`~payload_id.identification.Estimate` of ``method`` on ``window``."""
    if method in BASELINES:
        from payload_id.identification.baselines import identify_baseline, settings_from_dict

        s = None if baseline_settings is None else settings_from_dict(method, baseline_settings)
        return identify_baseline(window, config, method, s)
    from payload_id.evaluation.accuracy import run_method

    return run_method(method, window, config)


def _num(x: float) -> float | None:
    x = float(x)
    return x if math.isfinite(x) else None


def _record(est, wall: float, cpu: float) -> dict[str, Any]:
    modes = []
    for m in est.modes:
        if m.rigid:
            continue
        modes.append({"re": _num(m.eigenvalue.real), "im": _num(m.eigenvalue.imag),
                      "used": bool(m.used), "note": "; ".join(m.notes),
                      "psi": [[_num(v.real), _num(v.imag)] for v in np.asarray(m.psi)]})
    return {"mass": _num(est.mass), "inertia": _num(est.inertia),
            "sd_mass": _num(est.sd_mass), "sd_inertia": _num(est.sd_inertia),
            "status": est.status, "reasons": list(est.reasons), "modes": modes,
            "omega_identified": _num(est.quality.get("omega_identified", math.nan)),
            "seconds": wall, "cpu_seconds": cpu}


def _blas_one_thread():
    from payload_id.threads import single_blas_thread

    return single_blas_thread()


def _run_job(job: tuple) -> tuple[int, int, dict[str, dict]]:
    """(case index, run index, {method: record}) of one (case, seed)."""
    ci, ri, sensor_set, noise, seed, methods, bsettings = job
    sc, window = noisy_window(sensor_set, noise, seed)
    cfg = sc.config()
    out = {}
    with _blas_one_thread():
        for m in methods:
            t0, c0 = time.perf_counter(), time.process_time()
            est = run_one_method(m, window, cfg, bsettings.get(m))
            out[m] = _record(est, time.perf_counter() - t0, time.process_time() - c0)
    return ci, ri, out


# --------------------------------------------------------------------------------------------
# progress bar
# --------------------------------------------------------------------------------------------
class Progress:
    """A one-line text progress bar on ``stream`` (stderr); ``enabled=None`` = only on a TTY."""

    def __init__(self, total: int, label: str = "runs", enabled: bool | None = None,
                 stream=None, width: int = 30):
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            enabled = bool(getattr(self.stream, "isatty", lambda: False)())
        self.enabled, self.total, self.label, self.width = enabled, max(int(total), 1), label, width
        self.done = 0
        self.t0 = time.perf_counter()

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if not self.enabled:
            return
        frac = min(self.done / self.total, 1.0)
        el = time.perf_counter() - self.t0
        eta = el / frac - el if frac > 0 else math.nan
        bar = "#" * int(round(frac * self.width))
        msg = (f"\r[{bar:<{self.width}}] {self.done}/{self.total} {self.label}  {el:5.1f} s"
               f"  ETA {eta:5.1f} s {note}")
        self.stream.write(msg[:120])
        self.stream.flush()

    def close(self) -> None:
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


# --------------------------------------------------------------------------------------------
# results
# --------------------------------------------------------------------------------------------
@dataclass
class CaseResult:
    """One (sensor set, noise level): per-run records per method, metrics, CRLB."""

    sensor_set: str
    noise: float
    truth: tuple[float, float]
    seeds: list[int]
    runs: dict[str, list[dict[str, Any]]]       # method -> records in run order
    crlb: dict[str, list[float] | None] = field(default_factory=dict)  # kind -> [sd_m, sd_J]
    bounds: dict[str, str] = field(default_factory=dict)   # method -> CRLB kind its SD is against

    def estimates(self, method: str) -> np.ndarray:
        """(runs, 2) estimates, NaN where the run gave none."""
        return np.array([[np.nan if r["mass"] is None else r["mass"],
                          np.nan if r["inertia"] is None else r["inertia"]]
                         for r in self.runs[method]], dtype=float).reshape(-1, 2)

    def status_counts(self, method: str) -> dict[str, int]:
        out = {"OK": 0, "WARN": 0, "ERROR": 0}
        for r in self.runs[method]:
            out[r["status"]] = out.get(r["status"], 0) + 1
        return out

    def metrics(self, method: str):
        bound = self.crlb.get(self.bounds.get(method) or BOUND_FOR_METHOD.get(method, "nuisance"))
        return paper_metrics(self.estimates(method), self.truth, bound)

    def seconds(self, method: str) -> np.ndarray:
        return np.array([r["seconds"] for r in self.runs[method]], dtype=float)

    def to_dict(self, timings: bool = True) -> dict[str, Any]:
        runs = {}
        for m, recs in self.runs.items():
            runs[m] = [r if timings else {k: v for k, v in r.items()
                                          if k not in ("seconds", "cpu_seconds")} for r in recs]
        d = {"sensor_set": self.sensor_set, "noise": self.noise, "truth": list(self.truth),
             "seeds": list(self.seeds), "crlb": self.crlb,
             "bounds": {m: self.bounds.get(m) or BOUND_FOR_METHOD.get(m, "nuisance")
                        for m in self.runs},
             "metrics": {m: metrics_to_dict(self.metrics(m)) for m in self.runs},
             "status": {m: self.status_counts(m) for m in self.runs},
             "runs": runs}
        if timings:
            d["median_seconds"] = {m: float(np.median(self.seconds(m))) for m in self.runs}
        return d


@dataclass
class MonteCarloResult:
    config: MonteCarloConfig
    cases: list[CaseResult]
    seconds: float = math.nan
    environment: dict[str, Any] = field(default_factory=dict)

    def case(self, sensor_set: str, noise: float) -> CaseResult:
        for c in self.cases:
            if c.sensor_set == sensor_set and math.isclose(c.noise, noise, rel_tol=0, abs_tol=1e-15):
                return c
        raise KeyError(f"no case ({sensor_set!r}, {noise!r}); have "
                       f"{[(c.sensor_set, c.noise) for c in self.cases]}")

    def to_dict(self, timings: bool = True) -> dict[str, Any]:
        cfg = self.config.to_dict()
        if not timings:
            cfg.pop("workers")  # how the runs were executed, not what they computed
        d = {"schema": SCHEMA, "config": cfg, "cases": [c.to_dict(timings) for c in self.cases]}
        if timings:
            d["seconds"] = self.seconds
            d["environment"] = self.environment
        return d

    def to_json(self, timings: bool = True, indent: int | None = None) -> str:
        return json.dumps(self.to_dict(timings), indent=indent, allow_nan=False,
                          separators=(",", ":") if indent is None else None)

    def save(self, path) -> None:
        with open(path, "w") as fh:
            fh.write(self.to_json(True) + "\n")


def load_results(path) -> MonteCarloResult:
    """Read a JSON written by :meth:`MonteCarloResult.save`."""
    with open(path) as fh:
        d = json.load(fh)
    if d.get("schema") != SCHEMA:
        raise ValueError(f"{path}: not a payload_id Monte Carlo result (schema {d.get('schema')!r})")
    c = dict(d["config"])
    cfg = MonteCarloConfig(runs=c["runs"], seed=c["seed"], noise_levels=tuple(c["noise_levels"]),
                           sensor_sets=tuple(c["sensor_sets"]), methods=tuple(c["methods"]),
                           workers=c.get("workers", 1), baseline_settings=c.get("baseline_settings"))
    cases = [CaseResult(x["sensor_set"], x["noise"], tuple(x["truth"]), x["seeds"], x["runs"],
                        x.get("crlb", {}), x.get("bounds", {})) for x in d["cases"]]
    return MonteCarloResult(cfg, cases, d.get("seconds", math.nan), d.get("environment", {}))


def _reference_bound(sensor_set: str, kind: str) -> tuple[float, float] | None:
    """CRLB SDs of ``kind`` at the noise level :data:`_BOUND_REF_LEVEL`, computed once."""
    key = (sensor_set, kind)
    if key not in _BOUND_CACHE:
        with _blas_one_thread():
            b = case_scenario(sensor_set, _BOUND_REF_LEVEL).bound(kind)
        _BOUND_CACHE[key] = None if b is None else (float(b.sd[0]), float(b.sd[1]))
    return _BOUND_CACHE[key]


def _crlb(sensor_set: str, noise: float) -> dict[str, list[float] | None]:
    """{kind: [sd_m, sd_J]} of a case. The noise SDs of :meth:`Scenario.bound` are the level x
    each clean channel's RMS, so the Fisher information scales as 1 / level^2 and the bound's
    SDs linearly with the level: computed once at :data:`_BOUND_REF_LEVEL` and scaled (equal to
    a direct computation to ~1e-15 relative)."""
    out: dict[str, list[float] | None] = {}
    for kind in ("nuisance", "known"):
        if noise <= 0:
            out[kind] = None
            continue
        ref = _reference_bound(sensor_set, kind)
        f = float(noise) / _BOUND_REF_LEVEL
        out[kind] = None if ref is None else [ref[0] * f, ref[1] * f]
    return out


def run_monte_carlo(config: MonteCarloConfig | None = None, progress: bool | None = None,
                    stream=None, **overrides) -> MonteCarloResult:
    """Run the study (``overrides`` are MonteCarloConfig fields, e.g. ``runs=10``)."""
    config = replace(config or MonteCarloConfig(), **overrides) if overrides else \
        (config or MonteCarloConfig())
    t0 = time.perf_counter()
    bset = resolved_baseline_settings(config)
    cases = config.cases()
    jobs = [(ci, ri, s, lv, seed, tuple(config.methods), bset[s])
            for ci, (s, lv) in enumerate(cases) for ri, seed in enumerate(config.seeds)]
    bar = Progress(len(jobs) + len(cases), "runs", progress, stream)
    results: list[list[dict | None]] = [[None] * config.runs for _ in cases]
    crlbs = []
    for s, lv in cases:
        crlbs.append(_crlb(s, lv))
        bar.update(1, "(CRLB)")
    for s in config.sensor_sets:
        _clean(s, 0.0)  # the noise-free windows, simulated once here (forked workers inherit them)
    if config.workers == 1:
        for job in jobs:
            ci, ri, rec = _run_job(job)
            results[ci][ri] = rec
            bar.update(1)
    else:
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        with ctx.Pool(config.workers) as pool:
            for ci, ri, rec in pool.imap_unordered(_run_job, jobs, chunksize=1):
                results[ci][ri] = rec
                bar.update(1)
    bar.close()
    out = []
    for ci, (s, lv) in enumerate(cases):
        sc = case_scenario(s, lv)
        runs = {m: [results[ci][ri][m] for ri in range(config.runs)] for m in config.methods}
        bounds = {m: bound_kind(m, bset[s].get(m)) for m in config.methods}
        out.append(CaseResult(s, lv, (float(sc.truth[0]), float(sc.truth[1])), config.seeds,
                              runs, crlbs[ci], bounds))
    env = {"python": platform.python_version(), "numpy": np.__version__,
           "machine": platform.machine(), "cpu_count": os.cpu_count(), "workers": config.workers}
    return MonteCarloResult(config, out, time.perf_counter() - t0, env)


# --------------------------------------------------------------------------------------------
# tuning of the baselines on separate seeds
# --------------------------------------------------------------------------------------------
def tune_baselines(sensor_set: str = "full", noise: float = 0.05,
                   methods: Sequence[str] = BASELINES, seeds: Iterable[int] | None = None,
                   grid: Mapping[str, Mapping[str, Sequence]] | None = None,
                   progress: bool | None = None) -> dict[str, dict[str, Any]]:
    """Grid-search the baselines' settings on the tuning seeds (never used by the evaluation);
    returns {method: tune() result} (see :func:`payload_id.identification.baselines.tune`).
    APSA's grid optimum is then refined one parameter at a time on wider axes
    (:func:`~payload_id.identification.baselines.refine`,
    :data:`~payload_id.identification.baselines.APSA_REFINE_AXES`; its result has "edges")."""
    from payload_id.identification.baselines import (APSA_REFINE_AXES, TUNING_SEEDS, refine,
                                                     settings_from_dict, tune)

    seeds = list(TUNING_SEEDS if seeds is None else seeds)
    windows = []
    sc = None
    for seed in seeds:
        sc, w = noisy_window(sensor_set, noise, seed)
        windows.append(w)
    cfg = sc.config()
    out = {}
    bar = Progress(len(methods), "baselines tuned", progress)
    with _blas_one_thread():
        for m in methods:
            out[m] = tune(m, windows, cfg, sc.truth, grid)
            if m == "apsa" and grid is None:
                out[m] = refine(m, windows, cfg, sc.truth,
                                settings_from_dict(m, out[m]["settings"]), APSA_REFINE_AXES)
            bar.update(1, m)
    bar.close()
    return out
