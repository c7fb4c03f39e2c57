"""Wall controllers for the calibration chamber: PFC-style stress servos and zero-strain (fixed) walls.

A controller is a callable ``controller(wall, reading, dt) -> normal speed [m/s]`` that
:meth:`vcc.Simulation.step` calls every step before the wall advances (see :mod:`vcc.engine.walls`):

* PlaneWall: speed along its normal, positive = moving into the granular side (compressing);
* CylinderWall: radial speed, positive = outwards (unloading the granular side).

Stress servo (Itasca PFC ``servo`` logic; Potyondy & Cundall 2004, sec. 3.2)
----------------------------------------------------------------------------
With the measured wall stress ``sigma = reading.normal_force / A`` [Pa] and the sum of the normal stiffness
of the wall's contacts ``k = reading.stiffness`` [N/m], the PFC servo moves the wall at

    u = G (sigma - sigma_target),   G = alpha A / (k dt)          [m/s]

in PFC's sign (u > 0 away from the material); capped at ``max_speed``. In one step the wall's overlap then
changes by u dt = alpha (F - F_target) / k: a fraction alpha of the force error, whatever the contact
stiffness (this is why G adapts to k: for an elastic response the number of steps to reach a target does
not depend on kn). The
wall stiffness ignores the compliance of the specimen behind the wall contacts, so the true loop gain is
below alpha; alpha < 1 keeps the loop stable (no overshoot in the stiff limit). With no contact (k = 0)
the wall approaches the material at ``approach_speed``.

Known limitation of the P-law (seen in the tests): while the packing creeps (plastic compaction at a
rate v set by the grains, not by the springs) the wall lags by (sigma - target)/target = v k dt / (alpha A
target), which grows with the contact stiffness; it vanishes when the creep stops. A frictionless
consolidation (dense packing) before friction is switched on, or a larger alpha, shortens it.

In this module's sign convention the commanded speed is therefore

    plane:     +G (sigma_target - sigma)   (positive = into the material)
    cylinder:  +G (sigma - sigma_target)   (positive = outwards)

Areas: a plane needs ``area`` [m^2] (or ``area_fn(wall)``, e.g. pi R^2 of a chamber whose lateral wall
moves); a cylinder ring's area is 2 pi R h with R its *current* radius and h the length of its span (or the
part of it between the plates, see :func:`lateral_rings`).

State: a servo holds only its target (which may be changed between steps, e.g. a ramp) and its last
stress (``measured_stress``, and the low-pass filtered ``stress`` that the law acts on when ``smoothing`` > 0).
Without smoothing the next speed depends on the current reading alone, so a restart needs only the target;
with smoothing the filter must be restored. :meth:`StressServo.state` / :meth:`StressServo.set_state`
return / take them as a dict (checkpoint protocol); all else is configuration.
"""
from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np

from vcc.engine.walls import CylinderWall, PlaneWall, Wall, WallReading

BOUNDARY_CONDITIONS = {
    # bc: (top & bottom, lateral); REFERENCE.md sec. 2
    "BC1": ("stress", "stress"),
    "BC2": ("strain", "strain"),
    "BC3": ("stress", "strain"),
    "BC4": ("strain", "stress"),
}


def _fail(owner: str, field: str, value, allowed: str):
    raise ValueError(f"{owner}.{field} = {value!r} is not allowed: {allowed}")


def _finite_number(v) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool) and math.isfinite(v)


def _ring_height(wall: CylinderWall) -> float:
    a0, a1 = (float(a) for a in wall.span)
    return a1 - a0


