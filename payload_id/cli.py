"""payload_id's command line: demo, simulation, identification, bags, accuracy, paper, benchmark.

One subcommand each: the two-process demo, simulating and identifying records, recording and
replaying bags, accuracy studies, the paper's tables and figures, and the benchmark.

The node executables ``simulator`` and ``identifier`` (what ``ros2 run`` starts) are
:mod:`payload_id.ros.executables`, which picks rclpy when it is importable and the built-in DDS
runtime otherwise.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import zipfile
from pathlib import Path

import numpy as np

from payload_id.arguments import nonnegative_float, nonnegative_int, positive_float, positive_int
from payload_id.extras import missing_extra
from payload_id.outputs import output_problem

#: exit status when stdout's reader went away (128 + SIGPIPE, as a shell reports it)
EXIT_BROKEN_PIPE = 141
#: length [s] of a simulated record when neither --duration nor the params file gives one
DEFAULT_RECORD_S = 1.8


# --- data files ------------------------------------------------------------------------------
class DataFileError(ValueError):
    """A data file that cannot be read or written as asked (the commands exit 2 on it)."""


def load_data(path: str | Path) -> dict[str, np.ndarray]:
    """.npz or .csv with columns ``t`` [s], ``tau`` [N m] and one per output channel."""
    path = Path(path)
    if not path.exists():
        raise DataFileError(f"data file {path} does not exist")
    try:
        return _read_data(path)
    except DataFileError:
        raise
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, UnicodeDecodeError) as exc:
        raise DataFileError(f"{path}: cannot be read as a .npz/.csv record: {exc}") from None


def _npz_column(path: Path, key: str, arr: np.ndarray) -> np.ndarray:
    """One .npz array as a column of float samples: (K,), or (K, 1) / (1, K) as MATLAB and
    column-vector code save them; anything else is named."""
    if arr.dtype.kind == "c":
        raise DataFileError(f"{path}: array {key!r} holds complex values: samples must be real")
    if arr.dtype.kind not in "biuf":
        raise DataFileError(f"{path}: array {key!r} is not numeric (dtype {arr.dtype}): every "
                            "array must be a column of samples (t, tau, one per channel)")
    if arr.ndim == 2 and 1 in arr.shape:
        arr = arr.reshape(-1)
    if arr.ndim != 1:
        raise DataFileError(f"{path}: array {key!r} has shape {arr.shape}: every array must be "
                            "one column of samples, shape (K,) or (K, 1)")
    return arr.astype(float)


def _read_data(path: Path) -> dict[str, np.ndarray]:
    if path.suffix == ".npz":
        path.open("rb").close()  # unreadable: an OSError, "cannot be read" (is_zipfile: False)
        if not zipfile.is_zipfile(path):  # numpy would say "contains pickled (object) data"
            raise DataFileError(f"{path}: not a .npz archive (numpy.savez writes a zip file); "
                                "a text record must be named .csv")
        with np.load(path, allow_pickle=False) as z:
            data = {k: _npz_column(path, k, z[k]) for k in z.files}
    elif path.suffix == ".csv":
        # utf-8-sig: a byte-order mark (spreadsheet exports) is not part of the first name
        with path.open(newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            header_line = 0
            for header_line, header in enumerate(reader, start=1):
                if any(h.strip() for h in header) and not header[0].lstrip().startswith("#"):
                    break   # blank and '#' comment lines before the header are skipped
            else:
                raise DataFileError(f"{path} is empty")
            header = [h.strip() for h in header]
            if len(header) == 1 and any(sep in header[0] for sep in ";\t"):
                sep = ";" if ";" in header[0] else "tab"
                raise DataFileError(f"{path}:{header_line}: the columns are separated by "
                                    f"{sep!r}: a .csv record must use ',' ({header[0][:60]!r})")
            try:
                float(header[0])
            except ValueError:
                pass
            else:
                raise DataFileError(f"{path}:{header_line}: the first row holds numbers, not "
                                    "the column names: it must name the columns (t, tau and "
                                    "one per sensor channel)")
            seen: dict[str, int] = {}
            for col, h in enumerate(header, start=1):
                if h in seen:
                    raise DataFileError(f"{path}:1: column {h!r} appears twice (columns "
                                        f"{seen[h]} and {col})")
                seen[h] = col
            rows = []
            for lineno, row in enumerate(reader, start=header_line + 1):
                if len(row) != len(header):
                    raise DataFileError(f"{path}:{lineno}: {len(row)} values, header has "
                                        f"{len(header)} columns")
                try:
                    rows.append([float(v) for v in row])
                except ValueError as exc:
                    raise DataFileError(f"{path}:{lineno}: {exc}") from None
        arr = np.array(rows, dtype=float).reshape(-1, len(header))
        data = {h: arr[:, i] for i, h in enumerate(header)}
    else:
        raise DataFileError(f"{path}: expected a .npz or .csv file")
    for key in ("t", "tau"):
        if key not in data:
            raise DataFileError(f"{path} has no '{key}' column (has {sorted(data)})")
    return data


#: relative difference between a record's stamp rate and the declared sample rate above which
#: ``identify`` warns (within STAMP_STEP_TOLERANCE it still identifies): crystal clocks drift by
#: 1e-4 at most, while a clock error of x biases every frequency by x and the payload by ~2x
CLOCK_WARN_FRACTION = 1e-3


def check_sample_rate(path: str | Path, t: np.ndarray, rate: float, source: str) -> float | None:
    """Raise :class:`DataFileError` when the time column ``t`` [s] does not step by 1 /
    ``rate`` (its mean interval, the span over the steps, within the identifier node's
    tolerance :data:`~payload_id.identification.pipeline.STAMP_STEP_TOLERANCE`): a time
    column in other units (ms), or a record made at another rate than the parameters say.
    Uneven steps are left to the identification's own check, which says where they are.
    Returns the record's stamp rate [Hz] when it is uniform (None otherwise)."""
    from payload_id.identification.pipeline import STAMP_STEP_TOLERANCE, sample_interval

    t = np.asarray(t, dtype=float)
    if t.size < 2 or not np.all(np.isfinite(t)):
        return  # too short or not finite: the identification says so, with the details
    step = sample_interval(t)
    if not step > 0:
        raise DataFileError(f"{path}: the time column t does not increase (from {t[0]:.9g} to "
                            f"{t[-1]:.9g} s)")
    steps = np.diff(t)
    if float(np.max(np.abs(steps - step))) > STAMP_STEP_TOLERANCE * step:
        # uneven (a restart, dropped rows, two records joined): the mean step is no sample
        # rate; the identification names the worst step and where it is
        return None
    if abs(step * rate - 1.0) > STAMP_STEP_TOLERANCE:
        raise DataFileError(
            f"{path}: the time column t steps by {step:.6g} s ({1.0 / step:.6g} Hz), but "
            f"{source} is {rate:g} Hz, a step of {1.0 / rate:.6g} s; t must be in seconds (if "
            f"the record is right, give --sample-rate {1.0 / step:.6g})")
    return 1.0 / step


