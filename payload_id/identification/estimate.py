"""The result of one identification window: estimate, uncertainty, quality and its reasons."""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from payload_id.identification.modal import ModalEstimate
from payload_id.model.parameters import PAYLOAD_INERTIA_MAX, PAYLOAD_MASS_MAX

OK, WARN, ERROR = "OK", "WARN", "ERROR"
_LEVEL = {OK: 0, WARN: 1, ERROR: 2}
#: relative SD at which an estimate carries no information about the payload (ERROR)
UNINFORMATIVE_RELATIVE_SD = 1.0
#: relative SD added to every payload estimate's variance (in quadrature): the precision of the
#: computation itself (noise-free windows are identified to 1e-10 .. 4e-10 relative)
ROUNDING_RELATIVE_SD = 1e-9
#: why a window may not determine the payload (appended to the reasons that follow from it)
WEAK = "excitation too weak for the window, or too much noise"


def inverse_information(information: np.ndarray) -> np.ndarray:
    """``inv(information)`` made exactly symmetric: the covariance of a least-squares or ML
    estimate from its (Fisher) information ``J^T J``. ``np.linalg.inv`` of a symmetric matrix
    is symmetric only to round-off (one ulp with numpy 1.26's OpenBLAS); a covariance must be
    symmetric bit for bit (it is published as a matrix). Raises ``LinAlgError`` like inv."""
    cov = np.linalg.inv(information)
    return 0.5 * (cov + cov.T)


#: probability with which a consistent fit fails a model check (:func:`chi2_limit`)
CHECK_FALSE_ALARM = 1e-4


@functools.lru_cache(maxsize=64)
def chi2_limit(dof: int) -> float:
    """The chi-square value a consistent fit exceeds with probability
    :data:`CHECK_FALSE_ALARM` on ``dof`` degrees of freedom (inf for dof <= 0)."""
    if dof <= 0:
        return math.inf
    import scipy.stats

    return float(scipy.stats.chi2.isf(CHECK_FALSE_ALARM, dof))


class IdentificationError(ValueError):
    """A window that cannot be identified at all because of its structure (wrong shapes,
    channel names that do not match the configuration); data-quality problems are reported as a
    flagged :class:`Estimate` instead, so a node keeps running."""


