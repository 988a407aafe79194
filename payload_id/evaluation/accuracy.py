"""Monte Carlo accuracy study of the identifiers against the Cramér-Rao bound.

``accuracy_report(seeds=50)`` simulates the scenarios below, identifies every noisy window with
the requested methods and prints, per scenario and method: bias, SD, SD / CRLB, the reported SD
against the empirical SD (calibration), the coverage of nominal 95 % intervals, status counts
and timings. ``payload-id accuracy`` prints it; docs/accuracy.md holds a measured copy.

Scenarios (all: paper plant of Table 1, tau = 50 sin(3.5 t), dt = 1 ms, noise SD = ``noise``
x RMS of each noise-free channel over the window, white Gaussian, one seed per run):

========================  ==================================================================
paper_full                all six states, window 0..1.8 s (starts at rest)
paper_strain              encoder + gyro + strain gauges at 0.1/0.4/0.7 m, window 0..1.8 s
mid_motion_full           all states; the torque is a continuous sine (bursts every 1.8 s), the
                          1.8 s window starts at 0.75 s: non-zero, unknown initial state
mid_motion_strain         the same with the strain-gauge set
mismatch_6on2             plant with 6 assumed modes, identifier with 2 (full states of the
                          identifier's model): the model-mismatch flag must rise
matched_6on6              plant and identifier with 6 modes: no mismatch (false-alarm rate)
nonlinear_full            the nonlinear plant (Eq. 9) with the linear identification model
========================  ==================================================================

Methods: ``paper`` (the paper's chain), ``modal`` (:mod:`payload_id.identification.robust`),
``modal_all`` (the modal stage with ``modal_frequency_terms="all"``: every mode's frequency
tied to the payload),
``ml`` (:mod:`payload_id.identification.refine`, initial state estimated) and ``ml_rest``
(the same with x0 = 0 known; only meaningful for windows that start at rest).
"""
from __future__ import annotations

import datetime
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable, Sequence

import numpy as np

from payload_id.evaluation.crlb import CrlbResult, crlb
from payload_id.identification.estimate import ERROR, OK, WARN, Estimate
from payload_id.identification.pipeline import IdentifierConfig, Window
from payload_id.model.manipulator import ManipulatorModel
from payload_id.model.parameters import PAPER_PLANT, PlantParameters
from payload_id.model.sensors import SensorSet, full_state_sensors, strain_gauge_sensors
from payload_id.simulation.excitation import PaperBurst
from payload_id.simulation.noise import add_noise
from payload_id.simulation.plant import Plant


@dataclass(frozen=True)
class Scenario:
    """A simulated window: ``plant`` observed by ``sensors``, identified with the model
    ``identifier_plant`` / ``identifier_sensors`` (channel names must be a subset of the plant's);
    the record starts at rest at t = 0 and the window is [start, start + duration)."""

    name: str
    plant: PlantParameters
    sensors: SensorSet
    identifier_plant: PlantParameters
    identifier_sensors: SensorSet
    excitation: Callable = PaperBurst()
    start: float = 0.0
    duration: float = 1.8
    dt: float = 1e-3
    noise: float = 0.05
    description: str = ""
    linear: bool = True

    @property
    def truth(self) -> np.ndarray:
        return np.array([self.plant.payload_mass, self.plant.payload_inertia])

    def clean(self) -> tuple[Window, np.ndarray]:
        """The noise-free window (identifier channels) and the true state at its start."""
        k0 = int(round(self.start / self.dt))
        n = int(round(self.duration / self.dt))
        t = np.arange(k0 + n) * self.dt
        res = Plant(ManipulatorModel(self.plant), self.sensors, self.dt,
                    linear=self.linear).simulate(self.excitation(t))
        idx = [self.sensors.names.index(c) for c in self.identifier_sensors.names]
        y = res.y[idx, k0:]
        return Window(res.t[k0:], res.tau[k0:], y, self.identifier_sensors.names), res.x[:, k0]

    def config(self, method: str = "paper", **options) -> IdentifierConfig:
        return IdentifierConfig(self.identifier_plant, self.identifier_sensors, options=options)

    def bound(self, initial_state: str = "nuisance") -> CrlbResult | None:
        """CRLB of the window; None when the identifier's model differs from the plant."""
        if not self.linear or self.plant.replace(payload_mass=0.0, payload_inertia=0.0) != \
                self.identifier_plant.replace(payload_mass=0.0, payload_inertia=0.0) \
                or self.sensors != self.identifier_sensors:
            return None
        w, x0 = self.clean()
        return crlb(self.plant, self.sensors, w.tau, self.dt, noise_level=self.noise, x0=x0,
                    initial_state=initial_state)


