"""Evaluation (issue 6): metrics (Eq. 57), RLS / APSA / batch LS baselines, Monte Carlo runner,
``payload-id reproduce`` and ``payload-id accuracy``.

The full numbers (100 runs, every case) are in docs/reproduce.md; here small versions that still
fail for a broken implementation. Budget: well under 90 s on the shared 2-core machine.
"""
import io
import json
import math
from dataclasses import replace

import numpy as np
import pytest
from optional import needs_extra

from payload_id.evaluation.metrics import absolute_errors, paper_metrics, parameter_metrics
from payload_id.evaluation.montecarlo import (MonteCarloConfig, Progress, load_results,
                                              noisy_window, run_monte_carlo)
from payload_id.identification import ERROR, IdentifierConfig
from payload_id.identification.baselines import (ApsaSettings, RegressionError,
                                                 RegressionSettings, RlsSettings,
                                                 build_regression, default_settings, fit_apsa,
                                                 fit_batch_ls, fit_rls, identify_baseline)
from payload_id.model import PAPER_PLANT, SensorChannel, SensorSet

TRUTH = np.array([100.0, 200.0])
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --- metrics ------------------------------------------------------------------------------
def test_metrics_hand_computed():
    x = [98.0, 100.0, 102.0, 104.0]
    m = parameter_metrics(x, 100.0, crlb_sd=0.5)
    assert m.n == 4 and m.runs == 4
    assert m.amv == pytest.approx(101.0, abs=1e-12)
    assert np.allclose(absolute_errors(x, 100.0), [-2, 0, 2, 4])
    assert m.mad == pytest.approx(2.0, abs=1e-12)                 # (2 + 0 + 2 + 4) / 4
    assert m.sd == pytest.approx(math.sqrt(5.0), abs=1e-12)       # sqrt((9 + 1 + 1 + 9) / 4)
    assert m.sample_sd == pytest.approx(math.sqrt(20.0 / 3.0), abs=1e-12)
    assert m.rsd_pct == pytest.approx(100 * math.sqrt(5.0) / 101.0, abs=1e-12)
    assert m.bias == pytest.approx(1.0) and m.bias_pct == pytest.approx(1.0)
    assert m.max_abs_error == pytest.approx(4.0)
    assert m.sd_over_crlb == pytest.approx(math.sqrt(5.0) / 0.5)


def test_metrics_skip_failed_runs_and_pairs():
    est = np.array([[99.0, 201.0], [np.nan, np.nan], [101.0, 199.0]])
    m = paper_metrics(est, (100.0, 200.0))
    assert m["mass"].n == 2 and m["mass"].runs == 3
    assert m["mass"].amv == pytest.approx(100.0) and m["inertia"].amv == pytest.approx(200.0)
    assert m["mass"].sd == pytest.approx(1.0) and m["inertia"].mad == pytest.approx(1.0)
    one = parameter_metrics([101.0, np.nan], 100.0)
    assert one.n == 1 and one.amv == 101.0 and one.mad == 1.0 and math.isnan(one.sd)
    none = parameter_metrics([np.nan, np.nan], 100.0)
    assert none.n == 0 and math.isnan(none.amv) and none.to_dict()["amv"] is None


def test_metrics_reproduce_the_papers_table4_amv():
    from payload_id.evaluation.reproduce import PAPER_TABLE4_RUNS
    from payload_id.model.parameters import PAPER_TABLE4_AMV

    for key, runs in PAPER_TABLE4_RUNS.items():
        m = paper_metrics(np.array(runs), (100.0, 200.0))
        assert m["mass"].amv == pytest.approx(PAPER_TABLE4_AMV[key][0], abs=2e-4)
        assert m["inertia"].amv == pytest.approx(PAPER_TABLE4_AMV[key][1], abs=2e-4)


