"""``jackdem synth`` and ``jackdem discrepancy``."""
from __future__ import annotations

import contextlib
import json
import sys
import time
from pathlib import Path

from dem.provenance import provenance

from .effects import EFFECTS, help_text
from .cli_common import DefaultsFormatter, add_executor_options, positive_int


def add_parsers(sub) -> None:
    effects = help_text()
    syn = sub.add_parser(
        "synth", help="write 'measured' data from the model with a hidden effect",
        description="Run the lab tests of one layer or a pile run of one condition with "
                    "effects the baseline lacks, add noise, and write the result in the "
                    "format of real measurements (lab: curves at each σ3 and the "
                    "oedometer; pile: the field-curve format, three replicate piles with "
                    "independent noise). The truth goes into FILE's sidecar .json, which "
                    f"the diagnosis never reads. Effects: {effects}.",
        formatter_class=DefaultsFormatter)
    syn.add_argument("--model", choices=("lab", "pile"), required=True)
    syn.add_argument("--effect", default="",
                     help="NAME=VALUE or NAME.PARAM=VALUE, comma-separated (empty: none, a "
                          "null case)")
    syn.add_argument("--layer", help="lab: layer key or number (1-5)")
    syn.add_argument("--condition", choices=("a", "b"), help="pile: site condition")
    syn.add_argument("--preset", default="test", help="pile preset")
    syn.add_argument("--particles", type=positive_int, default=800, help="lab specimen discs")
    syn.add_argument("--params", default=None,
                     help="parameter file (default: paper Table 2)")
    syn.add_argument("--noise", type=float, required=True,
                     help="noise SD relative to each curve's RMS (e.g. 0.02)")
    syn.add_argument("--seed", type=int, required=True, help="noise seed")
    syn.add_argument("--model-seed", type=int, default=0,
                     help="specimen or site seed of the data (the diagnosis uses 0)")
    syn.add_argument("--cache", default=None, help="settled-container cache (pile)")
    syn.add_argument("--out", required=True, help="CSV file to write")
    syn.set_defaults(func=cmd_synth)

    dis = sub.add_parser(
        "discrepancy", help="find where model and measurement disagree and which effect "
                            "explains it",
        description="Standardised residuals between the measurement and the model, "
                    "significant segments (change points), each candidate effect's "
                    "signature computed with the model and scored by ΔBIC, the best one "
                    "fitted with scikit-optimize if significant, repeated for --rounds; "
                    "writes OUT/discrepancy.json, curves.png, gaps.png, discrepancy.html "
                    "and keeps every model run in OUT/evaluations.jsonl (a rerun reuses "
                    f"them). Candidates: {', '.join(EFFECTS)}.",
        formatter_class=DefaultsFormatter)
    dis.add_argument("--measured", required=True, help="measurement CSV (lab or pile format)")
    dis.add_argument("--model", choices=("lab", "pile"), required=True)
    dis.add_argument("--layer", help="lab: layer key or number (1-5)")
    dis.add_argument("--condition", choices=("a", "b"),
                     help="pile: condition (default: the file's)")
    dis.add_argument("--params", default=None,
                     help="calibrated parameter file (default: paper Table 2)")
    dis.add_argument("--candidates", default="all", help="all, or NAME,NAME,...")
    dis.add_argument("--preset", default="quick", help="pile preset of the model runs")
    dis.add_argument("--particles", type=positive_int, default=800, help="lab specimen discs")
    dis.add_argument("--seeds", default="0", help="model seeds, comma-separated (mean used)")
    dis.add_argument("--rounds", type=positive_int, default=2, help="effects added at most")
    dis.add_argument("--fit-calls", type=positive_int, default=8,
                     help="model runs of the scikit-optimize fit of a named effect")
    add_executor_options(dis, "model runs")
    dis.add_argument("--push-speed", default="auto", metavar="M_PER_S|unknown|auto",
                     help="pile: the speed (m/s) the measured piles were pushed at, or "
                          "'unknown'; a loading-rate candidate that would push the model "
                          "faster is ruled out. auto: the test piles' 0.4 m/min "
                          "(field_data/test_setup.json, paper Sec. 2.3) when --measured is "
                          "field_data/piles/curves.csv, else unknown")
    dis.add_argument("--cache", default=None, help="settled-container cache (pile)")
    dis.add_argument("--out", default="jackdem-out/discrepancy", help="output folder")
    dis.add_argument("--json", action="store_true", help="print the result as JSON")
    dis.set_defaults(func=cmd_discrepancy)


def cmd_synth(args) -> int:
    from .synth import parse_effect_option, synth_lab, synth_pile, write_synth

    effects = parse_effect_option(args.effect)
    if not (0 <= args.noise <= 1):
        raise ValueError(f"--noise {args.noise}: allowed 0..1 (relative to the curve RMS)")
    t0 = time.perf_counter()
    if args.model == "lab":
        if not args.layer:
            raise ValueError("--model lab needs --layer")
        frame, meta = synth_lab(args.layer, effects, args.noise, args.seed, args.particles,
                                args.params, args.model_seed)
    else:
        if not args.condition:
            raise ValueError("--model pile needs --condition")
        frame, meta = synth_pile(args.condition, effects, args.noise, args.seed, args.preset,
                                 args.params, args.model_seed, cache_dir=args.cache)
    meta["seconds"] = time.perf_counter() - t0
    meta.update(provenance())
    write_synth(args.out, frame, meta)
    print(f"{args.out}: {len(frame)} rows ({args.model}, hidden: {effects or 'none'}); "
          f"truth in {Path(args.out).with_suffix('.json')}")
    return 0


