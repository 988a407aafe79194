"""``payload-id reproduce``: the paper's whole evaluation (Section 4, Tables 2-4, Figures 3-11)
in one call, with our methods beside the paper's.

``reproduce(out="reproduce", runs=100, workers=2)`` runs the Monte Carlo study
(:mod:`payload_id.evaluation.montecarlo`), writes ``results.json``, PNG figures analogous to the
paper's Figures 3-11 (:mod:`payload_id.evaluation.figures`) and ``report.md`` with the Table 2,
3 and 4 analogues, the statistics of every case, the baselines' tuning, a section on where our
numbers differ from the paper's and why, and the timings. Returns a :class:`ReproduceResult`.
"""
from __future__ import annotations

import datetime
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from payload_id.evaluation.metrics import paper_metrics
from payload_id.evaluation.montecarlo import (ALL_METHODS, BASELINES, METHOD_LABELS,
                                              MonteCarloConfig, MonteCarloResult, noisy_window,
                                              run_monte_carlo)
from payload_id.model.manipulator import ManipulatorModel
from payload_id.model.parameters import PAPER_PLANT, PAPER_PLANT_PRINTED, PAPER_TABLE4_AMV

#: The paper's Table 4 (10 simulations): per-run (m_e, J_e) of each method, as printed.
PAPER_TABLE4_RUNS = {
    "proposed": [(99.6703, 201.1777), (101.5996, 198.3134), (101.6014, 199.2484),
                 (102.5959, 202.4915), (99.4926, 199.5160), (102.4911, 199.4401),
                 (101.3892, 198.4393), (100.4916, 200.4166), (101.5955, 199.3512),
                 (98.9814, 198.4253)],
    "rls": [(99.2730, 199.8258), (99.2729, 197.8104), (98.7180, 197.9906), (99.2093, 199.5080),
            (97.8406, 197.7941), (95.3401, 195.5997), (95.4243, 196.6997), (98.0171, 196.9188),
            (98.9264, 198.0419), (99.0898, 199.3663)],
    "apsa": [(100.1103, 199.4947), (101.2102, 198.8921), (98.9655, 195.2928), (101.0607, 198.9590),
             (99.3710, 199.4952), (98.2425, 198.7861), (99.8859, 198.0171), (97.3875, 199.8103),
             (102.8673, 198.8404), (101.0377, 199.9468)],
}
#: Table 2 and 3 as printed (original | identified).
PAPER_TABLE2 = {"original": [(2.5887e-13, 29.452), (2.8334e-06, 988.78)],
                "identified": [(1.9474e-04, 29.452), (-2.2964e-07, 988.78)]}
PAPER_TABLE3 = {  # imaginary parts (real parts ~1e-11 or below), mode 2 then mode 3
    "original": [(-3.3954e-02, 8.0349e-03, -2.0313e-03), (1.0113e-03, 5.6450e-04, -5.6848e-05)],
    "identified": [(-3.2966e-02, 7.8011e-03, -1.9722e-03), (8.8203e-04, 4.9232e-04, 4.9579e-05)],
}
PAPER_METHOD_OF = {"paper": "proposed", "rls": "rls", "apsa": "apsa"}
DEFAULT_NOISE_LEVELS = (1e-4, 0.01, 0.05)
DEFAULT_SENSOR_SETS = ("full", "strain")
FIGURES = {
    "fig03": "fig03_input_torque.png", "fig04": "fig04_rigid_response.png",
    "fig05": "fig05_modal_response.png", "fig06": "fig06_okid_prediction_error.png",
    "fig07": "fig07_singular_values.png", "fig08": "fig08_validation.png",
    "fig09": "fig09_absolute_errors.png", "fig10": "fig10_mad_sd.png", "fig11": "fig11_rsd.png",
}


@dataclass
class ReproduceResult:
    out: Path
    report: Path
    results_json: Path
    figures: dict[str, Path]
    montecarlo: MonteCarloResult
    seconds: dict[str, float]
    text: str = field(default="", repr=False)


# --------------------------------------------------------------------------------------------
# the paper chain's internals (OKID prediction error, singular values, realization)
# --------------------------------------------------------------------------------------------
def paper_chain_details(window, config) -> dict[str, Any]:
    """OKID/ERA of the paper chain on ``window`` as :func:`pipeline.identify` runs them
    (:func:`pipeline.realize`), plus the one-step prediction error of the observer model in
    physical units. Raises ValueError with the chain's reason when it cannot realize."""
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.okid import observer_regressor
    from payload_id.identification.pipeline import check_window, realize

    est = Estimate()
    r = realize(window, config, est) if check_window(window, config, est) is not None else None
    if r is None:
        raise ValueError("; ".join(est.reasons))
    p, df = r.okid.observer_order, config.direct_feedthrough
    blocks = r.okid.observer_markov if df else r.okid.observer_markov[1:]
    resid = (r.ys[:, p:] - np.hstack(blocks) @ observer_regressor(r.u, r.ys, p, df)) \
        * r.y_scale[:, None]
    return {"okid": r.okid, "residual": resid, "t_residual": window.t[p:],
            "order": r.era.order, "singular_values": r.era.singular_values,
            "realization": r.era, "y_scale": r.y_scale, "u_scale": r.u_scale}


def simulate_realization(real, tau: np.ndarray, y_scale: np.ndarray, u_scale: float) -> np.ndarray:
    """Response (m, K) of an ERA realization (scaled units) to ``tau`` from rest, physical units."""
    a, b, c, d = real.a, real.b[:, 0], real.c, real.d[:, 0]
    x = np.zeros(a.shape[0])
    y = np.empty((c.shape[0], tau.size))
    with np.errstate(all="ignore"):
        for k, uk in enumerate(tau / u_scale):
            y[:, k] = c @ x + d * uk
            x = a @ x + b * uk
    return y * y_scale[:, None]


def state_mode_shape(psi: np.ndarray, lam: complex) -> np.ndarray:
    """The displacement part of the unit-norm state eigenvector [psi; lambda psi] of Ac, phased so
    that its velocity part's largest component is real positive (the paper's Table 3 form)."""
    psi = np.asarray(psi, dtype=complex)
    v = np.concatenate([psi, lam * psi])
    v = v / np.linalg.norm(v)
    vel = v[psi.size:]
    k = int(np.argmax(np.abs(vel)))
    v = v * np.exp(-1j * np.angle(vel[k]))
    return v[:psi.size]


