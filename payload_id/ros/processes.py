"""The node executables as child processes on the built-in DDS runtime, loopback only.

One place for what the demo, the benchmarks, the soak script and the process tests need to run
``simulator`` / ``identifier`` processes: the child environment (domain, loopback-only
cyclonedds config, this source tree on ``PYTHONPATH``, BLAS threads), the command line, ``-p``
arguments that keep ROS 2 static typing, a bounded stop, and the /proc readings of a child.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any, Mapping, Sequence

from payload_id.ros.dds import LOOPBACK_CONFIG
from payload_id.threads import BLAS_ENV

#: the directory that holds the ``payload_id`` package (put first on the children's path)
SOURCE_ROOT = Path(__file__).resolve().parent.parent.parent
#: ``python -m`` entry of the two node executables
NODE_MODULE = "payload_id.ros.executables"


def node_env(domain_id: int, *, blas_threads: int = 1,
             extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a node process: ``ROS_DOMAIN_ID``, DDS on loopback only (the shipped
    cyclonedds config, replacing any ``CYCLONEDDS_URI`` of the parent), this source tree first
    on ``PYTHONPATH``, ``blas_threads`` BLAS threads (0: as inherited), then ``extra``."""
    env = dict(os.environ)
    path = env.get("PYTHONPATH")
    env.update({"ROS_DOMAIN_ID": str(int(domain_id)), "PAYLOAD_ID_DDS_LOOPBACK": "1",
                "CYCLONEDDS_URI": LOOPBACK_CONFIG.as_uri(),
                "PYTHONPATH": str(SOURCE_ROOT) + (os.pathsep + path if path else "")})
    if blas_threads > 0:
        env.update({k: str(blas_threads) for k in BLAS_ENV})
    env.update(extra or {})
    return env


def param_args(values: Mapping[str, Any]) -> list[str]:
    """``-p name:=value`` arguments; floats keep their decimal point (ROS 2 parameters are
    statically typed: ``1`` would be an integer), booleans are ``true``/``false``."""
    out: list[str] = []
    for name, v in values.items():
        text = ("true" if v else "false") if isinstance(v, bool) else \
            repr(float(v)) if isinstance(v, float) else str(v)
        out += ["-p", f"{name}:={text}"]
    return out


def node_command(role: str, params_file: str | Path | None = None,
                 ros_args: Sequence[str] = ()) -> list[str]:
    """``python -m payload_id.ros.executables ROLE --dds --loopback --ros-args
    [--params-file F] ROS_ARGS...``."""
    cmd = [sys.executable, "-m", NODE_MODULE, role, "--dds", "--loopback", "--ros-args"]
    if params_file is not None:
        cmd += ["--params-file", str(params_file)]
    return cmd + list(ros_args)


def stop_process(proc: subprocess.Popen, sig: int = signal.SIGINT,
                 timeout_s: float = 15.0) -> int | None:
    """Send ``sig`` if ``proc`` still runs and wait ``timeout_s``; its exit status, or None
    when it had to be killed (SIGKILL)."""
    if proc.poll() is None:
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass
    try:
        return proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=5)
        return None


def rss_kb(pid: int) -> int | None:
    """Resident set size [kB] of a process (``VmRSS`` of /proc/<pid>/status); None if gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except (OSError, ValueError, IndexError):
        return None
    return None


def cpu_seconds(pid: int) -> float | None:
    """utime + stime [s] of a process, all its threads (/proc/<pid>/stat); None if gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    except (OSError, ValueError, IndexError):
        return None


__all__ = ["NODE_MODULE", "SOURCE_ROOT", "cpu_seconds", "node_command", "node_env",
           "param_args", "rss_kb", "stop_process"]


_STOPPED = re.compile(r"stopped after (\d+) steps(?:.*?real-time factor ([\d.]+))?")


def simulator_stop(log: str) -> tuple[int | None, float | None]:
    """(steps, achieved real-time factor) from the simulator's last ``stopped after N steps
    ... real-time factor R`` log line (payload_id.ros.executables); None where absent."""
    found = _STOPPED.findall(log)
    if not found:
        return None, None
    steps, rtf = found[-1]
    return int(steps), (float(rtf) if rtf else None)
