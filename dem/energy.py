"""Elastic energy stored in the contact springs (for conservation checks)."""
from __future__ import annotations

import numpy as np

from .contact_laws import HERTZ
from .kernels import T_EMOD, T_HZ_POISS, T_HZ_SHEAR, T_KRATIO, T_LAW, T_RR
from .laws import hertz_hn, hertz_ks, pair_kn, pair_rbar, wall_kn


def _hertz_energy(overlap, fs, reff, g, nu):
    """(2/5)·hn·δ^(5/2) + ½Fs²/ks of Hertz contacts (ks at the current normal force)."""
    hn = np.array([hertz_hn.py_func(r, gg, n) for r, gg, n in zip(reff, g, nu)])
    overlap = np.maximum(overlap, 0.0)
    fn = hn * overlap ** 1.5
    ks = np.array([hertz_ks.py_func(f, r, gg, n) for f, r, gg, n in zip(fn, reff, g, nu)])
    with np.errstate(divide="ignore", invalid="ignore"):
        shear = np.where(ks > 0, 0.5 * fs ** 2 / ks, 0.0)
    return 0.4 * hn * overlap ** 2.5 + shear


def strain_energy(sim) -> float:
    """Σ ½Fn²/kn + ½Fs²/ks + ½M²/kr over particle and wall contacts (J per metre); a
    Hertz contact stores (2/5)·hn·δ^(5/2) + ½Fs²/ks.

    Uses the elastic normal force from the current geometry (the dashpot stores none).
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
        hz = table[T_LAW, a, b] == HERTZ
        if hz.any():
            e[hz] = _hertz_energy(overlap[hz], c.pp_fs[hz], pair_rbar.py_func(ri, rj)[hz],
                                  table[T_HZ_SHEAR, a, b][hz], table[T_HZ_POISS, a, b][hz])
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
        hz = table[T_LAW, a, b] == HERTZ
        if hz.any():  # the overlap from the wall's geometry, R* = r
            g, nu, r = table[T_HZ_SHEAR, a, b][hz], table[T_HZ_POISS, a, b][hz], p.radius[i][hz]
            hn = np.array([hertz_hn.py_func(x, y, z) for x, y, z in zip(r, g, nu)])
            gap = np.where(c.pw_fn[hz] > 0, (np.maximum(c.pw_fn[hz], 0) / hn) ** (2 / 3), 0.0)
            e[hz] = _hertz_energy(gap, c.pw_fs[hz], r, g, nu)
        energy += float(np.sum(e))
    return energy
