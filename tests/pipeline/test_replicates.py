"""Replicate specimens and piles in the discrepancy workflow (issue 45): the lab file as a
lab has it, and a noise whose level from few replicates raises no false alarms."""
import math
import re

import numpy as np
import pytest

from jackdem.pipeline.discrepancy.measured import (Channel, Measured, channel_noise,
                                                   read_measured)
from jackdem.pipeline.discrepancy.noise import NoiseModel, SeedScatter, specimen_weights
from jackdem.pipeline.discrepancy.workflow import noise_model, replicate_ratio
from jackdem.pipeline.field import FIELD_DATA

HEADER = "specimen,test,sigma3_kPa,quantity,x_name,x,y\n"


def lab_rows(specimen, s3, strains, q0=100.0, test="biaxial"):
    """A specimen's q and εv rows at confining stress ``s3`` on its own strain grid."""
    rows = []
    for e in strains:
        rows.append(f"{specimen},{test},{s3},q_kPa,axial_strain,{e:g},{q0 * (1 - math.exp(-e / 0.01)):.4f}")
    for e in strains:
        rows.append(f"{specimen},{test},{s3},volumetric_strain,axial_strain,{e:g},{-0.5 * e:.6f}")
    return rows


def oedometer_rows(specimen, stresses=(50, 100, 150, 200, 300)):
    return [f"{specimen},oedometer,,strain,stress_kPa,{p},{p / 5e4:.6f}" for p in stresses]


def write(tmp_path, rows, name="lab.csv"):
    path = tmp_path / name
    path.write_text(HEADER + "\n".join(rows) + "\n")
    return path


def test_replicates_on_their_own_strain_grids_are_resampled_onto_one(tmp_path):
    grid_a = [0.0025 * k for k in range(1, 17)]           # 0.25 % steps to 4 %
    grid_b = [0.002 * k for k in range(1, 19)]            # 0.2 % steps to 3.6 %
    rows = (lab_rows("S1", 100, grid_a) + lab_rows("S2", 100, grid_b)
            + lab_rows("S3", 200, grid_a, 180.0) + oedometer_rows("O1"))
    measured = read_measured(write(tmp_path, rows), "lab")
    q100 = next(c for c in measured.channels if c.name == "biaxial 100 kPa: q_kPa")
    # the densest specimen's strains within the range both cover (S2 stops at 3.6 %)
    assert q100.replicates == 2 and q100.specimens == ["S1", "S2"]
    assert q100.x.max() <= 0.036 + 1e-12 and q100.x.min() >= 0.0025 - 1e-12
    assert np.all(np.isfinite(q100.y))
    assert q100.resampled == ["S1"]  # the grid is S2's; S1 is interpolated onto it
    # linear interpolation of a smooth curve: both rows agree with the curve they sample
    expected = 100.0 * (1 - np.exp(-q100.x / 0.01))
    assert np.allclose(q100.y, expected, atol=1.5)
    # counts differ between σ3: 200 kPa has one specimen
    q200 = next(c for c in measured.channels if c.name == "biaxial 200 kPa: q_kPa")
    assert q200.replicates == 1 and q200.resampled == []


def test_a_single_specimen_file_reads_as_before(tmp_path):
    grid = [0.0025 * k for k in range(1, 17)]
    measured = read_measured(write(tmp_path, lab_rows("S1", 100, grid) + oedometer_rows("S1")),
                             "lab")
    assert [c.replicates for c in measured.channels] == [1, 1, 1]
    assert [c.name for c in measured.channels] == [
        "biaxial 100 kPa: q_kPa", "biaxial 100 kPa: volumetric_strain", "oedometer: strain"]


def test_a_specimen_pasted_twice_is_kept_once_and_one_named_twice_is_refused(tmp_path):
    grid = [0.0025 * k for k in range(1, 9)]
    twice = lab_rows("S1", 100, grid)[:8]
    rows = twice + twice + oedometer_rows("O1")
    assert read_measured(write(tmp_path, rows), "lab").channels[0].replicates == 1
    other = lab_rows("S1", 100, grid, q0=130.0)[:8]
    with pytest.raises(ValueError, match=r"specimen 'S1' appears twice in biaxial 100 kPa "
                                         r"q_kPa with different data \(rows 2-9 and 10-17\)"):
        read_measured(write(tmp_path, twice + other + oedometer_rows("O1")), "lab")


