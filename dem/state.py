"""Simulation state as struct-of-arrays dataclasses (contiguous float64 arrays).

Shapes: ``n`` particles, ``nw`` wall segments, ``ng`` wall groups, ``m`` particle pairs
in the Verlet list, ``mw`` particle–wall pairs. All quantities are SI, per metre of
out-of-plane thickness (2D discs of 1 m thickness).
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .constants import WALL_BONDED

#: Bits of :attr:`Particles.fixity`: a fixed degree of freedom keeps its velocity.
FIX_X, FIX_Y, FIX_SPIN = 1, 2, 4


def _f64(a, shape=None) -> np.ndarray:
    out = np.ascontiguousarray(a, dtype=np.float64)
    if shape is not None:
        out = out.reshape(shape)
    return out


@dataclass
class Particles:
    """Discs. ``pos``/``vel`` are (n, 2); the rest are (n,).

    ``mass`` and ``inertia`` are the *real* values per metre (ρ·π·r², ½·m·r²); density
    scaling multiplies the inertial mass inside the simulation, never these arrays.
    ``ident`` keeps each particle's original index across spatial sorting.
    """

    pos: np.ndarray
    vel: np.ndarray
    spin: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inertia: np.ndarray
    material: np.ndarray
    fixity: np.ndarray
    ident: np.ndarray

    @classmethod
    def create(cls, pos, radius, material, materials, vel=None, spin=None) -> "Particles":
        """Build particles from positions (n, 2), radii (n,) and material ids (n,)."""
        pos = np.asarray(pos, dtype=np.float64)
        if pos.ndim != 2 or pos.shape[1] != 2:
            raise ValueError(f"Particles.pos must have shape (n, 2), got {pos.shape}")
        n = pos.shape[0]
        radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)).copy()
        material = np.broadcast_to(np.asarray(material, dtype=np.int64), (n,)).copy()
        if not np.all(np.isfinite(pos)):
            bad = int(np.argwhere(~np.isfinite(pos))[0, 0])
            raise ValueError(f"Particles.pos[{bad}] = {pos[bad].tolist()} is not finite")
        if n and not np.all(radius > 0):
            bad = int(np.argmin(radius > 0))
            raise ValueError(f"Particles.radius[{bad}] = {float(radius[bad])!r} is out of range: allowed > 0")
        materials.check_ids(material, "Particles.material")
        density = np.array([m.density for m in materials.items])[material] if n else np.zeros(0)
        mass = density * np.pi * radius**2
        inertia = 0.5 * mass * radius**2
        vel = np.zeros((n, 2)) if vel is None else _f64(vel, (n, 2)).copy()
        spin = np.zeros(n) if spin is None else _f64(spin, (n,)).copy()
        return cls(pos.copy(), vel, spin, radius, mass, inertia, material,
                   np.zeros(n, dtype=np.int64), np.arange(n, dtype=np.int64))

    @property
    def n(self) -> int:
        return self.radius.shape[0]

    def set_radius(self, radius, materials) -> None:
        """Change radii (e.g. radius expansion) and update mass and inertia to match."""
        radius = _f64(radius, (self.n,))
        if not np.all(radius > 0):
            bad = int(np.argmin(radius > 0))
            raise ValueError(f"Particles.radius[{bad}] = {float(radius[bad])!r} is out of range: allowed > 0")
        density = np.array([m.density for m in materials.items])[self.material]
        self.radius[:] = radius
        self.mass[:] = density * np.pi * radius**2
        self.inertia[:] = 0.5 * self.mass * radius**2

    def permute(self, order: np.ndarray) -> None:
        """Reorder every array in place so that new index k is old index order[k]."""
        for f in fields(self):
            arr = getattr(self, f.name)
            setattr(self, f.name, np.ascontiguousarray(arr[order]))


@dataclass
class Walls:
    """Rigid line segments with rounded ends, grouped into rigid bodies.

    ``p1``, ``p2``: (nw, 2) end points; ``group``: (nw,) body id; ``material``: (nw,).
    ``wall_force`` (nw, 2) is the force the particles exerted on each segment during the
    last step (a pile's outer face, tip and inner face measure separately). Per group
    (ng,): ``group_vel`` (ng, 2) prescribed or servo velocity and ``group_force`` (ng, 2),
    the summed force on the body, which makes every group a measuring device.
    """

    p1: np.ndarray
    p2: np.ndarray
    group: np.ndarray
    material: np.ndarray
    wall_force: np.ndarray
    group_vel: np.ndarray
    group_force: np.ndarray
    group_stiffness: np.ndarray

    @classmethod
    def empty(cls) -> "Walls":
        return cls(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64),
                   np.zeros(0, np.int64), np.zeros((0, 2)), np.zeros((0, 2)),
                   np.zeros((0, 2)), np.zeros(0))

    @property
    def n(self) -> int:
        return self.p1.shape[0]

    @property
    def ngroups(self) -> int:
        return self.group_vel.shape[0]

    def add_group(self, segments, material: int, materials) -> int:
        """Add a rigid body made of segments ``[((x1, y1), (x2, y2)), ...]``; return its id."""
        materials.check_id(material, "Walls.material")
        seg = np.asarray(segments, dtype=np.float64)
        if seg.ndim != 3 or seg.shape[1:] != (2, 2):
            raise ValueError(f"Walls segments must have shape (k, 2, 2), got {seg.shape}")
        if not np.all(np.isfinite(seg)):
            raise ValueError("Walls segments contain non-finite coordinates")
        lengths = np.hypot(*(seg[:, 1] - seg[:, 0]).T)
        if np.any(lengths <= 0):
            bad = int(np.argmin(lengths > 0))
            raise ValueError(f"Walls segment {bad} has zero length: allowed > 0")
        gid = self.ngroups
        k = seg.shape[0]
        self.p1 = np.vstack([self.p1, seg[:, 0]])
        self.p2 = np.vstack([self.p2, seg[:, 1]])
        self.group = np.concatenate([self.group, np.full(k, gid, np.int64)])
        self.material = np.concatenate([self.material, np.full(k, material, np.int64)])
        self.wall_force = np.vstack([self.wall_force, np.zeros((k, 2))])
        self.group_vel = np.vstack([self.group_vel, np.zeros((1, 2))])
        self.group_force = np.vstack([self.group_force, np.zeros((1, 2))])
        self.group_stiffness = np.concatenate([self.group_stiffness, np.zeros(1)])
        return gid

    def check_group(self, gid: int) -> None:
        if not (0 <= int(gid) < self.ngroups):
            raise ValueError(f"wall group = {gid} is unknown: allowed 0..{self.ngroups - 1}")

    def segments_of(self, gid: int) -> np.ndarray:
        return np.flatnonzero(self.group == gid)


@dataclass
class Contacts:
    """Verlet pair lists with contact history.

    Particle pairs are stored once (i < j) in CSR rows: pairs of particle ``i`` are
    ``pp_j[pp_start[i]:pp_start[i+1]]``, sorted by j. History per pair: shear force
    ``pp_fs`` (N/m along t = (-n_y, n_x)), rolling moment ``pp_mr``, bond flag ``pp_bond``;
    ``pp_fn`` is the last normal force (compression positive). Particle–wall pairs use the ``pw_`` arrays in CSR
    rows per particle; ``pw_bond`` is a wall contact's state, :data:`WALL_APART` (not
    touching), :data:`WALL_BONDED` or :data:`WALL_TOUCHING` (touching, unbonded: a wall bond
    forms only when a contact does, see :func:`dem.kernels.wall_forces`). ``ref_pos``/
    ``ref_p1`` are positions at the last rebuild.
    """

    pp_start: np.ndarray
    pp_j: np.ndarray
    pp_fs: np.ndarray
    pp_mr: np.ndarray
    pp_bond: np.ndarray
    pp_fn: np.ndarray
    pw_start: np.ndarray
    pw_w: np.ndarray
    pw_fs: np.ndarray
    pw_mr: np.ndarray
    pw_fn: np.ndarray
    pw_bond: np.ndarray
    ref_pos: np.ndarray
    ref_p1: np.ndarray

    @classmethod
    def empty(cls, n: int, nw: int) -> "Contacts":
        z = np.zeros(0)
        zi = np.zeros(0, np.int64)
        return cls(np.zeros(n + 1, np.int64), zi.copy(), z.copy(), z.copy(), np.zeros(0, np.uint8),
                   z.copy(), np.zeros(n + 1, np.int64),
                   zi.copy(), z.copy(), z.copy(), z.copy(), np.zeros(0, np.uint8),
                   np.full((n, 2), np.inf), np.full((nw, 2), np.inf))

    @property
    def npairs(self) -> int:
        return self.pp_j.shape[0]

    @property
    def wall_bonds(self) -> int:
        """Number of bonded particle–wall contacts."""
        return int(np.count_nonzero(self.pw_bond == WALL_BONDED))

    def pair_i(self) -> np.ndarray:
        """Row index i of every pair, shape (m,)."""
        return np.repeat(np.arange(self.pp_start.size - 1), np.diff(self.pp_start))


@dataclass
class Servo:
    """Per wall group servo settings (see :func:`dem.kernels.servo_update`)."""

    on: np.ndarray
    target: np.ndarray
    direction: np.ndarray
    alpha: np.ndarray
    vmax: np.ndarray

    @classmethod
    def for_groups(cls, ng: int) -> "Servo":
        return cls(np.zeros(ng, np.int64), np.zeros(ng), np.zeros((ng, 2)), np.full(ng, 0.5),
                   np.full(ng, 1.0))
