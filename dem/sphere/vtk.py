"""ParaView output of the 3D engine: spheres as points with their radii, walls as
surfaces, in the same files and series as the 2D engine's (:mod:`jackdem.dem.vtk`).

* ``<stem>_spheres.vtu``: one vertex per sphere centre with the point data ``radius``
  (m), ``velocity`` (m/s), ``angular_velocity`` (rad/s), ``material`` and ``kinematic``
  (1 for spheres moved at a set velocity), plus what the caller adds;
* ``<stem>_walls.vtu``: each tube as quads (inner and outer faces, both end annuli;
  ``segments`` around) and each plane as a square quad across the domain, with the cell
  data ``wall`` (index among its kind), ``kind`` (0 plane, 1 tube) and ``force`` (what the
  spheres put on it in the last step, N).

In ParaView: Glyph filter, glyph type Sphere, scale array ``radius``, scale factor 2 (the
glyph's size is a diameter). :class:`jackdem.dem.vtk.PvdSeries` indexes a series.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..vtk import PvdSeries, _write_atomic

SEGMENTS = 48


def _tube_quads(geom, segments: int):
    cx, cy, ri, ro, z0, z1 = geom
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    ring = np.column_stack([np.cos(a), np.sin(a)])
    points = []
    for radius in (ri, ro):
        for z in (z0, z1):
            points.append(np.column_stack([cx + radius * ring[:, 0], cy + radius * ring[:, 1],
                                           np.full(segments, z)]))
    points = np.vstack(points)  # blocks: (ri, z0), (ri, z1), (ro, z0), (ro, z1)
    k = np.arange(segments)
    nxt = (k + 1) % segments

    def block(b):
        return b * segments

    quads = []
    for lo, hi in ((0, 1), (2, 3)):  # inner face, outer face
        quads.append(np.column_stack([block(lo) + k, block(lo) + nxt, block(hi) + nxt,
                                      block(hi) + k]))
    for inner, outer in ((0, 2), (1, 3)):  # bottom annulus, top annulus
        quads.append(np.column_stack([block(inner) + k, block(outer) + k,
                                      block(outer) + nxt, block(inner) + nxt]))
    return points, np.vstack(quads)


def _plane_quad(point, normal, size: float):
    n = np.asarray(normal, float)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    h = 0.5 * size
    corners = np.array([point + h * (-u - v), point + h * (u - v), point + h * (u + v),
                        point + h * (-u + v)])
    return corners, np.array([[0, 1, 2, 3]])


def write_snapshot(folder, stem: str, sim, point_data: dict | None = None,
                   segments: int = SEGMENTS) -> list[Path]:
    """Write ``stem``'s two VTU files into ``folder`` (atomically); returns their paths."""
    import meshio

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    n = sim.r.size
    data = {"radius": sim.r.copy(), "velocity": sim.v.copy(), "angular_velocity": sim.w.copy(),
            "material": sim.mat.astype(np.int32), "kinematic": sim.fixed.astype(np.int32)}
    for name, values in (point_data or {}).items():
        values = np.asarray(values)
        if values.shape[0] != n:
            raise ValueError(f"point_data[{name!r}] has {values.shape[0]} values for {n} "
                             "spheres")
        data[name] = values
    spheres = meshio.Mesh(sim.x.copy(), [("vertex", np.arange(n).reshape(-1, 1))],
                          point_data=data)
    points, quads, wall, kind, force = [], [], [], [], []
    offset = 0
    size = float(np.max(sim.hi - sim.lo))
    for k in range(sim.wall_p.shape[0]):
        pts, q = _plane_quad(sim.wall_p[k], sim.wall_n[k], size)
        points.append(pts)
        quads.append(q + offset)
        offset += len(pts)
        wall.append(np.full(len(q), k))
        kind.append(np.zeros(len(q), int))
        force.append(np.repeat(sim.wall_force[k][None, :], len(q), axis=0))
    for k in range(sim.tube_geom.shape[0]):
        pts, q = _tube_quads(sim.tube_geom[k], segments)
        points.append(pts)
        quads.append(q + offset)
        offset += len(pts)
        wall.append(np.full(len(q), k))
        kind.append(np.ones(len(q), int))
        force.append(np.repeat(sim.tube_force[k][None, :], len(q), axis=0))
    if points:
        walls = meshio.Mesh(np.vstack(points), [("quad", np.vstack(quads))],
                            cell_data={"wall": [np.concatenate(wall).astype(np.int32)],
                                       "kind": [np.concatenate(kind).astype(np.int32)],
                                       "force": [np.vstack(force)]})
    else:
        walls = meshio.Mesh(np.zeros((0, 3)), [("quad", np.zeros((0, 4), int))])
    paths = [folder / f"{stem}_spheres.vtu", folder / f"{stem}_walls.vtu"]
    for mesh, path in zip((spheres, walls), paths):
        _write_atomic(mesh, path)
    return paths


def record(folder, sim, time: float, time_name: str = "time_s", stem: str | None = None,
           point_data: dict | None = None) -> list[Path]:
    """Write a snapshot and index it in ``folder/series.pvd`` at ``time``."""
    index = PvdSeries(Path(folder) / "series.pvd", time_name)
    files = write_snapshot(folder, stem or f"t_{len(index.entries):04d}", sim, point_data)
    index.add(time, files)
    return files