def clock_warning(stamp_rate: float | None, rate: float, source: str) -> str | None:
    """The WARN reason when the record's stamps step at ``stamp_rate`` [Hz] and ``source``
    declares ``rate`` [Hz], more than :data:`CLOCK_WARN_FRACTION` apart (None otherwise): the
    identification uses the stamps, so a clock that is off biases the payload unseen by the
    methods that fit frequencies alone (modal, paper)."""
    if stamp_rate is None or abs(stamp_rate / rate - 1.0) <= CLOCK_WARN_FRACTION:
        return None
    pct = 100.0 * abs(stamp_rate / rate - 1.0)
    return (f"the record's time column steps at {stamp_rate:.6g} Hz, but {source} is {rate:g} Hz "
            f"({pct:.2g} % apart): if the stamps' clock is off by that much, every identified "
            f"frequency is too and the payload is about {2 * pct:.2g} % off; if the stamps are "
            f"right, give --sample-rate {stamp_rate:.6g}")


def save_data(path: str | Path, t: np.ndarray, tau: np.ndarray, channels: dict[str, np.ndarray]) -> None:
    path = Path(path)
    cols = {"t": t, "tau": tau, **channels}
    if path.suffix == ".npz":
        np.savez(path, **cols)
    elif path.suffix == ".csv":
        with path.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(list(cols))
            for row in zip(*cols.values()):
                w.writerow([repr(float(v)) for v in row])
    else:
        raise DataFileError(f"{path}: expected a .npz or .csv file name")


