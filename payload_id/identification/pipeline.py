"""One entry point for the whole chain: ``identify(window, config) -> Estimate``.

method="paper": the chain exactly as the paper writes it: OKID (Eq. 20-29) -> ERA (Eq. 30-36)
-> modes (Eq. 38-43, with psi from the known sensor model) -> payload least squares over all
non-zero modes with the complex lambda^2 (Eq. 47-54). No filtering, no weighting.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Any, Mapping, Sequence

import numpy as np

from payload_id.identification.era import EraResult, era, select_order
from payload_id.identification.estimate import ERROR, OK, WARN, Estimate, IdentificationError, chi2_limit
from payload_id.identification.modal import extract_modes
from payload_id.identification.okid import OkidResult, okid
from payload_id.identification.payload import (MODE_AGREEMENT_FLOOR, mode_consistency,
                                               payload_equations, solve_payload)
from payload_id.model.manipulator import ManipulatorModel, cached_model
from payload_id.model.parameters import PlantParameters
from payload_id.model.sensors import SensorSet

METHODS = ("paper", "modal", "ml", "frequency")
# modal: identification/robust.py, ml: identification/refine.py, frequency: identification/frequency.py


@dataclass(frozen=True)
class Window:
    """A record to identify: t [s] (K,), tau [N m] (K,), y (m, K) in the order of ``channels``.

    Outputs are deviations from the working point (dtheta, not theta): see
    :meth:`from_channels`, which subtracts ``theta_offset`` from the encoder channel.
    """

    t: np.ndarray
    tau: np.ndarray
    y: np.ndarray
    channels: tuple[str, ...]

    @classmethod
    def from_channels(cls, t: Sequence[float], tau: Sequence[float],
                      channels: Mapping[str, Sequence[float]], sensors: SensorSet,
                      theta_offset: float = 0.0) -> "Window":
        """Build from named arrays (e.g. an .npz); raises naming missing/extra channels."""
        missing = [n for n in sensors.names if n not in channels]
        if missing:
            raise IdentificationError(
                f"data has no channel(s) {missing}; the sensor configuration expects "
                f"{list(sensors.names)}, the data has {sorted(channels)}")
        rows = []
        for c in sensors.channels:
            v = np.asarray(channels[c.name], dtype=float)
            if c.kind == "encoder":
                v = v - theta_offset
            rows.append(v)
        t, tau = np.asarray(t, dtype=float), np.asarray(tau, dtype=float)
        flat = [f"{n} {a.shape}" for n, a in (("t", t), ("tau", tau), *zip(sensors.names, rows))
                if a.ndim != 1]
        if flat:
            raise IdentificationError(f"t, tau and each channel must be one column of samples "
                                      f"(shape (K,)): {', '.join(flat)}")
        lengths = {len(r) for r in rows} | {len(tau), len(t)}
        if len(lengths) != 1:
            raise IdentificationError(
                f"t, tau and the channels have different lengths: t={len(t)}, tau={len(tau)}, "
                + ", ".join(f"{n}={len(r)}" for n, r in zip(sensors.names, rows)))
        return cls(np.asarray(t, dtype=float), np.asarray(tau, dtype=float), np.vstack(rows),
                   sensors.names)

    def __post_init__(self) -> None:
        # lists, ints and float32 become float64 arrays (what every method computes in);
        # complex arrays are kept for check_window to name, anything else is named here
        for name in ("t", "tau", "y"):
            try:
                a = np.asarray(getattr(self, name))
            except ValueError as exc:  # ragged nested lists (numpy >= 1.24)
                raise IdentificationError(f"window {name} is not an array of samples: "
                                          f"{exc}") from None
            if a.dtype.kind not in "biufc":
                raise IdentificationError(f"window {name} is not numeric (dtype {a.dtype}): "
                                          "samples must be real numbers")
            if a.dtype.kind != "c" and a.dtype != np.float64:
                a = a.astype(np.float64)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "channels", tuple(self.channels))

    @property
    def n_samples(self) -> int:
        return int(self.t.size)


#: residual-to-signal ratio below which a fit is exact (noise-free data) and the statistical
#: tests on its residual (misfit, whiteness, outliers) have nothing to measure against; the
#: ``mismatch_floor`` option overrides it
MISMATCH_FLOOR = 1e-5


class ConfigFieldError(ValueError):
    """An :class:`IdentifierConfig` field out of its range; ``field`` names it (the node
    reports it as the parameter ``identification.<field>``)."""

    def __init__(self, field_name: str, message: str):
        super().__init__(message)
        self.field = field_name


#: the method options ``IdentifierConfig.options`` may set (each read where its method runs,
#: defaults in docs/accuracy.md); any other name is refused, a typo must not leave a default
OPTIONS = frozenset({
    "mismatch_floor",                                               # every method, here
    "modal_frequency_terms", "modal_mode", "max_misfit_z",          # modal (robust.py)
    "max_frequency_gap_sd",                                         # modal and frequency
    "initial_state", "max_shift_sd", "whiteness_alpha", "whiteness_lags",   # ml (refine.py)
    "frequency_subspace_rows"})                                     # frequency (frequency.py)


@dataclass(frozen=True)
class IdentifierConfig:
    """Prior knowledge and settings of the identifier.

    plant: the link (L, rho, E, I, n_modes, coefficients); its payload fields are not used to
    identify. nominal_payload: (kg, kg m^2), the payload expected, None = the plant's payload
    fields; it only sets the slowest flexible mode that the window checks compare with
    (:func:`note_short_window`, the Nyquist check of :func:`check_window`).
    observer_order: OKID p; None = the smallest p with p m >= 2N (deadbeat observer possible),
    which keeps the observer least squares unique for the paper's single-sinusoid input. era_alpha/era_beta: Hankel block rows/columns. order: ERA model
    order, None = the largest singular-value gap (checked against the model's 2N).
    rigid_frequency: modes below this [rad/s] are the rigid rotation. max_relative_sd: above
    this relative SD the estimate is WARN. max_frequency_mismatch: WARN when the model with the
    estimated payload misses an identified frequency by more than this fraction (the residual
    covariance of the paper's least squares underestimates its error under noise; this check
    catches most wrong estimates).
    """

    plant: PlantParameters
    sensors: SensorSet
    method: str = "paper"
    observer_order: int | None = None
    era_alpha: int = 40
    era_beta: int = 40
    order: int | None = None
    rigid_frequency: float = 2.0
    max_relative_sd: float = 0.05
    min_mpc: float = 0.9
    max_frequency_mismatch: float = 1e-3
    options: Mapping[str, Any] = field(default_factory=dict)
    nominal_payload: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.plant, PlantParameters):
            raise ValueError(f"plant must be a PlantParameters, got {type(self.plant).__name__}")
        if not isinstance(self.sensors, SensorSet):
            raise ValueError(f"sensors must be a SensorSet (e.g. full_state_sensors(2), "
                             f"SensorSet(channels)), got {type(self.sensors).__name__}")
        if self.method not in METHODS:
            raise ValueError(f"method {self.method!r} is not one of {METHODS}")
        for name, high in (("rigid_frequency", math.inf), ("max_relative_sd", math.inf),
                           ("min_mpc", 1.0), ("max_frequency_mismatch", math.inf)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                    or not 0.0 <= v <= high or (high == math.inf and not math.isfinite(v)):
                raise ConfigFieldError(name, f"{name} must be a number in [0, {high:g}"
                                       f"{')' if high == math.inf else ']'}, got {v!r}")
        if self.nominal_payload is not None:
            pm = tuple(self.nominal_payload)
            if len(pm) != 2 or not all(isinstance(x, (int, float, np.integer, np.floating))
                                       and not isinstance(x, bool) and math.isfinite(x)
                                       and x >= 0 for x in pm):
                raise ConfigFieldError("nominal_payload", "nominal_payload must be (mass [kg], "
                                       f"inertia [kg m^2]), finite and >= 0, got {pm!r}")
            object.__setattr__(self, "nominal_payload", (float(pm[0]), float(pm[1])))
        if not isinstance(self.options, Mapping):
            raise ValueError(f"options must be a mapping, got {type(self.options).__name__}")
        unknown = sorted(set(self.options) - OPTIONS)
        if unknown:
            import difflib

            hints = [f"{k!r}" + (f" (did you mean {close[0]!r}?)" if close else "")
                     for k in unknown
                     for close in [difflib.get_close_matches(str(k), sorted(OPTIONS), 1)]]
            raise ValueError(f"unknown option(s) {', '.join(hints)}; the options are "
                             f"{sorted(OPTIONS)} (docs/accuracy.md)")
        for name in ("observer_order", "era_alpha", "era_beta"):
            v = getattr(self, name)
            if v is None and name == "observer_order":
                continue
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        if self.order is not None and self.order < 1:
            raise ValueError(f"order must be >= 1 or None, got {self.order}")
        self.sensors.validate_for(cached_model(self.plant))

    @property
    def model(self) -> ManipulatorModel:
        """The plant's :class:`ManipulatorModel`, shared by every config with equal ``plant``
        (building one evaluates the mode-shape integrals; the model is read-only)."""
        return cached_model(self.plant)

    @property
    def prior_payload(self) -> tuple[float, float]:
        """(m_e [kg], J_e [kg m^2]) the window checks assume: ``nominal_payload``, or the
        plant's payload fields."""
        if self.nominal_payload is not None:
            return self.nominal_payload
        return float(self.plant.payload_mass), float(self.plant.payload_inertia)

    @property
    def expected_order(self) -> int:
        return 2 * (1 + self.plant.n_modes)

    @property
    def observer_order_used(self) -> int:
        if self.observer_order is not None:
            return self.observer_order
        return max(1, -(-self.expected_order // len(self.sensors)))

    @property
    def direct_feedthrough(self) -> bool:
        """D != 0 only with accelerometers (D = Ca M0^-1 L)."""
        return any(c.kind == "acceleration" for c in self.sensors.channels)

    @property
    def mismatch_floor(self) -> float:
        """The ``mismatch_floor`` option, default :data:`MISMATCH_FLOOR`."""
        return float(self.options.get("mismatch_floor", MISMATCH_FLOOR))

    def residual_tests_apply(self, noise_rel: float) -> bool:
        """Whether the statistical tests on a fit's residual (misfit, whiteness, outliers) have
        anything to measure: its residual-to-signal ratio ``noise_rel`` (as
        :meth:`Estimate.record_noise` returns it) is above :attr:`mismatch_floor`; below it
        the fit is exact up to the model's numerical floor (noise-free data)."""
        return noise_rel > self.mismatch_floor

    def replace(self, **changes: Any) -> "IdentifierConfig":
        return replace(self, **changes)


#: a channel is saturated when it sits at its extreme value (its maximum or its minimum,
#: exactly) for at least this many consecutive samples and this fraction of the window: a
#: clipped sensor plateaus, a continuous signal touches its extreme at a single sample (an
#: encoder quantised to 1e-5 rad stays within one count of a 0.1 rad peak for about 8 samples
#: at 1 kHz, below the limit).
SATURATION_MIN_SAMPLES = 20
SATURATION_FRACTION = 0.005


def saturation(row: np.ndarray, at_least: int = 1,
               extremes: tuple[float, float] | None = None) -> tuple[int, float]:
    """(longest run of consecutive samples exactly at the row's maximum or minimum, that value);
    (0, nan) when fewer than ``at_least`` samples sit at either extreme (the cheap common case).
    ``extremes``: the row's (max, min) when already known."""
    best, value = 0, math.nan
    for v in (extremes if extremes is not None else (row.max(), row.min())):
        hit = row == v
        if np.count_nonzero(hit) < at_least:
            continue
        at = np.concatenate(([False], hit, [False]))
        edges = np.flatnonzero(np.diff(at.astype(np.int8)))
        runs = edges[1::2] - edges[::2]
        n = int(runs.max()) if runs.size else 0
        if n > best:
            best, value = n, float(v)
    return best, value


#: largest deviation of a stamp step from the sample interval, as a fraction of it, that is
#: clock jitter and not a gap: every method uses the mean interval only (samples are taken as
#: uniform), a lost sample is a step of 2 intervals, and a driver's stamps jitter by
#: microseconds (0.3 us of jitter had made every window an ERROR at the old 1e-3)
STAMP_STEP_TOLERANCE = 0.05


def sample_interval(t: np.ndarray) -> float:
    """The sample interval [s] of uniformly stamped samples ``t`` (K >= 2): the span over
    K - 1. Not the median of the steps: epoch stamps (t ~ 1.7e9 s) hold each step only to
    2.4e-7 s, so the steps alternate between two rounded values and their median is off by
    up to 1e-4 relative, which biases every frequency and so the payload."""
    return float((t[-1] - t[0]) / (t.size - 1))


def _first_bad(row: np.ndarray, t: np.ndarray) -> str:
    k = int(np.flatnonzero(~np.isfinite(row))[0])
    return f"first at sample {k}" + (f", t = {t[k]:.6g} s" if np.isfinite(t[k]) else "")


def record_span(window: Window, est: Estimate) -> None:
    """Write the window's sample count and time span into ``est`` (every method reports them,
    whatever the outcome)."""
    est.n_samples = window.n_samples
    if window.n_samples:
        est.t_start, est.t_end = float(window.t[0]), float(window.t[-1])


#: check_window refuses a sample interval whose Nyquist frequency is below the slowest flexible
#: mode at the prior payload divided by this (a payload up to 16x heavier, whose frequency is
#: about 4x lower, is still allowed): stamps in ms or sample counts read as seconds
NYQUIST_PAYLOAD_MARGIN = 4.0


def check_window(window: Window, config: IdentifierConfig, est: Estimate,
                 observer: bool = True) -> float | None:
    """Validate a window; flags ``est`` and returns None when it cannot be identified, else dt.

    ``observer``: the sample count and the torque's persistency of excitation are checked for
    the OKID regressor of ``config.observer_order_used`` (the paper chain). The methods without
    an OKID observer (modal, ml, the baselines) pass False: both are checked as for observer
    order 1, i.e. the torque need only be non-zero (and not a pure exponential when the sensors
    have direct feedthrough), and the window must hold the ERA's alpha + beta + 2 samples."""
    if tuple(window.channels) != tuple(config.sensors.names):
        raise IdentificationError(
            f"window channels {list(window.channels)} do not match the configured sensors "
            f"{list(config.sensors.names)} (names and order must agree)")
    complex_parts = [n for n, a in (("t", window.t), ("tau", window.tau), ("y", window.y))
                     if np.iscomplexobj(a)]
    if complex_parts:
        raise IdentificationError(f"window {', '.join(complex_parts)} hold(s) complex values: "
                                  "samples must be real")
    if window.y.ndim != 2 or window.y.shape != (len(config.sensors), window.n_samples) \
            or window.tau.shape != (window.n_samples,) or window.t.ndim != 1:
        raise IdentificationError(
            f"window shapes do not agree: t {window.t.shape}, tau {window.tau.shape}, "
            f"y {window.y.shape} (expected ({len(config.sensors)}, {window.n_samples}))")
    K = window.n_samples
    record_span(window, est)
    bad = ~np.isfinite(window.y)
    bad_tau, bad_t = ~np.isfinite(window.tau), ~np.isfinite(window.t)
    if bad.any() or bad_tau.any() or bad_t.any():
        where = [f"{config.sensors.names[i]} ({int(bad[i].sum())}, "
                 f"{_first_bad(window.y[i], window.t)})" for i in np.flatnonzero(bad.any(axis=1))]
        for name, row, mask in (("tau", window.tau, bad_tau), ("t", window.t, bad_t)):
            if mask.any():
                where.append(f"{name} ({int(mask.sum())}, {_first_bad(row, window.t)})")
        est.flag(ERROR, f"non-finite samples (NaN/inf): {int(bad.sum() + bad_tau.sum() + bad_t.sum())}"
                 f" value(s) in " + "; ".join(where))
        return None
    p = config.observer_order_used if observer else 1
    need_okid = p + 1 + (1 + p * (1 + len(config.sensors)))
    need_era = config.era_alpha + config.era_beta + 2
    need = max(need_okid, need_era)
    if K < need:
        why = (f"era_alpha + era_beta + 2 = {config.era_alpha} + {config.era_beta} + 2"
               + ("" if observer else f" (the shortest window of every method, also of "
                  f"'{est.method}')")
               if need_era >= need_okid else
               f"observer order {p} with {len(config.sensors)} outputs")
        est.flag(ERROR, f"too few samples: {K} < {need} needed for {why}")
        return None
    dts = np.diff(window.t)
    dt = sample_interval(window.t)
    if not dt > 0:
        est.flag(ERROR, f"the stamps do not increase: t runs from {window.t[0]:.9g} to "
                 f"{window.t[-1]:.9g} s (reversed or constant time column?)")
        return None
    slowest = slowest_flexible_frequency(config)
    if slowest > 0 and math.pi / dt < slowest / NYQUIST_PAYLOAD_MARGIN:
        est.flag(ERROR, f"sample interval {dt:.6g} s: its Nyquist frequency {math.pi / dt:.4g} "
                 f"rad/s is far below the slowest flexible mode ({slowest:.4g} rad/s with the "
                 "prior payload), so no flexible mode can be identified: are the stamps in "
                 "seconds (not ms or sample counts)?")
        return None
    jitter = float(np.max(np.abs(dts - dt))) / dt
    est.quality["stamp_jitter"] = jitter
    if jitter > STAMP_STEP_TOLERANCE:
        k = int(np.argmax(np.abs(dts - dt)))
        est.flag(ERROR, f"samples are not uniformly spaced: dt from {dts.min():.6g} to "
                 f"{dts.max():.6g} s, mean {dt:.6g} s; worst step {dts[k]:.6g} s after sample "
                 f"{k} (t = {window.t[k]:.9g} s): gaps or out-of-order stamps")
        return None
    with np.errstate(over="ignore"):
        tau_rms = float(np.sqrt(np.mean(window.tau**2)))
        y_power = np.mean(window.y**2, axis=1)
    if tau_rms == 0.0:
        est.flag(ERROR, "no excitation: the torque is zero over the whole window")
        return None
    huge = (["tau"] if not math.isfinite(tau_rms) else []) + \
        [n for n, p in zip(config.sensors.names, y_power) if not math.isfinite(p)]
    if huge:
        est.flag(ERROR, f"values so large that their squares overflow in {huge} (|tau| up to "
                 f"{float(np.max(np.abs(window.tau))):.3g} N m): wrong units or a corrupt record?")
        return None
    y_max, y_min = window.y.max(axis=1), window.y.min(axis=1)
    dead = [n for n, hi, lo in zip(config.sensors.names, y_max, y_min) if hi == lo]
    if dead:
        est.flag(ERROR, f"dead (constant) channel(s) {dead}")
        return None
    # the torque is not checked: a commanded input may be piecewise constant (PRBS, steps)
    limit = max(SATURATION_MIN_SAMPLES, int(math.ceil(SATURATION_FRACTION * K)))
    runs = (saturation(row, limit, (hi, lo)) for row, hi, lo in zip(window.y, y_max, y_min))
    clipped = [f"{n} ({k} samples at {v:.6g})" for n, (k, v) in zip(config.sensors.names, runs)
               if k >= limit]
    if clipped:
        est.flag(ERROR, "saturated (clipped) channel(s): " + ", ".join(clipped)
                 + "; the model is linear in the measurements, a clipped record biases it")
        return None
    est.quality["tau_rms"] = tau_rms
    # persistency of excitation: the input lags that enter the observer regressor must be
    # linearly independent, or the least squares has a null space (wrong Markov parameters)
    lags = p + (1 if config.direct_feedthrough else 0)
    u_rows = np.vstack([window.tau[lags - 1 - i: K - i] for i in range(lags)])
    sv = np.linalg.svd(u_rows, compute_uv=False)
    pe = float(sv[-1] / sv[0])
    est.quality["input_persistency"] = pe
    if pe < 1e-8:
        est.flag(ERROR, f"the torque is not persistently exciting of order {lags} "
                 f"(input-lag singular value ratio {pe:.2g}): "
                 + ("lower the observer order or use a richer excitation" if observer
                    else "use a richer excitation"))
        return None
    return dt


def choose_order(markov: np.ndarray, config: IdentifierConfig, est: Estimate,
                 singular_values: np.ndarray | None = None) -> int:
    """The model's 2N when the singular values support it (s_2N / s_2N+1 >= 10), else the
    largest gap, flagged. ``singular_values``: those of H(0) when already computed (ERA passes
    its own, so the Hankel SVD is done once)."""
    if singular_values is None:
        from payload_id.identification.era import hankel

        s = np.linalg.svd(hankel(markov, config.era_alpha, config.era_beta), compute_uv=False)
    else:
        s = np.asarray(singular_values, dtype=float)
    n = config.expected_order
    if n < len(s):
        gap = s[n - 1] / max(s[n], s[0] * 1e-300)
        if gap >= 10.0:
            return n
    best = select_order(s, max_order=min(len(s) - 1, max(2 * n, 12)))
    est.flag(WARN, f"the singular values do not support the model order {n} "
             f"(s_{n}/s_{n + 1} = {s[n - 1] / s[n]:.3g}); using the largest gap, order {best}")
    return best


def unit_rms(tau: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """(u (1, K), ys (m, K), u_scale, y_scale (m,)): the torque and every channel divided by
    its RMS over the window (strain ~1e-5 beside theta ~1e-1), as every realization here sees
    the data. The RMS must be > 0 (``check_window`` rejects dead channels and zero torque)."""
    y_scale = np.sqrt(np.mean(y**2, axis=1))
    u_scale = float(np.sqrt(np.mean(tau**2)))
    return tau[None, :] / u_scale, y / y_scale[:, None], u_scale, y_scale


@dataclass(frozen=True)
class PaperRealization:
    """OKID (Eq. 20-29) and ERA (Eq. 30-36) of the paper chain on a window: the scaled data
    they saw (torque and every channel divided by its RMS, ``u`` (1, K), ``ys`` (m, K)), the
    scales, the observer identification and the realization (in scaled units: C times
    ``y_scale`` is the physical output matrix)."""

    u: np.ndarray
    ys: np.ndarray
    u_scale: float
    y_scale: np.ndarray
    okid: OkidResult
    era: EraResult


def realize(window: Window, config: IdentifierConfig, est: Estimate) -> PaperRealization | None:
    """The paper chain up to the realization, on a window ``check_window`` accepted: scale every
    channel to unit RMS (strain ~1e-5 beside theta ~1e-1) for the least squares, OKID with the
    config's observer order, ERA with alpha x beta blocks and ``config.order``, or when that is
    None the order from :func:`choose_order` (on ERA's own Hankel SVD). Flags ``est`` (ERROR)
    and returns None when OKID or ERA fails."""
    u, ys, u_scale, y_scale = unit_rms(window.tau, window.y)
    n_markov = config.era_alpha + config.era_beta + 2
    try:
        ok = okid(u, ys, config.observer_order_used, n_markov,
                  direct_feedthrough=config.direct_feedthrough)
    except (ValueError, np.linalg.LinAlgError) as exc:
        est.flag(ERROR, f"OKID failed: {exc}")
        return None
    est.quality["okid_fit"] = ok.fit
    try:
        real = era(ok.markov, config.era_alpha, config.era_beta,
                   order=config.order or (lambda sv: choose_order(ok.markov, config, est, sv)))
    except (ValueError, np.linalg.LinAlgError) as exc:
        est.flag(ERROR, f"ERA failed: {exc}")
        return None
    return PaperRealization(u, ys, u_scale, y_scale, ok, real)


@functools.lru_cache(maxsize=64)
def _slowest_flexible(plant: PlantParameters, mass: float, inertia: float,
                      rigid_frequency: float) -> float:
    omega = cached_model(plant).natural_frequencies_at(mass, inertia)
    flexible = [float(w) for w in omega if w > rigid_frequency]
    return min(flexible) if flexible else 0.0


def slowest_flexible_frequency(config: IdentifierConfig) -> float:
    """omega_2 [rad/s], the lowest flexible mode of the configured link carrying the prior
    payload (:attr:`IdentifierConfig.prior_payload`); 0 when the plant has no flexible mode.
    Cached: :func:`check_window` asks for it on every window."""
    return _slowest_flexible(config.plant, *config.prior_payload, float(config.rigid_frequency))


def slowest_period(config: IdentifierConfig) -> float:
    """2 pi / :func:`slowest_flexible_frequency` [s] (0 without a flexible mode): the shortest
    window that resolves every mode, as the identifier node checks its ``window`` at start."""
    omega = slowest_flexible_frequency(config)
    return 2.0 * math.pi / omega if omega > 0 else 0.0


def note_short_window(window: Window, config: IdentifierConfig, est: Estimate) -> None:
    """When ``est`` is not OK and the window lasts less than one period of the slowest
    flexible mode (at :attr:`IdentifierConfig.prior_payload`), say so beside the other
    reasons, at the estimate's own status: under noise such a window cannot resolve that
    mode, and the method's own reason ("mode not seen above the noise", "no positive
    payload", "uninformative") does not name the cause. Noise-free, shorter windows can
    still identify exactly, so the length alone is never an error. Also stores the window's
    length in those periods as ``quality["window_periods"]``."""
    K = window.n_samples
    if est.status == OK or K < 2 or window.t.shape != (K,):
        return
    first, last = float(window.t[0]), float(window.t[-1])
    if not (math.isfinite(first) and math.isfinite(last) and last > first):
        return
    length = (last - first) * K / (K - 1)       # K samples of dt each
    period = slowest_period(config)
    if not period > 0:
        return
    est.quality["window_periods"] = length / period
    if length < period:
        mass, inertia = config.prior_payload
        est.flag(est.status, f"the window ({length:.4g} s, {K} samples) is shorter than one "
                 f"period of the slowest flexible mode ({period:.4g} s with the prior payload, "
                 f"{mass:g} kg and {inertia:g} kg m^2): under noise it cannot resolve that "
                 f"mode; use windows of at least {period:.3g} s")


def identify(window: Window, config: IdentifierConfig) -> Estimate:
    """Identify the payload (m_e, J_e) from one window. Never returns a silent wrong answer:
    the Estimate's status is ERROR (with NaN values) or WARN with the reasons when in doubt
    (and, when the window is shorter than the slowest flexible mode's period, a reason that
    says so: :func:`note_short_window`)."""
    est = _identify(window, config)
    note_short_window(window, config, est)
    return est


def _identify(window: Window, config: IdentifierConfig) -> Estimate:
    """:func:`identify` before the window-length note: the configured method."""
    if config.method == "modal":
        from payload_id.identification.robust import identify_modal
        return identify_modal(window, config)
    if config.method == "ml":
        from payload_id.identification.refine import identify_ml
        return identify_ml(window, config)
    if config.method == "frequency":
        from payload_id.identification.frequency import identify_frequency
        return identify_frequency(window, config)
    est = Estimate(method=config.method)
    dt = check_window(window, config, est)
    if dt is None:
        return est
    model = config.model
    cd, cv, ca = config.sensors.output_matrices(model)
    realization = realize(window, config, est)
    if realization is None:
        return est
    real = realization.era
    est.singular_values, est.order = real.singular_values, real.order
    est.quality["sv_gap"] = real.gap
    c_phys = real.c * realization.y_scale[:, None]
    modes = extract_modes(real.a, c_phys, dt, cd, cv, ca, config.rigid_frequency, b=real.b)
    est.modes = modes
    flexible = [m for m in modes if not m.rigid and not m.notes]
    if not flexible:
        est.flag(ERROR, "no flexible mode identified: nothing to estimate the payload from")
        return est
    xi_rows, d_rows = [], []
    for m in flexible:
        m.used = True
        xi, d = payload_equations(model, m.eigenvalue, m.psi)
        xi_rows.append(xi)
        d_rows.append(d)
    fit = solve_payload(np.vstack(xi_rows), np.concatenate(d_rows))
    est.quality["condition"] = fit.condition
    est.quality["n_flexible_modes"] = float(len(flexible))
    if len(flexible) != config.plant.n_modes:
        est.flag(WARN, f"{len(flexible)} flexible mode(s) identified, the model has "
                 f"{config.plant.n_modes}")
    low_mpc = [f"{m.omega:.4g} rad/s (MPC {m.mpc:.2f})" for m in flexible if m.mpc < config.min_mpc]
    if low_mpc:
        est.flag(WARN, "complex (non-normal) mode shapes: " + ", ".join(low_mpc))
    if fit.rank < 2 or not math.isfinite(fit.condition) or fit.condition > 1e10:
        est.flag(ERROR, f"payload least squares is rank deficient / ill-conditioned "
                 f"(condition {fit.condition:.3g}): the modes do not determine both parameters")
        return est
    if not est.set_payload(fit.mass, fit.inertia, fit.covariance):
        return est
    est.flag_uncertainty(max(est.sd_mass / abs(fit.mass), est.sd_inertia / abs(fit.inertia)),
                         config.max_relative_sd)
    if est.status == ERROR:
        return est
    # the modes must agree on the payload: the SDs above do not see it when they do not
    chi2, dof, spread = mode_consistency(xi_rows, d_rows)
    if dof:
        est.quality["mode_consistency_chi2"] = chi2
        est.quality["mode_consistency_spread"] = spread
        if chi2 > chi2_limit(dof) and spread > MODE_AGREEMENT_FLOOR:
            est.flag(WARN, f"model mismatch or noise: the modes' payloads disagree by up to "
                     f"{100 * spread:.3g} % (chi-square {chi2:.3g} on {dof} dof, limit "
                     f"{chi2_limit(dof):.3g}): the error is larger than the SDs say")
    # physical consistency: the model with the estimate must reproduce the identified frequencies
    pred = model.natural_frequencies_at(fit.mass, fit.inertia)[1:]
    mism = [abs(m.omega - pred[np.argmin(np.abs(pred - m.omega))]) / m.omega for m in flexible]
    est.quality["frequency_mismatch"] = float(max(mism))
    if max(mism) > config.max_frequency_mismatch:
        est.flag(WARN, f"the model with the estimated payload misses an identified frequency by "
                 f"{100 * max(mism):.3g} % (model mismatch or spurious mode)")
    return est


def warm_up(config: IdentifierConfig | None = None, dt: float = 1e-3, seconds: float = 0.5,
            methods: Sequence[str] | None = None) -> float:
    """Pay the one-off costs of a process's first window before the first real one arrives;
    returns the seconds it took.

    The first ``identify()`` in a process costs ~1 s more than the others: the ``modal`` and
    ``ml`` stages import scipy.signal / scipy.optimize / scipy.stats lazily, and the models
    (mode-shape integrals, the output-error model for this plant, sensors and ``dt``) are built
    and cached on first use. A node calls this once at start: it imports those modules and runs
    :func:`identify` once per method (default: ``config.method``) on a short noise-free
    simulated window (``seconds`` of the paper's torque burst at sample time ``dt``) of the
    configuration's plant and sensors (default: the paper plant, full-state sensors). The
    estimates are discarded; nothing here raises for an identification that fails on the
    short window (only for invalid arguments)."""
    import importlib
    import time as _time

    t0 = _time.perf_counter()
    if config is None:
        from payload_id.model.parameters import PAPER_PLANT
        from payload_id.model.sensors import full_state_sensors

        config = IdentifierConfig(PAPER_PLANT, full_state_sensors(PAPER_PLANT.n_modes))
    if not (isinstance(dt, (int, float)) and dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be a positive number of seconds, got {dt!r}")
    todo = tuple(methods) if methods is not None else (config.method,)
    bad = [m for m in todo if m not in METHODS]
    if bad:
        raise ValueError(f"unknown method(s) {bad}; choose from {METHODS}")
    for name in ("scipy.linalg", "scipy.signal", "scipy.optimize", "scipy.stats",
                 "payload_id.identification.robust", "payload_id.identification.refine",
                 "payload_id.identification.frequency"):
        importlib.import_module(name)
    from payload_id.simulation import PaperBurst, simulate

    n = max(int(round(seconds / dt)), config.era_alpha + config.era_beta + 4)
    rec = simulate(config.model, config.sensors, PaperBurst(), n * dt, dt)
    window = Window(rec.t, rec.tau, rec.y, config.sensors.names)
    for m in todo:
        try:
            identify(window, config.replace(method=m))
        except Exception:  # noqa: BLE001 - a warm-up must never stop a node
            pass
    return _time.perf_counter() - t0
