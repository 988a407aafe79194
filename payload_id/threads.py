"""BLAS threads of the identification: one, so every process computes the same bits.

The identification's matrices are small (a few thousand rows, tens of columns): one BLAS
thread is as fast as several on a 2-core machine shared with the DDS threads, and a
multi-threaded BLAS may split a product differently from one call site to another, which
changes the last digits of an estimate (measured with numpy 1.26 / OpenBLAS 0.3.23: a
replay differed from the live identifier by 3e-7 relative). With one thread a replay gives
exactly what the live identifier published.

Environment variables only act before numpy is imported, so a running process is limited
with threadpoolctl (installed with the ``dds``, ``bag`` and ``test`` extras); without it
these functions leave BLAS as it is.
"""
from __future__ import annotations

import contextlib
import os
import sys
import threading
from collections.abc import Iterator
from typing import Any

BLAS_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
_process_limit: Any = None


#: one single_blas_thread context at a time in the process (re-entrant: nested in one thread)
_single_lock = threading.RLock()


@contextlib.contextmanager
def single_blas_thread() -> Iterator[None]:
    """A context in which BLAS runs one thread (a no-op without threadpoolctl).

    BLAS thread counts are process-wide, so contexts in different threads do not overlap:
    one waits until the other has left. Overlapping limits restore in the order they leave:
    one thread's exit put the original count back while another thread was still inside
    (whose last digits then depend on the other's timing), and the last exit could leave the
    process at one thread for good; threadpoolctl 3.6 and newer let only one thread set
    OpenBLAS's limit and ignore the others. Nested in one thread, contexts nest as usual."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is optional
        yield
        return
    with _single_lock, threadpool_limits(limits=1, user_api="blas"):
        yield


def limit_process_blas() -> bool:
    """Limit BLAS to one thread for the rest of this process (a node executable); returns
    False when that could not be done (numpy already imported and no threadpoolctl). A
    thread count the user set in the environment is respected."""
    global _process_limit
    if any(os.environ.get(k) for k in BLAS_ENV):
        return True
    if "numpy" not in sys.modules:
        for k in BLAS_ENV:
            os.environ[k] = "1"
        return True
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is optional
        return False
    _process_limit = threadpool_limits(limits=1, user_api="blas")  # kept for the process
    return True


#: key prefix of :func:`numerical_stack` in the identifier's final diagnostics
STACK_KEY_PREFIX = "stack."


def numerical_stack() -> dict[str, str]:
    """What decides an estimate's last bits besides the data and the parameters: the versions of
    Python, numpy, scipy, the BLAS libraries loaded (numpy's and scipy's, e.g. ``"openblas
    0.3.30, openblas 0.3.31.188.0"``, via threadpoolctl; ``"unknown"`` without it) and
    payload_id. The identifier states it in its final diagnostics, so that a replay can tell
    another stack's rounding from a real difference."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    import numpy
    import scipy

    blas = "unknown"
    try:
        from threadpoolctl import threadpool_info

        libs = [i for i in threadpool_info() if i.get("user_api") == "blas"]
        if libs:
            # numpy's and scipy's own copies, in load order: sorted, so it is comparable
            blas = ", ".join(sorted({f"{i.get('internal_api')} {i.get('version')}"
                                     for i in libs}))
    except ImportError:  # pragma: no cover - threadpoolctl is optional
        pass
    try:
        own = version("payload_id")
    except PackageNotFoundError:  # pragma: no cover - a source tree that was never installed
        own = "unknown"
    return {"python": platform.python_version(), "numpy": numpy.__version__,
            "scipy": scipy.__version__, "blas": blas, "payload_id": own}


__all__ = ["BLAS_ENV", "STACK_KEY_PREFIX", "limit_process_blas", "numerical_stack",
           "single_blas_thread"]