def scenarios(noise: float = 0.05) -> dict[str, Scenario]:
    p2 = PAPER_PLANT
    p6 = PAPER_PLANT.replace(n_modes=6)
    full2, strain = full_state_sensors(2), strain_gauge_sensors()
    cont = PaperBurst(period=PaperBurst().duration)
    return {
        "paper_full": Scenario("paper_full", p2, full2, p2, full2, noise=noise,
                               description="paper scenario, all six states, window at rest"),
        "paper_strain": Scenario("paper_strain", p2, strain, p2, strain, noise=noise,
                                 description="encoder + gyro + 3 strain gauges, window at rest"),
        "mid_motion_full": Scenario("mid_motion_full", p2, full2, p2, full2, excitation=cont,
                                    start=0.75, noise=noise,
                                    description="all states, window starts mid-motion (0.75 s)"),
        "mid_motion_strain": Scenario("mid_motion_strain", p2, strain, p2, strain,
                                      excitation=cont, start=0.75, noise=noise,
                                      description="strain set, window starts mid-motion"),
        "mismatch_6on2": Scenario("mismatch_6on2", p6, full_state_sensors(6), p2, full2,
                                  noise=noise, description="6-mode plant, 2-mode identifier"),
        "matched_6on6": Scenario("matched_6on6", p6, full_state_sensors(6), p6,
                                 full_state_sensors(6), noise=noise,
                                 description="6-mode plant, 6-mode identifier"),
        "nonlinear_full": Scenario("nonlinear_full", p2, full2, p2, full2, noise=noise,
                                   linear=False,
                                   description="nonlinear plant (Eq. 9), linear identifier"),
    }


def run_method(method: str, window: Window, config: IdentifierConfig) -> Estimate:
    """One identification with ``method`` in paper / modal / modal_all / ml / ml_rest /
    frequency."""
    from payload_id.identification.pipeline import identify
    from payload_id.identification.refine import identify_ml
    from payload_id.identification.robust import identify_modal

    if method == "paper":
        return identify(window, config.replace(method="paper"))
    if method == "modal":
        return identify_modal(window, config)
    if method == "modal_all":
        opts = dict(config.options)
        opts["modal_frequency_terms"] = "all"
        return identify_modal(window, config.replace(options=opts))
    if method == "ml":
        return identify_ml(window, config)
    if method == "ml_rest":
        opts = dict(config.options)
        opts["initial_state"] = "rest"
        return identify_ml(window, config.replace(options=opts))
    if method == "frequency":
        return identify(window, config.replace(method="frequency"))
    raise ValueError(f"unknown method {method!r}: paper, modal, modal_all, ml, ml_rest or "
                     "frequency")


