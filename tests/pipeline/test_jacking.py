"""Pile jacking on the `test` preset: what a broken run would get wrong.

Resistance grows with depth, the measured parts add up to the pile's whole-body force,
the plug stays inside the pile, a frictionless pile has no shaft friction, and a resumed
run reproduces the uninterrupted one row for row.
"""
import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from jackdem.pipeline.pile.jacking import CSV_COLUMNS, JackingConfig, run_jacking
from jackdem.pipeline.pile.geometry import PileGeometry
from jackdem.pipeline.pile.site import PRESETS


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def full_run(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("jack_a")
    cfg = JackingConfig(condition="a", preset="test", depth=0.8, snapshot_depths=(0.4,))
    meta = run_jacking(cfg, out, cache_dir=cache, progress=False, vtk=True)
    return out, meta, pd.read_csv(out / "jacking.csv")


def test_outputs_and_metadata(full_run):
    out, meta, frame = full_run
    assert list(frame.columns) == CSV_COLUMNS
    assert len(frame) == 40 and frame["depth_m"].iloc[-1] == pytest.approx(0.8)
    assert np.allclose(np.diff(frame["depth_m"]), 0.02)
    for name in ("run.json", "resistance.png", "plug.png", "snapshot_0.4m.png"):
        assert (out / name).stat().st_size > 0
    saved = json.loads((out / "run.json").read_text())
    assert saved["complete"] and saved["config"]["seed"] == 0
    assert saved["speed_m_s"] == PRESETS["test"].speed
    assert set(saved["geometric_factors"]["formulas"]) >= {"outer_kN", "inner_kN", "tip_kN"}
    assert "numba" in saved["versions"] and saved["timings_s"]["jacking"] > 0
    assert saved["site"]["bonds"] > 0  # filling sand is a linear contact bond layer


def test_vtk_snapshots_hold_every_disc_and_the_pile(full_run):
    import xml.etree.ElementTree as ET

    import meshio

    out, meta, _ = full_run
    assert "vtk/series.pvd" in meta["outputs"]
    sets = list(ET.parse(out / "vtk" / "series.pvd").getroot().iter("DataSet"))
    assert [(d.get("timestep"), d.get("file")) for d in sets] == [
        ("0.4", "tip_00.40m_discs.vtu"), ("0.4", "tip_00.40m_walls.vtu")]
    discs = meshio.read(out / "vtk" / "tip_00.40m_discs.vtu")
    assert len(discs.points) == meta["particles"]
    layers = discs.point_data["layer"]
    assert set(np.unique(layers)) <= set(range(len(meta["layers"])))
    walls = meshio.read(out / "vtk" / "tip_00.40m_walls.vtu")
    assert len(walls.cells[0].data) >= 6 + 3  # the pile's six faces and the container


def test_resistance_rises_with_depth(full_run):
    _, _, frame = full_run
    slope = np.polyfit(frame["depth_m"], frame["total_kN"], 1)[0]
    assert slope > 0
    third = len(frame) // 3
    assert frame["total_kN"].iloc[-third:].mean() > 1.5 * frame["total_kN"].iloc[:third].mean()


def test_parts_add_up_to_the_pile_force(full_run):
    _, _, frame = full_run
    parts = frame[["outer_2d_kN_per_m", "inner_2d_kN_per_m", "tip_2d_kN_per_m"]].sum(axis=1)
    total = frame["total_2d_kN_per_m"]
    assert np.all(np.abs(parts - total) <= 0.01 * np.abs(total) + 1e-9)
    # kN columns: each part mapped with its own factor, total their sum (pipeline.pile)
    f = PileGeometry().factors()
    assert np.allclose(frame["outer_kN"], frame["outer_2d_kN_per_m"] * f["outer_m"])
    assert np.allclose(frame["tip_kN"], frame["tip_2d_kN_per_m"] * f["tip_m"])
    assert np.allclose(frame["total_kN"],
                       frame[["outer_kN", "inner_kN", "tip_kN"]].sum(axis=1))


def test_plug_length_stays_inside_the_pile(full_run):
    _, meta, frame = full_run
    grain = 2 * PRESETS["test"].rmax  # a surface of discs is defined to within a grain
    assert np.all(frame["plug_length_m"] >= 0)
    assert np.all(frame["plug_length_m"] <= frame["depth_m"] + grain)
    assert np.allclose(frame["plr"], frame["plug_length_m"] / frame["depth_m"])
    ifr = np.diff(np.concatenate([[0.0], frame["plug_length_m"]])) / 0.02
    assert np.allclose(frame["ifr"], ifr)


def test_frictionless_pile_has_no_shaft_friction(tmp_path, cache):
    cfg = JackingConfig(condition="a", preset="test", depth=0.3, pile_fric=0.0,
                        snapshot_depths=())
    run_jacking(cfg, tmp_path, cache_dir=cache, progress=False)
    frame = pd.read_csv(tmp_path / "jacking.csv")
    scale = frame["tip_kN"].abs().max()
    assert scale > 1.0  # the tip still pushes soil
    assert frame["outer_kN"].abs().max() < 1e-6 * scale
    assert frame["inner_kN"].abs().max() < 1e-6 * scale


def test_resume_reproduces_the_same_rows(tmp_path, cache):
    cfg = JackingConfig(condition="b", preset="test", depth=0.3, snapshot_depths=(),
                        checkpoint_m=0.1)
    whole = tmp_path / "whole"
    run_jacking(cfg, whole, cache_dir=cache, progress=False)
    parts = tmp_path / "parts"
    first = run_jacking(cfg, parts, cache_dir=cache, progress=False, stop_after_rows=7)
    assert not first["complete"] and first["rows"] == 7
    second = run_jacking(cfg, parts, resume=True, cache_dir=cache, progress=False)
    assert second["complete"] and second["resumed_from_row"] == 7
    a = pd.read_csv(whole / "jacking.csv")
    b = pd.read_csv(parts / "jacking.csv")
    pd.testing.assert_frame_equal(a, b)
    with pytest.raises(ValueError, match="different configuration"):
        run_jacking(JackingConfig(condition="b", preset="test", depth=0.3, speed=0.05,
                                  snapshot_depths=(), checkpoint_m=0.1), parts, resume=True,
                    cache_dir=cache, progress=False)


def test_a_checkpoint_of_another_preset_definition_is_not_resumed(tmp_path, cache):
    """Same config, but the preset was redefined since (as `quick` became zoned): the
    resume is refused, and `jackdem run`'s task starts afresh instead."""
    from jackdem.pipeline.pile.jacking import checkpoint_matches
    from jackdem.pipeline.run import jack_task

    cfg = JackingConfig(condition="b", preset="test", depth=0.1, snapshot_depths=(),
                        checkpoint_m=0.04)
    out = tmp_path / "run"
    run_jacking(cfg, out, cache_dir=cache, progress=False, stop_after_rows=2)
    progress = out / "checkpoint" / "progress.json"
    state = json.loads(progress.read_text())
    assert checkpoint_matches(state, cfg, out)
    state["preset"]["rmax"] = 2 * state["preset"]["rmax"]  # the name stays, contents not
    progress.write_text(json.dumps(state))
    assert not checkpoint_matches(state, cfg, out)
    with pytest.raises(ValueError, match="another definition of preset 'test'"):
        run_jacking(cfg, out, resume=True, cache_dir=cache, progress=False)
    meta = jack_task(cfg, str(out), str(cache))  # a JackingConfig crosses the executor
    assert meta["complete"] and meta["resumed_from_row"] is None


def test_bad_jacking_input_is_named():
    with pytest.raises(ValueError, match="condition"):
        JackingConfig(condition="c")
    with pytest.raises(ValueError, match="preset"):
        JackingConfig(preset="huge")
    with pytest.raises(ValueError, match="depth"):
        JackingConfig(preset="test", depth=5.0)
    with pytest.raises(ValueError, match="pile_fric"):
        JackingConfig(pile_fric=-0.1)
    with pytest.raises(ValueError, match="not found"):
        JackingConfig(params_file="/no/such/file.json")


def test_layer_radii_give_each_layer_its_own_sizes(tmp_path):
    from jackdem.pipeline.pile.site import build_site
    spec = PRESETS["test"].with_layer_radii([("filling_sand", 0.02, 0.03)])
    site = build_site("a", spec, seed=1, cache_dir=tmp_path)
    r = site.sim.particles.radius
    assert r.min() >= 0.02 * 0.97 and r.max() <= 0.03 * 1.03  # scaled to the porosity only
    assert site.info["from_cache"] is False
    again = build_site("a", spec, seed=1, cache_dir=tmp_path)
    assert again.info["from_cache"] is True
    assert np.array_equal(again.sim.particles.pos, site.sim.particles.pos)
    with pytest.raises(ValueError, match="rmin"):
        PRESETS["test"].with_layer_radii([("filling_sand", 0.03, 0.02)])


def test_a_run_can_be_repeated_from_its_run_json(full_run, tmp_path):
    out, meta, frame = full_run
    cfg = JackingConfig.from_file(out / "run.json")
    assert cfg.condition == "a" and cfg.depth == pytest.approx(0.8)
    assert cfg == JackingConfig(condition="a", preset="test", depth=0.8,
                                snapshot_depths=(0.4,)).resolved()
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"condition": "a", "speeed": 0.1}))
    with pytest.raises(ValueError, match="unknown config field"):
        JackingConfig.from_file(bad)


