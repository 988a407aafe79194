"""SimulatorNode -> IdentifierNode in process, no transport: accuracy, tracking, bad input."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from payload_id.model.manipulator import ManipulatorModel
from payload_id.model.parameters import PlantParameters
from payload_id.nodes.alignment import ChannelMap
from payload_id.nodes.identifier import IdentifierCounters, IdentifierNode
from payload_id.nodes.params import ParameterError
from payload_id.nodes.samples import (
    TOPIC_COVARIANCE,
    TOPIC_DIAGNOSTICS,
    TOPIC_EIGENVALUES,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_TRUTH,
    StateSample,
)
from payload_id.nodes.simulator import SimulatorNode
from payload_id.simulation.plant import Plant

THETA0 = PlantParameters().working_point
NEW_MASS, NEW_INERTIA = 150.0, 300.0
SIM_20S = {"linear": True, "duration": 20.0}


def simulate(params: dict) -> list[tuple[StateSample, StateSample, float, float]]:
    """(joint, link, truth mass, truth inertia) per step of a whole SimulatorNode run."""
    sim = SimulatorNode(params)
    steps = []
    while not sim.done:
        pubs = {p.topic: p.sample for p in sim.step()}
        truth = pubs[TOPIC_TRUTH]
        steps.append((pubs[TOPIC_JOINT_STATES], pubs[TOPIC_LINK_STATES], truth.mass, truth.izz))
    return steps


def feed(node: IdentifierNode, messages) -> list:
    out = []
    for topic, sample in messages:
        out += node.on_state(topic, sample)
    return out + node.flush()


def in_order(steps):
    for joint, link, _, _ in steps:
        yield TOPIC_JOINT_STATES, joint
        yield TOPIC_LINK_STATES, link


def estimates(pubs) -> list:
    return [p.sample for p in pubs if p.topic == TOPIC_ESTIMATE]


def truth_at(steps, stamp_ns: int) -> tuple[float, float]:
    k = stamp_ns // 1_000_000
    assert steps[k][0].stamp_ns == stamp_ns
    return steps[k][2], steps[k][3]


def rel_err(est, truth) -> float:
    return max(abs(est.mass - truth[0]) / truth[0], abs(est.izz - truth[1]) / truth[1])


@pytest.fixture(scope="module")
def change_run():
    """20 s, paper bursts every 5 s, payload 100/200 -> 150/300 at t = 10 s."""
    return simulate({**SIM_20S, "payload.change_time": 10.0, "payload.new_mass": NEW_MASS,
                     "payload.new_inertia": NEW_INERTIA})


@pytest.fixture(scope="module")
def plain_run():
    return simulate(SIM_20S)


# --- accuracy and tracking -------------------------------------------------------------------


def test_burst_end_estimates_exact_and_change_tracked_next_window(change_run):
    node = IdentifierNode({"background": False})
    pubs = feed(node, in_order(change_run))
    est = estimates(pubs)
    ends = [e.stamp_ns / 1e9 for e in est]
    assert ends == pytest.approx([1.8, 6.8, 11.8, 16.8], abs=1e-9)  # last active torque sample
    errors = [rel_err(e, truth_at(change_run, e.stamp_ns)) for e in est]
    assert max(errors) < 1e-3, errors  # measured ~1e-10 (noise-free, linear plant)
    assert [truth_at(change_run, e.stamp_ns)[0] for e in est] == [100.0, 100.0, 150.0, 150.0]
    # the first window after the change already has the new payload (within 2 windows)
    assert est[2].mass == pytest.approx(NEW_MASS, rel=1e-3)
    assert est[2].izz == pytest.approx(NEW_INERTIA, rel=1e-3)
    c = node.counters
    assert (c.received_joint, c.received_link, c.paired) == (20000, 20000, 20000)
    assert (c.windows, c.estimates, c.errors, c.dropped_windows, c.gaps, c.unpaired) == \
        (4, 4, 0, 0, 0, 0)
    diags = [p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS]
    assert [d.level for d in diags] == [0] * 5  # 4 windows + final
    final = dict(diags[-1].values)
    assert final["final"] == "true" and final["paired"] == "20000" and final["windows"] == "4"
    window_diag = dict(diags[0].values)
    for key in ("status", "order", "sv_gap", "fit", "relative_sd", "latency_ms", "received_joint",
                "gaps", "duplicates", "out_of_order", "nonfinite", "dropped_windows"):
        assert key in window_diag
    assert window_diag["order"] == "6" and float(window_diag["relative_sd"]) < 1e-6


def test_result_messages_layout(change_run):
    pubs = feed(IdentifierNode({"background": False}), in_order(change_run[:2000]))
    topics = [p.topic for p in pubs]
    assert topics[:4] == [TOPIC_ESTIMATE, TOPIC_COVARIANCE, TOPIC_EIGENVALUES, TOPIC_DIAGNOSTICS]
    cov = pubs[1].sample
    assert cov.row_labels == cov.col_labels == ("mass", "inertia") and len(cov.data) == 4
    assert cov.data[1] == cov.data[2] and cov.data[0] > 0 and cov.data[3] > 0
    eig = pubs[2].sample
    assert eig.col_labels == ("re", "im", "freq_hz", "damping", "mpc")
    assert eig.row_labels[0] == "mode_1" and len(eig.data) == 5 * len(eig.row_labels)
    rows = np.array(eig.data).reshape(-1, 5)
    omega = ManipulatorModel(PlantParameters()).natural_frequencies[1:]
    for w in omega:  # both flexible modes, as +-im pairs, at the model's frequencies
        assert np.min(np.abs(np.abs(rows[:, 1]) - w)) / w < 1e-6
    assert pubs[0].sample.stamp_ns == pubs[3].sample.stamp_ns == 1_800_000_000


def test_hop_trigger_tracks_change_within_two_windows():
    """Continuous sine, a window every 1.8 s: the window straddling t = 10 s is wrong, the next
    one is right."""
    steps = simulate({**SIM_20S, "excitation.period": 0.0, "excitation.duration": 0.0,
                      "payload.change_time": 10.0})
    node = IdentifierNode({"background": False, "trigger": "hop"})
    pubs = feed(node, in_order(steps))
    est = estimates(pubs)
    assert node.counters.windows == 11  # ends 1.799, 3.599, ..., 19.799 s
    assert [round(e.stamp_ns / 1e9, 3) for e in est] == \
        [round(1.799 + 1.8 * i, 3) for i in range(len(est))]
    before = [e for e in est if e.stamp_ns < 9_000_000_000]
    after = [e for e in est if e.stamp_ns - 1_799_000_000 >= 10_000_000_000]
    assert len(before) == 5 and len(after) == 5
    assert max(rel_err(e, (100.0, 200.0)) for e in before) < 1e-3
    assert max(rel_err(e, (NEW_MASS, NEW_INERTIA)) for e in after) < 1e-3
    straddling = [e for e in est if 10.0 < e.stamp_ns / 1e9 < 10.0 + 1.799]
    assert all(rel_err(e, (NEW_MASS, NEW_INERTIA)) > 1e-3 for e in straddling)


def test_background_identification_gives_the_same_results(change_run):
    sync = estimates(feed(IdentifierNode({"background": False}), in_order(change_run)))
    node = IdentifierNode({})  # background = true by default
    back = estimates(feed(node, in_order(change_run)))
    assert [(e.stamp_ns, e.mass, e.izz) for e in back] == \
        [(e.stamp_ns, e.mass, e.izz) for e in sync]
    assert node.counters.windows == 4 and node.counters.dropped_windows == 0


# --- bad input -----------------------------------------------------------------------------------


def _inject(steps):
    """The plain run's messages with injected faults (positions in samples, 1 ms each)."""
    msgs = []
    k = 0
    while k < len(steps):
        joint, link = steps[k][0], steps[k][1]
        if k == 3000:  # joint lost
            msgs += [(TOPIC_LINK_STATES, link)]
        elif k == 3500:  # joint sent again after its pair (identical: ignored)
            msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, link),
                     (TOPIC_JOINT_STATES, joint)]
        elif k == 4000:  # 4001 arrives before 4000
            j1, l1 = steps[k + 1][0], steps[k + 1][1]
            msgs += [(TOPIC_JOINT_STATES, j1), (TOPIC_LINK_STATES, l1),
                     (TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, link)]
            k += 1
        elif k == 4200:  # NaN in a link value
            bad = dataclasses.replace(link, position=(math.nan,) + link.position[1:])
            msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, bad)]
        elif k == 4400:  # wrong channel count on link_states
            short = StateSample(link.stamp_ns, link.names[:1], link.position[:1],
                                link.velocity[:1])
            msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, short)]
        elif k == 4600:  # joint twice, different values, while its link is pending
            msgs += [(TOPIC_JOINT_STATES, joint),
                     (TOPIC_JOINT_STATES, dataclasses.replace(joint, effort=(1.0,))),
                     (TOPIC_LINK_STATES, link)]
        elif k == 4700:  # an identical second copy (a redelivery): ignored, no split
            msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_JOINT_STATES, joint),
                     (TOPIC_LINK_STATES, link)]
        elif k == 6000:  # inf inside the second burst: that burst's window is dropped
            bad = dataclasses.replace(joint, position=(math.inf,))
            msgs += [(TOPIC_JOINT_STATES, bad), (TOPIC_LINK_STATES, link)]
        elif k == 8000:  # wrong joint name
            msgs += [(TOPIC_JOINT_STATES, dataclasses.replace(joint, names=("joint_2",))),
                     (TOPIC_LINK_STATES, link)]
        elif k == 8500:  # a stale (backwards) stamp
            msgs += [(TOPIC_JOINT_STATES, steps[100][0]), (TOPIC_JOINT_STATES, joint),
                     (TOPIC_LINK_STATES, link)]
        else:
            msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, link)]
        k += 1
    return msgs