# --- baselines ----------------------------------------------------------------------------
@pytest.fixture(scope="module")
def clean_regressions():
    out = {}
    for s in ("full", "strain"):
        sc, w = noisy_window(s, 0.0, 0)
        reg = build_regression(w, sc.plant, sc.sensors,
                               RegressionSettings(cutoff_hz=1.25, filter_order=2))
        out[s] = reg
    return out


@pytest.mark.parametrize("sensor_set", ["full", "strain"])
def test_rls_converges_to_batch_ls_noise_free(clean_regressions, sensor_set):
    reg = clean_regressions[sensor_set]
    ls = fit_batch_ls(reg).theta
    rls = fit_rls(reg, gamma=1.0, z0=1e6)
    assert np.max(np.abs(rls.theta / ls - 1)) < 1e-6
    # and the batch LS itself is the truth to the accuracy of the difference scheme
    assert np.max(np.abs(ls / TRUTH - 1)) < 1e-5
    # the recursion converges: the last 10 % of its history stays within 1e-4 of the end
    tail = rls.history[int(0.9 * len(rls.history)):]
    assert np.max(np.abs(tail / rls.theta - 1)) < 1e-4


@pytest.mark.parametrize("sensor_set", ["full", "strain"])
def test_apsa_converges_noise_free(clean_regressions, sensor_set):
    reg = clean_regressions[sensor_set]
    ls = fit_batch_ls(reg).theta
    errs = []
    for passes in (5, 20, 40):
        th = fit_apsa(reg, mu=0.05, order=8, passes=passes, decay=0.7).theta
        errs.append(float(np.max(np.abs(th / ls - 1))))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 1e-4
    # from w(0) = 0: without the step decay it cannot get closer than its step allows
    th1 = fit_apsa(reg, mu=0.05, order=8, passes=1, decay=1.0, average_last=False).theta
    assert np.max(np.abs(th1 / ls - 1)) > errs[2]


@pytest.mark.parametrize("scenario, differentiator, tol", [
    ("mid_motion_full", "auto", 5e-5), ("mid_motion_full", "mixed", 5e-5),
    ("mid_motion_strain", "position", 5e-5),
    # the strain set's 'mixed' scheme is biased by -0.64 % even from rest (module docstring)
    ("mid_motion_strain", "mixed", 1e-2)])
def test_baselines_recover_the_payload_from_a_window_starting_mid_motion(scenario, differentiator,
                                                                         tol):
    """Noise-free window starting at 0.75 s of a continuous excitation: non-zero state and torque
    at the first sample. The filter start-up transient is projected out (initial_state=
    "estimate", the default); batch LS then recovers the payload to the difference scheme's
    accuracy (measured 2e-6 .. 3e-5 over cutoffs 0.5-5 Hz, orders 2-6), RLS equals batch LS."""
    from payload_id.evaluation.accuracy import scenarios

    sc = scenarios(0.0)[scenario]
    w, x0 = sc.clean()
    assert np.max(np.abs(x0)) > 1e-2 and abs(w.tau[0]) > 1.0      # really mid-motion
    for fc, order in ((0.5, 2), (1.25, 2), (2.0, 4)):
        rs = RegressionSettings(cutoff_hz=fc, filter_order=order, differentiator=differentiator)
        reg = build_regression(w, sc.plant, sc.sensors, rs)
        ls = fit_batch_ls(reg).theta
        assert np.max(np.abs(ls / TRUTH - 1)) < tol, (fc, order, ls)
        assert np.max(np.abs(fit_rls(reg).theta / ls - 1)) < 1e-6
        # the zero-initial-state filter (the window assumed to start at rest) fails here
        rest = build_regression(w, sc.plant, sc.sensors,
                                RegressionSettings(cutoff_hz=fc, filter_order=order,
                                                   differentiator=differentiator,
                                                   initial_state="rest"))
        assert np.max(np.abs(fit_batch_ls(rest).theta / TRUTH - 1)) > 0.05
    # the identify-like entry point with its tuned defaults, all three methods
    for m in ("rls", "apsa", "batch_ls"):
        est = identify_baseline(w, sc.config(), m)
        assert est.status == "OK"
        err = max(abs(est.mass / 100 - 1), abs(est.inertia / 200 - 1))
        assert err < (1e-2 if "strain" in scenario else 2e-4), (m, est.mass, est.inertia)
    with pytest.raises(ValueError, match="initial_state"):
        RegressionSettings(initial_state="zero")