def test_a_finished_run_is_reused_only_for_the_same_config_and_preset_contents(
        tmp_path, monkeypatch):
    """`jackdem run` and the discrepancy workflow's pile runs reuse a finished run; a run
    of another effect set or of an older definition of the preset (as `quick` became
    zoned) is made afresh."""
    from jackdem.pipeline.pile import jacking as jacking

    cfg = JackingConfig(condition="a", preset="test", seed=3, snapshot_depths=())
    done = {"complete": True, "config": jacking._config_dict(cfg.resolved(), tmp_path),
            "preset": cfg.preset_record(), "mark": "finished", "rows": 2}
    (tmp_path / "run.json").write_text(json.dumps(done))
    (tmp_path / "jacking.csv").write_text("depth_m,total_kN\n0.02,1\n0.04,2\n")
    calls = []
    monkeypatch.setattr(jacking, "run_jacking",
                        lambda config, out, resume=False, **kw: calls.append(
                            (config, resume)) or {"mark": "new"})
    assert jacking.run_or_reuse(cfg, tmp_path)["mark"] == "finished" and calls == []
    other = JackingConfig(condition="a", preset="test", seed=3, snapshot_depths=(),
                          effects={"shaft_factor_3d": {"factor": 2.0}})
    assert jacking.run_or_reuse(other, tmp_path)["mark"] == "new"
    done["preset"]["rmax"] *= 2  # same name, other contents
    (tmp_path / "run.json").write_text(json.dumps(done))
    assert jacking.run_or_reuse(cfg, tmp_path)["mark"] == "new"
    assert [resume for _, resume in calls] == [False, False]  # no checkpoint to resume
    done["preset"]["rmax"] /= 2
    (tmp_path / "run.json").write_text(json.dumps(done))
    (tmp_path / "jacking.csv").write_text("depth_m,total_kN\n0.02,1\n")  # cut short
    assert jacking.run_or_reuse(cfg, tmp_path)["mark"] == "new"  # not a finished run


