"""Elastic energy stored in the contact springs (for conservation checks)."""
from __future__ import annotations

import numpy as np

from .kernels import T_EMOD, T_KRATIO, T_RR
from .laws import pair_kn, pair_rbar, wall_kn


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
        kn = pair_kn.py_func(ri, rj, table[T_EMOD, a, b])
        ks = kn / table[T_KRATIO, a, b]
        active = (overlap > 0) | (c.pp_bond != 0)
        kr = ks * pair_rbar.py_func(ri, rj) ** 2
        e = 0.5 * kn * overlap**2 + 0.5 * c.pp_fs**2 / ks
        with np.errstate(divide="ignore", invalid="ignore"):
            e += np.where(table[T_RR, a, b] > 0, 0.5 * c.pp_mr**2 / kr, 0.0)
        energy += float(np.sum(e[active]))
    if c.pw_w.size:
        i = np.repeat(np.arange(p.n), np.diff(c.pw_start))
        a, b = p.material[i], w.material[c.pw_w]
        kn = wall_kn.py_func(table[T_EMOD, a, b])
        ks = kn / table[T_KRATIO, a, b]
        overlap = np.where(c.pw_fn != 0, c.pw_fn / kn, 0.0)
        e = 0.5 * kn * overlap**2 + 0.5 * c.pw_fs**2 / ks
        kr = ks * p.radius[i] ** 2  # R̄ = r at a wall, as in the wall kernel
        with np.errstate(divide="ignore", invalid="ignore"):
            e += np.where(table[T_RR, a, b] > 0, 0.5 * c.pw_mr**2 / kr, 0.0)
        energy += float(np.sum(e))
    return energy
