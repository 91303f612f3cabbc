"""Is the calibration protocol rate-independent? Paired check against the slowest rate.

For each layer (paper Table 2 parameters, 800 discs) the same specimens (one per seed) run
the biaxial tests at the slowest rate of the rate study (0.005 m/s) and with a protocol
(default calib.biaxial.QUASI_STATIC, constant 0.01 m/s). Prints one JSON line per layer:
mean Δc and Δφ over the seeds with their paired standard errors, the largest relative
difference of the fitted strength σ1 at σ3 = 50–200 kPa, whether |Δc| ≤ 1 kPa and
|Δφ| ≤ 0.5°, the core-seconds of the biaxial tests at each rate, and the per-seed c and φ.

    python benchmarks/rate_independence.py [--layers 1,2,3,4,5] [--seeds 4]
                                           [--rate 0.01] [--rate-reference KPA]
                                           [--workers N]
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import QUASI_STATIC  # noqa: E402
from jackdem.calib.executor import local_pool  # noqa: E402
from jackdem.calib.rate import rate_study  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402

SLOWEST_RATE = 0.005  # m/s, the slowest rate of calib.rate.DEFAULT_RATES

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", default="1,2,3,4,5")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--rate", type=float, default=QUASI_STATIC.rate,
                        help="protocol rate (m/s); default QUASI_STATIC's 0.01")
    parser.add_argument("--rate-reference", type=float, default=None, metavar="KPA",
                        help="scale the protocol rate by √(σ3/KPA) (default: constant)")
    parser.add_argument("--workers", type=int, default=None)
    args = parser.parse_args()
    protocol = QUASI_STATIC.__class__(rate=args.rate, rate_reference_kPa=args.rate_reference)
    name = f"{args.rate:g} m/s" + (f" at {args.rate_reference:g} kPa, √σ3-scaled"
                                   if args.rate_reference else "")
    with local_pool(args.workers) as pool:
        for layer in args.layers.split(","):
            sample = soil_sample(layer, n=800)
            t0 = time.perf_counter()
            study = rate_study(sample, rates=(SLOWEST_RATE,), density_scales=(),
                               seeds=range(args.seeds), settings=QUASI_STATIC,
                               executor=pool, protocols={name: protocol})
            check = study["protocols"][name]
            table = study["table"]
            ref = table[table["series"] == "rate"].iloc[0]
            row = table[table["series"] == "protocol"].iloc[0]
            print(json.dumps({
                "layer": sample.material.name, "protocol": name, "seeds": args.seeds,
                "reference_rate_m_s": SLOWEST_RATE,
                "c_reference_kPa": round(float(ref["c_kPa"]), 2),
                "phi_reference_deg": round(float(ref["phi_deg"]), 2),
                "delta_c_kPa": round(check["delta_c_kPa"], 2),
                "delta_c_se_kPa": round(check.get("delta_c_se_kPa", float("nan")), 2),
                "delta_phi_deg": round(check["delta_phi_deg"], 2),
                "delta_phi_se_deg": round(check.get("delta_phi_se_deg", float("nan")), 2),
                "strength_difference_max": round(check["strength_difference_max"], 4),
                "within_1kPa_0.5deg": check["within_tolerance"],
                "max_inertial_number": check["max_inertial_number"],
                "test_core_seconds": round(check["test_seconds"], 1),
                "reference_test_core_seconds": round(check["reference_test_seconds"], 1),
                "wall_s": round(time.perf_counter() - t0, 1),
                "c_seeds_kPa": {"reference": ref["c_seeds_kPa"], "protocol": row["c_seeds_kPa"]},
                "phi_seeds_deg": {"reference": ref["phi_seeds_deg"],
                                  "protocol": row["phi_seeds_deg"]}}))
            sys.stdout.flush()
