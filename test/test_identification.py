"""The paper's OKID/ERA + payload least-squares chain."""
import math
import time

import numpy as np
import pytest

from payload_id.identification import (ERROR, OK, IdentificationError, IdentifierConfig, Window,
                                       era, identify, okid)
from payload_id.model import (PAPER_PLANT, ManipulatorModel, discrete_state_space,
                              full_state_sensors, strain_gauge_sensors)
from payload_id.simulation import PaperBurst, add_noise, simulate


def _window(sensors, linear=True, duration=1.8, **kw):
    model = ManipulatorModel(PAPER_PLANT.replace(**kw) if kw else PAPER_PLANT)
    r = simulate(model, sensors, PaperBurst(), duration, 1e-3, linear=linear)
    return Window(r.t, r.tau, r.y, sensors.names), model


@pytest.mark.parametrize("sensors", [full_state_sensors(2), strain_gauge_sensors()],
                         ids=["full_states", "strain_gauges"])
def test_noise_free_linear_chain_is_exact(sensors):
    w, model = _window(sensors)
    est = identify(w, IdentifierConfig(PAPER_PLANT, sensors))
    assert est.status == OK, est.reasons
    assert est.mass == pytest.approx(100.0, rel=1e-4)
    assert est.inertia == pytest.approx(200.0, rel=1e-4)
    flex = sorted(m.omega for m in est.flexible_modes)
    assert flex == pytest.approx(model.natural_frequencies[1:], rel=1e-6)
    assert est.order == 6


def test_okid_recovers_true_markov_parameters():
    s = full_state_sensors(2)
    w, model = _window(s)
    true = discrete_state_space(model, s, 1e-3).markov_parameters(60)
    res = okid(w.tau[None], w.y, 1, 60, direct_feedthrough=False)
    assert np.abs(res.markov - true).max() < 1e-9 * np.abs(true).max()
    # with the u(k) row and p >= 2 the single sinusoid leaves a null space: wrong Markov parameters
    bad = okid(w.tau[None], w.y, 3, 60, direct_feedthrough=True)
    assert np.abs(bad.markov - true).max() > 1e-2 * np.abs(true).max()


def test_era_realizes_a_known_system_and_reports_singular_values():
    s = full_state_sensors(2)
    model = ManipulatorModel(PAPER_PLANT)
    d = discrete_state_space(model, s, 1e-3)
    res = era(d.markov_parameters(90), 40, 40)
    assert res.order == 6 and res.gap > 1e6
    got, true = np.linalg.eigvals(res.a), np.linalg.eigvals(d.a)
    # the flexible modes to 1e-8; the rigid rotation is a Jordan block at z = 1, whose
    # eigenvalues split by ~sqrt(round-off) (measured 4e-7 with numpy 1.26 / OpenBLAS 0.3.23)
    flex = lambda z: np.sort_complex(z[np.abs(np.angle(z)) > 1e-3])  # noqa: E731
    assert flex(got) == pytest.approx(flex(true), rel=1e-8)
    rigid = got[np.abs(np.angle(got)) <= 1e-3]
    assert rigid.size == 2 and np.max(np.abs(rigid - 1.0)) < 1e-5
    with pytest.raises(ValueError, match="rank <= 5"):
        era(d.markov_parameters(20), 5, 5, order=6)  # the paper's alpha = beta = 5


def test_nonlinear_plant_within_one_percent():
    s = full_state_sensors(2)
    w, _ = _window(s, linear=False)
    est = identify(w, IdentifierConfig(PAPER_PLANT, s))
    # the nonlinear plant's third mode sits 0.2 % below the linearized one: flagged, not hidden
    assert est.status in (OK, "WARN"), est.reasons
    assert all("frequency" in r for r in est.reasons)
    assert abs(est.mass / 100 - 1) < 0.01 and abs(est.inertia / 200 - 1) < 0.01


def test_other_payloads_and_paper_coefficients():
    s = full_state_sensors(2)
    w, _ = _window(s, payload_mass=37.0, payload_inertia=12.0, coefficients="paper")
    est = identify(w, IdentifierConfig(PAPER_PLANT.replace(coefficients="paper"), s))
    assert est.mass == pytest.approx(37.0, rel=1e-4) and est.inertia == pytest.approx(12.0, rel=1e-4)


def test_noise_degrades_the_paper_chain_and_is_never_silently_ok():
    """The paper chain at 1 kHz: a 1e-3 noise fraction already ruins it. Whatever it returns is
    either close to the truth or not OK."""
    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    errs, silent = [], 0
    for seed in range(6):
        y, _ = add_noise(w.y, 1e-3, seed)
        est = identify(Window(w.t, w.tau, y, w.channels), cfg)
        if est.status == OK:
            err = max(abs(est.mass / 100 - 1), abs(est.inertia / 200 - 1))
            silent += err > 0.05
        errs.append(est.status)
    assert errs.count(OK) <= 2
    assert silent == 0


def test_bad_inputs_are_flagged_or_raise_with_the_problem_named():
    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    y = w.y.copy()
    y[2, 100] = np.nan
    est = identify(Window(w.t, w.tau, y, w.channels), cfg)
    assert est.status == ERROR and "eta_2" in est.reasons[0] and math.isnan(est.mass)
    est = identify(Window(w.t, np.zeros_like(w.tau), w.y, w.channels), cfg)
    assert est.status == ERROR and "no excitation" in est.reasons[0]
    est = identify(Window(w.t[:20], w.tau[:20], w.y[:, :20], w.channels), cfg)
    assert est.status == ERROR and "too few samples" in est.reasons[0]
    t = w.t.copy()
    t[500:] += 0.01
    est = identify(Window(t, w.tau, w.y, w.channels), cfg)
    assert est.status == ERROR and "uniformly spaced" in est.reasons[0]
    y = w.y.copy()
    y[4] = 0.0
    est = identify(Window(w.t, w.tau, y, w.channels), cfg)
    assert est.status == ERROR and "eta_1_dot" in est.reasons[0]
    with pytest.raises(IdentificationError, match="do not match"):
        identify(Window(w.t, w.tau, w.y[:5], w.channels[:5]), cfg)
    with pytest.raises(IdentificationError, match="no channel"):
        Window.from_channels(w.t, w.tau, {"theta": w.y[0]}, s)