def test_baseline_estimates_and_bad_sensor_sets():
    sc, w = noisy_window("full", 0.05, 3)
    cfg = sc.config()
    for m in ("rls", "apsa", "batch_ls"):
        est = identify_baseline(w, cfg, m)
        assert est.method == m and est.status == "OK"
        assert abs(est.mass / 100 - 1) < 0.05 and abs(est.inertia / 200 - 1) < 0.05
    # an encoder alone does not determine the modal coordinates: ERROR with the reason
    only = SensorSet((SensorChannel("theta", "encoder"), SensorChannel("theta_dot", "gyro")))
    from payload_id.identification.pipeline import Window

    w2 = Window(w.t, w.tau, w.y[[0, 3]], only.names)
    est = identify_baseline(w2, IdentifierConfig(PAPER_PLANT, only), "rls")
    assert est.status == ERROR and math.isnan(est.mass)
    assert "do not determine all 3 generalised coordinates" in est.reasons[0]
    with pytest.raises(RegressionError, match="velocity channel for every coordinate"):
        sc2, ws = noisy_window("strain", 0.0, 0)
        build_regression(ws, sc2.plant, sc2.sensors, RegressionSettings(differentiator="velocity"))
    with pytest.raises(ValueError, match="forgetting factor"):
        RlsSettings(gamma=1.5)
    with pytest.raises(ValueError, match="regularization"):
        ApsaSettings(chi=0.0)
    assert default_settings("rls", sc2.sensors) == default_settings("rls", sc2.sensors)


# --- tuning -------------------------------------------------------------------------------
def test_tune_finds_the_grid_optimum_and_refine_a_local_one():
    """tune() over a one-axis grid is exhaustive: it picks the argmin of the criterion (mean
    MAD / truth over the windows, recomputed here by hand). refine() ends where no single
    parameter change on its axes lowers the score, and reports the parameters at an axis end."""
    from payload_id.identification.baselines import refine, settings_from_dict, tune

    windows = []
    for seed in (11, 12):
        sc, w = noisy_window("full", 0.05, seed)
        windows.append(w)
    cfg = sc.config()

    def score(method, settings):
        th = np.array([fit_baseline_theta(method, w, cfg, settings) for w in windows])
        return float(np.mean(np.mean(np.abs(th - TRUTH), axis=0) / TRUTH))

    cutoffs = (0.5, 1.0, 4.0)
    res = tune("batch_ls", windows, cfg, TRUTH, grid={"regression": {"cutoff_hz": cutoffs}})
    by_hand = {fc: score("batch_ls", settings_from_dict(
        "batch_ls", {"regression": {"cutoff_hz": fc}})) for fc in cutoffs}
    assert len(set(by_hand.values())) == 3  # the axis matters
    assert res["settings"]["regression"]["cutoff_hz"] == min(by_hand, key=by_hand.get)
    assert res["score"] == pytest.approx(min(by_hand.values()), rel=1e-12)
    # the start (class defaults) plus each grid point once: scores are cached
    assert res["evaluated"] == len(set(cutoffs) | {RegressionSettings().cutoff_hz})

    start = ApsaSettings(regression=RegressionSettings(cutoff_hz=1.0), mu=0.1, order=4,
                         passes=2, decay=1.0)
    axes = {"mu": (0.003, 0.01, 0.1), "passes": (2, 6), "decay": (0.5, 1.0)}
    ref = refine("apsa", windows, cfg, TRUTH, start, axes, min_z=0.0)  # move on any gain
    best = settings_from_dict("apsa", ref["settings"])
    assert ref["score"] <= score("apsa", start)
    assert ref["score"] == pytest.approx(score("apsa", best), rel=1e-12)
    for name, values in axes.items():  # a local optimum along every axis
        for v in values:
            assert score("apsa", replace(best, **{name: v})) >= ref["score"] - 1e-15, (name, v)
    # "edges": the axes whose best value (around the result) is an end, natural bounds aside
    tops = {n: min(vals, key=lambda v: score("apsa", replace(best, **{n: v})))
            for n, vals in axes.items()}
    ends = {n for n, v in tops.items()
            if v in (axes[n][0], axes[n][-1]) and (n, v) != ("decay", 1.0)}
    assert set(ref["edges"]) == ends
    for name, edge in ref["edges"].items():
        assert edge["best"] == tops[name] and set(edge["scores"]) == set(axes[name])
    # the paired gain z of the move start -> best, by hand
    from payload_id.identification.baselines import _Scorer

    per = {k: np.array([np.mean(np.abs(fit_baseline_theta("apsa", w, cfg, st) - TRUTH) / TRUTH)
                        for w in windows]) for k, st in (("start", start), ("best", best))}
    d = per["start"] - per["best"]
    scorer = _Scorer("apsa", windows, cfg, TRUTH)
    scorer(start), scorer(best)
    assert scorer.gain_z(start, best) == pytest.approx(
        d.mean() / (d.std(ddof=1) / math.sqrt(d.size)), rel=1e-9)
    assert scorer.gain_z(best, start) == -math.inf  # a loss is no gain
    # no gain is infinitely many standard errors: the start stays
    stay = refine("apsa", windows, cfg, TRUTH, start, axes, min_z=math.inf)
    assert settings_from_dict("apsa", stay["settings"]) == start
    assert ref["score"] < stay["score"]  # while the search above did find a better point


