"""Assumed-modes dynamics of the flexible link with a tip payload (paper Eq. 3-12, Appendix A).

Generalised coordinates q = [theta, eta_1 .. eta_n] (rad, m). With w(x,t) = sum phi_i(x) eta_i(t),
w_e = w(L), the kinetic energy T = 1/2 q'^T M(q) q' has (generalising Eq. 4-5 to n modes)::

    M11 = rho L^3/3 + rho L sum eta_i^2 + m_e (L^2 + w_e^2) + J_e
    M1i = rho int x phi_i + m_e L phi_i(L) + J_e phi_i'(L)
    Mij = rho int phi_i phi_j + m_e phi_i(L) phi_j(L) + J_e phi_i'(L) phi_j'(L)
    K   = EI diag(0, int phi_i'' phi_j'')

so M(q) = M0 + e1 e1^T (rho L |eta|^2 + m_e w_e^2) and M0 = M_link + m_e a a^T + J_e b b^T with
a = [L, phi_i(L)], b = [1, phi_i'(L)]: the mass matrix is linear in (m_e, J_e), which makes the
payload least squares linear (Eq. 51-54). Note: Eq. 5 prints M13 = ... - 4 m_e L; the Appendix
and the mode shapes give -2 m_e L (phi_2(L) = -2). Lagrange's equations (Eq. 8) give the velocity
terms E(q, q') q' = [dM11/dt theta', -theta'^2 (rho L eta_i + m_e w_e phi_i(L))]; Appendix A
prints the centrifugal rows with the opposite sign. They vanish at the working point
(eta = eta' = 0), so the linearization (Eq. 12) is M0 dq'' + K dq = e1 tau either way.
Optional classical damping C = M0 V diag(2 zeta w_j) V^T M0 (V mass-normalised modes) damps each
flexible mode by ``damping_ratio`` and leaves the rigid mode undamped.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from payload_id.model.beam import ModalCoefficients, ModeShapes
from payload_id.model.parameters import PlantParameters


def undamped_modes(stiffness: np.ndarray, mass: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(omega [rad/s] ascending, V mass-normalised: V^T M V = I) of K v = omega^2 M v, for one
    mass matrix (N, N) or a stack (B, N, N) (then omega (B, N), V (B, N, N)).

    Cholesky whitening: M = L L^T, eigh of L^-1 K L^-T, V = L^-T W (numpy; scipy's generalized
    eigh wrapper costs more than the 3x3 problem itself). omega^2 below 1e-12 of the largest
    (or of 1) is the rigid mode's rounding and is set to 0. A mass matrix that is not positive
    definite (a non-physical payload) raises numpy.linalg.LinAlgError."""
    lo = np.linalg.cholesky(mass)
    li = np.linalg.inv(lo)
    lit = np.swapaxes(li, -1, -2)
    kk = li @ stiffness @ lit
    w2, wv = np.linalg.eigh(0.5 * (kk + np.swapaxes(kk, -1, -2)))
    top = np.maximum(np.max(np.abs(w2), axis=-1, keepdims=True), 1.0)
    return np.sqrt(np.where(w2 < 1e-12 * top, 0.0, w2)), lit @ wv


