"""Accurate identification (issue 3): CRLB, modal stage, ML refinement, calibration, mismatch.

The 50-seed acceptance study lives in ``payload_id.evaluation.accuracy.accuracy_report``
(``payload-id accuracy``); here the same statistics at 10-12 seeds with bounds that are loose
enough for that sample size but still fail for a broken estimator.
"""
import math

import numpy as np
import pytest

from payload_id.evaluation.accuracy import (Scenario, accuracy_report, monte_carlo, run_method,
                                            scenarios)
from payload_id.evaluation.crlb import crlb
from payload_id.identification import OK, WARN, IdentifierConfig, Window
from payload_id.identification.refine import OutputErrorModel, fit_output_error, identify_ml
from payload_id.identification.whiteness import residual_whiteness
from payload_id.identification.robust import identify_modal, modal_stage
from payload_id.model import (PAPER_PLANT, SensorChannel, SensorSet, discrete_state_space,
                              full_state_sensors, strain_gauge_sensors)
from payload_id.model.manipulator import ManipulatorModel
from payload_id.simulation import PaperBurst, add_noise

TRUTH = np.array([100.0, 200.0])
SCEN = scenarios(0.05)


def _rel_err(est):
    return np.abs(np.array([est.mass, est.inertia]) / TRUTH - 1)


@pytest.fixture(scope="module")
def mc_full():
    """24 seeds of the paper scenario (full states, 5 %), modal + ML (x0 estimated)."""
    return monte_carlo(SCEN["paper_full"], ("modal", "ml"), range(500, 524))


@pytest.fixture(scope="module")
def bound_full():
    return SCEN["paper_full"].bound("nuisance")


# --- the model the likelihood is built on ---------------------------------------------------
@pytest.mark.parametrize("plant,sensors", [
    (PAPER_PLANT, full_state_sensors(2)),
    (PAPER_PLANT, strain_gauge_sensors()),
    (PAPER_PLANT.replace(damping_ratio=0.02),
     SensorSet((SensorChannel("acc", "acceleration", position=0.8),
                SensorChannel("theta", "encoder")))),
], ids=["full", "strain", "damped_accelerometer"])
def test_output_error_model_equals_the_zoh_state_space(plant, sensors):
    model = ManipulatorModel(plant)
    d = discrete_state_space(model, sensors, 1e-3)
    u = PaperBurst()(np.arange(900) * 1e-3)
    x0 = np.random.default_rng(3).standard_normal(d.n_states) * 1e-3
    x, ys = x0.copy(), []
    for k in range(u.size):
        ys.append(d.c @ x + d.d[:, 0] * u[k])
        x = d.a @ x + d.b[:, 0] * u[k]
    ref = np.array(ys).T
    y = OutputErrorModel(plant, sensors, 1e-3).simulate((100.0, 200.0), u, x0)
    scale = np.sqrt(np.mean(ref**2, axis=1))
    assert np.max(np.abs(y - ref) / scale[:, None]) < 1e-8


# --- Cramér-Rao bound -----------------------------------------------------------------------
def test_crlb_cross_check_with_the_issue():
    """Issue 3: full states, 5 %, 1.8 s from rest: SD 0.019 kg / 0.082 kg m^2, corr ~ -0.83."""
    u = PaperBurst()(np.arange(1800) * 1e-3)
    known = crlb(PAPER_PLANT, full_state_sensors(2), u, 1e-3, noise_level=0.05)
    assert known.sd[0] == pytest.approx(0.019, rel=0.1)
    assert known.sd[1] == pytest.approx(0.082, rel=0.1)
    assert known.correlation == pytest.approx(-0.83, abs=0.03)
    # not knowing the initial state costs information, never gains it
    nuis = crlb(PAPER_PLANT, full_state_sensors(2), u, 1e-3, noise_level=0.05,
                initial_state="nuisance")
    assert np.all(nuis.sd > known.sd * 1.2)
    # the bound scales with the noise SD
    half = crlb(PAPER_PLANT, full_state_sensors(2), u, 1e-3, noise_level=0.025)
    assert half.sd == pytest.approx(known.sd / 2, rel=1e-6)
    with pytest.raises(ValueError, match="exactly one"):
        crlb(PAPER_PLANT, full_state_sensors(2), u, 1e-3)


