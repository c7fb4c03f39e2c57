"""The one contact kernel that particle pairs, walls and the cone share.

Geometry is the caller's business: it passes the unit normal n (from particle i towards its partner j), the
overlap, the relative velocity of the contact point of j with respect to i, omega_i - omega_j, and the
effective radius and mass. A wall is a partner of infinite radius and mass: Rbar = R_i, m_eff = m_i.

Tangential spring (LAMMPS ``linear_history``; Cundall & Strack 1979): the displacement xi [m] is kept per
contact, rotated into the current tangent plane each step, incremented by v_t dt; the trial force
k_t xi + c_t v_t is capped at mu F_n, and xi is reset to the capped value (slip).
"""
import math

from numba import njit

from . import layout as L
from . import hertz, linear
from .rolling import rolling_moment


@njit(cache=True, error_model="numpy", inline="always")
def contact_force(p, ex, ey, ez, hx, hy, hz, nx, ny, nz, overlap, vx, vy, vz, wx, wy, wz, r_i, r_j, m_eff, mu_r, dt):
    """One contact: returns force on i [N] (3), rolling moment on i [N m] (3), normal force [N], tangent
    k_n [N/m], and the updated history: tangential displacement xi [m] (3) and rolling spring moment [N m] (3).

    (ex, ey, ez) is the stored xi and (hx, hy, hz) the stored rolling moment. History goes in and out as
    scalars, so the kernel touches no arrays but the parameter vector p.
    """
    if p[L.LAW] == L.LAW_LINEAR:
        fn_el, kn, ks = linear.stiffness(p, r_i, r_j, overlap)
    else:
        fn_el, kn, ks = hertz.stiffness(p, r_i, r_j, overlap)
    # normal: vn < 0 while approaching
    vn = vx * nx + vy * ny + vz * nz
    cn = p[L.ETA_N] * m_eff
    if p[L.BETA_N] != 0.0:
        cn += 2.0 * p[L.BETA_N] * math.sqrt(m_eff * kn)
    fn = fn_el - cn * vn
    if fn < 0.0:
        fn = 0.0  # no cohesion: the dashpot may not pull
    # tangential
    tvx = vx - vn * nx
    tvy = vy - vn * ny
    tvz = vz - vn * nz
    e_old2 = ex * ex + ey * ey + ez * ez
    en = ex * nx + ey * ny + ez * nz
    ex -= en * nx
    ey -= en * ny
    ez -= en * nz
    e_new2 = ex * ex + ey * ey + ez * ez
    if e_new2 > 0.0:
        s = math.sqrt(e_old2 / e_new2)
        ex *= s
        ey *= s
        ez *= s
    ex += tvx * dt
    ey += tvy * dt
    ez += tvz * dt
    ct = p[L.ETA_T] * m_eff
    if p[L.BETA_T] != 0.0:
        ct += 2.0 * p[L.BETA_T] * math.sqrt(m_eff * ks)
    ftx = ks * ex + ct * tvx
    fty = ks * ey + ct * tvy
    ftz = ks * ez + ct * tvz
    ft2 = ftx * ftx + fty * fty + ftz * ftz
    cap = p[L.MU] * fn
    if ft2 > cap * cap:
        s = cap / math.sqrt(ft2)
        ftx *= s
        fty *= s
        ftz *= s
        ex = (ftx - ct * tvx) / ks
        ey = (fty - ct * tvy) / ks
        ez = (ftz - ct * tvz) / ks
    fx = ftx - fn * nx
    fy = fty - fn * ny
    fz = ftz - fn * nz
    if p[L.ROLLING] != 0.0:
        r_bar = r_i if math.isinf(r_j) else r_i * r_j / (r_i + r_j)
        mx, my, mz, hx, hy, hz = rolling_moment(p, hx, hy, hz, nx, ny, nz, wx, wy, wz, r_bar, ks, fn, mu_r, dt)
    else:
        mx = 0.0
        my = 0.0
        mz = 0.0
    return fx, fy, fz, mx, my, mz, fn, kn, ex, ey, ez, hx, hy, hz


@njit(cache=True, error_model="numpy", inline="always")
def elastic_energy(p, ex, ey, ez, overlap, r_i, r_j):
    """Energy [J] stored in the normal and tangential springs of one contact."""
    if p[L.LAW] == L.LAW_LINEAR:
        fn_el, kn, ks = linear.stiffness(p, r_i, r_j, overlap)
        en = 0.5 * fn_el * overlap
    else:
        fn_el, kn, ks = hertz.stiffness(p, r_i, r_j, overlap)
        en = 0.4 * fn_el * overlap   # integral of c delta^1.5 = (2/5) F delta
    e2 = ex * ex + ey * ey + ez * ez
    return en + 0.5 * ks * e2
