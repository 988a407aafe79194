"""The frequency method (identification/frequency.py): exact on noise-free data, its pieces
against closed forms, its accuracy under noise against its own SDs, and its diagnostics."""
from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from payload_id.identification import IdentifierConfig, Window, frequency, identify
from payload_id.identification.frequency import (PayloadEquations, _restart_candidates, _settled,
                                                 assign_modes, frequency_stage,
                                                 subspace_eigenvalues)
from payload_id.identification.robust import output_error_model
from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors, strain_gauge_sensors
from payload_id.model.sensors import SensorChannel, SensorSet
from payload_id.simulation import PaperBurst, Prbs, add_noise, simulate

FULL = full_state_sensors(2)
ACCELEROMETERS = SensorSet((SensorChannel("theta", "encoder"), SensorChannel("theta_dot", "gyro"),
                            SensorChannel("acc_1", "acceleration", position=0.5),
                            SensorChannel("acc_2", "acceleration", position=1.0)))
TRUTH = (PAPER_PLANT.payload_mass, PAPER_PLANT.payload_inertia)


def _window(sensors, excitation, noise=0.0, seed=0, seconds=1.8, plant=PAPER_PLANT):
    rec = simulate(ManipulatorModel(plant), sensors, excitation, seconds, 1e-3)
    y, _ = add_noise(rec.y, noise, seed)
    return Window(rec.t, rec.tau, y, sensors.names)


def _cfg(sensors=FULL, **kw):
    return IdentifierConfig(PAPER_PLANT, sensors, method="frequency", **kw)


def _err(est) -> float:
    return max(abs(est.mass / TRUTH[0] - 1), abs(est.inertia / TRUTH[1] - 1))


@pytest.mark.parametrize("excitation", [PaperBurst(), Prbs(amplitude=20.0, bit_time=0.01, seed=0)],
                         ids=["paper", "prbs"])
def test_noise_free_windows_give_the_payload_to_rounding(excitation) -> None:
    est = identify(_window(FULL, excitation), _cfg())
    assert est.status == "OK", est.reasons
    assert _err(est) < 1e-8


def test_strain_gauge_sensors_noise_free() -> None:
    sensors = strain_gauge_sensors()
    est = identify(_window(sensors, PaperBurst()), _cfg(sensors))
    assert est.status == "OK", est.reasons
    assert _err(est) < 1e-7


def test_subspace_start_finds_both_flexible_frequencies() -> None:
    w = _window(FULL, PaperBurst())
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    lam = subspace_eigenvalues(w.tau, w.y, 1e-3, 6)
    truth = model.frequencies(TRUTH)
    bands = [(2.0, 400.0), (900.0, 1800.0)]
    found = assign_modes(lam, bands, 2.0, math.pi / 1e-3)
    assert set(found) == {1, 2}
    for j in (1, 2):
        assert found[j] == pytest.approx(truth[j], rel=1e-7)


def test_start_prefers_the_realized_mode_with_the_model_damping() -> None:
    """Two realized modes in the second mode's band: the undamped one (the model's zeta = 0) is
    the start, not the heavily damped one nearer the band's centre (the PRBS window at 5 %
    noise whose spurious 1599 rad/s start cost 9 passes)."""
    def lam(w, d):
        return complex(-d * w, w * math.sqrt(1 - d * d))

    eig = np.array([lam(29.0, 0.4), lam(990.9, 0.0), lam(1599.1, 0.271)])
    eig = np.concatenate([eig, eig.conj()])
    bands = [(2.0, 363.6), (955.3, 1744.0)]
    assert assign_modes(eig, bands, 2.0, math.pi / 1e-3) == {1: pytest.approx(29.0),
                                                             2: pytest.approx(990.9)}


