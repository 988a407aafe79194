"""Fault injection (issue 8): every bad input the identifier can meet, and what the user sees.

Each case injects one fault into a 20 s noise-free simulator run (paper bursts at 0, 5, 10,
15 s; clean windows end at 1.8, 6.8, 11.8, 16.8 s) and checks the documented behaviour twice:
through the identifier's node logic (exact counters) and through a real MCAP file replayed by
:func:`payload_id.bag.replay.replay` (the same node logic behind ``payload-id replay``; real
processes over DDS are in test_fault_processes.py). The rule under test: a fault never yields
an OK estimate from bad data; it is counted, and the reason is in ``/diagnostics``.
The README's "What you see when the input is bad" table lists these cases.
"""
from __future__ import annotations

import ast
import dataclasses
import math
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from optional import needs_extra

from payload_id.nodes.alignment import CLOCK_RESET_MESSAGES
from payload_id.nodes.identifier import IdentifierNode
from payload_id.nodes.samples import (
    TOPIC_DIAGNOSTICS,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_TRUTH,
    TOPIC_TYPES,
    StateSample,
)
from payload_id.nodes.simulator import SimulatorNode

ROOT = Path(__file__).resolve().parent.parent
CLEAN_ENDS = [1.8, 6.8, 11.8, 16.8]
JOINT, LINK = TOPIC_JOINT_STATES, TOPIC_LINK_STATES


def simulate(**params) -> list[tuple[StateSample, StateSample]]:
    sim = SimulatorNode({"linear": True, "duration": 20.0, **params})
    steps = []
    while not sim.done:
        pubs = {p.topic: p.sample for p in sim.step() if p.topic != TOPIC_TRUTH}
        steps.append((pubs[JOINT], pubs[LINK]))
    return steps


def messages(steps) -> list[tuple[str, StateSample]]:
    out = []
    for joint, link in steps:
        out += [(JOINT, joint), (LINK, link)]
    return out


def run_node(msgs, **params):
    node = IdentifierNode({"background": False, **params})
    pubs = []
    for topic, sample in msgs:
        pubs += node.on_state(topic, sample)
    pubs += node.flush()
    return node, pubs


def diagnostics(pubs):
    return [p.sample for p in pubs if p.topic == TOPIC_DIAGNOSTICS]


def published(pubs) -> list:
    return [p.sample for p in pubs if p.topic == TOPIC_ESTIMATE]


def ends(samples) -> list[float]:
    return [round(s.stamp_ns / 1e9, 3) for s in samples]


def exact(est, mass=100.0, inertia=200.0, tol=1e-6) -> bool:
    return abs(est.mass - mass) / mass < tol and abs(est.izz - inertia) / inertia < tol


def status_of(diag) -> str:
    """The status of a diagnostic (a window's OK/WARN/ERROR, DROPPED, ...); "final" for the
    final counters."""
    values = dict(diag.values)
    return "final" if values.get("final") == "true" else values.get("status", "")


def replay_messages(msgs, tmp_path: Path, name: str, reorder_window: int = 2000, **params):
    """Write ``msgs`` to an MCAP bag in arrival order (log time = arrival) and replay it."""
    pytest.importorskip("rosbags")
    from rosbags.typesys import Stores, get_typestore

    from payload_id.bag.replay import replay
    from payload_id.bag.writer import BagWriter
    from payload_id.ros import convert

    ts = get_typestore(Stores.ROS2_HUMBLE)
    family = convert.rosbags_family(ts)
    msgtype = TOPIC_TYPES[JOINT]
    path = tmp_path / name
    with BagWriter(path) as bag:
        for topic in (JOINT, LINK):
            bag.add_topic("/" + topic, msgtype)
        for i, (topic, sample) in enumerate(msgs):
            cdr = bytes(ts.serialize_cdr(convert.to_message(msgtype, sample, family), msgtype))
            bag.write("/" + topic, 1_000_000_000 + 500_000 * i, cdr)
    return path, replay(path, params, params_file=None, reorder_window=reorder_window)


@pytest.fixture(scope="module")
def clean():
    return simulate()


def test_clean_run_reference(clean):
    node, pubs = run_node(messages(clean))
    est = published(pubs)
    assert ends(est) == CLEAN_ENDS and all(exact(e) for e in est)
    assert [d.level for d in diagnostics(pubs)] == [0] * 5


