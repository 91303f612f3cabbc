"""Loading-rate study (paper Sec. 4.1.3, Figure 5): c and φ against the loading rate.

For each rate (and, separately, each density-scaling factor at the reference rate) the
biaxial tests run on the same specimens (one per seed); c and φ are fitted per seed and
averaged. A rate counts as *rate-independent* when it and every slower rate stay within
the tolerance (default 1 kPa and 0.5°) of the slowest rate. Density scaling multiplies the
inertial mass by f, which is dynamically the same as loading √f times faster, so the
inertial number I = γ̇·d·√(ρ·f/p) is reported beside every row.
"""
from __future__ import annotations

import time
from dataclasses import replace

import numpy as np
import pandas as pd

from .biaxial import LoadingSettings
from .evaluate import DEFAULT_SIGMA3_KPA, biaxial_task, copy_specimen, fit_macro
from .executor import SerialExecutor
from .specimen import SoilSample, make_specimen

DEFAULT_RATES = (0.005, 0.01, 0.02, 0.05, 0.1, 0.2)
DEFAULT_DENSITY_SCALES = (1.0, 4.0, 25.0, 100.0)


def rate_study(sample: SoilSample, rates=DEFAULT_RATES, density_scales=DEFAULT_DENSITY_SCALES,
               reference_rate: float = 0.02, sigma3_kPa=DEFAULT_SIGMA3_KPA,
               seeds=(0,), settings: LoadingSettings | None = None, executor=None,
               c_tol_kPa: float = 1.0, phi_tol_deg: float = 0.5, progress=None) -> dict:
    """Run the study; returns {"table": DataFrame, "rate_independent_below_m_s": float|None,
    "density_scale_ok": float, "seconds": float}.

    Table rows: series ('rate' or 'density_scale'), rate_m_s, density_scale, c_kPa, phi_deg
    (means over seeds), c_std_kPa, phi_std_deg, e50_MPa, max_inertial_number, test_seconds.
    """
    settings = settings or LoadingSettings()
    executor = executor or SerialExecutor()
    t0 = time.perf_counter()
    cases = [("rate", float(r), 1.0) for r in sorted(rates)]
    cases += [("density_scale", float(reference_rate), float(f)) for f in sorted(density_scales)]
    specimens = {seed: make_specimen(sample, seed) for seed in seeds}
    futures = {}
    for case in cases:
        load = replace(settings, rate=case[1], density_scale=case[2])
        for seed, spec in specimens.items():
            for s3 in sigma3_kPa:
                futures[case, seed, s3] = executor.submit(biaxial_task, sample, s3, load,
                                                          copy_specimen(spec))
    rows = []
    for case in cases:
        fits, imax, seconds = [], 0.0, 0.0
        for seed in seeds:
            tests = [futures[case, seed, s3].result() for s3 in sigma3_kPa]
            fits.append(fit_macro(tests))
            imax = max(imax, max(t.max_inertial_number for t in tests))
            seconds += sum(t.seconds for t in tests)
        if progress is not None:
            progress.update(1)
        c = np.array([f.c_kPa for f in fits])
        phi = np.array([f.phi_deg for f in fits])
        rows.append({"series": case[0], "rate_m_s": case[1], "density_scale": case[2],
                     "c_kPa": c.mean(), "phi_deg": phi.mean(),
                     "c_std_kPa": c.std(ddof=1) if c.size > 1 else np.nan,
                     "phi_std_deg": phi.std(ddof=1) if phi.size > 1 else np.nan,
                     "e50_MPa": float(np.mean([f.e50_MPa for f in fits])),
                     "max_inertial_number": imax, "test_seconds": seconds,
                     "seeds": len(fits)})
    table = pd.DataFrame(rows)
    return {"table": table,
            "rate_independent_below_m_s": rate_independent_below(table, c_tol_kPa,
                                                                  phi_tol_deg),
            "density_scale_ok": largest_harmless_density_scale(table, c_tol_kPa, phi_tol_deg),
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
