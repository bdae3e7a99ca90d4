"""Plant model against docs/plant.md (thesis Table 2.1, 2.2, Appendix A)."""

import math

import numpy as np
import pytest

from aeroelastic_control.core.errors import ConfigError
from aeroelastic_sim.model import AeroelasticPlant, PlantParameters, check_airspeed, flutter_speed

# Appendix A as printed (two decimals).
APPENDIX_A = {
    6.0: (np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-291.16, -1.67, -3.39, 0.15], [1847.66, -40.57, 20.22, -6.67]]),
          np.array([0, 0, -1.71, 3.03])),
    12.5: (np.array([[0, 0, 1, 0], [0, 0, 0, 1], [-291.15, -13.36, -4.02, 0.05], [1847.66, 7.67, 22.83, -6.28]]),
           np.array([0, 0, -7.44, 13.15])),
}


@pytest.mark.parametrize("airspeed", [6.0, 12.5])
def test_appendix_a_matrices(airspeed):
    # The printed matrices are not self-consistent at their last digit: the
    # printed A at 6 m/s has eigenvalues -2.072 +- 16.362i, not Table 2.2's
    # -2.063 +- 16.368i, so the thesis rounded (or computed) them slightly
    # differently. Each entry must agree within 0.05 % of its row's largest
    # entry (the scale of that inconsistency) plus half a printed digit.
    A, B = APPENDIX_A[airspeed]
    plant = AeroelasticPlant(airspeed)
    for row in range(4):
        tol = 5e-4 * np.max(np.abs(A[row])) + 0.005
        np.testing.assert_allclose(plant.A[row], A[row], atol=tol, rtol=0)
    np.testing.assert_allclose(plant.B[:, 0], B, atol=0.015, rtol=0)
    # The aerodynamic entries of the plunge row match to one printed digit.
    np.testing.assert_allclose(plant.A[2, 1:], A[2, 1:], atol=0.01, rtol=0)


def test_table_2_2_eigenvalues():
    # docs/plant.md reference values, to the printed three decimals.
    expected = {6.0: [(-2.062, 16.367), (-2.965, 6.777)], 12.5: [(0.088, 13.898), (-5.237, 9.421)]}
    for airspeed, pairs in expected.items():
        modes = AeroelasticPlant(airspeed).modes()
        assert len(modes) == 2
        for mode, (re_, im_) in zip(modes, pairs):
            assert round(mode.eigenvalue.real, 3) == pytest.approx(re_, abs=1e-9)
            assert round(mode.eigenvalue.imag, 3) == pytest.approx(im_, abs=1e-9)


def test_table_2_2_modal_columns():
    m6 = AeroelasticPlant(6.0).modes()
    assert [round(m.frequency_rad_s, 1) for m in m6] == [16.5, 7.4]
    assert [round(m.damping_ratio, 3) for m in m6] == [0.125, 0.401]
    assert [round(m.settling_or_doubling_time_s, 2) for m in m6] == [1.45, 1.01]
    m12 = AeroelasticPlant(12.5).modes()
    assert not m12[0].stable and m12[1].stable
    assert m12[0].damping_ratio == pytest.approx(-6.30e-3, abs=0.05e-3)
    assert m12[1].damping_ratio == pytest.approx(0.486, abs=5e-4)
    assert m12[1].settling_or_doubling_time_s == pytest.approx(0.573, abs=5e-4)
    # docs/plant.md: the linear plant doubles in about 8 s (ln 2 / Re lambda).
    assert m12[0].settling_or_doubling_time_s == pytest.approx(math.log(2) / m12[0].eigenvalue.real)
    assert 7.5 < m12[0].settling_or_doubling_time_s < 8.5


def test_flutter_speed():
    u_f = flutter_speed()
    assert u_f == pytest.approx(12.37, abs=0.005)
    assert np.max(np.linalg.eigvals(AeroelasticPlant(u_f - 1e-3).A).real) < 0
    assert np.max(np.linalg.eigvals(AeroelasticPlant(u_f + 1e-3).A).real) > 0


def test_a_is_independent_of_spring_nonlinearity_and_matches_finite_differences():
    plant = AeroelasticPlant(12.5)
    assert np.array_equal(plant.A, plant.linearised().A)
    eps = 1e-7
    jac = np.column_stack([(plant.derivative(eps * e, 0.0) - plant.derivative(-eps * e, 0.0)) / (2 * eps)
                           for e in np.eye(4)])
    np.testing.assert_allclose(jac, plant.A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose((plant.derivative(np.zeros(4), eps) - plant.derivative(np.zeros(4), -eps)) / (2 * eps),
                               plant.B[:, 0], rtol=1e-7)


def test_polynomial_spring_of_any_degree():
    p = PlantParameters.from_overrides({"k_alpha3": 50.0})
    assert p.k_alpha == (2.82, 14.1, 50.0)
    plant = AeroelasticPlant(6.0, p)
    a = 0.1
    assert plant.spring_moment_nonlinear(a) == pytest.approx(14.1 * a ** 2 + 50.0 * a ** 3)
    # The nonlinear spring moment acts on the pitch row through M^-1.
    x = np.array([0.0, a, 0.0, 0.0])
    lin = AeroelasticPlant(6.0, p.linear())
    diff = plant.derivative(x, 0.0) - lin.derivative(x, 0.0)
    pr = p
    det = pr.m * pr.I_alpha - (pr.m * pr.b * pr.x_alpha) ** 2
    extra = 14.1 * a ** 2 + 50.0 * a ** 3
    assert diff[3] == pytest.approx(-pr.m * extra / det)
    assert diff[2] == pytest.approx(pr.m * pr.b * pr.x_alpha * extra / det)


def test_k_alpha2_zero_is_linear_plant():
    p = PlantParameters.from_overrides({"k_alpha2": 0.0})
    assert p.is_linear and p == PlantParameters().linear()


def test_steady_state_flap_for_one_degree():
    # docs/reproduction.md: about -7.0 deg at 6 m/s and -2.4 deg at 12.5 m/s.
    for airspeed, beta_deg in ((6.0, -7.0), (12.5, -2.4)):
        plant = AeroelasticPlant(airspeed)
        x_ss, beta = plant.steady_state(math.radians(1.0))
        assert math.degrees(beta) == pytest.approx(beta_deg, abs=0.05)
        np.testing.assert_allclose(plant.derivative(x_ss, beta), 0.0, atol=1e-10)


@pytest.mark.parametrize("overrides, match", [
    ({"m": -1.0}, "'m' must be > 0"),
    ({"I_alpha": 0.0}, "'I_alpha' must be > 0"),
    ({"c_h": -0.1}, "'c_h' must be >= 0"),
    ({"rho": float("nan")}, "'rho' must be finite"),
    ({"k_h": float("inf")}, "'k_h' must be finite"),
    ({"k_alpha2": float("nan")}, "'k_alpha2' must be finite"),
    ({"k_alpha1": 0.0}, "'k_alpha1' must be > 0"),
    ({"mass": 3.0}, r"params.mass: unknown plant parameter"),
    ({"b": "wide"}, "'b' must be a number"),
])
def test_bad_parameters_name_the_parameter(overrides, match):
    with pytest.raises(ConfigError, match=match):
        PlantParameters.from_overrides(overrides)


@pytest.mark.parametrize("airspeed", [0.0, -3.0, float("nan"), float("inf"), "fast", True])
def test_bad_airspeed(airspeed):
    with pytest.raises(ConfigError, match="airspeed"):
        AeroelasticPlant(airspeed)
    with pytest.raises(ConfigError, match="airspeed"):
        check_airspeed(airspeed)
