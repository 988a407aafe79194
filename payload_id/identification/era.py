"""Eigensystem realization algorithm (ERA), paper Eq. 30-36 (Juang and Pappa).

H(k-1) = [Y_{k+i+j}] (alpha block rows, beta block columns); H(0) = R Sigma S^T (Eq. 31);

    A = Sigma_n^-1/2 R_n^T H(1) S_n Sigma_n^-1/2,  B = Sigma_n^1/2 S_n^T E_r,
    C = E_m^T R_n Sigma_n^1/2,                     D = Y_0.

With one input the Hankel matrix has at most beta independent columns, so the realizable order is
at most min(alpha m, beta r): the paper's alpha = beta = 5 cannot give its stated order 6. Our
defaults (alpha = beta = 40) leave room for the 2N = 6 states of the two-mode model and for noise
modes, and span 40 ms, a fifth of the first flexible period.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class EraResult:
    """Realization {a, b, c, d}; singular_values of H(0); order used; gap = s_n / s_{n+1}."""

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    singular_values: np.ndarray
    order: int
    gap: float


def hankel(markov: np.ndarray, alpha: int, beta: int, shift: int = 0) -> np.ndarray:
    """H(shift) from Markov parameters (count, m, r): block (i, j) = Y_{1 + shift + i + j}."""
    count, m, r = markov.shape
    need = alpha + beta + shift
    if count < need:
        raise ValueError(f"need {need} Markov parameters for alpha={alpha}, beta={beta}, got {count}")
    # one gather: idx[i, j] = 1 + shift + i + j -> (alpha, beta, m, r) -> (alpha m, beta r)
    idx = (1 + shift) + np.arange(alpha)[:, None] + np.arange(beta)[None, :]
    return np.ascontiguousarray(
        np.asarray(markov, dtype=float)[idx].transpose(0, 2, 1, 3)).reshape(alpha * m, beta * r)


def select_order(singular_values: np.ndarray, max_order: int | None = None,
                 min_order: int = 2) -> int:
    """The order with the largest gap s_n / s_{n+1} (n in [min_order, max_order])."""
    s = np.asarray(singular_values, dtype=float)
    top = len(s) - 1 if max_order is None else min(max_order, len(s) - 1)
    if top < min_order:
        return min(len(s), max(1, top))
    floor = s[0] * 1e-15
    ratios = (s[min_order - 1:top] + floor) / (s[min_order:top + 1] + floor)
    return int(np.argmax(ratios)) + min_order


def era(markov: np.ndarray, alpha: int, beta: int,
        order: int | Callable[[np.ndarray], int] | None = None,
        max_order: int | None = None) -> EraResult:
    """Realize {A, B, C, D} from Markov parameters; ``order=None`` picks the largest SV gap.

    ``order`` may also be a callable ``order(singular_values) -> int``: the rule sees the
    singular values of H(0) from the one SVD that the realization uses (no second SVD)."""
    count, m, r = markov.shape
    if alpha < 1 or beta < 1:
        raise ValueError(f"alpha and beta must be >= 1, got {alpha}, {beta}")
    h0 = hankel(markov, alpha, beta, 0)
    h1 = hankel(markov, alpha, beta, 1)
    R, s, St = np.linalg.svd(h0, full_matrices=False)
    rank_cap = min(alpha * m, beta * r)
    if callable(order):
        order = int(order(s))
    if order is None:
        order = select_order(s, max_order=max_order if max_order else rank_cap - 1)
    if not 1 <= order <= rank_cap:
        raise ValueError(
            f"order {order} is not realizable with alpha={alpha}, beta={beta}, m={m}, r={r}: "
            f"the Hankel matrix has rank <= {rank_cap}")
    if s[order - 1] <= s[0] * 1e-14:
        raise ValueError(f"order {order} exceeds the numerical rank of the Hankel matrix "
                         f"(singular value {s[order - 1]:.3g} vs largest {s[0]:.3g})")
    Rn, Sn = R[:, :order], St[:order].T
    sq = np.sqrt(s[:order])
    a = (Rn.T @ h1 @ Sn) / np.outer(sq, sq)
    b = (sq[:, None] * Sn.T)[:, :r]
    c = (Rn * sq[None, :])[:m, :]
    gap = float(s[order - 1] / s[order]) if order < len(s) and s[order] > 0 else float("inf")
    return EraResult(a, b, c, markov[0].copy(), s, order, gap)
