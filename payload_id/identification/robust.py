"""A noise-robust modal stage (``method="modal"``): eigenfrequency by variable projection, modal
amplitudes by linear least squares, payload by minimum distance on the modal parameters.

Why not the paper's chain. OKID regresses the outputs on their own noisy past
(errors-in-variables), the paper's single 3.5 rad/s sinusoid is persistently exciting of order 2
only, and the 990 rad/s mode's free vibration is barely excited, so the realized mode shapes (the
only thing Eq. 47 uses besides the eigenvalue) collapse at 1e-4 noise (docs/sensitivity.md). The
identified *frequency* of the well-excited mode survives far longer. This stage keeps the idea of
the paper (eigenvalue + modal content -> payload through (lambda^2 M0 + K) psi = 0), but
estimates every modal quantity with an output-error criterion, which is unbiased under output
noise, and lets the physics weigh each number:

1. Modal basis. For eigenfrequencies w_j (rigid w_0 = 0) the window's outputs are, exactly for the
   linear ZOH plant and any input, linear combinations of the per-channel functions
   free:   1, t (rigid) and e^{-s_j t} cos / sin (w_dj t) (flexible mode j)
   forced: F_j, G_j = displacement / velocity of a unit-gain mode j driven by the torque
           (ZOH second-order filters), and tau itself for accelerometers,
   plus d/dw of mode j's four columns, so that a model frequency w_j(theta) near the basis
   frequency is represented to first order.
2. Eigenfrequency. The first flexible frequency (``mode``) is found by variable projection: the
   weighted residual of the per-channel linear fit, minimised over w_1 (peak of the residual
   periodogram, a grid over one Fourier bin, Brent), its SD from the criterion's curvature. The
   other modes' frequencies are the model's at the current payload.
3. Modal amplitudes. The linear fit reduces each channel to its normal equations B^T y_i (a few
   dozen numbers); the noise SD of each channel comes from the fit's residual.
4. Payload. The model (any n_modes) predicts every basis coefficient from (m_e, J_e): free
   vibration coefficients are mode shapes (Cd + lambda Cv) psi_j times modal amplitudes (linear
   nuisance, eliminated), forced coefficients are the modal residues psi_j g_j (participation),
   derivative coefficients are (w_j(theta) - w_j,basis) times the mode's coefficients (the
   characteristic equation det(K - w^2 M0(m_e, J_e)) = 0 enters here, weighted by how well the
   data fix the phase). (m_e, J_e) minimise the whitened distance between predicted and fitted
   coefficients (metric B^T B / s_i^2: the output error restricted to the modal basis), by
   Gauss-Newton from the best payload on the curve w_1(m_e, J_e) = w_1_hat (a scan over
   J_e / m_e). Mode shapes and participations are weighted by mode energy automatically; with
   the single-sine input the forced coefficients are identifiable only in combination, which the
   metric (a semi-norm) handles: no mode is made to carry information it does not have.
   Pass 1 treats the not-yet-known modes quasi-statically (unless one swamps the search of
   w_1: then it enters exactly, with free coefficients, :func:`_dominant_modes`); later passes
   put every basis frequency at the model's for the current payload, until the payload settles
   (linear convergence, factor ~0.01 per pass).

``frequency_terms`` decides where the payload information may come from. "identified"
(default): the phase drift of the *other* modes' free vibration (d/dw of their cos/sin columns)
has free per-channel coefficients, profiled out of the metric, so the payload is read from the
rigid response, the identified mode (frequency, shape, participation) and the quasi-static
response of the others, not from where exactly the model puts the 990 rad/s mode. That costs
precision (paper scenario: 1-4 x the CRLB) and buys robustness (the nonlinear plant: within
0.05 %, where the ML, which reads the high modes' phase, is 11 % off and flagged;
docs/accuracy.md). "all": every mode's frequency tied to the payload, the estimate reaches the
CRLB.

Cost: ~15 ms per 1.8 s window with 6 channels on one core (benchmarks/results/bench.md).

Quality: the minimum-distance misfit is chi-square distributed when the model is right; its
normalised excess and the gap between w_1_hat and the model's w_1 at the estimate (in SDs) are
reported and flagged. The identified mode must stand above the noise (:func:`mode_detection`),
else there is no estimate.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize
import scipy.signal
import scipy.special

from payload_id.identification.estimate import WEAK, inverse_information
from payload_id.identification.outliers import flag_outliers
from payload_id.identification.refine import (SEEN_COLUMN, OutputErrorModel, _lfilter,
                                             chi2_difference)


# --------------------------------------------------------------------------------------------
# modal basis
# --------------------------------------------------------------------------------------------
def _zoh_filter(omega: float, zeta: float, dt: float) -> tuple[list[float], list[float], list[float]]:
    """(numerator of F, numerator of G, denominator): the ZOH discretization of
    x'' + 2 zeta w x' + w^2 x = u as second-order filters of u (F displacement, G velocity)."""
    if omega == 0.0:
        a11, a12, a21, a22 = 1.0, dt, 0.0, 1.0
        b1, b2 = 0.5 * dt * dt, dt
    else:
        s = zeta * omega
        wd = omega * math.sqrt(max(1.0 - zeta * zeta, 1e-300))
        e = math.exp(-s * dt)
        c, sn = math.cos(wd * dt), math.sin(wd * dt)
        a11, a12 = e * (c + (s / wd) * sn), e * sn / wd
        a21, a22 = -e * (omega * omega / wd) * sn, e * (c - (s / wd) * sn)
        b1 = (1.0 - a11) / omega**2 if zeta > 0 else 2.0 * math.sin(0.5 * omega * dt) ** 2 / omega**2
        b2 = a12
    den = [1.0, -(a11 + a22), a11 * a22 - a12 * a21]
    return [0.0, b1, a12 * b2 - a22 * b1], [0.0, b2, a21 * b1 - a11 * b2], den


