"""Zoned site against the uniform paper-resolution site: resistance parts, plug, IFR, time,
and the container stresses across the zone boundary.

Reads finished `jackdem jack` folders named CONDITION-PRESET-sSEED under --runs (for
example made with `jackdem jack --condition a --preset paper --seed 1 --out
RUNS/a-paper-s1 --params field_data/calibration/table2.json`) and the settled sites they
name (their run.json), prints one table per condition and writes zoned_vs_paper.png (and
.json) to --out.

Agreement statistic per quantity: on 0.2 m depth bins (row means), Δ(z) is the zoned
mean minus the paper mean and s(z) the pooled seed-to-seed standard deviation of one run;
if both sites gave the same distribution, Δ would scatter with s·sqrt(1/n_zoned +
1/n_paper), so z-score rms(Δ / that) ≈ 1 means "within the seed scatter" and ≫ 1 a
systematic difference. With two seeds a bin's s is itself very uncertain (one degree of
freedom), so z_pooled divides rms(Δ) by the s pooled over all bins instead.

    python benchmarks/zoned_vs_paper.py --runs RUNS [--zoned quick] [--out DIR]
"""
import argparse
import json
import re
from pathlib import Path

import matplotlib
import numpy as np
import pandas as pd

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

QUANTITIES = [("total_kN", "total (kN)"), ("outer_kN", "outer friction (kN)"),
              ("inner_kN", "inner friction (kN)"), ("tip_kN", "tip (kN)"),
              ("plug_length_m", "plug length (m)"), ("ifr", "IFR")]
BIN_M = 0.2


def load_runs(root: Path) -> dict:
    runs = {}
    for folder in sorted(root.glob("*-*-s*")):
        m = re.fullmatch(r"([ab])-(\w+)-s(\d+)", folder.name)
        meta_file = folder / "run.json"
        if not (m and meta_file.is_file()):
            continue
        meta = json.loads(meta_file.read_text())
        if not meta.get("complete"):
            continue
        frame = pd.read_csv(folder / "jacking.csv")
        runs.setdefault((m[1], m[2]), []).append({"seed": int(m[3]), "frame": frame, "meta": meta})
    return runs


def binned(frame: pd.DataFrame, column: str, edges: np.ndarray) -> np.ndarray:
    idx = np.digitize(frame["depth_m"], edges) - 1
    values = frame[column].to_numpy()
    if column == "ifr":  # a ratio of increments: the bin's IFR is its plug growth / 0.2 m
        plug = frame["plug_length_m"].to_numpy()
        out = []
        for k in range(len(edges) - 1):
            sel = np.flatnonzero(idx == k)
            out.append((plug[sel[-1]] - plug[sel[0]]) / (frame["depth_m"].iloc[sel[-1]]
                       - frame["depth_m"].iloc[sel[0]]) if sel.size > 1 else np.nan)
        return np.array(out)
    return np.array([values[idx == k].mean() if np.any(idx == k) else np.nan
                     for k in range(len(edges) - 1)])


def agreement(zoned: np.ndarray, paper: np.ndarray) -> dict:
    """(runs × bins) arrays → z-score and the mean difference relative to the mean."""
    nz, npp = zoned.shape[0], paper.shape[0]
    var = []
    for group in (zoned, paper):
        if group.shape[0] > 1:
            var.append(np.nanvar(group, axis=0, ddof=1))
    delta = np.nanmean(zoned, axis=0) - np.nanmean(paper, axis=0)
    out = {"mean_difference": float(np.nanmean(delta)),
           "mean_paper": float(np.nanmean(paper)), "mean_zoned": float(np.nanmean(zoned))}
    if var:
        s = np.sqrt(np.nanmean(var, axis=0))
        expected = s * np.sqrt(1.0 / nz + 1.0 / npp)
        ok = expected > 0
        out["z_rms"] = float(np.sqrt(np.nanmean((delta[ok] / expected[ok]) ** 2)))
        out["seed_sd_mean"] = float(np.nanmean(s))
        # with two seeds a bin's SD can be tiny by chance; the variance pooled over all
        # depths is the steadier yardstick
        pooled = float(np.sqrt(np.nanmean(np.nanmean(var, axis=0))))
        out["z_pooled"] = float(np.sqrt(np.nanmean(delta**2)) / (pooled * np.sqrt(1.0 / nz
                                                                                  + 1.0 / npp)))
    return out


