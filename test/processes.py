"""Start, watch and stop the suite's executables as real processes (a helper for the tests).

Every process runs on the built-in DDS runtime confined to loopback: ``--loopback`` on the
command line, ``PAYLOAD_ID_DDS_LOOPBACK=1`` and ``CYCLONEDDS_URI`` pointing at the shipped
``cyclonedds-loopback.xml`` in its environment, so nothing leaves 127.0.0.0/8. Each test picks
its own ``ROS_DOMAIN_ID`` (:func:`random_domain`) so that tests running at the same time do not
see each other. Every wait is bounded; a process that does not stop in time fails the test
(and is killed).

Typical use::

    env = dds_env(random_domain())
    with ProcessGroup(env, tmp_path) as procs:
        sim = procs.start("sim", node_cmd("simulator", ["-p", "duration:=5.0"]))
        ident = procs.start("ident", node_cmd("identifier"))
        assert wait(sim, 60) == 0
        assert stop(ident, signal.SIGINT) == 0
        text = ident.err_text()
"""
from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import pytest

from payload_id.ros.processes import node_command, node_env, param_args, rss_kb, simulator_stop, stop_process

ROOT = Path(__file__).resolve().parent.parent
PARAMS_FULL = ROOT / "msg_configs" / "paper_full_states.yaml"
PARAMS_STRAIN = ROOT / "msg_configs" / "paper_strain_gauges.yaml"
#: longest wait [s] for a process to exit after a signal
EXIT_TIMEOUT_S = 15.0
CLI = (sys.executable, "-m", "payload_id.cli")
#: what colcon writes beside the sources (a workspace-in-the-repository build)
COLCON_DIRS = ("build", "install", "log")


def repository_files(suffix: str, skip: Iterable[str] = ()) -> list[Path]:
    """Every file of the repository ending in ``suffix``, sorted, outside dot directories,
    :data:`COLCON_DIRS` and the directories named in ``skip``."""
    skipped = set(COLCON_DIRS) | set(skip)
    found = []
    for root, dirs, files in os.walk(ROOT):
        dirs[:] = [d for d in dirs if not d.startswith(".") and d not in skipped]
        found += [Path(root, f) for f in files if f.endswith(suffix)]
    return sorted(found)


def random_domain(lo: int = 100, hi: int = 200) -> int:
    """A ROS_DOMAIN_ID in [lo, hi] (CycloneDDS accepts 0..232)."""
    return random.randint(lo, hi)


