"""Evaluations to tolerance of the calibration loop on the analytic stand-in (seconds).

calib.standin.StandInEvaluator is shaped like a disc assembly's response with the
specimen scatter of 800-disc specimens (φ SD 1.6°, Es 5 %) and a size bias at the
verification size (−1.5°, −8 %). Each run is a full calibration (design, composite-EI
batches of 4, bias batch, one verification on 8 unseen seeds); it is judged on the stand-in's
noise-free truth at the answer. Prints one JSON line per run and a summary.
``--bias-per-kratio B`` makes the size bias change over the space (B degrees per unit of
kratio), as it does in disc assemblies; ``--local-radius R`` overrides
calib.calibrate.LOCAL_RADIUS (how near a 1600-disc specimen must be to measure the bias
at an answer), so the two can be compared on the same runs.

    python benchmarks/calibration_standin.py [--runs 10] [--verify-particles 3200]
        [--bias-per-kratio 1.5] [--local-radius 0.15]
"""
import argparse
import json
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

import jackdem.calib.calibrate as calibrate  # noqa: E402
from jackdem.calib.calibrate import Calibration, CalibrationConfig  # noqa: E402
from jackdem.calib.executor import SerialExecutor  # noqa: E402
from jackdem.calib.fit import Dimension, SearchSpace, Target  # noqa: E402
from jackdem.calib.standin import StandInEvaluator  # noqa: E402

SPACE = SearchSpace((Dimension("fric", 0.05, 3.0, log=True), Dimension("kratio", 1.0, 5.0),
                     Dimension("emod", 2e6, 3e8, log=True)))
TARGETS = (Target("phi_c0_deg", 30.0, 1.0), Target("es_MPa", 25.7, 2.57, log=True))

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--budget", type=int, default=40)
    parser.add_argument("--verify-particles", type=int, default=3200)
    parser.add_argument("--bias-per-kratio", type=float, default=0.0,
                        help="change of the φ size bias per unit of kratio (degrees)")
    parser.add_argument("--local-radius", type=float, default=None,
                        help=f"override LOCAL_RADIUS (now {calibrate.LOCAL_RADIUS})")
    args = parser.parse_args()
    if args.local_radius is not None:
        calibrate.LOCAL_RADIUS = args.local_radius
    print(json.dumps({"local_radius": calibrate.LOCAL_RADIUS,
                      "bias_per_kratio": args.bias_per_kratio}))
    ev = StandInEvaluator(large_phi_bias_per_kratio=args.bias_per_kratio)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.runs):
            cfg = CalibrationConfig("stand-in", SPACE, TARGETS, budget=args.budget, batch=4,
                                    seed=seed, verify_particles=args.verify_particles,
                                    reported=())
            t0 = time.perf_counter()
            r = Calibration(cfg, ev, os.path.join(tmp, f"{seed}.jsonl"),
                            SerialExecutor()).run()
            truth = ev.truth(r.point, args.verify_particles)
            row = {"seed": seed, "evaluations": r.evaluations, "stopped": r.stopped,
                   "verified_ok": r.ok, "verifications": len(r.verifications),
                   "first_verification_ok": bool(r.verifications and r.verifications[0]["ok"]),
                   "large_specimens": sum(1 for e in r.history if e.get("type") == "evaluation"
                                          and e["particles"] == args.verify_particles),
                   "true_phi_error_deg": round(truth["phi_c0_deg"] - 30.0, 3),
                   "true_es_error_pct": round(100 * (truth["es_MPa"] / 25.7 - 1), 2),
                   "seconds": round(time.perf_counter() - t0, 1)}
            rows.append(row)
            print(json.dumps(row))
            sys.stdout.flush()
    ok = [abs(r["true_phi_error_deg"]) <= 1 and abs(r["true_es_error_pct"]) <= 10 for r in rows]
    half = [abs(r["true_phi_error_deg"]) <= 0.5 and abs(r["true_es_error_pct"]) <= 5
            for r in rows]
    ev_n = np.array([r["evaluations"] for r in rows])
    print(f"\n{sum(ok)}/{len(rows)} runs within tolerance at the answer (truth), {sum(half)} "
          f"within half; {sum(r['verified_ok'] for r in rows)} passed verification "
          f"({sum(r['first_verification_ok'] for r in rows)} at the first); "
          f"{sum(r['stopped'].startswith('on target') for r in rows)} stopped on target; "
          f"evaluations median {np.median(ev_n):.0f}, range {ev_n.min()}-{ev_n.max()}")
