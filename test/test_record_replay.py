"""Recording (``payload-id record``) and offline replay (``payload-id replay``) of rosbag2 bags.

The round trip runs real processes over the built-in DDS runtime (loopback only, random
ROS_DOMAIN_ID in [100, 200], every wait bounded): simulator + identifier + two recorders; one
recorder is stopped with SIGINT, the other killed with SIGKILL mid-run. The replay of the first
bag must give exactly what the live identifier published into it. The bad-bag cases use small
bags written in process from the simulator node's own samples.
"""
from __future__ import annotations

import dataclasses
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from optional import require_extra  # noqa: E402

require_extra("bag")

from mcap.reader import make_reader  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.rosbag2 import StoragePlugin, Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from processes import (  # noqa: E402
    PARAMS_FULL,
    ROOT,
    ProcessGroup,
    dds_env,
    domain_in_this_process,
    node_cmd,
    random_domain,
    record_cmd,
    stop,
    wait_until,
)
from sqlite_bags import mcap_bag_as_db3  # noqa: E402

from payload_id import cli  # noqa: E402
from payload_id.bag.reader import BagWarning, open_bag  # noqa: E402
from payload_id.bag.recorder import SUITE_TOPICS, resolve_suite_topics  # noqa: E402
from payload_id.bag.replay import decode_joint_state, identifier_params, replay  # noqa: E402
from payload_id.bag.writer import BagError, BagWriter  # noqa: E402
from payload_id.config import find_msg_config, load_params_file  # noqa: E402
from payload_id.nodes.identifier import IdentifierNode  # noqa: E402
from payload_id.nodes.samples import TOPIC_QOS, TOPIC_TYPES, StateSample  # noqa: E402
from payload_id.nodes.simulator import SimulatorNode  # noqa: E402
from payload_id.ros import convert  # noqa: E402

PARAMS_FILE = PARAMS_FULL
TS = get_typestore(Stores.ROS2_HUMBLE)
FAMILY = convert.rosbags_family(TS)
JS = "sensor_msgs/msg/JointState"
SIM_SECONDS, CHANGE_AT = 12.0, 6.0
LIVE_IDENTIFIER = {"identification.method": "modal"}  # also given to the live node with -p
KILL_AT_NS = 5_000_000_000  # SIGKILL the second recorder at this simulation time
RUN_DEADLINE_S = 75.0


# -- helpers -----------------------------------------------------------------------------------
def _rel(a: float, b: float) -> float:
    return 0.0 if a == b else abs(a - b) / max(abs(a), abs(b))


def _anyreader(path: Path) -> dict[str, list]:
    """topic -> [(log time, decoded message)] read with rosbags' AnyReader."""
    out: dict[str, list] = {}
    with AnyReader([path], default_typestore=TS) as reader:
        for conn, t, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t, reader.deserialize(raw, conn.msgtype)))
    return out


# -- the live run ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def live(tmp_path_factory: pytest.TempPathFactory) -> dict:
    from payload_id.ros.dds.runtime import DdsRuntime

    pytest.importorskip("cyclonedds", reason="cyclonedds is not importable")
    tmp = tmp_path_factory.mktemp("live")
    env = dds_env(random_domain(100, 200))
    p_args = [f"{k}:={v}" for k, v in LIVE_IDENTIFIER.items()]
    truth_stamps: list[int] = []  # simulation time seen on payload/truth [ns]
    monitor = None
    t_start = time.monotonic()
    with domain_in_this_process(env), ProcessGroup(env, tmp) as procs:
        try:
            procs.start("rec", record_cmd(tmp / "live"))
            procs.start("killed", record_cmd(tmp / "killed", "--version", "9"))
            procs.start("ident", node_cmd("identifier", [a for kv in p_args
                                                         for a in ("-p", kv)], PARAMS_FILE))
            procs.start("sim", node_cmd("simulator", [
                "-p", "linear:=true", "-p", f"duration:={SIM_SECONDS}",
                "-p", "real_time_factor:=5.0", "-p", f"payload.change_time:={CHANGE_AT}",
                "-p", "noise_level:=0.05", "-p", "seed:=3",
                "-p", "wait_for_subscribers:=3"], PARAMS_FILE))  # identifier + 2 recorders
            monitor = DdsRuntime("test_monitor", loopback=True)
            monitor.create_subscription("payload/truth", TOPIC_TYPES["payload/truth"],
                                        lambda t: truth_stamps.append(t.stamp_ns))
            killed_at = None

            def spin() -> None:
                nonlocal killed_at
                monitor.spin_once(0.05)
                if killed_at is None and truth_stamps and truth_stamps[-1] >= KILL_AT_NS:
                    procs["killed"].send_signal(signal.SIGKILL)  # mid-run: open chunk lost
                    procs["killed"].wait(timeout=5)
                    killed_at = truth_stamps[-1]

            wait_until(lambda: procs["sim"].poll() is not None, RUN_DEADLINE_S,
                       "the simulator to finish", alive=[procs["rec"], procs["ident"]],
                       spin=spin)
            sim_rc = procs["sim"].wait(timeout=5)
            time.sleep(1.0)  # the last samples reach the identifier
            ident_rc = stop(procs["ident"], signal.SIGINT)
            time.sleep(1.0)  # the final diagnostics reach the recorder
            rec_rc = stop(procs["rec"], signal.SIGINT)
        finally:
            if monitor is not None:
                monitor.close()
    return {"tmp": tmp, "bag": tmp / "live", "killed": tmp / "killed", "sim_rc": sim_rc,
            "ident_rc": ident_rc, "rec_rc": rec_rc, "killed_rc": procs["killed"].returncode,
            "env": env, "wall_s": time.monotonic() - t_start, "killed_at": killed_at,
            "rec_out": procs["rec"].out_text(), "sim_err": procs["sim"].err_text()}


