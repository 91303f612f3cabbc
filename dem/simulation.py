"""The simulation driver: holds the state, rebuilds lists, runs the njit step loop.

Python is touched only between chunks of steps (neighbour rebuilds, callbacks every N
steps, progress); the steps themselves run inside :func:`dem.kernels.run_steps`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numba
import numpy as np

from . import checkpoint
from .contact_laws import LAWS
from .parameters import LAW_ROW
from . import kernels as K
from .kit.compile_note import announce_compilation
from .constants import DEFAULT_SERVO_GAIN, STANDARD_GRAVITY, WALL_TOUCHING
from .errors import SimulationError
from .materials import Materials
from .neighbors import build_pair_list, build_wall_list, critical_timestep, spatial_order
from .state import Contacts, Particles, Servo, Walls

# automatic dt = safety · sqrt(m/Σk); leapfrog is stable below √2 · sqrt(m/Σk) (the
# Gershgorin bound, see _update_timestep), so the safety factor stays under √2
MAX_SAFETY = 1.4

def _check_safety(value) -> float:
    value = float(value)
    if not (0.0 < value <= MAX_SAFETY):
        raise ValueError(f"Simulation.safety = {value!r} is out of range: allowed "
                         f"(0, {MAX_SAFETY}]")
    return value


def _check_density_scale(value) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 1.0):
        raise ValueError(f"Simulation.density_scale = {value!r} is out of range: allowed >= 1")
    return value


def _check_gravity(value) -> tuple[float, float]:
    try:
        gx, gy = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"Simulation.gravity = {value!r}: expected (gx, gy) in m/s²") from None
    if not (math.isfinite(gx) and math.isfinite(gy)):
        raise ValueError(f"Simulation.gravity = {value!r}: components must be finite")
    return (gx, gy)


#: settings checked on every assignment, not only at construction
_CHECKED_SETTINGS = {"safety": _check_safety, "density_scale": _check_density_scale,
                     "gravity": _check_gravity}

def _fields(obj, prefix: str) -> dict:
    return {f"{prefix}.{f.name}": getattr(obj, f.name) for f in fields(obj)}


_CAUSES = {
    K.ERR_NAN: "position or velocity became NaN/inf",
    K.ERR_SPEED: "velocity exploded (moved more than a quarter radius in one step)",
    K.ERR_ESCAPE: "particle left the domain",
}


@dataclass
class Simulation:
    """A 2D DEM simulation.

    Parameters
    ----------
    particles, walls, materials: the state (see :mod:`dem.state`, :mod:`dem.materials`).
    gravity: (gx, gy) in m/s²; acts on the real mass even with density scaling.
    dt: fixed timestep (s); ``None`` recomputes ``safety`` × sqrt(m/Σk) at every
        neighbour rebuild. A fixed dt above the stability bound stops with a clear error.
    safety: timestep safety factor for automatic dt (0 < safety <= MAX_SAFETY = 1.4).
    skin: Verlet skin (m); default 0.4 × mean radius.
    density_scale: inertial mass factor (>= 1) for quasi-static runs; gravity keeps using
        the real mass. dt grows by √density_scale.
    domain: (xmin, ymin, xmax, ymax) outside which a particle counts as escaped; default
        the initial bounding box of particles and walls, enlarged by its size on each side.
    sort_every: spatially re-sort particles every this many rebuilds (0: never).
    threads: numba threads (default: all cores).
    block_rows: particles per row block of the force summation (see :mod:`dem.kernels`);
        the numbers depend on it, never on ``threads``.
    """

    particles: Particles
    walls: Walls
    materials: Materials
    gravity: tuple[float, float] = (0.0, -STANDARD_GRAVITY)
    dt: float | None = None
    safety: float = 0.8
    skin: float | None = None
    density_scale: float = 1.0
    domain: tuple[float, float, float, float] | None = None
    sort_every: int = 25
    threads: int | None = None
    block_rows: int = K.CHUNK_ROWS
    time: float = 0.0
    step: int = 0
    rebuilds: int = 0
    rebuilds_since_sort: int = 0
    lost_bonds: int = 0
    servo: Servo | None = None
    contacts: Contacts | None = None
    _dt_fixed: bool = field(default=False, repr=False)
    _stale: bool = field(default=True, repr=False)

    def __post_init__(self):
        p, w = self.particles, self.walls
        if w is None:
            self.walls = w = Walls.empty()
        self.materials.check_ids(w.material, "Walls.material")
        self.materials.check_ids(p.material, "Particles.material")
        if self.dt is not None:
            if not (math.isfinite(self.dt) and self.dt > 0):
                raise ValueError(f"Simulation.dt = {self.dt!r} is out of range: allowed > 0")
            self._dt_fixed = True
        if self.skin is None:
            self.skin = 0.4 * float(p.radius.mean()) if p.n else 1e-3
        if not (self.skin > 0):
            raise ValueError(f"Simulation.skin = {self.skin!r} is out of range: allowed > 0")
        if self.domain is None:
            self.domain = self._default_domain()
        self.domain = tuple(float(v) for v in self.domain)
        if self.servo is None or self.servo.on.shape[0] != w.ngroups:
            self.servo = Servo.for_groups(w.ngroups)
        if self.contacts is None:
            self.contacts = Contacts.empty(p.n, w.n)
        if self.threads is not None:
            if not (1 <= int(self.threads) <= numba.config.NUMBA_NUM_THREADS):
                raise ValueError(f"Simulation.threads = {self.threads!r} is out of range: "
                                 f"allowed 1..{numba.config.NUMBA_NUM_THREADS}")
        if not (int(self.block_rows) == self.block_rows and self.block_rows >= 1):
            raise ValueError(f"Simulation.block_rows = {self.block_rows!r} is out of range: "
                             "allowed a whole number >= 1")
        self.materials_changed()
        self._alloc_work()

    def __setattr__(self, name, value):
        # these are assigned by callers after construction too (a jacking run sets the
        # density scale): every assignment gets the constructor's checks
        if name in _CHECKED_SETTINGS:
            value = _CHECKED_SETTINGS[name](value)
            if name == "density_scale" and "_stale" in self.__dict__:
                object.__setattr__(self, "_stale", True)  # the next rebuild redoes dt
        object.__setattr__(self, name, value)

    # ------------------------------------------------------------------ set-up helpers
    def _default_domain(self):
        pts = [self.particles.pos] if self.particles.n else []
        if self.walls.n:
            pts += [self.walls.p1, self.walls.p2]
        allp = np.vstack(pts) if pts else np.zeros((1, 2))
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        size = max(float((hi - lo).max()), 1e-3)
        return (lo[0] - size, lo[1] - size, hi[0] + size, hi[1] + size)

    def _alloc_work(self):
        c = self.contacts
        mw, n = c.pw_w.shape[0], self.particles.n
        self._pp_i = c.pair_i()
        self._pw_i = np.repeat(np.arange(n), np.diff(c.pw_start))
        self._pw_out = [np.zeros(mw) for _ in range(4)]
        if not hasattr(self, "force") or self.force.shape[0] != n:
            self.force = np.zeros((n, 2))
            self.torque = np.zeros(n)
        # row blocks of the force summation (kernels module note), from the new pair list
        nchunk = K.chunk_count(n, int(self.block_rows))
        self._rows, self._ovf_start, self._jmax, self._first = K.chunking(
            n, nchunk, c.pp_start, c.pp_j)
        self._ovf = np.zeros((int(self._ovf_start[-1]), 3))
        self._chunk_disp2 = np.zeros(nchunk)

    def materials_changed(self) -> None:
        """Rebuild the kernels' pair table from ``materials``. Stepping, rebuilding and the
        timestep check call it themselves when the materials were edited."""
        table = self.materials.pair_table()
        self._table = np.concatenate([table, 1.0 / table[1:2]], axis=0)  # + 1/kratio
        self._damp = self.materials.damp_array()
        self._materials_fp = self.materials.fingerprint()

    def _refresh_materials(self) -> None:
        if self.materials.fingerprint() != self._materials_fp:
            self.materials_changed()

    def request_rebuild(self) -> None:
        """Force a neighbour-list rebuild before the next step (e.g. after radii changed)."""
        self._stale = True

    @property
    def mass_inertial(self) -> np.ndarray:
        return self.particles.mass * self.density_scale

    # ------------------------------------------------------------------ neighbour lists
    def rebuild(self) -> None:
        """Rebuild particle and wall pair lists, carrying contact history over."""
        self._refresh_materials()
        if self.sort_every and self.rebuilds_since_sort >= self.sort_every:
            self._spatial_sort()
        self._sync_servo()
        p, w, c = self.particles, self.walls, self.contacts
        if c.ref_p1.shape[0] != w.n:  # walls added since the last rebuild
            c.ref_p1 = np.full((w.n, 2), np.inf)
        start, pj, fs, mr, bond, lost = build_pair_list(
            p.pos, p.radius, self.skin, c.pp_start, c.pp_j, c.pp_fs, c.pp_mr, c.pp_bond)
        pw_start, pw_w, pw_fs, pw_mr, pw_bond, wall_lost = build_wall_list(
            p.pos, p.radius, self.skin, w.p1, w.p2, c.pw_start, c.pw_w, c.pw_fs, c.pw_mr,
            c.pw_bond)
        self.contacts = Contacts(start, pj, fs, mr, bond, np.zeros(pj.shape[0]), pw_start,
                                 pw_w, pw_fs, pw_mr, np.zeros(pw_w.shape[0]), pw_bond,
                                 p.pos.copy(), w.p1.copy())
        self.lost_bonds += lost + wall_lost
        self.rebuilds += 1
        self.rebuilds_since_sort += 1
        self._alloc_work()
        self._stale = False
        self._update_timestep()

    def _spatial_sort(self) -> None:
        """Reorder particles by cell so that neighbours sit close in memory.

        Only called at the start of :meth:`rebuild`: the pair rows and history are remapped
        here, and the rebuild then makes the new lists from them.
        """
        p, c = self.particles, self.contacts
        order = spatial_order(p.pos, p.radius, self.skin)
        inv = np.empty_like(order)
        inv[order] = np.arange(order.size)
        pi = c.pair_i()
        a, b = inv[pi], inv[c.pp_j]
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        srt = np.lexsort((hi, lo))
        pp_start = np.zeros(p.n + 1, np.int64)
        np.cumsum(np.bincount(lo, minlength=p.n), out=pp_start[1:])
        wi = inv[np.repeat(np.arange(p.n), np.diff(c.pw_start))]
        wsrt = np.argsort(wi, kind="stable")
        pw_start = np.zeros(p.n + 1, np.int64)
        np.cumsum(np.bincount(wi, minlength=p.n), out=pw_start[1:])
        p.permute(order)
        self.force = self.force[order]
        self.torque = self.torque[order]
        self.contacts = Contacts(
            pp_start, hi[srt], c.pp_fs[srt], c.pp_mr[srt], c.pp_bond[srt], c.pp_fn[srt],
            pw_start, c.pw_w[wsrt], c.pw_fs[wsrt], c.pw_mr[wsrt],
            c.pw_fn[wsrt], c.pw_bond[wsrt], c.ref_pos[order], c.ref_p1)
        self.rebuilds_since_sort = 0

    def critical_timestep(self) -> float:
        """Safe-timestep bound for the current contacts (see neighbors.critical_timestep)."""
        self._refresh_materials()
        p, c = self.particles, self.contacts
        return float(critical_timestep(p.radius, self.mass_inertial, p.material, self._table,
                                       c.pp_start, c.pp_j, c.pw_start, c.pw_w,
                                       self.walls.material))

    def set_timestep(self, dt: float | None) -> None:
        """Fix the timestep (s), or pass None to go back to the automatic one."""
        if dt is None:
            self._dt_fixed = False
            self.dt = self.safety * self.critical_timestep()
            return
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"Simulation.dt = {dt!r} is out of range: allowed > 0")
        self.dt = float(dt)
        self._dt_fixed = True
        self._stale = True  # the next rebuild checks dt against the stability bound

    def _update_timestep(self) -> None:
        crit = self.critical_timestep()
        if not self._dt_fixed:
            self.dt = self.safety * crit
        elif self.dt > math.sqrt(2.0) * crit:
            # sqrt(2)·sqrt(m/Σk) is the Gershgorin bound below which leapfrog is stable
            raise SimulationError(
                f"timestep too large at step {self.step}: dt = {self.dt:.3e} s exceeds the "
                f"stability bound sqrt(2)·{crit:.3e} s (sqrt(m/Σk) over the neighbour list); "
                "lower dt or use dt=None")

    # ------------------------------------------------------------------ walls and servo
    def _sync_servo(self) -> None:
        """Grow the servo table when wall groups were added after construction."""
        old, ng = self.servo, self.walls.ngroups
        k = old.on.shape[0]
        if k == ng:
            return
        new = Servo.for_groups(ng)
        for name in ("on", "target", "direction", "alpha", "vmax"):
            getattr(new, name)[:k] = getattr(old, name)[:ng]
        self.servo = new

    def set_group_velocity(self, group: int, vx: float, vy: float) -> None:
        self.walls.check_group(group)
        self._sync_servo()
        self.servo.on[group] = 0
        self.walls.group_vel[group] = (vx, vy)

    def set_servo(self, group: int, target_force: float | None = None, direction=(0.0, -1.0),
                  alpha: float = DEFAULT_SERVO_GAIN, vmax: float = 1.0,
                  target_stress: float | None = None) -> None:
        """Servo wall ``group`` along ``direction`` (into the sample) to a compressive
        force ``target_force`` (N per metre of thickness), or to ``target_stress`` (Pa)
        times the group's current segment length. Call again to update the target (for
        instance when a platen's loaded length changes)."""
        self.walls.check_group(group)
        self._sync_servo()
        if (target_force is None) == (target_stress is None):
            raise ValueError("set_servo needs exactly one of target_force (N/m) and "
                             "target_stress (Pa)")
        if target_stress is not None:
            seg = self.walls.segments_of(group)
            length = float(np.sum(np.hypot(*(self.walls.p2[seg] - self.walls.p1[seg]).T)))
            target_force = float(target_stress) * length
        d = np.asarray(direction, dtype=np.float64)
        norm = float(np.hypot(*d)) if d.shape == (2,) else 0.0
        if norm == 0:
            raise ValueError(f"servo direction = {direction!r} must be a non-zero 2-vector")
        if not (0 < alpha <= 1):
            raise ValueError(f"servo alpha = {alpha!r} is out of range: allowed (0, 1]")
        if not (vmax > 0):
            raise ValueError(f"servo vmax = {vmax!r} is out of range: allowed > 0")
        s = self.servo
        s.on[group], s.target[group], s.direction[group] = 1, float(target_force), d / norm
        s.alpha[group], s.vmax[group] = alpha, vmax

    def wall_force(self, segment: int) -> np.ndarray:
        """Force (N/m) the particles exerted on one wall segment during the last step."""
        if not (0 <= int(segment) < self.walls.n):
            raise ValueError(f"wall segment = {segment} is unknown: allowed 0..{self.walls.n - 1}")
        return self.walls.wall_force[segment].copy()

    def group_force(self, group: int) -> np.ndarray:
        """Force (N/m) the particles exerted on wall ``group`` during the last step."""
        self.walls.check_group(group)
        return self.walls.group_force[group].copy()

    # ------------------------------------------------------------------ bonds
    def install_bonds(self, gap: float = 0.0, materials=None) -> int:
        """Bond every touching pair (gap <= ``gap``) whose contact law has bonds and whose
        mixed cb strengths are > 0.

        ``materials`` optionally restricts bonding to pairs where both particles have one
        of the given material ids. Returns the number of new bonds.
        """
        self._refresh_materials()
        if self._stale:
            self.rebuild()
        p, c = self.particles, self.contacts
        pi, pj = c.pair_i(), c.pp_j
        dist = np.hypot(*(p.pos[pj] - p.pos[pi]).T)
        touching = dist - p.radius[pi] - p.radius[pj] <= gap
        a, b = p.material[pi], p.material[pj]
        laws = self._table[LAW_ROW, a, b]
        bonding = np.isin(laws, [law.law_id for law in LAWS.values() if law.bonds])
        strong = bonding & (self._table[4, a, b] > 0) & (self._table[5, a, b] > 0)
        ok = touching & strong & (c.pp_bond == 0)
        if materials is not None:
            allowed = np.isin(a, list(materials)) & np.isin(b, list(materials))
            ok &= allowed
        c.pp_bond[ok] = 1
        return int(ok.sum())

    @property
    def bond_count(self) -> int:
        return int(self.contacts.pp_bond.sum(dtype=np.int64))

    # ------------------------------------------------------------------ running
    def cycle(self, nsteps: int, callback=None, every: int = 1000, progress=None) -> int:
        """Run ``nsteps`` steps; call ``callback(sim)`` every ``every`` steps.

        A callback returning True stops the run early. ``progress`` may be a tqdm bar
        (it is advanced by the steps done). Returns the number of steps run.
        """
        if int(nsteps) != nsteps or nsteps < 0:
            raise ValueError(f"cycle nsteps = {nsteps!r} must be a whole number >= 0")
        if every < 1:
            raise ValueError(f"cycle every = {every!r} must be >= 1")
        announce_compilation()
        # None means all cores, not whatever the previous simulation left set
        numba.set_num_threads(int(self.threads) if self.threads is not None
                              else numba.config.NUMBA_NUM_THREADS)
        self._refresh_materials()
        done = 0
        nsteps = int(nsteps)
        while done < nsteps:
            if self._stale:
                self.rebuild()
            to_callback = every - (self.step % every) if callback is not None else nsteps
            chunk = min(nsteps - done, to_callback)
            status, ran, bad = self._run(chunk)
            done += ran
            self.step += ran
            self.time += ran * self.dt
            if progress is not None:
                progress.update(ran)
            if status == K.NEEDS_REBUILD:
                self._stale = True
            elif status != K.OK:
                self._raise_blowup(status, bad)
            if callback is not None and self.step % every == 0:
                if callback(self):
                    break
        return done

    def _run(self, nsteps: int):
        p, w, c, s = self.particles, self.walls, self.contacts, self.servo
        half_skin2 = (0.5 * self.skin) ** 2
        domain = np.array(self.domain)
        return K.run_steps(
            nsteps, numba.get_num_threads(), self.dt, self.gravity[0], self.gravity[1],
            self.density_scale, half_skin2, domain, self._table, self._damp,
            p.pos, p.vel, p.spin, p.radius, p.mass, p.inertia, p.material, p.fixity,
            w.p1, w.p2, w.group, w.material, w.wall_force, w.group_vel, w.group_force,
            w.group_stiffness,
            s.on, s.target, s.direction, s.alpha, s.vmax,
            c.pp_start, self._pp_i, c.pp_j, c.pp_fs, c.pp_mr, c.pp_bond, c.pp_fn,
            c.pw_start, self._pw_i, c.pw_w, c.pw_fs, c.pw_mr, c.pw_fn, c.pw_bond, c.ref_pos,
            c.ref_p1,
            self._rows, self._ovf_start, self._jmax, self._first, self._ovf, *self._pw_out,
            self.force, self.torque, self._chunk_disp2)

    def _raise_blowup(self, status: int, bad: int) -> None:
        p = self.particles
        raise SimulationError(
            f"simulation stopped at step {self.step} (t = {self.time:.6g} s): "
            f"{_CAUSES[status]} — particle {int(p.ident[bad])} (current index {bad}) at "
            f"x = {p.pos[bad].tolist()}, v = {p.vel[bad].tolist()}, dt = {self.dt:.3e} s, "
            f"domain = {self.domain}. Check the timestep, stiffness and wall speeds.")

    # ------------------------------------------------------------------ diagnostics
    def contact_count(self) -> int:
        """Number of active particle–particle contacts (overlapping or bonded)."""
        c = self.contacts
        return int(np.count_nonzero((c.pp_fn != 0) | (c.pp_bond != 0)))

    def unbalanced_force_ratio(self) -> float:
        """Mean unbalanced force over mean contact force (PFC's mechanical ratio)."""
        c, p = self.contacts, self.particles
        free = p.fixity != 7
        fc = np.concatenate([np.hypot(c.pp_fn, c.pp_fs), np.hypot(c.pw_fn, c.pw_fs)])
        fc = fc[fc > 0]
        if fc.size == 0 or not free.any():
            return 0.0 if not free.any() else math.inf
        return float(np.hypot(*self.force[free].T).mean() / fc.mean())

    def relax(self, ratio: float = 1e-4, max_steps: int = 200_000, check_every: int = 200,
              progress=None) -> bool:
        """Cycle until the mean unbalanced-force ratio drops below ``ratio``."""
        state = {"ok": False}

        def check(sim):
            state["ok"] = sim.unbalanced_force_ratio() < ratio
            return state["ok"]

        self.cycle(max_steps, callback=check, every=check_every, progress=progress)
        return state["ok"]

    def kinetic_energy(self) -> float:
        p = self.particles
        return float(0.5 * np.sum(self.mass_inertial * np.sum(p.vel**2, axis=1))
                     + 0.5 * np.sum(p.inertia * self.density_scale * p.spin**2))

    def momentum(self) -> np.ndarray:
        return (self.mass_inertial[:, None] * self.particles.vel).sum(axis=0)

    def strain_energy(self) -> float:
        """Elastic energy in particle–particle and particle–wall springs (J/m)."""
        from .energy import strain_energy
        return strain_energy(self)

    # ------------------------------------------------------------------ checkpoints
    #: scalar settings and counters that a restored run needs, beside the arrays
    STATE_SCALARS = ("dt", "safety", "skin", "density_scale", "sort_every", "time", "step",
                     "rebuilds", "rebuilds_since_sort", "lost_bonds", "threads", "block_rows")

    def export_state(self) -> tuple[dict, dict]:
        """(JSON-ready metadata, named arrays): everything later steps depend on, so that
        :meth:`from_state` continues bit-identically. The checkpoint file format is
        :mod:`dem.checkpoint`'s business; this is the simulation's."""
        meta = {"gravity": list(self.gravity), "domain": list(self.domain),
                "dt_fixed": self._dt_fixed, "stale": self._stale,
                "materials": self.materials.to_json(),
                **{k: getattr(self, k) for k in self.STATE_SCALARS}}
        arrays = {**_fields(self.particles, "p"), **_fields(self.walls, "w"),
                  **_fields(self.contacts, "c"), **_fields(self.servo, "s"),
                  "force": self.force, "torque": self.torque}
        return meta, arrays

    @classmethod
    def from_state(cls, meta: dict, arrays) -> "Simulation":
        """The simulation :meth:`export_state` described (arrays are copied)."""
        def build(kind, prefix):
            return kind(**{f.name: np.array(arrays[f"{prefix}.{f.name}"], copy=True)
                           if f"{prefix}.{f.name}" in arrays else _missing(prefix, f.name)
                           for f in fields(kind)})

        def _missing(prefix, name):
            # checkpoints written before wall bonds existed: every wall contact unbonded
            # (touching or not is found again at the next step; their walls never bond)
            if (prefix, name) == ("c", "pw_bond"):
                return np.full(np.asarray(arrays["c.pw_w"]).shape[0], WALL_TOUCHING, np.uint8)
            raise KeyError(f"checkpoint array {prefix}.{name} is missing")

        sim = cls(build(Particles, "p"), build(Walls, "w"), Materials.from_json(meta["materials"]),
                  gravity=tuple(meta["gravity"]), dt=meta["dt"] if meta["dt_fixed"] else None,
                  safety=meta["safety"], skin=meta["skin"], density_scale=meta["density_scale"],
                  domain=tuple(meta["domain"]), sort_every=meta["sort_every"],
                  threads=meta["threads"], servo=build(Servo, "s"),
                  # checkpoints written before block_rows existed get the default
                  block_rows=meta.get("block_rows", K.CHUNK_ROWS),
                  contacts=build(Contacts, "c"))
        for k in ("dt", "time", "step", "rebuilds", "rebuilds_since_sort", "lost_bonds"):
            setattr(sim, k, meta[k])
        sim._stale = meta["stale"]
        sim.force = np.array(arrays["force"], copy=True)
        sim.torque = np.array(arrays["torque"], copy=True)
        sim._alloc_work()
        return sim

    def save(self, path) -> None:
        """Checkpoint to ``path`` (.npz, written atomically)."""
        checkpoint.write(path, *self.export_state())

    @classmethod
    def load(cls, path) -> "Simulation":
        return cls.from_state(*checkpoint.read(path))