@pytest.mark.parametrize("edit, message", [
    (lambda r: r.replace(",biaxial,", ",,", 1), r"row 2, test is empty"),
    (lambda r: r.replace("S1,biaxial,100,", "S1,biaxial,,", 1),
     r"row 2, sigma3_kPa is empty: a biaxial row needs its confining stress"),
    (lambda r: r.replace(",axial_strain,0.005,", ",axial_strain,nan,", 1),
     r"row 3, x = nan: expected a finite number"),
    (lambda r: r.replace(",axial_strain,0.005,", ",axial_strain,inf,", 1),
     r"row 3, x = inf: expected a finite number"),
    (lambda r: r.replace("S1,biaxial,100,", "S1,biaxial,150000,"),
     r"row 2, sigma3_kPa = 150000: sigma3_kPa is in kPa; this looks like Pa"),
    (lambda r: re.sub(r"(S2,biaxial,100,q_kPa,axial_strain,0.0025,)[^\n]*", r"\g<1>221200",
                      r, count=1),
     r"row 34, y = 221200: q_kPa is in kPa; this looks like Pa \(an SI file\)"),
    (lambda r: r.replace(",axial_strain,0.005,", ",axial_strain,0.5,", 1),
     r"row 4, x = 0.0075 does not rise from the row before \(0.5\)"),
    (lambda r: r.replace(",axial_strain,0.04,", ",axial_strain,4,", 1),
     r"axial_strain is in a fraction \(0.01 = 1 %\); this looks like percent"),
    (lambda r: r.replace(",biaxial,", ",triaxial,", 1), r"row 2, test = 'triaxial': allowed"),
])
def test_bad_lab_files_are_refused_with_the_file_row_and_column(tmp_path, edit, message):
    grid = [0.0025 * k for k in range(1, 17)]
    text = "\n".join(lab_rows("S1", 100, grid) + lab_rows("S2", 100, grid)
                     + oedometer_rows("O1"))
    path = tmp_path / "bad.csv"
    path.write_text(HEADER + edit(text) + "\n")
    with pytest.raises(ValueError, match=message) as info:
        read_measured(path, "lab")
    assert str(path) in str(info.value)


def test_the_field_piles_scatter_comes_from_their_reported_points_only():
    """Condition a's three piles share one reported depth (2 m, paper Sec. 3); the rest of
    each curve is read off a figure between points, not a measurement of its own."""
    for condition, dof in (("a", 2), ("b", 4)):
        channel = read_measured(FIELD_DATA / "piles" / "curves.csv", "pile",
                                condition).channels[0]
        noise = channel_noise(channel)
        assert noise.dof == dof and int(noise.support.sum()) == dof // 2
        at = int(np.flatnonzero(channel.x == 2.0)[0])
        values = channel.y[:, at]
        rel = np.std(values, ddof=1) / np.mean(values)
        if condition == "a":  # one depth: the pooled relative SD is that depth's
            assert noise.replicate_sd[at] == pytest.approx(rel * channel.mean[at])
        # interpolated points do not count: the pointwise rule sees other SDs
        pointwise = channel_noise(channel, measured_only=False)
        assert pointwise.dof == 2 and not np.allclose(pointwise.replicate_sd,
                                                      noise.replicate_sd)


def test_specimen_weights_share_the_model_everywhere_and_the_lab_within_a_test():
    w = specimen_weights(["biaxial 100", "biaxial 100", "oedometer"], [3, 3, 2], [2, 2, 1],
                         model_specimens=4, ratio=1.5)
    assert w.shape == (5, 5) and np.allclose(w, w.T)
    assert w[0, 3] == pytest.approx(0.25 + 1.5 / 3)   # q and εv of one test's specimens
    assert w[0, 4] == pytest.approx(0.25)             # another test: the model's part only
    assert w[4, 4] == pytest.approx(0.25 + 1.5 / 2)


def _scatter(cov: np.ndarray, k: int, names, sizes) -> SeedScatter:
    return SeedScatter(list(names), list(sizes), cov, list(range(k)), 0.0)


def test_the_replicates_ratio_is_measured_and_shrunk_toward_the_model():
    """Replicates that scatter twice as much as the model's specimens (variance 4 against
    1): the measured ratio finds it on many replicates, and three replicates move the
    shrunk ratio only part of the way (ν = 2 against the model's K − 1 = 7)."""
    rng = np.random.default_rng(3)
    n = 40
    x = np.linspace(0.01, 1.0, n)
    shape = np.sin(np.pi * x)  # a specimen is a little stronger along its whole curve
    scatter = _scatter(np.outer(shape, shape), 8, ["c"], [n])

    def specimens(count):
        return (10.0 + 2.0 * rng.standard_normal((count, 1)) * shape
                + 0.01 * rng.standard_normal((count, n)))  # and a little instrument noise

    many = Channel("c", x, specimens(400), "x", "c")
    ratio = replicate_ratio(Measured("lab", [many]), {"c": channel_noise(many)}, scatter)
    assert ratio["measured_ratio"] == pytest.approx(4.0, rel=0.15)
    three = Channel("c", x, specimens(3), "x", "c")
    ratio = replicate_ratio(Measured("lab", [three]), {"c": channel_noise(three)}, scatter)
    rho = ratio["measured_ratio"]
    assert ratio["replicate_dof"] == 2 and ratio["dof"] == 9
    assert ratio["ratio"] == pytest.approx((2 * rho + 7) / 9)


