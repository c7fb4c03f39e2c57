"""The penetrometer: a rigid 60 deg cone tip, a friction sleeve and a shaft, on the chamber axis.

Geometry only (no simulation objects), written once here: vcc turns a :class:`Penetrometer` into three
rigid walls (tip, sleeve, shaft; vcc.engine.walls.penetrometer) that call the same contact kernel as particle
pairs, and draws it from :meth:`Penetrometer.outline` (plots) and :meth:`Penetrometer.surface_mesh` (VTK). Coordinates along the axis are measured
from the apex, positive into the body (upwards for a cone pushed down).

Standard cone (ISO 22476-1): 10 cm^2 base (d_c = 35.7 mm), 60 deg apex, 150 cm^2 sleeve (length 133.7 mm).
A longer frictional length (the VCC studies' shaft friction over up to 1 m) is measured in two parts: the
standard sleeve just above the tip (STANDARD_SLEEVE_PER_DIAMETER d_c long) and the rest of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


# the standard sleeve's length over the cone diameter: sleeve area / base area = 150 / 10 = pi d L / (pi d^2 / 4),
# so L = 3.75 d (133.8 mm for the 35.68 mm of a 10 cm^2 base), scaled with the cone
STANDARD_SLEEVE_PER_DIAMETER = 3.75


def _bad(field, value, allowed):
    return ValueError(f"Penetrometer.{field} = {value!r} is not allowed: {allowed}")


@dataclass(frozen=True)
class Penetrometer:
    """A cone penetrometer; every field checked on construction."""

    diameter: float = 0.0356            # cone (and sleeve, shaft) diameter d_c [m]
    apex_angle: float = math.pi / 3.0   # full apex angle of the tip [rad] (60 deg standard)
    sleeve_length: float = 0.1337       # frictional sleeve length just above the tip [m]
    shaft_length: float = 1.0           # frictionless shaft above the sleeve [m]
    tip_friction: float = 0.60          # grain-tip sliding friction [-]
    sleeve_friction: float = 0.60       # grain-sleeve sliding friction [-]
    shaft_friction: float = 0.0         # grain-shaft sliding friction [-]
    kn: float = 3.0e6                   # grain-cone normal stiffness [N/m] (VCC studies)
    ks: float = 3.0e6                   # grain-cone shear stiffness [N/m]
    velocity: float = 0.1               # penetration speed [m/s] (10 cm/s, 5x the lab rate)

    def __post_init__(self):
        def positive(name, allow_zero=False):
            v = getattr(self, name)
            ok = isinstance(v, (int, float)) and math.isfinite(v) and (v >= 0 if allow_zero else v > 0)
            if not ok:
                raise _bad(name, v, f"must be a finite number {'>= 0' if allow_zero else '> 0'}")
        for name in ("diameter", "kn", "ks", "velocity", "shaft_length"):
            positive(name)
        for name in ("sleeve_length", "tip_friction", "sleeve_friction", "shaft_friction"):
            positive(name, allow_zero=True)
        if not (0.0 < self.apex_angle < math.pi):
            raise _bad("apex_angle", self.apex_angle, "must lie in (0, pi) [rad]")

    @property
    def radius(self) -> float:
        """[m]"""
        return 0.5 * self.diameter

    @property
    def half_angle(self) -> float:
        """Half the apex angle [rad]."""
        return 0.5 * self.apex_angle

    @property
    def tip_height(self) -> float:
        """Axial length of the conical tip [m]: R / tan(half angle)."""
        return self.radius / math.tan(self.half_angle)

    @property
    def base_area(self) -> float:
        """Projected tip area pi d_c^2 / 4 [m^2]: qc = vertical tip force / base_area."""
        return math.pi * self.radius**2

    @property
    def sleeve_area(self) -> float:
        """Lateral sleeve area pi d_c L_s [m^2]: fs = axial sleeve force / sleeve_area."""
        return math.pi * self.diameter * self.sleeve_length

    @property
    def standard_sleeve_length(self) -> float:
        """Length [m] of the standard friction sleeve just above the tip: 3.75 d_c (150 cm^2 on the 10 cm^2
        cone, scaled with the cone), or the whole frictional length where that is shorter or within 2 % of it
        (the ISO sleeve of 133.7 mm on a 35.6 mm cone is 3.756 d_c: one sleeve, not two)."""
        std = STANDARD_SLEEVE_PER_DIAMETER * self.diameter
        return self.sleeve_length if self.sleeve_length <= 1.02 * std else std

    def spans(self) -> dict:
        """Axial spans [m] from the apex of the parts: tip, sleeve (the standard sleeve), sleeve_upper (the
        rest of the frictional length, only when it is longer than the standard sleeve), shaft (consecutive,
        no gap)."""
        h = self.tip_height
        s = h + self.sleeve_length
        out = {"tip": (0.0, h), "sleeve": (h, h + self.standard_sleeve_length)}
        if self.sleeve_length > self.standard_sleeve_length:
            out["sleeve_upper"] = (h + self.standard_sleeve_length, s)
        out["shaft"] = (s, s + self.shaft_length)
        return out

    def embedded_sleeve_length(self, apex_below_plate: float) -> float:
        """Length [m] of the whole frictional length below a plane ``apex_below_plate`` [m] above the apex (the
        part in the sand): 0 until the tip is in, at most ``sleeve_length``. The VCC studies' fs is the shear
        stress on that area."""
        return min(self.sleeve_length, max(0.0, apex_below_plate - self.tip_height))

    def embedded_standard_sleeve_length(self, apex_below_plate: float) -> float:
        """Length [m] of the standard sleeve below the plane ``apex_below_plate`` [m] above the apex: the
        conventional fs (and Rf, the Robertson charts) is the shear stress on that area."""
        return min(self.standard_sleeve_length, max(0.0, apex_below_plate - self.tip_height))

    def opening_radius(self, apex_below_plate: float) -> float:
        """Radius [m] of the penetrometer's cross-section at a plane ``apex_below_plate`` [m] above the apex:
        the top plate's opening, so that it closes exactly around the cone (no gap for grains to leave by)."""
        if apex_below_plate <= 0.0:
            return 0.0
        return min(self.radius, apex_below_plate * math.tan(self.half_angle))

    def outline(self, apex_z: float, z_top: float):
        """(r, z) polyline [m] of the meridian section of a penetrometer pointing down, apex at (0, apex_z):
        the generator up to the base rim, then the shaft up to ``z_top`` [m] (at least to the base)."""
        top = max(float(z_top), apex_z + self.tip_height)
        return np.array([0.0, self.radius, self.radius, 0.0]), np.array([apex_z, apex_z + self.tip_height, top, top])

    def surface_mesh(self, apex=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), n: int = 48, shaft_length=None):
        """Closed triangulated surface of the penetrometer for output: the conical tip from ``apex`` [m] along
        the unit ``axis`` (apex -> body) to the base rim, a cylinder of ``shaft_length`` [m] (None: sleeve +
        shaft) closed by a disc; ``n`` facets around. Returns (points (N, 3) [m], faces) with faces in VTK's
        flat layout [3, i, j, k, 4, i, j, k, l, ...]."""
        apex = np.asarray(apex, float)
        e = np.asarray(axis, float)
        if apex.shape != (3,) or e.shape != (3,) or not np.linalg.norm(e) > 0:
            raise ValueError(f"apex, axis = {apex!r}, {e!r} are not allowed: 3-vectors [m], axis non-zero")
        length = self.sleeve_length + self.shaft_length if shaft_length is None else float(shaft_length)
        if not length >= 0:
            raise ValueError(f"shaft_length = {shaft_length!r} is not allowed: >= 0 [m]")
        if not (isinstance(n, int) and n >= 3):
            raise ValueError(f"n = {n!r} is not allowed: an integer >= 3 facets")
        e = e / np.linalg.norm(e)
        u = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        v = np.cross(e, u)
        h = self.tip_height
        phi = 2.0 * math.pi * np.arange(n) / n
        ring = self.radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
        base = apex + h * e + ring
        top = base + length * e
        cap = apex + (h + length) * e
        points = np.vstack([apex, base, top, cap])
        ib, it, ic = 1, 1 + n, 1 + 2 * n
        faces = []
        for k in range(n):
            k1 = (k + 1) % n
            faces += [3, 0, ib + k1, ib + k]                            # tip
            if length > 0:
                faces += [4, ib + k, ib + k1, it + k1, it + k]          # shaft
            faces += [3, ic, it + k, it + k1]                           # top disc
        return points, np.array(faces, np.int64)

    def surface_distance(self, rho, h):
        """Signed distance [m] from points at radial distance ``rho`` [m] and axial height ``h`` [m] above the
        apex to the penetrometer's surface (tip + sleeve + shaft), positive outside. Reference geometry in
        numpy (tests compare the contact kernel against it)."""
        rho = np.asarray(rho, float)
        h = np.asarray(h, float)
        a = self.half_angle
        r = self.radius
        top = self.tip_height + self.sleeve_length + self.shaft_length
        # the body is the union of the cone (0 <= h <= H) and the cylinder (H <= h <= top); a point's distance
        # to the boundary of a union of convex solids: outside, the min of distances to each; inside, minus
        # the distance to the boundary (both solids' outward distances are negative)
        d_cone = _cone_distance(rho, h, a, r)
        d_cyl = _cylinder_distance(rho, h, r, self.tip_height, top)
        return np.minimum(d_cone, d_cyl)


