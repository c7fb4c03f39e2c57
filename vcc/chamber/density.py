"""The specimen's porosity as it is measured and controlled: which volume, and how.

A laboratory specimen's porosity is its mass over the grain density and the mould's volume: the loose layer
a rigid wall imposes on a packing (centres kept a radius off the wall, the first half grain mostly void) is
in that volume, but it is ~d50 = 0.5 mm thick against a 1.2 m chamber, a few 1e-3 of it, and nobody corrects
for it. A multi-scaled DEM chamber has the same layer with grains x13 .. x90 larger: along the lateral wall
and the plates of the small chamber (outer grains ~19 mm in a 0.3 m x 0.25 m chamber) the layer alone is a
few per cent of the volume, so n from the enclosed volume (what consolidate's ``porosity`` reports) is an
artefact of the up-scaling, ~0.02-0.04 above the porosity of the sand itself. Forcing THAT to 0.375 would
pack the bulk denser than any sand at Dr 90 % (and jams far above the target stresses). PFC practice
measures the porosity with measurement regions kept off the boundaries; the same here:

    The measured volume is the chamber less a layer of ``margin`` along the lateral wall and along each
    plate, ``margin`` = MARGIN_DIAMETERS (1.5) x the mean diameter of the coarsest zone's grains (the largest
    grains that touch a wall; those in the outer half of the outer zone): z in [bottom + margin, top - margin],
    r < R_wall - margin. Inside it the porosity is 1 - (the
    exact volume of the sphere parts inside the region) / (the region's volume), per zone (the outer zone
    ends at R_wall - margin), overall (all zones together) and in shells either side of each zone
    interface (scaling.porosity_by_zone: two shells of one mean local diameter on each side).

One margin for every wall and zone keeps the region a cylinder (one exact measure); a finer zone is measured
beyond its own (thinner) wall layer as well. The symmetry planes of a sector are not trimmed (the sector's
volume fraction is applied): their layer is in the measured volume.

Same answer on every rank count: the arrays are gathered by global id on rank 0, measured there and the
result handed to every rank (every decision taken on it is then the same everywhere).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scaling import MultiScaleZones, porosity_by_zone

from vcc.chamber.walls import FULL_CIRCLE, sector_fraction
from vcc.engine.walls import CylinderWall, PlaneWall

# the measured volume keeps this many coarsest-zone mean diameters off every wall: a rigid wall's loose layer
# is more than its first grain layer (the second, from 1 to 1.5 diameters, is still looser than the bulk).
# Measured on consolidated specimens: the porosity inside 1, 1.5 and 2 diameters off the walls, small chamber
# 0.3748, 0.3714, 0.3716; the x16/x22 test specimen (three seeds) 0.3749, 0.368-0.371, 0.364-0.373. With one
# diameter the densification held the measured 0.375 by packing the bulk ~0.004-0.006 denser, and the
# coarse outer zone, holding that second layer, read looser than the fine inner one.
MARGIN_DIAMETERS = 1.5


@dataclass(frozen=True)
class SpecimenPorosity:
    """Porosity [-] of the measured volume (see the module docstring)."""

    overall: float                 # all zones together
    zones: tuple                   # per zone, inner to outer
    interfaces: tuple              # per zone interface: ((shell centre radius [m], porosity), ...) inner to outer
    margin: float                  # [m] layer left out along each wall
    z_range: tuple                 # [m] (z0, z1) measured
    outer_radius: float            # [m] measured radius (the wall's less margin)

    def worst(self, target: float) -> float:
        """The largest |n - target| over the zones and every interface shell [-]."""
        vals = list(self.zones) + [p for prof in self.interfaces for _, p in prof]
        return max(abs(v - target) for v in vals)

    def to_dict(self, emin: float | None = None, emax: float | None = None) -> dict:
        d = {"porosity": self.overall, "zone_porosity": list(self.zones),
             "interfaces": [{"radius": [r for r, _ in prof], "porosity": [p for _, p in prof]}
                            for prof in self.interfaces],
             "margin_m": self.margin, "z_range_m": list(self.z_range), "outer_radius_m": self.outer_radius,
             "volume": f"chamber less {MARGIN_DIAMETERS:g} coarsest-zone mean diameters along every wall"}
        if emin is not None and emax is not None:
            d["relative_density"] = relative_density(self.overall, emin, emax)
            d["zone_relative_density"] = [relative_density(p, emin, emax) for p in self.zones]
            d["interface_relative_density"] = [[relative_density(p, emin, emax) for _, p in prof]
                                               for prof in self.interfaces]
        return d


def relative_density(n: float, emin: float, emax: float) -> float:
    """Dr [-] of porosity n from the sand's emin, emax."""
    e = n / (1.0 - n)
    return (emax - e) / (emax - emin)


