"""`payload-id simulate | identify | sensitivity` as a user runs them."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from optional import needs_extra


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
            (["identify", str(tmp_path / "bad.npz")], "not a .npz archive")):  # not a zip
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
        assert "part of the 'bag' extra: pip install '.[bag]' in the payload_id clone" \
            in r.stderr, r.stderr
        assert "Traceback" not in r.stderr
    r = run("demo")  # the same status as the other commands that miss an extra
    assert r.returncode == 2 and "pip install '.[dds]' in the payload_id clone" in r.stderr, \
        r.stderr
    # the node executables without cyclonedds: exit 2 too; with --dds the message is about
    # cyclonedds alone (rclpy was not tried), without it about both runtimes
    exe = code.replace("from payload_id.cli import main", "from payload_id.ros.executables import main")
    for args, text in ((["identifier", "--dds"], "--dds needs cyclonedds"),
                       (["simulator"], "neither rclpy nor cyclonedds")):
        r = subprocess.run([sys.executable, "-c", exe, *args], capture_output=True, text=True,
                           timeout=120, cwd=tmp_path, env=env)
        assert r.returncode == 2 and text in r.stderr and "'.[dds]'" in r.stderr, (args, r.stderr)
        assert "Traceback" not in r.stderr
    csv = tmp_path / "rec.csv"
    assert run("simulate", str(csv)).returncode == 0 and csv.exists()
    r = run("identify", str(csv), "--method", "modal")
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr


@needs_extra("bag")
def test_an_installed_extra_that_fails_inside_is_a_real_error_not_install_advice(tmp_path):
    # a missing submodule of an installed package: the traceback names the module, and no
    # "install the extra" advice hides it
    code = ("import sys\n"
            "sys.modules['rosbags.rosbag2'] = None\n"
            "from payload_id.cli import main\n"
            "sys.exit(main(sys.argv[1:]))\n")
    root = str(Path(__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": root + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = subprocess.run([sys.executable, "-c", code, "replay", str(tmp_path / "bag")],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path, env=env)
    assert r.returncode != 0 and "rosbags.rosbag2" in r.stderr and "extra" not in r.stderr, \
        r.stderr


@pytest.mark.parametrize("argv,text", [
    (["simulate", "r.csv", "--duration", "-1"], "--duration: -1 is not a number > 0"),
    (["simulate", "r.csv", "--dt", "0"], "--dt: 0 is not a number > 0"),
    (["simulate", "r.csv", "--noise", "-0.05"], "--noise: -0.05 is not a number >= 0"),
    (["simulate", "r.csv", "--seed", "-3"], "--seed: -3 is not an integer >= 0"),
    (["simulate", "r.csv", "--mass", "-1"], "--mass: -1 is not a number >= 0"),
    (["simulate", "r.csv", "--dt", "nan"], "--dt: 'nan' is not a finite number"),
    (["simulate", "r.csv", "--seed", "1.5"], "--seed: '1.5' is not an integer"),
    (["simulate", "r.csv", "--linear", "--nonlinear"], "not allowed with argument"),
    (["identify", "r.csv", "--method", "foo"], "--method: invalid choice: 'foo'"),
    (["identify", "r.csv", "--sample-rate", "0"], "--sample-rate: 0 is not a number > 0"),
    (["sensitivity", "--seeds", "0"], "--seeds: 0 is not an integer >= 1"),
    (["sensitivity", "--method", "foo"], "--method: invalid choice: 'foo'"),
    (["demo-inprocess", "--noise", "-1"], "--noise: -1 is not a number >= 0"),
    (["accuracy", "--seeds", "0"], "--seeds: 0 is not an integer >= 1"),
    (["accuracy", "--noise", "-0.1"], "--noise: -0.1 is not a number >= 0"),
    (["reproduce", "--runs", "0"], "--runs: 0 is not an integer >= 1"),
    (["reproduce", "--seed", "-1"], "--seed: -1 is not an integer >= 0"),
    (["demo", "--duration", "0"], "--duration: 0 is not a number > 0"),
    (["demo", "--real-time-factor", "-1"], "--real-time-factor: -1 is not a number >= 0"),
    (["demo", "--mass", "-5"], "--mass: -5 is not a number >= 0"),
    (["demo", "--change-at", "inf"], "--change-at: 'inf' is not a finite number"),
    (["record", "out", "--duration", "0"], "--duration: 0 is not a number > 0"),
    (["bench", "--repeats", "0"], "--repeats: 0 is not an integer >= 1"),
    (["bench", "--blas-threads", "-1"], "--blas-threads: -1 is not an integer >= 0")])
def test_out_of_range_options_are_usage_errors_before_any_work(argv, text, tmp_path,
                                                               monkeypatch, capsys):
    """Every numeric option of every subcommand is checked by argparse: status 2 and an
    `error: argument --x: ...` line saying what was wrong, no traceback (--duration -1 and
    --dt 0 had raised ValueError and ZeroDivisionError inside simulate)."""
    from payload_id.cli import main

    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "error: argument " in err and text in err, err
    assert not list(tmp_path.iterdir())  # nothing written


def test_simulate_uses_the_params_files_simulator_parameters(tmp_path):
    """sample_rate, noise_level, seed and excitation.* of the params file reach the record
    (they had been dropped without a word); options override them; identify checks the time
    column against the file's sample_rate."""
    import numpy as np

    params = tmp_path / "p500.yaml"
    params.write_text("/**:\n  ros__parameters:\n    sample_rate: 500.0\n"
                      "/**/simulator:\n  ros__parameters:\n    noise_level: 0.05\n    seed: 7\n"
                      "    excitation:\n      kind: prbs\n      amplitude: 20.0\n"
                      "      bit_time: 0.02\n      duration: 0.0\n")
    rec = tmp_path / "r.npz"
    r = run("simulate", str(rec), "--params-file", str(params), "--duration", "4")
    assert r.returncode == 0, r.stderr
    assert "500 Hz" in r.stdout and "prbs" in r.stdout and "noise 0.05, seed 7" in r.stdout
    z = np.load(rec)
    assert z["t"].size == 2000 and np.allclose(np.diff(z["t"]), 0.002)
    assert set(np.unique(z["tau"])) == {-20.0, 20.0}           # the PRBS, not the sine burst
    clean = tmp_path / "clean.npz"
    assert run("simulate", str(clean), "--params-file", str(params), "--duration", "4",
               "--noise", "0").returncode == 0
    resid = np.load(clean)["theta"] - z["theta"]
    assert 0.03 < np.std(resid) / np.sqrt(np.mean(z["theta"] ** 2)) < 0.07
    # the record's rate is the file's: identified with it; with the shipped 1 kHz file refused
    r = run("identify", str(rec), "--params-file", str(params), "--method", "ml")
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr
    r = run("identify", str(rec))
    assert r.returncode == 2 and "steps by 0.002 s (500 Hz)" in r.stderr \
        and "sample_rate of paper_full_states.yaml is 1000 Hz" in r.stderr, r.stderr
    r = run("identify", str(rec), "--sample-rate", "500", "--method", "ml")
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr


def test_simulate_refuses_what_a_record_cannot_hold_and_keeps_existing_files(tmp_path):
    change = tmp_path / "change.yaml"
    change.write_text("/**/simulator:\n  ros__parameters:\n    payload:\n"
                      "      change_time: 10.0\n")
    r = run("simulate", str(tmp_path / "c.npz"), "--params-file", str(change))
    assert r.returncode == 2 and "payload.change_time" in r.stderr and "one payload" in r.stderr
    assert not (tmp_path / "c.npz").exists()
    rec = tmp_path / "r.csv"
    assert run("simulate", str(rec), "--noise", "0.05").returncode == 0
    noisy = rec.read_bytes()
    r = run("simulate", str(rec))
    assert r.returncode == 2 and "exists (use --force" in r.stderr
    assert rec.read_bytes() == noisy                              # not replaced
    assert run("simulate", str(rec), "--force").returncode == 0 and rec.read_bytes() != noisy


def test_identify_refuses_a_time_column_in_other_units_and_duplicate_columns(tmp_path):
    import numpy as np

    rec = tmp_path / "r.npz"
    assert run("simulate", str(rec)).returncode == 0
    z = dict(np.load(rec))
    ms = tmp_path / "ms.npz"
    np.savez(ms, **{**z, "t": z["t"] * 1000.0})                    # t in milliseconds
    r = run("identify", str(ms))
    assert r.returncode == 2 and "steps by 1 s (1 Hz)" in r.stderr \
        and "t must be in seconds" in r.stderr, r.stderr
    # wall-clock (epoch) seconds at 10 kHz: float steps alternate between two rounded values
    # 2.4e-7 s apart (0.24 % of a step); the mean interval is exact enough
    fast = tmp_path / "fast.npz"
    assert run("simulate", str(fast), "--dt", "1e-4", "--duration", "1.8").returncode == 0
    zf = dict(np.load(fast))
    epoch = tmp_path / "epoch.npz"
    np.savez(epoch, **{**zf, "t": 1.7e9 + zf["t"]})
    r = run("identify", str(epoch), "--sample-rate", "10000", "--method", "modal")
    assert r.returncode in (0, 1) and "steps by" not in r.stderr, r.stderr
    dup = tmp_path / "dup.csv"
    dup.write_text("t,tau,theta,theta\n0,0,0,0\n")
    r = run("identify", str(dup))
    assert r.returncode == 2 and "dup.csv:1: column 'theta' appears twice (columns 3 and 4)" \
        in r.stderr, r.stderr