def test_counters_exact_under_injected_faults_and_estimates_stay_correct(plain_run):
    node = IdentifierNode({"background": False})
    pubs = feed(node, _inject(plain_run))
    expected = IdentifierCounters(
        received_joint=20003, received_link=20000, rejected=2, duplicates=3, out_of_order=3,
        unpaired=3, paired=19993, nonfinite=2, gaps=4, missing_samples=4, splits=10,
        windows=3, estimates=3, errors=0, warnings=0, dropped_windows=1)
    assert node.counters == expected
    est = estimates(pubs)
    assert [round(e.stamp_ns / 1e9, 3) for e in est] == [1.8, 11.8, 16.8]
    assert max(rel_err(e, (100.0, 200.0)) for e in est) < 1e-3
    diags = [p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS]
    rejected = [d for d in diags if d.level == 2]
    assert len(rejected) == 2  # the first rejection, then one more > hop later (8.0 s)
    assert "link_states has 1 entries ['eta_1']" in rejected[0].message
    assert "['eta_1', 'eta_2']" in rejected[0].message
    assert "joint_states names ['joint_2']" in rejected[1].message
    dropped = [d for d in diags if dict(d.values).get("status") == "DROPPED"]
    assert len(dropped) == 1 and "burst" in dropped[0].message
    final = dict(diags[-1].values)
    for f in dataclasses.fields(IdentifierCounters):
        assert final[f.name] == str(getattr(expected, f.name)), f.name
    assert final["last_rejection"].startswith("joint_states names")


