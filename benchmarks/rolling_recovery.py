"""How well one measured specimen pins a hidden effect: rolling resistance fitted from many
data specimens that are not the model's, against models of 1, 4 and 8 specimens, and the
spread the diagnosis predicts for it (issue 24 part 6).

Every specimen runs the lab tests of the workflow (three biaxial tests and the oedometer,
pipeline.discrepancy.models.lab_task) at 800 discs by default. The model's specimens run
at a grid of rr_fric values; each data specimen at the hidden value only, plus 2 % noise
per curve as `jackdem synth` adds. A data specimen's fit is the whitened least squares
of the diagnosis (covariance from the scatter specimens, as `--scatter-seeds`), once
along the model's secant from off to the truth (linear) and once over the model's
curves interpolated in rr_fric (nonlinear, as the diagnosis's search). Printed per model
size: mean, SD and the share within 20 % of the truth, beside the SD that
`noise.paired_effect` predicts from the model's own specimens. Runs are kept in
``OUT/runs.pkl`` (rerun to resume).

    python benchmarks/rolling_recovery.py --out /tmp/rolling [--data-seeds 8-27]
"""
import argparse
import json
import math
import os
import pickle
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.evaluate import DEFAULT_SIGMA3_KPA, versions  # noqa: E402
from jackdem.calib.oedometer import DEFAULT_STAGES_KPA  # noqa: E402
from jackdem.dem.kit.atomic import atomic_open  # noqa: E402
from jackdem.pipeline.discrepancy.models import (LAB_CURVE_SETTINGS,  # noqa: E402
                                                 LAB_STRAIN_GRID, lab_task, smooth_on)
from jackdem.pipeline.discrepancy.noise import (NoiseModel, finite_mask,  # noqa: E402
                                                paired_effect, seed_covariance)
from jackdem.pipeline.soils import layer_parameters, soil_sample  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "field_data" / "calibration" / "table2.json"
RR_GRID = (0.0, 0.1, 0.15, 0.2, 0.25)


def seed_list(text: str) -> list[int]:
    out = []
    for part in text.split(","):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


def job(layer, particles, seed, rr):
    params, _ = layer_parameters(layer, str(PARAMS))
    sample = soil_sample(layer, params, n=particles)
    effects = {"rolling_resistance": {"rr_fric": rr}} if rr else {}
    return (seed, rr), lab_task(sample, LAB_CURVE_SETTINGS, tuple(DEFAULT_SIGMA3_KPA),
                                tuple(DEFAULT_STAGES_KPA), seed, effects, layer)


def run_all(jobs, layer, particles, store: Path, workers: int) -> dict:
    done = pickle.loads(store.read_bytes()) if store.exists() else {}
    todo = [j for j in jobs if j not in done]
    t0 = time.time()
    with ProcessPoolExecutor(workers) as ex:
        futures = [ex.submit(job, layer, particles, s, rr) for s, rr in todo]
        for k, f in enumerate(futures):
            key, raw = f.result()
            done[key] = raw
            with atomic_open(store, "wb") as fh:
                pickle.dump(done, fh)
            print(f"{k + 1}/{len(todo)} seed {key[0]} rr {key[1]}: {time.time() - t0:.0f} s",
                  file=sys.stderr, flush=True)
    return done


