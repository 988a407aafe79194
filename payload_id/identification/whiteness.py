"""Model-mismatch test on output residuals: Ljung-Box whiteness per channel.

An unmodelled mode, a wrong number of assumed modes, a payload at a wrong root of its
equations or unmodelled nonlinearity leaves coloured residuals. The statistic of the first
``lags`` normalised autocorrelations rho_l of a channel's residual,

    Q = K (K + 2) sum_{l=1..L} rho_l^2 / (K - l),

is chi-square with L degrees of freedom for white noise; the test is Bonferroni-corrected over
the channels, so a correct model raises it in about ``alpha`` of the windows whatever the
number of channels. Used by the ML fit on its output-error residual (the modal stage does
not use it: its linear fit would flag the nonlinear plant, where its estimate is right).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.stats

#: family-wise false-alarm level of the test over a window's channels
WHITENESS_ALPHA = 1e-3


@dataclass(frozen=True)
class WhitenessResult:
    """Ljung-Box statistic per channel (chi-square, ``lags`` dof), p-values, worst channel."""

    statistic: np.ndarray
    p_value: np.ndarray
    lags: int
    max_autocorrelation: np.ndarray

    @property
    def worst(self) -> int:
        return int(np.argmin(self.p_value))


def residual_whiteness(residuals: np.ndarray, lags: int = 20) -> WhitenessResult:
    """Ljung-Box test Q = K (K+2) sum_{l=1..L} rho_l^2 / (K - l) of each row of ``residuals``."""
    r = np.atleast_2d(np.asarray(residuals, dtype=float))
    r = r - r.mean(axis=1, keepdims=True)
    K = r.shape[1]
    lags = int(min(lags, K // 4))
    n = 1 << int(math.ceil(math.log2(2 * K)))
    spec = np.fft.rfft(r, n=n, axis=1)
    acov = np.fft.irfft(spec * np.conj(spec), n=n, axis=1)[:, :lags + 1]
    rho = acov[:, 1:] / np.maximum(acov[:, :1], 1e-300)
    q = K * (K + 2) * np.sum(rho**2 / (K - np.arange(1, lags + 1))[None, :], axis=1)
    p = scipy.stats.chi2.sf(q, lags)
    return WhitenessResult(q, p, lags, np.max(np.abs(rho), axis=1))


def fit_fraction(residuals: np.ndarray, y: np.ndarray) -> np.ndarray:
    """1 - |r_i| / |y_i - mean(y_i)| per channel (1 = perfect fit)."""
    yc = y - y.mean(axis=1, keepdims=True)
    return 1.0 - np.linalg.norm(residuals, axis=1) / np.maximum(np.linalg.norm(yc, axis=1), 1e-300)


def nonwhite_channels(white: WhitenessResult, fit: np.ndarray, names: Sequence[str],
                      alpha: float = WHITENESS_ALPHA) -> str | None:
    """The WARN text naming every channel whose residual is not white at family-wise level
    ``alpha``, or None when all are."""
    level = alpha / len(names)
    bad = [i for i in range(len(names)) if white.p_value[i] < level]
    if not bad:
        return None
    detail = ", ".join(f"{names[i]} (Ljung-Box Q = {white.statistic[i]:.4g} on {white.lags} "
                       f"lags, p = {white.p_value[i]:.2g}, fit {100 * fit[i]:.4g} %)" for i in bad)
    return ("model mismatch: the output residual is not white in " + detail + "; the "
            "identification model does not explain the data (too few assumed modes, unmodelled "
            "dynamics, nonlinearity, or a payload at the wrong root of its equations)")