def test_mismatched_sensor_configuration_is_rejected_with_reason(plain_run):
    strain = {"sensors.names": ["theta", "theta_dot", "strain_1"],
              "sensors.kinds": ["encoder", "gyro", "strain"],
              "sensors.positions": [0.0, 0.0, 0.1], "sensors.modes": [0, 0, 0]}
    node = IdentifierNode({**strain, "background": False})
    pubs = feed(node, in_order(plain_run[:3000]))
    c = node.counters
    assert (c.rejected, c.paired, c.windows) == (3000, 0, 0)
    assert estimates(pubs) == []
    diags = [p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS]
    assert diags[0].level == 2 and "expect 1: ['strain_1']" in diags[0].message
    assert diags[-1].level == 1 and "no identification window" in diags[-1].message


@pytest.mark.parametrize("node_cls,params,name", [
    (SimulatorNode, {"noise_level": -0.1}, "noise_level"),
    (SimulatorNode, {"excitation.kind": "square"}, "excitation.kind"),
    (SimulatorNode, {"sample_rate": "fast"}, "sample_rate"),
    (SimulatorNode, {"payload.mass": -1.0}, "payload.mass"),
    (SimulatorNode, {"payload.new_inertia": -1.0}, "payload.new_inertia"),
    (SimulatorNode, {"excitation.duration": 6.0}, "excitation.duration"),
    (SimulatorNode, {"plant.n_modes": 0}, "plant.n_modes"),
    (SimulatorNode, {"real_time_factor": -1.0}, "real_time_factor"),
    (SimulatorNode, {"max_backlog": 5000}, "max_backlog"),  # beyond the reader queue
    (SimulatorNode, {"sensors.modes": [0, 1, 3, 0, 1, 2]}, "sensors.modes"),
    (SimulatorNode, {"plant.density": -1.0}, "plant.density"),
    (IdentifierNode, {"sensors.names": ["theta", "strain_1"],
                      "sensors.kinds": ["encoder", "strain"], "sensors.positions": [0.0, 1.5],
                      "sensors.modes": [0, 0]}, "sensors.positions"),  # beyond L = 1 m
    (IdentifierNode, {"sensors.names": ["theta", "strain_1"],
                      "sensors.kinds": ["encoder", "strain"], "sensors.positions": [0.0]},
     "sensors.positions"),  # not parallel to sensors.names
    (IdentifierNode, {"window": 0.2}, "window"),  # < 0.2135 s, period of omega_2 = 29.4 rad/s
    (IdentifierNode, {"windoww": 1.0}, "windoww"),
    (IdentifierNode, {"buffer": 1.0}, "buffer"),
    (IdentifierNode, {"trigger": "sometimes"}, "trigger"),
    (IdentifierNode, {"window": 0.001}, "window"),  # 1 sample
    (IdentifierNode, {"identification.era_alpha": 0}, "identification.era_alpha"),
    (SimulatorNode, {"discovery_quiet": -0.1}, "discovery_quiet"),
    (SimulatorNode, {"wait_for_subscribers": 1, "wait_timeout": 2.0, "discovery_quiet": 2.0},
     "discovery_quiet"),
])
def test_invalid_parameter_raises_naming_it(node_cls, params, name):
    with pytest.raises(ParameterError) as info:
        node_cls(params)
    assert info.value.name == name
    assert f"parameter '{name}'" in str(info.value)


