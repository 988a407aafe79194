"""Process-level faults (issue 8): restarts, signals, load, configuration errors, soak smoke.

Real ``simulator`` / ``identifier`` / ``payload-id record`` processes over the built-in DDS
runtime, loopback only (the shipped cyclonedds config, see test/processes.py), each test on its
own random ROS_DOMAIN_ID in [201, 230] (the other process tests use 100-200). Every wait is
bounded; no assertion is about speed. Noise-free linear plant unless stated, so every estimate
is exact to well below 1 %; bursts tau = 50 sin(3.5 t) on [5k, 5k + 1.8] s, so with the default
trigger (burst_end) the windows end at 1.8 + 5k s.
"""
from __future__ import annotations

import json
import math
import re
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest

from optional import require_extra  # noqa: E402

require_extra("dds")  # the built-in DDS runtime runs the node processes

from processes import (  # noqa: E402
    PARAMS_FULL,
    PARAMS_STRAIN,
    ROOT,
    ProcessGroup,
    dds_env,
    node_cmd,
    params,
    random_domain,
    record_cmd,
    simulator_steps,
    stop,
    wait,
    wait_until,
)

from payload_id.nodes.samples import TOPIC_DIAGNOSTICS, TOPIC_ESTIMATE, TOPIC_TYPES  # noqa: E402

MASS, INERTIA = 100.0, 200.0  # the params file's payload (no change in these runs)
NS = 1_000_000_000
BURST_PERIOD_NS, WINDOW_NS = 5 * NS, 1_800_000_000
RUN_TIMEOUT_S = 90.0  # generous bound of one simulated run (avoid hangs only)


# -- helpers -----------------------------------------------------------------------------------
class Monitor:
    """In-process DDS participant that collects payload/estimate and /diagnostics."""

    def __init__(self, domain: int):
        from payload_id.ros.dds.runtime import DdsRuntime

        self.rt = DdsRuntime("fault_monitor", domain_id=domain, loopback=True,
                             log_level="warn")
        self.estimates: list = []
        self.diags: list = []
        # deeper than the publishers' depth 1: a result published while the test waits for a
        # process (not spinning) must not be overwritten by the next one
        deep = ("reliable", 1000, "transient_local")
        self.rt.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE],
                                    self.estimates.append, qos=deep)
        self.rt.create_subscription(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                                    self.diags.extend, qos=deep)

    def spin(self, timeout_s: float = 0.05) -> None:
        self.rt.spin_once(timeout_s)

    def spin_for(self, seconds: float) -> None:
        """Keep taking samples for ``seconds``."""
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            self.spin()

    def wait_exit(self, proc, timeout_s: float = RUN_TIMEOUT_S, alive=()) -> int:
        """Exit status of ``proc`` (which ends by itself), spinning meanwhile."""
        wait_until(lambda: proc.poll() is not None, timeout_s, f"{proc.name} to finish",
                   alive=alive, spin=self.spin)
        return proc.wait()

    def stamps(self, start: int = 0) -> list[int]:
        return [e.stamp_ns for e in self.estimates[start:]]

    def finals(self) -> list[dict[str, str]]:
        return [dict(d.values) for d in self.diags if dict(d.values).get("final") == "true"]

    def wait_final(self, count: int, timeout_s: float = 15.0) -> dict[str, str]:
        """The ``count``-th final diagnostics (one per identifier process that stopped)."""
        deadline = time.monotonic() + timeout_s
        while len(self.finals()) < count and time.monotonic() < deadline:
            self.spin()
        finals = self.finals()
        assert len(finals) >= count, f"{len(finals)} final diagnostics, expected {count}"
        return finals[count - 1]

    def close(self) -> None:
        self.rt.close()


@pytest.fixture
def run(tmp_path):
    """(ProcessGroup on a fresh domain, Monitor on it); both cleaned up afterwards."""
    env = dds_env(random_domain(201, 230))
    monitor = Monitor(int(env["ROS_DOMAIN_ID"]))
    try:
        with ProcessGroup(env, tmp_path) as procs:
            yield procs, monitor
    finally:
        monitor.close()


