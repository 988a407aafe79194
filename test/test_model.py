"""Beam modes, coefficients, manipulator matrices, sensors and state space."""

import numpy as np
import pytest

from payload_id.model import (
    PAPER_PLANT, PAPER_PLANT_PRINTED, ManipulatorModel, ModalCoefficients, ModeShapes,
    ParameterRangeError, PlantParameters, SensorChannel, SensorConfigError, SensorSet,
    cantilever_roots, continuous_state_space, discrete_state_space, full_state_sensors,
    strain_gauge_sensors)
from payload_id.model.parameters import PAPER_TABLE2_OMEGA


def test_cantilever_roots_satisfy_frequency_equation():
    roots = np.array(cantilever_roots(8))
    assert roots[0] == pytest.approx(1.8751040687, rel=1e-9)
    assert roots[1] == pytest.approx(4.6940911330, rel=1e-9)
    assert np.all(np.abs(np.cos(roots) * np.cosh(roots) + 1) < 1e-6 * np.cosh(roots))


def test_coefficients_match_design_values_to_4_significant_digits():
    c = ModalCoefficients.exact(1.0, 2)
    assert c.int_x_phi == pytest.approx([0.56883, 0.09077], rel=1e-4)
    assert c.phi_tip == pytest.approx([2.0, -2.0], rel=1e-12)
    assert c.dphi_tip == pytest.approx([2.75301, -9.56156], rel=1e-5)
    assert np.diag(c.int_ddphi) == pytest.approx([12.3624, 485.519], rel=1e-5)
    assert c.int_phi_phi == pytest.approx(np.eye(2), abs=1e-12)


@pytest.mark.parametrize("length", [0.5, 1.0, 3.0])
def test_coefficients_scale_with_length_and_stay_orthogonal_for_many_modes(length):
    c = ModalCoefficients.exact(length, 14)
    assert np.abs(c.int_phi_phi - length * np.eye(14)).max() < 1e-10 * length
    off = c.int_ddphi - np.diag(np.diag(c.int_ddphi))
    assert np.abs(off).max() < 1e-9 * np.abs(c.int_ddphi).max()
    assert c.phi_tip == pytest.approx([2.0 * (-1) ** i for i in range(14)], rel=1e-9)
    assert c.int_x_phi[0] == pytest.approx(0.56882574 * length**2, rel=1e-6)


def test_mode_shape_derivatives_are_consistent():
    s = ModeShapes(1.0, 3)
    x = np.linspace(0.1, 0.9, 5)
    h = 1e-5
    num = (s.evaluate(x + h) - s.evaluate(x - h)) / (2 * h)
    assert num == pytest.approx(s.evaluate(x, 1), rel=1e-6, abs=1e-8)
    assert s.evaluate(0.0)[:, 0] == pytest.approx(np.zeros(3), abs=1e-12)  # clamped
    assert s.evaluate(1.0, 2)[:, 0] == pytest.approx(np.zeros(3), abs=1e-8)  # free: no moment


def test_paper_printed_set_reproduces_table_2_first_flexible_mode():
    omega = ManipulatorModel(PAPER_PLANT_PRINTED).natural_frequencies
    assert omega[0] == pytest.approx(0.0, abs=1e-6)
    assert omega[1] == pytest.approx(PAPER_TABLE2_OMEGA[0], rel=1e-3)
    # the printed coefficients give 986.3 rad/s, Table 2 says 988.78 (0.25 %): omega_3 moves by
    # 1.4e5 rad/s per unit of int x phi_1, so the printed rounding alone spans several rad/s
    assert omega[2] == pytest.approx(PAPER_TABLE2_OMEGA[1], rel=3e-3)
    assert ManipulatorModel(PAPER_PLANT).natural_frequencies[2] == pytest.approx(990.94, rel=1e-4)


def test_mass_matrix_is_the_appendix_matrix_and_symmetric():
    m = ManipulatorModel(PAPER_PLANT_PRINTED).mass_matrix0
    rho, L, me, Je = 19.5, 1.0, 100.0, 200.0
    expected = np.array([
        [rho * L**3 / 3 + me * L**2 + Je, 0.5688 * rho * L**2 + 2 * me * L + 2.7528 * Je,
         0.0908 * rho * L**2 - 2 * me * L - 9.5614 * Je],
        [0, rho * L + 4 * me + 2.7528**2 * Je, -4 * me - 2.7528 * 9.5614 * Je],
        [0, 0, rho * L + 4 * me + 9.5614**2 * Je]])
    expected = np.triu(expected) + np.triu(expected, 1).T
    assert m == pytest.approx(expected, rel=1e-12)
    assert np.array_equal(m, m.T)


def test_mass_matrix_linear_in_payload():
    model = ManipulatorModel(PAPER_PLANT)
    a = model.mass_matrix_at(30.0, 7.0)
    b = model.mass_matrix_at(130.0, 207.0)
    c = model.mass_matrix_at(230.0, 407.0)
    assert b - a == pytest.approx(c - b, rel=1e-12)


