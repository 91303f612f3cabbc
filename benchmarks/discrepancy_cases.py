"""Hidden-effect cases for the discrepancy workflow, timed: does it name the hidden effect
first, recover its parameter within 20 % and shrink the gap by 60 % or more, and leave a
null case alone?

Lab cases (150-disc filling-sand specimens, as in tests/test_discrepancy.py) and pile
cases at the ``test`` preset (three replicate piles on site seeds 0, 1, 2; the diagnosis
averages the same seeds). Uses our shipped calibration (field_data/calibration/table2.json).

    python benchmarks/discrepancy_cases.py --model pile            # the pile cases
    python benchmarks/discrepancy_cases.py --model lab --particles 800
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "field_data" / "calibration" / "table2.json")

LAB_CASES = ["rolling_resistance=0.15", "bond_strength_ratio=0.3", "loading_rate=20", ""]
# (layer, effect, specimen seed of the data): measurements from a specimen that is not
# the model's (seed 0), as real ones always are (issue 24 part 6); run with --other-seeds
LAB_OTHER_SEED_CASES = [("medium_sand", "", 15), ("filling_sand", "", 16),
                        ("medium_sand", "rolling_resistance=0.2", 11),
                        ("coarse_sand", "rolling_resistance=0.4", 12),
                        ("filling_sand", "bond_strength_ratio=0.5", 13),
                        ("filling_sand", "layer_strength.filling_sand=2.0", 13)]
# the calibrated top layers have little friction (fric 0.05-0.07; their bonds carry the
# strength), so a shaft factor has little to scale in the 1 m test pile: the cases below
# act on bonds, rolling and the pile-soil friction instead
PILE_CASES = [("a", "shallow_disturbance=0.6"), ("a", "rolling_resistance=0.3"),
              ("a", "loading_rate=5"), ("b", "rolling_resistance=0.3"),
              ("a", "interface_friction.filling_sand=2.5"), ("a", "")]
# the effects of issue 24 (a 1 m pile meets no 2 m section joint, so section_joints is
# measured at the quick preset instead: benchmarks/gap_parts.py), and a null case whose
# three piles stand on site seeds 3-5, not the diagnosis's 0-2 (as real piles never do)
PILE_CASES_24 = [("a", "axisymmetric_plug=2", 0), ("a", "layer_strength.filling_sand=2.0", 0),
                 ("a", "", 3)]


def one_case(model: str, effect: str, condition: str | None, work: Path, particles: int,
             workers: int, cache: Path, layer: str = "filling_sand", model_seed: int = 0,
             extra: tuple = ()) -> dict:
    from jackdem.pipeline.cli.main import main
    from jackdem.pipeline.discrepancy.synth import hidden_truth, parse_effect_option

    name = (effect or "null").replace("=", "-").replace(".", "-") + (
        f"-{condition}-s{model_seed}" if condition else f"-{layer}-s{model_seed}")
    data = work / f"{model}-{name}.csv"
    common = ["--params", PARAMS]
    if model == "lab":
        where = ["--layer", layer, "--particles", str(particles)]
    else:
        where = ["--condition", condition, "--preset", "test", "--cache", str(cache)]
    t0 = time.perf_counter()
    noise = "0.02" if model == "lab" else "0.03"  # as in tests/test_discrepancy.py for lab
    assert main(["synth", "--model", model, "--effect", effect, "--noise", noise,
                 "--seed", "1", "--model-seed", str(model_seed), "--out", str(data)]
                + where + common) == 0
    t_synth = time.perf_counter() - t0
    out = work / f"diag-{model}-{name}"
    seeds = ["--seeds", "0,1,2"] if model == "pile" else []
    t1 = time.perf_counter()
    assert main(["discrepancy", "--measured", str(data), "--model", model, "--out", str(out),
                 "--workers", str(workers), "--fit-calls", "10"] + where + common + seeds
                + list(extra)) == 0
    t_diag = time.perf_counter() - t1
    doc = json.loads((out / "discrepancy.json").read_text())
    truth = hidden_truth(data)
    row = {"case": effect or "null", "condition": condition, "layer": layer,
           "model_seed": model_seed, "named": [
        e["name"] for e in doc["named_effects"]], "first_ranked": (doc["ranking"][0]["name"]
                                                                   if doc["ranking"] else None),
        "gap_before": doc["gap_before"]["rms_z"], "gap_after": doc["gap_after"]["rms_z"],
        "gap_shrink": doc["gap_shrink"], "runs": doc["runs"], "synth_s": t_synth,
        "diagnosis_s": t_diag, "verdict": doc["verdict"]}
    if truth:
        (hidden, values), = truth.items()
        given = parse_effect_option(effect)[hidden]
        (param, value), = given.items()
        fitted = next((e["parameters"].get(param) for e in doc["named_effects"]
                       if e["name"] == hidden), None)
        spread = next((e for e in doc["named_effects"] if e["name"] == hidden), {})
        if spread.get("specimen_range"):
            # how far the truth lies from the fit, in the reported 1-SD range's units
            low, high = spread["specimen_range"][param]
            row.update({"range_1sd": [low, high], "sd_of_effect": spread["sd_of_effect"],
                        "truth_z": (value - fitted) / max(1e-12, (high - low) / 2)})
        row.update({"hidden": hidden, "truth": value, "fitted": fitted,
                    "error": None if fitted is None else fitted / value - 1,
                    "pass": (row["first_ranked"] == hidden and row["named"][:1] == [hidden]
                             and fitted is not None and abs(fitted / value - 1) <= 0.2
                             and doc["gap_shrink"] >= 0.6)})
    else:
        row["pass"] = not doc["named_effects"] and doc["verdict"].startswith("no missing")
    return row


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", choices=("lab", "pile"), default="pile")
    parser.add_argument("--particles", type=int, default=150)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--only", default=None, help="run only cases containing this text")
    parser.add_argument("--other-seeds", action="store_true",
                        help="lab: the cases whose data come from other specimen seeds")
    parser.add_argument("--issue24", action="store_true",
                        help="pile: the cases of the new effects and the other-site null")
    parser.add_argument("--scatter-seeds", default=None,
                        help="pass --scatter-seeds N to the lab diagnoses")
    parser.add_argument("--model-seeds", default=None,
                        help="lab: the model's specimen seeds, e.g. 0,1,2,3 (their mean is "
                             "the model; default the diagnosis's, 0)")
    parser.add_argument("--data-seed", type=int, default=None,
                        help="lab --other-seeds: make every selected case's data from this "
                             "specimen seed instead of its own")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    work = Path(tempfile.mkdtemp(prefix="jackdem-discrepancy-"))
    cache = work / "cache"
    if args.model == "lab" and args.other_seeds:
        cases = [(None, e, layer, s if args.data_seed is None else args.data_seed)
                 for layer, e, s in LAB_OTHER_SEED_CASES]
    elif args.model == "lab":
        cases = [(None, e, "filling_sand", 0) for e in LAB_CASES]
    elif args.issue24:
        cases = [(c, e, None, s) for c, e, s in PILE_CASES_24]
    else:
        cases = [(c, e, None, 0) for c, e in PILE_CASES]
    extra = ("--scatter-seeds", args.scatter_seeds) if args.scatter_seeds is not None else ()
    if args.model_seeds and args.model == "lab":
        extra += ("--seeds", args.model_seeds)
    rows = []
    for condition, effect, layer, model_seed in cases:
        if args.only and args.only not in (effect or "null"):
            continue
        row = one_case(args.model, effect, condition, work, args.particles, args.workers, cache,
                       layer or "filling_sand", model_seed, extra)
        rows.append(row)
        print(f"{row['case']:<45} {row['condition'] or row['layer']} s{row['model_seed']}: named {row['named'] or '-'}"
              f", fitted {row.get('fitted')}, gap {row['gap_before']:.2f} -> "
              f"{row['gap_after']:.2f} ({100 * row['gap_shrink']:.0f} %), {row['runs']} runs, "
              f"{row['diagnosis_s']:.0f} s -> {'PASS' if row['pass'] else 'FAIL'}",
              file=sys.stderr, flush=True)
    if args.json:
        print(json.dumps(rows, indent=2, default=str))
    print(f"{sum(r['pass'] for r in rows)}/{len(rows)} cases pass; work folder {work}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
