"""Modal parameters from an identified discrete model (paper Eq. 38-43).

lambda_j = ln(mu_j) / dt (Eq. 40), omega_j = |lambda_j|, zeta_j = -Re(lambda_j) / |lambda_j|
(Eq. 41 takes |Re(lambda_j)|; the sign is kept here, so that an unstable identified mode shows
as a negative damping ratio), mode shapes at the sensors Phi = C Psi. Generalised mode shapes
follow from the known sensor model: a mode q = psi e^(lambda t) is seen as y = (Cd + lambda Cv + lambda^2 Ca) psi, so

    psi_j = pinv(Cd + lambda_j Cv + lambda_j^2 Ca) Phi_j,

which replaces the paper's similarity transform T = C C^dagger (Eq. 37) and works for any sensor
set that observes every generalised coordinate. Each psi is scaled to unit norm with its largest
component real and positive. MPC (modal phase collinearity, 1 = a real normal mode) is computed
on psi.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class ModalEstimate:
    """One identified mode (continuous time)."""

    eigenvalue: complex       # lambda [1/s]
    omega: float              # |lambda| [rad/s]
    damping: float            # zeta [-]
    mpc: float                # modal phase collinearity of psi [0, 1]
    psi: np.ndarray           # generalised mode shape (N,), complex, unit norm
    phi: np.ndarray           # mode shape at the sensors (m,), complex
    rigid: bool = False       # the rigid rotation (lambda ~ 0): excluded from the payload LS
    used: bool = False        # entered the payload least squares
    energy: float = 0.0       # share of the realized output energy carried by this mode
    notes: list[str] = field(default_factory=list)

    @property
    def frequency_hz(self) -> float:
        return self.omega / (2 * np.pi)


def modal_phase_collinearity(v: np.ndarray) -> float:
    """MPC = ((l1 - l2) / (l1 + l2))^2 of the 2x2 covariance of (Re v, Im v)."""
    re, im = np.real(v), np.imag(v)
    sxx, syy, sxy = re @ re, im @ im, re @ im
    tr = sxx + syy
    if tr <= 0:
        return 0.0
    disc = np.sqrt(max((sxx - syy) ** 2 + 4 * sxy * sxy, 0.0))
    return float((disc / tr) ** 2)


def normalize_shape(v: np.ndarray) -> np.ndarray:
    """Unit norm, largest-magnitude component real positive."""
    n = np.linalg.norm(v)
    if n == 0:
        return v.astype(complex)
    k = int(np.argmax(np.abs(v)))
    return (v / n) * np.exp(-1j * np.angle(v[k]))


def extract_modes(a: np.ndarray, c: np.ndarray, dt: float, cd: np.ndarray, cv: np.ndarray,
                  ca: np.ndarray, rigid_frequency: float, b: np.ndarray | None = None
                  ) -> list[ModalEstimate]:
    """Modes of the discrete realization (a, c), one per conjugate pair, ascending frequency.

    Modes with omega < ``rigid_frequency`` [rad/s] are marked rigid. Real, non-rigid eigenvalues
    (no oscillation) and eigenvalues on the negative real axis (Nyquist) are kept but marked with a
    note; the caller decides what enters the payload least squares.
    """
    mu, vecs = np.linalg.eig(a)
    lam = np.log(mu.astype(complex)) / dt
    if b is not None:
        # modal participation: |c psi| |psi^-1 b| as an energy proxy
        try:
            left = np.linalg.solve(vecs, b)
            part = np.linalg.norm(c @ vecs, axis=0) * np.abs(left[:, 0])
        except np.linalg.LinAlgError:
            part = np.ones(len(mu))
    else:
        part = np.ones(len(mu))
    modes: list[ModalEstimate] = []
    used_idx: set[int] = set()
    order = np.argsort(np.abs(lam))
    for idx in order:
        if idx in used_idx:
            continue
        li = lam[idx]
        if li.imag < -1e-12 * max(abs(li), 1.0):
            # take the member with positive imaginary part of each pair
            partner = int(np.argmin(np.abs(lam - np.conj(li))))
            if partner not in used_idx and partner != idx:
                idx, li = partner, lam[partner]
        used_idx.add(idx)
        # its conjugate partner
        if abs(li.imag) > 1e-12 * max(abs(li), 1.0):
            partner = int(np.argmin(np.abs(lam - np.conj(li)) + (np.arange(len(lam)) == idx) * 1e300))
            used_idx.add(partner)
        phi = c @ vecs[:, idx]
        obs = cd + li * cv + li * li * ca
        psi = np.linalg.pinv(obs) @ phi
        psi = normalize_shape(psi)
        omega = float(abs(li))
        zeta = float(-li.real / omega) if omega > 0 else 1.0
        mode = ModalEstimate(complex(li), omega, zeta, modal_phase_collinearity(psi), psi,
                             phi, rigid=omega < rigid_frequency, energy=float(part[idx]))
        if mu[idx].real < 0 and abs(mu[idx].imag) < 1e-9:
            mode.notes.append("eigenvalue on the negative real axis (Nyquist): not physical")
        elif abs(li.imag) <= 1e-9 * max(omega, 1.0) and not mode.rigid:
            mode.notes.append("real eigenvalue: not an oscillating mode")
        modes.append(mode)
    total = sum(m.energy for m in modes) or 1.0
    for m in modes:
        m.energy /= total
    return modes