def mac(a: np.ndarray, b: np.ndarray) -> float:
    """Modal assurance criterion |a^H b|^2 / (|a|^2 |b|^2)."""
    a, b = np.asarray(a, complex), np.asarray(b, complex)
    return float(abs(np.vdot(a, b)) ** 2 / (np.vdot(a, a).real * np.vdot(b, b).real))


def original_modes(plant=PAPER_PLANT) -> list[tuple[complex, np.ndarray]]:
    """(eigenvalue, generalised psi) of the flexible modes of the linearized model."""
    m = ManipulatorModel(plant)
    omega, v = m.undamped_modes
    out = []
    for j in range(1, len(omega)):
        psi = v[:, j] / np.linalg.norm(v[:, j])
        psi = psi * np.sign(psi[np.argmax(np.abs(psi))])
        out.append((complex(0.0, omega[j]), psi.astype(complex)))
    return out


def _match_modes(records: list[dict], targets: Sequence[float], tol: float = 0.2) -> list[dict]:
    """Per target frequency: the run's mode nearest to it within ``tol`` (relative), or None."""
    out = []
    for w0 in targets:
        found = []
        for rec in records:
            best = None
            for m in rec.get("modes", []):
                if m["im"] is None or m["im"] <= 0:
                    continue
                err = abs(m["im"] - w0) / w0
                if err < tol and (best is None or err < best[0]):
                    best = (err, m)
            found.append(None if best is None else best[1])
        out.append(found)
    return out


# --------------------------------------------------------------------------------------------
# formatting helpers
# --------------------------------------------------------------------------------------------
def _f(x, spec=".4f") -> str:
    if x is None:
        return "-"
    try:
        x = float(x)
    except (TypeError, ValueError):
        return str(x)
    return format(x, spec) if math.isfinite(x) else "-"


def _e(x, spec=".4e") -> str:
    return _f(x, spec)


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out


# --------------------------------------------------------------------------------------------
# the report
# --------------------------------------------------------------------------------------------
def reproduce(out: str | Path = "reproduce", runs: int = 100, seed: int = 0,
              noise_levels: Sequence[float] = DEFAULT_NOISE_LEVELS,
              sensor_sets: Sequence[str] = DEFAULT_SENSOR_SETS,
              methods: Sequence[str] = ALL_METHODS, workers: int = 2,
              progress: bool | None = None, figures: bool = True,
              baseline_settings: dict | None = None, command: str | None = None) -> ReproduceResult:
    """Run the study and write ``out``/report.md, results.json and the figures."""
    t_start = time.perf_counter()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    levels = tuple(float(x) for x in noise_levels)
    if 0.05 not in levels:
        levels = levels + (0.05,)
    sets = tuple(sensor_sets)
    if "full" not in sets:
        sets = ("full",) + sets
    cfg = MonteCarloConfig(runs=runs, seed=seed, noise_levels=levels, sensor_sets=sets,
                           methods=tuple(methods), workers=workers,
                           baseline_settings=baseline_settings)
    mc = run_monte_carlo(cfg, progress=progress)
    results_json = out / "results.json"
    mc.save(results_json)
    t_mc = time.perf_counter() - t_start

    t0 = time.perf_counter()
    details = _details(cfg)
    t_details = time.perf_counter() - t0
    t0 = time.perf_counter()
    figs = _figures(out, mc, details) if figures else {}
    t_figs = time.perf_counter() - t0
    seconds = {"monte_carlo": t_mc, "details": t_details, "figures": t_figs}
    text = _report(mc, details, figs, seconds, command, time.perf_counter() - t_start)
    report = out / "report.md"
    report.write_text(text)
    seconds["total"] = time.perf_counter() - t_start
    return ReproduceResult(out, report, results_json, figs, mc, seconds, text)


def _details(cfg: MonteCarloConfig) -> dict[str, Any]:
    """Example windows, the paper chain's internals, noise-free runs of every method, the
    cutoff sweep of the baselines."""
    from payload_id.evaluation.montecarlo import run_one_method
    from payload_id.identification.baselines import (build_regression, default_settings,
                                                     fit_batch_ls, fit_rls, settings_from_dict)
    from payload_id.simulation.plant import Plant

    sc, clean = noisy_window("full", 0.0, cfg.seed)
    _, noisy = noisy_window("full", 0.05, cfg.seed)
    _, tiny = noisy_window("full", 1e-4, cfg.seed)
    config = sc.config()
    d: dict[str, Any] = {"clean": clean, "noisy": noisy, "sensors": sc.sensors}
    d["chain_clean"] = paper_chain_details(clean, config)
    d["chain_noisy"] = paper_chain_details(noisy, config)
    d["chain_tiny"] = paper_chain_details(tiny, config)
    # noise-free run of every method, both sensor sets
    d["noise_free"] = {}
    for s in cfg.sensor_sets:
        scs, w = noisy_window(s, 0.0, cfg.seed)
        c = scs.config()
        d["noise_free"][s] = {m: run_one_method(m, w, c, _bsettings(cfg, s, m)) for m in cfg.methods}
    # noise-free windows that start mid-motion (accuracy.scenarios: 0.75 s into a continuous sine)
    from payload_id.evaluation.accuracy import scenarios

    d["mid_motion"] = {}
    for s in cfg.sensor_sets:
        scm = scenarios(0.0)[f"mid_motion_{s}"]
        w, x0 = scm.clean()
        c = scm.config()
        d["mid_motion"][s] = {m: run_one_method(m, w, c, _bsettings(cfg, s, m))
                              for m in cfg.methods if m in BASELINES + ("ml",)}
    # models for the validation figure
    d["validation"] = {
        "paper chain, noise-free data": simulate_realization(
            d["chain_clean"]["realization"], clean.tau, d["chain_clean"]["y_scale"],
            d["chain_clean"]["u_scale"]),
        "paper chain, 5 % noise": simulate_realization(
            d["chain_noisy"]["realization"], clean.tau, d["chain_noisy"]["y_scale"],
            d["chain_noisy"]["u_scale"]),
    }
    if "ml" in cfg.methods:
        est = run_one_method("ml", noisy, config)
        if math.isfinite(est.mass):
            plant = sc.plant.with_payload(est.mass, est.inertia)
            r = Plant(ManipulatorModel(plant), sc.sensors, 1e-3).simulate(clean.tau)
            d["validation"][f"ML model at its 5 % estimate ({est.mass:.3f} kg, "
                            f"{est.inertia:.3f} kg m^2)"] = r.y
    # errors-in-variables: the regression's AMV against the filter cutoff (evaluation seeds)
    sweep = []
    seeds = cfg.seeds[:min(cfg.runs, 20)]
    rls_s = settings_from_dict("rls", _bsettings(cfg, "full", "rls")) if "rls" in cfg.methods \
        else default_settings("rls")
    wins = [noisy_window("full", 0.05, s)[1] for s in seeds]
    for fc in (0.5, 1.25, 2.0, 5.0, 10.0, 20.0, 50.0, None):
        reg_s = replace(rls_s.regression, cutoff_hz=fc)
        th_b, th_r = [], []
        for w in wins:
            reg = build_regression(w, config.plant, config.sensors, reg_s)
            th_b.append(fit_batch_ls(reg).theta)
            th_r.append(fit_rls(reg, rls_s.gamma, rls_s.z0).theta)
        sweep.append((fc, np.mean(th_b, axis=0), np.mean(th_r, axis=0), len(wins)))
    d["cutoff_sweep"] = sweep
    return d