def test_estimate_serializes_to_json():
    import json

    s = full_state_sensors(2)
    w, _ = _window(s)
    d = identify(w, IdentifierConfig(PAPER_PLANT, s)).to_dict()
    text = json.dumps(d)
    assert json.loads(text)["mass"] == pytest.approx(100.0, rel=1e-4)
    assert len(d["eigenvalues"]) >= 3


def _hankel_loops(markov, alpha, beta, shift=0):
    """The definition: block (i, j) = Y_{1 + shift + i + j}."""
    count, m, r = markov.shape
    h = np.empty((alpha * m, beta * r))
    for i in range(alpha):
        for j in range(beta):
            h[i * m:(i + 1) * m, j * r:(j + 1) * r] = markov[1 + shift + i + j]
    return h


@pytest.mark.parametrize("m, r, alpha, beta, shift", [(6, 1, 40, 40, 0), (6, 1, 40, 40, 1),
                                                     (3, 2, 5, 7, 0), (1, 1, 1, 1, 2),
                                                     (4, 3, 9, 2, 1)])
def test_vectorised_hankel_equals_the_loop_definition(m, r, alpha, beta, shift):
    from payload_id.identification import hankel

    markov = np.random.default_rng(m * 100 + r).normal(size=(alpha + beta + shift + 3, m, r))
    h = hankel(markov, alpha, beta, shift)
    assert h.shape == (alpha * m, beta * r) and h.flags.c_contiguous
    assert np.array_equal(h, _hankel_loops(markov, alpha, beta, shift))
    with pytest.raises(ValueError, match="Markov parameters"):
        hankel(markov[:alpha + beta + shift - 1], alpha, beta, shift)


def test_era_order_rule_sees_the_realization_svd_once():
    """``order`` as a callable gets H(0)'s singular values from ERA's own SVD; the realization
    equals the one with that order given as a number, and choose_order picks the same order
    from them as from its own SVD."""
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.pipeline import choose_order

    s = full_state_sensors(2)
    w, _ = _window(s)
    ok = okid(w.tau[None], w.y, 1, 82, direct_feedthrough=False)
    seen = []

    def rule(sv):
        seen.append(sv)
        return 6

    a = era(ok.markov, 40, 40, order=rule)
    b = era(ok.markov, 40, 40, order=6)
    assert len(seen) == 1 and np.array_equal(seen[0], a.singular_values)
    for x, y in ((a.a, b.a), (a.b, b.b), (a.c, b.c), (a.d, b.d)):
        assert np.array_equal(x, y)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    e1, e2 = Estimate(method="paper"), Estimate(method="paper")
    assert choose_order(ok.markov, cfg, e1) == choose_order(ok.markov, cfg, e2, a.singular_values)
    assert e1.reasons == e2.reasons


def test_config_model_is_cached_and_the_config_stays_frozen_and_picklable():
    import dataclasses
    import pickle

    cfg = IdentifierConfig(PAPER_PLANT, full_state_sensors(2))
    assert cfg.model is cfg.model
    assert IdentifierConfig(PAPER_PLANT, full_state_sensors(2), method="modal").model is cfg.model
    other = IdentifierConfig(PAPER_PLANT.replace(length=1.2), full_state_sensors(2))
    assert other.model is not cfg.model and other.model.params == other.plant
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.method = "modal"  # type: ignore[misc]
    back = pickle.loads(pickle.dumps(cfg))
    assert back == cfg and back.model.params == cfg.plant
    assert np.array_equal(back.model.mass_matrix0, ManipulatorModel(PAPER_PLANT).mass_matrix0)


def test_frequency_check_uses_the_same_eigenproblem_as_a_new_model():
    cfg = IdentifierConfig(PAPER_PLANT, full_state_sensors(2))
    for m, j in ((100.0, 200.0), (150.0, 300.0), (1.0, 0.5)):
        new = ManipulatorModel(PAPER_PLANT.with_payload(m, j)).natural_frequencies
        assert np.array_equal(cfg.model.natural_frequencies_at(m, j), new)


def test_warm_up_runs_every_method_and_leaves_results_unchanged():
    from payload_id.identification.pipeline import warm_up

    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s, method="modal")
    before = identify(w, cfg)
    spent = warm_up(cfg, methods=("paper", "modal", "ml"))
    assert isinstance(spent, float) and spent >= 0.0
    assert warm_up() >= 0.0  # defaults: paper plant, full-state sensors
    after = identify(w, cfg)
    assert (after.status, after.mass, after.inertia) == (before.status, before.mass,
                                                        before.inertia)
    with pytest.raises(ValueError, match="unknown method"):
        warm_up(cfg, methods=("fast",))
    with pytest.raises(ValueError, match="dt"):
        warm_up(cfg, dt=0.0)


def test_system_markov_equals_the_recursion_of_eq_29():
    from payload_id.identification import system_markov

    def reference(blocks, count, r, m):
        p = len(blocks) - 1
        y1 = [b[:, :r] for b in blocks[1:]]
        y2 = [-b[:, r:] for b in blocks[1:]]
        out = np.zeros((count, m, r))
        out[0] = blocks[0]
        for k in range(1, count):
            acc = y1[k - 1].copy() if k <= p else np.zeros((m, r))
            for i in range(1, min(k, p) + 1):
                acc -= y2[i - 1] @ out[k - i]
            out[k] = acc
        return out

    rng = np.random.default_rng(7)
    for p in (1, 2, 5):
        for m, r in ((6, 1), (3, 2)):
            blocks = [rng.normal(size=(m, r))] + [0.3 * rng.normal(size=(m, r + m))
                                                  for _ in range(p)]
            assert np.array_equal(system_markov(blocks, 30, r, m), reference(blocks, 30, r, m))


def test_estimate_stores_only_a_physical_payload():
    """One check for every method: m_e and J_e finite and > 0, else ERROR, values withheld."""
    from payload_id.identification.estimate import ERROR, OK, Estimate

    cov = np.diag([0.01, 0.04])
    good = Estimate()
    assert good.set_payload(100.0, 200.0, cov) and good.status == OK
    assert (good.mass, good.inertia, good.sd_inertia) == (100.0, 200.0, pytest.approx(0.2))
    for mass, inertia in ((-1.0, 200.0), (100.0, 0.0), (np.nan, 200.0), (100.0, np.inf)):
        est = Estimate()
        assert not est.set_payload(mass, inertia, cov)
        assert est.status == ERROR and "physically inconsistent estimate" in est.reasons[0]
        assert np.isnan(est.mass) and np.isnan(est.inertia)
        assert np.all(np.isnan(est.covariance))  # no covariance of a withheld estimate
    # an uninformative estimate (relative SD >= 100 %) is withheld the same way
    vague = Estimate()
    assert vague.set_payload(100.0, 200.0, np.diag([150.0**2, 0.04]))
    vague.flag_uncertainty(1.5, 0.05)
    assert vague.status == ERROR and "uninformative" in vague.reasons[0]
    assert np.isnan(vague.mass) and np.all(np.isnan(vague.covariance))