def test_few_replicates_raise_no_more_false_alarms_than_the_test_allows():
    """Null cases whose noise level is estimated from three replicates (one level for a
    whole curve, 2 degrees of freedom). Read as χ²(N), the estimate's own scatter makes
    far more cases 'significant' than α; read as F(N, 2), as the workflow does, about α
    (Monte Carlo, 4,000 cases)."""
    rng = np.random.default_rng(11)
    n, cases, alpha = 20, 4000, 0.01
    chi2_alarms = f_alarms = 0
    for _ in range(cases):
        level2 = rng.chisquare(2) / 2.0               # the estimated variance; truth 1
        residual = rng.standard_normal(n)             # nothing missing
        chi2 = float(np.sum(residual ** 2) / level2)
        known = NoiseModel(["c"], {"c": np.full(n, level2)})
        estimated = NoiseModel(["c"], {"c": np.full(n, level2)}, dof=2)
        chi2_alarms += known.p_value(chi2, n) < alpha
        f_alarms += estimated.p_value(chi2, n) < alpha
    assert chi2_alarms / cases > 10 * alpha
    assert f_alarms / cases == pytest.approx(alpha, abs=0.005)


def test_a_noise_model_with_replicates_records_its_ratio_and_test():
    n = 10
    x = np.linspace(0.1, 1.0, n)
    rng = np.random.default_rng(0)
    channel = Channel("c", x, 5.0 + rng.standard_normal((3, n)), "x", "c", test="biaxial",
                      sigma3_kPa=100.0)
    measured = Measured("lab", [channel])
    scatter = _scatter(np.eye(n), 8, ["c"], [n])
    noise = noise_model(measured, {"c": np.full(n, 0.5)}, {"c": 0.0}, scatter, 1)
    doc = noise.describe()
    assert doc["dof"] == 9 and doc["test"].startswith("F(N, 9)")
    assert doc["replicates"]["replicate_dof"] == 2
    pointwise = noise_model(measured, {"c": np.full(n, 0.5)}, {"c": 0.0}, scatter, 1,
                            rule="pointwise")
    assert math.isinf(pointwise.dof)
    with pytest.raises(ValueError, match="noise rule 'other': allowed replicates, pointwise"):
        noise_model(measured, {"c": np.full(n, 0.5)}, {"c": 0.0}, scatter, 1, rule="other")


def test_synthetic_replicates_are_specimens_of_their_own_never_the_models(tmp_path):
    """`synth --specimens N`: every test of every replicate on a fresh specimen whose seed
    no model uses; the file reads back with N replicates per test."""
    from jackdem.pipeline.discrepancy.models import LAB_STRAIN_GRID
    from jackdem.pipeline.discrepancy.synth import (DATA_SEED_START, data_specimen_seeds,
                                                    synth_lab, write_synth)

    seeds = data_specimen_seeds(3, 2, 3)
    flat = [s for row in seeds for s in row]
    assert len(set(flat)) == 6 and min(flat) >= DATA_SEED_START
    assert data_specimen_seeds(3, 2, 3) == seeds and data_specimen_seeds(4, 2, 3) != seeds
    frame, meta = synth_lab("medium_sand", {}, 0.02, 3, particles=60,
                            sigma3_kPa=(50.0, 100.0), stages_kPa=(50.0, 100.0, 200.0, 300.0),
                            specimens=2)
    assert meta["each_test_on_its_own_specimen"] and meta["model_seed"] is None
    assert meta["specimen_seeds"] == {"biaxial 50 kPa": seeds[0], "biaxial 100 kPa": seeds[1],
                                      "oedometer": seeds[2]}
    write_synth(tmp_path / "lab.csv", frame, meta)
    measured = read_measured(tmp_path / "lab.csv", "lab")
    q50 = next(c for c in measured.channels if c.name == "biaxial 50 kPa: q_kPa")
    assert q50.specimens == ["B50-1", "B50-2"] and np.array_equal(q50.x, LAB_STRAIN_GRID)
    assert not np.allclose(q50.y[0], q50.y[1])  # two packings, not one twice
    with pytest.raises(ValueError, match="--specimens 0"):
        synth_lab("medium_sand", {}, 0.02, 3, particles=60, specimens=0)