def _bsettings(cfg: MonteCarloConfig, sensor_set: str, method: str):
    if method not in BASELINES:
        return None
    from payload_id.evaluation.montecarlo import resolved_baseline_settings

    return resolved_baseline_settings(cfg)[sensor_set].get(method)


def _figures(out: Path, mc: MonteCarloResult, d: dict[str, Any]) -> dict[str, Path]:
    from payload_id.evaluation import figures as F

    clean, noisy, sensors = d["clean"], d["noisy"], d["sensors"]
    names = list(sensors.names)
    units = [c.unit for c in sensors.channels]
    lab = {"theta": r"$\delta\theta$", "theta_dot": r"$\delta\dot\theta$", "eta_1": r"$\delta\eta_1$",
           "eta_2": r"$\delta\eta_2$", "eta_1_dot": r"$\delta\dot\eta_1$",
           "eta_2_dot": r"$\delta\dot\eta_2$"}
    figs = {}
    figs["fig03"] = F.input_torque(clean.t, clean.tau, out / FIGURES["fig03"])
    idx = [names.index("theta"), names.index("theta_dot")]
    figs["fig04"] = F.responses(clean.t, clean.y[idx], noisy.y[idx], [lab[names[i]] for i in idx],
                                [units[i] for i in idx], "Fig. 4 analogue: rigid rotation at the "
                                "working point (payload 100 kg, 200 kg m^2)", out / FIGURES["fig04"])
    idx = [names.index(n) for n in ("eta_1", "eta_1_dot", "eta_2", "eta_2_dot")]
    figs["fig05"] = F.responses(clean.t, clean.y[idx], noisy.y[idx], [lab[names[i]] for i in idx],
                                [units[i] for i in idx], "Fig. 5 analogue: modal displacements and "
                                "velocities", out / FIGURES["fig05"])
    ch = d["chain_noisy"]
    idx = [names.index(n) for n in ("theta", "eta_1", "eta_2")]
    rms = np.sqrt(np.mean(clean.y**2, axis=1))
    figs["fig06"] = F.okid_prediction_error(ch["t_residual"], ch["residual"][idx],
                                            [f"y{k + 1} = {names[i]}" for k, i in enumerate(idx)],
                                            rms[idx], out / FIGURES["fig06"])
    figs["fig07"] = F.singular_values({"noise-free": d["chain_clean"]["singular_values"],
                                       "1e-4 noise": d["chain_tiny"]["singular_values"],
                                       "5 % noise": d["chain_noisy"]["singular_values"]},
                                      d["chain_clean"]["order"], out / FIGURES["fig07"])
    idx = [names.index(n) for n in ("theta", "theta_dot", "eta_1", "eta_1_dot")]
    models = {k: v[idx] for k, v in d["validation"].items()}
    figs["fig08"] = F.validation(clean.t, clean.y[idx], models, [lab[names[i]] for i in idx],
                                 [units[i] for i in idx], out / FIGURES["fig08"])
    case = mc.case("full", 0.05)
    methods = list(case.runs)
    errs = {m: (case.estimates(m) - np.asarray(case.truth)) / np.asarray(case.truth) * 100
            for m in methods}
    figs["fig09"] = F.ae_scatter(errs, METHOD_LABELS, out / FIGURES["fig09"])
    mets = {m: case.metrics(m) for m in methods}
    mad = {m: (mets[m]["mass"].mad, mets[m]["inertia"].mad) for m in methods}
    sd = {m: (mets[m]["mass"].sd, mets[m]["inertia"].sd) for m in methods}
    rsd = {m: (mets[m]["mass"].rsd_pct, mets[m]["inertia"].rsd_pct) for m in methods}
    n = len(case.seeds)
    figs["fig10"] = F.mad_sd_bars(mad, sd, METHOD_LABELS, out / FIGURES["fig10"], n)
    figs["fig11"] = F.rsd_bars(rsd, METHOD_LABELS, out / FIGURES["fig11"], n)
    return figs


