"""The Python examples in the README and docs/ run as printed and do what the text around them
says, so the documentation cannot drift from the API.

Each ```python block is taken from the file as it is; a block that continues a previous example
(docs/accuracy.md's uses a ``window``, a ``plant`` and ``sensors``) gets them from the README's
example, and docs/bags.md's replays the reference bag under the name ``run1`` it uses.
"""
from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path

from optional import needs_extra
from processes import ROOT as REPO, repository_files


def fenced_blocks(path: Path) -> list[tuple[str, str]]:
    """(language, text) of every fenced block of a Markdown file, in order."""
    blocks, lang, lines = [], None, []
    for line in path.read_text().splitlines():
        if line.startswith("```"):
            if lang is None:
                lang, lines = line[3:].strip(), []
            else:
                blocks.append((lang, "\n".join(lines) + "\n"))
                lang = None
        elif lang is not None:
            lines.append(line)
    assert lang is None, f"{path}: a fenced block is not closed"
    return blocks


def python_blocks(path: Path) -> list[str]:
    return [text for lang, text in fenced_blocks(path) if lang == "python"]


def run_block(code: str, cwd: Path, namespace: dict | None = None) -> tuple[dict, str]:
    """exec ``code`` in ``cwd``; (its namespace, what it printed)."""
    ns: dict = dict(namespace or {})
    out = io.StringIO()
    old = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out):
            exec(compile(code, "<doc example>", "exec"), ns)
    finally:
        os.chdir(old)
    return ns, out.getvalue()


#: the hand-written documentation: every Markdown file of the repository but generated reports
DOCS = [str(p.relative_to(REPO))
        for p in repository_files(".md", skip=("results", "reproduce", "test"))]


def test_every_documented_python_example_is_covered_here() -> None:
    # a new ```python block in the docs (or a new Markdown file with one) needs a test below
    counts = {name: n for name in DOCS if (n := len(python_blocks(REPO / name)))}
    assert counts == {"README.md": 1, "bags/README.md": 1, "docs/accuracy.md": 1,
                      "docs/bags.md": 1, "docs/reproduce.md": 1}, counts
    assert {"README.md", "benchmarks/README.md", "docs/ros2.md"} <= set(DOCS), DOCS


def test_readme_example_identifies_the_papers_payload(tmp_path) -> None:
    """The README's 'Using it from Python': the paper chain on the noise-free strain-gauge
    window prints the paper's payload (100 kg, 200 kg m^2), status OK, no reasons."""
    (block,) = python_blocks(REPO / "README.md")
    ns, printed = run_block(block, tmp_path)
    mass, sd_mass, inertia, status, reasons = printed.split(maxsplit=4)
    assert abs(float(mass) / 100.0 - 1) < 1e-6 and abs(float(inertia) / 200.0 - 1) < 1e-6
    assert 0 < float(sd_mass) < 1e-3
    assert (status, reasons.strip()) == ("OK", "[]")
    assert ns["est"].method == "paper"


def test_accuracy_doc_example_runs_each_method_it_names(tmp_path) -> None:
    """docs/accuracy.md's API block on the README's window, with ``method`` "ml" as printed and
    the alternatives its comment names."""
    (readme,) = python_blocks(REPO / "README.md")
    base, _ = run_block(readme, tmp_path)
    (block,) = python_blocks(REPO / "docs" / "accuracy.md")
    from payload_id.identification import Window
    from payload_id.model import PAPER_PLANT

    rec, sensors = base["rec"], base["sensors"]
    context = {"window": Window(rec.t, rec.tau, rec.y, sensors.names), "plant": PAPER_PLANT,
               "sensors": sensors}
    named = re.findall(r'"(\w+)"', block.split("#", 1)[1].splitlines()[0])
    assert named == ["modal", "paper"]
    for method in ["ml"] + named:
        ns, _ = run_block(block.replace('method="ml"', f'method="{method}"'), tmp_path, context)
        est = ns["est"]
        assert est.method == method and est.status == "OK", (method, est.reasons)
        assert abs(est.mass / 100.0 - 1) < 1e-4 and abs(est.inertia / 200.0 - 1) < 1e-4
        assert est.covariance.shape == (2, 2) and isinstance(est.quality, dict)


