"""The 3D tube against the 2D slot and the field (issue 43): run (or reuse) 3D pile runs
and summarise them per 0.5 m of depth, with the mechanism scorecard of each run.

    python benchmarks/tube_runs.py --condition a --seeds 0,1 --out benchmarks/results/tube_quick3d
    python benchmarks/tube_runs.py --condition a --seeds 0 --speed 0.01 --depth 0.5 \\
        --tag half-speed --out benchmarks/results/tube_quick3d

Each run goes to OUT/CONDITION-sSEED[-TAG]/ (jacking.csv, run.json, tube.png) and is
resumed when it exists unfinished. ``--compare-2d DIR...`` adds 2D runs (folders with a
jacking.csv) of the same condition. The summary (OUT/summary_CONDITION.json) holds, per
0.5 m bin of tip depth and per run: the mean total, inner, outer and tip force (kN), the
plug length at the bin's end and the bin's IFR; the field piles' mean total; and each
run's scorecard (`jackdem.pipeline.report.mechanism.scorecard`).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from jackdem.dem.kit.provenance import provenance
from jackdem.pipeline.cli.tube import tube_params
from jackdem.pipeline.field import load_curves
from jackdem.pipeline.io import write_json
from jackdem.pipeline.report.mechanism import scorecard
from jackdem.pipeline.tube.jacking import TubeConfig, run_tube

BIN_M = 0.5


def bins(frame: pd.DataFrame, depth: float) -> list[dict]:
    out = []
    edges = np.arange(0.0, depth + 1e-9, BIN_M)
    if edges[-1] < depth - 1e-9:
        edges = np.append(edges, depth)  # a push shorter than a bin ends in a partial one
    for lo, hi in zip(edges[:-1], edges[1:]):
        rows = frame[(frame["depth_m"] > lo + 1e-9) & (frame["depth_m"] <= hi + 1e-9)]
        if rows.empty:
            continue
        row = {"from_m": float(lo), "to_m": float(hi)}
        for column in ("total_kN", "inner_kN", "outer_kN", "tip_kN"):
            row[column] = float(rows[column].mean())
        if "plug_length_m" in rows:
            plug = rows["plug_length_m"].to_numpy()
            before = frame[frame["depth_m"] <= lo + 1e-9]["plug_length_m"]
            start = float(before.iloc[-1]) if len(before) else 0.0
            row["plug_end_m"] = float(plug[-1])
            row["ifr"] = float((plug[-1] - start) / (hi - lo))
        out.append(row)
    return out


def ratios(runs: dict) -> list[dict]:
    """Per bin, the mean over the 3D runs of each force part over the mean over the 2D
    runs (their kN after the 2D→3D mapping): how far the mapping was off."""
    three = [r for r in runs.values() if r["dimension"] == 3]
    two = [r for r in runs.values() if r["dimension"] == 2]
    out = []
    if not three or not two:
        return out
    for k, b in enumerate(three[0]["bins"]):
        row = {"from_m": b["from_m"], "to_m": b["to_m"]}
        for column in ("total_kN", "inner_kN", "outer_kN", "tip_kN"):
            a = [r["bins"][k][column] for r in three if len(r["bins"]) > k]
            c = [r["bins"][k][column] for r in two if len(r["bins"]) > k]
            row[column] = float(np.mean(a) / np.mean(c)) if a and c and np.mean(c) else None
        out.append(row)
    return out


def field_bins(condition: str, depth: float) -> list[dict]:
    curves = load_curves()
    curves = curves[curves["condition"] == condition]
    mean = curves.groupby("depth_m")["total_kN"].mean().reset_index()
    out = []
    for lo in np.arange(0.0, depth - 1e-9, BIN_M):
        rows = mean[(mean["depth_m"] > lo + 1e-9) & (mean["depth_m"] <= lo + BIN_M + 1e-9)]
        if len(rows):
            out.append({"from_m": float(lo), "to_m": float(lo + BIN_M),
                        "total_kN": float(rows["total_kN"].mean())})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--condition", default="a")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--preset", default="quick3d")
    ap.add_argument("--speed", type=float, default=None)
    ap.add_argument("--density-scale", type=float, default=None)
    ap.add_argument("--depth", type=float, default=None)
    ap.add_argument("--tag", default="")
    ap.add_argument("--sector", type=float, default=None,
                    help="a rotationally periodic sector (degrees, 360/n) of the container")
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--cache", default="jackdem-out/cache")
    ap.add_argument("--compare-2d", nargs="*", default=[])
    ap.add_argument("--params", default=None,
                    help="parameter file (default: the site's 3D calibration, else its 2D "
                         "one, on purpose)")
    ap.add_argument("--2d-params", dest="allow_2d_params", action="store_true",
                    help="accept a 2D parameter file in these 3D runs on purpose")
    ap.add_argument("--out", default="benchmarks/results/tube_quick3d")
    args = ap.parse_args(argv)
    out = Path(args.out)
    # no 3D calibration ships yet: the 2D one, on purpose, unless --params names a file
    params, allow_2d = tube_params(args.params, allow_2d=args.allow_2d_params)
    runs = {}
    for seed in (int(s) for s in args.seeds.split(",")):
        cfg = TubeConfig(condition=args.condition, preset=args.preset, params_file=params,
                         speed=args.speed, density_scale=args.density_scale,
                         depth=args.depth, seed=seed, threads=args.threads,
                         allow_2d_params=allow_2d, sector_deg=args.sector)
        name = f"{args.condition}-s{seed}" + (f"-{args.tag}" if args.tag else "")
        folder = out / name
        done = folder / "run.json"
        if done.is_file() and json.loads(done.read_text()).get("complete"):
            meta = json.loads(done.read_text())
        else:
            meta = run_tube(cfg, folder, resume=(folder / "checkpoint").is_dir(),
                            cache_dir=args.cache)
        frame = pd.read_csv(folder / "jacking.csv")
        runs[name] = {"dimension": 3, "seed": seed, "bins": bins(frame, cfg.push_depth),
                      "scorecard": scorecard(frame, args.condition),
                      "bore": meta["bore"], "k0": meta["site"]["in_situ"]["settled"],
                      "particles": meta["particles"], "timings_s": meta["timings_s"],
                      "params_file": meta["config"].get("params_file"),
                      "params_dim": meta["config"].get("params_dim"),
                      "sector": meta.get("sector"),
                      "speed_m_s": meta["speed_m_s"], "density_scale": meta["density_scale"]}
        print(f"{name}: {meta['timings_s']['total']:.0f} s", file=sys.stderr)
    depth = max(r["bins"][-1]["to_m"] for r in runs.values())
    for folder in args.compare_2d:
        frame = pd.read_csv(Path(folder) / "jacking.csv")
        runs[f"2d:{Path(folder).name}"] = {"dimension": 2, "bins": bins(frame, depth),
                                            "scorecard": scorecard(frame, args.condition)}
    summary_ratio = ratios(runs)
    summary = {"condition": args.condition, "bin_m": BIN_M, "runs": runs,
               "ratio_3d_to_2d": summary_ratio,
               "field_mean_total_kN": field_bins(args.condition, depth),
               "command": "python benchmarks/tube_runs.py " + " ".join(argv or sys.argv[1:]),
               **provenance()}
    suffix = f"_{args.tag}" if args.tag else ""
    write_json(out / f"summary_{args.condition}{suffix}.json", summary)
    for name, run in runs.items():
        line = "  ".join(f"{b['to_m']:.1f}m {b['total_kN']:.1f}kN"
                         + (f" L{b['plug_end_m']:.2f} IFR{b['ifr']:.2f}" if "ifr" in b else "")
                         for b in run["bins"])
        print(f"{name:24s} {line}")
    print("field mean   " + "  ".join(f"{b['to_m']:.1f}m {b['total_kN']:.0f}kN"
                                      for b in summary["field_mean_total_kN"]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