def _report(mc: MonteCarloResult, d: dict[str, Any], figs: dict[str, Path],
            seconds: dict[str, float], command: str | None, elapsed: float) -> str:
    from payload_id.identification.baselines import TUNED, TUNING_GRID, TUNING_SEEDS
    from payload_id.evaluation.montecarlo import resolved_baseline_settings

    cfg = mc.config
    methods = list(cfg.methods)
    L: list[str] = []
    add = L.append
    main = mc.case("full", 0.05)
    mets = {m: main.metrics(m) for m in methods}
    add("# Reproduction of the paper's evaluation (Section 4, Tables 2-4, Figures 3-11)")
    add("")
    add(f"Generated by `{command or 'payload-id reproduce'}` on {datetime.date.today().isoformat()}: "
        f"{cfg.runs} runs per case (seeds {cfg.seed}..{cfg.seed + cfg.runs - 1}), noise levels "
        f"{', '.join(f'{x:g}' for x in cfg.noise_levels)}, sensor sets {', '.join(cfg.sensor_sets)}, "
        f"methods {', '.join(methods)}; {elapsed:.1f} s on this machine "
        f"({cfg.workers} worker process{'es' if cfg.workers > 1 else ''}). Raw per-run results: "
        "`results.json`.")
    add("")
    add("Scenario (paper Section 4.1, Table 1): L = 1 m, rho = 19.5 kg/m, E = 20 GPa, "
        "I = 5.2e-7 m^4, payload m_e = 100 kg, J_e = 200 kg m^2, working point theta0 = 30 deg, "
        "linearized plant (Eq. 12) with the mode-shape coefficients computed from Eq. 2; "
        "tau = 50 sin(3.5 t) for 0 <= t <= 1.8 s, zero-order hold, dt = 1 ms, 1800 samples from "
        "rest. Sensor set *full*: all six states (the paper's outputs); *strain*: encoder + rate "
        "gyro + strain gauges at 0.1 / 0.4 / 0.7 m. **Noise: white Gaussian, SD = level x RMS of "
        "each noise-free channel over the window**, independent per sample and channel; run i uses "
        f"`numpy.random.default_rng({cfg.seed} + i)`, the same noisy window for every method.")
    add("")
    add("Methods: **paper** = the paper's chain (OKID -> ERA -> modes -> Eq. 54), the *proposed "
        "method* of Table 4; **modal** = the noise-robust modal stage and **ML** = the "
        "output-error maximum-likelihood refinement (docs/accuracy.md); **RLS** (Eq. 55), "
        "**APSA** (Eq. 56) and **batch LS** on our reading of the paper's baseline regression "
        "(time-domain inverse dynamics, `payload_id/identification/baselines.py`).")
    add("")
    # ---- headline --------------------------------------------------------------------------
    add(f"## Summary (full states, 5 % noise, N = {len(main.seeds)})")
    add("")
    rows = []
    for m in methods:
        mm, mj = mets[m]["mass"], mets[m]["inertia"]
        st = main.status_counts(m)
        rows.append([METHOD_LABELS[m], f"{mm.n}/{mm.runs}", _f(mm.amv), _f(mj.amv), _f(mm.mad, ".4g"),
                     _f(mj.mad, ".4g"), _f(mm.rsd_pct, ".3g"), _f(mj.rsd_pct, ".3g"),
                     _f(mm.sd_over_crlb, ".3g"), _f(mj.sd_over_crlb, ".3g"),
                     f"{st['OK']}/{st['WARN']}/{st['ERROR']}"])
    L += _table(["method", "estimates", "AMV m_e [kg]", "AMV J_e [kg m^2]", "MAD m_e [kg]",
                 "MAD J_e [kg m^2]", "RSD m_e [%]", "RSD J_e [%]", "SD/CRLB m_e", "SD/CRLB J_e",
                 "OK/WARN/ERROR"], rows)
    add("")
    add("The paper's Table 4 AMVs (10 runs): proposed "
        f"{PAPER_TABLE4_AMV['proposed'][0]} kg / {PAPER_TABLE4_AMV['proposed'][1]} kg m^2, RLS "
        f"{PAPER_TABLE4_AMV['rls'][0]} / {PAPER_TABLE4_AMV['rls'][1]}, APSA "
        f"{PAPER_TABLE4_AMV['apsa'][0]} / {PAPER_TABLE4_AMV['apsa'][1]}.")
    add("")
    beats = _ml_beats(mets, methods)
    if beats:
        add(beats)
        add("")
    # ---- Table 2 ---------------------------------------------------------------------------
    L += _table2(mc, d)
    L += _table3(mc, d)
    L += _table4(main, mets, methods)
    L += _all_cases(mc, methods)
    L += _noise_free(d, methods)
    L += _baselines_section(mc, d, TUNED, TUNING_GRID, TUNING_SEEDS, resolved_baseline_settings(cfg))
    L += _figures_section(figs)
    L += _differences(mc, d, mets, methods)
    # ---- timings ---------------------------------------------------------------------------
    add("## Timings")
    add("")
    add(f"Monte Carlo {seconds['monte_carlo']:.1f} s, example runs / paper-chain details / cutoff "
        f"sweep {seconds['details']:.1f} s, figures {seconds['figures']:.1f} s; total "
        f"{elapsed:.1f} s. Median wall time per window and method (one BLAS thread):")
    add("")
    rows = []
    for c in mc.cases:
        rows.append([c.sensor_set, f"{c.noise:g}"] +
                    [_f(1e3 * float(np.median(c.seconds(m))), ".1f") for m in methods])
    L += _table(["sensor set", "noise"] + [f"{m} [ms]" for m in methods], rows)
    add("")
    return "\n".join(L) + "\n"


def _ml_beats(mets, methods) -> str:
    if "ml" not in methods:
        return ""
    base = [m for m in BASELINES if m in methods]
    if not base:
        return ""
    ok = all(mets["ml"][p].mad < mets[b][p].mad for b in base for p in ("mass", "inertia"))
    worst = {p: min(mets[b][p].mad for b in base) for p in ("mass", "inertia")}
    return (f"ML beats {', '.join(METHOD_LABELS[b] for b in base)} on MAD for both parameters: "
            f"**{'yes' if ok else 'NO'}** (ML {mets['ml']['mass'].mad:.4g} kg / "
            f"{mets['ml']['inertia'].mad:.4g} kg m^2; best baseline {worst['mass']:.4g} kg / "
            f"{worst['inertia']:.4g} kg m^2).")


def _table2(mc: MonteCarloResult, d) -> list[str]:
    L = ["## Table 2 analogue: complex eigenvalues (original vs identified)", ""]
    orig = original_modes(PAPER_PLANT)
    printed = original_modes(PAPER_PLANT_PRINTED)
    targets = [lam.imag for lam, _ in orig]
    rows = []
    rows.append(["original: linearized model, exact coefficients", "-",
                 *[f"{_e(lam.real)} {_e(lam.imag)}i" for lam, _ in orig]])
    rows.append(["original: linearized model, the paper's printed coefficients", "-",
                 *[f"{_e(lam.real)} {_e(lam.imag)}i" for lam, _ in printed]])
    rows.append(["paper Table 2, original", "-",
                 *[f"{_e(a)} {_e(b)}i" for a, b in PAPER_TABLE2["original"]]])
    rows.append(["paper Table 2, identified", "-",
                 *[f"{_e(a)} {_e(b)}i" for a, b in PAPER_TABLE2["identified"]]])
    est = d["noise_free"]["full"].get("paper")
    if est is not None:
        found = _match_modes([{"modes": [{"re": m.eigenvalue.real, "im": m.eigenvalue.imag}
                                         for m in est.modes]}], targets)
        rows.append(["paper chain, noise-free data (one window)", "1/1",
                     *[(f"{_e(f[0]['re'])} {_e(f[0]['im'])}i" if f[0] else "not found")
                       for f in found]])
    for c in mc.cases:
        if c.sensor_set != "full":
            continue
        for m in ("paper", "modal", "ml"):
            if m not in c.runs:
                continue
            found = _match_modes(c.runs[m], targets)
            cells = []
            for j, f in enumerate(found):
                got = [x for x in f if x is not None]
                if not got:
                    cells.append("not found")
                    continue
                re = np.array([x["re"] for x in got], float)
                im = np.array([x["im"] for x in got], float)
                note = " (model at the estimate)" if any(x.get("note") for x in got) else ""
                sd = f" +- {np.std(im):.2g}" if len(im) > 1 else ""
                cells.append(f"{_e(re.mean())} {_e(im.mean())}i{sd} [{len(got)}]{note}")
            rows.append([f"{METHOD_LABELS[m]}, {c.noise:g} noise, mean over runs", f"{len(c.runs[m])}",
                         *cells])
    L += _table(["eigenvalue source", "runs", "2nd (lambda_2) [1/s]", "3rd (lambda_3) [1/s]"], rows)
    L += ["", "Cells: mean real and imaginary part over the runs in which a mode within 20 % of the "
          "original frequency was identified, +- the SD of the imaginary part, [number of runs]. "
          "The modal stage identifies the first flexible eigenvalue from the data (variable "
          "projection); its second and all of the ML's are the model's at the estimated payload "
          "(marked). The first eigenvalue (rigid rotation) is 0 and is not listed.", ""]
    return L