def build_model(args, measured):
    from .discrepancy_models import LabModel, PileModel
    from .field import layer_key
    from .soils import layer_parameters, soil_sample

    seeds = tuple(int(s) for s in str(args.seeds).split(",") if s.strip())
    if not seeds:
        raise ValueError(f"--seeds {args.seeds!r}: give at least one seed")
    if args.model == "lab":
        if not args.layer:
            raise ValueError("--model lab needs --layer")
        key = layer_key(args.layer)
        params, _ = layer_parameters(key, args.params)
        return LabModel.for_measured(key, soil_sample(key, params, n=args.particles),
                                     measured, seeds)
    condition = args.condition or measured.condition
    if args.condition and measured.condition and args.condition != measured.condition:
        raise ValueError(f"--condition {args.condition} but {args.measured} holds condition "
                         f"{measured.condition}")
    return PileModel(condition, args.preset,
                     str(Path(args.params).resolve()) if args.params else None,
                     str(Path(args.out).resolve() / "runs"), seeds,
                     str(Path(args.cache).resolve()) if args.cache else None,
                     measured_speed(getattr(args, "push_speed", "auto"), args.measured))


def measured_speed(option, measured_path) -> float | None:
    """``--push-speed``: a number (m/s), 'unknown', or 'auto' (the field piles' recorded
    speed for the shipped field curves, unknown for any other file)."""
    from .field import FIELD_DATA, load_setup

    text = str(option).strip().lower()
    if text == "unknown":
        return None
    if text == "auto":
        if Path(measured_path).resolve() == (FIELD_DATA / "piles" / "curves.csv").resolve():
            return float(load_setup()["jacking"]["speed_m_per_s"])
        return None
    try:
        speed = float(text)
    except ValueError:
        speed = float("nan")
    if not speed > 0 or speed == float("inf"):
        raise ValueError(f"--push-speed {option!r}: allowed a positive speed in m/s, "
                         "'unknown' or 'auto'")
    return speed


def run_diagnosis(args, log=None, executor=None) -> dict:
    """The diagnosis ``args`` (the ``jackdem discrepancy`` options) describe, on
    ``executor`` (default: a pool of ``args.workers``); writes ``args.out`` and returns
    the JSON document."""
    from calib.executor import default_workers, make_executor
    from .io import save_figure, write_json, write_text

    from .discrepancy import clean, diagnose
    from .discrepancy_report import curves_figure, gap_figure, render_page, render_section
    from .report import file_png
    from .measured import read_measured

    measured = read_measured(args.measured, args.model,
                             args.condition if args.model == "pile" else None)
    model = build_model(args, measured)
    names = "all" if args.candidates == "all" else [
        n.strip() for n in args.candidates.split(",") if n.strip()]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if executor is None:
        workers = args.workers or default_workers()
        pool = make_executor(workers, args.scheduler)
    else:  # the caller's pool, left open for the caller
        workers = int(getattr(executor, "workers", None)
                      or getattr(executor, "_max_workers", None) or args.workers or 1)
        pool = contextlib.nullcontext(executor)
    with pool as runner_pool:
        result = diagnose(measured, model, runner_pool, names, rounds=args.rounds,
                          fit_calls=args.fit_calls, out=out, log=log)
    save_figure(out / "curves.png", curves_figure(measured, result), dpi=100)
    save_figure(out / "gaps.png", gap_figure(result), dpi=100)
    title = (f"{args.model} model, {model.describe().get('layer') or 'condition ' + model.condition}"
             f", {Path(args.measured).name}")
    doc = clean(result)
    doc.update({"title": title, **provenance(), "workers": workers,
                "outputs": ["discrepancy.json", "curves.png", "gaps.png", "discrepancy.html",
                            "evaluations.jsonl"]})
    section = render_section(doc, file_png(out / "curves.png"), file_png(out / "gaps.png"),
                             title, out.name)
    write_text(out / "discrepancy.html", render_page(section, title))
    write_json(out / "discrepancy.json", doc)
    return doc


def field_diagnosis_args(condition: str, preset: str, params_file: str, out, cache_dir,
                         rounds: int = 1):
    """The options of a field diagnosis (the six test piles' curves, one condition) as
    ``jackdem run --diagnose`` makes it: every candidate, model seed 0."""
    import argparse

    from .field import FIELD_DATA
    return argparse.Namespace(
        measured=str(FIELD_DATA / "piles" / "curves.csv"), model="pile", layer=None,
        condition=condition, params=params_file, candidates="all", preset=preset,
        particles=800, seeds="0", rounds=rounds, fit_calls=8,
        cache=str(cache_dir) if cache_dir else None, out=str(out), workers=None,
        scheduler=None, push_speed="auto")


def cmd_discrepancy(args) -> int:
    from .discrepancy_report import parameter_text

    doc = run_diagnosis(args, log=None if args.json else
                        (lambda text: print(text, file=sys.stderr)))
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print(f"{doc['verdict']}")
    for e in doc["named_effects"]:
        params = parameter_text(e["parameters"])
        bound = "".join(f"; {b}" for b in e.get("at_bound") or [])
        print(f"  named: {e['name']} ({params}{bound}), ΔBIC {e['delta_bic']:.0f}; where: "
              f"{e['where'][0]['label'] if e['where'] else '-'}")
    print(f"  gap (RMS standardised residual): {doc['gap_before']['rms_z']:.2f} -> "
          f"{doc['gap_after']['rms_z']:.2f} ({100 * doc['gap_shrink']:.0f} % smaller), "
          f"{doc['runs']} model runs, {doc['seconds']:.0f} s"
          + (f", {doc['runs_reused']} reused from the store" if doc.get("runs_reused") else ""))
    print("  ranking: " + "; ".join(f"{r['name']} ΔBIC {r['delta_bic']:.0f}"
                                    for r in doc["ranking"]))
    print(f"written to {args.out}/")
    return 0
