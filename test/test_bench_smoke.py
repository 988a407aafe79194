"""``payload-id bench --quick`` runs end to end and writes its report (so the benchmark cannot
rot). Only files and structure are checked: no test asserts a time.

The optional comparison packages (mdof, nfoursid, threadpoolctl) and cyclonedds may be missing;
the benchmark must then say "not measured" instead of failing.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from payload_id import benchmarks
from payload_id.cli import main

SECTIONS = ("latency", "alternatives", "streaming", "replay")


@pytest.fixture(scope="module")
def quick_report(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("bench")
    assert main(["bench", "--quick", "--out", str(out), "--silent"]) == 0
    return out, json.loads((out / "bench.json").read_text())


def test_quick_bench_writes_markdown_and_json(quick_report) -> None:
    out, report = quick_report
    md = (out / "bench.md").read_text()
    for heading in ("# payload_id benchmarks", "## Targets",
                    "## 1. Identification latency per window", "## 4. Replay",
                    "## Not measured"):
        assert heading in md, heading
    assert not (out / "logs").exists()  # node logs go to a temporary directory
    assert report["plan"]["name"] == "quick"
    assert report["sections"] == list(SECTIONS)
    for key in ("date", "nproc", "cpu_model", "memory_gib", "python", "versions"):
        assert key in report["machine"], key
    for dist in ("numpy", "scipy"):
        assert report["machine"]["versions"][dist]
    assert "pools" in report["blas"] and "env" in report["blas"]
    assert set(report["steal"]) == set(SECTIONS)  # CPU steal per section (None: no /proc/stat)
    for share in report["steal"].values():
        assert share is None or 0.0 <= share <= 1.0


def test_steal_share_from_proc_stat_readings() -> None:
    assert benchmarks.steal_share((10, 1000), (25, 1300)) == pytest.approx(0.05)
    assert benchmarks.steal_share(None, (25, 1300)) is None
    assert benchmarks.steal_share((10, 1000), (10, 1000)) is None  # no time passed
    now = benchmarks.cpu_times()
    if now is not None:  # Linux: steal <= total, both counters
        assert 0 <= now[0] <= now[1]


def test_every_section_ran_or_says_why_not(quick_report) -> None:
    _, report = quick_report
    for name in SECTIONS:
        assert name in report, name
        assert "error" not in report[name], report[name].get("traceback")
    lat = report["latency"]
    rows = lat["window_length"]
    assert [r["window_s"] for r in rows] == list(benchmarks.QUICK.windows)
    for r in rows:
        assert set(r["methods"]) == set(benchmarks.METHODS)
        for m in r["methods"].values():
            assert m["time"]["n"] == benchmarks.QUICK.repeats
            assert m["time"]["median_ms"] > 0
            assert m["status"] in ("OK", "WARN", "ERROR")
    assert [r["p"] for r in lat["observer_order"]["rows"]] == list(benchmarks.QUICK.orders)
    assert lat["channels"]["rows"] and lat["peak_memory_mib"]
    alt = report["alternatives"]
    assert alt["conditions"] and "payload_id modal" in alt["conditions"][0]["methods"]
    for tool in ("mdof", "nfoursid"):
        names = alt["conditions"][0]["methods"]
        assert any(tool in n for n in names) or tool in alt["missing"], tool
    if "mdof" not in alt["missing"]:  # the 3x budget, split into its parts
        assert "What 3x would have to fit into" in (quick_report[0] / "bench.md").read_text()
        sp = alt["split"]
        tm = {k: v["median_ms"] for k, v in sp["time"].items()}
        assert set(tm) == {"srim_realization", "back_end", "frequency_back_end", "srim_total",
                           "paper_chain", "okid_least_squares", "era_svd",
                           "paper_chain_small_hankel"}
        # every SRIM horizon with both back ends; the split is against the fastest of them
        names = alt["conditions"][0]["methods"]
        for h in benchmarks.QUICK.srim_horizons:
            for frequency_ls in (False, True):
                assert benchmarks._srim_name(h, frequency_ls) in names
        srim = [k for k in names if benchmarks._is_srim_ac(k)]
        assert sp["srim"] == min(srim, key=lambda k: names[k]["time"]["median_ms"])
        assert set(sp["chains"]) == {"paper_chain", "paper_chain_small_hankel"}
        for chain in sp["chains"].values():  # noise-free: both variants identify the payload
            assert chain["status"] == "OK" and abs(chain["mass_err_pct"]) < 1e-3, chain
        assert sp["era"] == [40, 40] and sp["model_order"] == 6
        assert sp["needed_ms"] == pytest.approx(tm["srim_total"] / 3)
        assert sp["left_ms"] == pytest.approx(sp["needed_ms"] - tm["back_end"])
        assert sp["floor_ms"] == pytest.approx(
            tm["back_end"] + tm["okid_least_squares"] + tm["era_svd"])
        assert sp["hankel_shape"] == [6 * 40, 40]   # alpha m x beta r, full-state sensors
        # the fast method's parts, round-robin with SRIM and each back to back
        fs = alt["frequency_split"]
        assert "error" not in fs, fs
        parts = {"srim_total", "frequency", "window_checks", "subspace_start", "one_pass",
                 "payload_solve", "forced_response_test"}
        assert set(fs["round_robin"]) == parts and set(fs["back_to_back"]) == parts
        assert fs["passes"] == 1  # the quick plan's window is noise-free: settled in one pass
        assert fs["needed_ms"] == pytest.approx(fs["round_robin"]["srim_total"]["median_ms"] / 3)
        bb = {k: v["median_ms"] for k, v in fs["back_to_back"].items()}
        assert fs["floor_ms"] == pytest.approx(
            bb["window_checks"] + bb["subspace_start"] + bb["one_pass"])
        assert "Where the fast method's time goes" in (quick_report[0] / "bench.md").read_text()
    streaming = report["streaming"]
    assert streaming["step_costs"]["plant_step_us_linear"] > 0
    dds = streaming["dds"]
    assert "runs" in dds or "not_measured" in dds
    for run in dds.get("runs", []):
        assert "error" not in run, run
        assert {"steps", "dropped_samples", "identifier_cpu_share"} <= set(run), run
    replay = report["replay"]
    assert "x_real_time" in replay or "not_measured" in replay
    assert "growth" in report and "window_length" in report["growth"]


def test_targets_state_met_or_not_with_the_number(quick_report) -> None:
    _, report = quick_report
    targets = report["targets"]
    names = " ".join(t["target"] for t in targets)
    for fragment in ("modal stage", "refined stage", "mdof SRIM", "1 kHz", "replay"):
        assert fragment in names, fragment
    for t in targets:
        assert t["met"] in (True, False, None)
        assert t["measured"]
        if t["met"] is not None:
            assert t["value"] is not None and math.isfinite(t["value"])
        else:
            assert "not measured" in t["measured"]
    assert isinstance(report["not_measured"], list)


def test_missing_optional_packages_are_reported_not_fatal(tmp_path, monkeypatch) -> None:
    import sys

    for mod in ("mdof", "nfoursid", "nfoursid.nfoursid"):
        monkeypatch.setitem(sys.modules, mod, None)  # import raises ImportError
    result = benchmarks.run_benchmark(benchmarks.QUICK, tmp_path, sections=("alternatives",),
                                      verbose=False)
    alt = result["alternatives"]
    assert set(alt["missing"]) == {"mdof", "nfoursid"}
    assert all(n.startswith("payload_id") for n in alt["conditions"][0]["methods"])
    srim = next(t for t in result["targets"] if "mdof SRIM" in t["target"])
    assert srim["met"] is None and "not measured" in srim["measured"]
    assert (tmp_path / "bench.md").exists() and (tmp_path / "bench.json").exists()


def test_frequency_back_end_reads_the_payload_from_a_realizations_eigenvalues() -> None:
    """The third-party rows '+ frequency LS' get the fast method's payload equations: on the
    plant's own discrete A (any similar realization has its eigenvalues) they give the true
    payload; with one flexible frequency (two unknowns) they give none, not a guess."""
    from payload_id.model import (PAPER_PLANT, ManipulatorModel, discrete_state_space,
                                  full_state_sensors)

    sensors = full_state_sensors(2)
    alts = benchmarks._Alternatives(sensors)
    a = discrete_state_space(ManipulatorModel(PAPER_PLANT), sensors, benchmarks.DT).a
    # an orthogonal similarity transform changes nothing (a badly conditioned one would move
    # the eigenvalues near the rigid mode's Jordan block at 1)
    q, _ = np.linalg.qr(np.random.default_rng(3).normal(size=a.shape))
    out = alts.frequency_payload(q.T @ a @ q)
    assert out["mass"] == pytest.approx(PAPER_PLANT.payload_mass, rel=1e-7)
    assert out["inertia"] == pytest.approx(PAPER_PLANT.payload_inertia, rel=1e-7)
    assert out["omegas"] == pytest.approx(benchmarks._true_flexible_omegas(), rel=1e-9)
    # the rigid pair, the first flexible mode's pair, and two real poles where the 990 rad/s
    # mode was: one frequency left
    mu = np.linalg.eigvals(a)
    first = min((m for m in mu if m.imag > 1e-9), key=lambda m: abs(np.log(m)))
    rot = np.array([[first.real, -first.imag], [first.imag, first.real]])
    blocks = np.zeros((6, 6))
    blocks[:2, :2] = [[1.0, benchmarks.DT], [0.0, 1.0]]
    blocks[2:4, 2:4] = rot
    blocks[4:, 4:] = np.diag([0.5, 0.4])
    one = alts.frequency_payload(blocks)
    assert one["omegas"] == pytest.approx(benchmarks._true_flexible_omegas()[:1], rel=1e-9)
    assert math.isnan(one["mass"]) and math.isnan(one["inertia"])


def test_srim_noise_sentence_follows_the_comparison_rows() -> None:
    """The report's sentence about the noisy conditions is derived from the rows: it says no
    SRIM configuration is as accurate only when that holds in every noisy condition."""
    none = {"rows": [{"excitation": "paper", "noise": 0.0, "srim_as_accurate": "h=10"},
                     {"excitation": "paper", "noise": 0.05, "srim_as_accurate": None}]}
    assert "reaches the accuracy" in benchmarks._noisy_srim_text(none) \
        and "in any noisy condition" in benchmarks._noisy_srim_text(none)
    some = {"rows": none["rows"] + [{"excitation": "prbs", "noise": 0.001,
                                     "srim_as_accurate": "mdof SRIM h=20 (A,C)"}]}
    text = benchmarks._noisy_srim_text(some)
    assert "prbs, noise 0.001" in text and "paper, noise 0.05" not in text
    assert benchmarks._noisy_srim_text({"rows": none["rows"][:1]}) == ""
    assert benchmarks._noisy_srim_text(None) == ""


def test_srim_verdict_compares_against_the_fastest_the_as_accurate_and_the_most_accurate() -> None:
    """The three comparisons of the SRIM target on one synthetic condition: the fastest SRIM
    configuration (0.5 ms, 30 % off), the cheapest as accurate as ours (none: the best SRIM is
    0.2 % off, ours 0.02 %), the most accurate (20 ms); a faster payload_id method that is
    less accurate than the fastest SRIM is not the one compared."""
    def row(ms, err):
        return {"time": {"median_ms": ms}, "payload_err_pct_median": err}

    methods = {"payload_id paper": row(2.0, None),            # no physical estimate
               "payload_id frequency": row(5.0, 0.02),
               "payload_id modal": row(1.0, 50.0),             # fast, but worse than SRIM
               benchmarks._srim_name(2, False): row(0.5, 30.0),
               benchmarks._srim_name(50, True): row(20.0, 0.2),
               "mdof SRIM h=20 (A,B,C,D)": row(100.0, 30.0)}
    sv = benchmarks._srim_verdict([{"excitation": "paper", "noise": 0.05, "methods": methods}])
    (r,) = sv["rows"]
    assert r["srim_fastest"] == benchmarks._srim_name(2, False) and r["srim_fastest_ms"] == 0.5
    assert r["ours"] == "payload_id frequency"
    assert r["speedup_vs_fastest"] == pytest.approx(0.1) and not r["met"] and not sv["met"]
    assert r["srim_as_accurate"] is None and r["speedup_vs_as_accurate"] is None
    assert r["srim_most_accurate"] == benchmarks._srim_name(50, True)
    assert r["speedup_vs_most_accurate"] == pytest.approx(4.0)
    assert r["as_accurate_as_most_accurate"] is True
    assert r["speedup_vs_full"] == pytest.approx(20.0)
    # an SRIM configuration as accurate as ours turns the second comparison on
    methods[benchmarks._srim_name(100, True)] = row(60.0, 0.01)
    (r,) = benchmarks._srim_verdict([{"excitation": "paper", "noise": 0.05,
                                      "methods": methods}])["rows"]
    assert r["srim_as_accurate"] == benchmarks._srim_name(100, True)
    assert r["speedup_vs_as_accurate"] == pytest.approx(12.0) and r["met_vs_as_accurate"] is False
    assert r["srim_most_accurate"] == benchmarks._srim_name(100, True)
    assert r["as_accurate_as_most_accurate"] is False
