"""Zone sweep: which fine-zone width (and depth, coarse size) keeps the zoned site's pile
run within the seed scatter of the uniform `paper` run, and what each costs.

Each variant is the `quick` preset with other zone fields, run on --seeds site seeds in
both conditions with the shipped calibration (one `run_jacking` per task, resumable: a
finished folder is reused, a checkpoint resumed). Then every zoned variant found under
--runs (any CONDITION-NAME-sSEED folder whose run.json has a zone, grouped by the zone's
contents, so the `quick` runs of benchmarks/zoned_vs_paper.py count as the 0.6 m
variant) is compared with the `paper` folders there by benchmarks/zoned_vs_paper.py's
statistic: z_pooled ≈ 1 is "within the seed scatter".

    python benchmarks/zone_sweep.py --runs RUNS --variant 0.45 --variant 0.9 \
        [--variant WIDTH:DEPTH:TRANSITION:RMIN:RMAX] [--seeds 0,1] [--workers 2] \
        [--threads 1] [--analyse-only]
"""
import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from zoned_vs_paper import BIN_M, QUANTITIES, agreement, binned, load_runs  # noqa: E402

PARAMS = str(Path(__file__).resolve().parent.parent / "field_data" / "calibration"
             / "table2.json")


def parse_variant(text: str):
    from jackdem.pipeline.pile.site import QUICK_ZONE, Zone
    fields = ("width_m", "depth_m", "transition_m", "coarse_rmin", "coarse_rmax")
    parts = [float(p) for p in text.split(":")]
    if not 1 <= len(parts) <= len(fields):
        raise SystemExit(f"--variant {text!r}: give WIDTH[:DEPTH[:TRANSITION[:RMIN:RMAX]]]")
    return Zone(**{**asdict(QUICK_ZONE), **dict(zip(fields, parts))})


def variant_name(zone) -> str:
    return (f"zw{round(zone.width_m * 100):03d}d{round(zone.depth_m * 10):03d}"
            f"c{round(zone.coarse_rmin * 1000):02d}")


def register(zone) -> str:
    """Make the variant a preset in this process (a worker registers its own)."""
    from jackdem.pipeline.pile.site import PRESETS
    name = variant_name(zone)
    PRESETS[name] = replace(PRESETS["quick"], name=name, zone=zone,
                            note=f"zone sweep variant {asdict(zone)}")
    return name


def run_one(zone_fields: dict, condition: str, seed: int, folder: str, cache: str,
            threads: int) -> float:
    from jackdem.pipeline.pile.jacking import JackingConfig, run_or_reuse
    from jackdem.pipeline.pile.site import Zone
    name = register(Zone(**zone_fields))
    meta = run_or_reuse(JackingConfig(condition=condition, preset=name, seed=seed,
                                      params_file=PARAMS, threads=threads), folder, cache)
    return meta["timings_s"]["total"]


def analyse(root: Path) -> dict:
    runs = load_runs(root)
    edges = np.arange(0.0, 6.0 + 1e-9, BIN_M)
    groups: dict = {}
    for (cond, name), group in runs.items():
        if name == "paper":
            continue
        for r in group:
            zone = r["meta"].get("preset", {}).get("zone")
            if zone:
                key = json.dumps(zone, sort_keys=True)
                groups.setdefault(key, {}).setdefault(cond, []).append(r)
    table = {}
    for key, by_cond in sorted(groups.items(), key=lambda kv: json.loads(kv[0])["width_m"]):
        zone = json.loads(key)
        row = {"zone": zone}
        for cond, group in sorted(by_cond.items()):
            paper = runs.get((cond, "paper"), [])
            if not paper:
                continue
            info = {"seeds": sorted(r["seed"] for r in group),
                    "particles": group[0]["meta"]["particles"],
                    "jacking_min": [round(r["meta"]["timings_s"]["jacking"] / 60, 1)
                                    for r in group]}
            for q, _ in QUANTITIES:
                zoned = np.array([binned(r["frame"], q, edges) for r in group])
                ref = np.array([binned(r["frame"], q, edges) for r in paper])
                info[q] = agreement(zoned, ref).get("z_pooled")
            row[cond] = info
        table[variant_name_from(zone)] = row
    return table


def variant_name_from(zone: dict) -> str:
    from jackdem.pipeline.pile.site import Zone
    return variant_name(Zone(**zone))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="jackdem-out/zoned-vs-paper")
    parser.add_argument("--variant", action="append", default=[],
                        help="WIDTH[:DEPTH[:TRANSITION[:RMIN:RMAX]]] (m), the rest as quick's")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--conditions", default="a,b")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--threads", type=int, default=1, help="numba threads per run")
    parser.add_argument("--cache", default=None, help="settled-site cache (default RUNS/cache)")
    parser.add_argument("--analyse-only", action="store_true")
    args = parser.parse_args()
    root = Path(args.runs)
    cache = args.cache or str(root / "cache")
    if not args.analyse_only and args.variant:
        tasks = []
        for text in args.variant:
            zone = parse_variant(text)
            for cond in args.conditions.split(","):
                for seed in (int(s) for s in args.seeds.split(",")):
                    tasks.append((asdict(zone), cond, seed,
                                  str(root / f"{cond}-{variant_name(zone)}-s{seed}")))
        print(f"{len(tasks)} run(s) on {args.workers} worker(s) × {args.threads} thread(s)")
        with ProcessPoolExecutor(args.workers, mp_context=get_context("spawn")) as pool:
            futures = {pool.submit(run_one, *t, cache, args.threads): t for t in tasks}
            for fut, t in futures.items():
                print(f"  {Path(t[3]).name}: {fut.result() / 60:.1f} min", flush=True)
    table = analyse(root)
    names = [q for q, _ in QUANTITIES]
    print("\nz_pooled against paper (≈1: within the seed scatter), particles, jacking min")
    print(f"{'variant':>16} {'cond':>4} {'discs':>6} {'min':>10} " + " ".join(
        f"{n[:9]:>9}" for n in names))
    for name, row in table.items():
        for cond in ("a", "b"):
            info = row.get(cond)
            if not info:
                continue
            print(f"{name:>16} {cond:>4} {info['particles']:>6} "
                  f"{','.join(map(str, info['jacking_min'])):>10} " + " ".join(
                      f"{info[n]:9.2f}" if info[n] is not None else f"{'-':>9}"
                      for n in names))
    out = root / "zone_sweep.json"
    out.write_text(json.dumps(table, indent=1, default=float))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