# --- the simulator's messages --------------------------------------------------------------------


def test_discovery_quiet_parameter_default_and_value():
    """The node carries the parameter the start-up wait reads (host_simulator; the DDS test
    test_simulator_start_waits_until_every_output_topic_stopped_matching sets it to 1 s)."""
    from payload_id.nodes.simulator import DEFAULT_DISCOVERY_QUIET_S

    assert SimulatorNode({"linear": True}).discovery_quiet == DEFAULT_DISCOVERY_QUIET_S == 0.1
    assert SimulatorNode({"linear": True, "discovery_quiet": 2.5}).discovery_quiet == 2.5
    # without a start-up wait the quiet time is irrelevant and not checked against the timeout
    assert SimulatorNode({"linear": True, "wait_timeout": 1.0,
                          "discovery_quiet": 5.0}).discovery_quiet == 5.0


def test_message_slots_and_stamps():
    sim = SimulatorNode({"linear": True, "payload.change_time": 0.5})
    N = 3
    for k in range(700):
        x = sim.plant.x.copy()
        tau = float(sim.excitation(np.array([k * 1e-3]))[0])
        pubs = sim.step()
        assert [p.topic for p in pubs] == [TOPIC_JOINT_STATES, TOPIC_LINK_STATES, TOPIC_TRUTH]
        joint, link, truth = (p.sample for p in pubs)
        assert joint.stamp_ns == link.stamp_ns == truth.stamp_ns == k * 1_000_000
        assert joint.names == ("joint_1",)
        assert joint.position[0] == pytest.approx(THETA0 + x[0], abs=1e-15)  # absolute angle
        assert joint.velocity[0] == pytest.approx(x[N], abs=1e-15)
        assert joint.effort == (tau,)
        assert link.names == ("eta_1", "eta_2") and link.effort == ()
        assert link.position == pytest.approx(tuple(x[1:N]), abs=1e-18)
        assert link.velocity == pytest.approx(tuple(x[N + 1:]), abs=1e-15)
        assert (truth.mass, truth.izz) == ((100.0, 200.0) if k < 500 else (150.0, 300.0))
        if k == 499:
            x_before_change = sim.plant.x.copy()
        if k == 500:
            assert np.array_equal(x, x_before_change)  # capture keeps the state
    assert sim.plant_params.payload_mass == 150.0
    # the identifier's channel map inverts the slots: dtheta = position - theta0
    tau_row, values = ChannelMap(sim.sensors, THETA0).row(joint, link)
    assert values[0] == pytest.approx(x[0], abs=1e-15) and tau_row == tau


