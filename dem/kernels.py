"""Njit kernels: pair forces, wall forces, force gathering + integration, the step loop.

Race-free by construction: each pair's force is written to its own slot of a per-pair
array; each particle then gathers its forces through its CSR row (pairs where it is i)
and the transposed incidence (pairs where it is j). No atomics and no reductions whose
order depends on threads, so results are identical for any thread count.

Time integration is PFC's centred difference (leapfrog): velocities live at half steps,
v(t+dt/2) = v(t−dt/2) + (F + F_damp)/m·dt, x(t+dt) = x(t) + v(t+dt/2)·dt.
"""
from __future__ import annotations

import math

from numba import njit, prange

from .laws import linear_bond_rolling

# status codes returned by run_steps
OK, NEEDS_REBUILD, ERR_NAN, ERR_SPEED, ERR_ESCAPE = 0, 1, 2, 3, 4
# rows of the pair table (see materials.PAIR_FIELDS)
T_EMOD, T_KRATIO, T_FRIC, T_RR, T_CBT, T_CBS, T_BETA = range(7)
GUARD_EVERY = 10  # steps between blow-up checks
T_INV_KRATIO = 7  # appended by Simulation: 1/kratio, to save a division per contact


# fast-math without the no-NaN/no-inf assumptions, so blow-up checks still see NaNs
FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}


@njit(parallel=True, cache=True, fastmath=FAST)
def pair_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                pp_start, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, pp_out):
    """Particle–particle contact forces into per-pair slots.

    ``pp_out`` is (m, 4): force on i (x, y), torque on i, torque on j — interleaved so the
    gather reads one cache line per pair.
    """
    n = radius.shape[0]
    for i in prange(n):
        xi = pos[i, 0]
        yi = pos[i, 1]
        ri = radius[i]
        vxi = vel[i, 0]
        vyi = vel[i, 1]
        wi = spin[i]
        mati = material[i]
        for k in range(pp_start[i], pp_start[i + 1]):
            j = pp_j[k]
            dx = pos[j, 0] - xi
            dy = pos[j, 1] - yi
            rj = radius[j]
            rsum = ri + rj
            d2 = dx * dx + dy * dy
            bonded = pp_bond[k] != 0
            if (d2 >= rsum * rsum and not bonded) or d2 == 0.0:
                pp_fs[k] = 0.0
                pp_mr[k] = 0.0
                pp_fn[k] = 0.0
                pp_out[k, 0] = 0.0
                pp_out[k, 1] = 0.0
                pp_out[k, 2] = 0.0
                pp_out[k, 3] = 0.0
                continue
            d = math.sqrt(d2)
            inv_d = 1.0 / d
            nx = dx * inv_d
            ny = dy * inv_d
            overlap = rsum - d
            ai = ri - 0.5 * overlap
            aj = rj - 0.5 * overlap
            dvx = vel[j, 0] - vxi
            dvy = vel[j, 1] - vyi
            vn = -(dvx * nx + dvy * ny)
            vt = -dvx * ny + dvy * nx - (wi * ai + spin[j] * aj)
            matj = material[j]
            area = 2.0 * min(ri, rj)
            inv_rsum = 1.0 / rsum
            kn = area * table[T_EMOD, mati, matj] * inv_rsum
            ks = kn * table[T_INV_KRATIO, mati, matj]
            beta = table[T_BETA, mati, matj]
            c_visc = 0.0
            if beta > 0.0:
                meff = mass_in[i] * mass_in[j] / (mass_in[i] + mass_in[j])
                c_visc = 2.0 * beta * math.sqrt(meff * kn)
            rr = table[T_RR, mati, matj]
            reff = ri * rj * inv_rsum
            kr = ks * reff * reff if rr > 0.0 else 0.0
            fn, fs, mr, b, _ = linear_bond_rolling(
                overlap, vn, vt, spin[j] - wi, dt, kn, ks, c_visc, table[T_FRIC, mati, matj],
                kr, rr * reff, table[T_CBT, mati, matj] * area, table[T_CBS, mati, matj] * area,
                pp_fs[k], pp_mr[k], bonded)
            pp_fn[k] = fn
            pp_fs[k] = fs
            pp_mr[k] = mr
            pp_bond[k] = 1 if b else 0
            pp_out[k, 0] = -fn * nx - fs * ny
            pp_out[k, 1] = -fn * ny + fs * nx
            pp_out[k, 2] = ai * fs + mr
            pp_out[k, 3] = aj * fs - mr


