"""The odds that a calibrated answer verifies within its tolerance, and within half of it
(issue 22's targets), before anything is rerun: from each ``calibrated_<layer>.json`` of
a folder, the answer's posterior SD per output and the seed-to-seed SD of its own
verification specimens.

A verified mean differs from the target by the answer's own error (posterior SD s_post)
plus the verification's sampling error (specimen SD / √n); so a layer verifies within a
fraction f of every tolerance with probability Π_k P(|N(0, √(s_post² + SD²/n))| ≤ f·tol_k),
if the posterior is unbiased. Printed per layer for n = 8 (the default), 16 and 32 seeds,
and over the five layers the expected number within half and the chance of at least four.

    python benchmarks/within_half_odds.py [FOLDER] [--json FILE]

FOLDER defaults to field_data/calibration. Reads only; nothing is run.
"""
import argparse
import json
import sys
from itertools import product
from pathlib import Path

import numpy as np
from scipy.stats import norm

ROOT = Path(__file__).resolve().parents[1]
SEEDS = (8, 16, 32)


def layer_odds(calibrated: dict, fraction: float, n: int) -> float:
    """P(every target output's verified mean within ``fraction`` of its tolerance) with
    ``n`` verification seeds."""
    p = 1.0
    for output, target in calibrated["targets"].items():
        values = calibrated["verified"][output]["values"]
        spread = float(np.std(values, ddof=1)) / np.sqrt(n)
        s = float(np.hypot(spread, calibrated["posterior"]["sd"][output]))
        half_width = fraction * target["tolerance"]
        p *= float(norm.cdf(half_width / s) - norm.cdf(-half_width / s))
    return p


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
    parser.add_argument("--json", default=None, help="write the figures here too")
    args = parser.parse_args(argv)
    files = sorted(Path(args.folder).glob("calibrated_*.json"))
    if not files:
        parser.error(f"{args.folder}: no calibrated_<layer>.json files")
    rows, half = [], {n: [] for n in SEEDS}
    for path in files:
        calibrated = json.loads(path.read_text())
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
    if args.json:
        from jackdem.dem.provenance import provenance
        from jackdem.pipeline.io import write_json
        write_json(args.json, {**summary, **provenance()})
    return 0


if __name__ == "__main__":
    sys.exit(main())