# --- samples ---------------------------------------------------------------------------------


def test_nan_and_inf_bursts_drop_their_windows_only(clean, tmp_path):
    msgs = []
    for k, (joint, link) in enumerate(clean):
        if 6000 <= k < 6050:  # NaN in eta_1 during the 2nd burst
            link = dataclasses.replace(link, position=(math.nan,) + link.position[1:])
        if 11200 <= k < 11210:  # inf torque during the 3rd burst
            joint = dataclasses.replace(joint, effort=(math.inf,))
        if k == 6010:  # a redelivered copy of a NaN message, before its partner: still a copy
            msgs += [(LINK, link), (LINK, link), (JOINT, joint)]
            continue
        msgs += [(JOINT, joint), (LINK, link)]
    node, pubs = run_node(msgs)
    c = node.counters
    assert (c.nonfinite, c.paired, c.dropped_windows, c.windows) == (60, 19940, 2, 2)
    assert c.duplicates == 1
    est = published(pubs)
    assert ends(est) == [1.8, 16.8] and all(exact(e) for e in est)
    dropped = [d for d in diagnostics(pubs) if status_of(d) == "DROPPED"]
    assert len(dropped) == 2 and all(d.level == 1 for d in dropped)
    assert all("the run was split during a burst" in d.message for d in dropped)
    _, res = replay_messages(msgs, tmp_path, "nan")
    assert res.counters["nonfinite"] == 60 and ends(res.estimates) == [1.8, 16.8]


def test_ten_percent_dropped_messages_withhold_every_gapped_window(clean, tmp_path):
    rng = np.random.default_rng(8)
    keep = rng.random((len(clean), 2)) >= 0.10
    msgs = []
    for (joint, link), (kj, kl) in zip(clean, keep):
        msgs += [(JOINT, joint)] * int(kj) + [(LINK, link)] * int(kl)
    node, pubs = run_node(msgs)
    c = node.counters
    both = int(np.sum(keep[:, 0] & keep[:, 1]))
    assert c.paired == both and c.unpaired == int(np.sum(keep[:, 0] ^ keep[:, 1]))
    assert c.received_joint == int(keep[:, 0].sum()) and c.rejected == 0
    first, last = np.flatnonzero(keep[:, 0] & keep[:, 1])[[0, -1]]
    assert c.paired + c.missing_samples == last - first + 1  # every lost stamp accounted for
    # a 1.8 s window needs 1800 consecutive samples; with 19 % of the stamps lost none exists
    assert published(pubs) == [] and c.windows == 0
    diags = diagnostics(pubs)
    assert all(d.level >= 1 for d in diags)
    assert diags[-1].level == 1 and "no identification window completed" in diags[-1].message
    _, res = replay_messages(msgs, tmp_path, "drops")
    assert res.counters["paired"] == both and res.estimates == []


def test_duplicate_stamps_identical_copies_are_ignored_differing_ones_withheld(clean, tmp_path):
    msgs = []
    copies = 0
    for k, (joint, link) in enumerate(clean):
        msgs += [(JOINT, joint), (LINK, link)]
        if k % 7 == 3:  # a redelivered copy of the link message
            msgs.append((LINK, link))
            copies += 1
        if k == 11500:  # a second, different torque for one stamp during the 3rd burst
            msgs.append((JOINT, dataclasses.replace(joint, effort=(joint.effort[0] + 1.0,))))
    node, pubs = run_node(msgs)
    c = node.counters
    assert c.duplicates == copies + 1 and c.splits == 1
    est = published(pubs)
    assert ends(est) == [1.8, 6.8, 16.8] and all(exact(e) for e in est)
    assert c.dropped_windows == 1
    _, res = replay_messages(msgs, tmp_path, "dups")
    assert res.counters["duplicates"] == copies + 1 and ends(res.estimates) == [1.8, 6.8, 16.8]


