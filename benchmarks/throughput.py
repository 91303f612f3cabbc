"""DEM throughput: particle-steps per second at 20k and 40k discs, 1 and 2 threads.

Prints one JSON line per run (the same keys as ``jackdem bench --json``). Each run is a
fresh process, so the thread count is set before numba starts its pool.

    python benchmarks/throughput.py [--steps 2000] [--sizes 20000,40000]
"""
import argparse
import json
import subprocess
import sys

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--steps", type=int, default=2000)
parser.add_argument("--sizes", default="20000,40000")
parser.add_argument("--threads", default="1,2")
args = parser.parse_args()

for n in map(int, args.sizes.split(",")):
    for t in map(int, args.threads.split(",")):
        cmd = [sys.executable, "-m", "jackdem.pipeline.cli", "bench", "--particles", str(n),
               "--steps", str(args.steps), "--threads", str(t), "--json"]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True,
                             env={**__import__("os").environ, "NUMBA_NUM_THREADS": str(t)})
        result = json.loads(out.stdout)
        print(json.dumps(result))
        sys.stdout.flush()
