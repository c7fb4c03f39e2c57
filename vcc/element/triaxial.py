"""Drained triaxial compression of a DEM element (six rigid servo walls), with grain rotations and shear band.

The seeds' calibration test (Rorato et al. 2020; REFERENCE.md sec. 1), as PFC users run it:

1. **Sample.** ``n_particles`` spheres (uniform diameters in [d_min, d_max], or a named grading) are put,
   shrunk, on a jittered cubic lattice in a box of six frictionless plane walls sized for a loose solid
   fraction, and grown to full size with ``prep_friction`` (radius expansion). Six stress servos
   (:class:`vcc.lab.servo.StressServo`, PFC gain; each wall's area follows the other walls) then compress the box
   isotropically to ``confining_stress`` p0, still with ``prep_friction`` (low friction gives a dense sample),
   until every wall is within ``stress_tolerance`` of p0 and the unbalanced-force ratio is below its limit.
   This state does not depend on the shear parameters and is cached (``prepare``).
2. **Model switch.** The contact model of the shearing stage replaces the preparation one (as in the seeds:
   "change the contact model to the linear rolling resistance model"): sliding friction ``friction``, the
   rotation mode of ``rotation_preset`` (free; fixed = rotations inhibited; resisted = rolling resistance
   with per-particle mu_r from a constant or from sphericity through mu_r = a psi^b, contact mu_r = min of
   the two grains), contact tangential history carried over. The six servos hold p0 for ``hold_steps``.
3. **Drained compression.** Top and bottom plates move towards each other at a constant speed giving the
   axial strain rate eps_dot = I_target sqrt(p0 / rho) / d50 at the start (``inertial_number``; or give
   ``strain_rate``), the four lateral walls stay stress servos at sigma3 = p0. ``n_records`` records to
   ``axial_strain_max``.

Conventions (geomechanics: **compression positive**):

* eps_a = (H0 - H) / H0 [-], H the plate distance, H0 at the start of shearing;
* eps_v = (V0 - V) / V0 [-], V = Lx Ly H the box volume (contraction > 0, **dilation < 0**);
* sigma1 = (F_top + F_bottom) / (2 Lx Ly), sigma3 = mean over the four lateral walls of F / (L H) [Pa],
  F the sum of the normal forces of each wall's contacts (the walls are frictionless);
* q = sigma1 - sigma3, p = (sigma1 + 2 sigma3) / 3 [Pa], stress_ratio = q / p [-];
* inertial number I = eps_dot d50 / sqrt(p / rho) [-], eps_dot = 2 v / H the current axial strain rate, d50
  the mass-median grain diameter, rho the grain density *after* density scaling (so I is reported honestly
  when masses are scaled: scaling rho by s at the same I slows the plates by sqrt(s)).

Grain rotations: every step each grain adds w dt to a rotation increment and |w| dt to its rotation path [rad];
at each record the increment (small: a few hundred steps) is composed into the grain's orientation quaternion
(``compose_rotation``), so ``rotation`` is the net rotation angle in [0, pi] since the start of shearing (what
DVC measures between two scans) and ``rotation_path`` the path length (>= rotation; grows with rattling). The
increments are sums over steps, so they add up correctly over ranks whatever grain migrates.

Lateral servos: the PFC P-law lags a wall that must follow a dilating sample; an integral trim of the servo
target (``servo_trim``, :class:`TrimmedServo`) holds sigma3 at p0 while shearing.

Shear band: the local strain of each grain over the shearing stage is the best-fit (least squares) uniform
displacement gradient L of the grains whose centres lay within ``strain_radius`` d50 of it at the start,
du_ij ~ L dX_ij; with eps = sym(L) the deviatoric strain is eps_q = sqrt(2/3 e:e), e the deviator of eps
(eps_q = eps_a in isochoric triaxial compression, 2/3 (eps_1 - eps_3) in general). Grains with eps_q >
``band_threshold`` (0.10, the seeds' criterion) are in the band; reported: their fraction and the mean
rotation inside and outside.
"""
from __future__ import annotations

import ast
import csv
import json
import math
import os
import time
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path

import numpy as np
from numba import njit

from vcc.engine.contact import ContactModel, LinearSpring, RollingResistance
from vcc.engine.particles import Particles
from vcc.lab.servo import StressServo
from vcc.analysis.shape import MU_R_SINGLE_HIGH, MU_R_SINGLE_LOW, ROTATION_PRESETS, RollingFrictionLaw, expected_mu_r, \
    rotation_preset
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.walls import PlaneWall

__all__ = ["TriaxialSpec", "TriaxialResult", "Prepared", "prepare", "build_simulation", "run_triaxial", "run_series",
           "series_table", "plot_series", "TriaxialJob", "TriaxialJobError", "load_job", "job_from_dict",
           "inertial_number", "strain_rate_for", "box_strains", "wall_stresses", "principal_stresses",
           "mass_median_diameter", "local_deviatoric_strain", "homogeneous_gradient", "accumulate_rotation",
           "compose_rotation", "rotation_angle", "TrimmedServo", "SERIES"]

SERIES = ("free", "single_low", "single_high", "variable_low", "variable_high", "fixed")
WALL_NAMES = ("x-", "x+", "y-", "y+", "bottom", "top")
GRADINGS = ("ticino_ts4",)
# the single-value series are the mean mu_r of these sphericity presets (vcc.analysis.shape): used when a, b differ
# from the default law
_SINGLE_SOURCE = {"single_low": ("caicos", MU_R_SINGLE_LOW), "single_high": ("hostun", MU_R_SINGLE_HIGH)}
_DEFAULT_LAW = RollingFrictionLaw()


