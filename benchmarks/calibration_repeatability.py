"""Repeatability of one layer's calibration: the same layer on several optimiser seeds.

Each run is a full `jackdem calibrate` of the layer with the defaults (800-disc search,
1600-disc size-bias and verification specimens, one verification on 8 unseen seeds),
differing only in the optimiser's seed (design scrambling, candidate sets, GP restarts)
and therefore in every search specimen. Prints one JSON line per run, then the spread
of the answers (micro-parameters) and of their verified means: the repeatability a user
can expect from one calibration.

    python benchmarks/calibration_repeatability.py [--layer coarse_sand] [--seeds 0,1,2]
        [--workers 4] [--out jackdem-out/repeatability] [--prior-history FILE ...]

Finished runs in --out are reused (their calibrated_<layer>.json), unfinished ones resumed.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from jackdem.calib.executor import make_executor
from jackdem.pipeline.calibration.layers import LayerCalibration, calibrate_layer
from jackdem.pipeline.field import layer_key


def run(layer: str, seed: int, out: Path, workers: int, prior) -> dict:
    folder = out / f"{layer}-seed{seed}"
    done = folder / f"calibrated_{layer}.json"
    if done.is_file():
        return json.loads(done.read_text())
    job = LayerCalibration(layer=layer, seed=seed, batch=workers,
                           prior_histories=tuple(prior))
    with make_executor(workers, None) as pool:
        return calibrate_layer(job, folder, pool, progress=True,
                               resume=(folder / f"history_{layer}.jsonl").is_file())


def spread(values) -> dict:
    v = np.asarray(values, float)
    return {"mean": float(v.mean()), "sd": float(v.std(ddof=1)) if v.size > 1 else None,
            "min": float(v.min()), "max": float(v.max())}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layer", default="coarse_sand")
    parser.add_argument("--seeds", default="0,1,2", help="optimiser seeds")
    parser.add_argument("--workers", type=int, default=4)
    parser.add_argument("--out", default="jackdem-out/repeatability")
    parser.add_argument("--prior-history", nargs="*", default=())
    args = parser.parse_args()
    layer = layer_key(args.layer)
    out = Path(args.out)
    docs = []
    for seed in (int(s) for s in args.seeds.split(",")):
        t0 = time.perf_counter()
        doc = run(layer, seed, out, args.workers, args.prior_history)
        docs.append(doc)
        verified = {k: {"mean": round(v["mean"], 3), "se": round(v["se"], 3)}
                    for k, v in doc["verified"].items() if "target" in v}
        print(json.dumps({"seed": seed, "evaluations": doc["evaluations"],
                          "verifications": len(doc["verifications"]),
                          "stopped": doc["stopped"], "ok": doc["ok"],
                          "parameters": {k: round(v, 4) for k, v in
                                         doc["parameters_paper_units"].items()},
                          "verified": verified, "wall_s": doc["wall_s"],
                          "this_call_s": round(time.perf_counter() - t0, 1)}))
        sys.stdout.flush()
    searched = [d["name"] for d in docs[0]["search_space"]["dimensions"]]
    print("\nspread over optimiser seeds (mean, SD, min-max):")
    for name in searched:
        key = f"{name}_kPa" if f"{name}_kPa" in docs[0]["parameters_paper_units"] else name
        s = spread([d["parameters_paper_units"][key] for d in docs])
        print(f"  {key:12s} {s['mean']:10.4g}  SD {s['sd'] or 0:.3g} "
              f"({100 * (s['sd'] or 0) / abs(s['mean']):.0f} %)  {s['min']:.4g}-{s['max']:.4g}")
    for name, entry in docs[0]["verified"].items():
        if "target" not in entry:
            continue
        s = spread([d["verified"][name]["mean"] for d in docs])
        ses = [d["verified"][name]["se"] for d in docs]
        print(f"  verified {name:11s} target {entry['target']:g} ± {entry['tolerance']:.3g}: "
              f"mean {s['mean']:.3f}, SD {s['sd'] or 0:.3f} over seeds, {s['min']:.3f}-"
              f"{s['max']:.3f}; SE of one verification {np.mean(ses):.3f}")
    walls = [d["wall_s"] for d in docs]
    print(f"  evaluations {[d['evaluations'] for d in docs]}, wall {np.round(walls)} s, "
          f"all ok: {all(d['ok'] for d in docs)}, first verification ok: "
          f"{[d['first_verification_ok'] for d in docs]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