def dds_env(domain: int, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process (:func:`payload_id.ros.processes.node_env`): this
    repository first on PYTHONPATH, ``domain``, loopback-only DDS, one BLAS thread."""
    return node_env(domain, extra=extra)


@contextmanager
def domain_in_this_process(env: Mapping[str, str]) -> Iterator[None]:
    """Set ROS_DOMAIN_ID and the loopback switch of ``env`` in ``os.environ`` (for in-process
    DDS participants such as ``replay`` or a monitor), restored afterwards."""
    keys = ("ROS_DOMAIN_ID", "PAYLOAD_ID_DDS_LOOPBACK")
    old = {k: os.environ.get(k) for k in keys}
    os.environ.update({k: env[k] for k in keys})
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def params(values: Mapping[str, Any]) -> list[str]:
    """``-p name:=value`` arguments (:func:`payload_id.ros.processes.param_args`)."""
    return param_args(values)


def node_cmd(role: str, ros_args: Sequence[str] = (), params_file: Path | None = PARAMS_FULL
             ) -> list[str]:
    """Command line of the ``simulator`` / ``identifier`` executable on the DDS runtime."""
    return node_command(role, params_file, ros_args)


def record_cmd(out: Path, *args: str) -> list[str]:
    """Command line of ``payload-id record OUT --loopback ...``."""
    return [*CLI, "record", str(out), "--loopback", *args]


class Process(subprocess.Popen):
    """A Popen whose stdout and stderr go to ``<log_dir>/<name>.out`` / ``.err``."""

    name: str
    out_path: Path
    err_path: Path

    def out_text(self) -> str:
        return self.out_path.read_text(errors="replace") if self.out_path.exists() else ""

    def err_text(self) -> str:
        return self.err_path.read_text(errors="replace") if self.err_path.exists() else ""

    def logs(self, tail: int = 3000) -> str:
        return (f"--- {self.name} (pid {self.pid}, rc {self.returncode}) stderr:\n"
                f"{self.err_text()[-tail:]}\n--- stdout:\n{self.out_text()[-tail:]}")

    def rss_kb(self) -> int | None:
        return rss_kb(self.pid)


def start(name: str, cmd: Sequence[str], env: Mapping[str, str], log_dir: Path) -> Process:
    """Start ``cmd`` in the repository root; stdout/stderr to files in ``log_dir``."""
    log_dir.mkdir(parents=True, exist_ok=True)
    out_path, err_path = log_dir / f"{name}.out", log_dir / f"{name}.err"
    with out_path.open("w") as out, err_path.open("w") as err:
        proc = Process(list(cmd), env=dict(env), cwd=str(ROOT), stdout=out, stderr=err,
                       stdin=subprocess.DEVNULL)
    proc.name, proc.out_path, proc.err_path = name, out_path, err_path
    return proc


def kill(proc: subprocess.Popen) -> None:
    """SIGKILL ``proc`` if it still runs and reap it."""
    if proc.poll() is None:
        proc.kill()
    try:
        proc.wait(timeout=5)
    except subprocess.TimeoutExpired:  # pragma: no cover - a zombie that cannot be reaped
        pass


def _describe(proc: subprocess.Popen) -> str:
    return proc.logs() if isinstance(proc, Process) else str(proc.args)[:200]


def wait(proc: subprocess.Popen, timeout: float) -> int:
    """Exit status of ``proc`` within ``timeout`` s; otherwise kill it and fail the test."""
    try:
        return proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        kill(proc)
        pytest.fail(f"process did not exit within {timeout} s:\n{_describe(proc)}")


def stop(proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = EXIT_TIMEOUT_S
         ) -> int:
    """Send ``sig`` (if it still runs) and return its exit status; a process that does not
    exit within ``timeout`` s is killed and fails the test."""
    rc = stop_process(proc, sig, timeout)  # kills it when it does not stop in time
    if rc is None:
        pytest.fail(f"process did not stop within {timeout} s of signal {sig}:\n"
                    f"{_describe(proc)}")
    return rc


def wait_until(condition: Callable[[], bool], timeout: float, what: str, *,
               alive: Iterable[subprocess.Popen] = (), spin: Callable[[], Any] | None = None,
               poll_s: float = 0.05) -> None:
    """Poll ``condition`` (calling ``spin`` between polls, else sleeping ``poll_s``) until it is
    true; fail if ``timeout`` s pass or a process of ``alive`` exits first."""
    alive = list(alive)
    deadline = time.monotonic() + timeout
    while not condition():
        for p in alive:
            if p.poll() is not None:
                pytest.fail(f"waiting for {what}: a process exited (rc {p.returncode}):\n"
                            f"{_describe(p)}")
        if time.monotonic() > deadline:
            logs = "\n".join(_describe(p) for p in alive)
            pytest.fail(f"waiting for {what}: not within {timeout} s\n{logs}")
        if spin is not None:
            spin()
        else:
            time.sleep(poll_s)


class ProcessGroup:
    """Processes of one test: started with :meth:`start`, every one still running at the end
    of the ``with`` block is killed (so a failing test leaves nothing behind)."""

    def __init__(self, env: Mapping[str, str], log_dir: Path):
        self.env = dict(env)
        self.log_dir = Path(log_dir)
        self.procs: dict[str, Process] = {}

    def start(self, name: str, cmd: Sequence[str]) -> Process:
        proc = start(name, cmd, self.env, self.log_dir)
        self.procs[name] = proc
        return proc

    def __getitem__(self, name: str) -> Process:
        return self.procs[name]

    def kill_all(self) -> None:
        for p in self.procs.values():
            kill(p)

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.kill_all()


def simulator_steps(log: str) -> int:
    """Steps the simulator made, from its ``stopped after N steps`` log line."""
    steps, _ = simulator_stop(log)
    assert steps is not None, f"no 'stopped after N steps' in the simulator log:\n{log[-3000:]}"
    return steps


__all__ = ["CLI", "EXIT_TIMEOUT_S", "PARAMS_FULL", "PARAMS_STRAIN",
           "Process", "ProcessGroup", "ROOT", "dds_env", "domain_in_this_process", "kill",
           "node_cmd", "params", "random_domain", "record_cmd", "rss_kb", "simulator_steps",
           "start", "stop", "wait", "wait_until"]