def test_out_of_order_stamps_are_discarded_live_and_sorted_by_replay(clean, tmp_path):
    msgs = messages(clean)
    for k in (6000, 6400):  # joint k+1 overtakes joint k (both in the 2nd burst)
        i = 2 * k
        msgs[i], msgs[i + 1], msgs[i + 2], msgs[i + 3] = msgs[i + 2], msgs[i + 3], msgs[i], \
            msgs[i + 1]
    node, pubs = run_node(msgs)
    c = node.counters
    assert (c.out_of_order, c.dropped_windows) == (4, 1)
    assert ends(published(pubs)) == [1.8, 11.8, 16.8]
    # replay feeds in header-stamp order (bounded reorder buffer): nothing is lost
    _, res = replay_messages(msgs, tmp_path, "ooo")
    assert res.counters["out_of_order"] == 0 and ends(res.estimates) == CLEAN_ENDS
    assert all(abs(w.mass - 100.0) < 1e-4 and abs(w.inertia - 200.0) < 2e-4
               for w in res.estimates)


def test_clock_jump_backwards_starts_a_new_timeline(clean, tmp_path):
    restart = simulate(duration=8.0)  # a restarted simulator: stamps from 0 again
    msgs = messages(clean[:12500]) + messages(restart)
    node, pubs = run_node(msgs)
    c = node.counters
    assert c.clock_resets == 1 and c.out_of_order == 0
    est = published(pubs)
    assert ends(est) == [1.8, 6.8, 11.8, 1.8, 6.8] and all(exact(e) for e in est)
    reset = [d for d in diagnostics(pubs) if status_of(d) == "CLOCK_RESET"]
    assert len(reset) == 1 and reset[0].level == 1 and "clock jumped back" in reset[0].message
    # the messages held back to recognise the jump are not lost
    assert c.paired == 12500 + 8000
    _, res = replay_messages(msgs, tmp_path, "jump", reorder_window=1)
    assert res.counters["clock_resets"] == 1
    # a single stale message is not a clock jump: discarded as out of order
    stale = messages(clean[:3000]) + [(JOINT, clean[10][0])] * (CLOCK_RESET_MESSAGES - 1) \
        + messages(clean[3000:])
    node, pubs = run_node(stale)
    assert node.counters.clock_resets == 0
    assert node.counters.out_of_order == CLOCK_RESET_MESSAGES - 1
    assert ends(published(pubs)) == CLEAN_ENDS


def test_wrong_channel_count_or_names_are_rejected_with_the_reason(clean, tmp_path):
    msgs = []
    for k, (joint, link) in enumerate(clean):
        if 5500 <= k < 5600:  # link_states with one entry (of two) during the 2nd burst
            link = StateSample(link.stamp_ns, link.names[:1], link.position[:1],
                               link.velocity[:1])
        if k == 15500:  # a joint message for another joint
            joint = dataclasses.replace(joint, names=("joint_2",))
        msgs += [(JOINT, joint), (LINK, link)]
    node, pubs = run_node(msgs)
    c = node.counters
    assert (c.rejected, c.unpaired) == (101, 101)
    assert ends(published(pubs)) == [1.8, 11.8]
    rejected = [d for d in diagnostics(pubs) if status_of(d) == "REJECTED"]
    assert [d.level for d in rejected] == [2, 2]  # first, then at most once per hop
    assert "link_states has 1 entries ['eta_1']" in rejected[0].message
    assert "sensors.names" in rejected[0].message
    assert "joint_states names ['joint_2']" in rejected[1].message
    _, res = replay_messages(msgs, tmp_path, "names")
    assert res.counters["rejected"] == 101 and ends(res.estimates) == [1.8, 11.8]


def test_identifier_configured_for_other_sensors_rejects_everything(clean):
    strain = {"sensors.names": ["theta", "theta_dot", "strain_1"],
              "sensors.kinds": ["encoder", "gyro", "strain"],
              "sensors.positions": [0.0, 0.0, 0.1], "sensors.modes": [0, 0, 0]}
    node, pubs = run_node(messages(clean), **strain)
    c = node.counters
    assert (c.rejected, c.paired, c.windows) == (20000, 0, 0)
    diags = diagnostics(pubs)
    assert published(pubs) == [] and diags[0].level == 2
    assert len([d for d in diags if status_of(d) == "REJECTED"]) == 12  # one per 1.8 s hop


