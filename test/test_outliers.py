"""Outlying samples (payload_id.identification.outliers) and their flag in every method."""
from __future__ import annotations

import math

import numpy as np
import pytest

from payload_id.identification import IdentifierConfig, Window, identify
from payload_id.identification.outliers import (OUTLIER_SHARE, _median_rows, outlier_limit,
                                                 outlier_text, outlying_samples)
from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors
from payload_id.simulation import PaperBurst, add_noise, simulate

M, K = 6, 1800
NAMES = [f"ch{i}" for i in range(M)]


def test_injected_spikes_are_found_where_they_matter_and_nothing_else():
    rng = np.random.default_rng(3)
    r = rng.standard_normal((M, K)) * np.arange(1, M + 1)[:, None]  # channel i: SD i + 1
    r[2, 700] += 8.0 * 3          # 8 SD: beyond the limit, but 3 % of the channel's energy
    r[4, 1200] -= 20.0 * 5        # 20 SD, negative: 18 % of it
    out = outlying_samples(r)
    assert out.count == 1
    assert [ix.tolist() for ix in out.index] == [[], [], [], [], [1200], []]
    assert out.z[4][0] == pytest.approx(20.0, rel=0.1)
    assert out.share[2] == pytest.approx(64 / (K + 64), rel=0.15)
    assert out.share[4] == pytest.approx(400 / (K + 400), rel=0.15)
    # with no share asked for, every sample beyond the limit
    every = outlying_samples(r, share=0.0)
    assert [ix.tolist() for ix in every.index] == [[], [], [700], [], [1200], []]
    assert every.z[2][0] == pytest.approx(8.0, rel=0.1)
    # the robust scale is each channel's SD, spike or not
    assert np.allclose(out.scale, np.arange(1, M + 1), rtol=0.06)
    assert out.z_max == pytest.approx(out.z[4][0])
    text = outlier_text(every, NAMES, 1e-3)
    # the larger outlier's channel first, with its sample index and time into the window
    assert text.index("ch4: 1 sample(s) beyond it: sample 1200 (1.2 s into the window, ") \
        < text.index("ch2: 1 sample(s) beyond it: sample 700 (0.7 s into the window, ")
    assert f"{outlier_limit(M * K):.3g}" in text
    raise_pct = 100 * (1 / math.sqrt(1 - every.share[4]) - 1)
    assert (f"they carry {100 * every.share[4]:.3g} % of its residual energy (its estimated "
            f"noise SD {raise_pct:.3g} % larger with them)") in text


def test_a_huge_spike_does_not_hide_behind_the_scale_it_inflates():
    rng = np.random.default_rng(4)
    r = rng.standard_normal((1, K))
    r[0, 10] = 1e6
    out = outlying_samples(r)
    assert out.index[0].tolist() == [10] and out.z[0][0] > 9e5
    assert out.scale[0] == pytest.approx(1.0, rel=0.06)  # the SD (np.std would give 23.6)


def test_family_wise_false_alarm_rate_is_alpha():
    """Gaussian windows: P(any sample beyond the limit) = 1 - (1 - alpha / n)^n ~
    1 - exp(-alpha); at alpha 0.5 that is 0.39, a rate 400 windows measure to +-0.025 (1 SD);
    at the default 1e-3, 3 in 3000 (and fewer reported: they must carry 10 % of the energy)."""
    rng = np.random.default_rng(5)
    hits = [outlying_samples(rng.standard_normal((M, K)), alpha=0.5, share=0.0).count > 0
            for _ in range(400)]
    assert 0.31 < np.mean(hits) < 0.47
    outs = [outlying_samples(rng.standard_normal((M, K))) for _ in range(3000)]
    assert sum(o.z_max > o.limit for o in outs) <= 10  # Poisson(3): P(> 10) = 3e-4
    assert sum(o.count > 0 for o in outs) == 0


def test_heavier_tailed_noise_is_not_a_spike():
    """Student t noise (10 dof) goes beyond the Gaussian limit in most windows, each time with a
    few per cent of the energy: its noise SD is right, nothing is reported."""
    rng = np.random.default_rng(6)
    outs = [outlying_samples(rng.standard_t(10, (M, K))) for _ in range(100)]
    assert sum(o.z_max > o.limit for o in outs) > 50
    assert sum(o.count > 0 for o in outs) == 0
    assert max(float(np.max(o.share)) for o in outs) < OUTLIER_SHARE  # 0.069 here


def test_bit_flip_sized_glitch_and_empty_window():
    rng = np.random.default_rng(8)
    r = rng.standard_normal((2, K))
    r[1, 3] = 1e160           # its square overflows a float
    out = outlying_samples(r)
    assert out.index[1].tolist() == [3] and out.share[1] == pytest.approx(1.0)
    empty = outlying_samples(np.zeros((3, 0)))
    assert empty.count == 0 and empty.z_max == 0.0


def test_several_samples_beyond_the_limit_are_listed_largest_first():
    rng = np.random.default_rng(9)
    r = rng.standard_normal((1, K))
    r[0, [10, 20, 30, 40, 50]] = [40.0, -60.0, 50.0, 45.0, 55.0]
    text = outlier_text(outlying_samples(r), ["a"], 1e-3)
    assert "a: 5 sample(s) beyond it, the largest: sample 20 (0.02 s into the window, " in text
    assert ", and 2 more;" in text