def test_estimate_records_noise_per_channel_and_relative_to_the_channel_rms():
    """One place writes the noise quality keys (modal, ML, frequency): SD per channel, and the
    largest SD / channel RMS; a dead (all-zero) channel is compared with 1, not divided by 0."""
    from payload_id.identification.estimate import Estimate

    y = np.array([[1.0, -1.0, 1.0, -1.0], [0.5, 0.5, -0.5, -0.5], [0.0, 0.0, 0.0, 0.0]])
    est = Estimate()
    rel = est.record_noise(["a", "b", "c"], np.array([0.1, 0.2, 0.05]), y)
    assert rel == pytest.approx(0.4)  # channel b: 0.2 / 0.5
    assert est.quality["noise_relative_max"] == rel
    assert [est.quality[f"noise_sd:{n}"] for n in "abc"] == [0.1, 0.2, 0.05]


def test_observer_order_check_applies_to_the_paper_chain_only():
    """The paper's single sinusoid is persistently exciting of order 2 only: with p = 4 the
    paper chain refuses the window (naming the order), and the methods without an observer
    (check_window(observer=False)) accept the same window, since only the OKID regressor
    needs p input lags."""
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.pipeline import check_window

    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s, observer_order=4)
    est = Estimate(method="paper")
    assert check_window(w, cfg, est) is None
    assert est.status == ERROR and "persistently exciting of order 4" in est.reasons[0]
    est = Estimate(method="modal")
    assert check_window(w, cfg, est, observer=False) == pytest.approx(1e-3)
    assert est.status == OK and est.quality["input_persistency"] == 1.0
    # the paper chain with the same p reports it too; the modal method identifies the window
    assert identify(w, cfg).status == ERROR
    est = identify(w, cfg.replace(method="modal"))
    assert est.status == OK and est.mass == pytest.approx(100.0, rel=1e-6)


def test_dead_and_clipped_channels_found_from_one_scan_of_the_extremes():
    """A constant channel and a clipped one are named (the dead test and the saturation scan
    share the row's max/min)."""
    from payload_id.identification.pipeline import saturation

    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    y = w.y.copy()
    top = np.quantile(y[1], 0.9)
    y[1] = np.minimum(y[1], top)                        # eta_1 clipped at its 90 % quantile
    est = identify(Window(w.t, w.tau, y, w.channels), cfg)
    n_clipped = int(np.count_nonzero(y[1] == top))
    assert est.status == ERROR and "saturated" in est.reasons[0] and "eta_1" in est.reasons[0]
    longest, value = saturation(y[1])
    assert value == top and 0 < longest <= n_clipped
    # hand-computed: runs at the maximum 1.0 of 3 and 2 samples, at the minimum 0.0 of 1
    row = np.array([0.0, 1.0, 1.0, 1.0, 0.5, 1.0, 1.0, 0.2])
    assert saturation(row) == (3, 1.0)
    n, v = saturation(row, at_least=6)   # fewer than 6 samples at either extreme
    assert n == 0 and math.isnan(v)
    assert saturation(row, extremes=(1.0, 0.0)) == (3, 1.0)
    assert saturation(row, extremes=(0.5, 0.2)) == (1, 0.5)  # the given extremes are used
    y = w.y.copy()
    y[3] = 0.25
    est = identify(Window(w.t, w.tau, y, w.channels), cfg)
    assert est.status == ERROR and "dead (constant) channel(s) ['theta_dot']" in est.reasons[0]


def test_realize_is_the_chain_identify_runs():
    """pipeline.realize is what identify uses: the realization's eigenvalues are the identified
    ones; a window too short for the observer least squares gives an ERROR naming OKID."""
    from payload_id.identification.estimate import Estimate
    from payload_id.identification.pipeline import realize

    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    est = Estimate(method="paper")
    r = realize(w, cfg, est)
    assert r is not None and r.era.order == 6
    assert np.sqrt(np.mean(r.ys**2, axis=1)) == pytest.approx(np.ones(6))
    # the same as OKID (p = 1, no feedthrough: full-state sensors) + ERA (40 x 40, order 6)
    # written out on the unit-RMS data
    u = w.tau[None] / np.sqrt(np.mean(w.tau**2))
    ys = w.y / np.sqrt(np.mean(w.y**2, axis=1))[:, None]
    direct = era(okid(u, ys, 1, 82, direct_feedthrough=False).markov, 40, 40, order=6)
    assert np.array_equal(r.era.a, direct.a) and np.array_equal(r.era.c, direct.c)
    assert r.okid.observer_order == 1 and est.quality["okid_fit"] > 0.999999
    # and identify's modes are the realization's eigenvalues
    lam = np.sort_complex(np.log(np.linalg.eigvals(r.era.a)) / 1e-3)
    ident = identify(w, cfg)
    got = np.sort_complex(np.array([m.eigenvalue for m in ident.modes]))
    # the rigid pair is near zero, real or (numpy 1.21) with a tiny imaginary part: leave it out
    got = got[np.abs(got) > 2.0]
    flex = lam[np.abs(lam) > 2.0]
    assert np.abs(flex[flex.imag > 0] - got[got.imag > 0]).max() < 1e-9 * np.abs(flex).max()
    short = Window(w.t[:6], w.tau[:6], w.y[:, :6], w.channels)
    est = Estimate(method="paper")
    assert realize(short, cfg, est) is None
    assert est.status == ERROR and est.reasons[0].startswith("OKID failed: too few samples")


# -- bad inputs found by an adversarial review (2026-12-14) ------------------------------------
from payload_id.model.sensors import SensorChannel, SensorSet  # noqa: E402

ENCODER_ONLY = SensorSet((SensorChannel("theta", "encoder"),))
GYRO_ONLY = SensorSet((SensorChannel("theta_dot", "gyro"),))


