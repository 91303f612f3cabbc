"""Writes lab_replicates.csv (and its sidecar .json) beside this file: the example lab file
with replicates (issue 45), as a laboratory would hand it over.

    python docs/examples/make_lab_replicates.py

Medium sand with the shipped calibration, rolling resistance rr_fric 0.15 hidden in it, three
specimens per test (each test of each replicate on a specimen of its own, seeds the model
never uses), 800 discs, 2 % noise. One specimen per confining stress is then logged every
0.5 % of axial strain instead of every 0.25 % (its odd rows dropped), as one press of a lab
may log more coarsely than another: the reader resamples replicates onto one grid.
"""
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def main() -> None:
    from jackdem.calib.executor import make_executor
    from jackdem.pipeline.discrepancy.synth import synth_lab, write_synth

    with make_executor() as pool:
        frame, meta = synth_lab("medium_sand", {"rolling_resistance": {"rr_fric": 0.15}},
                                noise=0.02, seed=7, particles=800,
                                params_file=str(ROOT / "field_data" / "calibration" /
                                                "table2.json"),
                                specimens=3, executor=pool)
    coarse = frame["specimen"].str.endswith("-3") & (frame["test"] == "biaxial")
    odd = frame.groupby(["specimen", "quantity"]).cumcount() % 2 == 0
    frame = frame[~(coarse & odd)].reset_index(drop=True)
    from jackdem.dem.kit.provenance import provenance
    meta.update(provenance(), made_by="docs/examples/make_lab_replicates.py")
    meta["logged"] = ("the third specimen of each biaxial test every 0.5 % of axial strain, "
                      "the others every 0.25 %")
    write_synth(HERE / "lab_replicates.csv", frame, meta)
    print(f"{HERE / 'lab_replicates.csv'}: {len(frame)} rows")


if __name__ == "__main__":
    main()
