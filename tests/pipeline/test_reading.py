"""Every error names what it read, and no damaged input passes in silence (issue 46)."""
import io
import json
import logging
import shutil
import warnings
from pathlib import Path

import pandas as pd
import pytest

from jackdem.dem.kit.read import InputFileError, read_csv, read_json, read_npz, read_toml

DATA = Path(__file__).parents[1] / "data"
RUN = DATA / "run_test_preset"


def test_json_errors_name_the_file_the_line_and_what_was_expected(tmp_path):
    f = tmp_path / "run.json"
    f.write_bytes(b"{\x8a}")
    with pytest.raises(InputFileError, match=r"run\.json: not UTF-8 text \(byte 0x8a on line 1\)"):
        read_json(f, "a run record")
    f.write_text('{"a": 1,\n}')
    with pytest.raises(InputFileError, match=r"run\.json: line 2, column 1: not valid JSON"):
        read_json(f, "a run record")
    f.write_text("[1, 2]")
    with pytest.raises(InputFileError, match="top level is a JSON list, expected a JSON object"):
        read_json(f, "a run record")
    f.write_text("  \n")
    with pytest.raises(InputFileError, match="run.json: empty; expected a run record"):
        read_json(f, "a run record")
    with pytest.raises(InputFileError, match="nope.json: a run record not found"):
        read_json(tmp_path / "nope.json", "a run record")


def test_csv_toml_and_npz_errors_name_the_file(tmp_path):
    f = tmp_path / "jacking.csv"
    f.write_text("")
    with pytest.raises(InputFileError, match=r"jacking\.csv: empty \(no header line\)"):
        read_csv(f)
    f.write_text("depth_m,total_kN\n0.1,2\n0.2,abc\n")
    with pytest.raises(InputFileError, match=r"jacking\.csv: line 3, column 'total_kN': 'abc' is "
                                             "not a number"):
        read_csv(f, numeric=("depth_m", "total_kN"))
    with pytest.raises(InputFileError, match=r"column\(s\) tip_kN missing"):
        read_csv(f, required=("tip_kN",))
    t = tmp_path / "site.toml"
    t.write_text("format = [")
    with pytest.raises(InputFileError, match="site.toml: not valid TOML"):
        read_toml(t)
    z = tmp_path / "state.npz"
    z.write_bytes(b"PK garbage")
    with pytest.raises(InputFileError, match="state.npz: not a readable NPZ archive"):
        read_npz(z)


def _damaged_run(tmp_path, name, text=None, raw=None):
    run = tmp_path / "run"
    shutil.copytree(RUN / "jack" / "a-test-seed0", run)
    target = run / name
    if raw is not None:
        target.write_bytes(raw)
    else:
        target.write_text(text)
    return run


@pytest.mark.parametrize("name, content, expected", [
    ("run.json", b"\x00\x8a\x01", r"run\.json: not UTF-8 text"),
    ("run.json", b'{"rows": 3,\n', r"run\.json: line 2, column 1: not valid JSON"),
    ("jacking.csv", b"", r"jacking\.csv: empty"),
    ("jacking.csv", b"depth_m,total_kN\n0.1,abc\n", r"jacking\.csv: line 2, column 'total_kN'"),
])
def test_compare_on_a_damaged_run_folder_names_the_file(tmp_path, name, content, expected):
    from jackdem.pipeline.report.compare import load_run
    run = _damaged_run(tmp_path, name, raw=content)
    with pytest.raises(ValueError, match=expected):
        load_run(run)


def test_nan_rows_are_dropped_with_a_warning_that_names_them(tmp_path, caplog):
    from jackdem.pipeline.report.compare import load_run
    run = tmp_path / "run"
    shutil.copytree(RUN / "jack" / "a-test-seed0", run)
    frame = pd.read_csv(run / "jacking.csv")
    n = len(frame)
    frame.loc[[2, 5], "total_kN"] = float("nan")
    frame.to_csv(run / "jacking.csv", index=False)
    with caplog.at_level(logging.WARNING, logger="jackdem"):
        loaded, _ = load_run(run)
    assert len(loaded) == n - 2
    assert "2 of" in caplog.text and "line(s) 4, 7" in caplog.text and "jacking.csv" in caplog.text