class FixedWall:
    """Zero-strain boundary: the wall does not move (normal speed 0).

    It still reports ``measured_stress`` [Pa] when it knows its area: ``area`` [m^2] or ``area_fn(wall)``,
    or, for a finite cylinder ring, 2 pi R h (None otherwise). Stateless.
    """

    def __init__(self, area: Optional[float] = None, area_fn: Optional[Callable[[Wall], float]] = None):
        if area is not None and area_fn is not None:
            _fail("FixedWall", "area", area, "give area or area_fn, not both")
        if area is not None and not (_finite_number(area) and area > 0):
            _fail("FixedWall", "area", area, "must be a finite area > 0 [m^2]")
        if area_fn is not None and not callable(area_fn):
            _fail("FixedWall", "area_fn", area_fn, "a callable area_fn(wall) -> area [m^2]")
        self.area = area
        self.area_fn = area_fn
        self.measured_stress: Optional[float] = None

    def current_area(self, wall: Wall) -> Optional[float]:
        if self.area_fn is not None:
            return float(self.area_fn(wall))
        if self.area is not None:
            return float(self.area)
        if isinstance(wall, CylinderWall):
            h = _ring_height(wall)
            if math.isfinite(h):
                return 2.0 * math.pi * wall.radius * h
        return None

    def __call__(self, wall: Wall, reading: WallReading, dt: float) -> float:
        a = self.current_area(wall)
        if reading is not None and a is not None and a > 0:
            self.measured_stress = reading.normal_force / a
        return 0.0

    def at_target(self) -> bool:
        return True

    def state(self) -> dict:
        return {}

    def set_state(self, d: dict) -> None:
        if d:
            _fail("FixedWall", "state", d, "a FixedWall has no state: {}")

    def __repr__(self):
        return "FixedWall()"


ZeroStrain = FixedWall


