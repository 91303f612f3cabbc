"""Field data: every file loads, reported facts are complete, curves honour them."""
import shutil
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jackdem.pipeline import field
from jackdem.pipeline.field import FIELD_DATA, FieldDataError

REPORTED = {  # paper Section 3
    "TP1": {"peak_entering_medium_sand": 805}, "TP2": {"peak_entering_medium_sand": 935},
    "TP3": {"peak_entering_medium_sand": 772},
    "TP4": {"junction_fill_medium_sand": 74, "mutation_entering_coarse_sand": 7.4,
            "final_value": 821},
    "TP5": {"junction_fill_medium_sand": 82, "mutation_entering_coarse_sand": 13.7,
            "final_value": 805},
    "TP6": {"junction_fill_medium_sand": 123, "mutation_entering_coarse_sand": 10.9,
            "final_value": 801},
}


def test_layers_match_table1_and_section_412():
    layers = field.load_layers()
    assert layers.loc["medium_sand", "phi_deg"] == 28
    assert np.isnan(layers.loc["coarse_sand", "c_kPa"])  # "/" in Table 1
    assert layers.loc["silty_clay", "es_MPa"] == 5.1
    bonded = set(layers.index[layers["contact_model"] == "linear_contact_bond"])
    assert bonded == {"artificial_fill", "filling_sand", "silty_clay"}


def test_table2_converted_to_kpa():
    t2 = field.load_table2()
    assert t2.loc["artificial_fill", "cb_tens_kPa"] == 218  # 2.18 × 10² kPa
    assert t2.loc["coarse_sand", "emod_kPa"] == 201800  # 20.18 × 10⁴ kPa
    assert np.isnan(t2.loc["medium_sand", "cb_tens_kPa"])


def test_setup_and_profiles():
    setup = field.load_setup()
    assert setup["pile"]["outer_diameter_m"] == 0.18
    assert setup["pile"]["inner_diameter_m"] == pytest.approx(0.18 - 2 * 0.008)
    assert setup["jacking"]["recording_interval_m"] == 0.2
    profiles = field.load_profiles()
    assert [x["key"] for x in profiles["a"]][:3] == ["filling_sand", "medium_sand", "silty_clay"]
    assert [x["key"] for x in profiles["b"]] == ["artificial_fill", "medium_sand", "coarse_sand"]
    assert all(x["evidence"] for c in profiles.values() for x in c)


def test_reported_values_present_exactly_once_per_pile():
    kp = field.load_key_points()
    assert sorted(kp["pile"].unique()) == [f"TP{i}" for i in range(1, 7)]
    for pile, facts in REPORTED.items():
        for event, value in facts.items():
            rows = kp[(kp["pile"] == pile) & (kp["event"] == event)]
            assert len(rows) == 1, (pile, event)
            assert rows["value"].iloc[0] == value
            assert str(value).rstrip("0").rstrip(".") in rows["quote"].iloc[0]
    drops = kp[kp["event"] == "drop_upper_medium_sand"]
    assert len(drops) == 3 and (drops["value"] == 50).all()


def test_curves_pass_through_reported_points():
    kp = field.load_key_points()
    curves = field.load_curves()
    for pile, group in curves.groupby("pile"):
        assert group["depth_m"].iloc[0] == 0 and group["depth_m"].iloc[-1] == 6.0
        assert np.allclose(np.diff(group["depth_m"]), 0.2)
        facts = kp[(kp["pile"] == pile) & (kp["unit"] == "kN")]
        for _, fact in facts.iterrows():
            point = group[np.isclose(group["depth_m"], fact["depth_m"])]
            assert point["total_kN"].iloc[0] == pytest.approx(fact["value"], abs=0.05)
            assert point["provenance"].iloc[0] == "reported"
    a = curves[curves["pile"] == "TP2"].set_index("depth_m")["total_kN"]
    assert a[2.4] == pytest.approx(0.5 * 935, abs=0.1)  # "decreased by about 50%"
    b = curves[curves["pile"] == "TP5"].set_index("depth_m")["total_kN"]
    assert b[4.2] / b[4.0] == pytest.approx(1.137, abs=1e-3)  # 13.7 % mutation


def test_curves_regenerate_identically(tmp_path):
    out = tmp_path / "piles"
    shutil.copytree(FIELD_DATA / "piles", out)
    subprocess.run([sys.executable, str(out / "build_curves.py")], check=True,
                   capture_output=True)
    assert (out / "curves.csv").read_text() == (FIELD_DATA / "piles" / "curves.csv").read_text()


def test_bad_files_give_clear_errors(tmp_path):
    def copy(name):
        # one damage per copy: a site is validated whole when it is read
        root = tmp_path / name
        shutil.copytree(FIELD_DATA, root, ignore=shutil.ignore_patterns("diagnosis"))
        return root

    root = copy("layers")
    df = pd.read_csv(root / "soil_layers.csv").drop(columns=["phi_deg"])
    df.to_csv(root / "soil_layers.csv", index=False)
    with pytest.raises(FieldDataError, match="missing column.*phi_deg"):
        field.load_layers(root)
    root = copy("key_points")
    df = pd.read_csv(root / "piles" / "key_points.csv")
    df.loc[3, "unit"] = "MN"
    df.to_csv(root / "piles" / "key_points.csv", index=False)
    with pytest.raises(FieldDataError, match="row 5, unit 'MN'"):
        field.load_key_points(root)
    root = copy("curves")
    curves = pd.read_csv(root / "piles" / "curves.csv")
    curves.loc[5, "depth_m"] = 0.1
    curves.to_csv(root / "piles" / "curves.csv", index=False)
    with pytest.raises(FieldDataError, match="not strictly increasing"):
        field.load_curves(root)
    with pytest.raises(FieldDataError, match="starts at 1.5 m"):
        field.validate_profile([{"key": "medium_sand", "top_m": 0, "bottom_m": 2},
                                {"key": "coarse_sand", "top_m": 1.5, "bottom_m": 4}])
    with pytest.raises(FieldDataError, match="nowhere: no such site folder"):
        field.load_setup(tmp_path / "nowhere")
    assert field.layer_key(3) == "medium_sand"
    with pytest.raises(ValueError, match="allowed"):
        field.layer_key("peat")
