"""The interface shear test (calib.interface) against a sliding block: a row of discs
that cannot rotate, pressed onto a pile wall and dragged along it, slides at
τ/σn = the wall's friction coefficient."""
import math
from pathlib import Path

import numpy as np
import pytest

from jackdem.calib.biaxial import QUASI_STATIC
from jackdem.calib.interface import interface_angle, run_interface_shear
from jackdem.calib.specimen import SoilSample, lab_materials, specimen_walls
from jackdem.dem import FIX_SPIN, Material, Particles, Simulation

R, N = 0.01, 12
SOIL = Material(name="block", density=2500.0, emod=5e7, kratio=2.0, fric=0.6, damp=0.7)


def sliding_block() -> tuple[SoilSample, Simulation]:
    sample = SoilSample(SOIL, rmin=R, rmax=R, n=50)
    materials = lab_materials(sample)
    pos = np.column_stack([R + 2 * R * np.arange(N), np.full(N, R)])
    particles = Particles.create(pos, R, 0, materials)
    particles.fixity[:] = FIX_SPIN  # a rigid row: the discs slide, they cannot roll
    box = (0.0, 0.0, 2 * R * N, 2 * R)
    walls = specimen_walls(box, 0.5 * box[2], materials)
    sim = Simulation(particles, walls, materials, gravity=(0.0, 0.0), threads=1,
                     domain=(-box[2], -box[2], 3 * box[2], 3 * box[2]))
    return sample, sim


@pytest.mark.parametrize("wall_fric", [0.2, 0.45])
def test_a_row_that_cannot_roll_slides_at_the_wall_friction(wall_fric):
    sample, sim = sliding_block()
    result = run_interface_shear(sample, 100.0, wall_fric, QUASI_STATIC, specimen=sim,
                                 displacement_m=0.01, speed=0.01)
    steady = result.curve["ratio"].to_numpy()[len(result.curve) // 2:]
    # the softer soil-soil friction (0.6) never limits: the mixed ball-wall friction is
    # min(soil, wall), the wall's
    assert np.mean(steady) == pytest.approx(wall_fric, rel=0.02)
    assert result.delta_residual_deg == pytest.approx(math.degrees(math.atan(wall_fric)),
                                                      abs=0.5)
    assert result.curve["sigma_n_kPa"].iloc[-1] == pytest.approx(100.0, rel=0.05)


def test_interface_angle_is_the_slope_through_the_origin():
    class R_:  # minimal stand-ins for results at three normal stresses
        def __init__(self, s, d):
            self.sigma_n_kPa, self.delta_peak_deg, self.delta_residual_deg = s, d, d
    rs = [R_(50, 20.0), R_(100, 20.0), R_(200, 20.0)]
    assert interface_angle(rs) == pytest.approx(20.0)


def test_bad_input_names_the_field():
    sample, sim = sliding_block()
    with pytest.raises(ValueError, match="wall_fric"):
        run_interface_shear(sample, 100.0, -1.0, QUASI_STATIC, specimen=sim)
    with pytest.raises(ValueError, match="sigma_n_kPa"):
        run_interface_shear(sample, 0.0, 0.3, QUASI_STATIC, specimen=sim)


@pytest.mark.slow
def test_interface_command_writes_a_params_file_the_pile_reads(tmp_path):
    """jackdem interface on one layer (small specimens): a pile_fric table whose steady δ
    is near 2/3 φ, in a file that reads as a --params file with its pile_fric table."""
    import json

    from jackdem.pipeline.cli.main import main
    from jackdem.pipeline.soils import read_parameter_file, read_pile_friction

    out = tmp_path / "itf"
    table2 = Path(__file__).resolve().parents[2] / "field_data/calibration/table2.json"
    assert main(["interface", "--params", str(table2), "--layers", "medium_sand",
                 "--particles", "200", "--seeds", "1,2", "--workers", "2",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "interface.json").read_text())
    d = doc["interface"]["medium_sand"]
    assert d["target_delta_deg"] == pytest.approx(28 * 2 / 3)
    # bisection from tan δ: never below the friction that pure sliding would need
    assert d["pile_fric"] >= math.tan(math.radians(d["target_delta_deg"])) - 1e-9
    assert abs(d["delta_deg"] - d["target_delta_deg"]) <= 0.5 or not d["within_tolerance"]
    assert read_pile_friction(out / "interface.json") == {"medium_sand": d["pile_fric"]}
    assert "medium_sand" in read_parameter_file(out / "interface.json")


def _fake_measure(cap_deg):
    """Steady δ of a wall of friction μ for discs that slide up to atan μ and roll above
    ``cap_deg``: δ = min(atan μ, cap)."""
    def measure(evaluator, wall_fric, seeds, executor):
        d = min(math.degrees(math.atan(wall_fric)), cap_deg)
        return {"wall_fric": float(wall_fric), "delta_deg": d, "delta_se_deg": 0.1,
                "delta_peak_deg": d + 1.0, "per_seed": [d, d], "seconds": 0.0}
    return measure


def test_a_target_above_the_rolling_plateau_stops_at_the_least_friction_on_it(monkeypatch):
    """Round discs cap δ where they roll along the wall: when more wall friction no
    longer raises δ, the calibration stops (two tests, not seven), says the target is
    not reachable and keeps the least friction on the plateau."""
    from jackdem.pipeline.calibration import interface as itf

    table2 = Path(__file__).resolve().parents[2] / "field_data/calibration/table2.json"
    monkeypatch.setattr(itf, "_measure", _fake_measure(15.0))
    d = itf.calibrate_interface("medium_sand", table2, executor=None)
    target = 28 * 2 / 3  # 18.7°, above the 15° cap
    assert d["target_delta_deg"] == pytest.approx(target)
    assert len(d["tests"]) == 2 and not d["within_tolerance"]
    assert d["plateau_deg"] == pytest.approx(15.0)
    assert d["pile_fric"] == pytest.approx(math.tan(math.radians(target)))
    assert "not reachable" in d["note"]
    # below the cap the bisection finds the target as before
    monkeypatch.setattr(itf, "_measure", _fake_measure(25.0))
    d = itf.calibrate_interface("medium_sand", table2, executor=None)
    assert d["within_tolerance"] and d["plateau_deg"] is None and d["note"] is None
    assert d["delta_deg"] == pytest.approx(target, abs=0.5)
