"""Verlet pair lists with a skin, built by cell binning; history carried over rebuilds.

A pair (i < j) enters the list when its gap is below ``skin``. The list stays valid while
no particle (and no wall) has moved more than skin/2 since the rebuild. Cells are at
least 2·r_max + skin wide, so every candidate lies in the 3×3 block of cells around a
particle. Rows are sorted by j, so the old history is found by binary search.
"""
# Imported as jackdem.dem (since the namespace move). Numba's on-disk cache (cache=True)
# pickles references by module name, and keys its entries on this file's size and
# time, so this line also retires caches made under the old bare name `dem`.

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .constants import WALL_BONDED
from .contact_laws import HERTZ, HERTZ_BOUND_OVERLAP
from .kernels import T_HZ_POISS as HZ_NU
from .kernels import T_HZ_SHEAR as HZ_G
from .kernels import T_LAW as LAW_ROW
from .kernels import segment_distance
from .laws import hertz_hn, hertz_ks, pair_rbar, wall_kn


@njit(cache=True)
def bin_particles(pos, cell_size, xmin, ymin, ncx, ncy):
    """Counting sort of particles into cells. Returns (cell_of, cell_start, cell_items)."""
    n = pos.shape[0]
    cell_of = np.empty(n, np.int64)
    counts = np.zeros(ncx * ncy + 1, np.int64)
    for i in range(n):
        cx = min(max(int((pos[i, 0] - xmin) / cell_size), 0), ncx - 1)
        cy = min(max(int((pos[i, 1] - ymin) / cell_size), 0), ncy - 1)
        c = cy * ncx + cx
        cell_of[i] = c
        counts[c + 1] += 1
    for c in range(ncx * ncy):
        counts[c + 1] += counts[c]
    cell_start = counts.copy()
    fill = counts[:-1].copy()
    items = np.empty(n, np.int64)
    for i in range(n):
        c = cell_of[i]
        items[fill[c]] = i
        fill[c] += 1
    return cell_of, cell_start, items


@njit(cache=True)
def _bounds(pos, radius):
    xmin = ymin = np.inf
    xmax = ymax = -np.inf
    rmax = 0.0
    for i in range(pos.shape[0]):
        xmin = min(xmin, pos[i, 0])
        xmax = max(xmax, pos[i, 0])
        ymin = min(ymin, pos[i, 1])
        ymax = max(ymax, pos[i, 1])
        rmax = max(rmax, radius[i])
    return xmin, ymin, xmax, ymax, rmax


def grid_for(pos: np.ndarray, radius: np.ndarray, skin: float):
    """Cell grid covering the particles: (cell_size, xmin, ymin, ncx, ncy)."""
    n = pos.shape[0]
    xmin, ymin, xmax, ymax, rmax = _bounds(pos, radius)
    cell = 2.0 * rmax + skin
    xmin, ymin, xmax, ymax = xmin - cell, ymin - cell, xmax + cell, ymax + cell
    ncx = max(1, int(math.ceil((xmax - xmin) / cell)))
    ncy = max(1, int(math.ceil((ymax - ymin) / cell)))
    # a few huge cells are better than millions of empty ones for sparse systems
    while ncx * ncy > 4 * n + 16:
        cell *= 1.5
        ncx = max(1, int(math.ceil((xmax - xmin) / cell)))
        ncy = max(1, int(math.ceil((ymax - ymin) / cell)))
    return cell, float(xmin), float(ymin), ncx, ncy


@njit(parallel=True, cache=True)
def _scan_pairs(pos, radius, skin, cell_of, cell_start, items, ncx, ncy, counts, out_j, offsets,
                fill):
    n = pos.shape[0]
    for i in prange(n):
        c = cell_of[i]
        cx = c % ncx
        cy = c // ncx
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = radius[i]
        cnt = 0
        base = offsets[i] if fill else 0
        for oy in range(-1, 2):
            y = cy + oy
            if y < 0 or y >= ncy:
                continue
            for ox in range(-1, 2):
                x = cx + ox
                if x < 0 or x >= ncx:
                    continue
                cc = y * ncx + x
                for q in range(cell_start[cc], cell_start[cc + 1]):
                    j = items[q]
                    if j <= i:
                        continue
                    dx = pos[j, 0] - xi
                    dy = pos[j, 1] - yi
                    cut = ri + radius[j] + skin
                    if dx * dx + dy * dy < cut * cut:
                        if fill:
                            out_j[base + cnt] = j
                        cnt += 1
        if fill:
            # insertion sort of the row by j (rows are short)
            for a in range(base + 1, base + cnt):
                v = out_j[a]
                b = a - 1
                while b >= base and out_j[b] > v:
                    out_j[b + 1] = out_j[b]
                    b -= 1
                out_j[b + 1] = v
        else:
            counts[i] = cnt