def fit_baseline_theta(method, window, cfg, settings):
    from payload_id.identification.baselines import fit_baseline

    reg = build_regression(window, cfg.plant, cfg.sensors, settings.regression)
    return fit_baseline(method, reg, settings).theta


# --- Monte Carlo --------------------------------------------------------------------------
MC_METHODS = ("ml", "rls", "apsa", "batch_ls")


@pytest.fixture(scope="module")
def mc():
    return run_monte_carlo(MonteCarloConfig(runs=4, seed=40, noise_levels=(0.05,),
                                            sensor_sets=("full",), methods=MC_METHODS),
                           progress=False)


def test_monte_carlo_bit_for_bit(mc, tmp_path):
    again = run_monte_carlo(MonteCarloConfig(runs=4, seed=40, noise_levels=(0.05,),
                                             sensor_sets=("full",), methods=MC_METHODS, workers=2),
                            progress=False)
    assert again.to_json(timings=False) == mc.to_json(timings=False)
    case, case2 = mc.case("full", 0.05), again.case("full", 0.05)
    for m in MC_METHODS:
        assert np.array_equal(case.estimates(m), case2.estimates(m))
    other = run_monte_carlo(MonteCarloConfig(runs=2, seed=41, noise_levels=(0.05,),
                                             sensor_sets=("full",), methods=("batch_ls",)),
                            progress=False)
    # seed 41 is run 2 of the seed-40 study: the same window, the same number
    assert other.case("full", 0.05).estimates("batch_ls")[0, 0] == case.estimates("batch_ls")[1, 0]
    path = tmp_path / "mc.json"
    mc.save(path)
    back = load_results(path)
    assert back.to_json(timings=False) == mc.to_json(timings=False)
    d = json.loads(path.read_text())
    assert d["schema"] == "payload_id.montecarlo/1" and len(d["cases"][0]["runs"]["ml"]) == 4
    assert d["cases"][0]["metrics"]["rls"]["mass"]["amv"] > 0


