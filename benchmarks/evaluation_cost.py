"""Core-seconds of one lab evaluation (3 biaxial tests + 1 oedometer) under loading
protocols, side by side on the same specimens (issue 44).

Every test runs on one thread, one after another, so the wall time of the evaluation is
its cost in core-seconds. Per test it prints the steps, the share of shear steps after
the peak, the time step and the macro results, so a protocol's saving can be traced to
its parts (fewer steps per strain, a larger time step, an earlier stop).

    python benchmarks/evaluation_cost.py [--layers filling_sand,medium_sand]
        [--seeds 0,1] [--particles 1600] [--protocols lab-1,lab-2] [--params FILE]
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import PROTOCOLS  # noqa: E402
from jackdem.calib.evaluate import evaluate  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402


def describe(result) -> dict:
    tests = []
    for b in result.biaxial:
        steps, to_peak = b.steps, b.info["steps_to_peak"]
        tests.append({"sigma3_kPa": b.sigma3_kPa, "seconds": round(b.seconds, 2),
                      "steps": steps, "post_peak_share": round(1 - to_peak / max(steps, 1), 3),
                      "strain_at_peak": round(b.strain_at_peak, 4),
                      "end_strain": round(float(b.curve["axial_strain"].iloc[-1]), 4),
                      "dt_s": b.info["dt_s"], "max_I": b.max_inertial_number})
    oedo = result.oedometer
    return {"c_kPa": round(result.c_kPa, 2), "phi_deg": round(result.phi_deg, 2),
            "e50_MPa": round(result.e50_MPa, 2), "nu": round(result.nu, 3),
            "es_MPa": round(result.es_MPa, 2),
            "core_seconds": round(sum(b.seconds for b in result.biaxial)
                                  + (oedo.seconds if oedo else 0.0)
                                  + result.info["generation_seconds"], 2),
            "generation_seconds": round(result.info["generation_seconds"], 2),
            "oedometer_seconds": round(oedo.seconds, 2) if oedo else None,
            "oedometer_steps": oedo.steps if oedo else None, "biaxial": tests}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", default="filling_sand,medium_sand,silty_clay")
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--particles", type=int, default=1600)
    parser.add_argument("--protocols", default=",".join(PROTOCOLS))
    parser.add_argument("--params", default="field_data/calibration/table2.json",
                        help="calibrated parameter file (JSON with 'layers'; default: the "
                             "shipped calibration)")
    args = parser.parse_args()
    with open(args.params, encoding="utf-8") as fh:
        layers = json.load(fh)["layers"]
    totals = {}
    for layer in args.layers.split(","):
        for seed in map(int, args.seeds.split(",")):
            for name in args.protocols.split(","):
                sample = soil_sample(layer, layers[layer], n=args.particles)
                t0 = time.perf_counter()
                r = evaluate(sample, seed=seed, settings=PROTOCOLS[name], threads=1)
                row = {"layer": layer, "seed": seed, "protocol": name,
                       "particles": args.particles, **describe(r),
                       "wall_s": round(time.perf_counter() - t0, 2)}
                totals.setdefault(name, []).append(row["core_seconds"])
                print(json.dumps(row), flush=True)
    base = next(iter(totals))
    for name, cost in totals.items():
        print(f"{name}: {sum(cost):.1f} core-s over {len(cost)} evaluations, "
              f"{sum(totals[base]) / sum(cost):.2f}x cheaper than {base}")
