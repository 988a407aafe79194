"""Subcommands ``payload-id accuracy`` and ``payload-id reproduce`` (registered by cli.py).

* ``accuracy``: :func:`payload_id.evaluation.accuracy.accuracy_report` (the accuracy study of the
  modal stage and the ML refinement against the Cramér-Rao bound); prints the Markdown tables.
* ``reproduce``: :func:`payload_id.evaluation.reproduce.reproduce` (the paper's Tables 2-4 and
  Figures 3-11 with every method, docs/reproduce.md).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from payload_id.arguments import nonnegative_float, nonnegative_int, positive_int
from payload_id.extras import install_hint
from payload_id.outputs import output_problem


def _methods_list(values: list[str] | None) -> list[str] | None:
    if not values:
        return None
    out: list[str] = []
    for v in values:
        out += [x.strip() for x in v.split(",") if x.strip()]
    return out


def cmd_accuracy(args: argparse.Namespace) -> int:
    from payload_id.evaluation.accuracy import DEFAULT_PLAN, accuracy_report, scenarios

    known = scenarios(args.noise)
    chosen = args.scenario or list(DEFAULT_PLAN)
    bad = [s for s in chosen if s not in known]
    if bad:
        print(f"error: unknown scenario(s) {bad}; choose from {sorted(known)}", file=sys.stderr)
        return 2
    methods = _methods_list(args.method)
    allowed = ("paper", "modal", "modal_all", "ml", "ml_rest")
    if methods and any(m not in allowed for m in methods):
        print(f"error: unknown method(s) {[m for m in methods if m not in allowed]}; choose from "
              f"{list(allowed)}", file=sys.stderr)
        return 2
    plan = {s: tuple(methods) if methods else DEFAULT_PLAN.get(s, ("modal", "ml")) for s in chosen}
    if args.seeds < 2:
        print("error: --seeds must be >= 2 (an SD needs two runs)", file=sys.stderr)
        return 2
    problem = output_problem(args.markdown, (".md",)) or output_problem(args.json, (".json",))
    if problem:
        print(f"error: {problem}", file=sys.stderr)
        return 2
    progress = None if args.quiet else (lambda msg: print(msg, file=sys.stderr, flush=True))
    rep = accuracy_report(seeds=args.seeds, noise=args.noise, plan=plan,
                          first_seed=args.first_seed, progress=progress)
    text = str(rep)
    print(text)
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
        print(f"wrote {args.markdown}", file=sys.stderr)
    if args.json:
        payload = {"seeds": rep.seeds, "noise": rep.noise, "date": rep.date, "stats": rep.stats,
                   "targets": [{"text": t, "value": v, "met": ok} for t, v, ok in rep.targets]}
        Path(args.json).write_text(json.dumps(payload, indent=1, default=float) + "\n")
        print(f"wrote {args.json}", file=sys.stderr)
    return 0 if all(ok for _, _, ok in rep.targets) else 1


def cmd_reproduce(args: argparse.Namespace) -> int:
    from payload_id.evaluation.montecarlo import ALL_METHODS, SENSOR_SETS, tune_baselines
    from payload_id.evaluation.reproduce import DEFAULT_NOISE_LEVELS, DEFAULT_SENSOR_SETS, reproduce

    methods = _methods_list(args.method) or list(ALL_METHODS)
    bad = [m for m in methods if m not in ALL_METHODS]
    if bad:
        print(f"error: unknown method(s) {bad}; choose from {list(ALL_METHODS)}", file=sys.stderr)
        return 2
    sets = _methods_list(args.sensor_set) or list(DEFAULT_SENSOR_SETS)
    if any(s not in SENSOR_SETS for s in sets):
        print(f"error: unknown sensor set(s); choose from {list(SENSOR_SETS)}", file=sys.stderr)
        return 2
    if args.runs < 2:
        print("error: --runs must be >= 2", file=sys.stderr)
        return 2
    if Path(args.out).exists() and not Path(args.out).is_dir():
        print(f"error: --out {args.out} is a file, not a directory", file=sys.stderr)
        return 2
    if not args.no_figures:
        import importlib.util

        if importlib.util.find_spec("matplotlib") is None:  # before minutes of Monte Carlo
            print(f"error: the figures need matplotlib: {install_hint('plot')} (or pip install "
                  "matplotlib), or use --no-figures", file=sys.stderr)
            return 2
    levels = tuple(args.noise) if args.noise else DEFAULT_NOISE_LEVELS
    progress = {"auto": None, "on": True, "off": False}[args.progress]
    bsettings = None
    if args.retune:
        bsettings = {}
        for s in sets:
            print(f"tuning the baselines on the {s} set (tuning seeds)...", file=sys.stderr)
            res = tune_baselines(s, 0.05, progress=progress)
            bsettings[s] = {m: r["settings"] for m, r in res.items()}
    command = f"payload-id reproduce --runs {args.runs} --out {args.out}"
    if args.seed:
        command += f" --seed {args.seed}"
    if args.workers != 2:
        command += f" --workers {args.workers}"
    for flag, vals in (("--noise", args.noise), ("--sensor-set", args.sensor_set),
                       ("--method", args.method)):
        for v in vals or ():
            command += f" {flag} {v}"
    if args.retune:
        command += " --retune"
    try:
        res = reproduce(args.out, runs=args.runs, seed=args.seed, noise_levels=levels,
                        sensor_sets=sets, methods=methods, workers=args.workers,
                        progress=progress, figures=not args.no_figures,
                        baseline_settings=bsettings,
                        command=command)
    except ImportError as exc:
        print(f"error: {exc} (or use --no-figures)", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {res.report} ({len(res.figures)} figures, {res.results_json.name}) in "
          f"{res.seconds['total']:.1f} s")
    return 0


def register(subparsers) -> None:
    """Add ``accuracy`` and ``reproduce`` to the ``payload-id`` subcommands."""
    from payload_id.evaluation.montecarlo import ALL_METHODS

    a = subparsers.add_parser(
        "accuracy", help="Monte Carlo accuracy of the modal stage and ML against the CRLB",
        description="Run payload_id.evaluation.accuracy.accuracy_report and print its tables "
                    "(exit status 1 when an accuracy target is not met).")
    a.add_argument("--seeds", type=positive_int, default=50,
                   help="noisy runs per scenario (default 50)")
    a.add_argument("--noise", type=nonnegative_float, default=0.05,
                   help="noise SD as a fraction of each channel's RMS (default 0.05)")
    a.add_argument("--first-seed", type=nonnegative_int, default=0,
                   help="first noise seed (default 0)")
    a.add_argument("--scenario", action="append",
                   help="scenario to run (repeatable; default all): paper_full, paper_strain, "
                        "mid_motion_full, mid_motion_strain, mismatch_6on2, matched_6on6, "
                        "nonlinear_full")
    a.add_argument("--method", action="append",
                   help="methods (comma list, repeatable; default the plan of each scenario): "
                        "paper, modal, modal_all, ml, ml_rest")
    a.add_argument("--markdown", default=None, help="also write the report to this file")
    a.add_argument("--json", default=None, help="write the statistics as JSON")
    a.add_argument("--quiet", action="store_true", help="no progress messages on stderr")
    a.set_defaults(func=cmd_accuracy)

    r = subparsers.add_parser(
        "reproduce", help="reproduce the paper's Tables 2-4 and Figures 3-11 (report + PNGs)",
        description="Monte Carlo study of the paper chain, modal, ML, RLS, APSA and batch LS; "
                    "writes DIR/report.md, DIR/results.json and DIR/fig*.png.")
    r.add_argument("--runs", type=positive_int, default=100,
                   help="noisy runs per case (default 100; the paper used 10)")
    r.add_argument("--out", default="reproduce", help="output directory (default ./reproduce)")
    r.add_argument("--seed", type=nonnegative_int, default=0,
                   help="run i uses noise seed SEED + i (default 0)")
    r.add_argument("--noise", type=nonnegative_float, action="append",
                   help="noise level (repeatable; default 1e-4, 0.01, 0.05; 0.05 is always run)")
    r.add_argument("--sensor-set", action="append", help="full and/or strain (default both)")
    r.add_argument("--method", action="append",
                   help="methods (comma list; default " + ",".join(ALL_METHODS) + ")")
    r.add_argument("--workers", type=positive_int, default=2,
                   help="worker processes for the Monte Carlo runs (default 2, the cores of the "
                        "machine the committed report ran on; up to the cores you have; the "
                        "results do not depend on it)")
    r.add_argument("--progress", choices=("auto", "on", "off"), default="auto",
                   help="progress bar on stderr (auto: only on a terminal)")
    r.add_argument("--no-figures", action="store_true", help="skip the PNG figures (no matplotlib)")
    r.add_argument("--retune", action="store_true",
                   help="re-run the baselines' tuning on the tuning seeds first (slow)")
    r.set_defaults(func=cmd_reproduce)
