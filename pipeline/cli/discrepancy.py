"""``jackdem synth`` and ``jackdem discrepancy``."""
from __future__ import annotations

import json
import time
from pathlib import Path

from jackdem.dem.kit.log import LOG
from jackdem.dem.kit.provenance import provenance

from ..discrepancy.run import DiagnosisConfig, parse_seeds, run_diagnosis
from ..effects import EFFECTS, help_text
from .common import (DefaultsFormatter, add_executor_options, positive_int, seed_int,
                     specimen_discs)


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
    syn.add_argument("--model", choices=("lab", "pile"), required=True,
                     help="lab: biaxial and oedometer curves of one layer; pile: resistance "
                          "curves of one condition")
    syn.add_argument("--effect", default="",
                     help="NAME=VALUE or NAME.PARAM=VALUE, comma-separated (empty: none, a "
                          "null case)")
    syn.add_argument("--layer", help="lab: layer key or number (1-5)")
    syn.add_argument("--condition", help="pile: a condition of the site (Xi'an: a or b)")
    syn.add_argument("--preset", default="test",
                     help="pile preset of the synthetic piles (recorded beside the CSV; "
                          "'jackdem discrepancy' then uses it by default)")
    syn.add_argument("--particles", type=specimen_discs, default=800, help="lab specimen discs")
    syn.add_argument("--params", default=None,
                     help="parameter file (default: paper Table 2)")
    syn.add_argument("--noise", type=float, required=True,
                     help="noise SD relative to each curve's RMS (e.g. 0.02)")
    syn.add_argument("--seed", type=seed_int, required=True, help="noise seed")
    syn.add_argument("--specimens", type=positive_int, default=None, metavar="N",
                     help="lab: N replicate specimens of every test, each test of each "
                          "replicate sheared on a specimen of its own (seeds the model never "
                          "uses), as a laboratory has them; the tests run on a local pool. "
                          "Default: one specimen of --model-seed shared by every test (a "
                          "twin of the model's own)")
    syn.add_argument("--model-seed", type=seed_int, default=0,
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
    dis.add_argument("--model", choices=("lab", "pile"), required=True,
                     help="the model the data are compared with: lab (one layer's biaxial "
                          "and oedometer tests) or pile (jacking runs of one condition)")
    dis.add_argument("--layer", help="lab: layer key or number (1-5)")
    dis.add_argument("--condition",
                     help="pile: a condition of the site (default: the file's)")
    dis.add_argument("--params", default=None,
                     help="calibrated parameter file (default: paper Table 2)")
    dis.add_argument("--candidates", default="all", help="all, or NAME,NAME,...")
    dis.add_argument("--preset", default=None,
                     help="pile preset of the model runs (default: the preset synthetic data "
                          "were made with, as their .json records, else quick: the field "
                          "piles are 6 m deep)")
    dis.add_argument("--particles", type=specimen_discs, default=800, help="lab specimen discs")
    dis.add_argument("--seeds", default="0", help="model seeds, comma-separated (mean used)")
    dis.add_argument("--scatter-seeds", type=int, default=None, metavar="N",
                     help="N specimens (lab) or site seeds (pile) of the model's own (seeds "
                          "1000, 1001, ...) whose seed-to-seed covariance joins the noise, "
                          "since a real specimen or site is never the model's; 0 leaves it "
                          "out (default: 8 for the lab; 0 for the pile, whose runs take "
                          "minutes each: 3 adds three runs)")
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
    dis.add_argument("--noise-rule", default="replicates", choices=("replicates", "pointwise"),
                     help="replicates: each measured unit (a lab test at one σ3, a "
                          "condition's piles) its own specimens, their scatter against the "
                          "model's, F tests for few replicates, a site's measured points "
                          "only; pointwise: the rule before issue 45, to rebuild a diagnosis "
                          "made with it (its discrepancy.json says which)")
    dis.add_argument("--cache", default=None, help="settled-container cache (pile)")
    dis.add_argument("--out", default="jackdem-out/discrepancy", help="output folder")
    dis.add_argument("--json", action="store_true", help="print the result as JSON")
    dis.set_defaults(func=cmd_discrepancy)


def cmd_synth(args) -> int:
    from ..discrepancy.synth import parse_effect_option, synth_lab, synth_pile, write_synth

    effects = parse_effect_option(args.effect)
    if not (0 <= args.noise <= 1):
        raise ValueError(f"--noise {args.noise}: allowed 0..1 (relative to the curve RMS)")
    t0 = time.perf_counter()
    if args.model == "lab":
        if not args.layer:
            raise ValueError("--model lab needs --layer")
        if args.specimens is None:
            frame, meta = synth_lab(args.layer, effects, args.noise, args.seed,
                                    args.particles, args.params, args.model_seed)
        else:
            from jackdem.calib.executor import make_executor
            with make_executor() as pool:
                frame, meta = synth_lab(args.layer, effects, args.noise, args.seed,
                                        args.particles, args.params, specimens=args.specimens,
                                        executor=pool)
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


def _measured_preset(measured) -> str:
    """The pile preset synthetic data were made with (their .json beside the CSV), else
    ``quick``."""
    record = Path(measured).with_suffix(".json")
    try:
        preset = json.loads(record.read_text()).get("preset")
    except (OSError, ValueError, AttributeError):
        preset = None
    return preset if isinstance(preset, str) else "quick"


def diagnosis_config(args) -> DiagnosisConfig:
    """The ``jackdem discrepancy`` options as the library's config."""
    if args.preset is None:
        args.preset = _measured_preset(args.measured)
    return DiagnosisConfig(
        measured=args.measured, model=args.model, out=args.out, layer=args.layer,
        condition=args.condition, params=args.params, candidates=args.candidates,
        preset=args.preset, particles=args.particles, seeds=parse_seeds(args.seeds),
        scatter_seeds=args.scatter_seeds, rounds=args.rounds, fit_calls=args.fit_calls, push_speed=args.push_speed,
        noise_rule=args.noise_rule,
        cache=args.cache, workers=args.workers, scheduler=args.scheduler)


def cmd_discrepancy(args) -> int:
    from ..discrepancy.section import parameter_text

    doc = run_diagnosis(diagnosis_config(args), log=None if args.json else
                        LOG.info)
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
    floor = (doc.get("gap_floor") or {}).get("rms_z")
    if floor is not None:
        closed = doc.get("gap_closed_above_floor")
        print(f"  noise floor: {floor:.2f}"
              + ("" if closed is None else f"; the added effects closed {100 * closed:.0f} % of "
                 "the χ² above it"))
    print("  ranking: " + "; ".join(f"{r['name']} ΔBIC {r['delta_bic']:.0f}"
                                    for r in doc["ranking"]))
    limits = (doc.get("detection_limits") or {}).get("rows") or []
    if limits:
        from ..discrepancy.detection import describe_limit
        print("  detection limits (what these data can tell from none):")
        for row in limits:
            print(f"    {describe_limit(row)}")
    print(f"written to {args.out}/")
    return 0
