"""What the 2D calibration's micro-parameters give in 3D (issue 43): each layer's c, φ,
φ(c = 0), E50, ν and Es(1-2) from 3D triaxial tests at 50/100/200 kPa and the 3D
oedometer (calib/triaxial.py), beside its Table 1 targets and its 2D verified values.

    python benchmarks/lab_3d.py --layers filling_sand,medium_sand --spheres 1000 --seed 0
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from jackdem.calib.triaxial import lab_3d
from jackdem.dem.kit.provenance import provenance
from jackdem.pipeline.field import FIELD_DATA
from jackdem.pipeline.io import write_json
from jackdem.pipeline.soils import layer_parameters, site_targets, soil_sample


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--layers", default="filling_sand,medium_sand")
    ap.add_argument("--spheres", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default="benchmarks/results/lab_3d.json")
    args = ap.parse_args(argv)
    params_file = FIELD_DATA / "calibration" / "table2.json"
    shipped = json.loads(params_file.read_text())
    out = Path(args.out)
    rows = json.loads(out.read_text())["layers"] if out.is_file() else {}
    for key in args.layers.split(","):
        params, _ = layer_parameters(key, params_file)
        result = lab_3d(soil_sample(key, params), n=args.spheres, seed=args.seed,
                        threads=args.threads)
        verified = shipped["calibrations"][key]["verified"]
        rows[f"{key}/n{args.spheres}/s{args.seed}"] = {
            "layer": key, "spheres": args.spheres, "seed": args.seed, "parameters": params,
            "targets": site_targets(key), "3d": result,
            "2d_verified": {k: v.get("mean") for k, v in verified.items()
                            if isinstance(v, dict)}}
        print(f"{key}: 3D c {result['c_kPa']:.1f} kPa, phi {result['phi_deg']:.1f}, "
              f"phi(c=0) {result['phi_c0_deg']:.1f}, Es {result['es_MPa']:.1f} MPa "
              f"({result['seconds']:.0f} s); targets {site_targets(key)}", file=sys.stderr)
        write_json(out, {"layers": rows, "params_file": "field_data/calibration/table2.json",
                         "command": "python benchmarks/lab_3d.py " + " ".join(
                             argv or sys.argv[1:]), **provenance()})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