def test_strain_gauge_slots():
    params = {"linear": True, "sensors.names": ["theta", "theta_dot", "strain_1", "strain_2"],
              "sensors.kinds": ["encoder", "gyro", "strain", "strain"],
              "sensors.positions": [0.0, 0.0, 0.1, 0.4], "sensors.modes": [0, 0, 0, 0]}
    sim = SimulatorNode(params)
    ref = Plant(ManipulatorModel(PlantParameters()), sim.sensors, 1e-3, linear=True)
    for k in range(300):
        tau = float(sim.excitation(np.array([k * 1e-3]))[0])
        y = ref.step(tau)
        joint, link, _ = (p.sample for p in sim.step())
        assert link.names == ("strain_1", "strain_2") and link.velocity == ()
        assert link.position == pytest.approx(tuple(y[2:]), rel=1e-12, abs=1e-20)
        assert joint.position[0] == pytest.approx(THETA0 + y[0], abs=1e-15)
    assert abs(link.position[0]) > 1e-8  # the strains are not trivially zero


def test_noise_is_level_times_reference_rms_on_measured_channels_only():
    clean = SimulatorNode({"linear": True})
    noisy = SimulatorNode({"linear": True, "noise_level": 0.05, "seed": 7})
    d_joint, d_link = [], []
    for _ in range(20000):
        (jc, lc, tc), (jn, ln, tn) = ((p.sample for p in clean.step()),
                                      (p.sample for p in noisy.step()))
        assert jn.effort == jc.effort and (tn.mass, tn.izz) == (tc.mass, tc.izz)
        d_joint.append((jn.position[0] - jc.position[0], jn.velocity[0] - jc.velocity[0]))
        d_link.append(np.subtract(ln.position + ln.velocity, lc.position + lc.velocity))
    sd = np.concatenate([np.std(d_joint, axis=0), np.std(d_link, axis=0)])
    # channel order theta, theta_dot, eta_1, eta_2, eta_1_dot, eta_2_dot
    expected = noisy.noise_std[[0, 3, 1, 2, 4, 5]]
    assert np.all(expected > 0)
    assert np.max(np.abs(sd / expected - 1)) < 0.03  # 20000 samples: ~0.5 % statistical error
    # the reference RMS is that of one noise-free 5 s period (linear plant, initial payload)
    ref = Plant(ManipulatorModel(PlantParameters()), noisy.sensors, 1e-3).simulate(
        noisy.excitation(np.arange(5000) * 1e-3))
    assert noisy.noise_std == pytest.approx(0.05 * np.sqrt(np.mean(ref.y**2, axis=1)), rel=1e-12)