class StressServo:
    """Hold a wall at ``target_stress`` [Pa] by moving it (PFC servo with stiffness-adaptive gain).

    target_stress  [Pa] > 0, compressive.
    area           [m^2] of a plane (fixed), or
    area_fn        callable(wall) -> [m^2], evaluated every step (e.g. a plate whose chamber radius changes).
                   Neither: only a cylinder ring of finite span, area 2 pi R h from its current radius.
    gain_factor    PFC's alpha in (0, 1): fraction of the force error removed per step [-].
    max_speed      cap on the wall speed [m/s] > 0.
    tolerance      relative band of :meth:`at_target` [-], in (0, 1).
    approach_speed speed towards the material while the wall has no contact [m/s]; default 0.1 max_speed.
    smoothing      low-pass factor beta in [0, 1) of the stress the servo acts on:
                   s <- beta s + (1 - beta) sigma (0: the raw reading, the PFC servo).
    integral       integral action k_i in [0, 0.05) per step [-]: the speed is G (e + k_i sum e), the sum
                   of the stress errors e of past steps [Pa]. The PFC P-law alone lags a wall that must keep
                   moving (a creeping or dilating specimen, a cone pushing grains aside) by about
                   v k dt / (alpha A); k_i ~ 1e-3 removes that offset over ~1/k_i steps, far slower than the
                   servo's own loop (~1/alpha steps), so it does not oscillate. 0: the PFC servo.

    After each call ``measured_stress`` is the raw stress of that reading [Pa] (None while the area is 0),
    ``stress`` the one acted on (= measured_stress without smoothing; :meth:`at_target` and :meth:`error` use it),
    ``speed`` the commanded speed [m/s] (this module's sign convention), ``gain`` G [m/(s Pa)] (None with no
    contact) and ``area`` the area used [m^2].
    """

    def __init__(self, target_stress: float, area: Optional[float] = None, *,
                 area_fn: Optional[Callable[[Wall], float]] = None, gain_factor: float = 0.5,
                 max_speed: float, tolerance: float = 0.01, approach_speed: Optional[float] = None,
                 smoothing: float = 0.0, integral: float = 0.0):
        o = "StressServo"
        if not (_finite_number(target_stress) and target_stress > 0):
            _fail(o, "target_stress", target_stress, "must be a finite compressive stress > 0 [Pa]")
        if area is not None and area_fn is not None:
            _fail(o, "area", area, "give area or area_fn, not both")
        if area is not None and not (_finite_number(area) and area > 0):
            _fail(o, "area", area, "must be a finite area > 0 [m^2]")
        if area_fn is not None and not callable(area_fn):
            _fail(o, "area_fn", area_fn, "a callable area_fn(wall) -> area [m^2]")
        if not (_finite_number(gain_factor) and 0.0 < gain_factor < 1.0):
            _fail(o, "gain_factor", gain_factor, "PFC's alpha must lie in (0, 1)")
        if not (_finite_number(max_speed) and max_speed > 0):
            _fail(o, "max_speed", max_speed, "must be a finite speed > 0 [m/s]")
        if not (_finite_number(tolerance) and 0.0 < tolerance < 1.0):
            _fail(o, "tolerance", tolerance, "a relative stress band in (0, 1)")
        if approach_speed is None:
            approach_speed = 0.1 * max_speed
        if not (_finite_number(approach_speed) and 0.0 < approach_speed <= max_speed):
            _fail(o, "approach_speed", approach_speed, f"must lie in (0, max_speed = {max_speed}] [m/s]")
        if not (_finite_number(smoothing) and 0.0 <= smoothing < 1.0):
            _fail(o, "smoothing", smoothing, "must lie in [0, 1)")
        if not (_finite_number(integral) and 0.0 <= integral < 0.05):
            _fail(o, "integral", integral, "integral action per step must lie in [0, 0.05)")
        self.integral = float(integral)
        self.error_sum = 0.0      # sum of the stress errors of past steps [Pa] (integral action)
        self.target_stress = float(target_stress)
        self._area = None if area is None else float(area)
        self.area_fn = area_fn
        self.gain_factor = float(gain_factor)
        self.max_speed = float(max_speed)
        self.tolerance = float(tolerance)
        self.approach_speed = float(approach_speed)
        self.smoothing = float(smoothing)
        # state (checkpointed)
        self.measured_stress: Optional[float] = None
        self.stress: Optional[float] = None
        # diagnostics of the last call (recomputed every call)
        self.active = True        # False while the area is 0 (a ring beyond the plates): not driven
        self.speed = 0.0
        self.gain: Optional[float] = None
        self.area: Optional[float] = self._area

    # ------------------------------------------------------------------ geometry
    def current_area(self, wall: Wall) -> float:
        """Area [m^2] the wall's normal force is divided by, now."""
        if self.area_fn is not None:
            a = float(self.area_fn(wall))
        elif self._area is not None:
            a = self._area
        elif isinstance(wall, CylinderWall):
            h = _ring_height(wall)
            if not math.isfinite(h):
                _fail("StressServo", "area", None, f"needed for the cylinder {wall.name!r} of infinite span "
                      f"{tuple(wall.span)}: give area, area_fn, or a finite CylinderWall.span")
            a = 2.0 * math.pi * wall.radius * h
        else:
            _fail("StressServo", "area", None, f"a PlaneWall ({wall.name!r}) needs area [m^2] or area_fn")
        if not (math.isfinite(a) and a >= 0):
            _fail("StressServo", "area_fn", self.area_fn, f"returned {a!r}: an area >= 0 [m^2] is needed")
        return a

    # ------------------------------------------------------------------ the controller
    def __call__(self, wall: Wall, reading: WallReading, dt: float) -> float:
        if isinstance(wall, PlaneWall):
            inward = 1.0          # positive speed = into the material
        elif isinstance(wall, CylinderWall):
            inward = -1.0         # positive speed = outwards
        else:
            _fail("StressServo", "wall", wall, "a PlaneWall or a CylinderWall")
        a = self.current_area(wall)
        self.area = a
        if a <= 0.0:              # e.g. a ring wholly beyond the plates: nothing to control
            self.gain = None
            self.speed = 0.0
            self.measured_stress = self.stress = None
            self.active = False
            return 0.0
        self.active = True
        fn = 0.0 if reading is None else float(reading.normal_force)
        k = 0.0 if reading is None else float(reading.stiffness)
        sigma = fn / a
        self.measured_stress = sigma
        if self.stress is None or self.smoothing == 0.0:
            self.stress = sigma
        else:
            self.stress = self.smoothing * self.stress + (1.0 - self.smoothing) * sigma
        if reading is None or reading.contacts == 0 or k <= 0.0:
            self.gain = None
            self.speed = inward * self.approach_speed
            return self.speed
        self.gain = self.gain_factor * a / (k * dt)
        e = self.stress - self.target_stress
        u = self.gain * (e + self.integral * self.error_sum)   # PFC sign: > 0 away from the material
        if abs(u) < self.max_speed:
            self.error_sum += e          # no wind-up while the speed is capped
        u = max(-self.max_speed, min(self.max_speed, u))
        self.speed = -inward * u
        return self.speed

    # ------------------------------------------------------------------ status and checkpoint
    def error(self) -> Optional[float]:
        """(stress - target) / target [-] of the last call; None before the first."""
        if self.stress is None:
            return None
        return (self.stress - self.target_stress) / self.target_stress

    def at_target(self) -> bool:
        """Whether the last stress acted on lies within ``tolerance`` of the target (True while inactive)."""
        if not self.active:
            return True
        e = self.error()
        return e is not None and abs(e) <= self.tolerance

    def state(self) -> dict:
        return {"target_stress": self.target_stress, "measured_stress": self.measured_stress,
                "stress": self.stress, "error_sum": self.error_sum}

    def set_state(self, d: dict) -> None:
        keys = {"target_stress", "measured_stress", "stress", "error_sum"}
        if isinstance(d, dict) and set(d) == keys - {"error_sum"}:
            d = dict(d, error_sum=0.0)     # a checkpoint from before integral action
        if not isinstance(d, dict) or set(d) != keys:
            _fail("StressServo", "state", d, f"a dict with exactly the keys {sorted(keys)}")
        t = d["target_stress"]
        if not (_finite_number(t) and t > 0):
            _fail("StressServo", "state['target_stress']", t, "must be a finite stress > 0 [Pa]")
        for k in ("measured_stress", "stress"):
            if d[k] is not None and not _finite_number(d[k]):
                _fail("StressServo", f"state[{k!r}]", d[k], "None or a finite stress [Pa]")
        self.target_stress = float(t)
        self.measured_stress = None if d["measured_stress"] is None else float(d["measured_stress"])
        self.stress = None if d["stress"] is None else float(d["stress"])
        if not _finite_number(d["error_sum"]):
            _fail("StressServo", "state['error_sum']", d["error_sum"], "a finite sum of stress errors [Pa]")
        self.error_sum = float(d["error_sum"])

    def __repr__(self):
        return (f"StressServo(target_stress={self.target_stress!r}, gain_factor={self.gain_factor!r}, "
                f"max_speed={self.max_speed!r}, tolerance={self.tolerance!r})")


