"""A site is a folder (issue 42): the shipped Xi'an site in the format, the example site,
the template, every bad input with one clear error, and no Xi'an key in library code."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from jackdem.pipeline import field, sites
from jackdem.pipeline.sitetemplate import write_template

ROOT = Path(__file__).resolve().parents[2]
XIAN_KEYS = ("artificial_fill", "filling_sand", "medium_sand", "silty_clay", "coarse_sand")


def test_the_shipped_xian_site_is_paper_table1_and_sec_2_3():
    site = sites.load_site(field.FIELD_DATA)
    assert site.layer_keys == XIAN_KEYS  # ① … ⑤, numbers 1-5 as aliases
    assert site.layer_key(3) == "medium_sand" and site.layer_key("4") == "silty_clay"
    assert site.condition_names == ("a", "b")
    assert site.pile.outer_diameter_m == 0.18 and site.pile.wall_thickness_m == 0.008
    assert site.pile.inner_diameter_m == pytest.approx(0.164)  # Sec. 2.3
    assert site.pile.scale == 1.0  # the presets are drawn for this pile
    a, b = site.conditions["a"], site.conditions["b"]
    assert [x["key"] for x in a.layers] == ["filling_sand", "medium_sand", "silty_clay",
                                            "coarse_sand"]
    assert a.expect.drop_layer == "medium_sand" and a.layer_top("medium_sand") == 2.0
    assert b.expect.jump_layer == "coarse_sand" and b.layer_top("coarse_sand") == 4.0
    assert [s[0] for s in a.expect.plug_stages] == ["growth", "stall", "growth", "stall"]
    assert site.layers["filling_sand"].c_kPa == 5 and site.layers["medium_sand"].c_kPa is None
    assert site.cite("layers") == "paper Table 1 (field_data/soil_layers.csv)"


def test_the_template_and_the_example_site_pass_the_check(tmp_path):
    folder = write_template(tmp_path / "mine")
    lines = sites.check_folder(folder)
    assert "is valid" in lines[0] and any("condition main" in line for line in lines)
    with pytest.raises(FileExistsError, match="not empty"):
        write_template(folder)
    example = sites.load_site(ROOT / "field_data" / "example_site")
    assert len(example.layers) == 3 and len(example.conditions) == 1
    assert example.pile.outer_diameter_m != 0.18
    assert not set(example.layer_keys) & set(XIAN_KEYS)


def test_a_site_without_records_reads_empty_tables(tmp_path):
    folder = write_template(tmp_path / "mine")
    assert field.load_curves(folder).empty and field.load_key_points(folder).empty
    assert not field.has_table2(folder)


def _site(tmp_path, toml_edit=None, csv_edit=None) -> Path:
    folder = write_template(tmp_path / "s")
    if toml_edit:
        text = (folder / "site.toml").read_text()
        old, new = toml_edit
        assert old in text
        (folder / "site.toml").write_text(text.replace(old, new, 1))
    if csv_edit:
        text = (folder / "soil_layers.csv").read_text()
        old, new = csv_edit
        assert old in text
        (folder / "soil_layers.csv").write_text(text.replace(old, new, 1))
    return folder


BAD_SITES = [
    # (what, toml edit, csv edit, the message must name ...)
    ("unknown layer in a profile", ('key = "loose_sand"', 'key = "lose_sand"'), None,
     r"site\.toml: conditions\.main\.layers\[1\]\.key: 'lose_sand' is not a layer"),
    ("overlapping depths", ("top_m = 0.6", "top_m = 0.5"), None,
     r"conditions\.main\.layers\[1\]\.top_m: 0\.5 m: the layer above ends at 0\.6 m"),
    ("gapped depths", ("top_m = 3.0", "top_m = 3.2"), None,
     r"layers\[2\]\.top_m: 3\.2 m: the layer above ends at 3 m"),
    ("negative thickness", ("bottom_m = 10.0", "bottom_m = 2.0"), None,
     r"layers\[2\]\.bottom_m: 2 m: allowed below its top_m 3 m"),
    ("unknown contact law", None, (",linear\n3", ",hertz\n3"),
     r"soil_layers\.csv: row 3, column 'contact_model': 'hertz' is not a contact law"),
    ("kPa where MPa is expected", None, ("27,15.0", "27,15000"),
     r"row 3, column 'es_MPa': 15000 is out of range: .*was it written in kPa\?"),
    ("Table 1 value out of range", None, ("16.5,8,16", "16.5,8,75"),
     r"row 2, column 'phi_deg': 75 is out of range"),
    ("unknown format version", ('format = "jackdem.site/1"', 'format = "jackdem.site/9"'),
     None, r"site\.toml: format: 'jackdem\.site/9' is not a known site format"),
    ("missing layer table file", ('layers = "soil_layers.csv"', 'layers = "table1.csv"'),
     None, r"files\.layers: 'table1\.csv': file not found"),
    ("a condition name that is no folder name", ("[conditions.main]", "[conditions.'a b']"),
     None, r"conditions\.a b: the name 'a b' becomes a folder name"),
    ("an expectation outside the profile", ('jump_at_top_of = "dense_sand"',
                                            'jump_at_top_of = "topsoil2"'), None,
     r"expect\.jump_at_top_of: 'topsoil2' is not a layer"),
    ("a pile wider than its wall allows", ("wall_thickness_m = 0.008",
                                           "wall_thickness_m = 0.2"), None,
     r"pile\.wall_thickness_m: 0\.2 m: an open-ended pile needs"),
]


@pytest.mark.parametrize("what,toml_edit,csv_edit,message", BAD_SITES,
                         ids=[b[0] for b in BAD_SITES])
def test_a_bad_site_folder_gets_one_clear_error(tmp_path, what, toml_edit, csv_edit,
                                                message):
    folder = _site(tmp_path, toml_edit, csv_edit)
    with pytest.raises(sites.SiteError, match=message):
        sites.load_site(folder)


def _with_records(tmp_path, rows: str) -> Path:
    folder = _site(tmp_path, ('# records = "piles/curves.csv"', 'records = "piles/curves.csv"'))
    (folder / "piles").mkdir()
    (folder / "piles" / "curves.csv").write_text(rows)
    return folder


def test_bad_records_are_refused_naming_file_and_column(tmp_path):
    head = "pile,condition,depth_m,total_kN,provenance\n"
    folder = _with_records(tmp_path / "1", head + "P1,main,0.2,5,reported\n"
                                                  "P1,main,0.1,9,reported\n")
    with pytest.raises(sites.SiteError, match=r"curves\.csv: pile P1: column 'depth_m' is "
                                              "not strictly increasing"):
        sites.load_site(folder)
    folder = _with_records(tmp_path / "2", "pile,condition,depth_m,provenance\n"
                                           "P1,main,0.2,reported\n")
    with pytest.raises(sites.SiteError, match=r"curves\.csv: missing column\(s\) "
                                              r"\['total_kN'\]"):
        sites.load_site(folder)
    folder = _with_records(tmp_path / "3", head + "P1,north,0.2,5,reported\n")
    with pytest.raises(sites.SiteError, match=r"column 'condition': \['north'\] are not "
                                              "conditions of the site"):
        sites.load_site(folder)


def test_use_site_switches_the_site_and_tells_the_workers(tmp_path, monkeypatch):
    monkeypatch.delenv(sites.SITE_ENV, raising=False)
    folder = write_template(tmp_path / "mine")
    with sites.using_site(folder) as site:
        assert field.layer_keys() == ("topsoil", "loose_sand", "dense_sand")
        assert field.condition_names() == ("main",)
        # a spawned worker reads the site from the environment
        import os
        assert os.environ[sites.SITE_ENV] == str(site.root)
        # per-layer effects take the site's layers
        from jackdem.pipeline.effects import EFFECTS
        assert [p.name for p in EFFECTS["layer_strength"].parameters] == list(
            field.layer_keys())
    assert field.layer_keys() == XIAN_KEYS
    assert sites.SITE_ENV not in __import__("os").environ


def test_a_jacking_config_checks_its_condition_against_its_site(tmp_path):
    from jackdem.pipeline.pile.jacking import JackingConfig, _config_dict

    folder = write_template(tmp_path / "mine")
    cfg = JackingConfig(condition="main", preset="test", site=str(folder))
    assert cfg.spec.width_m == pytest.approx(1.0 * 0.219 / 0.18)  # scaled by the pile
    with pytest.raises(ValueError, match="condition = 'a' is unknown: allowed main"):
        JackingConfig(condition="a", preset="test", site=str(folder))
    # the default site's record is the one before sites were folders (old runs resume)
    assert "site" not in _config_dict(JackingConfig(condition="a", preset="test").resolved(),
                                      tmp_path)
    assert _config_dict(cfg.resolved(), tmp_path / "run")["site"] == "../mine"


LIBRARY = ("dem", "calib", "pipeline")


def test_no_key_of_the_xian_site_appears_in_library_code():
    """The site is data: no layer key or condition set of Xi'an in library modules (the
    layout test of issue 42; field_data/ holds them)."""
    pattern = re.compile("|".join(XIAN_KEYS) + r"|\(\"a\", \"b\"\)|\{\"a\", \"b\"\}")
    found = []
    for package in LIBRARY:
        for path in sorted((ROOT / package).rglob("*")):
            if path.suffix not in (".py", ".j2") or "__pycache__" in path.parts:
                continue
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                if pattern.search(line):
                    found.append(f"{path.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not found, "\n".join(found)


def test_site_commands(tmp_path, capsys):
    from jackdem.pipeline.cli.main import main

    assert main(["site", "new", str(tmp_path / "x")]) == 0
    assert main(["site", "check", str(tmp_path / "x")]) == 0
    assert "is valid" in capsys.readouterr().out
    shutil.copy(tmp_path / "x" / "site.toml", tmp_path / "site.toml.bak")
    (tmp_path / "x" / "site.toml").write_text("format = 3\n")
    assert main(["site", "check", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "site.toml: format: 3 is not a known site format" in err
    assert main(["jack", "--site", str(tmp_path / "nowhere"), "--preset", "test"]) == 2
    assert "nowhere: no such site folder" in capsys.readouterr().err


def _run_example(example: Path, tmp_path, monkeypatch) -> Path:
    """`jackdem run --site EXAMPLE --preset test` with the example's shipped test-sized
    calibration reused (so the run jacks and reports)."""
    from jackdem.pipeline.cli.main import main

    out = tmp_path / "run"
    shutil.copytree(ROOT / "field_data" / "example_site" / "calibration", out / "calibration")
    monkeypatch.setenv("JACKDEM_CACHE", str(tmp_path / "cache"))
    monkeypatch.delenv(sites.SITE_ENV, raising=False)
    try:
        assert main(["-q", "run", "--site", str(example), "--preset", "test", "--seeds", "1",
                     "--workers", "2", "--out", str(out)]) == 0
    finally:
        sites.use_site(None)
    return out


@pytest.mark.slow
def test_the_example_site_runs_to_a_report_of_its_own(tmp_path, monkeypatch):
    """`jackdem run --site field_data/example_site --preset test` to a report that names the
    site's own layers and condition (README 'Your own site')."""
    example = ROOT / "field_data" / "example_site"
    out = _run_example(example, tmp_path, monkeypatch)
    run_json = json.loads((out / "jack" / "dunes-test-seed0" / "run.json").read_text())
    assert run_json["config"]["site"].endswith("example_site")
    assert [x["key"] for x in run_json["layers"]] == ["dune_sand", "stiff_clay"]
    assert run_json["geometric_factors"]["values"]["outer_m"] == pytest.approx(
        3.141592653589793 * 0.14 / 2)  # the site's 140 mm pipe, not the paper's
    report = (out / "report.md").read_text()
    assert "dune sand" in report and "stiff clay" in report and "dunes" in report
    assert not any(key.replace("_", " ") in report or key in report for key in XIAN_KEYS)


