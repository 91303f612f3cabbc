"""Step speed of the 3D engine on a tube site as it starts settling (issue 43).

    python benchmarks/tube_step_speed.py [--preset quick3d] [--seed 7] [--steps 1000]
        [--threads 1] [--params FILE]

Builds the preset's site for condition a (ring packing, radii grown in place) and, where
it would start settling, times ``--steps`` steps three times instead; prints step/s,
sphere-steps/s, pairs and rebuilds, then stops (nothing is cached). The 2D bench does not
track this kernel: on 2026-12-25 it read 21.6 M against 29.2 M on 2026-12-24 (1.35×),
while quick3d's settle ran 57-75 step/s against 206-232 (3-4×), and the code of the first
quick3d runs (2680bf5) stepped the same saved state no faster (57 step/s). Run `jackdem bench
--particles 20000 --steps 2000 --threads 2` beside it.
"""
import argparse
import tempfile
import time

import numpy as np

from jackdem.pipeline.cli.tube import tube_params
from jackdem.pipeline.tube import site
from jackdem.pipeline.tube.jacking import TubeConfig, run_tube


class Timed(Exception):
    """Raised by the timing stand-in for the settle: the measurement is done."""


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--preset", default="quick3d")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--params", default=None)
    ap.add_argument("--out", default="jackdem-out/tube-step-speed")
    args = ap.parse_args(argv)

    def timed_settle(sim, max_steps, threads, floor=0):
        sim.run(200, threads=args.threads)  # compiled, and the list built once
        for _ in range(3):
            rebuilds, t0 = sim.rebuilds, time.perf_counter()
            sim.run(args.steps, threads=args.threads)
            dt = time.perf_counter() - t0
            touching = np.linalg.norm(sim.pair_vectors(), axis=1) < sim.r[sim.pi] + sim.r[sim.pj]
            print(f"{args.preset} s{args.seed}: {sim.r.size} spheres, {args.steps / dt:.1f} step/s, "
                  f"{sim.r.size * args.steps / dt / 1e6:.2f} M sphere-steps/s, {args.threads} "
                  f"thread(s); {sim.pi.size / sim.r.size:.1f} pairs and "
                  f"{touching.sum() / sim.r.size:.2f} contacts per sphere, "
                  f"{sim.rebuilds - rebuilds} rebuilds", flush=True)
        raise Timed

    # the site's own generation up to the settle, which is replaced by the timing
    site._settle = timed_settle
    params, allow_2d = tube_params(args.params, allow_2d=args.params is None)
    cfg = TubeConfig(condition="a", preset=args.preset, params_file=params, seed=args.seed,
                     threads=args.threads, allow_2d_params=allow_2d)
    try:  # an empty cache: a cached site would skip the settle this times
        with tempfile.TemporaryDirectory() as cache:
            run_tube(cfg, args.out, resume=False, cache_dir=cache)
    except Timed:
        pass
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
