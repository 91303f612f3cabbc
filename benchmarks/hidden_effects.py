"""The hidden-effect suite of the discrepancy workflow (issue 45): lab data with an effect
hidden at 1×, 2× and 4× its reported detection limit, from 1, 3 and 6 data specimens per
test on specimen seeds the model never uses, and null cases from other seeds.

    python benchmarks/hidden_effects.py [--particles 150] [--specimens 1,3,6]
        [--multiples 1,2,4] [--nulls 4] [--effects NAME,...] [--work jackdem-out/hidden]
        [--workers 2]

For each layer and data-specimen count, a first null case (no effect) gives the limits the
diagnosis reports for every candidate side; each case then hides one effect at a multiple
of its limit in the parameter's scale (logarithmic for a log-scaled parameter), within its
range (a multiple beyond the range, or a limit of "none", is recorded as skipped). Every
case is synthesised (`synth_lab(..., specimens=N)`, each test of each replicate on a
specimen of its own) and diagnosed with the shipped calibration, the default lab
diagnosis (8 scatter seeds, 2 rounds). The model runs of one layer and size are shared
through one store (`--work/store-LAYER-PARTICLES/`): the baseline, the scatter specimens and
the probes are run once.

Scored per case: named first (the hidden effect is the first one named), a tie that
includes the truth counted apart, the fitted value's error in the parameter's scale
relative to the hidden effect's size, the share of the gap above the noise floor closed;
for null cases whether the disagreement was significant (α = 0.01) and whether anything was
named. Resumable: each finished case is a file `--work/cases/NAME.json`, reused.

Results: `benchmarks/results/hidden_effects.json` (every case) and a Markdown table printed
(`--markdown` prints it from the results without running). Pile cases are not run by this
script (see docs/studies/discrepancy-workflow-replicates.md for why).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PARAMS = ROOT / "field_data" / "calibration" / "table2.json"
#: effect -> (layer, parameter, side): one side per lab effect; the layers are issue 24's
#: (bond ratio and strength in the bonded filling sand, rolling resistance in medium sand)
LAB_CASES = {
    "rolling_resistance": ("medium_sand", "rr_fric", +1),
    "bond_strength_ratio": ("filling_sand", "shear_to_tension", -1),
    "layer_strength": ("filling_sand", "filling_sand", +1),
    "loading_rate": ("filling_sand", "factor", +1),
}
NOISE = 0.02  # relative to each curve's RMS, as the README's example
SEED_START = 4500  # noise and specimen seeds of the cases (never a model seed)
#: the model's own seeds (its mean is the model), set by --model-seeds
MODEL_SEEDS: tuple[int, ...] = (0,)


def seeds_tag() -> str:
    """A suffix for the names of cases and stores made with other model seeds than 0."""
    return "" if MODEL_SEEDS == (0,) else "-m" + "-".join(str(s) for s in MODEL_SEEDS)


def case_value(off: float, limit: float, multiple: float, log: bool) -> float:
    """``multiple`` × the limit's distance from "off", in the parameter's scale."""
    if log:
        return off * (limit / off) ** multiple
    return off + multiple * (limit - off)


def diagnose_case(layer, particles, specimens, effects, seed, work: Path, pool) -> dict:
    """Synthesise one case and diagnose it against the shared store; the document."""
    from jackdem.pipeline.discrepancy.measured import read_measured
    from jackdem.pipeline.discrepancy.run import DiagnosisConfig, build_model
    from jackdem.pipeline.discrepancy.synth import synth_lab, write_synth
    from jackdem.pipeline.discrepancy.workflow import diagnose

    from jackdem.pipeline.discrepancy.store import effects_key

    # the case's effect is in the name: a rerun with other limits makes new data
    data = work / "data" / (f"{layer}-{particles}-n{specimens}-s{seed}-"
                            f"{effects_key(effects) if effects else 'none'}.csv")
    if not data.is_file():
        frame, meta = synth_lab(layer, effects, NOISE, seed, particles, str(PARAMS),
                                specimens=specimens, executor=pool)
        write_synth(data, frame, meta)
    measured = read_measured(data, "lab")
    config = DiagnosisConfig(measured=str(data), model="lab", out=str(work), layer=layer,
                             params=str(PARAMS), particles=particles, seeds=MODEL_SEEDS)
    model = build_model(config, measured)
    store = work / f"store-{layer}-{particles}{seeds_tag()}"
    store.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    doc = diagnose(measured, model, pool, out=store).document
    doc["case_seconds"] = time.perf_counter() - t0
    return doc


def cached_case(work: Path, name: str, make) -> dict:
    """A finished case's document from ``work/cases/NAME.json``, else ``make()``'s, kept
    there (the suite resumes case by case)."""
    from jackdem.pipeline.io import write_json

    path = work / "cases" / f"{name}.json"
    if path.is_file():
        return json.loads(path.read_text())
    doc = make()
    write_json(path, doc)
    return doc


def limit_row(doc: dict, effect: str, parameter: str, side: int) -> dict | None:
    for row in (doc.get("detection_limits") or {}).get("rows", []):
        if row["effect"] == effect and row["parameter"] == parameter and \
                (row["probe"] - row["off"]) * side > 0:
            return row
    return None


def score(doc: dict, truth: dict | None) -> dict:
    named = doc.get("named_effects") or []
    out = {"significant": doc["gap_before"]["p_value"] < doc.get("alpha", 0.01),
           "named": [e["name"] for e in named], "verdict": doc["verdict"],
           "gap_before": doc["gap_before"]["rms_z"], "gap_after": doc["gap_after"]["rms_z"],
           "gap_floor": (doc.get("gap_floor") or {}).get("rms_z"),
           "closed_above_floor": doc.get("gap_closed_above_floor"),
           "runs": doc["runs"], "seconds": doc.get("case_seconds")}
    if truth is None:
        return out
    (effect, values), = truth.items()
    first = named[0] if named else None
    out["named_first"] = bool(first and first["name"] == effect)
    out["tie_with_truth"] = bool(first and first["name"] != effect
                                 and effect in first.get("indistinguishable_from", []))
    if out["named_first"]:
        from jackdem.pipeline.effects import EFFECTS
        errors = {}
        for p in EFFECTS[effect].parameters:
            if p.name not in values:
                continue
            t, f = values[p.name], first["parameters"].get(p.name, p.off)
            if p.log:
                size = math.log(t / p.off)
                errors[p.name] = (math.log(f / p.off) - size) / size if size else None
            else:
                size = t - p.off
                errors[p.name] = (f - size - p.off) / size if size else None
        out["fit_error_relative"] = errors
    return out


def hidden_case(effect, layer, n, multiple, row, name, seed, args, work, pool,
                **extra) -> dict:
    """One case: ``effect`` hidden at ``multiple`` × the limit of ``row`` (a null's limit
    row), diagnosed (or kept from ``work/cases``) and scored; skipped, and said why, where
    there is no limit or the value lies beyond the parameter's range."""
    from jackdem.pipeline.effects import EFFECTS

    parameter = LAB_CASES[effect][1]
    spec = EFFECTS[effect].parameter(parameter)
    limit = row.get("limit") if row else None
    base = {"case": name, "layer": layer, "specimens": n, "effect": effect,
            "parameter": parameter, "multiple": multiple, "limit": limit,
            "limit_from": row.get("limit_from") if row else None, **extra}
    if limit is None:
        return {**base, "skipped": "no limit within the range"}
    value = case_value(spec.off, limit, multiple, spec.log)
    if not spec.low <= value <= spec.high:
        return {**base, "value": value, "skipped": "beyond the parameter's range"}
    truth = {effect: {parameter: value}}
    doc = cached_case(work, name, lambda: diagnose_case(layer, args.particles, n, truth,
                                                         seed, work, pool))
    return {**base, "value": value, "truth": truth, **score(doc, truth)}


