"""`jackdem calibrate`, `jackdem verify` and `jackdem table2`."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from calib.calibrate import CalibrationError
from dem.provenance import provenance
from calib.executor import default_workers, make_executor

from .calibration import (DEFAULT_BUDGET, DEFAULT_VERIFY_SEEDS, SEARCH_PARTICLES,
                          VERIFY_PARTICLES, LayerCalibration, calibrate_layer, parse_bounds,
                          verify_parameters)
from .field import LAYER_KEYS, layer_key, load_layers
from .io import write_csv, write_json, write_text
from .soils import site_targets, table2_parameters
from .cli_common import DefaultsFormatter

DEFAULT_OUT = "jackdem-out/calibration"


def _seeds(text: str) -> tuple[int, ...]:
    try:
        seeds = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise ValueError(f"--seeds = {text!r}: expected comma-separated whole numbers") from None
    if len(seeds) < 2:
        raise ValueError(f"--seeds = {text!r}: give at least 2 seeds")
    return seeds


def _workers(args) -> int:
    workers = args.workers if args.workers is not None else default_workers()
    if workers < 1:
        raise ValueError(f"--workers = {workers}: must be >= 1")
    return workers


def _job(args, layer, pool=None) -> LayerCalibration:
    # a Dask cluster's batch is its worker count; the local pool's is --workers
    batch = getattr(pool, "workers", None) or _workers(args)
    return LayerCalibration(
        layer=layer_key(layer), budget=args.budget, batch=batch,
        search_particles=args.search_particles, verify_particles=args.particles,
        verify_seeds=_seeds(args.verify_seeds), seed=args.seed,
        bounds=tuple(sorted(parse_bounds(args.bounds).items())), rolling=args.rolling)


def _print_calibrated(doc: dict) -> None:
    print(f"{doc['layer']}: {doc['stopped']} after {doc['evaluations']} search evaluations "
          f"+ {doc['verification_evaluations']} verification ({doc['wall_s']:.0f} s); "
          f"{'ok' if doc['ok'] else 'NOT within tolerance'}")
    params = ", ".join(f"{k} = {v:.4g}" for k, v in doc["parameters_paper_units"].items())
    print(f"  parameters (paper units, kPa): {params}")
    for name, entry in doc["verified"].items():
        if entry.get("mean") is None:
            continue
        line = f"  {name:11s} {entry['mean']:9.3f} ± {entry.get('se') or 0:.3f}"
        if "target" in entry:
            line += (f"   target {entry['target']:g} ± {entry['tolerance']:.3g}  "
                     f"{'ok' if entry.get('ok') else 'MISS'}")
        print(line)


def cmd_calibrate(args) -> int:
    out = Path(args.out or DEFAULT_OUT)
    _job(args, args.layer)  # bad options are reported before any cluster starts
    with make_executor(_workers(args), args.scheduler) as pool:
        doc = calibrate_layer(_job(args, args.layer, pool), out, pool, resume=args.resume,
                              progress=not args.json)
    if args.json:
        print(json.dumps(doc, indent=2, default=str))
    else:
        _print_calibrated(doc)
        print(f"  written to {out}/calibrated_{doc['layer']}.json")
    return 0


def cmd_verify(args) -> int:
    seeds = _seeds(args.seeds)
    workers = min(_workers(args), len(seeds))
    with make_executor(workers, args.scheduler) as pool:
        result = verify_parameters(args.layer, args.params, seeds, particles=args.particles,
                                   executor=pool)
    if args.json:
        print(json.dumps(result, indent=2, default=str))
        return 0
    print(f"{result['layer']}: {args.params} on seeds {','.join(map(str, seeds))}, "
          f"{result['particles']} discs ({result['seconds']:.0f} s)")
    print(f"  {'property':9s} {'target':>8s} {'mean':>9s} {'SE':>7s} {'error':>8s} "
          f"{'tol':>6s}  ok")
    for name, p in result["properties"].items():
        if p["mean"] is None:
            continue
        tgt = "—" if p["target"] is None else f"{p['target']:g}"
        err = "—" if p["error"] is None else f"{p['error']:+.2f}"
        tol = "—" if p["tolerance"] is None else f"{p['tolerance']:.2f}"
        ok = "—" if p["ok"] is None else ("yes" if p["ok"] else "NO")
        print(f"  {name:9s} {tgt:>8s} {p['mean']:9.2f} {p['se'] or 0:7.2f} {err:>8s} "
              f"{tol:>6s}  {ok}   ({p['output']})")
    print(f"  overall: {'ok' if result['ok'] else 'NOT ok'}")
    return 0


def table2_rows(docs: dict) -> list[dict]:
    """One row per layer: calibrated parameters (paper units) beside Table 2, and the
    achieved c, φ, Es (verified mean ± SE) beside Table 1."""
    layers = load_layers()
    rows = []
    for key, doc in docs.items():
        ours = doc["parameters_paper_units"]
        paper = table2_parameters(key)
        t1 = site_targets(key)
        v = doc["verified"]
        bonded = layers.loc[key, "contact_model"] == "linear_contact_bond"
        phi_name = "phi_deg" if bonded else "phi_c0_deg"
        row = {"layer": key, "model": layers.loc[key, "contact_model"]}
        for name in ("fric", "kratio"):
            row[f"{name}"] = ours[name]
            row[f"{name}_paper"] = paper[name]
        for name in ("emod", "cb_tens", "cb_shears"):
            row[f"{name}_kPa"] = ours.get(f"{name}_kPa", 0.0)
            row[f"{name}_kPa_paper"] = paper[name] / 1e3
        row["rr_fric"] = ours.get("rr_fric", 0.0)
        for prop, name, target in (("c_kPa", "c_kPa", t1["c_kPa"] if bonded else None),
                                   ("phi_deg", phi_name, t1["phi_deg"]),
                                   ("es_MPa", "es_MPa", t1["es_MPa"])):
            entry = v.get(name, {})
            row[f"{prop}_table1"] = target
            row[f"{prop}_mean"] = entry.get("mean")
            row[f"{prop}_se"] = entry.get("se")
            row[f"{prop}_ok"] = entry.get("ok")
        row["phi_definition"] = "free fit" if bonded else "fit with c = 0"
        row["ok"] = doc["ok"]
        row["evaluations"] = doc["evaluations"]
        row["wall_s"] = doc["wall_s"]
        rows.append(row)
    return rows


def _fmt(mean, se, digits=1):
    if mean is None:
        return "—"
    return f"{mean:.{digits}f} ± {se:.{digits}f}" if se is not None else f"{mean:.{digits}f}"


def table2_markdown(rows: list[dict], paper_through_engine: dict | None) -> str:
    lines = ["# Calibrated Table 2", "",
             "Micro-parameters (paper units: emod and bond strengths in kPa) found by "
             "`jackdem table2`, beside the paper's Table 2 (field_data/paper_table2.csv). "
             "The inverse problem is not unique: the parameters need not match the paper's, "
             "the macro errors must be small.", "",
             "| layer | model | fric (paper) | kratio (paper) | emod kPa (paper) | "
             "cb_tens = cb_shears kPa (paper) |", "|---|---|---|---|---|---|"]
    for r in rows:
        bond = (f"{r['cb_tens_kPa']:.4g} ({r['cb_tens_kPa_paper']:.4g})"
                if r["model"] == "linear_contact_bond" else "—")
        lines.append(f"| {r['layer']} | {r['model']} | {r['fric']:.3f} ({r['fric_paper']:g}) "
                     f"| {r['kratio']:.2f} ({r['kratio_paper']:g}) | {r['emod_kPa']:.4g} "
                     f"({r['emod_kPa_paper']:.4g}) | {bond} |")
    lines += ["", "Achieved macro properties (verification: mean ± SE over unseen seeds) "
              "beside paper Table 1. φ of layers ③ and ⑤ (c '/' in Table 1) is the fit with "
              "c = 0.", "",
              "| layer | c kPa: Table 1 | ours | φ °: Table 1 | ours | Es MPa: Table 1 | ours "
              "| ok | evaluations | wall s |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        c_t = "/" if r["c_kPa_table1"] is None else f"{r['c_kPa_table1']:g}"
        lines.append(
            f"| {r['layer']} | {c_t} | {_fmt(r['c_kPa_mean'], r['c_kPa_se'])} | "
            f"{r['phi_deg_table1']:g} | {_fmt(r['phi_deg_mean'], r['phi_deg_se'], 2)} | "
            f"{r['es_MPa_table1']:g} | {_fmt(r['es_MPa_mean'], r['es_MPa_se'], 2)} | "
            f"{'yes' if r['ok'] else 'no'} | {r['evaluations']} | {r['wall_s']:.0f} |")
    if paper_through_engine:
        lines += ["", "The paper's own Table 2 in this engine (see README, `jackdem lab "
                  "table2`):", "", "| layer | c kPa | φ ° | Es MPa |", "|---|---|---|---|"]
        for key, r in paper_through_engine.items():
            lines.append(f"| {key} | {r['c_kPa']:.1f} | {r['phi_deg']:.1f} | "
                         f"{r['es_MPa']:.1f} |")
    return "\n".join(lines) + "\n"


#: paper Table 2 through this engine's lab tests (README "Paper Table 2 through these
#: tests": jackdem lab table2 --seeds 3, 800 discs, 0.02 m/s), quoted in table2.md
PAPER_TABLE2_IN_ENGINE = {
    "artificial_fill": {"c_kPa": 72.5, "phi_deg": 19.0, "es_MPa": 14.8},
    "filling_sand": {"c_kPa": 40.0, "phi_deg": 22.7, "es_MPa": 46.2},
    "medium_sand": {"c_kPa": -5.6, "phi_deg": 31.9, "es_MPa": 57.4},
    "silty_clay": {"c_kPa": 294.0, "phi_deg": 34.8, "es_MPa": 21.1},
    "coarse_sand": {"c_kPa": -3.0, "phi_deg": 31.9, "es_MPa": 82.1},
}


def calibrate_layers(jobs, out: Path, pool, progress: bool = True, log=None) -> dict:
    """Calibrate each job's layer in ``out``, reusing finished calibrations and resuming
    unfinished ones; {layer: calibrated document}."""
    docs = {}
    for job in jobs:
        key = layer_key(job.layer)
        done = out / f"calibrated_{key}.json"
        if done.is_file():  # reuse a finished calibration made with the same settings
            docs[key] = json.loads(done.read_text())
            wanted = {"budget": job.budget, "search_particles": job.search_particles,
                      "verify_particles": job.verify_particles}
            differ = {k: docs[key].get(k) for k, v in wanted.items() if docs[key].get(k) != v}
            if differ:
                raise CalibrationError(
                    f"{done} was made with {', '.join(f'{k}={v}' for k, v in differ.items())}"
                    f"; this job wants {', '.join(f'{k}={wanted[k]}' for k in differ)}: use "
                    "another --out, or delete the file to recalibrate")
            if log:
                log(f"{key}: reusing {done}")
            continue
        resume = (out / f"history_{key}.jsonl").is_file()
        docs[key] = calibrate_layer(job, out, pool, resume=resume, progress=progress)
        if log:
            _print_calibrated(docs[key])
    return docs


def write_table2(out: Path, docs: dict, wall_s: float) -> dict:
    """table2.csv, table2.md and table2.json (a --params file) from calibrated layers."""
    import pandas as pd
    rows = table2_rows(docs)
    write_csv(out / "table2.csv", pd.DataFrame(rows))
    write_text(out / "table2.md", table2_markdown(rows, PAPER_TABLE2_IN_ENGINE))
    table = {"units": "SI", "layers": {k: d["layers"][k] for k, d in docs.items()},
             "calibrations": {k: {n: d[n] for n in ("verified", "ok", "evaluations",
                                                      "verification_evaluations", "wall_s",
                                                      "seeds", "stopped", "targets")}
                              for k, d in docs.items()},
             "wall_s": round(wall_s, 1), **provenance()}
    write_json(out / "table2.json", table)
    return table


def cmd_table2(args) -> int:
    out = Path(args.out or DEFAULT_OUT)
    t0 = time.perf_counter()
    layers = [layer_key(v) for v in args.layers.split(",")] if args.layers else list(LAYER_KEYS)
    for key in layers:
        _job(args, key)  # bad options are reported before any cluster starts
    log = None if args.json else (lambda text: print(text, file=sys.stderr))
    with make_executor(_workers(args), args.scheduler) as pool:
        docs = calibrate_layers([_job(args, key, pool) for key in layers], out, pool,
                                progress=not args.json, log=log)
    table = write_table2(out, docs, time.perf_counter() - t0)
    if args.json:
        print(json.dumps(table, indent=2, default=str))
    else:
        print((out / "table2.md").read_text())
        print(f"written to {out}/table2.csv, table2.md, table2.json")
    return 0


def _common(p) -> None:
    p.add_argument("--particles", type=int, default=VERIFY_PARTICLES,
                   help="discs per verification specimen (the size at which the properties "
                        "are judged; see README 'Specimen size')")
    p.add_argument("--workers", type=int, default=None,
                   help="parallel evaluations (default: all cores, at least 4); the batch "
                        "size of the search")
    p.add_argument("--scheduler", default=None, metavar="ADDR|local",
                   help="run on a Dask distributed scheduler at ADDR (host:port), or 'local' "
                        "for a LocalCluster; default: the local process pool")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _search_options(p) -> None:
    p.add_argument("--budget", type=int, default=DEFAULT_BUDGET,
                   help="most lab evaluations in the search (per layer)")
    p.add_argument("--search-particles", type=int, default=SEARCH_PARTICLES,
                   help="discs per search specimen")
    p.add_argument("--verify-seeds", default=",".join(map(str, DEFAULT_VERIFY_SEEDS)),
                   help="specimen seeds of the final verification (never used in search)")
    p.add_argument("--bounds", default=None, metavar="NAME=LO:HI,...|FILE.json",
                   help="search bounds in SI overriding the defaults (fric 0.05:3, kratio "
                        "1:5, emod 2e6:3e8 Pa, cb_tens 1e3:2e6 Pa, rr_fric 0:0.5)")
    p.add_argument("--rolling", action="store_true",
                   help="search rr_fric (rolling resistance) as well")
    p.add_argument("--seed", type=int, default=0, help="optimiser seed")
    p.add_argument("--out", default=None, help=f"output folder (default: {DEFAULT_OUT})")


def add_calibration_parsers(sub) -> None:
    fmt = dict(formatter_class=DefaultsFormatter)
    keys = ", ".join(LAYER_KEYS)
    cal = sub.add_parser(
        "calibrate", help="Bayesian calibration of one layer to paper Table 1",
        description="Find contact micro-parameters whose lab-test c, φ and Es match paper "
                    "Table 1 for one layer: a space-filling design, then batches chosen by "
                    "the expected improvement of the misfit through one Gaussian process per "
                    "output (the specimen scatter is their noise term); a few verification-"
                    "size specimens teach the surrogates the size bias; the answer is "
                    "verified on unseen seeds. Every evaluation is appended to "
                    "history_LAYER.jsonl as it finishes; --resume continues a killed run. "
                    "Writes calibrated_LAYER.json (a --params file) and convergence_LAYER.png.",
        **fmt)
    cal.add_argument("--layer", required=True, help=f"soil layer: {keys} or 1-5")
    cal.add_argument("--resume", action="store_true",
                     help="continue the calibration in --out from its history")
    _search_options(cal)
    _common(cal)
    cal.set_defaults(func=cmd_calibrate)

    ver = sub.add_parser(
        "verify", help="check a parameter file against Table 1 on given specimen seeds",
        description="The independent check of a calibration: the lab evaluation of the "
                    "file's parameters on each seed; per target property target, mean, SE, "
                    "error, tolerance and ok (|Δφ| ≤ 1°, |Δc| ≤ max(2 kPa, 10 %), |ΔEs| ≤ "
                    "10 %, SE below the tolerance).", **fmt)
    ver.add_argument("--layer", required=True, help=f"soil layer: {keys} or 1-5")
    ver.add_argument("--params", required=True, metavar="FILE",
                     help="parameter file, e.g. calibrated_LAYER.json or table2.json")
    ver.add_argument("--seeds", default=",".join(map(str, DEFAULT_VERIFY_SEEDS)),
                     help="specimen seeds")
    _common(ver)
    ver.set_defaults(func=cmd_verify)

    t2 = sub.add_parser(
        "table2", help="calibrate all five layers → our Table 2 beside the paper's",
        description="Calibrate every layer (reusing finished calibrations in --out and "
                    "resuming unfinished ones), then write table2.csv, table2.md and "
                    "table2.json (a --params file for jackdem jack).", **fmt)
    t2.add_argument("--layers", default=None, help="only these layers (comma-separated)")
    _search_options(t2)
    _common(t2)
    t2.set_defaults(func=cmd_table2)