@dataclass
class MonteCarlo:
    """Per-run results of one scenario and method."""

    scenario: str
    method: str
    truth: np.ndarray
    estimates: np.ndarray            # (n, 2), NaN where no estimate
    reported_sd: np.ndarray          # (n, 2)
    covariances: np.ndarray          # (n, 2, 2)
    status: list[str]
    reasons: list[list[str]]
    seconds: np.ndarray
    cpu_seconds: np.ndarray

    @property
    def n(self) -> int:
        return len(self.status)

    @property
    def valid(self) -> np.ndarray:
        return np.all(np.isfinite(self.estimates), axis=1)

    def stats(self, bound: CrlbResult | None = None) -> dict[str, float]:
        v = self.valid
        out: dict[str, float] = {"runs": float(self.n), "estimates": float(v.sum()),
                                 "ok": float(sum(s == OK for s in self.status)),
                                 "warn": float(sum(s == WARN for s in self.status)),
                                 "error": float(sum(s == ERROR for s in self.status)),
                                 "mismatch_flagged": float(sum(
                                     any("mismatch" in r for r in rs) for rs in self.reasons)),
                                 "median_ms": 1e3 * float(np.median(self.seconds)),
                                 "median_cpu_ms": 1e3 * float(np.median(self.cpu_seconds))}
        if v.sum() < 2:
            return out
        e = self.estimates[v]
        err = e - self.truth
        sd = e.std(axis=0, ddof=1)
        for k, name in enumerate(("mass", "inertia")):
            out[f"{name}_bias_pct"] = 100 * float(err[:, k].mean() / self.truth[k])
            out[f"{name}_bias_se_pct"] = 100 * float(sd[k] / math.sqrt(v.sum()) / self.truth[k])
            out[f"{name}_sd"] = float(sd[k])
            out[f"{name}_rsd_pct"] = 100 * float(sd[k] / self.truth[k])
            out[f"{name}_max_err_pct"] = 100 * float(np.max(np.abs(err[:, k])) / self.truth[k])
            rep = self.reported_sd[v, k]
            if np.all(np.isfinite(rep)):
                out[f"{name}_reported_sd"] = float(np.sqrt(np.mean(rep**2)))
                out[f"{name}_calibration"] = float(np.sqrt(np.mean(rep**2)) / sd[k])
                out[f"{name}_coverage95"] = float(np.mean(np.abs(err[:, k]) <= 1.959964 * rep))
            if bound is not None:
                out[f"{name}_crlb_sd"] = float(bound.sd[k])
                out[f"{name}_sd_over_crlb"] = float(sd[k] / bound.sd[k])
        cov = self.covariances[v]
        if np.all(np.isfinite(cov)):
            try:
                d2 = np.einsum("ni,nij,nj->n", err, np.linalg.inv(cov), err)
                out["joint_coverage95"] = float(np.mean(d2 <= 5.991465))
            except np.linalg.LinAlgError:
                pass
        out["correlation"] = float(np.corrcoef(e.T)[0, 1])
        return out


def monte_carlo(scenario: Scenario, methods: Sequence[str], seeds: Iterable[int],
                options: dict | None = None) -> dict[str, MonteCarlo]:
    """Identify ``len(seeds)`` noisy copies of the scenario's window with every method."""
    clean, _ = scenario.clean()
    config = scenario.config(**(options or {}))
    rows: dict[str, dict[str, list]] = {m: {"e": [], "sd": [], "cov": [], "st": [], "rs": [],
                                            "t": [], "c": []} for m in methods}
    for seed in seeds:
        y, _ = add_noise(clean.y, scenario.noise, np.random.default_rng(seed))
        w = Window(clean.t, clean.tau, y, clean.channels)
        for m in methods:
            t0, c0 = time.perf_counter(), time.process_time()
            est = run_method(m, w, config)
            r = rows[m]
            r["t"].append(time.perf_counter() - t0)
            r["c"].append(time.process_time() - c0)
            r["e"].append([est.mass, est.inertia])
            r["sd"].append([est.sd_mass, est.sd_inertia])
            r["cov"].append(np.asarray(est.covariance, float))
            r["st"].append(est.status)
            r["rs"].append(list(est.reasons))
    return {m: MonteCarlo(scenario.name, m, scenario.truth, np.array(r["e"], float),
                          np.array(r["sd"], float), np.array(r["cov"], float), r["st"], r["rs"],
                          np.array(r["t"]), np.array(r["c"]))
            for m, r in rows.items()}


DEFAULT_PLAN = {
    "paper_full": ("paper", "modal", "modal_all", "ml", "ml_rest"),
    "paper_strain": ("modal", "modal_all", "ml", "ml_rest"),
    "mid_motion_full": ("modal", "modal_all", "ml"),
    "mid_motion_strain": ("modal", "ml"),
    "mismatch_6on2": ("modal", "ml"),
    "matched_6on6": ("modal", "ml"),
    "nonlinear_full": ("modal", "modal_all", "ml"),
}

