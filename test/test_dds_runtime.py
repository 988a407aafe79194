"""The built-in DDS runtime: names, arguments, and real processes talking over loopback DDS.

Run as a script (``python test/test_dds_runtime.py ROLE ...``) this file is also the helper
process the tests start: every DDS test uses the loopback-only CycloneDDS configuration and a
random ROS_DOMAIN_ID in [100, 200], and every wait is bounded.
"""
from __future__ import annotations

import json
import os
import random
import re
import select
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # when run as a helper script
    sys.path.insert(0, str(ROOT))

import pytest  # noqa: E402

from optional import require_extra  # noqa: E402

require_extra("dds")

from payload_id.nodes.samples import (  # noqa: E402
    TOPIC_DIAGNOSTICS,
    TOPIC_ESTIMATE,
    TOPIC_JOINT_STATES,
    TOPIC_LINK_STATES,
    TOPIC_TYPES,
    DiagnosticSample,
    InertiaSample,
    StateSample,
)
from payload_id.ros.args import (  # noqa: E402
    ParamOverride,
    ParamsFile,
    RosArgsError,
    node_options,
    normalize_namespace,
    parse_ros_args,
)
from payload_id.ros.dds import LOOPBACK_CONFIG  # noqa: E402
from payload_id.ros.dds.runtime import (  # noqa: E402
    DdsRuntime,
    DdsRuntimeError,
    DdsTimer,
    configure_cyclonedds_uri,
    dds_topic_name,
    domain_id_from_env,
    expand_topic_name,
    resolve_topic_name,
)
from payload_id.ros.dds.types import TYPE_HASHES  # noqa: E402

JS = TOPIC_TYPES[TOPIC_JOINT_STATES]
PROC_TIMEOUT_S = 90.0


# ==========================================================================================
# helper processes (python test/test_dds_runtime.py ROLE ...)


def _emit(obj) -> None:
    print(json.dumps(obj), flush=True)


def _role_pub(argv: list[str]) -> None:
    rt = DdsRuntime.from_args(argv, "bench_pub")
    count, ack_every = (int(a) for a in rt.app_args)
    pub = rt.create_publisher(TOPIC_JOINT_STATES, JS)
    if not pub.wait_for_subscriptions(1, 30.0):
        _emit({"error": "no subscription matched"})
        sys.exit(3)
    print("READY", flush=True)
    if sys.stdin.readline().strip() != "GO":
        sys.exit(4)
    t0 = time.monotonic()
    for i in range(count):
        pub.publish(StateSample(1_000_000 * (i + 1), ("joint_1",), (0.5 * i,), (-1.0 * i,),
                                (2.0 * i,)))
        if ack_every and (i + 1) % ack_every == 0:
            pub.wait_for_acks(10.0)
    acked = pub.wait_for_acks(30.0)
    _emit({"published": pub.published, "acked": acked, "seconds": time.monotonic() - t0})
    rt.close()


def _role_sub(argv: list[str]) -> None:
    rt = DdsRuntime.from_args(argv, "bench_sub")
    count, timeout_s = int(rt.app_args[0]), float(rt.app_args[1])
    stamps: list[int] = []
    bad_values = 0
    threads: set[int] = set()

    def on_state(sample: StateSample) -> None:
        nonlocal bad_values
        threads.add(threading.get_ident())
        i = sample.stamp_ns // 1_000_000 - 1
        if sample.position != (0.5 * i,) or sample.velocity != (-1.0 * i,) \
                or sample.effort != (2.0 * i,) or sample.names != ("joint_1",):
            bad_values += 1
        stamps.append(sample.stamp_ns)

    sub = rt.create_subscription(TOPIC_JOINT_STATES, JS, on_state)
    deadline = time.monotonic() + timeout_s
    ready = False

    def tick() -> None:
        nonlocal ready
        threads.add(threading.get_ident())
        if not ready and sub.matched_publications() >= 1:
            ready = True
            print("READY", flush=True)
        if len(stamps) >= count or time.monotonic() > deadline:
            rt.shutdown()

    rt.create_timer(0.02, tick)
    rt.spin()
    _emit({"received": len(stamps), "unique": len(set(stamps)),
           "in_order": stamps == sorted(stamps), "bad_values": bad_values,
           "first": stamps[0] if stamps else None, "last": stamps[-1] if stamps else None,
           "threads": len(threads), "fq_name": sub.fq_name})
    rt.close()


def _role_node(argv: list[str]) -> None:
    """Latches three estimates and one diagnostic, then spins until SIGINT/SIGTERM."""
    rt = DdsRuntime.from_args(argv, "latch_node")
    est = rt.create_publisher(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE])
    diag = rt.create_publisher(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS])
    rt.create_publisher(TOPIC_JOINT_STATES, JS)
    rt.create_subscription(TOPIC_LINK_STATES, TOPIC_TYPES[TOPIC_LINK_STATES], lambda s: None)
    for k, mass in enumerate((101.0, 102.0, 103.0)):
        est.publish(InertiaSample(10 + k, mass, 2.0 * mass, "payload"))
    diag.publish(DiagnosticSample(12, 1, "payload_id: fit", "low fit", "sim", (("fit", "0.7"),)))
    print("READY", flush=True)
    rt.spin()
    est.publish(InertiaSample(99, 999.0, 1.0))  # publishers still work after spin returned
    _emit({"signal": rt.signal_received, "published": est.published})
    rt.close()


def _role_latch_sub(argv: list[str]) -> None:
    rt = DdsRuntime.from_args(argv, "late_joiner")
    timeout_s = float(rt.app_args[0])
    estimates: list[list[float]] = []
    diagnostics: list[list] = []
    rt.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE],
                           lambda s: estimates.append([s.stamp_ns, s.mass, s.izz]))
    rt.create_subscription(TOPIC_DIAGNOSTICS, TOPIC_TYPES[TOPIC_DIAGNOSTICS],
                           lambda ds: diagnostics.extend(
                               [d.stamp_ns, d.level, d.name, d.message, list(map(list, d.values))]
                               for d in ds))
    deadline = time.monotonic() + timeout_s
    got_all_at: list[float] = []

    def tick() -> None:
        now = time.monotonic()
        if estimates and diagnostics and not got_all_at:
            got_all_at.append(now)
        if (got_all_at and now > got_all_at[0] + 0.5) or now > deadline:
            rt.shutdown()  # 0.5 s after the latched samples arrived: nothing more may come

    rt.create_timer(0.05, tick)
    rt.spin()
    _emit({"estimates": estimates, "diagnostics": diagnostics})
    rt.close()


