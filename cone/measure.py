"""Penetration measurements: tip resistance, sleeve friction, a steady-state filter, the inertial number.

Pure functions over arrays (SI units). Sign convention: forces are those the grains exert ON the
penetrometer; the axis points from the apex into the body (up), so resistance is a positive axial force.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


FULL_CIRCLE = 2.0 * math.pi   # [rad]: the modelled sector of a whole chamber


def sector_factor(sector: float) -> float:
    """Full circle / modelled sector [-] (sector [rad]): a pi/2 sector carries a quarter of the cone's force."""
    if not (0.0 < sector <= FULL_CIRCLE):
        raise ValueError(f"sector = {sector!r} is not allowed: an angle in (0, 2 pi] [rad]")
    return FULL_CIRCLE / sector


def tip_resistance(axial_force, diameter: float, sector: float = FULL_CIRCLE):
    """qc [Pa] = axial force on the tip [N] x (2 pi / sector) / (pi d_c^2 / 4); sector [rad]."""
    return np.asarray(axial_force, float) * sector_factor(sector) / (math.pi * 0.25 * diameter**2)


def sleeve_friction(axial_force, diameter: float, length: float, sector: float = FULL_CIRCLE):
    """fs [Pa] = axial (friction) force on the sleeve [N] x (2 pi / sector) / (pi d_c L_s); sector [rad]."""
    if not length > 0:
        raise ValueError(f"sleeve length = {length!r} is not allowed: fs needs a frictional sleeve > 0 [m]")
    return np.asarray(axial_force, float) * sector_factor(sector) / (math.pi * diameter * length)


def friction_ratio(fs, qc):
    """Rf = 100 fs / qc [%] (NaN where qc <= 0)."""
    fs = np.asarray(fs, float)
    qc = np.asarray(qc, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(qc > 0, 100.0 * fs / qc, np.nan)


def moving_average(depth, values, window: float):
    """Centred moving average of ``values`` over a depth window [m] (the same units as ``depth``); each point
    averages the samples within +-window/2 of it (fewer near the ends). Depth must be non-decreasing."""
    depth = np.asarray(depth, float)
    values = np.asarray(values, float)
    if depth.shape != values.shape or depth.ndim != 1:
        raise ValueError(f"depth and values must be 1-D of the same length: {depth.shape} vs {values.shape}")
    if not window > 0:
        raise ValueError(f"window = {window!r} is not allowed: a depth window > 0 [m]")
    if len(depth) and np.any(np.diff(depth) < 0):
        raise ValueError("depth must be non-decreasing for the moving average")
    c = np.concatenate([[0.0], np.cumsum(values)])
    lo = np.searchsorted(depth, depth - 0.5 * window, side="left")
    hi = np.searchsorted(depth, depth + 0.5 * window, side="right")
    return (c[hi] - c[lo]) / np.maximum(hi - lo, 1)


@dataclass(frozen=True)
class SteadyState:
    """The steady part of a penetration signal."""

    mean: float          # steady-state mean [same unit as the signal]
    std: float           # standard deviation of the raw signal there
    sem: float           # standard error of the mean, from block averages over one window each
    depth_from: float    # [m]
    depth_to: float      # [m]
    samples: int
    drift: float         # relative change of the smoothed signal over the steady range [-]


def steady_state(depth, values, window: float, start_depth: float, end_depth: float | None = None) -> SteadyState:
    """Steady-state value of a penetration signal between ``start_depth`` and ``end_depth`` [m].

    The tip resistance builds up over the first few cone diameters (the transient) and then fluctuates
    about a plateau; the caller gives the start (e.g. 5 d_c below the surface) and the end (before the
    bottom boundary). The error is from block means over windows of ``window`` [m] (the DEM signal is
    correlated over about a grain size, so a per-sample error would be too small).
    """
    depth = np.asarray(depth, float)
    values = np.asarray(values, float)
    end = depth.max() if end_depth is None else end_depth
    sel = (depth >= start_depth) & (depth <= end) & np.isfinite(values)
    if sel.sum() < 2:
        raise ValueError(f"steady state: fewer than 2 samples between depth {start_depth:.4g} and {end:.4g} m "
                         f"(the signal reaches {depth.max() if len(depth) else float('nan'):.4g} m)")
    d, v = depth[sel], values[sel]
    blocks = np.floor((d - d[0]) / window).astype(int)
    means = np.array([v[blocks == b].mean() for b in np.unique(blocks)])
    sem = float(means.std(ddof=1) / math.sqrt(len(means))) if len(means) > 1 else float("nan")
    smooth = moving_average(d, v, window)
    m = float(v.mean())
    drift = float((smooth[-1] - smooth[0]) / m) if m != 0 else float("nan")
    return SteadyState(mean=m, std=float(v.std()), sem=sem, depth_from=float(d[0]), depth_to=float(d[-1]),
                       samples=int(sel.sum()), drift=drift)


def shear_inertial_number(shear_rate: float, grain_diameter: float, mean_stress: float, density: float) -> float:
    """I = gamma_dot d / sqrt(p / rho) [-] (GDR MiDi 2004): shear_rate [1/s], grain_diameter [m], mean_stress [Pa],
    density the (scaled) grain density [kg/m^3]; quasi-static below ~1e-3 (REFERENCE §1).

    The one inertial-number formula of the code: the cone's (:func:`inertial_number`, rate v / d_c), the triaxial
    element test's (the axial strain rate, vcc.element.run) and the chamber job's feasibility check call it."""
    return shear_rate * grain_diameter / math.sqrt(mean_stress / density)


def shear_rate_for(inertial: float, grain_diameter: float, mean_stress: float, density: float) -> float:
    """The shear (strain) rate [1/s] giving inertial number ``inertial`` [-]: the inverse of
    :func:`shear_inertial_number`."""
    return inertial * math.sqrt(mean_stress / density) / grain_diameter


def inertial_number(velocity: float, cone_diameter: float, grain_diameter: float, mean_stress: float,
                    density: float) -> float:
    """I of the penetration [-]: :func:`shear_inertial_number` with the shear rate of penetration ~ v / d_c
    (Jiang et al. 2006 style). density: the (scaled) grain density [kg/m^3]."""
    if not (mean_stress > 0 and density > 0 and cone_diameter > 0):
        raise ValueError("inertial_number: mean_stress, density and cone_diameter must be > 0")
    return shear_inertial_number(velocity / cone_diameter, grain_diameter, mean_stress, density)
