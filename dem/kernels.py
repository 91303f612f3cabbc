"""Njit kernels: pair forces, wall forces, force summation + integration, the step loop.

Forces are summed without atomics and in an order that does not depend on the thread
count. Particles are cut into ``nchunk`` consecutive row blocks (:func:`chunk_count` and
:func:`chunking`: functions of the pair list and ``Simulation.block_rows`` only). Pairs
are stored i < j in ascending rows, so a block's pairs touch its own particles and,
through j, a short band of particles just after it. Each block adds its pairs' forces in
pair order straight onto its own particles and, for j beyond the block, into its private
overflow rows; integration then adds, per particle, the overflow rows of the earlier
blocks that reach it, in block order. One thread runs the blocks one after another,
several run them in parallel: the same numbers. A system of up to ``CHUNK_ROWS``
particles is one block, which is plain pair-order scatter.

The per-contact arithmetic lives in helpers that take and return scalars only: handing
an array to a function costs atomic reference-count updates per array and call in serial
code (a 10× slower step at 800 discs), so functions that take arrays are called once per
step or per chunk of work, never per contact.

Time integration is PFC's centred difference (leapfrog): velocities live at half steps,
v(t+dt/2) = v(t−dt/2) + (F + F_damp)/m·dt, x(t+dt) = x(t) + v(t+dt/2)·dt.
"""
# Imported as jackdem.dem (since the namespace move). Numba's on-disk cache (cache=True)
# pickles references by module name, and keys its entries on this file's size and
# time, so this line also retires caches made under the old bare name `dem`.

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .constants import WALL_APART, WALL_BONDED, WALL_TOUCHING
from .contact_laws import HERTZ, LINEARCBOND, RRLINEAR, RRLINEARCBOND
from .laws import hertz, linear_bond_rolling, pair_kn, pair_rbar, wall_kn

# status codes returned by run_steps
OK, NEEDS_REBUILD, ERR_NAN, ERR_SPEED, ERR_ESCAPE = 0, 1, 2, 3, 4
# rows of the pair table (see parameters.PAIR_FIELDS), then the pair's law id
T_EMOD, T_KRATIO, T_FRIC, T_RR, T_CBT, T_CBS, T_BETA, T_HZ_SHEAR, T_HZ_POISS, T_LAW = range(10)
GUARD_EVERY = 10  # steps between blow-up checks
T_INV_KRATIO = 10  # appended by Simulation: 1/kratio, to save a division per contact


# fast-math without the no-NaN/no-inf assumptions, so blow-up checks still see NaNs, and
# without reassociation, which vectorised the 2–6-term force sums into slower code
FAST = {"nsz", "arcp", "contract", "afn"}


@njit(inline="always", cache=True)
def has_bonds(law):
    return law == LINEARCBOND or law == RRLINEARCBOND


@njit(inline="always", cache=True)
def has_rolling(law):
    return law == RRLINEAR or law == RRLINEARCBOND


@njit(inline="always", cache=True, fastmath=FAST)
def _pair_law(dx, dy, d2, ri, rj, dvx, dvy, wi, wj, mi, mj, emod, inv_kratio, beta, rr,
              fric, cb_tens, cb_shears, dt, fs, mr, bonded, law):
    """One particle pair in contact (or bonded): j sits at (dx, dy) from i, d2 = dx² + dy²
    > 0, and moves at (dvx, dvy) relative to it; ``law`` is the pair's contact law id
    (dem.contact_laws), which decides which parts of the update act.

    Linear family: stiffness from PFC's deformability, kn = A·E*/L with A = 2·min(r) and
    L = ri + rj; bonds and the rolling moment only where the law has them (a Hertz pair
    goes to :func:`_hertz_pair`). Returns (fn, fs, mr, bonded, fx, fy, ti, tj): the new
    history, the force (fx, fy) on i (j gets its opposite) and the torques on i and j.
    """
    rsum = ri + rj
    d = math.sqrt(d2)
    inv_d = 1.0 / d
    nx = dx * inv_d
    ny = dy * inv_d
    overlap = rsum - d
    ai = ri - 0.5 * overlap
    aj = rj - 0.5 * overlap
    vn = -(dvx * nx + dvy * ny)
    vt = -dvx * ny + dvy * nx - (wi * ai + wj * aj)
    area = 2.0 * min(ri, rj)
    kn = pair_kn(ri, rj, emod)
    ks = kn * inv_kratio
    c_visc = 0.0
    if beta > 0.0:
        c_visc = 2.0 * beta * math.sqrt(mi * mj / (mi + mj) * kn)
    reff = pair_rbar(ri, rj)
    kr = ks * reff * reff if rr > 0.0 and has_rolling(law) else 0.0
    fn, fs, mr, b, _ = linear_bond_rolling(
        overlap, vn, vt, wj - wi, dt, kn, ks, c_visc, fric, kr, rr * reff,
        cb_tens * area, cb_shears * area, fs, mr, bonded and has_bonds(law))
    return fn, fs, mr, b, -fn * nx - fs * ny, -fn * ny + fs * nx, ai * fs + mr, aj * fs - mr


