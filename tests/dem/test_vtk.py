"""ParaView output: VTU snapshots that a VTK reader loads with one point per disc and the
right contact forces, PVD series indexed by depth or strain, from jack and the lab."""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import meshio
import numpy as np
import pytest

from jackdem.dem import FIX_SPIN, FIX_X, FIX_Y, Material, Materials, Particles, Simulation, Walls
from jackdem.dem.vtk import PvdSeries, SnapshotSeries, contact_force_magnitude, write_snapshot

R, EMOD = 0.01, 1.0e6


def _pressed_pair():
    """Disc A pressed into a wall by dw, disc B pressed into A by dp at 60° above it (B
    clear of the wall); both fixed, so one step gives the springs' forces exactly."""
    mats = Materials([Material(density=2000.0, emod=EMOD, kratio=1.0, fric=0.5, damp=0.0)])
    walls = Walls.empty()
    walls.add_group([((-1.0, 0.0), (1.0, 0.0))], 0, mats)
    dw, dp = 1e-4, 2e-4
    a = np.array([0.0, R - dw])
    b = a + (2 * R - dp) * np.array([math.cos(math.pi / 3), math.sin(math.pi / 3)])
    sim = Simulation(Particles.create(np.array([a, b]), R, 0, mats), walls, mats,
                     gravity=(0, 0), dt=1e-7, sort_every=0)
    sim.particles.fixity[:] = FIX_X | FIX_Y | FIX_SPIN
    sim.cycle(1)
    return sim, dw, dp


def test_contact_force_is_the_sum_of_the_springs():
    sim, dw, dp = _pressed_pair()
    kn_wall = 2 * EMOD  # A = 2r, L = r
    kn_pair = EMOD      # A = 2r, L = 2r
    force = contact_force_magnitude(sim)
    order = np.argsort(sim.particles.ident)  # A first, whatever the spatial sort did
    assert force[order] == pytest.approx([kn_wall * dw + kn_pair * dp, kn_pair * dp],
                                         rel=1e-9)


def test_a_snapshot_reads_back_with_one_point_per_disc(tmp_path):
    sim, _, _ = _pressed_pair()
    discs, walls = write_snapshot(tmp_path, "s", sim, {"layer": np.array([3, 4])})
    mesh = meshio.read(discs)
    assert mesh.points.shape == (sim.particles.n, 3)
    assert np.allclose(mesh.points[:, :2], sim.particles.pos)
    assert np.allclose(mesh.point_data["radius"], R)
    assert list(mesh.point_data["layer"]) == [3, 4]
    assert mesh.point_data["contact_force"] == pytest.approx(contact_force_magnitude(sim))
    lines = meshio.read(walls)
    assert lines.cells[0].type == "line" and len(lines.cells[0].data) == sim.walls.n
    with pytest.raises(ValueError, match="layer.*3 values for 2 discs"):
        write_snapshot(tmp_path, "bad", sim, {"layer": np.array([1, 2, 3])})


def test_a_series_keeps_its_snapshots_in_time_order_across_restarts(tmp_path):
    sim, _, _ = _pressed_pair()
    SnapshotSeries(tmp_path, "depth (m)").record(sim, 0.5)
    SnapshotSeries(tmp_path, "depth (m)").record(sim, 0.2)  # a resumed run adds to it
    root = ET.parse(tmp_path / "series.pvd").getroot()
    sets = [(float(d.get("timestep")), d.get("part"), d.get("file")) for d in root.iter("DataSet")]
    assert sets == [(0.2, "0", "t_0001_discs.vtu"), (0.2, "1", "t_0001_walls.vtu"),
                    (0.5, "0", "t_0000_discs.vtu"), (0.5, "1", "t_0000_walls.vtu")]
    assert PvdSeries(tmp_path / "series.pvd", "depth (m)").entries.keys() == {0.2, 0.5}


def test_lab_biaxial_vtk_writes_one_series_per_test(tmp_path):
    from jackdem.pipeline.cli.main import main

    out = tmp_path / "lab"
    assert main(["lab", "biaxial", "--layer", "medium_sand", "--particles", "150",
                 "--workers", "1", "--max-strain", "0.025", "--vtk", "--out", str(out),
                 "--json"]) == 0
    for sigma3 in (50, 100, 200):
        folder = out / "vtk" / f"biaxial_{sigma3}kPa"
        strains = [float(d.get("timestep")) for d in
                   ET.parse(folder / "series.pvd").getroot().iter("DataSet")][::2]
        assert strains[0] == 0.0 and strains[1] == pytest.approx(0.01, abs=2e-3)
        assert strains[-1] == pytest.approx(0.025, abs=2e-3)
        mesh = meshio.read(folder / "t_0000_discs.vtu")
        assert len(mesh.points) == 150
