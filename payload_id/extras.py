"""The optional extras (setup.py ``extras_require``) and the one way the package tells a user
to install one.

payload_id is installed from its clone (it is not on PyPI): the advice is
``pip install '.[EXTRA]'`` run in the clone, the form the README gives."""
from __future__ import annotations

#: third-party packages of the optional extras -> the extra that installs them
OPTIONAL_PACKAGES = {"mcap": "bag", "rosbags": "bag", "zstandard": "bag", "cyclonedds": "dds",
                     "matplotlib": "plot", "mdof": "bench", "nfoursid": "bench"}


def install_hint(extra: str) -> str:
    """``pip install '.[EXTRA]'`` and where to run it."""
    return f"pip install '.[{extra}]' in the payload_id clone"


def missing_extra(exc: ModuleNotFoundError) -> str | None:
    """The advice for ``exc`` when it is a missing optional package (its extra named), else
    None (an installed package that fails inside: the real error, not advice)."""
    import importlib.util

    root = (exc.name or "").split(".")[0]
    extra = OPTIONAL_PACKAGES.get(root)
    try:
        absent = extra is not None and importlib.util.find_spec(root) is None
    except (ImportError, ValueError):
        absent = True
    if not absent:
        return None
    return f"this command needs {root}, part of the '{extra}' extra: {install_hint(extra)}; {exc}"
