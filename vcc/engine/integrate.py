"""Explicit time integration: velocity Verlet for translation and rotation of spheres (as LAMMPS nve/sphere).

    v <- v + dt/2 (F + F_d + m g)/m;  w <- w + dt/2 (T + T_d)/I       (kick)
    x <- x + dt v                                                     (drift)
    forces at the new positions (velocity-dependent terms see the half-step velocity)
    v <- v + dt/2 (F + F_d + m g)/m;  w <- w + dt/2 (T + T_d)/I       (kick)

F_d is PFC local damping, -alpha |F_k| sign(v_k) per degree of freedom (force including gravity).
Rotation: ROT_FREE / ROT_RESISTED integrate w; ROT_FIXED keeps w = 0 (inhibited rotation, the earlier VCC).
"""
import math

from numba import njit

ROT_FREE = 0
ROT_RESISTED = 1
ROT_FIXED = 2


@njit(cache=True, error_model="numpy")
def _damped(f, vel, alpha):
    if alpha == 0.0 or vel == 0.0:
        return f
    return f - alpha * abs(f) * (1.0 if vel > 0.0 else -1.0)


@njit(cache=True, error_model="numpy")
def kick(n, v, w, f_int, t_int, inv_q, radius, mass, inertia, half_dt, alpha, gx, gy, gz, rotation_fixed):
    """Half-step velocity update of the first n particles from the fixed-point forces and torques.

    Particle i's force quantum is 1/inv_q[i] [N] and its torque quantum radius[i]/inv_q[i] [N m].
    """
    for i in range(n):
        m = mass[i]
        qf = 1.0 / inv_q[i]
        qt = qf * radius[i]
        fx = f_int[i, 0] * qf + m * gx
        fy = f_int[i, 1] * qf + m * gy
        fz = f_int[i, 2] * qf + m * gz
        v[i, 0] += half_dt * _damped(fx, v[i, 0], alpha) / m
        v[i, 1] += half_dt * _damped(fy, v[i, 1], alpha) / m
        v[i, 2] += half_dt * _damped(fz, v[i, 2], alpha) / m
        if rotation_fixed:
            w[i, 0] = 0.0
            w[i, 1] = 0.0
            w[i, 2] = 0.0
        else:
            inv_i = half_dt / inertia[i]
            w[i, 0] += _damped(t_int[i, 0] * qt, w[i, 0], alpha) * inv_i
            w[i, 1] += _damped(t_int[i, 1] * qt, w[i, 1], alpha) * inv_i
            w[i, 2] += _damped(t_int[i, 2] * qt, w[i, 2], alpha) * inv_i


@njit(cache=True, error_model="numpy")
def drift(n, x, v, x0, dt, v_limit, w, rotation):
    """x += dt v and rotation += dt w (the accumulated rotation vector [rad]). Returns (largest squared displacement since the last build [m^2], first bad particle or -1).

    A particle is bad when its position or velocity is not finite or its speed exceeds v_limit [m/s].
    """
    disp2 = 0.0
    bad = -1
    v2_limit = v_limit * v_limit
    for i in range(n):
        vx = v[i, 0]
        vy = v[i, 1]
        vz = v[i, 2]
        v2 = vx * vx + vy * vy + vz * vz
        if not (v2 <= v2_limit):   # catches NaN too
            if bad < 0:
                bad = i
        x[i, 0] += dt * vx
        x[i, 1] += dt * vy
        x[i, 2] += dt * vz
        rotation[i, 0] += dt * w[i, 0]
        rotation[i, 1] += dt * w[i, 1]
        rotation[i, 2] += dt * w[i, 2]
        dx = x[i, 0] - x0[i, 0]
        dy = x[i, 1] - x0[i, 1]
        dz = x[i, 2] - x0[i, 2]
        d2 = dx * dx + dy * dy + dz * dz
        if d2 > disp2:
            disp2 = d2
    if not math.isfinite(disp2) and bad < 0:
        bad = 0
    return disp2, bad


@njit(cache=True, error_model="numpy")
def bad_particles(n, x, v, v_limit):
    """Indices of particles with non-finite state or speed above v_limit [m/s]."""
    out = []
    v2_limit = v_limit * v_limit
    for i in range(n):
        v2 = v[i, 0] ** 2 + v[i, 1] ** 2 + v[i, 2] ** 2
        ok = v2 <= v2_limit and math.isfinite(x[i, 0]) and math.isfinite(x[i, 1]) and math.isfinite(x[i, 2])
        if not ok:
            out.append(i)
    return out
