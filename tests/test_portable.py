"""Outputs and shipped files carry no path of the machine that made them, and say where
they came from (command, versions, commit, machine)."""
import json
import os
from pathlib import Path

from jackdem.dem.kit.provenance import RESULT_LIBRARIES, portable_command, portable_path, provenance

ROOT = Path(__file__).resolve().parent.parent


def _strings(value):
    if isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, list):
        for v in value:
            yield from _strings(v)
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