@pytest.mark.slow
def test_a_site_without_records_runs_and_says_there_is_nothing_to_compare(tmp_path,
                                                                          monkeypatch):
    example = tmp_path / "site"
    shutil.copytree(ROOT / "field_data" / "example_site", example)
    toml = (example / "site.toml").read_text()
    (example / "site.toml").write_text(toml.replace('records = "piles/curves.csv"', ""))
    shutil.rmtree(example / "piles")
    out = _run_example(example, tmp_path, monkeypatch)
    report = (out / "report.md").read_text()
    assert "no field records of condition dunes: there is nothing to compare against" in report
    html = (out / "report.html").read_text()
    assert "field piles: none (nothing to compare against)" in html


def test_a_pile_runs_inputs_are_parsed_once(tmp_path, monkeypatch):
    """Parse once (issue 42): a pile run's set-up asks for the parameter file 2 + L + 3
    times and for the layer table per layer; each file is parsed once per version."""
    from jackdem.pipeline import soils, tables
    from jackdem.pipeline.pile.jacking import JackingConfig
    from jackdem.pipeline.pile.site import profile_in_container, site_materials

    params = tmp_path / "table2.json"
    shutil.copy(field.FIELD_DATA / "calibration" / "table2.json", params)
    site = tmp_path / "site"
    write_template(site)
    counts = {"json": 0, "csv": 0}
    real_json, real_csv = soils.read_json_object, tables.pd.read_csv

    def json_counted(*a, **k):
        counts["json"] += 1
        return real_json(*a, **k)

    def csv_counted(*a, **k):
        counts["csv"] += 1
        return real_csv(*a, **k)

    monkeypatch.setattr(soils, "read_json_object", json_counted)
    monkeypatch.setattr(tables.pd, "read_csv", csv_counted)
    cfg = JackingConfig(condition="a", preset="test", params_file=str(params)).resolved()
    layers = profile_in_container("a", cfg.spec.depth_m, cfg.effects)
    site_materials(layers, cfg.params_file, effects=cfg.effects)
    soils.read_pile_friction(cfg.params_file)
    soils.parameter_digest(cfg.params_file)
    assert counts["json"] == 1
    counts["csv"] = 0
    with sites.using_site(site):
        for key in field.layer_keys():
            field.load_layers()
            sites.current_site().layers[key]
    assert counts["csv"] == 1  # the template's layer table, once