def test_payload_equations_hold_at_the_true_payload_and_solve_back() -> None:
    """det(K - w^2 M0(m, J)) = 0 at the model's own frequencies, kappa = 1 / M11: the residuals
    vanish at the truth, the closed-form pairs contain it and the solve returns it."""
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    w = model.frequencies(TRUTH)
    m11 = ManipulatorModel(PAPER_PLANT).mass_matrix_at(*TRUTH)[0, 0]
    eqs = PayloadEquations.build(model, {1: w[1], 2: w[2]}, {1: 1e-3, 2: 1e-3},
                                 (1.0 / m11, 1e-6))
    r, _ = eqs.residuals(np.array(TRUTH))
    assert np.max(np.abs(r)) < 1e-4  # in SDs of 1e-3 rad/s: 1e-7 rad/s, eigh rounding
    pairs = eqs.pair_solutions()
    assert any(np.allclose(p, TRUTH, rtol=1e-8) for p in pairs)
    theta, cov, chi2 = eqs.solve()
    assert theta == pytest.approx(TRUTH, rel=1e-8)
    assert chi2 < 1e-12
    # a wrong third equation is seen: the misfit grows
    bad = PayloadEquations.build(model, {1: w[1], 2: w[2]}, {1: 1e-3, 2: 1e-3},
                                 (1.05 / m11, 1e-6))
    assert bad.solve()[2] > 100.0


def test_one_equation_is_an_error() -> None:
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    eqs = PayloadEquations.build(model, {1: 29.4}, {1: 1e-3}, None)
    with pytest.raises(ValueError, match="two are needed"):
        eqs.solve()


def test_error_under_noise_matches_its_standard_deviation() -> None:
    """10 windows at 1 % noise: the errors are unbiased and their spread is what the reported
    SDs say (each normalised error within 4 SD, RMS of the normalised errors in [0.4, 2.5])."""
    zs, errs = [], []
    for seed in range(10):
        est = identify(_window(FULL, PaperBurst(), 0.01, seed), _cfg())
        assert est.status == "OK", est.reasons
        zs += [(est.mass - TRUTH[0]) / est.sd_mass, (est.inertia - TRUTH[1]) / est.sd_inertia]
        errs.append(_err(est))
    zs = np.array(zs)
    assert np.max(np.abs(zs)) < 4.0
    assert 0.4 < math.sqrt(np.mean(zs**2)) < 2.5
    assert np.median(errs) < 1e-3  # the paper chain is tens of % off here (docs/sensitivity.md)


def test_inconsistent_equations_are_flagged_not_returned_silently() -> None:
    """A model whose link is 1 % softer than the plant's: the frequencies and the rigid inertia
    disagree (PRBS, where the rigid inertia is determined), so the estimate carries the model
    mismatch. 5 % softer: the estimate is not OK either (here: its SD is flagged)."""
    prbs = Prbs(amplitude=20.0, bit_time=0.01, seed=0)
    for factor, noise in ((1.01, 0.0), (1.01, 0.01), (1.05, 0.01)):
        stiff = PAPER_PLANT.__class__(**{**PAPER_PLANT.__dict__,
                                         "youngs_modulus": PAPER_PLANT.youngs_modulus * factor})
        est = identify(_window(FULL, prbs, noise, 0, plant=stiff), _cfg())
        assert est.status != "OK", (factor, noise)
        if factor == 1.01:
            assert any("payload equations disagree" in r for r in est.reasons), est.reasons


def test_passes_count_every_pass_run(monkeypatch) -> None:
    """frequency_passes counts every variable-projection pass on the window: those of restarts
    that ended in an error and the one-pass trials of a missing mode's roots too (on these
    windows the count before had left out 2 of 6 and 2 of 5 passes)."""
    real = frequency.fit_frequencies
    for sensors, seed in ((FULL, 2), (ACCELEROMETERS, 1)):
        w = _window(sensors, Prbs(amplitude=20.0, bit_time=0.01, seed=0), 0.05, seed)
        calls = []

        def counted(b, y, omegas):
            calls.append(1)
            return real(b, y, omegas)

        monkeypatch.setattr(frequency, "fit_frequencies", counted)
        res = frequency_stage(output_error_model(PAPER_PLANT, sensors, 1e-3), w.tau, w.y)
        assert res.passes == len(calls) >= 3, (res.passes, len(calls))


