"""jackdem's step against LAMMPS `gran/hooke/history` on the same dense sheared packing,
alternating on one machine so that the ratio, not the machine, is what is reported.

The LAMMPS system is `jackdem bench`'s (dem.bench.dense_shear_packing): the same discs,
radii, disc masses (`set density/disc`), velocities, timestep, Verlet skin and pure-shear
rate, deformed at constant area by `fix deform` (periodic box, velocities remapped)
instead of jackdem's four walls (walls are under 1 % of jackdem's step). Contacts:
Hookean with tangential history, friction 0.5, kn = jackdem's 1e8 N/m, kt = kn/1.5,
`nve/sphere` (rotation on), `enforce2d`. LAMMPS has no PFC local damping; it gets normal
viscous damping at 0.7 of critical instead, so its contact arithmetic is, if anything, a
little more. Both programs' neighbour-list rebuild counts are printed beside the speeds.
LAMMPS runs on MPI ranks (the Debian build has no OPENMP package), one per core.

    apt-get install lammps          # Debian's build: GRANULAR, MPI
    python benchmarks/lammps_bench.py --particles 39200 --steps 2000 --cores 2 --rounds 3
"""
import argparse
import json
import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np


def write_lammps_case(folder: Path, particles: int, steps: int, seed: int = 0) -> dict:
    from jackdem.dem.bench import dense_shear_packing

    sim = dense_shear_packing(particles, seed=seed, threads=1)
    p = sim.particles
    n = p.n
    xlo, ylo = 0.0, 0.0
    xhi = float(sim.walls.p1[1, 0])  # right wall's x (box_walls: 0 bottom, 1 right, ...)
    yhi = float(sim.walls.p1[2, 1])  # top wall's y
    rate = float(sim.walls.group_vel[1, 0]) / (0.5 * xhi)  # the walls' pure-shear rate
    dt = float(sim.dt)
    density = 2650.0
    lines = ["jackdem bench packing", "", f"{n} atoms", "1 atom types", "",
             f"{xlo:.9g} {xhi:.9g} xlo xhi", f"{ylo:.9g} {yhi:.9g} ylo yhi",
             "-0.5 0.5 zlo zhi", "", "Atoms # sphere", ""]
    lines += [f"{i + 1} 1 {2 * p.radius[i]:.9g} {density} {p.pos[i, 0]:.9g} "
              f"{p.pos[i, 1]:.9g} 0" for i in range(n)]
    lines += ["", "Velocities", ""]
    lines += [f"{i + 1} {p.vel[i, 0]:.9g} {p.vel[i, 1]:.9g} 0 0 0 0" for i in range(n)]
    (folder / "bench.data").write_text("\n".join(lines) + "\n")
    kn = 1.0e8
    mean_mass = density * np.pi * float(np.mean(p.radius ** 2))
    # normal viscous damping at 0.7 of critical (meff = m/2), standing in for jackdem's
    # local damping of 0.7: without it the packing rattles, and LAMMPS rebuilds its
    # neighbour lists about twice as often as jackdem does
    gamma_n = 0.7 * 2.0 * np.sqrt(kn / (0.5 * mean_mass))
    script = f"""units si
dimension 2
boundary p p p
atom_style sphere
atom_modify map array sort 1000 0.0
comm_modify vel yes
read_data bench.data
set group all density/disc {density}
pair_style gran/hooke/history {kn} {kn / 1.5} {gamma_n} {0.5 * gamma_n} 0.5 1
pair_coeff * *
neighbor {sim.skin} bin
neigh_modify delay 0 every 1 check yes
fix 1 all nve/sphere disc
fix 2 all enforce2d
fix 3 all deform 1 x erate {rate} y erate {-rate} remap v
timestep {dt}
thermo {steps}
run 50
run {steps}
"""
    (folder / "in.bench").write_text(script)
    return {"particles": n, "dt_s": dt, "rate_per_s": rate, "skin_m": sim.skin}


def run_lammps(folder: Path, cores: int, steps: int) -> dict:
    cmd = ["mpirun", "--allow-run-as-root", "--oversubscribe", "-np", str(cores), "lmp",
           "-in", "in.bench", "-log", "log.lammps", "-screen", "none"]
    subprocess.run(cmd, cwd=folder, check=True, capture_output=True, text=True)
    log = (folder / "log.lammps").read_text()
    loops = re.findall(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with "
                       r"(\d+) atoms", log)
    seconds, procs, nsteps, atoms = loops[-1]  # the timed run, after the 50-step warm-up
    if int(nsteps) != steps:
        raise RuntimeError(f"LAMMPS ran {nsteps} steps, expected {steps}")
    neigh = re.findall(r"Neighbor list builds = (\d+)", log)
    return {"seconds": float(seconds), "procs": int(procs), "atoms": int(atoms),
            "particle_steps_per_s": int(atoms) * steps / float(seconds),
            "neighbor_builds": int(neigh[-1]) if neigh else None}


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, default=39_200)
    parser.add_argument("--steps", type=int, default=2_000)
    parser.add_argument("--cores", type=int, default=2, help="jackdem threads = MPI ranks")
    parser.add_argument("--rounds", type=int, default=3, help="alternations of the two")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    if shutil.which("lmp") is None or shutil.which("mpirun") is None:
        raise SystemExit("lmp/mpirun not found: apt-get install lammps")
    from jackdem.dem.bench import run_benchmark

    folder = Path(tempfile.mkdtemp(prefix="jackdem-lammps-"))
    case = write_lammps_case(folder, args.particles, args.steps)
    run_benchmark(particles=2_000, steps=20, threads=args.cores)  # compile outside timing
    rows = []
    for k in range(args.rounds):
        ours = run_benchmark(particles=args.particles, steps=args.steps, threads=args.cores)
        theirs = run_lammps(folder, args.cores, args.steps)
        rows.append({"jackdem_M": ours["particle_steps_per_s"] / 1e6,
                     "lammps_M": theirs["particle_steps_per_s"] / 1e6,
                     "ratio": ours["particle_steps_per_s"] / theirs["particle_steps_per_s"],
                     "jackdem_rebuilds": ours["rebuilds"],
                     "lammps_neighbor_builds": theirs["neighbor_builds"],
                     "contacts_per_particle": ours["contacts_per_particle"]})
        if not args.json:
            r = rows[-1]
            print(f"round {k + 1}: jackdem {r['jackdem_M']:.1f} M particle-steps/s "
                  f"({r['jackdem_rebuilds']} rebuilds), LAMMPS {r['lammps_M']:.1f} M "
                  f"({r['lammps_neighbor_builds']} neighbour builds): {r['ratio']:.2f}x",
                  flush=True)
    ratios = [r["ratio"] for r in rows]
    summary = {"case": case, "cores": args.cores, "steps": args.steps, "rounds": rows,
               "ratio_median": float(np.median(ratios)),
               "ratio_range": [min(ratios), max(ratios)], "when": time.strftime("%Y-%m-%d")}
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        print(f"jackdem / LAMMPS: median {summary['ratio_median']:.2f}x, range "
              f"{min(ratios):.2f}-{max(ratios):.2f}x over {len(rows)} alternations")


if __name__ == "__main__":
    main()
