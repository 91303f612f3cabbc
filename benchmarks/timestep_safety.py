"""Which time-step safety can the lab use? Energy drift and blow-ups by safety factor on
the stiffest layer of a calibration (issue 44).

dt = safety × sqrt(m/Σk) over the neighbour list (dem.Simulation); leapfrog is stable for
a linear spring below √2 of that bound. Two measurements per safety factor, on the same
1600-disc specimen consolidated to 200 kPa:

1. drift: damping and friction switched off, walls held, every disc kicked with a small
   random velocity; the relative change of kinetic + strain energy over 20,000 steps
   (a conservative system: any change is the integrator's error);
2. shearing: the lab biaxial test at 200 kPa (calibrated damping and friction) at that
   safety: blow-up or not, q at the peak, the strain at the peak and the steps.

    python benchmarks/timestep_safety.py [--safeties 0.8,1.0,1.1,1.2,1.3] [--seed 0]
"""
import argparse
import copy
import json
import os
import sys
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import QUASI_STATIC, consolidate, run_biaxial  # noqa: E402
from jackdem.calib.specimen import make_specimen  # noqa: E402
from jackdem.dem.errors import SimulationError  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402


def energy_drift(specimen, safety: float, steps: int, seed: int) -> float:
    sim = copy.deepcopy(specimen)
    mats = sim.materials
    mats.items = [replace(m, damp=0.0, fric=0.0) for m in mats.items]
    for g in range(sim.walls.ngroups):
        sim.set_group_velocity(g, 0.0, 0.0)
    rng = np.random.default_rng(seed)
    sim.particles.vel[:] = rng.normal(0.0, 0.01, sim.particles.vel.shape)
    sim.safety = safety
    sim.rebuild()
    e0 = sim.kinetic_energy() + sim.strain_energy()
    sim.cycle(steps)
    e1 = sim.kinetic_energy() + sim.strain_energy()
    return e1 / e0 - 1.0


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--safeties", default="0.8,1.0,1.1,1.2,1.3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--particles", type=int, default=1600)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--params", default="field_data/calibration/table2.json")
    args = parser.parse_args()
    with open(args.params, encoding="utf-8") as fh:
        layers = json.load(fh)["layers"]
    stiffest = max(layers, key=lambda k: layers[k]["emod"])
    sample = soil_sample(stiffest, layers[stiffest], n=args.particles)
    specimen = make_specimen(sample, args.seed, threads=1)
    seated = copy.deepcopy(specimen)
    QUASI_STATIC.apply_to(seated, 1)
    consolidate(seated, 200e3, QUASI_STATIC)
    print(f"layer {stiffest} (emod {layers[stiffest]['emod'] / 1e6:.1f} MPa), "
          f"{args.particles} discs, seed {args.seed}")
    for safety in map(float, args.safeties.split(",")):
        row = {"safety": safety, "drift": energy_drift(seated, safety, args.steps, args.seed)}
        try:
            b = run_biaxial(sample, 200.0, replace(QUASI_STATIC, timestep_safety=safety),
                            specimen=copy.deepcopy(specimen), threads=1)
            row.update(q_peak_kPa=round(b.q_peak_kPa, 1), strain_at_peak=b.strain_at_peak,
                       steps=b.steps, seconds=round(b.seconds, 1))
        except SimulationError as err:
            row["blew_up"] = str(err)[:200]
        print(json.dumps(row), flush=True)
