"""Grain kinematics of the shearing stage: rotations (numba kernels, quaternions) and the local deviatoric strain
that finds the shear band (see :mod:`vcc.element.run`, "Grain rotations" and "Shear band")."""
from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["accumulate_rotation", "compose_rotation", "rotation_angle", "local_deviatoric_strain",
           "homogeneous_gradient"]


# =========================================================================================================
# rotations
# =========================================================================================================
@njit(cache=True, error_model="numpy")
def accumulate_rotation(n, w, gid, dt, theta, path):
    """theta[gid - 1] += w dt (rotation vector [rad]), path[gid - 1] += |w| dt [rad], for owned rows < n."""
    for i in range(n):
        k = gid[i] - 1
        wx = w[i, 0]
        wy = w[i, 1]
        wz = w[i, 2]
        theta[k, 0] += wx * dt
        theta[k, 1] += wy * dt
        theta[k, 2] += wz * dt
        path[k] += math.sqrt(wx * wx + wy * wy + wz * wz) * dt


@njit(cache=True, error_model="numpy")
def compose_rotation(quat, inc):
    """quat[k] <- exp(inc[k]) quat[k]: apply the rotation vector inc [rad] (space frame) to the unit
    quaternions (w, x, y, z); returns nothing. Exact for each increment's own axis."""
    for k in range(quat.shape[0]):
        tx = inc[k, 0]
        ty = inc[k, 1]
        tz = inc[k, 2]
        ang = math.sqrt(tx * tx + ty * ty + tz * tz)
        if ang == 0.0:
            continue
        c = math.cos(0.5 * ang)
        sn = math.sin(0.5 * ang) / ang
        bw, bx, by, bz = c, tx * sn, ty * sn, tz * sn
        aw, ax, ay, az = quat[k, 0], quat[k, 1], quat[k, 2], quat[k, 3]
        w = bw * aw - bx * ax - by * ay - bz * az
        x = bw * ax + bx * aw + by * az - bz * ay
        y = bw * ay - bx * az + by * aw + bz * ax
        z = bw * az + bx * ay - by * ax + bz * aw
        norm = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        quat[k, 0] = w * norm
        quat[k, 1] = x * norm
        quat[k, 2] = y * norm
        quat[k, 3] = z * norm


def rotation_angle(quat) -> np.ndarray:
    """Net rotation angle [rad] in [0, pi] of unit quaternions (N, 4)."""
    return 2.0 * np.arccos(np.clip(np.abs(quat[:, 0]), 0.0, 1.0))


# =========================================================================================================
# local strain
# =========================================================================================================
@njit(cache=True, error_model="numpy")
def _inv3(a, out):
    """Inverse of the 3x3 a into out; returns the determinant (0: singular, out untouched)."""
    c00 = a[1, 1] * a[2, 2] - a[1, 2] * a[2, 1]
    c01 = a[1, 2] * a[2, 0] - a[1, 0] * a[2, 2]
    c02 = a[1, 0] * a[2, 1] - a[1, 1] * a[2, 0]
    det = a[0, 0] * c00 + a[0, 1] * c01 + a[0, 2] * c02
    if det == 0.0:
        return 0.0
    inv = 1.0 / det
    out[0, 0] = c00 * inv
    out[1, 0] = c01 * inv
    out[2, 0] = c02 * inv
    out[0, 1] = (a[0, 2] * a[2, 1] - a[0, 1] * a[2, 2]) * inv
    out[1, 1] = (a[0, 0] * a[2, 2] - a[0, 2] * a[2, 0]) * inv
    out[2, 1] = (a[0, 1] * a[2, 0] - a[0, 0] * a[2, 1]) * inv
    out[0, 2] = (a[0, 1] * a[1, 2] - a[0, 2] * a[1, 1]) * inv
    out[1, 2] = (a[0, 2] * a[1, 0] - a[0, 0] * a[1, 2]) * inv
    out[2, 2] = (a[0, 0] * a[1, 1] - a[0, 1] * a[1, 0]) * inv
    return det