def _role_spin(argv: list[str]) -> None:
    rt = DdsRuntime.from_args(argv, "spinner")
    rt.create_subscription(TOPIC_JOINT_STATES, JS, lambda s: None)
    said = []

    def tick() -> None:
        if not said:
            said.append(True)
            print("SPINNING", flush=True)

    rt.create_timer(0.05, tick)
    rt.spin()
    _emit({"signal": rt.signal_received, "after_spin": True})
    rt.close()


def _role_inspect(argv: list[str]) -> None:
    """Print what DDS discovery tells about the endpoints and participants of other processes."""
    from cyclonedds.builtin import (
        BuiltinDataReader,
        BuiltinTopicDcpsParticipant,
        BuiltinTopicDcpsPublication,
        BuiltinTopicDcpsSubscription,
    )
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.qos import Policy

    expected, timeout_s = int(argv[0]), float(argv[1])
    want_discovery = len(argv) > 2 and argv[2] == "discovery"
    configure_cyclonedds_uri()
    dp = DomainParticipant(domain_id_from_env())
    infos: dict[str, dict] = {}
    info_reader = None
    if want_discovery:
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic

        from payload_id.ros.dds.runtime import DISCOVERY_TOPIC, endpoint_qos
        from payload_id.ros.dds.types import DISCOVERY_TYPES

        info_type = DISCOVERY_TYPES["iron"][2]
        info_reader = DataReader(dp, Topic(dp, DISCOVERY_TOPIC, info_type),
                                 qos=endpoint_qos(("reliable", 1, "transient_local"), None,
                                                  writer=False))
    readers = {
        "publication": BuiltinDataReader(dp, BuiltinTopicDcpsPublication),
        "subscription": BuiltinDataReader(dp, BuiltinTopicDcpsSubscription),
    }
    participants = BuiltinDataReader(dp, BuiltinTopicDcpsParticipant)
    endpoints: dict[str, dict] = {}
    keys: dict[str, list[str]] = {}
    users: set[str] = set()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (len(endpoints) < expected
                                           or (want_discovery and not infos)):
        for kind, reader in readers.items():
            for ep in reader.take(N=64):
                if not getattr(ep, "topic_name", "").startswith("rt/"):
                    continue
                qos = ep.qos
                rep = qos[Policy.DataRepresentation]
                hist = qos[Policy.History]
                keys[f"{kind} {ep.topic_name}"] = [ep.key.hex, ep.participant_key.hex]
                endpoints[f"{kind} {ep.topic_name}"] = {
                    "type_name": ep.type_name,
                    "user_data": (qos[Policy.Userdata].data.decode()
                                  if qos[Policy.Userdata] else None),
                    "xcdr1_only": bool(rep and rep.use_cdrv0_representation
                                       and not rep.use_xcdrv2_representation),
                    "reliable": isinstance(qos[Policy.Reliability],
                                           Policy.Reliability.Reliable),
                    "depth": getattr(hist, "depth", None),
                    "transient_local": qos[Policy.Durability] == Policy.Durability.TransientLocal,
                }
        for p in participants.take(N=64):
            ud = p.qos[Policy.Userdata]
            if ud:
                users.add(ud.data.decode())
        if info_reader is not None:
            for info in info_reader.take(N=64):
                if not isinstance(info, info_reader.topic.data_type):
                    continue
                infos[bytes(info.gid.data).hex()] = {"nodes": [
                    {"ns": n.node_namespace, "name": n.node_name,
                     "readers": sorted(bytes(g.data).hex() for g in n.reader_gid_seq),
                     "writers": sorted(bytes(g.data).hex() for g in n.writer_gid_seq)}
                    for n in info.node_entities_info_seq]}
        time.sleep(0.05)
    _emit({"endpoints": endpoints, "keys": keys, "discovery": infos,
           "participant_user_data": sorted(users)})


ROLES = {"pub": _role_pub, "sub": _role_sub, "node": _role_node, "latch_sub": _role_latch_sub,
         "spin": _role_spin, "inspect": _role_inspect}


# ==========================================================================================
# process plumbing for the tests


@pytest.fixture
def dds_env(monkeypatch):
    """Environment of a DDS test: loopback config and a fresh random domain in [100, 200]."""
    domain = random.SystemRandom().randint(100, 200)
    env = dict(os.environ)
    env.pop("CYCLONEDDS_URI", None)
    env.update({"ROS_DOMAIN_ID": str(domain), "PAYLOAD_ID_DDS_LOOPBACK": "1",
                "PYTHONPATH": str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
                "PYTHONUNBUFFERED": "1"})
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("PAYLOAD_ID_DDS_LOOPBACK", "1")
    return env