def wall_margin(radius: np.ndarray, rho: np.ndarray, zones: MultiScaleZones) -> float:
    """MARGIN_DIAMETERS x the mean diameter [m] of the grains whose centres lie in the outer half of the
    outermost zone (the grains along the lateral wall: the finer grains of a transition band at the zone's
    inner edge, scaling.graded_zones, are not those)."""
    outer = rho >= 0.5 * (zones.inner_radii[-1] + zones.outer_radii[-1])
    r = radius[outer] if np.any(outer) else radius
    return MARGIN_DIAMETERS * 2.0 * float(r.mean())


def _trimmed(zones: MultiScaleZones, r_out: float) -> MultiScaleZones:
    """``zones`` with the outer zone ending at ``r_out`` [m] (the lateral wall less the margin)."""
    zs = zones.zones
    return MultiScaleZones(tuple(type(z)(z.outer_radius, z.factor) for z in zs[:-1])
                           + (type(zs[-1])(r_out, zs[-1].factor),), zones.centre)


def porosity_of_arrays(x: np.ndarray, radius: np.ndarray, zones: MultiScaleZones, r_wall: float, z0: float,
                       z1: float, sector: float = FULL_CIRCLE, margin: float | None = None) -> SpecimenPorosity:
    """The measured porosity of grains (centres x [m], radii [m]) in a chamber of lateral wall radius r_wall
    between plates at z0 < z1 [m] (zones: the job's, the outer zone ending at the wall)."""
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    rho = zones.radial_distance(x)
    if margin is None:
        margin = wall_margin(radius, rho, zones)
    r_out = r_wall - margin
    zs = zones.zones
    if r_out <= (zs[-2].outer_radius if len(zs) > 1 else 0.0):
        raise ValueError(f"chamber wall at r = {r_wall:.4g} m less the margin {margin:.4g} m leaves no outer zone")
    trimmed = _trimmed(zones, r_out)
    za, zb = z0 + margin, z1 - margin
    por = porosity_by_zone(x, radius, trimmed, (za, zb))
    frac = sector_fraction(sector)
    # porosity_by_zone measures full annuli: a sector's grains fill frac of each
    zone_n = 1.0 - np.asarray(por.solid_volume) / (np.asarray(por.volume) * frac)
    overall = 1.0 - float(np.sum(por.solid_volume)) / (float(np.sum(por.volume)) * frac)
    interfaces = []
    for prof in por.interfaces:
        shell_n = 1.0 - (1.0 - np.asarray(prof.porosity)) / frac
        interfaces.append(tuple((float(c), float(p)) for c, p in zip(prof.centres, shell_n)))
    return SpecimenPorosity(float(overall), tuple(float(p) for p in zone_n), tuple(interfaces), float(margin),
                            (float(za), float(zb)), float(r_out))


@dataclass(frozen=True)
class DepthProfile:
    """Porosity [-] of the measured volume (the chamber less ``margin`` along every wall) in horizontal
    layers, per zone: what the cone meets on its way down. Depth [m] is below the top plate."""

    depth: tuple                   # [m] centre of each layer below the top plate, top first
    thickness: float               # [m] of each layer
    zones: tuple                   # per layer: porosity per zone, inner to outer
    overall: tuple                 # per layer: all zones together
    grains: tuple                  # per layer: grains per zone with their centre inside (the noise's scale)
    margin: float                  # [m]

    def range(self, zone: int = 0) -> float:
        """max - min over the layers of zone ``zone``'s porosity [-] (0: the cone's path)."""
        col = [z[zone] for z in self.zones]
        return float(max(col) - min(col))

    def to_dict(self) -> dict:
        return {"depth_m": list(self.depth), "thickness_m": self.thickness, "margin_m": self.margin,
                "zone_porosity": [list(z) for z in self.zones], "porosity": list(self.overall),
                "grains": [list(g) for g in self.grains], "zone0_range": self.range(0)}


# layers of a depth profile: about this thick [m] unless asked, at least 3 of them
DEPTH_LAYER = 0.1