def _ints(d: dict[str, str]) -> dict[str, int]:
    return {k: int(v) for k, v in d.items() if v.lstrip("-").isdigit()}


def _rel_error(e) -> float:
    return max(abs(e.mass - MASS) / MASS, abs(e.izz - INERTIA) / INERTIA)


def _window_ends(first_ns: int, last_ns: int) -> list[int]:
    """Burst window ends 1.8 + 5k s of bursts that start at or after ``first_ns`` and end
    (+ the 50 ms burst_hold) before ``last_ns``."""
    k = -(-first_ns // BURST_PERIOD_NS)  # ceil: the first burst start >= first_ns
    out = []
    while k * BURST_PERIOD_NS + WINDOW_NS + 50_000_000 <= last_ns:
        out.append(k * BURST_PERIOD_NS + WINDOW_NS)
        k += 1
    return out


def _sim(**overrides) -> list[str]:
    """Simulator arguments: linear plant, no noise, waits for one subscriber (the identifier)."""
    p = {"linear": True, "noise_level": 0.0, "wait_for_subscribers": 1, **overrides}
    return params(p) + ["--log-level", "info"]


IDENT = ["--log-level", "info"]


# -- restarts ----------------------------------------------------------------------------------
def test_identifier_restarted_mid_run_resumes_within_one_window(run):
    """Identifier A is stopped (SIGINT) after its first window while the simulator runs on;
    identifier B, started in its place, publishes its first estimate at the end of the first
    burst that starts after its first paired sample (= within one burst period + one window),
    and every later burst; nothing is lost after it joined."""
    procs, mon = run
    duration = 27.0
    a = procs.start("ident_a", node_cmd("identifier", IDENT))
    sim = procs.start("sim", node_cmd("simulator", _sim(duration=duration,
                                                        real_time_factor=4.0)))
    wait_until(lambda: WINDOW_NS in mon.stamps(), RUN_TIMEOUT_S, "identifier A's first window",
               alive=[a, sim], spin=mon.spin)
    assert stop(a, signal.SIGINT) == 0
    final_a = _ints(mon.wait_final(1))
    n_a = len(mon.estimates)
    b = procs.start("ident_b", node_cmd("identifier", IDENT))
    assert mon.wait_exit(sim, alive=[b]) == 0, sim.logs()
    mon.spin_for(1.0)  # the last samples reach B
    assert stop(b, signal.SIGINT) == 0
    final_b = _ints(mon.wait_final(2))
    steps = simulator_steps(sim.err_text())
    sim_log = sim.err_text()

    assert steps == int(duration * 1000)
    assert "flow control: /identifier left" in sim_log, sim_log  # A said goodbye
    assert final_a["windows"] >= 1 and final_a["paired"] >= 1850
    # B: contiguous from its first paired sample to the simulator's last step
    for key in ("gaps", "missing_samples", "out_of_order", "duplicates", "rejected",
                "dropped_windows", "errors"):
        assert final_b[key] == 0, (key, final_b)
    assert final_b["unpaired"] <= 20, final_b  # its two readers matched a few samples apart
    first_ns = (steps - final_b["paired"]) * 1_000_000  # stamp of B's first paired sample
    assert 0 < first_ns < (duration - 7.0) * NS, (first_ns, final_b)
    expected = _window_ends(first_ns, steps * 1_000_000)
    got = mon.stamps(n_a)
    assert got == expected, (got, expected, first_ns, final_b, b.err_text()[-1500:])
    assert got[0] - first_ns <= BURST_PERIOD_NS + WINDOW_NS  # within one period + one window
    assert final_b["windows"] == final_b["estimates"] == len(expected)
    assert max(_rel_error(e) for e in mon.estimates) < 0.01
    print(f"\nA: {final_a['paired']} paired, {final_a['windows']} window(s); B joined at "
          f"{first_ns / NS:.3f} s, windows {[s / NS for s in got]}, "
          f"max error {max(_rel_error(e) for e in mon.estimates):.2e}")


def test_simulator_restart_resets_identifier_timeline(run):
    """Simulator 1 is stopped with SIGTERM after the 6.8 s window; simulator 2 starts again at
    t = 0 (its clock jumps back by > max_gap = 1 s). The identifier resets its timeline
    (counted once in ``clock_resets``) instead of discarding simulator 2's samples as out of
    order, and publishes OK estimates at 1.8 and 6.8 s of the new timeline."""
    procs, mon = run
    ident = procs.start("ident", node_cmd("identifier", IDENT))
    sim1 = procs.start("sim1", node_cmd("simulator", _sim(duration=0.0, real_time_factor=3.0)))
    wait_until(lambda: 6_800_000_000 in mon.stamps(), RUN_TIMEOUT_S, "simulator 1's 2nd window",
               alive=[ident, sim1], spin=mon.spin)
    assert stop(sim1, signal.SIGTERM) == 0
    steps1 = simulator_steps(sim1.err_text())
    mon.spin_for(0.5)
    n1, d1 = len(mon.estimates), len(mon.diags)
    sim2 = procs.start("sim2", node_cmd("simulator", _sim(duration=7.0, real_time_factor=3.0)))
    assert mon.wait_exit(sim2, alive=[ident]) == 0, sim2.logs()
    steps2 = simulator_steps(sim2.err_text())
    mon.spin_for(1.0)
    assert stop(ident, signal.SIGINT) == 0
    final = _ints(mon.wait_final(1))

    assert steps2 == 7000 and steps1 > 6850
    assert mon.stamps(0)[:2] == [1_800_000_000, 6_800_000_000]
    after = mon.estimates[n1:]
    assert [e.stamp_ns for e in after] == [1_800_000_000, 6_800_000_000], (
        [e.stamp_ns for e in after], final)
    assert max(_rel_error(e) for e in mon.estimates) < 0.01
    window_diags = [dict(d.values) for d in mon.diags[d1:] if "window_end" in dict(d.values)]
    assert [(v["window_end"], v["status"]) for v in window_diags] == [("1.8", "OK"),
                                                                      ("6.8", "OK")]
    assert "clock_resets" in final, f"no clock_resets counter in the final diagnostics: {final}"
    assert final["clock_resets"] == 1, final
    assert final["received_joint"] == final["received_link"] == steps1 + steps2, final
    assert final["paired"] >= steps1 + steps2 - 2, final  # at most the pair cut by SIGTERM
    assert final["out_of_order"] <= 2, final
    assert final["windows"] == final["estimates"] == len(mon.estimates)
    shown = {k: final[k] for k in ("clock_resets", "paired", "out_of_order", "unpaired",
                                   "splits", "dropped_windows")}
    print(f"\nsimulator 1: {steps1} steps, simulator 2: {steps2}; counters {shown}")


# -- signals -----------------------------------------------------------------------------------
def _bag_stamps(bag: Path) -> dict[str, list[int]]:
    """topic -> header stamps [ns] of every message in the bag's .mcap (CDR: 4-byte
    encapsulation, then builtin_interfaces/Time sec int32, nanosec uint32)."""
    from mcap.reader import make_reader

    (mcap_file,) = bag.glob("*.mcap")
    out: dict[str, list[int]] = {}
    with mcap_file.open("rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            sec, nsec = struct.unpack_from("<iI", message.data, 4)
            out.setdefault(channel.topic, []).append(sec * NS + nsec)
    return out


def _printed_counts(out: str) -> dict[str, int]:
    counts = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0].startswith("/") and parts[2].isdigit():
            counts[parts[0]] = int(parts[2])
    return counts


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_stops_every_executable_with_exit_0_and_recorder_loses_nothing(run, sig):
    """With ``sig``: recorder 1 stopped mid-stream, then the simulator, the identifier and
    recorder 2. All exit 0. Recorder 2's bag holds every message the simulator sent (N steps:
    N joint_states, link_states, truth, stamps 0 .. N-1 ms); recorder 1's bag a gap-free
    prefix 0 .. n-1 ms of each measurement topic, as many as it printed."""
    pytest.importorskip("mcap")
    procs, mon = run
    tmp = procs.log_dir
    name = signal.Signals(sig).name
    rec1 = procs.start("rec1", record_cmd(tmp / "bag1"))
    rec2 = procs.start("rec2", record_cmd(tmp / "bag2"))
    ident = procs.start("ident", node_cmd("identifier", IDENT))
    sim = procs.start("sim", node_cmd("simulator", _sim(duration=0.0, real_time_factor=5.0,
                                                        wait_for_subscribers=3)))
    everyone = [rec1, rec2, ident, sim]
    wait_until(lambda: WINDOW_NS in mon.stamps(), RUN_TIMEOUT_S, "the first window",
               alive=everyone, spin=mon.spin)
    assert stop(rec1, sig) == 0, rec1.logs()  # mid-write: the simulator publishes at 5 kHz
    mon.spin_for(0.5)
    assert sim.poll() is None
    assert stop(sim, sig) == 0, sim.logs()
    steps = simulator_steps(sim.err_text())
    mon.spin_for(1.0)  # the last samples reach the identifier and recorder 2
    assert stop(ident, sig) == 0, ident.logs()
    final = _ints(mon.wait_final(1))
    mon.spin_for(0.5)  # the final diagnostics reach recorder 2
    assert stop(rec2, sig) == 0, rec2.logs()

    assert f"stopped ({name})" in rec1.out_text() and f"stopped ({name})" in rec2.out_text()
    assert f"{steps} paired sample(s)" in ident.err_text(), ident.err_text()
    assert final["received_joint"] == final["received_link"] == final["paired"] == steps
    # recorder 2: everything the simulator sent
    full = _bag_stamps(tmp / "bag2")
    for topic in ("/joint_states", "/link_states", "/payload/truth"):
        assert full[topic] == [k * 1_000_000 for k in range(steps)], (topic, len(full[topic]))
    assert len(full["/payload/estimate"]) == len(mon.estimates) >= 1
    assert _printed_counts(rec2.out_text())["/joint_states"] == steps
    # recorder 1: stopped mid-stream, a gap-free prefix of what was sent, as printed
    part = _bag_stamps(tmp / "bag1")
    printed = _printed_counts(rec1.out_text())
    assert (tmp / "bag1" / "metadata.yaml").exists()
    for topic in ("/joint_states", "/link_states", "/payload/truth"):
        n = len(part[topic])
        assert part[topic] == [k * 1_000_000 for k in range(n)], topic
        assert printed[topic] == n
        assert 1850 <= n < steps, (topic, n, steps)
    print(f"\n{name}: simulator {steps} steps, all in bag 2; bag 1 (stopped mid-stream) "
          f"{len(part['/joint_states'])} joint_states, gap-free")


# -- load --------------------------------------------------------------------------------------
def _sample_rss(proc, series: list[tuple[int, int]], mon: Monitor) -> None:
    """(estimates so far, RSS kB) of ``proc`` now."""
    rss = proc.rss_kb()
    if rss is not None:
        series.append((len(mon.estimates), rss))


BURST_SECONDS = 40.0  # at real_time_factor 10: 40000 steps, 8 bursts
RSS_GROWTH_LIMIT_MB = 15.0  # a node keeping every sample would grow by > 20 MB here


def _burst_run(procs, mon: Monitor, max_backlog: int) -> dict:
    """Identifier + simulator at real_time_factor 10 for BURST_SECONDS; the identifier's VmRSS
    is sampled every ~0.1 s with the number of estimates received so far."""
    ident = procs.start("ident", node_cmd("identifier", IDENT))
    sim = procs.start("sim", node_cmd("simulator", _sim(duration=BURST_SECONDS,
                                                        real_time_factor=10.0,
                                                        max_backlog=max_backlog)))
    series: list[tuple[int, int]] = []

    def spin() -> None:
        mon.spin(0.1)
        _sample_rss(ident, series, mon)

    wait_until(lambda: sim.poll() is not None, RUN_TIMEOUT_S, "the simulator to finish",
               alive=[ident], spin=spin)
    assert sim.wait() == 0, sim.logs()
    t_end = time.monotonic() + 1.0
    while time.monotonic() < t_end:
        spin()
    assert stop(ident, signal.SIGINT) == 0
    final = _ints(mon.wait_final(1))
    sim_log = sim.err_text()
    steps = simulator_steps(sim_log)
    assert steps == int(BURST_SECONDS * 1000)
    m = re.search(r"real-time factor ([\d.]+)", sim_log)
    warm = [rss for n, rss in series if n >= 1]  # after the first window: warm caches, BLAS
    assert len(warm) >= 10, series
    growth_mb = (max(warm) - warm[0]) / 1024
    shown = {k: final[k] for k in ("received_joint", "received_link", "paired", "gaps",
                                   "missing_samples", "unpaired", "windows", "dropped_windows")}
    print(f"\nmax_backlog {max_backlog}: achieved real-time factor "
          f"{m.group(1) if m else '?'}; identifier RSS after the first window "
          f"{warm[0] / 1024:.1f} MB, max {max(warm) / 1024:.1f} MB (+{growth_mb:.2f} MB), end "
          f"{warm[-1] / 1024:.1f} MB ({len(series)} samples); counters {shown}")
    return {"final": final, "steps": steps, "sim_log": sim_log, "growth_mb": growth_mb,
            "achieved": float(m.group(1)) if m else math.nan, "series": series,
            "expected": _window_ends(0, steps * 1_000_000)}


def test_identifier_under_10x_burst_back_pressures_with_bounded_memory(run):
    """Simulator at real_time_factor 10 (10 kHz on each measurement topic), default flow
    control. Documented (payload_id/ros/runtime.py, nodes/identifier.py): the simulator never
    runs more than max_backlog = 500 samples ahead of the identifier (it falls behind the wall
    clock and logs it instead of overwriting unread samples), and the identifier queues at
    most 2 windows (back-pressure: a window is never dropped for lack of time). So nothing is
    lost, no window dropped, all 8 bursts give exact estimates, and the identifier's RSS after
    its first window stays within RSS_GROWTH_LIMIT_MB."""
    procs, mon = run
    r = _burst_run(procs, mon, max_backlog=500)
    final, steps = r["final"], r["steps"]
    assert final["received_joint"] == final["received_link"] == final["paired"] == steps, final
    for key in ("gaps", "missing_samples", "unpaired", "dropped_windows", "errors",
                "out_of_order", "duplicates"):
        assert final[key] == 0, (key, final)
    assert len(r["expected"]) == 8
    assert mon.stamps() == r["expected"] and final["windows"] == 8
    assert max(_rel_error(e) for e in mon.estimates) < 0.01
    assert "flow control: /identifier reports its progress" in r["sim_log"]
    if r["achieved"] < 9.0:  # it fell behind: documented to say so
        assert "running behind real_time_factor 10" in r["sim_log"], r["sim_log"]
    assert r["growth_mb"] < RSS_GROWTH_LIMIT_MB, (r["growth_mb"], r["series"][::10])


def test_identifier_under_10x_free_running_sensor_skips_windows_with_bounded_memory(run):
    """The same burst with flow control off (max_backlog 0: a sensor that never waits).
    What the identifier cannot take in time is overwritten in its keep-last-1000 readers:
    such a loss is never silent and costs windows, not memory. Every sample is either paired
    or counted missing in a gap (paired + missing_samples = steps: the newest samples always
    survive and the idle identifier takes the first ones at once); each gap costs at most one
    burst (identified windows + dropped windows >= 8 - gaps); every published estimate is
    exact and ends a burst; RSS bounded as above. (Whether anything is lost at all depends
    on the machine's load: the numbers are printed.)"""
    procs, mon = run
    r = _burst_run(procs, mon, max_backlog=0)
    final, steps = r["final"], r["steps"]
    lost_joint, lost_link = steps - final["received_joint"], steps - final["received_link"]
    assert lost_joint >= 0 and lost_link >= 0
    assert final["paired"] + final["missing_samples"] == steps, final
    if lost_joint or lost_link:
        assert final["gaps"] >= 1 and final["missing_samples"] >= max(lost_joint, lost_link)
    else:
        assert final["gaps"] == final["missing_samples"] == 0, final
    assert final["windows"] <= 8
    assert final["windows"] + final["dropped_windows"] >= 8 - final["gaps"], final
    assert final["errors"] == 0 and final["windows"] == final["estimates"] == len(mon.estimates)
    assert set(mon.stamps()) <= set(r["expected"])
    assert max(_rel_error(e) for e in mon.estimates) < 0.01
    assert "flow control" not in r["sim_log"]
    assert r["growth_mb"] < RSS_GROWTH_LIMIT_MB, (r["growth_mb"], r["series"][::10])


# -- configuration errors at start -------------------------------------------------------------
@pytest.mark.parametrize("role,params_file,values,name,detail", [
    ("simulator", PARAMS_FULL, {"plant.density": -19.5}, "plant.density", "-19.5"),
    ("identifier", PARAMS_FULL, {"plant.density": -19.5}, "plant.density", "-19.5"),
    ("simulator", PARAMS_STRAIN, {"sensors.positions": "[0.0, 0.0, 0.1, 0.4, 1.5]"},
     "sensors.positions", "1.5"),
    ("identifier", PARAMS_STRAIN, {"sensors.positions": "[0.0, 0.0, 0.1, 0.4, 1.5]"},
     "sensors.positions", "1.5"),
    # a link shorter than the gauge at 0.7 m: the gauge position is inconsistent with it
    ("identifier", PARAMS_STRAIN, {"plant.length": 0.5}, "sensors.positions", "0.5"),
    # the slowest flexible mode (29.4 rad/s with the nominal 100 kg / 200 kg m^2) lasts 0.2135 s
    ("identifier", PARAMS_FULL, {"window": 0.15}, "window", "0.15"),
], ids=["sim-negative-density", "ident-negative-density", "sim-gauge-beyond-link",
        "ident-gauge-beyond-link", "ident-link-shorter-than-gauge", "ident-window-too-short"])
def test_configuration_error_exits_2_naming_the_parameter(run, role, params_file, values, name,
                                                          detail):
    procs, _ = run
    proc = procs.start("err", node_cmd(role, params(values), params_file))
    rc = wait(proc, 30)
    err = proc.err_text()
    assert rc == 2, f"rc {rc}; {role} with {values} did not refuse to start:\n{err[-2000:]}"
    assert f"error: parameter '{name}'" in err and detail in err, err


# -- soak smoke --------------------------------------------------------------------------------
def test_soak_script_smoke(tmp_path):
    """benchmarks/soak.py in a tiny configuration (9 s at 1 kHz, RSS every second): exit 0,
    soak.json and soak.md with the numbers of the run."""
    out = tmp_path / "results"
    domain = random_domain(201, 230)
    proc = subprocess.run([sys.executable, str(ROOT / "benchmarks" / "soak.py"),
                           "--minutes", "0.15", "--interval", "1", "--out", str(out),
                           "--domain", str(domain), "--work", str(tmp_path / "work")],
                          cwd=str(ROOT), capture_output=True, text=True, timeout=120,
                          env=dds_env(domain))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    doc = json.loads((out / "soak.json").read_text())
    md = (out / "soak.md").read_text()
    assert doc["config"]["minutes"] == 0.15 and doc["config"]["rate_hz"] == 1000.0
    assert {"date", "nproc", "cpu_model", "python", "versions"} <= set(doc["machine"])
    assert doc["machine"]["versions"]["cyclonedds"]
    s = doc["samples"]
    assert s["simulator_steps"] == 9000
    assert s["paired"] == 9000 and s["lost"] == 0, s
    assert doc["windows"]["windows"] == doc["windows"]["estimates"] == 2, doc["windows"]
    assert doc["windows"]["max_error_pct"] < 5.0
    for role in ("identifier", "simulator"):
        r = doc["rss"][role]
        assert r["samples"] >= 5, r
        assert 10 < r["start_mb"] <= r["max_mb"] and r["end_mb"] <= r["max_mb"], r
        assert math.isclose(r["growth_mb"], r["end_mb"] - r["start_mb"], abs_tol=1e-6)
        assert math.isclose(r["first_window_mb"], r["start_mb"] - r["launch_mb"], abs_tol=1e-6)
    assert doc["target"]["measured_mb"] == doc["rss"]["identifier"]["growth_mb"]
    assert doc["target"]["met"] == (doc["rss"]["identifier"]["growth_mb"] < 10.0)
    assert len(doc["rss"]["series"]) >= 5
    assert "RSS" in md and "identifier" in md and "growth" in md
    r = doc["rss"]["identifier"]
    print(f"\nsoak smoke: identifier RSS launch {r['launch_mb']:.1f} MB, after the first window "
          f"{r['start_mb']:.1f} MB, end {r['end_mb']:.1f} MB")


# -- sample faults over the wire -----------------------------------------------------------------
def test_faults_injected_over_dds_reach_the_diagnostics(tmp_path):
    """A test-side publisher sends the simulator's 12 s run with faults in it, as CDR over
    DDS, to a real identifier process: NaN in the 2nd burst, 100 link_states with one entry
    (of two) in the 3rd burst, and an identical copy of every 7th link_states message. The
    identifier's /diagnostics must count each fault exactly, drop those windows and publish
    the clean one (window ending at 1.8 s) exact; the flow control (payload/progress) paces
    the publisher so that no sample is overwritten unread."""
    import dataclasses

    from payload_id.nodes.samples import (
        CONTROL_TOPIC_QOS,
        CONTROL_TOPIC_TYPES,
        TOPIC_JOINT_STATES,
        TOPIC_LINK_STATES,
        TOPIC_PROGRESS,
        StateSample,
    )
    from payload_id.nodes.simulator import SimulatorNode

    sim = SimulatorNode({"linear": True, "duration": 12.0})
    steps = []
    while not sim.done:
        pubs = {p.topic: p.sample for p in sim.step()}
        steps.append((pubs[TOPIC_JOINT_STATES], pubs[TOPIC_LINK_STATES]))
    msgs, copies = [], 0
    for k, (joint, link) in enumerate(steps):
        if 6000 <= k < 6050:
            link = dataclasses.replace(link, position=(math.nan,) + link.position[1:])
        if 10500 <= k < 10600:
            link = StateSample(link.stamp_ns, link.names[:1], link.position[:1],
                               link.velocity[:1])
        msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, link)]
        if k % 7 == 3:
            msgs.append((TOPIC_LINK_STATES, link))
            copies += 1

    domain = random_domain(201, 230)
    env = dds_env(domain)
    mon = Monitor(domain)
    progress: list[int] = []
    try:
        rt = mon.rt
        rt.create_subscription(TOPIC_PROGRESS, CONTROL_TOPIC_TYPES[TOPIC_PROGRESS],
                               lambda h: progress.append(h.stamp_ns),
                               qos=CONTROL_TOPIC_QOS[TOPIC_PROGRESS])
        pubs = {t: rt.create_publisher(t, TOPIC_TYPES[t])
                for t in (TOPIC_JOINT_STATES, TOPIC_LINK_STATES)}
        with ProcessGroup(env, tmp_path) as procs:
            ident = procs.start("ident", node_cmd("identifier", ["-p", "trigger:=burst_end"]))
            wait_until(lambda: all(p.matched_subscriptions() >= 1 for p in pubs.values()),
                       60.0, "the identifier's subscriptions", alive=[ident], spin=mon.spin)
            for i, (topic, sample) in enumerate(msgs):
                pubs[topic].publish(sample)
                if i % 200 == 199:  # at most ~400 stamps ahead of what it consumed
                    ahead = sample.stamp_ns - 400 * 1_000_000
                    wait_until(lambda a=ahead: progress and progress[-1] >= a, 60.0,
                               "the identifier's progress", alive=[ident], spin=mon.spin)
            last = msgs[-1][1].stamp_ns
            wait_until(lambda: progress and progress[-1] > last, 60.0, "the last sample",
                       alive=[ident], spin=mon.spin)
            mon.spin_for(1.0)  # the windows identified in the background
            assert stop(ident, signal.SIGINT) == 0, ident.err_text()
            final = mon.wait_final(1)
    finally:
        mon.close()
    counts = {k: int(final[k]) for k in ("received_joint", "received_link", "paired",
                                          "nonfinite", "rejected", "duplicates", "unpaired",
                                          "windows", "estimates", "dropped_windows")}
    bad_copies = sum(1 for k in range(10500, 10600) if k % 7 == 3)  # copies of rejected ones
    assert counts == {"received_joint": 12000, "received_link": 12000 + copies,
                      "paired": 12000 - 100 - 50, "nonfinite": 50, "rejected": 100 + bad_copies,
                      "duplicates": copies - bad_copies, "unpaired": 100, "windows": 1,
                      "estimates": 1, "dropped_windows": 2}, counts
    assert [e.stamp_ns for e in mon.estimates] == [1_800_000_000]
    est = mon.estimates[0]
    assert abs(est.mass / MASS - 1) < 1e-6 and abs(est.izz / INERTIA - 1) < 1e-6
    statuses = [dict(d.values).get("status") for d in mon.diags]
    assert statuses.count("DROPPED") == 2 and "REJECTED" in statuses
    rejected = [d for d in mon.diags if dict(d.values).get("status") == "REJECTED"]
    assert rejected[0].level == 2 and "link_states has 1 entries" in rejected[0].message