def _reduced(sensors, noise, seed):
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, PaperBurst(), 1.8, 1e-3)
    y = add_noise(rec.y, noise, seed)[0] if noise else rec.y
    return rec, Window(rec.t, rec.tau, y, sensors.names)


def test_epoch_stamps_give_the_same_estimate_as_relative_ones() -> None:
    """t = 1.7e9 s + k ms holds each step to 2.4e-7 s only: the median step was 7e-5 too small
    and put ml and frequency 10-18 SD off; the span over K - 1 is exact to 1e-7."""
    sensors = full_state_sensors(2)
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, PaperBurst(), 1.8, 1e-3)
    y = add_noise(rec.y, 0.05, 1)[0]
    for method in ("ml", "frequency"):
        cfg = IdentifierConfig(PAPER_PLANT, sensors, method=method)
        rel = identify(Window(rec.t, rec.tau, y, sensors.names), cfg)
        epoch = identify(Window(rec.t + 1.7e9, rec.tau, y, sensors.names), cfg)
        assert epoch.status == rel.status == OK
        assert abs(epoch.mass - rel.mass) < 0.02 * rel.sd_mass, method
        assert abs(epoch.inertia - rel.inertia) < 0.02 * rel.sd_inertia, method


def test_two_payloads_that_fit_alike_are_an_error_naming_both() -> None:
    """An encoder alone at 1 % noise: the first mode's frequency and the rigid response fit
    (100, 200) and about (212, 105) alike; 5 of 10 seeds had been OK at the wrong one."""
    rec, w = _reduced(ENCODER_ONLY, 0.01, 1)
    for method in ("modal", "ml"):
        est = identify(w, IdentifierConfig(PAPER_PLANT, ENCODER_ONLY, method=method))
        assert est.status == ERROR and math.isnan(est.mass), (method, est.mass)
        assert "two payloads fit the window alike" in est.reasons[-1]
        pair = sorted([(est.quality["best_mass"], est.quality["best_inertia"]),
                       (est.quality["alternative_mass"], est.quality["alternative_inertia"])])
        assert abs(pair[0][0] / 100 - 1) < 0.03 and abs(pair[1][0] / 212 - 1) < 0.03, pair
        assert est.quality["alternative_delta_chi2"] < 10.83


def test_the_start_that_fits_better_wins() -> None:
    """A gyro alone, noise-free: the first pass's two local minima fit alike, the best one
    went on to (213.6, 104.6) at 4 % residual; both are now run and the data pick the truth."""
    _, w = _reduced(GYRO_ONLY, 0.0, 0)
    est = identify(w, IdentifierConfig(PAPER_PLANT, GYRO_ONLY, method="modal"))
    assert est.status == OK
    assert abs(est.mass / 100 - 1) < 1e-6 and abs(est.inertia / 200 - 1) < 1e-6
    assert est.quality["alternative_delta_chi2"] > 1e3


def test_malformed_windows_are_named() -> None:
    sensors = strain_gauge_sensors()
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, PaperBurst(), 1.8, 1e-3)
    cfg = IdentifierConfig(PAPER_PLANT, sensors, method="modal")
    with pytest.raises(IdentificationError, match="window shapes do not agree: t \\(1, 1800\\)"):
        identify(Window(rec.t[None, :], rec.tau, rec.y, sensors.names), cfg)
    with pytest.raises(IdentificationError, match="tau hold\\(s\\) complex values"):
        identify(Window(rec.t, rec.tau * (1 + 0.5j), rec.y, sensors.names), cfg)
    y = rec.y.copy()
    y[2, 700] = np.nan
    t = rec.t.copy()
    t[3:10] = np.nan
    est = identify(Window(t, rec.tau, y, sensors.names), cfg)
    assert est.reasons == ["non-finite samples (NaN/inf): 8 value(s) in strain_1 (1, first at "
                           "sample 700, t = 0.7 s); t (7, first at sample 3)"]
    est = identify(Window(rec.t[::-1].copy(), rec.tau, rec.y, sensors.names), cfg)
    assert "the stamps do not increase" in est.reasons[0]
    for method in ("modal", "ml", "frequency"):
        est = identify(Window(rec.t, rec.tau * 1e160, rec.y, sensors.names),
                       IdentifierConfig(PAPER_PLANT, sensors, method=method))
        assert est.status == ERROR and "squares overflow in ['tau']" in est.reasons[0], method


def test_noise_free_estimates_carry_the_rounding_floor() -> None:
    """Noise-free windows are identified to ~1e-10 relative; their statistical SDs of 1e-13
    would put exact estimates 1000s of SDs off: a 1e-9 relative floor is added."""
    sensors = full_state_sensors(2)
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, PaperBurst(), 1.8, 1e-3)
    for method in ("modal", "ml"):
        est = identify(Window(rec.t, rec.tau, rec.y, sensors.names),
                       IdentifierConfig(PAPER_PLANT, sensors, method=method))
        assert abs(est.mass - 100) < 4 * est.sd_mass and abs(est.inertia - 200) < 4 * est.sd_inertia


def test_ml_keeps_the_ambiguity_when_one_start_cannot_be_fitted(monkeypatch) -> None:
    """The modal stage names two payloads; when the ML fit from one of them fails, the other
    fit is compared with that start as it is (it had been returned OK at the wrong root)."""
    from payload_id.identification import refine

    _, w = _reduced(ENCODER_ONLY, 0.01, 1)
    real, calls = refine.fit_output_error, []

    def first_fails(model, u, y, theta0, **kw):
        calls.append(theta0)
        if len(calls) == 1:
            raise ValueError("injected")
        return real(model, u, y, theta0, **kw)

    monkeypatch.setattr(refine, "fit_output_error", first_fails)
    est = identify(w, IdentifierConfig(PAPER_PLANT, ENCODER_ONLY, method="ml"))
    assert len(calls) == 2
    assert est.status == ERROR and "two payloads fit the window alike" in est.reasons[-1]
    assert est.quality["modal_mass"] == calls[1][0]  # the start the fit came from


STRAIN_ONLY = SensorSet(tuple(SensorChannel(f"strain_{k}", "strain", position=x)
                              for k, x in enumerate((0.1, 0.4, 0.7), start=1)))