class Proc:
    """A helper process with line-wise stdout reading under a deadline."""

    def __init__(self, env: dict, role: str, *args: str):
        self.role = role
        self.p = subprocess.Popen(
            [sys.executable, __file__, role, *args], env=env, cwd=str(ROOT),
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def wait_line(self, expected: str, timeout_s: float = 30.0) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            ready, _, _ = select.select([self.p.stdout], [], [], 0.1)
            if ready:
                line = self.p.stdout.readline()
                if not line:
                    break
                if line.strip() == expected:
                    return
        self.kill()
        raise AssertionError(f"{self.role}: no {expected!r} within {timeout_s} s; "
                             f"stderr: {self.p.stderr.read()[-2000:]}")

    def send(self, line: str) -> None:
        self.p.stdin.write(line + "\n")
        self.p.stdin.flush()

    def result(self, timeout_s: float = PROC_TIMEOUT_S) -> tuple[int, dict]:
        try:
            out, err = self.p.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
            raise AssertionError(f"{self.role}: still running after {timeout_s} s")
        lines = [ln for ln in out.splitlines() if ln.startswith("{")]
        if not lines:
            raise AssertionError(f"{self.role}: rc={self.p.returncode}, no result; "
                                 f"stderr: {err[-3000:]}")
        return self.p.returncode, json.loads(lines[-1])

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
            self.p.wait(10)


@pytest.fixture
def procs():
    started: list[Proc] = []
    yield started
    for proc in started:
        proc.kill()


def _start(procs: list, env: dict, role: str, *args: str) -> Proc:
    proc = Proc(env, role, *args)
    procs.append(proc)
    return proc


def _pub_sub(procs, env, count: int, ack_every: int, pub_ros=(), sub_ros=()):
    sub = _start(procs, env, "sub", str(count), "60", *sub_ros)
    pub = _start(procs, env, "pub", str(count), str(ack_every), *pub_ros)
    pub.wait_line("READY")
    sub.wait_line("READY")
    pub.send("GO")
    rc_pub, res_pub = pub.result()
    rc_sub, res_sub = sub.result()
    assert (rc_pub, rc_sub) == (0, 0)
    return res_pub, res_sub


# ==========================================================================================
# real processes


def test_burst_of_1000_without_flow_control_loses_nothing(dds_env, procs):
    """1000 = the measurement depth: a reliable keep-last-1000 reader cannot drop any of them."""
    res_pub, res_sub = _pub_sub(procs, dds_env, 1000, 0)
    assert res_pub == {**res_pub, "published": 1000, "acked": True}
    assert res_sub["received"] == 1000 and res_sub["unique"] == 1000
    assert res_sub["in_order"] and res_sub["bad_values"] == 0
    assert (res_sub["first"], res_sub["last"]) == (1_000_000, 1_000_000_000)
    assert res_sub["threads"] == 1  # subscription and timer callbacks on one thread


def test_5000_at_full_rate_with_ack_flow_control_loses_nothing(dds_env, procs):
    """The simulator's flow control: wait_for_acks every 250 samples."""
    res_pub, res_sub = _pub_sub(procs, dds_env, 5000, 250)
    assert res_pub["published"] == 5000 and res_pub["acked"]
    assert res_sub["received"] == 5000 and res_sub["unique"] == 5000
    assert res_sub["in_order"] and res_sub["bad_values"] == 0
    assert res_sub["last"] == 5000 * 1_000_000


def test_namespace_and_remapping_across_processes(dds_env, procs):
    """Publisher in /arm; subscriber in the root namespace remaps to the publisher's topic."""
    res_pub, res_sub = _pub_sub(
        procs, dds_env, 200, 0,
        pub_ros=("--ros-args", "-r", "__ns:=/arm"),
        sub_ros=("--ros-args", "-r", "joint_states:=/arm/joint_states"))
    assert res_sub["fq_name"] == "/arm/joint_states"
    assert res_sub["received"] == 200 and res_sub["unique"] == 200


def test_transient_local_estimate_reaches_late_joiner(dds_env, procs):
    node = _start(procs, dds_env, "node")
    node.wait_line("READY")
    time.sleep(0.3)  # the samples are written before the late joiner exists
    late = _start(procs, dds_env, "latch_sub", "30")
    rc, res = late.result()
    assert rc == 0
    # depth 1, transient local: exactly the last estimate, once
    assert res["estimates"] == [[12, 103.0, 206.0]]
    assert res["diagnostics"] == [[12, 1, "payload_id: fit", "low fit", [["fit", "0.7"]]]]
    node.p.send_signal(signal.SIGINT)
    rc, res = node.result(30)
    assert rc == 0 and res == {"signal": int(signal.SIGINT), "published": 4}


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_makes_spin_return_and_exit_zero(dds_env, procs, sig):
    proc = _start(procs, dds_env, "spin")
    proc.wait_line("SPINNING")
    proc.p.send_signal(sig)
    rc, res = proc.result(30)
    assert rc == 0
    assert res == {"signal": int(sig), "after_spin": True}


def test_wire_names_qos_and_user_data_seen_by_discovery(dds_env, procs):
    node = _start(procs, dds_env, "node", "--ros-args", "-r", "__ns:=/arm",
                  "-r", "joint_states:=/robot/joints")
    node.wait_line("READY")
    rc, res = _start(procs, dds_env, "inspect", "4", "30").result()
    assert rc == 0
    eps = res["endpoints"]
    th = TYPE_HASHES
    assert eps["publication rt/robot/joints"] == {
        "type_name": "sensor_msgs::msg::dds_::JointState_",
        "user_data": f"typehash={th['sensor_msgs/msg/JointState']};",
        "xcdr1_only": True, "reliable": True, "depth": 1000, "transient_local": False}
    assert eps["publication rt/arm/payload/estimate"] == {
        "type_name": "geometry_msgs::msg::dds_::InertiaStamped_",
        "user_data": f"typehash={th['geometry_msgs/msg/InertiaStamped']};",
        "xcdr1_only": True, "reliable": True, "depth": 1, "transient_local": True}
    assert eps["publication rt/diagnostics"]["type_name"] == \
        "diagnostic_msgs::msg::dds_::DiagnosticArray_"
    assert eps["publication rt/diagnostics"]["transient_local"] is True
    assert eps["subscription rt/arm/link_states"] == {
        "type_name": "sensor_msgs::msg::dds_::JointState_",
        "user_data": f"typehash={th['sensor_msgs/msg/JointState']};",
        "xcdr1_only": True, "reliable": True, "depth": 1000, "transient_local": False}
    assert "enclave=/;" in res["participant_user_data"]
    node.p.send_signal(signal.SIGTERM)
    assert node.result(30)[0] == 0


def test_loopback_config_in_effect_keeps_discovery_and_data_on_127_0_0_1(dds_env, tmp_path):
    # what CycloneDDS itself makes of the shipped config (its own trace), in a real process:
    # the loopback interface alone, multicast off, every discovery peer on 127.0.0.1
    trace = tmp_path / "cdds.log"
    env = {k: v for k, v in dds_env.items() if k != "PAYLOAD_ID_DDS_LOOPBACK"}
    env["CYCLONEDDS_URI"] = (
        f"{LOOPBACK_CONFIG.as_uri()},<CycloneDDS><Domain><Tracing><Verbosity>config</Verbosity>"
        f"<Category>config,discovery</Category><OutputFile>{trace}</OutputFile></Tracing>"
        f"</Domain></CycloneDDS>")
    code = ("from payload_id.ros.dds.runtime import DdsRuntime\n"
            "rt = DdsRuntime('probe', '/t')\n"
            "rt.create_publisher('joint_states', 'sensor_msgs/msg/JointState')\n"
            "rt.close()\n")
    r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                       timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    log = trace.read_text()
    selected = re.findall(r"selected interfaces: (.*)", log)  # "lo (index 1 priority 2 ...)"
    assert selected and all(re.findall(r"(\S+) \(index", s) == ["lo"] for s in selected), \
        selected
    assert "disabling multicast on interface lo" in log
    peers = re.findall(r"add_peer_address: add udp/([0-9.]+):", log)
    assert peers and set(peers) == {"127.0.0.1"}, peers
    assert re.search(r"ownip: udp/127\.0\.0\.1\b", log)


def test_ros_discovery_info_lists_the_node_and_its_endpoints(dds_env, procs):
    env = {**dds_env, "PAYLOAD_ID_DDS_DISCOVERY_INFO": "iron"}
    node = _start(procs, env, "node", "--ros-args", "-r", "__node:=estimator",
                  "-r", "__ns:=/arm")
    node.wait_line("READY")
    rc, res = _start(procs, env, "inspect", "4", "30", "discovery").result()
    assert rc == 0
    keys = res["keys"]
    # the discovery writer itself is a (non-rt/) participant endpoint, not one of the node's
    assert set(keys) == {"publication rt/arm/payload/estimate", "publication rt/diagnostics",
                         "publication rt/arm/joint_states", "subscription rt/arm/link_states"}
    participant = {pk for _, pk in keys.values()}
    assert len(participant) == 1
    (pgid,) = participant
    assert res["discovery"] == {pgid: {"nodes": [{
        "ns": "/arm", "name": "estimator",
        "readers": [keys["subscription rt/arm/link_states"][0]],
        "writers": sorted(k for name, (k, _) in keys.items()
                          if name.startswith("publication"))}]}}
    node.p.send_signal(signal.SIGINT)
    assert node.result(30)[0] == 0


# ==========================================================================================
# in-process runtime behaviour


def test_single_thread_timers_shutdown_and_close(dds_env):
    rt = DdsRuntime("unit", "/u", loopback=True)
    pub = rt.create_publisher(TOPIC_JOINT_STATES, JS)
    got: list[tuple[int, int]] = []
    rt.create_subscription(TOPIC_JOINT_STATES, JS,
                           lambda s: got.append((s.stamp_ns, threading.get_ident())))
    assert pub.wait_for_subscriptions(1, 10.0)
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(threading.get_ident())
        pub.publish(StateSample(len(ticks), ("j",), (1.0,)))
        if len(ticks) == 20:
            rt.shutdown()

    timer = rt.create_timer(0.005, tick)
    canceled = rt.create_timer(0.001, lambda: ticks.append(-1))
    canceled.cancel()
    rt.spin()
    assert len(ticks) == 20 and set(ticks) == {threading.get_ident()}
    assert timer.calls == 20 and canceled.calls == 0
    rt.spin()  # already shut down: returns at once
    pub.publish(StateSample(21, ("j",)))  # publishing after spin still works
    assert pub.wait_for_acks(5.0)
    rt.close()
    # local delivery is synchronous: every sample published by ticks 1..19 was taken by the
    # following loop iterations, on the spinning thread
    assert [stamp for stamp, _ in got][:19] == list(range(1, 20))
    assert {t for _, t in got} == {threading.get_ident()}
    with pytest.raises(DdsRuntimeError, match="closed"):
        pub.publish(StateSample(22, ("j",)))
    with pytest.raises(DdsRuntimeError, match="closed"):
        rt.spin()
    rt.close()  # idempotent


def test_contract_hosts_run_on_the_dds_runtime(dds_env):
    """payload_id.ros.runtime.host_simulator / host_identifier driving two DdsRuntimes."""
    from payload_id.ros.runtime import host_identifier, host_simulator

    class Sim:
        OUTPUT_TOPICS = (TOPIC_JOINT_STATES,)
        period_s, real_time_factor, ack_every = 0.001, 0.0, 100

        def __init__(self):
            self.k = 0

        @property
        def done(self):
            return self.k >= 1500

        def step(self):
            self.k += 1
            from payload_id.nodes.samples import Publication
            return [Publication(TOPIC_JOINT_STATES,
                                StateSample(self.k * 1_000_000, ("joint_1",), (0.001 * self.k,)))]

    class Ident:
        OUTPUT_TOPICS = (TOPIC_ESTIMATE,)

        def __init__(self, rt):
            self.rt, self.stamps = rt, []

        def on_state(self, topic, sample):
            self.stamps.append(sample.stamp_ns)
            if len(self.stamps) == 1500:
                self.rt.shutdown()
            return []

        def flush(self):
            from payload_id.nodes.samples import Publication
            return [Publication(TOPIC_ESTIMATE, InertiaSample(self.stamps[-1], 100.0, 200.0))]

    ident_rt = DdsRuntime("identifier", "/c", loopback=True)
    sim_rt = DdsRuntime("simulator", "/c", loopback=True)
    ident = Ident(ident_rt)
    thread = threading.Thread(target=host_identifier, args=(ident_rt, ident), daemon=True)
    thread.start()
    probe = sim_rt.create_publisher(TOPIC_JOINT_STATES, JS)  # sees the identifier's reader
    assert probe.wait_for_subscriptions(1, 10.0)
    host_simulator(sim_rt, Sim())
    thread.join(30)
    assert not thread.is_alive()
    assert ident.stamps == [k * 1_000_000 for k in range(1, 1501)]
    latched = []
    late = DdsRuntime("late", "/c", loopback=True)
    late.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE], latched.append)
    deadline = time.monotonic() + 10
    while not latched and time.monotonic() < deadline:
        late.spin_once(0.05)
    assert latched == [InertiaSample(1_500_000_000, 100.0, 200.0)]
    for rt in (late, sim_rt, ident_rt):
        rt.close()