def test_excitation_kinds_and_duration():
    for kind in ("paper", "chirp", "multisine", "prbs"):
        sim = SimulatorNode({"linear": True, "excitation.kind": kind, "duration": 0.5,
                             "excitation.duration": 0.4, "excitation.period": 0.0})
        taus = []
        while not sim.done:
            taus.append(sim.step()[0].sample.effort[0])
        assert len(taus) == 500 and sim.k == 500
        assert np.std(taus[:400]) > 1.0, kind
        assert np.all(np.array(taus[402:]) == 0.0), kind  # off after 0.4 s
    assert not SimulatorNode({"duration": 0.0}).done  # forever


# -- stream health (found by a review of the live path, 2026-12-14) ----------------------------
def _diagnostics(pubs, status=None):
    return [p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS
            and (status is None or dict(p.sample.values).get("status") == status)]


def test_a_publisher_at_another_rate_is_named_while_it_runs() -> None:
    """500 Hz stamps into a 1 kHz identifier: every sample was a gap and nothing was said until
    the final 'no identification window completed'."""
    steps = simulate({"linear": True, "duration": 6.0, "sample_rate": 500.0})
    pubs = feed(IdentifierNode({"sample_rate": 1000.0}), in_order(steps))
    (warn, *_) = _diagnostics(pubs, "RATE_MISMATCH")
    assert warn.level == 1 and "step by 2 ms" in warn.message and "500 Hz" in warn.message
    final = _diagnostics(pubs)[-1]
    assert final.level == 1 and "stamp step 2 ms, sample_rate expects 1 ms" in final.message


def test_lost_messages_are_not_taken_for_another_rate() -> None:
    """Every 10th sample lost: the gaps all have the 2 ms step, but regular steps lie between
    them, so this is loss (counted), not a publisher at 500 Hz."""
    steps = simulate({"linear": True, "duration": 6.0})
    kept = [s for k, s in enumerate(steps) if k % 10 != 5]
    pubs = feed(IdentifierNode({}), in_order(kept))
    assert not _diagnostics(pubs, "RATE_MISMATCH")
    assert "stamp step" not in _diagnostics(pubs)[-1].message


def test_topics_whose_stamps_stop_matching_are_named_and_the_final_report_says_so() -> None:
    """joint_states jumps 10 s ahead at 3 s, link_states does not: 75 % of the messages went
    unpaired with no diagnostic, and the final one said OK."""
    steps = simulate({"linear": True, "duration": 12.0})
    msgs = []
    for joint, link, _, _ in steps:
        if joint.stamp_ns >= 3_000_000_000:
            joint = dataclasses.replace(joint, stamp_ns=joint.stamp_ns + 10_000_000_000)
        msgs += [(TOPIC_JOINT_STATES, joint), (TOPIC_LINK_STATES, link)]
    node = IdentifierNode({})
    pubs = feed(node, msgs)
    (warn, *_) = _diagnostics(pubs, "UNPAIRED")
    assert warn.level == 1 and "never arrived" in warn.message and "10 s apart" in warn.message
    final = _diagnostics(pubs)[-1]
    assert final.level == 1 and f"{node.counters.unpaired} of 24000 messages unpaired" in final.message
    assert node.counters.unpaired >= 17000


def test_era_sizes_that_cannot_fit_the_window_stop_the_node_at_start() -> None:
    with pytest.raises(ParameterError, match="identification.era_alpha.*2002 samples do not fit"):
        IdentifierNode({"identification.era_alpha": 1000, "identification.era_beta": 1000})