def test_output_error_criterion_is_smooth_when_a_mode_is_not_seen() -> None:
    """Strain gauges do not see the rigid mode: its free-response columns are rounding (1e-31).
    Normalised to unit length they had been random vectors fitted to the noise, the criterion
    jittered by ~1-3 chi-square units from one payload to the next and the ML stopped at the
    modal start (97.96, 207.3), 44 chi-square units above the truth's; now it goes on."""
    from payload_id.identification.refine import _projected, fit_output_error
    from payload_id.identification.robust import output_error_model

    rec, w = _reduced(STRAIN_ONLY, 0.05, 3)
    model = output_error_model(PAPER_PLANT, STRAIN_ONLY, 1e-3)
    sd = 0.05 * np.sqrt(np.mean(rec.y**2, axis=1))
    start, truth = np.array([97.96, 207.27]), np.array([100.0, 200.0])
    chi2 = []
    for a in np.linspace(0.02, 0.03, 11):
        r, _ = _projected(model, start + a * (truth - start), rec.tau, w.y, 1.0 / sd)
        chi2.append(float(r @ r))
    # a smooth criterion: second differences far below one chi-square unit (they had been 3)
    assert np.abs(np.diff(chi2, 2)).max() < 0.05, np.diff(chi2, 2)
    fit = fit_output_error(model, rec.tau, w.y, start, sd)
    z = (fit.theta - truth) / np.sqrt(np.diag(fit.covariance))
    assert np.abs(z).max() < 4, (fit.theta, z)
    assert fit.iterations > 1


def _assert_ok_within_4_sd(w, sensors) -> None:
    """modal and ml both OK on window ``w``, each within 4 of its SDs of (100, 200)."""
    for method in ("modal", "ml"):
        est = identify(w, IdentifierConfig(PAPER_PLANT, sensors, method=method))
        assert est.status == OK, (method, est.reasons)
        z = ((est.mass - 100) / est.sd_mass, (est.inertia - 200) / est.sd_inertia)
        assert max(map(abs, z)) < 4, (method, est.mass, est.inertia, z)


@pytest.mark.parametrize("seed", [1, 3])
def test_strain_gauges_alone_reach_the_truth(seed) -> None:
    """Three strain gauges without joint sensors, the sine, 5 % noise: the modal stage's
    minimum-distance criterion had fitted the rigid mode's rounding-level amplitude columns as
    random unit vectors and settled at about (97.3, 209) (seed 1: WARN misfit; seed 3: OK,
    139 SD off); the ML started there and stayed."""
    _, w = _reduced(STRAIN_ONLY, 0.05, seed)
    _assert_ok_within_4_sd(w, STRAIN_ONLY)


def test_a_mode_not_seen_above_the_noise_is_an_error() -> None:
    """An encoder alone at 5 %: the best frequency in mode 1's band is noise (95 rad/s against
    the true 29.4) and 5 of 10 seeds had been OK at about (330, 2), 60 SD off; the mode must
    lower the residual by more than noise alone would anywhere in the band."""
    _, w = _reduced(ENCODER_ONLY, 0.05, 0)
    for method in ("modal", "ml"):
        est = identify(w, IdentifierConfig(PAPER_PLANT, ENCODER_ONLY, method=method))
        assert est.status == ERROR and math.isnan(est.mass), (method, est.mass)
        assert "flexible mode 1 is not seen above the noise" in est.reasons[-1], est.reasons
    # the paper's window with its sensors: seen by orders of magnitude
    sensors = strain_gauge_sensors()
    rec, w = _reduced(sensors, 0.05, 0)
    est = identify(w, IdentifierConfig(PAPER_PLANT, sensors, method="modal"))
    assert est.status == OK
    assert est.quality["mode_detection_chi2"] > 100 * est.quality["mode_detection_limit"]


def test_mode_detection_limit_holds_for_noise_alone() -> None:
    """The detection limit is what white noise exceeds with probability 1e-3 somewhere in the
    band: outputs of noise alone, the frequency searched over the band on a half-bin grid,
    exceed it in none of 20 windows; at one frequency D averages its dof (2 for one channel
    under the sinusoid, whose forced columns lie in the span of the rigid ones)."""
    from payload_id.identification.robust import (_omega_band, modal_basis, mode_detection,
                                                  output_error_model)

    model = output_error_model(PAPER_PLANT, ENCODER_ONLY, 1e-3)
    rec = simulate(ManipulatorModel(PAPER_PLANT), ENCODER_ONLY, PaperBurst(), 1.8, 1e-3)
    band = _omega_band(model, 1, 2.0)
    om = model.frequencies((100.0, 200.0)).copy()
    grid = np.arange(band[0] + 1.0, band[1], np.pi / 1.8)   # half a Fourier bin 2 pi / T
    rng = np.random.default_rng(7)
    cache: dict = {}
    best, fixed = [], []
    for _ in range(20):
        y = rng.standard_normal((1, rec.tau.size))
        ds = []
        for w1 in grid:
            om[1] = w1
            basis = modal_basis(om, model.zeta, 1e-3, rec.tau, [1, 2], [0, 1, 2], False,
                                cache=cache)
            d, limit, dof = mode_detection(y, basis, 1, band, 1e-3)
            ds.append(d)
        best.append(max(ds))
        fixed.append(ds[0])
    assert dof == 2
    assert max(best) < limit, (max(best), limit)
    # 20 draws of chi-square(2): mean 2, SD of the mean 0.45
    assert abs(np.mean(fixed) - dof) < 1.5, np.mean(fixed)


def test_a_dominant_mode_is_taken_exactly_when_it_swamps_the_first_search() -> None:
    """A gyro alone under a PRBS: the 990 rad/s mode is 99.9 % of the signal. Left
    quasi-static in the first pass it swamped mode 1's search (29.4 rad/s: the cost varied by
    3e-5 over the band, the search found 47-51 rad/s) and every window failed, noise-free too.
    Now the search saw less than noise would, the dominant mode joins the pass at its
    frequency, and the search runs again."""
    from payload_id.simulation import Prbs

    rec = simulate(ManipulatorModel(PAPER_PLANT), GYRO_ONLY, Prbs(amplitude=20.0,
                                                                    bit_time=0.01, seed=0),
                   1.8, 1e-3)
    windows = [Window(rec.t, rec.tau, add_noise(rec.y, 0.01, seed)[0], GYRO_ONLY.names)
               for seed in range(2)]
    for prbs_seed in (1, 3):   # other sequences
        r = simulate(ManipulatorModel(PAPER_PLANT), GYRO_ONLY, Prbs(amplitude=20.0,
                                                                      bit_time=0.01,
                                                                      seed=prbs_seed), 1.8, 1e-3)
        windows.append(Window(r.t, r.tau, add_noise(r.y, 0.01, 0)[0], GYRO_ONLY.names))
    for w in windows:
        _assert_ok_within_4_sd(w, GYRO_ONLY)