class _FastSim:
    """A simulator node stub: ``n`` joint_states samples, 1 ms apart, as fast as allowed."""

    OUTPUT_TOPICS = (TOPIC_JOINT_STATES,)
    period_s, real_time_factor, ack_every = 0.001, 0.0, 100

    def __init__(self, n: int, max_backlog: int = 500):
        self.k, self.n, self.max_backlog = 0, n, max_backlog

    @property
    def done(self):
        return self.k >= self.n

    def step(self):
        from payload_id.nodes.samples import Publication

        self.k += 1
        return [Publication(TOPIC_JOINT_STATES,
                            StateSample(self.k * 1_000_000, ("joint_1",), (0.001 * self.k,)))]


class _StarvedIdent:
    """An identifier stub whose callback thread stalls 50 ms every 300 samples (a busy CPU, a
    slow window), recording how far the simulator ran ahead of what it consumed."""

    OUTPUT_TOPICS = (TOPIC_ESTIMATE,)

    def __init__(self, rt, sim, n):
        self.rt, self.sim, self.n = rt, sim, n
        self.stamps: list[int] = []
        self.max_lead = 0

    def on_state(self, topic, sample):
        self.stamps.append(sample.stamp_ns)
        self.max_lead = max(self.max_lead, self.sim.k - len(self.stamps))
        if len(self.stamps) % 300 == 0:
            time.sleep(0.05)
        if len(self.stamps) == self.n:
            self.rt.shutdown()
        return []

    def flush(self):
        return []


