"""Macro properties from lab-test curves: Mohr–Coulomb c and φ, E50, ν, Es.

Pure functions on arrays (stresses in kPa, strains dimensionless, compression positive);
the numerical lab tests that produce the curves build on these.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class MohrCoulombFit:
    """Least-squares fit of σ1 = σ3·Nφ + 2c·√Nφ, Nφ = tan²(45° + φ/2)."""

    c_kPa: float
    phi_deg: float
    r_squared: float
    residuals_kPa: tuple[float, ...]


def mohr_coulomb(sigma3_kPa, sigma1_peak_kPa) -> MohrCoulombFit:
    """c and φ from peak σ1 at several confining stresses σ3 (at least two distinct)."""
    s3 = np.asarray(sigma3_kPa, dtype=float)
    s1 = np.asarray(sigma1_peak_kPa, dtype=float)
    if s3.shape != s1.shape or s3.ndim != 1:
        raise ValueError(f"sigma3 and sigma1 must be 1-D arrays of one length, got {s3.shape} "
                         f"and {s1.shape}")
    if np.unique(s3).size < 2:
        raise ValueError(f"sigma3 = {s3.tolist()} needs at least two distinct values")
    if np.any(s1 < s3):
        raise ValueError("sigma1 must be >= sigma3 at every confining stress")
    slope, intercept = np.polyfit(s3, s1, 1)
    if slope < 1.0:
        raise ValueError(f"Mohr–Coulomb fit gave N_phi = {slope:.4f} < 1 (negative friction "
                         "angle): the peaks do not grow with confinement")
    phi = 2.0 * (math.degrees(math.atan(math.sqrt(slope))) - 45.0)
    c = intercept / (2.0 * math.sqrt(slope))
    fitted = slope * s3 + intercept
    ss_res = float(np.sum((s1 - fitted) ** 2))
    ss_tot = float(np.sum((s1 - s1.mean()) ** 2))
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else 1.0
    return MohrCoulombFit(float(c), float(phi), r2, tuple((s1 - fitted).tolist()))


def friction_angle_cohesionless(sigma3_kPa, sigma1_peak_kPa) -> float:
    """φ (°) of the fit with c = 0: least squares of σ1 = Nφ·σ3 through the origin,
    Nφ = Σσ1σ3 / Σσ3². This is the usual reading of a "/" for c in a site table (paper
    Table 1, layers ③ and ⑤): the soil's strength as friction alone."""
    s3 = np.asarray(sigma3_kPa, dtype=float)
    s1 = np.asarray(sigma1_peak_kPa, dtype=float)
    if s3.shape != s1.shape or s3.ndim != 1 or s3.size < 1 or np.any(s3 <= 0):
        raise ValueError(f"sigma3 = {s3.tolist()} must be positive confining stresses, one "
                         "per sigma1 value")
    n_phi = float(np.dot(s1, s3) / np.dot(s3, s3))
    if n_phi < 1.0:
        raise ValueError(f"c = 0 fit gave N_phi = {n_phi:.4f} < 1 (negative friction angle)")
    return 2.0 * (math.degrees(math.atan(math.sqrt(n_phi))) - 45.0)


def _first_crossing(x, y, level):
    """x where y first reaches ``level`` (linear interpolation)."""
    idx = int(np.argmax(y >= level))
    if y[idx] < level:
        raise ValueError(f"the curve never reaches {level}")
    if idx == 0:
        return float(x[0])
    x0, x1, y0, y1 = x[idx - 1], x[idx], y[idx - 1], y[idx]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0))


def e50(axial_strain, q_kPa) -> float:
    """Secant modulus (kPa) from the start of shearing to half the peak deviator stress."""
    eps = np.asarray(axial_strain, float) - float(axial_strain[0])
    q = np.asarray(q_kPa, float) - float(q_kPa[0])
    half = 0.5 * q.max()
    if half <= 0:
        raise ValueError("q never rises above its start: no E50")
    eps50 = _first_crossing(eps, q, half)
    if eps50 <= 0:
        raise ValueError("q reached half its peak at zero strain: no E50")
    return half / eps50


def poisson_ratio(axial_strain, volumetric_strain, q_kPa) -> float:
    """ν at half the peak deviator stress, from the strains of a biaxial test.

    2D (per unit thickness): ε_v = ε_a + ε_l, so ε_l = ε_v − ε_a and ν = −Δε_l/Δε_a,
    both measured from the start of shearing (compression positive).
    """
    ea = np.asarray(axial_strain, float) - float(axial_strain[0])
    ev = np.asarray(volumetric_strain, float) - float(volumetric_strain[0])
    q = np.asarray(q_kPa, float) - float(q_kPa[0])
    e_half = _first_crossing(ea, q, 0.5 * q.max())
    if e_half <= 0:
        raise ValueError("no axial strain before half the peak: no Poisson's ratio")
    ev_half = float(np.interp(e_half, ea, ev))
    return -(ev_half - e_half) / e_half


def oedometer_modulus(stress_kPa, strain, low_kPa: float = 100.0, high_kPa: float = 200.0) -> float:
    """Es(1-2) in MPa: Δσ/Δε between ``low_kPa`` and ``high_kPa`` on the loading curve
    (GB 50007 "modulus of compressibility", the Es of paper Table 1)."""
    s = np.asarray(stress_kPa, float)
    e = np.asarray(strain, float)
    if s.max() < high_kPa:
        raise ValueError(f"the oedometer curve reaches only {s.max():.1f} kPa; Es needs "
                         f"{high_kPa} kPa")
    e_low = _first_crossing(e, s, low_kPa)
    e_high = _first_crossing(e, s, high_kPa)
    if e_high <= e_low:
        raise ValueError("strain did not grow between the two stress levels")
    return (high_kPa - low_kPa) / (e_high - e_low) / 1000.0
