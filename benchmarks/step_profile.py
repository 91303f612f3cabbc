"""Where a DEM step's time goes: pair forces, integration, wall contacts, blow-up guard,
neighbour rebuilds, and (for a pile run) the recording callbacks.

Times each stage of :func:`dem.kernels.run_steps` on its own, repeatedly on one state, and
the full step through ``Simulation.cycle``; rebuilds are timed directly and spread over the
steps between them. The state is the benchmark's dense sheared packing, or a pile run's
checkpoint (``--checkpoint OUT/checkpoint/state-NNNNN.npz`` of a `jackdem jack` run).

    python benchmarks/step_profile.py [--particles 39200] [--threads 2] [--checkpoint FILE]
"""
import argparse
import json
import time

import numba
import numpy as np

from jackdem.dem import Simulation
from jackdem.dem import kernels as K
from jackdem.dem.bench import dense_shear_packing


def _time(fn, reps):
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps


def profile(sim: Simulation, steps: int, reps: int) -> dict:
    numba.set_num_threads(int(sim.threads))
    sim.cycle(20)
    r0 = sim.rebuilds
    t0 = time.perf_counter()
    sim.cycle(steps, every=steps)
    full = (time.perf_counter() - t0) / steps
    rebuild_every = steps / max(1, sim.rebuilds - r0)
    rebuild = _time(sim.rebuild, 3)
    # the stages below run on a copy: repeating a stage on one state would move it
    work = Simulation.from_state(*sim.export_state())
    work.threads = sim.threads
    work.rebuild()
    p, w, c = work.particles, work.walls, work.contacts
    mass_in = p.mass * work.density_scale
    pw = work._pw_out
    serial = int(work.threads) == 1 or work._rows.size == 2

    def pairs():
        if serial:
            for blk in range(work._rows.size - 1):
                K.pair_forces_span(blk, work._rows, work._ovf_start, p.pos, p.vel, p.spin,
                                   p.radius, mass_in, p.material, work._table, work.dt,
                                   c.pp_start, work._pp_i, c.pp_j, c.pp_fs, c.pp_mr,
                                   c.pp_bond, c.pp_fn, work._ovf, work.force, work.torque)
        else:
            K.pair_forces(work._rows, work._ovf_start, p.pos, p.vel, p.spin, p.radius,
                          mass_in, p.material, work._table, work.dt, c.pp_start, work._pp_i,
                          c.pp_j, c.pp_fs, c.pp_mr, c.pp_bond, c.pp_fn, work._ovf,
                          work.force, work.torque)

    def integrate():
        # dt = 0: the particles are summed and "advanced" without moving
        args = (work._rows, work._ovf_start, work._jmax, work._first, p.pos, p.vel, p.spin,
                p.mass, p.inertia, p.material, p.fixity, work._damp, 0.0, 0.0, 0.0, 1.0,
                work._ovf, c.pw_start, pw[0], pw[1], pw[2], work.force, work.torque,
                c.ref_pos)
        if serial:
            for blk in range(work._rows.size - 1):
                K.integrate_span(blk, *args)
        else:
            K.integrate(*args, work._chunk_disp2)

    def walls():
        K.wall_forces(p.pos, p.vel, p.spin, p.radius, mass_in, p.material, work._table,
                      work.dt, w.p1, w.p2, w.group, w.material, w.group_vel, c.pw_start,
                      work._pw_i, c.pw_w, c.pw_fs, c.pw_mr, c.pw_fn, c.pw_bond, *pw)
        K.accumulate_walls(c.pw_w, pw[0], pw[1], pw[3], w.group, w.wall_force,
                           w.group_force, w.group_stiffness)

    domain = np.array(work.domain)
    parts = {"pair forces": _time(pairs, reps), "integration": _time(integrate, reps),
             "wall contacts": _time(walls, reps),
             "blow-up guard": _time(lambda: K.find_blowup(p.pos, p.vel, p.spin, p.radius,
                                                          work.dt, domain), reps)
             / K.GUARD_EVERY,
             "neighbour rebuild": rebuild / rebuild_every,
             "unbalanced-force ratio (one pile-run callback)": _time(
                 work.unbalanced_force_ratio, max(3, reps // 10))}
    n = sim.particles.n
    return {"particles": n, "threads": int(sim.threads), "row_blocks": int(work._rows.size - 1),
            "pairs_per_particle": round(c.npairs / n, 2), "steps_per_rebuild": round(rebuild_every, 1),
            "full_step_ms": full * 1e3, "particle_steps_per_s": n / full,
            "stages_ms": {k: v * 1e3 for k, v in parts.items()}}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=39_200)
    parser.add_argument("--threads", type=int, default=numba.config.NUMBA_NUM_THREADS)
    parser.add_argument("--checkpoint", default=None, help="a pile run's state-*.npz")
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--reps", type=int, default=200)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if args.checkpoint:
        sim = Simulation.load(args.checkpoint)
        sim.threads = args.threads
    else:
        sim = dense_shear_packing(args.particles, threads=args.threads)
    result = profile(sim, args.steps, args.reps)
    if args.json:
        print(json.dumps(result))
        return
    print(f"{result['particles']} discs, {result['threads']} thread(s), "
          f"{result['row_blocks']} row blocks, {result['pairs_per_particle']} pairs/disc, "
          f"a rebuild every {result['steps_per_rebuild']} steps")
    print(f"full step {result['full_step_ms']:.3f} ms "
          f"({result['particle_steps_per_s'] / 1e6:.1f} M particle-steps/s)")
    total = sum(v for k, v in result["stages_ms"].items() if "callback" not in k)
    for name, ms in result["stages_ms"].items():
        share = f"{100 * ms / result['full_step_ms']:5.1f} %" if "callback" not in name else "   per call"
        print(f"  {name:48s} {ms:7.3f} ms  {share}")
    print(f"  {'sum of the step stages':48s} {total:7.3f} ms")


if __name__ == "__main__":
    main()