def test_live_round_trip_replay_equals_live_estimates(live: dict) -> None:
    bag = live["bag"]
    assert (live["sim_rc"], live["ident_rc"], live["rec_rc"]) == (0, 0, 0), live
    out = live["rec_out"]
    assert "stopped (SIGINT)" in out and "/joint_states" in out, out
    steps = int(SIM_SECONDS * 1000)
    assert f"stopped after {steps} steps" in live["sim_err"]

    recorded = _anyreader(bag)  # independent reader: rosbags' AnyReader
    assert len(recorded["/joint_states"]) == len(recorded["/link_states"]) == steps
    live_est = [(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.inertia.m,
                 m.inertia.izz) for _, m in recorded["/payload/estimate"]]
    live_cov = [np.asarray(m.data) for _, m in recorded["/payload/covariance"]]
    assert [round(s * 1e-9, 3) for s, _, _ in live_est] == [1.8, 6.8, 11.8], live_est
    assert len(live_cov) == len(live_est)
    final = [dict((kv.key, kv.value) for kv in st.values)
             for _, arr in recorded["/diagnostics"] for st in arr.status
             if any(kv.key == "final" for kv in st.values)]
    assert final and int(final[-1]["received_joint"]) == steps, final

    # replay through the CLI in a fresh process (same BLAS threading as the live node)
    js = live["tmp"] / "replay.json"
    cmd = [sys.executable, "-m", "payload_id.cli", "replay", str(bag), "--params-file",
           str(PARAMS_FILE), "--json", str(js), "--ros-args"]
    for k, v in LIVE_IDENTIFIER.items():
        cmd += ["-p", f"{k}:={v}"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, env=live["env"], cwd=str(ROOT), capture_output=True, text=True,
                          timeout=60)
    cli_s = time.monotonic() - t0
    assert proc.returncode == 0, proc.stderr
    assert "EQUAL" in proc.stdout, proc.stdout
    doc = json.loads(js.read_text())
    windows = [w for w in doc["windows"] if w["status"] != "ERROR"]
    assert [w["stamp_ns"] for w in windows] == [s for s, _, _ in live_est]  # same windows
    worst = 0.0
    for w, (stamp, m, izz), cov in zip(windows, live_est, live_cov):
        worst = max(worst, _rel(w["mass"], m), _rel(w["inertia"], izz),
                    *(_rel(a, b) for a, b in zip(np.ravel(w["covariance"]), cov)))
    assert worst <= 1e-12, worst
    assert doc["live"]["equal"] and doc["live"]["matched"] == 3
    assert doc["counters"]["paired"] == steps and doc["counters"]["rejected"] == 0
    # the change at 6 s: the window ending at 11.8 s sees the new payload (5 % noise, modal)
    last = windows[-1]
    assert abs(last["mass"] / 150 - 1) < 0.02 and abs(last["inertia"] / 300 - 1) < 0.02, last
    assert all(len(w["eigenvalues"]) >= 2 and w["sd_mass"] > 0 for w in windows)

    # the Python API in this process gives the same (and says so)
    res = replay(bag, LIVE_IDENTIFIER, params_file=PARAMS_FILE)
    cmp = res.compare_live()
    assert cmp is not None and cmp.equal(1e-12), cmp
    # the live identifier stated its numerical stack; this process has the same one
    assert dict(cmp.live_stack).keys() == {"python", "numpy", "scipy", "blas", "payload_id"}
    assert cmp.live_stack == cmp.replay_stack and not cmp.stack_differences()
    assert [w.stamp_ns for w in res.estimates] == [w["stamp_ns"] for w in windows]
    print(f"\nlive run {live['wall_s']:.1f} s wall; CLI replay {cli_s:.2f} s incl. start-up; "
          f"API replay {res.wall_s:.3f} s ({res.speed:.1f}x real time, "
          f"{res.messages_per_s:.0f} msg/s); max rel diff live/replay {worst:.2g} / "
          f"{cmp.max_rel_diff:.2g}")


def test_replay_with_another_method_names_the_live_one(live: dict) -> None:
    # the live window diagnostics name their method, so a replay with another one says which
    # to use instead of guessing at "other parameters"
    res = replay(live["bag"], {"identification.method": "ml"}, params_file=PARAMS_FILE)
    assert res.live_methods == {"modal"}
    cmp = res.compare_live()
    assert cmp is not None and not cmp.equal() and cmp.live_methods == ("modal",)
    assert "the live identifier ran method modal, this replay ml: replay with --method modal" \
        in cmp.summary(), cmp.summary()


