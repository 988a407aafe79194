"""Maximum-likelihood (output-error) refinement of the payload, started from the modal stage.

Model. For a candidate payload theta = (m_e, J_e) the identification model is the linearized plant
of :mod:`payload_id.model` (any number of assumed modes, the config's damping ratio), discretized
exactly with a zero-order hold (the same discretization as :func:`~payload_id.model.discretize_zoh`,
evaluated in closed form per mode, see :class:`OutputErrorModel`). A window of K samples is

    y_i(k) = F_i(k; theta) + O_i(k; theta) x0 + e_i(k),    e_i(k) ~ N(0, s_i^2) white,

F the response to the measured torque from rest, O x0 the free response of the unknown initial
state x0 = [dq(0); dq'(0)] (windows start mid-motion), s_i the unknown noise SD of channel i.

Estimator. The negative log-likelihood with unknown s_i is minimised by alternating

* variable projection (Golub-Pereyra): x0 enters linearly, so for fixed theta it is the weighted
  least-squares solution and the projected residual r(theta) = P_perp W (y - F(theta)) depends on
  the two payload parameters only; Gauss-Newton (Levenberg-damped) on r with forward
  finite-difference sensitivities (central ones for the final covariance);
* the noise SDs s_i^2 = |r_i|^2 / (K - p/m) from the residuals (concentrated likelihood),

until the Gauss-Newton step is statistically negligible and the SDs move by less than 0.1 %.
``estimate_x0=False`` fixes x0 = 0 (a window known to start at rest). The covariance is the
inverse Fisher information at the optimum, J^T J with J the Jacobian of the projected,
s-weighted residual: the Schur complement of the (theta, x0) information, i.e. the Cramér-Rao
bound with x0 as nuisance evaluated at the estimate (:mod:`payload_id.evaluation.crlb`).

Model mismatch. After the fit the residual of every channel is tested for whiteness (Ljung-Box
statistic of the first ``lags`` normalised autocorrelations, chi-square with ``lags`` degrees of
freedom, Bonferroni over the channels); an unmodelled mode, a wrong number of assumed modes or
unmodelled nonlinearity leaves coloured residuals and raises a WARN with the channel, the
statistic and the fit. Below a residual-to-signal ratio of ``mismatch_floor`` (1e-5) the fit is
exact to the model's numerical precision (noise-free data) and the test is skipped.

Note on where the information is: with the paper's input most of the payload information of
this likelihood comes from the phase of the 990 rad/s mode's free vibration (its frequency is
known to ~4e-6 from a 1.8 s window at 5 % noise). The ML therefore reaches the CRLB when the
model places that mode right, and is far off (and flagged) when it does not; the default modal
stage does not read that phase (docs/accuracy.md).
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.linalg
import scipy.signal

from payload_id.identification.estimate import inverse_information
from payload_id.identification.outliers import flag_outliers
from payload_id.identification.whiteness import (WHITENESS_ALPHA, WhitenessResult, fit_fraction,
                                                 nonwhite_channels, residual_whiteness)
from payload_id.model.manipulator import ManipulatorModel, undamped_modes
from payload_id.model.parameters import PlantParameters
from payload_id.model.sensors import SensorSet


def _scipy_linear_filter():
    """scipy's compiled IIR filter, the function ``scipy.signal.lfilter(b, a, x)`` ends in for
    a denominator of order >= 1 and no initial state, or None if this scipy has another one
    (checked on a small input: the same bytes as lfilter)."""
    try:
        from scipy.signal._sigtools import _linear_filter
    except ImportError:
        return None
    try:
        x = np.sin(np.arange(64.0))
        b, a = [0.0, 0.3, -0.1], [1.0, -1.5, 0.7]
        ok = np.array_equal(_linear_filter(np.atleast_1d(b), np.atleast_1d(a), x, -1),
                            scipy.signal.lfilter(b, a, x))
    except Exception:  # noqa: BLE001 - another signature: use the public function
        return None
    return _linear_filter if ok else None


_LINEAR_FILTER = _scipy_linear_filter()


def _lfilter(b: list[float], a: list[float], x: np.ndarray) -> np.ndarray:
    """``scipy.signal.lfilter(b, a, x)`` for a 1-d float64 ``x`` and len(a) > 1: the same
    compiled filter, without the public wrapper's per-call dispatch (which costs more than
    filtering a 1.8 s window)."""
    if _LINEAR_FILTER is None:
        return scipy.signal.lfilter(b, a, x)
    return _LINEAR_FILTER(np.atleast_1d(b), np.atleast_1d(a), x, -1)


class OutputErrorModel:
    """Fast exact-ZOH simulation of the linearized plant as a function of (m_e, J_e).

    With mass-normalised undamped modes V (V^T M0 V = I, V^T K V = Omega^2) the classical damping
    of :class:`~payload_id.model.ManipulatorModel` decouples the modal coordinates xi (q = V xi):
    xi_j'' + 2 zeta w_j xi_j' + w_j^2 xi_j = g_j tau, g = V^T L. Each mode's 2x2 ZOH
    discretization is closed-form, its forced response is a second-order IIR filter of the torque
    and its free response is e^{A_j t}; the outputs are

        y = (Cd V - Ca V Omega^2) xi + (Cv V - Ca V 2 zeta Omega) xi' + Ca V g tau.

    This equals the ZOH discretization of :func:`~payload_id.model.continuous_state_space`
    (checked in the tests) at a fraction of the cost, so the likelihood and its finite-difference
    sensitivities are cheap.
    """

    def __init__(self, plant: PlantParameters, sensors: SensorSet, dt: float):
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        model = ManipulatorModel(plant)
        self.plant, self.sensors, self.dt = plant, sensors, float(dt)
        self.n_dof = model.n_dof
        self.m_link = model.link_mass_matrix
        self.a_m, self.a_j = model.payload_mass_basis
        self.stiffness = model.stiffness_matrix
        self.l_in = model.input_matrix[:, 0]
        self.zeta = float(plant.damping_ratio)
        self.cd, self.cv, self.ca = sensors.output_matrices(model)
        self.n_out = len(sensors)
        #: quantities that depend on the model only, computed once by their users (the modal
        #: stage's start grid, its periodogram tapers per window length): see :meth:`derive`
        self.derived: dict = {}

    @property
    def n_states(self) -> int:
        return 2 * self.n_dof

    def derive(self, key: Any, build: Callable[[], Any]) -> Any:
        """``derived[key]``, built on first use by ``build()`` with one BLAS thread: every later
        window reuses it, so it must have the same bits whatever BLAS threading the process ran
        when it was built (with numpy 1.21 / OpenBLAS 0.3.17, Humble's, a start grid built by two
        threads moved a later single-threaded estimate by 1e-9 .. 5e-7 relative, and an
        in-process replay then differed from the live identifier)."""
        val = self.derived.get(key)
        if val is None:
            from payload_id.threads import single_blas_thread

            with single_blas_thread():
                val = self.derived[key] = build()
        return val

    def mass_matrix(self, theta) -> np.ndarray:
        return self.m_link + theta[0] * self.a_m + theta[1] * self.a_j

    def modes(self, theta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(omega (N,), V (N, N) mass-normalised, g = V^T L (N,)) at payload ``theta``."""
        omega, v = undamped_modes(self.stiffness, self.mass_matrix(theta))
        return omega, v, v.T @ self.l_in

    def modes_batch(self, thetas) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`modes` for payloads ``thetas`` (B, 2): omega (B, N), V (B, N, N), g (B, N)."""
        th = np.atleast_2d(np.asarray(thetas, dtype=float))
        m0 = self.m_link[None] + th[:, 0, None, None] * self.a_m[None] \
            + th[:, 1, None, None] * self.a_j[None]
        omega, v = undamped_modes(self.stiffness, m0)
        return omega, v, np.einsum("bij,i->bj", v, self.l_in)

    def frequencies(self, theta) -> np.ndarray:
        return self.modes(theta)[0]

    def _mode_matrices(self, omega: float, t: np.ndarray):
        """Phi(t) = e^{A_j t} entries (4 arrays over t) for a unit-gain mode."""
        z = self.zeta if omega > 0 else 0.0
        if omega == 0.0:
            one, zero = np.ones_like(t), np.zeros_like(t)
            return one, t.copy(), zero, one
        if z >= 1.0:  # not used by the paper plant; exact via expm per sample is too slow
            raise ValueError("damping ratio >= 1 is not supported by the output-error model")
        s = z * omega
        wd = omega * math.sqrt(1.0 - z * z)
        e = np.exp(-s * t)
        c, sn = np.cos(wd * t), np.sin(wd * t)
        p11 = e * (c + (s / wd) * sn)
        p12 = e * sn / wd
        p21 = -e * (omega * omega / wd) * sn
        p22 = e * (c - (s / wd) * sn)
        return p11, p12, p21, p22

    def responses(self, theta, u: np.ndarray, need_free: bool = True, modal: bool = False
                  ) -> tuple[np.ndarray, np.ndarray | None]:
        """(F (m, K), O (m, K, 2N)): y = F + O @ x0 for the torque ``u`` (K,) held over samples,
        x0 = [dq(0); dq'(0)] the physical initial state of the window. ``modal=True`` returns O
        for the modal initial state [xi(0); xi'(0)] instead (x0 = blockdiag(V, V) xi0; same
        column space, cheaper)."""
        u = np.asarray(u, dtype=float)
        K = u.size
        dt = self.dt
        omega, v, g = self.modes(theta)
        N = self.n_dof
        two_zw = 2.0 * self.zeta * omega
        pd = self.cd @ v - (self.ca @ v) * (omega**2)[None, :]
        pv = self.cv @ v - (self.ca @ v) * two_zw[None, :]
        f = (self.ca @ v @ g)[:, None] * u[None, :]  # np.outer
        tk = np.arange(K) * dt
        if need_free:
            o_modal = np.empty((self.n_out, K, 2 * N))
        t1 = np.array([dt])
        for j in range(N):
            a11, a12, a21, a22 = (x[0] for x in self._mode_matrices(float(omega[j]), t1))
            if omega[j] == 0.0:
                b1, b2 = dt * dt / 2.0, dt
            else:
                b1, b2 = (1.0 - a11) / omega[j] ** 2, a12
                if self.zeta == 0.0:  # cancellation-free 1 - cos
                    b1 = 2.0 * math.sin(0.5 * omega[j] * dt) ** 2 / omega[j] ** 2
            b1, b2 = b1 * g[j], b2 * g[j]
            den = [1.0, -(a11 + a22), a11 * a22 - a12 * a21]
            xi = _lfilter([0.0, b1, a12 * b2 - a22 * b1], den, u)
            xid = _lfilter([0.0, b2, a21 * b1 - a11 * b2], den, u)
            # outer products by broadcasting (what np.outer computes, without its overhead)
            pdj, pvj = pd[:, j, None], pv[:, j, None]
            f += pdj * xi[None, :] + pvj * xid[None, :]
            if need_free:
                p11, p12, p21, p22 = self._mode_matrices(float(omega[j]), tk)
                o_modal[:, :, j] = pdj * p11[None, :] + pvj * p21[None, :]
                o_modal[:, :, N + j] = pdj * p12[None, :] + pvj * p22[None, :]
        if not need_free:
            return f, None
        if modal:
            return f, o_modal
        # modal initial state from the physical one: xi0 = V^T M0 dq0 (V mass-normalised)
        vinv = v.T @ self.mass_matrix(theta)
        t_inv = scipy.linalg.block_diag(vinv, vinv)
        return f, o_modal @ t_inv

    def simulate(self, theta, u: np.ndarray, x0: np.ndarray | None = None) -> np.ndarray:
        """Noise-free outputs (m, K) for torque ``u`` from initial state ``x0`` (default rest)."""
        f, o = self.responses(theta, u, need_free=x0 is not None)
        if x0 is None:
            return f
        return f + o @ np.asarray(x0, dtype=float)


# --------------------------------------------------------------------------------------------
# the maximum-likelihood fit
# --------------------------------------------------------------------------------------------
@dataclass
class MLResult:
    """theta = (m_e, J_e), its covariance (inverse Fisher information, x0 as nuisance), the
    initial state x0 [dq; dq'], noise SDs per channel, residuals (m, K), fit, iterations."""

    theta: np.ndarray
    covariance: np.ndarray
    x0: np.ndarray
    noise_sd: np.ndarray
    residuals: np.ndarray
    fit: np.ndarray
    iterations: int
    converged: bool
    cost: float
    whiteness: WhitenessResult | None = None
    seconds: float = 0.0
    notes: list[str] = field(default_factory=list)


#: a free-response column below this fraction of the largest (weighted) is rounding: the sensors
#: do not see that mode's initial state
SEEN_COLUMN = 1e-12


def _projected(model: OutputErrorModel, theta, u, y, w, physical: bool = False):
    """P_perp W (y - F) flattened and the initial state (modal coordinates, or physical
    [dq; dq'] with ``physical=True``) that minimises the weighted error for this theta."""
    f, o = model.responses(theta, u, modal=True)
    z = ((y - f) * w[:, None]).ravel()
    ow = (o * w[:, None, None]).reshape(-1, o.shape[2])
    # normal equations with column scaling (the free-response columns are nearly orthogonal;
    # a QR of the tall matrix costs 10-100 times more and is not needed for this conditioning)
    # a mode the sensors do not see (the rigid mode for strain gauges) has columns of rounding
    # (1e-31): normalised, they would be random unit vectors, fitted to the noise, and make the
    # criterion jitter by ~1 chi-square unit from one payload to the next (the ML then stopped
    # at a rounding "minimum" 44 chi-square units above the truth's); they are left out
    scale = np.sqrt(np.einsum("ij,ij->j", ow, ow))
    if not np.all(np.isfinite(scale)):
        raise np.linalg.LinAlgError("non-finite free-response columns (weights or payload out "
                                    "of range)")
    seen = scale > SEEN_COLUMN * scale.max()
    os_ = ow / scale if seen.all() else ow[:, seen] / scale[seen]
    gram = os_.T @ os_
    rhs = os_.T @ z
    try:
        c = scipy.linalg.solve(gram, rhs, assume_a="pos")
    except (np.linalg.LinAlgError, ValueError):
        c = np.linalg.lstsq(os_, z, rcond=None)[0]
    r = z - os_ @ c
    xm = np.zeros(ow.shape[1])
    xm[seen] = c / scale[seen]
    if physical:
        _, v, _ = model.modes(theta)
        xm = scipy.linalg.block_diag(v, v) @ xm
    return r, xm


def chi2_difference(model: OutputErrorModel, theta, other, u: np.ndarray, y: np.ndarray,
                    w: np.ndarray) -> float:
    """How much worse payload ``other`` fits the window than ``theta`` (negative: better):
    the difference of |P_perp W (y - F)|^2, the weighted output-error residual energies with
    the initial state fitted (``w``: 1 / noise SD per channel), a chi-square difference."""
    def chi2(th) -> float:
        r, _ = _projected(model, np.asarray(th, float), u, y, w)
        return float(r @ r)

    return chi2(other) - chi2(theta)


def _jacobian(model, theta, u, y, w, r0=None, rel_step=1e-6):
    """d r / d theta by finite differences (forward from r0 if given, else central)."""
    cols = []
    for i in range(2):
        h = rel_step * max(abs(theta[i]), 1e-3)
        tp, tm = np.array(theta, float), np.array(theta, float)
        tp[i] += h
        tm[i] -= h
        rp, _ = _projected(model, tp, u, y, w)
        if r0 is None:
            rm, _ = _projected(model, tm, u, y, w)
            cols.append((rp - rm) / (2 * h))
        else:
            cols.append((rp - r0) / h)
    return np.column_stack(cols)


def fit_output_error(model: OutputErrorModel, u: np.ndarray, y: np.ndarray, theta0,
                     noise_sd: np.ndarray | None = None, max_iter: int = 40, tol: float = 1e-8,
                     lags: int = 20, estimate_x0: bool = True) -> MLResult:
    """Maximum-likelihood output-error fit of (m_e, J_e) and x0 from one window.

    u (K,) torque, y (m, K) outputs (deviations from the working point), theta0 the start.
    ``noise_sd`` fixes the per-channel noise SDs (else they are estimated from the residuals,
    jointly with theta). ``estimate_x0=False`` assumes the window starts at rest (x0 = 0).
    """
    t_start = time.perf_counter()
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    m_out, K = y.shape
    theta = np.array(theta0, dtype=float)
    rms = np.sqrt(np.mean(y**2, axis=1))
    rms = np.where(rms > 0, rms, 1.0)
    floor = 1e-13 * rms
    n_par = 2 + (model.n_states if estimate_x0 else 0)
    estimate_sd = noise_sd is None

    def project(th, w):
        if estimate_x0:
            return _projected(model, th, u, y, w)
        f, _ = model.responses(th, u, need_free=False)
        return ((y - f) * w[:, None]).ravel(), np.zeros(model.n_states)

    def jacobian(th, w, r0=None, rel_step=1e-6):
        cols = []
        for i in range(2):
            h = rel_step * max(abs(th[i]), 1e-3)
            tp, tm = th.copy(), th.copy()
            tp[i] += h
            tm[i] -= h
            rp, _ = project(tp, w)
            cols.append((rp - r0) / h if r0 is not None else (rp - project(tm, w)[0]) / (2 * h))
        return np.column_stack(cols)

    def sd_from(r, sd):
        res = r.reshape(m_out, K) * sd[:, None]
        return np.maximum(np.sqrt(np.sum(res**2, axis=1) / max(K - n_par / m_out, 1.0)), floor)

    sd = rms.copy() if estimate_sd else np.asarray(noise_sd, dtype=float).copy()
    r, x0 = project(theta, 1.0 / sd)
    if estimate_sd:
        sd = sd_from(r, sd)
    notes: list[str] = []
    converged = False
    it = 0
    for _outer in range(6 if estimate_sd else 1):
        # Gauss-Newton (Levenberg-damped) at fixed weights ...
        theta_pass = theta.copy()
        w = 1.0 / sd
        r, x0 = project(theta, w)
        lam = 1e-6
        gn_done = False
        while it < max_iter:
            it += 1
            cost = float(r @ r)
            jac = jacobian(theta, w, r0=r, rel_step=1e-5)
            jtj, g = jac.T @ jac, jac.T @ r
            accepted = False
            for _try in range(20):
                step = -np.linalg.solve(jtj + lam * np.diag(np.diag(jtj)), g)
                cand = theta + step
                if np.all(cand > 0):
                    rc, xc = project(cand, w)
                    cc = float(rc @ rc)
                    if cc <= cost:
                        accepted = True
                        break
                lam *= 10.0
            if not accepted:
                gn_done = True  # no descent left at this weighting: a minimum
                break
            theta, r, x0 = cand, rc, xc
            lam = max(lam * 0.1, 1e-9)
            # statistically negligible step (chi-square units) or at rounding level
            if float(step @ jtj @ step) < 1e-8 or np.all(np.abs(step) <= tol * np.abs(theta)):
                gn_done = True
                break
        # ... then the noise SDs from the residuals (concentrated likelihood)
        if not estimate_sd:
            converged = gn_done
            break
        sd_new = sd_from(r, sd)
        change = float(np.max(np.abs(sd_new / sd - 1.0)))
        sd = sd_new
        still = bool(np.all(np.abs(theta / theta_pass - 1.0) < 1e-10))
        if gn_done and (change < 1e-3 or still):
            # noise SDs settled, or the fit is exact to rounding (noise-free data: the SDs
            # keep shrinking towards the floor while theta no longer moves)
            converged = True
            break
    if not converged:
        notes.append(f"Gauss-Newton did not converge in {max_iter} iterations")
    w = 1.0 / sd
    if estimate_x0:
        r, x0 = _projected(model, theta, u, y, w, physical=True)
    else:
        r, x0 = project(theta, w)
    jac = jacobian(theta, w, rel_step=1e-4)
    fim = jac.T @ jac
    try:
        cov = inverse_information(fim)
        if not np.all(np.isfinite(cov)) or np.any(np.diag(cov) <= 0):
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        cov = np.full((2, 2), np.inf)
        notes.append("singular Fisher information: the data do not determine both parameters")
    res = r.reshape(m_out, K) / w[:, None]
    fit = fit_fraction(res, y)
    white = residual_whiteness(res, lags)
    return MLResult(theta, cov, x0, sd, res, fit, it, converged, float(r @ r), white,
                    time.perf_counter() - t_start, notes)


# --------------------------------------------------------------------------------------------
# Estimate for method="ml"
# --------------------------------------------------------------------------------------------
def identify_ml(window, config, start=None):
    """``identify(window, config)`` for ``method="ml"``: the modal stage, then the output-error
    maximum-likelihood fit from it. ``start`` (an :class:`Estimate`) skips the modal stage.

    Options (``config.options``): ``initial_state`` "estimate" (default; the window may start
    mid-motion) or "rest" (x0 = 0 known); ``whiteness_lags`` (20), ``whiteness_alpha`` (1e-3,
    family-wise over the channels: each channel is tested at alpha / m), ``mismatch_floor`` (1e-5: below this residual-to-signal ratio the fit is exact
    to the model's numerical precision and the statistical tests are skipped), ``max_shift_sd``
    (5: WARN when the ML estimate moves further than this from the modal start, in the modal
    stage's SDs).
    """
    from payload_id.identification.estimate import ERROR, WARN, Estimate
    from payload_id.identification.pipeline import check_window
    from payload_id.identification.robust import (AMBIGUITY_CHI2, flag_ambiguous,
                                                  identify_modal, model_modes, option,
                                                  output_error_model, record_alternative)

    t0 = time.perf_counter()
    est = Estimate(method="ml")
    dt = check_window(window, config, est, observer=False)
    if dt is None:
        return est
    if start is None:
        start = identify_modal(window, config, checked_dt=dt)
    sq = start.quality
    # the modal stage found two payloads alike: the likelihood, which also reads the phase of
    # the free vibration, may tell them apart; fit from both
    starts = [(sq["best_mass"], sq["best_inertia"]), (sq["alternative_mass"],
                                                      sq["alternative_inertia"])] \
        if "best_mass" in sq else [(start.mass, start.inertia)]
    if not all(math.isfinite(v) for v in starts[0]):
        est.flag(ERROR, "no start for the maximum-likelihood fit: " + "; ".join(start.reasons))
        return est
    est.quality["modal_seconds"] = float(start.quality.get("seconds", math.nan))
    model = output_error_model(config.plant, config.sensors, dt)
    init = str(option(config, "initial_state", "estimate"))
    if init not in ("estimate", "rest"):
        raise ValueError(f"options.initial_state must be 'estimate' or 'rest', got {init!r}")
    lags = int(option(config, "whiteness_lags", 20))
    fits, failures = [], []  # (fit, its start); (start, error)
    for th0 in starts:
        try:
            fits.append((fit_output_error(model, window.tau, window.y, th0, lags=lags,
                                          estimate_x0=(init == "estimate")), th0))
        except (np.linalg.LinAlgError, ValueError) as exc:
            failures.append((th0, exc))
    if not fits:
        est.flag(ERROR, f"maximum-likelihood fit failed: {failures[0][1]}")
        return est
    (res, used), other, delta = fits[0], None, None
    if len(fits) == 2 and np.max(np.abs(fits[1][0].theta / fits[0][0].theta - 1)) > 0.01:
        delta = chi2_difference(model, fits[0][0].theta, fits[1][0].theta, window.tau,
                                window.y, 1.0 / fits[0][0].noise_sd)
        k = 0 if delta >= 0 else 1
        (res, used), other, delta = fits[k], fits[1 - k][0].theta, abs(delta)
    elif failures and len(starts) == 2:
        # the other start of an ambiguous pair could not be refined: compare with it as it is
        other = np.asarray(failures[0][0], float)
        delta = chi2_difference(model, res.theta, other, window.tau, window.y,
                                1.0 / res.noise_sd)
    if other is not None:
        record_alternative(est, other, abs(delta))
    est.quality["modal_mass"], est.quality["modal_inertia"] = used
    theta = res.theta
    q = est.quality
    q["ml_iterations"] = float(res.iterations)
    q["fit_min"] = float(np.min(res.fit))
    q["whiteness_p_min"] = float(np.min(res.whiteness.p_value))
    q["whiteness_q_max"] = float(np.max(res.whiteness.statistic))
    noise_rel = est.record_noise(config.sensors.names, res.noise_sd, window.y)
    tests_apply = config.residual_tests_apply(noise_rel)
    flag_outliers(est, res.residuals, config.sensors.names, model.dt, tests_apply)
    for k, v in enumerate(res.x0):
        q[f"x0:{k}"] = float(v)
    est.order = 2 * model.n_dof
    est.modes = model_modes(model, theta, rigid_frequency=config.rigid_frequency)
    for note in res.notes:
        est.flag(WARN, note)
    if not res.converged:
        est.flag(WARN, "the maximum-likelihood iteration did not converge")
    if not est.set_payload(theta[0], theta[1], res.covariance):
        return est
    if not np.all(np.isfinite(est.covariance)):
        est.flag(WARN, "the data do not determine both parameters (singular Fisher information)")
    else:
        est.flag_uncertainty(max(est.sd_mass / est.mass, est.sd_inertia / est.inertia),
                             config.max_relative_sd)
        if est.status == ERROR:
            return est
        # distance from the modal start in the modal stage's own SDs (it is the less precise)
        sd_start = np.sqrt(np.abs(np.diag(np.asarray(start.covariance, float))))
        if np.all(np.isfinite(sd_start)) and np.all(sd_start > 0):
            shift = np.abs(theta - [start.mass, start.inertia]) / sd_start
            q["shift_from_modal_sd"] = float(np.max(shift))
    if tests_apply:
        # family-wise level over the channels (Bonferroni): a correct model raises the flag in
        # about alpha of the windows whatever the number of channels
        text = nonwhite_channels(res.whiteness, res.fit, config.sensors.names,
                                 float(option(config, "whiteness_alpha", WHITENESS_ALPHA)))
        if text:
            est.flag(WARN, text)
        smax = float(option(config, "max_shift_sd", 5.0))
        if q.get("shift_from_modal_sd", 0.0) > smax:
            est.flag(WARN, f"the maximum-likelihood estimate moved {q['shift_from_modal_sd']:.3g} "
                     f"SD from the modal-stage start (model mismatch or a local minimum)")
    if delta is not None and abs(delta) <= AMBIGUITY_CHI2 and math.isfinite(est.mass):
        flag_ambiguous(est, theta, other, abs(delta))
    elif delta is not None and delta < 0 and math.isfinite(est.mass):
        est.withhold(f"the modal stage's other payload ({other[0]:.4g} kg, {other[1]:.4g} "
                     f"kg m^2) fits better than the maximum-likelihood fit from it could reach "
                     f"(chi-square {-delta:.3g} lower): the fit is in a local minimum")
    q["seconds"] = time.perf_counter() - t0
    return est