@njit(cache=True, error_model="numpy")
def _local_gradients(x0, u, cell, order, starts, counts, nc, radius, grad, n_nb):
    """Best-fit displacement gradient of each point's neighbourhood (centres within radius at x0)."""
    n = x0.shape[0]
    r2 = radius * radius
    a = np.zeros((3, 3))
    b = np.zeros((3, 3))
    ainv = np.zeros((3, 3))
    for i in range(n):
        a[:, :] = 0.0
        b[:, :] = 0.0
        m = 0
        ci = cell[i]
        cx = ci // (nc[1] * nc[2])
        cy = (ci // nc[2]) % nc[1]
        cz = ci % nc[2]
        for ox in range(-1, 2):
            gx = cx + ox
            if gx < 0 or gx >= nc[0]:
                continue
            for oy in range(-1, 2):
                gy = cy + oy
                if gy < 0 or gy >= nc[1]:
                    continue
                for oz in range(-1, 2):
                    gz = cz + oz
                    if gz < 0 or gz >= nc[2]:
                        continue
                    c = (gx * nc[1] + gy) * nc[2] + gz
                    for s in range(starts[c], starts[c] + counts[c]):
                        j = order[s]
                        if j == i:
                            continue
                        dx0 = x0[j, 0] - x0[i, 0]
                        dx1 = x0[j, 1] - x0[i, 1]
                        dx2 = x0[j, 2] - x0[i, 2]
                        if dx0 * dx0 + dx1 * dx1 + dx2 * dx2 >= r2:
                            continue
                        m += 1
                        d = (dx0, dx1, dx2)
                        du = (u[j, 0] - u[i, 0], u[j, 1] - u[i, 1], u[j, 2] - u[i, 2])
                        for p in range(3):
                            for q in range(3):
                                a[p, q] += d[p] * d[q]
                                b[p, q] += du[p] * d[q]
        n_nb[i] = m
        if m < 4 or _inv3(a, ainv) == 0.0:
            for p in range(3):
                for q in range(3):
                    grad[i, p, q] = np.nan
            continue
        for p in range(3):
            for q in range(3):
                s = 0.0
                for k in range(3):
                    s += b[p, k] * ainv[k, q]
                grad[i, p, q] = s


def local_deviatoric_strain(x0, x1, radius: float):
    """Per-point deviatoric strain eps_q [-] between configurations x0 and x1 [m] (N, 3), and the neighbour count.

    For point i the displacement gradient L minimises sum_j |du_ij - L dX_ij|^2 over the points within
    ``radius`` [m] of it in x0; eps = sym(L), e = eps - tr(eps)/3 I, eps_q = sqrt(2/3 e:e). NaN where fewer
    than 4 neighbours (or a planar set) leave L undetermined.
    """
    x0 = np.ascontiguousarray(x0, float)
    x1 = np.ascontiguousarray(x1, float)
    if x0.shape != x1.shape or x0.ndim != 2 or x0.shape[1] != 3:
        raise ValueError(f"local_deviatoric_strain: x0 {x0.shape} and x1 {x1.shape} must both be (N, 3) [m]")
    if not radius > 0:
        raise ValueError(f"local_deviatoric_strain: radius = {radius!r} must be > 0 [m]")
    n = len(x0)
    lo = x0.min(axis=0)
    nc = np.maximum(1, np.floor((x0.max(axis=0) - lo) / radius).astype(np.int64) + 1)
    ijk = np.minimum(((x0 - lo) / radius).astype(np.int64), nc - 1)
    cell = (ijk[:, 0] * nc[1] + ijk[:, 1]) * nc[2] + ijk[:, 2]
    order = np.argsort(cell, kind="stable").astype(np.int64)
    counts = np.bincount(cell, minlength=int(np.prod(nc))).astype(np.int64)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    grad = np.empty((n, 3, 3))
    n_nb = np.zeros(n, np.int64)
    _local_gradients(x0, x1 - x0, cell.astype(np.int64), order, starts, counts, nc.astype(np.int64),
                     float(radius), grad, n_nb)
    eps = 0.5 * (grad + np.transpose(grad, (0, 2, 1)))
    tr = np.trace(eps, axis1=1, axis2=2)
    dev = eps - tr[:, None, None] / 3.0 * np.eye(3)[None]
    eq = np.sqrt(2.0 / 3.0 * np.einsum("nij,nij->n", dev, dev))
    return eq, n_nb


def homogeneous_gradient(x0, x1) -> np.ndarray:
    """Best-fit uniform displacement gradient (3, 3) of all points (least squares about their centroids)."""
    d0 = x0 - x0.mean(axis=0)
    du = (x1 - x0) - (x1 - x0).mean(axis=0)
    return np.linalg.solve(d0.T @ d0, d0.T @ du).T