def test_flow_control_bounds_the_unconsumed_backlog_of_a_starved_consumer(dds_env):
    """real_time_factor 0 against a consumer that stalls: acknowledgements only mean "in the
    reader's keep-last-1000 queue", so without payload/progress the simulator would overwrite
    unread samples; with it, it never runs more than max_backlog samples ahead (and nothing
    is lost). Both runtimes in one process: the GIL starves the reader thread too."""
    from payload_id.ros.runtime import host_identifier, host_simulator

    n = 4000
    ident_rt = DdsRuntime("identifier", "/f", loopback=True)
    sim_rt = DdsRuntime("simulator", "/f", loopback=True)
    sim = _FastSim(n, max_backlog=300)
    ident = _StarvedIdent(ident_rt, sim, n)
    thread = threading.Thread(target=host_identifier, args=(ident_rt, ident), daemon=True)
    thread.start()
    probe = sim_rt.create_publisher(TOPIC_JOINT_STATES, JS)
    assert probe.wait_for_subscriptions(1, 10.0)
    stats = host_simulator(sim_rt, sim)
    thread.join(30)
    try:
        assert not thread.is_alive()
        assert ident.stamps == [k * 1_000_000 for k in range(1, n + 1)]  # nothing lost
        assert ident.max_lead <= 300 + 1, ident.max_lead  # the bound, not the 1000 queue
        assert stats.steps == n and stats.flow_wait_s > 0
        assert stats.consumers == ("/f/identifier",)
    finally:
        for rt in (sim_rt, ident_rt):
            rt.close()


def test_simulator_start_waits_until_every_output_topic_stopped_matching(dds_env):
    """wait_for_subscribers counts the measurement topics, but a subscriber's other readers
    (a recorder's payload/truth) match one by one, later. The first step waits until no output
    topic's matched count changed for the simulator's discovery_quiet, so a truth reader created
    after the joint_states reader has matched still receives the first sample (seen in CI: a
    recorder missed truth stamps 0-2 ms at real_time_factor 5). The quiet time is raised to
    1 s here so a busy machine cannot make the test pass or fail by its timing."""
    from payload_id.nodes.samples import TOPIC_TRUTH, Publication
    from payload_id.ros.runtime import host_simulator

    class Sim(_FastSim):
        OUTPUT_TOPICS = (TOPIC_JOINT_STATES, TOPIC_TRUTH)
        wait_for_subscribers, wait_timeout, discovery_quiet = 1, 10.0, 1.0

        def step(self):
            (joint,) = super().step()
            return [joint, Publication(TOPIC_TRUTH,
                                       InertiaSample(joint.sample.stamp_ns, 100.0, 200.0))]

    n = 300
    listener = DdsRuntime("recorder", "/q", loopback=True)
    sim_rt = DdsRuntime("simulator", "/q", loopback=True)
    joints, truths = [], []
    listener.create_subscription(TOPIC_JOINT_STATES, JS, joints.append)
    sim = Sim(n, max_backlog=0)  # no flow control: nothing else delays the first step
    thread = threading.Thread(target=host_simulator, args=(sim_rt, sim), daemon=True)
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while listener.count_publishers(TOPIC_JOINT_STATES) < 1 and time.monotonic() < deadline:
            listener.spin_once(0.01)  # the simulator's writer is there: it sees our reader
        assert listener.count_publishers(TOPIC_JOINT_STATES) >= 1
        time.sleep(0.1)  # the simulator has matched the joint reader and is polling
        assert sim.k == 0  # still waiting: the measurement topics alone do not start it
        # deep and volatile (as a recorder with --volatile): no latched history hides a miss
        listener.create_subscription(TOPIC_TRUTH, TOPIC_TYPES[TOPIC_TRUTH], truths.append,
                                     qos=("reliable", 10000, "volatile"))
        deadline = time.monotonic() + 20
        while (len(joints) < n or len(truths) < n) and time.monotonic() < deadline:
            listener.spin_once(0.02)
        thread.join(10)
        assert not thread.is_alive()
        expected = [k * 1_000_000 for k in range(1, n + 1)]
        assert [s.stamp_ns for s in joints] == expected
        assert [s.stamp_ns for s in truths] == expected, (len(truths), truths[:1])
    finally:
        for rt in (sim_rt, listener):
            rt.close()


def test_host_identifier_polls_background_results_without_new_samples(dds_env):
    """A result that becomes ready after the last sample goes out within the poll period, not
    only with the next sample or at shutdown; progress is reported (ready, then left)."""
    from payload_id.nodes.samples import TOPIC_PROGRESS, CONTROL_TOPIC_TYPES, Publication
    from payload_id.ros.runtime import LEFT_STAMP, host_identifier

    class Background:
        OUTPUT_TOPICS = (TOPIC_ESTIMATE,)
        polls = 0

        def on_state(self, topic, sample):
            return []

        def poll(self):
            self.polls += 1
            if self.polls == 5:  # "the worker thread finished" ~0.1 s after start
                return [Publication(TOPIC_ESTIMATE, InertiaSample(42, 101.0, 202.0))]
            return []

        def flush(self):
            return []

    ident_rt = DdsRuntime("identifier", "/p", loopback=True)
    node = Background()
    thread = threading.Thread(target=host_identifier, args=(ident_rt, node), daemon=True)
    monitor = DdsRuntime("monitor", "/p", loopback=True)
    got, progress = [], []
    monitor.create_subscription(TOPIC_ESTIMATE, TOPIC_TYPES[TOPIC_ESTIMATE], got.append)
    monitor.create_subscription(TOPIC_PROGRESS, CONTROL_TOPIC_TYPES[TOPIC_PROGRESS],
                                progress.append)
    monitor.create_publisher(TOPIC_JOINT_STATES, JS)  # the identifier sees a publisher: ready
    thread.start()
    try:
        deadline = time.monotonic() + 10
        while not (got and progress) and time.monotonic() < deadline:
            monitor.spin_once(0.02)
        assert got == [InertiaSample(42, 101.0, 202.0)]
        assert progress[0].stamp_ns == 0 and progress[0].frame_id == "/p/identifier"
        ident_rt.shutdown()
        thread.join(10)
        deadline = time.monotonic() + 10
        while progress[-1].stamp_ns != LEFT_STAMP and time.monotonic() < deadline:
            monitor.spin_once(0.02)
        assert progress[-1].stamp_ns == LEFT_STAMP
    finally:
        ident_rt.shutdown()
        thread.join(10)
        for rt in (monitor, ident_rt):
            rt.close()