def test_stage_reports_passes_and_equations() -> None:
    w = _window(FULL, Prbs(amplitude=20.0, bit_time=0.01, seed=0), 0.01, 1)
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    res = frequency_stage(model, w.tau, w.y)
    assert 2 <= res.passes <= 6
    assert res.fit.kappa is not None  # a PRBS determines the rigid inertia
    assert res.equations.count == 3 and res.dof == 1
    m11 = ManipulatorModel(PAPER_PLANT).mass_matrix_at(*TRUTH)[0, 0]
    k, sk = res.fit.kappa
    assert abs(k - 1.0 / m11) < 4 * sk
    # the paper's single sinusoid does not determine it
    w2 = _window(FULL, PaperBurst(), 0.01, 1)
    assert frequency_stage(model, w2.tau, w2.y).fit.kappa is None


def test_nonlinear_plant_is_flagged_by_the_forced_response_test() -> None:
    """The paper's sinusoid gives two frequencies for two unknowns (no redundancy): on the
    nonlinear plant the estimate is ~24 % off and only the forced-response test can see it."""
    rec = simulate(ManipulatorModel(PAPER_PLANT), FULL, PaperBurst(), 1.8, 1e-3, linear=False)
    est = identify(Window(rec.t, rec.tau, rec.y, FULL.names), _cfg())
    assert est.status == "WARN"
    assert any("forced response" in r for r in est.reasons), est.reasons
    assert est.quality["forced_response_chi2"] > 1e6
    # the linear plant passes the same test, noise-free and at 5 % noise
    for noise in (0.0, 0.05):
        ok = identify(_window(FULL, PaperBurst(), noise, 3), _cfg())
        assert ok.status == "OK", ok.reasons
        assert ok.quality["forced_response_chi2"] < 3 * ok.quality["forced_response_dof"] + 10


def test_strain_gauges_under_noise_never_ok_when_wrong() -> None:
    """Encoder + gyro + 3 strain gauges at 5 % noise: the small realization misses the first
    mode, the periodogram start takes over; whatever comes out is either within 3 SD of the
    truth or not OK."""
    sensors = strain_gauge_sensors()
    for seed in range(4):
        est = identify(_window(sensors, PaperBurst(), 0.05, seed), _cfg(sensors))
        if est.status == "OK":
            assert abs(est.mass - TRUTH[0]) < 3 * est.sd_mass
            assert abs(est.inertia - TRUTH[1]) < 3 * est.sd_inertia


def test_zoh_mode_sensitivity_is_the_derivative_of_the_mode_response() -> None:
    """d/dw of the ZOH mode responses (two all-pole passes) against a central difference of
    the responses themselves, undamped and damped; F, G equal :func:`_zoh_mode`'s."""
    from payload_id.identification.robust import _zoh_mode, zoh_mode_sensitivity

    u = np.random.default_rng(3).standard_normal(1800)
    for w, zeta in ((29.4, 0.0), (990.9, 0.0), (29.4, 0.02)):
        f, g = _zoh_mode(w, zeta, 1e-3, u)
        f2, g2, df, dg = zoh_mode_sensitivity(w, zeta, 1e-3, u)
        assert np.max(np.abs(f2 - f)) <= 1e-12 * np.max(np.abs(f))
        assert np.max(np.abs(g2 - g)) <= 1e-12 * np.max(np.abs(g))
        h = 1e-6 * w
        fp, gp = _zoh_mode(w + h, zeta, 1e-3, u)
        fm, gm = _zoh_mode(w - h, zeta, 1e-3, u)
        assert np.max(np.abs(df - (fp - fm) / (2 * h))) <= 1e-6 * np.max(np.abs(df))
        assert np.max(np.abs(dg - (gp - gm) / (2 * h))) <= 1e-6 * np.max(np.abs(dg))
    with pytest.raises(ValueError, match="omega > 0"):
        zoh_mode_sensitivity(0.0, 0.0, 1e-3, u)


def test_accelerometers_noise_free_pass_the_forced_response_test() -> None:
    """Accelerometers (direct feedthrough: a tau column) with the paper's sinusoid, whose
    forced columns are nearly collinear: exact payload, and the forced-response chi-square is at
    rounding level (it was 400-700 when computed from differences of |y|^2-sized numbers)."""
    est = identify(_window(ACCELEROMETERS, PaperBurst()), _cfg(ACCELEROMETERS))
    assert est.status == "OK", est.reasons
    assert _err(est) < 1e-7
    assert abs(est.quality["forced_response_chi2"]) < 1e-3


