"""`payload-id simulate | identify | sensitivity` as a user runs them."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "payload_id.cli", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=120)


@pytest.mark.parametrize("ext,params", [(".csv", "paper_strain_gauges.yaml"),
                                        (".npz", "paper_full_states.yaml")])
def test_simulate_then_identify_writes_json(tmp_path, ext, params):
    data = tmp_path / f"rec{ext}"
    r = run("simulate", str(data), "--params-file", params, "--mass", "120", "--inertia", "250")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "est.json"
    r = run("identify", str(data), "--params-file", params, "--json", str(out))
    assert r.returncode == 0, r.stderr + r.stdout
    est = json.loads(out.read_text())
    assert est["status"] == "OK"
    assert est["mass"] == pytest.approx(120.0, rel=1e-4)
    assert est["inertia"] == pytest.approx(250.0, rel=1e-4)
    assert "mass" in r.stdout and "OK" in r.stdout


def test_identify_names_missing_channels_and_bad_parameters(tmp_path):
    data = tmp_path / "rec.csv"
    assert run("simulate", str(data), "--params-file", "paper_strain_gauges.yaml").returncode == 0
    r = run("identify", str(data), "--params-file", "paper_full_states.yaml")
    assert r.returncode == 2 and "eta_1" in r.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    plant:\n      density: -3.0\n")
    r = run("identify", str(data), "--params-file", str(bad))
    assert r.returncode == 2 and "plant.density" in r.stderr
    broken = tmp_path / "broken.csv"
    broken.write_text("t,tau,theta\n0,1\n")
    r = run("identify", str(broken), "--params-file", "paper_strain_gauges.yaml")
    assert r.returncode != 0 and "broken.csv:2" in r.stderr


def test_identify_flags_noise_free_zero_torque_as_error(tmp_path):
    import numpy as np

    data = tmp_path / "zero.npz"
    assert run("simulate", str(data)).returncode == 0
    z = dict(np.load(data))
    z["tau"] = np.zeros_like(z["tau"])
    np.savez(data, **z)
    r = run("identify", str(data))
    assert r.returncode == 1 and "no excitation" in r.stdout


def test_bad_inputs_and_outputs_are_errors_before_any_work(tmp_path):
    """A params file that is missing or out of range, or an output that cannot be written, is
    an `error:` line with status 2 (simulate had raised a traceback; identify had computed the
    estimate and then lost it in a traceback)."""
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    plant:\n      density: -3.0\n")
    (tmp_path / "dir.csv").mkdir()
    (tmp_path / "bin.csv").write_bytes(bytes(range(256)) * 4)
    (tmp_path / "bad.npz").write_bytes(b"not a zip archive")
    for args, text in (
            (["simulate", str(tmp_path / "r.npz"), "--params-file", str(bad)], "plant.density"),
            (["simulate", str(tmp_path / "r.npz"), "--params-file", "nope.yaml"], "not found"),
            (["simulate", str(tmp_path / "no" / "r.npz")], "does not exist"),
            (["simulate", str(tmp_path / "r.txt")], "expected a .npz or .csv"),
            (["identify", str(tmp_path / "r.npz"), "--json", str(tmp_path / "no" / "e.json")],
             "does not exist"),
            (["identify", str(tmp_path / "missing.csv")], "data file"),  # had exited 1
            (["identify", str(tmp_path / "bad.yaml")], "expected a .npz or .csv"),
            (["identify", str(tmp_path / "dir.csv")], "cannot be read"),      # a directory
            (["identify", str(tmp_path / "bin.csv")], "cannot be read"),      # binary bytes
            (["identify", str(tmp_path / "bad.npz")], "cannot be read")):     # not a zip
        r = run(*args)
        assert r.returncode == 2 and "error: " in r.stderr and text in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr
    assert not (tmp_path / "r.npz").exists()


def test_cli_without_the_optional_extras_names_the_extra_to_install(tmp_path):
    # `pip install .` alone (no extras): --help and the core commands work; a command that needs
    # an extra says which, exit 2 (every command had crashed on the bag package's mcap import)
    code = ("import sys\n"
            "for m in ('mcap', 'rosbags', 'zstandard', 'cyclonedds'):\n"
            "    sys.modules[m] = None  # as if not installed\n"
            "from payload_id.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")

    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}

    def run(*args):
        return subprocess.run([sys.executable, "-c", code, *args], capture_output=True,
                              text=True, timeout=120, cwd=tmp_path, env=env)

    r = run("--help")
    assert r.returncode == 0 and "replay" in r.stdout and "record" in r.stdout, r.stderr
    for args in (["replay", str(tmp_path / "bag")], ["record", str(tmp_path / "out")]):
        r = run(*args)
        assert r.returncode == 2, (args, r.stderr)
        assert "part of the 'bag' extra: pip install 'payload_id[bag]'" in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
    csv = tmp_path / "rec.csv"
    assert run("simulate", str(csv)).returncode == 0 and csv.exists()
    # an installed package that fails inside (here a missing submodule) is a real error, not
    # "install the extra": the traceback names the module
    broken = code.replace("('mcap', 'rosbags', 'zstandard', 'cyclonedds')", "('rosbags.rosbag2',)")
    r = subprocess.run([sys.executable, "-c", broken, "replay", str(tmp_path / "bag")],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert r.returncode != 0 and "rosbags.rosbag2" in r.stderr and "extra" not in r.stderr, \
        r.stderr
    r = run("identify", str(csv), "--method", "modal")
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr
