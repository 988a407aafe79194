"""Baselines of the paper's Section 4.3: RLS (Eq. 55), APSA (Eq. 56) and batch least squares on a
time-domain inverse-dynamics regression.

What the paper leaves open, and our reading of it. The paper applies RLS and APSA "for Equation
(52)", i.e. to a linear model delta = Xi w with w = [m_e, J_e], but never says which signals fill
Xi(t) and delta(t) at time t (Eq. 52 itself is the modal least squares, which has no time index),
nor which filter, initial values or tuning it used. So its baseline results (RLS
biased low, 98.1 kg / 197.96 kg m^2 in Table 4) are what the time-domain inverse-dynamics
regression of the linearized model (Eq. 12) gives on noisy measured signals. This module
implements that regression; **it is our reading, not the paper's definition.** With
M0(m_e, J_e) = M_link + m_e A_m + J_e A_J
(:attr:`~payload_id.model.ManipulatorModel.payload_mass_basis`), Eq. 12 at every sample is
linear in the payload::

    [A_m q''(t), A_J q''(t)] [m_e; J_e] = L tau(t) - M_link q''(t) - K q(t)
            Xi(t)  (N x 2)        w             delta(t)  (N,)

N = 1 + n_modes equations per sample (the rigid row and one row per assumed mode). The
regression needs q and q'' only (the model has no damping and no velocity terms at the working
point).

Signals: the same noisy window every other method sees.

* q: theta from the encoder; eta_i from the modal displacement channels, or from strain gauges
  (eta = pinv(strain rows of Cd) strain; needs >= n_modes gauges with independent curvatures,
  else :class:`RegressionError`).
* q'': from the measured velocities (gyro, modal velocities) or from the positions, see the
  differentiator below. Accelerometer channels are not used.

Filter (``RegressionSettings.cutoff_hz``, ``filter_order``): every signal -- q, the velocities
*and* tau -- passes the same causal Butterworth low-pass (second-order sections). A linear
time-invariant filter commutes with the linear ODE, so the filtered signals satisfy the same
equation ("parallel filtering", no phase-lag error) -- had the filter seen the signals before the
window too. It starts from a zero state at the window's first sample instead, which is right
only for a window that starts at rest with zero torque before it. Otherwise each filtered signal
differs from the ideal one by a free response of the filter, a combination of its natural modes
p_i^k (k = sample index, p_i the filter's poles); every equation row is a linear combination of
filtered signals and of differences of them, so its error is such a combination too, with
unknown coefficients per row. ``initial_state="estimate"`` (default) makes those coefficients
unknowns of the least squares and eliminates them: every row's time series of Xi and delta is
projected onto the orthogonal complement of the modes (Frisch-Waugh; ``filter_order`` unknowns
per row, ``Regression.n_nuisance`` in all). Noise-free windows that start mid-motion are then
recovered to the difference scheme's accuracy (2e-6 .. 3e-5, test_evaluation.py), the same as
from rest. The projection uses the whole window, so RLS and APSA run over a projected window
(they are recursive over its samples, not causal in real time); ``initial_state="rest"`` skips
it (strictly causal, exact only from rest; tested to fail mid-motion), ``trim_start`` discards
the start instead. The cutoff trades noise against
information: the regressors are noisy, and errors-in-variables biases least squares towards
zero -- strongly so above a few Hz, which is how we read the paper's low RLS -- while below ~5 Hz
the flexible modes (29.4 and 990 rad/s) are filtered out and the payload is read from the rigid
and quasi-static responses.

Differentiator (``RegressionSettings.differentiator``); the sampled plant has a zero-order hold
and a 990 rad/s mode that turns ~1 rad per 1 ms sample, so the difference scheme must be the same
for every coordinate and for tau, or that mode leaves a bias:

* "velocity" (box kernel, needs a velocity channel for every coordinate: the full-state set):
  q''(k+1/2) = (q'(k+1) - q'(k)) / dt, the exact mean of q'' over the sample; q at the half
  sample (trapezoid) and tau(k), the value the ZOH holds over the sample. Noise-free error 3e-6.
* "position" (hat kernel, any set): q''(k) = (q(k+1) - 2 q(k) + q(k-1)) / dt^2 for every
  coordinate, tau -> (tau(k-1) + tau(k)) / 2. Consistent (noise-free error 2e-6), but a double
  differentiation of noisy positions.
* "mixed": the hat kernel with the central difference of a measured velocity where one exists
  (theta from the gyro in the strain set). Much less noise, but not consistent across
  coordinates: noise-free bias -0.64 % (m_e) / -0.53 % (J_e) with the strain set.
* "auto": "velocity" when every coordinate has a velocity channel, else "position".

What the strain-gauge set (encoder + gyro + 3 gauges) allows: q (theta measured, eta from the
gauges), theta'' from the gyro, eta'' only by double differentiation of the strain-derived eta
(there is no eta' or eta'' sensor); so either the consistent "position" scheme (theta'' from the
encoder too) or the lower-noise "mixed" one. Fewer gauges than modes: not possible.

Scaling: equation rows are divided by their RMS of delta (``row_weighting="rms"``), the unknowns
by the RMS of their regressor columns, so the RLS and APSA parameters are dimensionless.

Equations as implemented:

* batch LS: w = argmin sum_t |Xi(t) w - delta(t)|^2 (scaled rows); covariance s^2 (Xi^T Xi)^-1
  from the residual -- it ignores errors-in-variables and the residual's colour (filtered
  noise), so it understates the error.
* RLS (Eq. 55, forgetting factor gamma, block update with the N rows of each sample)::

      W(t+1) = Z(t) Xi(t+1)^T [gamma I + Xi(t+1) Z(t) Xi(t+1)^T]^-1
      w(t+1) = w(t) + W(t+1) [delta(t+1) - Xi(t+1) w(t)]
      Z(t+1) = [Z(t) - W(t+1) Xi(t+1) Z(t)] / gamma

  The paper prints W(t) in the first line; with W(t+1), as here, it is the standard RLS, which
  for gamma = 1 and Z(0) = z0 I equals the batch LS up to the prior term Z(0)^-1 (w - w(0)).
  The estimate is the last iterate; covariance s^2 Z.
* APSA (Eq. 56, affine projection sign algorithm, projection order M)::

      X(t) = [Xi(t); ...; Xi(t-M+1)],  Y(t) = [delta(t); ...],  D(t) = Y(t) - X(t) w(t)
      w(t+1) = w(t) + mu X(t)^T sgn(D(t)) / sqrt(sgn(D)^T X X^T sgn(D) + chi)

  (the paper calls mu a forgetting factor; it is the step size). Each step moves w by at most
  mu (scaled units), so ``passes`` sweeps over the window, the step multiplied by ``decay``
  after each, let it travel from w(0) = 0 and then settle; the estimate is the mean of the last
  sweep's iterates (``average_last``) or the last iterate. No covariance (NaN).

RLS and APSA start from w(0) = 0 (no prior knowledge of the payload). Neither they nor the batch
LS assume that the window starts at rest (``initial_state="estimate"``), like the ML, which
estimates the window's initial state.

Tuning (fair: each method gets its own parameters, chosen on seeds the evaluation never uses):
:func:`tune` -- a grid search by coordinate descent over the regression settings and the
method's own parameters (:data:`TUNING_GRID`), criterion the mean over m_e and J_e of
MAD / truth (Eq. 57) on :data:`TUNING_SEEDS` at 5 % noise, per sensor set and method. The result
is recorded in :data:`TUNED` and is what :func:`identify_baseline` uses by default
(:func:`default_settings`); the settings classes' own defaults are only neutral starting
points. ``payload-id reproduce --retune`` re-runs the tuning.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import scipy.signal

from payload_id.identification.estimate import inverse_information
from payload_id.model.manipulator import ManipulatorModel, cached_model
from payload_id.model.sensors import SensorSet

BASELINE_METHODS = ("rls", "apsa", "batch_ls")

_DIRECT_POSITION = ("encoder", "modal_displacement")
_DIRECT_VELOCITY = ("gyro", "modal_velocity")


class RegressionError(ValueError):
    """The sensor set cannot fill the inverse-dynamics regression (the message says why)."""


# --------------------------------------------------------------------------------------------
# settings
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RegressionSettings:
    """Filter/differentiator of the regression (see the module docstring).

    cutoff_hz: low-pass cutoff [Hz] (None: no filter); filter_order: Butterworth order;
    trim_start / trim_end: seconds discarded at the window's ends (filter start-up for windows that
    do not start at rest, as an alternative to ``initial_state="estimate"``); row_weighting: "rms"
    (each equation row scaled to unit RMS of delta) or "none"; initial_state: "estimate" (the
    filter's start-up transient, caused by the unknown signals before the window, is removed by
    projecting every equation row onto the complement of the filter's natural modes; correct
    for any window) or "rest" (no correction: exact only for a window that starts at rest, with
    zero torque before it).
    """

    cutoff_hz: float | None = 2.0
    filter_order: int = 4
    trim_start: float = 0.0
    trim_end: float = 0.0
    row_weighting: str = "rms"
    differentiator: str = "auto"
    initial_state: str = "estimate"

    def __post_init__(self) -> None:
        if self.cutoff_hz is not None and not self.cutoff_hz > 0:
            raise ValueError(f"cutoff_hz must be > 0 or None, got {self.cutoff_hz}")
        if not isinstance(self.filter_order, int) or self.filter_order < 1:
            raise ValueError(f"filter_order must be an integer >= 1, got {self.filter_order}")
        if self.trim_start < 0 or self.trim_end < 0:
            raise ValueError("trim_start and trim_end must be >= 0 s")
        if self.row_weighting not in ("rms", "none"):
            raise ValueError(f"row_weighting must be 'rms' or 'none', got {self.row_weighting!r}")
        if self.differentiator not in ("auto", "velocity", "position", "mixed"):
            raise ValueError("differentiator must be 'auto', 'velocity', 'position' or 'mixed', "
                             f"got {self.differentiator!r}")
        if self.initial_state not in ("estimate", "rest"):
            raise ValueError("initial_state must be 'estimate' or 'rest', "
                             f"got {self.initial_state!r}")


@dataclass(frozen=True)
class BatchSettings:
    regression: RegressionSettings = RegressionSettings()


@dataclass(frozen=True)
class RlsSettings:
    """gamma: forgetting factor (0 < gamma <= 1); z0: Z(0) = z0 I in the scaled parameters."""

    regression: RegressionSettings = RegressionSettings()
    gamma: float = 1.0
    z0: float = 1e6

    def __post_init__(self) -> None:
        if not 0 < self.gamma <= 1:
            raise ValueError(f"RLS forgetting factor gamma must be in (0, 1], got {self.gamma}")
        if not self.z0 > 0:
            raise ValueError(f"RLS z0 must be > 0, got {self.z0}")


@dataclass(frozen=True)
class ApsaSettings:
    """mu: step size; chi: regularization (> 0); order: projection order M (samples);
    passes: sweeps over the window; decay: step factor per sweep; average_last: estimate = mean
    of the last sweep's iterates."""

    regression: RegressionSettings = RegressionSettings()
    mu: float = 0.05
    chi: float = 1e-3
    order: int = 8
    passes: int = 5
    decay: float = 0.5
    average_last: bool = True

    def __post_init__(self) -> None:
        if not self.mu > 0:
            raise ValueError(f"APSA step mu must be > 0, got {self.mu}")
        if not self.chi > 0:
            raise ValueError(f"APSA regularization chi must be > 0, got {self.chi}")
        if not isinstance(self.order, int) or self.order < 1:
            raise ValueError(f"APSA projection order must be an integer >= 1, got {self.order}")
        if not isinstance(self.passes, int) or self.passes < 1:
            raise ValueError(f"APSA passes must be an integer >= 1, got {self.passes}")
        if not 0 < self.decay <= 1:
            raise ValueError(f"APSA decay must be in (0, 1], got {self.decay}")


SETTINGS_TYPES = {"rls": RlsSettings, "apsa": ApsaSettings, "batch_ls": BatchSettings}


def settings_to_dict(s) -> dict[str, Any]:
    return asdict(s)


def settings_from_dict(method: str, d: Mapping[str, Any]):
    d = dict(d)
    reg = RegressionSettings(**d.pop("regression", {}))
    return SETTINGS_TYPES[method](regression=reg, **d)


# --------------------------------------------------------------------------------------------
# the regression
# --------------------------------------------------------------------------------------------
@dataclass
class Regression:
    """Xi (K, N, 2) and delta (K, N) in physical units, row_scale (N,) and col_scale (2,) used
    to normalise them, and the filtered signals (t, q, qd, qdd, tau at the half samples)."""

    xi: np.ndarray
    delta: np.ndarray
    row_scale: np.ndarray
    col_scale: np.ndarray
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    notes: list[str] = field(default_factory=list)
    n_nuisance: int = 0     # per-row transient coefficients projected out (initial_state)

    @property
    def n_samples(self) -> int:
        return int(self.delta.shape[0])

    def scaled(self) -> tuple[np.ndarray, np.ndarray]:
        """(X (K, N, 2), d (K, N)): rows / row_scale, columns x col_scale (unknowns w / col_scale)."""
        x = self.xi / self.row_scale[None, :, None] * self.col_scale[None, None, :]
        d = self.delta / self.row_scale[None, :]
        return x, d


def _lowpass(x: np.ndarray, dt: float, s: RegressionSettings) -> np.ndarray:
    if s.cutoff_hz is None:
        return np.array(x, dtype=float, copy=True)
    nyq = 0.5 / dt
    if not s.cutoff_hz < nyq:
        raise ValueError(f"cutoff {s.cutoff_hz} Hz is not below the Nyquist frequency {nyq} Hz")
    sos = scipy.signal.butter(s.filter_order, s.cutoff_hz / nyq, output="sos")
    return scipy.signal.sosfilt(sos, x, axis=-1)


def _transient_basis(n: int, dt: float, s: RegressionSettings) -> np.ndarray:
    """Orthonormal basis (n, r) of the free responses of the low-pass filter over n samples.

    The causal filter starts from a zero state at the window's first sample; the signals before
    the window would have left it in some unknown state x0. The difference between the two
    outputs is a free response of the filter, a combination of its natural modes p_i^k (the
    Butterworth poles are distinct; complex pairs give Re and Im). Every regression signal is a
    linear combination of filtered signals, differences and half-sample averages of them, so the
    error of every equation row lies in this span too (shifts of p^k stay in it)."""
    nyq = 0.5 / dt
    _, poles, _ = scipy.signal.butter(s.filter_order, s.cutoff_hz / nyq, output="zpk")
    k = np.arange(n, dtype=float)
    cols = []
    for p in poles:
        if p.imag < -1e-12 * abs(p):
            continue                                        # the conjugate of a pole already used
        pk = np.exp(k * np.log(complex(p)))
        cols.append(pk.real)
        if abs(p.imag) > 1e-12 * abs(p):
            cols.append(pk.imag)
    g = np.column_stack(cols)
    u, sv, _ = np.linalg.svd(g / np.linalg.norm(g, axis=0), full_matrices=False)
    return u[:, sv > 1e-10 * sv[0]]


def _signals(window, model: ManipulatorModel, sensors: SensorSet, dt: float,
             s: RegressionSettings) -> tuple[np.ndarray, list[np.ndarray | None]]:
    """Filtered q (N, K) and, per coordinate, the filtered measured velocity (or None)."""
    N = model.n_dof
    cd, cv, ca = sensors.output_matrices(model)
    y = np.asarray(window.y, dtype=float)
    kinds = [c.kind for c in sensors.channels]
    pos_rows = [i for i, k in enumerate(kinds) if k in _DIRECT_POSITION + ("strain", "deflection")]
    if not pos_rows:
        raise RegressionError("the inverse-dynamics regression needs position channels "
                              "(encoder, modal displacements or strain gauges); none configured")
    cpos = cd[pos_rows]
    rank = int(np.linalg.matrix_rank(cpos))
    if rank < N:
        raise RegressionError(
            f"the position channels {[sensors.names[i] for i in pos_rows]} do not determine all "
            f"{N} generalised coordinates (rank {rank} < {N}): the regression needs theta and "
            "every modal coordinate (e.g. >= n_modes strain gauges)")
    q = _lowpass(np.linalg.lstsq(cpos, y[pos_rows], rcond=None)[0], dt, s)
    vel: list[np.ndarray | None] = [None] * N
    for i, k in enumerate(kinds):
        if k in _DIRECT_VELOCITY:
            j = int(np.flatnonzero(cv[i])[0])
            vel[j] = _lowpass(y[i], dt, s)
    return q, vel


_COORD = lambda j: "theta" if j == 0 else f"eta_{j}"  # noqa: E731


def build_regression(window, plant, sensors: SensorSet,
                     settings: RegressionSettings | None = None) -> Regression:
    """The inverse-dynamics regression Xi(t) w = delta(t) of one window (module docstring)."""
    s = settings or RegressionSettings()
    model = cached_model(plant)
    t = np.asarray(window.t, dtype=float)
    if t.size < 5:
        raise RegressionError(f"too few samples for the regression: {t.size}")
    from payload_id.identification.pipeline import sample_interval

    dt = sample_interval(t)
    q, vel = _signals(window, model, sensors, dt, s)
    tau = _lowpass(np.asarray(window.tau, dtype=float), dt, s)
    N = model.n_dof
    scheme = s.differentiator
    if scheme == "auto":
        scheme = "velocity" if all(v is not None for v in vel) else "position"
    if scheme == "velocity" and any(v is None for v in vel):
        missing = [_COORD(j) for j in range(N) if vel[j] is None]
        raise RegressionError(f"differentiator 'velocity' needs a velocity channel for every "
                              f"coordinate; none for {missing}")
    notes: list[str] = []
    if scheme == "velocity":
        # box kernel: q''(k+1/2) = (q'(k+1) - q'(k)) / dt is the exact mean of q'' over the
        # sample; q at the half sample (trapezoid), tau(k) the held (ZOH) value
        qd = np.vstack(vel)
        qdd = np.diff(qd, axis=1) / dt
        qh = 0.5 * (q[:, 1:] + q[:, :-1])
        qdh = 0.5 * (qd[:, 1:] + qd[:, :-1])
        tauh = tau[:-1]
        th = t[:-1] + 0.5 * dt
        offset = 0                      # sample k of the regression is raw sample k (and k+1)
        notes.append("q'' = forward difference of the measured velocities")
    else:
        # hat kernel: q''(k) = (q(k+1) - 2 q(k) + q(k-1)) / dt^2 (or the central difference of a
        # measured velocity, scheme "mixed"), tau -> (tau(k-1) + tau(k)) / 2
        qdd = (q[:, 2:] - 2.0 * q[:, 1:-1] + q[:, :-2]) / dt**2
        qdh = (q[:, 2:] - q[:, :-2]) / (2.0 * dt)
        if scheme == "mixed":
            for j in range(N):
                if vel[j] is not None:
                    qdd[j] = (vel[j][2:] - vel[j][:-2]) / (2.0 * dt)
                    qdh[j] = vel[j][1:-1]
        qh = q[:, 1:-1]
        tauh = 0.5 * (tau[1:-1] + tau[:-2])
        th = t[1:-1]
        offset = 1                      # sample k of the regression is raw sample k + 1
        used = [j for j in range(N) if scheme == "mixed" and vel[j] is not None]
        notes.append("q'' = second difference of the positions"
                     + (f" (central difference of the measured velocity for "
                        f"{[_COORD(j) for j in used]})" if used else
                        (": velocity channels not used" if any(v is not None for v in vel) else "")))
    k0 = int(round(s.trim_start / dt))
    k1 = qdd.shape[1] - int(round(s.trim_end / dt))
    if k1 - k0 < 4:
        raise RegressionError("nothing left of the window after trimming")
    sl = slice(k0, k1)
    qh, qdh, qdd, tauh, th = qh[:, sl], qdh[:, sl], qdd[:, sl], tauh[sl], th[sl]
    a_m, a_j = model.payload_mass_basis
    xi = np.stack([(a_m @ qdd).T, (a_j @ qdd).T], axis=-1)          # (K, N, 2)
    delta = (-(model.link_mass_matrix @ qdd) - model.stiffness_matrix @ qh).T
    delta += (model.input_matrix[:, 0][:, None] * tauh[None, :]).T
    n_nuisance = 0
    if s.cutoff_hz is not None and s.initial_state == "estimate":
        # the filter's start-up transient: free per-row coefficients of the filter's natural
        # modes, eliminated by projecting every row's time series onto their complement
        # (Frisch-Waugh: the same w as the least squares with those coefficients as unknowns)
        g = _transient_basis(t.size, dt, s)[offset + k0: offset + k1]
        q_b, _ = np.linalg.qr(g)
        kk = xi.shape[0]
        xi = xi - (q_b @ (q_b.T @ xi.reshape(kk, -1))).reshape(xi.shape)
        delta = delta - q_b @ (q_b.T @ delta)
        n_nuisance = q_b.shape[1] * N
        notes.append(f"filter start-up transient projected out ({q_b.shape[1]} modes per row)")
    if s.row_weighting == "rms":
        row = np.sqrt(np.mean(delta**2, axis=0))
        row[~(row > 0)] = 1.0
    else:
        row = np.ones(delta.shape[1])
    col = np.sqrt(np.mean((xi / row[None, :, None]) ** 2, axis=(0, 1)))
    col[~(col > 0)] = 1.0
    return Regression(xi, delta, row, 1.0 / col, th, qh, qdh, qdd, tauh, notes, n_nuisance)


# --------------------------------------------------------------------------------------------
# estimators on a regression
# --------------------------------------------------------------------------------------------
@dataclass
class BaselineFit:
    """theta = (m_e, J_e); covariance (2, 2) or NaN; history (K, 2) of the recursive estimate
    (None for the batch LS); residual_rms of the scaled equations."""

    theta: np.ndarray
    covariance: np.ndarray
    history: np.ndarray | None
    residual_rms: float
    notes: list[str] = field(default_factory=list)


def _residual_cov(x2: np.ndarray, d1: np.ndarray, w: np.ndarray, col: np.ndarray,
                  n_nuisance: int = 0) -> tuple[np.ndarray, float]:
    r = d1 - x2 @ w
    dof = max(x2.shape[0] - 2 - n_nuisance, 1)
    s2 = float(r @ r) / dof
    try:
        cov_s = s2 * inverse_information(x2.T @ x2)
    except np.linalg.LinAlgError:
        cov_s = np.full((2, 2), np.nan)
    return cov_s * np.outer(col, col), math.sqrt(float(np.mean(r * r)))


def fit_batch_ls(reg: Regression) -> BaselineFit:
    """Least squares over every row of every sample."""
    x, d = reg.scaled()
    x2, d1 = x.reshape(-1, 2), d.reshape(-1)
    w, *_ = np.linalg.lstsq(x2, d1, rcond=None)
    cov, rms = _residual_cov(x2, d1, w, reg.col_scale, reg.n_nuisance)
    return BaselineFit(w * reg.col_scale, cov, None, rms)


def fit_rls(reg: Regression, gamma: float = 1.0, z0: float = 1e6,
            w0: Sequence[float] | None = None) -> BaselineFit:
    """Eq. 55 over the samples (block update of the N rows of each sample)."""
    x, d = reg.scaled()
    K, N, _ = x.shape
    w = np.zeros(2) if w0 is None else np.asarray(w0, float) / reg.col_scale
    Z = np.eye(2) * float(z0)
    hist = np.empty((K, 2))
    eye = np.eye(N) * gamma
    for k in range(K):
        xk = x[k]
        zx = Z @ xk.T                                   # (2, N)
        gain = np.linalg.solve(eye + xk @ zx, zx.T).T   # W = Z Xi^T (gamma I + Xi Z Xi^T)^-1
        w = w + gain @ (d[k] - xk @ w)
        Z = (Z - gain @ xk @ Z) / gamma
        Z = 0.5 * (Z + Z.T)
        hist[k] = w
    x2, d1 = x.reshape(-1, 2), d.reshape(-1)
    r = d1 - x2 @ w
    rms = math.sqrt(float(np.mean(r * r)))
    s2 = float(r @ r) / max(r.size - 2 - reg.n_nuisance, 1)
    cov = s2 * Z * np.outer(reg.col_scale, reg.col_scale)
    return BaselineFit(w * reg.col_scale, cov, hist * reg.col_scale, rms)


def fit_apsa(reg: Regression, mu: float = 0.05, chi: float = 1e-3, order: int = 8,
             passes: int = 5, decay: float = 0.5, average_last: bool = True,
             w0: Sequence[float] | None = None) -> BaselineFit:
    """Eq. 56 (affine projection sign algorithm), ``passes`` sweeps over the window."""
    x, d = reg.scaled()
    K, N, _ = x.shape
    M = int(order)
    w = np.zeros(2) if w0 is None else np.asarray(w0, float) / reg.col_scale
    # X(t) for t >= M-1: the M most recent blocks, stacked (M N, 2); precomputed per sample
    xs = np.stack([x[M - 1 - i: K - i] for i in range(M)], axis=1).reshape(K - M + 1, M * N, 2)
    ys = np.stack([d[M - 1 - i: K - i] for i in range(M)], axis=1).reshape(K - M + 1, M * N)
    steps = xs.shape[0]
    hist = np.empty((steps * passes, 2))
    step = float(mu)
    acc = np.zeros(2)
    n_acc = 0
    for p in range(passes):
        last = p == passes - 1
        for k in range(steps):
            xk = xs[k]
            sg = np.sign(ys[k] - xk @ w)
            v = xk.T @ sg
            w = w + step * v / math.sqrt(float(v @ v) + chi)
            hist[p * steps + k] = w
            if last:
                acc += w
                n_acc += 1
        step *= decay
    w_est = acc / n_acc if (average_last and n_acc) else w
    x2, d1 = x.reshape(-1, 2), d.reshape(-1)
    r = d1 - x2 @ w_est
    return BaselineFit(w_est * reg.col_scale, np.full((2, 2), np.nan), hist * reg.col_scale,
                       math.sqrt(float(np.mean(r * r))))


