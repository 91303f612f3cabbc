"""Measurements on a simulation state: the average stress in a window.

The average (Love–Weber) stress of the discs whose centres lie in a window of area A,

    σ = −(1/A) Σ_p Σ_c (x_c − x_p) ⊗ f_c,

with f_c the force on disc p at contact point x_c, compression positive (PFC's
measurement logic, Itasca PFC 6 ``measure``). Over a whole walled box in equilibrium
and without gravity it equals the stress the walls apply (the divergence theorem), which
is what the tests check.
"""
# Imported as jackdem.dem (since the namespace move). Numba's on-disk cache (cache=True)
# pickles references by module name, and keys its entries on this file's size and
# time, so this line also retires caches made under the old bare name `dem`.

from __future__ import annotations

import numpy as np
from numba import njit

from .kernels import segment_distance


@njit(cache=True)
def _contact_points(pos, index, seg, p1, p2):
    """Closest point on wall segment seg[k] to particle index[k] (rounded ends), as the
    wall kernel finds it: (m, 2)."""
    out = np.empty((index.shape[0], 2))
    for k in range(index.shape[0]):
        i, w = index[k], seg[k]
        out[k, 0], out[k, 1], _, _ = segment_distance(pos[i, 0], pos[i, 1], p1[w, 0],
                                                      p1[w, 1], p2[w, 0], p2[w, 1])
    return out


def window_stress(sim, box) -> dict:
    """Average stress (Pa, compression positive) of the discs with centres in ``box`` =
    (x0, y0, x1, y1), from the forces of the last step. Returns ``sxx``, ``syy``, ``sxy``
    (the symmetric part), ``discs`` counted and the window ``area_m2``."""
    x0, y0, x1, y1 = map(float, box)
    if not (x1 > x0 and y1 > y0):
        raise ValueError(f"window box = {box!r} must be (x0, y0, x1, y1) with x1 > x0, y1 > y0")
    p, c, w = sim.particles, sim.contacts, sim.walls
    inside = ((p.pos[:, 0] >= x0) & (p.pos[:, 0] < x1) & (p.pos[:, 1] >= y0)
              & (p.pos[:, 1] < y1))
    s = np.zeros((2, 2))
    if c.npairs:
        i, j = c.pair_i(), c.pp_j
        active = (c.pp_fn != 0) | (c.pp_fs != 0)
        i, j, fn, fs = i[active], j[active], c.pp_fn[active], c.pp_fs[active]
        dvec = p.pos[j] - p.pos[i]
        d = np.hypot(*dvec.T)
        n = dvec / d[:, None]
        t = np.column_stack([-n[:, 1], n[:, 0]])
        overlap = p.radius[i] + p.radius[j] - d
        # each disc's lever from its centre to the contact point, if the disc is inside
        lever = (np.where(inside[i], p.radius[i] - 0.5 * overlap, 0.0)
                 + np.where(inside[j], p.radius[j] - 0.5 * overlap, 0.0))
        f = fn[:, None] * n + fs[:, None] * t
        s += np.einsum("k,ka,kb->ab", lever, n, f)
    if c.pw_w.size:
        i = np.repeat(np.arange(p.n), np.diff(c.pw_start))
        active = ((c.pw_fn != 0) | (c.pw_fs != 0)) & inside[i]
        i, seg = i[active], c.pw_w[active]
        dvec = _contact_points(p.pos, i, seg, w.p1, w.p2) - p.pos[i]
        d = np.hypot(*dvec.T)
        n = dvec / d[:, None]
        t = np.column_stack([-n[:, 1], n[:, 0]])
        f = c.pw_fn[active][:, None] * n + c.pw_fs[active][:, None] * t
        s += np.einsum("k,ka,kb->ab", d, n, f)
    area = (x1 - x0) * (y1 - y0)
    s /= area
    return {"sxx": float(s[0, 0]), "syy": float(s[1, 1]), "sxy": float(0.5 * (s[0, 1] + s[1, 0])),
            "discs": int(inside.sum()), "area_m2": area}