@njit(inline="always", cache=True)
def closest_on_segment(px, py, ax, ay, bx, by):
    """Closest point to (px, py) on segment a–b (rounded ends: clamps to the end points)."""
    ex = bx - ax
    ey = by - ay
    s = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
    if s < 0.0:
        s = 0.0
    elif s > 1.0:
        s = 1.0
    return ax + s * ex, ay + s * ey


@njit(parallel=True, cache=True, fastmath=FAST)
def wall_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                p1, p2, wgroup, wmaterial, group_vel,
                pw_start, pw_w, pw_fs, pw_mr, pw_fn, pw_fx, pw_fy, pw_t, pw_kn):
    """Particle–wall contact forces (force and torque on the particle) per wall pair.

    A wall group is one rigid body: where a disc touches it at a vertex shared by two of
    its segments (a convex corner such as a pile tip), both segments report the same
    contact. Such an end-point contact is dropped when the disc is closer to another
    segment of the same group, or exactly as close to one added earlier (lower index), so
    the body feels one contact, not two.
    """
    n = radius.shape[0]
    for i in prange(n):
        for k in range(pw_start[i], pw_start[i + 1]):
            w = pw_w[k]
            r = radius[i]
            qx, qy, t, d = _segment_distance(pos[i, 0], pos[i, 1], w, p1, p2)
            dx = qx - pos[i, 0]
            dy = qy - pos[i, 1]
            if d < r and (t == 0.0 or t == 1.0):
                if _closer_in_group(pos[i, 0], pos[i, 1], d, k, w, pw_start[i],
                                    pw_start[i + 1], pw_w, p1, p2, wgroup):
                    d = r  # duplicate of the contact with the neighbouring segment
            if d >= r or d == 0.0:
                pw_fs[k] = 0.0
                pw_mr[k] = 0.0
                pw_fn[k] = 0.0
                pw_fx[k] = 0.0
                pw_fy[k] = 0.0
                pw_t[k] = 0.0
                pw_kn[k] = 0.0
                continue
            nx = dx / d
            ny = dy / d
            overlap = r - d
            ai = r - 0.5 * overlap
            g = wgroup[w]
            dvx = group_vel[g, 0] - vel[i, 0]
            dvy = group_vel[g, 1] - vel[i, 1]
            vn = -(dvx * nx + dvy * ny)
            vt = -dvx * ny + dvy * nx - spin[i] * ai
            mati = material[i]
            matw = wmaterial[w]
            kn = 2.0 * table[T_EMOD, mati, matw]  # A = 2r, L = r
            ks = kn * table[T_INV_KRATIO, mati, matw]
            beta = table[T_BETA, mati, matw]
            c_visc = 2.0 * beta * math.sqrt(mass_in[i] * kn) if beta > 0.0 else 0.0
            rr = table[T_RR, mati, matw]
            kr = ks * r * r if rr > 0.0 else 0.0
            fn, fs, mr, _, _ = linear_bond_rolling(
                overlap, vn, vt, -spin[i], dt, kn, ks, c_visc, table[T_FRIC, mati, matw],
                kr, rr * r, 0.0, 0.0, pw_fs[k], pw_mr[k], False)
            pw_fn[k] = fn
            pw_fs[k] = fs
            pw_mr[k] = mr
            pw_fx[k] = -fn * nx - fs * ny
            pw_fy[k] = -fn * ny + fs * nx
            pw_t[k] = ai * fs + mr
            pw_kn[k] = kn


