"""Waiting for acknowledgements without holding off Ctrl-C: one rule for both runtimes.

Python runs a signal handler only between bytecodes of the main thread, so a C call that waits
5 s for readers to acknowledge (rclpy's ``Publisher.wait_for_all_acked``, cyclonedds'
``DataWriter.wait_for_acks``) holds off SIGINT/SIGTERM for those 5 s -- 15 s per burst when the
simulator waits on three topics for a reader that stopped acknowledging. :func:`wait_in_slices`
waits in slices of at most :data:`ACK_WAIT_SLICE_S` and gives up as soon as the runtime has been
asked to stop.
"""
from __future__ import annotations

import math
from typing import Callable

__all__ = ["ACK_WAIT_SLICE_S", "wait_in_slices"]

#: the longest single blocking wait while a node spins [s] (the runtimes' spin poll period)
ACK_WAIT_SLICE_S = 0.1


def wait_in_slices(wait: Callable[[float], bool], timeout_s: float,
                   stopping: Callable[[], bool]) -> bool:
    """``wait(seconds) -> acknowledged`` called over ``timeout_s`` in ceil(timeout_s /
    ACK_WAIT_SLICE_S) equal slices; True as soon as one slice returns True, False when all
    slices ran out or ``stopping()`` became true after a slice (a signal handler that ran
    between two slices). The slices are counted, not timed: each waits its whole length unless
    acknowledged, so their sum is ``timeout_s``."""
    if not math.isfinite(timeout_s) or timeout_s < 0:
        raise ValueError(f"timeout_s must be a finite number >= 0, got {timeout_s!r}")
    n = max(1, math.ceil(timeout_s / ACK_WAIT_SLICE_S - 1e-9))
    step = timeout_s / n
    for _ in range(n):
        if wait(step):
            return True
        if stopping():
            return False
    return False
