"""Rebuild ``curves.csv``: one resistance-versus-depth curve per test pile, 0–6 m at the
0.2 m recording interval, from ``key_points.csv`` and the stage shapes the paper describes.

    python field_data/piles/build_curves.py

The paper's Figures 2 and 3 are not available as data. Each curve is piecewise linear
through anchor points; every point says where it comes from (``provenance``):

* ``reported``: depth and value both stated or implied by the text (key_points.csv);
* ``described``: the text describes the event (start of the rapid rise, the ~50 % drop,
  the inflection, the mutation in %), the exact depth and/or value is the assumption
  written next to it below;
* ``interpolated``: linear between anchors, or a continuation the text does not
  describe — these points carry no evidence of their own.
"""
from __future__ import annotations

import csv
from pathlib import Path

HERE = Path(__file__).resolve().parent
STEP_M = 0.2  # Section 2.3: the oil-pump pressure was recorded every 0.2 m
DEPTH_M = 6.0

# Assumed shape fractions (of the pile's own reported peak or final value).
A_START_OF_RISE = 0.08   # at 0.5 m, after the slow first stage (Section 3)
A_DROP_DEPTH_M = 2.4     # first reading after the peak inside the upper medium sand
A_AT_4M = 0.75           # end of the "increasing trend" through the medium sand
A_AT_6M = 0.95           # continuation below the silty-clay inflection: not described
B_BEFORE_MUTATION = 0.55 # at 4 m, after the "moderate" growth in medium sand


def _key_points():
    with open(HERE / "key_points.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    piles: dict[str, dict] = {}
    for r in rows:
        piles.setdefault(r["pile"], {"condition": r["condition"]})[r["event"]] = r
    return piles


def anchors_for(pile: dict) -> list[tuple[float, float, str]]:
    """(depth_m, total_kN, provenance) anchors of one pile."""
    if pile["condition"] == "a":
        peak = float(pile["peak_entering_medium_sand"]["value"])
        drop = float(pile["drop_upper_medium_sand"]["value"]) / 100.0
        return [(0.0, 0.0, "described"),
                (float(pile["rapid_rise_plug_forming"]["depth_m"]), A_START_OF_RISE * peak,
                 "described"),
                (float(pile["peak_entering_medium_sand"]["depth_m"]), peak, "reported"),
                (A_DROP_DEPTH_M, (1.0 - drop) * peak, "described"),
                (float(pile["inflection_entering_silty_clay"]["depth_m"]), A_AT_4M * peak,
                 "described"),
                (DEPTH_M, A_AT_6M * peak, "interpolated")]
    junction = float(pile["junction_fill_medium_sand"]["value"])
    final = float(pile["final_value"]["value"])
    mutation = float(pile["mutation_entering_coarse_sand"]["value"]) / 100.0
    z4 = float(pile["mutation_entering_coarse_sand"]["depth_m"])
    before = B_BEFORE_MUTATION * final
    return [(0.0, 0.0, "described"),
            (float(pile["junction_fill_medium_sand"]["depth_m"]), junction, "reported"),
            (z4, before, "described"),
            (round(z4 + STEP_M, 6), before * (1.0 + mutation), "described"),
            (float(pile["final_value"]["depth_m"]), final, "reported")]


def curve(anchors):
    out = []
    n = int(round(DEPTH_M / STEP_M))
    for k in range(n + 1):
        z = round(k * STEP_M, 6)
        for (z0, f0, p0), (z1, f1, _) in zip(anchors, anchors[1:]):
            if abs(z - z0) < 1e-9:
                out.append((z, f0, p0))
                break
            if z0 < z < z1:
                out.append((z, f0 + (f1 - f0) * (z - z0) / (z1 - z0), "interpolated"))
                break
        else:
            out.append((z, anchors[-1][1], anchors[-1][2]))
    return out


def build(path: Path = HERE / "curves.csv") -> Path:
    piles = _key_points()
    tmp = path.with_suffix(".csv.tmp")
    with open(tmp, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(["pile", "condition", "depth_m", "total_kN", "provenance"])
        for name in sorted(piles):
            for z, f, prov in curve(anchors_for(piles[name])):
                w.writerow([name, piles[name]["condition"], f"{z:.1f}", f"{f:.1f}", prov])
    tmp.replace(path)
    return path


if __name__ == "__main__":
    print(f"wrote {build()}")