@njit(inline="always", cache=True)
def _segment_distance(x, y, w, p1, p2):
    """(closest point x, y, its clamped parameter t in [0, 1], distance) for segment w."""
    ax, ay = p1[w, 0], p1[w, 1]
    ex, ey = p2[w, 0] - ax, p2[w, 1] - ay
    t = ((x - ax) * ex + (y - ay) * ey) / (ex * ex + ey * ey)
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    qx, qy = ax + t * ex, ay + t * ey
    return qx, qy, t, math.sqrt((qx - x) * (qx - x) + (qy - y) * (qy - y))


@njit(inline="always", cache=True)
def _closer_in_group(x, y, d, k, w, start, end, pw_w, p1, p2, wgroup):
    """Another contact of this disc with the same wall group that is closer (or as close
    on a segment with a lower index)?"""
    for k2 in range(start, end):
        w2 = pw_w[k2]
        if k2 == k or wgroup[w2] != wgroup[w]:
            continue
        d2 = _segment_distance(x, y, w2, p1, p2)[3]
        if d2 < d or (d2 == d and w2 < w):
            return True
    return False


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
    if v > 0.0:
        return f - damp * abs(f)
    if v < 0.0:
        return f + damp * abs(f)
    return f


@njit(parallel=True, cache=True, fastmath=FAST)
def gather_integrate(pos, vel, spin, radius, mass, inertia, material, fixity, damp_mat,
                     dt, gx, gy, inertia_scale,
                     pp_start, pp_out, in_start, in_pair,
                     pw_start, pw_fx, pw_fy, pw_t, force, torque, ref_pos, chunk_disp2):
    """Gather per-particle forces, apply gravity and local damping, advance one step.

    Writes the unbalanced force/torque (before damping) to ``force``/``torque`` and the
    largest squared displacement since the last rebuild per chunk of particles.
    """
    n = radius.shape[0]
    nchunk = chunk_disp2.shape[0]
    for c in prange(nchunk):
        lo = c * n // nchunk
        hi = (c + 1) * n // nchunk
        dmax = 0.0
        for i in range(lo, hi):
            fx = 0.0
            fy = 0.0
            tq = 0.0
            for k in range(pp_start[i], pp_start[i + 1]):
                fx += pp_out[k, 0]
                fy += pp_out[k, 1]
                tq += pp_out[k, 2]
            for q in range(in_start[i], in_start[i + 1]):
                k = in_pair[q]
                fx -= pp_out[k, 0]
                fy -= pp_out[k, 1]
                tq += pp_out[k, 3]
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
            damp = damp_mat[material[i]]
            fix = fixity[i]
            vx = vel[i, 0]
            vy = vel[i, 1]
            w = spin[i]
            m_in = m * inertia_scale
            if (fix & 1) == 0:
                vx += _damped(fx, vx, damp) / m_in * dt
            if (fix & 2) == 0:
                vy += _damped(fy, vy, damp) / m_in * dt
            if (fix & 4) == 0:
                w += _damped(tq, w, damp) / (inertia[i] * inertia_scale) * dt
            x = pos[i, 0] + vx * dt
            y = pos[i, 1] + vy * dt
            vel[i, 0] = vx
            vel[i, 1] = vy
            spin[i] = w
            pos[i, 0] = x
            pos[i, 1] = y
            ex = x - ref_pos[i, 0]
            ey = y - ref_pos[i, 1]
            d2 = ex * ex + ey * ey
            if d2 > dmax:
                dmax = d2
        chunk_disp2[c] = dmax