def _cone_distance(rho, h, a, r):
    """Signed distance to the solid cone of half-angle a, base radius r (apex at 0, base at H)."""
    hh = r / math.tan(a)
    # sample-free: closest point on the meridian triangle (0,0)-(r,hh)-(0,hh), positive outside
    gen = _segment_distance(rho, h, 0.0, 0.0, r, hh)
    base = _segment_distance(rho, h, 0.0, hh, r, hh)
    d = np.minimum(gen, base)
    inside = (h >= 0) & (h <= hh) & (rho <= h * math.tan(a))
    # inside, the base is interior to the penetrometer (the sleeve sits on it): only the generator counts
    return np.where(inside, -gen, d)


def _cylinder_distance(rho, h, r, h0, h1):
    side = _segment_distance(rho, h, r, h0, r, h1)
    bottom = _segment_distance(rho, h, 0.0, h0, r, h0)
    top = _segment_distance(rho, h, 0.0, h1, r, h1)
    d = np.minimum(np.minimum(side, bottom), top)
    inside = (h >= h0) & (h <= h1) & (rho <= r)
    return np.where(inside, -d, d)


def _segment_distance(px, py, ax, ay, bx, by):
    dx, dy = bx - ax, by - ay
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy), 0.0, 1.0)
    return np.hypot(px - (ax + t * dx), py - (ay + t * dy))