def _channel(steps, name: str, fn):
    """Apply fn(values (K,)) -> values to one link position channel of every step."""
    i = ("eta_1", "eta_2").index(name)
    values = np.array([link.position[i] for _, link in steps])
    new = fn(values)
    out = []
    for (joint, link), v in zip(steps, new):
        pos = list(link.position)
        pos[i] = float(v)
        out.append((joint, dataclasses.replace(link, position=tuple(pos))))
    return out


def test_dead_channel_is_an_error_in_every_window(clean, tmp_path):
    msgs = messages(_channel(clean, "eta_2", lambda v: np.full_like(v, 1e-4)))
    node, pubs = run_node(msgs)
    c = node.counters
    assert (c.windows, c.errors, c.estimates) == (4, 4, 0) and published(pubs) == []
    errs = [d for d in diagnostics(pubs) if status_of(d) == "ERROR"]
    assert len(errs) == 4 and all("dead (constant) channel(s) ['eta_2']" in d.message
                                  for d in errs)
    _, res = replay_messages(msgs, tmp_path, "dead")
    assert [w.status for w in res.windows] == ["ERROR"] * 4 and res.estimates == []


@pytest.mark.parametrize("method", ["modal", "ml"])
def test_one_sample_spike_is_a_warn_naming_channel_and_time(clean, method, tmp_path):
    """A glitch of half the channel's range in one eta_1 sample of the 2nd burst: that
    window is WARN with the channel and the sample (modal, ml and frequency;
    test_outliers.py has the last), the rest stay OK, every estimate exact."""
    def spike(v):
        v = v.copy()
        v[6400] += 0.5 * np.max(np.abs(v))
        return v

    msgs = messages(_channel(clean, "eta_1", spike))
    params = {"identification.method": method}
    node, pubs = run_node(msgs, **params)
    est = published(pubs)
    assert ends(est) == CLEAN_ENDS and node.counters.errors == 0
    windows = [d for d in diagnostics(pubs) if status_of(d) != "final"]
    assert [status_of(d) for d in windows] == ["OK", "WARN", "OK", "OK"]
    assert "outlying samples" in windows[1].message
    # the window's 1800 samples end at 6.8 s: sample 6400 of the run is its sample 1399
    assert "): eta_1: " in windows[1].message
    assert "sample 1399 (1.399 s into the window" in windows[1].message
    share = re.search(r"they carry ([0-9.]+) % of its residual energy", windows[1].message)
    assert share and float(share.group(1)) > 90  # noise-free: the spike is all the residual
    # the numbers are diagnostic values too (for a plot of the data quality)
    counts = [int(dict(d.values)["outlier_samples"]) for d in windows]
    assert counts[0] == counts[2] == counts[3] == 0 and counts[1] >= 1
    assert float(dict(windows[1].values)["outlier_energy_share"]) > 0.9
    assert all(exact(e) for e in est)
    _, res = replay_messages(msgs, tmp_path, "spike", **params)
    assert [w.status for w in res.windows] == ["OK", "WARN", "OK", "OK"]
    assert any(r.startswith("outlying samples") for r in res.windows[1].reasons)


@pytest.mark.parametrize("method", ["paper", "modal", "ml", "frequency"])
def test_saturated_channel_is_an_error(clean, method, tmp_path):
    def clip(v):
        limit = 0.5 * np.max(np.abs(v))
        return np.clip(v, -limit, limit)

    msgs = messages(_channel(clean, "eta_1", clip))
    node, pubs = run_node(msgs, **{"identification.method": method})
    c = node.counters
    assert (c.windows, c.errors, c.estimates) == (4, 4, 0) and published(pubs) == []
    errs = [d for d in diagnostics(pubs) if status_of(d) == "ERROR"]
    assert len(errs) == 4 and all("saturated (clipped) channel(s): eta_1" in d.message for d in errs)
    if method == "paper":
        _, res = replay_messages(msgs, tmp_path, "clipped")
        assert [w.status for w in res.windows] == ["ERROR"] * 4 and res.estimates == []
        assert all("saturated" in w.reasons[0] for w in res.windows)


def test_quantised_encoder_is_not_saturation(clean):
    """A 1e-5 rad encoder (about 2e4 counts over the motion) plateaus at its peaks for a few
    samples: below the saturation limit, the estimates stay OK (quantisation noise only)."""
    q = 1e-5
    steps = [(dataclasses.replace(j, position=(round(j.position[0] / q) * q,)), link)
             for j, link in clean]
    node, pubs = run_node(messages(steps), **{"identification.method": "modal"})
    assert node.counters.errors == 0 and ends(published(pubs)) == CLEAN_ENDS