# =========================================================================================================
# the specification
# =========================================================================================================
def _fail(field_name, value, allowed):
    raise ValueError(f"TriaxialSpec.{field_name} = {value!r} is not allowed: {allowed}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


@dataclass(frozen=True)
class TriaxialSpec:
    """A drained triaxial compression test of a DEM element. SI units; checked on construction."""

    n_particles: int = 2000            # number of grains [-]
    d_min: float = 0.8e-3              # smallest diameter of the uniform grading [m]
    d_max: float = 1.2e-3              # largest diameter of the uniform grading [m]
    gsd: str | None = None             # named grading instead of the uniform one: 'ticino_ts4'
    gsd_scale: float = 1.0             # the named grading's sizes times this [-]
    density: float = 2500.0            # grain density [kg/m^3]
    shape: str = "prism"               # sample shape: 'prism' (box of six plane walls)
    aspect_ratio: float = 1.0          # initial height / width of the box [-]
    prep_friction: float = 0.05        # sliding friction while the sample is made and compressed [-]
    confining_stress: float = 100e3    # p0 = sigma3 [Pa]
    friction: float = 0.5              # sliding friction of the shearing stage [-]
    wall_friction: float = 0.0         # [-] (REFERENCE.md sec. 2: frictionless walls)
    E_mod: float = 4.0e8               # PFC effective modulus [Pa]
    k_ratio: float = 2.0               # k_n / k_s [-]
    rotation_preset: str = "free"      # vcc.analysis.shape.rotation_preset name (SERIES)
    mu_r: float | None = None          # one rolling friction for every grain [-]: overrides the preset
    rolling_a: float = 0.1963          # mu_r = a psi^b of the variable series [-]
    rolling_b: float = -8.982          # [-]
    size_correlation: float = 0.0      # rank correlation of psi with grain volume (variable series) [-]
    kr_factor: float = 1.0             # rolling stiffness k_r = kr_factor k_s Rbar^2 [-]
    local_damping: float = 0.7         # PFC local damping, every stage [-]
    inertial_number: float = 5.0e-4    # target I at the start of shearing [-]
    strain_rate: float | None = None   # axial strain rate [1/s]: overrides inertial_number
    axial_strain_max: float = 0.12     # end of the test [-]
    n_records: int = 150               # records along the shearing [-]
    hold_steps: int = 2000             # steps at p0 after the model switch [-]
    strain_radius: float = 2.0         # neighbourhood radius of the local strain [d50]
    band_threshold: float = 0.10       # local deviatoric strain of the shear band [-]
    seed: int = 1
    density_scale: float = 1.0         # masses and inertias times this [-]
    dt_safety: float = 0.2             # time step / critical time step [-]
    servo_gain: float = 0.5            # PFC servo alpha [-]
    servo_trim: float = 2e-3           # integral trim of the lateral servos while shearing [1/step]
    stress_tolerance: float = 0.005    # isotropic state: every wall within this of p0 [-]
    unbalanced_limit: float = 5.0e-3   # isotropic state: unbalanced-force ratio below this [-]
    max_prep_steps: int = 400_000      # give up making the sample after this many steps [-]

    def __post_init__(self):
        if not (_is_int(self.n_particles) and 8 <= self.n_particles <= 2_000_000):
            _fail("n_particles", self.n_particles, "an integer in [8, 2e6]")
        for name in ("d_min", "d_max", "density", "confining_stress", "E_mod", "k_ratio", "gsd_scale",
                     "aspect_ratio", "density_scale", "kr_factor"):
            v = getattr(self, name)
            if not (_is_number(v) and v > 0):
                _fail(name, v, "must be a finite number > 0" + (" [m]" if name.startswith("d_") else ""))
        if not self.d_min <= self.d_max:
            _fail("d_max", self.d_max, f"must be >= d_min = {self.d_min!r} [m]")
        if self.gsd is not None and self.gsd not in GRADINGS:
            _fail("gsd", self.gsd, f"None (uniform d_min-d_max) or one of {GRADINGS}")
        if self.shape != "prism":
            _fail("shape", self.shape, "'prism' (a box of six servo walls; the cylinder is not implemented)")
        if not 0.25 <= self.aspect_ratio <= 4.0:
            _fail("aspect_ratio", self.aspect_ratio, "height / width in [0.25, 4]")
        for name in ("prep_friction", "friction", "wall_friction"):
            v = getattr(self, name)
            if not (_is_number(v) and 0.0 <= v <= 10.0):
                _fail(name, v, "a sliding friction coefficient in [0, 10]")
        if self.rotation_preset not in ROTATION_PRESETS:
            _fail("rotation_preset", self.rotation_preset, f"one of {list(ROTATION_PRESETS)}")
        if self.mu_r is not None and not (_is_number(self.mu_r) and self.mu_r > 0):
            _fail("mu_r", self.mu_r, "None (use the preset) or a finite rolling friction > 0")
        if not (_is_number(self.rolling_a) and self.rolling_a > 0):
            _fail("rolling_a", self.rolling_a, "a finite number > 0 (mu_r = a psi^b: a is the sphere's mu_r)")
        if not _is_number(self.rolling_b):
            _fail("rolling_b", self.rolling_b, "a finite number (<= 0: rounder grains roll more easily)")
        if not (_is_number(self.size_correlation) and -1.0 <= self.size_correlation <= 1.0):
            _fail("size_correlation", self.size_correlation, "a rank correlation in [-1, 1]")
        if not (_is_number(self.local_damping) and 0.0 <= self.local_damping < 1.0):
            _fail("local_damping", self.local_damping, "must lie in [0, 1)")
        if not (_is_number(self.inertial_number) and 0.0 < self.inertial_number <= 0.1):
            _fail("inertial_number", self.inertial_number, "in (0, 0.1] (quasi-static: below 1e-3)")
        if self.strain_rate is not None and not (_is_number(self.strain_rate) and self.strain_rate > 0):
            _fail("strain_rate", self.strain_rate, "None (from inertial_number) or an axial strain rate > 0 [1/s]")
        if not (_is_number(self.axial_strain_max) and 0.0 < self.axial_strain_max <= 0.4):
            _fail("axial_strain_max", self.axial_strain_max, "in (0, 0.4]")
        for name, lo in (("n_records", 2), ("hold_steps", 0), ("max_prep_steps", 1000), ("seed", 0)):
            v = getattr(self, name)
            if not (_is_int(v) and v >= lo):
                _fail(name, v, f"an integer >= {lo}")
        if not (_is_number(self.strain_radius) and 1.0 <= self.strain_radius <= 10.0):
            _fail("strain_radius", self.strain_radius, "in [1, 10] d50 (enough neighbours for a 3-D fit)")
        if not (_is_number(self.band_threshold) and self.band_threshold > 0):
            _fail("band_threshold", self.band_threshold, "a deviatoric strain > 0")
        if not (_is_number(self.dt_safety) and 0.0 < self.dt_safety <= 0.5):
            _fail("dt_safety", self.dt_safety, "in (0, 0.5]")
        if not (_is_number(self.servo_gain) and 0.0 < self.servo_gain < 1.0):
            _fail("servo_gain", self.servo_gain, "PFC's alpha in (0, 1)")
        if not (_is_number(self.servo_trim) and 0.0 <= self.servo_trim <= 0.05):
            _fail("servo_trim", self.servo_trim, "in [0, 0.05] per step (0: the plain PFC servo)")
        if not (_is_number(self.stress_tolerance) and 0.0 < self.stress_tolerance < 0.2):
            _fail("stress_tolerance", self.stress_tolerance, "a relative band in (0, 0.2)")
        if not (_is_number(self.unbalanced_limit) and 0.0 < self.unbalanced_limit < 1.0):
            _fail("unbalanced_limit", self.unbalanced_limit, "in (0, 1)")

    # ------------------------------------------------------------------ derived
    @property
    def law(self) -> RollingFrictionLaw:
        return RollingFrictionLaw(self.rolling_a, self.rolling_b)

    @property
    def rotation_mode(self) -> str:
        """'free', 'fixed' or 'resisted' of the shearing stage."""
        if self.mu_r is not None:
            return "resisted"
        return rotation_preset(self.rotation_preset).rotation_mode

    @property
    def label(self) -> str:
        """The rotation case: the preset name, or 'mu_r=<value>' when mu_r is given."""
        return f"mu_r={self.mu_r:g}" if self.mu_r is not None else self.rotation_preset

    def prep_key(self) -> tuple:
        """The fields the prepared isotropic sample depends on."""
        return tuple(getattr(self, f) for f in _PREP_FIELDS)


_PREP_FIELDS = ("n_particles", "d_min", "d_max", "gsd", "gsd_scale", "density", "shape", "aspect_ratio",
                "prep_friction", "confining_stress", "wall_friction", "E_mod", "k_ratio", "local_damping", "seed",
                "density_scale", "dt_safety", "servo_gain", "stress_tolerance", "unbalanced_limit",
                "max_prep_steps")


# =========================================================================================================
# formulas (tested on their own)
# =========================================================================================================
def inertial_number(strain_rate: float, d: float, p: float, rho: float) -> float:
    """I = eps_dot d / sqrt(p / rho) [-]; strain_rate [1/s], d [m], p [Pa], rho [kg/m^3]."""
    return strain_rate * d / math.sqrt(p / rho)


def strain_rate_for(inertial: float, d: float, p: float, rho: float) -> float:
    """The strain rate [1/s] giving inertial number ``inertial`` [-] (inverse of :func:`inertial_number`)."""
    return inertial * math.sqrt(p / rho) / d


def box_strains(lo0, hi0, lo, hi) -> tuple[float, float]:
    """(eps_a, eps_v) [-] of a box (corners [m]) from (lo0, hi0) to (lo, hi); axis 2 is axial; compression > 0."""
    l0 = np.asarray(hi0, float) - np.asarray(lo0, float)
    l1 = np.asarray(hi, float) - np.asarray(lo, float)
    return float(1.0 - l1[2] / l0[2]), float(1.0 - np.prod(l1) / np.prod(l0))


def _box_corners(walls) -> tuple[np.ndarray, np.ndarray]:
    w = {x.name: x for x in walls}
    lo = np.array([w["x-"].point[0], w["y-"].point[1], w["bottom"].point[2]])
    hi = np.array([w["x+"].point[0], w["y+"].point[1], w["top"].point[2]])
    return lo, hi


def wall_stresses(walls) -> dict:
    """Normal stress on each box wall [Pa]: its contacts' normal force over its current face area."""
    lo, hi = _box_corners(walls)
    ln = hi - lo
    area = {"x-": ln[1] * ln[2], "x+": ln[1] * ln[2], "y-": ln[0] * ln[2], "y+": ln[0] * ln[2],
            "bottom": ln[0] * ln[1], "top": ln[0] * ln[1]}
    return {w.name: (w.reading.normal_force / area[w.name] if w.reading is not None else 0.0) for w in walls}


def principal_stresses(walls) -> tuple[float, float]:
    """(sigma1, sigma3) [Pa]: mean of the plates, mean of the four lateral walls."""
    s = wall_stresses(walls)
    return 0.5 * (s["top"] + s["bottom"]), 0.25 * (s["x-"] + s["x+"] + s["y-"] + s["y+"])


# =========================================================================================================
# kernels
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


# =========================================================================================================
# the sample
# =========================================================================================================
def _diameters(spec: TriaxialSpec, rng) -> np.ndarray:
    if spec.gsd is None:
        return rng.uniform(spec.d_min, spec.d_max, spec.n_particles)
    from scaling import ticino_ts4
    g = ticino_ts4()
    if spec.gsd_scale != 1.0:
        g = g.scaled(spec.gsd_scale)
    return np.asarray(g.sample_diameters(n=spec.n_particles, rng=rng), float)


def mass_median_diameter(d) -> float:
    """d50 [m]: the diameter below which half of the solid volume lies."""
    d = np.sort(np.asarray(d, float))
    c = np.cumsum(d**3)
    return float(np.interp(0.5 * c[-1], c, d))


def _lattice(spec: TriaxialSpec, radii: np.ndarray, rng, phi: float = 0.5):
    """Shrunk grains on a jittered cubic lattice filling a box of solid fraction <= phi at full size.

    Returns positions [m], the shrink factor [-] and the box corners lo, hi [m] (lo = 0)."""
    n = len(radii)
    volume = float(np.sum(4.0 / 3.0 * math.pi * radii**3)) / phi
    width = (volume / spec.aspect_ratio) ** (1.0 / 3.0)
    a = (volume / n) ** (1.0 / 3.0)
    nx, nz = int(math.ceil(width / a)), int(math.ceil(spec.aspect_ratio * width / a))
    while nx * nx * nz < n:                        # rounding: one more layer
        nz += 1
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(nx), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    sites = (g + 0.5) * a
    x = sites[rng.choice(len(sites), size=n, replace=False)]
    shrink = min(0.999, 0.45 * a / float(radii.max()))
    room = 0.5 * a - shrink * radii                # each grain stays inside its own cell: no overlap
    x = x + rng.uniform(-1.0, 1.0, x.shape) * (0.95 * room)[:, None]
    return x, shrink, np.zeros(3), np.array([nx * a, nx * a, nz * a])


def _box_walls(lo, hi, friction: float) -> list[PlaneWall]:
    """The six walls in WALL_NAMES order, normals into the box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    c = 0.5 * (lo + hi)
    spec = (("x-", 0, lo, 1.0), ("x+", 0, hi, -1.0), ("y-", 1, lo, 1.0), ("y+", 1, hi, -1.0),
            ("bottom", 2, lo, 1.0), ("top", 2, hi, -1.0))
    walls = []
    for name, ax, corner, sign in spec:
        point = c.copy()
        point[ax] = corner[ax]
        normal = np.zeros(3)
        normal[ax] = sign
        walls.append(PlaneWall(name=name, point=tuple(point), normal=tuple(normal), friction=friction))
    return walls


def _area_fn(walls, name: str):
    """area_fn(wall): the current face area [m^2] of box wall ``name`` from the other walls' positions."""
    w = {x.name: x for x in walls}
    axes = {"x": (1, 2), "y": (0, 2), "bottom": (0, 1), "top": (0, 1)}[name.rstrip("+-")]
    pairs = {0: ("x-", "x+"), 1: ("y-", "y+"), 2: ("bottom", "top")}

    def area(_wall) -> float:
        out = 1.0
        for ax in axes:
            a, b = pairs[ax]
            out *= float(w[b].point[ax] - w[a].point[ax])
        return out
    return area


class TrimmedServo:
    """A StressServo whose own target is trimmed by integral action so that the measured stress holds
    ``target`` [Pa] while the wall keeps moving.

    The PFC P-law lags a wall that must follow a deforming sample (a dilating triaxial sample pushes the
    lateral walls out: the stress sits above target by about v k dt / (alpha A target), vcc.lab.servo); the trim
    target_inner <- target_inner + trim (target - sigma) per step, 0 < trim << alpha, removes that offset on
    a time scale of 1/trim steps, far slower than the servo's own loop (stable). The inner target stays in
    [0.5, 1.5] target.
    """

    def __init__(self, target: float, area_fn, *, gain_factor: float, max_speed: float, trim: float = 2e-3):
        self.target_stress = float(target)
        self.trim = float(trim)
        self.inner = StressServo(target, area_fn=area_fn, gain_factor=gain_factor, max_speed=max_speed,
                                 approach_speed=max_speed, tolerance=0.01)

    def __call__(self, wall, reading, dt) -> float:
        sigma = self.inner.measured_stress     # of the previous call: the trim is slow, a step late is fine
        if self.trim > 0.0 and sigma is not None and reading is not None and reading.contacts > 0:
            t = self.inner.target_stress + self.trim * (self.target_stress - sigma)
            self.inner.target_stress = min(1.5 * self.target_stress, max(0.5 * self.target_stress, t))
        return self.inner(wall, reading, dt)

    @property
    def measured_stress(self):
        return self.inner.measured_stress

    def error(self):
        """(measured stress - target) / target [-] of the last call; None before the first."""
        m = self.inner.measured_stress
        return None if m is None else (m - self.target_stress) / self.target_stress


def _attach_servos(walls, names, target: float, max_speed: float, gain: float, trim: float = 0.0) -> dict:
    out = {}
    for wall in walls:
        if wall.name in names:
            wall.controller = TrimmedServo(target, _area_fn(walls, wall.name), gain_factor=gain,
                                           max_speed=max_speed, trim=trim)
            wall.normal_speed = 0.0
            out[wall.name] = wall.controller
    return out


def _contact(spec: TriaxialSpec, friction: float, rolling: bool) -> ContactModel:
    return ContactModel(LinearSpring(E_mod=spec.E_mod, k_ratio=spec.k_ratio), friction=friction,
                        rolling=RollingResistance(kr_factor=spec.kr_factor) if rolling else None)


def _unbalanced(sim) -> float:
    from vcc.lab.measure import unbalanced_ratio
    return unbalanced_ratio(sim)


@dataclass(frozen=True, eq=False)
class Prepared:
    """An isotropically compressed sample at p0 (arrays ordered by global id)."""

    gid: np.ndarray            # [-]
    x: np.ndarray              # positions [m]
    v: np.ndarray              # [m/s]
    w: np.ndarray              # [rad/s]
    radius: np.ndarray         # [m]
    lo: np.ndarray             # box corners [m]
    hi: np.ndarray
    keys: np.ndarray           # contact history: pair keys (gid_lo << 32) | gid_hi
    ht: np.ndarray             # tangential spring of each pair [m]
    dt: float                  # time step [s]
    skin: float                # neighbour skin [m]
    d50: float                 # mass-median diameter [m]
    porosity: float            # of the box [-]
    coordination: float        # grain-grain contacts per grain [-]
    steps: int                 # preparation steps [-]
    seconds: float             # wall-clock time of the preparation [s]
    stresses: dict             # wall name -> stress [Pa] at the end


_CACHE: dict = {}
_CACHE_SIZE = 8


def prepare(spec: TriaxialSpec, domain=None, progress=None, use_cache: bool = True) -> Prepared:
    """Make the sample and compress it isotropically to p0 (module docstring, step 1); cached by
    :meth:`TriaxialSpec.prep_key` (the shear parameters do not matter)."""
    key = spec.prep_key()
    if use_cache and (domain is None or domain.size == 1) and key in _CACHE:
        return _CACHE[key]
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    d = _diameters(spec, rng)
    radii = 0.5 * d
    d50 = mass_median_diameter(d)
    x, shrink, lo, hi = _lattice(spec, radii, rng)
    model = _contact(spec, spec.prep_friction, rolling=False)
    m = 4.0 / 3.0 * math.pi * radii**3 * spec.density * spec.density_scale
    r_min, r_max = float(radii.min()), float(radii.max())
    i_min = float((0.4 * m * radii**2).min())
    dt = spec.dt_safety * model.critical_time_step(float(m.min()), r_min, r_max, i_min,
                                                   spec.density * spec.density_scale)
    skin = 0.2 * r_min
    settings = RunSettings(dt=dt, rotation="free", local_damping=spec.local_damping, skin=skin,
                           density_scale=spec.density_scale)
    walls = _box_walls(lo, hi, spec.wall_friction)
    sim = Simulation(Particles(x=x, radius=radii * shrink, density=spec.density), model, settings, walls=walls,
                     domain=domain, verbose=False, failure_path=None)
    # radius expansion (as vcc.chamber.specimen.generate): fast while apart, by small steps once overlaps grow
    from vcc.lab.measure import max_overlap_ratio
    total, grown, stalled = 1.0 / shrink, 1.0, 0
    while grown < total * (1.0 - 1e-12):
        room = 0.005 - max_overlap_ratio(sim)
        if room <= 0.0 and stalled < 20:
            stalled += 1
            sim.run(50)
            continue
        stalled = 0
        g = min(1.0 + max(0.5 * room, 1e-3), 1.03, total / grown)
        sim.scale_radii(g)
        grown *= g
        sim.run(50)
    s = sim.state
    n = s.n_local
    sim.scale_radii(radii[s.gid[:n] - 1] / s.radius[:n])       # exact final radii
    # isotropic compression by six servos with the preparation friction
    max_speed = 1e-4 * d50 / dt                                # 1e-4 d50 per step [m/s]
    servos = _attach_servos(walls, WALL_NAMES, spec.confining_stress, max_speed, spec.servo_gain)
    steps, ok, check = 0, 0, 500
    while ok < 3:
        sim.run(check)
        steps += check
        errors = [c.error() for c in servos.values()]
        on = all(e is not None and abs(e) <= spec.stress_tolerance for e in errors)
        ok = ok + 1 if (on and _unbalanced(sim) <= spec.unbalanced_limit) else 0
        if progress:
            progress("prepare", steps, spec.max_prep_steps)
        if steps >= spec.max_prep_steps:
            err = {k: round(c.error(), 4) if c.error() is not None else None for k, c in servos.items()}
            raise RuntimeError(f"triaxial sample: not at p0 = {spec.confining_stress} Pa after {steps} steps "
                               f"(wall errors {err}, unbalanced ratio {_unbalanced(sim):.2e}); raise "
                               "TriaxialSpec.max_prep_steps or stress_tolerance / unbalanced_limit")
    lo, hi = _box_corners(walls)
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * s.radius[: s.n_local] ** 3)
    from vcc.engine.neighbor import pair_keys
    keys = pair_keys(sim.pair_p, sim.pair_q, sim.n_pairs, s.gid)
    touching = np.any(sim.ht[: sim.n_pairs] != 0.0, axis=1)
    parts = sim.domain.allgather((keys[touching], sim.ht[: sim.n_pairs][touching]))
    keys = np.concatenate([p[0] for p in parts])
    ht = np.concatenate([p[1] for p in parts]) if len(keys) else np.zeros((0, 3))
    keys, first = np.unique(keys, return_index=True)           # a pair held by two ranks once
    prep = Prepared(gid=sim.ordered("gid"), x=sim.ordered("x"), v=sim.ordered("v"), w=sim.ordered("w"),
                    radius=sim.ordered("radius"), lo=lo, hi=hi, keys=keys, ht=ht[first], dt=dt, skin=skin,
                    d50=d50, porosity=1.0 - solid / float(np.prod(hi - lo)), coordination=sim.contacts_per_particle(),
                    steps=steps, seconds=time.perf_counter() - t0, stresses=wall_stresses(walls))
    if use_cache and (domain is None or domain.size == 1):
        while len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = prep
    return prep