def test_nonlinear_model_conserves_energy():
    from scipy.integrate import solve_ivp

    model = ManipulatorModel(PAPER_PLANT)
    x0 = np.array([0.0, 1e-3, -2e-4, 0.5, 0.0, 0.0])

    def f(t, x):
        return np.concatenate([x[3:], model.accelerations(x[:3], x[3:], 0.0)])

    def energy(x):
        return 0.5 * x[3:] @ model.mass_matrix(x[:3]) @ x[3:] + 0.5 * x[:3] @ model.stiffness_matrix @ x[:3]

    sol = solve_ivp(f, (0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-14)
    assert energy(sol.y[:, -1]) == pytest.approx(energy(x0), rel=1e-7)
    # the centrifugal term is really there: the nonlinear and linear accelerations differ
    lin = np.linalg.solve(model.mass_matrix0, -model.stiffness_matrix @ x0[:3])
    assert not np.allclose(model.accelerations(x0[:3], x0[3:], 0.0), lin, rtol=1e-9, atol=0)


@pytest.mark.parametrize("field,value", [("density", -1.0), ("length", 0.0), ("n_modes", 0),
                                         ("damping_ratio", 1.5), ("payload_mass", float("nan")),
                                         ("coefficients", "fancy")])
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ParameterRangeError) as err:
        PlantParameters(**{field: value})
    assert err.value.field == field
    assert field in str(err.value) and "allowed" in str(err.value)


def test_paper_coefficients_need_two_modes():
    with pytest.raises(ParameterRangeError, match="n_modes = 2"):
        PlantParameters(coefficients="paper", n_modes=3)


def test_sensor_rows_and_validation():
    model = ManipulatorModel(PAPER_PLANT)
    s = SensorSet((SensorChannel("theta", "encoder"), SensorChannel("gyro", "gyro"),
                   SensorChannel("s1", "strain", position=0.0),
                   SensorChannel("acc", "acceleration", position=1.0)))
    cd, cv, ca = s.output_matrices(model)
    assert cd[0] == pytest.approx([1, 0, 0]) and cv[1] == pytest.approx([1, 0, 0])
    # root strain -(h/2) phi''(0) = -(0.025) (2 b^2) for mode i
    b = np.array(cantilever_roots(2))
    assert cd[2, 1:] == pytest.approx(-0.025 * 2 * b**2, rel=1e-9)
    assert ca[3] == pytest.approx([1.0, 2.0, -2.0], rel=1e-9)
    with pytest.raises(SensorConfigError, match="beyond the link"):
        SensorSet((SensorChannel("s", "strain", position=1.5),)).output_matrices(model)
    with pytest.raises(SensorConfigError, match="mode 3 exceeds"):
        SensorSet((SensorChannel("e", "modal_displacement", mode=3),)).output_matrices(model)
    with pytest.raises(SensorConfigError, match="duplicate"):
        SensorSet((SensorChannel("a", "encoder"), SensorChannel("a", "gyro")))
    with pytest.raises(SensorConfigError, match="parallel arrays"):
        SensorSet.from_lists(["a", "b"], ["encoder"])


def test_state_space_eigenvalues_and_zoh():
    model = ManipulatorModel(PAPER_PLANT)
    ss = continuous_state_space(model, full_state_sensors(2))
    lam = np.sort(np.abs(np.linalg.eigvals(ss.a)))
    w = model.natural_frequencies
    assert lam[2:] == pytest.approx(np.repeat(w[1:], 2), rel=1e-9)
    d = discrete_state_space(model, full_state_sensors(2), 1e-3)
    lam_d = np.sort(np.abs(d.eigenvalues_continuous()))
    assert lam_d[2:] == pytest.approx(np.repeat(w[1:], 2), rel=1e-9)
    # full-state C is the identity, D = 0
    assert d.c == pytest.approx(np.eye(6)[[0, 1, 2, 3, 4, 5]], abs=1e-12) and not d.d.any()


def test_accelerometer_gives_direct_feedthrough():
    model = ManipulatorModel(PAPER_PLANT)
    ss = continuous_state_space(model, SensorSet((SensorChannel("a", "acceleration", 1.0),)))
    assert abs(ss.d[0, 0]) > 0
    ss2 = continuous_state_space(model, strain_gauge_sensors())
    assert not ss2.d.any()


def test_third_mode_is_hypersensitive_to_the_printed_rounding():
    """Why Table 2's 988.78 cannot be pinned down from four printed digits."""
    import dataclasses

    base = ManipulatorModel(PAPER_PLANT_PRINTED)
    c = base.coefficients
    bumped = dataclasses.replace(c, int_x_phi=c.int_x_phi + np.array([5e-5, 0.0]))
    model = ManipulatorModel(PAPER_PLANT_PRINTED)
    model.__dict__["coefficients"] = bumped  # cached_property override: same plant, rounded +half a digit
    w0, w1 = base.natural_frequencies[2], model.natural_frequencies[2]
    assert abs(w1 - w0) > 3.0  # half a unit in the 4th digit moves omega_3 by > 3 rad/s
    assert abs(model.natural_frequencies[1] / base.natural_frequencies[1] - 1) < 1e-4
