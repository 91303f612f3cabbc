"""When may a biaxial test stop? Stop rules replayed on full curves (issue 44).

Each layer's biaxial tests run to the strain cap without stopping (post_peak_drop = 0),
recorded every 0.1 % of axial strain. Every candidate rule (calib.biaxial.StopRule) is
then replayed on those curves: where it would have stopped, the failure q it would have
reported, and how that q differs from today's rule's (lab-1: 1 % past the peak and
below 85 % of it, else the 8 % cap). A "false peak" is a stop whose q lies more than
1 % below today's.

    python benchmarks/stop_rule.py [--layers ...] [--seeds 0,1,2] [--particles 800]
"""
import argparse
import copy
import json
import os
import sys
from dataclasses import replace

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from jackdem.calib.biaxial import LAB_1, StopRule, run_biaxial  # noqa: E402
from jackdem.calib.specimen import make_specimen  # noqa: E402
from jackdem.pipeline.soils import soil_sample  # noqa: E402

CANDIDATES = {
    "lab-1": StopRule(),
    "0.5% & 0.95": StopRule(past_peak_strain=0.005, drop=0.95),
    "0.5% & 0.90": StopRule(past_peak_strain=0.005, drop=0.90),
    "0.75% & 0.95": StopRule(past_peak_strain=0.0075, drop=0.95),
    "0.5% & 0.95, plateau 1%": StopRule(past_peak_strain=0.005, drop=0.95,
                                        plateau_strain=0.01, plateau_rise=0.01),
    "0.75% & 0.95, plateau 1%": StopRule(past_peak_strain=0.0075, drop=0.95,
                                         plateau_strain=0.01, plateau_rise=0.01),
}


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--layers", default="artificial_fill,filling_sand,medium_sand,"
                                            "silty_clay,coarse_sand")
    parser.add_argument("--seeds", default="0,1,2")
    parser.add_argument("--particles", type=int, default=800)
    parser.add_argument("--params", default="field_data/calibration/table2.json")
    args = parser.parse_args()
    with open(args.params, encoding="utf-8") as fh:
        layers = json.load(fh)["layers"]
    full = replace(LAB_1, post_peak_drop=0.0)
    curves = []
    for layer in args.layers.split(","):
        sample = soil_sample(layer, layers[layer], n=args.particles)
        for seed in map(int, args.seeds.split(",")):
            specimen = make_specimen(sample, seed, threads=1)
            for s3 in (50.0, 100.0, 200.0):
                b = run_biaxial(sample, s3, full, specimen=copy.deepcopy(specimen), threads=1)
                curves.append((layer, seed, s3, b.curve["axial_strain"].to_numpy(),
                               b.curve["q_kPa"].to_numpy()))
    base = CANDIDATES["lab-1"]
    for name, rule in CANDIDATES.items():
        strains, errors, false = [], [], 0
        for layer, seed, s3, ea, q in curves:
            i0, q0 = base.replay(ea, q)
            i1, q1 = rule.replay(ea, q)
            strains.append(ea[i1] / ea[i0])
            errors.append(q1 / q0 - 1)
            false += q1 < 0.99 * q0
        errors = np.array(errors)
        print(json.dumps({"rule": name, "curves": len(curves),
                          "strain_vs_lab1": round(float(np.mean(strains)), 3),
                          "q_error_mean": round(float(errors.mean()), 4),
                          "q_error_max": round(float(np.abs(errors).max()), 4),
                          "false_peaks": int(false)}), flush=True)