@njit(inline="always", cache=True, fastmath=FAST)
def _hertz_pair(dx, dy, d2, ri, rj, dvx, dvy, wi, wj, mi, mj, beta, fric, dt, fs, hz_g,
                hz_nu):
    """:func:`_pair_law` for a Hertz pair (no bonds, no rolling moment)."""
    d = math.sqrt(d2)
    nx = dx / d
    ny = dy / d
    overlap = ri + rj - d
    ai = ri - 0.5 * overlap
    aj = rj - 0.5 * overlap
    vn = -(dvx * nx + dvy * ny)
    vt = -dvx * ny + dvy * nx - (wi * ai + wj * aj)
    fn, fs, _, _ = hertz(overlap, vn, vt, dt, pair_rbar(ri, rj), hz_g, hz_nu, beta,
                         mi * mj / (mi + mj), fric, fs)
    return fn, fs, 0.0, False, -fn * nx - fs * ny, -fn * ny + fs * nx, ai * fs, aj * fs


#: particles per row block; a system up to this size is one block (plain scatter)
CHUNK_ROWS = 2048


def chunk_count(n: int, block_rows: int = CHUNK_ROWS) -> int:
    """Row blocks for ``n`` particles: 1 up to ``block_rows``, else a multiple of 4 with
    about block_rows/2 to block_rows particles each, so 2 or 4 threads get equal shares.
    Not a function of the thread count: the summation order, hence every number, is the
    same for any number of threads."""
    if n <= block_rows:
        return 1
    return 4 * -(-n // (4 * block_rows))


@njit(cache=True)
def chunking(n, nchunk, pp_start, pp_j):
    """Row blocks of the pair list. Returns (rows, ovf_start, jmax, first):

    * ``rows`` (nchunk+1,): block c owns particles rows[c]..rows[c+1]−1 and their pairs;
    * ``jmax`` (nchunk,): the largest j of block c's pairs (at least its last row);
    * ``ovf_start`` (nchunk+1,): block c's overflow rows, one per particle
      rows[c+1]..jmax[c], are ovf[ovf_start[c]:ovf_start[c+1]];
    * ``first`` (nchunk,): the first block whose overflow reaches into block c.
    """
    rows = np.empty(nchunk + 1, np.int64)
    for c in range(nchunk + 1):
        rows[c] = c * n // nchunk
    jmax = np.empty(nchunk, np.int64)
    ovf_start = np.zeros(nchunk + 1, np.int64)
    for c in range(nchunk):
        top = rows[c + 1] - 1
        for k in range(pp_start[rows[c]], pp_start[rows[c + 1]]):
            if pp_j[k] > top:
                top = pp_j[k]
        jmax[c] = top
        ovf_start[c + 1] = ovf_start[c] + (top - rows[c + 1] + 1)
    first = np.empty(nchunk, np.int64)
    for c in range(nchunk):
        first[c] = c
        for c2 in range(c):
            if jmax[c2] >= rows[c]:
                first[c] = c2
                break
    return rows, ovf_start, jmax, first


@njit(cache=True, fastmath=FAST)
def pair_forces_span(c, rows, ovf_start, pos, vel, spin, radius, mass_in, material, table,
                     dt, pp_start, pp_i, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, ovf, force,
                     torque):
    """Contact forces of row block ``c``'s pairs, updating their history, added in pair
    order onto the block's own particles (``force``/``torque``, zeroed here first) and,
    for a j beyond the block, onto its overflow rows ``ovf`` (fx, fy, torque). A flat
    loop over pairs, not a loop per particle over its few pairs, which costs a
    mispredicted loop exit per particle.
    """
    r0 = rows[c]
    r1 = rows[c + 1]
    base = ovf_start[c] - r1  # overflow row of particle p >= r1: base + p
    for p in range(r0, r1):
        force[p, 0] = 0.0
        force[p, 1] = 0.0
        torque[p] = 0.0
    for q in range(ovf_start[c], ovf_start[c + 1]):
        ovf[q, 0] = 0.0
        ovf[q, 1] = 0.0
        ovf[q, 2] = 0.0
    for k in range(pp_start[r0], pp_start[r1]):
        i = pp_i[k]
        j = pp_j[k]
        dx = pos[j, 0] - pos[i, 0]
        dy = pos[j, 1] - pos[i, 1]
        d2 = dx * dx + dy * dy
        rsum = radius[i] + radius[j]
        bonded = pp_bond[k] != 0
        if (d2 >= rsum * rsum and not bonded) or d2 == 0.0:  # apart (or coincident)
            pp_fn[k] = 0.0
            pp_fs[k] = 0.0
            pp_mr[k] = 0.0
            continue
        a = material[i]
        b = material[j]
        law = table[T_LAW, a, b]
        if law == HERTZ:
            pp_fn[k], pp_fs[k], pp_mr[k], bonded, fx, fy, ti, tj = _hertz_pair(
                dx, dy, d2, radius[i], radius[j], vel[j, 0] - vel[i, 0],
                vel[j, 1] - vel[i, 1], spin[i], spin[j], mass_in[i], mass_in[j],
                table[T_BETA, a, b], table[T_FRIC, a, b], dt, pp_fs[k],
                table[T_HZ_SHEAR, a, b], table[T_HZ_POISS, a, b])
        else:
            pp_fn[k], pp_fs[k], pp_mr[k], bonded, fx, fy, ti, tj = _pair_law(
                dx, dy, d2, radius[i], radius[j], vel[j, 0] - vel[i, 0],
                vel[j, 1] - vel[i, 1], spin[i], spin[j], mass_in[i], mass_in[j],
                table[T_EMOD, a, b], table[T_INV_KRATIO, a, b], table[T_BETA, a, b],
                table[T_RR, a, b], table[T_FRIC, a, b], table[T_CBT, a, b],
                table[T_CBS, a, b], dt, pp_fs[k], pp_mr[k], bonded, law)
        pp_bond[k] = 1 if bonded else 0
        force[i, 0] += fx
        force[i, 1] += fy
        torque[i] += ti
        if j < r1:
            force[j, 0] -= fx
            force[j, 1] -= fy
            torque[j] += tj
        else:
            q = base + j
            ovf[q, 0] -= fx
            ovf[q, 1] -= fy
            ovf[q, 2] += tj


# the per-block tasks hand arrays over, which costs reference-count updates that the
# threads contend for, so the blocks are few and large (see chunk_count)
@njit(parallel=True, cache=True)
def pair_forces(rows, ovf_start, pos, vel, spin, radius, mass_in, material, table, dt,
                pp_start, pp_i, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, ovf, force, torque):
    """Particle–particle contact forces of all row blocks, blocks in parallel."""
    for c in prange(rows.shape[0] - 1):
        pair_forces_span(c, rows, ovf_start, pos, vel, spin, radius, mass_in, material,
                         table, dt, pp_start, pp_i, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, ovf,
                         force, torque)


@njit(inline="always", cache=True)
def segment_distance(x, y, ax, ay, bx, by):
    """Closest point (qx, qy) to (x, y) on segment a–b, its clamped parameter t in [0, 1]
    and the distance (rounded ends: the point clamps to the end points)."""
    ex = bx - ax
    ey = by - ay
    t = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    qx = ax + t * ex
    qy = ay + t * ey
    return qx, qy, t, math.sqrt((qx - x) * (qx - x) + (qy - y) * (qy - y))


@njit(cache=True)
def _closer_in_group(x, y, d, k, w, start, end, pw_w, p1, p2, wgroup):
    """Another contact of this disc with the same wall group that is closer (or as close
    on a segment with a lower index)?"""
    for k2 in range(start, end):
        w2 = pw_w[k2]
        if k2 == k or wgroup[w2] != wgroup[w]:
            continue
        d2 = segment_distance(x, y, p1[w2, 0], p1[w2, 1], p2[w2, 0], p2[w2, 1])[3]
        if d2 < d or (d2 == d and w2 < w):
            return True
    return False


@njit(cache=True, fastmath=FAST)
def wall_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                p1, p2, wgroup, wmaterial, group_vel,
                pw_start, pw_i, pw_w, pw_fs, pw_mr, pw_fn, pw_bond, pw_fx, pw_fy, pw_t, pw_kn):
    """Particle–wall contact forces (force and torque on the particle) per wall pair.

    Serial: wall pairs are few (the boundary layer of discs), so a parallel region would
    cost more to launch than it saves.

    A wall group is one rigid body: where a disc touches it at a vertex shared by two of
    its segments (a convex corner such as a pile tip), both segments report the same
    contact. Such an end-point contact is dropped when the disc is closer to another
    segment of the same group, or exactly as close to one added earlier (lower index), so
    the body feels one contact, not two.

    Wall bonds (PFC's linearcbond on a ball–facet contact): where the pair's law has bonds
    and the pair table gives it both bond strengths > 0, a contact is bonded at
    the step it forms (``pw_bond``: apart -> bonded). It then carries tension and breaks
    as a particle bond does; a broken one stays unbonded while the disc touches the wall
    (touching) and can bond again only after it has left it (apart). A moving wall (a
    pile) thus bonds to the soil it meets, and the soil's adhesion must be broken as the
    wall slides past. A bond does not follow a disc round a corner of a wall group: the
    contact then passes to the neighbouring segment, unbonded.
    """
    for k in range(pw_w.shape[0]):
        i = pw_i[k]
        w = pw_w[k]
        r = radius[i]
        x = pos[i, 0]
        y = pos[i, 1]
        qx, qy, t, d = segment_distance(x, y, p1[w, 0], p1[w, 1], p2[w, 0], p2[w, 1])
        bonded = pw_bond[k] == WALL_BONDED
        duplicate = False
        if (d < r or bonded) and (t == 0.0 or t == 1.0):
            if _closer_in_group(x, y, d, k, w, pw_start[i], pw_start[i + 1], pw_w, p1, p2,
                                wgroup):
                duplicate = True  # the contact with the neighbouring segment
        if (d >= r and not bonded) or duplicate or d == 0.0:
            pw_bond[k] = WALL_APART
            pw_fs[k] = 0.0
            pw_mr[k] = 0.0
            pw_fn[k] = 0.0
            pw_fx[k] = 0.0
            pw_fy[k] = 0.0
            pw_t[k] = 0.0
            pw_kn[k] = 0.0
            continue
        nx = (qx - x) / d
        ny = (qy - y) / d
        overlap = r - d
        ai = r - 0.5 * overlap
        g = wgroup[w]
        dvx = group_vel[g, 0] - vel[i, 0]
        dvy = group_vel[g, 1] - vel[i, 1]
        vn = -(dvx * nx + dvy * ny)
        vt = -dvx * ny + dvy * nx - spin[i] * ai
        mati = material[i]
        matw = wmaterial[w]
        law = table[T_LAW, mati, matw]
        if law == HERTZ:  # a wall is a body of infinite radius: R* = r
            fn, fs, _, kn = hertz(overlap, vn, vt, dt, r, table[T_HZ_SHEAR, mati, matw],
                                  table[T_HZ_POISS, mati, matw], table[T_BETA, mati, matw],
                                  mass_in[i], table[T_FRIC, mati, matw], pw_fs[k])
            pw_bond[k] = WALL_TOUCHING if overlap > 0.0 else WALL_APART
            pw_fn[k] = fn
            pw_fs[k] = fs
            pw_mr[k] = 0.0
            pw_fx[k] = -fn * nx - fs * ny
            pw_fy[k] = -fn * ny + fs * nx
            pw_t[k] = ai * fs
            pw_kn[k] = kn
            continue
        kn = wall_kn(table[T_EMOD, mati, matw])
        ks = kn * table[T_INV_KRATIO, mati, matw]
        beta = table[T_BETA, mati, matw]
        c_visc = 2.0 * beta * math.sqrt(mass_in[i] * kn) if beta > 0.0 else 0.0
        rr = table[T_RR, mati, matw]
        kr = ks * r * r if rr > 0.0 and has_rolling(law) else 0.0
        cbt = table[T_CBT, mati, matw]
        cbs = table[T_CBS, mati, matw]
        if pw_bond[k] == WALL_APART:  # the contact forms at this step
            bonded = has_bonds(law) and cbt > 0.0 and cbs > 0.0
        area = 2.0 * r  # the ball–wall contact section (1 m thick), as for kn
        fn, fs, mr, bonded, _ = linear_bond_rolling(
            overlap, vn, vt, -spin[i], dt, kn, ks, c_visc, table[T_FRIC, mati, matw],
            kr, rr * r, cbt * area, cbs * area, pw_fs[k], pw_mr[k], bonded)
        if bonded:
            pw_bond[k] = WALL_BONDED
        elif overlap > 0.0:
            pw_bond[k] = WALL_TOUCHING
        else:  # a bond broke in tension: the disc has left the wall
            pw_bond[k] = WALL_APART
        pw_fn[k] = fn
        pw_fs[k] = fs
        pw_mr[k] = mr
        pw_fx[k] = -fn * nx - fs * ny
        pw_fy[k] = -fn * ny + fs * nx
        pw_t[k] = ai * fs + mr
        pw_kn[k] = kn


