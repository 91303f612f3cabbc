"""Site scatter for the pile model (issue 24 parts 5 and 6): a field pile stands in one
real site, never the model's, so a pile diagnosis can put the model's own site-to-site
covariance into its noise, as the lab's specimens already are. Opt-in for the pile
(its runs take minutes), and the stored runs of every earlier diagnosis stay valid."""
import json

import numpy as np
import pytest

from jackdem.pipeline.discrepancy.measured import read_measured
from jackdem.pipeline.discrepancy.run import DiagnosisConfig, build_model
from jackdem.pipeline.field import FIELD_DATA

SHIPPED = FIELD_DATA / "diagnosis" / "field-a" / "discrepancy.json"
#: the parameters the shipped field diagnoses were made with (the calibration of 2026-12-15)
PARAMS = str(FIELD_DATA / "diagnosis" / "table2_2026-12-15.json")


def field_model(tmp_path, scatter_seeds=None):
    cfg = DiagnosisConfig.field("a", "quick", PARAMS, tmp_path / "diag")
    if scatter_seeds is not None:
        cfg = DiagnosisConfig(**{**cfg.__dict__, "scatter_seeds": scatter_seeds})
    measured = read_measured(cfg.measured, "pile", "a")
    return build_model(cfg, measured), measured


def test_scatter_seeds_default_to_eight_specimens_for_the_lab_and_none_for_the_pile():
    lab = DiagnosisConfig(measured="m.csv", model="lab", out="o", layer="1")
    pile = DiagnosisConfig(measured="m.csv", model="pile", out="o")
    assert (lab.scatter_seeds, pile.scatter_seeds) == (8, 0)
    with pytest.raises(ValueError, match="--scatter-seeds 2"):
        DiagnosisConfig(measured="m.csv", model="pile", out="o", scatter_seeds=2)


def test_a_pile_model_with_site_scatter_keeps_the_shipped_store_keys(tmp_path):
    model, _ = field_model(tmp_path, scatter_seeds=3)
    assert model.scatter_seeds == (1000, 1001, 1002)
    # the evaluation store's key is the identity: it must be the one the shipped field
    # diagnosis recorded, or none of its stored runs would be found again
    shipped = json.loads(SHIPPED.read_text())["model_setup"]
    identity = model.identity()
    assert identity == {k: shipped[k] for k in identity}
    assert "per_seed" not in identity


def test_the_scatter_runs_keep_each_site_seeds_curve(tmp_path):
    from dataclasses import replace

    from jackdem.pipeline.discrepancy.models import smooth_on

    model, measured = field_model(tmp_path, scatter_seeds=3)
    grid = measured.channels[0].x
    z = np.linspace(0.0, 6.0, 301)
    raws = [(z, 100.0 * k * z, None) for k in (1.0, 2.0, 3.0)]
    per_seed = replace(model, seeds=model.scatter_seeds, keep_seeds=True)
    curves = per_seed.on_grid(raws, measured)["total_kN"]
    assert curves.shape == (3, grid.size)
    np.testing.assert_allclose(curves[1], smooth_on(z, 200.0 * z, grid), rtol=1e-12)
    np.testing.assert_allclose(curves[1], 200.0 * grid, rtol=0.02)  # windowed means
    # the model itself (no keep_seeds) still compares the seeds' mean
    np.testing.assert_allclose(model.on_grid(raws, measured)["total_kN"], curves.mean(axis=0),
                               rtol=1e-12)
    assert per_seed.identity()["per_seed"] is True
