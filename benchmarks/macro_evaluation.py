"""Wall time of one full macro evaluation (3 biaxial tests + 1 oedometer) per layer.

Default calibration size (800 discs, no density scaling) at the rate-independent
constant rate (calib.biaxial.QUASI_STATIC, 0.01 m/s), paper Table 2 parameters, on the
default local process pool (all cores, at least 4 processes; see
calib.executor.default_workers). ``--rate R`` loads at R instead (0.02: the paper's
protocol); ``--rate-reference 50`` scales it by √(σ3/50 kPa) (calib.biaxial.SIGMA3_SCALED).
The first evaluation includes starting the pool (workers load the numba cache); later ones
reuse it, as a calibration run does. Prints one JSON line per evaluation.

    python benchmarks/macro_evaluation.py [--layers 1,3] [--repeats 2] [--particles 800]
                                          [--rate 0.02] [--workers 2]
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import QUASI_STATIC, LoadingSettings  # noqa: E402
from jackdem.calib.evaluate import evaluate  # noqa: E402
from jackdem.calib.executor import local_pool  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", default="1,2,3,4,5")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--particles", type=int, default=800)
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--rate", type=float, default=None,
                        help="loading rate (m/s); default: QUASI_STATIC's 0.01")
    parser.add_argument("--rate-reference", type=float, default=None,
                        help="scale the rate by √(σ3/this kPa) (default: constant rate)")
    args = parser.parse_args()
    settings = LoadingSettings(rate=QUASI_STATIC.rate if args.rate is None else args.rate,
                               rate_reference_kPa=args.rate_reference)
    t_pool = time.perf_counter()
    with local_pool(args.workers) as pool:
        first = True
        for layer in args.layers.split(","):
            sample = soil_sample(layer, n=args.particles)
            for seed in range(args.repeats):
                t0 = time.perf_counter()
                r = evaluate(sample, seed=seed, executor=pool, settings=settings)
                wall = time.perf_counter() - t0
                print(json.dumps({
                    "layer": sample.material.name, "seed": seed, "particles": args.particles,
                    "rate_m_s": settings.rate,
                    "rate_reference_kPa": settings.rate_reference_kPa,
                    "wall_s": round(wall, 2), "includes_pool_start": first,
                    "c_kPa": round(r.c_kPa, 2), "phi_deg": round(r.phi_deg, 2),
                    "e50_MPa": round(r.e50_MPa, 2), "es_MPa": round(r.es_MPa, 2),
                    "max_inertial_number": max(b.max_inertial_number for b in r.biaxial),
                    "test_seconds": [round(b.seconds, 2) for b in r.biaxial]
                    + [round(r.oedometer.seconds, 2)],
                    "workers": pool._max_workers}))
                sys.stdout.flush()
                first = False