def boundary_stresses(meta: dict, zone: dict):
    """σyy and σxx (kPa) in 0.3 m tall windows at 1–6 m depth, left and right of the axis:
    in the fine zone (0.10–0.25 m from the axis), the transition band, and the coarse zone
    (0.5–0.8 m), from the run's settled site (its cache file)."""
    from jackdem.dem import Simulation
    from jackdem.dem.measure import window_stress

    path = Path(meta["site"]["cache_file"])
    if not path.is_file():
        return None
    sim = Simulation.load(path)
    sim.cycle(1)  # the forces of the settled state
    top = float(meta["surface_y_m"])
    cx = 0.5 * float(meta["preset"]["width_m"])
    half, t = 0.5 * zone["width_m"], zone["transition_m"]
    bands = {"fine": (0.10, 0.25), "transition": (half, half + t), "coarse": (0.5, 0.8)}
    rows = []
    for depth in (1.0, 2.0, 3.0, 4.0, 5.0, 6.0):
        y0, y1 = top - depth - 0.15, top - depth + 0.15
        row = {"depth_m": depth}
        for name, (a, b) in bands.items():
            left = window_stress(sim, (cx - b, y0, cx - a, y1))
            right = window_stress(sim, (cx + a, y0, cx + b, y1))
            row[f"{name}_syy_kPa"] = 0.5 * (left["syy"] + right["syy"]) / 1e3
            row[f"{name}_sxx_kPa"] = 0.5 * (left["sxx"] + right["sxx"]) / 1e3
        rows.append(row)
    return pd.DataFrame(rows)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", default="jackdem-out/zoned-vs-paper")
    parser.add_argument("--out", default=None, help="figure folder (default RUNS)")
    parser.add_argument("--zoned", default="quick",
                        help="preset name of the zoned runs' folders")
    args = parser.parse_args()
    root = Path(args.runs)
    out = Path(args.out) if args.out else root
    runs = load_runs(root)
    edges = np.arange(0.0, 6.0 + 1e-9, BIN_M)
    centres = 0.5 * (edges[1:] + edges[:-1])
    conditions = sorted({c for c, _ in runs})
    summary = {}
    fig, axes = plt.subplots(len(conditions), len(QUANTITIES),
                             figsize=(3.0 * len(QUANTITIES), 4.2 * max(1, len(conditions))),
                             squeeze=False)
    for row, cond in enumerate(conditions):
        zoned, paper = runs.get((cond, args.zoned), []), runs.get((cond, "paper"), [])
        print(f"\ncondition {cond}: {len(zoned)} zoned run(s) (seeds "
              f"{[r['seed'] for r in zoned]}), {len(paper)} paper run(s) "
              f"(seeds {[r['seed'] for r in paper]})")
        info = {"zoned_seeds": [r["seed"] for r in zoned], "paper_seeds": [r["seed"] for r in paper]}
        for name, group in (("zoned", zoned), ("paper", paper)):
            if group:
                wall = [r["meta"]["timings_s"]["jacking"] + r["meta"]["timings_s"]
                        .get("jacking_before_resume", 0.0) for r in group]
                info[f"{name}_particles"] = group[0]["meta"]["particles"]
                info[f"{name}_jacking_s"] = wall
                print(f"  {name}: {group[0]['meta']['particles']} discs, jacking "
                      + ", ".join(f"{w / 60:.1f}" for w in wall) + " min")
        for col, (q, label) in enumerate(QUANTITIES):
            ax = axes[row, col]
            data = {}
            for name, group, colour in (("paper", paper, "black"), ("zoned", zoned, "tab:red")):
                if not group:
                    continue
                arr = np.array([binned(r["frame"], q, edges) for r in group])
                data[name] = arr
                for k, r in enumerate(group):
                    ax.plot(arr[k], centres, color=colour, lw=0.8, alpha=0.6,
                            label=f"{name} (seed {r['seed']})" if col == 0 else None)
                ax.plot(np.nanmean(arr, axis=0), centres, color=colour, lw=2.0)
            ax.set_title(label, fontsize=9)
            ax.invert_yaxis()
            ax.set_xlabel(label, fontsize=8)
            if col == 0:
                ax.set_ylabel(f"condition {cond}: tip depth (m)")
                ax.legend(fontsize=6)
            if "zoned" in data and "paper" in data:
                stats = agreement(data["zoned"], data["paper"])
                info[q] = stats
                z = stats.get("z_rms")
                zp = stats.get("z_pooled")
                print(f"  {q:15s} paper {stats['mean_paper']:8.2f}  zoned {stats['mean_zoned']:8.2f}"
                      f"  Δ {stats['mean_difference']:+8.2f}  seed SD "
                      f"{stats.get('seed_sd_mean', float('nan')):7.2f}  z_rms "
                      f"{z if z is not None else float('nan'):5.2f}  z_pooled "
                      f"{zp if zp is not None else float('nan'):5.2f}")
        zone = next((r["meta"]["preset"]["zone"] for r in zoned if r["meta"]["preset"].get("zone")),
                    None)
        for name, group in (("zoned", zoned), ("paper", paper)):
            if group and zone:
                table = boundary_stresses(group[0]["meta"], zone)
                if table is not None:
                    info[f"{name}_boundary_stresses_kPa"] = table.round(2).to_dict("records")
                    print(f"  {name} site, seed {group[0]['seed']}: settled stresses (kPa) in "
                          "the fine zone | transition | coarse windows")
                    print(table.round(1).to_string(index=False))
        summary[cond] = info
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "zoned_vs_paper.png", dpi=80)
    (out / "zoned_vs_paper.json").write_text(json.dumps(summary, indent=1, default=float))
    print(f"\nwrote {out / 'zoned_vs_paper.png'} and {out / 'zoned_vs_paper.json'}")


if __name__ == "__main__":
    main()
