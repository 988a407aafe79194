"""``payload-id demo``: simulator and identifier as two processes over loopback DDS.

A shortened scenario (7.5 s simulated, payload change at 3.5 s between the first two bursts):
the printed estimates must match the printed truth within the accuracy the identifier states
(and 0.5 %), nothing may be lost, the demo must exit 0 and leave no node process behind --
also when it is interrupted with SIGINT. Skipped only if cyclonedds is not importable.
"""
from __future__ import annotations

import os
import random
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from optional import require_extra

require_extra("dds")  # the demo runs on the built-in DDS runtime

ROOT = Path(__file__).resolve().parent.parent
RUN_TIMEOUT_S = 120.0
ROW = re.compile(
    r"^\s+(?P<end>\d+\.\d+) s\s+(?P<m>[\d.]+) ± (?P<sm>[\d.e+-]+)\s+(?P<tm>[\d.]+)\s+"
    r"(?P<em>[+-][\d.]+) %\s+(?P<j>[\d.]+) ± (?P<sj>[\d.e+-]+)\s+(?P<tj>[\d.]+)\s+"
    r"(?P<ej>[+-][\d.]+) %\s+(?P<status>[A-Z]+)$")


def _demo_command(*extra: str) -> list[str]:
    domain = random.SystemRandom().randint(100, 232)
    return [sys.executable, "-m", "payload_id.cli", "demo", "--duration", "7.5",
            "--change-at", "3.5", "--domain-id", str(domain), "--timeout", "100", *extra]


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = str(ROOT) + (os.pathsep + env["PYTHONPATH"]
                                     if env.get("PYTHONPATH") else "")
    env.pop("CYCLONEDDS_URI", None)
    return env


def _child_pids(output: str) -> dict[str, int]:
    return {name: int(pid) for name, pid in re.findall(r"(\w+) \(pid (\d+)\)", output)}


def _gone(pid: int) -> bool:
    """True if ``pid`` no longer runs (reaped, or at most a zombie awaiting its parent)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def _assert_children_gone(output: str) -> None:
    pids = _child_pids(output)
    assert set(pids) == {"identifier", "simulator"}, output
    deadline = time.monotonic() + 5
    while not all(map(_gone, pids.values())) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert all(map(_gone, pids.values())), f"left behind: {pids}"


def test_demo_identifies_both_payloads_loses_nothing_and_exits_cleanly():
    proc = subprocess.run(_demo_command(), cwd=str(ROOT), env=_env(), capture_output=True,
                          text=True, timeout=RUN_TIMEOUT_S)
    out = proc.stdout
    assert proc.returncode == 0, out + proc.stderr
    rows = [m.groupdict() for m in map(ROW.match, out.splitlines()) if m]
    assert [r["end"] for r in rows] == ["1.800", "6.800"], out  # one window per burst
    truths = [(float(r["tm"]), float(r["tj"])) for r in rows]
    assert truths == [(100.0, 200.0), (150.0, 300.0)], out  # the change at 3.5 s is tracked
    for r in rows:
        assert r["status"] == "OK", out
        for est, sd, truth in ((r["m"], r["sm"], r["tm"]), (r["j"], r["sj"], r["tj"])):
            err = abs(float(est) - float(truth))
            # the stated uncertainty holds (5 SD) and the accurate method is accurate
            assert err <= 5 * float(sd) and err <= 0.005 * float(truth), (r, out)
    assert "payload changed to 150 kg, 300 kg m^2" in out
    m = re.search(r"simulator: (\d+) steps published", out)
    assert m and int(m.group(1)) == 7500, out
    assert re.search(r"received 7500 joint_states \+ 7500 link_states, paired 7500; lost 0 "
                     r"\(gaps 0, missing 0, unpaired 0, rejected 0", out), out
    assert "method 'ml'" in out and "--compare paper" in out  # names the comparison
    assert "nodes stopped (identifier 0, simulator 0)" in out
    _assert_children_gone(out)


def test_demo_interrupted_stops_its_nodes_and_exits_zero():
    proc = subprocess.Popen(_demo_command("--real-time-factor", "2"), cwd=str(ROOT),
                            env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    lines: list[str] = []
    try:
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while time.monotonic() < deadline:  # until the first estimate is printed
            ready, _, _ = select.select([proc.stdout], [], [], 0.2)
            if ready:
                line = proc.stdout.readline()
                if not line:
                    break
                lines.append(line)
                if ROW.match(line.rstrip("\n")):
                    break
        assert lines and ROW.match(lines[-1].rstrip("\n")), "".join(lines)
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        rest, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
    out = "".join(lines) + rest
    assert proc.returncode == 0, out + err
    assert "interrupted (SIGINT): stopping the nodes" in out
    assert "nodes stopped (identifier 0, simulator 0)" in out, out
    assert "lost 0" in out  # the identifier flushed its final counters on SIGINT
    _assert_children_gone(out)