def run(args) -> dict:
    from jackdem.calib.executor import make_executor
    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.io import write_json

    work = Path(args.work).resolve()
    (work / "cases").mkdir(parents=True, exist_ok=True)
    results_path = Path(args.out)
    specimens = [int(s) for s in args.specimens.split(",")]
    multiples = [float(m) for m in args.multiples.split(",")]
    effects = [e for e in (args.effects.split(",") if args.effects else LAB_CASES)]
    rows = []
    t0 = time.perf_counter()

    def cached(name, make):
        return cached_case(work, name, make)

    with make_executor(args.workers) as pool:
        layers = sorted({LAB_CASES[e][0] for e in effects})
        seed = SEED_START
        for layer in layers:
            for n in specimens:
                nulls = []
                for k in range(args.nulls):
                    seed += 1
                    name = f"null-{layer}-{args.particles}-n{n}-s{seed}"
                    doc = cached(name, lambda: diagnose_case(layer, args.particles, n, {},
                                                             seed, work, pool))
                    nulls.append(doc)
                    rows.append({"case": name, "layer": layer, "specimens": n, "truth": None,
                                 **score(doc, None)})
                    print(f"{name}: {rows[-1]['verdict']}", flush=True)
                reference = nulls[0]  # the limits a diagnosis of these data reports
                for effect in effects:
                    if LAB_CASES[effect][0] != layer:
                        continue
                    row = limit_row(reference, effect, *LAB_CASES[effect][1:])
                    for m in multiples:
                        seed += 1
                        name = (f"{effect}-{layer}-{args.particles}-n{n}-x{m:g}-s{seed}")
                        rows.append(hidden_case(effect, layer, n, m, row, name, seed, args,
                                                work, pool))
                        print(f"{name}: {rows[-1].get('verdict', rows[-1].get('skipped'))}",
                              flush=True)
                result = {"what": __doc__.split("\n\n")[0], "particles": args.particles,
                          "noise_relative": NOISE, "params": "field_data/calibration/"
                          "table2.json", "cases": rows,
                          "seconds": time.perf_counter() - t0, **provenance()}
                write_json(results_path, result)
    return result


