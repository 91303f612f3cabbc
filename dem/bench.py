"""Throughput benchmark: a dense polydisperse packing under continuous deformation.

Set-up: discs with diameters uniform within ±5 % of the mean on a slightly compressed
hexagonal lattice (about six contacts per disc) inside four walls; the box is deformed
in pure shear at constant area (top and bottom walls approach, side walls retreat) while
the discs start on the matching affine velocity field, so neighbour lists keep being
rebuilt. Linear law with friction, tangential history and rotation on, local damping.
"""
from __future__ import annotations

import math
import time

import numba
import numpy as np

from .materials import Material, Materials
from .simulation import Simulation
from .generate import box_walls
from .state import Particles


#: how far (in radii) each box edge moves per step
EDGE_STEP = 0.003
#: the largest share of the box's half height the walls may travel in a benchmark: further,
#: and the squeezed box throws discs out (a small box runs out of room first)
MAX_TRAVEL = 0.3


def max_benchmark_steps(n: int, radius: float = 0.005) -> int:
    """Warm-up and timed steps together that a benchmark of ``n`` discs can take before
    its walls have travelled :data:`MAX_TRAVEL` of the box's half height."""
    ncol = max(4, int(round(math.sqrt(n * math.sqrt(3) / 2))))
    nrow = max(4, int(math.ceil(n / ncol)))
    height = ((nrow - 1) * math.sqrt(3) / 2 + 1.0) * 2.0 * radius * 0.97
    return int(MAX_TRAVEL * 0.5 * height / (EDGE_STEP * radius))


def dense_shear_packing(n: int, seed: int = 0, radius: float = 0.005,
                        threads: int | None = None) -> Simulation:
    """Build the benchmark system with about ``n`` discs (rounded to full lattice rows)."""
    if n < 16:
        raise ValueError(f"bench particles = {n} is too small: allowed >= 16")
    rng = np.random.default_rng(seed)
    ncol = max(4, int(round(math.sqrt(n * math.sqrt(3) / 2))))
    nrow = max(4, int(math.ceil(n / ncol)))
    spacing = 2.0 * radius * 0.97  # 3 % closer than touching: a compressed packing
    k = np.arange(ncol * nrow)[:n]
    row, col = k // ncol, k % ncol
    x = (col + 0.5 * (row % 2) + 0.5) * spacing
    y = (row * math.sqrt(3) / 2 + 0.5) * spacing
    r = radius * (1.0 + 0.05 * rng.uniform(-1.0, 1.0, n))
    mats = Materials()
    soil = mats.add(Material("bench", density=2650.0, emod=1.0e8, kratio=1.5, fric=0.5,
                             damp=0.7))
    width = (ncol + 0.5) * spacing
    height = ((nrow - 1) * math.sqrt(3) / 2 + 1.0) * spacing
    walls = box_walls(0.0, 0.0, width, height, soil, mats)  # groups: bottom, right, top, left
    particles = Particles.create(np.column_stack([x, y]), r, soil, mats)
    sim = Simulation(particles, walls, mats, gravity=(0.0, 0.0), threads=threads,
                     sort_every=20)
    sim.rebuild()
    # pure shear: ε̇ chosen so the box edge moves EDGE_STEP of a radius per step, which
    # rebuilds the lists every few tens of steps (a fast, dense shear flow)
    rate = EDGE_STEP * radius / sim.dt / (0.5 * height)
    cx, cy = 0.5 * width, 0.5 * height
    particles.vel[:, 0] = rate * (particles.pos[:, 0] - cx)
    particles.vel[:, 1] = -rate * (particles.pos[:, 1] - cy)
    for g, (vx, vy) in enumerate([(0, rate * cy), (rate * cx, 0), (0, -rate * cy),
                                  (-rate * cx, 0)]):
        sim.set_group_velocity(g, vx, vy)
    return sim


def run_benchmark(particles: int = 20_000, steps: int = 2_000, threads: int | None = None,
                  seed: int = 0, warmup: int = 50) -> dict:
    """Time ``steps`` steps (after ``warmup`` steps that include JIT compilation)."""
    if steps < 1:
        raise ValueError(f"bench steps = {steps} is too small: allowed >= 1")
    room = max_benchmark_steps(particles) - warmup
    if steps > room:
        raise ValueError(f"bench steps = {steps} is too many for {particles} particles: the "
                         f"shearing box would squeeze its discs out; allowed <= {room} (more "
                         "particles allow more steps)")
    threads = numba.config.NUMBA_NUM_THREADS if threads is None else int(threads)
    sim = dense_shear_packing(particles, seed=seed, threads=threads)
    sim.cycle(warmup)
    rebuilds0 = sim.rebuilds
    t0 = time.perf_counter()
    sim.cycle(steps, every=steps)
    seconds = time.perf_counter() - t0
    n = sim.particles.n
    return {
        "particles": n,
        "steps": steps,
        "seconds": seconds,
        "particle_steps_per_s": n * steps / seconds,
        "contacts_per_particle": 2.0 * sim.contact_count() / n,
        "threads": threads,
        "rebuilds": sim.rebuilds - rebuilds0,
        "pairs_in_list_per_particle": sim.contacts.npairs / n,
        "dt_s": sim.dt,
        "numba": numba.__version__,
    }
