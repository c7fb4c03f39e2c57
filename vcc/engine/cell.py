"""A deforming periodic cell: homogeneous (affine) deformation of a periodic box at a diagonal velocity gradient.

The scheme (what :meth:`vcc.engine.simulation.Simulation.set_strain_rate` switches on) is the *velocity* form of
homogeneous deformation (YADE's ``Cell.homoDeform`` "velocity" mode; LAMMPS ``fix deform ... remap v`` for the
images): grains keep their **lab-frame** velocities and move by them only (their positions are never remapped),
while the box, centred on a fixed point c, changes its lengths as dL/dt = D L, D = diag(rate) [1/s] (tension
positive: a length grows when its rate is > 0). What makes the deformation homogeneous is three things:

* **images move with the cell**: a periodic image displaced by the lattice vector s = (k_x L_x, k_y L_y, k_z L_z)
  (k in {-1, 0, 1}) has velocity v + D s, the mean field's velocity difference over s, and its shift follows
  the lengths every step (k fixed between neighbour builds). A contact across a face then sees the true
  relative velocity, affine part included, through the engine's own contact law; the pair kernel adds
  (D s_j - D s_i) apart from v_j - v_i, as it adds the shifts apart from x_j - x_i, so that a pair split over
  two ranks gets the same bits on both (adding D s into the ghost's velocity would round differently on the
  rank that holds the other grain as the image);
* **a grain that leaves a face re-enters the opposite one with its velocity shifted** by -D (the length it was
  moved by): v <- v - D s when x <- x - s (LAMMPS ``remap v``), so its fluctuation v - D (x - c) is the same
  on both sides;
* **a change of the rate is applied to every grain at once**: v <- v + (D' - D)(x - c), the mean field's
  change, so that a new rate does not have to travel in from the faces as a wave (YADE's homogeneous velocity
  update; the fluctuation is untouched).

Why this form rather than the position form (LAMMPS ``remap x``: grains carry the fluctuation velocity and are
moved affinely with the box): the engine's contact kernels take v_j - v_i as the relative velocity, and only
with lab-frame velocities does that include the affine part D (x_j - x_i), which loads the tangential springs
and dashpots as the deformation demands; the position form would need D d added inside every contact law.
The equation of motion is SLLOD's in the lab frame, x'' = F/m + D^2 (x - c) (Evans & Morriss): the flow's own
acceleration, so that under a constant D a grain moving with the mean field stays on it (x - c grows as
exp(D t), as the lengths do) and a contact inside the cell loads exactly as the same contact across a face;
without it the grains would move at constant velocity while the faces accelerate, and contacts across a face
would load by L (D t)^2 / 2 more (tests/element/test_periodic.py measured 4 % on a 30-step test).

PFC local damping acts on the **fluctuation** v - D (x - c) in a cell (as YADE damps in a periodic cell): damping
the lab-frame velocity would resist the homogeneous flow itself, a spurious viscous stress proportional to the
damping coefficient. Rotations: a diagonal D has no spin, so w is damped as usual.

Kernels take arrays and scalars only.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from vcc.engine.integrate import _damped   # the one local-damping law (signed by the fluctuation here)

__all__ = ["kick_cell", "wrap_cell", "cell_ghosts", "remap_velocity", "image_index", "cell_lengths_after",
           "kinetic_moments"]


@njit(cache=True, error_model="numpy")
def kick_cell(n, x, v, w, f_int, t_int, inv_q, radius, mass, inertia, half_dt, alpha, gx, gy, gz, rotation_fixed,
              rate, centre):
    """vcc.engine.integrate.kick in a deforming cell: the same half-step update plus the flow's acceleration
    rate^2 (x - centre), with local damping signed by the fluctuation velocity v - rate (x - centre) [m/s]
    (module doc)."""
    for i in range(n):
        m = mass[i]
        qf = 1.0 / inv_q[i]
        for d in range(3):
            f = f_int[i, d] * qf + m * (gx if d == 0 else (gy if d == 1 else gz))
            xc = x[i, d] - centre[d]
            vf = v[i, d] - rate[d] * xc
            # SLLOD in the lab frame: the homogeneous flow's own acceleration D^2 (x - c) keeps a grain that
            # moves with the mean field on it (x - c = (x0 - c) exp(D t), as the cell's lengths)
            v[i, d] += half_dt * (_damped(f, vf, alpha) / m + rate[d] * rate[d] * xc)
    if rotation_fixed:
        for i in range(n):
            for d in range(3):
                w[i, d] = 0.0
    else:
        for i in range(n):
            qt = 1.0 / inv_q[i] * radius[i]
            inv_i = half_dt / inertia[i]
            for d in range(3):
                w[i, d] += _damped(t_int[i, d] * qt, w[i, d], alpha) * inv_i


@njit(cache=True, error_model="numpy")
def wrap_cell(n, x, v, lo, hi, periodic, rate):
    """Bring the first n positions into [lo, hi) along periodic axes; a grain moved by -L along an axis gets
    its velocity shifted by -rate L (and by +rate L when moved by +L): the image's velocity. Returns the
    number of grains wrapped."""
    moved = 0
    for d in range(3):
        if not periodic[d]:
            continue
        length = hi[d] - lo[d]
        dv = rate[d] * length
        for i in range(n):
            while x[i, d] >= hi[d]:
                x[i, d] -= length
                v[i, d] -= dv
                moved += 1
            while x[i, d] < lo[d]:
                x[i, d] += length
                v[i, d] += dv
                moved += 1
    return moved


@njit(cache=True, error_model="numpy")
def image_index(n_local, n_ghost, shift, length, image):
    """image[g] = the lattice indices k (shift = k L) of ghost g, from its shift [m] at a neighbour build."""
    for g in range(n_ghost):
        for d in range(3):
            image[g, d] = int(round(shift[n_local + g, d] / length[d])) if length[d] > 0.0 else 0


@njit(cache=True, error_model="numpy")
def cell_ghosts(n_local, n_ghost, image, length, shift):
    """Ghost g's shift = k L for the current lengths [m] (its velocity offset rate x shift is added by the pair
    kernel, vcc.engine.forces.pair_forces, apart from v_j - v_i: bitwise the same on every rank)."""
    for g in range(n_ghost):
        t = n_local + g
        for d in range(3):
            k = image[g, d]
            shift[t, d] = 0.0 if k == 0 else k * length[d]


@njit(cache=True, error_model="numpy")
def remap_velocity(n, x, v, drate, centre):
    """v += drate (x - centre) for the first n grains: a change of the cell's rate applied homogeneously."""
    for i in range(n):
        for d in range(3):
            if drate[d] != 0.0:
                v[i, d] += drate[d] * (x[i, d] - centre[d])


def cell_lengths_after(length: np.ndarray, rate: np.ndarray, dt: float) -> np.ndarray:
    """The lengths [m] one step later: L (1 + D dt + (D dt)^2 / 2), what velocity Verlet gives a grain carried by
    the mean field with the flow's acceleration D^2 (x - c) (so it keeps its place relative to the box)."""
    h = rate * dt
    return length * (1.0 + h + 0.5 * h * h)


def kinetic_moments(mass, x, v, rate, centre) -> np.ndarray:
    """The per-grain terms m v' (x) v' [J] of the kinetic stress, v' = v - rate (x - centre) the fluctuation
    velocity, per grain (n, 9), so that the caller sums them exactly over ranks and divides by the volume."""
    vf = v - rate[None, :] * (x - centre[None, :])
    return (mass[:, None, None] * vf[:, :, None] * vf[:, None, :]).reshape(len(mass), 9)