@njit(parallel=True, cache=True)
def _carry_history(new_start, new_j, old_start, old_j, old_fs, old_mr, old_bond,
                   new_fs, new_mr, new_bond):
    n = new_start.shape[0] - 1
    for i in prange(n):
        lo0 = old_start[i]
        hi0 = old_start[i + 1]
        for k in range(new_start[i], new_start[i + 1]):
            j = new_j[k]
            lo = lo0
            hi = hi0
            while lo < hi:  # binary search for j in the old sorted row
                mid = (lo + hi) // 2
                if old_j[mid] < j:
                    lo = mid + 1
                else:
                    hi = mid
            if lo < hi0 and old_j[lo] == j:
                new_fs[k] = old_fs[lo]
                new_mr[k] = old_mr[lo]
                new_bond[k] = old_bond[lo]


def build_pair_list(pos, radius, skin, old_start, old_j, old_fs, old_mr, old_bond):
    """New particle pair list with history carried over from the old one."""
    n = pos.shape[0]
    if n == 0:
        z = np.zeros(0)
        return (np.zeros(1, np.int64), np.zeros(0, np.int64), z, z.copy(),
                np.zeros(0, np.uint8), 0)
    cell, xmin, ymin, ncx, ncy = grid_for(pos, radius, skin)
    cell_of, cell_start, items = bin_particles(pos, cell, xmin, ymin, ncx, ncy)
    counts = np.zeros(n, np.int64)
    dummy = np.zeros(0, np.int64)
    _scan_pairs(pos, radius, skin, cell_of, cell_start, items, ncx, ncy, counts, dummy, dummy,
                False)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    new_j = np.empty(start[-1], np.int64)
    _scan_pairs(pos, radius, skin, cell_of, cell_start, items, ncx, ncy, counts, new_j, start,
                True)
    m = new_j.shape[0]
    fs = np.zeros(m)
    mr = np.zeros(m)
    bond = np.zeros(m, np.uint8)
    _carry_history(start, new_j, old_start, old_j, old_fs, old_mr, old_bond, fs, mr, bond)
    lost_bonds = int(old_bond.sum(dtype=np.int64)) - int(bond.sum(dtype=np.int64))
    return start, new_j, fs, mr, bond, lost_bonds


@njit(parallel=True, cache=True)
def _scan_walls(pos, radius, skin, p1, p2, counts, offsets, out_w, fill):
    n = pos.shape[0]
    for i in prange(n):
        cnt = 0
        base = offsets[i] if fill else 0
        for w in range(p1.shape[0]):
            qx, qy, _, _ = segment_distance(pos[i, 0], pos[i, 1], p1[w, 0], p1[w, 1], p2[w, 0],
                                            p2[w, 1])
            dx = qx - pos[i, 0]
            dy = qy - pos[i, 1]
            cut = radius[i] + skin
            if dx * dx + dy * dy < cut * cut:
                if fill:
                    out_w[base + cnt] = w
                cnt += 1
        if not fill:
            counts[i] = cnt


@njit(parallel=True, cache=True)
def _carry_wall_history(new_start, new_w, old_start, old_w, old_fs, old_mr, old_bond,
                        new_fs, new_mr, new_bond):
    n = new_start.shape[0] - 1
    for i in prange(n):
        for k in range(new_start[i], new_start[i + 1]):
            for q in range(old_start[i], old_start[i + 1]):
                if old_w[q] == new_w[k]:
                    new_fs[k] = old_fs[q]
                    new_mr[k] = old_mr[q]
                    new_bond[k] = old_bond[q]
                    break


