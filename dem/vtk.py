"""ParaView / VTK output of a simulation: discs as points, walls as line cells, and a PVD
time series of snapshots (what YADE's VTKRecorder and LIGGGHTS' ``dump custom/vtk`` give).

Each snapshot is two VTU files, written with meshio:

* ``<stem>_discs.vtu``: one point per disc centre (z = 0) with a vertex cell each and the
  point data ``radius`` (m), ``velocity`` (m/s, 3 components), ``angular_velocity``
  (rad/s; the engine does not integrate the rotation angle), ``material`` (id),
  ``contact_force`` (sum of the magnitudes of the disc's contact forces, N per metre of
  thickness) plus whatever the caller adds (e.g. the soil layer);
* ``<stem>_walls.vtu``: every wall segment as a line cell with the cell data ``group``,
  ``material`` and ``force`` (the force the discs exerted on it in the last step, N/m).

:class:`PvdSeries` keeps the ``.pvd`` collection that indexes the snapshots by a time
value (the pile's penetration depth, a lab test's axial strain); ParaView opens it as one
time series. To see the discs as circles: the Glyph filter, glyph type Sphere (or 2D
Glyph, Circle), scale array ``radius``, scale factor 2 (the glyph's size is a diameter).
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from .kit.atomic import atomic_open
from .kit.log import LOG


def contact_force_magnitude(sim) -> np.ndarray:
    """Per disc, the sum of |contact force| over its disc–disc and disc–wall contacts (N/m):
    the usual force-chain picture. Pairs in the neighbour list that do not touch carry no
    force and add nothing."""
    p, c = sim.particles, sim.contacts
    out = np.zeros(p.n)
    if c.pp_j.size:
        mag = np.hypot(c.pp_fn, c.pp_fs)
        i = c.pair_i()
        np.add.at(out, i, mag)
        np.add.at(out, c.pp_j, mag)
    if c.pw_w.size:
        mag = np.hypot(c.pw_fn, c.pw_fs)
        owner = np.repeat(np.arange(p.n), np.diff(c.pw_start))
        np.add.at(out, owner, mag)
    return out


def write_snapshot(folder, stem: str, sim, point_data: dict | None = None) -> list[Path]:
    """Write ``stem``'s two VTU files into ``folder`` (atomically); returns their paths.

    ``point_data``: more per-disc arrays (n,) or (n, k), e.g. ``{"layer": ids}``."""
    import meshio

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    p, w = sim.particles, sim.walls
    points = np.column_stack([p.pos, np.zeros(p.n)])
    data = {"radius": p.radius, "velocity": np.column_stack([p.vel, np.zeros(p.n)]),
            "angular_velocity": p.spin, "material": p.material.astype(np.int32),
            "contact_force": contact_force_magnitude(sim)}
    for name, values in (point_data or {}).items():
        values = np.asarray(values)
        if values.shape[0] != p.n:
            raise ValueError(f"point_data[{name!r}] has {values.shape[0]} values for "
                             f"{p.n} discs")
        data[name] = values
    discs = meshio.Mesh(points, [("vertex", np.arange(p.n).reshape(-1, 1))], point_data=data)
    ends = np.vstack([w.p1, w.p2]) if w.n else np.zeros((0, 2))
    wall_points = np.column_stack([ends, np.zeros(len(ends))])
    lines = np.column_stack([np.arange(w.n), np.arange(w.n) + w.n])
    walls = meshio.Mesh(wall_points, [("line", lines)],
                        cell_data={"group": [w.group.astype(np.int32)],
                                   "material": [w.material.astype(np.int32)],
                                   "force": [np.column_stack([w.wall_force, np.zeros(w.n)])]})
    paths = [folder / f"{stem}_discs.vtu", folder / f"{stem}_walls.vtu"]
    for mesh, path in zip((discs, walls), paths):
        _write_atomic(mesh, path)
    return paths


def _write_atomic(mesh, path: Path) -> None:
    # meshio writes to a file name, not a handle: write a temporary sibling, then rename
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.vtu")
    try:
        mesh.write(tmp, file_format="vtu")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class PvdSeries:
    """The ``.pvd`` collection of a folder's snapshots, rewritten (atomically) after each
    one, so that an interrupted run leaves a valid series of what it wrote. Snapshots
    already listed in an existing file are kept (a resumed run adds to them)."""

    def __init__(self, path, time_name: str):
        self.path = Path(path)
        self.time_name = time_name
        self.entries: dict[float, list[str]] = {}
        if self.path.exists():
            try:
                for item in ET.parse(self.path).getroot().iter("DataSet"):
                    self.entries.setdefault(float(item.get("timestep")), []).append(
                        item.get("file"))
            except (ET.ParseError, TypeError, ValueError):
                # an index is rebuilt from what comes next; the VTU files themselves stay
                LOG.warning(f"{self.path}: damaged, started again (earlier snapshots are "
                            "still in the folder, no longer indexed)")
                self.entries = {}

    def add(self, time: float, files) -> None:
        """Index ``files`` (paths in the series' folder) at ``time``."""
        self.entries[float(time)] = [Path(f).name for f in files]
        root = ET.Element("VTKFile", type="Collection", version="0.1")
        root.append(ET.Comment(f" timestep = {self.time_name} "))
        collection = ET.SubElement(root, "Collection")
        for t in sorted(self.entries):
            for part, name in enumerate(self.entries[t]):
                ET.SubElement(collection, "DataSet", timestep=f"{t:.6g}", part=str(part),
                              file=name)
        ET.indent(root)
        with atomic_open(self.path, "wb") as fh:
            ET.ElementTree(root).write(fh, encoding="utf-8", xml_declaration=True)


class SnapshotSeries:
    """Snapshots of one simulation into ``folder``: each :meth:`record` writes the VTU
    files and re-indexes ``folder/series.pvd`` by ``time_name`` (a tip depth, an axial
    strain, a stage stress). Plain data, so it travels to a process-pool worker."""

    def __init__(self, folder, time_name: str, point_data=None):
        self.folder = str(folder)
        self.time_name = time_name
        #: callable(sim) -> {name: per-disc array}, or None
        self.point_data = point_data

    @property
    def pvd(self) -> Path:
        return Path(self.folder) / "series.pvd"

    def record(self, sim, time: float, stem: str | None = None) -> list[Path]:
        """Write a snapshot at ``time`` (file stem: ``stem``, else ``t_<number>``)."""
        extra = self.point_data(sim) if self.point_data is not None else None
        index = PvdSeries(self.pvd, self.time_name)
        files = write_snapshot(self.folder, stem or f"t_{len(index.entries):04d}", sim, extra)
        index.add(time, files)
        return files