def test_monte_carlo_spawned_workers_equal_in_process_over_two_levels(monkeypatch):
    """Spawned workers start with empty caches (no fork inheritance) and two noise levels share
    one clean window: a 2-level study with spawned workers equals the in-process one, bit for
    bit, bounds included."""
    from payload_id.evaluation import montecarlo

    cfg = MonteCarloConfig(runs=2, seed=50, noise_levels=(0.01, 0.05), sensor_sets=("full",),
                           methods=("batch_ls",))
    ref = run_monte_carlo(cfg, progress=False)
    monkeypatch.setattr(montecarlo.multiprocessing, "get_all_start_methods", lambda: ["spawn"])
    got = run_monte_carlo(replace(cfg, workers=2), progress=False)
    assert got.to_json(timings=False) == ref.to_json(timings=False)
    a, b = ref.case("full", 0.01), ref.case("full", 0.05)
    assert a.crlb["nuisance"] == pytest.approx([x / 5 for x in b.crlb["nuisance"]], rel=1e-12)
    assert not np.array_equal(a.estimates("batch_ls"), b.estimates("batch_ls"))


def test_ml_beats_the_baselines_on_mad_at_5_percent(mc):
    case = mc.case("full", 0.05)
    ml = case.metrics("ml")
    for b in ("rls", "apsa", "batch_ls"):
        mb = case.metrics(b)
        for p in ("mass", "inertia"):
            assert ml[p].mad < mb[p].mad, (b, p, ml[p].mad, mb[p].mad)
    assert ml["mass"].n == 4 and ml["mass"].sd_over_crlb < 2.0


@pytest.mark.parametrize("sensor_set", ["full", "strain"])
def test_case_crlb_is_the_direct_bound_at_that_level(sensor_set):
    """The study computes the bound once per (sensor set, kind) and scales it with the noise
    level; that must equal Scenario.bound at the level itself (it does while the noise SDs are
    level x channel RMS), and level 0 has no bound."""
    from payload_id.evaluation.montecarlo import _crlb, case_scenario

    for level in (0.003, 0.05):
        got = _crlb(sensor_set, level)
        for kind in ("nuisance", "known"):
            direct = case_scenario(sensor_set, level).bound(kind)
            # equal up to rounding: the nuisance Schur complement amplifies it (1.4e-8 with
            # numpy 1.21 / scipy 1.8, Humble's; a scaling error would be of the order of 1)
            assert got[kind] == pytest.approx(list(direct.sd), rel=1e-6), (kind, level)
    assert _crlb(sensor_set, 0.0) == {"nuisance": None, "known": None}


def test_noisy_windows_share_one_clean_window_and_scale_with_the_level():
    """Every noise level of a sensor set sees the same clean window (simulated once, read-only)
    and, for one seed, the same standard-normal draws: the noise itself is linear in the level."""
    from payload_id.evaluation.montecarlo import case_scenario, noisy_window

    sc1, w1 = noisy_window("full", 0.01, 3)
    sc2, w2 = noisy_window("full", 0.02, 3)
    clean = case_scenario("full", 0.01).clean()[0]
    assert sc1.noise == 0.01 and sc2.noise == 0.02
    assert np.array_equal(w1.tau, clean.tau) and np.array_equal(w2.t, clean.t)
    n1, n2 = w1.y - clean.y, w2.y - clean.y
    assert np.max(np.abs(n2 - 2 * n1)) <= 1e-12 * np.max(np.abs(n2))
    rms = np.sqrt(np.mean(clean.y**2, axis=1))
    assert np.std(n1, axis=1) / rms == pytest.approx(np.full(6, 0.01), rel=0.1)
    assert not w1.tau.flags.writeable


