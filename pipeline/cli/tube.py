"""``jackdem tube``: the open-ended pile in 3D (issue 43)."""
from __future__ import annotations

import json

from .common import DefaultsFormatter, positive_int, seed_int


def add_tube_parser(sub) -> None:
    from ..tube.site import TUBE_PRESETS
    presets = "; ".join(f"{name}: {p.note}, at {p.speed:g} m/s, density scale "
                        f"{p.density_scale:g}" for name, p in TUBE_PRESETS.items())
    tube = sub.add_parser(
        "tube", help="push the site's pipe pile into a 3D sphere site (a tube, not a slot)",
        description="3D pile-jacking run for one condition of the site: a zoned, layered "
                    "column of spheres in a frictionless cylinder, settled under gravity "
                    "and bonded (cached), and the open-ended pipe (the site's diameter and "
                    "wall) pushed down its axis at constant speed. Forces are measured on "
                    "the tube in kN with no 2D-to-3D mapping: total, inner and outer shaft, "
                    "annulus tip; the plug length, its IFR and the radial stress on the "
                    "shaft. Writes jacking.csv, run.json and tube.png; resumable. The "
                    "micro-parameters are the 2D calibration's unless --params says "
                    "otherwise: used in 3D they give other macro properties (no 3D "
                    f"calibration yet). Presets — {presets}.",
        formatter_class=DefaultsFormatter)
    tube.add_argument("--condition", default=None,
                      help="a condition of the site (default: the first, Xi'an: a)")
    tube.add_argument("--preset", choices=list(TUBE_PRESETS), default="quick3d",
                      help="container, sphere zones and loading")
    tube.add_argument("--params", metavar="FILE", default=None,
                      help="parameter file per layer (default: the site's shipped "
                           "calibration, field_data/calibration/table2.json for Xi'an; "
                           "'published' for the site's published table, paper Table 2)")
    tube.add_argument("--pile-fric", type=float, default=None,
                      help="pile-soil friction (default: the parameter file's calibrated "
                           "interface, else each layer's fric)")
    tube.add_argument("--speed", type=float, default=None, help="pile speed in m/s")
    tube.add_argument("--density-scale", type=float, default=None,
                      help="inertial mass factor")
    tube.add_argument("--depth", type=float, default=None, help="final tip depth in m")
    tube.add_argument("--seed", type=seed_int, default=0, help="site generation seed")
    tube.add_argument("--threads", type=positive_int, default=None,
                      help="numba threads (default: all cores)")
    tube.add_argument("--resume", action="store_true",
                      help="continue from the last checkpoint in --out")
    tube.add_argument("--out", default=None,
                      help="output folder (default: jackdem-out/tube/CONDITION-PRESET-sSEED)")
    tube.add_argument("--cache", default=None,
                      help="settled-site cache folder (default: $JACKDEM_CACHE or "
                           "jackdem-out/cache)")
    tube.add_argument("--json", action="store_true", help="print run.json to stdout")
    tube.set_defaults(func=cmd_tube)


def default_params() -> str | None:
    """The site's shipped calibration (None where it has none: its published table)."""
    from ..field import site_of
    path = site_of(None).file("calibration")
    return str(path) if path is not None and path.is_file() else None


def cmd_tube(args) -> int:
    from ..field import condition_names
    from ..tube.jacking import TubeConfig, run_tube

    params = args.params
    if params is None:
        params = default_params()
    elif params == "published":
        params = None
    cfg = TubeConfig(condition=args.condition or condition_names()[0], preset=args.preset,
                     params_file=params, pile_fric=args.pile_fric, speed=args.speed,
                     density_scale=args.density_scale, depth=args.depth, seed=args.seed,
                     threads=args.threads)
    out = args.out or f"jackdem-out/tube/{cfg.condition}-{cfg.preset}-s{cfg.seed}"
    meta = run_tube(cfg, out, resume=args.resume, cache_dir=args.cache,
                    progress=not args.json)
    if args.json:
        print(json.dumps(meta, indent=2, default=str))
    else:
        last = meta["rows"]
        print(f"condition {cfg.condition}, preset {cfg.preset}, seed {cfg.seed}: {last} rows, "
              f"{meta['particles']} spheres, Di/d50 = {meta['bore']['Di_over_d50']:.1f}, "
              f"{meta['timings_s']['total']:.0f} s; written to {out}/")
    return 0