def test_a_slow_start_settles_within_the_passes() -> None:
    """One modal-displacement sensor under a PRBS, noise-free: the first pass's candidate on the
    frequency curve is (135.7, 135.7), and the passes approach the truth linearly (131, 128,
    122, 112, 103, 100.16, ...): 6 passes ended 0.2 % off with WARN 'did not settle'; 10 reach
    it."""
    from payload_id.simulation import Prbs

    sensors = SensorSet((SensorChannel("eta_1", "modal_displacement", mode=1),))
    rec = simulate(ManipulatorModel(PAPER_PLANT), sensors, Prbs(amplitude=20.0, bit_time=0.01,
                                                                  seed=0), 1.8, 1e-3)
    est = identify(Window(rec.t, rec.tau, rec.y, sensors.names),
                   IdentifierConfig(PAPER_PLANT, sensors, method="modal"))
    assert est.status == OK, est.reasons
    assert abs(est.mass / 100 - 1) < 1e-6 and abs(est.inertia / 200 - 1) < 1e-6


def test_model_derived_quantities_are_built_once_with_one_blas_thread():
    # every later window reuses them: with numpy 1.21 / OpenBLAS 0.3.17 (Humble's) a start grid
    # built by two BLAS threads moved later single-threaded estimates by up to 5e-7, so an
    # in-process replay differed from the live identifier (which runs one thread)
    threadpoolctl = pytest.importorskip("threadpoolctl")
    from payload_id.identification.refine import OutputErrorModel

    model = OutputErrorModel(PAPER_PLANT, full_state_sensors(2), 1e-3)
    with threadpoolctl.threadpool_limits(limits=2, user_api="blas"):
        seen = model.derive("probe", lambda: [i["num_threads"] for i in
                                              threadpoolctl.threadpool_info()
                                              if i["user_api"] == "blas"])
        assert seen and set(seen) == {1}
        assert model.derive("probe", lambda: 1 / 0) is seen  # built once


def test_stamp_jitter_is_tolerated_up_to_the_stamp_step_tolerance():
    """Every method uses the mean sample interval only: stamps that jitter by microseconds
    identify as the uniform ones do (0.3 us of jitter had been an ERROR), a step 6 % off the
    interval is still refused, and the largest deviation is in the quality record."""
    from payload_id.identification.pipeline import STAMP_STEP_TOLERANCE

    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    ref = identify(w, cfg)
    jitter = 3e-7 * np.random.default_rng(0).standard_normal(w.t.size)
    jitter[[0, -1]] = 0.0                                  # the same span, the same mean dt
    est = identify(Window(w.t + jitter, w.tau, w.y, w.channels), cfg)
    assert est.status == ref.status == OK, est.reasons
    assert est.mass == ref.mass and est.inertia == ref.inertia
    assert 1e-4 < est.quality["stamp_jitter"] < 2e-3 and ref.quality["stamp_jitter"] < 1e-9
    t = w.t.copy()
    t[900:] += (STAMP_STEP_TOLERANCE + 0.01) * 1e-3     # one step 6 % long
    est = identify(Window(t, w.tau, w.y, w.channels), cfg)
    assert est.status == ERROR and "uniformly spaced" in est.reasons[0]


@pytest.mark.parametrize("method,noise,factor", [("modal", 0.0, 1000.0), ("ml", 0.01, 10.0)])
def test_an_estimate_beyond_any_payload_is_withheld(method, noise, factor):
    """A torque recorded in other units made modal / ml report 2.3e13 kg / 6.2e10 kg with tiny
    SDs as WARN, which a node publishes by default: beyond the largest payload a plant may
    carry it is an ERROR, the values withheld."""
    from payload_id.model.parameters import PAYLOAD_INERTIA_MAX, PAYLOAD_MASS_MAX

    s = strain_gauge_sensors()
    rec = simulate(ManipulatorModel(PAPER_PLANT), s, PaperBurst(), 1.8, 1e-3)
    y, _ = add_noise(rec.y, noise, 6)
    cfg = IdentifierConfig(PAPER_PLANT, s, method=method)
    est = identify(Window(rec.t, rec.tau * factor, y, s.names), cfg)
    # withheld, whichever check sees it first: "implausible estimate ... in other units" here;
    # on other numpy / scipy / BLAS builds the modal fit fails before it (a non-physical payload
    # in the Gauss-Newton, or mode 1 lost), which depends on the last digits of such a window
    assert est.status == ERROR and math.isnan(est.mass) and math.isnan(est.inertia), \
        est.reasons
    ok = identify(Window(rec.t, rec.tau, y, s.names), cfg)
    assert ok.status == OK and ok.mass < PAYLOAD_MASS_MAX and ok.inertia < PAYLOAD_INERTIA_MAX


def test_paper_chain_ok_estimates_are_within_their_sds_at_small_noise():
    """At 1e-4 noise the stacked least squares' SDs miss the mode-shape errors: a review found
    OK estimates 5-12 % off. The modes' own payloads must agree (payload.mode_consistency):
    over 60 seeds no OK estimate is more than 5 SD or 5 % off, and the windows flagged for it
    carry the chi-square in their quality."""
    s = full_state_sensors(2)
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s)
    worst_z, worst_pct, flagged = 0.0, 0.0, 0
    for seed in range(1000, 1060):
        y, _ = add_noise(w.y, 1e-4, seed)
        est = identify(Window(w.t, w.tau, y, w.channels), cfg)
        if any("modes' payloads disagree" in r for r in est.reasons):
            flagged += 1
            assert est.status == "WARN" and est.quality["mode_consistency_chi2"] > 18.4
        if est.status == OK:
            worst_z = max(worst_z, abs(est.mass - 100) / est.sd_mass,
                          abs(est.inertia - 200) / est.sd_inertia)
            worst_pct = max(worst_pct, 100 * abs(est.mass / 100 - 1),
                            100 * abs(est.inertia / 200 - 1))
    assert worst_z < 5 and worst_pct < 5
    assert flagged >= 10