def test_monte_carlo_config_validation_and_progress():
    with pytest.raises(ValueError, match="tuning seeds"):
        MonteCarloConfig(runs=10, seed=10**6 - 5)
    with pytest.raises(ValueError, match="workers must be an integer >= 1"):
        MonteCarloConfig(workers=0)
    assert MonteCarloConfig(workers=8).workers == 8   # a workstation's cores
    with pytest.raises(ValueError, match="sensor sets"):
        MonteCarloConfig(sensor_sets=("nope",))
    buf = io.StringIO()            # not a TTY: silent unless forced
    p = Progress(3, stream=buf)
    p.update()
    p.close()
    assert buf.getvalue() == ""
    p = Progress(2, stream=buf, enabled=True)
    p.update()
    p.update()
    p.close()
    assert "2/2 runs" in buf.getvalue() and "#" in buf.getvalue()


# --- reproduce and the commands ---------------------------------------------------------------
@needs_extra("plot")
def test_reproduce_writes_every_table_and_figure(tmp_path, capsys):
    from payload_id.cli import main
    from payload_id.evaluation.reproduce import FIGURES

    out = tmp_path / "rep"
    rc = main(["reproduce", "--runs", "2", "--out", str(out), "--noise", "0.05",
               "--sensor-set", "full", "--seed", "7", "--progress", "off"])
    assert rc == 0
    assert "report.md" in capsys.readouterr().out
    for name in FIGURES.values():
        data = (out / name).read_bytes()
        assert data[:8] == PNG_MAGIC, name
        assert 5_000 < len(data) < 200_000, (name, len(data))
    text = (out / "report.md").read_text()
    for heading in ("## Table 2 analogue", "## Table 3 analogue", "## Table 4 analogue",
                    "## Every case", "## Baselines", "## Where our numbers differ",
                    "## Timings"):
        assert heading in text, heading
    # Table 4 has the per-run numbers and AMVs of every method
    t4 = text.split("## Table 4 analogue")[1].split("## Every case")[0]
    amv = [line for line in t4.splitlines() if line.startswith("| **AMV**")]
    assert len(amv) == 2
    cells = [c.strip() for c in amv[0].strip("|").split("|")][2:]
    from payload_id.evaluation.montecarlo import ALL_METHODS

    assert len(cells) == len(ALL_METHODS)  # paper, modal, ml, frequency, 3 baselines
    # the paper chain may give no estimate at 5 % ("-"); every other method an AMV near 100 kg
    assert cells[0] == "-" or math.isfinite(float(cells[0]))
    assert all(abs(float(c) - 100) < 5 for c in cells[1:])
    res_m = json.loads((out / "results.json").read_text())["cases"][0]["metrics"]
    assert cells[2] == f"{res_m['ml']['mass']['amv']:.4f}"       # the report shows results.json
    assert "| 1 | 7 |" in t4 and "| 2 | 8 |" in t4
    t2 = text.split("## Table 2 analogue")[1].split("## Table 3")[0]
    assert "2.9427e+01i" in t2 and "9.9094e+02i" in t2
    res = json.loads((out / "results.json").read_text())
    assert [c["noise"] for c in res["cases"]] == [0.05]


def test_accuracy_command(capsys):
    from payload_id.cli import main

    rc = main(["accuracy", "--seeds", "2", "--scenario", "paper_full", "--method", "modal",
               "--quiet"])
    text = capsys.readouterr().out
    assert rc in (0, 1)
    assert "| paper_full | modal |" in text and "Cramér-Rao bounds" in text
    assert main(["accuracy", "--scenario", "nope"]) == 2


def test_reproduce_without_matplotlib_stops_before_the_monte_carlo(tmp_path, monkeypatch, capsys):
    # it used to run every window first and fail at the figures, minutes later, with no report
    import importlib.util

    from payload_id.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "matplotlib" else real(name, *a))
    out = tmp_path / "rep"
    rc = main(["reproduce", "--runs", "2", "--out", str(out), "--progress", "off"])
    assert rc == 2 and "--no-figures" in capsys.readouterr().err
    assert not out.exists()  # nothing was run