@njit(cache=True)
def accumulate_walls(pw_w, pw_fx, pw_fy, pw_kn, wgroup, wall_force, group_force,
                     group_stiffness):
    """Sum the reaction on every wall segment and group (serial, fixed order)."""
    wall_force[:, :] = 0.0
    group_force[:, :] = 0.0
    group_stiffness[:] = 0.0
    for k in range(pw_w.shape[0]):
        w = pw_w[k]
        wall_force[w, 0] -= pw_fx[k]
        wall_force[w, 1] -= pw_fy[k]
        group_stiffness[wgroup[w]] += pw_kn[k]
    for w in range(wall_force.shape[0]):
        g = wgroup[w]
        group_force[g, 0] += wall_force[w, 0]
        group_force[g, 1] += wall_force[w, 1]


@njit(cache=True)
def servo_update(dt, group_force, group_stiffness, group_vel, servo_on, servo_target,
                 servo_dir, servo_alpha, servo_vmax):
    """PFC-style servo: remove a fraction alpha of the force error in one step.

    The body moves along ``servo_dir`` (pointing into the sample); the measured
    compressive force is −F·dir. v = alpha·(F_target − F_meas)/(Σkn·dt), clipped to vmax.
    """
    for g in range(servo_on.shape[0]):
        if servo_on[g] == 0:
            continue
        ux = servo_dir[g, 0]
        uy = servo_dir[g, 1]
        f_meas = -(group_force[g, 0] * ux + group_force[g, 1] * uy)
        err = servo_target[g] - f_meas
        k = group_stiffness[g]
        vmax = servo_vmax[g]
        if k > 0.0:
            v = servo_alpha[g] * err / (k * dt)
        else:
            v = vmax if err > 0.0 else -vmax
        if v > vmax:
            v = vmax
        elif v < -vmax:
            v = -vmax
        group_vel[g, 0] = v * ux
        group_vel[g, 1] = v * uy