def test_outputs_that_cannot_be_written_are_refused_before_the_work(tmp_path):
    (tmp_path / "file").write_text("x")
    r = run("reproduce", "--runs", "2", "--out", str(tmp_path / "file"), "--no-figures")
    assert r.returncode == 2 and "is a file, not a directory" in r.stderr, r.stderr
    r = run("sensitivity", "--seeds", "1", "--markdown", str(tmp_path / "no" / "t.md"))
    assert r.returncode == 2 and "does not exist" in r.stderr, r.stderr
    r = run("accuracy", "--seeds", "2", "--json", str(tmp_path / "no" / "a.json"))
    assert r.returncode == 2 and "does not exist" in r.stderr, r.stderr


def test_a_closed_stdout_pipe_ends_the_command_quietly(tmp_path):
    rec = tmp_path / "r.npz"
    assert run("simulate", str(rec)).returncode == 0
    out = tmp_path / "e.json"
    cmd = [sys.executable, "-m", "payload_id.cli", "identify", str(rec), "--method", "modal",
           "--json", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()                                             # as `| head -0` does
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141 and "Traceback" not in err, err
    assert json.loads(out.read_text())["status"] == "OK"           # written before printing


@needs_extra("bag")
def test_report_outputs_keep_their_suffix_and_so_off_the_inputs(tmp_path):
    # `--json rec.csv` had replaced the record with the estimate, `replay BAG --json
    # BAG/x.mcap` the recording: a report output must have its own suffix, checked before work
    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec)).returncode == 0
    before = rec.read_bytes()
    bag = tmp_path / "bag"
    bag.mkdir()
    (bag / "bag_0.mcap").write_bytes(b"not touched")
    for args, target in ((["identify", str(rec), "--json", str(rec)], rec),
                         (["replay", str(bag), "--json", str(bag / "bag_0.mcap")],
                          bag / "bag_0.mcap"),
                         (["sensitivity", "--seeds", "2", "--markdown", str(rec)], rec)):
        r = run(*args)
        assert r.returncode == 2, (args, r.stdout, r.stderr)
        assert f"{target}: expected a ." in r.stderr and "is not overwritten" in r.stderr, r.stderr
    assert rec.read_bytes() == before and (bag / "bag_0.mcap").read_bytes() == b"not touched"
    out = tmp_path / "est.json"
    out.write_text("{}")   # an earlier report of the same kind is replaced
    assert run("identify", str(rec), "--method", "modal", "--json", str(out)).returncode == 0
    assert '"mass"' in out.read_text()


def test_identify_refuses_a_misspelled_params_file_key_as_the_node_does(tmp_path):
    # `densty: 20.5` had been dropped silently: identify used the default density and gave an
    # OK estimate 3.4 SD off, while replay and the nodes refused the file
    src = Path(__file__).resolve().parent.parent / "msg_configs" / "paper_full_states.yaml"
    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec), "--params-file", str(src)).returncode == 0
    text = src.read_text()
    for old, new, name in (("density: 19.5", "densty: 19.5", "plant.densty"),
                           ("sample_rate: 1000.0", "sample_rte: 1000.0", "sample_rte")):
        bad = tmp_path / f"{name}.yaml"
        bad.write_text(text.replace(old, new, 1))
        r = run("identify", str(rec), "--params-file", str(bad), "--method", "modal")
        assert r.returncode == 2, (name, r.stdout, r.stderr)
        assert f"parameter '{name}': unknown parameter" in r.stderr, r.stderr
    # the identifier node's own parameters (unused by identify) are accepted
    ok = tmp_path / "node.yaml"
    ok.write_text(text + "\nidentifier:\n  ros__parameters:\n    window: 1.8\n    hop: 1.8\n")
    r = run("identify", str(rec), "--params-file", str(ok), "--method", "modal")
    assert r.returncode == 0 and "OK" in r.stdout, r.stdout + r.stderr


