"""How likely a verification lands within a fraction of its tolerances (issue 22's "within
half"), given what the calibration knows at its answer.

A verified mean differs from its target by the answer's own error (the posterior SD at the
answer) plus the verification's sampling error (the specimens' covariance / n). The outputs
of one specimen are not independent (a specimen stronger at low confinement has a higher c
and a lower φ), so they are drawn jointly, by Monte Carlo with a fixed seed; the posterior
errors are taken as independent between outputs. ``posterior_scale = 0`` asks what a
*perfect* answer (the truth exactly on every target) would verify at: the floor that no
calibrator can beat with these specimens and this many seeds.
"""
from __future__ import annotations

import numpy as np

DRAWS = 200_000


def verification_odds(tolerances: dict, values: dict, posterior_sd: dict,
                      fraction: float = 0.5, n: int | None = None,
                      posterior_scale: float = 1.0, seed: int = 0,
                      draws: int = DRAWS) -> float:
    """P(every output's verified mean within ``fraction`` × its tolerance).

    tolerances: output → tolerance; values: output → the verification specimens' values
    (one list per output, the same specimens in the same order; their covariance stands
    for a specimen's scatter); posterior_sd: output → SD at the answer; n: seeds of the
    verification asked about (default: as many as ``values`` holds).
    """
    outputs = list(tolerances)
    if not outputs:
        raise ValueError("no target outputs: nothing to be within")
    missing = [o for o in outputs if o not in values or o not in posterior_sd]
    if missing:
        raise ValueError(f"outputs {missing} lack specimen values or a posterior SD")
    table = np.array([values[o] for o in outputs], float)
    if table.ndim != 2 or table.shape[1] < 2 or not np.all(np.isfinite(table)):
        raise ValueError(f"specimen values must be at least two finite numbers per output, "
                         f"the same count for each; got shape {table.shape}")
    n = table.shape[1] if n is None else int(n)
    if n < 1 or not (0.0 < fraction) or posterior_scale < 0.0:
        raise ValueError(f"n = {n}, fraction = {fraction}, posterior_scale = "
                         f"{posterior_scale}: allowed n >= 1, fraction > 0, scale >= 0")
    tol = np.array([tolerances[o] for o in outputs], float)
    post = posterior_scale * np.array([posterior_sd[o] or 0.0 for o in outputs], float)
    cov = np.atleast_2d(np.cov(table)) / n + np.diag(post ** 2)
    # eigen-factor, not Cholesky: two perfectly correlated outputs are a singular covariance
    w, v = np.linalg.eigh(cov)
    factor = v * np.sqrt(np.clip(w, 0.0, None))
    z = np.random.default_rng(seed).standard_normal((draws, len(outputs)))
    errors = z @ factor.T
    return float(np.mean(np.all(np.abs(errors) <= fraction * tol, axis=1)))