@njit(inline="always", cache=True)
def _damped(f, v, damp):
    """PFC local damping: f − damp·|f|·sign(v), without a branch on the sign of v."""
    sgn = (v > 0.0) * 1.0 - (v < 0.0) * 1.0
    return f - damp * abs(f) * sgn


@njit(inline="always", cache=True, fastmath=FAST)
def _advance(fx, fy, tq, x, y, vx, vy, w, m_in, i_in, damp, fix, dt):
    """One leapfrog step of a particle under unbalanced force (fx, fy) and torque tq with
    local damping; ``fix`` bits 1/2/4 hold x/y/rotation. Returns (x, y, vx, vy, w)."""
    if (fix & 1) == 0:
        vx += _damped(fx, vx, damp) / m_in * dt
    if (fix & 2) == 0:
        vy += _damped(fy, vy, damp) / m_in * dt
    if (fix & 4) == 0:
        w += _damped(tq, w, damp) / i_in * dt
    return x + vx * dt, y + vy * dt, vx, vy, w


@njit(cache=True, fastmath=FAST)
def integrate_span(c, rows, ovf_start, jmax, first, pos, vel, spin, mass, inertia,
                   material, fixity, damp_mat, dt, gx, gy, inertia_scale, ovf, pw_start,
                   pw_fx, pw_fy, pw_t, force, torque, ref_pos):
    """Sum the forces on row block ``c``'s particles, apply gravity and local damping,
    advance them one step. Returns their largest squared displacement since the last
    rebuild.

    A particle's pair forces are its block's sum (in ``force``/``torque``) plus the
    overflow rows of the earlier blocks that reach it, in block order; wall forces and
    gravity follow. Writes the unbalanced force/torque (before damping) to
    ``force``/``torque``.
    """
    dmax = 0.0
    for i in range(rows[c], rows[c + 1]):
        fx = force[i, 0]
        fy = force[i, 1]
        tq = torque[i]
        for c2 in range(first[c], c):
            if i <= jmax[c2]:
                q = ovf_start[c2] + i - rows[c2 + 1]
                fx += ovf[q, 0]
                fy += ovf[q, 1]
                tq += ovf[q, 2]
        for k in range(pw_start[i], pw_start[i + 1]):
            fx += pw_fx[k]
            fy += pw_fy[k]
            tq += pw_t[k]
        m = mass[i]
        fx += m * gx
        fy += m * gy
        force[i, 0] = fx
        force[i, 1] = fy
        torque[i] = tq
        x, y, vel[i, 0], vel[i, 1], spin[i] = _advance(
            fx, fy, tq, pos[i, 0], pos[i, 1], vel[i, 0], vel[i, 1], spin[i],
            m * inertia_scale, inertia[i] * inertia_scale, damp_mat[material[i]],
            fixity[i], dt)
        pos[i, 0] = x
        pos[i, 1] = y
        ex = x - ref_pos[i, 0]
        ey = y - ref_pos[i, 1]
        dmax = max(dmax, ex * ex + ey * ey)
    return dmax