#: The issue's acceptance targets, checked by :func:`check_targets`.
TARGETS = (
    # scenario, method, statistic, comparison, value, text
    ("paper_full", "ml", "mass_bias_pct", "abs<", 0.05, "ML |bias| m_e < 0.05 %"),
    ("paper_full", "ml", "inertia_bias_pct", "abs<", 0.05, "ML |bias| J_e < 0.05 %"),
    ("paper_full", "ml", "mass_sd_over_crlb", "<=", 1.2, "ML SD(m_e) <= 1.2 CRLB"),
    ("paper_full", "ml", "inertia_sd_over_crlb", "<=", 1.2, "ML SD(J_e) <= 1.2 CRLB"),
    ("paper_full", "modal", "mass_bias_pct", "abs<", 1.0, "modal |bias| m_e < 1 %"),
    ("paper_full", "modal", "inertia_bias_pct", "abs<", 1.0, "modal |bias| J_e < 1 %"),
    ("paper_full", "modal", "mass_rsd_pct", "<", 2.0, "modal RSD m_e < 2 %"),
    ("paper_full", "modal", "inertia_rsd_pct", "<", 2.0, "modal RSD J_e < 2 %"),
    ("paper_strain", "ml", "mass_sd_over_crlb", "<=", 1.3, "strain ML SD(m_e) <= 1.3 CRLB"),
    ("paper_strain", "ml", "inertia_sd_over_crlb", "<=", 1.3, "strain ML SD(J_e) <= 1.3 CRLB"),
    ("paper_strain", "ml", "mass_bias_pct", "abs<", 0.1, "strain ML |bias| m_e < 0.1 %"),
    ("paper_strain", "ml", "inertia_bias_pct", "abs<", 0.1, "strain ML |bias| J_e < 0.1 %"),
    ("paper_full", "ml", "mass_calibration", "within", 0.25, "reported SD(m_e) within 25 %"),
    ("paper_full", "ml", "inertia_calibration", "within", 0.25, "reported SD(J_e) within 25 %"),
    ("paper_full", "ml", "mass_coverage95", "in", (0.90, 0.99), "95 % coverage m_e in 90-99 %"),
    ("paper_full", "ml", "inertia_coverage95", "in", (0.90, 0.99), "95 % coverage J_e in 90-99 %"),
    ("paper_strain", "ml", "mass_calibration", "within", 0.25, "strain: reported SD(m_e) within 25 %"),
    ("paper_strain", "ml", "inertia_calibration", "within", 0.25, "strain: reported SD(J_e) within 25 %"),
    ("mid_motion_full", "ml", "mass_sd_over_crlb", "<=", 1.2, "mid-motion ML SD(m_e) <= 1.2 CRLB"),
    ("mid_motion_full", "ml", "inertia_sd_over_crlb", "<=", 1.2, "mid-motion ML SD(J_e) <= 1.2 CRLB"),
    ("mid_motion_full", "ml", "mass_bias_pct", "abs<", 0.05, "mid-motion ML |bias| m_e < 0.05 %"),
    ("mid_motion_full", "ml", "inertia_bias_pct", "abs<", 0.05, "mid-motion ML |bias| J_e < 0.05 %"),
)


def check_targets(results: dict[str, dict[str, dict[str, float]]]) -> list[tuple[str, float, bool]]:
    """[(text, measured value, met)] for every target whose scenario/method was run."""
    out = []
    for scen, meth, stat, cmp, val, text in TARGETS:
        s = results.get(scen, {}).get(meth)
        if s is None or stat not in s:
            continue
        x = s[stat]
        if cmp == "abs<":
            ok = abs(x) < val
        elif cmp == "<":
            ok = x < val
        elif cmp == "<=":
            ok = x <= val
        elif cmp == "within":
            ok = abs(x - 1.0) <= val
        else:
            ok = val[0] <= x <= val[1]
        out.append((text, float(x), bool(ok)))
    return out


@dataclass
class AccuracyReport:
    """Statistics per scenario and method, the CRLBs, the targets and the printable text."""

    seeds: int
    noise: float
    stats: dict[str, dict[str, dict[str, float]]]
    bounds: dict[str, dict[str, CrlbResult | None]]
    targets: list[tuple[str, float, bool]]
    date: str
    text: str = field(default="", repr=False)

    def __str__(self) -> str:
        return self.text


def _fmt(x: float | None, spec: str = ".3g") -> str:
    if x is None or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "-"
    return format(x, spec)


