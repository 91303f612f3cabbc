"""Core-seconds of one lab evaluation (three biaxial tests and the oedometer, one after
another on one thread, as a calibration worker runs them) at each layer's calibrated
answer, at the search size (800 discs) and the verification size (1600): the price of
every verification seed and bias specimen in issue 22's cost target.

Each evaluation runs in its own process of a pool of ``--workers`` (default 2: one per
core of the CI machine), so the figures are per core, not shared. The seeds (9001, …)
are ones no shipped calibration used. Prints one line per evaluation and the median per
layer and size, with the reference benchmark (``jackdem bench``'s packing) timed before
and after in the same process, since machines of one kind differ by up to 1.6×.

    python benchmarks/verification_cost.py [FOLDER] [--seeds 2] [--json FILE]

FOLDER (default benchmarks/results/table2_radius_issue22) holds calibrated_<layer>.json.
"""
import argparse
import json
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SIZES = (800, 1600)


_WARM = set()


def timed_evaluation(layer: str, point: dict, seed: int, particles: int) -> dict:
    from jackdem.pipeline.calibration.layers import LayerCalibration
    evaluator = LayerCalibration(layer).evaluator()
    if layer not in _WARM:  # numba's cache loads (and a bonded layer's kernels) untimed
        evaluator(point, 1, 150)
        _WARM.add(layer)
    t0 = time.process_time()
    outputs = evaluator(point, seed, particles)
    return {"layer": layer, "seed": seed, "particles": particles,
            "core_s": time.process_time() - t0, "phi_deg": outputs["phi_deg"]}


def reference_bench() -> float:
    """M particle-steps/s of `jackdem bench --particles 20000 --steps 2000 --threads 2`."""
    from jackdem.dem.bench import run_benchmark
    return run_benchmark(particles=20000, steps=2000, threads=2)["particle_steps_per_s"] / 1e6


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?",
                        default=str(ROOT / "benchmarks" / "results" / "table2_radius_issue22"))
    parser.add_argument("--seeds", type=int, default=2, help="evaluations per layer and size")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", default=None, help="write the figures here too")
    args = parser.parse_args(argv)
    files = sorted(Path(args.folder).glob("calibrated_*.json"))
    if not files:
        parser.error(f"{args.folder}: no calibrated_<layer>.json files")
    if args.seeds < 1 or args.workers < 1:
        parser.error("--seeds and --workers must be at least 1")
    bench_before = reference_bench()
    jobs = []
    for path in files:
        doc = json.loads(path.read_text())
        layer = doc.get("layer", path.stem[len("calibrated_"):])
        point = doc["verifications"][-1]["point"]
        jobs += [(layer, point, 9001 + i, n) for n in SIZES for i in range(args.seeds)]
    rows = []
    from jackdem.calib.executor import local_pool
    with local_pool(args.workers) as pool:  # spawn: the bench's numba threads are running
        for row in pool.map(timed_evaluation, *zip(*jobs)):
            rows.append(row)
            print(json.dumps({k: round(v, 2) if isinstance(v, float) else v
                              for k, v in row.items()}), flush=True)
    bench_after = reference_bench()
    medians = {}
    for layer in dict.fromkeys(r["layer"] for r in rows):
        medians[layer] = {str(n): statistics.median(r["core_s"] for r in rows
                                                    if r["layer"] == layer and r["particles"] == n)
                          for n in SIZES}
        print(f"{layer:<16} " + "  ".join(f"{n} discs {medians[layer][str(n)]:.1f} core-s"
                                          for n in SIZES))
    print(f"reference bench: {bench_before:.1f} M particle-steps/s before, "
          f"{bench_after:.1f} after")
    if args.json:
        from jackdem.dem.kit.provenance import provenance
        from jackdem.pipeline.io import write_json
        write_json(args.json, {"core_seconds": medians, "evaluations": rows,
                               "workers": args.workers,
                               "reference_bench_m_particle_steps_s": [bench_before, bench_after],
                               **provenance()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
