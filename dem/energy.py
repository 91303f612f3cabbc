"""Elastic energy stored in the contact springs (for conservation checks)."""
from __future__ import annotations

import numpy as np

from .kernels import T_EMOD, T_KRATIO, T_RR


def strain_energy(sim) -> float:
    """Σ ½Fn²/kn + ½Fs²/ks + ½M²/kr over particle and wall contacts (J per metre).

    Uses the linear normal force kn·δ from the current geometry (the dashpot stores none).
    """
    p, c, w, table = sim.particles, sim.contacts, sim.walls, sim._table
    energy = 0.0
    if c.npairs:
        i, j = c.pair_i(), c.pp_j
        ri, rj = p.radius[i], p.radius[j]
        rsum = ri + rj
        d = np.hypot(*(p.pos[j] - p.pos[i]).T)
        overlap = rsum - d
        a, b = p.material[i], p.material[j]
        kn = 2.0 * np.minimum(ri, rj) * table[T_EMOD, a, b] / rsum
        ks = kn / table[T_KRATIO, a, b]
        active = (overlap > 0) | (c.pp_bond != 0)
        reff = ri * rj / rsum
        kr = ks * reff**2
        e = 0.5 * kn * overlap**2 + 0.5 * c.pp_fs**2 / ks
        with np.errstate(divide="ignore", invalid="ignore"):
            e += np.where(table[T_RR, a, b] > 0, 0.5 * c.pp_mr**2 / kr, 0.0)
        energy += float(np.sum(e[active]))
    if c.pw_w.size:
        i = np.repeat(np.arange(p.n), np.diff(c.pw_start))
        a, b = p.material[i], w.material[c.pw_w]
        kn = 2.0 * table[T_EMOD, a, b]
        ks = kn / table[T_KRATIO, a, b]
        overlap = np.where(c.pw_fn != 0, c.pw_fn / kn, 0.0)
        energy += float(np.sum(0.5 * kn * overlap**2 + 0.5 * c.pw_fs**2 / ks))
    return energy