def _table3(mc: MonteCarloResult, d) -> list[str]:
    L = ["## Table 3 analogue: complex mode shapes psi (original vs identified)", "",
         "Displacement part of the unit-norm state eigenvector [psi; lambda psi] of A_c, phased "
         "so that the velocity part's largest entry is real positive (the form of the paper's "
         "Table 3: the displacement entries come out imaginary). Rows theta, eta_1, eta_2; MAC = "
         "modal assurance criterion against our original (1 = same shape).", ""]
    orig = original_modes(PAPER_PLANT)
    targets = [lam.imag for lam, _ in orig]
    cols = {"original (model)": [state_mode_shape(psi, lam) for lam, psi in orig]}
    est = d["noise_free"]["full"].get("paper")
    if est is not None:
        found = _match_modes([{"modes": [{"re": m.eigenvalue.real, "im": m.eigenvalue.imag,
                                          "psi": [[v.real, v.imag] for v in m.psi]}
                                         for m in est.modes]}], targets)
        cols["paper chain, noise-free"] = [
            None if f[0] is None else state_mode_shape(
                np.array([complex(*v) for v in f[0]["psi"]]), complex(f[0]["re"], f[0]["im"]))
            for f in found]
    found_counts = []
    for c in mc.cases:
        if c.sensor_set != "full" or "paper" not in c.runs:
            continue
        found = _match_modes(c.runs["paper"], targets)
        found_counts.append((c, [sum(x is not None for x in f) for f in found]))
        shapes = []
        for f in found:
            got = [state_mode_shape(np.array([complex(*v) for v in x["psi"]]),
                                    complex(x["re"], x["im"])) for x in f if x is not None]
            shapes.append(np.mean(got, axis=0) if got else None)
        cols[f"paper chain, {c.noise:g} noise (mean of {sum(x is not None for x in found[0])})"] = shapes
    header = ["mode", "entry"] + list(cols) + ["paper, original (imag)", "paper, identified (imag)"]
    rows = []
    for j in range(len(orig)):
        for i, ent in enumerate(("theta", "eta_1", "eta_2")):
            row = [str(j + 2), ent]
            for k, v in cols.items():
                row.append("-" if v[j] is None else f"{_e(v[j][i].real, '.3e')} {_e(v[j][i].imag, '.4e')}i")
            row += [_e(PAPER_TABLE3["original"][j][i]), _e(PAPER_TABLE3["identified"][j][i])]
            rows.append(row)
        macs = ["MAC"] + [""] + ["-" if v[j] is None else _f(mac(v[j], cols["original (model)"][j]), ".6f")
                               for v in cols.values()]
        po = np.array(PAPER_TABLE3["original"][j]) * 1j
        pi = np.array(PAPER_TABLE3["identified"][j]) * 1j
        o = cols["original (model)"][j]
        macs += [_f(mac(po, o), ".6f"), _f(mac(pi, o), ".6f")]
        rows.append(macs)
        rows.append(["MAC of abs. values", ""] + [""] * len(cols)
                    + [_f(mac(np.abs(po), np.abs(o)), ".6f"), _f(mac(np.abs(pi), np.abs(o)), ".6f")])
    L += _table(header, rows)
    o2, o3 = cols["original (model)"]
    r2 = np.abs(np.array(PAPER_TABLE3["identified"][0])) / np.abs(o2)
    r3 = np.abs(np.array(PAPER_TABLE3["identified"][1])) / np.abs(o3)
    L += ["", "Mode 2 agrees with the paper's identified column entry by entry (magnitude ratios "
          f"{', '.join(f'{x:.4f}' for x in r2)}); the paper's identified shapes have unit norm "
          "as stated (1/sqrt(1 + omega^2) = 0.0339 for mode 2), its 'original' ones are larger by "
          "a common factor 1.030 with the same ratios. Mode 3 has our magnitudes (ratios "
          f"{', '.join(f'{x:.4f}' for x in r3)}, the 0.2 % of its 988.78 vs our 990.94 rad/s) but "
          "another sign pattern: theta and eta_1 have the same sign in the paper, opposite signs "
          "in our model, and its eta_2 entry flips between its two columns -- a sign convention "
          "or a typo we cannot resolve from the text, hence MAC 0.27 with signs and 1.0000 on "
          "absolute values. Runs of the paper's chain with a mode within 20 % of each original "
          "frequency (modes 2, 3; Table 2): " + "; ".join(
              f"{c.noise:g} noise {', '.join(str(n) for n in counts)} of {len(c.seeds)}"
              for c, counts in found_counts) + " (columns with none are empty).",
          ""]
    return L


