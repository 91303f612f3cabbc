"""The odds that a calibrated answer verifies within its tolerance, and within half of it
(issue 22's targets), before anything is rerun: from each ``calibrated_<layer>.json`` of
a folder, the answer's posterior SD per output and the seed-to-seed SD of its own
verification specimens.

A verified mean differs from the target by the answer's own error (posterior SD s_post)
plus the verification's sampling error (the specimens' covariance / n). A layer's odds of
landing within a fraction f of every tolerance are computed by ``calib.odds`` (the same
figures table2.md and the report give): a specimen's outputs drawn jointly with the
verification specimens' covariance (c and φ of one specimen are anticorrelated), Monte
Carlo with a fixed seed, the posterior taken as unbiased. Printed per layer for n = 8 (the
default), 16 and 32 seeds, and over the five layers the expected number within half and
the chance of at least four.

Two floors follow, which no calibrator can beat with these specimens:
- a *perfect answer* (posterior SD 0: the truth exactly on every target) still verifies
  within half only as often as the verification's own sampling error allows; printed per
  n, with the smallest n at which at least four of five layers land within half with
  probability 0.9;
- per layer, how far its posterior SD must shrink for P(within half) ≥ 0.9 at 32 seeds, and
  the factor of evaluations near the answer that implies (≈ 1/shrink²).
``--cost FILE`` (from ``benchmarks/verification_cost.py``) prices the n verification
specimens of all layers in wall minutes on that file's workers.

    python benchmarks/within_half_odds.py [FOLDER] [--cost FILE] [--json FILE]

FOLDER defaults to field_data/calibration. Reads only; nothing is run.
"""
import argparse
import json
import sys
from itertools import product
from pathlib import Path

import numpy as np

from jackdem.pipeline.calibration.table2 import verification_odds_of

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (8, 16, 32)
CONFIDENCE = 0.9


def seeds_needed(layers: list[dict], k: int, limit: int = 512) -> int | None:
    """The smallest n at which a perfect answer on every layer puts at least ``k`` layers
    within half with probability ``CONFIDENCE`` (None: not below ``limit``)."""
    n = 8
    while n <= limit:
        if at_least([layer_odds(c, 0.5, n, 0.0) for c in layers], k) >= CONFIDENCE:
            return n
        n += 4
    return None


def posterior_shrink(calibrated: dict, n: int) -> float:
    """The factor (≤ 1) the posterior SDs must be scaled by for P(within half) ≥
    ``CONFIDENCE`` with ``n`` seeds; 0 when even a perfect answer falls short."""
    if layer_odds(calibrated, 0.5, n, 0.0) < CONFIDENCE:
        return 0.0
    if layer_odds(calibrated, 0.5, n, 1.0) >= CONFIDENCE:
        return 1.0
    low, high = 0.0, 1.0
    for _ in range(14):
        middle = 0.5 * (low + high)
        low, high = ((middle, high) if layer_odds(calibrated, 0.5, n, middle) >= CONFIDENCE
                     else (low, middle))
    return low


def layer_odds(calibrated: dict, fraction: float, n: int, posterior_scale: float = 1.0) -> float:
    """P(every target output's verified mean within ``fraction`` of its tolerance) with
    ``n`` verification seeds (calib.odds through the report's own reading of a calibrated
    file); the posterior SDs scaled by ``posterior_scale`` (0: a perfect answer)."""
    odds = verification_odds_of(calibrated, fraction, n, posterior_scale)
    if odds is None:
        raise SystemExit(f"{calibrated.get('layer')}: no verification specimens or posterior "
                         "to take odds from")
    return odds