# =========================================================================================================
# shearing
# =========================================================================================================
def _rolling_friction(spec: TriaxialSpec, n: int, diameters: np.ndarray):
    """Per-grain (psi, mu_r) [-] of the shearing stage (psi None unless the series is variable)."""
    mode = spec.rotation_mode
    if spec.mu_r is not None:
        return None, np.full(n, float(spec.mu_r))
    if mode == "fixed":
        return None, np.full(n, np.inf)   # rotations inhibited by the engine (w = 0); mu_r itself is unused
    if mode != "resisted":
        return None, np.zeros(n)          # free
    pre = rotation_preset(spec.rotation_preset)
    law = spec.law
    rng = np.random.default_rng([spec.seed, 7])   # its own stream: the sample does not depend on the preset
    if pre.variable:
        return pre.assign(n, rng, law=law, sizes=diameters, size_correlation=spec.size_correlation)
    source, value = _SINGLE_SOURCE[spec.rotation_preset]
    if law != _DEFAULT_LAW:               # the single value follows the law: the mean of the variable series
        value = expected_mu_r(source, law)
    return None, np.full(n, float(value))


def build_simulation(spec: TriaxialSpec, prep: Prepared, domain=None):
    """The shearing stage's simulation from a prepared sample: the contact model of ``spec`` (friction,
    rotation mode, per-grain mu_r), the six walls at the prepared positions, the contact history carried
    over. Returns (sim, walls, mu_r per grain by gid)."""
    from vcc.io.checkpoint import rebuild_with_history
    mode = spec.rotation_mode
    n = len(prep.gid)
    psi, mu_r = _rolling_friction(spec, n, 2.0 * prep.radius)
    contact = _contact(spec, spec.friction, rolling=(mode == "resisted"))
    settings = RunSettings(dt=prep.dt, rotation=mode, local_damping=spec.local_damping, skin=prep.skin,
                           density_scale=spec.density_scale)
    walls = _box_walls(prep.lo, prep.hi, spec.wall_friction)
    parts = Particles(x=prep.x, radius=prep.radius, density=spec.density, v=prep.v,
                      w=np.zeros_like(prep.w) if mode == "fixed" else prep.w, mu_r=mu_r,
                      psi=1.0 if psi is None else psi, gid=prep.gid)
    sim = Simulation(parts, contact, settings, walls=walls, domain=domain, verbose=False, failure_path=None)
    s = sim.state
    mine = np.isin(prep.keys >> 32, s.gid[: s.n_local]) | np.isin(prep.keys & 0xFFFFFFFF, s.gid[: s.n_local])
    rebuild_with_history(sim, prep.keys[mine], prep.ht[mine], np.zeros_like(prep.ht[mine]))
    sim.scale_radii(1.0)     # forces of the carried-over history (no step taken, no history advanced)
    return sim, walls, mu_r