def build_wall_list(pos, radius, skin, p1, p2, old_start, old_w, old_fs, old_mr, old_bond):
    """New particle–wall pair list with history (shear force, rolling moment, contact
    state) carried over. Returns (start, w, fs, mr, bond, lost wall bonds)."""
    n = pos.shape[0]
    counts = np.zeros(n, np.int64)
    dummy = np.zeros(0, np.int64)
    lost = int(np.count_nonzero(old_bond == WALL_BONDED))
    if p1.shape[0] == 0 or n == 0:
        return (np.zeros(n + 1, np.int64), dummy.copy(), np.zeros(0), np.zeros(0),
                np.zeros(0, np.uint8), lost)
    _scan_walls(pos, radius, skin, p1, p2, counts, dummy, dummy, False)
    start = np.zeros(n + 1, np.int64)
    np.cumsum(counts, out=start[1:])
    new_w = np.empty(start[-1], np.int64)
    _scan_walls(pos, radius, skin, p1, p2, counts, start, new_w, True)
    fs = np.zeros(new_w.shape[0])
    mr = np.zeros(new_w.shape[0])
    bond = np.zeros(new_w.shape[0], np.uint8)
    _carry_wall_history(start, new_w, old_start, old_w, old_fs, old_mr, old_bond, fs, mr,
                        bond)
    lost -= int(np.count_nonzero(bond == WALL_BONDED))
    return start, new_w, fs, mr, bond, lost


def spatial_order(pos: np.ndarray, radius: np.ndarray, skin: float) -> np.ndarray:
    """Permutation that sorts particles by cell (row-major), stable within a cell."""
    cell, xmin, ymin, ncx, ncy = grid_for(pos, radius, skin)
    cell_of, _, _ = bin_particles(pos, cell, xmin, ymin, ncx, ncy)
    return np.argsort(cell_of, kind="stable")


@njit(cache=True)
def _hertz_bound(reff, g, nu):
    """kn_t + 3·ks of a Hertz contact at overlap HERTZ_BOUND_OVERLAP·R*."""
    overlap = HERTZ_BOUND_OVERLAP * reff
    fn = hertz_hn(reff, g, nu) * overlap ** 1.5
    return 1.5 * hertz_hn(reff, g, nu) * math.sqrt(overlap) + 3.0 * hertz_ks(fn, reff, g, nu)


@njit(cache=True)
def critical_timestep(radius, mass_in, material, table, pp_start, pp_j, pw_start, pw_w,
                      wmaterial):
    """PFC-style critical timestep min_i sqrt(m_i / Σ(kn + 3·ks)).

    The sum runs over every pair in the Verlet lists, touching or not: each may become a
    contact before the next rebuild, so the bound stays valid until then. 3·ks covers the
    combined translational and rotational shear mode of a disc (1/m + a²/I = 3/m). A
    particle without neighbours counts as touching one equal disc of its material.

    A Hertz pair's stiffness grows with its overlap: it counts with its tangent stiffness
    at an overlap of HERTZ_BOUND_OVERLAP × R* (dem.contact_laws; the law's declared
    bound, valid while overlaps stay below that).
    """
    n = radius.shape[0]
    ksum = np.zeros(n)
    for i in range(n):
        a = material[i]
        for k in range(pp_start[i], pp_start[i + 1]):
            j = pp_j[k]
            b = material[j]
            if table[LAW_ROW, a, b] == HERTZ:
                kk = _hertz_bound(pair_rbar(radius[i], radius[j]), table[HZ_G, a, b],
                                  table[HZ_NU, a, b])
                ksum[i] += kk
                ksum[j] += kk
                continue
            # kn of pair_kn, written with a division: one ulp of dt sends a chaotic
            # packing elsewhere, and the shipped calibrations were verified with this
            # rounding (the kernels keep pair_kn's multiply-by-reciprocal)
            kn = 2.0 * min(radius[i], radius[j]) * table[0, a, b] / (radius[i] + radius[j])
            kk = kn + 3.0 * kn / table[1, a, b]
            ksum[i] += kk
            ksum[j] += kk
        for k in range(pw_start[i], pw_start[i + 1]):
            b = wmaterial[pw_w[k]]
            if table[LAW_ROW, a, b] == HERTZ:
                ksum[i] += _hertz_bound(radius[i], table[HZ_G, a, b], table[HZ_NU, a, b])
                continue
            kn = wall_kn(table[0, a, b])
            ksum[i] += kn + 3.0 * kn / table[1, a, b]
    best = np.inf
    for i in range(n):
        k = ksum[i]
        if k == 0.0:
            a = material[i]
            if table[LAW_ROW, a, a] == HERTZ:
                k = _hertz_bound(0.5 * radius[i], table[HZ_G, a, a], table[HZ_NU, a, a])
            else:
                k = table[0, a, a] * (1.0 + 3.0 / table[1, a, a])
        best = min(best, math.sqrt(mass_in[i] / k))
    return best