def test_a_config_with_a_wrongly_typed_key_names_the_file_and_the_key(tmp_path):
    from jackdem.pipeline.pile.jacking import JackingConfig
    f = tmp_path / "cfg.json"
    f.write_text(json.dumps({"condition": "a", "preset": "test", "seed": "zero"}))
    with pytest.raises(ValueError, match=r"cfg\.json: JackingConfig\.seed = 'zero'"):
        JackingConfig.from_file(f)
    f.write_text(json.dumps({"condition": "a", "preset": "test", "layer_radii": 5}))
    with pytest.raises(ValueError, match=r"cfg\.json: layer_radii = 5: expected a list"):
        JackingConfig.from_file(f)
    f.write_text(json.dumps({"condition": "a", "preset": "test", "speed": "fast"}))
    with pytest.raises(ValueError, match=r"JackingConfig\.speed = 'fast': expected a number"):
        JackingConfig.from_file(f)


def test_the_atomic_writer_names_the_file_asked_for(tmp_path, monkeypatch):
    import tempfile

    from jackdem.pipeline.io import write_csv

    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied", str(tmp_path / "x.csvwf0ogl2c.tmp"))
    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(OSError) as info:
        write_csv(tmp_path / "x.csv", pd.DataFrame({"a": [1]}))
    assert f"{tmp_path / 'x.csv'}: cannot write it" in str(info.value)
    assert ".tmp" not in str(info.value)


def test_a_warning_prints_as_one_line_in_the_log_format():
    from jackdem.dem.kit.journal import JournalWarning
    from jackdem.dem.kit.log import NORMAL, configure
    stream = io.StringIO()
    saved = warnings.showwarning
    try:
        configure(NORMAL, stream=stream)
        warnings.warn("h.jsonl: line(s) 3 are not records;\nkept aside", JournalWarning)
    finally:
        configure(NORMAL)
        warnings.showwarning = saved  # after configure, which installs the one-line form
    assert stream.getvalue() == ("warning (JournalWarning): h.jsonl: line(s) 3 are not records; "
                                 "kept aside\n")


def test_a_report_says_which_unfinished_runs_it_left_out(tmp_path, caplog):
    from jackdem.pipeline.report.render import build_report
    out = tmp_path / "run"
    for part in ("calibration", "jack"):
        shutil.copytree(RUN / part, out / part)
    killed = out / "jack" / "a-test-seed7"
    (killed / "checkpoint").mkdir(parents=True)
    (killed / "checkpoint" / "progress.json").write_text(json.dumps({"rows": [[0.42, 1.0]]}))
    with caplog.at_level(logging.WARNING, logger="jackdem"):
        build_report(out)
    assert "a-test-seed7: an unfinished pile run" in caplog.text
    html = (out / "report.html").read_text()
    assert "Unfinished pile runs left out" in html and "jack/a-test-seed7" in html
    assert "0.42 m" in html
    assert "jack/a-test-seed7" in (out / "report.md").read_text()


def test_emod_written_in_kpa_in_an_si_file_is_caught(tmp_path):
    from jackdem.pipeline.soils import ParameterFileError, layer_parameters
    f = tmp_path / "p.json"
    f.write_text(json.dumps({"units": "SI", "layers": {"coarse_sand": {
        "fric": 2.21, "kratio": 3.16, "emod": 201800}}}))
    with pytest.raises(ParameterFileError, match=r"emod = 201800 Pa .* written in kPa\? 201800 kPa"):
        layer_parameters("coarse_sand", f)


def test_a_negative_seed_is_refused_by_its_option(capsys):
    from jackdem.pipeline.cli.main import main
    with pytest.raises(SystemExit):
        main(["jack", "--seed", "-1"])
    assert "argument --seed: must be >= 0" in capsys.readouterr().err
