"""The paper's soil-plug mechanism, variant by variant (issue 23, part 4): pile runs of
both conditions at the zoned ``quick`` preset on two site seeds, for each model variant,
scored by the mechanism scorecard (``pipeline.report.mechanism``) against Sec. 4.3.1's
stages, condition a's drop after the soft→hard interface and condition b's coarse-sand
jump.

    python benchmarks/mechanism_study.py [--variants NAME,...] [--seeds 0,1]
        [--work jackdem-out/mechanism] [--workers 2]

Resumable: every run lives in ``--work/<variant>-<condition>-s<seed>`` and a finished one
is reused (``run_or_reuse``), an interrupted one resumed from its checkpoint. The
results are rewritten after every finished run, in
``benchmarks/results/mechanism_study.json``. Each run is single-threaded; ``--workers``
runs that many at a time (issue 23 asks for two at a time on 2 cores).
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CALIBRATED = "field_data/calibration/table2.json"
INTERFACE = "field_data/calibration/interface.json"

#: name -> (parameter file relative to the project or None for the paper's Table 2,
#: effects, what it changes). Each keeps the verified Table 1 properties of every layer
#: unless its text says otherwise.
VARIANTS = {
    "paper_table2": (None, {}, "the paper's Table 2 micro-parameters (field_data/"
                     "paper_table2.csv); pile-soil friction = each layer's particle "
                     "friction. Not our calibration: in this engine they give other "
                     "Table 1 properties (README 'Paper Table 2')"),
    "calibrated": (CALIBRATED, {}, "the shipped calibration (Table 1 verified); pile-soil "
                   "friction = each layer's particle friction"),
    "calibrated_interface": (INTERFACE, {}, "the shipped calibration with the calibrated "
                             "pile-soil interface (delta = 2/3 phi per layer, jackdem "
                             "interface)"),
    "calibrated_interface_k0": (INTERFACE, {"in_situ_stress": {"k0_factor": 1.0}},
                                "as calibrated_interface, the container brought to "
                                "K0 = 1 - sin(phi) per layer before the pile starts"),
    "calibrated_interface_wall_bonds": (
        INTERFACE, {"pile_wall_bonds": {"strength_ratio": 1.0}},
        "as calibrated_interface, with contact bonds between the bonded layers and the pile "
        "wall (each layer's own cb_tens and cb_shears; they form as contacts do and break "
        "like soil bonds)"),
    "calibrated_interface_wall_bonds_5": (
        INTERFACE, {"pile_wall_bonds": {"strength_ratio": 5.0}},
        "as calibrated_interface_wall_bonds, the pile-wall bonds 5 x the layer's own "
        "strengths (the effect's physical limit): is any adhesion enough to stall a plug?"),
    "calibrated_k0": (CALIBRATED, {"in_situ_stress": {"k0_factor": 1.0}},
                      "the shipped calibration, the container brought to K0 = 1 - "
                      "sin(phi) per layer before the pile starts"),
    "paper_table2_k0": (None, {"in_situ_stress": {"k0_factor": 1.0}},
                        "the paper's Table 2, the container brought to K0 = 1 - sin(phi) "
                        "per layer before the pile starts (settled, its stiff packing "
                        "keeps K0 = 1.2-1.9 from the generation)"),
    "calibrated_rolling_0.3": (CALIBRATED, {"rolling_resistance": {"rr_fric": 0.3}},
                               "the shipped calibration with rolling resistance 0.3 in "
                               "every soil and at the pile: changes every layer's Table 1 "
                               "properties (not recalibrated)"),
}
VARIANTS["calibrated_interface_bore"] = (
    INTERFACE, {}, "as calibrated_interface, on the quick-bore site: 5-9 mm discs within "
    "0.15 m of the pile axis (12 across the 164 mm bore; the paper and quick have 6), "
    "jacked to 3.2 m in condition a (its stall and drop lie above 3 m) and 4.6 m in b (its "
    "stall from 2 to 4 m and the coarse-sand jump at 4 m); about 4x a quick run a metre; "
    "lab properties do not depend on disc size (tests/test_zoned_site.py)")
#: variants on another site or to another depth than quick's 6 m: {preset, depth per
#: condition}; the bore runs stop below the depths the scorecard checks, to save time
VARIANT_SITE = {"calibrated_interface_bore": {"preset": "quick-bore",
                                              "depth": {"a": 3.2, "b": 4.6}}}
DEFAULT_VARIANTS = ("paper_table2", "calibrated", "calibrated_interface",
                    "calibrated_interface_k0")
DEPTHS = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)


def one_run(variant: str, condition: str, seed: int, work: str, cache: str) -> dict:
    from jackdem.pipeline.discrepancy.models import pile_run
    from jackdem.pipeline.report.mechanism import scorecard

    params, effects, _ = VARIANTS[variant]
    site = VARIANT_SITE.get(variant, {})
    t0 = time.perf_counter()
    frame, meta = pile_run(condition, site.get("preset", "quick"),
                           str(ROOT / params) if params else None, seed,
                           effects, Path(work) / f"{variant}-{condition}-s{seed}", cache,
                           threads=1, depth=site.get("depth", {}).get(condition))
    reached = float(frame["depth_m"].max())
    at = {f"{d:g}": {k: float(np.interp(d, frame["depth_m"], frame[k]))
                     for k in ("total_kN", "inner_kN", "outer_kN", "tip_kN",
                               "plug_length_m")} for d in DEPTHS if d <= reached + 1e-6}
    return {"variant": variant, "condition": condition, "seed": seed, "at": at,
            "preset": site.get("preset", "quick"), "depth_m": reached,
            "scorecard": scorecard(frame, condition), "in_situ": meta.get("in_situ"),
            "run_seconds": meta["timings_s"]["total"], "seconds": time.perf_counter() - t0}


def _check(card: dict, cid: str) -> dict | None:
    return next((c for c in card["checks"] if c["id"] == cid), None)


def targets(rows: list[dict]) -> dict:
    """Issue 23's targets for one variant's runs: condition a's stall (start 0.7-1.3 m,
    end 1.7-2.3 m) and drop (≥ 30 %) in every seed; condition b's stages (± 0.3 m) and
    jump (5-20 %) in every seed."""
    out = {}
    a = [r for r in rows if r["condition"] == "a"]
    b = [r for r in rows if r["condition"] == "b"]
    if a:
        def stall(r):
            return any(s["kind"] == "stall" and 0.7 <= s["from_m"] <= 1.3
                       and 1.7 <= s["to_m"] <= 2.3 for s in r["scorecard"]["stages"])
        drops = [(_check(r["scorecard"], "drop_after_interface") or {}).get("measured")
                 for r in a]
        out["a_stall_1_to_2m"] = all(stall(r) for r in a)
        out["a_drop"] = drops
        out["a_drop_at_least_30pc"] = all(d is not None and d >= 0.30 for d in drops)
    if b:
        stage_ids = ("stage_growth_to_stall_2m", "stage_stall_to_growth_4m")
        jumps = [(_check(r["scorecard"], "coarse_sand_jump") or {}).get("measured")
                 for r in b]
        out["b_stages"] = all(all((_check(r["scorecard"], i) or {}).get("met")
                                  for i in stage_ids) for r in b)
        out["b_jump"] = jumps
        out["b_jump_5_to_20pc"] = all(j is not None and 0.05 <= j <= 0.20 for j in jumps)
    return out


def stages_text(card: dict) -> str:
    return " | ".join(f"{s['kind']} {s['from_m']:.1f}-{s['to_m']:.1f}" for s in card["stages"])


def ship(variant: str, results: dict) -> Path:
    """Write the variant as a --params file, ``field_data/mechanism/<variant>.json``: every
    layer's parameters, its pile_fric table and effects, what it changes, and its
    scorecard targets from the study."""
    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.field import layer_keys
    from jackdem.pipeline.io import write_json
    from jackdem.pipeline.soils import layer_parameters, read_pile_friction

    params, effects, description = VARIANTS[variant]
    path = str(ROOT / params) if params else None
    doc = {"units": "SI",
           "layers": {k: layer_parameters(k, path)[0] for k in layer_keys()},
           "pile_fric": read_pile_friction(path), "effects": effects,
           "variant": variant, "changes": description,
           "made_from": params or "field_data/paper_table2.csv",
           "study": {"preset": results.get("preset"),
                     "targets": results["variants"][variant]["targets"],
                     "seeds": results["variants"][variant]["seeds"],
                     "results": "benchmarks/results/mechanism_study.json"},
           "parameter_source": "benchmarks/mechanism_study.py --ship", **provenance()}
    if not doc["pile_fric"]:
        del doc["pile_fric"]
    out = ROOT / "field_data" / "mechanism" / f"{variant}.json"
    write_json(out, doc)
    return out


def markdown(results: dict) -> str:
    """The study as a table: per variant, condition and seed, the plug stages, a's drop
    or b's jump, inner friction's share of the trend, checks met, and R at 2 and 6 m."""
    lines = ["| variant | condition, seed | plug stages (m; g growth, s stall) | a: drop / "
             "b: jump | inner share | met | R at 2 / 6 m (kN) |", "|---|---|---|---|---|---|---|"]
    for r in results["runs"]:
        card = r["scorecard"]
        by_id = {c["id"]: c for c in card["checks"]}
        key = by_id.get("drop_after_interface") or by_id.get("coarse_sand_jump") or {}
        inner = by_id.get("inner_dominates_trend", {}).get("measured")
        stages = ", ".join(f"{s['kind'][0]} {s['from_m']:.1f}–{s['to_m']:.1f}"
                           for s in card["stages"])
        value = key.get("measured")
        lines.append(f"| {r['variant']} | {r['condition']}, {r['seed']} | {stages} | "
                     + ("—" if value is None else f"{100 * value:.0f} %") + " | "
                     + ("—" if inner is None else f"{100 * inner:.0f} %")
                     + f" | {card['met']}/{card['judged']} | "
                     + " / ".join(f"{r['at'][d]['total_kN']:.0f}" if d in r["at"] else "—"
                                  for d in ("2", "6")) + " |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", default=",".join(DEFAULT_VARIANTS),
                        help=f"comma-separated, of {', '.join(VARIANTS)}")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--conditions", default="a,b")
    parser.add_argument("--work", default="jackdem-out/mechanism")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                             "mechanism_study.json"))
    parser.add_argument("--rescore", action="store_true",
                        help="score every stored run again from its jacking.csv in --work "
                             "(after a change of the scorecard; no runs)")
    parser.add_argument("--markdown", action="store_true",
                        help="print the results as a Markdown table (no runs)")
    parser.add_argument("--ship", default=None, metavar="VARIANT",
                        help="write that variant as field_data/mechanism/VARIANT.json from "
                             "the results (no runs)")
    args = parser.parse_args(argv)
    if args.markdown:
        print(markdown(json.loads(Path(args.out).read_text())))
        return 0
    if args.ship:
        if args.ship not in VARIANTS:
            parser.error(f"--ship: unknown variant {args.ship!r}")
        results = json.loads(Path(args.out).read_text())
        print(ship(args.ship, results))
        return 0
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = [v for v in variants if v not in VARIANTS]
    if unknown:
        parser.error(f"--variants: unknown {unknown}; allowed {', '.join(VARIANTS)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    conditions = [c.strip() for c in args.conditions.split(",")]
    work = Path(args.work).resolve()
    cache = str(work / "cache")
    jobs = [(v, c, s) for s in seeds for v in variants for c in conditions]

    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.io import write_json

    out = Path(args.out)
    old = json.loads(out.read_text()) if out.is_file() else {}
    # runs of other variants from earlier invocations stay in the results
    rows = [r for r in old.get("runs", [])
            if args.rescore or (r["variant"], r["condition"], r["seed"]) not in set(jobs)]

    def save():
        # another invocation may have added or rerun runs since this one started: the
        # file's rows stand, except those this invocation has run itself
        nonlocal rows
        if out.is_file() and not args.rescore:
            mine = {(r["variant"], r["condition"], r["seed"]) for r in fresh}
            rows = fresh + [r for r in json.loads(out.read_text()).get("runs", [])
                            if (r["variant"], r["condition"], r["seed"]) not in mine]
        by_variant = {}
        for v in VARIANTS:
            mine = [r for r in rows if r["variant"] == v]
            if mine:
                by_variant[v] = {"description": VARIANTS[v][2], "parameters": VARIANTS[v][0]
                                 or "field_data/paper_table2.csv", "effects": VARIANTS[v][1],
                                 **({"site": VARIANT_SITE[v]} if v in VARIANT_SITE else {}),
                                 "seeds": sorted({r["seed"] for r in mine}),
                                 "targets": targets(mine)}
        write_json(out, {"preset": "quick", "definition": "issue 23 targets: a stall "
                         "starting 0.7-1.3 m and ending 1.7-2.3 m and a drop >= 30 % after "
                         "the 2 m interface in condition a; condition b's stages within "
                         "+-0.3 m of 2 m and 4 m and its coarse-sand jump 5-20 %, in every "
                         "site seed", "variants": by_variant,
                         "runs": sorted(rows, key=lambda r: (r["variant"], r["condition"],
                                                             r["seed"])),
                         **provenance()})

    if args.rescore:
        import pandas as pd

        from jackdem.pipeline.report.mechanism import scorecard
        for row in rows:
            frame = pd.read_csv(work / f"{row['variant']}-{row['condition']}-s{row['seed']}"
                                / "jacking.csv")
            row["scorecard"] = scorecard(frame, row["condition"])
        jobs = []
    fresh: list[dict] = []  # the runs this invocation made (or reused) itself
    with ProcessPoolExecutor(args.workers) as pool:
        futures = {pool.submit(one_run, v, c, s, str(work), cache): (v, c, s)
                   for v, c, s in jobs}
        for f in as_completed(futures):
            row = f.result()
            rows.append(row)
            fresh.append(row)
            save()
            card = row["scorecard"]
            print(f"{row['variant']} {row['condition']} s{row['seed']}: "
                  f"{stages_text(card)}; met {card['met']}/{card['judged']}; "
                  + ", ".join(f"{d} m {row['at'][d]['total_kN']:.0f} kN"
                              for d in ("1", "2", "4", "6") if d in row["at"])
                  + f" ({row['run_seconds']:.0f} s)", file=sys.stderr, flush=True)
    if args.rescore:
        save()
    for v in (sorted({r["variant"] for r in rows}) if args.rescore else variants):
        mine = [r for r in rows if r["variant"] == v]
        print(f"{v}: {targets(mine)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