def test_fast_cdr_path_is_used_and_interoperates_with_the_validated_path(dds_env, monkeypatch):
    """JointState / InertiaStamped go through the fast codecs by default; a publisher on the
    validated path (PAYLOAD_ID_DDS_NO_FAST_CDR=1) and one on the fast path deliver the same
    samples to readers of either kind."""
    from payload_id.nodes.samples import TOPIC_TRUTH
    from payload_id.ros.dds import runtime as dds

    rt_fast = DdsRuntime("fast", "/x", loopback=True)
    rt_slow = DdsRuntime("slow", "/x", loopback=True)
    try:
        samples = {TOPIC_JOINT_STATES: StateSample(5_000_000_001, ("eta_1", "eta_2"),
                                                   (1e-3, -2e-3), (0.5, 0.25), (), "link"),
                   TOPIC_TRUTH: InertiaSample(5_000_000_001, 150.0, 300.0, "payload")}
        got: dict[tuple[str, str], list] = {}
        pubs = []
        for name, rt in (("fast", rt_fast), ("slow", rt_slow)):
            if name == "slow":  # read when each entity is created
                monkeypatch.setenv(dds.ENV_NO_FAST_CDR, "1")
            for topic in samples:
                sub = rt.create_subscription(topic, TOPIC_TYPES[topic],
                                             got.setdefault((name, topic), []).append,
                                             qos=("reliable", 10, "volatile"))  # 2 writers
                assert (sub._codec is not None) == (name == "fast")
                pubs.append((rt.create_publisher(topic, TOPIC_TYPES[topic]), topic))
        assert [p._codec is not None for p, _ in pubs] == [True, True, False, False]
        for p, topic in pubs:
            assert p.wait_for_subscriptions(2, 10.0)
            p.publish(samples[topic])
        deadline = time.monotonic() + 10
        while sum(map(len, got.values())) < 8 and time.monotonic() < deadline:
            rt_fast.spin_once(0.02)
            rt_slow.spin_once(0.02)
        for (name, topic), received in got.items():
            assert received == [samples[topic]] * 2, (name, topic, received)
    finally:
        rt_fast.close()
        rt_slow.close()


def test_conversion_failures_are_counted_not_raised(dds_env):
    from payload_id.ros.dds.types import Header, JointState, Time

    rt = DdsRuntime("rejects", loopback=True)
    seen = []
    sub = rt.create_subscription(TOPIC_JOINT_STATES, JS, seen.append)
    raw = rt._live_participant()
    from cyclonedds.pub import DataWriter

    from payload_id.ros.dds.runtime import endpoint_qos

    writer = DataWriter(raw, rt._topics["rt/joint_states"],
                        qos=endpoint_qos(("reliable", 10, "volatile"), None, writer=True))
    writer.write(JointState(header=Header(stamp=Time(sec=1, nanosec=0)), name=["a", "b"],
                            position=[1.0]))  # 1 position for 2 names
    writer.write(JointState(header=Header(stamp=Time(sec=2, nanosec=0)), name=["a"]))
    deadline = time.monotonic() + 10
    while sub.received + sub.rejected < 2 and time.monotonic() < deadline:
        rt.spin_once(0.05)
    assert (sub.received, sub.rejected) == (1, 1)
    assert seen == [StateSample(2_000_000_000, ("a",))]
    rt.close()


def test_create_errors(dds_env):
    rt = DdsRuntime("errs", loopback=True)
    with pytest.raises(DdsRuntimeError, match="no DDS type"):
        rt.create_publisher("odom", "nav_msgs/msg/Odometry")
    rt.create_publisher("x", JS)
    with pytest.raises(DdsRuntimeError, match="already used with type"):
        rt.create_publisher("x", "geometry_msgs/msg/InertiaStamped")
    with pytest.raises(DdsRuntimeError, match="history depth"):
        rt.create_publisher("y", JS, qos=("reliable", 0, "volatile"))
    with pytest.raises(ValueError, match="timer period"):
        rt.create_timer(0.0, lambda: None)
    with pytest.raises(ValueError, match="invalid topic name"):
        rt.create_subscription("a//b", JS, lambda s: None)
    rt.close()
    with pytest.raises(ValueError, match="invalid node name"):
        DdsRuntime("1node", loopback=True)
    with pytest.raises(ValueError, match="remapping a:=b c"):
        DdsRuntime("n", remappings=[("a", "b c")], loopback=True)


def test_timer_cancel_and_reset(dds_env):
    rt = DdsRuntime("timers", loopback=True)
    calls: list[str] = []
    a = rt.create_timer(0.002, lambda: calls.append("a"))
    b = rt.create_timer(0.002, lambda: calls.append("b"))
    b.cancel()
    deadline = time.monotonic() + 10
    while len(calls) < 5 and time.monotonic() < deadline:
        rt.spin_once(0.01)
    assert calls[:5] == ["a"] * 5 and b.calls == 0
    a.cancel()
    b.reset()  # re-armed
    calls.clear()
    while len(calls) < 3 and time.monotonic() < deadline:
        rt.spin_once(0.01)
    assert calls[:3] == ["b"] * 3 and a.is_canceled() and not b.is_canceled()
    rt.shutdown()
    n = b.calls
    rt.spin_once(0.01)
    assert b.calls == n  # nothing runs after shutdown
    rt.close()


def test_timer_skips_missed_periods():
    t = DdsTimer(1.0, lambda: None, now=0.0)
    assert t.next_due == 1.0
    t._advance(now=1.0)
    assert t.next_due == 2.0
    t._advance(now=5.5)  # the call due at 2.0 ran at 5.5: 3, 4 and 5 are skipped
    assert t.next_due == 6.0
    t._advance(now=6.0)
    assert t.next_due == 7.0