def _table4(case, mets, methods) -> list[str]:
    n = len(case.seeds)
    show = min(n, 10)
    L = [f"## Table 4 analogue: identified payload parameters (full states, 5 % noise, N = {n})", ""]
    for pname, k, unit in (("Mass m_e", 0, "kg"), ("Moment of inertia J_e", 1, "kg m^2")):
        key = ("mass", "inertia")[k]
        L += [f"**{pname} [{unit}]** (runs 1-{show} listed; statistics over all {n} runs; "
              "'-' = no estimate, status ERROR)", ""]
        rows = []
        ests = {m: case.estimates(m) for m in methods}
        for i in range(show):
            rows.append([str(i + 1), str(case.seeds[i])] + [_f(ests[m][i, k]) for m in methods])
        stats = (("AMV", "amv", ".4f"), ("MAD", "mad", ".4g"), ("SD (1/N)", "sd", ".4g"),
                 ("RSD [%]", "rsd_pct", ".3g"), ("bias [%]", "bias_pct", "+.4f"),
                 ("CRLB SD", "crlb_sd", ".4g"), ("SD / CRLB", "sd_over_crlb", ".3g"),
                 ("max |AE|", "max_abs_error", ".4g"))
        for label, attr, spec in stats:
            rows.append([f"**{label}**", ""] + [_f(getattr(mets[m][key], attr), spec) for m in methods])
        rows.append(["**estimates**", ""] + [f"{mets[m][key].n}/{mets[m][key].runs}" for m in methods])
        L += _table(["run", "seed"] + [METHOD_LABELS[m] for m in methods], rows)
        L.append("")
    kinds = {m: case.bounds.get(m, "nuisance") for m in methods}
    nuis = [METHOD_LABELS[m] for m in methods if kinds[m] != "known"]
    known = [METHOD_LABELS[m] for m in methods if kinds[m] == "known"]
    L += ["SD / CRLB: against the x0-nuisance bound (the window's initial state unknown) for "
          + ", ".join(nuis) + " -- they estimate the initial state or, the baselines, project "
          "their filter's start-up transient out"
          + (f"; against the known-x0 (at rest) bound for {', '.join(known)} (run with "
             "initial_state='rest')" if known else "") + ".", ""]
    # the paper's own numbers through the same metrics
    L += ["**The paper's Table 4 through the same Eq. 57 metrics** (from its printed per-run "
          "values; our AMVs match its printed AMV row):", ""]
    rows = []
    for key, label in (("proposed", "proposed"), ("rls", "RLS"), ("apsa", "APSA")):
        pm = paper_metrics(np.array(PAPER_TABLE4_RUNS[key]), (100.0, 200.0))
        rows.append([label, _f(pm["mass"].amv), _f(pm["inertia"].amv), _f(pm["mass"].mad, ".4g"),
                     _f(pm["inertia"].mad, ".4g"), _f(pm["mass"].sd, ".4g"), _f(pm["inertia"].sd, ".4g"),
                     _f(pm["mass"].rsd_pct, ".3g"), _f(pm["inertia"].rsd_pct, ".3g")])
    L += _table(["paper method", "AMV m_e", "AMV J_e", "MAD m_e", "MAD J_e", "SD m_e", "SD J_e",
                 "RSD m_e [%]", "RSD J_e [%]"], rows)
    L.append("")
    return L


def _all_cases(mc: MonteCarloResult, methods) -> list[str]:
    L = ["## Every case", "",
         "est/OK/WARN/ERR: runs with an estimate and the status counts; bias and MAD relative to "
         "the truth; SD/CRLB as in Table 4.", ""]
    rows = []
    for c in mc.cases:
        for m in methods:
            mt = c.metrics(m)
            st = c.status_counts(m)
            mm, mj = mt["mass"], mt["inertia"]
            rows.append([c.sensor_set, f"{c.noise:g}", METHOD_LABELS[m],
                         f"{mm.n}/{st['OK']}/{st['WARN']}/{st['ERROR']}",
                         _f(mm.amv), _f(mj.amv), _f(mm.bias_pct, "+.3f"), _f(mj.bias_pct, "+.3f"),
                         _f(100 * mm.mad / 100.0, ".3g"), _f(100 * mj.mad / 200.0, ".3g"),
                         _f(mm.rsd_pct, ".3g"), _f(mj.rsd_pct, ".3g"),
                         _f(mm.sd_over_crlb, ".3g"), _f(mj.sd_over_crlb, ".3g")])
    L += _table(["sensors", "noise", "method", "est/OK/WARN/ERR", "AMV m_e", "AMV J_e",
                 "bias m_e %", "bias J_e %", "MAD m_e %", "MAD J_e %", "RSD m_e %", "RSD J_e %",
                 "SD/CRLB m_e", "SD/CRLB J_e"], rows)
    L += ["", "CRLB SD (kg, kg m^2) per case, x0 nuisance | known: " + "; ".join(
        f"{c.sensor_set} {c.noise:g}: " + " | ".join(
            "-" if c.crlb.get(k) is None else f"{c.crlb[k][0]:.3g}, {c.crlb[k][1]:.3g}"
            for k in ("nuisance", "known")) for c in mc.cases), ""]
    return L


def _rest_gain() -> str:
    """How much the at-rest assumption would lower the tuning score (TUNED["score_rest"])."""
    from payload_id.identification.baselines import TUNED

    g = [100 * (1 - t["score_rest"][m] / t["score"][m]) for t in TUNED.values()
         for m in t["score"] if m in t.get("score_rest", {})]
    if not g:
        return "the at-rest assumption was not measured"
    return (f"assuming the window starts at rest, `initial_state='rest'`, would change their "
            f"tuning score by {-max(g):+.0f} to {-min(g):+.0f} %")


def _strain_bias(mc: MonteCarloResult) -> str:
    """' by a-b %' (bias range of the baselines, strain set, 5 %), or ''."""
    for c in mc.cases:
        if c.sensor_set == "strain" and c.noise == 0.05:
            b = [-c.metrics(m)[p].bias_pct for m in BASELINES if m in c.runs
                 for p in ("mass", "inertia")]
            b = [x for x in b if math.isfinite(x)]
            if b:
                return f" by {min(b):.2g}-{max(b):.2g} % at 5 % noise"
    return ""


def _crlb_range(mc: MonteCarloResult, methods) -> str:
    """'at 5 % they are a-b x the CRLB (full set), c-d x (strain set)' from the cases."""
    parts = []
    for c in mc.cases:
        if c.noise != 0.05:
            continue
        r = [c.metrics(m)[p].sd_over_crlb for m in BASELINES if m in c.runs
             for p in ("mass", "inertia")]
        r = [x for x in r if math.isfinite(x)]
        if r:
            parts.append(f"{min(r):.2g}-{max(r):.2g} x ({c.sensor_set} set)")
    if not parts:
        return "their SD / CRLB is in Every case"
    low = any(c.metrics(m)[p].sd_over_crlb < 1 for c in mc.cases if c.noise == 0.05
              for m in BASELINES if m in c.runs for p in ("mass", "inertia"))
    return ("at 5 % their SD is " + ", ".join(parts) + " the CRLB"
            + (" (below 1 is no contradiction: the bound holds for unbiased estimators, these are "
               "biased, and an SD from few runs is uncertain)" if low else ""))


