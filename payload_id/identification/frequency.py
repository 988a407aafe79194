"""The fast method (``method="frequency"``): payload from the identified eigenfrequencies and the
rigid-body inertia, in about 3 ms per 1.8 s window (the modal stage: 14-16 ms).

The paper reads the payload from (lambda^2 M0(m_e, J_e) + K) psi = 0 (Eq. 47) and so needs the
mode shapes psi, which a realization loses first under noise (docs/sensitivity.md). This method
uses only what a window fixes best, each with its standard deviation:

1. Start. A small subspace realization (block Hankel matrices of ``h`` rows of the unit-RMS
   outputs and torque, the torque's row space projected out, the 2N-dimensional dominant
   subspace, A from its shift invariance; SRIM in the correlation form of Juang 1997) gives
   every mode's frequency roughly. Each physically possible band of flexible mode j (payloads
   in [0, inf)) takes the realized mode in it whose damping ratio is nearest the model's.
2. Frequencies by variable projection. Every channel is fitted by linear least squares on the
   modal stage's exact ZOH basis (:func:`payload_id.identification.robust.modal_basis`'s
   functions, :class:`WindowBasis` here) at the current frequencies (rigid 1, t; per flexible
   mode its damped cos / sin and its forced responses F, G to the torque), extended by d/dw of
   each mode's four columns. One Gauss-Newton step of the variable-projection criterion
   sum_i |P_perp(w) y_i|^2 / s_i^2 (Kaufman's Jacobian, from the Schur complement of the
   derivative columns) moves every frequency, and its Fisher information gives the
   frequencies' covariance. Passes repeat until the frequencies have settled (:func:`_settled`:
   the step is below half an SD, or the quadratic convergence seen over the last two passes
   predicts a next step below 0.01 SD), at most :data:`MAX_PASSES` once every mode is in; a
   mode the realization missed enters at the model's frequency for the first pass's payload.
   Frequencies that did not settle are flagged (WARN), and frequencies that no positive
   payload gives (any two of them) end the passes early: the start was on something else.
3. Rigid inertia. The rigid mode of M0 q'' + K q = e1 tau is q = e1 / M11 times the double
   integral of the torque (K e1 = 0), so the coefficient of the rigid forced columns F_0, G_0 in
   channel i is kappa (Cd[i, 0], Cv[i, 0]) with kappa = 1 / M11(m_e, J_e),
   M11 = rho L^3 / 3 + m_e L^2 + J_e. kappa is estimated (weighted least squares over the
   channels, from the Schur complement of F_0, G_0 against the other columns) when the window
   determines it: a single sinusoid does not (its rigid and flexible forced responses span the
   same two functions), a PRBS does.
4. Payload. Each identified frequency satisfies det(K - w_j^2 M0(m_e, J_e)) = 0; with
   M0 = M_link + m_e a a^T + J_e b b^T and S_j = [a b]^T (K - w_j^2 M_link)^-1 [a b] this is
   the bilinear equation 1 - w^2 S_aa m_e - w^2 S_bb J_e + w^4 det(S) m_e J_e = 0. With
   kappa's linear equation, (m_e, J_e) minimise the sum of squared equations, each divided by
   its SD (the frequency SD times d(equation)/dw), by Gauss-Newton from the best closed-form
   solution of any two of them (a quadratic).

Exact for noise-free data of the linear plant (every equation holds at the true payload); under
noise its error follows from the frequencies' SDs (docs/accuracy.md). It reads the payload from
where the linear model puts every identified mode, the 990 rad/s one included, so it shares the
ML's fragility on the nonlinear plant (``modal`` does not). Three checks flag it (WARN): the
misfit of the payload equations (chi-square with n_equations - 2 dof), the gap between each
identified frequency and the model's at the estimate, and :func:`forced_response_test` (the
model's forced response at the estimate must explain the data; the only check left when one
sinusoid gives two equations for the two unknowns).
"""
from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from payload_id.identification.estimate import (ERROR, WARN, WEAK, Estimate, chi2_limit,
                                                 inverse_information)
from payload_id.identification.outliers import flag_outliers
from payload_id.identification.refine import OutputErrorModel
from payload_id.identification.pipeline import check_window, unit_rms
from payload_id.identification.robust import (_coarse_frequency, _omega_band, _zoh_mode,
                                              free_vibration, model_modes, option,
                                              output_error_model, zoh_mode_sensitivity)

#: block rows of the start's subspace realization (4 x 6 channels: a 24 x 24 eigenproblem), at
#: least enough to hold the model's states (:func:`subspace_rows`)
SUBSPACE_ROWS = 4
#: a pass's frequency step below this many SDs ends the variable projection
SETTLED_SD = 0.5
#: passes from one start (the restart of a mode that disagrees runs its own)
MAX_PASSES = 4
#: relative SD below which a frequency counts as known to rounding (noise-free data)
SD_FLOOR = 1e-10
#: an identified frequency this many SDs from the model's at the payload starts the restarts
RESTART_GAP_SD = 5.0


class FrequencyMethodError(ValueError):
    """The window does not determine the payload through the frequency method; ``modes``: the
    flexible modes whose start the passes abandoned (empty when the error is not about one)."""

    def __init__(self, message: str, modes: tuple[int, ...] = ()):
        super().__init__(message)
        self.modes = tuple(modes)