def test_no_excitation(tmp_path):
    quiet = simulate(**{"excitation.amplitude": 0.0})
    node, pubs = run_node(messages(quiet))  # burst_end: no burst ever starts
    c = node.counters
    assert (c.windows, c.no_excitation) == (0, 1) and published(pubs) == []
    warn = [d for d in diagnostics(pubs) if status_of(d) == "NO_EXCITATION"]
    assert len(warn) == 1 and warn[0].level == 1
    assert "no excitation: |torque| has stayed at or below burst_threshold" in warn[0].message
    node, pubs = run_node(messages(quiet), trigger="hop")  # hop: every window is an ERROR
    assert node.counters.windows == 11 and node.counters.errors == 11
    assert all("no excitation: the torque is zero" in d.message
               for d in diagnostics(pubs) if d.level == 2)
    assert published(pubs) == []
    _, res = replay_messages(messages(quiet), tmp_path, "quiet")
    assert res.windows == [] and res.counters["no_excitation"] == 1


def _with_absolute_noise(steps, reference, level=0.05, seed=1):
    """Add Gaussian noise of ``level`` x the RMS of the ``reference`` run's channels."""
    ref_j = np.array([[j.position[0], j.velocity[0]] for j, _ in reference])
    sd_j = level * ref_j.std(axis=0)
    sd_p = level * np.sqrt(np.mean(np.array([lk.position for _, lk in reference]) ** 2, 0))
    sd_v = level * np.sqrt(np.mean(np.array([lk.velocity for _, lk in reference]) ** 2, 0))
    rng = np.random.default_rng(seed)
    out = []
    for j, lk in steps:
        out.append((
            dataclasses.replace(j, position=(j.position[0] + rng.normal() * sd_j[0],),
                                velocity=(j.velocity[0] + rng.normal() * sd_j[1],)),
            dataclasses.replace(lk, position=tuple(np.add(lk.position, rng.normal(size=2) * sd_p)),
                                velocity=tuple(np.add(lk.velocity, rng.normal(size=2) * sd_v)))))
    return out


@pytest.mark.parametrize("method", ["modal", "ml", "frequency"])
def test_weak_excitation_is_flagged_or_withheld_never_ok(clean, method, tmp_path):
    """The sensors' noise stays that of the nominal run (5 % of its RMS) while the torque is
    100x (uncertain: WARN) or 1000x (uninformative: ERROR, withheld) weaker."""
    reference = clean[:7000]
    for amplitude, level in ((0.5, 1), (0.05, 2)):
        weak = simulate(duration=7.0, **{"excitation.amplitude": amplitude})
        node, pubs = run_node(messages(_with_absolute_noise(weak, reference)),
                              **{"identification.method": method})
        est_diags = [d for d in diagnostics(pubs) if status_of(d) in ("OK", "WARN", "ERROR")]
        assert est_diags and all(d.level >= level for d in est_diags), \
            [(d.level, d.message) for d in est_diags]
        assert all("excitation too weak for the window" in d.message for d in est_diags), \
            [d.message for d in est_diags]
        if level == 2:
            assert published(pubs) == []
            _, res = replay_messages(messages(_with_absolute_noise(weak, reference)), tmp_path,
                                     f"weak_{method}", **{"identification.method": method})
            assert res.windows and res.estimates == []
            assert all(w.status == "ERROR" and "excitation too weak" in "; ".join(w.reasons)
                       for w in res.windows)
        else:
            # WARN estimates are published, ERROR ones withheld: the frequency method, which
            # needs two modes, may find only one here, and the modal stage (ml starts from it)
            # withholds a window where mode 1 is not seen above the noise (seed 1: the first
            # window, chi-square 40 on 12 dof where noise alone reaches 47 with probability
            # 1e-3 somewhere in the band)
            warned = sum(d.level == 1 for d in est_diags)
            assert len(published(pubs)) == warned
            assert method == "frequency" or (warned >= 1 and len(est_diags) - warned <= 1)
            assert all(method == "frequency" or "not seen above the noise" in d.message
                       for d in est_diags if d.level == 2), [d.message for d in est_diags]
            node, pubs = run_node(messages(_with_absolute_noise(weak, reference)),
                                  **{"identification.method": method, "publish_warn": False})
            assert published(pubs) == [] and node.counters.warnings == warned