def _format_estimate(est, truth: tuple[float, float] | None = None) -> str:
    def pm(v: float, sd: float) -> str:
        return f"{v:10.4f} +- {sd:.3g}" if np.isfinite(v) else "       n/a"

    order = f"order {est.order}, " if est.order else ""
    lines = [f"status   {est.status}  (method {est.method}, {order}{est.n_samples} samples)"]
    t_m = f"   truth {truth[0]:.4f}" if truth else ""
    t_j = f"   truth {truth[1]:.4f}" if truth else ""
    lines.append(f"mass     {pm(est.mass, est.sd_mass)} kg{t_m}")
    lines.append(f"inertia  {pm(est.inertia, est.sd_inertia)} kg m^2{t_j}")
    for m in est.modes:
        tag = "rigid" if m.rigid else ("used" if m.used else "not used")
        lines.append(f"  mode  {m.omega:10.4f} rad/s  zeta {m.damping:+.2e}  MPC {m.mpc:.3f}  {tag}")
    for r in est.reasons:
        lines.append(f"  reason: {r}")
    return "\n".join(lines)


def _sensors_source(params_file: str | None, message: str) -> str:
    """Where the sensor configuration of a channel mismatch came from, for its error: a params
    file without ``sensors.names`` leaves the default full-state sensors in place."""
    if "data has no channel" not in message:
        return ""
    if params_file:
        from payload_id.config import ConfigError, find_msg_config, load_params_file

        try:
            named = "sensors.names" in load_params_file(find_msg_config(params_file), "identifier")
        except ConfigError:
            named = True
        if named:
            return f" (the sensors of {params_file})"
        return (f" ({params_file} sets no sensors.names: the default full-state sensors are "
                "used; give the params file that describes the record's sensors)")
    return (" (no --params-file: the default full-state sensors; give the params file that "
            "describes the record's sensors)")


# --- commands ----------------------------------------------------------------------------------
def cmd_identify(args: argparse.Namespace) -> int:
    from payload_id.config import ConfigError, identifier_config_from_params, load_identifier_params
    from payload_id.identification import IdentificationError, Window, identify
    from payload_id.nodes.params import ParameterError

    overrides = {"identification.method": args.method} if args.method else {}
    problem = output_problem(args.json, (".json",))
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        params = load_identifier_params(args.params_file, overrides=overrides)  # read once
        cfg = identifier_config_from_params(params)
        rate = args.sample_rate or params["sample_rate"]
    except (ConfigError, ParameterError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    source = "--sample-rate" if args.sample_rate else f"sample_rate of {args.params_file}"
    try:
        data = load_data(args.data)
        stamp_rate = check_sample_rate(args.data, data["t"], rate, source)
    except DataFileError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        window = Window.from_channels(data["t"], data["tau"], data, cfg.sensors,
                                      theta_offset=cfg.plant.working_point if args.absolute_theta else 0.0)
        est = identify(window, cfg)
    except IdentificationError as exc:
        print(f"error: {exc}{_sensors_source(args.params_file, str(exc))}", file=sys.stderr)
        return 2
    clock = clock_warning(stamp_rate, rate, source)
    if clock and est.status != "ERROR":
        from payload_id.identification.estimate import WARN

        est.flag(WARN, clock)
    json_error = None
    if args.json:  # first: a reader of stdout that goes away must not lose it
        try:
            Path(args.json).write_text(json.dumps(est.to_dict(), indent=2))
        except OSError as exc:
            json_error = exc
    print(_format_estimate(est))
    if json_error is not None:  # an option that could not be used (1 is an ERROR estimate)
        print(f"error: cannot write {args.json}: {json_error}", file=sys.stderr)
        return 2
    if args.json:
        print(f"wrote {args.json}")
    return 0 if est.status != "ERROR" else 1


def _available_memory() -> float | None:
    """Bytes this process may still allocate: the free physical memory, or the address-space
    limit (``ulimit -v``) when lower; None where neither is known."""
    import os

    limits = []
    try:  # MemAvailable: free memory and the page cache the kernel can reclaim
        with open("/proc/meminfo") as fh:
            limits += [int(line.split()[1]) * 1024 for line in fh
                       if line.startswith("MemAvailable:")]
    except (OSError, ValueError, IndexError):
        pass
    if not limits:
        try:
            limits.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, ValueError, OSError):
            pass
    try:
        import resource

        soft = resource.getrlimit(resource.RLIMIT_AS)[0]
        if soft != resource.RLIM_INFINITY:
            limits.append(soft)
    except (ImportError, OSError, ValueError):
        pass
    return float(min(limits)) if limits else None