@njit(parallel=True, cache=True)
def integrate(rows, ovf_start, jmax, first, pos, vel, spin, mass, inertia, material, fixity,
              damp_mat, dt, gx, gy, inertia_scale, ovf, pw_start, pw_fx, pw_fy, pw_t, force,
              torque, ref_pos, chunk_disp2):
    """:func:`integrate_span` of all row blocks in parallel. Returns the largest squared
    displacement."""
    nchunk = rows.shape[0] - 1
    for c in prange(nchunk):
        chunk_disp2[c] = integrate_span(
            c, rows, ovf_start, jmax, first, pos, vel, spin, mass, inertia, material,
            fixity, damp_mat, dt, gx, gy, inertia_scale, ovf, pw_start, pw_fx, pw_fy, pw_t,
            force, torque, ref_pos)
    return chunk_disp2[:nchunk].max()


@njit(cache=True)  # no fast-math: NaN tests must stay exact
def find_blowup(pos, vel, spin, radius, dt, domain):
    """(code, particle) of the first particle that blew up: NaN/inf (ERR_NAN), more than a
    quarter radius per step (ERR_SPEED) or outside ``domain`` (ERR_ESCAPE); (OK, -1) when
    all are healthy. Serial: it runs every GUARD_EVERY steps only."""
    for i in range(radius.shape[0]):
        x = pos[i, 0]
        y = pos[i, 1]
        vx = vel[i, 0]
        vy = vel[i, 1]
        r = radius[i]
        code = OK
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(vx + vy + spin[i])):
            code = ERR_NAN
        elif (vx * vx + vy * vy) * dt * dt > 0.0625 * r * r:
            code = ERR_SPEED
        elif x < domain[0] or y < domain[1] or x > domain[2] or y > domain[3]:
            code = ERR_ESCAPE
        if code != OK:
            return code, i
    return OK, -1