def test_live_bag_metadata_and_third_party_readers(live: dict) -> None:
    bag = live["bag"]
    info = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 8 and info["storage_identifier"] == "mcap"
    listed = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    expected = {fq: (rel, msgtype) for rel, fq, msgtype in resolve_suite_topics(None)}
    assert set(listed) == set(expected) == {"/joint_states", "/link_states", "/payload/truth",
                                            "/payload/estimate", "/payload/covariance",
                                            "/payload/eigenvalues", "/diagnostics"}
    recorded = _anyreader(bag)
    for name, item in listed.items():
        rel, msgtype = expected[name]
        meta = item["topic_metadata"]
        assert meta["type"] == msgtype and meta["serialization_format"] == "cdr"
        assert item["message_count"] == len(recorded.get(name, [])) > 0, name
        qos = yaml.safe_load(meta["offered_qos_profiles"])
        reliability, depth, durability = TOPIC_QOS[rel]
        assert qos[0]["reliability"] == 1 and qos[0]["depth"] == depth  # 1 = reliable
        assert qos[0]["durability"] == (1 if durability == "transient_local" else 2), name
    with (bag / "live.mcap").open("rb") as fh:
        reader = make_reader(fh)
        counts: dict[str, int] = {}
        for _schema, channel, message in reader.iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            assert message.data[:2] == b"\x00\x01"  # raw little-endian CDR as received
    assert counts == {k: v["message_count"] for k, v in listed.items()}
    # log time is the receive time (wall clock), header stamps stay simulation time
    t_log, js = recorded["/joint_states"][0]
    assert abs(t_log * 1e-9 - time.time()) < 600
    assert js.header.stamp.sec < 100