def test_mode_consistency_is_chi_square_of_the_modes_disagreement():
    """Exact rows with row noise: small; a mode that alone says another payload: large; on
    consistent rows the 2-dof 1e-4 limit (18.4) is exceeded in about 1.4 % of windows, as the
    docstring says (each mode's covariance rests on few residual dof)."""
    from payload_id.identification import mode_consistency, payload_equations

    model = ManipulatorModel(PAPER_PLANT)
    omega, shapes = model.undamped_modes
    exact = {j: payload_equations(model, 1j * omega[j], shapes[:, j].astype(complex))
             for j in (1, 2)}
    rng = np.random.default_rng(0)

    def noisy(rel):
        return [(xi, d + rel * np.abs(d).max() * rng.standard_normal(d.size))
                for xi, d in (exact[1], exact[2])]

    chis = []
    for _ in range(3000):
        rows = noisy(1e-6)
        chis.append(mode_consistency([r[0] for r in rows], [r[1] for r in rows])[0])
    assert 0.005 < np.mean(np.array(chis) > 18.42) < 0.03
    rows = noisy(1e-6)
    chi2, dof, spread = mode_consistency([r[0] for r in rows], [r[1] for r in rows])
    assert dof == 2 and 0 < spread < 1e-4
    xi2 = exact[2][0]
    bent = xi2 @ np.array([110.0, 220.0])   # mode 2 alone says 110 kg, 220 kg m^2
    chi2_bad, _, spread_bad = mode_consistency([rows[0][0], xi2], [rows[0][1], bent])
    assert chi2_bad > 1e3 and 0.04 < spread_bad < 0.1
    one = mode_consistency([rows[0][0]], [rows[0][1]])
    assert one[1] == 0 and math.isnan(one[0]) and math.isnan(one[2])


def test_set_payload_withholds_a_payload_beyond_any_a_plant_may_carry():
    from payload_id.identification.estimate import Estimate
    from payload_id.model.parameters import PAYLOAD_INERTIA_MAX, PAYLOAD_MASS_MAX

    cov = np.diag([1.0, 1.0])
    for mass, inertia in ((3.1e10, 40.0), (60.0, 1.1e12)):
        est = Estimate()
        assert not est.set_payload(mass, inertia, cov)
        assert est.status == ERROR and math.isnan(est.mass) and math.isnan(est.inertia)
        assert "implausible estimate" in est.reasons[0] and "other units" in est.reasons[0]
    est = Estimate()
    assert est.set_payload(PAYLOAD_MASS_MAX, PAYLOAD_INERTIA_MAX, cov) and est.status == OK


def test_single_blas_thread_contexts_of_two_threads_do_not_overlap():
    """replay() in two threads: the second thread's context waits for the first's to end (an
    overlap restored the original count while the other was inside, and could leave the
    process at one thread); each runs one thread inside, the count from before is back
    after, and nesting in one thread does not block."""
    threadpoolctl = pytest.importorskip("threadpoolctl")
    import threading

    from payload_id.threads import single_blas_thread

    def counts() -> set[int]:
        return {i["num_threads"] for i in threadpoolctl.threadpool_info()
                if i["user_api"] == "blas"}

    before = counts()
    events: list[str] = []
    seen: dict[str, set[int]] = {}

    def other() -> None:
        events.append("other waits")
        with single_blas_thread():
            events.append("other inside")
            seen["other"] = counts()

    with single_blas_thread():
        with single_blas_thread():  # nested: does not wait for itself
            seen["nested"] = counts()
        thread = threading.Thread(target=other)
        thread.start()
        time.sleep(0.3)  # other() had long entered if nothing held it
        events.append("main leaves")
    thread.join(20)
    assert events == ["other waits", "main leaves", "other inside"]
    assert seen == {"nested": {1}, "other": {1}}
    assert counts() == before


@pytest.mark.parametrize("method", ["paper", "modal", "ml", "frequency"])
def test_a_window_shorter_than_the_slowest_period_says_so_when_it_fails(method):
    """0.12 s is 0.56 of the 0.2135 s period of the paper plant's first flexible mode. A WARN
    or ERROR estimate of such a window names the length after its own reasons, at its own
    status; an OK one gets no note; a 0.3 s window (1.4 periods) that fails for other reasons
    gets none either. At 5 % noise the methods' outcomes on 0.12 s differ between numerical
    stacks (numpy 2.4: every method ERROR; 2.5: modal WARN, ml OK within its SD; 1.21,
    noise-free: modal and ml ERROR), so the rule is checked whatever the outcome, and on the
    note itself for each status."""
    from payload_id.identification.estimate import WARN, Estimate
    from payload_id.identification.pipeline import note_short_window

    s = full_state_sensors(2)
    r = simulate(ManipulatorModel(PAPER_PLANT), s, PaperBurst(), 0.3, 1e-3)
    cfg = IdentifierConfig(PAPER_PLANT, s, method=method)
    period = 2 * math.pi / ManipulatorModel(PAPER_PLANT).natural_frequencies[1]
    assert period == pytest.approx(0.2135, abs=1e-4)

    def win(n, noise, seed=3):
        y = add_noise(r.y[:, :n], noise, seed)[0] if noise else r.y[:, :n]
        return Window(r.t[:n], r.tau[:n], y, s.names)

    def notes(est):
        return [x for x in est.reasons if "shorter than one period" in x]

    # the note on each status: appended last at ERROR and WARN (status kept), none at OK
    for level in (ERROR, WARN):
        est = Estimate(method=method)
        est.flag(level, "the method's own reason")
        note_short_window(win(120, 0.0), cfg, est)
        assert est.status == level and len(est.reasons) == 2 and notes(est) == est.reasons[1:]
        assert "0.12 s, 120 samples" in est.reasons[1] and "0.2135 s" in est.reasons[1]
        assert "100 kg and 200 kg m^2" in est.reasons[1]
        assert est.quality["window_periods"] == pytest.approx(0.12 / period, rel=1e-9)
    ok = Estimate(method=method)
    note_short_window(win(120, 0.0), cfg, ok)
    assert ok.status == OK and not ok.reasons and "window_periods" not in ok.quality
    # identify() applies it to every method's outcome, noisy and noise-free
    for w in (win(120, 0.05), win(120, 0.05, 4), win(120, 0.0)):
        est = identify(w, cfg)
        if est.status == OK:
            assert not notes(est), est.reasons
        else:
            assert len(notes(est)) == 1 and est.reasons[-1] == notes(est)[0], est.reasons
            assert len(est.reasons) >= 2   # the method's own reason stays, first
    longer = identify(win(300, 0.05), cfg)
    assert not notes(longer), longer.reasons
    if longer.status != OK:
        assert longer.quality["window_periods"] == pytest.approx(0.3 / period, rel=1e-9)


