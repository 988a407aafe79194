"""The optional extras (setup.py's ``extras_require`` is :data:`EXTRAS`) and the one way the
package tells a user to install one.

payload_id is installed from its clone (it is not on PyPI): the advice is
``pip install '.[EXTRA]'`` run in the clone, the form the README gives, or, in a colcon
workspace (where pip must not install a second payload_id), the extra's packages alone.
This module imports nothing of payload_id: setup.py runs it."""
from __future__ import annotations

#: extra -> its requirements (setup.py ``extras_require``)
EXTRAS = {
    # threadpoolctl: one BLAS thread in node processes and replays (same bits everywhere)
    "dds": ["cyclonedds>=11", "threadpoolctl>=3"],
    "bag": ["rosbags>=0.11", "mcap>=1.6", "zstandard", "threadpoolctl>=3"],
    "plot": ["matplotlib>=3.5"],
    # colcon: test_colcon.py builds the package as a ROS 2 workspace does
    "test": ["pytest>=7", "threadpoolctl>=3", "colcon-core>=0.15", "colcon-ros>=0.4"],
    "bench": ["mdof>=0.0.23", "nfoursid>=1.0", "threadpoolctl>=3"],
}

#: third-party packages of the optional extras -> the extra that installs them
OPTIONAL_PACKAGES = {"mcap": "bag", "rosbags": "bag", "zstandard": "bag", "cyclonedds": "dds",
                     "matplotlib": "plot", "mdof": "bench", "nfoursid": "bench"}


def install_hint(extra: str) -> str:
    """``pip install '.[EXTRA]'`` and where to run it, or the extra's packages alone."""
    alone = " ".join(f"'{r}'" if any(c in r for c in "<>=") else r for r in EXTRAS[extra])
    return (f"pip install '.[{extra}]' in the payload_id clone (in a colcon workspace the "
            f"packages alone: pip install {alone})")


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
