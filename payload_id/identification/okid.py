"""Observer/Kalman filter identification (OKID), paper Eq. 20-29 (Juang et al.).

With v(k) = [u(k); y(k)] the observer model gives, for k = p .. l-1 (Eq. 23-25),

    y(k) = Ybar_0 u(k) + sum_{i=1..p} Ybar_i v(k-i),    Ybar = [D, C Bbar, C Abar Bbar, ...]

solved for Ybar by least squares (Eq. 26). Writing Ybar_i = [Ybar_i^(1), -Ybar_i^(2)] (input and
output blocks), the system Markov parameters follow from Eq. 29:

    Y_0 = D,  Y_k = Ybar_k^(1) - sum_{i=1..k} Ybar_i^(2) Y_{k-i}  (k <= p),
    Y_k = - sum_{i=1..p} Ybar_i^(2) Y_{k-i}                        (k > p).

Known direct feedthrough: when D = 0 is known from the sensor model (no accelerometers),
``direct_feedthrough=False`` fixes Ybar_0 = D = 0 and drops the u(k) row. This matters for the
paper's input: one sinusoid satisfies u(k) = 2 cos(w dt) u(k-1) - u(k-2) exactly (it is
persistently exciting of order 2 only), so with the u(k) row and p >= 2 the regressor has a null
space and the minimum-norm solution returns wrong Markov parameters even from noise-free data.

Note: the least squares uses noisy outputs as regressors, so it is biased under output noise
(errors-in-variables); :mod:`payload_id.identification` reports that fragility rather than hiding it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class OkidResult:
    """observer_markov: (p+1) blocks, block 0 is (m, r), blocks 1..p are (m, r+m);
    markov: system Markov parameters Y_0..Y_{count-1}, shape (count, m, r);
    residual_rms: RMS one-step prediction error per output; fit: 1 - |e| / |y| (0..1)."""

    observer_markov: list[np.ndarray]
    markov: np.ndarray
    residual_rms: np.ndarray
    fit: float
    observer_order: int


def observer_regressor(u: np.ndarray, y: np.ndarray, p: int,
                       direct_feedthrough: bool = True) -> np.ndarray:
    """Vbar of Eq. 24: rows [u(k); v(k-1); ...; v(k-p)] for columns k = p .. l-1.

    u: (r, l), y: (m, l) -> ((r0 + p (r + m)), l - p) with r0 = r, or 0 without feedthrough.
    """
    r, l = u.shape
    m = y.shape[0]
    r0 = r if direct_feedthrough else 0
    v = np.vstack([u, y])
    cols = l - p
    out = np.empty((r0 + p * (r + m), cols))
    out[:r0] = u[:, p:]
    for i in range(1, p + 1):
        out[r0 + (i - 1) * (r + m): r0 + i * (r + m)] = v[:, p - i: l - i]
    return out


def okid(u: np.ndarray, y: np.ndarray, observer_order: int, n_markov: int,
         rcond: float | None = None, direct_feedthrough: bool = True) -> OkidResult:
    """OKID on inputs ``u`` (r, l) and outputs ``y`` (m, l); returns ``n_markov`` Markov parameters."""
    u = np.atleast_2d(np.asarray(u, dtype=float))
    y = np.atleast_2d(np.asarray(y, dtype=float))
    p = int(observer_order)
    r, l = u.shape
    m = y.shape[0]
    if y.shape[1] != l:
        raise ValueError(f"u has {l} samples but y has {y.shape[1]}")
    if p < 1:
        raise ValueError(f"observer order p must be >= 1, got {p}")
    r0 = r if direct_feedthrough else 0
    n_par = r0 + p * (r + m)
    if l - p < n_par:
        raise ValueError(
            f"too few samples for OKID: {l} samples give {l - p} equations for {n_par} unknowns "
            f"(observer order p = {p}); use a longer window or a smaller p")
    V = observer_regressor(u, y, p, direct_feedthrough)
    target = y[:, p:]
    sol, *_ = np.linalg.lstsq(V.T, target.T, rcond=rcond)
    ybar = sol.T  # (m, n_par)
    resid = target - ybar @ V
    fit = 1.0 - float(np.linalg.norm(resid) / max(np.linalg.norm(target), 1e-300))
    d = ybar[:, :r] if direct_feedthrough else np.zeros((m, r))
    blocks = [d] + [ybar[:, r0 + (i - 1) * (r + m): r0 + i * (r + m)] for i in range(1, p + 1)]
    markov = system_markov(blocks, n_markov, r, m)
    return OkidResult(blocks, markov, np.sqrt(np.mean(resid**2, axis=1)), fit, p)


def system_markov(blocks: list[np.ndarray], count: int, r: int, m: int) -> np.ndarray:
    """System Markov parameters from observer Markov parameters (Eq. 29)."""
    p = len(blocks) - 1
    y1 = [b[:, :r] for b in blocks[1:]]          # Ybar_i^(1)
    y2 = [-b[:, r:] for b in blocks[1:]]         # Ybar_i^(2)  (the output block is -Ybar^(2))
    neg_y2_1 = -y2[0] if p else None             # exact: (-A) x == -(A x) in IEEE arithmetic
    out = np.zeros((count, m, r))
    out[0] = blocks[0]
    for k in range(1, count):
        if k <= p:
            acc = y1[k - 1].copy()
            for i in range(1, k + 1):
                acc -= y2[i - 1] @ out[k - i]
            out[k] = acc
        else:
            # Y_k = -sum_i Ybar_i^(2) Y_{k-i}, accumulated in the same order as above
            acc = out[k]
            np.matmul(neg_y2_1, out[k - 1], out=acc)
            for i in range(2, p + 1):
                acc -= y2[i - 1] @ out[k - i]
    return out