def _noise_free(d, methods) -> list[str]:
    L = ["## Noise-free check (one window per sensor set)", "",
         "*from rest*: the paper scenario's window (starts at rest); *mid-motion*: a window that "
         "starts 0.75 s into a continuous 50 sin(3.5 t) torque (non-zero state and torque at its "
         "first sample; `accuracy.scenarios()['mid_motion_full' / 'mid_motion_strain']`).", ""]
    rows = []
    for label, key in (("from rest", "noise_free"), ("mid-motion", "mid_motion")):
        for s, per in d.get(key, {}).items():
            for m in methods:
                if m not in per:
                    continue
                e = per[m]
                rows.append([s, label, METHOD_LABELS[m], e.status, _f(e.mass, ".6f"),
                             _f(e.inertia, ".6f"), _f(100 * (e.mass / 100 - 1), "+.2e"),
                             _f(100 * (e.inertia / 200 - 1), "+.2e")])
    L += _table(["sensors", "window", "method", "status", "m_e [kg]", "J_e [kg m^2]",
                 "error m_e %", "error J_e %"], rows)
    L += ["", "The baselines are not exact on noise-free data: the low-pass filter commutes with "
          "the ODE, the difference schemes are exact only to the trapezoidal error of the 990 "
          "rad/s mode, which turns ~1 rad per sample (full set: errors of a few 1e-4 %, from rest and "
          "mid-motion alike: the filter's start-up transient is projected out). With the "
          "strain set the tuned 'mixed' differentiator (theta'' from the gyro, eta'' from second "
          "differences of the strain-derived eta) is not consistent across coordinates: under the "
          "zero-order hold the quasi-static response of the 990 rad/s mode obeys the two "
          "difference formulas differently, a low-frequency effect no filter removes, so it is "
          "biased by about -0.6 % even noise-free -- most of its error at 5 % noise. The "
          "consistent 'position' scheme (second differences of every coordinate; noise-free error "
          "2e-6) lost the tuning because double-differentiating the noisy encoder costs more.",
          ""]
    return L


def _baselines_section(mc, d, tuned, grid, seeds, used) -> list[str]:
    L = ["## Baselines: regression, tuning, and the paper's low RLS", "",
         "Regression (our reading; the paper does not define it): M0(m_e, J_e) q''(t) + K q(t) = "
         "L tau(t), linear in (m_e, J_e), N = 3 equations per sample, on the same noisy window. "
         "q from the encoder and the modal displacements (strain set: eta = pinv(strain rows of "
         "C_d) strain); every signal (q, q', tau) passes the same causal Butterworth low-pass "
         "(exact for the linear ODE: filtering commutes with it; the filter's start-up transient, "
         "caused by the unknown signals before the window, lies in the span of the filter's "
         "natural modes and is projected out of every equation row, so the window need not start "
         "at rest); "
         "q'' by the differentiator of the table: 'auto' = forward differences of the measured "
         "velocities (full set; second differences of the positions where a coordinate has no "
         "velocity channel), 'mixed' = second differences of the positions with central "
         "differences of the measured velocities where they exist (the strain set's theta'' from "
         "the gyro). Rows scaled to unit RMS, unknowns by their regressor-column RMS. RLS and "
         "APSA start from w = 0. Details: the docstring of baselines.py.", "",
         f"Tuning: grid search / coordinate descent (`baselines.tune`, 2 rounds) on the "
         f"{len(seeds)} tuning seeds {seeds[0]}..{seeds[-1]} (never used by the evaluation), "
         "criterion mean over both parameters of MAD / truth at 5 % noise, separately per sensor "
         "set and method. Grid: " + "; ".join(
             f"{k}: " + ", ".join(f"{p} in {list(v)}" for p, v in g.items()) for k, g in grid.items()
             if g) + ". APSA, then: refined one parameter at a time on wider axes "
         "(`baselines.refine` on `APSA_REFINE_AXES`), moving only on a gain of at least 2 "
         "standard errors over the tuning seeds (paired). `baselines.TUNED` records how the "
         "default settings were made (APSA's grid search there used a reduced regression grid); "
         "`--retune` runs the whole grid and the refinement. The tuning assumes nothing about "
         "the window's start (initial_state = 'estimate'); the last column shows the same "
         "settings with the at-rest assumption, valid for this scenario only.", ""]
    rows = []
    for s, per in used.items():
        for m, st in per.items():
            r = st["regression"]
            own = ", ".join(f"{k} = {v}" for k, v in st.items() if k != "regression")
            score = tuned.get(s, {}).get("score", {}).get(m)
            srest = tuned.get(s, {}).get("score_rest", {}).get(m)
            rows.append([s, METHOD_LABELS[m], _f(r["cutoff_hz"], "g"), str(r["filter_order"]),
                         r["differentiator"], r.get("initial_state", "estimate"), own or "-",
                         "-" if score is None else f"{100 * score:.3g} %",
                         "-" if srest is None else f"{100 * srest:.3g} %"])
    L += _table(["sensors", "method", "cutoff [Hz]", "order", "differentiator", "initial state",
                 "own parameters", "tuning score (mean MAD/truth)",
                 "same with initial_state='rest'"], rows)
    L += ["", "**Errors-in-variables: AMV of the regression against the filter cutoff** (full "
          f"states, 5 % noise, evaluation seeds, {d['cutoff_sweep'][0][3]} runs; RLS with the "
          "tuned forgetting factor). The regressors q'' are noisy, so least squares is biased "
          "towards zero as the bandwidth grows beyond a few Hz; the paper's low RLS (98.1 kg / "
          "197.96 kg m^2) is what a bandwidth between our 5 and 10 Hz rows gives.", ""]
    rows = [[("none" if fc is None else f"{fc:g}"), _f(b[0]), _f(b[1]), _f(r[0]), _f(r[1])]
            for fc, b, r, _ in d["cutoff_sweep"]]
    L += _table(["cutoff [Hz]", "batch LS AMV m_e", "batch LS AMV J_e", "RLS AMV m_e",
                 "RLS AMV J_e"], rows)
    L.append("")
    return L