# --- bags --------------------------------------------------------------------------------------


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "payload_id.cli", *args], capture_output=True,
                          text=True, timeout=300, cwd=ROOT)


@pytest.fixture(scope="module")
def good_bag(clean, tmp_path_factory):
    path, res = replay_messages(messages(clean[:7000]), tmp_path_factory.mktemp("bag"), "good")
    assert ends(res.estimates) == [1.8, 6.8]
    return path


def _mcap(bag: Path) -> Path:
    return next(bag.glob("*.mcap"))


def test_bag_faults_through_the_replay_command(good_bag, tmp_path):
    import shutil

    from payload_id.bag.writer import BagWriter

    data = _mcap(good_bag).read_bytes()
    # truncated: the readable prefix replays, with a warning, exit 0
    trunc = tmp_path / "truncated.mcap"
    trunc.write_bytes(data[: int(len(data) * 0.6)])
    r = _cli("replay", str(trunc))
    assert r.returncode == 0, r.stderr
    assert "1.800" in r.stdout and "6.800" not in r.stdout
    assert "truncated" in (r.stderr + r.stdout).lower()
    # corrupt chunk: bytes in the middle of the first chunk flipped (its CRC no longer
    # matches): the other chunks replay, with a warning that says what was lost
    from mcap.reader import make_reader

    with _mcap(good_bag).open("rb") as fh:
        chunks = make_reader(fh).get_summary().chunk_indexes
    assert len(chunks) >= 2
    bad = bytearray(data)
    mid = chunks[0].chunk_start_offset + chunks[0].chunk_length // 2
    bad[mid: mid + 4] = bytes(b ^ 0xFF for b in bad[mid: mid + 4])
    corrupt = tmp_path / "corrupt.mcap"
    corrupt.write_bytes(bytes(bad))
    r = _cli("replay", str(corrupt))
    assert r.returncode == 0, r.stderr
    assert "warning" in r.stderr.lower() and ("lost" in r.stderr or "skipp" in r.stderr)
    # wrong message types on the measurement topics: exit 2, the type named
    wrong = tmp_path / "wrong_types"
    with BagWriter(wrong) as bag:
        bag.add_topic("/joint_states", "std_msgs/msg/String")
        bag.add_topic("/link_states", "std_msgs/msg/String")
        bag.write("/joint_states", 1, b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00")
    r = _cli("replay", str(wrong))
    assert r.returncode == 2 and "std_msgs/msg/String" in r.stderr
    assert "sensor_msgs/msg/JointState" in r.stderr
    # empty bag (topics, no message): exit 2, says so
    empty = tmp_path / "empty"
    with BagWriter(empty) as bag:
        bag.add_topic("/joint_states", TOPIC_TYPES[JOINT])
        bag.add_topic("/link_states", TOPIC_TYPES[JOINT])
    r = _cli("replay", str(empty))
    assert r.returncode == 2 and "no readable message" in r.stderr, r.stderr
    # not a bag at all
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"not a bag" * 100)
    r = _cli("replay", str(junk))
    assert r.returncode == 2 and "not" in r.stderr.lower()
    shutil.rmtree(wrong)


# --- safety of inputs --------------------------------------------------------------------------

_UNSAFE_CALLS = {("yaml", "load"), ("yaml", "unsafe_load"), ("yaml", "full_load"),
                 ("pickle", "load"), ("pickle", "loads"), ("marshal", "loads"),
                 ("numpy", "load"), ("np", "load")}


def test_no_pickle_eval_or_unsafe_yaml_in_the_package():
    found = []
    for path in sorted((ROOT / "payload_id").rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", "") or ""]
                if any(n.split(".")[0] in ("pickle", "marshal", "shelve", "dill") for n in names):
                    found.append(f"{path}:{node.lineno} imports {names}")
            if isinstance(node, ast.Call):
                f = node.func
                if isinstance(f, ast.Name) and f.id in ("eval", "exec", "compile", "__import__"):
                    found.append(f"{path}:{node.lineno} calls {f.id}")
                if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) \
                        and (f.value.id, f.attr) in _UNSAFE_CALLS:
                    allow = any(k.arg == "allow_pickle" and isinstance(k.value, ast.Constant)
                                and k.value.value is False for k in node.keywords)
                    if not allow:
                        found.append(f"{path}:{node.lineno} calls {f.value.id}.{f.attr}")
    assert found == []