# --------------------------------------------------------------------------------------------
# Estimate-producing entry points
# --------------------------------------------------------------------------------------------
def default_settings(method: str, sensors: SensorSet | None = None):
    """The tuned settings for ``method`` (strain-gauge set: ``TUNED["strain"]``)."""
    if method not in SETTINGS_TYPES:
        raise ValueError(f"unknown baseline {method!r}: one of {BASELINE_METHODS}")
    key = "full"
    if sensors is not None and any(c.kind == "strain" for c in sensors.channels):
        key = "strain"
    return settings_from_dict(method, TUNED[key]["settings"][method])


def fit_baseline(method: str, reg: Regression, settings) -> BaselineFit:
    if method == "batch_ls":
        return fit_batch_ls(reg)
    if method == "rls":
        return fit_rls(reg, settings.gamma, settings.z0)
    if method == "apsa":
        return fit_apsa(reg, settings.mu, settings.chi, settings.order, settings.passes,
                        settings.decay, settings.average_last)
    raise ValueError(f"unknown baseline {method!r}: one of {BASELINE_METHODS}")


def identify_baseline(window, config, method: str, settings=None):
    """``identify``-like entry point: an :class:`~payload_id.identification.Estimate` from the
    baseline ``method`` ("rls", "apsa", "batch_ls") with ``settings`` (default: tuned).

    The status is not judged from the covariance (``Estimate.flag_uncertainty``), unlike the
    paper, modal and ML methods: the equation-error covariance of batch LS and RLS ignores the
    noisy regressors and the filtered residual's colour. Checked on four Monte Carlo windows at
    20 % noise (full states and strain gauges, seeds 0 and 1): the batch-LS mass SD was 0.22-1.15
    kg (relative SD <= 1.2 %, far below the 5 % WARN threshold) while the mass error was 0.5-4.9
    kg, 1.4-15x the SD; a status from it would vouch for estimates it cannot judge. APSA has
    none. The window checks and the physical-payload check apply."""
    from payload_id.identification.estimate import ERROR, Estimate
    from payload_id.identification.pipeline import check_window

    t0 = time.perf_counter()
    if settings is None:
        settings = default_settings(method, config.sensors)
    est = Estimate(method=method)
    dt = check_window(window, config, est, observer=False)
    if dt is None:
        return est
    try:
        reg = build_regression(window, config.plant, config.sensors, settings.regression)
        fit = fit_baseline(method, reg, settings)
    except (RegressionError, np.linalg.LinAlgError, ValueError) as exc:
        est.flag(ERROR, f"{method} regression failed: {exc}")
        return est
    q = est.quality
    q["residual_rms"] = fit.residual_rms
    q["regression_samples"] = float(reg.n_samples)
    q["cutoff_hz"] = float(settings.regression.cutoff_hz or math.nan)
    th = fit.theta
    if not est.set_payload(th[0], th[1], fit.covariance):
        return est
    q["seconds"] = time.perf_counter() - t0
    return est


# --------------------------------------------------------------------------------------------
# tuning
# --------------------------------------------------------------------------------------------
#: Seeds used for tuning; the evaluation (montecarlo, reproduce) never uses seeds >= 10**6.
TUNING_SEEDS = tuple(range(10**6, 10**6 + 20))

#: Default grids of :func:`tune` (per method: the regression grid x the method's own grid).
TUNING_GRID = {
    "regression": {"cutoff_hz": (0.25, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 5.0),
                   "filter_order": (1, 2, 4, 6),
                   "differentiator": ("auto", "position", "mixed")},
    "batch_ls": {},
    "rls": {"gamma": (0.99, 0.995, 0.998, 0.999, 0.9995, 0.9998, 1.0)},
    "apsa": {"mu": (0.003, 0.01, 0.03, 0.1), "order": (1, 8, 32), "passes": (5, 10, 20),
             "decay": (0.5, 0.7), "chi": (1e-3,)},
}


def _grid(spec: Mapping[str, Sequence]) -> list[dict]:
    out = [{}]
    for k, vals in spec.items():
        out = [dict(o, **{k: v}) for o in out for v in vals]
    return out


