"""Outputs and shipped files carry no path of the machine that made them, and say where
they came from (command, versions, commit, machine)."""
import json
import os
from pathlib import Path

from jackdem.dem.kit.provenance import RESULT_LIBRARIES, portable_command, portable_path, provenance

ROOT = Path(__file__).resolve().parent.parent


def _strings(value, skip=frozenset()):
    if isinstance(value, dict):
        for k, v in value.items():
            if k not in skip:
                yield from _strings(v, skip)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v, skip)
    elif isinstance(value, str):
        yield value


def _absolute_words(text: str) -> list[str]:
    return [w for w in text.replace("=", " ").split() if os.path.isabs(w) and w.count("/") > 1]


def test_shipped_json_holds_no_absolute_path():
    """field_data/ and tests/data are read on other machines: a recorded absolute path
    (of a temporary folder or a checkout) breaks there or means nothing."""
    found = []
    for root in (ROOT / "field_data", ROOT / "tests" / "data"):
        for path in root.rglob("*.json"):
            for text in _strings(json.loads(path.read_text())):
                found += [f"{path.relative_to(ROOT)}: {w}" for w in _absolute_words(text)]
    assert found == []


def _climbing_words(text: str, folder: Path) -> list[str]:
    """Relative paths that climb from the file's folder to nothing in the project: a path
    of the machine that made the file, written relatively."""
    words = [w for w in text.replace("=", " ").split() if w.startswith("../")]
    return [w for w in words if not ((folder / w).exists()
                                     and (folder / w).resolve().is_relative_to(ROOT))]


def test_shipped_records_climb_out_of_no_project():
    found = []
    for root in (ROOT / "field_data", ROOT / "tests" / "data", ROOT / "benchmarks" / "results"):
        for path in [*root.rglob("*.json"), *root.rglob("*.jsonl")]:
            lines = path.read_text().splitlines() if path.suffix == ".jsonl" else [
                path.read_text()]
            for line in lines:
                try:
                    doc = json.loads(line)
                except json.JSONDecodeError:
                    continue
                # a recorded command says how it was typed, in the folder it was typed in
                # (not a path to read back); every other path must lead somewhere here
                found += [f"{path.relative_to(ROOT)}: {w}" for text in _strings(doc, skip={"command"})
                          for w in _climbing_words(text, path.parent)]
    assert found == []


def test_a_shipped_prior_is_named_from_the_project_outside_it(tmp_path):
    from jackdem.pipeline.calibration.layers import history_label
    from jackdem.pipeline.field import FIELD_DATA
    shipped = FIELD_DATA / "calibration" / "history_coarse_sand.jsonl"
    assert history_label(shipped, tmp_path / "cal") == "field_data/calibration/" \
        "history_coarse_sand.jsonl"
    assert history_label(shipped, FIELD_DATA / "example_site" / "calibration") == \
        "../../calibration/history_coarse_sand.jsonl"
    assert history_label(tmp_path / "h.jsonl", tmp_path / "cal") == "../h.jsonl"


def test_the_recorded_command_names_no_path_of_this_machine(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["/opt/venv/bin/jackdem", "run", "--out", str(tmp_path / "run"),
            f"--params={tmp_path / 'p.json'}", "--preset", "test"]
    assert portable_command(argv) == "jackdem run --out run --params=p.json --preset test"
    assert portable_path(tmp_path / "a" / "b.json", tmp_path / "c") == "../a/b.json"


def test_provenance_records_every_result_bearing_library():
    stamp = provenance(["jackdem", "bench"])
    assert stamp["command"] == "jackdem bench" and stamp["machine"]
    assert set(RESULT_LIBRARIES) <= set(stamp["versions"])
    assert stamp["versions"]["numpy"] and stamp["versions"]["scikit-optimize"]
    assert "commit" in stamp  # None outside a git checkout