def run_paired(args) -> dict:
    """The detection rate at each data set's own limit: per layer and data-specimen count,
    ``--paired`` data seeds; for each, the null case (the data without the effect) reports
    the limits, and the same seed (the same specimens and noise) hides each effect at each
    multiple of its own limit. The nulls count as null cases too."""
    from jackdem.calib.executor import make_executor
    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.io import write_json

    work = Path(args.work).resolve()
    (work / "cases").mkdir(parents=True, exist_ok=True)
    specimens = [int(s) for s in args.specimens.split(",")]
    multiples = [float(m) for m in args.multiples.split(",")]
    effects = [e for e in (args.effects.split(",") if args.effects else LAB_CASES)]
    rows, t0, seed = [], time.perf_counter(), SEED_START + 500 + args.seed_offset
    with make_executor(args.workers) as pool:
        for layer in sorted({LAB_CASES[e][0] for e in effects}):
            for n in specimens:
                for _ in range(args.paired):
                    seed += 1
                    name = f"null-{layer}-{args.particles}-n{n}-s{seed}{seeds_tag()}"
                    null = cached_case(work, name, lambda: diagnose_case(
                        layer, args.particles, n, {}, seed, work, pool))
                    rows.append({"case": name, "layer": layer, "specimens": n,
                                 "truth": None, **score(null, None)})
                    print(f"{name}: {rows[-1]['verdict']}", flush=True)
                    for effect in effects:
                        if LAB_CASES[effect][0] != layer:
                            continue
                        row = limit_row(null, effect, *LAB_CASES[effect][1:])
                        for m in multiples:
                            case = (f"{effect}-{layer}-{args.particles}-n{n}-x{m:g}-s{seed}"
                                    f"{seeds_tag()}")
                            rows.append(hidden_case(
                                effect, layer, n, m, row, case, seed, args, work, pool,
                                paired=True, decision_level=row.get("decision_level")
                                if row else None))
                            print(f"{case}: {rows[-1].get('verdict', rows[-1].get('skipped'))}",
                                  flush=True)
                    result = {"what": run_paired.__doc__.split("\n\n")[0].replace("\n", " "),
                              "particles": args.particles, "noise_relative": NOISE,
                              "model_seeds": list(MODEL_SEEDS),
                              "params": "field_data/calibration/table2.json", "cases": rows,
                              "seconds": time.perf_counter() - t0, **provenance()}
                    write_json(Path(args.out), result)
    return result


#: issue 24's three lab cases that one data specimen could not settle (its note): bond ratio
#: 0.5 and strength factor 2 in filling sand, rolling resistance 0.2 in medium sand
ISSUE24_CASES = [("filling_sand", {"bond_strength_ratio": {"shear_to_tension": 0.5}}, 4601),
                 ("filling_sand", {"layer_strength": {"filling_sand": 2.0}}, 4602),
                 ("medium_sand", {"rolling_resistance": {"rr_fric": 0.2}}, 4603)]


def run_issue24(args) -> dict:
    """Issue 24's three cases from ``--specimens`` (first value) data specimens at
    ``--particles``: each either recovered within 20 % or reported below its limit?"""
    from jackdem.calib.executor import make_executor
    from jackdem.dem.kit.provenance import provenance
    from jackdem.pipeline.io import write_json

    work = Path(args.work).resolve()
    (work / "cases").mkdir(parents=True, exist_ok=True)
    n = int(args.specimens.split(",")[0])
    rows, t0 = [], time.perf_counter()
    with make_executor(args.workers) as pool:
        for layer, truth, seed in ISSUE24_CASES:
            (effect, values), = truth.items()
            name = f"{effect}-{layer}-{args.particles}-n{n}-s{seed}"
            doc = cached_case(work, name, lambda: diagnose_case(
                layer, args.particles, n, truth, seed, work, pool))
            (param, value), = values.items()
            side = +1 if value > effect_off(effect, param) else -1
            row = limit_row(doc, effect, param, side)
            rows.append({"case": name, "layer": layer, "specimens": n, "truth": truth,
                         "limit": row.get("limit") if row else None,
                         "limit_from": row.get("limit_from") if row else None,
                         "named_parameters": [e["parameters"] for e in doc["named_effects"]],
                         **score(doc, truth)})
            print(f"{name}: {rows[-1]['verdict']}", flush=True)
    result = {"what": run_issue24.__doc__.split("\n")[0], "particles": args.particles,
              "noise_relative": NOISE, "params": "field_data/calibration/table2.json",
              "cases": rows, "seconds": time.perf_counter() - t0, **provenance()}
    write_json(Path(args.out), result)
    return result


