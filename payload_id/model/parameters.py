"""Validated plant parameters. The paper's plant (Table 1) is defined here and nowhere else."""
from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace


class ParameterRangeError(ValueError):
    """A plant parameter outside its allowed range; ``field`` names it."""

    def __init__(self, field: str, value: object, allowed: str):
        super().__init__(f"{field} = {value!r} is invalid: allowed {allowed}")
        self.field = field


#: the largest payload a plant may carry [kg], [kg m^2]: the bounds of the parameters and of
#: an estimate (beyond them the data are in the wrong units or do not fit the model)
PAYLOAD_MASS_MAX = 1e7
PAYLOAD_INERTIA_MAX = 1e8

_RANGES = {
    # field: (low, high, low_inclusive, unit)
    "length": (0.0, 1e3, False, "m"),
    "density": (0.0, 1e6, False, "kg/m"),
    "youngs_modulus": (0.0, 1e13, False, "Pa"),
    "area_moment": (0.0, 1.0, False, "m^4"),
    "thickness": (0.0, 10.0, False, "m"),
    "payload_mass": (0.0, PAYLOAD_MASS_MAX, True, "kg"),
    "payload_inertia": (0.0, PAYLOAD_INERTIA_MAX, True, "kg m^2"),
    "damping_ratio": (0.0, 1.0, True, "-"),
    "working_point": (-2 * math.pi, 2 * math.pi, True, "rad"),
}


@dataclass(frozen=True)
class PlantParameters:
    """A flexible single-link manipulator with a point payload at the tip (paper Section 2).

    Attributes (SI units):
        length: link length L [m]
        density: linear density rho [kg/m]
        youngs_modulus: E [Pa]
        area_moment: second moment of area I [m^4]
        thickness: section height h [m], for strain gauges (strain = -(h/2) w'')
        payload_mass: m_e [kg]
        payload_inertia: J_e [kg m^2] about the payload's centre of mass
        n_modes: number of assumed cantilever modes (the paper uses 2)
        damping_ratio: modal (classical) damping ratio of every flexible mode (paper: 0)
        working_point: joint angle theta0 [rad] of the linearization
        coefficients: ``"exact"`` (from the mode shapes) or ``"paper"`` (printed 2-mode set)
    """

    length: float = 1.0
    density: float = 19.5
    youngs_modulus: float = 20e9
    area_moment: float = 5.2e-7
    thickness: float = 0.05
    payload_mass: float = 100.0
    payload_inertia: float = 200.0
    n_modes: int = 2
    damping_ratio: float = 0.0
    working_point: float = math.radians(30.0)
    coefficients: str = "exact"

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if f.name in _RANGES:
                lo, hi, lo_incl, unit = _RANGES[f.name]
                ok = isinstance(value, (int, float)) and not isinstance(value, bool)
                ok = ok and math.isfinite(value) and value <= hi
                ok = ok and (value >= lo if lo_incl else value > lo)
                if not ok:
                    bracket = "[" if lo_incl else "("
                    raise ParameterRangeError(f.name, value, f"{bracket}{lo}, {hi}] {unit}")
        if isinstance(self.n_modes, bool) or not isinstance(self.n_modes, int) \
                or not 1 <= self.n_modes <= 30:
            raise ParameterRangeError("n_modes", self.n_modes, "an integer in [1, 30]")
        if self.coefficients not in ("exact", "paper"):
            raise ParameterRangeError("coefficients", self.coefficients, "'exact' or 'paper'")
        if self.coefficients == "paper" and self.n_modes != 2:
            raise ParameterRangeError(
                "coefficients", self.coefficients, "'paper' only with n_modes = 2 (the printed set)"
            )

    @property
    def flexural_rigidity(self) -> float:
        """EI [N m^2]."""
        return self.youngs_modulus * self.area_moment

    def with_payload(self, mass: float, inertia: float) -> "PlantParameters":
        return replace(self, payload_mass=float(mass), payload_inertia=float(inertia))

    def replace(self, **changes: object) -> "PlantParameters":
        return replace(self, **changes)


#: Table 1 of the paper (theta0 = 30 deg), with the coefficients computed from the mode shapes.
PAPER_PLANT = PlantParameters()
#: The same plant with the paper's printed coefficients, to reproduce Table 2 exactly.
PAPER_PLANT_PRINTED = PlantParameters(coefficients="paper")

#: The paper's numerical scenario (Section 4.1).
PAPER_SAMPLE_TIME = 1e-3  # s
PAPER_TORQUE_AMPLITUDE = 50.0  # N m
PAPER_TORQUE_FREQUENCY = 3.5  # rad/s
PAPER_BURST_DURATION = 1.8  # s
PAPER_NOISE_LEVEL = 0.05  # fraction of each channel's RMS
#: Table 2 (identified continuous eigenvalues, imaginary parts, rad/s) and Table 4 AMVs.
PAPER_TABLE2_OMEGA = (29.452, 988.78)
PAPER_TABLE4_AMV = {
    "proposed": (100.9909, 199.6820),
    "rls": (98.1111, 197.9555),
    "apsa": (100.0139, 198.7535),
}
