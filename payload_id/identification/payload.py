"""Payload least squares from identified modes (paper Eq. 47-54, Appendix B).

Every mode satisfies (lambda_j^2 M0(m_e, J_e) + K) psi_j = 0 (Eq. 47). M0 is linear in the payload,
M0 = M_link + m_e A_m + J_e A_J (see :mod:`payload_id.model.manipulator`), so each non-rigid mode
gives N complex equations

    [lambda^2 A_m psi, lambda^2 A_J psi] [m_e; J_e] = -(lambda^2 M_link + K) psi

whose real and imaginary parts are stacked over all modes into Xi w = delta (Eq. 52-53) and solved
by least squares (Eq. 54). For N = 3 the rows are exactly Appendix B's a_ij and b_i.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from payload_id.identification.estimate import ROUNDING_RELATIVE_SD, inverse_information
from payload_id.model.manipulator import ManipulatorModel


@dataclass(frozen=True)
class PayloadFit:
    """mass [kg], inertia [kg m^2], covariance (2x2) from the LS residual, condition of Xi
    (columns scaled to unit norm), rows used, residual RMS, rank of Xi."""

    mass: float
    inertia: float
    covariance: np.ndarray
    condition: float
    n_rows: int
    residual_rms: float
    rank: int


def payload_equations(model: ManipulatorModel, eigenvalue: complex, psi: np.ndarray,
                      weight: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """(Xi rows (2N, 2), delta (2N,)) for one mode: real parts stacked over imaginary parts."""
    a_m, a_j = model.payload_mass_basis
    l2 = complex(eigenvalue) ** 2
    xi = np.column_stack([l2 * (a_m @ psi), l2 * (a_j @ psi)])
    delta = -(l2 * (model.link_mass_matrix @ psi) + model.stiffness_matrix @ psi)
    xi_r = np.vstack([xi.real, xi.imag]) * weight
    d_r = np.concatenate([delta.real, delta.imag]) * weight
    return xi_r, d_r


def solve_payload(xi: np.ndarray, delta: np.ndarray) -> PayloadFit:
    """Least squares Xi w = delta with a residual-based covariance s^2 (Xi^T Xi)^-1."""
    scale = np.linalg.norm(xi, axis=0)
    scale[scale == 0] = 1.0
    xs = xi / scale
    w_s, _, rank, sv = np.linalg.lstsq(xs, delta, rcond=None)
    w = w_s / scale
    resid = delta - xi @ w
    dof = max(xi.shape[0] - 2, 1)
    s2 = float(resid @ resid) / dof
    cond = float(sv[0] / sv[-1]) if len(sv) == 2 and sv[-1] > 0 else float("inf")
    if rank == 2:
        cov = s2 * inverse_information(xs.T @ xs) / np.outer(scale, scale)
    else:
        cov = np.full((2, 2), np.inf)
    return PayloadFit(float(w[0]), float(w[1]), cov, cond, xi.shape[0],
                      float(np.sqrt(np.mean(resid**2))), int(rank))


#: relative spread of the modes' payloads below which they agree whatever the statistic says:
#: noise-free windows are identified to 1e-10 .. 3e-8 (a 5 x 8 Hankel matrix), where the
#: residuals, and so the per-mode covariances, are rounding
MODE_AGREEMENT_FLOOR = 1e-6


def mode_consistency(xi_rows: list[np.ndarray], d_rows: list[np.ndarray]
                     ) -> tuple[float, int, float]:
    """(chi-square, dof, spread): do the modes agree on the payload? Each mode's own rows
    (Eq. 52-53 for that mode alone) give a solution w_j with its residual covariance C_j (plus
    the rounding floor :data:`~payload_id.identification.estimate.ROUNDING_RELATIVE_SD`); the
    statistic is sum_j (w_j - w)^T C_j^-1 (w_j - w) about their weighted mean w, on
    2 (n_modes - 1) dof (for two modes d^T (C_1 + C_2)^-1 d, d = w_1 - w_2); ``spread`` is the
    largest relative difference of a mode's mass or inertia from w. The stacked fit's
    covariance (:func:`solve_payload`) sees only the residual of the rows, not how far apart
    the modes' payloads are, so it is too small when the identified mode shapes are off.

    Each C_j rests on few residual dof (2N rows, 2 unknowns), so the statistic has heavier
    tails than chi-square: on exact rows with independent Gaussian errors, 20000 draws
    exceeded the chi-square 1e-4 limit (18.4 for 2 dof) in 1.4 % of the cases. Chow's F test,
    which pools one variance over the modes, is exact there but misses most of the windows
    that matter (at 1e-4 noise, OK estimates 5-12 % off): the modes' rows differ in scale by
    the ratio of their eigenvalues squared. (nan, 0, nan) with fewer than two modes or a mode
    that alone does not determine both parameters."""
    if len(xi_rows) < 2:
        return math.nan, 0, math.nan
    ws, infos = [], []
    for xi, d in zip(xi_rows, d_rows):
        fit = solve_payload(xi, d)
        if fit.rank < 2 or not np.all(np.isfinite(fit.covariance)):
            return math.nan, 0, math.nan
        w = np.array([fit.mass, fit.inertia])
        cov = fit.covariance + np.diag((ROUNDING_RELATIVE_SD * np.abs(w)) ** 2)
        ws.append(w)
        infos.append(inverse_information(cov))
    mean = np.linalg.solve(sum(infos), sum(i @ w for i, w in zip(infos, ws)))
    chi2 = float(sum((w - mean) @ i @ (w - mean) for i, w in zip(infos, ws)))
    spread = float(max(np.max(np.abs(w - mean) / np.abs(mean)) for w in ws))
    return chi2, 2 * (len(ws) - 1), spread
