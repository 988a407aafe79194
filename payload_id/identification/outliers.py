"""Outlying samples in output residuals: a spike or glitch that a channel's noise SD absorbs.

A single sample far off (a sensor glitch, a dropped bit) changes little in a least-squares
fit: the channel's noise SD, estimated from the residual, absorbs it and the channel simply
counts for less (one sample at 1e6 x the RMS leaves the estimate right and the channel in
effect dropped). Nor does it colour the residual: the Ljung-Box test of
:mod:`payload_id.identification.whiteness` does not see it. This test does. Per channel i,
with the residual's median mu_i and robust scale

    s_i = 1.4826 median_k |r_ik - mu_i|   (the SD for Gaussian noise, whatever a few samples do),

sample k is beyond the limit when |r_ik - mu_i| / s_i exceeds the two-sided Gaussian quantile
at ``alpha / (2 m K)`` (Bonferroni over the window's m K samples: Gaussian noise exceeds it in
about ``alpha`` of the windows, from a few hundred samples per channel on; below that the
scale's own scatter, about 1.1 / sqrt(K), raises the rate: 1.2 % of Gaussian windows are
reported at 4 x 100 samples, 0.3 % at 6 x 200, 0.01 % at 4 x 300). Such samples are reported only where
they matter: when they carry at least :data:`OUTLIER_SHARE` of the channel's residual energy,
i.e. when they raise its noise SD by 5 % or more (a spike of 30 noise SDs in a 1.8 s window
carries a third; one of 10 SDs, 6 %, is recorded and not reported). Noise with heavier tails
than a Gaussian's goes beyond the limit too: Student t with 10 dof in most windows, with at most
7 % of the energy (not reported); t with 5 dof and Laplace noise carry more, and are reported in
about two windows of three. So is a model mismatch that the fit leaves in a few samples (a
delayed sensor under a PRBS, at the torque steps): the WARN text names these causes beside a
glitch. The ML's and the frequency method's linear fits of the nonlinear plant leave such
samples at the end of 0.5 s accelerometer windows; those windows are WARN for the mismatch
already.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.special

from payload_id.identification.estimate import WARN

#: family-wise false-alarm level over a window's samples (Gaussian noise)
OUTLIER_ALPHA = 1e-3
#: share of a channel's residual energy the samples beyond the limit must carry to be reported
#: (they raise its noise SD by 1 / sqrt(1 - share) - 1 = 5 % or more)
OUTLIER_SHARE = 0.1
#: median absolute deviation -> SD for Gaussian noise
MAD_TO_SD = 1.482602218505602
#: samples listed by name in the WARN text (the count covers all)
LISTED = 3


@dataclass(frozen=True)
class Outliers:
    """The reported outlying samples of a window's residuals (m, K): per channel the indices and
    their robust z = |r - median| / s (largest first; empty where the channel's samples beyond
    the limit carry less than :data:`OUTLIER_SHARE` of its residual energy), the robust scales
    ``scale`` (m,), the share of each channel's residual energy in its samples beyond the limit
    (``share`` (m,), reported or not), the limit, and the largest z of any sample (``z_max``:
    how far below the limit a clean window stays)."""

    index: tuple[np.ndarray, ...]
    z: tuple[np.ndarray, ...]
    scale: np.ndarray
    share: np.ndarray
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


def outlying_samples(residuals: np.ndarray, alpha: float = OUTLIER_ALPHA,
                     share: float = OUTLIER_SHARE) -> Outliers:
    """The samples of ``residuals`` (m, K) beyond :func:`outlier_limit` of their channel's
    robust scale, reported per channel when they carry at least ``share`` of its residual
    energy (see the module). A channel whose scale is 0 or not finite (a constant or exactly
    fitted residual, a non-finite one) has nothing to measure them against and none."""
    r = np.atleast_2d(np.asarray(residuals, dtype=float))
    m, K = r.shape
    empty = (np.zeros(0, dtype=np.intp), np.zeros(0))
    index, zs = [empty[0]] * m, [empty[1]] * m
    shares = np.zeros(m)
    limit = outlier_limit(m * K, alpha)
    finite = np.all(np.isfinite(r), axis=1)
    if K == 0 or not finite.any():
        return Outliers(tuple(index), tuple(zs), np.full(m, np.nan), shares, limit, 0.0)
    rf = r[finite]
    dev = np.abs(rf - _median_rows(rf)[:, None])
    scale = np.full(m, np.nan)
    scale[finite] = MAD_TO_SD * _median_rows(dev)
    seen = scale[finite] > 0
    rows = np.flatnonzero(finite)[seen]
    dev = dev[seen]
    z = dev / scale[rows][:, None]
    z_max = float(np.max(z)) if z.size else 0.0
    if z_max > limit:
        # the energies in robust units, capped so that a bit-flip-sized glitch cannot overflow
        # its square (a 1e154 residual did): the share is a ratio, the units drop out
        zc = np.minimum(z, 1e100)
        energy = np.einsum("ij,ij->i", zc, zc)
        for zr, zcr, e, i in zip(z, zc, energy, rows):
            ix = np.flatnonzero(zr > limit)
            if not ix.size:
                continue
            shares[i] = float(zcr[ix] @ zcr[ix]) / e
            if shares[i] >= share:
                order = np.argsort(-zr[ix], kind="stable")
                index[i], zs[i] = ix[order], zr[ix][order]
    return Outliers(tuple(index), tuple(zs), scale, shares, limit, z_max)


#: where outlying samples come from, and what they do to an estimate (the channel's weight)
CAUSES = ("Possible causes: a spike or glitch in the data, noise with heavier tails than a "
          "Gaussian's, or a model mismatch left in a few samples (a sensor delay at torque "
          "steps, the end of a short window on the nonlinear plant). The channel's noise SD, "
          "estimated from the residual, includes them, so that channel counts for less in the "
          "estimate")


def outlier_text(out: Outliers, names: Sequence[str], dt: float) -> str | None:
    """The WARN text naming each channel with reported outlying samples (count, the largest
    ones as sample index and time into the window, ``dt`` [s] per sample, with their robust z;
    their share of its residual energy and how much they raise its estimated noise SD; the
    channel with the largest first), or None when there are none. A glitch's z is that of the
    fit's residual, which has absorbed part of it (a 1000-SD spike reads 430-1000)."""
    if out.count == 0:
        return None
    parts = []
    channels = sorted((i for i in range(len(out.index)) if out.index[i].size),
                      key=lambda i: -out.z[i][0])
    for i in channels:
        ix, z = out.index[i], out.z[i]
        listed = ", ".join(f"sample {k} ({k * dt:.6g} s into the window, {zk:.3g})"
                           for k, zk in zip(ix[:LISTED], z[:LISTED]))
        more = f", and {ix.size - LISTED} more" if ix.size > LISTED else ""
        sh = float(out.share[i])
        raised = (f" (its estimated noise SD {100.0 * (1.0 / np.sqrt(1.0 - sh) - 1.0):.3g} % "
                  f"larger with them)" if sh < 0.99 else "")
        which = "" if ix.size == 1 else ", the largest"
        parts.append(f"{names[i]}: {ix.size} sample(s) beyond it{which}: {listed}{more}; they "
                     f"carry {100.0 * sh:.3g} % of its residual energy{raised}")
    return ("outlying samples, in robust noise SDs from the fit (the limit for this window is "
            f"{out.limit:.3g}): " + "; ".join(parts) + ". " + CAUSES)


def flag_outliers(est, residuals: np.ndarray, names: Sequence[str], dt: float, apply: bool,
                  alpha: float = OUTLIER_ALPHA) -> Outliers:
    """Record the window's outlying samples in ``est.quality`` (``outlier_samples``, the
    reported ones; the largest robust z of any sample and the limit: ``outlier_z_max``,
    ``outlier_z_limit``; the largest share of a channel's residual energy beyond the limit:
    ``outlier_energy_share``) and flag WARN with :func:`outlier_text` when any are reported
    and ``apply`` (the statistical tests apply: the noise is above the model's numerical
    floor)."""
    out = outlying_samples(residuals, alpha)
    q = est.quality
    q["outlier_samples"] = float(out.count)
    q["outlier_z_max"], q["outlier_z_limit"] = out.z_max, out.limit
    q["outlier_energy_share"] = float(np.max(out.share)) if out.share.size else 0.0
    text = outlier_text(out, names, dt) if apply else None
    if text:
        est.flag(WARN, text)
    return out