@njit(cache=True)
def move_walls(dt, p1, p2, wgroup, group_vel, ref_p1):
    """Translate walls with their group velocity; return max squared displacement."""
    dmax = 0.0
    for w in range(p1.shape[0]):
        g = wgroup[w]
        vx = group_vel[g, 0] * dt
        vy = group_vel[g, 1] * dt
        p1[w, 0] += vx
        p1[w, 1] += vy
        p2[w, 0] += vx
        p2[w, 1] += vy
        ex = p1[w, 0] - ref_p1[w, 0]
        ey = p1[w, 1] - ref_p1[w, 1]
        d2 = ex * ex + ey * ey
        if d2 > dmax:
            dmax = d2
    return dmax


@njit(cache=True)
def run_steps(nsteps, threads, dt, gx, gy, inertia_scale, half_skin2, domain, table, damp_mat,
              pos, vel, spin, radius, mass, inertia, material, fixity,
              p1, p2, wgroup, wmaterial, wall_force, group_vel, group_force, group_stiffness,
              servo_on, servo_target, servo_dir, servo_alpha, servo_vmax,
              pp_start, pp_i, pp_j, pp_fs, pp_mr, pp_bond, pp_fn,
              pw_start, pw_i, pw_w, pw_fs, pw_mr, pw_fn, pw_bond, ref_pos, ref_p1,
              rows, ovf_start, jmax, first, ovf, pw_fx, pw_fy, pw_t, pw_kn, force, torque,
              chunk_disp2):
    """Advance up to ``nsteps`` steps. Returns (status, steps_done, particle).

    One thread runs the row blocks (see the module note) one after another, more run
    them in parallel; the numbers are the same.

    Stops early with NEEDS_REBUILD as soon as a particle moved more than skin/2 since the
    last rebuild (or a wall did), before the stale list could miss a contact, and with an
    ERR_* status when a particle blew up (the particle index is returned).
    """
    mass_in = mass * inertia_scale
    serial = threads == 1 or rows.shape[0] == 2
    nchunk = rows.shape[0] - 1
    for s in range(nsteps):
        wall_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                    p1, p2, wgroup, wmaterial, group_vel, pw_start, pw_i, pw_w,
                    pw_fs, pw_mr, pw_fn, pw_bond, pw_fx, pw_fy, pw_t, pw_kn)
        accumulate_walls(pw_w, pw_fx, pw_fy, pw_kn, wgroup, wall_force, group_force,
                         group_stiffness)
        if serial:
            for c in range(nchunk):
                pair_forces_span(c, rows, ovf_start, pos, vel, spin, radius, mass_in,
                                 material, table, dt, pp_start, pp_i, pp_j, pp_fs, pp_mr,
                                 pp_bond, pp_fn, ovf, force, torque)
            disp2 = 0.0
            for c in range(nchunk):
                disp2 = max(disp2, integrate_span(
                    c, rows, ovf_start, jmax, first, pos, vel, spin, mass, inertia,
                    material, fixity, damp_mat, dt, gx, gy, inertia_scale, ovf, pw_start,
                    pw_fx, pw_fy, pw_t, force, torque, ref_pos))
        else:
            pair_forces(rows, ovf_start, pos, vel, spin, radius, mass_in, material, table,
                        dt, pp_start, pp_i, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, ovf, force,
                        torque)
            disp2 = integrate(rows, ovf_start, jmax, first, pos, vel, spin, mass, inertia,
                              material, fixity, damp_mat, dt, gx, gy, inertia_scale, ovf,
                              pw_start, pw_fx, pw_fy, pw_t, force, torque, ref_pos,
                              chunk_disp2)
        servo_update(dt, group_force, group_stiffness, group_vel, servo_on, servo_target,
                     servo_dir, servo_alpha, servo_vmax)
        wall_d2 = move_walls(dt, p1, p2, wgroup, group_vel, ref_p1)
        rebuild = disp2 > half_skin2 or wall_d2 > half_skin2
        # a blow-up spreads NaN or runs away within a few steps, so checking every
        # GUARD_EVERY steps (and before every return) is enough and keeps the loop lean
        if rebuild or (s + 1) % GUARD_EVERY == 0 or s + 1 == nsteps:
            code, bad = find_blowup(pos, vel, spin, radius, dt, domain)
            if code != OK:
                return code, s + 1, bad
        if rebuild:
            return NEEDS_REBUILD, s + 1, -1
    return OK, nsteps, -1