def test_epoch_stamps_at_4_khz_identify_as_stamps_from_zero():
    """A robot's stamps are wall-clock (1.7e9 s): the identifier turns a window's stamps into
    seconds from its first stamp in integers, so float seconds do not round them (at 4 kHz the
    rounding of epoch seconds, 2.4e-7 s, had failed the uniform-stamp check: every window an
    ERROR)."""
    epoch_ns = 1_700_000_000_123_456_789
    params = {"linear": True, "duration": 4.5, "sample_rate": 4000.0}
    steps = simulate(params)
    shifted = [(dataclasses.replace(j, stamp_ns=j.stamp_ns + epoch_ns),
                dataclasses.replace(k, stamp_ns=k.stamp_ns + epoch_ns), m, i)
               for j, k, m, i in steps]
    nodes = [IdentifierNode({"sample_rate": 4000.0}) for _ in range(2)]
    runs = [estimates(feed(n, in_order(s))) for n, s in zip(nodes, (steps, shifted))]
    assert [len(r) for r in runs] == [1, 1]
    plain, epoch = runs[0][0], runs[1][0]
    assert epoch.stamp_ns == plain.stamp_ns + epoch_ns
    # the estimate states its window in stamp time, not in seconds from its first stamp
    est = nodes[1].last_estimate
    assert est.t_end == epoch.stamp_ns * 1e-9
    assert est.t_end - est.t_start == pytest.approx(1.8 - 1 / 4000.0, abs=1e-6)
    assert rel_err(epoch, (100.0, 200.0)) < 1e-6
    assert (epoch.mass, epoch.izz) == (plain.mass, plain.izz)


def test_diagnostics_are_named_after_the_node_as_diagnostic_updater_names_them(plain_run):
    """/diagnostics is global: two identifiers in /arm1 and /arm2 must not publish one status
    name (diagnostics tools key their entries by it). Named as diagnostic_updater names a
    node's statuses with use_fqn: "<fully qualified node name>: <task>"."""
    from payload_id.nodes.identifier import diagnostic_status_name

    names = {}
    for full in (None, "/arm1/identifier", "/arm2/id2"):
        node = IdentifierNode({}, full_name=full)
        diags = [p.sample for p in feed(node, in_order(plain_run[:3000]))
                 if p.topic == TOPIC_DIAGNOSTICS]
        assert diags and len({d.name for d in diags}) == 1
        names[full] = diags[0].name
    assert names == {None: "/identifier: payload estimate",
                     "/arm1/identifier": "/arm1/identifier: payload estimate",
                     "/arm2/id2": "/arm2/id2: payload estimate"}
    assert diagnostic_status_name("/identifier") == names[None]


def test_a_window_longer_than_the_stream_before_the_first_burst_end_says_so(plain_run):
    """A 2 s window on a stream whose first burst ends 1.8 s after its first sample: the
    window is dropped because the stream began too late, not for a gap or NaN (it had said
    "gap, duplicate, out-of-order or NaN inside it"); a real gap keeps its own reason."""
    node = IdentifierNode({"background": False, "window": 2.0, "hop": 2.0})
    pubs = feed(node, in_order(plain_run[:4000]))
    dropped = [d.message for d in (p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS)
               if dict(d.values).get("status") == "DROPPED"]
    assert len(dropped) == 1 and node.counters.gaps == 0, dropped
    assert "reaches back before the first sample received" in dropped[0], dropped
    assert "gap, duplicate" not in dropped[0]
    # a gap inside the first 2 s: the run was broken, and that is the reason
    node = IdentifierNode({"background": False, "window": 2.0, "hop": 2.0})
    pubs = feed(node, in_order(plain_run[:500] + plain_run[510:4000]))
    dropped = [d.message for d in (p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS)
               if dict(d.values).get("status") == "DROPPED"]
    assert node.counters.gaps == 1 and len(dropped) == 1, dropped
    assert "split during a burst" in dropped[0] and "reaches back" not in dropped[0], dropped
