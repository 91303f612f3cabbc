"""What the geometry and construction candidates of the field gap do (issue 24 parts 1
and 3): pile runs of both conditions at the zoned ``quick`` preset with the shipped
calibration, without effects, with a tube's plug (``axisymmetric_plug``, factor 2) and
with a pause at every 2 m section joint (``section_joints``), the total resistance at
1, 2, 4 and 6 m against the run without effects and the field mean, and each joint's
relaxation and restart.

    python benchmarks/gap_parts.py [--seeds 0] [--work jackdem-out/gap-parts]
    python benchmarks/gap_parts.py --diagnose jackdem-out/field-new   # then: the field
        # diagnoses of both conditions with the two new candidates added, from copies of
        # the shipped ones (field_data/diagnosis/, whose stored runs they reuse) and from
        # the runs above

Resumable: finished runs in --work are reused (``run_or_reuse``); results in
``benchmarks/results/gap_parts.json``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PARAMS = str(ROOT / "field_data" / "calibration" / "table2.json")
VARIANTS = {"none": {}, "axisymmetric_plug=2": {"axisymmetric_plug":
                                                {"inner_friction_factor": 2.0}},
            "section_joints=5s": {"section_joints": {"pause_s": 5.0}}}
DEPTHS = (1.0, 2.0, 4.0, 6.0)


def one_run(condition: str, variant: str, seed: int, work: str, cache: str) -> dict:
    from jackdem.pipeline.discrepancy.models import pile_run
    t0 = time.perf_counter()
    frame, meta = pile_run(condition, "quick", PARAMS, seed, VARIANTS[variant],
                           Path(work) / f"{condition}-{variant}-s{seed}", cache, threads=1)
    at = {f"{d:g}": {k: float(np.interp(d, frame["depth_m"], frame[k]))
                     for k in ("total_kN", "inner_kN", "outer_kN", "tip_kN",
                               "plug_length_m")} for d in DEPTHS}
    joints = []
    for p in meta.get("pauses", []):
        z = p["depth_m"]
        before = frame.loc[frame["depth_m"] <= z + 1e-9, "total_kN"].iloc[-1]
        after = frame.loc[(frame["depth_m"] > z) & (frame["depth_m"] <= z + 0.2), "total_kN"]
        joints.append({**p, "total_kN_at_joint": float(before),
                       "total_kN_next_0.2m_max": float(after.max()),
                       "restart_change": float(after.max() / before - 1)})
    return {"condition": condition, "variant": variant, "seed": seed, "at": at,
            "joints": joints, "seconds": time.perf_counter() - t0,
            "run_seconds": meta["timings_s"]["total"]}


def field_mean(condition: str) -> dict:
    import pandas as pd
    curves = pd.read_csv(ROOT / "field_data" / "piles" / "curves.csv")
    out = {}
    for d in DEPTHS:
        vals = [float(np.interp(d, g["depth_m"], g["total_kN"]))
                for _, g in curves[curves["condition"] == condition].groupby("pile")]
        out[f"{d:g}"] = float(np.mean(vals))
    return out


def diagnose_new_candidates(work: Path, out: Path, workers: int, conditions: str = "ab",
                            layer_strength: bool = False) -> list[dict]:
    """Field diagnoses (site seed 0, one round) of the conditions with the two new
    candidates beside the old ones (and ``layer_strength`` too when asked), in copies of
    the shipped diagnoses (whose runs of the old candidates are reused); the probe runs
    above are copied
    into each copy's run folder under the names the diagnosis gives them, their recorded
    parameter path rewritten for the new place (run.json keeps it relative)."""
    import shutil

    from jackdem.calib.executor import make_executor
    from jackdem.dem.kit.provenance import portable_path
    from jackdem.pipeline.discrepancy.run import DiagnosisConfig, run_diagnosis
    from jackdem.pipeline.discrepancy.store import effects_key
    from jackdem.pipeline.effects import EFFECTS, check_effects
    from jackdem.pipeline.io import write_json

    docs = []
    for condition in conditions:
        target = out / f"field-{condition}"
        if not target.exists():
            shutil.copytree(ROOT / "field_data" / "diagnosis" / f"field-{condition}", target)
        for variant, effects in VARIANTS.items():
            src = work / f"{condition}-{variant}-s0"
            if not effects or not (src / "run.json").is_file():
                continue
            dst = target / "runs" / f"{condition}-quick-{effects_key(check_effects(effects, 'pile'))}-s0"
            if not dst.exists():
                shutil.copytree(src, dst, ignore=shutil.ignore_patterns("checkpoint"))
                meta = json.loads((dst / "run.json").read_text())
                meta["config"]["params_file"] = portable_path(PARAMS, dst)
                write_json(dst / "run.json", meta)
        cfg = DiagnosisConfig.field(condition, "quick", PARAMS, target)
        # every pile candidate; the per-layer strength factor only when asked, since its
        # probes (two per layer the pile reaches) cost eight more runs in a, six in b
        cfg = DiagnosisConfig(**{**cfg.__dict__, "candidates": tuple(
            n for n, e in EFFECTS.items() if "pile" in e.models
            and (layer_strength or n != "layer_strength"))})
        with make_executor(workers) as pool:
            doc = run_diagnosis(cfg, log=lambda m: print(m, file=sys.stderr, flush=True),
                                executor=pool)
        docs.append(doc)
        for row in doc["ranking"]:
            print(f"{condition}: {row['name']}: closes {100 * row['closes_excess']:.1f} % of "
                  f"the excess chi2 at {row['parameters']} (dBIC {row['delta_bic']:.0f}"
                  f"{'; ' + '; '.join(row['at_bound']) if row['at_bound'] else ''})")
        print(f"{condition}: {doc['verdict']}")
    return docs


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", default="0")
    parser.add_argument("--work", default="jackdem-out/gap-parts")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                             "gap_parts.json"))
    parser.add_argument("--diagnose", default=None, metavar="DIR",
                        help="after the runs: the field diagnoses with the new candidates")
    parser.add_argument("--conditions", default="ab",
                        help="the conditions --diagnose diagnoses (default: ab)")
    parser.add_argument("--layer-strength", action="store_true",
                        help="--diagnose with the per-layer strength factor as a candidate "
                             "too (eight more pile runs in a, six in b)")
    parser.add_argument("--diagnose-only", action="store_true",
                        help="skip the probe runs and results above (the copied diagnoses "
                             "already hold them) and only diagnose")
    args = parser.parse_args(argv)
    if not args.conditions or set(args.conditions) - set("ab"):
        parser.error(f"--conditions: {args.conditions!r}; allowed: a, b or ab")
    if args.diagnose_only:
        if not args.diagnose:
            parser.error("--diagnose-only needs --diagnose DIR")
        diagnose_new_candidates(Path(args.work).resolve(), Path(args.diagnose).resolve(),
                                args.workers, args.conditions, args.layer_strength)
        return 0
    seeds = [int(s) for s in args.seeds.split(",")]
    work = Path(args.work).resolve()
    cache = str(work / "cache")
    jobs = [(c, v, s) for s in seeds for c in "ab" for v in VARIANTS]
    rows = []
    # the runs without effects first: each condition's settled site is then cached once
    order = sorted(jobs, key=lambda j: (j[1] != "none", j))
    with ProcessPoolExecutor(args.workers) as pool:
        futures = [pool.submit(one_run, c, v, s, str(work), cache) for c, v, s in order]
        for f in futures:
            row = f.result()
            rows.append(row)
            print(f"{row['condition']} {row['variant']:<22} s{row['seed']}: " + ", ".join(
                f"{d} m {row['at'][d]['total_kN']:.0f} kN" for d in row["at"])
                + f" ({row['run_seconds']:.0f} s)", file=sys.stderr, flush=True)
    summary = []
    for row in rows:
        base = next(r for r in rows if r["condition"] == row["condition"]
                    and r["seed"] == row["seed"] and r["variant"] == "none")
        field = field_mean(row["condition"])
        summary.append({**row, "ratio_to_none": {d: row["at"][d]["total_kN"]
                                                 / base["at"][d]["total_kN"] for d in row["at"]},
                        "field_over_model": {d: field[d] / row["at"][d]["total_kN"]
                                             for d in row["at"]}, "field_kN": field})
    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.io import write_json
    write_json(Path(args.out), {"params": "field_data/calibration/table2.json",
                                "preset": "quick", "variants": VARIANTS, "runs": summary,
                                **provenance()})
    for row in summary:
        print(f"{row['condition']} {row['variant']:<22} x none: " + ", ".join(
            f"{d} m {row['ratio_to_none'][d]:.2f}" for d in row["at"]) + "; field/model: "
            + ", ".join(f"{row['field_over_model'][d]:.1f}" for d in row["at"]))
    if args.diagnose:
        diagnose_new_candidates(work, Path(args.diagnose).resolve(), args.workers,
                                args.conditions, args.layer_strength)
    return 0


if __name__ == "__main__":
    sys.exit(main())