def test_a_run_records_its_parameter_file_relative_to_itself(tmp_path, cache, full_run):
    """run.json names the parameter file relative to the run folder and holds no path of
    this machine, so a copied or cloned run still finds and matches its parameters (the
    shipped test data are read on other machines)."""
    from jackdem.pipeline.field import layer_keys
    from jackdem.pipeline.pile.jacking import finished_meta

    made = tmp_path / "made"
    params = made / "calibration" / "table2.json"
    params.parent.mkdir(parents=True)
    params.write_text(json.dumps({"units": "SI", "layers": {k: {} for k in layer_keys()}}))
    cfg = JackingConfig(condition="a", preset="test", depth=0.06, snapshot_depths=(),
                        params_file=str(params))
    meta = run_jacking(cfg, made / "jack" / "a", cache_dir=cache, progress=False)
    # paper values from a file settle like paper values: the cache key holds the
    # parameters, not the file's name
    assert meta["site"]["from_cache"]
    text = (made / "jack" / "a" / "run.json").read_text()
    assert str(tmp_path) not in text and str(Path.cwd()) not in text
    assert json.loads(text)["config"]["params_file"] == "../../calibration/table2.json"
    elsewhere = tmp_path / "elsewhere"
    shutil.copytree(made, elsewhere)
    shutil.rmtree(made)
    again = JackingConfig.from_file(elsewhere / "jack" / "a" / "run.json")
    assert Path(again.params_file).resolve() == (elsewhere / "calibration" /
                                                  "table2.json").resolve()
    assert finished_meta(elsewhere / "jack" / "a", again) is not None