# ====================================================================================================
# the chamber
# ====================================================================================================
def boundary_controllers(bc: str, sigma_v: Optional[float], sigma_h: Optional[float], *, plate_area=None,
                         n_rings: int = 1, max_speed: Optional[float] = None, gain_factor: float = 0.5,
                         tolerance: float = 0.01, approach_speed: Optional[float] = None,
                         smoothing: float = 0.0, integral: float = 0.0) -> dict:
    """Controllers of the chamber walls for boundary condition ``bc`` (REFERENCE.md sec. 2).

    ========  =================  ===============
    bc        top & bottom       lateral
    ========  =================  ===============
    BC1       stress sigma_v     stress sigma_h
    BC2       zero strain        zero strain
    BC3       stress sigma_v     zero strain
    BC4       zero strain        stress sigma_h
    ========  =================  ===============

    sigma_v, sigma_h [Pa]: needed only where that side is stress controlled (None otherwise).
    plate_area: [m^2] float or callable(wall) -> [m^2] of the plates (needed when they are servos).
    Returns {"top": ..., "bottom": ..., "lateral": [n_rings controllers, one per ring]}. The ring
    controllers carry no area: :func:`lateral_rings` gives each its ring's (clipped) area.
    """
    o = "boundary_controllers"
    if bc not in BOUNDARY_CONDITIONS:
        _fail(o, "bc", bc, f"one of {sorted(BOUNDARY_CONDITIONS)}")
    if not (isinstance(n_rings, (int, np.integer)) and not isinstance(n_rings, bool) and n_rings >= 1):
        _fail(o, "n_rings", n_rings, "an integer >= 1")
    plates, lateral = BOUNDARY_CONDITIONS[bc]
    kw = dict(gain_factor=gain_factor, max_speed=max_speed, tolerance=tolerance, approach_speed=approach_speed,
              smoothing=smoothing, integral=integral)
    if "stress" in (plates, lateral) and max_speed is None:
        _fail(o, "max_speed", max_speed, f"{bc} has stress-controlled walls: give a wall speed cap > 0 [m/s]")
    if plates == "stress":
        if not (_finite_number(sigma_v) and sigma_v > 0):
            _fail(o, "sigma_v", sigma_v, f"{bc} controls the plates' stress: a finite stress > 0 [Pa]")
        if plate_area is None:
            _fail(o, "plate_area", plate_area, f"{bc} controls the plates' stress: an area [m^2] or "
                  "a callable(wall) -> area")
        akw = {"area_fn": plate_area} if callable(plate_area) else {"area": plate_area}
        top = StressServo(sigma_v, **akw, **kw)
        bottom = StressServo(sigma_v, **akw, **kw)
    else:
        top, bottom = FixedWall(), FixedWall()
    if lateral == "stress":
        if not (_finite_number(sigma_h) and sigma_h > 0):
            _fail(o, "sigma_h", sigma_h, f"{bc} controls the lateral stress: a finite stress > 0 [Pa]")
        rings = [StressServo(sigma_h, **kw) for _ in range(int(n_rings))]
    else:
        rings = [FixedWall() for _ in range(int(n_rings))]
    return {"top": top, "bottom": bottom, "lateral": rings}


