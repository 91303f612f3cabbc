"""Comparison metrics (pipeline.compare) on synthetic curves with known answers."""
import numpy as np
import pandas as pd
import pytest

from jackdem.pipeline.report.compare import (CompareError, change_points, compare_condition,
                                             field_piles, load_run, match_change_points, mutation,
                                             peak_and_drop, plug_stages)


def field_mean_run(condition, offset_kN=0.0):
    piles = field_piles(condition)
    mean = piles.groupby("depth_m")["total_kN"].mean()
    return pd.DataFrame({"depth_m": mean.index, "total_kN": mean.to_numpy() + offset_kN})


def test_constant_offset_gives_that_rmse_and_key_point_errors():
    metrics = compare_condition([field_mean_run("b", 50.0)], "b")
    assert metrics["rmse_kN"] == pytest.approx(50.0)
    # the reported junction values at 2 m are 74, 82, 123 kN: mean 93 + 50
    junction = [k for k in metrics["key_points"] if k["event"] == "junction_fill_medium_sand"]
    assert sorted(round(k["error_kN"], 6) for k in junction) == pytest.approx(
        sorted([93.0 + 50 - 74, 93.0 + 50 - 82, 93.0 + 50 - 123]))
    exact = compare_condition([field_mean_run("b")], "b")
    assert exact["rmse_kN"] == pytest.approx(0.0, abs=1e-9)
    assert exact["band_fraction"] == 1.0
    assert exact["mutation"] == pytest.approx(exact["field_mutation"])
    assert 0.07 <= exact["field_mutation"] <= 0.14  # reported 7.4-13.7 %


def test_condition_a_peak_and_drop_of_the_field_mean():
    metrics = compare_condition([field_mean_run("a")], "a")
    assert metrics["field_peak_depth_m"] == pytest.approx(2.0)
    assert metrics["field_peak_kN"] == pytest.approx((805 + 935 + 772) / 3)
    assert metrics["field_drop_ratio"] == pytest.approx(0.5, abs=0.05)  # "about 50 %"


def test_a_short_run_is_judged_on_the_depths_it_reached():
    # a 1 m run at half the field mean: NRMSE against the field peak within 0-1 m, not the
    # 837 kN at 2 m, and no peak comparison (the field peak lies below the run)
    full = field_mean_run("a")
    short = full[full["depth_m"] <= 1.0].assign(total_kN=lambda f: 0.5 * f["total_kN"])
    metrics = compare_condition([short], "a")
    within = full[(full["depth_m"] >= 0.2 - 1e-9) & (full["depth_m"] <= 1.0 + 1e-9)]
    assert metrics["nrmse"] == pytest.approx(metrics["rmse_kN"] / within["total_kN"].max())
    # against the deep peak the same error would look several times smaller
    assert metrics["nrmse"] > 2 * metrics["rmse_kN"] / metrics["field_peak_kN"]
    assert metrics["peak_kN"] is None and "not compared" in metrics["peak_note"]
    assert compare_condition([full], "a")["peak_kN"] == pytest.approx(
        metrics["field_peak_kN"])


def test_change_points_found_and_shift_measured():
    z = np.round(np.arange(0, 6.01, 0.2), 6)

    def curve(b1, b2):  # slopes 10, 100, 30 kN/m with breaks at b1, b2
        return np.where(z < b1, 10 * z, np.where(z < b2, 10 * b1 + 100 * (z - b1),
                                                 10 * b1 + 100 * (b2 - b1) + 30 * (z - b2)))
    field = change_points(z, curve(2.0, 4.0), n=2)
    assert field == pytest.approx([2.0, 4.0], abs=0.21)
    shifted = change_points(z, curve(2.4, 4.4), n=2)
    offsets = [m["offset_m"] for m in match_change_points(field, shifted)]
    assert offsets == pytest.approx([0.4, 0.4], abs=0.21)


def test_peak_drop_and_mutation_on_known_curves():
    z = np.round(np.arange(0, 3.01, 0.2), 6)
    r = np.where(z <= 1.0, 100 * z, np.maximum(100 - 80 * (z - 1.0), 40))
    pk = peak_and_drop(z, r)
    assert pk["peak_kN"] == 100 and pk["peak_depth_m"] == 1.0
    assert pk["drop_ratio"] == pytest.approx(0.6)
    assert mutation(z, 1 + z, 1.0) == pytest.approx(2.2 / 2.0 - 1)


def test_plug_stages_growth_then_stagnation():
    z = np.round(np.arange(0.02, 6.0, 0.02), 6)
    plug = np.where(z < 2.0, 0.9 * z, 1.8 + 0.1 * (z - 2.0))
    stages = plug_stages(pd.DataFrame({"depth_m": z, "plug_length_m": plug}), n_stages=2)
    assert stages[0]["to_m"] == pytest.approx(2.0, abs=0.05)
    assert stages[0]["ifr"] == pytest.approx(0.9, abs=0.02)
    assert stages[0]["kind"].startswith("growth") and stages[1]["kind"].startswith("stagnation")


def test_bad_inputs_are_clear(tmp_path):
    with pytest.raises(CompareError, match="jacking.csv"):
        load_run(tmp_path)
    with pytest.raises(CompareError, match="no field piles"):
        field_piles("c")


def test_compare_cli_json_keys(tmp_path, capsys):
    import json

    from jackdem.pipeline.cli.main import main
    for condition in "ab":
        run = tmp_path / condition
        run.mkdir()
        frame = field_mean_run(condition, 10.0)
        frame["plug_length_m"] = 0.5 * frame["depth_m"]
        frame.to_csv(run / "jacking.csv", index=False)
        (run / "run.json").write_text(json.dumps({"config": {"condition": condition}}))
    assert main(["compare", "--run", str(tmp_path / "a"), "--run", str(tmp_path / "b"),
                 "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    for c in "ab":
        assert {"rmse_kN", "nrmse", "band_fraction", "key_points", "change_points"} <= set(
            metrics[c])
    assert {"peak_kN", "drop_ratio"} <= set(metrics["a"])
    assert {"mutation", "final_kN"} <= set(metrics["b"])
    assert metrics["a"]["rmse_kN"] == pytest.approx(10.0)
    assert main(["compare", "--run", str(tmp_path / "nothing")]) == 2
    assert "jacking.csv" in capsys.readouterr().err