@needs_extra("bag")
def test_bags_doc_example_replays_a_bag_equal_to_its_live_estimates(tmp_path) -> None:
    """docs/bags.md's Python block on the reference bag (as ``run1``): it prints one line per
    window, writes windows.json, and the replay gives the live identifier's estimates: bit for
    bit on the numerical stack the bag was made with (its identifier states it), to rounding on
    another."""
    (tmp_path / "run1").symlink_to(REPO / "bags" / "paper_payload_change", target_is_directory=True)
    (block,) = python_blocks(REPO / "docs" / "bags.md")
    ns, printed = run_block(block, tmp_path)
    res = ns["res"]
    assert len(res.windows) == 4 and all(w.status == "OK" for w in res.windows)
    cmp = res.compare_live()
    assert cmp.live_stack, "the reference bag states the live identifier's numerical stack"
    # its statuses carry the name identifiers used before naming them after the node
    assert cmp.statuses_compared == 4 and cmp.covariances_compared == 4
    expected = "equal" if cmp.live_stack == cmp.replay_stack else "rounding"
    assert cmp.verdict() == expected, cmp.summary()
    assert (tmp_path / "windows.json").is_file()
    lines = printed.splitlines()
    assert len([ln for ln in lines if ln.endswith(" OK ()")]) == 4, printed   # w.reasons: ()
    (said,) = [ln for ln in lines if ln.startswith("replayed vs live estimates:")]
    assert "; EQUAL" in said and "DIFFERENT" not in said, said


@needs_extra("bag")
def test_reference_bag_readme_example_replays_it() -> None:
    """bags/README.md's Python block, from the repository root as its paths are."""
    (block,) = python_blocks(REPO / "bags" / "README.md")
    ns, _ = run_block(block, REPO)
    res = ns["res"]
    assert [round(w.stamp, 3) for w in res.windows] == [1.8, 6.8, 11.8, 16.8]
    assert [w.status for w in res.windows] == ["OK"] * 4
    cmp = res.compare_live()
    assert cmp.verdict() == ("equal" if cmp.live_stack == cmp.replay_stack else "rounding")


def test_reproduce_doc_api_imports() -> None:
    (block,) = python_blocks(REPO / "docs" / "reproduce.md")
    ns: dict = {}
    exec(compile(block, "<docs/reproduce.md>", "exec"), ns)
    for name in ("paper_metrics", "run_monte_carlo", "reproduce", "identify_baseline", "TUNED"):
        assert name in ns


def documented_commands() -> list[tuple[str, list[str]]]:
    """(file, argv) of every ``payload-id ...`` line in a shell block of the docs (prompt and
    trailing comment removed, continuation lines joined)."""
    import shlex

    found = []
    for name in DOCS:
        for lang, block in fenced_blocks(REPO / name):
            if lang not in ("", "bash", "console", "sh"):
                continue
            # continuation lines: a trailing backslash, or a synopsis's next "[--option]" line
            block = re.sub(r"\n\s+\[", " [", block.replace("\\\n", " "))
            for line in block.splitlines():
                line = line.strip().removeprefix("$ ")
                if line.startswith("payload-id "):
                    argv = shlex.split(line, comments=True)[1:]
                    found.append((name, argv))
    return found


def test_every_documented_payload_id_command_line_parses() -> None:
    """Each documented ``payload-id`` command names a subcommand and options that exist (the
    parser is the command's own; nothing is run). A usage synopsis (``[--runs N] ...``) has each
    of its options checked against the subcommand's."""
    import argparse

    from payload_id.cli import build_parser

    commands = documented_commands()
    assert len(commands) >= 20, commands
    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    bad = []
    for name, argv in commands:
        if any(a.startswith("[") for a in argv):          # a synopsis, not a command
            options = sub.choices[argv[0]]._option_string_actions
            unknown = [o for o in re.findall(r"--[a-z][a-z-]*", " ".join(argv))
                       if o not in options]
            if unknown:
                bad.append((name, " ".join(argv), unknown))
            continue
        try:
            with contextlib.redirect_stderr(io.StringIO()) as err:
                parser.parse_args(argv)
        except SystemExit:
            bad.append((name, " ".join(argv), err.getvalue().strip().splitlines()[-1:]))
    assert not bad, bad