def test_settled_rule() -> None:
    """Settled: a step below half an SD, or quadratic convergence (step contracting 4x and the
    predicted next step s^3 / s_prev^2 below 0.01 SD) over the same modes."""
    assert _settled(np.array([0.4, 0.1]), None)
    assert not _settled(np.array([0.7, 0.2]), None)
    assert _settled(np.array([0.7, 0.2]), np.array([53.0, 10.0]))   # 0.7^3 / 53^2 = 1.2e-4
    assert not _settled(np.array([4.5, 0.4]), np.array([4.2, 1.0]))  # not contracting
    assert not _settled(np.array([3.0, 0.1]), np.array([13.0, 1.0]))  # 27 / 169 > 0.01
    assert not _settled(np.array([0.7]), np.array([53.0, 10.0]))      # a mode entered


def test_frequencies_that_did_not_settle_are_flagged(monkeypatch) -> None:
    """With one pass allowed, the first step from the subspace start (tens of SDs at 5 % noise)
    is the last: the estimate says so instead of passing for the optimum."""
    w = _window(FULL, PaperBurst(), 0.05, 3)
    est = identify(w, _cfg())
    assert est.status == "OK", est.reasons  # with the default limit it settles, unflagged
    assert est.quality["frequency_passes"] >= 2
    monkeypatch.setattr(frequency, "MAX_PASSES", 1)
    one = identify(w, _cfg())
    assert one.quality["frequency_passes"] == 1
    assert one.quality["frequency_last_step_sd"] > 1.0
    assert one.status == "WARN"
    assert any("did not settle" in r for r in one.reasons), one.reasons


def test_restart_candidates_put_a_wrong_frequency_back() -> None:
    """Three equations (two frequencies and the PRBS's rigid inertia): move either identified
    frequency 0.3 % off and a root of the other two equations gives that mode its true frequency.
    Both modes are candidates: a left-out row leaves an exactly determined pair either way."""
    w = _window(FULL, Prbs(amplitude=20.0, bit_time=0.01, seed=0))
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    res = frequency_stage(model, w.tau, w.y)
    truth = model.frequencies(TRUTH)
    for bad in (1, 2):
        omegas = dict(res.fit.omegas)
        omegas[bad] *= 1.003
        cov = np.diag([(1e-3 * omegas[j]) ** 2 for j in sorted(omegas)])  # 0.1 % SDs
        fit = replace(res.fit, omegas=omegas, covariance=cov)
        eqs = PayloadEquations.build(model, omegas, fit.sd, fit.kappa)
        theta, cov_t, chi2 = eqs.solve()
        run = frequency._Run(fit, eqs, theta, cov_t, chi2, model.frequencies(theta), True)
        candidates = _restart_candidates(model, run)
        assert {j for j, _ in candidates} == {1, 2}
        err = {j: min(abs(w / truth[j] - 1) for k, w in candidates if k == j) for j in (1, 2)}
        assert err[bad] < 1e-6          # one root of the other two equations is the truth
        # the right frequency's candidates are wrong (the other pair contains the bad row):
        # the equations cannot tell which row is wrong, the restarts' data fit has to
        assert err[3 - bad] > 1e-4


def test_a_start_no_payload_explains_is_abandoned_early() -> None:
    """Accelerometers, the paper's sinusoid, 5 % noise (seed 102): the subspace start puts mode 1
    at 23.9 rad/s (true 29.43) and the passes wander off (21.4 rad/s after two); the frequencies
    no positive payload gives end those passes, the periodogram start takes over, and the
    estimate is right and OK. (Running on to the pass limit gave 27 % off, flagged.)"""
    est = identify(_window(ACCELEROMETERS, PaperBurst(), 0.05, 102), _cfg(ACCELEROMETERS))
    assert est.status == "OK", est.reasons
    assert abs(est.mass - TRUTH[0]) < 3 * est.sd_mass
    assert abs(est.inertia - TRUTH[1]) < 3 * est.sd_inertia
    assert _err(est) < 2e-3