def _record_too_large(duration: float, dt: float, channels: int, n_modes: int) -> str | None:
    """Why a record of ``duration`` [s] at ``dt`` [s] cannot be simulated here: the samples of
    its states, outputs, time and torque (8 bytes each, four copies while it is simulated,
    noised and written) do not fit in the memory left (None: they fit, or it is unknown)."""
    samples = duration / dt
    need = samples * (channels + 2 + 2 * (1 + n_modes)) * 8 * 4
    free = _available_memory()
    if free is None or need <= free:
        return None
    gib = 1024.0 ** 3
    return (f"a {duration:g} s record at {1 / dt:g} Hz is {samples:.3g} samples, about "
            f"{need / gib:.3g} GiB to simulate: more than the {free / gib:.3g} GiB this "
            "process can allocate; simulate a shorter record")


def cmd_simulate(args: argparse.Namespace) -> int:
    """The params file's simulator (the ``simulator`` node's parameters: plant, sensors,
    payload, excitation, sample_rate, noise_level, seed, linear, duration) into one record; the
    options override. Refuses what one record cannot hold (a payload change) instead of
    dropping it."""
    from payload_id.config import (ConfigError, find_msg_config, load_params_file,
                                   plant_from_params, sensors_from_params)
    from payload_id.model import ManipulatorModel
    from payload_id.nodes.params import ParameterError, check_ros_types, resolve
    from payload_id.nodes.simulator import SimulatorNode, excitation_from_params
    from payload_id.simulation import add_noise, simulate

    problem = output_problem(args.out, (".npz", ".csv"))
    if not problem and Path(args.out).exists() and not args.force:
        problem = f"{args.out} exists (use --force to replace it)"
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        raw = load_params_file(find_msg_config(args.params_file), "simulator")
        check_ros_types(SimulatorNode.PARAMETERS, raw)  # as the ROS 2 node would read the file
        overrides = {"payload.mass": args.mass, "payload.inertia": args.inertia,
                     "noise_level": args.noise, "seed": args.seed,
                     "sample_rate": None if args.dt is None else 1.0 / args.dt}
        raw.update({k: v for k, v in overrides.items() if v is not None})
        params = resolve(SimulatorNode.PARAMETERS, raw)
        if params["payload.change_time"] >= 0:
            raise ParameterError("payload.change_time", f"{params['payload.change_time']:g} s: "
                                 "a record holds one payload; a payload change needs the "
                                 "simulator node (payload-id demo, payload-id record)")
        plant = plant_from_params(params)
        sensors = sensors_from_params(params, plant)
        excitation = excitation_from_params(params)
    except (ConfigError, ParameterError, ValueError) as exc:  # incl. range and sensor errors
        print(f"error: {exc}", file=sys.stderr)
        return 2
    # linear unless asked otherwise: the identification's model (the node defaults to Eq. 9)
    linear = not args.nonlinear and (args.linear or "linear" not in raw or params["linear"])
    duration = args.duration or params["duration"] or DEFAULT_RECORD_S
    dt = 1.0 / params["sample_rate"]
    problem = _record_too_large(duration, dt, len(sensors), plant.n_modes)
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    try:
        r = simulate(ManipulatorModel(plant), sensors, excitation, duration, dt, linear=linear)
    except ValueError as exc:  # a duration shorter than one sample
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"error: not enough memory to simulate {duration:g} s at {1 / dt:g} Hz: "
              "simulate a shorter record", file=sys.stderr)
        return 2
    y, _ = add_noise(r.y, params["noise_level"], params["seed"])
    save_data(args.out, r.t, r.tau, {n: y[i] for i, n in enumerate(sensors.names)})
    print(f"wrote {args.out}: {r.t.size} samples at {params['sample_rate']:g} Hz of "
          f"{list(sensors.names)}; payload {plant.payload_mass} kg, {plant.payload_inertia} "
          f"kg m^2; {params['excitation.kind']} excitation; "
          f"{'linear' if linear else 'nonlinear'} plant; noise {params['noise_level']:g}, "
          f"seed {params['seed']}")
    return 0