def test_ml_monte_carlo_reaches_the_crlb(mc_full, bound_full):
    ml = mc_full["ml"]
    assert ml.valid.all()
    e = ml.estimates
    sd = e.std(axis=0, ddof=1)
    ratio = sd / bound_full.sd
    # 24 seeds: the sample SD has ~15 % relative error; a 1.6x-inefficient estimator fails this
    assert np.all(ratio < 1.4) and np.all(ratio > 0.65), ratio
    se = sd / math.sqrt(len(e))
    assert np.all(np.abs(e.mean(axis=0) - TRUTH) < 4 * se + 1e-3 * TRUTH * 0.05)


def test_reported_uncertainty_is_calibrated(mc_full, bound_full):
    ml = mc_full["ml"]
    # the Fisher information at the estimate (noise SDs from the data) is the CRLB to ~10 %
    assert np.allclose(ml.reported_sd, bound_full.sd[None, :], rtol=0.1)
    # and agrees with the spread of the estimates
    emp = ml.estimates.std(axis=0, ddof=1)
    rep = np.sqrt(np.mean(ml.reported_sd**2, axis=0))
    assert np.all(rep / emp > 0.65) and np.all(rep / emp < 1.5), rep / emp
    err = np.abs(ml.estimates - TRUTH)
    coverage = np.mean(err <= 1.96 * ml.reported_sd, axis=0)
    assert np.all(coverage >= 20 / 24)
    assert all(s == OK for s in ml.status)


# --- modal stage ----------------------------------------------------------------------------
def test_modal_stage_bias_and_rsd_at_5_percent(mc_full):
    modal = mc_full["modal"]
    assert modal.valid.all() and all(s == OK for s in modal.status)
    e = modal.estimates
    bias = np.abs(e.mean(axis=0) / TRUTH - 1)
    rsd = e.std(axis=0, ddof=1) / TRUTH
    assert np.all(bias < 0.01) and np.all(rsd < 0.02)
    # measured: bias ~0.05 %, RSD ~0.15 % / 0.25 %; guard against a silent 5x degradation
    assert np.all(rsd < 0.005)


@pytest.mark.parametrize("level", [0.05, 0.10])
def test_modal_stage_survives_noise_with_strain_gauges(level):
    sc = Scenario("s", PAPER_PLANT, strain_gauge_sensors(), PAPER_PLANT, strain_gauge_sensors(),
                  noise=level)
    res = monte_carlo(sc, ("modal",), range(40, 48))["modal"]
    assert res.valid.all()
    e = res.estimates
    assert np.all(np.abs(e.mean(axis=0) / TRUTH - 1) < 0.01)
    assert np.all(e.std(axis=0, ddof=1) / TRUTH < 0.02)


@pytest.mark.parametrize("sensors", [full_state_sensors(2), strain_gauge_sensors()],
                         ids=["full", "strain"])
def test_modal_stage_and_ml_are_exact_without_noise(sensors):
    sc = Scenario("s", PAPER_PLANT, sensors, PAPER_PLANT, sensors)
    w, _ = sc.clean()
    cfg = sc.config()
    m = identify_modal(w, cfg)
    assert m.status == OK, m.reasons
    assert np.all(_rel_err(m) < 1e-6)
    ml = identify_ml(w, cfg)
    assert ml.status == OK, ml.reasons
    assert np.all(_rel_err(ml) < 1e-8)
    assert m.modes[1].omega == pytest.approx(ManipulatorModel(PAPER_PLANT).natural_frequencies[1],
                                             rel=1e-7)


# --- model order, mismatch ------------------------------------------------------------------
def test_six_mode_plant_with_six_mode_identifier_within_0p1_percent():
    w, _ = SCEN["matched_6on6"].clean()
    est = identify_ml(w, SCEN["matched_6on6"].config())
    assert est.status == OK, est.reasons
    assert np.all(_rel_err(est) < 1e-3)
    assert not any("mismatch" in r for r in est.reasons)


