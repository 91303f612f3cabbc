"""Throughput of the 3D sphere engine (issue 43, first slice), beside the 2D bench.

A box of plane walls holds N equal spheres on a simple cubic lattice at 99.9 % of
touching distance, so every lattice neighbour is in contact (6 per sphere, the walls
pressing the outer layers), with small random velocities and no gravity; linear law with
friction 0.5 and shear history, local damping 0.7. Compilation is excluded. A dense
random packing (the 2D bench's) needs the 3D generator, which is not built yet.

    python benchmarks/sphere_throughput.py [--spheres 8000] [--steps 1000] [--threads 2]

Prints particle-steps per second, contacts per sphere and rebuilds. Run
`jackdem bench --particles 20000 --steps 2000 --threads 2` in the same session to
compare machines.
"""
import argparse
import time

import numba
import numpy as np

from jackdem.dem import Material
from jackdem.dem.sphere import SphereSimulation


def packing(n: int, seed: int = 0) -> SphereSimulation:
    rng = np.random.default_rng(seed)
    side = int(round(n ** (1 / 3)))
    r = 0.01
    spacing = 2 * r * 0.999
    length = side * spacing + 2 * r - spacing
    s = SphereSimulation([-r] * 3, [length + r] * 3, gravity=(0, 0, 0))
    m = s.material(Material(emod=1e7, kratio=1.5, fric=0.5, damp=0.7))
    for axis in range(3):
        for at, sign in ((0.0, 1.0), (length, -1.0)):
            point, normal = np.zeros(3), np.zeros(3)
            point[axis], normal[axis] = at, sign
            s.add_plane(point, normal, material=m)
    grid = np.stack(np.meshgrid(*[r * 0.999 + spacing * np.arange(side)] * 3,
                                indexing="ij"), -1).reshape(-1, 3)
    s.add_spheres(grid, r, material=m, v=rng.normal(0, 0.01, grid.shape))
    return s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, default=8000)
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--threads", type=int, default=None)
    args = parser.parse_args()
    if args.threads:
        numba.set_num_threads(args.threads)
    warm = packing(64)
    warm.run(20)  # compile
    s = packing(args.spheres)
    s.set_timestep(safety=0.1)
    s.run(10)
    t0 = time.perf_counter()
    rebuilds = s.rebuilds
    s.run(args.steps)
    seconds = time.perf_counter() - t0
    d = np.linalg.norm(s.x[s.pj] - s.x[s.pi], axis=1)
    touching = int(np.sum(d < s.r[s.pi] + s.r[s.pj]))
    n = s.r.size
    print(f"{n} spheres, {args.steps} steps, {numba.get_num_threads()} thread(s): "
          f"{n * args.steps / seconds / 1e6:.2f} M particle-steps/s ({seconds:.2f} s, "
          f"{2 * touching / n:.2f} contacts per sphere, {s.rebuilds - rebuilds} rebuilds)")


if __name__ == "__main__":
    main()