def test_forced_response_test_is_calibrated_where_the_forced_part_fixes_the_payload() -> None:
    """Strain gauges, the sinusoid, 1 % noise, linear plant: the forced responses fix the payload
    better than the frequencies do, so the estimate's own error must not count as a mismatch.
    Over 20 windows the statistic averages its dof (it was 2.0x its dof, and 2 of 20 windows
    were flagged (forced response not reproduced), before the payload was allowed to move
    within its covariance) and never reaches the 1e-4 limit."""
    sensors = strain_gauge_sensors()
    ratios = []
    for seed in range(100, 120):
        est = identify(_window(sensors, PaperBurst(), 0.01, seed), _cfg(sensors))
        if "forced_response_chi2" not in est.quality:
            continue  # the method failed on this window (ERROR, said so)
        assert not any("forced response" in r for r in est.reasons), (seed, est.reasons)
        ratios.append(est.quality["forced_response_chi2"] / est.quality["forced_response_dof"])
    assert len(ratios) >= 18
    assert 0.6 < np.mean(ratios) < 1.4


def test_a_pass_that_moves_a_frequency_out_of_range_abandons_the_start(monkeypatch) -> None:
    """A Gauss-Newton step to a frequency <= 0 (or near Nyquist) means the start was not that
    mode: the passes stop with a FrequencyMethodError naming it (the stage then tries the
    periodogram start), instead of building a basis at a negative frequency."""
    w = _window(FULL, PaperBurst(), 0.05, 1)
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    basis = frequency.WindowBasis(model, w.tau, 2)
    real = frequency.fit_frequencies

    def step_below_zero(b, y, omegas):
        fit = real(b, y, omegas)
        return replace(fit, omegas={**fit.omegas, 1: -23.9})

    monkeypatch.setattr(frequency, "fit_frequencies", step_below_zero)
    with pytest.raises(frequency.FrequencyMethodError, match="mode 1 to -23.9 rad/s"):
        frequency._passes(model, basis, w.y, {1: 29.4, 2: 990.9})


def test_a_mode_never_identified_is_an_error_when_two_payloads_remain(monkeypatch) -> None:
    """A PRBS window gives two frequencies and the rigid inertia. When the start misses mode 1 and
    it cannot be placed (here: the model's frequency is forced out of range), mode 2 and kappa
    remain, and two payloads satisfy them exactly: ERROR naming the missing mode and both
    payloads, values withheld (not a payload chosen by rounding, not "did not settle")."""
    w = _window(FULL, Prbs(amplitude=20.0, bit_time=0.01, seed=0), 0.01, 1)
    model = output_error_model(PAPER_PLANT, FULL, 1e-3)
    # the shared cached model: its derived caches (bands, tapers) must not keep patched values
    monkeypatch.setattr(model, "derived", {})
    real_assign = frequency.assign_modes
    monkeypatch.setattr(frequency, "assign_modes",
                        lambda *a, **k: {j: x for j, x in real_assign(*a, **k).items() if j != 1})
    real_freq = type(model).frequencies
    monkeypatch.setattr(type(model), "frequencies",
                        lambda self, th: np.concatenate([[0.0, -1.0], real_freq(self, th)[2:]]))
    est = identify(w, _cfg())
    assert est.status == "ERROR", est.reasons
    why = [r for r in est.reasons if "flexible mode(s) [1] not identified" in r]
    assert why and "exact solutions" in why[0] and why[0].count(" kg m^2)") == 2, est.reasons
    assert not any("did not settle" in r for r in est.reasons)
    assert math.isnan(est.mass) and math.isnan(est.inertia)