def _plate_z(wall: PlaneWall) -> float:
    return float(wall.point[2])


def ring_area_fn(z_lo: float, z_hi: float, plates: Optional[Sequence[PlaneWall]] = None):
    """area_fn(ring) = 2 pi R h, h = length of [z_lo, z_hi) that lies between the plates (bottom, top)."""
    def area(wall: CylinderWall) -> float:
        lo, hi = z_lo, z_hi
        if plates is not None:
            lo = max(lo, _plate_z(plates[0]))
            hi = min(hi, _plate_z(plates[1]))
        return 2.0 * math.pi * wall.radius * max(0.0, hi - lo)
    return area


def lateral_rings(radius: float, z0: float, z1: float, n_rings: int, *, controllers=None,
                  sigma_h: Optional[float] = None, center=(0.0, 0.0), plates: Optional[Sequence[PlaneWall]] = None,
                  friction: Optional[float] = None, name: str = "ring", open_ends: bool = True,
                  **servo_kwargs) -> list[CylinderWall]:
    """The lateral wall of a chamber (axis z through ``center`` (x, y) [m]) as ``n_rings`` equal rings over
    [z0, z1) [m], each with its own controller.

    controllers: a list of n_rings controllers (e.g. ``boundary_controllers(...)["lateral"]``); else one
    ``StressServo(sigma_h, **servo_kwargs)`` per ring when ``sigma_h`` is given, else a FixedWall per ring.
    Ring k nominally spans [z_k, z_k+1); with ``open_ends`` (default) the lowest ring reaches down to -inf and
    the highest up to +inf for contact, so that no grain escapes between a plate moving outwards and the end
    of the lateral wall. The area of each ring is 2 pi R h with R its current radius and h its nominal span,
    clipped to the plates (bottom, top) when ``plates`` is given; controllers without an area of their own
    (StressServo / FixedWall with area and area_fn None) are bound to it.

    Caveat (engine geometry): a ring touches the grains whose *centre* lies in its span, and rings have no
    rim. Where neighbouring servo rings drift to different radii (a loose packing under BC1/BC4 can take an
    hourglass shape), a grain whose centre crosses a ring boundary meets the step at once, with an overlap
    of the whole radius difference (a stress spike of order 100 % on that ring). Dense packings keep the
    rings within about a micrometre of each other (see tests/test_servo.py).
    """
    o = "lateral_rings"
    if not (_finite_number(radius) and radius > 0):
        _fail(o, "radius", radius, "must be a finite radius > 0 [m]")
    if not (_finite_number(z0) and _finite_number(z1) and z0 < z1):
        _fail(o, "z1", z1, f"must be finite and above z0 = {z0!r} [m]")
    if not (isinstance(n_rings, (int, np.integer)) and not isinstance(n_rings, bool) and n_rings >= 1):
        _fail(o, "n_rings", n_rings, "an integer >= 1")
    if plates is not None and (len(plates) != 2 or not all(isinstance(p, PlaneWall) for p in plates)):
        _fail(o, "plates", plates, "None or (bottom, top) PlaneWalls")
    if controllers is not None:
        controllers = list(controllers)
        if len(controllers) != n_rings or not all(callable(c) for c in controllers):
            _fail(o, "controllers", controllers, f"a list of {n_rings} controllers, one per ring")
        if len({id(c) for c in controllers}) != n_rings:
            _fail(o, "controllers", controllers, "each ring needs its own controller object")
    elif sigma_h is not None:
        controllers = [StressServo(sigma_h, **servo_kwargs) for _ in range(n_rings)]
    else:
        controllers = [FixedWall() for _ in range(n_rings)]
    edges = np.linspace(float(z0), float(z1), int(n_rings) + 1)
    cx, cy = (float(c) for c in center)
    rings = []
    for k in range(n_rings):
        lo = -np.inf if (open_ends and k == 0) else float(edges[k])
        hi = np.inf if (open_ends and k == n_rings - 1) else float(edges[k + 1])
        c = controllers[k]
        if isinstance(c, (StressServo, FixedWall)) and c.area_fn is None and getattr(c, "_area", c.area) is None:
            c.area_fn = ring_area_fn(float(edges[k]), float(edges[k + 1]), plates)
        rings.append(CylinderWall(name=f"{name}{k}", point=(cx, cy, 0.0), axis=(0.0, 0.0, 1.0),
                                  radius=float(radius), span=(lo, hi), controller=c, friction=friction))
    return rings


