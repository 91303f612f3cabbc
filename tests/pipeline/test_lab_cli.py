"""`jackdem lab` from the command line: outputs, keys and clear errors."""
import json

import pytest

from jackdem.pipeline.cli.main import main
from jackdem.pipeline.soils import read_parameter_file, soil_sample, table2_parameters


def test_biaxial_cli_writes_curves_summary_and_figure(tmp_path, capsys):
    out = tmp_path / "lab"
    rc = main(["lab", "biaxial", "--layer", "3", "--particles", "200", "--max-strain", "0.02",
               "--workers", "1", "--out", str(out), "--json", "--quasi-static"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    # the rate study's rate-independent constant rate
    assert summary["loading"]["rate"] == 0.01
    assert summary["loading"]["rate_reference_kPa"] is None
    for key in ("c_kPa", "phi_deg", "e50_MPa", "nu", "q_peak_kPa"):
        assert key in summary
    assert set(summary["q_peak_kPa"]) == {"50", "100", "200"}
    assert summary["parameter_source"].startswith("paper Table 2")
    assert summary["parameters"]["emod"] == pytest.approx(153.4e6)  # Table 2, 15.34×10⁴ kPa
    for name in ("biaxial.json", "biaxial.png", "biaxial_sigma3_50kPa.csv",
                 "biaxial_sigma3_100kPa.csv", "biaxial_sigma3_200kPa.csv"):
        assert (out / name).stat().st_size > 0


def test_oedometer_cli_reports_es(tmp_path, capsys):
    out = tmp_path / "oedo"
    rc = main(["lab", "oedometer", "--layer", "coarse_sand", "--particles", "200",
               "--out", str(out), "--json", "--density-scale", "2"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["loading"]["density_scale"] == 2.0
    assert summary["es_MPa"] > 0
    assert summary["curve"]["stress_kPa"] == [50.0, 100.0, 200.0, 400.0]
    assert (out / "oedometer.png").exists() and (out / "oedometer.csv").exists()


def test_parameter_file_overrides_table2(tmp_path):
    path = tmp_path / "p.json"
    path.write_text(json.dumps({"units": "SI", "layers": {"medium_sand": {"fric": 0.5}}}))
    table = read_parameter_file(path)
    assert table["medium_sand"] == {"fric": 0.5}
    sample = soil_sample("medium_sand", {**table2_parameters(3), **table["medium_sand"]})
    assert sample.material.fric == 0.5 and not sample.bonded
    assert soil_sample("silty_clay").bonded  # Sec. 4.1.2: linear contact bond for ④


@pytest.mark.parametrize("args, content, message", [
    (["--layer", "gravel"], None, "layer = 'gravel' is unknown"),
    (["--layer", "3"], "{not json", "not valid JSON"),
    (["--layer", "3"], json.dumps({"fric": "high"}), "fric = 'high' is out of range"),
    (["--layer", "3"], json.dumps({"emod": 153.4}), "emod = 153.4 is out of range"),
    (["--layer", "3"], json.dumps({"friction": 0.5}), "unknown parameter 'friction'"),
    (["--layer", "3"], json.dumps({"units": "kPa", "fric": 0.5}), "only 'SI'"),
    (["--layer", "3"], json.dumps({"layers": {"medium_sand": {"fric": 0.5}}}), None),
    (["--layer", "1"], json.dumps({"layers": {"medium_sand": {"fric": 0.5}}}),
     "no parameters for layer 'artificial_fill'"),
])
def test_lab_cli_errors_are_clear(tmp_path, capsys, args, content, message):
    argv = ["lab", "oedometer", *args, "--particles", "60", "--out", str(tmp_path / "o")]
    if content is not None:
        path = tmp_path / "params.json"
        path.write_text(content)
        argv += ["--params", str(path)]
    if message is None:  # a valid file: the run goes ahead
        assert main(argv) == 0
        return
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err
    assert "Traceback" not in err
