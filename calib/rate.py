"""Loading-rate study (paper Sec. 4.1.3, Figure 5): c and φ against the loading rate.

For each rate (and, separately, each density-scaling factor at the reference rate) the
biaxial tests run on the same specimens (one per seed); c and φ are fitted per seed and
averaged. A rate counts as *rate-independent* when it and every slower rate stay within
the tolerance (default 1 kPa and 0.5°) of the slowest rate. Density scaling multiplies the
inertial mass by f, which is dynamically the same as loading √f times faster, so the
inertial number I = γ̇·d·√(ρ·f/p) is reported beside every row.

Named loading protocols (by default the √σ3-scaled one,
:data:`calib.biaxial.SIGMA3_SCALED`) run on the same specimens and are checked against the
slowest rate with the same tolerance, so the study shows whether a protocol is
rate-independent, not only which constant rates are.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pandas as pd

from .biaxial import SIGMA3_SCALED, LoadingSettings
from .evaluate import DEFAULT_SIGMA3_KPA, biaxial_task, copy_specimen, fit_macro
from .executor import SerialExecutor
from .specimen import SoilSample, make_specimen

DEFAULT_RATES = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
DEFAULT_DENSITY_SCALES = (1.0, 4.0, 25.0, 100.0)
DEFAULT_PROTOCOLS = {"sigma3_scaled": SIGMA3_SCALED}


def rate_study(sample: SoilSample, rates=DEFAULT_RATES, density_scales=DEFAULT_DENSITY_SCALES,
               reference_rate: float = 0.02, sigma3_kPa=DEFAULT_SIGMA3_KPA,
               seeds=(0,), settings: LoadingSettings | None = None, executor=None,
               c_tol_kPa: float = 1.0, phi_tol_deg: float = 0.5, progress=None,
               protocols: dict[str, LoadingSettings] | None = None) -> dict:
    """Run the study; returns {"table": DataFrame, "rate_independent_below_m_s": float|None,
    "density_scale_ok": float, "protocols": {name: check}, "seconds": float}.

    Table rows: series ('rate', 'density_scale' or 'protocol'), label, rate_m_s (for a
    protocol: its speed at the lowest σ3), density_scale, c_kPa, phi_deg (means over
    seeds), c_std_kPa, phi_std_deg, e50_MPa, max_inertial_number, test_seconds.
    ``protocols`` defaults to the √σ3-scaled protocol; pass {} to skip it.
    """
    settings = settings or LoadingSettings()
    executor = executor or SerialExecutor()
    protocols = DEFAULT_PROTOCOLS if protocols is None else protocols
    t0 = time.perf_counter()
    constant = replace(settings, rate_reference_kPa=None, strain_rate=None,
                       strain_rate_unbonded=None)
    cases = [("rate", f"{r:g} m/s", replace(constant, rate=float(r), density_scale=1.0))
             for r in sorted(rates)]
    cases += [("density_scale", f"f = {f:g}", replace(constant, rate=float(reference_rate),
                                                      density_scale=float(f)))
              for f in sorted(density_scales)]
    # a protocol brings its rate, rate reference, density scale and timestep; strain limits
    # and the rest come from ``settings``, as for the other rows
    cases += [("protocol", name, replace(settings, rate=p.rate, strain_rate=p.strain_rate,
                                         strain_rate_unbonded=p.strain_rate_unbonded,
                                         rate_reference_kPa=p.rate_reference_kPa,
                                         density_scale=p.density_scale,
                                         timestep_safety=p.timestep_safety))
              for name, p in protocols.items()]
    specimens = {seed: make_specimen(sample, seed) for seed in seeds}
    futures = {}
    for series, label, load in cases:
        for seed, spec in specimens.items():
            for s3 in sigma3_kPa:
                futures[series, label, seed, s3] = executor.submit(
                    biaxial_task, sample, s3, load, copy_specimen(spec))
    rows = []
    for series, label, load in cases:
        fits, imax, seconds = [], 0.0, 0.0
        for seed in seeds:
            tests = [futures[series, label, seed, s3].result() for s3 in sigma3_kPa]
            fits.append(fit_macro(tests))
            imax = max(imax, max(t.max_inertial_number for t in tests))
            seconds += sum(t.seconds for t in tests)
        if progress is not None:
            progress.update(1)
        c = np.array([f.c_kPa for f in fits])
        phi = np.array([f.phi_deg for f in fits])
        rows.append({"series": series, "label": label,
                     "rate_m_s": load.platen_speed(min(sigma3_kPa)),
                     "density_scale": load.density_scale,
                     "rate_reference_kPa": load.rate_reference_kPa,
                     "c_kPa": c.mean(), "phi_deg": phi.mean(),
                     "c_std_kPa": c.std(ddof=1) if c.size > 1 else np.nan,
                     "phi_std_deg": phi.std(ddof=1) if phi.size > 1 else np.nan,
                     "c_seeds_kPa": c.tolist(), "phi_seeds_deg": phi.tolist(),
                     "e50_MPa": float(np.mean([f.e50_MPa for f in fits])),
                     "max_inertial_number": imax, "test_seconds": seconds,
                     "seeds": len(fits)})
    table = pd.DataFrame(rows)
    return {"table": table,
            "rate_independent_below_m_s": rate_independent_below(table, c_tol_kPa,
                                                                  phi_tol_deg),
            "density_scale_ok": largest_harmless_density_scale(table, c_tol_kPa, phi_tol_deg),
            "protocols": protocol_checks(table, c_tol_kPa, phi_tol_deg, sigma3_kPa),
            "protocol_settings": {label: load.describe() for series, label, load in cases
                                  if series == "protocol"},
            "tolerance": {"c_kPa": c_tol_kPa, "phi_deg": phi_tol_deg},
            "reference_rate_m_s": float(reference_rate),
            "seconds": time.perf_counter() - t0}


def _within(row, ref, c_tol, phi_tol) -> bool:
    return (abs(row["c_kPa"] - ref["c_kPa"]) <= c_tol
            and abs(row["phi_deg"] - ref["phi_deg"]) <= phi_tol)


def rate_independent_below(table: pd.DataFrame, c_tol: float, phi_tol: float):
    """Fastest rate such that it and all slower rates match the slowest within tolerance
    (None when even the second-slowest differs)."""
    series = table[table["series"] == "rate"].sort_values("rate_m_s")
    if len(series) < 2:
        return None
    ref = series.iloc[0]
    best = None
    for _, row in series.iloc[1:].iterrows():
        if not _within(row, ref, c_tol, phi_tol):
            break
        best = float(row["rate_m_s"])
    return best


def largest_harmless_density_scale(table: pd.DataFrame, c_tol: float, phi_tol: float) -> float:
    """Largest density-scaling factor whose c, φ match the unscaled test within tolerance
    (1.0 when none does)."""
    series = table[table["series"] == "density_scale"].sort_values("density_scale")
    ref = series[series["density_scale"] == 1.0]
    if ref.empty:
        return 1.0
    ref = ref.iloc[0]
    best = 1.0
    for _, row in series.iterrows():
        if row["density_scale"] <= 1.0:
            continue
        if not _within(row, ref, c_tol, phi_tol):
            break
        best = float(row["density_scale"])
    return best


def _sigma1(c_kPa, phi_deg, sigma3_kPa):
    """Mohr–Coulomb strength σ1 = σ3·tan²(45°+φ/2) + 2c·tan(45°+φ/2)."""
    t = np.tan(np.radians(45.0 + 0.5 * phi_deg))
    return np.asarray(sigma3_kPa) * t * t + 2.0 * c_kPa * t


def protocol_checks(table: pd.DataFrame, c_tol: float, phi_tol: float,
                    sigma3_kPa=DEFAULT_SIGMA3_KPA) -> dict:
    """Each protocol row against the slowest constant rate: the differences, and whether
    they are within the tolerance (None without a constant-rate row).

    c and φ trade off in a three-point fit, so the largest relative difference of the
    fitted strength σ1 at the tested σ3 is reported too: for a strongly cohesive soil
    (silty clay, c ≈ 300 kPa) it is the scale-aware measure."""
    rates = table[table["series"] == "rate"].sort_values("rate_m_s")
    checks = {}
    for _, row in table[table["series"] == "protocol"].iterrows():
        if rates.empty:
            checks[row["label"]] = None
            continue
        ref = rates.iloc[0]
        # the same specimens ran both: per-seed differences, with their standard error,
        # show how much of a difference is seed-to-seed chaos rather than the protocol
        paired = {}
        if "c_seeds_kPa" in row and len(row["c_seeds_kPa"]) > 1:
            dc = np.subtract(row["c_seeds_kPa"], ref["c_seeds_kPa"])
            dphi = np.subtract(row["phi_seeds_deg"], ref["phi_seeds_deg"])
            paired = {"delta_c_se_kPa": float(dc.std(ddof=1) / np.sqrt(dc.size)),
                      "delta_phi_se_deg": float(dphi.std(ddof=1) / np.sqrt(dphi.size))}
        checks[row["label"]] = {
            "reference_rate_m_s": float(ref["rate_m_s"]),
            "c_kPa": float(row["c_kPa"]), "phi_deg": float(row["phi_deg"]),
            "delta_c_kPa": float(row["c_kPa"] - ref["c_kPa"]),
            "delta_phi_deg": float(row["phi_deg"] - ref["phi_deg"]),
            "strength_difference_max": float(np.max(np.abs(
                _sigma1(row["c_kPa"], row["phi_deg"], sigma3_kPa)
                / _sigma1(ref["c_kPa"], ref["phi_deg"], sigma3_kPa) - 1.0))),
            **paired,
            "within_tolerance": bool(_within(row, ref, c_tol, phi_tol)),
            "max_inertial_number": float(row["max_inertial_number"]),
            "test_seconds": float(row["test_seconds"]),
            "reference_test_seconds": float(ref["test_seconds"])}
    return checks