def test_two_mode_identifier_on_six_mode_data_raises_the_mismatch_flag():
    sc = SCEN["mismatch_6on2"]
    w, _ = sc.clean()
    for noise_seed in (None, 7):
        y = w.y if noise_seed is None else add_noise(w.y, 0.05, noise_seed)[0]
        win = Window(w.t, w.tau, y, w.channels)
        est = identify_ml(win, sc.config())
        assert est.status == WARN
        assert any("mismatch" in r and "not white" in r for r in est.reasons), est.reasons
        modal = identify_modal(win, sc.config())
        assert modal.status == WARN and any("mismatch" in r for r in modal.reasons)
    # the truncated model is off by tens of percent: that is why the flag matters
    assert np.max(_rel_err(est)) > 0.1


def test_matched_model_does_not_flag_mismatch_under_noise():
    res = monte_carlo(SCEN["paper_full"], ("ml",), range(900, 906))["ml"]
    assert all(s == OK for s in res.status), res.reasons


def test_whiteness_statistic():
    rng = np.random.default_rng(0)
    white = rng.standard_normal((20, 1800))
    p = residual_whiteness(white, 20).p_value
    assert np.mean(p < 0.05) < 0.2 and p.min() > 1e-4
    coloured = np.apply_along_axis(lambda e: np.convolve(e, [1.0, 0.6], "same"), 1, white[:3])
    assert np.all(residual_whiteness(coloured, 20).p_value < 1e-10)


# --- windows that start mid-motion ----------------------------------------------------------
def test_mid_motion_noise_free_recovers_payload_and_initial_state():
    sc = SCEN["mid_motion_full"]
    w, x0 = sc.clean()
    assert np.max(np.abs(x0)) > 0.0 and abs(x0[3]) > 1e-3  # really moving
    model = OutputErrorModel(PAPER_PLANT, sc.sensors, sc.dt)
    start = modal_stage(model, w.tau, w.y)
    assert np.all(np.abs(start.theta / TRUTH - 1) < 1e-6)
    res = fit_output_error(model, w.tau, w.y, start.theta)
    assert np.all(np.abs(res.theta / TRUTH - 1) < 1e-8)
    assert res.x0 == pytest.approx(x0, rel=1e-5, abs=1e-9 * np.max(np.abs(x0)))


@pytest.mark.parametrize("name", ["mid_motion_full", "mid_motion_strain"])
def test_mid_motion_windows_lose_no_accuracy(name):
    sc = SCEN[name]
    bound = sc.bound("nuisance")
    res = monte_carlo(sc, ("ml",), range(300, 310))["ml"]
    assert res.valid.all() and all(s == OK for s in res.status), res.reasons
    e = res.estimates
    sd = e.std(axis=0, ddof=1)
    assert np.all(sd / bound.sd < 1.7), sd / bound.sd
    assert np.all(np.abs(e.mean(axis=0) - TRUTH) < 4 * sd / math.sqrt(len(e)))
    # the reported SD is the window's own bound
    assert np.allclose(res.reported_sd, bound.sd[None, :], rtol=0.15)


def test_known_rest_initial_state_uses_the_tighter_bound():
    sc = SCEN["paper_full"]
    w, _ = sc.clean()
    y, _ = add_noise(w.y, 0.05, 11)
    win = Window(w.t, w.tau, y, w.channels)
    est = run_method("ml_rest", win, sc.config())
    assert est.status == OK
    known = sc.bound("known")
    assert np.array([est.sd_mass, est.sd_inertia]) == pytest.approx(known.sd, rel=0.1)


# --- bad input still gets a clear answer ----------------------------------------------------
def test_bad_windows_are_flagged_by_the_new_methods():
    sc = SCEN["paper_full"]
    w, _ = sc.clean()
    cfg = sc.config()
    y = w.y.copy()
    y[1, 10] = np.nan
    for fn in (identify_modal, identify_ml):
        est = fn(Window(w.t, w.tau, y, w.channels), cfg)
        assert est.status == "ERROR" and math.isnan(est.mass) and "eta_1" in est.reasons[0]
        est = fn(Window(w.t, np.zeros_like(w.tau), w.y, w.channels), cfg)
        assert est.status == "ERROR" and "no excitation" in est.reasons[0]
    with pytest.raises(ValueError, match="initial_state"):
        identify_ml(w, IdentifierConfig(PAPER_PLANT, sc.sensors, options={"initial_state": "x"}))