def test_config_and_window_name_wrong_types_and_misspelled_options():
    """An outside review's API cases: each had been an AttributeError/TypeError from deep
    inside, or (a negative max_relative_sd, a misspelled option) accepted silently."""
    s = full_state_sensors(2)
    bad = [({"plant": {}}, "plant must be a PlantParameters, got dict"),
           ({"sensors": list(s.channels)}, "sensors must be a SensorSet"),
           ({"max_relative_sd": "0.05"}, "max_relative_sd must be a number in [0, inf)"),
           ({"max_relative_sd": -1.0}, "max_relative_sd must be a number in [0, inf)"),
           ({"rigid_frequency": math.inf}, "rigid_frequency must be a number in [0, inf)"),
           ({"min_mpc": 2}, "min_mpc must be a number in [0, 1]"),
           ({"nominal_payload": (100.0, -1.0)}, "nominal_payload must be (mass [kg], inertia"),
           ({"nominal_payload": (100.0,)}, "nominal_payload must be (mass [kg], inertia"),
           ({"options": {"mismatch_flor": 1.0}}, "did you mean 'mismatch_floor'?")]
    for change, text in bad:
        kw = {"plant": PAPER_PLANT, "sensors": s, **change}
        with pytest.raises(ValueError) as info:
            IdentifierConfig(**kw)
        assert text in str(info.value), (change, str(info.value))
    # every option the methods read is accepted, and the bounds the node's parameters allow
    # (0 for each of these: identification.rigid_frequency etc. have minimum 0)
    from payload_id.identification.pipeline import OPTIONS
    IdentifierConfig(PAPER_PLANT, s, options={k: None for k in OPTIONS})
    IdentifierConfig(PAPER_PLANT, s, rigid_frequency=0.0, max_relative_sd=0, min_mpc=0.0,
                     max_frequency_mismatch=np.float64(0.0), nominal_payload=(np.int64(5), 0))
    # lists and float32 are converted, as arrays would be; objects and scalars are named
    w, _ = _window(s)
    cfg = IdentifierConfig(PAPER_PLANT, s, method="modal")
    ref = identify(w, cfg)
    lists = Window(list(w.t), list(w.tau), [list(r) for r in w.y], list(w.channels))
    assert lists.t.dtype == np.float64 and lists.channels == w.channels
    assert identify(lists, cfg).mass == ref.mass
    assert Window(w.t, w.tau.astype(np.float32), w.y, w.channels).tau.dtype == np.float64
    with pytest.raises(IdentificationError, match="window y is not numeric"):
        Window(w.t, w.tau, w.y.astype(object).astype(str).astype(object), w.channels)
    with pytest.raises(IdentificationError, match=r"one column of samples .*tau \(\)"):
        Window.from_channels(w.t, 0.0, dict(zip(s.names, w.y)), s)


@pytest.mark.parametrize("method", ["paper", "modal", "ml", "frequency"])
def test_stamps_in_milliseconds_are_named_not_misread_as_a_mode_not_seen(method):
    # identify() with t in ms: dt = 1 "s" puts Nyquist (pi rad/s) far below the first flexible
    # mode (29.4 rad/s); the methods had reported "flexible mode 1 is not seen above the noise"
    s = full_state_sensors(2)
    w, _ = _window(s)
    est = identify(Window(w.t * 1000.0, w.tau, w.y, w.channels),
                   IdentifierConfig(PAPER_PLANT, s, method=method))
    assert est.status == ERROR and len(est.reasons) == 1, est.reasons
    assert "sample interval 1 s" in est.reasons[0] and "stamps in seconds" in est.reasons[0]
    # at 10 ms Nyquist (314 rad/s) still sees the first mode: identified, not refused
    w10 = Window(w.t[::10] * 1.0, w.tau[::10], w.y[:, ::10], w.channels)
    assert not any("stamps in seconds" in r for r in identify(
        w10, IdentifierConfig(PAPER_PLANT, s, method=method)).reasons)


def test_the_window_checks_use_the_nominal_payload_the_node_is_given():
    """The short-window note compares with the slowest mode at the prior payload: the node's
    nominal_payload_* (the one its start check used), not the plant's default 100 kg; with a
    10 kg payload the first mode's period is 0.088 s, so a 0.12 s window is 1.4 periods."""
    from payload_id.config import identifier_config_from_params, load_identifier_params
    from payload_id.identification.pipeline import slowest_period

    s = full_state_sensors(2)
    light = PAPER_PLANT.replace(payload_mass=10.0, payload_inertia=20.0)
    r = simulate(ManipulatorModel(light), s, PaperBurst(), 0.12, 1e-3)
    w = Window(r.t, r.tau, add_noise(r.y, 0.2, 1)[0], s.names)
    default = IdentifierConfig(PAPER_PLANT, s, method="modal")
    nominal = default.replace(nominal_payload=(10.0, 20.0))
    assert slowest_period(default) == pytest.approx(0.2135, abs=1e-4)
    assert slowest_period(nominal) == pytest.approx(
        2 * math.pi / ManipulatorModel(light).natural_frequencies[1], rel=1e-12)
    assert 0.08 < slowest_period(nominal) < 0.1
    a, b = identify(w, default), identify(w, nominal)
    assert a.status != OK and b.status == a.status, (a.reasons, b.reasons)
    assert any("100 kg and 200 kg m^2" in x for x in a.reasons), a.reasons
    assert not any("shorter than one period" in x for x in b.reasons), b.reasons
    assert b.quality["window_periods"] == pytest.approx(0.12 / slowest_period(nominal))
    # the params file's nominal payload reaches the config (identify, the node)
    cfg = identifier_config_from_params(load_identifier_params(
        None, overrides={"nominal_payload_mass": 10.0, "nominal_payload_inertia": 20.0}))
    assert cfg.prior_payload == (10.0, 20.0)