@dataclass(frozen=True)
class ManipulatorModel:
    """Matrices of the nonlinear and linearized manipulator for one :class:`PlantParameters`."""

    params: PlantParameters

    @cached_property
    def coefficients(self) -> ModalCoefficients:
        p = self.params
        return ModalCoefficients.make(p.coefficients, p.length, p.n_modes)

    @cached_property
    def shapes(self) -> ModeShapes:
        return ModeShapes(self.params.length, self.params.n_modes)

    @property
    def n_dof(self) -> int:
        """N = 1 + n_modes generalised coordinates."""
        return 1 + self.params.n_modes

    # --- mass matrix, split so that it is linear in the payload ---------------------------
    @cached_property
    def link_mass_matrix(self) -> np.ndarray:
        """Payload-free part M_link of M0 [kg m^2 / kg m / kg]."""
        p, c = self.params, self.coefficients
        n = self.n_dof
        m = np.zeros((n, n))
        m[0, 0] = p.density * p.length**3 / 3.0
        m[0, 1:] = m[1:, 0] = p.density * c.int_x_phi
        m[1:, 1:] = p.density * c.int_phi_phi
        return m

    @cached_property
    def payload_mass_basis(self) -> tuple[np.ndarray, np.ndarray]:
        """(A_m, A_J) with M0 = M_link + m_e A_m + J_e A_J (A_m = a a^T, A_J = b b^T)."""
        return np.outer(self.tip_position_vector, self.tip_position_vector), \
            np.outer(self.tip_slope_vector, self.tip_slope_vector)

    @cached_property
    def tip_position_vector(self) -> np.ndarray:
        """a = [L, phi_1(L), ...]: tip lateral displacement = a . dq (linearized)."""
        return np.concatenate([[self.params.length], self.coefficients.phi_tip])

    @cached_property
    def tip_slope_vector(self) -> np.ndarray:
        """b = [1, phi_1'(L), ...]: payload rotation = b . dq."""
        return np.concatenate([[1.0], self.coefficients.dphi_tip])

    def mass_matrix_at(self, mass: float, inertia: float) -> np.ndarray:
        a_m, a_j = self.payload_mass_basis
        return self.link_mass_matrix + mass * a_m + inertia * a_j

    @cached_property
    def mass_matrix0(self) -> np.ndarray:
        """M|q0 (Eq. 14): the mass matrix at the working point (eta = 0)."""
        return self.mass_matrix_at(self.params.payload_mass, self.params.payload_inertia)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M(q) of the nonlinear model (Appendix A)."""
        m = self.mass_matrix0.copy()
        m[0, 0] += self._m11_extra(np.asarray(q, dtype=float))
        return m

    def _m11_extra(self, q: np.ndarray) -> float:
        eta = q[1:]
        we = float(self.coefficients.phi_tip @ eta)
        return self.params.density * float(eta @ self.coefficients.int_phi_phi @ eta) \
            + self.params.payload_mass * we * we

    # --- stiffness, damping, input ------------------------------------------------------
    @cached_property
    def stiffness_matrix(self) -> np.ndarray:
        """K = EI int phi_i'' phi_j'' on the flexible block; k11 = 0 (rigid rotation)."""
        n = self.n_dof
        k = np.zeros((n, n))
        k[1:, 1:] = self.params.flexural_rigidity * self.coefficients.int_ddphi
        return k

    @cached_property
    def input_matrix(self) -> np.ndarray:
        """L: the joint torque acts on theta only, shape (N, 1)."""
        b = np.zeros((self.n_dof, 1))
        b[0, 0] = 1.0
        return b

    @cached_property
    def undamped_modes(self) -> tuple[np.ndarray, np.ndarray]:
        """(omega [rad/s] ascending, V mass-normalised: V^T M0 V = I) of (K, M0)."""
        return undamped_modes(self.stiffness_matrix, self.mass_matrix0)

    @cached_property
    def damping_matrix(self) -> np.ndarray:
        """Classical damping with ratio ``damping_ratio`` on every flexible mode."""
        zeta = self.params.damping_ratio
        if zeta == 0.0:
            return np.zeros((self.n_dof, self.n_dof))
        omega, v = self.undamped_modes
        m0 = self.mass_matrix0
        return m0 @ v @ np.diag(2.0 * zeta * omega) @ v.T @ m0

    @property
    def natural_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies [rad/s] of the linearized model (first = 0, rigid)."""
        return self.undamped_modes[0]

    def natural_frequencies_at(self, mass: float, inertia: float) -> np.ndarray:
        """Undamped natural frequencies [rad/s] of this link carrying (mass [kg], inertia
        [kg m^2]): eigh(K, M0(mass, inertia)), the computation of ``ManipulatorModel(
        params.with_payload(mass, inertia)).natural_frequencies`` without rebuilding the
        mode-shape integrals."""
        return undamped_modes(self.stiffness_matrix,
                              self.mass_matrix_at(float(mass), float(inertia)))[0]

    # --- nonlinear right-hand side -------------------------------------------------------
    def velocity_forces(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """E(q, q') q': Coriolis and centripetal generalised forces from Lagrange's equations."""
        p, c = self.params, self.coefficients
        eta, etad = q[1:], qd[1:]
        we = float(c.phi_tip @ eta)
        g = p.density * (c.int_phi_phi @ eta) + p.payload_mass * we * c.phi_tip  # dM11/deta / 2
        out = np.empty(self.n_dof)
        out[0] = 2.0 * float(g @ etad) * qd[0]  # dM11/dt * theta'
        out[1:] = -qd[0] ** 2 * g
        return out

    def accelerations(self, q: np.ndarray, qd: np.ndarray, tau: float) -> np.ndarray:
        """q'' of the nonlinear model: M(q) q'' = L tau - E q' - C q' - K q."""
        rhs = self.input_matrix[:, 0] * tau - self.velocity_forces(q, qd) \
            - self.damping_matrix @ qd - self.stiffness_matrix @ q
        return np.linalg.solve(self.mass_matrix(q), rhs)


_MODELS: dict[PlantParameters, ManipulatorModel] = {}


def cached_model(plant: PlantParameters) -> ManipulatorModel:
    """A shared :class:`ManipulatorModel` per (hashable, frozen) :class:`PlantParameters`
    (building one evaluates the mode-shape integrals; the model is read-only). Unhashable
    plants get a new model each call."""
    try:
        model = _MODELS.get(plant)
    except TypeError:
        return ManipulatorModel(plant)
    if model is None:
        if len(_MODELS) > 64:
            _MODELS.clear()
        model = _MODELS[plant] = ManipulatorModel(plant)
    return model