def test_a_missing_mode_enters_at_the_root_the_data_prefer() -> None:
    """Full states, PRBS, 5 % noise, seed 8: the start misses mode 1, and mode 2 with kappa have
    two exact payloads. Which root placed mode 1 was decided by rounding (a fresh model gave
    WARN at 378 kg, the cached one OK at 99.9 kg); each root now gets a pass and the better data
    fit wins, so both agree and are right."""
    from payload_id.identification.refine import OutputErrorModel

    w = _window(FULL, Prbs(amplitude=20.0, bit_time=0.01, seed=0), 0.05, 8)
    fresh = frequency_stage(OutputErrorModel(PAPER_PLANT, FULL, 1e-3), w.tau, w.y)
    est = identify(w, _cfg())
    assert est.status == "OK", est.reasons
    assert np.allclose(fresh.theta, [est.mass, est.inertia], rtol=1e-9, atol=0)
    assert abs(est.mass - TRUTH[0]) < 3 * est.sd_mass
    assert abs(est.inertia - TRUTH[1]) < 3 * est.sd_inertia


def test_a_restart_replaces_the_run_only_when_it_fits_the_data_better() -> None:
    """Accelerometers, PRBS, 5 % noise, seed 2: the start takes a spurious 181 rad/s for mode 1.
    Of the restarts, one converges to the true 29.45 rad/s and fits the data; a later one
    settles at 51 rad/s with a smaller payload chi-square but a worse data fit than that run. It
    must not replace it (compared with the first run instead, it did: 373 % off, flagged)."""
    est = identify(_window(ACCELEROMETERS, Prbs(amplitude=20.0, bit_time=0.01, seed=0), 0.05, 2),
                   _cfg(ACCELEROMETERS))
    assert est.status == "OK", est.reasons
    assert est.quality["omega_identified:1"] == pytest.approx(29.43, abs=0.1)
    assert abs(est.mass - TRUTH[0]) < 3 * est.sd_mass
    assert abs(est.inertia - TRUTH[1]) < 3 * est.sd_inertia


def test_subspace_rows_hold_the_states_and_one_channel_is_refused() -> None:
    """(rows - 1) m >= order: 3 channels of a 4-mode plant had got 4 rows (9 for 10 states).
    One channel is refused by name: with enough rows a review found 11 of 648 single-channel
    windows OK 20-60 SD off (strain gauge at 0.1 m, PRBS, 10 s, 5 %: mode 1 at 31.4 rad/s)."""
    assert frequency.subspace_rows(6, 6) == 4 and frequency.subspace_rows(2, 6) == 4
    assert frequency.subspace_rows(2, 8) == 5 and frequency.subspace_rows(3, 10) == 5
    sensors = SensorSet((SensorChannel("theta", "encoder"),))
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, Prbs(amplitude=20.0, bit_time=0.01,
                                                                  seed=0), 1.8, 1e-3)
    w = Window(rec.t, rec.tau, add_noise(rec.y, 0.01, 0)[0], sensors.names)
    est = identify(w, IdentifierConfig(PAPER_PLANT, sensors, method="frequency"))
    assert est.status == "ERROR" and math.isnan(est.mass)
    assert "needs at least two output channels" in est.reasons[0], est.reasons


def test_an_indefinite_fisher_inverse_is_a_singular_pass_not_a_math_error() -> None:
    """A 1000-SD spike in acc_2 of a 2 ms window cut from a run: a pass's inverse Fisher
    information had a negative diagonal, and the SD's math.sqrt ended the method in 'frequency
    method failed: math domain error' (found by a review). Treated like a singular one (no step,
    infinite SD), the next passes converge: right estimate, the spike named."""
    dt = 2e-3
    rec = simulate(ManipulatorModel(PAPER_PLANT), ACCELEROMETERS, PaperBurst(period=2.0), 6.0, dt)
    sl = slice(1250, 2150)
    y = add_noise(rec.y[:, sl], 0.01, 7)[0]
    ch = ACCELEROMETERS.names.index("acc_2")
    y[ch, 265] += 1000 * 0.01 * np.sqrt(np.mean(rec.y[ch, sl] ** 2))
    est = identify(Window(rec.t[sl], rec.tau[sl], y, ACCELEROMETERS.names), _cfg(ACCELEROMETERS))
    assert est.status == "WARN"
    (reason,) = est.reasons
    assert reason.startswith("outlying samples") and "acc_2: 1 sample(s) beyond it" in reason
    assert abs(est.mass - TRUTH[0]) < 3 * est.sd_mass
    assert abs(est.inertia - TRUTH[1]) < 3 * est.sd_inertia