def effect_off(effect: str, parameter: str) -> float:
    from jackdem.pipeline.effects import EFFECTS
    return EFFECTS[effect].parameter(parameter).off


def markdown(result: dict) -> str:
    lines = ["| case | specimens | multiple | value | limit (from) | verdict | named first | "
             "fit error | closed above floor |", "|---|---|---|---|---|---|---|---|---|"]
    for r in result["cases"]:
        if r.get("truth") is None and "effect" not in r:
            lines.append(f"| null {r['layer']} | {r['specimens']} | – | – | – | "
                         f"{'significant' if r['significant'] else 'within'}; named "
                         f"{', '.join(r['named']) or 'none'} | – | – | – |")
            continue
        if r.get("skipped"):
            lines.append(f"| {r['effect']} | {r['specimens']} | {r['multiple']:g} | "
                         f"{r.get('value', float('nan')):.3g} | "
                         f"{r['limit'] if r['limit'] is None else format(r['limit'], '.3g')} | "
                         f"skipped: {r['skipped']} | – | – | – |")
            continue
        err = r.get("fit_error_relative") or {}
        closed = r.get("closed_above_floor")
        lines.append(
            f"| {r['effect']} | {r['specimens']} | {r['multiple']:g} | {r['value']:.3g} | "
            f"{r['limit']:.3g} ({r['limit_from']}) | {', '.join(r['named']) or 'none'} | "
            f"{'yes' if r['named_first'] else ('tie' if r['tie_with_truth'] else 'no')} | "
            f"{', '.join(f'{100 * v:+.0f} %' for v in err.values() if v is not None) or '–'} | "
            f"{'–' if closed is None else format(100 * closed, '.0f') + ' %'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--particles", type=int, default=150)
    parser.add_argument("--specimens", default="1,3,6")
    parser.add_argument("--multiples", default="1,2,4")
    parser.add_argument("--nulls", type=int, default=4,
                        help="null cases per layer and specimen count (the first gives the "
                             "limits)")
    parser.add_argument("--effects", default=None, help=f"of {', '.join(LAB_CASES)}")
    parser.add_argument("--work", default="jackdem-out/hidden")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default=str(ROOT / "benchmarks" / "results" /
                                             "hidden_effects.json"))
    parser.add_argument("--markdown", action="store_true")
    parser.add_argument("--paired", type=int, default=0, metavar="K",
                        help="K data seeds per layer and specimen count, each effect hidden "
                             "at multiples of the limit that seed's own null reports (the "
                             "detection rate at the reported limit)")
    parser.add_argument("--seed-offset", type=int, default=0,
                        help="--paired: data seeds from 5001 + this (100: fresh seeds, none "
                             "of the runs before, which used 5001-5012)")
    parser.add_argument("--model-seeds", default="0",
                        help="the model's own seeds, comma-separated (its mean is the model; "
                             "more of them average out how one packing takes an effect)")
    parser.add_argument("--issue24", action="store_true",
                        help="only issue 24's three lab cases (bond ratio 0.5, strength 2, "
                             "rolling 0.2) from the first --specimens count")
    args = parser.parse_args(argv)
    global MODEL_SEEDS
    MODEL_SEEDS = tuple(int(x) for x in args.model_seeds.split(","))
    if args.markdown:
        print(markdown(json.loads(Path(args.out).read_text())))
        return 0
    unknown = [e for e in (args.effects or "").split(",") if e and e not in LAB_CASES]
    if unknown:
        parser.error(f"--effects: unknown {unknown}; allowed {', '.join(LAB_CASES)}")
    if args.issue24:
        for r in run_issue24(args)["cases"]:
            print(f"{r['case']}: limit {r['limit']} ({r['limit_from']}); named "
                  f"{r['named'] or 'none'} {r['named_parameters']}")
        return 0
    print(markdown(run_paired(args) if args.paired else run(args)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
