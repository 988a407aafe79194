"""The simulator and identifier executables as real processes over the built-in DDS runtime.

Loopback only (``PAYLOAD_ID_DDS_LOOPBACK=1`` and ``--loopback``: the shipped CycloneDDS
configuration, interface lo, no multicast) on a random ROS_DOMAIN_ID in [100, 200]; every wait
is bounded. Processes are started and stopped with test/processes.py. Skipped only if
cyclonedds is not importable.
"""
from __future__ import annotations

import signal
import time

import pytest

from optional import require_extra  # noqa: E402

require_extra("dds")  # the built-in DDS runtime runs the node processes

from processes import (  # noqa: E402
    ProcessGroup,
    dds_env,
    node_cmd,
    random_domain,
    simulator_steps,
    stop,
    wait,
)

from payload_id.nodes.samples import (  # noqa: E402
    TOPIC_DIAGNOSTICS,
    TOPIC_ESTIMATE,
    TOPIC_TRUTH,
    TOPIC_TYPES,
)
from payload_id.ros.dds.runtime import DdsRuntime  # noqa: E402

SIM_SECONDS = 20.0
CHANGE_AT = 10.0
OLD, NEW = (100.0, 200.0), (150.0, 300.0)
RUN_DEADLINE_S = 60.0  # the whole two-process run


@pytest.fixture
def dds(monkeypatch, tmp_path):
    """(environment of the node processes, their ProcessGroup); the in-process monitors use
    the same domain."""
    env = dds_env(random_domain(100, 200))
    monkeypatch.setenv("ROS_DOMAIN_ID", env["ROS_DOMAIN_ID"])
    monkeypatch.setenv("PAYLOAD_ID_DDS_LOOPBACK", "1")
    with ProcessGroup(env, tmp_path) as procs:
        yield procs


def _truth(stamp_ns: int) -> tuple[float, float]:
    return NEW if stamp_ns >= CHANGE_AT * 1e9 else OLD


