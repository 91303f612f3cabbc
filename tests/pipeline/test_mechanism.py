"""The mechanism scorecard (pipeline.report.mechanism) on synthetic curves whose stages,
drop and jump are known."""
import numpy as np
import pandas as pd
import pytest

from jackdem.pipeline.report.mechanism import plug_segments, scorecard

Z = np.round(np.arange(0.02, 6.0 + 1e-9, 0.02), 6)


def plug_curve(slopes):
    """Plug length with the piecewise IFR ``slopes`` [(from_m, to_m, ifr), ...]."""
    ifr = np.zeros_like(Z)
    for lo, hi, slope in slopes:
        ifr[(Z > lo) & (Z <= hi)] = slope
    return np.cumsum(ifr * 0.02)


def run_frame(slopes, total=None, inner=None, outer=None):
    total = np.linspace(10, 500, Z.size) if total is None else total
    inner = 0.3 * total if inner is None else inner
    outer = 0.2 * total if outer is None else outer
    return pd.DataFrame({"depth_m": Z, "plug_length_m": plug_curve(slopes), "total_kN": total,
                         "inner_kN": inner, "outer_kN": outer})


PAPER_A = [(0, 1, 0.9), (1, 2, 0.05), (2, 4, 0.8), (4, 6, 0.1)]


def resistance_with_drop(drop: float):
    """Rises to 800 kN at 2 m, then falls by ``drop`` within 0.6 m and rises again."""
    r = np.interp(Z, [0, 1, 2, 2.6, 4, 6], [10, 100, 800, 800 * (1 - drop), 900, 1200])
    return r


def checks(card):
    return {c["id"]: c for c in card["checks"]}


def test_paper_stages_and_drop_are_found():
    card = scorecard(run_frame(PAPER_A, total=resistance_with_drop(0.5)), "a")
    kinds = [(s["kind"], round(s["from_m"], 1), round(s["to_m"], 1)) for s in card["stages"]]
    assert kinds == [("growth", 0.0, 1.0), ("stall", 1.0, 2.0), ("growth", 2.0, 4.0),
                     ("stall", 4.0, 6.0)]
    c = checks(card)
    assert all(c[k]["met"] for k in ("stage_growth_to_stall_1m", "stage_stall_to_growth_2m",
                                     "stage_growth_to_stall_4m"))
    # on 0.2 m means: the sharp 800 kN corner averages to 763 kN and the trough to about
    # 425, so the synthetic 50 % drop reads 44 %
    assert c["drop_after_interface"]["measured"] == pytest.approx(0.44, abs=0.01)
    assert c["drop_after_interface"]["met"]
    assert card["met"] == card["judged"]
    assert "Sec. 4.3.1" in c["stage_growth_to_stall_1m"]["quote"]


def test_a_late_stall_and_a_small_drop_are_not_met_and_say_by_how_much():
    late = [(0, 1.6, 0.9), (1.6, 2.0, 0.05), (2, 4, 0.8), (4, 6, 0.1)]
    c = checks(scorecard(run_frame(late, total=resistance_with_drop(0.1)), "a"))
    assert not c["stage_growth_to_stall_1m"]["met"]
    assert c["stage_growth_to_stall_1m"]["measured"] == pytest.approx(1.6, abs=0.01)
    assert c["stage_growth_to_stall_1m"]["by"] == "+0.60 m"
    assert c["stage_stall_to_growth_2m"]["met"]
    assert not c["drop_after_interface"]["met"]
    # 10 % at the sharp corner, 6.4 % on 0.2 m means
    assert 0.05 < c["drop_after_interface"]["measured"] < 0.1


def test_running_mean_keeps_a_straight_line_and_a_sparse_record():
    from jackdem.pipeline.report.mechanism import running_mean
    line = 3.0 * Z + 1.0
    inner = (Z > 0.2) & (Z < 5.8)
    assert running_mean(Z, line, 0.2)[inner] == pytest.approx(line[inner])
    sparse = np.array([0.5, 1.0, 1.5])  # a field record: no neighbour within 0.1 m
    assert running_mean(sparse, np.array([1.0, 5.0, 2.0]), 0.2).tolist() == [1.0, 5.0, 2.0]


