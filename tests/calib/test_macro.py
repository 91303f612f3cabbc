"""Macro-property extraction against synthetic curves with known answers."""
import math

import numpy as np
import pytest

from jackdem.calib.macro import e50, mohr_coulomb, oedometer_modulus, poisson_ratio


@pytest.mark.parametrize("c,phi", [(0.0, 30.0), (10.0, 10.0), (30.0, 22.0)])
def test_mohr_coulomb_recovers_c_and_phi_exactly(c, phi):
    s3 = np.array([50.0, 100.0, 200.0])
    n = math.tan(math.radians(45 + phi / 2)) ** 2
    s1 = s3 * n + 2 * c * math.sqrt(n)
    fit = mohr_coulomb(s3, s1)
    assert fit.c_kPa == pytest.approx(c, abs=1e-9)
    assert fit.phi_deg == pytest.approx(phi, abs=1e-9)
    assert fit.r_squared == pytest.approx(1.0)


def test_mohr_coulomb_rejects_bad_input():
    with pytest.raises(ValueError, match="two distinct"):
        mohr_coulomb([100, 100], [300, 310])
    with pytest.raises(ValueError, match="negative friction"):
        mohr_coulomb([50, 100, 200], [300, 310, 320])


def test_e50_and_poisson_from_synthetic_biaxial():
    eps = np.linspace(0, 0.05, 501)
    e_mod, q_peak = 20e3, 150.0  # kPa
    q = q_peak * np.tanh(e_mod * eps / q_peak)  # hyperbolic-like curve
    eps50 = math.atanh(0.5) * q_peak / e_mod
    assert e50(eps, q) == pytest.approx(0.5 * q_peak / eps50, rel=1e-3)
    nu = 0.3
    ev = eps - nu * eps  # ε_l = −ν·ε_a
    assert poisson_ratio(eps, ev, q) == pytest.approx(nu, rel=1e-9)


def test_oedometer_modulus_from_synthetic_curve():
    es = 12.5  # MPa
    strain = np.linspace(0, 0.05, 1001)
    stress = np.where(strain < 0.01, 5e3 * strain, 50 + es * 1e3 * (strain - 0.01))
    assert oedometer_modulus(stress, strain) == pytest.approx(es, rel=1e-6)
    with pytest.raises(ValueError, match="needs 200"):
        oedometer_modulus(stress[:20], strain[:20])
