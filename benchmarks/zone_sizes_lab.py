"""Do the zoned site's disc sizes change a layer's lab properties? c, φ and Es of each
layer's calibrated parameters with the fine (paper, 10–18 mm), transition and coarse radii
of the `quick` (zoned) preset, same specimen seeds and disc count.

PFC's deformability method makes kn = A·E/L size-free; with the disc count fixed, a
bigger specimen is a scaled copy (the inertial number of a test at the same platen speed
is unchanged too), so the three should agree within the seed scatter.

    python benchmarks/zone_sizes_lab.py [--params field_data/calibration/table2.json]
        [--seeds 0,1] [--layers all] [--workers 2]
"""
import argparse
import json
import time

from jackdem.calib.evaluate import evaluate
from jackdem.calib.executor import make_executor
from jackdem.pipeline.pile.site import PRESETS
from jackdem.pipeline.soils import layer_parameters, soil_sample

LAYERS = ["artificial_fill", "filling_sand", "medium_sand", "silty_clay", "coarse_sand"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default="field_data/calibration/table2.json")
    parser.add_argument("--seeds", default="0,1")
    parser.add_argument("--layers", default="all")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    spec = PRESETS["quick"]
    sizes = {"fine": (spec.rmin, spec.rmax),
             "transition": spec.zone.transition_radii(spec.rmin, spec.rmax),
             "coarse": (spec.zone.coarse_rmin, spec.zone.coarse_rmax)}
    layers = LAYERS if args.layers == "all" else args.layers.split(",")
    seeds = [int(s) for s in args.seeds.split(",")]
    executor = make_executor(workers=args.workers)
    rows = []
    with executor:
        for layer in layers:
            params, _ = layer_parameters(layer, args.params)
            for name, (rmin, rmax) in sizes.items():
                for seed in seeds:
                    t0 = time.perf_counter()
                    sample = soil_sample(layer, params, rmin=rmin, rmax=rmax)
                    r = evaluate(sample, seed=seed, executor=executor)
                    row = {"layer": layer, "size": name, "rmin_m": round(rmin, 4),
                           "rmax_m": round(rmax, 4), "seed": seed, "c_kPa": r.c_kPa,
                           "phi_deg": r.phi_deg, "phi_c0_deg": r.phi_c0_deg, "es_MPa": r.es_MPa,
                           "e50_MPa": r.e50_MPa, "seconds": time.perf_counter() - t0}
                    rows.append(row)
                    print(json.dumps({k: round(v, 3) if isinstance(v, float) else v
                                      for k, v in row.items()}), flush=True)
    print("\nlayer            size        c (kPa)        φ (°)     φ c=0 (°)    Es (MPa)   "
          "(mean over seeds, ± half the spread)")
    for layer in layers:
        for name in sizes:
            sel = [r for r in rows if r["layer"] == layer and r["size"] == name]

            def fmt(key):
                v = [r[key] for r in sel]
                return f"{sum(v) / len(v):7.2f} ± {0.5 * (max(v) - min(v)):5.2f}"
            print(f"{layer:16s} {name:10s} {fmt('c_kPa')} {fmt('phi_deg')} {fmt('phi_c0_deg')} "
                  f"{fmt('es_MPa')}")


if __name__ == "__main__":
    main()