def test_sigkill_recorder_prefix_replays_with_warning(live: dict) -> None:
    assert live["killed_rc"] == -signal.SIGKILL and live["killed_at"] is not None
    bag = live["killed"]
    assert not (bag / "metadata.yaml").exists()  # killed before it could finalize
    with pytest.warns(BagWarning, match="no metadata.yaml|truncated"):
        res = replay(bag, LIVE_IDENTIFIER, params_file=PARAMS_FILE)
    assert not res.read_report.complete and res.read_report.problems
    n = res.counters["received_joint"]
    assert 1850 < n < SIM_SECONDS * 1000, n
    # what it holds replays exactly as live: the windows present equal the full bag's
    full = replay(live["bag"], LIVE_IDENTIFIER, params_file=PARAMS_FILE)
    by_stamp = {w.stamp_ns: w for w in full.windows}
    assert res.windows and res.windows[0].stamp_ns == 1_800_000_000
    for w in res.windows:
        assert w.mass == by_stamp[w.stamp_ns].mass and w.inertia == by_stamp[w.stamp_ns].inertia
    # the CLI says so on stderr and still exits 0
    proc = subprocess.run([sys.executable, "-m", "payload_id.cli", "replay", str(bag),
                           "--method", "modal", "--quiet"], env=live["env"], cwd=str(ROOT),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert "warning:" in proc.stderr and "read only in part" in proc.stderr, proc.stderr
    print(f"\nSIGKILL at simulation time {live['killed_at'] * 1e-9:.2f} s: "
          f"{n} of {SIM_SECONDS * 1000:.0f} joint_states readable, {len(res.windows)} window(s); "
          f"{res.read_report.summary().splitlines()[0]}")


def test_recorder_sigterm_without_publishers_finalizes_empty_bag(tmp_path: Path) -> None:
    with ProcessGroup(dds_env(random_domain(100, 200)), tmp_path / "logs") as procs:
        proc = procs.start("rec", record_cmd(tmp_path / "b", "--namespace", "/arm",
                                             "--topics", "joint_states", "/diagnostics"))
        wait_until(lambda: "recording" in proc.out_text(), 30, "the recorder to start",
                   alive=[proc], poll_s=0.1)
        assert stop(proc, signal.SIGTERM) == 0
    text = proc.out_text()
    assert "stopped (SIGTERM)" in text and "/arm/joint_states" in text, text
    info = yaml.safe_load((tmp_path / "b" / "metadata.yaml").read_text())
    topics = {t["topic_metadata"]["name"]: t["message_count"]
              for t in info["rosbag2_bagfile_information"]["topics_with_message_count"]}
    assert topics == {"/arm/joint_states": 0, "/diagnostics": 0}


def test_record_command_errors(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    (tmp_path / "exists").mkdir()
    assert cli.main(["record", str(tmp_path / "exists")]) == 2
    assert "exists already" in capsys.readouterr().err
    assert cli.main(["record", str(tmp_path / "new"), "--topics", "joint_state"]) == 2
    err = capsys.readouterr().err
    assert "'joint_state' is not a suite topic" in err and "payload/estimate" in err
    assert not (tmp_path / "new").exists()
    assert [fq for _, fq, _ in resolve_suite_topics(None, namespace="/arm")] == [
        "/arm/joint_states", "/arm/link_states", "/arm/payload/truth", "/arm/payload/estimate",
        "/arm/payload/covariance", "/arm/payload/eigenvalues", "/diagnostics"]
    assert len(SUITE_TOPICS) == 7


# -- bags written in process -----------------------------------------------------------------------
SHORT_S = 2.6  # one burst: window ending at 1.8 s


@pytest.fixture(scope="module")
def samples() -> dict:
    """The simulator's measurement samples and, fed in stamp order, the identifier's
    publications (the 'live' results) and windows."""
    p = load_params_file(find_msg_config("paper_full_states.yaml"), "simulator")
    p.update({"linear": True, "duration": SHORT_S, "noise_level": 0.0, "seed": 5})
    sim = SimulatorNode(p)
    meas = []
    while not sim.done:
        meas += [x for x in sim.step() if x.topic in ("joint_states", "link_states")]
    node = IdentifierNode(identifier_params("paper_full_states.yaml"))
    outputs = []
    for x in meas:
        outputs += [(x.sample.stamp_ns, o) for o in node.on_state(x.topic, x.sample)]
    outputs += [(meas[-1].sample.stamp_ns, o) for o in node.flush()]
    assert node.counters.windows == 1
    return {"meas": meas, "outputs": outputs, "estimate": node.last_estimate}


def _cdr(topic: str, sample: object) -> bytes:
    msgtype = TOPIC_TYPES[topic]
    return bytes(TS.serialize_cdr(convert.to_message(msgtype, sample, FAMILY), msgtype))


def write_bag(path: Path, samples: dict, *, namespace: str = "", lag_ns: int = 0,
              topics: tuple[str, ...] = ("joint_states", "link_states"), extra=(),
              results: bool = True, ros2: bool = False) -> Path:
    """A bag of the samples: log time = stamp + 3 ms (link: + ``lag_ns``), so with a lag the
    log-time order differs from the stamp order; ``extra``: (topic, stamp, cdr) added;
    ``results``: the identifier's publications too; ``ros2``: rosbags' own Writer (what a
    rosbag2-like recorder produces), version 9, default storage, no chunk flushing."""
    def name(t: str) -> str:
        return t if t.startswith("/") else (f"{namespace}/{t}" if namespace else f"/{t}")

    rows = []
    for x in samples["meas"]:
        if x.topic in topics:
            lag = lag_ns if x.topic == "link_states" else 0
            rows.append((name(x.topic), x.sample.stamp_ns + 3_000_000 + lag,
                         _cdr(x.topic, x.sample)))
    if results:
        for stamp, o in samples["outputs"]:
            rows.append((name(o.topic), stamp + 4_000_000, _cdr(o.topic, o.sample)))
    rows += [(name(t), s, c) for t, s, c in extra]
    rows.sort(key=lambda r: r[1])
    used = {r[0] for r in rows} | {name(t) for t in topics}
    types = {name(t): m for t, m in TOPIC_TYPES.items()}
    if ros2:
        with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
            conns = {t: w.add_connection(t, types[t], typestore=TS) for t in sorted(used)}
            for t, s, c in rows:
                w.write(conns[t], s, c)
        return path
    with BagWriter(path) as bag:
        for t in sorted(used):
            bag.add_topic(t, types[t])
        for t, s, c in rows:
            bag.write(t, s, c)
    return path


def test_fast_decoder_equals_rosbags_and_conversion_layer(samples: dict) -> None:
    cases = [x.sample for x in samples["meas"][:4]] + [
        StateSample(1, ("a",), (), (), (), ""),
        StateSample(2**31 * 10**9 - 1, ("ab", "c", "defgh"), (1.0, 2.0, 3.0), (), (4.0, 5.0, 6.0),
                    "frame_x"),
        StateSample(123_456_789_012, ("x" * 7,), (float("nan"),), (-0.0,), (1e300,), "fr"),
        StateSample(5, ("é",), (1.5,), (), (), "ü"),
    ]
    cases += [StateSample(7, ("ab",), (1.0,), (2.0,), (), "f"),  # same size and names,
              StateSample(8, ("ab",), (1.0,), (), (3.0,), "f"),  # other arrays filled
              StateSample(9, ("ab",), (), (2.0,), (3.0,), "f")]
    for _ in range(2):  # the second pass decodes with the remembered layouts
        for s in cases:
            cdr = bytes(TS.serialize_cdr(convert.to_message(JS, s, FAMILY), JS))
            fast = decode_joint_state(cdr)
            slow = convert.to_sample(JS, TS.deserialize_cdr(cdr, JS))
            assert fast is not None
            assert repr(fast) == repr(slow)  # repr: NaN compares unequal
    padded = bytes(TS.serialize_cdr(convert.to_message(JS, cases[4], FAMILY), JS)) + b"\0\0"
    for _ in range(2):  # final CDR padding (as some writers send it): same sample
        assert decode_joint_state(padded) == convert.to_sample(JS, TS.deserialize_cdr(padded, JS))
    cdr = bytearray(TS.serialize_cdr(convert.to_message(JS, cases[0], FAMILY), JS))
    cdr[8:12] = (10**9).to_bytes(4, "little")  # nanosec out of range, known layout
    assert decode_joint_state(bytes(cdr)) is None
    # big endian CDR and inconsistent lengths are left to rosbags + conversion layer
    big = bytes(TS.serialize_cdr(convert.to_message(JS, cases[0], FAMILY), JS,
                                 little_endian=False))
    assert decode_joint_state(big) is None
    bad = convert.to_message(JS, cases[5], FAMILY)
    bad.position = np.array([1.0, 2.0])  # 2 positions for 3 names
    assert decode_joint_state(bytes(TS.serialize_cdr(bad, JS))) is None
    assert decode_joint_state(b"\x00\x01\x00\x00" + b"\xff" * 30) is None


def test_replay_uses_header_stamp_order_and_equals_the_node(samples: dict, tmp_path: Path) -> None:
    ref = samples["estimate"]
    # link_states arrive 150 ms (150 samples) late: log-time order != stamp order
    bag = write_bag(tmp_path / "lagged", samples, lag_ns=150_000_000)
    res = replay(bag)
    assert [w.stamp_ns for w in res.windows] == [1_800_000_000]
    w = res.windows[0]
    assert (w.mass, w.inertia) == (ref.mass, ref.inertia)
    assert np.array_equal(w.covariance, ref.covariance)
    assert res.counters["out_of_order"] == res.counters["unpaired"] == 0
    assert res.late == 0 and res.messages == len(samples["meas"])
    cmp = res.compare_live()
    assert cmp is not None and cmp.equal() and cmp.max_rel_diff == 0.0
    assert w.eigenvalues.shape[1] == 5 and w.eigenvalues.shape[0] == len(ref.modes)
    # a reorder window smaller than the lag feeds late messages: the node counts them
    small = replay(bag, reorder_window=10)
    assert small.late > 0


def test_replay_of_a_rosbags_writer_bag_and_a_namespaced_bag(samples: dict,
                                                             tmp_path: Path) -> None:
    ros2 = write_bag(tmp_path / "ros2", samples, ros2=True, lag_ns=2_000_000)
    res = replay(ros2)
    assert [(w.stamp_ns, w.mass, w.inertia) for w in res.windows] == [
        (1_800_000_000, samples["estimate"].mass, samples["estimate"].inertia)]
    # the live identifier in /arm1 named its status after itself
    renamed = [(stamp, dataclasses.replace(o, sample=dataclasses.replace(
        o.sample, name="/arm1/identifier: payload estimate")) if o.topic == "/diagnostics"
        else o) for stamp, o in samples["outputs"]]
    ns_bag = write_bag(tmp_path / "ns", {**samples, "outputs": renamed}, namespace="/arm1")
    with pytest.raises(BagError, match=r"no topic /joint_states.*--namespace /arm1.*"
                                       r"/arm1/link_states \(sensor_msgs/msg/JointState"):
        replay(ns_bag)
    res_ns = replay(ns_bag, namespace="arm1")
    assert res_ns.topics == {"joint_states": "/arm1/joint_states",
                             "link_states": "/arm1/link_states"}
    assert [w.mass for w in res_ns.windows] == [w.mass for w in res.windows]
    cmp = res_ns.compare_live()
    assert cmp.equal() and cmp.statuses_compared == 1 and cmp.covariances_compared == 1
    assert "statuses not compared" not in cmp.summary()
    # a status of another node (here the root identifier's, in the /arm1 bag) is not /arm1's
    other = write_bag(tmp_path / "ns_other", samples, namespace="/arm1")
    cmp = replay(other, namespace="arm1").compare_live()
    assert cmp.statuses_compared == 0 and "statuses not compared" in cmp.summary()


def test_bad_bags(samples: dict, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    # missing topic: the error names the topics present
    only_joint = write_bag(tmp_path / "only_joint", samples, topics=("joint_states",),
                           results=False)
    n = sum(x.topic == "joint_states" for x in samples["meas"])
    with pytest.raises(BagError, match=r"no topic /link_states; topics present: "
                                       rf"/joint_states \(sensor_msgs/msg/JointState, {n} msgs\)"):
        replay(only_joint)
    assert cli.main(["replay", str(only_joint)]) == 2
    assert "error: bag" in capsys.readouterr().err

    # wrong type on a measurement topic
    with BagWriter(tmp_path / "wrong_type") as b:
        b.add_topic("/joint_states", JS)
        b.add_topic("/link_states", "geometry_msgs/msg/InertiaStamped")
    with pytest.raises(BagError, match="topic /link_states: expected sensor_msgs/msg/JointState, "
                                       "found geometry_msgs/msg/InertiaStamped"):
        replay(tmp_path / "wrong_type")

    # not a bag
    (tmp_path / "notes.txt").write_text("hello")
    (tmp_path / "empty_dir").mkdir()
    (tmp_path / "fake.mcap").write_bytes(b"not an mcap file at all")
    for path, msg in ((tmp_path / "notes.txt", "is not a bag"),
                      (tmp_path / "empty_dir", "not a rosbag2 bag"),
                      (tmp_path / "fake.mcap", "is not an MCAP file"),
                      (tmp_path / "nothing", "does not exist")):
        with pytest.raises(BagError, match=msg):
            replay(path)
        assert cli.main(["replay", str(path)]) == 2
        assert msg in capsys.readouterr().err

    # truncated .mcap: the readable part is replayed, a warning says how much was lost
    full = write_bag(tmp_path / "full", samples)
    cut = tmp_path / "cut"
    shutil.copytree(full, cut)
    (cut / "full.mcap").rename(cut / "cut.mcap")
    meta = (cut / "metadata.yaml").read_text().replace("full.mcap", "cut.mcap")
    (cut / "metadata.yaml").write_text(meta)
    with (cut / "cut.mcap").open("rb") as fh:  # cut inside the chunk holding t = 2.3 s
        chunks = make_reader(fh).get_summary().chunk_indexes
    ci = next(c for c in chunks if c.message_end_time >= 2_300_000_000)
    data = (cut / "cut.mcap").read_bytes()
    (cut / "cut.mcap").write_bytes(data[: ci.chunk_start_offset + ci.chunk_length // 2])
    with pytest.warns(BagWarning, match=r"(?s)messages known lost: \d+.*truncated") as rec:
        res = replay(cut)
    assert len(rec) == 1
    lost = res.read_report.lost_messages
    assert lost and lost > 0 and res.read_report.lost_bytes > 0
    assert 1850 < res.counters["received_joint"] < n
    assert [w.stamp_ns for w in res.windows] == [1_800_000_000]
    assert res.windows[0].mass == samples["estimate"].mass
    assert cli.main(["replay", str(cut), "--quiet"]) == 0
    err = capsys.readouterr().err
    assert "warning: bag" in err and "messages known lost" in err

    # wrong channel count: rejected by the node (3 link channels) or not convertible
    # (3 positions for 2 names): skipped and counted, the windows are unaffected
    m0 = samples["meas"][1].sample  # a link_states sample
    wrong_names = StateSample(m0.stamp_ns + 10**8, ("eta_1", "eta_2", "eta_3"),
                              (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (), m0.frame_id)
    bad = convert.to_message(JS, m0, FAMILY)
    bad.header.stamp.sec, bad.header.stamp.nanosec = 0, 500_000_000
    bad.position = np.array([1.0, 2.0, 3.0])
    extra = [("link_states", 10**9, _cdr("link_states", wrong_names)),
             ("link_states", 10**9 + 1, _cdr("link_states", wrong_names)),
             ("link_states", 10**9 + 2, bytes(TS.serialize_cdr(bad, JS)))]
    res = replay(write_bag(tmp_path / "wrong", samples, extra=extra))
    assert res.counters["rejected"] == 2 and res.skipped == 1
    assert "position has 3 values for 2 names" in next(iter(res.skip_reasons))
    assert [w.mass for w in res.windows] == [samples["estimate"].mass]
    assert any("rejected 2" in n for n in res.notes)


def test_replay_cli_table_and_json(samples: dict, tmp_path: Path,
                                   capsys: pytest.CaptureFixture) -> None:
    bag = write_bag(tmp_path / "b", samples)
    out = tmp_path / "w.json"
    assert cli.main(["replay", str(bag), "--json", str(out), "--method", "paper"]) == 0
    text = capsys.readouterr().out
    assert "window end [s]" in text and "1.800" in text and "equal" in text
    assert "x real time" in text and "messages/s" in text
    doc = json.loads(out.read_text())
    (w,) = doc["windows"]
    est = samples["estimate"]
    assert w["stamp_ns"] == 1_800_000_000 and w["stamp"] == 1.8
    assert (w["mass"], w["inertia"], w["status"]) == (est.mass, est.inertia, est.status)
    assert w["sd_mass"] == est.sd_mass and w["sd_inertia"] == est.sd_inertia
    assert w["reasons"] == est.reasons and len(w["eigenvalues"]) == len(est.modes)
    assert {"re", "im", "frequency_hz", "damping", "mpc"} <= set(w["eigenvalues"][0])
    assert doc["live"]["equal"] and doc["counters"]["windows"] == 1
    assert cli.main(["replay", str(bag), "--method", "nonsense"]) == 2
    assert "error: parameter" in capsys.readouterr().err


def test_the_reference_bag_as_ros2_humbles_default_sqlite3_storage_replays_equal(
        tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """``ros2 bag record`` without ``-s mcap`` on Humble writes SQLite (.db3): the reference
    bag's messages in Humble's tables replay to the same estimates, equal to the live ones."""
    reference = ROOT / "bags" / "paper_payload_change"
    with open_bag(reference) as src:
        db3_bag = mcap_bag_as_db3(src, tmp_path / "run1")
    assert (yaml.safe_load((db3_bag / "metadata.yaml").read_text())
            ["rosbag2_bagfile_information"]["storage_identifier"]) == "sqlite3"
    from_mcap = replay(reference, method="modal")
    from_db3 = replay(db3_bag, method="modal")
    assert len(from_db3.windows) == 4 and from_db3.read_report.ok
    assert ([(w.stamp_ns, w.mass, w.inertia, w.status) for w in from_db3.windows]
            == [(w.stamp_ns, w.mass, w.inertia, w.status) for w in from_mcap.windows])
    cmp = from_db3.compare_live()
    assert cmp.statuses_compared == 4 and cmp.covariances_compared == 4
    # bit for bit on the stack the bag was made with, to rounding on another (Humble's)
    expected = "equal" if cmp.live_stack == cmp.replay_stack else "rounding"
    assert cmp.verdict() == expected, cmp.summary()
    assert cli.main(["replay", str(db3_bag), "--method", "modal"]) == 0
    out = capsys.readouterr().out
    assert "; EQUAL" in out and "DIFFERENT" not in out, out


def test_a_bag_recorded_across_a_simulator_restart_replays_as_the_live_node_saw_it(
        samples: dict, tmp_path: Path) -> None:
    """Two runs, the second stamped from 0 again and recorded after the first: sorting both
    timelines together interleaved them (every message a duplicate, no window). Each
    timeline is fed on its own, in the order recorded, as the live node received them."""
    rows = [(x.topic, x.sample) for x in samples["meas"]]
    span = rows[-1][1].stamp_ns + 10**9
    bag = tmp_path / "restart"
    with BagWriter(bag) as b:
        for t in ("/joint_states", "/link_states"):
            b.add_topic(t, JS)
        for run in (0, 1):
            for topic, s in rows:
                b.write("/" + topic, run * span + s.stamp_ns + 3_000_000, _cdr(topic, s))
    node = IdentifierNode(identifier_params("paper_full_states.yaml"))
    for _ in range(2):  # the live node: arrival order
        for topic, s in rows:
            node.on_state(topic, s)
    res = replay(bag)
    assert [w.stamp_ns for w in res.windows] == [1_800_000_000] * 2
    assert [w.mass for w in res.windows] == [samples["estimate"].mass] * 2
    assert res.counters["clock_resets"] == node.counters.clock_resets == 1
    assert res.counters["duplicates"] == 0 and len(res.timelines) == 1
    assert any("started over 1 time" in n for n in res.notes)
    assert res.span_s == pytest.approx(2 * (rows[-1][1].stamp_ns - rows[0][1].stamp_ns) * 1e-9)


def test_replay_says_where_messages_were_skipped_and_windows_dropped(
        samples: dict, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """A link_states message that cannot be converted (3 positions for 2 names) inside the
    burst: skipped with the log time of the first such message, and the window it breaks is
    listed with its stamp and reason (summary and JSON); no window at all exits 1."""
    meas = samples["meas"]
    k = next(i for i, x in enumerate(meas)
             if x.topic == "link_states" and x.sample.stamp_ns >= 10**9)
    bad = convert.to_message(JS, meas[k].sample, FAMILY)
    bad.position = np.array([1.0, 2.0, 3.0])
    broken = dict(samples, meas=meas[:k] + meas[k + 1:])
    path = write_bag(tmp_path / "bad", broken, results=False,
                     extra=[("link_states", meas[k].sample.stamp_ns + 3_000_000,
                             bytes(TS.serialize_cdr(bad, JS)))])
    res = replay(path)
    assert res.windows == [] and res.skipped == 1
    (reason,) = res.skip_first
    assert res.skip_first[reason] == meas[k].sample.stamp_ns + 3_000_000
    assert res.dropped and res.dropped[0][1] == "the run was split during a burst"
    out = tmp_path / "r.json"
    assert cli.main(["replay", str(path), "--json", str(out)]) == 1
    cap = capsys.readouterr()
    assert f"(first at log time {meas[k].sample.stamp_ns + 3_000_000} ns)" in cap.out
    assert "dropped window at" in cap.out and "split during a burst" in cap.out
    assert "error: no window identified in the bag" in cap.err
    doc = json.loads(out.read_text())
    assert doc["dropped_windows"][0]["reason"] == "the run was split during a burst"
    # an output file that cannot be written fails before the bag is read
    assert cli.main(["replay", str(path), "--json", str(tmp_path / "no" / "r.json")]) == 2
    err = capsys.readouterr().err
    assert "directory" in err and "does not exist" in err


def test_messages_pending_at_the_end_count_as_unpaired(samples: dict) -> None:
    node = IdentifierNode(identifier_params("paper_full_states.yaml"))
    meas = samples["meas"]
    last_joint = max(i for i, x in enumerate(meas) if x.topic == "joint_states")
    for i, x in enumerate(meas):
        if not (x.topic == "link_states" and x.sample.stamp_ns == meas[last_joint].sample.stamp_ns):
            node.on_state(x.topic, x.sample)
    assert node.counters.unpaired == 0
    node.flush()
    assert node.counters.unpaired == 1 and node.pairer.pending == 0


def test_a_bag_whose_joint_state_schema_differs_is_decoded_with_its_schema(
        samples: dict, tmp_path: Path) -> None:
    """The bytes follow the bag's schema (MCAP): a JointState defined with velocity before
    position must not be read with Humble's fixed layout (position and velocity swapped)."""
    from rosbags.typesys import get_types_from_msg

    store = get_typestore(Stores.EMPTY)
    store.register({k: v for k, v in TS.fielddefs.items()
                    if k in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")})
    store.register(get_types_from_msg("std_msgs/Header header\nstring[] name\n"
                                      "float64[] velocity\nfloat64[] position\n"
                                      "float64[] effort\n", JS))
    T = store.types
    bag = tmp_path / "swapped"
    with BagWriter(bag, typestore=store) as b:
        for t in ("/joint_states", "/link_states"):
            b.add_topic(t, JS)
        for x in samples["meas"]:
            s = x.sample
            sec, nsec = divmod(s.stamp_ns, 10**9)
            msg = T[JS](T["std_msgs/msg/Header"](T["builtin_interfaces/msg/Time"](sec, nsec),
                                                 s.frame_id), list(s.names),
                        np.array(s.velocity, float), np.array(s.position, float),
                        np.array(s.effort, float))
            b.write("/" + x.topic, s.stamp_ns + 3_000_000, bytes(store.serialize_cdr(msg, JS)))
    res = replay(bag)
    assert [(w.stamp_ns, w.mass, w.inertia) for w in res.windows] == [
        (1_800_000_000, samples["estimate"].mass, samples["estimate"].inertia)]
    assert any("schema of sensor_msgs/msg/JointState differs" in n for n in res.notes)


def test_replay_resolves_the_params_file_and_ros_args_as_the_live_node(
        samples: dict, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    """`replay --params-file F --ros-args -p ...` builds one rcl store, file first: a node
    section of F beats a plain -p (as on the live node), a `-p identifier:...` beats F."""
    bag = write_bag(tmp_path / "b", samples)
    shipped = find_msg_config("paper_full_states.yaml").read_text()
    params = tmp_path / "p.yaml"
    params.write_text(shipped + "/**/identifier:\n  ros__parameters:\n    identification:\n"
                      "      method: modal\n")
    for extra, method in ((["-p", "identification.method:=ml"], "modal"),
                          (["-p", "identifier:identification.method:=ml"], "ml")):
        assert cli.main(["replay", str(bag), "--params-file", str(params), "--ros-args",
                         *extra]) == 0
        assert f"method {method}\n" in capsys.readouterr().out, extra


def test_one_stale_message_does_not_start_a_timeline(samples: dict, tmp_path: Path) -> None:
    """A single message stamped 1.4 s in the past is stale, not a restarted clock (the node
    needs CLOCK_RESET_MESSAGES in a row): it is fed as it is and the window is kept."""
    late = next(x.sample for x in samples["meas"]
                if x.topic == "joint_states" and x.sample.stamp_ns >= 100_000_000)
    bag = write_bag(tmp_path / "stale", samples, results=False,
                    extra=[("joint_states", late.stamp_ns + 1_500_000_000, _cdr("joint_states",
                                                                                 late))])
    res = replay(bag)
    assert res.timelines == [] and [w.stamp_ns for w in res.windows] == [1_800_000_000]
    assert res.counters["duplicates"] == 1 and res.counters["clock_resets"] == 0


def test_live_comparison_tells_bit_equality_from_rounding_from_a_difference() -> None:
    """Bit for bit needs the live identifier's numerical stack: a replay on another numpy /
    scipy / BLAS gives the same windows and statuses with mass and inertia ~1e-9 and the
    covariance ~1e-7 apart (the reference bag on ROS 2 Humble's and Jazzy's stacks), which is
    said as such, naming what differs, not as DIFFERENT; a value further off, or a status or
    window that differs, is DIFFERENT."""
    from payload_id.bag.replay import (COVARIANCE_ROUNDING_RTOL, ESTIMATE_ROUNDING_RTOL,
                                       LiveComparison)

    live = (("python", "3.11.7"), ("numpy", "2.4.6"), ("scipy", "1.17.1"))
    here = (("python", "3.11.7"), ("numpy", "2.5.5"), ("scipy", "1.17.1"))

    def cmp(est: float, cov: float = 0.0, **kw) -> LiveComparison:
        return LiveComparison(**{"matched": (1_800_000_000, 6_800_000_000), "replay_only": (),
                                 "live_only": (), "estimate_rel_diff": est,
                                 "covariance_rel_diff": cov, "live_methods": ("modal",),
                                 "replay_method": "modal", "live_stack": live,
                                 "replay_stack": here, **kw})

    assert cmp(0.0).verdict() == "equal" and cmp(0.0).summary().endswith("EQUAL (rtol 1e-12)")
    near = cmp(1.3e-9, 3.3e-7)
    assert near.verdict() == "rounding" and not near.equal() and near.max_rel_diff == 3.3e-7
    assert ("EQUAL TO ROUNDING (mass and inertia within 1.3e-09, covariance within 3.3e-07; bit "
            "for bit needs the live identifier's numerical stack: numpy 2.4.6 live, 2.5.5 here)"
            in near.summary()), near.summary()
    assert "this bag does not record it" in cmp(1.3e-9, live_stack=()).summary()
    assert "it was the same" in cmp(1.3e-9, replay_stack=live).summary()
    assert cmp(1.3e-9, 3.3e-7).verdict(rtol=1e-6) == "equal"
    for other in (cmp(2 * ESTIMATE_ROUNDING_RTOL), cmp(0.0, 2 * COVARIANCE_ROUNDING_RTOL),
                  cmp(1e-9, status_mismatches=(1_800_000_000,)),
                  cmp(0.0, replay_only=(11_800_000_000,)), cmp(0.0, matched=())):
        assert other.verdict() == "different" and "DIFFERENT (rtol 1e-12)" in other.summary()
    # a real difference on another stack names the stack too
    assert "numpy 2.4.6 live, 2.5.5 here" in cmp(2 * ESTIMATE_ROUNDING_RTOL).summary()