# ==========================================================================================
# names, environment, configuration


@pytest.mark.parametrize("name, ns, expected", [
    ("joint_states", "/arm", "/arm/joint_states"),
    ("joint_states", "", "/joint_states"),
    ("payload/estimate", "/robots/arm1", "/robots/arm1/payload/estimate"),
    ("/diagnostics", "/arm", "/diagnostics"),
    ("~/debug", "/arm", "/arm/node/debug"),
    ("~", "", "/node"),
])
def test_expand_topic_name(name, ns, expected):
    assert expand_topic_name(name, "node", ns) == expected


@pytest.mark.parametrize("bad", ["", "a//b", "a/", "1abc", "a/2b", "a b", "~x", "a-b", "é"])
def test_invalid_topic_names(bad):
    with pytest.raises(ValueError, match="invalid topic name"):
        expand_topic_name(bad, "node", "/arm")


def test_remapping_rules():
    rules = [("joint_states", "/robot/joints"), ("/arm/link_states", "links"),
             ("joint_states", "never_used"), ("~/x", "/y")]
    assert resolve_topic_name("joint_states", "n", "/arm", rules) == "/robot/joints"
    assert resolve_topic_name("/arm/joint_states", "n", "/arm", rules) == "/robot/joints"
    assert resolve_topic_name("link_states", "n", "/arm", rules) == "/arm/links"
    assert resolve_topic_name("~/x", "n", "/arm", rules) == "/y"
    assert resolve_topic_name("/diagnostics", "n", "/arm", rules) == "/diagnostics"
    assert resolve_topic_name("joint_states", "n", "/other", rules) == "/robot/joints"
    assert resolve_topic_name("link_states", "n", "/other", rules) == "/other/link_states"
    assert dds_topic_name("/arm/joint_states") == "rt/arm/joint_states"
    with pytest.raises(ValueError):
        dds_topic_name("joint_states")


def test_runtime_resolves_like_the_functions(dds_env):
    rt = DdsRuntime("ident", "arm/", remappings=[("link_states", "/sensors/links")],
                    loopback=True)
    assert rt.namespace == "/arm"
    assert rt.resolve("joint_states") == "/arm/joint_states"
    assert rt.resolve("link_states") == "/sensors/links"
    assert rt.resolve("/diagnostics") == "/diagnostics"
    sub = rt.create_subscription("link_states", JS, lambda s: None)
    assert sub.fq_name == "/sensors/links"
    assert "rt/sensors/links" in rt._topics
    rt.close()


def test_domain_id_from_env():
    assert domain_id_from_env({}) == 0
    assert domain_id_from_env({"ROS_DOMAIN_ID": ""}) == 0
    assert domain_id_from_env({"ROS_DOMAIN_ID": " 42 "}) == 42
    assert domain_id_from_env({"ROS_DOMAIN_ID": "232"}) == 232
    with pytest.raises(ValueError, match="not an integer"):
        domain_id_from_env({"ROS_DOMAIN_ID": "x"})
    with pytest.raises(ValueError, match="outside"):
        domain_id_from_env({"ROS_DOMAIN_ID": "233"})


def test_discovery_info_mode():
    from payload_id.ros.dds.runtime import discovery_info_mode

    assert discovery_info_mode(None, {}) is None
    assert discovery_info_mode(None, {"PAYLOAD_ID_DDS_DISCOVERY_INFO": "Jazzy"}) == "iron"
    assert discovery_info_mode(None, {"PAYLOAD_ID_DDS_DISCOVERY_INFO": "humble"}) == "humble"
    assert discovery_info_mode(False, {}) is None
    assert discovery_info_mode("0", {"PAYLOAD_ID_DDS_DISCOVERY_INFO": "iron"}) is None
    # on means a generation: the layouts differ on the wire (Humble 24-byte Gid, Iron 16)
    for vague in (True, "1", "true", "on", "foxy"):
        with pytest.raises(ValueError, match="'humble' .* or 'iron'"):
            discovery_info_mode(vague, {})


def test_cyclonedds_uri_selection():
    uri = LOOPBACK_CONFIG.as_uri()
    env: dict[str, str] = {}
    assert configure_cyclonedds_uri(None, env) is None and env == {}
    assert configure_cyclonedds_uri(True, env) == uri and env["CYCLONEDDS_URI"] == uri
    user = {"CYCLONEDDS_URI": "file:///etc/mine.xml"}
    assert configure_cyclonedds_uri(None, user) == "file:///etc/mine.xml"  # respected
    assert configure_cyclonedds_uri(False, user) == "file:///etc/mine.xml"
    forced = {"CYCLONEDDS_URI": "file:///etc/mine.xml", "PAYLOAD_ID_DDS_LOOPBACK": "1"}
    assert configure_cyclonedds_uri(None, forced) == uri  # asked for: loopback wins
    assert configure_cyclonedds_uri(True, {"CYCLONEDDS_URI": "x"}) == uri
    assert configure_cyclonedds_uri(None, {"PAYLOAD_ID_DDS_LOOPBACK": "0"}) is None
    assert configure_cyclonedds_uri(None, {"ROS_LOCALHOST_ONLY": "1"}) == uri
    assert configure_cyclonedds_uri(None, {"ROS_LOCALHOST_ONLY": "0"}) is None
    assert configure_cyclonedds_uri(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "localhost"}) == uri
    assert configure_cyclonedds_uri(None, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}) is None


def test_loopback_config_content():
    root = ET.parse(LOOPBACK_CONFIG).getroot()
    ns = {"c": "https://cdds.io/config"}
    dom = root.find("c:Domain", ns)
    assert dom.find("c:General/c:AllowMulticast", ns).text == "false"
    iface = dom.find("c:General/c:Interfaces/c:NetworkInterface", ns)
    assert iface.get("address") == "127.0.0.1" and iface.get("multicast") == "false"
    assert [p.get("Address") for p in dom.findall("c:Discovery/c:Peers/c:Peer", ns)] == \
        ["127.0.0.1"]
    assert dom.find("c:Discovery/c:ParticipantIndex", ns).text == "auto"
    assert int(dom.find("c:Discovery/c:MaxAutoParticipantIndex", ns).text) >= 8


# ==========================================================================================
# ROS 2 arguments