@dataclass
class Estimate:
    """Payload estimate of one window.

    mass [kg], inertia [kg m^2] (NaN when status is ERROR), covariance 2x2 of (mass, inertia),
    status OK/WARN/ERROR with human-readable ``reasons``, and the numbers behind them in
    ``quality`` (order, singular-value gap, fit, condition, ...).
    """

    mass: float = math.nan
    inertia: float = math.nan
    covariance: np.ndarray = field(default_factory=lambda: np.full((2, 2), np.nan))
    status: str = OK
    reasons: list[str] = field(default_factory=list)
    method: str = "paper"
    modes: list[ModalEstimate] = field(default_factory=list)
    singular_values: np.ndarray = field(default_factory=lambda: np.zeros(0))
    order: int = 0
    quality: dict[str, float] = field(default_factory=dict)
    t_start: float = math.nan
    t_end: float = math.nan
    n_samples: int = 0

    @property
    def sd_mass(self) -> float:
        return float(math.sqrt(self.covariance[0, 0])) if self.covariance[0, 0] >= 0 else math.nan

    @property
    def sd_inertia(self) -> float:
        return float(math.sqrt(self.covariance[1, 1])) if self.covariance[1, 1] >= 0 else math.nan

    @property
    def ok(self) -> bool:
        return self.status == OK

    def flag(self, level: str, reason: str) -> None:
        """Add a reason and raise the status to ``level`` if it is worse."""
        self.reasons.append(reason)
        if _LEVEL[level] > _LEVEL[self.status]:
            self.status = level

    def set_payload(self, mass: float, inertia: float, covariance) -> bool:
        """Store (m_e [kg], J_e [kg m^2]) and their covariance if physically possible (both
        finite and > 0, and at most :data:`~payload_id.model.parameters.PAYLOAD_MASS_MAX` /
        ``PAYLOAD_INERTIA_MAX``); otherwise flag ERROR with the values, keep NaN, and return
        False."""
        if not (math.isfinite(mass) and math.isfinite(inertia) and mass > 0 and inertia > 0):
            self.withhold(f"physically inconsistent estimate: mass {mass:.4g} kg, inertia "
                          f"{inertia:.4g} kg m^2 (both must be > 0)")
            return False
        if mass > PAYLOAD_MASS_MAX or inertia > PAYLOAD_INERTIA_MAX:
            self.withhold(f"implausible estimate: mass {mass:.4g} kg, inertia {inertia:.4g} "
                          f"kg m^2, beyond any payload a plant may carry ({PAYLOAD_MASS_MAX:g} "
                          f"kg, {PAYLOAD_INERTIA_MAX:g} kg m^2): torque or sensors in other "
                          "units, or data the model does not describe")
            return False
        self.mass, self.inertia = float(mass), float(inertia)
        # the rounding floor: noise-free windows give statistical SDs of 1e-13 relative while
        # the computation is exact to ~1e-10 only, which would put exact estimates at 1000 SD
        floor = (ROUNDING_RELATIVE_SD * np.array([self.mass, self.inertia]))**2
        self.covariance = np.asarray(covariance, float) + np.diag(floor)
        return True

    def withhold(self, reason: str) -> None:
        """ERROR with ``reason``, the payload and its covariance withheld (NaN): no method
        publishes a number it says is wrong."""
        self.flag(ERROR, reason)
        self.mass = self.inertia = math.nan
        self.covariance = np.full((2, 2), np.nan)

    def flag_uncertainty(self, relative_sd: float, max_relative_sd: float) -> None:
        """Judge the precision: ``relative_sd`` = max(SD_m / m, SD_J / J).

        Above ``max_relative_sd``: WARN (uncertain). At or above
        :data:`UNINFORMATIVE_RELATIVE_SD` (or NaN) the window says nothing about the payload:
        ERROR, the values are withheld (NaN); typically the excitation is too weak for the
        window or the noise too large.
        """
        self.quality["relative_sd"] = relative_sd
        if relative_sd <= max_relative_sd:
            return
        why = WEAK
        if not relative_sd < UNINFORMATIVE_RELATIVE_SD:
            self.withhold(f"uninformative: relative SD {100 * relative_sd:.3g} % >= "
                          f"{100 * UNINFORMATIVE_RELATIVE_SD:.3g} % ({why}); estimate withheld "
                          f"(was {self.mass:.4g} kg, {self.inertia:.4g} kg m^2)")
            return
        self.flag(WARN, f"uncertain: relative SD {100 * relative_sd:.3g} % > "
                  f"{100 * max_relative_sd:.3g} % ({why})")

    def record_noise(self, names, noise_sd: np.ndarray, y: np.ndarray) -> float:
        """Store each channel's noise SD (``noise_sd:<name>``, channel units) and the largest
        relative to its channel's RMS in ``y`` (``noise_relative_max``, returned)."""
        for name, s in zip(names, noise_sd):
            self.quality[f"noise_sd:{name}"] = float(s)
        rms = np.sqrt(np.mean(np.asarray(y) ** 2, axis=1))
        rel = float(np.max(np.asarray(noise_sd) / np.where(rms > 0, rms, 1.0)))
        self.quality["noise_relative_max"] = rel
        return rel

    @property
    def flexible_modes(self) -> list[ModalEstimate]:
        return [m for m in self.modes if m.used]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (NaN/inf become None)."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None

        return {
            "mass": num(self.mass), "inertia": num(self.inertia),
            "sd_mass": num(self.sd_mass), "sd_inertia": num(self.sd_inertia),
            "covariance": [[num(v) for v in row] for row in np.asarray(self.covariance)],
            "status": self.status, "reasons": list(self.reasons), "method": self.method,
            "order": self.order,
            "singular_values": [num(v) for v in np.asarray(self.singular_values)[:40]],
            "eigenvalues": [
                {"re": num(m.eigenvalue.real), "im": num(m.eigenvalue.imag),
                 "omega": num(m.omega), "frequency_hz": num(m.frequency_hz),
                 "damping": num(m.damping), "mpc": num(m.mpc), "rigid": m.rigid, "used": m.used}
                for m in self.modes],
            "quality": {k: num(v) for k, v in self.quality.items()},
            "t_start": num(self.t_start), "t_end": num(self.t_end), "n_samples": self.n_samples,
        }