def test_a_layers_contact_law_comes_from_its_site_and_its_effects():
    """The law is declared, not inferred in the engine: the site's contact model, and
    rolling resistance where the effect or a --rolling calibration asks for it."""
    from jackdem.calib.specimen import lab_materials
    from jackdem.pipeline.calibration.layers import LayerCalibration
    from jackdem.pipeline.effects import apply_lab
    from jackdem.pipeline.soils import soil_sample

    assert soil_sample("filling_sand").law == "linearcbond"  # Sec. 4.1.2
    assert soil_sample("medium_sand").law == "linear"
    sample, _ = apply_lab(soil_sample("medium_sand"), __import__(
        "jackdem.calib.biaxial", fromlist=["QUASI_STATIC"]).QUASI_STATIC,
        {"rolling_resistance": {"rr_fric": 0.2}})
    assert sample.law == "rrlinear" and lab_materials(sample).laws == ["rrlinear", "linear"]
    rolling = LayerCalibration(layer="medium_sand", rolling=True).evaluator().sample
    assert rolling.law == "rrlinear"
    assert lab_materials(rolling.with_params(rr_fric=0.3)).pair_law(0, 1) == "linear"
    with pytest.raises(ValueError, match="rolling is not set"):
        soil_sample("medium_sand").with_params(rr_fric=0.3)