def test_records_as_spreadsheets_and_matlab_write_them_are_read_or_named(tmp_path):
    """A byte-order mark and '#' comment lines before the header are read; ';' or tab
    separators and a missing header row are named; .npz columns saved as (K, 1) are read as
    (K,), complex, non-numeric and scalar arrays are named; a restarted time column is left to
    the identification, which says where (it had been told to use --sample-rate 2000.56)."""
    from payload_id.cli import load_data

    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec)).returncode == 0
    text = rec.read_text()
    ref = run("identify", str(rec), "--method", "modal").stdout
    assert "status   OK" in ref
    variants = {"bom.csv": "\ufeff" + text, "comment.csv": "# exported 2026-12-15\n# rig 3\n" + text,
                "blank.csv": "\n,,\n" + text}   # a blank first line had been an IndexError
    for name, body in variants.items():
        (tmp_path / name).write_text(body, encoding="utf-8")
        r = run("identify", str(tmp_path / name), "--method", "modal")
        assert r.returncode == 0 and r.stdout == ref.replace(str(rec), str(tmp_path / name)), \
            (name, r.stdout, r.stderr)
    lines = text.splitlines()
    bad = {"semi.csv": ("\n".join(x.replace(",", ";") for x in lines), "separated by ';'"),
           "tab.csv": ("\n".join(x.replace(",", "\t") for x in lines), "separated by 'tab'"),
           "nohead.csv": ("\n".join(lines[1:]), ":1: the first row holds numbers")}
    for name, (body, msg) in bad.items():
        (tmp_path / name).write_text(body + "\n")
        r = run("identify", str(tmp_path / name))
        assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr, \
            (name, r.stderr)
    cols = load_data(rec)
    np.savez(tmp_path / "col.npz", **{k: v[:, None] for k, v in cols.items()})
    r = run("identify", str(tmp_path / "col.npz"), "--method", "modal")
    assert r.returncode == 0 and r.stdout.splitlines()[1:] == ref.splitlines()[1:], r.stdout
    for name, change, msg in (
            ("cplx.npz", {"theta": cols["theta"] + 1e-3j}, "array 'theta' holds complex values"),
            ("str.npz", {"units": np.array("mm")}, "array 'units' is not numeric"),
            ("scalar.npz", {"tau": np.array(1.0)}, "array 'tau' has shape ()"),
            ("wide.npz", {"theta": np.ones((3, len(cols["t"])))}, "array 'theta' has shape (3,")):
        np.savez(tmp_path / name, **{**cols, **change})
        r = run("identify", str(tmp_path / name))
        assert r.returncode == 2 and msg in r.stderr and "Traceback" not in r.stderr, \
            (name, r.stderr)
    twice = tmp_path / "twice.csv"
    twice.write_text(text + "\n".join(lines[1:]) + "\n")
    r = run("identify", str(twice), "--method", "modal")
    assert r.returncode == 1 and "--sample-rate" not in r.stderr + r.stdout, r.stderr
    assert "samples are not uniformly spaced" in r.stdout and "after sample 1799" in r.stdout


def test_simulate_refuses_a_record_larger_than_memory_before_allocating_it(tmp_path):
    r = run("simulate", str(tmp_path / "r.csv"), "--duration", "1e9")
    assert r.returncode == 2 and "GiB to simulate: more than the" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "r.csv").exists()


def test_identify_warns_when_the_stamps_and_the_declared_rate_disagree_within_tolerance(tmp_path):
    """A time column 0.5 % off the params file's 1000 Hz (inside the 5 % the windows tolerate):
    modal had been OK and 1 % off; now WARN naming both rates, and OK again when the stamps'
    rate is declared (the user says the stamps are right)."""
    from payload_id.cli import load_data, save_data

    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec), "--noise", "0.001").returncode == 0
    d = load_data(rec)
    off = tmp_path / "off.csv"
    save_data(off, d["t"] * 1.005, d["tau"], {k: v for k, v in d.items() if k not in ("t", "tau")})
    r = run("identify", str(off), "--method", "modal")
    assert r.returncode == 0 and "status   WARN" in r.stdout, r.stdout + r.stderr
    assert "steps at 995.025 Hz, but sample_rate of" in r.stdout and "1000 Hz (0.5 % apart)" \
        in r.stdout and "give --sample-rate 995.025" in r.stdout, r.stdout
    r = run("identify", str(off), "--method", "modal", "--sample-rate", "995.025")
    assert r.returncode == 0 and "status   OK" in r.stdout and "apart" not in r.stdout, r.stdout
    r = run("identify", str(rec), "--method", "modal")   # the record as simulated: no warning
    assert "status   OK" in r.stdout and "apart" not in r.stdout, r.stdout