def accuracy_report(seeds: int = 50, noise: float = 0.05, plan: dict | None = None,
                    first_seed: int = 0, progress: Callable[[str], None] | None = None
                    ) -> AccuracyReport:
    """Run the Monte Carlo study and build the report (``print(report)`` for the tables).

    Scenario ``name`` runs seeds ``first_seed + 1000 i`` .. ``+ seeds - 1``, ``i`` its index in
    :data:`DEFAULT_PLAN` (scenarios outside it follow), whatever else ``plan`` holds."""
    plan = dict(DEFAULT_PLAN if plan is None else plan)
    scen = scenarios(noise)
    stats: dict[str, dict[str, dict[str, float]]] = {}
    bounds: dict[str, dict[str, CrlbResult | None]] = {}
    order = list(DEFAULT_PLAN)
    for k, (name, methods) in enumerate(plan.items()):
        # a scenario's seeds follow from its place in the default plan, not in this plan, so a
        # one-scenario run (--scenario NAME) reproduces that scenario's row of the full report
        k = order.index(name) if name in DEFAULT_PLAN else len(order) + k
        sc = scen[name]
        if progress:
            progress(f"{name}: {seeds} seeds x {', '.join(methods)}")
        b_n, b_k = sc.bound("nuisance"), sc.bound("known")
        bounds[name] = {"nuisance": b_n, "known": b_k}
        mc = monte_carlo(sc, methods, range(first_seed + 1000 * k, first_seed + 1000 * k + seeds))
        stats[name] = {}
        for m, r in mc.items():
            # the bound that applies to the estimator: x0 known only for ml_rest
            stats[name][m] = r.stats(b_k if m == "ml_rest" else b_n)
    targets = check_targets(stats)
    date = datetime.date.today().isoformat()
    rep = AccuracyReport(seeds, noise, stats, bounds, targets, date)
    rep.text = format_report(rep, scen)
    return rep


def format_report(rep: AccuracyReport, scen: dict[str, Scenario] | None = None) -> str:
    scen = scen or scenarios(rep.noise)
    lines = [f"payload_id accuracy report, {rep.date}: {rep.seeds} seeds, noise "
             f"{100 * rep.noise:g} % of each channel's RMS", ""]
    lines.append("Cramér-Rao bounds (SD; x0 nuisance = initial state estimated, known = at rest)")
    lines.append("| scenario | x0 | SD(m_e) kg | SD(J_e) kg m^2 | rel m_e % | rel J_e % | corr |")
    lines.append("|---|---|---|---|---|---|---|")
    for name, bb in rep.bounds.items():
        for kind, b in bb.items():
            if b is None:
                continue
            lines.append(f"| {name} | {kind} | {b.sd[0]:.4g} | {b.sd[1]:.4g} | "
                         f"{100 * b.relative_sd[0]:.3g} | {100 * b.relative_sd[1]:.3g} | "
                         f"{b.correlation:.3f} |")
    lines.append("")
    lines.append("| scenario | method | est/OK/WARN/ERR | bias m % (se) | bias J % (se) | SD m | SD J "
                 "| SD/CRLB m | SD/CRLB J | rep/emp SD m | rep/emp SD J | cover95 m | cover95 J "
                 "| mismatch flagged | median ms |")
    lines.append("|" + "---|" * 15)
    for name, per in rep.stats.items():
        for m, s in per.items():
            lines.append(
                f"| {name} | {m} | {int(s['estimates'])}/{int(s['ok'])}/{int(s['warn'])}/"
                f"{int(s['error'])} | {_fmt(s.get('mass_bias_pct'), '+.4f')} "
                f"({_fmt(s.get('mass_bias_se_pct'), '.2g')}) | "
                f"{_fmt(s.get('inertia_bias_pct'), '+.4f')} ({_fmt(s.get('inertia_bias_se_pct'), '.2g')}) | "
                f"{_fmt(s.get('mass_sd'), '.4g')} | {_fmt(s.get('inertia_sd'), '.4g')} | "
                f"{_fmt(s.get('mass_sd_over_crlb'), '.3f')} | {_fmt(s.get('inertia_sd_over_crlb'), '.3f')} | "
                f"{_fmt(s.get('mass_calibration'), '.3f')} | {_fmt(s.get('inertia_calibration'), '.3f')} | "
                f"{_fmt(s.get('mass_coverage95'), '.2f')} | {_fmt(s.get('inertia_coverage95'), '.2f')} | "
                f"{int(s['mismatch_flagged'])}/{int(s['runs'])} | {_fmt(s.get('median_ms'), '.0f')} |")
    lines.append("")
    if rep.targets:
        lines.append("Targets")
        for text, x, ok in rep.targets:
            lines.append(f"- [{'x' if ok else ' '}] {text}: measured {x:.4g}"
                         + ("" if ok else "  (NOT MET)"))
        if 2 <= rep.seeds < 20:
            lines.append(f"- note: from {rep.seeds} seeds an SD is known to about "
                         f"{100 / math.sqrt(2 * (rep.seeds - 1)):.0f} % (1 / sqrt(2 (n - 1))), "
                         "so these checks can fail by chance; docs/accuracy.md judges them on "
                         "50 seeds")
    return "\n".join(lines)