def plate_area_fn(rings: Sequence[CylinderWall]):
    """area_fn(plate) = pi R^2 with R the mean current radius of the lateral rings [m^2]."""
    def area(wall) -> float:
        r = sum(ring.radius for ring in rings) / len(rings)
        return math.pi * r * r
    return area


def chamber_walls(bc: str, radius: float, z0: float, z1: float, n_rings: int, sigma_v: Optional[float],
                  sigma_h: Optional[float], *, max_speed: Optional[float] = None, friction: Optional[float] = None,
                  **servo_kwargs):
    """(bottom, top, rings) of a cylindrical chamber over [z0, z1] [m] driven for ``bc``.

    Plates: bottom at z0 (normal +z), top at z1 (normal -z), area pi R^2 following the rings' mean radius;
    rings from :func:`lateral_rings` with their areas clipped to the plates.
    """
    rings: list[CylinderWall] = []
    area = plate_area_fn(rings)              # filled below; evaluated only while stepping
    ctl = boundary_controllers(bc, sigma_v, sigma_h, plate_area=area, n_rings=n_rings, max_speed=max_speed,
                               **servo_kwargs)
    for c in (ctl["bottom"], ctl["top"]):
        if isinstance(c, FixedWall):
            c.area_fn = area                 # a fixed plate still reports its stress
    bottom = PlaneWall(name="bottom", point=(0.0, 0.0, z0), normal=(0.0, 0.0, 1.0), controller=ctl["bottom"],
                       friction=friction)
    top = PlaneWall(name="top", point=(0.0, 0.0, z1), normal=(0.0, 0.0, -1.0), controller=ctl["top"],
                    friction=friction)
    rings.extend(lateral_rings(radius, z0, z1, n_rings, controllers=ctl["lateral"], plates=(bottom, top),
                               center=(0.0, 0.0), friction=friction))
    return bottom, top, list(rings)
