"""The persistence kit: durable atomic writes with ordinary file modes, and one
JSON-lines journal whose recovery loses nothing whole."""
import json
import os
import stat

import numpy as np
import pytest

from jackdem.calib.calibrate import History
from jackdem.dem.kit.atomic import atomic_open
from jackdem.dem.kit.journal import Journal, JournalWarning
from jackdem.dem.kit.jsonsafe import json_ready
from jackdem.pipeline.io import write_csv, write_json


@pytest.fixture
def umask_022():
    old = os.umask(0o022)
    yield
    os.umask(old)


def test_outputs_get_the_mode_the_umask_gives(tmp_path, umask_022):
    """mkstemp's private 0600 made every report and CSV unreadable to other users."""
    import pandas as pd

    paths = [write_json(tmp_path / "a.json", {"x": 1}),
             write_csv(tmp_path / "b.csv", pd.DataFrame({"x": [1]}))]
    with atomic_open(tmp_path / "c.npz", "wb") as fh:
        fh.write(b"x")
    paths.append(tmp_path / "c.npz")
    for path in paths:
        assert stat.S_IMODE(path.stat().st_mode) == 0o644, path
    os.umask(0o077)
    assert stat.S_IMODE(write_json(tmp_path / "d.json", {}).stat().st_mode) == 0o600


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = write_json(tmp_path / "a.json", {"old": True})
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as fh:
            fh.write("{half")
            raise RuntimeError("killed")
    assert json.loads(target.read_text()) == {"old": True}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


def _header(**extra) -> dict:
    return {"type": "header", "config": {}, **extra}


def _evaluation(index, **extra) -> dict:
    """A history record with every field its kind needs (calib.calibrate.RECORD_FIELDS)."""
    return {"type": "evaluation", "index": index, "point": {}, "seed": 0, "particles": 150,
            "outputs": {}, **extra}


def _torn(path, records, tail):
    path.write_text("".join(json.dumps(r) + "\n" for r in records) + tail)


@pytest.mark.parametrize("make", [
    lambda p: History(p),
    lambda p: Journal(p, is_record=lambda r: "key" in r),
])
def test_a_torn_last_line_loses_nothing_whole_and_the_next_record_survives(tmp_path, make):
    path = tmp_path / "h.jsonl"
    whole = [_header(key="0"), _evaluation(1, key="1")]
    _torn(path, whole, '{"type": "evaluation", "ke')  # killed in the middle of a write
    journal = make(path)
    assert journal.load() == whole
    journal.append(_evaluation(2, key="2"))
    again = make(path)
    assert [r["key"] for r in again.load()] == ["0", "1", "2"]
    assert path.read_text().count("\n") == 3  # the fragment is gone, each record on a line


def test_the_evaluation_store_keeps_the_run_after_a_torn_line(tmp_path):
    """It used to glue the next record onto the fragment and lose it at the next load."""
    from jackdem.pipeline.discrepancy.store import EvaluationStore

    path = tmp_path / "evaluations.jsonl"
    store = EvaluationStore(path, {"model": "m"})
    store.put({}, {"y": np.arange(3.0)}, 1.0)
    with open(path, "a") as fh:
        fh.write('{"key": "abc", "y": {"y": [1.0, ')  # a kill mid-line
    store = EvaluationStore(path, {"model": "m"})
    store.put({"rolling_resistance": {"rr_fric": 0.2}}, {"y": np.ones(3)}, 2.0)
    again = EvaluationStore(path, {"model": "m"})
    assert len(again.items) == 2
    assert again.get({"rolling_resistance": {"rr_fric": 0.2}})["y"].tolist() == [1, 1, 1]


def test_a_whole_last_record_without_its_newline_is_kept(tmp_path):
    path = tmp_path / "h.jsonl"
    path.write_text(json.dumps(_header()) + "\n" + json.dumps(_evaluation(0)))
    history = History(path)
    assert len(history.load()) == 2
    history.append(_evaluation(1))
    assert [r.get("index") for r in History(path).load()] == [None, 0, 1]


def test_a_bad_line_in_the_middle_is_kept_aside_and_nothing_after_it_lost(tmp_path):
    path = tmp_path / "h.jsonl"
    records = [_header()] + [_evaluation(k) for k in range(6)]
    lines = [json.dumps(r) for r in records]
    lines.insert(3, "garbage }{")
    lines.insert(5, "[1, 2]")  # parses, but is not a record
    path.write_text("\n".join(lines) + "\n")
    history = History(path)
    with pytest.warns(JournalWarning, match=r"line\(s\) 4, 6"):
        assert history.load() == records
    assert history.rejected == [4, 6]
    assert "garbage }{" in (tmp_path / "h.jsonl.rejected").read_text()
    assert History(path).load() == records  # reported once: the journal is clean now


def test_json_ready_gives_strict_json():
    value = {"a": np.float64("nan"), "b": (np.int64(2), np.bool_(True)), "c": np.ones(2),
             "d": float("inf")}
    assert json.dumps(json_ready(value), allow_nan=False) == \
        '{"a": null, "b": [2, true], "c": [1.0, 1.0], "d": null}'
