"""Checks on the files a command will write, made before any work (so that no result is
computed only to be lost); shared by the command-line interfaces (payload_id.cli,
payload_id.bag.commands)."""
from __future__ import annotations

import os
from pathlib import Path


def output_problem(path: str | Path | None, suffixes: tuple[str, ...] = ()) -> str | None:
    """Why an output file cannot be written, checked before any work is done (so that no
    result is computed only to be lost): its directory is missing or not writable, it is a
    directory, or its suffix is not one of ``suffixes``. ``None`` when it can be written.

    The report outputs (``--json``, ``--markdown``) pass their one suffix: they overwrite a file
    of that name, and the suffix keeps them off the inputs (``identify rec.csv --json rec.csv``
    had replaced the record, ``replay BAG --json BAG/x.mcap`` the recording)."""
    if path is None:
        return None
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if suffixes and p.suffix not in suffixes:
        return (f"{p}: expected a {' or '.join(suffixes)} file name"
                + (" (an existing file of another kind is not overwritten)" if p.exists() else ""))
    if p.is_dir():
        return f"{p} is a directory, not a file name"
    if not parent.is_dir():
        return f"cannot write {p}: directory {parent} does not exist"
    if not os.access(parent, os.W_OK):
        return f"cannot write {p}: directory {parent} is not writable"
    return None
