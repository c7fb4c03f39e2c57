"""Rolling resistance: elastic-plastic spring (Iwashita & Oda 1998, simplified as PFC ``rrlinear``).

    k_r = k_s * Rbar^2,            1/Rbar = 1/R1 + 1/R2   (wall: R2 -> inf, Rbar = R1)   [N m/rad]
    M  <- M - k_r * dtheta_b       (dtheta_b: relative bending rotation increment, twist excluded)
    |M| <= M* = mu_r * Rbar * F_n  [N m]

mu_r is a contact property: the contact takes min(mu_r_i, mu_r_j) of its two particles (Rorato et al. 2020).
An optional viscous term ``gamma_r`` [N s/m] adds ``-gamma_r * Rbar^2 * omega_b`` (as LAMMPS ``rolling sds``);
the VCC studies use none.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from . import layout as L
from ._validate import non_negative, positive


@dataclass(frozen=True)
class RollingResistance:
    """Rolling spring with a plastic cap; the friction coefficients mu_r are per particle."""

    kr_factor: float = 1.0   # k_r = kr_factor * k_s * Rbar^2 [-]
    gamma_r: float = 0.0     # rolling viscous damping [N s/m]

    def __post_init__(self):
        positive("RollingResistance", "kr_factor", self.kr_factor)
        non_negative("RollingResistance", "gamma_r", self.gamma_r)

    def pack_into(self, p: np.ndarray) -> None:
        p[L.ROLLING], p[L.KR_FACTOR], p[L.GAMMA_R] = 1.0, self.kr_factor, self.gamma_r


@njit(cache=True, error_model="numpy", inline="always")
def rolling_moment(p, mx, my, mz, nx, ny, nz, wx, wy, wz, r_bar, ks, fn, mu_r, dt):
    """Rolling moment on particle i [N m] (3) and the updated spring moment [N m] (3).

    (mx, my, mz) is the stored spring moment on i; (wx, wy, wz) is omega_i - omega_j [rad/s]; n points
    from i to j.
    """
    # rotate the stored moment into the current tangent plane, keeping its magnitude
    m_old2 = mx * mx + my * my + mz * mz
    mn = mx * nx + my * ny + mz * nz
    mx -= mn * nx
    my -= mn * ny
    mz -= mn * nz
    m_new2 = mx * mx + my * my + mz * mz
    if m_new2 > 0.0:
        s = math.sqrt(m_old2 / m_new2)
        mx *= s
        my *= s
        mz *= s
    wn = wx * nx + wy * ny + wz * nz
    bx = wx - wn * nx
    by = wy - wn * ny
    bz = wz - wn * nz
    kr = p[L.KR_FACTOR] * ks * r_bar * r_bar
    mx -= kr * bx * dt
    my -= kr * by * dt
    mz -= kr * bz * dt
    g = p[L.GAMMA_R] * r_bar * r_bar
    tx = mx - g * bx
    ty = my - g * by
    tz = mz - g * bz
    cap = mu_r * r_bar * fn
    t2 = tx * tx + ty * ty + tz * tz
    if t2 > cap * cap:
        s = cap / math.sqrt(t2)
        tx *= s
        ty *= s
        tz *= s
        mx = tx + g * bx
        my = ty + g * by
        mz = tz + g * bz
    return tx, ty, tz, mx, my, mz