def _figures_section(figs) -> list[str]:
    if not figs:
        return ["## Figures", "", "(not written: run without --no-figures)", ""]
    cap = {
        "fig03": "Fig. 3: input torque tau = 50 sin(3.5 t), 0..1.8 s.",
        "fig04": "Fig. 4: rigid rotation delta theta and rate, noise-free and one 5 % run; "
                 "right: a 50 ms zoom (shaded on the left).",
        "fig05": "Fig. 5: modal displacements and velocities, noise-free and one 5 % run; the "
                 "dark band in the velocities is the 990 rad/s = 158 Hz mode, resolved in the "
                 "50 ms zoom on the right.",
        "fig06": "Fig. 6: OKID one-step prediction error (observer order p = 1, the paper chain's "
                 "own setting) for the first three outputs at 5 % noise, and its running variance.",
        "fig07": "Fig. 7: Hankel singular values of the Markov parameters recovered by OKID. The "
                 "observer order p = 1 with six outputs caps the rank at p m = 6, so every curve "
                 "drops after 6; noise-free (hidden under 1e-4) values 3-6 are the two weak "
                 "flexible modes, at 5 % noise they are noise.",
        "fig08": "Fig. 8: test responses of the original model and of identified models (zero "
                 "initial state).",
        "fig09": "Fig. 9: absolute errors per run, normalised by the truth; circles = each method's "
                 "largest error.",
        "fig10": "Fig. 10: MAD and SD per method.",
        "fig11": "Fig. 11: RSD per method, with the paper's 5 % claim.",
    }
    L = ["## Figures", ""]
    for k, p in figs.items():
        L += [f"![{cap[k]}]({Path(p).name})", "", f"*{cap[k]}*", ""]
    return L


def _differences(mc, d, mets, methods) -> list[str]:
    orig = original_modes(PAPER_PLANT)
    printed = original_modes(PAPER_PLANT_PRINTED)
    L = ["## Where our numbers differ from the paper's, and why", ""]
    paper_main = mets.get("paper")
    n_paper = paper_main["mass"].n if paper_main else 0
    tiny = None
    for c in mc.cases:
        if c.sensor_set == "full" and c.noise == 1e-4 and "paper" in c.runs:
            tiny = c.metrics("paper")
    items = [
        ("**The paper's chain returns no estimate at 5 % noise**" if n_paper == 0 else
         "**The paper's chain rarely returns an estimate at 5 % noise**"
         if n_paper < len(mc.case('full', 0.05).seeds) else
         "**The paper's chain is far less accurate at 5 % noise than the paper reports**")
        + f" ({n_paper}/{len(mc.case('full', 0.05).seeds)} "
        "runs with an estimate here; docs/sensitivity.md: 0/20, and already 3-10 % errors at "
        "1e-4 noise"
        + (f"; here at 1e-4: MAD {tiny['mass'].mad:.3g} kg / {tiny['inertia'].mad:.3g} kg m^2, "
           f"{tiny['mass'].n} estimates" if tiny else "")
        + "). The paper reports 100.99 kg / 199.68 kg m^2. We implement the chain as written "
        "(OKID Eq. 20-29, ERA Eq. 30-36, Eq. 47-54); OKID's least squares regresses the outputs on "
        "their own noisy past (errors-in-variables), the single 3.5 rad/s sinusoid is persistently "
        "exciting of order 2 only, and the 990 rad/s mode is barely excited (its Hankel singular "
        "values are ~1e-6 of the largest, Fig. 7), so at 5 % the realized model rarely has an "
        "oscillating mode near either frequency (Table 2). Our modal stage and ML are the estimators that do "
        "reach the paper's claimed accuracy, and more (RSD ~0.03-0.2 %).",
        "**Noise definition.** The paper says only '5 % of Gaussian random measurement noise'. "
        "We use SD = 5 % of each channel's RMS over the window, white and independent at 1 kHz. "
        "Any definition that puts less noise into the band of the identification (smaller SD, "
        "noise relative to a peak value spread over fewer samples, or noise added to the "
        "Markov parameters instead of the outputs) might explain the paper's result, but the "
        "chain would need far less noise than ours: it already errs at 1e-4 (Every case). None "
        "is stated, so we do not guess.",
        "**Hankel size.** The paper uses alpha = beta = 5 and reads model order 6 off the singular "
        "values (Fig. 7). With one input the Hankel matrix has rank <= beta r = 5, so order 6 is "
        "not realizable with beta = 5; we use alpha = beta = 40 (era.py).",
        "**Model coefficients and Table 2.** The paper's original eigenvalues 29.452 / 988.78 rad/s "
        f"are not those of its own printed coefficients ({printed[0][0].imag:.4f} / "
        f"{printed[1][0].imag:.2f} rad/s) nor of the exact mode-shape coefficients "
        f"({orig[0][0].imag:.4f} / {orig[1][0].imag:.2f} rad/s, what our plant uses); Eq. 5 also "
        "prints M13 with -4 m_e L where Appendix A and the mode shapes give -2 m_e L. omega_3 is "
        "hypersensitive to the printed rounding (half a unit in the 4th digit of int x phi_1 "
        "moves it by > 3 rad/s, test_model.py), so four printed digits cannot pin it down. "
        "Agreement is at the 0.1-0.3 % level, the realistic target (the paper's printed digits "
        "and noise definition allow no closer).",
        "**Table 3 normalisation.** The paper's 'original' mode shapes are 1.030 x its identified "
        "ones (same ratios), and the eta_2 entry of mode 3 changes sign between its columns; ours "
        "use one convention for both (the MAC row compares shapes independent of scale).",
        "**RLS / APSA.** The paper does not define the regressor, the signals, the filter, the "
        "initial values or its tuning. Tuned on separate seeds, our inverse-dynamics baselines "
        "are *not* biased low with the full-state set at 5 %"
        + (f" (RLS AMV {mets['rls']['mass'].amv:.2f} kg / {mets['rls']['inertia'].amv:.2f} "
           "kg m^2 against the paper's 98.11 / 197.96)" if "rls" in mets else "")
        + "; with a wider filter bandwidth they are, by the errors-in-variables mechanism"
        + (" (cutoff sweep above: RLS " + ", ".join(
            f"{r[0]:.1f} kg / {r[1]:.1f} kg m^2 at {fc:g} Hz" for fc, _, r, _ in d["cutoff_sweep"]
            if fc in (5.0, 10.0, 20.0)) + ")" if d.get("cutoff_sweep") else "")
        + ", which is our explanation of the paper's low RLS. With the strain-gauge set they are "
        "biased low" + _strain_bias(mc) + " through the 'mixed' differentiator (noise-free "
        "check). The "
        "baselines do not use the knowledge that the window starts at rest (their filter's "
        "start-up transient is projected out, as the ML estimates the initial state; "
        + _rest_gain() + ") and, with the full "
        "set, use the measured modal velocities; " + _crlb_range(mc, methods) + ".",
        "**Statistics.** Eq. 57 is used literally: MAD about the truth, SD with 1/N, RSD = SD / AMV. "
        "With N = 10 an SD is uncertain by ~25 %; the default of the Monte Carlo runner is N = 100.",
    ]
    for it in items:
        L += [f"- {it}"]
    L.append("")
    return L