def depth_profile_of_arrays(x: np.ndarray, radius: np.ndarray, zones: MultiScaleZones, r_wall: float, z0: float,
                            z1: float, sector: float = FULL_CIRCLE, margin: float | None = None,
                            layers: int | None = None) -> DepthProfile:
    """:class:`DepthProfile` of grains (centres x [m], radii [m]) in the chamber r < r_wall, z0 < z < z1 [m]:
    the exact measure of porosity_of_arrays (sphere parts inside each region) in ``layers`` equal layers of
    the measured height (default: as many as make them ~DEPTH_LAYER thick, at least 3)."""
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    rho = zones.radial_distance(x)
    if margin is None:
        margin = wall_margin(radius, rho, zones)
    za, zb = z0 + margin, z1 - margin
    if layers is None:
        layers = max(3, int(round((zb - za) / DEPTH_LAYER)))
    if not (isinstance(layers, int) and layers >= 1) or not zb > za:
        raise ValueError(f"depth profile: layers = {layers!r} over z {za:.4g}..{zb:.4g} m is not allowed: "
                         "an integer >= 1 over a positive height")
    edges = np.linspace(zb, za, layers + 1)          # top first
    zs = zones.zones
    r_out = r_wall - margin
    trimmed = _trimmed(zones, r_out)
    frac = sector_fraction(sector)
    tag = trimmed.zone_of(rho, clip=True)
    per_zone, overall, grains = [], [], []
    for hi, lo in zip(edges[:-1], edges[1:]):
        por = porosity_by_zone(x, radius, trimmed, (float(lo), float(hi)), n_shells=0)
        per_zone.append(tuple(float(p) for p in 1.0 - np.asarray(por.solid_volume) / (np.asarray(por.volume) * frac)))
        overall.append(1.0 - float(np.sum(por.solid_volume)) / (float(np.sum(por.volume)) * frac))
        inside = (x[:, 2] >= lo) & (x[:, 2] < hi) & (rho < r_out)
        grains.append(tuple(int(np.count_nonzero(inside & (tag == k))) for k in range(len(zs))))
    depth = tuple(float(z1 - 0.5 * (a + b)) for a, b in zip(edges[:-1], edges[1:]))
    return DepthProfile(depth, float((zb - za) / layers), tuple(per_zone), tuple(overall), tuple(grains),
                        float(margin))


def depth_profile(sim, zones: MultiScaleZones, sector: float = FULL_CIRCLE, margin: float | None = None,
                  layers: int | None = None) -> DepthProfile:
    """The :class:`DepthProfile` of a running chamber simulation, the same on every rank (collective)."""
    r_wall, z0, z1 = chamber_geometry(sim.walls)
    x, r = sim.ordered("x"), sim.ordered("radius")
    res = None if x is None else depth_profile_of_arrays(x, r, zones, r_wall, z0, z1, sector, margin, layers)
    return sim.domain.allgather(res)[0]


def describe_depth(p) -> str:
    """One line: zone 0's porosity down the layers and its range (a DepthProfile or its to_dict())."""
    d = p.to_dict() if isinstance(p, DepthProfile) else p
    return (f"zone 0 by depth ({d['thickness_m'] * 1e3:.0f} mm layers from the top): "
            + " ".join(f"{z[0]:.3f}" for z in d["zone_porosity"]) + f" (range {d['zone0_range']:.3f})")


def chamber_geometry(walls):
    """(lateral wall radius: the rings' mean [m], bottom z [m], top z [m]) of a chamber's walls."""
    planes = {w.name: w for w in walls if isinstance(w, PlaneWall)}
    rings = [w for w in walls if isinstance(w, CylinderWall)]
    return (sum(w.radius for w in rings) / len(rings), float(planes["bottom"].point[2]),
            float(planes["top"].point[2]))


def specimen_porosity(sim, zones: MultiScaleZones, sector: float = FULL_CIRCLE,
                      margin: float | None = None) -> SpecimenPorosity:
    """The measured porosity of a running chamber simulation, the same on every rank (collective)."""
    r_wall, z0, z1 = chamber_geometry(sim.walls)
    x, r = sim.ordered("x"), sim.ordered("radius")
    res = None if x is None else porosity_of_arrays(x, r, zones, r_wall, z0, z1, sector, margin)
    return sim.domain.allgather(res)[0]


def describe(p: SpecimenPorosity, target: float | None = None) -> str:
    """One line: overall, per zone, the interface shells."""
    s = f"n {p.overall:.4f} (zones " + ", ".join(f"{v:.4f}" for v in p.zones) + "; interfaces " + \
        "; ".join(", ".join(f"{v:.4f}" for _, v in prof) for prof in p.interfaces) + ")"
    if target is not None:
        s += f", worst |n - {target}| = {p.worst(target):.4f}"
    return s + f", {p.margin * 1e3:.1f} mm off the walls"


__all__ = ["MARGIN_DIAMETERS", "SpecimenPorosity", "relative_density", "wall_margin", "porosity_of_arrays",
           "DepthProfile", "DEPTH_LAYER", "depth_profile_of_arrays", "depth_profile", "describe_depth",
           "chamber_geometry", "specimen_porosity", "describe"]