class _Scorer:
    """The tuning criterion of ``method`` on fixed noisy ``windows`` with known ``truth``:
    mean over m_e and J_e of MAD / truth (Eq. 57), inf when any window fails. Regressions are
    built once per regression setting, scores cached per settings."""

    def __init__(self, method: str, windows: Iterable, config, truth: Sequence[float]):
        self.method, self.config = method, config
        self.windows = list(windows)
        self.truth = np.asarray(truth, float)
        self.regs: dict[RegressionSettings, list[Regression]] = {}
        self.scores: dict[str, tuple] = {}
        self.per_window: dict[str, np.ndarray] = {}  # settings -> (n,) mean |error| / truth

    def __call__(self, settings) -> tuple:
        """(settings, MAD m_e, MAD J_e, score); the score is the mean over the windows of
        :meth:`window_scores`."""
        key = repr(settings)
        if key in self.scores:
            return self.scores[key]
        r = settings.regression
        try:
            if r not in self.regs:
                self.regs[r] = [build_regression(w, self.config.plant, self.config.sensors, r)
                                for w in self.windows]
            th = np.array([fit_baseline(self.method, g, settings).theta for g in self.regs[r]])
        except (RegressionError, ValueError, np.linalg.LinAlgError):
            th = np.full((len(self.windows), 2), np.nan)
        mad = np.mean(np.abs(th - self.truth), axis=0)
        score = float(np.mean(mad / self.truth)) if np.all(np.isfinite(mad)) else math.inf
        self.scores[key] = (settings, float(mad[0]), float(mad[1]), score)
        self.per_window[key] = np.mean(np.abs(th - self.truth) / self.truth, axis=1)
        return self.scores[key]

    def gain_z(self, here, there) -> float:
        """Paired test of moving from settings ``here`` to ``there`` on the same windows: the mean
        per-window gain of the criterion over its standard error (inf: a gain on every window
        alike, or ``here`` failing where ``there`` does not; -inf: no gain)."""
        d = self.per_window[repr(here)] - self.per_window[repr(there)]
        if not np.all(np.isfinite(d)):
            ok = np.all(np.isfinite(self.per_window[repr(there)]))
            return math.inf if ok else -math.inf
        mean = float(np.mean(d))
        if not mean > 0:
            return -math.inf
        se = float(np.std(d, ddof=1) / math.sqrt(d.size)) if d.size > 1 else 0.0
        return mean / se if se > 0 else math.inf

    def result(self, best: tuple, **extra: Any) -> dict[str, Any]:
        table = [(settings_to_dict(v[0]), v[1], v[2], v[3]) for v in self.scores.values()]
        return {"settings": settings_to_dict(best[0]), "mad": [best[1], best[2]],
                "score": best[3], "evaluated": len(self.scores), "table": table, **extra}


def _with(settings, name: str, value: Any):
    """``settings`` with one field replaced: a RegressionSettings field or the method's own."""
    if name in RegressionSettings.__dataclass_fields__:
        return replace(settings, regression=replace(settings.regression, **{name: value}))
    return replace(settings, **{name: value})


def tune(method: str, windows: Iterable, config, truth: Sequence[float],
         grid: Mapping[str, Mapping[str, Sequence]] | None = None, rounds: int = 2,
         start=None) -> dict[str, Any]:
    """Grid search of ``method``'s settings on ``windows`` (noisy copies of one scenario with
    known ``truth``). Criterion: the mean over m_e and J_e of MAD / truth (Eq. 57).

    Coordinate descent over the two groups of ``grid`` (default :data:`TUNING_GRID`): the
    regression settings (filter cutoff, order, differentiator) with the method's parameters
    fixed, then the method's parameters with the best regression, ``rounds`` times, from
    ``start`` (default: the settings class defaults). Regressions are built once per regression
    setting. Returns {"settings": dict, "mad": [kg, kg m^2], "score", "evaluated": n, "table":
    [(settings dict, mad_m, mad_j, score)]}.
    """
    grid = dict(TUNING_GRID if grid is None else grid)
    evaluate = _Scorer(method, windows, config, truth)
    best = evaluate(start if start is not None else SETTINGS_TYPES[method]())
    reg_grid = _grid(grid.get("regression", {}))
    own_grid = _grid(grid.get(method, {}))
    for _ in range(max(int(rounds), 1)):
        before = best[0]
        for rs in reg_grid:
            got = evaluate(replace(best[0], regression=replace(best[0].regression, **rs)))
            if got[3] < best[3]:
                best = got
        for ms in own_grid:
            got = evaluate(replace(best[0], **ms))
            if got[3] < best[3]:
                best = got
        if best[0] == before:
            break
    return evaluate.result(best)


