"""Wall controllers: PFC-style stress servos and zero-strain (fixed) walls (the chamber's walls and their
boundary conditions are built from these in vcc.chamber.walls).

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
moves); a cylinder ring's area is 2 pi R h with R its *current* radius and h the length of its span (or what
``area_fn`` says: the chamber's convention is in vcc.chamber.walls).

State: a servo holds only its target (which may be changed between steps, e.g. a ramp) and its last
stress (``measured_stress``, and the low-pass filtered ``stress`` that the law acts on when ``smoothing`` > 0).
Without smoothing the next speed depends on the current reading alone, so a restart needs only the target;
with smoothing the filter must be restored. :meth:`StressServo.state` / :meth:`StressServo.set_state`
return / take them as a dict (checkpoint protocol); all else is configuration.
"""
from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from vcc.engine.walls import CylinderWall, PlaneWall, Wall, WallReading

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
