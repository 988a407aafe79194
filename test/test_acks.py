"""payload_id.ros.acks: acknowledgement waits in slices, so a signal handler runs between them."""
from __future__ import annotations

import pytest

from payload_id.ros.acks import ACK_WAIT_SLICE_S, wait_in_slices


def test_slices_add_up_to_the_timeout_and_stop_early():
    calls: list[float] = []

    def never(s: float) -> bool:
        calls.append(s)
        return False

    assert wait_in_slices(never, 5.0, lambda: False) is False
    assert len(calls) == 50 and sum(calls) == pytest.approx(5.0)
    assert max(calls) <= ACK_WAIT_SLICE_S + 1e-12
    calls.clear()
    assert wait_in_slices(never, 0.25, lambda: False) is False
    assert calls == pytest.approx([0.25 / 3] * 3)
    calls.clear()
    # asked to stop after the second slice: no third
    assert wait_in_slices(never, 5.0, lambda: len(calls) >= 2) is False
    assert len(calls) == 2
    # acknowledged in the third slice
    answers = iter([False, False, True])
    assert wait_in_slices(lambda s: next(answers), 5.0, lambda: False) is True
    # zero: one non-blocking poll
    calls.clear()
    assert wait_in_slices(never, 0.0, lambda: False) is False and calls == [0.0]
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="timeout_s"):
            wait_in_slices(never, bad, lambda: False)