def test_row_to_row_noise_on_a_rising_curve_is_not_a_drop():
    """A DEM record fluctuates by up to a third between 0.02 m rows; on a steadily rising
    resistance that is no drop (the raw peak and trough gave 46-52 % on such runs)."""
    rng = np.random.default_rng(3)
    rising = np.interp(Z, [0, 2, 4, 6], [10, 60, 250, 500])
    noisy = rising * (1 + rng.uniform(-0.3, 0.3, Z.size))
    c = checks(scorecard(run_frame(PAPER_A, total=noisy), "a"))
    assert c["drop_after_interface"]["measured"] < 0.2
    assert not c["drop_after_interface"]["met"]
    # and a real drop under the same noise is still found
    c = checks(scorecard(run_frame(PAPER_A, total=resistance_with_drop(0.5) * (
        1 + rng.uniform(-0.3, 0.3, Z.size))), "a"))
    assert c["drop_after_interface"]["met"]
    assert c["drop_after_interface"]["measured"] == pytest.approx(0.44, abs=0.08)


def test_a_stall_shorter_than_0_4_m_is_not_a_stage():
    blip = [(0, 3.0, 0.9), (3.0, 3.2, 0.0), (3.2, 6, 0.9)]
    segments = plug_segments(run_frame(blip))
    assert [s["kind"] for s in segments] == ["growth"]
    assert segments[0]["ifr"] == pytest.approx(0.84, abs=0.05)


def test_condition_b_jump_and_stages():
    stages = [(0, 2, 0.9), (2, 4, 0.0), (4, 6, 0.7)]
    r = np.interp(Z, [0, 2, 4, 4.2, 6], [10, 100, 400, 440, 700])  # +10 % over 0.2 m
    card = scorecard(run_frame(stages, total=r), "b")
    c = checks(card)
    assert c["stage_growth_to_stall_2m"]["met"] and c["stage_stall_to_growth_4m"]["met"]
    assert c["coarse_sand_jump"]["measured"] == pytest.approx(0.10, abs=0.005)
    assert c["coarse_sand_jump"]["met"]
    r_big = np.interp(Z, [0, 2, 4, 4.2, 6], [10, 100, 400, 560, 700])  # +40 %
    assert not checks(scorecard(run_frame(stages, total=r_big), "b"))["coarse_sand_jump"]["met"]


def test_inner_friction_dominance_is_measured():
    """Outer friction grows linearly; inner friction carries all the changes of slope."""
    stages = [(0, 2, 0.9), (2, 4, 0.0), (4, 6, 0.7)]
    outer = 20 * Z
    inner = np.interp(Z, [0, 2, 4, 6], [0, 10, 300, 330])
    c = checks(scorecard(run_frame(stages, inner=inner, outer=outer), "b"))
    assert c["inner_dominates_trend"]["measured"] > 0.9 and c["inner_dominates_trend"]["met"]
    assert c["inner_gains_in_stalls"]["met"]
    # the other way round: outer carries the changes, inner is steady
    c = checks(scorecard(run_frame(stages, inner=20 * Z, outer=inner), "b"))
    assert c["inner_dominates_trend"]["measured"] < 0.1 and not c["inner_dominates_trend"]["met"]


def test_a_short_run_judges_only_what_it_reached():
    frame = run_frame(PAPER_A).query("depth_m <= 1.5")
    card = scorecard(frame, "a")
    c = checks(card)
    assert c["stage_growth_to_stall_1m"]["met"]
    assert c["stage_stall_to_growth_2m"]["met"] is None
    assert c["drop_after_interface"]["met"] is None
    with pytest.raises(ValueError, match="condition"):
        scorecard(frame, "c")


def test_raw_2d_force_is_shown_beside_the_pipe_mapping_with_its_caveat():
    """compare's raw_2d: per depth the raw 2D force (kN/m), the pipe mapping and the
    field ÷ model ratios, with the sentence that calls a raw-2D agreement a convention."""
    from jackdem.pipeline.report.compare import RAW_2D_NOTE, raw_2d_comparison

    depths = np.array([1.0, 2.0])
    frame = pd.DataFrame({"depth_m": Z, "total_kN": 10 * Z, "total_2d_kN_per_m": 40 * Z})
    out = raw_2d_comparison([frame], depths, np.array([40.0, 80.0]))
    assert out["available"] and out["note"] == RAW_2D_NOTE and "convention" in RAW_2D_NOTE
    first = out["by_depth"][0]
    assert first["raw_2d_kN_per_m"] == pytest.approx(40.0)
    assert first["pipe_kN"] == pytest.approx(10.0)
    assert first["field_over_raw"] == pytest.approx(1.0)
    assert first["field_over_pipe"] == pytest.approx(4.0)
    assert not raw_2d_comparison([frame.drop(columns="total_2d_kN_per_m")], depths,
                                 np.array([1.0, 2.0]))["available"]
