"""Sphere packings for the 3D engine: random sequential addition in a box, seeded.

Spheres with radii uniform in [rmin, rmax] are placed one after another at random
positions inside the box, each kept only where it overlaps no sphere placed before
(checked on a cell grid), until the solid fraction reaches ``solid_fraction`` or
``attempts`` placements in a row fail. Random sequential addition jams near 0.38 in 3D,
so a denser packing is made by settling or compressing this one, as in PFC's
``ball generate`` followed by cycling.
"""
from __future__ import annotations

import math

import numpy as np

#: random sequential addition of spheres jams near this solid fraction (Torquato 2006)
RSA_JAMMING = 0.38


def random_packing(lo, hi, rmin: float, rmax: float, solid_fraction: float = 0.3,
                   seed: int = 0, attempts: int = 20_000):
    """(centres (n, 3), radii (n,)) of non-overlapping spheres inside the box [lo, hi]."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    if not 0 < rmin <= rmax:
        raise ValueError(f"random_packing radii {rmin!r}..{rmax!r}: allowed 0 < rmin <= rmax")
    if np.any(hi - lo <= 2 * rmax):
        raise ValueError("random_packing: the box is too small for one sphere of rmax")
    if not 0 < solid_fraction < RSA_JAMMING:
        raise ValueError(f"random_packing solid_fraction = {solid_fraction!r}: allowed "
                         f"(0, {RSA_JAMMING}) (random addition jams near {RSA_JAMMING}; "
                         "settle or compress for more)")
    rng = np.random.default_rng(seed)
    volume = float(np.prod(hi - lo))
    cell = 2 * rmax
    shape = np.maximum(((hi - lo) / cell).astype(int), 1)
    grid: dict[tuple, list[int]] = {}
    centres, radii = [], []
    solid, misses = 0.0, 0
    while solid < solid_fraction * volume and misses < attempts:
        r = rng.uniform(rmin, rmax)
        c = lo + r + rng.random(3) * (hi - lo - 2 * r)
        key = tuple(np.minimum(((c - lo) / cell).astype(int), shape - 1))
        clash = False
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for k in grid.get((key[0] + dx, key[1] + dy, key[2] + dz), ()):
                        if np.sum((centres[k] - c) ** 2) < (radii[k] + r) ** 2:
                            clash = True
                            break
                    if clash:
                        break
                if clash:
                    break
            if clash:
                break
        if clash:
            misses += 1
            continue
        misses = 0
        grid.setdefault(key, []).append(len(radii))
        centres.append(c)
        radii.append(r)
        solid += 4 / 3 * math.pi * r ** 3
    return np.array(centres).reshape(-1, 3), np.array(radii)
