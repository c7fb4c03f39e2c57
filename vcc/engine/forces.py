"""Per-step force kernels: particle pairs and walls, accumulated in fixed point.

Contact forces and torques are summed as int64 multiples of a per-particle quantum: particle i counts
forces in units of q_i = F_scale(R_i) * 2^-50 [N] and torques in units of q_i * R_i [N m], where F_scale(R)
is the normal force at 5 % overlap of a grain of radius R against a wall (ContactModel.force_scale). Integer
addition is associative, so every particle's total is the same whatever the order of its contacts, the
neighbour list or the domain decomposition; with each pair evaluated in a canonical orientation (the smaller
global id is particle i) a run on P ranks is bitwise equal to one rank. A per-particle quantum keeps the
resolution relative to each grain's own forces (~1e-13 at typical overlaps) whatever the size ratio. A
contact above 2^53 quanta (8 F_scale: 40 % overlap) is a runaway; below it, sums of up to 512 contacts
cannot overflow int64. Wall totals use one coarser quantum (2^-44 of the largest grain's F_scale: room for
~10^6 contacts at 5 % overlap).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from vcc.engine.contact.core import contact_force, elastic_energy

FIXED_POINT_BITS = 50
WALL_FIXED_POINT_BITS = 44
# a single contact above this many quanta means a runaway (int64 sums of 2^9 of them stay exact)
_LIMIT = 2.0**53


@njit(cache=True, error_model="numpy", inline="always")
def _to_fixed(value, inv_q):
    # truncation toward zero: one instruction, and symmetric (trunc(-a) = -trunc(a))
    return np.int64(value * inv_q)


@njit(cache=True, error_model="numpy")
def pair_forces(pair_p, pair_q, k0, k1, x, shift, v, w, radius, mass, mu_r, gid, n_local, ghost_owner,
                p, ht, hr, dt, f_int, t_int, inv_q):
    """Evaluate every candidate pair (ordered gid[pair_p] < gid[pair_q], the canonical orientation that makes
    a pair's force bitwise the same on every rank holding it) in the range [k0, k1) of the list; return
    (touching pairs, bad).

    inv_q[i] is the inverse force quantum of owned particle i [1/N]; bad is -1, or the row of a particle with
    a contact force beyond the fixed-point range (a runaway).
    """
    # The pair geometry is written out here rather than in a shared inline helper (vcc.analysis.fields repeats it, and
    # tests/test_fields.py checks the two agree): factored into a tuple-returning njit(inline="always")
    # function the benchmark ran 27 % slower (4.68 M -> 3.43 M particle-steps/s, same checksum, 2026-12-14).
    n_contacts = 0
    bad = -1
    for k in range(k0, k1):
        i = pair_p[k]   # the neighbour build orders each pair: gid[i] < gid[j]
        j = pair_q[k]
        dx = (x[j, 0] - x[i, 0]) + (shift[j, 0] - shift[i, 0])
        dy = (x[j, 1] - x[i, 1]) + (shift[j, 1] - shift[i, 1])
        dz = (x[j, 2] - x[i, 2]) + (shift[j, 2] - shift[i, 2])
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rsum * rsum:
            ht[k, 0] = 0.0
            ht[k, 1] = 0.0
            ht[k, 2] = 0.0
            hr[k, 0] = 0.0
            hr[k, 1] = 0.0
            hr[k, 2] = 0.0
            continue
        n_contacts += 1
        dist = math.sqrt(d2)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        overlap = rsum - dist
        # contact-point velocity of j relative to i: (v_j - v_i) - (r_i w_i + r_j w_j) x n
        sx = ri * w[i, 0] + rj * w[j, 0]
        sy = ri * w[i, 1] + rj * w[j, 1]
        sz = ri * w[i, 2] + rj * w[j, 2]
        vx = v[j, 0] - v[i, 0] - (sy * nz - sz * ny)
        vy = v[j, 1] - v[i, 1] - (sz * nx - sx * nz)
        vz = v[j, 2] - v[i, 2] - (sx * ny - sy * nx)
        m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
        mur = min(mu_r[i], mu_r[j])
        fx, fy, fz, mx, my, mz, fn, kn, ex, ey, ez, hx, hy, hz = contact_force(
            p, ht[k, 0], ht[k, 1], ht[k, 2], hr[k, 0], hr[k, 1], hr[k, 2], nx, ny, nz, overlap, vx, vy, vz,
            w[i, 0] - w[j, 0], w[i, 1] - w[j, 1], w[i, 2] - w[j, 2], ri, rj, m_eff, mur, dt)
        ht[k, 0] = ex
        ht[k, 1] = ey
        ht[k, 2] = ez
        hr[k, 0] = hx
        hr[k, 1] = hy
        hr[k, 2] = hz
        # n x F: lever-arm direction of both torques
        cx = ny * fz - nz * fy
        cy = nz * fx - nx * fz
        cz = nx * fy - ny * fx
        ti = i if i < n_local else ghost_owner[i - n_local]
        tj = j if j < n_local else ghost_owner[j - n_local]
        if ti >= 0:
            qi = inv_q[ti]
            if not (abs(fx * qi) < _LIMIT and abs(fy * qi) < _LIMIT and abs(fz * qi) < _LIMIT):
                bad = ti
                continue
            qti = qi / ri
            f_int[ti, 0] += _to_fixed(fx, qi)
            f_int[ti, 1] += _to_fixed(fy, qi)
            f_int[ti, 2] += _to_fixed(fz, qi)
            t_int[ti, 0] += _to_fixed(ri * cx + mx, qti)
            t_int[ti, 1] += _to_fixed(ri * cy + my, qti)
            t_int[ti, 2] += _to_fixed(ri * cz + mz, qti)
        if tj >= 0:
            qj = inv_q[tj]
            if not (abs(fx * qj) < _LIMIT and abs(fy * qj) < _LIMIT and abs(fz * qj) < _LIMIT):
                bad = tj
                continue
            qtj = qj / rj
            f_int[tj, 0] -= _to_fixed(fx, qj)
            f_int[tj, 1] -= _to_fixed(fy, qj)
            f_int[tj, 2] -= _to_fixed(fz, qj)
            t_int[tj, 0] += _to_fixed(rj * cx - mx, qtj)
            t_int[tj, 1] += _to_fixed(rj * cy - my, qtj)
            t_int[tj, 2] += _to_fixed(rj * cz - mz, qtj)
    return n_contacts, bad


# wall kinds in the packed wall table
WALL_PLANE = 0        # particles on the side of the normal; W_RADIUS > 0: a circular opening around the point
WALL_CYLINDER = 1     # particles inside
WALL_CONE = 2         # outside of a cone tip: apex at the point, axis from the apex into the body
WALL_SHAFT = 3        # outside of a cylinder (the penetrometer's sleeve and shaft)
# columns of the wall table (float64 rows)
W_KIND, W_PX, W_PY, W_PZ, W_NX, W_NY, W_NZ, W_RADIUS, W_VX, W_VY, W_VZ, W_VR, W_AMIN, W_AMAX, W_ANGLE = range(15)
W_SIZE = 15


@njit(cache=True, error_model="numpy", inline="always")
def wall_geometry(walls, wi, x, i, ri):
    """Overlap [m], unit normal from particle i to wall wi, and the wall's velocity at the contact [m/s].

    Plane (with an optional opening), cylinder inside (a ring over its span), cone tip (apex, generator,
    base rim) and shaft outside; the one geometry of wall_forces and the stress moments of vcc.analysis.fields.
    """
    kind = walls[wi, W_KIND]
    nx = 0.0
    ny = 0.0
    nz = 0.0
    if kind == WALL_PLANE:
        ax = walls[wi, W_NX]
        ay = walls[wi, W_NY]
        az = walls[wi, W_NZ]
        rx = x[i, 0] - walls[wi, W_PX]
        ry = x[i, 1] - walls[wi, W_PY]
        rz = x[i, 2] - walls[wi, W_PZ]
        gap = rx * ax + ry * ay + rz * az
        overlap = ri - gap
        hole = walls[wi, W_RADIUS]
        if hole > 0.0:
            px = rx - gap * ax
            py = ry - gap * ay
            pz = rz - gap * az
            if px * px + py * py + pz * pz < hole * hole:
                overlap = 0.0
        nx = -ax
        ny = -ay
        nz = -az
        wvx = walls[wi, W_VX]
        wvy = walls[wi, W_VY]
        wvz = walls[wi, W_VZ]
    else:
        ex = walls[wi, W_NX]
        ey = walls[wi, W_NY]
        ez = walls[wi, W_NZ]
        rx = x[i, 0] - walls[wi, W_PX]
        ry = x[i, 1] - walls[wi, W_PY]
        rz = x[i, 2] - walls[wi, W_PZ]
        ra = rx * ex + ry * ey + rz * ez
        rx -= ra * ex
        ry -= ra * ey
        rz -= ra * ez
        rho = math.sqrt(rx * rx + ry * ry + rz * rz)
        if rho > 0.0:
            ux = rx / rho
            uy = ry / rho
            uz = rz / rho
        else:
            ux = 1.0
            uy = 0.0
            uz = 0.0
        big_r = walls[wi, W_RADIUS]
        wvx = walls[wi, W_VX]
        wvy = walls[wi, W_VY]
        wvz = walls[wi, W_VZ]
        if kind == WALL_CYLINDER:
            overlap = ri - (big_r - rho)
            if ra < walls[wi, W_AMIN] or ra >= walls[wi, W_AMAX]:
                overlap = 0.0
            nx = ux
            ny = uy
            nz = uz
            vr = walls[wi, W_VR]
            wvx += vr * nx
            wvy += vr * ny
            wvz += vr * nz
        elif kind == WALL_SHAFT:
            overlap = ri - (rho - big_r)
            if ra < walls[wi, W_AMIN] or ra >= walls[wi, W_AMAX]:
                overlap = 0.0
            nx = -ux
            ny = -uy
            nz = -uz
        elif kind == WALL_CONE:
            alpha = walls[wi, W_ANGLE]
            sa = math.sin(alpha)
            ca = math.cos(alpha)
            tip_h = big_r * ca / sa
            if ra >= tip_h:
                overlap = 0.0
            else:
                t = rho * sa + ra * ca
                if t > 0.0 and t < big_r / sa:
                    overlap = ri - (rho * ca - ra * sa)
                    nx = -ca * ux + sa * ex
                    ny = -ca * uy + sa * ey
                    nz = -ca * uz + sa * ez
                else:
                    if t <= 0.0:
                        dr = -rho
                        da = -ra
                    else:
                        dr = big_r - rho
                        da = tip_h - ra
                    dist = math.sqrt(dr * dr + da * da)
                    overlap = ri - dist
                    if dist > 0.0:
                        nx = (dr * ux + da * ex) / dist
                        ny = (dr * uy + da * ey) / dist
                        nz = (dr * uz + da * ez) / dist
                    else:
                        nx = ex
                        ny = ey
                        nz = ez
        else:
            overlap = -1.0   # a kind this module does not know: no contact (flagged by the force check)
    return overlap, nx, ny, nz, wvx, wvy, wvz


@njit(cache=True, error_model="numpy")
def wall_forces(n_local, x, v, w, radius, mass, mu_r, walls, wall_params, wall_ht, wall_hr, dt,
                f_int, t_int, inv_q, wall_acc, wall_n, inv_qw, inv_qk):
    """Contacts of owned particles with planes and cylinder insides, through the same contact kernel.

    A plane is a point and a unit normal pointing into the granular side; a cylinder is a point on its axis,
    a unit axis, a radius and an axial span (a ring), with particles inside. The wall is the partner j of infinite radius and mass.
    wall_acc[w] accumulates, in fixed point, the force ON wall w (columns 0-2, force quanta), the sum of its
    contacts' normal forces (column 3, force quanta) and of their normal stiffness (column 4, stiffness
    quanta); wall_n counts its contacts. inv_q: per-particle inverse force quanta [1/N]; inv_qw, inv_qk:
    the walls' inverse force [1/N] and stiffness [m/N] quanta. Returns -1 or the row of a runaway particle.
    """
    n_walls = walls.shape[0]
    bad = -1
    for i in range(n_local):
        ri = radius[i]
        for wi in range(n_walls):
            overlap, nx, ny, nz, wvx, wvy, wvz = wall_geometry(walls, wi, x, i, ri)
            if overlap <= 0.0:
                for d in range(3):
                    wall_ht[i, wi, d] = 0.0
                    wall_hr[i, wi, d] = 0.0
                continue
            sx = ri * w[i, 0]
            sy = ri * w[i, 1]
            sz = ri * w[i, 2]
            vx = wvx - v[i, 0] - (sy * nz - sz * ny)
            vy = wvy - v[i, 1] - (sz * nx - sx * nz)
            vz = wvz - v[i, 2] - (sx * ny - sy * nx)
            fx, fy, fz, mx, my, mz, fn, kn, ex, ey, ez, hx, hy, hz = contact_force(
                wall_params[wi], wall_ht[i, wi, 0], wall_ht[i, wi, 1], wall_ht[i, wi, 2],
                wall_hr[i, wi, 0], wall_hr[i, wi, 1], wall_hr[i, wi, 2], nx, ny, nz, overlap, vx, vy, vz,
                w[i, 0], w[i, 1], w[i, 2], ri, np.inf, mass[i], mu_r[i], dt)
            wall_ht[i, wi, 0] = ex
            wall_ht[i, wi, 1] = ey
            wall_ht[i, wi, 2] = ez
            wall_hr[i, wi, 0] = hx
            wall_hr[i, wi, 1] = hy
            wall_hr[i, wi, 2] = hz
            qi = inv_q[i]
            if not (abs(fx * qi) < _LIMIT and abs(fy * qi) < _LIMIT and abs(fz * qi) < _LIMIT):
                bad = i
                continue
            qti = qi / ri
            cx = ny * fz - nz * fy
            cy = nz * fx - nx * fz
            cz = nx * fy - ny * fx
            f_int[i, 0] += _to_fixed(fx, qi)
            f_int[i, 1] += _to_fixed(fy, qi)
            f_int[i, 2] += _to_fixed(fz, qi)
            t_int[i, 0] += _to_fixed(ri * cx + mx, qti)
            t_int[i, 1] += _to_fixed(ri * cy + my, qti)
            t_int[i, 2] += _to_fixed(ri * cz + mz, qti)
            wall_acc[wi, 0] -= _to_fixed(fx, inv_qw)
            wall_acc[wi, 1] -= _to_fixed(fy, inv_qw)
            wall_acc[wi, 2] -= _to_fixed(fz, inv_qw)
            wall_acc[wi, 3] += _to_fixed(fn, inv_qw)
            wall_acc[wi, 4] += _to_fixed(kn, inv_qk)
            wall_n[wi] += 1
    return bad


@njit(cache=True, error_model="numpy")
def pair_energy(pair_p, pair_q, n_pairs, x, shift, radius, gid, n_local, ghost_owner, p, ht, out):
    """Elastic energy [J] of each pair contact into ``out``; a pair held by two ranks counts half on each."""
    for k in range(n_pairs):
        i = pair_p[k]
        j = pair_q[k]
        dx = (x[j, 0] - x[i, 0]) + (shift[j, 0] - shift[i, 0])
        dy = (x[j, 1] - x[i, 1]) + (shift[j, 1] - shift[i, 1])
        dz = (x[j, 2] - x[i, 2]) + (shift[j, 2] - shift[i, 2])
        rsum = radius[i] + radius[j]
        d = math.sqrt(dx * dx + dy * dy + dz * dz)
        if d >= rsum:
            out[k] = 0.0
            continue
        weight = 1.0
        if (i >= n_local and ghost_owner[i - n_local] < 0) or (j >= n_local and ghost_owner[j - n_local] < 0):
            weight = 0.5
        out[k] = weight * elastic_energy(p, ht[k, 0], ht[k, 1], ht[k, 2], rsum - d, radius[i], radius[j])


@njit(cache=True, error_model="numpy")
def contact_counts(pair_p, pair_q, n_pairs, x, shift, radius, n_local, ghost_owner, counts):
    """Number of touching partners of each owned particle (walls not included)."""
    for k in range(n_pairs):
        i = pair_p[k]
        j = pair_q[k]
        dx = (x[j, 0] - x[i, 0]) + (shift[j, 0] - shift[i, 0])
        dy = (x[j, 1] - x[i, 1]) + (shift[j, 1] - shift[i, 1])
        dz = (x[j, 2] - x[i, 2]) + (shift[j, 2] - shift[i, 2])
        rsum = radius[i] + radius[j]
        if dx * dx + dy * dy + dz * dz < rsum * rsum:
            ti = i if i < n_local else ghost_owner[i - n_local]
            tj = j if j < n_local else ghost_owner[j - n_local]
            if ti >= 0:
                counts[ti] += 1
            if tj >= 0:
                counts[tj] += 1
