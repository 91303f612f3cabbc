"""Is a new lab protocol equivalent to the old one? Paired seeds, an equivalence test with
a margin of half the tolerance, and the cost of each (issue 44).

Every layer's calibrated parameters (default: the shipped calibration) are evaluated on
the same specimens (seeds) under both protocols, at the verification size. Per layer and
target property (c and φ, or φ of the c = 0 fit for a cohesionless layer; Es) the paired
difference new − old gives a mean and its 90 % interval (Student t); the protocols are
equivalent for that property when the interval lies inside ± half the property's
tolerance (two one-sided tests at 5 %). Beside it: how many seeds the measured scatter of
the differences needs for a zero difference to pass with odds 0.8, and the core-seconds
of both protocols (every evaluation runs on one thread; --workers run side by side).

Evaluations are appended to --out (JSON lines) as they finish; a rerun skips those done.

    python benchmarks/protocol_equivalence.py [--old lab-1] [--new lab-2]
        [--seeds 300-311] [--particles 1600] [--workers 2] [--out FILE]
"""
import argparse
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed

import numpy as np
from scipy import stats

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import PROTOCOLS, REJECTED_PROTOCOLS  # noqa: E402
from jackdem.calib.evaluate import evaluate  # noqa: E402
from jackdem.pipeline.calibration.layers import layer_targets  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402

LAYERS = "artificial_fill,filling_sand,medium_sand,silty_clay,coarse_sand"
POWER_Z = stats.norm.ppf(0.9)  # a centred difference passes with odds 0.8


def one(layer, params, protocol, seed, particles):
    sample = soil_sample(layer, params, n=particles)
    t0 = time.process_time()
    r = evaluate(sample, seed=seed, settings={**PROTOCOLS, **REJECTED_PROTOCOLS}[protocol], threads=1).summary()
    return {"layer": layer, "protocol": protocol, "seed": seed, "particles": particles,
            "core_seconds": time.process_time() - t0,
            **{k: r[k] for k in ("c_kPa", "phi_deg", "phi_c0_deg", "es_MPa", "e50_MPa",
                                 "nu", "max_inertial_number")}}


def seeds_of(text):
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi) + 1)) if hi else [int(s) for s in text.split(",")]


def analyse(rows, old, new):
    out = []
    for layer in dict.fromkeys(r["layer"] for r in rows):
        by = {(r["protocol"], r["seed"]): r for r in rows if r["layer"] == layer}
        seeds = sorted(s for p, s in by if p == old and (new, s) in by)
        cost = {p: np.mean([by[p, s]["core_seconds"] for s in seeds]) for p in (old, new)}
        for t in layer_targets(layer):
            d = np.array([by[new, s][t.output] - by[old, s][t.output] for s in seeds])
            d = d[np.isfinite(d)]
            n = d.size
            if n < 2:
                continue
            margin = 0.5 * t.tolerance
            sd = d.std(ddof=1)
            half = stats.t.ppf(0.95, n - 1) * sd / math.sqrt(n)
            lo, hi = d.mean() - half, d.mean() + half
            need = math.ceil(((stats.t.ppf(0.95, max(n - 1, 1)) + POWER_Z) * sd / margin) ** 2)
            out.append({"layer": layer, "property": t.output, "seeds": n,
                        "old_mean": round(float(np.mean([by[old, s][t.output] for s in seeds])), 3),
                        "diff_mean": round(float(d.mean()), 3), "diff_sd": round(float(sd), 3),
                        "interval90": [round(float(lo), 3), round(float(hi), 3)],
                        "margin": round(margin, 3),
                        "equivalent": bool(-margin < lo and hi < margin),
                        "seeds_needed": need,
                        "core_s_old": round(float(cost[old]), 1),
                        "core_s_new": round(float(cost[new]), 1),
                        "cheaper": round(float(cost[old] / cost[new]), 2)})
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", default="lab-1")
    parser.add_argument("--new", default="lab-2")
    parser.add_argument("--layers", default=LAYERS)
    parser.add_argument("--seeds", default="300-311")
    parser.add_argument("--particles", type=int, default=1600)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--params", default="field_data/calibration/table2.json")
    parser.add_argument("--out", default="benchmarks/results/protocol_equivalence.jsonl")
    args = parser.parse_args()
    with open(args.params, encoding="utf-8") as fh:
        params = json.load(fh)["layers"]
    done = []
    if os.path.isfile(args.out):
        with open(args.out, encoding="utf-8") as fh:
            done = [json.loads(line) for line in fh if line.strip()]
    have = {(r["layer"], r["protocol"], r["seed"], r["particles"]) for r in done}
    todo = [(layer, p, s) for s in seeds_of(args.seeds) for layer in args.layers.split(",")
            for p in (args.old, args.new) if (layer, p, s, args.particles) not in have]
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with ProcessPoolExecutor(args.workers) as pool, open(args.out, "a", encoding="utf-8") as fh:
        futures = [pool.submit(one, layer, params[layer], p, s, args.particles)
                   for layer, p, s in todo]
        for k, f in enumerate(as_completed(futures), 1):
            row = f.result()
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(f"[{k}/{len(todo)}] {row['layer']} {row['protocol']} seed {row['seed']}: "
                  f"{row['core_seconds']:.1f} core-s", file=sys.stderr, flush=True)
            done.append(row)
    rows = [r for r in done if r["particles"] == args.particles
            and r["layer"] in args.layers.split(",")]
    for line in analyse(rows, args.old, args.new):
        print(json.dumps(line))
