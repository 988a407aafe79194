"""Outlying samples in output residuals: a spike or glitch in one sample of one channel.

A single sample far off (a sensor glitch, a dropped bit) changes little in a least-squares
fit: the channel's noise SD, estimated from the residual, absorbs it and the channel simply
counts for less (one sample at 1e6 x the RMS leaves the estimate right and the channel in
effect dropped). Nor does it colour the residual: the Ljung-Box test of
:mod:`payload_id.identification.whiteness` does not see it. This test does. Per channel i,
with the residual's median mu_i and robust scale

    s_i = 1.4826 median_k |r_ik - mu_i|   (the SD for Gaussian noise, whatever a few samples do),

sample k is outlying when |r_ik - mu_i| / s_i exceeds the two-sided Gaussian quantile at
``alpha / (2 m K)`` (Bonferroni over the window's m K samples: a correct model with Gaussian
noise raises the flag in about ``alpha`` of the windows, whatever their size).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.special

#: family-wise false-alarm level over a window's samples
OUTLIER_ALPHA = 1e-3
#: median absolute deviation -> SD for Gaussian noise
MAD_TO_SD = 1.482602218505602
#: samples listed by name in the WARN text (the count covers all)
LISTED = 3


@dataclass(frozen=True)
class Outliers:
    """The outlying samples of a window's residuals (m, K): per channel the indices and their
    robust z = |r - median| / s (largest first), the robust scales ``scale`` (m,), the limit
    the z must exceed and the largest z of any sample, outlying or not (``z_max``: how far
    below the limit a clean window stays)."""

    index: tuple[np.ndarray, ...]
    z: tuple[np.ndarray, ...]
    scale: np.ndarray
    limit: float
    z_max: float

    @property
    def count(self) -> int:
        return int(sum(ix.size for ix in self.index))


def outlier_limit(n_samples: int, alpha: float = OUTLIER_ALPHA) -> float:
    """The robust z a Gaussian sample exceeds with probability alpha / n_samples (two-sided)."""
    return float(scipy.special.ndtri(1.0 - alpha / (2.0 * max(n_samples, 1))))


def _median_rows(x: np.ndarray) -> np.ndarray:
    """The median of each row (np.median's result; one partition, a fraction of its cost)."""
    K = x.shape[1]
    h = K // 2
    part = np.partition(x, h, axis=1)
    if K % 2:
        return part[:, h]
    # the lower middle element is the largest of the lower half (a partition at two places
    # costs five times one)
    return 0.5 * (np.max(part[:, :h], axis=1) + part[:, h])


def outlying_samples(residuals: np.ndarray, alpha: float = OUTLIER_ALPHA) -> Outliers:
    """The samples of ``residuals`` (m, K) beyond :func:`outlier_limit` of their channel's
    robust scale (see the module). A channel whose scale is 0 (a constant or exactly fitted
    residual) has no outliers: nothing to measure them against."""
    r = np.atleast_2d(np.asarray(residuals, dtype=float))
    m, K = r.shape
    dev = np.abs(r - _median_rows(r)[:, None])
    scale = MAD_TO_SD * _median_rows(dev)
    limit = outlier_limit(m * K, alpha)
    seen = scale > 0
    z = dev[seen] / scale[seen, None]
    z_max = float(np.max(z)) if z.size else 0.0
    empty = (np.zeros(0, dtype=np.intp), np.zeros(0))
    index, zs = [empty[0]] * m, [empty[1]] * m
    if z_max > limit:
        for row, i in zip(z, np.flatnonzero(seen)):
            ix = np.flatnonzero(row > limit)
            order = np.argsort(-row[ix], kind="stable")
            index[i], zs[i] = ix[order], row[ix][order]
    return Outliers(tuple(index), tuple(zs), scale, limit, z_max)


#: what an outlying sample does to an estimate that was made (the channel's weight)
DOWNWEIGHTED = ("The channel's noise SD, estimated from the residual, includes it, so that "
                "channel counts for less in the estimate")


def outlier_text(out: Outliers, names: Sequence[str], t: np.ndarray,
                 consequence: str = DOWNWEIGHTED) -> str | None:
    """The WARN text naming each channel with outlying samples (count, the largest ones with
    their times and robust z; the channel with the largest first) and ``consequence``, or None
    when there are none."""
    if out.count == 0:
        return None
    parts = []
    # the channel with the largest outlier first: where a spike leaks into other channels'
    # residuals (OKID's observer feeds the outputs back), the one it is in leads
    channels = sorted((i for i in range(len(out.index)) if out.index[i].size),
                      key=lambda i: -out.z[i][0])
    for i in channels:
        ix, z = out.index[i], out.z[i]
        listed = ", ".join(f"t = {t[k]:.6g} s ({zk:.3g})" for k, zk in zip(ix[:LISTED], z[:LISTED]))
        more = f", and {ix.size - LISTED} more" if ix.size > LISTED else ""
        parts.append(f"{names[i]}: {ix.size} sample(s), {listed}{more}")
    return ("outlying samples, in robust noise SDs from the fit (the limit for this window is "
            f"{out.limit:.3g}): " + "; ".join(parts) + ". A spike or glitch in the data? "
            + consequence)


def flag_outliers(est, residuals: np.ndarray, names: Sequence[str], t: np.ndarray,
                  apply: bool, alpha: float = OUTLIER_ALPHA,
                  consequence: str = DOWNWEIGHTED) -> Outliers:
    """Record the window's outlying samples in ``est.quality`` (``outlier_samples``; the
    largest robust z of any sample and the limit: ``outlier_z_max``, ``outlier_z_limit``) and
    flag WARN with :func:`outlier_text` when there are any and ``apply``
    (the statistical tests apply: the noise is above the model's numerical floor)."""
    from payload_id.identification.estimate import WARN

    out = outlying_samples(residuals, alpha)
    est.quality["outlier_samples"] = float(out.count)
    est.quality["outlier_z_max"], est.quality["outlier_z_limit"] = out.z_max, out.limit
    text = outlier_text(out, names, t, consequence) if apply else None
    if text:
        est.flag(WARN, text)
    return out