def test_non_finite_channel_does_not_hide_the_others():
    rng = np.random.default_rng(7)
    r = rng.standard_normal((3, K))
    r[0, 5] = np.nan
    r[2, 99] = 50.0
    out = outlying_samples(r)
    assert [ix.tolist() for ix in out.index] == [[], [], [99]]
    assert math.isnan(out.scale[0]) and math.isfinite(out.z_max)


@pytest.mark.parametrize("k", [1, 2, 3, 1800, 1799])
def test_row_median_is_numpys(k):
    x = np.random.default_rng(k).standard_normal((3, k))
    x[1, 0] = 1e300
    assert np.array_equal(_median_rows(x), np.median(x, axis=1))


def test_constant_or_exact_residual_has_no_outliers():
    r = np.zeros((2, 100))
    r[1] = 5.0
    out = outlying_samples(r)
    assert out.count == 0 and out.z_max == 0.0
    assert outlier_text(out, ["a", "b"], np.arange(100.0)) is None


# --- in the methods -------------------------------------------------------------------------

SENSORS = full_state_sensors(2)


@pytest.fixture(scope="module")
def record():
    return simulate(ManipulatorModel(PAPER_PLANT), SENSORS, PaperBurst(), 1.8, 1e-3)


def _window(rec, noise: float, spike_sd: float = 0.0, channel: int = 1, k: int = 937):
    y = add_noise(rec.y, noise, 1)[0] if noise else rec.y.copy()
    rms = np.sqrt(np.mean(rec.y**2, axis=1))
    y[channel, k] += spike_sd * (noise if noise else 1.0) * rms[channel]
    return Window(rec.t, rec.tau, y, SENSORS.names)


def _sd_off(est) -> float:
    return max(abs(est.mass - 100.0) / est.sd_mass, abs(est.inertia - 200.0) / est.sd_inertia)


@pytest.mark.parametrize("method", ["modal", "ml", "frequency"])
def test_clean_noisy_window_has_no_outlier_flag(record, method):
    est = identify(_window(record, 0.05), IdentifierConfig(PAPER_PLANT, SENSORS, method=method))
    q = est.quality
    assert est.status == "OK", est.reasons
    assert q["outlier_samples"] == 0 and 3.0 < q["outlier_z_max"] < q["outlier_z_limit"]


@pytest.mark.parametrize("method", ["modal", "ml", "frequency"])
@pytest.mark.parametrize("spike_sd", [30.0, 100.0])
def test_a_spike_in_noisy_data_is_a_warn_naming_channel_and_time(record, method, spike_sd):
    """Before: OK with no word of it (the estimates stayed right, as they do now)."""
    est = identify(_window(record, 0.05, spike_sd),
                   IdentifierConfig(PAPER_PLANT, SENSORS, method=method))
    assert est.status == "WARN"
    (reason,) = est.reasons
    assert reason.startswith("outlying samples")
    assert "eta_1: 1 sample(s) beyond it: sample 937 (0.937 s into the window, " in reason
    assert est.quality["outlier_samples"] == 1
    assert _sd_off(est) < 4.0


@pytest.mark.parametrize("method", ["modal", "ml", "frequency"])
def test_a_small_spike_is_not_reported(record, method):
    """10 noise SDs in one of 1800 samples carry 6 % of the channel's residual energy: beyond the
    limit, recorded, not worth a WARN."""
    est = identify(_window(record, 0.05, 10.0),
                   IdentifierConfig(PAPER_PLANT, SENSORS, method=method))
    q = est.quality
    assert est.status == "OK", est.reasons
    assert q["outlier_samples"] == 0 and q["outlier_z_max"] > q["outlier_z_limit"]
    assert 0.02 < q["outlier_energy_share"] < 0.08


@pytest.mark.parametrize("method", ["modal", "ml", "frequency"])
def test_a_spike_in_noise_free_data_is_found(record, method):
    """Noise-free: the residuals are rounding, so the spike alone opens the statistical tests."""
    w = _window(record, 0.0, spike_sd=0.5)   # half the channel's RMS, one sample
    est = identify(w, IdentifierConfig(PAPER_PLANT, SENSORS, method=method))
    (text,) = [r for r in est.reasons if r.startswith("outlying samples")]
    # the channel with the spike is named first, at its sample
    assert text.split("): ", 1)[1].startswith("eta_1: ")
    assert "sample 937 (0.937 s into the window" in text
    assert est.status == "WARN" and _sd_off(est) < 4.0


def test_gross_spike_fails_the_frequency_method_and_modal_fits_through_it(record):
    """A 1000-SD spike takes over its unit-RMS channel in the frequency method's subspace
    start, which then finds no mode (ERROR); modal fits through it and names it."""
    w = _window(record, 0.05, 1000.0)
    est = identify(w, IdentifierConfig(PAPER_PLANT, SENSORS, method="frequency"))
    assert est.status == "ERROR" and math.isnan(est.mass)
    modal = identify(w, IdentifierConfig(PAPER_PLANT, SENSORS, method="modal"))
    assert modal.status == "WARN" and _sd_off(modal) < 4.0
    assert "eta_1: 1 sample(s) beyond it: sample 937 " in modal.reasons[0]