def at_least(probabilities, k: int) -> float:
    """P(at least k of independent events with these probabilities)."""
    total = 0.0
    for hits in product((0, 1), repeat=len(probabilities)):
        if sum(hits) >= k:
            total += float(np.prod([p if h else 1 - p for p, h in zip(probabilities, hits)]))
    return total


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("folder", nargs="?", default=str(ROOT / "field_data" / "calibration"))
    parser.add_argument("--cost", default=None,
                        help="benchmarks/verification_cost.py's JSON: price the verification")
    parser.add_argument("--json", default=None, help="write the figures here too")
    args = parser.parse_args(argv)
    files = sorted(Path(args.folder).glob("calibrated_*.json"))
    if not files:
        parser.error(f"{args.folder}: no calibrated_<layer>.json files")
    rows, half, docs = [], {n: [] for n in SEEDS}, []
    for path in files:
        calibrated = json.loads(path.read_text())
        docs.append(calibrated)
        row = {"layer": calibrated.get("layer", path.stem[len("calibrated_"):]),
               "stopped": calibrated.get("stopped"), "outputs": {}}
        for output, target in calibrated["targets"].items():
            row["outputs"][output] = {
                "posterior_sd": calibrated["posterior"]["sd"][output],
                "specimen_sd": float(np.std(calibrated["verified"][output]["values"], ddof=1)),
                "half_tolerance": 0.5 * target["tolerance"],
                "verified_error_tol": calibrated["verified"][output]["error"]
                / target["tolerance"]}
        for n in SEEDS:
            row[f"within_{n}"] = layer_odds(calibrated, 1.0, n)
            row[f"within_half_{n}"] = layer_odds(calibrated, 0.5, n)
            half[n].append(row[f"within_half_{n}"])
        rows.append(row)
        print(f"{row['layer']:<16} within tolerance "
              + " ".join(f"{row[f'within_{n}']:.2f}" for n in SEEDS)
              + "   within half " + " ".join(f"{row[f'within_half_{n}']:.2f}" for n in SEEDS)
              + f"   (n = {', '.join(map(str, SEEDS))} seeds; stopped: {row['stopped']})")
        for output, o in row["outputs"].items():
            print(f"    {output:<11} posterior SD {o['posterior_sd']:.2f}, specimen SD "
                  f"{o['specimen_sd']:.2f}, half tolerance {o['half_tolerance']:.2f}; "
                  f"verified {o['verified_error_tol']:+.2f} tolerances")
    summary = {"folder": str(Path(args.folder).resolve().relative_to(ROOT))
               if Path(args.folder).resolve().is_relative_to(ROOT) else Path(args.folder).name,
               "layers": rows, "over_layers": {}}
    for n in SEEDS:
        k = min(4, len(half[n]))
        summary["over_layers"][str(n)] = {"expected_within_half": float(sum(half[n])),
                                          f"p_at_least_{k}_within_half": at_least(half[n], k)}
        print(f"{n} seeds: {sum(half[n]):.2f} of {len(half[n])} layers expected within half; "
              f"P(at least {k}) = {at_least(half[n], k):.2f}")
    summary["floor"] = floor(docs, rows, args.cost)
    if args.json:
        from jackdem.dem.kit.provenance import provenance
        from jackdem.pipeline.io import write_json
        write_json(args.json, {**summary, **provenance()})
    return 0


def floor(docs: list[dict], rows: list[dict], cost_file: str | None) -> dict:
    """What a perfect answer would verify at, the seeds that would take, what each layer's
    posterior would need, and (with ``cost_file``) the verification's price."""
    k = min(4, len(docs))
    needed = seeds_needed(docs, k)
    counts = sorted({*SEEDS, *([needed] if needed else [])})
    out = {"confidence": CONFIDENCE, "at_least": k, "seeds_needed": needed, "per_n": {}}
    print("A perfect answer (posterior SD 0), outputs drawn jointly:")
    for n in counts:
        perfect = [layer_odds(c, 0.5, n, 0.0) for c in docs]
        out["per_n"][str(n)] = {"perfect_within_half": dict(zip((r["layer"] for r in rows),
                                                                perfect)),
                                f"p_at_least_{k}": at_least(perfect, k)}
        print(f"  {n} seeds: within half " + " ".join(f"{p:.2f}" for p in perfect)
              + f"; P(at least {k} of {len(docs)}) = {at_least(perfect, k):.2f}")
    print(f"  seeds needed for P(at least {k}) >= {CONFIDENCE}: {needed or 'more than 512'}")
    # a layer needs about 0.9 on its own for four of five at 0.9 (p⁵ + 5p⁴(1 − p) = 0.92
    # at p = 0.9); at 32 seeds every perfect answer has that, so ask each posterior there
    n = max(SEEDS)
    out["posterior_shrink_at_n"] = n
    out["layers"] = {}
    for row, calibrated in zip(rows, docs):
        shrink = posterior_shrink(calibrated, n)
        factor = (1.0 / shrink ** 2) if shrink > 0 else None
        out["layers"][row["layer"]] = {"posterior_shrink": shrink,
                                       "evaluations_factor": factor}
        print(f"  {row['layer']:<16} with {n} seeds its posterior SDs must shrink to "
              f"{shrink:.2f}× ({'about %.1f× the evaluations near the answer' % factor if factor else 'unreachable'})")
    if cost_file:
        cost = json.loads(Path(cost_file).read_text())
        workers = int(cost.get("workers", 2))
        seconds = {layer: c["1600"] for layer, c in cost["core_seconds"].items()}
        missing = [r["layer"] for r in rows if r["layer"] not in seconds]
        if missing:
            raise SystemExit(f"--cost {cost_file}: no 1600-disc timing for {missing}")
        one_seed = sum(seconds[r["layer"]] for r in rows)
        out["verification_wall_min"] = {str(m): m * one_seed / workers / 60.0
                                        for m in counts}
        out["cost_file"] = Path(cost_file).name
        out["reference_bench_m_particle_steps_s"] = cost.get(
            "reference_bench_m_particle_steps_s")
        bench = out["reference_bench_m_particle_steps_s"] or []
        print(f"  verification of all {len(rows)} layers on {workers} workers "
              f"(1600-disc core-seconds from {Path(cost_file).name}, reference bench "
              f"{'–'.join(f'{b:.1f}' for b in bench)} M particle-steps/s): "
              + ", ".join(f"{m} seeds {v:.1f} min" for m, v in
                          out["verification_wall_min"].items()))
    return out


if __name__ == "__main__":
    sys.exit(main())