def test_estimate_serialises_with_the_new_quality_numbers():
    import json

    sc = SCEN["paper_full"]
    w, _ = sc.clean()
    y, _ = add_noise(w.y, 0.05, 2)
    d = identify_ml(Window(w.t, w.tau, y, w.channels), sc.config()).to_dict()
    text = json.dumps(d)
    back = json.loads(text)
    assert back["method"] == "ml" and back["sd_mass"] > 0
    assert {"whiteness_p_min", "fit_min", "noise_sd:theta", "modal_mass"} <= set(back["quality"])
    assert len(back["eigenvalues"]) == 3


# --- the report command ---------------------------------------------------------------------
def test_accuracy_report_small_scale():
    rep = accuracy_report(seeds=3, plan={"paper_full": ("modal", "ml"),
                                         "mismatch_6on2": ("ml",)})
    text = str(rep)
    assert "Cramér-Rao bounds" in text and "| paper_full | ml |" in text
    assert rep.stats["mismatch_6on2"]["ml"]["mismatch_flagged"] == 3
    assert rep.bounds["paper_full"]["known"].sd[0] == pytest.approx(0.018, rel=0.1)
    assert any("ML SD(m_e) <= 1.2 CRLB" in t for t, _, _ in rep.targets)


def test_nonlinear_plant_modal_stays_ml_is_flagged():
    """The nonlinear plant (Eq. 9) moves the 990 rad/s mode a little; the ML reads the payload
    from that mode's phase and goes wrong, but says so; the default modal stage does not use that
    phase and stays accurate; "all" frequency terms behave like the ML."""
    sc = SCEN["nonlinear_full"]
    w, _ = sc.clean()
    y, _ = add_noise(w.y, 0.05, 1)
    win = Window(w.t, w.tau, y, w.channels)
    modal = run_method("modal", win, sc.config())
    assert modal.status == OK and np.all(_rel_err(modal) < 5e-3)
    ml = run_method("ml", win, sc.config())
    assert ml.status == WARN and any("not white" in r for r in ml.reasons)
    allf = run_method("modal_all", win, sc.config())
    assert allf.status == WARN and any("mismatch" in r for r in allf.reasons)


def test_modal_all_frequency_terms_reach_the_crlb(bound_full):
    res = monte_carlo(SCEN["paper_full"], ("modal_all",), range(500, 510))["modal_all"]
    sd = res.estimates.std(axis=0, ddof=1)
    assert np.all(sd / bound_full.sd < 1.6)
    assert np.allclose(res.reported_sd, bound_full.sd[None, :], rtol=0.15)


def test_identify_dispatches_the_new_methods():
    from payload_id.identification import METHODS, identify

    assert {"paper", "modal", "ml"} <= set(METHODS)
    sc = SCEN["paper_full"]
    w, _ = sc.clean()
    y, _ = add_noise(w.y, 0.05, 4)
    win = Window(w.t, w.tau, y, w.channels)
    for method in ("modal", "ml"):
        est = identify(win, IdentifierConfig(PAPER_PLANT, sc.sensors, method=method))
        assert est.method == method and est.status == OK
        assert np.all(_rel_err(est) < 0.01)
    assert identify(win, IdentifierConfig(PAPER_PLANT, sc.sensors)).method == "paper"


@pytest.mark.parametrize("n_modes", [1, 3])
def test_any_number_of_assumed_modes(n_modes):
    plant = PAPER_PLANT.replace(n_modes=n_modes)
    for sensors in (full_state_sensors(n_modes), strain_gauge_sensors()):
        sc = Scenario("n", plant, sensors, plant, sensors)
        w, _ = sc.clean()
        for fn in (identify_modal, identify_ml):
            est = fn(w, sc.config())
            assert est.status == OK, est.reasons
            assert np.all(_rel_err(est) < 1e-6)
            assert len(est.modes) == n_modes + 1