def sensitivity_table(levels=(0.0, 1e-4, 1e-3, 1e-2, 5e-2), seeds: int = 10,
                      methods: tuple[str, ...] = ("paper",)) -> list[dict]:
    """Error of the chain against output-noise level on the paper scenario (full states)."""
    from payload_id.identification import IdentifierConfig, Window, identify
    from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors
    from payload_id.simulation import PaperBurst, add_noise, simulate

    sensors = full_state_sensors(2)
    r = simulate(ManipulatorModel(PAPER_PLANT), sensors, PaperBurst(), 1.8, 1e-3)
    rows = []
    for method in methods:
        cfg = IdentifierConfig(PAPER_PLANT, sensors, method=method)
        for level in levels:
            ests = []
            for seed in range(seeds):
                y, _ = add_noise(r.y, level, seed)
                ests.append(identify(Window(r.t, r.tau, y, sensors.names), cfg))
            m = np.array([e.mass for e in ests])
            j = np.array([e.inertia for e in ests])
            fin = np.isfinite(m) & np.isfinite(j)
            rows.append({
                "method": method, "noise": level, "runs": seeds,
                "estimates": int(fin.sum()), "ok": sum(e.status == "OK" for e in ests),
                "mass_mae_pct": float(np.mean(np.abs(m[fin] / 100 - 1)) * 100) if fin.any() else None,
                "inertia_mae_pct": float(np.mean(np.abs(j[fin] / 200 - 1)) * 100) if fin.any() else None,
                "mass_max_pct": float(np.max(np.abs(m[fin] / 100 - 1)) * 100) if fin.any() else None,
                "inertia_max_pct": float(np.max(np.abs(j[fin] / 200 - 1)) * 100) if fin.any() else None,
            })
    return rows


def _markdown_sensitivity(rows: list[dict]) -> str:
    out = ["| method | noise (fraction of RMS) | runs | estimates | OK | mass MAE % | mass max % "
           "| inertia MAE % | inertia max % |", "|---|---|---|---|---|---|---|---|---|"]
    f = lambda v: "-" if v is None else f"{v:.3g}"  # noqa: E731
    for r in rows:
        out.append(f"| {r['method']} | {r['noise']:g} | {r['runs']} | {r['estimates']} | {r['ok']} | "
                   f"{f(r['mass_mae_pct'])} | {f(r['mass_max_pct'])} | {f(r['inertia_mae_pct'])} | "
                   f"{f(r['inertia_max_pct'])} |")
    return "\n".join(out)