def test_args_split_app_and_ros(tmp_path):
    params = tmp_path / "p.yaml"
    # "sim" is the entry of /sim only (rcl): the node /arm/sim gets "arm: sim:"
    params.write_text("/**:\n  ros__parameters:\n    period_s: 0.002\n    name: file\n"
                      "sim:\n  ros__parameters:\n    steps: 5\n"
                      "arm:\n  sim:\n    ros__parameters:\n      depth: 2\n")
    argv = ["--steps", "3", "--ros-args", "-r", "__node:=sim", "-r", "__ns:=/arm",
            "--params-file", str(params), "-p", "period_s:=0.001", "-p", "flag:=true",
            "-p", "gains:=[1.0, 2.5]", "-p", "label:=hello", "-p", "n:=7", "-p", "empty:=''",
            "-r", "joint_states:=/robot/joints", "-r", "other:joint_states:=/x",
            "--log-level", "DEBUG", "--", "tail"]
    parsed = parse_ros_args(argv)
    assert parsed.app_args == ("--steps", "3", "tail")
    assert parsed.node_name("simulator") == "sim"
    assert parsed.namespace() == "/arm"
    assert parsed.remap_rules("sim") == (("joint_states", "/robot/joints"),)
    assert parsed.remap_rules("other") == (("joint_states", "/robot/joints"),
                                           ("joint_states", "/x"))
    assert parsed.log_level == "debug"
    values = parsed.parameters("sim", "/arm")
    assert values == {"period_s": 0.001, "name": "file", "depth": 2, "flag": True,
                      "gains": [1.0, 2.5], "label": "hello", "n": 7, "empty": ""}
    assert type(values["n"]) is int and type(values["period_s"]) is float
    assert isinstance(parsed.parameter_sources[0], ParamsFile)
    assert parsed.parameter_sources[1] == ParamOverride("period_s", 0.001)


def test_args_order_decides_precedence(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text("/**:\n  ros__parameters:\n    x: 1\n")
    first = parse_ros_args(["--ros-args", "-p", "x:=2", "--params-file", str(params)])
    assert first.parameters("n") == {"x": 1}
    second = parse_ros_args(["--ros-args", "--params-file", str(params), "-p", "x:=2"])
    assert second.parameters("n") == {"x": 2}
    node_specific = parse_ros_args(["--ros-args", "-p", "other:x:=3", "-p", "n:x:=4"])
    assert node_specific.parameters("n") == {"x": 4}


def test_node_options():
    opts = node_options(["a", "--ros-args", "-r", "__node:=ident2", "-r", "__ns:=/r1",
                         "--log-level", "ident2:=warn", "-r", "identifier:js:=/j",
                         "-e", "/secure"], "identifier")
    assert (opts.node_name, opts.namespace, opts.log_level, opts.enclave) == \
        ("ident2", "/r1", "warn", "/secure")
    assert opts.remappings == (("js", "/j"),)
    assert opts.app_args == ("a",)
    plain = node_options([], "identifier", "/ns")
    assert (plain.node_name, plain.namespace, plain.log_level, plain.enclave) == \
        ("identifier", "/ns", "info", "/")


def test_from_args_builds_the_runtime(dds_env):
    rt = DdsRuntime.from_args(["7", "--ros-args", "-r", "__ns:=/arm", "-p", "steps:=9",
                               "-r", "joint_states:=js"], "simulator")
    assert (rt.node_name, rt.namespace, rt.params, rt.app_args) == \
        ("simulator", "/arm", {"steps": 9}, ("7",))
    assert rt.resolve("joint_states") == "/arm/js"
    rt.close()


@pytest.mark.parametrize("argv, match", [
    (["--ros-args", "--bogus"], "unknown ROS argument '--bogus'"),
    (["--ros-args", "-p"], "-p needs a value"),
    (["--ros-args", "-p", "novalue"], "expected 'name:=value'"),
    (["--ros-args", "-p", "x:="], "no value"),
    (["--ros-args", "-p", "x:=[1, 2.5]"], "one type"),
    (["--ros-args", "-r", "__ns:=arm"], "fully qualified"),
    (["--ros-args", "-r", "__ns:=/arm/"], "fully qualified"),
    (["--ros-args", "-p", "x:=[1, *a]"], "aliases"),
    (["--ros-args", "-p", "x:={a: 1}"], "cannot be a mapping"),
    (["--ros-args", "-p", "x:=[1, a]"], "one type"),
    (["--ros-args", "-p", "x:=[1"], "not valid YAML"),
    (["--ros-args", "-p", "1x:=1"], "invalid parameter name"),
    (["--ros-args", "-p", "qos_overrides./joint_states.subscription.depth:=10"],
     "QoS overrides are not supported"),
    (["--ros-args", "-r", "__node:=bad name"], "invalid node name"),
    (["--ros-args", "-r", "__ns:=/a//b c"], "invalid namespace"),
    (["--ros-args", "-r", "a:="], "empty replacement"),
    (["--ros-args", "--log-level", "loud"], "level must be one of"),
    (["--ros-args", "--params-file"], "needs a value"),
])
def test_bad_args(argv, match):
    with pytest.raises(RosArgsError, match=match):
        parse_ros_args(argv)


def test_ignored_ros_switches_and_namespaces():
    parsed = parse_ros_args(["--ros-args", "--enable-rosout-logs", "--log-config-file", "f",
                             "--disable-stdout-logs"])
    assert parsed.has_ros_args and parsed.app_args == ()
    assert normalize_namespace("/") == "" and normalize_namespace("a/b") == "/a/b"
    assert parse_ros_args(["--ros-args", "-r", "__ns:=/"]).namespace() == ""


if __name__ == "__main__":
    ROLES[sys.argv[1]](sys.argv[2:])


def test_record_with_nothing_to_record_says_so(dds_env, tmp_path):
    # a recorder that matched no publisher (other domain, namespace or --loopback choice)
    # wrote an empty bag and exited 0 without a word
    out = tmp_path / "empty_bag"
    r = subprocess.run([sys.executable, "-m", "payload_id.cli", "record", str(out),
                        "--loopback", "--duration", "0.5"], env=dds_env, capture_output=True,
                       text=True, timeout=60, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert "wrote 0 message(s)" in r.stdout
    assert "warning: nothing was recorded" in r.stderr and "--loopback" in r.stderr
    assert (out / "metadata.yaml").exists()
