"""The time step: one function for what `vcc check` prints, what a run integrates with and what adding a wall
(the penetrometer) is checked against.

The critical time step of an explicit DEM integration is that of the stiffest contact on the lightest grain:
for every contact model that can touch a grain (grain-grain, grain-wall, each wall with a model of its own,
such as the penetrometer's direct kn, ks), ``ContactModel.critical_time_step`` of the smallest grain
(sqrt(m/k_n) and, when grains rotate, sqrt(I/(k_s R^2)); Hertz: the Rayleigh time), and the smallest of
them. The run's step is ``dt_safety`` x that. The smallest grain's mass and inertia come from
``sphere_mass_inertia`` x the density scale, the same arithmetic as the particle state, so a figure computed
from the radii a specimen will have is the one the run uses, bit for bit.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from vcc.engine.state import sphere_mass_inertia


@dataclass(frozen=True)
class TimeStep:
    """dt [s] = safety x critical [s]; ``governed_by``: the label of the contact model that sets critical."""

    dt: float
    critical: float
    safety: float
    governed_by: str
    per_contact: dict          # label -> critical time step [s] of that contact model


def lightest_grain(radius, density, density_scale: float = 1.0):
    """(mass [kg], inertia [kg m^2], radius_min [m], radius_max [m], density [kg/m^3]) of the smallest grain
    of ``radius`` [m] (array) at ``density`` [kg/m^3] (scalar or per grain) times ``density_scale``."""
    r = np.asarray(radius, float)
    rho = np.broadcast_to(np.asarray(density, float), r.shape)
    k = int(np.argmin(r))
    m, i = sphere_mass_inertia(r[k], rho[k])
    return (float(m) * density_scale, float(i) * density_scale, float(r[k]), float(r.max()),
            float(rho.min()) * density_scale)


def critical_time_step(contacts: dict, mass_min: float, radius_min: float, radius_max: float,
                       inertia_min: float | None, density: float | None) -> tuple[float, str, dict]:
    """(critical time step [s], label of the governing model, {label: its critical step [s]}) over the contact
    models ``contacts`` {label: ContactModel}; ``inertia_min`` None when grains do not rotate."""
    if not contacts:
        raise ValueError("critical_time_step: no contact model given")
    per = {label: float(m.critical_time_step(mass_min, radius_min, radius_max, inertia_min, density))
           for label, m in contacts.items()}
    label = min(per, key=lambda k: per[k])
    return per[label], label, per


def stable_time_step(safety: float, contacts: dict, radius, density, density_scale: float = 1.0,
                     rotates: bool = True) -> TimeStep:
    """The run's time step: ``safety`` x the critical step of ``contacts`` {label: ContactModel} on the smallest
    of the grains ``radius`` [m] at ``density`` x ``density_scale``."""
    if not (isinstance(safety, (int, float)) and 0.0 < safety <= 1.0):
        raise ValueError(f"dt_safety = {safety!r} is not allowed: must lie in (0, 1]")
    m, i, r_min, r_max, rho = lightest_grain(radius, density, density_scale)
    crit, label, per = critical_time_step(contacts, m, r_min, r_max, i if rotates else None, rho)
    if not (math.isfinite(crit) and crit > 0):
        raise ValueError(f"critical time step {crit!r} s of {label!r} is not a positive number")
    return TimeStep(dt=safety * crit, critical=crit, safety=float(safety), governed_by=label, per_contact=per)