#: Axes of :func:`refine` for APSA: wider than :data:`TUNING_GRID` (whose product would cost
#: hours), searched one parameter at a time from the grid's optimum.
APSA_REFINE_AXES: dict[str, tuple] = {
    "mu": (0.001, 0.002, 0.003, 0.005, 0.01, 0.02, 0.03, 0.1),
    "order": (1, 2, 4, 8, 16, 32, 64, 128),
    "passes": (5, 10, 20, 40, 80),
    "decay": (0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
    "cutoff_hz": (0.25, 0.35, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0),
    "filter_order": (1, 2, 4, 6),
    "differentiator": ("auto", "position", "mixed"),
}


def refine(method: str, windows: Iterable, config, truth: Sequence[float], start,
           axes: Mapping[str, Sequence], rounds: int = 3, min_z: float = 2.0
           ) -> dict[str, Any]:
    """One parameter at a time: for each of ``axes`` (a settings field, regression or the
    method's own -> the values to try) find the best value with the others fixed, and move there
    only if the gain is significant on the tuning windows: the mean per-window gain of the
    criterion at least ``min_z`` standard errors (paired, same windows; 0 = any gain). Gains
    below that are the seeds' noise, and moving on them fits the tuning seeds, not the method.
    Repeat until a round changes nothing (at most ``rounds``). Same criterion and return value
    as :func:`tune`, plus "edges": {parameter: {"best": value, "z": gain z of the best value over
    the chosen one, "scores": {value: score}}} for every axis whose best value, around the final
    settings, is its first or last (a wider axis might help; the natural bounds ``order`` 1,
    ``filter_order`` 1 and ``decay`` 1 do not count)."""
    evaluate = _Scorer(method, windows, config, truth)
    best = evaluate(start)
    for _ in range(max(int(rounds), 1)):
        before = best[0]
        for name, values in axes.items():
            here = best
            cand = min((evaluate(_with(here[0], name, v)) for v in values), key=lambda g: g[3])
            if cand[3] < here[3] and evaluate.gain_z(here[0], cand[0]) > min_z:
                best = cand
        if best[0] == before:
            break
    natural = {"order": 1, "decay": 1.0, "filter_order": 1}
    edges = {}
    for name, values in axes.items():
        if len(values) < 2 or isinstance(values[0], str):
            continue
        scores = {v: evaluate(_with(best[0], name, v)) for v in values}
        top = min(values, key=lambda v: scores[v][3])
        if top in (values[0], values[-1]) and natural.get(name) != top:
            edges[name] = {"best": top, "z": evaluate.gain_z(best[0], scores[top][0])
                           if scores[top][0] != best[0] else 0.0,
                           "scores": {v: g[3] for v, g in scores.items()}}
    return evaluate.result(best, edges=edges)


def _reg(cutoff_hz: float, filter_order: int, differentiator: str) -> dict[str, Any]:
    """A regression settings dict (the fields not tuned at their defaults)."""
    return settings_to_dict(RegressionSettings(cutoff_hz=cutoff_hz, filter_order=filter_order,
                                               differentiator=differentiator))


def _tuned_set(scenario: str, regs: Mapping[str, tuple], own: Mapping[str, Mapping[str, Any]],
               mad: Mapping[str, list], score: Mapping[str, float],
               score_rest: Mapping[str, float]) -> dict[str, Any]:
    """One sensor set's entry of :data:`TUNED`: regs[method] = (cutoff_hz, filter_order,
    differentiator), own[method] = the method's own parameters (settings class defaults for the
    rest)."""
    settings = {}
    for m in BASELINE_METHODS:
        kind = SETTINGS_TYPES[m]
        d = settings_to_dict(kind(**own.get(m, {})))
        d["regression"] = _reg(*regs[m])
        settings[m] = d
    return {"scenario": scenario, "seeds": [TUNING_SEEDS[0], TUNING_SEEDS[-1]],
            "settings": settings, "mad": dict(mad), "score": dict(score),
            "score_rest": dict(score_rest)}


#: Tuned settings: ``tune()`` on :data:`TUNING_SEEDS` (20 noisy windows per sensor set, 5 %
#: noise, paper scenario, 2 rounds, ``initial_state="estimate"``), run on 2026-12-14: batch LS
#: and RLS on :data:`TUNING_GRID`; APSA on TUNING_GRID's own grid with a reduced regression grid
#: (cutoff 0.5-2 Hz, orders 2 and 4, differentiators auto / mixed) from its previous optimum,
#: then :func:`refine` on :data:`APSA_REFINE_AXES` (min_z 2): no move was significant, both
#: optima stayed. Full set: every axis' best value is interior. Strain set: mu and passes are
#: best at an axis end (0.001: score 0.6763 % vs 0.6774 %, z 1.1; 80 passes = 40: 0.6764 %,
#: z 0.6), flat within 0.2 %, so a wider axis cannot matter. (The best single move, cutoff
#: 0.5 -> 0.35 Hz, lowers the score by 1.1 % at z 0.3: the tuning seeds' noise.)
#: "mad" is the MAD [kg, kg m^2] on the tuning seeds, "score" the criterion (mean MAD / truth),
#: "score_rest" the criterion of the same settings with ``initial_state="rest"`` (valid here only
#: because the paper's window starts at rest).
TUNED: dict[str, dict[str, Any]] = {
    "full": _tuned_set(
        "paper_full (all six states), 5 % noise",
        regs={"batch_ls": (1.0, 2, "auto"), "rls": (1.25, 2, "auto"), "apsa": (0.75, 2, "mixed")},
        own={"rls": {"gamma": 0.9995, "z0": 1e6},
             "apsa": {"mu": 0.01, "chi": 1e-3, "order": 32, "passes": 10, "decay": 0.5}},
        mad={"batch_ls": [0.3939, 0.4439], "rls": [0.4012, 0.3912], "apsa": [0.4228, 0.4879]},
        score={"batch_ls": 0.003079, "rls": 0.002984, "apsa": 0.003334},
        score_rest={"batch_ls": 0.002912, "rls": 0.002787, "apsa": 0.003380}),
    "strain": _tuned_set(
        "paper_strain (encoder + gyro + gauges at 0.1 / 0.4 / 0.7 m), 5 % noise",
        regs={"batch_ls": (1.25, 2, "mixed"), "rls": (1.25, 2, "mixed"), "apsa": (0.5, 2, "mixed")},
        own={"rls": {"gamma": 1.0, "z0": 1e6},
             "apsa": {"mu": 0.003, "chi": 1e-3, "order": 1, "passes": 20, "decay": 0.7}},
        mad={"batch_ls": [0.5571, 1.5453], "rls": [0.5571, 1.5453], "apsa": [0.6850, 1.3396]},
        score={"batch_ls": 0.006649, "rls": 0.006649, "apsa": 0.006774},
        score_rest={"batch_ls": 0.006248, "rls": 0.006248, "apsa": 0.005781}),
}