def test_two_processes_identify_track_change_and_lose_nothing(dds):
    estimates, diagnostics, truths = [], [], []
    monitor = DdsRuntime("test_monitor", loopback=True)
    try:
        monitor.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE], estimates.append)
        monitor.create_subscription(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                                    lambda arr: diagnostics.extend(arr))
        truth_sub = monitor.create_subscription(TOPIC_TRUTH, TOPIC_TYPES[TOPIC_TRUTH],
                                                truths.append)
        # the simulator first: it must wait for the identifier (wait_for_subscribers) and lose
        # not even the first sample to discovery
        sim = dds.start("sim", node_cmd("simulator", [
            "-p", "linear:=true", "-p", "duration:=0.0", "-p", "real_time_factor:=5.0",
            "-p", f"payload.change_time:={CHANGE_AT}", "-p", f"payload.new_mass:={NEW[0]}",
            "-p", f"payload.new_inertia:={NEW[1]}", "-p", "wait_for_subscribers:=1",
            "--log-level", "info"]))
        deadline = time.monotonic() + RUN_DEADLINE_S
        while truth_sub.matched_publications() < 1:  # its publishers exist: it is waiting
            monitor.spin_once(0.02)
            assert sim.poll() is None and time.monotonic() < deadline, sim.logs()
        assert not truths  # nothing published before a subscriber on the measurements
        ident = dds.start("ident", node_cmd("identifier", ["--log-level", "info"]))

        while time.monotonic() < deadline:
            monitor.spin_once(0.05)
            if (len(estimates) >= 4 and truths and truths[-1].stamp_ns >= SIM_SECONDS * 1e9):
                break
            assert sim.poll() is None and ident.poll() is None, "a node exited early"
        else:
            pytest.fail(f"after {RUN_DEADLINE_S} s: {len(estimates)} estimates, sim time "
                        f"{truths[-1].stamp_ns / 1e9 if truths else 0} s")

        # latched (transient local) results reach a late joiner while the identifier runs
        late_diag, late_est = [], []
        late = DdsRuntime("test_late_joiner", loopback=True)
        try:
            late.create_subscription(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                                     lambda arr: late_diag.extend(arr))
            late.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE],
                                     late_est.append)
            t_end = time.monotonic() + 10.0
            while time.monotonic() < t_end and not (late_diag and late_est):
                late.spin_once(0.05)
        finally:
            late.close()
        assert late_diag and late_diag[0].level == 0, late_diag
        assert late_est and late_est[0].stamp_ns >= 16_800_000_000 - 1_000_000

        assert stop(sim) == 0
        sim_log = sim.err_text()
        steps = simulator_steps(sim_log)
        time.sleep(1.0)  # let the last samples arrive
        assert stop(ident) == 0
        t_end = time.monotonic() + 10.0
        while time.monotonic() < t_end and not any(
                dict(d.values).get("final") == "true" for d in diagnostics):
            monitor.spin_once(0.05)
    finally:
        dds.kill_all()
        monitor.close()

    id_log = ident.err_text()
    assert steps >= SIM_SECONDS * 1000, sim_log
    assert "flow control: /identifier reports its progress" in sim_log
    # estimates: within 1 % of the truth at the window end; bursts end at 1.8, 6.8, 11.8, ...
    ends = [round(e.stamp_ns / 1e9, 3) for e in estimates]
    assert ends[:4] == [1.8, 6.8, 11.8, 16.8], ends
    errors = [max(abs(e.mass - _truth(e.stamp_ns)[0]) / _truth(e.stamp_ns)[0],
                  abs(e.izz - _truth(e.stamp_ns)[1]) / _truth(e.stamp_ns)[1]) for e in estimates]
    assert max(errors) < 0.01, (errors, estimates)
    # the change at 10 s is tracked by the first window after it (<= 2 windows)
    first_after = next(e for e in estimates if e.stamp_ns >= CHANGE_AT * 1e9)
    assert abs(first_after.mass - NEW[0]) / NEW[0] < 0.01
    assert abs(first_after.izz - NEW[1]) / NEW[1] < 0.01
    # the truth topic follows the schedule
    assert truths and all((t.mass, t.izz) == _truth(t.stamp_ns) for t in truths)
    # every window diagnostic OK; the final one counts every sample, none lost
    window_diags = [d for d in diagnostics if "final" not in dict(d.values)]
    assert window_diags and all(d.level == 0 for d in window_diags), window_diags
    # and the identifier's own log shows every window's result (no ROS 2 tools needed)
    for d in window_diags:
        assert d.message in id_log, (d.message, id_log[-2000:])
    final = [dict(d.values) for d in diagnostics if dict(d.values).get("final") == "true"]
    assert final, f"no final diagnostics; identifier log:\n{id_log}"
    f = final[-1]
    assert int(f["received_joint"]) == int(f["received_link"]) == steps, (f, steps)
    assert int(f["paired"]) == steps
    for key in ("gaps", "missing_samples", "unpaired", "rejected", "duplicates",
                "out_of_order", "nonfinite", "dropped_windows", "errors", "pending"):
        assert f[key] == "0", (key, f)
    assert int(f["windows"]) == int(f["estimates"]) == len(estimates)
    assert f"{steps} paired sample(s)" in id_log
    print(f"\nsteps {steps}, estimate errors {[f'{e:.2e}' for e in errors]}, latency_ms "
          f"{[dict(d.values).get('latency_ms') for d in window_diags]}")


@pytest.mark.parametrize("role,param,value", [
    ("simulator", "excitation.kind", "square"),
    ("simulator", "noise_level", "-1.0"),
    ("identifier", "windoww", "1.0"),
    ("identifier", "trigger", "sometimes"),
])
def test_invalid_parameter_exits_nonzero_naming_it(dds, role, param, value):
    proc = dds.start("err", node_cmd(role, ["-p", f"{param}:={value}"]))
    rc = wait(proc, 30)
    err = proc.err_text()
    assert rc == 2, err
    assert f"error: parameter '{param}'" in err, err


def test_sigterm_stops_the_simulator_with_exit_zero(dds):
    proc = dds.start("sim", node_cmd("simulator", ["-p", "real_time_factor:=1.0",
                                                   "-p", "linear:=true", "--log-level", "info"]))
    time.sleep(3.0)  # start-up and ~1 s of wall-clock simulation
    assert proc.poll() is None, proc.logs()
    assert stop(proc, signal.SIGTERM) == 0
    assert simulator_steps(proc.err_text()) >= 0
