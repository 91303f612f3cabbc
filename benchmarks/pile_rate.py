"""The pile's rate: force and plug at several density scales on one short push (issue 44).

The lab calibrates at a strain rate whose inertial number is about 5·10⁻⁵; the pile
presets push at 0.02 m/s with the inertial mass scaled by 100, which is dynamically the
same as pushing √100 = 10 times faster. This pushes the same settled site (condition a,
``quick`` preset, seed 0, the shipped calibration) to --depth at density scales 100, 25
and 1 and prints, per depth, total, inner and outer friction, tip force and plug length,
and each run's cost. Each run's folder is kept under --out (a rerun reuses finished ones).

    python benchmarks/pile_rate.py [--scales 100,25,1] [--depth 1.0] [--threads 2]
"""
import argparse
import json
import os
import sys
import time

import pandas as pd

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.pipeline.pile.jacking import JackingConfig, run_jacking  # noqa: E402

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scales", default="100,25,1")
    parser.add_argument("--depth", type=float, default=1.0)
    parser.add_argument("--condition", default="a")
    parser.add_argument("--preset", default="quick")
    parser.add_argument("--params", default="field_data/calibration/table2.json")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--out", default="jackdem-out/pile_rate")
    parser.add_argument("--every", type=float, default=0.2, help="print every this depth (m)")
    args = parser.parse_args()
    frames = {}
    for f in map(float, args.scales.split(",")):
        out = os.path.join(args.out, f"scale{f:g}")
        cfg = JackingConfig(condition=args.condition, preset=args.preset,
                            params_file=os.path.abspath(args.params), density_scale=f,
                            depth=args.depth, seed=0, threads=args.threads)
        t0 = time.perf_counter()
        done = os.path.isfile(os.path.join(out, "jacking.csv")) and os.path.isfile(
            os.path.join(out, "run.json"))
        meta = run_jacking(cfg, out, resume=done, progress=False)
        frames[f] = pd.read_csv(os.path.join(out, "jacking.csv"))
        print(json.dumps({"density_scale": f, "wall_s": round(time.perf_counter() - t0, 1),
                          "steps": meta.get("steps")}), flush=True)
    cols = ["total_kN", "inner_kN", "outer_kN", "tip_kN", "plug_length_m"]
    for f, frame in frames.items():
        pick = frame[(frame["depth_m"] / args.every).round(6) % 1 == 0]
        print(f"density scale {f:g}")
        print(pick[["depth_m", *[c for c in cols if c in frame]]].to_string(index=False))
