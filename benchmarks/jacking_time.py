"""Wall time of full pile-jacking runs per preset, with the inertial numbers reached.

Each run is a fresh `jackdem jack` process with its own output folder and cache, so the
settled container is generated (timed separately as setup) unless --reuse-cache is given.
Prints one JSON line per run.

    python benchmarks/jacking_time.py [--presets quick,paper] [--conditions a] [--out DIR]
"""
import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--presets", default="quick,paper")
parser.add_argument("--conditions", default="a")
parser.add_argument("--out", default="jackdem-out/bench-jacking")
parser.add_argument("--reuse-cache", action="store_true")
args = parser.parse_args()



def _last_total(path: Path):
    lines = path.read_text().strip().splitlines()
    header, last = lines[0].split(","), lines[-1].split(",")
    return round(float(last[header.index("total_kN")]), 1) if len(lines) > 1 else None


for preset in args.presets.split(","):
    for condition in args.conditions.split(","):
        out = Path(args.out) / f"{condition}-{preset}"
        cache = Path(args.out) / ("cache" if args.reuse_cache else f"cache-{condition}-{preset}")
        cmd = [sys.executable, "-m", "jackdem.pipeline.cli", "jack", "--condition", condition,
               "--preset", preset, "--out", str(out), "--cache", str(cache), "--json"]
        t0 = time.perf_counter()
        run = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if run.returncode:
            print(json.dumps({"preset": preset, "condition": condition, "error": run.stderr[-2000:]}))
            continue
        meta = json.loads(run.stdout)
        print(json.dumps({
            "preset": preset, "condition": condition, "particles": meta["particles"],
            "rows": meta["rows"], "wall_s": round(wall, 1),
            "setup_s": round(meta["timings_s"]["setup"], 1),
            "jacking_s": round(meta["timings_s"]["jacking"], 1),
            "timestep_s": meta["timestep_s"], "density_scale": meta["density_scale"],
            "speed_m_s": meta["speed_m_s"], "max_inertial_number": meta["max_inertial_number"],
            "max_inertial_number_below_1m": meta["max_inertial_number_below_1m"],
            "mean_unbalanced_ratio": meta["mean_unbalanced_ratio"],
            "final_total_kN": _last_total(out / "jacking.csv")}))
        sys.stdout.flush()