@njit(parallel=True, cache=True)  # no fast-math: NaN tests must stay exact
def find_blowup(pos, vel, spin, radius, dt, domain, chunk_bad, chunk_code):
    """First particle per chunk that blew up: NaN/inf (2), more than a quarter radius per
    step (3), or outside ``domain`` (4). Writes -1 where a chunk is healthy."""
    n = radius.shape[0]
    nchunk = chunk_bad.shape[0]
    for c in prange(nchunk):
        chunk_bad[c] = -1
        chunk_code[c] = 0
        for i in range(c * n // nchunk, (c + 1) * n // nchunk):
            x = pos[i, 0]
            y = pos[i, 1]
            vx = vel[i, 0]
            vy = vel[i, 1]
            r = radius[i]
            code = 0
            if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(vx + vy + spin[i])):
                code = ERR_NAN
            elif (vx * vx + vy * vy) * dt * dt > 0.0625 * r * r:
                code = ERR_SPEED
            elif x < domain[0] or y < domain[1] or x > domain[2] or y > domain[3]:
                code = ERR_ESCAPE
            if code:
                chunk_bad[c] = i
                chunk_code[c] = code
                break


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
def run_steps(nsteps, dt, gx, gy, inertia_scale, half_skin2, domain, table, damp_mat,
              pos, vel, spin, radius, mass, inertia, material, fixity,
              p1, p2, wgroup, wmaterial, wall_force, group_vel, group_force, group_stiffness,
              servo_on, servo_target, servo_dir, servo_alpha, servo_vmax,
              pp_start, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, in_start, in_pair,
              pw_start, pw_w, pw_fs, pw_mr, pw_fn, ref_pos, ref_p1,
              pp_out, pw_fx, pw_fy, pw_t, pw_kn,
              force, torque, chunk_disp2, chunk_bad, chunk_code):
    """Advance up to ``nsteps`` steps. Returns (status, steps_done, particle).

    Stops early with NEEDS_REBUILD as soon as a particle moved more than skin/2 since the
    last rebuild (or a wall did), before the stale list could miss a contact, and with an
    ERR_* status when a particle blew up (the particle index is returned).
    """
    mass_in = mass * inertia_scale
    for s in range(nsteps):
        pair_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                    pp_start, pp_j, pp_fs, pp_mr, pp_bond, pp_fn, pp_out)
        wall_forces(pos, vel, spin, radius, mass_in, material, table, dt,
                    p1, p2, wgroup, wmaterial, group_vel,
                    pw_start, pw_w, pw_fs, pw_mr, pw_fn, pw_fx, pw_fy, pw_t, pw_kn)
        accumulate_walls(pw_w, pw_fx, pw_fy, pw_kn, wgroup, wall_force, group_force,
                         group_stiffness)
        gather_integrate(pos, vel, spin, radius, mass, inertia, material, fixity, damp_mat,
                         dt, gx, gy, inertia_scale,
                         pp_start, pp_out, in_start, in_pair,
                         pw_start, pw_fx, pw_fy, pw_t, force, torque, ref_pos, chunk_disp2)
        servo_update(dt, group_force, group_stiffness, group_vel, servo_on, servo_target,
                     servo_dir, servo_alpha, servo_vmax)
        wall_d2 = move_walls(dt, p1, p2, wgroup, group_vel, ref_p1)
        rebuild = chunk_disp2.max() > half_skin2 or wall_d2 > half_skin2
        # a blow-up spreads NaN or runs away within a few steps, so checking every
        # GUARD_EVERY steps (and before every return) is enough and keeps the loop lean
        if rebuild or (s + 1) % GUARD_EVERY == 0 or s + 1 == nsteps:
            find_blowup(pos, vel, spin, radius, dt, domain, chunk_bad, chunk_code)
            for c in range(chunk_bad.shape[0]):
                if chunk_bad[c] >= 0:
                    return chunk_code[c], s + 1, chunk_bad[c]
        if rebuild:
            return NEEDS_REBUILD, s + 1, -1
    return OK, nsteps, -1