@needs_extra("dds")
def test_shipped_dds_config_is_loopback_only():
    from payload_id.ros.dds.runtime import LOOPBACK_CONFIG

    ns = {"c": "https://cdds.io/config"}
    root = ET.parse(LOOPBACK_CONFIG).getroot()
    ifaces = root.findall(".//c:Interfaces/c:NetworkInterface", ns)
    assert [i.get("address") for i in ifaces] == ["127.0.0.1"]
    assert all(i.get("multicast") == "false" for i in ifaces)
    assert root.find(".//c:General/c:AllowMulticast", ns).text == "false"
    peers = root.findall(".//c:Discovery/c:Peers/c:Peer", ns)
    assert [p.get("Address") for p in peers] == ["127.0.0.1"]


#: the attributes CycloneDDS 0.10 (what ROS 2 Humble's rmw_cyclonedds_cpp links) accepts on the
#: elements of the shipped config (eclipse-cyclonedds/cyclonedds releases/0.10.x,
#: src/core/ddsi/include/dds/ddsi/ddsi_cfgelems.h); every other element there takes none
#: (Peers among them), and 0.10 rejects the whole configuration for an unknown attribute
CYCLONEDDS_010_ATTRIBUTES = {
    "Domain": {"Id"},
    "NetworkInterface": {"autodetermine", "name", "address", "priority", "prefer_multicast",
                         "presence_required", "multicast"},
    "Peer": {"Address"},
    "HeartbeatInterval": {"min", "minsched", "max"},
}


@needs_extra("dds")
def test_shipped_dds_config_parses_in_cyclonedds_0_10():
    # ROS 2 processes given it as CYCLONEDDS_URI (--loopback on rclpy, the demo's advice for
    # `ros2 topic echo`) parse it with CycloneDDS 0.10: NetworkInterface/@allow_multicast and
    # Peers/@AddLocalhost (11 only) had made it invalid there, and the node failed to start
    from payload_id.ros.dds.runtime import LOOPBACK_CONFIG

    bad = []
    for el in ET.parse(LOOPBACK_CONFIG).getroot().iter():
        tag = el.tag.split("}")[-1]
        extra = set(el.attrib) - CYCLONEDDS_010_ATTRIBUTES.get(tag, set())
        if extra:
            bad.append((tag, sorted(extra)))
    assert bad == []


# --- configuration -----------------------------------------------------------------------------


def test_simulator_and_identifier_sensor_sets_that_differ_refuse_to_start(tmp_path):
    params = tmp_path / "mismatch.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    sample_rate: 1000.0\n"
        "/**/simulator:\n  ros__parameters:\n    linear: true\n"
        "/**/identifier:\n  ros__parameters:\n    sensors:\n"
        "      names: [theta, theta_dot, strain_1]\n      kinds: [encoder, gyro, strain]\n"
        "      positions: [0.0, 0.0, 0.1]\n      modes: [0, 0, 0]\n")
    for role in ("simulator", "identifier"):
        # as `ros2 run`, and as `ros2 launch` starts it (node name remapped, in a namespace)
        for extra in ([], ["-r", f"__node:={role}", "-r", "__ns:=/arm1"]):
            r = subprocess.run([sys.executable, "-m", "payload_id.ros.executables", role,
                                "--dds", "--loopback", "--ros-args", *extra, "--params-file",
                                str(params)],
                               capture_output=True, text=True, timeout=60, cwd=ROOT)
            assert r.returncode == 2, (role, extra, r.stderr)
            assert "parameter 'sensors.names'" in r.stderr and "strain_1" in r.stderr
    # the same file with matching sections (the shipped one) passes the check
    from payload_id.config import check_sensor_consistency, find_msg_config, load_params_file

    shipped = find_msg_config("paper_strain_gauges.yaml")
    check_sensor_consistency(load_params_file(shipped, "simulator"),
                             load_params_file(shipped, "identifier"))
