"""Continuum fields from the grains: Love-Weber stress, porosity, coordination, rotation on an (r, z) grid.

Per-particle stress moment (Love 1927, Weber 1966; Christoffersen et al. 1981)

    s_i = sum_c (x_c - x_i) (x) f_c      [N m], s_i[a, b] = (x_c - x_i)_a f_c,b

over every contact c of particle i with another particle or a wall, f_c the contact force ON i. The contact
point is taken in the middle of the overlap, x_c - x_i = (r_i - delta/2) n (n from i to the partner, delta
the overlap), the PFC convention: both grains of a pair then share one contact point, so the internal
contacts of any set of grains cancel exactly in sum_i s_i and the volume-averaged stress of a sample at
rest equals its boundary stress (a branch r_i n instead differs by O(delta/r) ~ 1e-3 per contact).

The contact forces are re-evaluated by the engine's own kernel (vcc.engine.contact.core.contact_force) with dt = 0
and the stored history, which leaves the springs where the last force evaluation put them: with positions
unchanged since that evaluation (what sim.step() leaves) the force is the one the grains felt, up to
rounding (and, with viscous contact dashpots, up to the half-kick of velocity since; the VCC uses local
damping, no dashpots). The history is not written back. Sums are int64 fixed point in each particle's own
torque quantum (vcc/forces.py: F_scale(R_i) R_i 2^-50), so every moment is the same whatever the contact
order or the number of ranks.

Stress of a cell (compression POSITIVE, the geomechanics sign):

    sigma_cell = -(1 / V_cell) sum_{i: centre in cell} Q_i s_i Q_i^T      [Pa]

with Q_i the rotation into the local cylindrical frame (e_r, e_theta, e_z) of particle i about the axis,
sigma[a, b] = force component b per area of normal a (sigma_rz: z-force on a face of normal e_r).
V_cell = sector/2 pi x pi (r1^2 - r0^2) (z1 - z0) (sector [rad]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from cone import FULL_CIRCLE

from vcc.engine.contact.core import contact_force
from vcc.engine.forces import _LIMIT, _to_fixed, wall_geometry
from vcc.engine.simulation import register_warmup
# field name -> unit (for plots and VTK array names)
from vcc.units import FIELD_UNITS as UNITS  # noqa: E402,F401 (the fields' units, re-exported)


# ====================================================================================================
# kernels
# ====================================================================================================
@njit(cache=True, error_model="numpy")
def pair_moments(pair_p, pair_q, n_pairs, x, shift, v, w, radius, mass, mu_r, n_local, ghost_owner, p, ht, hr,
                 inv_q, s_int, f_int, contacts, rate):
    """Stress moments of the particle pairs into s_int (n_local, 9) [torque quanta], their contact forces into
    f_int (n_local, 3) [force quanta] and the contact count into contacts (n_local); returns -1 or the row of
    a particle whose contact force is beyond the fixed-point range.

    The same pair loop as forces.pair_forces (canonical orientation gid[i] < gid[j]; a pair with a ghost of
    another rank deposits on the owned side only), with dt = 0: the history ht/hr is read, never written.
    rate: a deforming periodic cell's velocity gradient [1/s] (zeros otherwise): an image's velocity offset, added
    as in pair_forces (what a dashpot sees).
    """
    bad = -1
    for k in range(n_pairs):
        i = pair_p[k]
        j = pair_q[k]
        dx = (x[j, 0] - x[i, 0]) + (shift[j, 0] - shift[i, 0])
        dy = (x[j, 1] - x[i, 1]) + (shift[j, 1] - shift[i, 1])
        dz = (x[j, 2] - x[i, 2]) + (shift[j, 2] - shift[i, 2])
        ri = radius[i]
        rj = radius[j]
        rsum = ri + rj
        d2 = dx * dx + dy * dy + dz * dz
        if d2 >= rsum * rsum:
            continue
        dist = math.sqrt(d2)
        inv = 1.0 / dist
        nx = dx * inv
        ny = dy * inv
        nz = dz * inv
        overlap = rsum - dist
        sx = ri * w[i, 0] + rj * w[j, 0]
        sy = ri * w[i, 1] + rj * w[j, 1]
        sz = ri * w[i, 2] + rj * w[j, 2]
        dvx = (v[j, 0] - v[i, 0]) + (rate[0] * shift[j, 0] - rate[0] * shift[i, 0])
        dvy = (v[j, 1] - v[i, 1]) + (rate[1] * shift[j, 1] - rate[1] * shift[i, 1])
        dvz = (v[j, 2] - v[i, 2]) + (rate[2] * shift[j, 2] - rate[2] * shift[i, 2])
        vx = dvx - (sy * nz - sz * ny)
        vy = dvy - (sz * nx - sx * nz)
        vz = dvz - (sx * ny - sy * nx)
        m_eff = mass[i] * mass[j] / (mass[i] + mass[j])
        mur = min(mu_r[i], mu_r[j])
        fx, fy, fz, mx, my, mz, fn, kn, ex, ey, ez, hx, hy, hz = contact_force(
            p, ht[k, 0], ht[k, 1], ht[k, 2], hr[k, 0], hr[k, 1], hr[k, 2], nx, ny, nz, overlap, vx, vy, vz,
            w[i, 0] - w[j, 0], w[i, 1] - w[j, 1], w[i, 2] - w[j, 2], ri, rj, m_eff, mur, 0.0)
        ti = i if i < n_local else ghost_owner[i - n_local]
        tj = j if j < n_local else ghost_owner[j - n_local]
        if ti >= 0:
            qi = inv_q[ti]
            if not (abs(fx * qi) < _LIMIT and abs(fy * qi) < _LIMIT and abs(fz * qi) < _LIMIT):
                bad = ti
            else:
                # branch to the contact point, the middle of the overlap: (r_i - delta/2) n
                b = ri - 0.5 * overlap
                _deposit(s_int, f_int, ti, b * nx, b * ny, b * nz, fx, fy, fz, qi, qi / ri)
                contacts[ti] += 1
        if tj >= 0:
            qj = inv_q[tj]
            if not (abs(fx * qj) < _LIMIT and abs(fy * qj) < _LIMIT and abs(fz * qj) < _LIMIT):
                bad = tj
            else:
                # j sees the force -f at the branch -(r_j - delta/2) n
                b = rj - 0.5 * overlap
                _deposit(s_int, f_int, tj, -b * nx, -b * ny, -b * nz, -fx, -fy, -fz, qj, qj / rj)
                contacts[tj] += 1
    return bad


@njit(cache=True, error_model="numpy", inline="always")
def _deposit(s_int, f_int, i, bx, by, bz, fx, fy, fz, qf, qs):
    """s_i += b (x) f in torque quanta (1/qs), F_i += f in force quanta (1/qf)."""
    s_int[i, 0] += _to_fixed(bx * fx, qs)
    s_int[i, 1] += _to_fixed(bx * fy, qs)
    s_int[i, 2] += _to_fixed(bx * fz, qs)
    s_int[i, 3] += _to_fixed(by * fx, qs)
    s_int[i, 4] += _to_fixed(by * fy, qs)
    s_int[i, 5] += _to_fixed(by * fz, qs)
    s_int[i, 6] += _to_fixed(bz * fx, qs)
    s_int[i, 7] += _to_fixed(bz * fy, qs)
    s_int[i, 8] += _to_fixed(bz * fz, qs)
    f_int[i, 0] += _to_fixed(fx, qf)
    f_int[i, 1] += _to_fixed(fy, qf)
    f_int[i, 2] += _to_fixed(fz, qf)




@njit(cache=True, error_model="numpy")
def wall_moments(n_local, x, v, w, radius, mass, mu_r, walls, wall_params, wall_ht, wall_hr, inv_q,
                 s_int, f_int, contacts):
    """Stress moments of the particle-wall contacts (as pair_moments for pairs; the wall is the partner of
    infinite radius and mass), with dt = 0 and the history read, never written. contacts counts wall
    contacts. Returns -1 or the row of a particle beyond the fixed-point range."""
    n_walls = walls.shape[0]
    bad = -1
    for i in range(n_local):
        ri = radius[i]
        for wi in range(n_walls):
            overlap, nx, ny, nz, wvx, wvy, wvz = wall_geometry(walls, wi, x, i, ri)
            if overlap <= 0.0:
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
                w[i, 0], w[i, 1], w[i, 2], ri, np.inf, mass[i], mu_r[i], 0.0)
            qi = inv_q[i]
            if not (abs(fx * qi) < _LIMIT and abs(fy * qi) < _LIMIT and abs(fz * qi) < _LIMIT):
                bad = i
                continue
            b = ri - 0.5 * overlap
            _deposit(s_int, f_int, i, b * nx, b * ny, b * nz, fx, fy, fz, qi, qi / ri)
            contacts[i] += 1
    return bad


# ====================================================================================================
# per particle
# ====================================================================================================
@dataclass(frozen=True)
class ContactSums:
    """Per owned particle (rows [0, n_local) of sim.state): what its contacts add up to."""

    moments: np.ndarray         # (n, 3, 3) stress moment s_i [N m] (particle and wall contacts)
    force: np.ndarray           # (n, 3) sum of the re-evaluated contact forces [N] (equals sim.forces())
    contacts: np.ndarray        # (n,) touching particle partners [-]
    wall_contacts: np.ndarray   # (n,) touching walls [-]


def _sums(sim):
    """(ContactSums of the owned particles, -1 or the row of a particle beyond the fixed-point range)."""
    s = sim.state
    n = s.n_local
    s_int = np.zeros((n, 9), np.int64)
    f_int = np.zeros((n, 3), np.int64)
    c_pair = np.zeros(n, np.int64)
    c_wall = np.zeros(n, np.int64)
    bad = pair_moments(sim.pair_p, sim.pair_q, sim.n_pairs, s.x, s.shift, s.v, s.w, s.radius, s.mass, s.mu_r,
                       n, sim.domain.ghost_owner, sim.params, sim.ht, sim.hr, sim.inv_q, s_int, f_int, c_pair,
                       sim.cell_rate if sim.cell_rate is not None else np.zeros(3))
    if sim.walls:
        table = np.array([wall.pack() for wall in sim.walls])
        wbad = wall_moments(n, s.x, s.v, s.w, s.radius, s.mass, s.mu_r, table, sim.wall_params, s.wall_ht,
                            s.wall_hr, sim.inv_q, s_int, f_int, c_wall)
        bad = bad if bad >= 0 else wbad
    q_moment = (s.radius[:n] / sim.inv_q)[:, None]     # [N m] per quantum
    sums = ContactSums(moments=(s_int * q_moment).reshape(n, 3, 3), force=f_int / sim.inv_q[:, None],
                       contacts=c_pair, wall_contacts=c_wall)
    return sums, int(bad)


def _runaway(sim, bad):
    gid = int(sim.state.gid[bad]) if bad >= 0 else None
    return ValueError(f"particle {gid}: a contact force is beyond the fixed-point range (runaway overlap); "
                      "no stress moment can be formed")


def contact_sums(sim) -> ContactSums:
    """Stress moments, contact forces and contact counts of the owned particles of ``sim`` (no collective;
    raises ValueError on a runaway contact force)."""
    sums, bad = _sums(sim)
    if bad >= 0:
        raise _runaway(sim, bad)
    return sums


def particle_stress_moments(sim) -> np.ndarray:
    """(n_local, 3, 3) Love-Weber stress moment s_i = sum_c (x_c - x_i) (x) f_c [N m] of each owned particle
    (rows as sim.state), particle and wall contacts. Tension-positive: a grain squeezed along z has s_zz < 0."""
    return contact_sums(sim).moments


def gather_particles(sim, names=("x", "radius")) -> dict | None:
    """Collective: every owned particle's gid, the state fields ``names`` and its contact sums, ordered by
    global id, on rank 0 (None on the other ranks). Keys: gid, the names, moments, contacts, wall_contacts."""
    s = sim.state
    n = s.n_local
    cs, bad = _sums(sim)
    if sim.domain.any(bad >= 0):      # every rank raises, none waits in the gather below
        raise _runaway(sim, bad)
    local = {"gid": s.gid[:n].copy(), "moments": cs.moments.reshape(n, 9), "contacts": cs.contacts,
             "wall_contacts": cs.wall_contacts}
    for name in names:
        local[name] = getattr(s, name)[:n].copy()
    parts = sim.domain.allgather(local)
    if sim.domain.rank != 0:
        return None
    gid = np.concatenate([q["gid"] for q in parts])
    order = np.argsort(gid, kind="stable")
    out = {key: np.concatenate([q[key] for q in parts])[order] for key in local}
    out["moments"] = out["moments"].reshape(-1, 3, 3)
    return out


# ====================================================================================================
# the (r, z) grid
# ====================================================================================================
def _edges(name, e):
    e = np.asarray(e, float)
    if e.ndim != 1 or len(e) < 2 or not np.all(np.isfinite(e)) or not np.all(np.diff(e) > 0):
        raise ValueError(f"{name} = {e!r} is not allowed: at least 2 finite, strictly increasing edges [m]")
    return e


def _check_grid(r_edges, z_edges, sector):
    r_edges = _edges("r_edges", r_edges)
    z_edges = _edges("z_edges", z_edges)
    if r_edges[0] < 0:
        raise ValueError(f"r_edges[0] = {r_edges[0]!r} is not allowed: radii start at >= 0 [m]")
    if not (isinstance(sector, (int, float)) and 0.0 < sector <= FULL_CIRCLE):
        raise ValueError(f"sector = {sector!r} is not allowed: the modelled sector angle in (0, 2 pi] [rad]")
    return r_edges, z_edges


def cell_volumes(r_edges, z_edges, sector: float = FULL_CIRCLE) -> np.ndarray:
    """(n_r, n_z) volumes [m^3] of the annular cells: sector/2 pi x pi (r1^2 - r0^2) (z1 - z0), sector [rad]."""
    r_edges, z_edges = _check_grid(r_edges, z_edges, sector)
    ring = math.pi * np.diff(r_edges**2) * (sector / FULL_CIRCLE)
    return ring[:, None] * np.diff(z_edges)[None, :]


def cylindrical_frame(x, axis_point=(0.0, 0.0, 0.0)):
    """(N, 3, 3) rows e_r, e_theta, e_z at each point [m] about the vertical axis through axis_point (a
    point on the axis itself gets e_r = +x), and the radius rho [m] and height z [m] of each point."""
    x = np.asarray(x, float)
    dx = x[:, 0] - float(axis_point[0])
    dy = x[:, 1] - float(axis_point[1])
    rho = np.hypot(dx, dy)
    safe = rho > 0
    cx = np.where(safe, dx / np.where(safe, rho, 1.0), 1.0)
    sy = np.where(safe, dy / np.where(safe, rho, 1.0), 0.0)
    q = np.zeros((len(x), 3, 3))
    q[:, 0, 0], q[:, 0, 1] = cx, sy
    q[:, 1, 0], q[:, 1, 1] = -sy, cx
    q[:, 2, 2] = 1.0
    return q, rho, x[:, 2].copy()


@njit(cache=True, error_model="numpy", inline="always")
def _disc_in_circle(big_r, a, d):
    """Area [m^2] of a disc of radius a whose centre is at distance d from the centre of a circle of
    radius big_r, inside that circle (the lens of two circles)."""
    if a <= 0.0 or big_r <= 0.0:
        return 0.0
    if d >= big_r + a:
        return 0.0
    if d <= abs(big_r - a):
        m = min(big_r, a)
        return math.pi * m * m
    c1 = (d * d + big_r * big_r - a * a) / (2.0 * d * big_r)
    c2 = (d * d + a * a - big_r * big_r) / (2.0 * d * a)
    c1 = min(1.0, max(-1.0, c1))
    c2 = min(1.0, max(-1.0, c2))
    k = (-d + big_r + a) * (d + big_r - a) * (d - big_r + a) * (d + big_r + a)
    return big_r * big_r * math.acos(c1) + a * a * math.acos(c2) - 0.5 * math.sqrt(max(k, 0.0))


# 8-point Gauss-Legendre nodes and weights on [-1, 1]
_GL_X = np.array([-0.9602898564975363, -0.7966664774136267, -0.5255324099163290, -0.1834346424956498,
                  0.1834346424956498, 0.5255324099163290, 0.7966664774136267, 0.9602898564975363])
_GL_W = np.array([0.1012285362903763, 0.2223810344533745, 0.3137066458778873, 0.3626837833783620,
                  0.3626837833783620, 0.3137066458778873, 0.2223810344533745, 0.1012285362903763])


@njit(cache=True, error_model="numpy")
def sphere_cell_volumes(rho, zc, radius, r_edges, z_edges, gl_x, gl_w, out):
    """Add to out (n_r, n_z) the volume [m^3] of each sphere (centre at radius rho and height zc from the
    axis, radius [m]) inside each annular cell: in every horizontal slice the disc-annulus area is exact
    (lens areas), integrated over z by Gauss-Legendre between the heights where the slice's circle meets an
    edge circle (the integrand's kinks), so a sphere split by the grid is shared out to ~1e-7."""
    n_r = len(r_edges) - 1
    n_z = len(z_edges) - 1
    brk = np.empty(4 + 2 * (n_r + 1) + n_z + 1)
    for i in range(len(rho)):
        a = radius[i]
        d = rho[i]
        z0 = zc[i] - a
        z1 = zc[i] + a
        if z1 <= z_edges[0] or z0 >= z_edges[-1] or d - a >= r_edges[-1] or d + a <= r_edges[0]:
            continue
        # cells the sphere can touch
        kr0 = max(np.searchsorted(r_edges, d - a, side="right") - 1, 0)
        kr1 = min(np.searchsorted(r_edges, d + a, side="left"), n_r)
        # breakpoints in z: the sphere's ends, the z edges inside it, and the slices tangent to an r edge
        m = 0
        brk[m] = max(z0, z_edges[0])
        m += 1
        brk[m] = min(z1, z_edges[-1])
        m += 1
        for e in z_edges:
            if brk[0] < e < brk[1]:
                brk[m] = e
                m += 1
        for kr in range(kr0, kr1 + 1):
            t = abs(r_edges[kr] - d)
            if t < a:
                h = math.sqrt(a * a - t * t)
                for zb in (zc[i] - h, zc[i] + h):
                    if brk[0] < zb < brk[1]:
                        brk[m] = zb
                        m += 1
        zs = np.sort(brk[:m])
        for s in range(m - 1):
            lo = zs[s]
            hi = zs[s + 1]
            if hi - lo <= 0.0:
                continue
            mid = 0.5 * (lo + hi)
            kz = np.searchsorted(z_edges, mid, side="right") - 1
            if kz < 0 or kz >= n_z:
                continue
            half = 0.5 * (hi - lo)
            for g in range(len(gl_x)):
                z = mid + half * gl_x[g]
                u = z - zc[i]
                s2 = a * a - u * u
                if s2 <= 0.0:
                    continue
                sr = math.sqrt(s2)
                inner = _disc_in_circle(r_edges[kr0], sr, d) if kr0 >= 0 else 0.0
                for kr in range(kr0, kr1):
                    outer = _disc_in_circle(r_edges[kr + 1], sr, d)
                    out[kr, kz] += gl_w[g] * half * (outer - inner)
                    inner = outer


def fields_from_particles(x, radius, moments, r_edges, z_edges, axis_point=(0.0, 0.0, 0.0), sector=FULL_CIRCLE,
                          contacts=None, wall_contacts=None, rotation=None, porosity="exact") -> dict:
    """Fields on the (r, z) grid from per-particle arrays (any order, all particles): rank-free numpy.

    x: (N, 3) centres [m]; radius: (N,) [m]; moments: (N, 3, 3) stress moments s_i [N m] (global frame);
    r_edges, z_edges: cell edges [m] (radius from the vertical axis through axis_point, height z);
    sector: modelled sector [rad]; contacts / wall_contacts: (N,) contact counts [-]; rotation: (N,)
    accumulated rotation angle of each grain [rad]; porosity: "exact" (sphere-cell intersection volumes) or
    "centre" (whole grains by their centre's cell).

    Returns (n_r, n_z) arrays, index [i_r, i_z]: sigma_rr, sigma_tt, sigma_zz, sigma_rz, sigma_zr, sigma_mean
    [Pa] (compression positive), porosity [-], particles [-] (centres in the cell), coordination [-]
    (particle contacts per particle) and coordination_walls [-] (walls included) when the counts are given,
    rotation [rad] (mean per particle) when given, cell_volume [m^3]. Cells without particle centres hold
    NaN except particles, porosity and cell_volume (porosity counts the parts of grains centred elsewhere).
    """
    r_edges, z_edges = _check_grid(r_edges, z_edges, sector)
    x = np.asarray(x, float)
    n = len(x)
    radius = np.asarray(radius, float)
    moments = np.asarray(moments, float)
    if x.shape != (n, 3) or radius.shape != (n,) or moments.shape != (n, 3, 3):
        raise ValueError(f"x, radius, moments have shapes {x.shape}, {radius.shape}, {moments.shape}: "
                         "(N, 3) [m], (N,) [m] and (N, 3, 3) [N m] are needed")
    if porosity not in ("exact", "centre"):
        raise ValueError(f"porosity = {porosity!r} is not allowed: 'exact' or 'centre'")
    n_r, n_z = len(r_edges) - 1, len(z_edges) - 1
    vol = cell_volumes(r_edges, z_edges, sector)
    q, rho, z = cylindrical_frame(x, axis_point)
    ir = np.searchsorted(r_edges, rho, side="right") - 1
    iz = np.searchsorted(z_edges, z, side="right") - 1
    inside = (ir >= 0) & (ir < n_r) & (iz >= 0) & (iz < n_z)
    cell = np.where(inside, ir * n_z + iz, 0)

    def cell_sum(values):
        return np.bincount(cell[inside], weights=np.asarray(values, float)[inside], minlength=n_r * n_z
                           ).reshape(n_r, n_z)

    count = cell_sum(np.ones(n))
    local = np.einsum("nai,nij,nbj->nab", q, moments, q)   # Q s Q^T: (r, theta, z) components
    out = {"particles": count, "cell_volume": vol}
    with np.errstate(invalid="ignore", divide="ignore"):
        empty = count == 0
        for name, (a, b) in (("sigma_rr", (0, 0)), ("sigma_tt", (1, 1)), ("sigma_zz", (2, 2)),
                             ("sigma_rz", (0, 2)), ("sigma_zr", (2, 0))):
            out[name] = np.where(empty, np.nan, -cell_sum(local[:, a, b]) / vol)
        out["sigma_mean"] = (out["sigma_rr"] + out["sigma_tt"] + out["sigma_zz"]) / 3.0
        if porosity == "exact":
            solid = np.zeros((n_r, n_z))
            sphere_cell_volumes(rho, z, radius, r_edges, z_edges, _GL_X, _GL_W, solid)
        else:
            solid = cell_sum(4.0 / 3.0 * math.pi * radius**3)
        out["porosity"] = 1.0 - solid / vol
        if contacts is not None:
            c = np.asarray(contacts, float)
            out["coordination"] = np.where(empty, np.nan, cell_sum(c) / count)
            if wall_contacts is not None:
                out["coordination_walls"] = np.where(empty, np.nan,
                                                     cell_sum(c + np.asarray(wall_contacts, float)) / count)
        if rotation is not None:
            rot = np.asarray(rotation, float)
            if rot.shape != (n,):
                raise ValueError(f"rotation has shape {rot.shape}, which is not allowed: ({n},) angles [rad]")
            out["rotation"] = np.where(empty, np.nan, cell_sum(rot) / count)
    return out


def axisymmetric_fields(sim, r_edges, z_edges, axis_point=(0.0, 0.0, 0.0), sector: float = FULL_CIRCLE,
                        rotation=None, porosity: str = "exact") -> dict | None:
    """Collective: the (r, z) fields of :func:`fields_from_particles` for the particles of ``sim`` on rank 0
    (None on the others); the same numbers on any rank count.

    r_edges, z_edges: cell edges [m]; axis_point: a point on the (vertical) chamber axis [m] (its z is not
    used); sector [rad]; rotation: (N_global,) accumulated rotation angle per grain [rad] ordered by global
    id (as sim.ordered returns), needed on rank 0 only, or None (no rotation field).
    """
    r_edges, z_edges = _check_grid(r_edges, z_edges, sector)
    g = gather_particles(sim)
    if g is None:
        return None
    return fields_from_particles(g["x"], g["radius"], g["moments"], r_edges, z_edges, axis_point, sector,
                                 contacts=g["contacts"], wall_contacts=g["wall_contacts"], rotation=rotation,
                                 porosity=porosity)


def volume_average_stress(sim, volume: float) -> np.ndarray | None:
    """Collective: -(1/V) sum_i s_i over every particle, the sample's mean stress tensor [Pa] in the global
    frame (compression positive), for a sample volume [m^3]; rank 0 only (None elsewhere)."""
    if not (isinstance(volume, (int, float)) and volume > 0):
        raise ValueError(f"volume = {volume!r} is not allowed: the sample volume > 0 [m^3]")
    g = gather_particles(sim, names=())
    if g is None:
        return None
    return -g["moments"].sum(axis=0) / volume


def _warm(sim) -> None:
    """Compile the field kernels with the engine's warm-up (vcc.engine.simulation.warm_compile)."""
    cs = contact_sums(sim)
    n = sim.state.n_local
    fields_from_particles(sim.state.x[:n], sim.state.radius[:n], cs.moments, [0.0, 2e-3], [0.0, 4e-3])


register_warmup(_warm)