# --------------------------------------------------------------------------------------------
# 1. start: a small subspace realization
# --------------------------------------------------------------------------------------------
def subspace_eigenvalues(u: np.ndarray, y: np.ndarray, dt: float, order: int,
                         rows: int = SUBSPACE_ROWS) -> np.ndarray:
    """Continuous-time eigenvalues [1/s] of an ``order``-state realization of torque ``u`` (K,)
    to outputs ``y`` (m, K), both scaled to unit RMS first: with Y, U the block Hankel matrices
    of ``rows`` block rows, R_hh = Y Y^T - Y U^T (U U^T)^+ U Y^T; its ``order`` dominant
    eigenvectors O span the extended observability matrix; A = O_up^+ O_down."""
    m, K = y.shape
    if rows * m <= order:
        raise FrequencyMethodError(f"{rows} block rows of {m} outputs cannot hold {order} states")
    us, ys, _, _ = unit_rms(u, y)
    us = us[0]
    n = K - rows + 1
    z = np.empty((rows * (m + 1), n))
    for i in range(rows):
        z[i * m:(i + 1) * m] = ys[:, i:i + n]
        z[rows * m + i] = us[i:i + n]
    g = z @ z.T
    hm = rows * m
    ryu, ruu = g[:hm, hm:], g[hm:, hm:]
    lam_u, vec_u = np.linalg.eigh(ruu)
    keep = lam_u > lam_u[-1] * 1e-10
    t = ryu @ vec_u[:, keep]
    rhh = g[:hm, :hm] - (t / lam_u[keep]) @ t.T
    _, vec = np.linalg.eigh(rhh)
    obs = vec[:, -order:]
    a = np.linalg.lstsq(obs[:-m], obs[m:], rcond=None)[0]
    return np.log(np.linalg.eigvals(a).astype(complex)) / dt