def _zoh_mode(omega: float, zeta: float, dt: float, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(F, G): displacement and velocity of x'' + 2 zeta w x' + w^2 x = u (ZOH, from rest)."""
    nf, ng, den = _zoh_filter(omega, zeta, dt)
    return _lfilter(nf, den, u), _lfilter(ng, den, u)


def zoh_mode_sensitivity(omega: float, zeta: float, dt: float, u: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(F, G, dF/dw, dG/dw) of :func:`_zoh_mode` (omega > 0) from two all-pole filter passes:
    with s = u / D and s2 = s / D, F = N_F s and dF/dw = N_F' s - N_F D' s2 (the filters'
    coefficient derivatives N', D' by central differences of the closed-form coefficients,
    which are smooth scalars: no difference of filtered signals)."""
    if not omega > 0:
        raise ValueError(f"the frequency sensitivity needs omega > 0 rad/s, got {omega}")
    nf, ng, den = _zoh_filter(omega, zeta, dt)
    h = 1e-5 * omega
    p, m = _zoh_filter(omega + h, zeta, dt), _zoh_filter(omega - h, zeta, dt)
    dnf, dng, dden = ([(a - b) / (2 * h) for a, b in zip(pa, ma)] for pa, ma in zip(p, m))
    K = u.size
    s1 = _lfilter([1.0], den, u)
    s2 = _lfilter([1.0], den, s1)
    f = np.convolve(s1, nf)[:K]
    g = np.convolve(s1, ng)[:K]
    df = np.convolve(s1, dnf)[:K] - np.convolve(s2, np.convolve(nf, dden))[:K]
    dg = np.convolve(s1, dng)[:K] - np.convolve(s2, np.convolve(ng, dden))[:K]
    return f, g, df, dg


def free_vibration(omega: float, zeta: float, t: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(c, s, dc/dw, ds/dw): the free vibration e^{-zeta w t} (cos, sin)(w_d t) of a mode of
    undamped frequency ``omega`` [rad/s], w_d = w sqrt(1 - zeta^2), and its derivatives."""
    rz = math.sqrt(1.0 - zeta * zeta)
    x = (omega * rz) * t
    c, sn = np.cos(x), np.sin(x)
    if zeta > 0:  # undamped: the envelope is 1 exactly
        e = np.exp(-zeta * omega * t)
        c, sn = e * c, e * sn
    return c, sn, t * (-zeta * c - rz * sn), t * (-zeta * sn + rz * c)


@dataclass
class ModalBasis:
    """Sampled basis functions (K, nb), column-normalised, and their layout.

    Layout: [1, t] rigid free; [cos, sin] per flexible mode in ``free_modes``; [F_j, G_j] per mode
    in ``forced_modes`` (index 0 = rigid); then [tau] if ``feedthrough`` (or ``static``: tau
    standing in for the quasi-static response of the modes left out)."""

    b: np.ndarray
    scale: np.ndarray
    omegas: np.ndarray            # basis frequency of every model mode (rigid first)
    free_modes: list[int]
    forced_modes: list[int]
    tau_column: bool
    static: bool
    deriv_modes: list[int] = field(default_factory=list)

    @property
    def n_plain(self) -> int:
        """Columns before the d/dw ones."""
        return 2 + 2 * len(self.free_modes) + 2 * len(self.forced_modes) + int(self.tau_column)

    def free_columns(self, j: int) -> list[int]:
        """Indices of mode j's free vibration (cos, sin)."""
        k = 2 + 2 * self.free_modes.index(j)
        return [k, k + 1]

    def forced_columns(self, j: int) -> list[int]:
        """Indices of mode j's forced responses (F, G)."""
        k = 2 + 2 * len(self.free_modes) + 2 * self.forced_modes.index(j)
        return [k, k + 1]

    def deriv_columns(self, j: int) -> list[int]:
        """Indices of the four d/dw columns of mode j."""
        k = self.n_plain + 4 * self.deriv_modes.index(j)
        return list(range(k, k + 4))


def modal_basis(omegas: np.ndarray, zeta: float, dt: float, u: np.ndarray,
                free_modes: list[int], forced_modes: list[int], tau_column: bool,
                static: bool = False, cache: dict | None = None,
                deriv_mode: int | None = None) -> ModalBasis:
    """The basis; ``deriv_mode`` appends d/dw of that mode's four columns (cos, sin, F, G), so
    that a model frequency w(theta) near the basis frequency is represented to first order."""
    K = u.size
    tkey = ("t", K, dt)
    if cache is not None and tkey in cache:
        ones, t = cache[tkey]
    else:
        ones, t = np.ones(K), np.arange(K) * dt
        if cache is not None:
            cache[tkey] = (ones, t)
    cols = [ones, t]
    for j in free_modes:
        w = float(omegas[j])
        key = ("free", w, zeta)
        if cache is not None and key in cache:
            cols += cache[key]
            continue
        pair = list(free_vibration(w, zeta, t)[:2])
        if cache is not None:
            cache[key] = pair
        cols += pair
    for j in forced_modes:
        w = float(omegas[j])
        key = ("forced", w, zeta)
        if cache is not None and key in cache:
            f, g = cache[key]
        else:
            f, g = _zoh_mode(w, zeta if w > 0 else 0.0, dt, u)
            if cache is not None:
                cache[key] = (f, g)
        cols += [f, g]
    if tau_column:
        cols.append(u)
    deriv = [] if deriv_mode is None else \
        ([deriv_mode] if isinstance(deriv_mode, (int, np.integer)) else list(deriv_mode))
    for jd in deriv:
        if jd not in free_modes or jd not in forced_modes:
            raise ValueError("deriv_mode must be free and forced modes of the basis")
        w = float(omegas[jd])
        key = ("deriv", w, zeta)
        if cache is not None and key in cache:
            cols += cache[key]
            continue
        _, _, dc, ds = free_vibration(w, zeta, t)
        _, _, df, dg = zoh_mode_sensitivity(w, zeta, dt, u)
        quad = [dc, ds, df, dg]
        if cache is not None:
            cache[key] = quad
        cols += quad
    b = np.vstack(cols).T.copy()  # = np.column_stack(cols) (C order), in two fast copies
    scale = np.sqrt(np.einsum("ij,ij->j", b, b))
    scale = np.where(scale > 0, scale, 1.0)
    b /= scale  # b is a fresh array: normalise in place
    return ModalBasis(b, scale, np.asarray(omegas, float), list(free_modes),
                      list(forced_modes), tau_column, static, deriv)


@dataclass
class _Reduced:
    """The data reduced to the basis: Gram S = B^T B, h_i = B^T y_i, |y_i|^2; whitening of S."""

    gram: np.ndarray
    h: np.ndarray        # (m, nb)
    yy: np.ndarray       # (m,)
    root: np.ndarray     # (r, nb): S = root^T root on its numerical range
    z: np.ndarray        # (m, r): root-coordinates of the projected data
    resid2: np.ndarray   # (m,) |P_perp y_i|^2
    residual: np.ndarray  # (m, K) y_i - fit_i on the whole basis (its energies are resid2)
    rank: int
    cols: np.ndarray | None = None   # columns the model predicts (others: profiled nuisance)
    rank_full: int = 0               # rank of the whole basis (residual dof = K - rank_full)


def _fit(b: np.ndarray, y: np.ndarray):
    """The per-channel least-squares fit of ``y`` (m, K) on the columns of ``b`` (K, nb):
    (Gram S, h = y b, eigenvalues and vectors of S on its numerical range, root-coordinates
    of the data, residual energies |y_i - fit_i|^2 computed directly, the residuals
    y_i - fit_i (m, K))."""
    gram = b.T @ b
    h = y @ b
    lam, vec = np.linalg.eigh(gram)
    keep = lam > lam[-1] * 1e-12
    lam_k, vec_k = lam[keep], vec[:, keep]
    zf = (h @ vec_k) / np.sqrt(lam_k)[None, :]
    coef = (zf / np.sqrt(lam_k)[None, :]) @ vec_k.T         # least-squares coefficients (m, nb)
    e = y - coef @ b.T                                     # direct: no cancellation
    resid2 = np.einsum("ij,ij->i", e, e)
    return gram, h, lam_k, vec_k, zf, resid2, e


def _reduce(basis: ModalBasis, y: np.ndarray, nuisance: list[int] | None = None) -> _Reduced:
    """Normal equations of the per-channel fit on ``basis``; columns in ``nuisance`` get free
    per-channel coefficients and are profiled out of the metric (Schur complement)."""
    b = basis.b
    gram, h, lam_k, vec_k, zf, resid2, e = _fit(b, y)
    yy = np.einsum("ij,ij->i", y, y)
    rank = int(lam_k.size)
    if not nuisance:
        return _Reduced(gram, h, yy, np.sqrt(lam_k)[:, None] * vec_k.T, zf, resid2, e, rank,
                        None, rank)
    nu = np.asarray(sorted(nuisance))
    skip = set(nu.tolist())
    cols = np.array([c for c in range(b.shape[1]) if c not in skip], dtype=np.intp)
    gnn = gram[np.ix_(nu, nu)]
    gnk = gram[np.ix_(nu, cols)]
    t = np.linalg.pinv(gnn, rcond=1e-12) @ gnk
    geff = gram[np.ix_(cols, cols)] - gnk.T @ t
    heff = h[:, cols] - h[:, nu] @ t
    lam2, vec2 = np.linalg.eigh(0.5 * (geff + geff.T))
    k2 = lam2 > lam2[-1] * 1e-12
    lam2, vec2 = lam2[k2], vec2[:, k2]
    root = np.sqrt(lam2)[:, None] * vec2.T
    z = (heff @ vec2) / np.sqrt(lam2)[None, :]
    return _Reduced(geff, heff, yy, root, z, resid2, e, int(k2.sum()), cols, rank)


def _vp_cost(omega1: float, j1: int, omegas: np.ndarray, model: OutputErrorModel, u, y, w,
             free_modes, forced_modes, tau_col, static, cache) -> float:
    om = np.array(omegas, float)
    om[j1] = omega1
    # the residual energies do not depend on the weights w: a basis already reduced (the VP
    # optimum re-evaluated with new weights, the pass's start basis) is not reduced again
    key = _resid2_key(om, free_modes, forced_modes, tau_col, static)
    resid2 = cache.get(key) if cache is not None else None
    if resid2 is None:
        basis = modal_basis(om, model.zeta, model.dt, u, free_modes, forced_modes, tau_col,
                            static, cache)
        resid2 = _fit(basis.b, y)[5]
        if cache is not None:
            cache[key] = resid2
    return float(np.sum(resid2 * w**2))


def _resid2_key(om, free_modes, forced_modes, tau_col, static) -> tuple:
    """Cache key of the residual energies of the per-channel fit on one basis (no derivative
    columns, no nuisance), for one stage's data."""
    return ("resid2", tuple(float(x) for x in om), tuple(free_modes), tuple(forced_modes),
            bool(tau_col), bool(static))


# --------------------------------------------------------------------------------------------
# the model's prediction of the basis coefficients
# --------------------------------------------------------------------------------------------
class _Predictor:
    """Coefficient vectors c_i(theta, a) = L_i(theta) a + f_i(theta) of every channel on a basis,
    evaluated for a batch of payloads at once (the cost is Python overhead, not arithmetic).

    a = modal free amplitudes [A_0, B_0, (A_j, B_j) for free modes] (rigid: xi0, xi0')."""

    def __init__(self, model: OutputErrorModel, basis: ModalBasis):
        self.model, self.basis = model, basis
        self.nb = basis.b.shape[1]
        self.n_amp = 2 + 2 * len(basis.free_modes)

    def coefficients(self, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(L (B, m, nb, n_amp), f (B, m, nb), omega_model (B, N)) in normalised-basis units."""
        md, bs = self.model, self.basis
        omega, v, g = md.modes_batch(thetas)
        nbatch = omega.shape[0]
        zeta = md.zeta
        cav = np.einsum("ij,bjk->bik", md.ca, v)                      # (B, m, N)
        pd = np.einsum("ij,bjk->bik", md.cd, v) - cav * (omega**2)[:, None, :]
        pv = np.einsum("ij,bjk->bik", md.cv, v) - cav * (2.0 * zeta * omega)[:, None, :]
        m = md.n_out
        L = np.zeros((nbatch, m, self.nb, self.n_amp))
        f = np.zeros((nbatch, m, self.nb))
        # rigid free: Pd xi0 + Pv xi0' on [1], Pd xi0' on [t]
        L[:, :, 0, 0] = pd[:, :, 0]
        L[:, :, 0, 1] = pv[:, :, 0]
        L[:, :, 1, 1] = pd[:, :, 0]
        col = 2
        rz = math.sqrt(1.0 - zeta * zeta)
        # all free modes at once (k-th free mode j: columns 2 + 2k, 3 + 2k; amplitudes the same)
        fm = bs.free_modes
        free_col = {j: 2 + 2 * k for k, j in enumerate(fm)}
        if fm:
            jj = np.asarray(fm)
            c0 = 2 + 2 * np.arange(len(fm))
            # the model's own frequency (the basis frequency only places the columns)
            s = (zeta * omega[:, jj])[:, None, :]                     # (B, 1, F)
            wd = (rz * omega[:, jj])[:, None, :]
            pdj, pvj = pd[:, :, jj], pv[:, :, jj]                      # (B, m, F)
            # xi = A c + B s; xi' = (-s A + wd B) c + (-s B - wd A) s
            same = pdj - s * pvj
            L[:, :, c0, c0] = same
            L[:, :, c0, c0 + 1] = wd * pvj
            L[:, :, c0 + 1, c0] = -wd * pvj
            L[:, :, c0 + 1, c0 + 1] = same
            col += 2 * len(fm)
        fo = bs.forced_modes
        forced_col = {j: col + 2 * k for k, j in enumerate(fo)}
        if fo:
            jj = np.asarray(fo)
            c0 = col + 2 * np.arange(len(fo))
            gj = g[:, None, jj]                                        # (B, 1, F)
            f[:, :, c0] = pd[:, :, jj] * gj
            f[:, :, c0 + 1] = pv[:, :, jj] * gj
            col += 2 * len(fo)
        if bs.tau_column:
            ff = np.einsum("bik,bk->bi", cav, g)
            if bs.static:  # quasi-static response of the modes without a forced column
                for j in range(1, omega.shape[1]):
                    if j not in bs.forced_modes:
                        wj2 = np.where(omega[:, j] > 0, omega[:, j] ** 2, np.inf)
                        ff = ff + pd[:, :, j] * (g[:, j] / wj2)[:, None]
            f[:, :, col] = ff
            col += 1
        for j in bs.deriv_modes:
            delta = omega[:, j] - bs.omegas[j]
            cf, cg = free_col[j], forced_col[j]
            L[:, :, col:col + 2, :] = delta[:, None, None, None] * L[:, :, cf:cf + 2, :]
            f[:, :, col + 2:col + 4] = delta[:, None, None] * f[:, :, cg:cg + 2]
            col += 4
        sc = bs.scale
        return L * sc[None, None, :, None], f * sc[None, None, :], omega




def _md_residual_batch(pred: _Predictor, red: _Reduced, w: np.ndarray, thetas,
                       freq_term: tuple[int, float, float] | None):
    """Whitened minimum-distance residuals (B, n) (free amplitudes eliminated), amplitudes."""
    L, f, omega = pred.coefficients(thetas)
    if red.cols is not None:
        L, f = L[:, :, red.cols, :], f[:, :, red.cols]
    R = red.root                                                    # (r, nb)
    # residual_i = w_i (R (L_i a + f_i) - z_i)
    A = np.einsum("rb,kmba->kmra", R, L) * w[None, :, None, None]    # (B, m, r, n_amp)
    c = (np.einsum("rb,kmb->kmr", R, f) - red.z[None]) * w[None, :, None]
    nbatch = A.shape[0]
    A2 = A.reshape(nbatch, -1, A.shape[3])
    c2 = c.reshape(nbatch, -1)
    sc = np.sqrt(np.einsum("kij,kij->kj", A2, A2))
    # an amplitude no channel sees (the rigid mode's for strain gauges) has columns of rounding:
    # left out (scale inf: column 0, amplitude 0), not normalised into a random unit vector
    sc = np.where(sc > SEEN_COLUMN * sc.max(axis=1, keepdims=True), sc, np.inf)
    As = A2 / sc[:, None, :]
    gram = np.einsum("kia,kib->kab", As, As) + 1e-13 * np.eye(As.shape[2])[None]
    rhs = np.einsum("kia,ki->ka", As, c2)
    try:
        a = -np.linalg.solve(gram, rhs[..., None])[..., 0]
    except np.linalg.LinAlgError:
        a = np.stack([-np.linalg.lstsq(As[k], c2[k], rcond=1e-12)[0] for k in range(nbatch)])
    res = c2 + np.einsum("kia,ka->ki", As, a)
    if freq_term is not None:
        j, w_hat, sd = freq_term
        res = np.concatenate([res, ((omega[:, j] - w_hat) / sd)[:, None]], axis=1)
    return res, a / sc, omega


def _md_residual(pred, red, w, theta, freq_term):
    res, a, omega = _md_residual_batch(pred, red, w, np.asarray(theta, float)[None], freq_term)
    return res[0], a[0], omega[0]


def _gauss_newton(fun_batch, theta0, max_iter=50, tol=1e-10, chi2_step=1e-6):
    """Levenberg-damped Gauss-Newton on a 2-parameter residual; ``fun_batch`` maps (B, 2)
    payloads to (B, n) residuals (forward-difference Jacobian in one batched call)."""
    theta = np.array(theta0, float)
    cost = math.inf
    lam = 1e-4
    r = None
    it = 0
    rb_next = None
    for it in range(1, max_iter + 1):
        h = 1e-6 * np.maximum(np.abs(theta), 1e-6)
        if rb_next is None:
            batch = np.vstack([theta, theta + [h[0], 0.0], theta + [0.0, h[1]]])
            rb = fun_batch(batch)
        else:
            rb, rb_next = rb_next, None
        r = rb[0]
        cost = float(r @ r)
        jac = np.column_stack([(rb[1] - r) / h[0], (rb[2] - r) / h[1]])
        jtj, g = jac.T @ jac, jac.T @ r
        ok = False
        for _ in range(25):
            try:
                step = -np.linalg.solve(jtj + lam * np.diag(np.diag(jtj)), g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            cand = theta + step
            if np.all(cand > 0):
                # the candidate together with the next iteration's difference points (the same
                # h as the next iteration computes): an accepted step needs no second call
                hc = 1e-6 * np.maximum(np.abs(cand), 1e-6)
                rb_next = fun_batch(np.vstack([cand, cand + [hc[0], 0.0], cand + [0.0, hc[1]]]))
                rc = rb_next[0]
                cc = float(rc @ rc)
                if cc <= cost:
                    ok = True
                    break
            lam *= 10
        if not ok:
            break
        theta, r, cost = cand, rc, cc
        lam = max(lam / 10, 1e-12)
        if float(step @ jtj @ step) < chi2_step or np.all(np.abs(step) <= tol * np.abs(theta)):
            break
    return theta, r, jac, it


def _central_jacobian(fun_batch, theta):
    h = 1e-5 * np.maximum(np.abs(theta), 1e-6)
    batch = np.vstack([theta + [h[0], 0], theta - [h[0], 0], theta + [0, h[1]], theta - [0, h[1]]])
    rb = fun_batch(batch)
    return np.column_stack([(rb[0] - rb[1]) / (2 * h[0]), (rb[2] - rb[3]) / (2 * h[1])])


# --------------------------------------------------------------------------------------------
# the stage
# --------------------------------------------------------------------------------------------
@dataclass
class ModalStageResult:
    """theta = (m_e, J_e) and covariance (from the minimum-distance Jacobian), the estimated
    frequency (omega_hat, its SD) of mode ``mode`` and the model's frequencies at theta, noise SDs
    per channel (linear-fit residuals), misfit chi-square and its dof, timings and notes."""

    theta: np.ndarray
    covariance: np.ndarray
    mode: int
    omega_hat: float
    omega_sd: float
    omega_model: np.ndarray
    noise_sd: np.ndarray
    misfit: float
    misfit_dof: int
    free_amplitudes: np.ndarray
    energy: np.ndarray
    passes: int
    seconds: float
    #: the last pass's per-channel linear-fit residuals (m, K), whose energies give noise_sd
    residual: np.ndarray
    notes: list[str] = field(default_factory=list)
    #: a second local minimum of the first pass that fitted about as well (cost within
    #: AMBIGUOUS_START_RATIO of the best's): the payload may not be determined (see
    #: :func:`identify_modal`)
    alternative: np.ndarray | None = None
    #: :func:`mode_detection` on the last pass's basis (D, limit, dof)
    detection: tuple[float, float, int] = (math.nan, math.nan, 0)

    @property
    def misfit_z(self) -> float:
        """(chi2 - dof) / sqrt(2 dof): ~N(0, 1) when the model is right."""
        return (self.misfit - self.misfit_dof) / math.sqrt(2.0 * max(self.misfit_dof, 1))

    @property
    def frequency_gap_sd(self) -> float:
        return abs(self.omega_model[self.mode] - self.omega_hat) / self.omega_sd


#: a first-pass local minimum whose cost is within this factor of the best's is run to the end
#: too (on the windows tried it was within 1.02 when the sensors do not determine the payload,
#: and at least 3.5 times the best, or absent, when they do)
AMBIGUOUS_START_RATIO = 1.5
#: Gauss-Newton iterations for each candidate start of the first pass
FIRST_PASS_ITERATIONS = 12
#: two payloads whose output-error chi-squares differ by less than this (chi-square, 1 dof,
#: exceeded with probability 1e-3) both fit the window: the data do not choose between them
AMBIGUITY_CHI2 = 10.83


#: the identified mode must lower the residual by more than noise alone would anywhere in its
#: band with this probability (:func:`mode_detection`)
DETECTION_ALPHA = 1e-3


class ModalStageError(ValueError):
    """The data do not contain an identifiable flexible mode; ``detection``: the
    :func:`mode_detection` (D, limit, dof) that said so, when it was that."""

    def __init__(self, message: str, detection: tuple[float, float, int] | None = None):
        super().__init__(message)
        self.detection = detection


def _omega_band(model: OutputErrorModel, j: int, rigid_frequency: float) -> tuple[float, float]:
    """Physically possible band of flexible frequency j for payloads in [0, inf)."""
    hi = float(model.frequencies((0.0, 0.0))[j])
    big = 1e6 * model.m_link[0, 0]
    lo = float(model.frequencies((big / max(model.a_m[0, 0], 1e-300), big))[j])
    return max(lo * 0.98, rigid_frequency), hi * 1.02


def _residual_periodogram(model, u, y, w, cache, omegas=None, modes: tuple[int, ...] = ()
                          ) -> tuple[np.ndarray, np.ndarray]:
    """(rad/s, the channels' summed weighted periodogram (Hann taper, 8x zero padding) of the
    residual after the rigid + quasi-static fit, with ``modes`` exact at ``omegas``)."""
    om = np.zeros(model.n_dof) if omegas is None else omegas
    basis = modal_basis(om, model.zeta, model.dt, u, list(modes), [0, *modes], True,
                        static=True, cache=cache)
    coef, *_ = np.linalg.lstsq(basis.b, y.T, rcond=None)
    res = (y.T - basis.b @ coef).T * w[:, None]
    K = u.size
    nfft = 1 << int(math.ceil(math.log2(8 * K)))
    tapers = model.derived.setdefault("periodogram", {})  # (K, nfft) -> (Hann taper, rad/s)
    taper_freq = tapers.get((K, nfft))
    if taper_freq is None:
        if len(tapers) > 16:
            tapers.clear()
        taper_freq = tapers[(K, nfft)] = (np.hanning(K)[None, :],
                                          2 * np.pi * np.fft.rfftfreq(nfft, model.dt))
    taper, freq = taper_freq
    spec = np.abs(np.fft.rfft(res * taper, n=nfft, axis=1)) ** 2
    return freq, spec.sum(axis=0)


def _band_peak(freq: np.ndarray, p: np.ndarray, band) -> tuple[float, float]:
    """(frequency, power) of the periodogram's peak in ``band``."""
    sel = (freq >= band[0]) & (freq <= band[1])
    if not sel.any():
        raise ModalStageError(f"the possible band of the first flexible frequency "
                              f"[{band[0]:.4g}, {band[1]:.4g}] rad/s is beyond the sampling")
    k = int(np.argmax(p[sel]))
    return float(freq[sel][k]), float(p[sel][k])


def _coarse_frequency(model, u, y, w, band, cache) -> float:
    """Peak of the weighted residual periodogram after the rigid + quasi-static fit."""
    freq, p = _residual_periodogram(model, u, y, w, cache)
    return _band_peak(freq, p, band)[0]


def _first_search(model, u, y, w, mode: int, band, omegas, free_modes, forced_modes,
                  peak: float, cache) -> float:
    """Mode ``mode``'s frequency on the first pass's static basis: the best of 5 points over
    +-1.2 Fourier bins around the periodogram ``peak`` (good to a bin), then a bounded search
    over +-0.6 bin of it."""
    span = 2 * np.pi / (u.size * model.dt)

    def cost(x):
        return _vp_cost(x, mode, omegas, model, u, y, w, free_modes, forced_modes, True, True,
                        cache)

    grid = peak + span * np.linspace(-1.2, 1.2, 5)
    grid = grid[(grid > band[0]) & (grid < band[1])]
    if grid.size:
        peak = float(grid[int(np.argmin([cost(g) for g in grid]))])
    res = scipy.optimize.minimize_scalar(cost, bounds=(peak - 0.6 * span, peak + 0.6 * span),
                                         method="bounded", options={"xatol": span / 500})
    return float(res.x)


def _first_frequency(model, u, y, w, mode: int, band, omegas, free_modes, forced_modes, freq,
                     power, cache) -> tuple[float, tuple[float, float, int]]:
    """(w_mode, :func:`mode_detection` of it): the first pass's search from the periodogram
    peak in ``band`` (:func:`_first_search`) on the static basis of ``free_modes`` /
    ``forced_modes``, and how far the mode stands above the noise there; ``omegas[mode]`` is
    set to the frequency found."""
    omegas[mode] = _first_search(model, u, y, w, mode, band, omegas, free_modes, forced_modes,
                                 _band_peak(freq, power, band)[0], cache)
    basis = modal_basis(omegas, model.zeta, model.dt, u, free_modes, forced_modes, True, True,
                        cache)
    return float(omegas[mode]), mode_detection(y, basis, mode, band, model.dt)


def _dominant_modes(model, u, y, w, freq, p, mode: int, band, rigid_frequency: float,
                    cache) -> dict[int, float]:
    """{mode j: frequency} of the other flexible modes whose residual periodogram peak (in
    their own possible band, outside ``mode``'s) is stronger than ``mode``'s, at the frequency
    that minimises the static fit's residual (:func:`_first_search`). Asked for when the first
    search did not see ``mode``: a gyro alone under a PRBS sees the 990 rad/s mode in 99.9 % of
    its signal, and left quasi-static it swamped mode 1's search (the cost varied by 3e-5 over
    the band, every window failed)."""
    nyq = math.pi / model.dt
    p_mode = _band_peak(freq, p, band)[1]
    out = {}
    for j in range(1, model.n_dof):
        if j == mode:
            continue
        lo, hi = _omega_band(model, j, rigid_frequency)
        lo, hi = (max(lo, band[1]), min(hi, 0.98 * nyq)) if j > mode else (lo, min(hi, band[0]))
        if not np.any((freq >= lo) & (freq <= hi)):
            continue
        peak, power = _band_peak(freq, p, (lo, hi))
        if not power > p_mode:
            continue
        out[j] = _first_search(model, u, y, w, j, (lo, hi), np.zeros(model.n_dof), [j], [0, j],
                               peak, cache)
    return out


def mode_detection(y: np.ndarray, basis: ModalBasis, mode: int, band, dt: float
                   ) -> tuple[float, float, int]:
    """(D, limit, dof): whether flexible mode ``mode`` at its frequency in ``basis`` is in the
    data at all.

    D = sum_i (|r0_i|^2 - |r1_i|^2) / s_i^2, the drop of the residual energies when the mode's
    four columns (free cos, sin; forced F, G) join the rest of ``basis`` (the mode's own d/dw
    columns left out, the other modes' kept: their phase drift is not the mode's absence; r0
    without the mode's columns, r1 with them, s_i^2 = |r1_i|^2 / (K - rank)).
    Without the mode, D ~ chi-square with dof = m x (the rank the columns add: 2 of the 4 for a
    sinusoid, whose forced responses lie in the span of the rigid ones) at one frequency; the
    frequency came from a search of the band, counted as 2 trials per Fourier bin 2 pi / T, so
    noise alone exceeds ``limit`` with probability :data:`DETECTION_ALPHA` (Bonferroni). Below
    it the frequency was fitted to noise and the payload rests on the rigid inertia alone (an
    encoder alone at 5 %: 5 of 10 estimates had been OK at about (330, 2), 60 SD from the
    truth)."""
    K, m = y.shape[1], y.shape[0]
    # columns are normalised one by one, so column subsets are bases: the plain columns and the
    # other modes' d/dw (a misplaced 990 rad/s mode, 0.13 % off, had left enough misfit in
    # s_i^2 to hide a mode 1 that D = 5477 shows with it placed right)
    cols = list(range(basis.n_plain)) + [c for j in basis.deriv_modes if j != mode
                                         for c in basis.deriv_columns(j)]
    drop = set(basis.free_columns(mode) + basis.forced_columns(mode))
    f1 = _fit(basis.b[:, cols], y)
    f0 = _fit(basis.b[:, [c for c in cols if c not in drop]], y)
    r0, r1 = f0[5], f1[5]
    s2 = np.maximum(r1 / max(K - f1[2].size, 1), 1e-300)
    trials = max(2.0 * (band[1] - band[0]) * K * dt / (2 * np.pi), 1.0)
    dof = m * max(f1[2].size - f0[2].size, 1)
    return (float(np.sum((r0 - r1) / s2)),
            float(scipy.special.chdtri(dof, DETECTION_ALPHA / trials)), dof)


def modal_stage(model: OutputErrorModel, u: np.ndarray, y: np.ndarray,
                rigid_frequency: float = 2.0, mode: int = 1, max_passes: int = 10,
                theta_start=None, frequency_terms: str = "identified") -> ModalStageResult:
    """Modal-stage estimate of (m_e, J_e) from torque ``u`` (K,) and outputs ``y`` (m, K).

    ``frequency_terms``: "identified" (default) represents only the identified mode's frequency
    w_mode(theta) to first order about the basis frequency; the phase drift of every other
    mode's free vibration gets free per-channel coefficients (profiled out), so the payload is
    not read from how exactly the model places the high modes (robust: it stays within 0.05 %
    on the nonlinear plant, where the ML is 11 % off; 1-4 x the CRLB). "all" ties every mode's
    frequency to theta: the estimate reaches the CRLB, like the ML, and shares its fragility."""
    if frequency_terms not in ("all", "identified"):
        raise ValueError(f"frequency_terms must be 'all' or 'identified', got {frequency_terms!r}")
    t0 = time.perf_counter()
    u = np.asarray(u, float)
    y = np.asarray(y, float)
    m_out, K = y.shape
    N = model.n_dof
    dt = model.dt
    notes: list[str] = []
    tau_col_model = bool(np.any(model.ca != 0))
    cache: dict = {}
    rms = np.sqrt(np.mean(y**2, axis=1))
    w = 1.0 / np.where(rms > 0, rms, 1.0)
    nyq = math.pi / dt
    band = _omega_band(model, mode, rigid_frequency)
    band = (band[0], min(band[1], 0.98 * nyq))
    # pass 1: rigid + the estimated mode exactly, the other modes quasi-static (their
    # frequencies are not known before the payload) unless they dominate the residual
    # (:func:`_dominant_modes`); later passes: every mode exact, the other
    # modes at the model's frequencies for the current payload, until the payload settles.
    static = theta_start is None
    om = np.zeros(N) if static else model.frequencies(theta_start).copy()
    free_modes = [mode] if static else list(range(1, N))
    forced_modes = [0, mode] if static else list(range(N))
    tau_col = True if static else tau_col_model
    span = 2 * np.pi / (K * dt)
    theta = None if theta_start is None else np.array(theta_start, float)
    alternative = None
    if static:
        freq, power = _residual_periodogram(model, u, y, w, cache)
        w1, first_seen = _first_frequency(model, u, y, w, mode, band, om, free_modes,
                                          forced_modes, freq, power, cache)
        # the search saw less of the mode than noise alone gives at one frequency (its
        # expectation: the dof): another mode may swamp the quasi-static residual (a gyro
        # alone under a PRBS: D 0.06 on 4 dof; accelerometers under a PRBS, where the mode is
        # found, 46 on 16); it joins the first pass exactly and the search runs again
        dominant = {} if first_seen[0] > first_seen[2] else _dominant_modes(
            model, u, y, w, freq, power, mode, band, rigid_frequency, cache)
        if dominant:
            for j, w_j in dominant.items():
                om[j] = w_j
            free_modes = sorted([mode, *dominant])
            forced_modes = [0] + free_modes
            freq, power = _residual_periodogram(model, u, y, w, cache, om, tuple(dominant))
            w1, first_seen = _first_frequency(model, u, y, w, mode, band, om, free_modes,
                                              forced_modes, freq, power, cache)
    else:
        w1 = float(om[mode])
        first_seen, dominant = (math.nan, math.nan, 0), {}
    omega_sd = math.nan
    w_hat = math.nan
    prev_step_sd = math.nan
    passes = 0
    settled = False
    search = True
    while passes < max_passes:
        passes += 1

        def cost(x, om=om, fm=free_modes, fo=forced_modes, tc=tau_col, st=static):
            return _vp_cost(x, mode, om, model, u, y, w, fm, fo, tc, st, cache)

        parabola_sd = None
        if search and not static:
            # noise SDs for the weighting from the exact basis (the static pass inflates them
            # where the quasi-static approximation leaves signal in the residual)
            b0 = modal_basis(om, model.zeta, dt, u, free_modes, forced_modes, tau_col, False, cache)
            r0 = _reduce(b0, y)
            cache[_resid2_key(om, free_modes, forced_modes, tau_col, False)] = r0.resid2
            w = 1.0 / (np.sqrt(np.maximum(r0.resid2 / max(K - r0.rank, 1), 1e-300)) + 1e-13 * rms)
        if search:
            if passes == 1:
                # the static pass's search ran before the loop (:func:`_first_search`)
                res = None if static else scipy.optimize.minimize_scalar(
                    cost, bounds=(w1 - span * 0.6, w1 + span * 0.6), method="bounded",
                    options={"xatol": span / 500})
            else:
                res = None  # parabolic steps on the criterion (it is quadratic here)
                h = max(omega_sd, 1e-6 * w1, span / 500)
                for _ in range(4):
                    c0, cp, cm = (cost(x) for x in (w1, w1 + h, w1 - h))
                    curv = cp - 2 * c0 + cm
                    if not curv > 0:
                        break
                    step = -h * (cp - cm) / (2 * curv) if abs(cp - cm) < 8 * curv \
                        else -4 * h * float(np.sign(cp - cm))
                    w1 = float(w1 + step)
                    parabola_sd = max(math.sqrt(2.0 * h * h / curv), 1e-9 * w1)
                    if abs(step) <= 0.5 * parabola_sd or abs(step) <= 1e-10 * w1:
                        break
                    h = max(min(h, 2 * abs(step)), parabola_sd, 1e-8 * w1)
            if res is not None:
                w1 = float(res.x)
            w_hat = w1
        om = om.copy()
        om[mode] = w1
        # the fit basis: the VP basis plus d/dw of the estimated mode's columns, so the model's
        # own w_mode(theta) is represented to first order about the expansion point w1
        basis = modal_basis(om, model.zeta, dt, u, free_modes, forced_modes, tau_col, static,
                            cache, deriv_mode=[mode] if static else free_modes)
        if static:
            # a dominant mode in the first pass only clears the residual: free coefficients,
            # not a prediction of the model at a payload that the pass does not know yet
            nuis = [c for j in free_modes if j != mode
                    for c in basis.free_columns(j) + basis.forced_columns(j)]
        elif frequency_terms == "all":
            nuis = []
        else:
            nuis = [c for j in free_modes if j != mode for c in basis.deriv_columns(j)[:2]]
        red = _reduce(basis, y, nuis)
        dof_fit = max(K - red.rank_full, 1)
        sd = np.sqrt(np.maximum(red.resid2 / dof_fit, 1e-300)) + 1e-13 * rms
        if search and parabola_sd is not None:
            omega_sd = parabola_sd  # the parabolic step's curvature (same weights, same basis)
        elif search:
            # SD of the frequency from the curvature of the chi-square criterion
            w = 1.0 / sd
            hstep = max(1e-5 * w1, 1e-7) if not math.isfinite(omega_sd) else max(omega_sd, 1e-9 * w1)
            c0, cp, cm = (_vp_cost(x, mode, om, model, u, y, w, free_modes, forced_modes, tau_col,
                                   static, cache) for x in (w1, w1 + hstep, w1 - hstep))
            curv = (cp - 2 * c0 + cm) / hstep**2
            omega_sd = math.sqrt(2.0 / curv) if curv > 0 else 1e-3 * w1
            omega_sd = max(omega_sd, 1e-9 * w1)
        w = 1.0 / sd
        pred = _Predictor(model, basis)
        fun = lambda th: _md_residual_batch(pred, red, w, th, None)[0]  # noqa: E731
        if theta is None:
            best_cost = math.inf
            local = []
            for cand in _start_on_frequency_curve(model, mode, w1, fun):
                # pass 1 is refined by the next: stop at a tenth of an SD (with a dominant
                # mode in the pass, also after FIRST_PASS_ITERATIONS: a far candidate walked a
                # long valley, ~50 iterations, only to reach the best one's minimum)
                th_c, r_c, jac_c, _ = _gauss_newton(
                    fun, cand, chi2_step=1e-2, max_iter=FIRST_PASS_ITERATIONS if dominant else 50)
                local.append((float(r_c @ r_c), th_c))
                if float(r_c @ r_c) < best_cost:
                    best_cost, theta, r, jac = float(r_c @ r_c), th_c, r_c, jac_c
            if theta is None:
                raise ModalStageError(
                    "no payload start gives a finite fit (the residuals overflow: torque "
                    f"RMS {float(np.sqrt(np.mean(u**2))):.3g} N m or outputs out of range?)")
            alternative = next((th for c, th in local if th is not theta
                                and c <= AMBIGUOUS_START_RATIO * best_cost
                                and np.max(np.abs(th / theta - 1)) > 0.01), None)
            prev = theta.copy()
        else:
            prev = theta.copy()
            theta, r, jac, _ = _gauss_newton(fun, theta)
        om_model = model.frequencies(theta)
        if static:
            static = False
            free_modes, forced_modes, tau_col = list(range(1, N)), list(range(N)), tau_col_model
            om = om_model.copy()
            om[mode] = w1
            continue
        try:
            rel_sd = np.sqrt(np.diag(np.linalg.inv(jac.T @ jac))) / np.abs(theta)
        except np.linalg.LinAlgError:
            rel_sd = np.full(2, 1e-6)
        change = np.abs(theta / prev - 1)
        # next pass: every basis frequency (the estimated mode's too) at the model's for theta
        om = om_model.copy()
        w1 = float(om[mode])
        search = False
        # linear convergence: the remaining error is ~ change * q / (1 - q), q the contraction
        step_sd = float(np.max(change / np.maximum(rel_sd, 1e-300)))
        q_rate = step_sd / prev_step_sd if math.isfinite(prev_step_sd) and prev_step_sd > 0 else 1.0
        prev_step_sd = step_sd
        remaining = step_sd * q_rate / (1.0 - q_rate) if q_rate < 0.5 else math.inf
        if step_sd <= 0.02 or remaining <= 0.02 or np.all(change <= 1e-10):
            settled = True
            break
    if not settled:
        notes.append(f"modal stage: the payload did not settle in {max_passes} passes")
    detection = mode_detection(y, basis, mode, band, dt)
    if not detection[0] > detection[1]:
        at = (f"at {basis.omegas[mode]:.5g} rad/s, where the payload {theta[0]:.4g} kg, "
              f"{theta[1]:.4g} kg m^2 puts it, it lowers the residual by chi-square "
              f"{detection[0]:.3g} on {detection[2]} dof, less than noise alone exceeds with "
              f"probability {DETECTION_ALPHA:g} somewhere in its band [{band[0]:.4g}, "
              f"{band[1]:.4g}] rad/s ({detection[1]:.3g})")
        if first_seen[0] > first_seen[1]:
            # the first pass saw it: the later passes left it (they diverged), the data did not
            raise ModalStageError(
                f"the modal stage lost flexible mode {mode}: the first pass saw it at "
                f"{w_hat:.5g} rad/s (chi-square {first_seen[0]:.3g}, limit {first_seen[1]:.3g}) "
                f"but " + at + ("" if settled else
                                f"; the payload did not settle in {max_passes} passes"),
                detection)
        raise ModalStageError(
            f"flexible mode {mode} is not seen above the noise: " + at + f" (the search of the "
            f"band found {w_hat:.5g} rad/s); without the mode only the rigid inertia is "
            f"determined, not the payload ({WEAK}; or the estimate misplaces the other modes, "
            f"whose misfit then counts as noise: a model mismatch)", detection)
    jac = _central_jacobian(fun, theta)
    try:
        cov = inverse_information(jac.T @ jac)
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
    res_vec, amps, _ = _md_residual(pred, red, w, theta, None)
    misfit = float(res_vec @ res_vec)
    dof = max(int(red.rank * m_out - 2 - pred.n_amp), 1)
    # output energy share of every mode in the fitted response (forced + free)
    L, f, _ = pred.coefficients(theta[None])
    L, f = L[0], f[0]
    energy = _mode_energy(basis, L, f, amps, N)
    return ModalStageResult(theta, cov, mode, w_hat, omega_sd, om_model, sd, misfit, dof, amps,
                            energy, passes, time.perf_counter() - t0, red.residual, notes,
                            alternative, detection)


def _mode_energy(basis: ModalBasis, L, f, amps, N) -> np.ndarray:
    """Share of the fitted output energy (normalised per channel) carried by each mode."""
    e = np.zeros(N)
    c = np.einsum("mba,a->mb", L, amps) + f       # (m, nb), normalised units
    gram = basis.b.T @ basis.b
    cols = {0: [0, 1]}
    k = 2
    for j in basis.free_modes:
        cols.setdefault(j, []).extend([k, k + 1])
        k += 2
    for j in basis.forced_modes:
        cols.setdefault(j, []).extend([k, k + 1])
        k += 2
    total = np.einsum("mb,bc,mc->m", c, gram, c)
    total = np.where(total > 0, total, 1.0)
    for j, idx in cols.items():
        cj = c[:, idx]
        gj = gram[np.ix_(idx, idx)]
        e[j] = float(np.mean(np.einsum("mb,bc,mc->m", cj, gj, cj) / total))
    s = e.sum()
    return e / s if s > 0 else e


def _frequencies_batch(model: OutputErrorModel, thetas: np.ndarray) -> np.ndarray:
    """Undamped frequencies (n, N) for payloads ``thetas`` (n, 2): ``model.modes_batch``, with
    NaN rows where M0 is not numerically positive definite (a huge payload beside a light link)
    instead of failing the whole batch."""
    try:
        return model.modes_batch(thetas)[0]
    except np.linalg.LinAlgError:
        out = np.full((thetas.shape[0], model.n_dof), np.nan)
        for k in range(thetas.shape[0]):
            try:
                out[k] = model.modes_batch(thetas[k:k + 1])[0][0]
            except np.linalg.LinAlgError:
                pass
        return out


def _start_on_frequency_curve(model: OutputErrorModel, mode: int, w_hat: float, fun,
                              n_best: int = 2) -> np.ndarray:
    """Scan J_e / m_e; for each ratio the payload scale with w_mode(theta) = w_hat (interpolated
    on a log grid, frequencies decrease with the payload); return the candidate with the
    smallest minimum-distance cost."""
    m_ref = float(model.m_link[0, 0] / max(model.a_m[0, 0], 1e-300))  # rho L / 3
    j_ref = float(model.m_link[0, 0])                                 # rho L^3 / 3
    ratios = 10.0 ** np.linspace(-4.0, 4.0, 25)
    scales = 10.0 ** np.linspace(-5.0, 6.0, 45)
    # the grid's frequencies depend on the model only: computed once per model
    def build_grid():
        th = np.array([[m_ref * s, j_ref * r * s] for r in ratios for s in scales])
        return th, _frequencies_batch(model, th)

    grid = model.derive("start_grid", build_grid)
    wg = grid[1][:, mode].reshape(len(ratios), len(scales))
    cands = []
    for i, r in enumerate(ratios):
        wr = wg[i]
        k = np.flatnonzero((wr[:-1] >= w_hat) & (wr[1:] < w_hat))
        if k.size == 0:
            continue
        k = int(k[0])
        x0, x1 = math.log(scales[k]), math.log(scales[k + 1])
        f0, f1 = math.log(wr[k]), math.log(wr[k + 1])
        x = x0 + (math.log(w_hat) - f0) * (x1 - x0) / (f1 - f0) if f1 != f0 else x0
        cands.append(np.array([m_ref, j_ref * r]) * math.exp(x))
    best = None
    if cands:
        cands = np.array(cands)
        res = fun(cands)
        cost = np.einsum("ij,ij->i", res, res)
        # local minima along the curve are possible: return the best few local minima (the
        # caller refines each and keeps the best)
        pad = np.concatenate([[np.inf], cost, [np.inf]])
        local = np.flatnonzero((cost <= pad[:-2]) & (cost <= pad[2:]))
        best = cands[local[np.argsort(cost[local])][:n_best]]
    if best is None:
        raise ModalStageError(f"no positive payload gives the identified frequency {w_hat:.5g} rad/s "
                              "in this model")
    return best


# --------------------------------------------------------------------------------------------
# Estimate-producing entry points shared by the modal and ML methods
# --------------------------------------------------------------------------------------------
_MODEL_CACHE: dict = {}


def output_error_model(plant, sensors, dt: float) -> OutputErrorModel:
    """A cached :class:`OutputErrorModel` (building one evaluates the mode-shape integrals)."""
    key = (plant, sensors, round(float(dt), 15))
    model = _MODEL_CACHE.get(key)
    if model is None:
        if len(_MODEL_CACHE) > 32:
            _MODEL_CACHE.clear()
        # built with the key's dt: every window whose dt rounds to it gets the same model,
        # whichever came first (identify passes median(diff(t)), 1e-3 + 1 ulp for a 1 kHz stamp)
        model = _MODEL_CACHE[key] = OutputErrorModel(plant, sensors, key[2])
    return model


def option(config, name: str, default):
    """A method option from ``IdentifierConfig.options`` (defaults documented in docs/accuracy.md)."""
    opts = getattr(config, "options", None) or {}
    return opts.get(name, default)


def model_modes(model: OutputErrorModel, theta, identified: dict[int, tuple[complex, str]] | None = None,
                energy: np.ndarray | None = None, rigid_frequency: float = 2.0) -> list:
    """:class:`ModalEstimate` list of the model at payload ``theta`` (eigenvalue, psi, phi at the
    sensors); ``identified`` replaces a mode's eigenvalue by the one identified from the data."""
    from payload_id.identification.modal import ModalEstimate, modal_phase_collinearity, normalize_shape

    omega, v, _ = model.modes(theta)
    zeta = model.zeta
    out = []
    for j in range(len(omega)):
        w = float(omega[j])
        notes: list[str] = []
        if identified and j in identified:
            lam, note = identified[j]
            if note:
                notes.append(note)
        else:
            lam = complex(-zeta * w, w * math.sqrt(1.0 - zeta * zeta)) if w > 0 else 0j
            if w > 0:
                notes.append("eigenvalue of the model at the estimated payload")
        psi = normalize_shape(v[:, j].astype(complex))
        phi = (model.cd + lam * model.cv + lam * lam * model.ca) @ psi
        me = ModalEstimate(complex(lam), float(abs(lam)), float(-lam.real / abs(lam)) if abs(lam) > 0 else 0.0,
                           modal_phase_collinearity(psi), psi, phi,
                           rigid=abs(lam) < rigid_frequency,
                           energy=float(energy[j]) if energy is not None else 0.0, notes=notes)
        me.used = not me.rigid
        out.append(me)
    return out


def identify_modal(window, config, checked_dt: float | None = None):
    """``identify(window, config)`` for ``method="modal"``: see the module docstring.

    ``checked_dt``: the window's sample time when the caller (the ML stage) has already run
    ``check_window`` on it; the checks are then not repeated and only their bookkeeping
    (sample count, time span) is copied."""
    from payload_id.identification.estimate import ERROR, Estimate
    from payload_id.identification.pipeline import check_window, record_span

    t0 = time.perf_counter()
    est = Estimate(method="modal")
    if checked_dt is None:
        dt = check_window(window, config, est, observer=False)
        if dt is None:
            return est
    else:
        dt = checked_dt
        record_span(window, est)
    model = output_error_model(config.plant, config.sensors, dt)
    mode = int(option(config, "modal_mode", 1))
    if not 1 <= mode < model.n_dof:
        raise ValueError(f"options.modal_mode must be a flexible mode 1..{model.n_dof - 1}, got {mode}")
    try:
        res = modal_stage(model, window.tau, window.y, rigid_frequency=config.rigid_frequency,
                          mode=mode,
                          frequency_terms=str(option(config, "modal_frequency_terms", "identified")))
    except np.linalg.LinAlgError as exc:
        est.flag(ERROR, f"modal stage failed: the fit went to a non-physical payload ({exc}): "
                 "the data do not fit the model (torque or output units, sensor configuration, "
                 "plant parameters?)")
        return est
    except (ModalStageError, ValueError) as exc:
        if getattr(exc, "detection", None) is not None:
            est.quality["mode_detection_chi2"], est.quality["mode_detection_limit"] = \
                exc.detection[:2]
        est.flag(ERROR, f"modal stage failed: {exc}")
        return est
    other = None
    if res.alternative is not None:
        try:
            other = modal_stage(model, window.tau, window.y, config.rigid_frequency, mode,
                                theta_start=res.alternative, frequency_terms=str(option(
                                    config, "modal_frequency_terms", "identified")))
        except (ModalStageError, np.linalg.LinAlgError, ValueError):
            other = None
    delta = None
    if other is not None and np.max(np.abs(other.theta / res.theta - 1)) > 0.01:
        delta = chi2_difference(model, res.theta, other.theta, window.tau, window.y,
                                1.0 / res.noise_sd)
        if delta < 0:  # the other start fits the data better: it is the estimate
            res, other = other, res
        delta = abs(delta)
        record_alternative(est, other.theta, delta)
    _fill_modal(est, res, model, config, window)
    if delta is not None and delta <= AMBIGUITY_CHI2 and math.isfinite(est.mass):
        flag_ambiguous(est, res.theta, other.theta, delta)
    est.quality["seconds"] = time.perf_counter() - t0
    return est


def record_alternative(est, other, delta: float) -> None:
    """The other payload that was tried and how much worse it fits (chi-square ``delta``)."""
    est.quality["alternative_mass"], est.quality["alternative_inertia"] = \
        float(other[0]), float(other[1])
    est.quality["alternative_delta_chi2"] = float(delta)


def flag_ambiguous(est, theta, other, delta: float) -> None:
    """ERROR, values withheld: two payloads fit the window alike (output-error chi-squares
    ``delta`` apart, at most :data:`AMBIGUITY_CHI2`); both are kept in ``quality``
    (``best_mass``/``best_inertia``, and :func:`record_alternative`'s keys)."""
    est.quality["best_mass"], est.quality["best_inertia"] = float(theta[0]), float(theta[1])
    record_alternative(est, other, delta)
    est.withhold(f"two payloads fit the window alike: ({theta[0]:.4g} kg, {theta[1]:.4g} kg m^2)"
                 f" and ({other[0]:.4g} kg, {other[1]:.4g} kg m^2), output-error chi-squares "
                 f"{delta:.3g} apart (< {AMBIGUITY_CHI2:g}): these sensors or this excitation "
                 "do not determine the payload (a mode they do not see?)")


def _fill_modal(est, res: ModalStageResult, model: OutputErrorModel, config, window) -> None:
    from payload_id.identification.estimate import ERROR, WARN

    theta = res.theta
    lam_hat = complex(-model.zeta * res.omega_hat, res.omega_hat * math.sqrt(1 - model.zeta**2))
    est.modes = model_modes(model, theta, {res.mode: (lam_hat, "")}, res.energy,
                            config.rigid_frequency)
    est.order = 2 * model.n_dof
    q = est.quality
    q["omega_identified"] = res.omega_hat
    q["omega_identified_sd"] = res.omega_sd
    q["frequency_gap_sd"] = res.frequency_gap_sd
    q["modal_misfit_z"] = res.misfit_z
    q["modal_passes"] = float(res.passes)
    if math.isfinite(res.detection[0]):
        q["mode_detection_chi2"], q["mode_detection_limit"] = res.detection[:2]
    noise_rel = est.record_noise(config.sensors.names, res.noise_sd, window.y)
    tests_apply = config.residual_tests_apply(noise_rel)
    for note in res.notes:
        est.flag(WARN, note)
    flag_outliers(est, res.residual, config.sensors.names, model.dt, tests_apply)
    if not est.set_payload(theta[0], theta[1], res.covariance):
        return
    est.flag_uncertainty(max(est.sd_mass / est.mass, est.sd_inertia / est.inertia),
                         config.max_relative_sd)
    if est.status == ERROR:
        return
    if tests_apply:
        zmax = float(option(config, "max_misfit_z", 5.0))
        gmax = float(option(config, "max_frequency_gap_sd", 5.0))
        if res.misfit_z > zmax:
            est.flag(WARN, f"model mismatch: the modal coefficients do not fit the model "
                     f"(chi-square excess z = {res.misfit_z:.3g} > {zmax:g})")
        if res.frequency_gap_sd > gmax:
            est.flag(WARN, f"model mismatch: identified frequency {res.omega_hat:.6g} rad/s, the "
                     f"model with the estimate gives {res.omega_model[res.mode]:.6g} rad/s "
                     f"({res.frequency_gap_sd:.3g} SD apart)")