def cmd_sensitivity(args: argparse.Namespace) -> int:
    from payload_id.identification.pipeline import METHODS

    problem = output_problem(args.markdown, (".md",))
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    methods = tuple(args.method) if args.method else METHODS
    rows = sensitivity_table(seeds=args.seeds, methods=methods)
    text = _markdown_sensitivity(rows)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The paper scenario end to end on this machine, no ROS and no server needed."""
    from payload_id.identification import IdentifierConfig, Window, identify
    from payload_id.identification.pipeline import METHODS
    from payload_id.model import PAPER_PLANT, ManipulatorModel, full_state_sensors, strain_gauge_sensors
    from payload_id.simulation import PaperBurst, add_noise, simulate

    print("payload_id demo-inprocess: the paper's flexible manipulator (Table 1), tau = 50 sin(3.5 t), "
          "1.8 s at 1 kHz\n")
    for label, sensors in (("modal pick-offs (all states)", full_state_sensors(2)),
                           ("encoder + gyro + 3 strain gauges", strain_gauge_sensors())):
        for payload in ((100.0, 200.0), (150.0, 300.0)):
            plant = PAPER_PLANT.with_payload(*payload)
            for linear, noise in ((True, 0.0), (False, 0.0), (True, args.noise)):
                r = simulate(ManipulatorModel(plant), sensors, PaperBurst(), 1.8, 1e-3, linear=linear)
                y, _ = add_noise(r.y, noise, args.seed)
                for method in METHODS:
                    est = identify(Window(r.t, r.tau, y, sensors.names),
                                   IdentifierConfig(PAPER_PLANT, sensors, method=method))
                    plant_kind = "linear" if linear else "nonlinear"
                    print(f"== {label}; {plant_kind} plant; noise {noise:g}; method {method}")
                    print(_format_estimate(est, payload))
                    print()
    print("The paper's chain is exact on noise-free data and breaks down under output noise: "
          "`payload-id sensitivity` prints the table.")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from payload_id.config import DEFAULT_MSG_CONFIG
    from payload_id.identification.pipeline import METHODS

    p = argparse.ArgumentParser(prog="payload-id", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo-inprocess", help="the paper scenario identified in one process",
                       description="The paper's scenario (Table 1 plant, tau = 50 sin(3.5 t)) "
                       "simulated and identified in this process, without DDS: noise-free, then "
                       "at --noise, every method beside the truth.")
    d.add_argument("--noise", type=nonnegative_float, default=1e-4,
                   help="noise SD as a fraction of each channel's RMS for the noisy case (1e-4)")
    d.add_argument("--seed", type=nonnegative_int, default=0, help="noise seed (0)")
    d.set_defaults(func=cmd_demo)

    i = sub.add_parser("identify", help="identify the payload from a .npz/.csv record",
                       description="Identify the payload from one record: columns t [s], tau "
                       "[N m] and one per output channel of the params file's sensors. Exit "
                       "status 0 for OK or WARN, 1 for ERROR, 2 for an input that cannot be "
                       "used.")
    i.add_argument("data", help=".npz or .csv record (payload-id simulate writes one)")
    i.add_argument("--params-file", default=DEFAULT_MSG_CONFIG,
                   help=f"plant, sensors and identifier parameters (default {DEFAULT_MSG_CONFIG})")
    i.add_argument("--method", default=None, choices=METHODS,
                   help="identification method (default: the params file's, paper)")
    i.add_argument("--sample-rate", type=positive_float, default=None, metavar="HZ",
                   help="the record's sample rate [Hz] (default: the params file's sample_rate); "
                        "the time column must step by 1 / HZ seconds")
    i.add_argument("--json", default=None, help="write the estimate as JSON")
    i.add_argument("--absolute-theta", action="store_true",
                   help="the theta column is absolute (subtract the working point)")
    i.set_defaults(func=cmd_identify)

    s = sub.add_parser("simulate", help="simulate the paper scenario into a .npz/.csv record",
                       description="Simulate the plant, sensors, payload, excitation, sample "
                       "rate, noise level and seed of the params file's simulator parameters "
                       "into a record; each option below overrides its parameter. One payload "
                       "per record (a payload change needs the simulator node).")
    s.add_argument("out", help=".npz or .csv file to create")
    s.add_argument("--params-file", default=DEFAULT_MSG_CONFIG,
                   help=f"simulator parameters (default {DEFAULT_MSG_CONFIG})")
    s.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="record length [s] (default: the params file's duration if > 0, else "
                        f"{DEFAULT_RECORD_S})")
    s.add_argument("--dt", type=positive_float, default=None, metavar="S",
                   help="sample time [s] (default: 1 / sample_rate, 0.001)")
    s.add_argument("--noise", type=nonnegative_float, default=None,
                   help="noise SD as a fraction of each channel's RMS over the record "
                        "(default: noise_level, 0; the simulator node takes the RMS of one "
                        "noise-free excitation period instead, so the same level gives it "
                        "other noise SDs)")
    s.add_argument("--seed", type=nonnegative_int, default=None,
                   help="seed of the noise and the PRBS (default: seed, 0)")
    s.add_argument("--mass", type=nonnegative_float, default=None,
                   help="payload mass [kg] (default: payload.mass, 100)")
    s.add_argument("--inertia", type=nonnegative_float, default=None,
                   help="payload inertia [kg m^2] (default: payload.inertia, 200)")
    plant = s.add_mutually_exclusive_group()
    plant.add_argument("--nonlinear", action="store_true",
                       help="the nonlinear plant (Eq. 9)")
    plant.add_argument("--linear", action="store_true",
                       help="the linearized plant (Eq. 12; the default unless the params file "
                            "sets linear: false)")
    s.add_argument("--force", action="store_true", help="replace OUT if it exists")
    s.set_defaults(func=cmd_simulate)

    n = sub.add_parser("sensitivity", help="table of the chain's error against noise level",
                       description="Each method's payload error against the noise level on the "
                       "paper's window (full states and encoder + gyro + 3 strain gauges), "
                       "--seeds noisy runs per level; --method paper gives the paper chain's "
                       "table of docs/sensitivity.md.")
    n.add_argument("--seeds", type=positive_int, default=10, help="noisy runs per level (10)")
    n.add_argument("--method", action="append", choices=METHODS,
                   help="method (repeatable; default all)")
    n.add_argument("--markdown", default=None, help="also write the table to this file")
    n.set_defaults(func=cmd_sensitivity)
    _register_modules(sub)
    if "demo" not in sub.choices:  # until the two-process demo exists, `demo` is the in-process one
        d2 = sub.add_parser("demo", help="run the paper scenario end to end and print estimates")
        d2.add_argument("--noise", type=nonnegative_float, default=1e-4)
        d2.add_argument("--seed", type=nonnegative_int, default=0)
        d2.set_defaults(func=cmd_demo)
    return p


#: Modules that add subcommands: each defines ``register(subparsers)`` and sets ``func``.
COMMAND_MODULES = (
    "payload_id.evaluation.commands",   # accuracy, reproduce
    "payload_id.bag.commands",          # record, replay
    "payload_id.demo",                  # demo over two DDS processes (replaces the in-process one)
    "payload_id.benchmarks",            # bench
)


def _register_modules(sub) -> None:
    import importlib

    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # a missing dependency inside the module: say so
                raise
            continue
        mod.register(sub)


def main(argv: list[str] | None = None) -> int:
    import warnings

    from payload_id.nodes.params import ParamsFileWarning

    parser = build_parser()
    args = parser.parse_args(argv)
    shown, said = warnings.showwarning, set()

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ParamsFileWarning):  # a user's file, not our code: no source
            if str(message) not in said:             # line; a file read twice warns once
                said.add(str(message))
                print(f"warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", ParamsFileWarning)
            warnings.showwarning = show
            return int(args.func(args) or 0)
    except BrokenPipeError:
        # the reader of stdout went away (payload-id identify ... | head): stop quietly, and
        # keep Python from failing again on flushing the closed stdout at exit; the status a
        # shell reports for a process ended by SIGPIPE (128 + 13), not one of the commands'
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_BROKEN_PIPE
    except ModuleNotFoundError as exc:
        advice = missing_extra(exc)
        if advice is None:
            raise
        print(f"error: {advice}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