def subspace_rows(n_outputs: int, order: int) -> int:
    """The start's default block rows: :data:`SUBSPACE_ROWS`, or more when fewer outputs could
    not hold ``order`` states (the shift invariance needs (rows - 1) m >= order: 2 channels of
    a 3-mode plant, 8 states: 5 rows)."""
    return max(SUBSPACE_ROWS, -(-order // max(n_outputs, 1)) + 1)


def assign_modes(eigenvalues: np.ndarray, bands: list[tuple[float, float]],
                 rigid_frequency: float, nyquist: float, zeta: float = 0.0) -> dict[int, float]:
    """{mode j: undamped-frequency estimate}: per band of flexible mode j (1-based), the
    oscillating realized eigenvalue in it whose damping ratio is nearest the model's ``zeta``
    (each used once; a negative damping ratio, an unstable pole no link has, counts twice). A
    small realization's spurious modes are heavily damped: on a PRBS window at 5 % noise it
    gave 990.9 rad/s (damping 0.000) and 1599.1 rad/s (0.271) in the second mode's band, and
    the band's geometric centre (1290 rad/s, the rule before) is nearer the spurious one."""
    w = np.abs(eigenvalues)
    cand = sorted((float(x), float(-lam.real / x)) for x, lam in zip(w, eigenvalues)
                  if lam.imag > 1e-9 * max(x, 1.0) and rigid_frequency <= x < 0.98 * nyquist)
    out: dict[int, float] = {}
    for j, (lo, hi) in enumerate(bands, start=1):
        inside = [(abs(d - zeta) + max(-d, 0.0), x) for x, d in cand
                  if lo <= x <= hi and x not in out.values()]
        if inside:
            out[j] = min(inside)[1]
    return out


# --------------------------------------------------------------------------------------------
# 2.-3. variable projection on the modal basis
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FrequencyFit:
    """One pass: frequencies after the Gauss-Newton step and their covariance (rad/s), each
    step in SDs, noise SD per channel; :attr:`kappa` when the payload needs it."""

    model: OutputErrorModel
    omegas: dict[int, float]
    covariance: np.ndarray
    step_sd: np.ndarray
    noise_sd: np.ndarray
    resid2: np.ndarray  # |P_perp y_i|^2 per channel at the pass's (not the stepped) frequencies
    basis_omegas: dict[int, float]  # the pass's frequencies (where its basis was built)
    #: the pass's normal equations: (Gram of the normalised columns, their products with y,
    #: column scales, |y_i|^2, index of the first derivative column, samples)
    normal: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int, int]
    #: the least-squares coefficients of the plain columns (m, nb), normalised units
    coefficients: np.ndarray

    def residual(self, basis: "WindowBasis", y: np.ndarray) -> np.ndarray:
        """y - fit (m, K) on the plain columns at :attr:`basis_omegas` (whose energies are
        :attr:`resid2`)."""
        z, nb = basis.columns([self.basis_omegas[j] for j in sorted(self.basis_omegas)])
        sc = self.normal[2]
        return y - (self.coefficients / sc[:nb]) @ z[:, :nb].T

    @property
    def sd(self) -> dict[int, float]:
        return {j: math.sqrt(self.covariance[k, k]) for k, j in enumerate(self.omegas)}

    @functools.cached_property
    def kappa(self) -> tuple[float, float] | None:
        """kappa = 1 / M11 and its SD (None when the window does not determine it), from the
        pass's normal equations (only the pass whose payload is solved needs it)."""
        gram, h, sc, _, nb, _ = self.normal
        return _rigid_kappa(self.model, gram[:nb, :nb], h[:, :nb], sc, self.noise_sd**2)


class WindowBasis:
    """The window's part of the modal basis that does not depend on the frequencies (rigid
    1, t, F_0, G_0 and, with accelerometers, tau), built once per window; :meth:`columns` adds
    every flexible mode's (cos, sin, F, G) and their d/dw (the layout of
    :func:`payload_id.identification.robust.modal_basis`, functions from its
    :func:`~payload_id.identification.robust.zoh_mode_sensitivity`)."""

    def __init__(self, model: OutputErrorModel, u: np.ndarray, n_modes: int):
        K = u.size
        self.model, self.u, self.K = model, u, K
        self.t = np.arange(K) * model.dt
        f0, g0 = _zoh_mode(0.0, 0.0, model.dt, u)
        fixed = [np.ones(K), self.t, f0, g0] + ([u] if np.any(model.ca != 0) else [])
        self.n_fixed = len(fixed)
        self.buffer = np.empty((K, self.n_fixed + 8 * n_modes), order="F")  # columns contiguous
        for k, col in enumerate(fixed):
            self.buffer[:, k] = col
        self.current: tuple[float, ...] | None = None  # the frequencies the buffer holds

    def columns(self, omegas: list[float]) -> tuple[np.ndarray, int]:
        """(columns (K, n_fixed + 8 F): fixed, then (cos, sin, F, G) per mode, then their
        d/dw in the same order; the index of the first derivative column)."""
        zeta = self.model.zeta
        n0, f = self.n_fixed, len(omegas)
        z = self.buffer[:, :n0 + 8 * f]
        if tuple(omegas) == self.current:
            return z, n0 + 4 * f
        self.current = tuple(omegas)
        for k, w in enumerate(omegas):
            c, sn, dc, ds = free_vibration(w, zeta, self.t)
            fk, gk, dfk, dgk = zoh_mode_sensitivity(w, zeta, self.model.dt, self.u)
            b0, d0 = n0 + 4 * k, n0 + 4 * f + 4 * k
            z[:, b0], z[:, b0 + 1], z[:, b0 + 2], z[:, b0 + 3] = c, sn, fk, gk
            z[:, d0], z[:, d0 + 1], z[:, d0 + 2], z[:, d0 + 3] = dc, ds, dfk, dgk
        return z, n0 + 4 * f


def _pinv_sym(g: np.ndarray, rel: float = 1e-12) -> tuple[np.ndarray, int]:
    lam, vec = np.linalg.eigh(g)
    keep = lam > lam[-1] * rel
    return (vec[:, keep] / lam[keep]) @ vec[:, keep].T, int(keep.sum())


def fit_frequencies(basis: WindowBasis, y: np.ndarray, omegas: dict[int, float]) -> FrequencyFit:
    """One variable-projection pass at the flexible frequencies ``omegas`` {mode: rad/s}."""
    model = basis.model
    m, K = y.shape
    modes = sorted(omegas)
    f = len(modes)
    z, nb = basis.columns([omegas[j] for j in modes])
    # the normal equations of the column-normalised basis (scaled after the products)
    gram = z.T @ z
    sc = np.sqrt(np.diag(gram))
    sc = np.where(sc > 0, sc, 1.0)
    gram = gram / np.outer(sc, sc)
    h = (y @ z) / sc
    gb = gram[:nb, :nb]
    gbi, rank = _pinv_sym(gb)
    cb = h[:, :nb] @ gbi                                  # min-norm coefficients (m, nb)
    yy = np.einsum("ij,ij->i", y, y)
    resid2 = yy - np.einsum("ij,ij->i", cb, h[:, :nb])
    rms2 = np.mean(y**2, axis=1)
    s2 = np.maximum(resid2 / max(K - rank, 1), 1e-26 * rms2 + 1e-300)
    gdb = gram[nb:, :nb]
    sdd = gram[nb:, nb:] - gdb @ gbi @ gdb.T               # D^T P_perp D
    hd = h[:, nb:] - cb @ gdb.T                            # D^T P_perp y_i
    # mode k's coefficients in the units of its derivative columns: the fitted signal's
    # derivative d/dw_k sum c col = (these) . (derivative columns)
    n0 = basis.n_fixed
    cm = (cb[:, n0:nb] / sc[n0:nb] * sc[nb:]).reshape(m, f, 4)
    hd = hd.reshape(m, f, 4)
    grad = np.einsum("ika,ika,i->k", cm, hd, 1.0 / s2)
    fisher = np.einsum("ika,kalb,ilb,i->kl", cm, sdd.reshape(f, 4, f, 4), cm, 1.0 / s2)
    try:
        cov = inverse_information(fisher)
        if not np.all(np.diag(cov) > 0):
            # numerically singular: an indefinite inverse (a negative variance) says no more
            raise np.linalg.LinAlgError
        step = cov @ grad
    except np.linalg.LinAlgError:
        cov, step = np.full((f, f), np.inf), np.zeros(f)
    # rounding floor: noise-free data would give SDs of 1e-14 rad/s and meaningless weights
    cov = cov + np.diag((SD_FLOOR * np.array([omegas[j] for j in modes]))**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        step_sd = np.abs(step) / np.sqrt(np.diag(cov))
    new = {j: float(omegas[j] + step[k]) for k, j in enumerate(modes)}
    return FrequencyFit(model, new, cov, step_sd, np.sqrt(s2), np.maximum(resid2, 0.0), dict(omegas),
                        (gram, h, sc, yy, nb, K), cb)


def _rigid_kappa(model: OutputErrorModel, gb: np.ndarray, h: np.ndarray, sc: np.ndarray,
                 s2: np.ndarray) -> tuple[float, float] | None:
    """kappa = 1 / M11 and its SD from the rigid forced columns (F_0, G_0: columns 2, 3), or None
    when the other columns nearly span them (the window does not determine kappa)."""
    rig = [2, 3]
    others = [c for c in range(gb.shape[0]) if c not in rig]
    goi, _ = _pinv_sym(gb[np.ix_(others, others)])
    gro = gb[np.ix_(rig, others)]
    srr = gb[np.ix_(rig, rig)] - gro @ goi @ gro.T
    if np.linalg.eigvalsh(srr)[0] <= 1e-8:  # columns unit-normalised: a relative threshold
        return None
    hr = h[:, rig] - h[:, others] @ goi @ gro.T
    # channel i's rigid coefficients in scaled-column units: kappa (Cd[i,0], Cv[i,0]) * scale
    v = np.column_stack([model.cd[:, 0], model.cv[:, 0]]) * sc[rig][None, :]
    seen = np.any(v != 0, axis=1)
    if not seen.any():
        return None
    num = float(np.sum(np.einsum("ik,ik->i", v, hr)[seen] / s2[seen]))
    den = float(np.sum(np.einsum("ik,kl,il->i", v, srr, v)[seen] / s2[seen]))
    if not den > 0:
        return None
    kappa = num / den
    return kappa, math.hypot(1.0 / math.sqrt(den), SD_FLOOR * kappa)


# --------------------------------------------------------------------------------------------
# 4. payload from the characteristic equations
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PayloadEquations:
    """One row 1 - alpha m - beta J + gamma m J = 0 per identified frequency (``coef`` (F, 3):
    alpha, beta, gamma; ``dcoef``: their derivatives d/dw, for the rows' SDs), the frequencies'
    SDs, and kappa's equation 1 / (M11_link + a0^2 m + b0^2 J) = kappa when known."""

    modes: tuple[int, ...]
    coef: np.ndarray
    dcoef: np.ndarray
    sd: np.ndarray
    kappa: tuple[float, float] | None
    m11_link: float
    a0sq: float
    b0sq: float

    @property
    def count(self) -> int:
        return len(self.modes) + (self.kappa is not None)

    @classmethod
    def build(cls, model: OutputErrorModel, omegas: dict[int, float], sd: dict[int, float],
              kappa: tuple[float, float] | None) -> "PayloadEquations":
        a0sq, b0sq = float(model.a_m[0, 0]), float(model.a_j[0, 0])
        u = np.column_stack([model.a_m[:, 0] / math.sqrt(a0sq), model.a_j[:, 0] / math.sqrt(b0sq)])

        modes = tuple(j for j in sorted(omegas) if math.isfinite(sd[j]) and sd[j] > 0)
        rows, drows = [], []
        for j in modes:
            # S = U^T G^-1 U with G = K - w^2 M_link, dS/dw = 2 w (G^-1 U)^T M_link (G^-1 U)
            w = omegas[j]
            x = np.linalg.solve(model.stiffness - w * w * model.m_link, u)
            (saa, sab), (_, sbb) = u.T @ x
            (daa, dab), (_, dbb) = (2.0 * w) * (x.T @ model.m_link @ x)
            w2 = w * w
            det = saa * sbb - sab * sab
            ddet = daa * sbb + saa * dbb - 2.0 * sab * dab
            rows.append([w2 * saa, w2 * sbb, w2 * w2 * det])
            drows.append([2 * w * saa + w2 * daa, 2 * w * sbb + w2 * dbb,
                          4 * w2 * w * det + w2 * w2 * ddet])
        return cls(modes, np.array(rows, float).reshape(-1, 3), np.array(drows, float).reshape(-1, 3),
                   np.array([sd[j] for j in modes], float), kappa, float(model.m_link[0, 0]),
                   a0sq, b0sq)

    def without(self, mode: int) -> "PayloadEquations":
        keep = [k for k, j in enumerate(self.modes) if j != mode]
        return replace(self, modes=tuple(self.modes[k] for k in keep), coef=self.coef[keep],
                       dcoef=self.dcoef[keep], sd=self.sd[keep])

    def row_sd(self, theta: np.ndarray) -> np.ndarray:
        """SD of each frequency row at payload ``theta``: |d(row)/dw| sd_w."""
        m, j = float(theta[0]), float(theta[1])
        dal, dbe, dga = self.dcoef.T
        s = np.abs(-dal * m - dbe * j + dga * m * j) * self.sd
        return np.where(s > 0, s, np.inf)

    def residuals(self, theta: np.ndarray, row_sd: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray]:
        """(whitened residuals (count,), their Jacobian (count, 2)) at payload ``theta``; each
        frequency row divided by its SD (:meth:`row_sd`, at ``theta`` unless given)."""
        m, j = float(theta[0]), float(theta[1])
        al, be, ga = self.coef.T
        s = self.row_sd(theta) if row_sd is None else row_sd
        r = (1.0 - al * m - be * j + ga * m * j) / s
        jac = np.column_stack([(ga * j - al) / s, (ga * m - be) / s])
        if self.kappa is not None:
            k, sk = self.kappa
            m11 = self.m11_link + self.a0sq * m + self.b0sq * j
            r = np.append(r, (1.0 / m11 - k) / sk)
            jac = np.vstack([jac, [-self.a0sq / (m11 * m11 * sk), -self.b0sq / (m11 * m11 * sk)]])
        return r, jac

    def pair_solutions(self) -> list[np.ndarray]:
        """Positive closed-form solutions of every two equations (each pair: a quadratic in m)."""
        al, be, ga = (self.coef[:, k].tolist() for k in range(3))
        n = len(self.modes)
        polys = []  # (c2, c1, c0, J(m))
        for a in range(n):
            for b in range(a + 1, n):
                # J from row a, substituted into row b
                polys.append((al[b] * ga[a] - ga[b] * al[a],
                              -ga[a] - al[b] * be[a] + be[b] * al[a] + ga[b], be[a] - be[b],
                              lambda m, a=a: (1.0 - al[a] * m) / (be[a] - ga[a] * m)))
        if self.kappa is not None and self.kappa[0] > 0:
            c = 1.0 / self.kappa[0] - self.m11_link
            r = self.a0sq / self.b0sq
            for a in range(n):
                # J = (c - a0^2 m) / b0^2 substituted into row a
                polys.append((-ga[a] * r, -al[a] + be[a] * r + ga[a] * c / self.b0sq,
                              1.0 - be[a] * c / self.b0sq,
                              lambda m, c=c: (c - self.a0sq * m) / self.b0sq))
        out = []
        for c2, c1, c0, j_of in polys:
            for m in _quadratic_roots(c2, c1, c0):
                if m > 0:
                    try:
                        jj = j_of(m)
                    except ZeroDivisionError:
                        continue
                    if jj > 0 and math.isfinite(jj):
                        out.append(np.array([m, jj]))
        return out

    def _gauss_newton(self, theta: np.ndarray, row_sd: np.ndarray):
        """Levenberg-damped Gauss-Newton (positive payloads) with the rows' SDs fixed."""
        r, jac = self.residuals(theta, row_sd)
        cost = float(r @ r)
        lam = 1e-9
        for _ in range(50):
            # 2 x 2 normal equations by hand (numpy's solver costs more than the problem)
            a11, a12, a22 = float(jac[:, 0] @ jac[:, 0]), float(jac[:, 0] @ jac[:, 1]), \
                float(jac[:, 1] @ jac[:, 1])
            g1, g2 = float(jac[:, 0] @ r), float(jac[:, 1] @ r)
            moved = small = False
            for _ in range(30):
                d11, d22 = a11 * (1.0 + lam), a22 * (1.0 + lam)
                det = d11 * d22 - a12 * a12
                if det > 0:
                    s1, s2 = -(d22 * g1 - a12 * g2) / det, -(d11 * g2 - a12 * g1) / det
                    # a step below 1e-4 SD (step' J'J step < 1e-8) ends the iteration
                    small = a11 * s1 * s1 + 2 * a12 * s1 * s2 + a22 * s2 * s2 < 1e-8
                    cand = theta + (s1, s2)
                    if cand[0] > 0 and cand[1] > 0:
                        rc, jc = self.residuals(cand, row_sd)
                        cc = float(rc @ rc)
                        if cc <= cost:
                            theta, r, jac, cost, moved = cand, rc, jc, cc, True
                            break
                    if small:
                        break
                lam = max(lam * 10.0, 1e-12)
            lam = max(lam / 10.0, 1e-12)
            if not moved or small:
                break
        return theta, r, jac, cost

    def best_start(self) -> np.ndarray:
        """The closed-form pair solution with the smallest sum of squared whitened residuals;
        raises FrequencyMethodError when there are fewer than two equations or no positive
        payload satisfies any two of them."""
        if self.count < 2:
            raise FrequencyMethodError(
                f"{self.count} payload equation(s) (identified frequencies "
                f"{list(self.modes)}{', rigid inertia' if self.kappa else ''}): two are needed "
                f"({WEAK})")
        starts = self.pair_solutions()
        with np.errstate(over="ignore", invalid="ignore"):
            costs = [float(np.sum(self.residuals(t)[0] ** 2)) for t in starts]
        if not costs or not np.isfinite(min(costs)):
            raise FrequencyMethodError("no positive payload satisfies any two of the payload "
                                       "equations: the identified frequencies are inconsistent "
                                       f"with the model ({WEAK}, or a wrong model)")
        return starts[int(np.argmin(costs))]

    def solve(self) -> tuple[np.ndarray, np.ndarray, float]:
        """(payload, its covariance, chi-square of the whitened residuals): Gauss-Newton
        (Levenberg-damped, positive) from the best closed-form pair solution."""
        theta = self.best_start()
        # the rows' SDs change slowly with the payload: Gauss-Newton with them fixed (quadratic
        # convergence), then once more with them at the solution
        for _ in range(3):
            sd = self.row_sd(theta)
            theta, r, jac, cost = self._gauss_newton(theta, sd)
            if np.allclose(self.row_sd(theta), sd, rtol=1e-6):
                break
        try:
            cov = inverse_information(jac.T @ jac)
        except np.linalg.LinAlgError:
            cov = np.full((2, 2), np.inf)
        return theta, cov, cost


def _quadratic_roots(c2: float, c1: float, c0: float) -> list[float]:
    """Real roots of c2 x^2 + c1 x + c0 (cancellation-free; linear when c2 is negligible)."""
    if not all(map(math.isfinite, (c2, c1, c0))):
        return []
    if abs(c2) <= 1e-14 * (abs(c1) + abs(c0)):
        return [-c0 / c1] if c1 != 0 else []
    disc = c1 * c1 - 4.0 * c2 * c0
    if disc < 0:
        return []
    q = -0.5 * (c1 + math.copysign(math.sqrt(disc), c1))
    roots = [q / c2]
    if q != 0:
        roots.append(c0 / q)
    return roots


# --------------------------------------------------------------------------------------------
# the stage and the Estimate
# --------------------------------------------------------------------------------------------
#: relative noise SD below which the forced-response test treats the residual as rounding (the
#: simulated and the basis responses of one linear model agree to ~1e-9 of the RMS; the modal
#: stage's ``mismatch_floor`` is the same 1e-5)
FORCED_TEST_FLOOR = 1e-5


def forced_response_test(basis: WindowBasis, y: np.ndarray, fit: FrequencyFit,
                         theta: np.ndarray, covariance: np.ndarray) -> tuple[float, int]:
    """(chi-square, dof): whether every forced response (rigid and flexible: modal residues
    g_j (Cd v_j, Cv v_j) at the model's frequencies, tau for accelerometers) is the model's at
    a payload consistent with the estimate ``theta`` (covariance ``covariance``), with only
    the free vibration (1, t, cos, sin and their d/dw) fitted. The frequencies and kappa fix
    none of this when the window has no redundancy (one sinusoid: two frequencies, two
    unknowns), so it is the check that a linear model with this payload explains the data (the
    nonlinear plant fails it). ~chi-square(dof) when the model is right.

    With e = y - (the model's forced part at theta) and R = P_all - P_free (the projector on
    what the forced columns add to the free ones), the excess |R e|^2 alone is inflated by the
    estimate's own error wherever the forced responses fix the payload better than the
    frequencies do (strain gauges: median 13 on 8 dof, 1 in 10 windows over the 1e-4 limit).
    So the payload may move by d, at the price d^T C^-1 d: with b_k = R (d forced / d theta_k)
    (forward differences), the statistic is min_d |R e - B d|^2 + d^T C^-1 d
    = |R e|^2 - (B^T R e)^T (B^T B + C^-1)^-1 (B^T R e), chi-square with dim(R) dof (Woodbury:
    R e ~ N(0, I + B C B^T)). All of it as quadratic forms of the small residual e (not
    differences of |y|^2-sized numbers, which the sinusoid's nearly collinear columns would turn
    into rounding noise) on the pass's Gram matrix, channels weighted by their noise SDs."""
    model = basis.model
    gram, _, sc, yy, nb, K = fit.normal
    m = y.shape[0]
    modes = sorted(fit.basis_omegas)
    f = len(modes)
    n0 = basis.n_fixed
    z, _ = basis.columns([fit.basis_omegas[j] for j in modes])

    def forced(th) -> np.ndarray:
        """The model's forced part at payload th as coefficients of the columns (physical
        units), the flexible modes' frequency offsets taken by their d/dw columns."""
        omega, v, g = model.modes(th)
        pd = model.cd @ v - (model.ca @ v) * (omega**2)[None, :]
        pv = model.cv @ v - (model.ca @ v) * (2.0 * model.zeta * omega)[None, :]
        coef = np.zeros((m, z.shape[1]))
        coef[:, 2], coef[:, 3] = pd[:, 0] * g[0], pv[:, 0] * g[0]
        if n0 > 4:
            coef[:, 4] = (model.ca @ v) @ g
        for k, j in enumerate(modes):
            b0, d0 = n0 + 4 * k, nb + 4 * k
            delta = omega[j] - fit.basis_omegas[j]
            coef[:, b0 + 2], coef[:, b0 + 3] = pd[:, j] * g[j], pv[:, j] * g[j]
            coef[:, d0 + 2], coef[:, d0 + 3] = delta * pd[:, j] * g[j], delta * pv[:, j] * g[j]
        return coef

    theta = np.asarray(theta, float)
    free = [0, 1] + [n0 + 4 * k + c for k in range(f) for c in (0, 1)] \
        + [nb + 4 * k + c for k in range(f) for c in (0, 1)]
    c0 = forced(theta)
    e = y - c0 @ z.T
    # products with the normalised columns: of the residual, and of d(forced)/d theta_k (in
    # the span of the columns, so its products are its coefficients times the Gram matrix;
    # forward differences: the statistic needs B to a few digits only)
    q = np.empty((3,) + c0.shape)
    q[0] = (e @ z) / sc
    for k in range(2):
        h = 1e-6 * max(abs(theta[k]), 1.0)
        step = np.zeros(2)
        step[k] = h
        q[k + 1] = ((forced(theta + step) - c0) / h * sc) @ gram
    gi, r_all = _pinv_sym(gram)
    gfi, r_free = _pinv_sym(gram[np.ix_(free, free)])
    w = 1.0 / np.maximum(fit.noise_sd**2, FORCED_TEST_FLOOR**2 * yy / K)
    # <R u_i, R v_i> / s_i^2 summed over the channels, for u, v in (e, b_1, b_2)
    qf = q[:, :, free]
    inner = np.einsum("aik,bik->ab", (q @ gi) * w[:, None], q) \
        - np.einsum("aik,bik->ab", (qf @ gfi) * w[:, None], qf)
    # (B^T B + C^-1)^-1 = (I + C B^T B)^-1 C: no inverse of C, so a singular C (a payload
    # direction known exactly) simply allows no shift along it
    bta, btb = inner[1:, 0], inner[1:, 1:]
    cov = np.asarray(covariance, float)
    try:
        shrink = np.linalg.solve(np.eye(2) + cov @ btb, cov @ bta)
        chi2 = float(inner[0, 0] - bta @ shrink)
    except np.linalg.LinAlgError:
        chi2 = math.nan
    return chi2, max(m * (r_all - r_free), 1)


@dataclass(frozen=True)
class FrequencyStageResult:
    """The payload, its covariance, the equations' chi-square and dof, the last pass's fit and
    equations, the modes the subspace start found, the number of passes run (every start's and trial's: :class:`_PassCount`), the model's
    frequencies at the payload, the forced-response test (:func:`forced_response_test`) and
    whether the last pass's frequencies settled (:func:`_settled`)."""

    theta: np.ndarray
    covariance: np.ndarray
    chi2: float
    dof: int
    fit: FrequencyFit
    equations: PayloadEquations
    started: dict[int, float]
    passes: int
    omega_model: np.ndarray
    forced_chi2: float
    forced_dof: int
    settled: bool
    #: the last pass's residual (m, K): :meth:`FrequencyFit.residual`
    residual: np.ndarray


@dataclass(frozen=True)
class _Run:
    """Passes from one start: the last fit, its payload equations and their solution, and
    whether the last fit settled."""

    fit: FrequencyFit
    equations: PayloadEquations
    theta: np.ndarray
    covariance: np.ndarray
    chi2: float
    omega_model: np.ndarray
    settled: bool


def _settled(step_sd: np.ndarray, previous: np.ndarray | None) -> bool:
    """Whether a pass's stepped frequencies are the optimum's to a small fraction of an SD: its
    step is below :data:`SETTLED_SD`, or it is at most 3 SD and Gauss-Newton is visibly
    converging quadratically (the step at least 4x smaller than the last pass's, over the same
    modes) and the next step it predicts, s^3 / s_prev^2 (each step ~ c s_prev^2), is below
    0.01 SD. The pass's covariance is that of its own (pre-step) frequencies: within 3 SD of
    the optimum it changes by well under 1 %."""
    s = float(np.max(step_sd))
    if s <= SETTLED_SD:
        return True
    if previous is None or previous.shape != step_sd.shape:
        return False
    s_prev = float(np.max(previous))
    return s <= 3.0 and s <= 0.25 * s_prev and s**3 <= 0.01 * s_prev**2


class _PassCount:
    """The variable-projection passes run on one window: every start's, the one-pass trials of
    a missing mode's roots, and those of starts that ended in an error."""

    def __init__(self) -> None:
        self.n = 0


def _passes(model: OutputErrorModel, basis: WindowBasis, y: np.ndarray,
            omegas: dict[int, float], count: _PassCount | None = None) -> _Run:
    """Variable-projection passes from ``omegas`` until settled (at most MAX_PASSES), each
    counted in ``count``."""
    nyq = math.pi / model.dt
    count = count if count is not None else _PassCount()
    passes = entered = 0
    previous = None
    while True:
        passes += 1
        count.n += 1
        fit = fit_frequencies(basis, y, omegas)
        settled = _settled(fit.step_sd, previous)
        previous = fit.step_sd
        lost = {j: w for j, w in fit.omegas.items() if not 0.0 < w < 0.98 * nyq}
        if lost:
            raise FrequencyMethodError(
                "the variable projection moved " + ", ".join(
                    f"mode {j} to {w:.6g} rad/s" for j, w in lost.items())
                + f" (outside (0, {0.98 * nyq:.6g}) rad/s): its start was not that mode",
                tuple(lost))
        missing = [j for j in range(1, model.n_dof) if j not in fit.omegas]
        # MAX_PASSES once every mode is in (a mode entering restarts the count)
        final = not missing and (settled or passes - entered >= MAX_PASSES)
        if missing and passes >= MAX_PASSES:
            final = True
        if not (final or missing):
            # the payload waits for the last pass; but equations no positive payload satisfies
            # (any two of them) mean a start on something else: fail now, not after MAX_PASSES
            # (the frequencies' rows first: when two of them agree, kappa's row cannot change
            # that, and kappa costs a Schur complement)
            rows = PayloadEquations.build(model, fit.omegas, fit.sd, None)
            if rows.count < 2 or not rows.pair_solutions():
                PayloadEquations.build(model, fit.omegas, fit.sd, fit.kappa).best_start()
            omegas = fit.omegas
            continue
        eqs = PayloadEquations.build(model, fit.omegas, fit.sd, fit.kappa)
        theta, cov, chi2 = eqs.solve()
        om_model = model.frequencies(theta)
        if final:
            return _Run(fit, eqs, theta, cov, chi2, om_model, settled and not missing)
        omegas = _enter_missing(model, basis, y, fit, eqs, theta, missing, count)
        entered = passes


def _enter_missing(model: OutputErrorModel, basis: WindowBasis, y: np.ndarray,
                   fit: FrequencyFit, eqs: PayloadEquations, theta: np.ndarray,
                   missing: list[int], count: _PassCount) -> dict[int, float]:
    """The next pass's frequencies: ``fit``'s, with each mode the start missed at the model's
    frequency for the payload. Two equations (one frequency and kappa) often have two positive
    roots, equally exact: then each root's frequencies are tried for one pass and the one that
    fits the data better (noise-weighted residual) is kept, not the one rounding prefers."""
    nyq = math.pi / model.dt
    thetas = eqs.pair_solutions() if eqs.count == 2 else [theta]
    cands = []
    for th in thetas or [theta]:
        om = model.frequencies(th)
        cand = dict(fit.omegas)
        cand.update({j: float(om[j]) for j in missing if 0 < om[j] < 0.98 * nyq})
        if cand not in cands:
            cands.append(cand)
    if len(cands) == 1:
        return cands[0]
    w = 1.0 / fit.noise_sd**2
    scored = []
    for cand in cands:
        count.n += 1
        try:
            scored.append((float(fit_frequencies(basis, y, cand).resid2 @ w), len(scored)))
        except (FrequencyMethodError, np.linalg.LinAlgError, ValueError):
            continue
    return cands[min(scored)[1]] if scored else cands[0]


def _gaps(fit: FrequencyFit, om_model: np.ndarray) -> dict[int, float]:
    """|model frequency at the payload - identified frequency| / SD per identified mode."""
    return {j: abs(om_model[j] - w) / fit.sd[j] for j, w in fit.omegas.items()}


def _restart_candidates(model: OutputErrorModel, run: _Run) -> list[tuple[int, float]]:
    """[(mode j, the model's frequency of mode j at a payload of the other equations)], the
    farthest (in mode j's SDs) first. With one equation more than unknowns the equations alone
    cannot tell which frequency is wrong (whichever row is left out, the rest is exactly
    determined and every standardized deleted residual is the same) and an exactly determined
    pair has up to two positive roots: every mode and every root is a candidate, and the data
    fit of each restart decides."""
    out = []
    for j in run.equations.modes:
        rest = run.equations.without(j)
        try:
            thetas = rest.pair_solutions() if rest.count == 2 else [rest.solve()[0]]
            freqs = [float(model.frequencies(theta)[j]) for theta in thetas]
        except (FrequencyMethodError, np.linalg.LinAlgError):
            continue
        out += [(abs(w_j - run.fit.omegas[j]) / run.fit.sd[j], j, w_j) for w_j in freqs if w_j > 0]
    return [(j, w_j) for _, j, w_j in sorted(out, reverse=True)]


def frequency_stage(model: OutputErrorModel, u: np.ndarray, y: np.ndarray,
                    rigid_frequency: float = 2.0, rows: int = SUBSPACE_ROWS) -> FrequencyStageResult:
    """Payload (m_e, J_e) from torque ``u`` (K,) and outputs ``y`` (m, K): see the module.

    ``rows``: block rows of the subspace start. When the model at the payload misses an identified
    frequency by more than :data:`RESTART_GAP_SD` SDs, or the payload equations' chi-square is
    improbable (the start took a spurious mode), each mode is restarted once at the model's
    frequency for the payload of the other equations (:func:`_restart_candidates`); the restart
    with the lowest chi-square is kept among those that have converged, agree better with the
    model and fit the data at least as well."""
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    key = ("frequency_bands", float(rigid_frequency))
    bands = model.derive(key, lambda: [_omega_band(model, j, rigid_frequency)
                                        for j in range(1, model.n_dof)])
    lam = subspace_eigenvalues(u, y, model.dt, 2 * model.n_dof, rows)
    started = assign_modes(lam, bands, rigid_frequency, math.pi / model.dt, model.zeta)
    if not started:
        raise FrequencyMethodError("the subspace start found no oscillating mode in any "
                                   f"flexible mode's possible band ({WEAK})")
    basis = WindowBasis(model, u, model.n_dof - 1)
    count = _PassCount()
    try:
        run = _passes(model, basis, y, dict(started), count)
    except FrequencyMethodError as exc:
        # the small realization took something else for the first flexible mode (weakly
        # observed, e.g. through strain gauges only): start it at the peak of the residual
        # periodogram instead, as the modal stage does; another mode whose start was lost
        # enters at the model's frequency instead
        rms = np.sqrt(np.mean(y**2, axis=1))
        w1 = _coarse_frequency(model, u, y, 1.0 / np.where(rms > 0, rms, 1.0), bands[0], {})
        start = {j: w for j, w in started.items() if j not in exc.modes}
        run = _passes(model, basis, y, {**start, 1: w1}, count)
    gaps = _gaps(run.fit, run.omega_model)
    if run.equations.count > 2 and (max(gaps.values()) > RESTART_GAP_SD
                                    or run.chi2 > chi2_limit(run.equations.count - 2)):
        # restart each disagreeing mode once at the frequency the other equations give it; a
        # restart replaces the best run so far when it has converged, has as many equations as
        # the first run (fewer would make its chi-square small by having less to test), agrees
        # better with the model and fits the data at least as well (a wrong model must not pull
        # a frequency off the data)
        w2 = 1.0 / run.fit.noise_sd**2
        first = run
        for j, w_j in _restart_candidates(model, first):
            omegas = dict(first.fit.omegas)
            omegas[j] = w_j
            try:
                again = _passes(model, basis, y, omegas, count)
            except (FrequencyMethodError, np.linalg.LinAlgError, ValueError):
                continue
            if again.settled and again.equations.count == first.equations.count and \
                    again.chi2 < run.chi2 and \
                    float(again.fit.resid2 @ w2) <= float(run.fit.resid2 @ w2) + 1.0:
                run = again
    forced = forced_response_test(basis, y, run.fit, run.theta, run.covariance)
    return FrequencyStageResult(run.theta, run.covariance, run.chi2,
                                max(run.equations.count - 2, 0), run.fit, run.equations, started,
                                count.n, run.omega_model, *forced, run.settled,
                                run.fit.residual(basis, y))


def identify_frequency(window, config) -> Estimate:
    """``identify(window, config)`` for ``method="frequency"``: see the module docstring."""
    t0 = time.perf_counter()
    est = Estimate(method="frequency")
    dt = check_window(window, config, est, observer=False)
    if dt is None:
        return est
    model = output_error_model(config.plant, config.sensors, dt)
    if window.y.shape[0] < 2:
        est.flag(ERROR, "the frequency method needs at least two output channels: from one, "
                 "its start and payload equations leave wrong payloads unflagged (with enough "
                 "subspace rows, 11 of 648 single-channel windows came out OK 20-60 SD off in a "
                 "review); use method modal or ml")
        return est
    try:
        res = frequency_stage(model, window.tau, window.y, config.rigid_frequency,
                              int(option(config, "frequency_subspace_rows",
                                         subspace_rows(window.y.shape[0], 2 * model.n_dof))))
    except (FrequencyMethodError, np.linalg.LinAlgError, ValueError) as exc:
        est.flag(ERROR, f"frequency method failed: {exc}")
        return est
    identified = {j: (complex(-model.zeta * w, w * math.sqrt(1 - model.zeta ** 2)), "")
                  for j, w in res.fit.omegas.items()}
    est.modes = model_modes(model, res.theta, identified, None, config.rigid_frequency)
    est.order = 2 * model.n_dof
    q = est.quality
    q["frequency_passes"] = float(res.passes)
    q["frequency_last_step_sd"] = float(np.max(res.fit.step_sd))
    q["payload_equations"] = float(res.equations.count)
    q["payload_equations_chi2"] = res.chi2
    if res.fit.kappa is not None:
        q["rigid_inverse_inertia"], q["rigid_inverse_inertia_sd"] = res.fit.kappa
    for j, w in res.fit.omegas.items():
        q[f"omega_identified:{j}"] = w
        q[f"omega_identified_sd:{j}"] = res.fit.sd[j]
    noise_rel = est.record_noise(config.sensors.names, res.fit.noise_sd, window.y)
    flag_outliers(est, res.residual, config.sensors.names, model.dt,
                  config.residual_tests_apply(noise_rel))
    if not est.set_payload(res.theta[0], res.theta[1], res.covariance):
        return est
    est.flag_uncertainty(max(est.sd_mass / est.mass, est.sd_inertia / est.inertia),
                         config.max_relative_sd)
    if est.status == ERROR:
        return est
    # each identified frequency must be the model's frequency of the mode it was assigned to
    gaps = _gaps(res.fit, res.omega_model)
    q["frequency_gap_sd"] = float(max(gaps.values()))
    gmax = float(option(config, "max_frequency_gap_sd", 5.0))
    bad = [f"mode {j}: identified {res.fit.omegas[j]:.6g} rad/s, model {res.omega_model[j]:.6g} "
           f"rad/s ({g:.3g} SD)" for j, g in gaps.items() if g > gmax]
    q["forced_response_chi2"], q["forced_response_dof"] = res.forced_chi2, float(res.forced_dof)
    if not res.forced_chi2 <= chi2_limit(res.forced_dof):  # NaN fails too
        est.flag(WARN, f"model mismatch: the linear model with this payload does not reproduce "
                 f"the forced response (chi-square {res.forced_chi2:.3g} on "
                 f"{res.forced_dof} dof): the estimate is not the data's, whether the method "
                 f"settled on a wrong solution or the plant is not this linear model "
                 f"(nonlinear, other parameters); compare with method modal")
    missing = [j for j in range(1, model.n_dof) if j not in res.fit.omegas]
    roots = res.equations.pair_solutions() if missing and res.equations.count == 2 else []
    if len(roots) > 1:
        # one frequency and kappa: two payloads satisfy them exactly and the equations cannot
        # choose between them (the method does not guess)
        est.withhold(f"flexible mode(s) {missing} not identified, and the remaining two "
                     "equations have " + " and ".join(f"({t[0]:.4g} kg, {t[1]:.4g} kg m^2)"
                                                      for t in roots)
                     + f" as exact solutions: the window does not determine the payload ({WEAK})")
        return est
    if missing:
        est.flag(WARN, f"flexible mode(s) {missing} not identified (neither the start nor the "
                 f"model's frequency at the payload gave them): the payload rests on the other "
                 f"equations alone ({WEAK})")
    elif not res.settled:
        est.flag(WARN, f"the frequencies did not settle: after {res.passes} "
                 f"variable-projection passes in all the last still moved them by "
                 f"{q['frequency_last_step_sd']:.3g} SD, so they and their SDs are not the "
                 f"optimum's ({WEAK})")
    # the SDs have a rounding floor (SD_FLOOR), so both tests hold on noise-free data too
    if res.chi2 > chi2_limit(res.dof):
        est.flag(WARN, f"model mismatch: the payload equations disagree (chi-square "
                 f"{res.chi2:.3g} on {res.dof} dof; identified frequencies "
                 + ", ".join(f"{w:.6g}" for w in res.fit.omegas.values()) + " rad/s"
                 + (", rigid inertia 1/M11" if res.fit.kappa else "") + ")")
    if bad:
        est.flag(WARN, "model mismatch: the model with the estimate misses identified "
                 "frequencies: " + "; ".join(bad))
    est.quality["seconds"] = time.perf_counter() - t0
    return est
