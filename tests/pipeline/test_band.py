"""The calibration-uncertainty band (issue 44): the variance split against known
answers, and one small band end to end."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from jackdem.calib.executor import make_executor
from jackdem.pipeline.band import BandConfig, band_text, run_band, two_way_components
from jackdem.pipeline.field import FIELD_DATA


def test_additive_table_splits_exactly():
    # y = a_draw + b_seed with no interaction: the residual is zero and each component is
    # its factor's sample variance
    a = np.array([1.0, 4.0, -2.0, 3.0])
    b = np.array([10.0, 12.0, 17.0])
    comp = two_way_components(a[:, None] + b[None, :])
    assert comp["resid"] == pytest.approx(0.0, abs=1e-12)
    assert comp["cal"] == pytest.approx(np.var(a, ddof=1))
    assert comp["site"] == pytest.approx(np.var(b, ddof=1))
    assert comp["mean"] == pytest.approx(a.mean() + b.mean())


def test_random_effects_recovered_on_average():
    # many simulated 4 x 3 tables with sd 3 (calibration), 2 (site), 1 (residual): the
    # estimators are unbiased, so their means over replicates come back within 5 %
    rng = np.random.default_rng(7)
    n = 20000
    y = (3.0 * rng.standard_normal((4, 1, n)) + 2.0 * rng.standard_normal((1, 3, n))
         + 1.0 * rng.standard_normal((4, 3, n)))
    comp = two_way_components(y)
    assert comp["cal"].mean() == pytest.approx(9.0, rel=0.05)
    assert comp["site"].mean() == pytest.approx(4.0, rel=0.05)
    assert comp["resid"].mean() == pytest.approx(1.0, rel=0.05)


def test_band_config_refuses_what_cannot_split(tmp_path):
    with pytest.raises(ValueError, match="--draws 1"):
        BandConfig(calibration=str(FIELD_DATA / "calibration"), out=str(tmp_path), draws=1)
    with pytest.raises(ValueError, match="--seeds 1"):
        BandConfig(calibration=str(FIELD_DATA / "calibration"), out=str(tmp_path), seeds=1)
    with pytest.raises(ValueError, match="no table2.json"):
        BandConfig(calibration=str(tmp_path), out=str(tmp_path))


@pytest.mark.slow
def test_small_band_end_to_end(tmp_path):
    run = tmp_path / "run"  # a jackdem run folder whose band sits in run/band
    preset_run = Path(__file__).parents[1] / "data" / "run_test_preset"
    for part in ("calibration", "jack"):
        shutil.copytree(preset_run / part, run / part)
    config = BandConfig(calibration=str(FIELD_DATA / "calibration"), out=str(run / "band"),
                        conditions=("a",), draws=2, seeds=2, chaos=1, preset="test",
                        depth=0.2, cache_dir=str(tmp_path / "cache"))
    with make_executor(2, None) as pool:
        summary = run_band(config, pool, progress=False)
    out = run / "band"
    assert (out / "band_a.png").is_file()
    doc = json.loads((out / "band.json").read_text())
    assert doc["config"]["calibration"].endswith("calibration/table2.json") or \
        "calibration" in doc["config"]["calibration"]
    assert "/tmp" not in json.dumps(doc["config"])
    entry = doc["conditions"]["a"]
    assert len(entry["runs"]) == 5  # 2 draws x 2 seeds + 1 chaos rerun
    # the two draws are different parameter files, and each ran on its own settled site
    d0 = json.loads((out / "draws" / "draw_0.json").read_text())["layers"]
    d1 = json.loads((out / "draws" / "draw_1.json").read_text())["layers"]
    assert d0 != d1
    caches = {json.loads((out / r / "run.json").read_text())["site"]["cache_file"]
              for r in entry["runs"]}
    assert len(caches) == 4  # draw x seed; the chaos rerun shares draw 0 seed 0's site
    total = entry["quantities"]["total_kN"]
    assert len(total["curves"]["mean"]) == len(entry["depth_m"]) == 2
    # the chaos rerun really differs from its twin (a 1 ppm speed change is not a copy)
    assert total["whole"]["sd_chaos"] is not None and total["whole"]["sd_chaos"] > 0
    assert "calibration" in band_text(summary, "a")
    # the report shows the split beside the condition's curves
    from jackdem.pipeline.report.render import build_report
    build_report(run)
    for name in ("report.html", "report.md"):
        assert "Calibration uncertainty on the pile" in (run / name).read_text()
    # resumable: a second call reruns nothing
    again = run_band(config, make_executor(1, None), progress=False)
    assert again["timings_s"]["runs_done"] == 0


def test_run_takes_a_band_of_two_or_more_draws():
    from jackdem.pipeline.run import RunConfig
    assert RunConfig(band_draws=4).band_draws == 4
    with pytest.raises(ValueError, match="--band 1"):
        RunConfig(band_draws=1)
    with pytest.raises(ValueError, match="--band -2"):
        RunConfig(band_draws=-2)