def test_section_joints_stop_the_pile_and_a_resumed_run_pauses_once(tmp_path, cache,
                                                                     monkeypatch):
    """section_joints: the pile stands at every section joint (sections shortened to
    0.1 m here, so the 0.3 m push meets two), keeps its row depths, relaxes while it
    stands, and a run interrupted between the joints resumes to the same rows."""
    import shutil

    from jackdem.pipeline.field import FIELD_DATA

    # the Xi'an site with 0.1 m sections: a site is data
    site = tmp_path / "site"
    shutil.copytree(FIELD_DATA, site, ignore=shutil.ignore_patterns("diagnosis"))
    toml = (site / "site.toml").read_text()
    assert "section_length_m = 2.0" in toml
    (site / "site.toml").write_text(toml.replace("section_length_m = 2.0",
                                                 "section_length_m = 0.1"))
    cfg = JackingConfig(condition="b", preset="test", depth=0.3, snapshot_depths=(),
                        checkpoint_m=0.1, effects={"section_joints": {"pause_s": 0.3}},
                        site=str(site))
    whole = tmp_path / "whole"
    meta = run_jacking(cfg, whole, cache_dir=cache, progress=False)
    pauses = meta["pauses"]
    assert [p["depth_m"] for p in pauses] == [0.1, 0.2]
    assert all(p["steps"] == round(0.3 / meta["timestep_s"]) for p in pauses)
    # standing still, the soil relaxes: the force on the pile drops
    assert all(0 < p["force_2d_after_N_per_m"] < p["force_2d_before_N_per_m"]
               for p in pauses), pauses
    a = pd.read_csv(whole / "jacking.csv")
    assert np.allclose(a["depth_m"], np.arange(1, 16) * 0.02)
    jumps = np.diff(a["step"].to_numpy())
    assert jumps[4] == jumps[0] + pauses[0]["steps"] and jumps[9] == jumps[0] + pauses[1]["steps"]
    parts = tmp_path / "parts"
    first = run_jacking(cfg, parts, cache_dir=cache, progress=False, stop_after_rows=7)
    assert not first["complete"] and len(first.get("pauses", [])) == 1
    second = run_jacking(cfg, parts, resume=True, cache_dir=cache, progress=False)
    assert second["complete"] and second["pauses"] == pauses
    pd.testing.assert_frame_equal(a, pd.read_csv(parts / "jacking.csv"))
