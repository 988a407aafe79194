"""``colcon build`` of this package, as a ROS 2 user runs it, and the installed executables as
``ros2 run payload_id <executable>`` starts them.

colcon-core and colcon-ros (the ``test`` extra) build the package with the ament_python task
that a ROS 2 workspace uses: ``setup.py`` with ``setup.cfg``'s script directories, the data
files of ``package.xml``, the launch file, the params files and the ament index marker. No ROS 2
installation is needed for that. ``ros2 run`` itself is not installed here: it looks the package
up in ``AMENT_PREFIX_PATH`` (the prefix whose ``share/ament_index/resource_index/packages``
holds the package's marker, as ament_index_python's ``get_package_prefix``) and executes
``<prefix>/lib/<package>/<executable>``; the test does the same lookup in the environment that
``install/setup.sh`` gives and runs those files, with the install space (not this source tree)
on ``PYTHONPATH``.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from optional import needs_extra, require_extra

require_extra("test")  # colcon-core and colcon-ros build the package
from processes import ROOT as REPO, random_domain  # noqa: E402
from payload_id.config import DEFAULT_MSG_CONFIG  # noqa: E402
from payload_id.ros.processes import NodePair, node_env, run_node_pair  # noqa: E402

PACKAGE = "payload_id"
#: the console scripts of setup.py, which ros2 run finds in <prefix>/lib/payload_id
EXECUTABLES = ("simulator", "identifier", "payload-id")
#: what a clone holds that colcon does not need (build products, virtual environments, caches)
IGNORED = shutil.ignore_patterns(".git", ".venv*", "build", "install", "log", "*.egg-info",
                                 "__pycache__", ".pytest_cache")


#: variables of this test's own environment that would point colcon or the built package at
#: something else than the fresh workspace
FOREIGN = ("PYTHONPATH", "AMENT_PREFIX_PATH", "COLCON_PREFIX_PATH", "CMAKE_PREFIX_PATH")


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in FOREIGN}
    env.update(extra)
    return env


def _colcon(workspace: Path, verb: str, *options: str) -> str:
    """``colcon VERB`` in ``workspace`` run by this Python (so the executables' shebang is the
    stack under test), with no user defaults (``COLCON_HOME`` in the workspace) and none of this
    pytest run's own variables; returns its output."""
    env = {k: v for k, v in _clean_env(COLCON_HOME=str(workspace / ".colcon")).items()
           if not k.startswith("PYTEST_")}
    done = subprocess.run([sys.executable, "-m", "colcon", "--log-base", str(workspace / "log"),
                           verb, "--base-paths", str(workspace / "src"),
                           "--build-base", str(workspace / "build"),
                           "--install-base", str(workspace / "install"), *options],
                          cwd=workspace, env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    assert f"Finished <<< {PACKAGE}" in done.stdout, done.stdout[-3000:]
    return done.stdout


def _build(workspace: Path, *options: str) -> Path:
    """A workspace with a copy of this repository in src/, built with ``colcon build``;
    returns its install directory."""
    shutil.copytree(REPO, workspace / "src" / PACKAGE, ignore=IGNORED)
    _colcon(workspace, "build", *options)
    return workspace / "install"


def _sourced_env(install: Path) -> dict[str, str]:
    """The environment after ``. install/setup.sh`` (a shell started without this test's
    PYTHONPATH, AMENT_PREFIX_PATH or COLCON_PREFIX_PATH)."""
    out = subprocess.run(["sh", "-c", f'. "{install / "setup.sh"}" && env -0'], env=_clean_env(),
                         capture_output=True, timeout=60, check=True).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    return env


def _package_prefix(env: dict[str, str]) -> Path:
    """ament_index_python.get_package_prefix(PACKAGE) in ``env``: the first prefix of
    AMENT_PREFIX_PATH that holds the package's marker in the ament resource index."""
    for prefix in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        marker = Path(prefix) / "share" / "ament_index" / "resource_index" / "packages" / PACKAGE
        if prefix and marker.is_file():
            return Path(prefix)
    pytest.fail(f"{PACKAGE} is in no prefix of AMENT_PREFIX_PATH={env.get('AMENT_PREFIX_PATH')!r}")


def _executable(prefix: Path, name: str) -> Path:
    """What ``ros2 run payload_id NAME`` executes: ros2pkg's get_executable_paths walks
    ``<prefix>/lib/<package>`` recursively for executable files and ros2run takes the one whose
    name matches (two of one name are an error there)."""
    found = [Path(root) / f for root, _, files in os.walk(prefix / "lib" / PACKAGE)
             for f in files if f == name and os.access(Path(root) / f, os.X_OK)]
    assert len(found) == 1, f"ros2 run would find {len(found)} executables named {name}: {found}"
    return found[0]


def _python(env: dict[str, str], code: str, cwd: Path) -> str:
    done = subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.strip()


def test_colcon_build_installs_what_ros2_run_and_ros2_launch_look_up(tmp_path) -> None:
    install = _build(tmp_path / "ws")
    env = _sourced_env(install)
    prefix = _package_prefix(env)
    assert prefix == install / PACKAGE                      # colcon's isolated layout
    share = prefix / "share" / PACKAGE
    assert (share / "package.xml").read_bytes() == (REPO / "package.xml").read_bytes()
    # ros2 launch payload_id payload_id.launch.py: share/<package>/launch
    assert sorted(p.name for p in (share / "launch").iterdir()) == \
        sorted(p.name for p in (REPO / "launch").glob("*.launch.py"))
    assert sorted(p.name for p in (share / "msg_configs").iterdir()) == \
        sorted(p.name for p in (REPO / "msg_configs").glob("*.yaml"))
    for name in EXECUTABLES:
        assert _executable(prefix, name).parent == prefix / "lib" / PACKAGE

    # the install space, not this source tree, is what the executables import, and the
    # params files come from its share directory (a cwd outside the repository)
    where = _python(env, "import payload_id.ros.executables as e, payload_id.config as c; "
                         f"print(e.__file__); print(c.find_msg_config('{DEFAULT_MSG_CONFIG}'))",
                    tmp_path)
    module, params = where.splitlines()
    assert Path(module).is_relative_to(prefix / "lib"), module
    assert Path(params) == share / "msg_configs" / DEFAULT_MSG_CONFIG

    # every executable answers --help as `ros2 run payload_id <name> --help` runs it
    for name in EXECUTABLES:
        done = subprocess.run([str(_executable(prefix, name)), "--help"], env=env,
                              cwd=tmp_path, capture_output=True, text=True, timeout=120)
        assert done.returncode == 0 and "usage:" in done.stdout, (name, done.stderr[-2000:])

    # `colcon test` finds and runs the package's tests (one of them here; the whole suite is
    # what the rest of this run is)
    out = _colcon(tmp_path / "ws", "test", "--pytest-args", "-k",
                  "test_science_core_imports_no_ros_dds_or_bag_code")
    assert "1 passed" in out, out[-3000:]
    assert (tmp_path / "ws" / "build" / PACKAGE / "pytest.xml").is_file()


@needs_extra("dds")  # the installed nodes run on the built-in DDS runtime here
def test_installed_simulator_and_identifier_identify_the_payload(tmp_path) -> None:
    """`ros2 run payload_id identifier` + `ros2 run payload_id simulator` from the install
    space (built-in DDS runtime, loopback), each given the installed params file as
    docs/ros2.md does (``--params-file $(ros2 pkg prefix payload_id)/share/payload_id/
    msg_configs/paper_full_states.yaml``): the identifier publishes estimates of the paper's
    payload (100 kg, 200 kg m^2)."""
    install = _build(tmp_path / "ws")
    sourced = _sourced_env(install)
    prefix = _package_prefix(sourced)
    domain = random_domain(100, 200)
    env = node_env(domain, extra={k: sourced[k] for k in ("PYTHONPATH", "AMENT_PREFIX_PATH")})
    programs = {role: [str(_executable(prefix, role))] for role in ("identifier", "simulator")}
    pair = run_node_pair(
        NodePair(), domain=domain, env=env, params_file=prefix / "share" / PACKAGE / "msg_configs" / "paper_full_states.yaml",
        identifier_args=["-p", "identification.method:=modal"],
        simulator_args=["-p", "duration:=4.0", "-p", "real_time_factor:=4.0",
                        "-p", "wait_for_subscribers:=1"],
        identifier_log=tmp_path / "identifier.log", simulator_log=tmp_path / "simulator.log",
        run_limit_s=90.0, cwd=tmp_path, programs=programs, wait_for_stepping_s=60.0)
    logs = (tmp_path / "identifier.log").read_text()[-2000:] + \
        (tmp_path / "simulator.log").read_text()[-2000:]
    assert pair.identifier.args[0] == programs["identifier"][0]       # the installed file ran
    assert pair.simulator.args[0] == programs["simulator"][0]
    assert pair.simulator_rc == 0 and pair.identifier_rc == 0, logs
    finals = pair.finals()
    assert finals and finals[-1]["paired"] == "4000", (finals, logs)   # every sample, paired
    assert pair.estimates, logs
    for _, _, mass, inertia in pair.estimates:
        assert abs(mass / 100.0 - 1) < 1e-3 and abs(inertia / 200.0 - 1) < 1e-3, logs


def test_symlink_install_runs_this_source_tree(tmp_path) -> None:
    """``colcon build --symlink-install`` (setup.py develop): the executables are installed,
    the launch file is a link into the build directory's copy, and the package imported is
    the workspace's source, so an edit there takes effect without a rebuild."""
    install = _build(tmp_path / "ws", "--symlink-install")
    env = _sourced_env(install)
    prefix = _package_prefix(env)
    launch = prefix / "share" / PACKAGE / "launch" / "payload_id.launch.py"
    assert launch.is_symlink() and launch.read_text() == \
        (REPO / "launch" / "payload_id.launch.py").read_text()
    module = _python(env, "import payload_id; print(payload_id.__file__)", tmp_path)
    assert Path(module).resolve().is_relative_to((tmp_path / "ws").resolve()), module
    assert not Path(module).resolve().is_relative_to(REPO), module
    # an edit of the workspace's source is what the next run imports
    source = tmp_path / "ws" / "src" / PACKAGE / "payload_id" / "__init__.py"
    source.write_text(source.read_text() + "\nEDITED_IN_THE_WORKSPACE = True\n")
    assert _python(env, "import payload_id; print(payload_id.EDITED_IN_THE_WORKSPACE)",
                   tmp_path) == "True"
    done = subprocess.run([str(_executable(prefix, "identifier")), "--help"], env=env,
                          cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "usage:" in done.stdout, done.stderr[-2000:]