def test_a_channel_mismatch_says_where_the_sensor_configuration_came_from(tmp_path):
    src = Path(__file__).resolve().parent.parent / "msg_configs"
    rec = tmp_path / "sg.csv"
    assert run("simulate", str(rec), "--params-file",
               str(src / "paper_strain_gauges.yaml")).returncode == 0
    nosensors = tmp_path / "plant_only.yaml"
    nosensors.write_text("/**:\n  ros__parameters:\n    plant:\n      length: 1.0\n")
    r = run("identify", str(rec), "--params-file", str(nosensors))
    assert r.returncode == 2 and "data has no channel(s)" in r.stderr, r.stderr
    assert f"{nosensors} sets no sensors.names: the default full-state sensors" in r.stderr
    r = run("identify", str(rec), "--params-file", str(src / "paper_full_states.yaml"))
    assert r.returncode == 2 and "(the sensors of " in r.stderr, r.stderr


@needs_extra("bag")  # replay is one of the commands
def test_an_integer_for_a_double_parameter_is_refused_everywhere_as_rclpy_refuses_it(tmp_path):
    """`length: 1` / `-p window:=2` stop a node under ROS 2 (a statically typed DOUBLE gets an
    INTEGER); the built-in runtime, identify, simulate and replay had accepted them, so a file
    that worked here failed under ROS 2."""
    src = Path(__file__).resolve().parent.parent / "msg_configs" / "paper_full_states.yaml"
    ints = tmp_path / "ints.yaml"
    ints.write_text(src.read_text().replace("length: 1.0", "length: 1", 1))
    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec)).returncode == 0
    text = "is an integer, the parameter a double"
    for args in (["identify", str(rec), "--params-file", str(ints)],
                 ["simulate", str(tmp_path / "r2.csv"), "--params-file", str(ints)],
                 ["replay", str(tmp_path), "--params-file", str(ints)],
                 ["replay", str(tmp_path), "--ros-args", "-p", "window:=2"]):
        r = run(*args)
        assert r.returncode == 2 and text in r.stderr and "Traceback" not in r.stderr, \
            (args, r.stderr)
    r = subprocess.run([sys.executable, "-m", "payload_id.ros.executables", "identifier",
                        "--dds", "--loopback", "--ros-args", "-p", "window:=2"],
                       capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert r.returncode == 2 and "parameter 'window'" in r.stderr and text in r.stderr, r.stderr


def test_a_misspelled_node_section_is_named_once(tmp_path):
    # rcl ignores a `/**/identifer:` section without a word; identify says so, and keeps going
    # as the node would; another node's section (identifier_fast) is not a typo
    src = Path(__file__).resolve().parent.parent / "msg_configs"
    body = (src / "paper_full_states.yaml").read_text()
    typo = tmp_path / "typo.yaml"
    typo.write_text(body + "\n/**/identifer:\n  ros__parameters:\n"
                    "    identification:\n      method: ml\n"
                    "/**/identifier_fast:\n  ros__parameters:\n    window: 0.5\n")
    rec = tmp_path / "rec.csv"
    assert run("simulate", str(rec)).returncode == 0
    r = run("identify", str(rec), "--params-file", str(typo))
    warn = [x for x in r.stderr.splitlines() if x.startswith("warning: ")]
    assert len(warn) == 1 and "section '/**/identifer' applies to no node named 'identifier'" \
        in warn[0], r.stderr
    assert "method paper" in r.stdout, r.stdout   # the section was ignored, as by rcl
    # a channel mismatch reads the file a second time (to say where the sensors came from):
    # still one warning
    sg = tmp_path / "sg.csv"
    assert run("simulate", str(sg), "--params-file",
               str(src / "paper_strain_gauges.yaml")).returncode == 0
    r = run("identify", str(sg), "--params-file", str(typo))
    assert r.returncode == 2 and "(the sensors of " in r.stderr, r.stderr
    assert len([x for x in r.stderr.splitlines() if x.startswith("warning: ")]) == 1, r.stderr