def test_a_site_may_give_the_models_speed_and_density_scale(tmp_path):
    from jackdem.pipeline.pile.jacking import JackingConfig

    folder = _site(tmp_path, ("recording_interval_m = 0.2", "recording_interval_m = 0.2\n"
                              "model_speed_m_per_s = 0.01\nmodel_density_scale = 25"))
    cfg = JackingConfig(condition="main", preset="test", site=str(folder)).resolved()
    assert cfg.speed == 0.01 and cfg.density_scale == 25
    bad = _site(tmp_path / "b", ("recording_interval_m = 0.2",
                                 "recording_interval_m = 0.2\nmodel_density_scale = 0.5"))
    with pytest.raises(sites.SiteError, match=r"pile\.model_density_scale: 0\.5 is out of "
                                              "range"):
        sites.load_site(bad)


def test_a_synthetic_records_sidecar_names_its_parameters_relative_to_itself(tmp_path):
    import pandas as pd

    from jackdem.pipeline.discrepancy.synth import write_synth

    params = tmp_path / "cal" / "table2.json"
    params.parent.mkdir()
    params.write_text("{}")
    (tmp_path / "piles").mkdir()
    write_synth(tmp_path / "piles" / "curves.csv", pd.DataFrame({"x": [1]}),
                {"parameters": str(params)})
    meta = json.loads((tmp_path / "piles" / "curves.json").read_text())
    assert meta["parameters"] == "../cal/table2.json"
    # the example site's records were made that way
    shipped = json.loads((ROOT / "field_data" / "example_site" / "piles" /
                          "curves.json").read_text())
    assert not Path(shipped["parameters"]).is_absolute()