# -- the shared node-pair runner ----------------------------------------------------------------
def test_node_pair_runner_leaves_no_child_and_closes_its_monitor_on_an_error(tmp_path):
    """run_node_pair (the benchmark's and the soak's) promises that no child outlives the call,
    also when the caller's hook raises after the identifier started: the identifier is reaped,
    the simulator never starts, the monitor is closed, the error propagates with the pair as
    collected so far."""
    from payload_id.ros.processes import NodePair, node_env, run_node_pair

    domain = random_domain(201, 230)
    pair = NodePair()

    def fail(p: NodePair) -> None:
        assert p.identifier is not None and p.identifier.poll() is None  # running
        raise RuntimeError("hook failed")

    with pytest.raises(RuntimeError, match="hook failed"):
        run_node_pair(pair, domain=domain, env=node_env(domain), params_file=PARAMS_FULL,
                      identifier_args=[], simulator_args=["-p", "duration:=1.0"],
                      identifier_log=tmp_path / "identifier.log",
                      simulator_log=tmp_path / "simulator.log", run_limit_s=10.0,
                      after_identifier=fail)
    assert pair.identifier.poll() is not None   # killed and reaped: it has a return code
    assert pair.simulator is None and not (tmp_path / "simulator.log").exists()
    assert not pair.monitor.ok()