def _sum_ranks(domain, a: np.ndarray) -> np.ndarray:
    if domain.size == 1:
        return a.copy()
    return np.sum(domain.allgather(a), axis=0)


RECORD_COLUMNS = (
    # name, unit, description
    ("axial_strain", "-", "eps_a = (H0 - H)/H0, compression positive"),
    ("volumetric_strain", "-", "eps_v = (V0 - V)/V0, compression positive (dilation < 0)"),
    ("sigma1", "Pa", "axial stress: mean of the plates' normal force / area"),
    ("sigma3", "Pa", "lateral stress: mean over the four lateral walls"),
    ("q", "Pa", "deviator stress sigma1 - sigma3"),
    ("p", "Pa", "mean stress (sigma1 + 2 sigma3)/3"),
    ("stress_ratio", "-", "q/p"),
    ("inertial_number", "-", "I = eps_dot d50 / sqrt(p/rho), rho after density scaling"),
    ("coordination", "-", "grain-grain contacts per grain"),
    ("porosity", "-", "1 - solid volume / box volume"),
    ("time", "s", "since the start of shearing"),
    ("rotation_band", "rad", "mean net rotation of the grains of the final shear band"),
    ("rotation_outside", "rad", "mean net rotation of the other grains"),
    ("rotation_mean", "rad", "mean net rotation of all grains"),
)
_HISTORY_NAMES = {"inertial_number": "inertial_number_history"}


