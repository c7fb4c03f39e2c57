"""The calibration chamber's walls, built in ONE place: geometry, boundary-condition controllers, areas.

    chamber_walls(radius, z0, z1, n_rings, sector)     bottom and top plates, the lateral wall as n_rings
                                                       rings, and for a sector its symmetry planes
    attach_to_walls(walls, bc, sigma_v, sigma_h, ...)  each plate and ring gets its controller for bc
    attach_boundary(sim, bc, ...)                      the same on a running simulation's walls
    chamber_volume(walls, sector)                      the volume they enclose [m^3]

Boundary conditions (REFERENCE.md sec. 2; vcc.chamber.job.BOUNDARY_CONDITIONS): a "constant stress" side is
driven by stress servos (vcc.lab.servo.StressServo), a "zero strain" side is held (FixedWall, which still
reports its stress).

Areas (the one convention; angles in radians): a plate carries pi R^2 x sector / 2 pi, R the rings' mean
current radius; ring k of n carries 2 pi R h x sector / 2 pi with R its current radius and h the k-th of n
equal parts of the current distance between the plates. (The rings' contact spans are fixed when they are
built, the lowest open down to -inf and the highest up to +inf, so that no grain escapes between a plate
moving outwards and the end of the lateral wall.)

Caveat (engine geometry): a ring touches the grains whose *centre* lies in its span, and rings have no rim.
Where neighbouring servo rings drift to different radii (a loose packing under BC1/BC4 can take an hourglass
shape), a grain whose centre crosses a ring boundary meets the step at once, with an overlap of the whole
radius difference. Dense packings keep the rings within about a micrometre of each other
(tests/lab/test_servo.py).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from cone import FULL_CIRCLE

from vcc.chamber.job import BOUNDARY_CONDITIONS
from vcc.engine.walls import CylinderWall, PlaneWall
from vcc.lab.servo import FixedWall, StressServo

STRESS, STRAIN = "constant stress", "zero strain"
# integral action of the chamber servos (vcc.lab.servo.StressServo): removes the P-law's steady lag (~0.8 %)
CHAMBER_SERVO_INTEGRAL = 1e-3
SECTORS = (FULL_CIRCLE, math.pi, 0.5 * math.pi)      # 360, 180, 90 deg [rad]


def _fail(owner: str, field: str, value, allowed: str):
    raise ValueError(f"{owner}.{field} = {value!r} is not allowed: {allowed}")


def _finite(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _count(owner, n_rings):
    if not (isinstance(n_rings, (int, np.integer)) and not isinstance(n_rings, bool) and n_rings >= 1):
        _fail(owner, "n_rings", n_rings, "an integer >= 1")


def _sector(owner, sector):
    if not any(_finite(sector) and abs(sector - s) <= 1e-12 * s for s in SECTORS):
        _fail(owner, "sector", sector, "one of 2 pi, pi, pi/2 [rad] (360, 180, 90 deg)")


def sector_fraction(sector: float) -> float:
    """Modelled sector / full circle [-] (sector [rad])."""
    return sector / FULL_CIRCLE


def chamber_walls(radius: float, z0: float, z1: float, n_rings: int = 1, sector: float = FULL_CIRCLE,
                  friction: Optional[float] = None, planes: bool = True) -> list:
    """[bottom, top, ring0 .. ring{n-1}, (sym_y), (sym_x)] of a chamber of ``radius`` [m] on the z axis between
    the plates at z0 < z1 [m]; ``sector`` [rad]: 2 pi, or pi (the symmetry plane y = 0) or pi/2 (and x = 0);
    ``planes``: a sector's symmetry planes (False: its faces are rotationally periodic, domain.rotation).
    Ring k spans [z_k, z_k+1) of n equal parts of [z0, z1), the end ones open to -inf / +inf. No
    controllers: :func:`attach_to_walls` gives them theirs."""
    o = "chamber_walls"
    if not (_finite(radius) and radius > 0):
        _fail(o, "radius", radius, "must be a finite radius > 0 [m]")
    if not (_finite(z0) and _finite(z1) and z0 < z1):
        _fail(o, "z1", z1, f"must be finite and above z0 = {z0!r} [m]")
    _count(o, n_rings)
    _sector(o, sector)
    walls = [PlaneWall(name="bottom", point=(0, 0, z0), normal=(0, 0, 1), friction=friction),
             PlaneWall(name="top", point=(0, 0, z1), normal=(0, 0, -1), friction=friction)]
    edges = np.linspace(float(z0), float(z1), int(n_rings) + 1)
    edges[0], edges[-1] = -np.inf, np.inf
    for k in range(n_rings):
        walls.append(CylinderWall(name=f"ring{k}", point=(0, 0, 0), axis=(0, 0, 1), radius=radius,
                                  span=(edges[k], edges[k + 1]), friction=friction))
    if planes and sector <= math.pi * (1 + 1e-12):
        walls.append(PlaneWall(name="sym_y", point=(0, 0, 0), normal=(0, 1, 0), friction=friction))
    if planes and sector <= 0.5 * math.pi * (1 + 1e-12):
        walls.append(PlaneWall(name="sym_x", point=(0, 0, 0), normal=(1, 0, 0), friction=friction))
    return walls


def boundary_controllers(bc: str, sigma_v: Optional[float], sigma_h: Optional[float], *, plate_area=None,
                         n_rings: int = 1, max_speed: Optional[float] = None, gain_factor: float = 0.5,
                         tolerance: float = 0.01, approach_speed: Optional[float] = None,
                         smoothing: float = 0.0, integral: float = CHAMBER_SERVO_INTEGRAL) -> dict:
    """Controllers of the chamber walls for boundary condition ``bc``:

    ========  =================  ===============
    bc        top & bottom       lateral
    ========  =================  ===============
    BC1       stress sigma_v     stress sigma_h
    BC2       zero strain        zero strain
    BC3       stress sigma_v     zero strain
    BC4       zero strain        stress sigma_h
    ========  =================  ===============

    sigma_v, sigma_h [Pa]: needed only where that side is stress controlled (None otherwise).
    plate_area: callable(wall) -> [m^2] (or a float) of the plates: their servos' and fixed plates' area.
    Returns {"top": ..., "bottom": ..., "lateral": [n_rings controllers, one per ring]}; the ring controllers
    carry no area yet (:func:`attach_to_walls` gives each its ring's).
    """
    o = "boundary_controllers"
    if bc not in BOUNDARY_CONDITIONS:
        _fail(o, "bc", bc, f"one of {sorted(BOUNDARY_CONDITIONS)}")
    _count(o, n_rings)
    plates, lateral = BOUNDARY_CONDITIONS[bc]
    kw = dict(gain_factor=gain_factor, max_speed=max_speed, tolerance=tolerance, approach_speed=approach_speed,
              smoothing=smoothing, integral=integral)
    if STRESS in (plates, lateral) and max_speed is None:
        _fail(o, "max_speed", max_speed, f"{bc} has stress-controlled walls: give a wall speed cap > 0 [m/s]")
    akw = {} if plate_area is None else {"area_fn": plate_area} if callable(plate_area) else {"area": plate_area}
    if plates == STRESS:
        if not (_finite(sigma_v) and sigma_v > 0):
            _fail(o, "sigma_v", sigma_v, f"{bc} controls the plates' stress: a finite stress > 0 [Pa]")
        if plate_area is None:
            _fail(o, "plate_area", plate_area, f"{bc} controls the plates' stress: an area [m^2] or "
                  "a callable(wall) -> area")
        top, bottom = StressServo(sigma_v, **akw, **kw), StressServo(sigma_v, **akw, **kw)
    else:
        top, bottom = FixedWall(**akw), FixedWall(**akw)      # a fixed plate still reports its stress
    if lateral == STRESS:
        if not (_finite(sigma_h) and sigma_h > 0):
            _fail(o, "sigma_h", sigma_h, f"{bc} controls the lateral stress: a finite stress > 0 [Pa]")
        rings = [StressServo(sigma_h, **kw) for _ in range(int(n_rings))]
    else:
        rings = [FixedWall() for _ in range(int(n_rings))]
    return {"top": top, "bottom": bottom, "lateral": rings}


def _parts(walls):
    planes = {w.name: w for w in walls if isinstance(w, PlaneWall)}
    rings = [w for w in walls if isinstance(w, CylinderWall)]
    if "bottom" not in planes or "top" not in planes or not rings:
        _fail("chamber", "walls", [w.name for w in walls], "the plates 'bottom' and 'top' and at least one ring")
    return planes["bottom"], planes["top"], rings


def plate_area_fn(rings, sector: float = FULL_CIRCLE):
    """area_fn(plate) = pi R^2 x sector / 2 pi, R the mean current radius of the rings [m^2]."""
    frac = sector_fraction(sector)

    def plate_area(wall):
        r = sum(ring.radius for ring in rings) / len(rings)
        return math.pi * r * r * frac
    return plate_area


def ring_area_fn(k: int, n: int, bottom, top, sector: float = FULL_CIRCLE):
    """area_fn(ring) = 2 pi R h x sector / 2 pi, h the k-th of n equal parts of the current plate distance."""
    frac = sector_fraction(sector)

    def ring_area(wall):
        z0, z1 = float(bottom.point[2]), float(top.point[2])
        lo = z0 + (z1 - z0) * k / n
        hi = z0 + (z1 - z0) * (k + 1) / n
        return 2.0 * math.pi * wall.radius * (hi - lo) * frac
    return ring_area


def attach_to_walls(walls, bc: str, sigma_v: float | None, sigma_h: float | None, sector: float,
                    max_speed: float, gain_factor: float = 0.5, tolerance: float = 0.01,
                    integral: float = CHAMBER_SERVO_INTEGRAL, approach_speed: float | None = None,
                    smoothing: float = 0.0) -> dict:
    """Give the chamber's plates ('bottom', 'top') and rings their controllers for ``bc`` (sector [rad]), with
    the areas of the module's convention; returns {wall name: controller}. Works before a Simulation exists
    (a restart needs the controllers to put their saved state in)."""
    _sector("attach_to_walls", sector)
    bottom, top, rings = _parts(walls)
    ctl = boundary_controllers(bc, sigma_v, sigma_h, plate_area=plate_area_fn(rings, sector), n_rings=len(rings),
                               max_speed=max_speed, gain_factor=gain_factor, tolerance=tolerance,
                               approach_speed=approach_speed, smoothing=smoothing, integral=integral)
    out = {}
    for wall, c in ((bottom, ctl["bottom"]), (top, ctl["top"])):
        wall.controller = c
        out[wall.name] = c
    for k, (ring, c) in enumerate(zip(rings, ctl["lateral"])):
        c.area_fn = ring_area_fn(k, len(rings), bottom, top, sector)
        ring.controller = c
        out[ring.name] = c
    return out


def attach_boundary(sim, bc: str, sigma_v: float | None, sigma_h: float | None, sector: float = FULL_CIRCLE,
                    max_speed: float | None = None, gain_factor: float = 0.5, tolerance: float = 0.01,
                    integral: float = CHAMBER_SERVO_INTEGRAL) -> dict:
    """attach_to_walls on a simulation's walls; max_speed None: 1e-4 smallest radii per step."""
    if max_speed is None:
        max_speed = 1e-4 * sim.r_min / sim.dt     # a wall moves at most 1e-4 smallest radii per step
    return attach_to_walls(sim.walls, bc, sigma_v, sigma_h, sector, max_speed, gain_factor, tolerance, integral)


def chamber_volume(walls, sector: float = FULL_CIRCLE) -> float:
    """Volume [m^3] between the plates inside the rings' mean radius, x sector / 2 pi."""
    bottom, top, rings = _parts(walls)
    r = sum(ring.radius for ring in rings) / len(rings)
    return math.pi * r * r * (float(top.point[2]) - float(bottom.point[2])) * sector_fraction(sector)