def on_grid(raw: dict, names: list[str]) -> np.ndarray:
    return np.concatenate([smooth_on(*raw[n], LAB_STRAIN_GRID) if n.startswith("biaxial")
                           else np.asarray(raw[n][1], float) for n in names])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layer", default="medium_sand")
    parser.add_argument("--particles", type=int, default=800)
    parser.add_argument("--truth", type=float, default=0.2, help="hidden rr_fric")
    parser.add_argument("--model-seeds", default="0-7")
    parser.add_argument("--data-seeds", default="8-27")
    parser.add_argument("--scatter-seeds", default="1000-1023")
    parser.add_argument("--no-data-nulls", action="store_true",
                        help="run the data specimens at the hidden value only (their runs "
                             "without it serve only the peak-strength summary): saves a "
                             "third of the runs at large sizes")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", required=True)
    parser.add_argument("--json", default=None, help="write the summary here too")
    args = parser.parse_args(argv)
    if args.truth not in RR_GRID:
        parser.error(f"--truth {args.truth}: allowed one of the model's grid {RR_GRID}")
    model_seeds, data_seeds = seed_list(args.model_seeds), seed_list(args.data_seeds)
    scatter_seeds = seed_list(args.scatter_seeds)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = ([(s, rr) for s in model_seeds for rr in RR_GRID]
            + [(s, rr) for s in data_seeds
               for rr in ((args.truth,) if args.no_data_nulls else (0.0, args.truth))]
            + [(s, 0.0) for s in scatter_seeds])
    t0 = time.time()
    runs = run_all(jobs, args.layer, args.particles, out / "runs.pkl", args.workers)
    names = sorted(runs[jobs[0]])
    V = {key: on_grid(raw, names) for key, raw in runs.items()}
    sizes = [len(on_grid(runs[jobs[0]], [n])) for n in names]
    # the synthetic data's noise: 2 % of each curve's RMS (pipeline.discrepancy.synth)
    base = np.mean([V[(s, 0.0)] for s in model_seeds], axis=0)
    split = np.cumsum(sizes)[:-1]
    sd = np.concatenate([np.full(n, 0.02 * math.sqrt(np.nanmean(b ** 2)))
                         for n, b in zip(sizes, np.split(base, split))])
    diag = dict(zip(names, np.split(sd ** 2, split)))
    scatter = np.array([V[(s, 0.0)] for s in scatter_seeds])
    rows_of = NoiseModel(names, diag).split_rows
    rng = np.random.default_rng(0)
    noisy = {b: V[(b, args.truth)] + rng.normal(0.0, 1.0, sd.size) * sd for b in data_seeds}
    fine = np.linspace(0.0, max(RR_GRID), 101)
    summary = {"layer": args.layer, "particles": args.particles, "truth": args.truth,
               "model_seeds": model_seeds, "data_seeds": data_seeds,
               "scatter_seeds": [scatter_seeds[0], scatter_seeds[-1]],
               "parameters": "field_data/calibration/table2.json", "noise_seed": 0,
               "versions": versions(), "models": {}}
    for m in (m for m in (1, 4, 8) if m <= len(model_seeds)):
        groups = [model_seeds[i:i + m] for i in range(0, len(model_seeds) - m + 1, m)]
        noise = NoiseModel(names, diag, seed_covariance(rows_of(scatter), names,
                                                        scatter_seeds), 1.0 / m + 1.0)
        linear, nonlinear = [], []
        for group in groups:
            curves = np.array([np.mean([V[(s, rr)] for s in group], axis=0) for rr in RR_GRID])
            ok = finite_mask(*curves)
            W = np.array([noise.whiten(c, ok) for c in curves])
            secant = W[RR_GRID.index(args.truth)] - W[0]
            for b in data_seeds:
                z = noise.whiten(noisy[b], ok)
                linear.append(args.truth * float(secant @ (z - W[0])) / float(secant @ secant))
                at = np.array([[np.interp(x, RR_GRID, W[:, j]) for j in range(W.shape[1])]
                               for x in fine])
                nonlinear.append(float(fine[np.argmin(np.sum((at - z) ** 2, axis=1))]))
        # what the diagnosis would predict from the model's own specimens (held out in pairs)
        off = np.array([V[(s, 0.0)] for s in model_seeds])
        on = np.array([V[(s, args.truth)] for s in model_seeds])
        pred = paired_effect(noise, off, on, m)
        row = {"fits": len(linear), "predicted_sd": args.truth * pred["sd"] if pred else None}
        for label, fits in (("linear", linear), ("nonlinear", nonlinear)):
            f = np.array(fits)
            row[label] = {"mean": float(f.mean()), "sd": float(f.std(ddof=1)),
                          "within_20pct": float(np.mean(np.abs(f / args.truth - 1) <= 0.2))}
        summary["models"][str(m)] = row
        print(f"model of {m} specimen(s), {row['fits']} fits: linear "
              f"{row['linear']['mean']:.3f} ± {row['linear']['sd']:.3f} "
              f"({100 * row['linear']['within_20pct']:.0f} % within 20 %), nonlinear "
              f"{row['nonlinear']['mean']:.3f} ± {row['nonlinear']['sd']:.3f} "
              f"({100 * row['nonlinear']['within_20pct']:.0f} %); predicted SD "
              f"{row['predicted_sd'] if row['predicted_sd'] is None else round(row['predicted_sd'], 3)}")
    q200 = next(n for n in names if "200 kPa" in n and n.endswith("q_kPa"))
    peaks = {s: float(np.nanmax(runs[(s, 0.0)][q200][1]))
             for s in sorted({s for s, r in runs if r == 0.0})}
    groups = {"model": model_seeds, "scatter": scatter_seeds,
              **({} if args.no_data_nulls else {"data": data_seeds})}
    summary["peak_q_200kPa_kPa"] = {
        g: {"mean": float(np.mean([peaks[s] for s in seeds])),
            "sd": float(np.std([peaks[s] for s in seeds], ddof=1))}
        for g, seeds in groups.items()}
    summary["seconds"] = time.time() - t0
    print(json.dumps(summary["peak_q_200kPa_kPa"]))
    if args.json:
        with atomic_open(args.json, "w") as fh:
            json.dump(summary, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