@dataclass(eq=False)
class TriaxialResult:
    """A triaxial test: records along the shearing (arrays), scalars, and per-grain fields (by global id)."""

    spec: TriaxialSpec
    axial_strain: np.ndarray               # eps_a [-], compression positive
    volumetric_strain: np.ndarray          # eps_v [-], compression positive (dilation < 0)
    sigma1: np.ndarray                     # [Pa]
    sigma3: np.ndarray                     # [Pa]
    q: np.ndarray                          # [Pa]
    p: np.ndarray                          # [Pa]
    stress_ratio: np.ndarray               # q/p [-]
    inertial_number_history: np.ndarray    # I at each record [-]
    coordination: np.ndarray               # grain-grain contacts per grain [-]
    porosity: np.ndarray                   # [-]
    time: np.ndarray                       # since the start of shearing [s]
    rotation_band: np.ndarray              # mean net rotation of the (final) band's grains at each record [rad]
    rotation_outside: np.ndarray           # ... of the other grains [rad]
    rotation_mean: np.ndarray              # ... of all grains [rad]
    # scalars
    inertial_number: float                 # mean I over the shearing [-]
    strain_rate: float                     # initial axial strain rate [1/s]
    d50: float                             # mass-median diameter [m]
    dt: float                              # time step [s]
    initial_porosity: float                # at the start of shearing [-]
    mean_rotation_band: float              # mean net rotation in the band at the end [rad] (nan: no band)
    mean_rotation_outside: float           # ... outside it [rad] (nan: every grain in the band)
    band_fraction: float                   # fraction of grains in the band [-]
    steps: int = 0                         # shearing steps [-]
    prep_steps: int = 0                    # preparation steps [-]
    seconds: float = 0.0                   # wall-clock time of this run (preparation excluded) [s]
    label: str = ""                        # rotation case
    # per grain, ordered by gid (None after from_csv)
    rotation: np.ndarray | None = None             # net rotation angle in [0, pi] [rad]
    rotation_path: np.ndarray | None = None        # int |w| dt [rad]
    deviatoric_strain: np.ndarray | None = None    # local eps_q over the shearing [-]
    in_band: np.ndarray | None = None              # eps_q > band_threshold
    mu_r: np.ndarray | None = None                 # rolling friction [-]
    x_start: np.ndarray | None = None              # positions at the start of shearing [m]
    x_end: np.ndarray | None = None                # ... at the end [m]
    radius: np.ndarray | None = None               # [m]

    # ------------------------------------------------------------------ derived numbers
    @property
    def peak_stress_ratio(self) -> float:
        """max q/p [-]."""
        return float(np.nanmax(self.stress_ratio))

    @property
    def max_dilation(self) -> float:
        """Largest dilation -eps_v [-] (> 0 when the sample has expanded past its initial volume)."""
        return float(np.nanmax(-self.volumetric_strain))

    @property
    def dilatancy_rate(self) -> float:
        """-d eps_v / d eps_a over the last third of the test [-] (> 0: dilating)."""
        k = max(2, len(self.axial_strain) // 3)
        a, v = self.axial_strain[-k:], self.volumetric_strain[-k:]
        return float(-np.polyfit(a, v, 1)[0])

    def summary(self) -> str:
        return (f"{self.label}: peak q/p {self.peak_stress_ratio:.3f}, max dilation {self.max_dilation:.4f}, "
                f"final eps_v {self.volumetric_strain[-1]:+.4f} at eps_a {self.axial_strain[-1]:.3f}; band "
                f"{100 * self.band_fraction:.0f} % of the grains, mean rotation in / out "
                f"{self.mean_rotation_band:.4f} / {self.mean_rotation_outside:.4f} rad; I = "
                f"{self.inertial_number:.2e}; porosity {self.initial_porosity:.4f}; {self.steps} steps, "
                f"{self.seconds:.1f} s")

    # ------------------------------------------------------------------ I/O
    def _columns(self):
        return [(name, getattr(self, _HISTORY_NAMES.get(name, name)), unit) for name, unit, _ in RECORD_COLUMNS]

    def _metadata(self) -> dict:
        meta = {"label": self.label}
        for k in ("inertial_number", "strain_rate", "d50", "dt", "initial_porosity", "mean_rotation_band",
                  "mean_rotation_outside", "band_fraction", "steps", "prep_steps", "seconds"):
            meta[k] = getattr(self, k)
        for f in fields(TriaxialSpec):
            meta[f"spec.{f.name}"] = getattr(self.spec, f.name)
        return meta

    def to_csv(self, path) -> str:
        """Records as CSV, the scalars and the spec as ``# key = value`` lines before the header."""
        path = os.fspath(path)
        cols = self._columns()
        with open(path, "w", newline="", encoding="utf-8") as fh:
            fh.write("# vcc triaxial test (vcc.element.triaxial); compression positive; units: "
                     + ", ".join(f"{n} [{u}]" for n, _, u in cols) + "\n")
            for k, v in self._metadata().items():
                fh.write(f"# {k} = {v!r}\n")
            w = csv.writer(fh)
            w.writerow([n for n, _, _ in cols])
            for row in zip(*[c for _, c, _ in cols]):
                w.writerow([repr(float(v)) for v in row])
        return path

    @classmethod
    def from_csv(cls, path) -> "TriaxialResult":
        """Read back :meth:`to_csv` (per-grain fields are not in the CSV: None)."""
        path = os.fspath(path)
        meta, header, rows = {}, None, []
        with open(path, newline="", encoding="utf-8") as fh:
            for lineno, line in enumerate(fh, 1):
                s = line.strip()
                if not s:
                    continue
                if s.startswith("#"):
                    body = s[1:].strip()
                    if " = " in body and header is None:
                        k, v = body.split(" = ", 1)
                        try:
                            meta[k.strip()] = ast.literal_eval(v.strip())
                        except (ValueError, SyntaxError):
                            meta[k.strip()] = float(v) if v.strip() in ("nan", "inf", "-inf") else v.strip()
                    continue
                cells = [c.strip() for c in s.split(",")]
                if header is None:
                    header = cells
                    continue
                if len(cells) != len(header):
                    raise ValueError(f"{path} line {lineno}: {len(cells)} values, the header has {len(header)}")
                try:
                    rows.append([float(c) for c in cells])
                except ValueError:
                    bad = next(i for i, c in enumerate(cells) if not _floatable(c))
                    raise ValueError(f"{path} line {lineno}, column {bad + 1} ({header[bad]}): "
                                     f"{cells[bad]!r} is not a number") from None
        if header is None:
            raise ValueError(f"{path}: no header line")
        data = np.array(rows, float).reshape(-1, len(header))
        missing = [n for n, _, _ in RECORD_COLUMNS if n not in header]
        if missing:
            raise ValueError(f"{path}: header {header} lacks the columns {missing}")
        arrays = {_HISTORY_NAMES.get(n, n): data[:, header.index(n)] for n, _, _ in RECORD_COLUMNS}
        spec_kw = {k[5:]: v for k, v in meta.items() if k.startswith("spec.")}
        known = {f.name for f in fields(TriaxialSpec)}
        spec = TriaxialSpec(**{k: v for k, v in spec_kw.items() if k in known})
        scal = {k: meta.get(k, float("nan")) for k in ("inertial_number", "strain_rate", "d50", "dt",
                                                        "initial_porosity", "mean_rotation_band",
                                                        "mean_rotation_outside", "band_fraction")}
        ints = {k: int(meta.get(k, 0)) for k in ("steps", "prep_steps")}
        return cls(spec=spec, **arrays, **{k: float(v) for k, v in scal.items()}, **ints,
                   seconds=float(meta.get("seconds", 0.0)), label=str(meta.get("label", spec.label)))

    def to_hdf5(self, path) -> str:
        """Records, per-grain fields and scalars in HDF5; each dataset has a ``unit`` attribute; /spec echoes
        the specification as attributes."""
        import h5py
        path = os.fspath(path)
        with h5py.File(path, "w") as f:
            g = f.create_group("records")
            for name, values, unit in self._columns():
                ds = g.create_dataset(name, data=np.asarray(values, float))
                ds.attrs["unit"] = unit
                ds.attrs["description"] = next(d for n, _, d in RECORD_COLUMNS if n == name)
            grains = f.create_group("grains")
            for name, unit in (("rotation", "rad"), ("rotation_path", "rad"), ("deviatoric_strain", "-"),
                               ("in_band", "-"), ("mu_r", "-"), ("x_start", "m"), ("x_end", "m"), ("radius", "m")):
                v = getattr(self, name)
                if v is not None:
                    ds = grains.create_dataset(name, data=np.asarray(v))
                    ds.attrs["unit"] = unit
            for k, v in self._metadata().items():
                if k.startswith("spec."):
                    continue
                f.attrs[k] = v
            scalar_units = {"inertial_number": "-", "strain_rate": "1/s", "d50": "m", "dt": "s",
                            "initial_porosity": "-", "mean_rotation_band": "rad", "mean_rotation_outside": "rad",
                            "band_fraction": "-", "seconds": "s"}
            f.attrs["units"] = json.dumps(scalar_units)
            sg = f.create_group("spec")
            for fl in fields(TriaxialSpec):
                v = getattr(self.spec, fl.name)
                sg.attrs[fl.name] = "None" if v is None else v
        return path

    def plot(self, path_png) -> str:
        """q/p, eps_v and q against eps_a, and the rotations inside / outside the band (PNG, Agg)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        fig = Figure(figsize=(11.0, 8.0), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.subplots(2, 2)
        ea = 100 * self.axial_strain
        ax[0, 0].plot(ea, self.stress_ratio)
        ax[0, 0].set_ylabel("q/p [-]")
        ax[0, 1].plot(ea, 100 * self.volumetric_strain)
        ax[0, 1].set_ylabel(r"$\varepsilon_v$ [%] (compression > 0)")
        ax[1, 0].plot(ea, self.q / 1e3)
        ax[1, 0].set_ylabel("q [kPa]")
        for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
            a.set_xlabel(r"$\varepsilon_a$ [%]")
            a.grid(alpha=0.3)
        a = ax[1, 1]
        if self.rotation is not None and self.in_band is not None:
            r = np.degrees(self.rotation)
            top = max(float(r.max()), 1e-6)
            bins = np.linspace(0.0, top, 40)
            for sel, what in ((self.in_band, "in band"), (~self.in_band, "outside")):
                if sel.any():        # an empty group has no density
                    a.hist(r[sel], bins=bins, alpha=0.6, label=f"{what} ({int(sel.sum())})", density=True)
            a.set_xlabel("net grain rotation [deg]")
            a.set_ylabel("density [1/deg]")
            a.legend()
        else:
            a.plot(ea, np.degrees(self.rotation_band), label="in band")
            a.plot(ea, np.degrees(self.rotation_outside), label="outside")
            a.set_xlabel(r"$\varepsilon_a$ [%]")
            a.set_ylabel("mean rotation [deg]")
            a.legend()
        fig.suptitle(f"triaxial {self.label}: p0 = {self.spec.confining_stress / 1e3:g} kPa, mu = "
                     f"{self.spec.friction:g}, I = {self.inertial_number:.1e}, n0 = {self.initial_porosity:.3f}")
        fig.tight_layout()
        path_png = os.fspath(path_png)
        fig.savefig(path_png)
        return path_png


def _floatable(c: str) -> bool:
    try:
        float(c)
        return True
    except ValueError:
        return False


def run_triaxial(spec: TriaxialSpec, domain=None, progress=None, prepared: Prepared | None = None) -> TriaxialResult:
    """Run the test of ``spec`` (module docstring); ``progress(stage, done, total)`` is called now and then."""
    prep = prepared if prepared is not None else prepare(spec, domain, progress)
    t0 = time.perf_counter()
    sim, walls, mu_r = build_simulation(spec, prep, domain)
    dom = sim.domain
    w = {x.name: x for x in walls}
    p0 = spec.confining_stress
    rho = spec.density * spec.density_scale
    dt = sim.dt
    max_speed = 1e-4 * prep.d50 / dt
    lateral = ("x-", "x+", "y-", "y+")
    # hold p0 under the new contact model
    _attach_servos(walls, WALL_NAMES, p0, max_speed, spec.servo_gain)
    sim.run(spec.hold_steps)
    # drained compression: plates at constant speed, lateral servos at sigma3 = p0
    servos = _attach_servos(walls, lateral, p0, max_speed, spec.servo_gain, trim=spec.servo_trim)
    lo0, hi0 = _box_corners(walls)
    h0 = float(hi0[2] - lo0[2])
    rate = spec.strain_rate if spec.strain_rate is not None else strain_rate_for(spec.inertial_number, prep.d50,
                                                                                 p0, rho)
    v_plate = 0.5 * rate * h0
    for name in ("bottom", "top"):
        w[name].controller = None
        w[name].normal_speed = v_plate
    steps = int(math.ceil(spec.axial_strain_max / (rate * dt)))
    every = max(1, steps // spec.n_records)
    n = len(prep.gid)
    solid = dom.sum_exact(4.0 / 3.0 * math.pi * sim.state.radius[: sim.state.n_local] ** 3)
    theta = np.zeros((n, 3))          # rotation vector since the last record (this rank's grains)
    path = np.zeros(n)
    quat = np.zeros((n, 4))
    quat[:, 0] = 1.0
    x_start = sim.ordered("x")
    if x_start is None or len(x_start) != n:          # ordered() on rank 0 only: share it
        x_start = dom.allgather(x_start)[0]
    rec = {k: [] for k, _, _ in RECORD_COLUMNS}
    snaps = []

    def record(t):
        lo, hi = _box_corners(walls)
        ea, ev = box_strains(lo0, hi0, lo, hi)
        s1, s3 = principal_stresses(walls)
        q, pm = s1 - s3, (s1 + 2.0 * s3) / 3.0
        height = float(hi[2] - lo[2])
        rec["axial_strain"].append(ea)
        rec["volumetric_strain"].append(ev)
        rec["sigma1"].append(s1)
        rec["sigma3"].append(s3)
        rec["q"].append(q)
        rec["p"].append(pm)
        rec["stress_ratio"].append(q / pm if pm > 0 else np.nan)
        rec["inertial_number"].append(inertial_number(2.0 * v_plate / height, prep.d50, pm, rho) if pm > 0
                                      else np.nan)
        rec["coordination"].append(sim.contacts_per_particle())
        rec["porosity"].append(1.0 - solid / float(np.prod(hi - lo)))
        rec["time"].append(t)
        # compose the increment since the last record (small: exact to second order in it)
        compose_rotation(quat, _sum_ranks(dom, theta))
        theta[:] = 0.0
        snaps.append(rotation_angle(quat))

    record(0.0)
    s = sim.state
    for k in range(1, steps + 1):
        sim.step()
        accumulate_rotation(s.n_local, s.w, s.gid, dt, theta, path)
        if k % every == 0 or k == steps:
            record(k * dt)
            if progress:
                progress("shear", k, steps)
    sim.run(0)          # collective check of the last force evaluation
    path = _sum_ranks(dom, path)
    rotation = snaps[-1]
    x_end = sim.ordered("x")
    if x_end is None or len(x_end) != n:
        x_end = dom.allgather(x_end)[0]
    eq, _ = local_deviatoric_strain(x_start, x_end, spec.strain_radius * prep.d50)
    in_band = np.nan_to_num(eq, nan=0.0) > spec.band_threshold
    snaps = np.array(snaps)
    band_hist = snaps[:, in_band].mean(axis=1) if in_band.any() else np.full(len(snaps), np.nan)
    out_hist = snaps[:, ~in_band].mean(axis=1) if (~in_band).any() else np.full(len(snaps), np.nan)
    rec["rotation_band"] = band_hist
    rec["rotation_outside"] = out_hist
    rec["rotation_mean"] = snaps.mean(axis=1)
    arrays = {_HISTORY_NAMES.get(k, k): np.asarray(v, float) for k, v in rec.items()}
    shear_i = arrays["inertial_number_history"][1:]
    return TriaxialResult(
        spec=spec, **arrays,
        inertial_number=float(np.nanmean(shear_i)) if len(shear_i) else float("nan"),
        strain_rate=float(rate), d50=prep.d50, dt=float(dt), initial_porosity=float(arrays["porosity"][0]),
        mean_rotation_band=float(rotation[in_band].mean()) if in_band.any() else float("nan"),
        mean_rotation_outside=float(rotation[~in_band].mean()) if (~in_band).any() else float("nan"),
        band_fraction=float(in_band.mean()), steps=steps, prep_steps=prep.steps,
        seconds=time.perf_counter() - t0, label=spec.label, rotation=rotation, rotation_path=path,
        deviatoric_strain=eq, in_band=in_band, mu_r=np.asarray(mu_r, float), x_start=x_start, x_end=x_end,
        radius=prep.radius.copy())


# =========================================================================================================
# the seeds' series
# =========================================================================================================
def run_series(spec: TriaxialSpec, presets=SERIES, domain=None, progress=None) -> dict:
    """One test per rotation preset on the same prepared sample: {preset name: TriaxialResult}.

    'fixed' inhibits rotations (RunSettings(rotation='fixed')); the single/variable series use rolling
    resistance with per-grain mu_r (constant, or a psi^b from the preset's sphericity distribution). mu_r of
    ``spec`` is ignored (each preset sets its own).
    """
    bad = [p for p in presets if p not in ROTATION_PRESETS]
    if bad or not presets:
        raise ValueError(f"run_series presets = {tuple(presets)!r} is not allowed: a non-empty tuple of "
                         f"{list(ROTATION_PRESETS)}")
    prep = prepare(spec, domain, progress)
    out = {}
    for name in presets:
        out[name] = run_triaxial(replace(spec, rotation_preset=name, mu_r=None), domain, progress, prepared=prep)
    return out


def series_table(results: dict) -> str:
    """A text table of the series: peak q/p, max dilation, band fraction and rotations, I."""
    lines = [f"{'case':14s} {'peak q/p':>8s} {'max dil.':>8s} {'band':>6s} {'rot in':>8s} {'rot out':>8s} "
             f"{'I':>9s}",
             f"{'':14s} {'[-]':>8s} {'[-]':>8s} {'[%]':>6s} {'[deg]':>8s} {'[deg]':>8s} {'[-]':>9s}"]
    for name, r in results.items():
        lines.append(f"{name:14s} {r.peak_stress_ratio:8.3f} {r.max_dilation:8.4f} {100 * r.band_fraction:6.1f} "
                     f"{math.degrees(r.mean_rotation_band):8.2f} {math.degrees(r.mean_rotation_outside):8.2f} "
                     f"{r.inertial_number:9.2e}")
    return "\n".join(lines)


def plot_series(results: dict, path_png) -> str:
    """q/p, eps_v and the mean rotation in the band against eps_a for every case, and the peak q/p (PNG)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12.0, 8.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots(2, 2)
    names = list(results)
    for name, r in results.items():
        ea = 100 * r.axial_strain
        ax[0, 0].plot(ea, r.stress_ratio, label=name)
        ax[0, 1].plot(ea, 100 * r.volumetric_strain, label=name)
        ax[1, 0].plot(ea, np.degrees(r.rotation_band), label=name)
    ax[0, 0].set_ylabel("q/p [-]")
    ax[0, 1].set_ylabel(r"$\varepsilon_v$ [%] (compression > 0)")
    ax[1, 0].set_ylabel("mean rotation in the band [deg]")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel(r"$\varepsilon_a$ [%]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    xs = np.arange(len(names))
    ax[1, 1].bar(xs - 0.2, [results[k].peak_stress_ratio for k in names], 0.4, label="peak q/p [-]")
    ax[1, 1].bar(xs + 0.2, [100 * results[k].max_dilation for k in names], 0.4, label="max dilation [%]")
    ax[1, 1].set_xticks(xs, names, rotation=30, fontsize=8)
    ax[1, 1].legend(fontsize=8)
    first = next(iter(results.values()))
    fig.suptitle(f"rotation series: {first.spec.n_particles} grains, p0 = {first.spec.confining_stress / 1e3:g} kPa, "
                 f"mu = {first.spec.friction:g}, n0 = {first.initial_porosity:.3f}")
    fig.tight_layout()
    path_png = os.fspath(path_png)
    fig.savefig(path_png)
    return path_png


# =========================================================================================================
# job files
# =========================================================================================================
# section -> {key: (TriaxialSpec field, kind)}; kind: a vcc.chamber.job dimension, or 'number', 'int', 'str',
# 'number?' (a number or absent)
JOB_KEYS = {
    "sample": {"n_particles": ("n_particles", "int"), "d_min": ("d_min", "length"), "d_max": ("d_max", "length"),
               "gsd": ("gsd", "str"), "gsd_scale": ("gsd_scale", "number"), "density": ("density", "density"),
               "shape": ("shape", "str"), "aspect_ratio": ("aspect_ratio", "number"),
               "prep_friction": ("prep_friction", "number"), "seed": ("seed", "int")},
    "contact": {"E_mod": ("E_mod", "pressure"), "k_ratio": ("k_ratio", "number"), "friction": ("friction", "number"),
                "wall_friction": ("wall_friction", "number"), "local_damping": ("local_damping", "number")},
    "rotation": {"preset": ("rotation_preset", "str"), "mu_r": ("mu_r", "number"), "law_a": ("rolling_a", "number"),
                 "law_b": ("rolling_b", "number"), "size_correlation": ("size_correlation", "number"),
                 "kr_factor": ("kr_factor", "number")},
    "test": {"confining_stress": ("confining_stress", "pressure"), "inertial_number": ("inertial_number", "number"),
             "strain_rate": ("strain_rate", "rate"), "axial_strain_max": ("axial_strain_max", "number"),
             "n_records": ("n_records", "int"), "hold_steps": ("hold_steps", "int")},
    "band": {"strain_radius": ("strain_radius", "number"), "threshold": ("band_threshold", "number")},
    "run": {"dt_safety": ("dt_safety", "number"), "density_scale": ("density_scale", "number"),
            "servo_gain": ("servo_gain", "number"), "servo_trim": ("servo_trim", "number"),
            "stress_tolerance": ("stress_tolerance", "number"), "unbalanced_limit": ("unbalanced_limit", "number"),
            "max_prep_steps": ("max_prep_steps", "int")},
    "series": {"presets": (None, "list:str")},
}


class TriaxialJobError(ValueError):
    """A bad triaxial job file; ``key`` is the dotted key ('contact.friction')."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


@dataclass(frozen=True)
class TriaxialJob:
    """A triaxial job file: its name, the test, and the presets of ``vcc triaxial --series``."""

    name: str
    description: str
    spec: TriaxialSpec
    series: tuple = SERIES


def _job_value(key: str, value, kind: str):
    from vcc.units import JobError, parse_quantity
    if kind == "int":
        if not _is_int(value):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected an integer")
        return int(value)
    if kind == "number":
        if not _is_number(value):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a bare number (dimensionless)")
        return float(value)
    if kind == "str":
        if not isinstance(value, str):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a string")
        return value
    if kind == "list:str":
        if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
            raise TriaxialJobError(key, f"key '{key}' = {value!r}: expected a non-empty list of strings")
        return tuple(value)
    try:
        return parse_quantity(value, kind, key)
    except JobError as exc:
        raise TriaxialJobError(key, str(exc)) from None


def job_from_dict(data: dict, source: str = "<dict>") -> TriaxialJob:
    """A TriaxialJob from parsed TOML; every error names its key."""
    import difflib
    kw, series = {}, SERIES
    name, description = data.get("name", Path(source).stem), data.get("description", "")
    for key in data:
        if key in ("name", "description"):
            if not isinstance(data[key], str):
                raise TriaxialJobError(key, f"key '{key}' = {data[key]!r}: expected a string")
            continue
        if key not in JOB_KEYS:
            close = difflib.get_close_matches(key, list(JOB_KEYS) + ["name", "description"], n=1)
            raise TriaxialJobError(key, f"key '{key}' is not allowed: sections are {sorted(JOB_KEYS)}"
                                   + (f" (did you mean '{close[0]}'?)" if close else ""))
        table = data[key]
        if not isinstance(table, dict):
            raise TriaxialJobError(key, f"key '{key}' = {table!r}: expected a table [{key}]")
        for sub, value in table.items():
            full = f"{key}.{sub}"
            if sub not in JOB_KEYS[key]:
                close = difflib.get_close_matches(sub, list(JOB_KEYS[key]), n=1)
                raise TriaxialJobError(full, f"key '{full}' is not allowed: [{key}] takes "
                                       f"{sorted(JOB_KEYS[key])}" + (f" (did you mean '{close[0]}'?)" if close else ""))
            target, kind = JOB_KEYS[key][sub]
            v = _job_value(full, value, kind)
            if target is None:
                bad = [p for p in v if p not in ROTATION_PRESETS]
                if bad:
                    raise TriaxialJobError(full, f"key '{full}' = {list(v)!r}: {bad} not among "
                                           f"{list(ROTATION_PRESETS)}")
                series = v
            else:
                kw[target] = v
    try:
        spec = TriaxialSpec(**kw)
    except ValueError as exc:
        msg = str(exc)
        field_name = msg.split(" ", 1)[0].split(".", 1)[-1]
        key = next((f"{sec}.{k}" for sec, t in JOB_KEYS.items() for k, (f, _) in t.items() if f == field_name),
                   field_name)
        raise TriaxialJobError(key, f"key '{key}': {msg}") from None
    return TriaxialJob(name=name, description=description, spec=spec, series=series)


def load_job(path) -> TriaxialJob:
    """Read a triaxial job file (TOML; see jobs/triaxial_ticino.toml)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise TriaxialJobError("<file>", f"{path}: not valid TOML: {exc}") from None
    return job_from_dict(data, source=str(path))
