"""Multi-scale zones: concentric cylinders around the cone axis.

The VCC scales the Ticino GSD by a different factor in each zone (x25 near the cone,
x50 between, x90 far from it; seed 000) so the specimen keeps a tractable number
of particles while the cone still sees enough grains. The axis is vertical (z) and
passes through ``centre`` (x, y). Zone i holds cylindrical radii
``inner_radius(i) <= r < outer_radius(i)``; zone 0 starts at the axis.

All lengths in metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .gsd import GrainSizeDistribution, _as_rng

__all__ = [
    "ScaleZone",
    "MultiScaleZones",
    "ZoneSummary",
    "SpecimenSample",
    "InterfaceProfile",
    "ZonePorosity",
    "sample_specimen_radii",
    "GradedZones",
    "graded_zones",
    "porosity_by_zone",
    "sphere_volume_in_cylinder",
    "VCC_FACTORS",
]

VCC_FACTORS: tuple[float, ...] = (25.0, 50.0, 90.0)  # [-] GSD scale factors, inner -> outer
# Default interface radii as fractions of the chamber radius. ASSUMPTION: the seed gives
# the factors but not where the zones change; 1/6 and 1/2 put 0.1 m and 0.3 m in the
# 1.2 m chamber, which passes check_feasible with the 35.6 mm cone.
_VCC_INTERFACE_FRACTIONS: tuple[float, ...] = (1.0 / 6.0, 0.5)


@dataclass(frozen=True)
class ScaleZone:
    """One zone: the cylinder shell ending at `outer_radius`, with its GSD scale factor.

    outer_radius: float  # [m] > 0
    factor: float        # [-] > 0, GSD size multiplier in this zone
    """

    outer_radius: float  # [m]
    factor: float  # [-]

    def __post_init__(self) -> None:
        r, f = _finite(self.outer_radius, "outer_radius"), _finite(self.factor, "factor")
        if not r > 0.0:
            raise ValueError(f"outer_radius = {self.outer_radius!r}: must be > 0 [m]")
        if not f > 0.0:
            raise ValueError(f"factor = {self.factor!r}: must be > 0")
        object.__setattr__(self, "outer_radius", r)
        object.__setattr__(self, "factor", f)


@dataclass(frozen=True)
class MultiScaleZones:
    """Concentric zones around the vertical axis through `centre`.

    zones: tuple[ScaleZone, ...]   # inner -> outer, strictly increasing outer_radius
    centre: tuple[float, float]    # [m] (x, y) of the cone axis
    Factors must be > 0; they usually grow outwards but that is not enforced.
    """

    zones: tuple[ScaleZone, ...]
    centre: tuple[float, float] = (0.0, 0.0)  # [m]

    def __post_init__(self) -> None:
        zs = tuple(self.zones) if not isinstance(self.zones, ScaleZone) else (self.zones,)
        if len(zs) == 0:
            raise ValueError("zones: got an empty sequence; need at least one ScaleZone")
        for i, z in enumerate(zs):
            if not isinstance(z, ScaleZone):
                raise ValueError(f"zones[{i}] = {z!r}: must be a ScaleZone")
        for i in range(1, len(zs)):
            if not zs[i].outer_radius > zs[i - 1].outer_radius:
                raise ValueError(
                    f"zones[{i}].outer_radius = {zs[i].outer_radius!r} <= "
                    f"zones[{i - 1}].outer_radius = {zs[i - 1].outer_radius!r}: "
                    "outer radii must be strictly increasing"
                )
        c = tuple(self.centre)
        if len(c) != 2:
            raise ValueError(f"centre = {self.centre!r}: need (x, y) [m]")
        c = (_finite(c[0], "centre[0]"), _finite(c[1], "centre[1]"))
        object.__setattr__(self, "zones", zs)
        object.__setattr__(self, "centre", c)

    @classmethod
    def default_vcc(
        cls,
        chamber_radius: float,
        interface_radii: tuple[float, ...] | None = None,
        factors: tuple[float, ...] = VCC_FACTORS,
        centre: tuple[float, float] = (0.0, 0.0),
    ) -> "MultiScaleZones":
        """VCC layout: GSD x25 / x50 / x90 from the axis out to `chamber_radius`.

        chamber_radius: float            # [m] outer radius of the last zone (0.6 m for ENEL-ISMES)
        interface_radii: tuple[float]    # [m] len(factors) - 1 radii between zones;
                                         #     default chamber_radius * (1/6, 1/2) for 3 zones
        factors: tuple[float]            # [-] one per zone, inner -> outer
        """
        R = _finite(chamber_radius, "chamber_radius")
        if not R > 0.0:
            raise ValueError(f"chamber_radius = {chamber_radius!r}: must be > 0 [m]")
        factors = tuple(factors)
        if interface_radii is None:
            if len(factors) != len(_VCC_INTERFACE_FRACTIONS) + 1:
                raise ValueError(
                    f"interface_radii: needed for {len(factors)} factors "
                    f"(defaults exist only for {len(_VCC_INTERFACE_FRACTIONS) + 1} zones)"
                )
            interface_radii = tuple(R * f for f in _VCC_INTERFACE_FRACTIONS)
        interface_radii = tuple(interface_radii)
        if len(interface_radii) != len(factors) - 1:
            raise ValueError(
                f"interface_radii = {interface_radii!r}: need len(factors) - 1 = "
                f"{len(factors) - 1} radii [m]"
            )
        for i, r in enumerate(interface_radii):
            if not r < R:
                raise ValueError(
                    f"interface_radii[{i}] = {r!r}: must be < chamber_radius = {R!r} [m]"
                )
        radii = interface_radii + (R,)
        return cls(tuple(ScaleZone(r, f) for r, f in zip(radii, factors)), centre=centre)

    # --- views -------------------------------------------------------------------------
    @property
    def n_zones(self) -> int:
        return len(self.zones)

    @property
    def outer_radii(self) -> np.ndarray:
        """Outer radius of each zone [m]."""
        return np.array([z.outer_radius for z in self.zones], dtype=np.float64)

    @property
    def inner_radii(self) -> np.ndarray:
        """Inner radius of each zone [m] (0 for zone 0)."""
        return np.concatenate(([0.0], self.outer_radii[:-1]))

    @property
    def factors(self) -> np.ndarray:
        """GSD scale factor of each zone [-]."""
        return np.array([z.factor for z in self.zones], dtype=np.float64)

    def radial_distance(self, x) -> np.ndarray:
        """Cylindrical radius [m] of points `x` (N, 2 or 3) [m] from the axis."""
        xa = np.asarray(x, dtype=np.float64)
        if xa.ndim != 2 or xa.shape[1] not in (2, 3):
            raise ValueError(f"x: got shape {xa.shape}; need (N, 3) or (N, 2) positions [m]")
        return np.hypot(xa[:, 0] - self.centre[0], xa[:, 1] - self.centre[1])

    def zone_of(self, r_cyl, clip: bool = False):
        """Zone index (int32) of cylindrical radii `r_cyl` [m], vectorised.

        r on an interface belongs to the outer zone. r >= the last outer radius raises
        ValueError unless `clip`, which assigns it to the last zone (grains touching the
        chamber wall).
        """
        r = np.asarray(r_cyl, dtype=np.float64)
        if np.any(~(r >= 0.0)):
            raise ValueError(f"r_cyl: must be finite and >= 0 [m]; min = {np.nanmin(r)!r}")
        rmax = self.zones[-1].outer_radius
        if not clip and np.any(r >= rmax):
            raise ValueError(
                f"r_cyl: {int(np.count_nonzero(r >= rmax))} value(s) >= outer radius "
                f"{rmax!r} m of the last zone (max {float(np.max(r))!r}); pass clip=True "
                "to assign them to the last zone"
            )
        idx = np.searchsorted(self.outer_radii, r, side="right")
        idx = np.minimum(idx, self.n_zones - 1).astype(np.int32)
        return int(idx) if idx.ndim == 0 else idx

    def factor_of(self, r_cyl, clip: bool = False):
        """GSD scale factor [-] at cylindrical radii `r_cyl` [m]."""
        idx = self.zone_of(r_cyl, clip=clip)
        out = self.factors[idx]
        return float(out) if np.ndim(out) == 0 else out

    def annulus_volume(self, i: int, height: float) -> float:
        """Volume [m^3] of zone `i` over `height` [m]: pi (Ro^2 - Ri^2) H."""
        ro, ri = self.outer_radii[i], self.inner_radii[i]
        return float(math.pi * (ro * ro - ri * ri) * height)

    def check_feasible(
        self,
        gsd: GrainSizeDistribution,
        cone_radius: float,
        min_particles_across: float = 2.0,
        chamber_radius: float | None = None,
    ) -> list[dict]:
        """Check the zones can be built with `gsd` scaled per zone; raise ValueError if not.

        gsd: unscaled GSD (diameters [m])
        cone_radius: float            # [m] the innermost zone must be wider than this
        min_particles_across: float   # [-] each zone >= this many of its largest grains thick;
                                      #     for zone 0 the thickness counts from the cone surface
        chamber_radius: float | None  # [m] if given, the last outer radius must match it
        Returns per zone: index, thickness [m], dmax [m], particles_across [-].
        """
        cr = _finite(cone_radius, "cone_radius")
        if not cr >= 0.0:
            raise ValueError(f"cone_radius = {cone_radius!r}: must be >= 0 [m]")
        problems: list[str] = []
        rows: list[dict] = []
        r0 = self.zones[0].outer_radius
        if not r0 > cr:
            problems.append(
                f"zone 0: outer_radius {r0:.6g} m is not wider than the cone radius {cr:.6g} m"
            )
        for i, z in enumerate(self.zones):
            inner = cr if i == 0 else self.zones[i - 1].outer_radius
            thick = z.outer_radius - inner
            dmax = gsd.dmax * z.factor
            across = thick / dmax
            rows.append(
                {"zone": i, "thickness": thick, "dmax": dmax, "particles_across": across}
            )
            if i > 0 and across < min_particles_across:
                problems.append(
                    f"zone {i}: thickness {thick:.6g} m holds {across:.3g} of its largest "
                    f"grains (dmax {dmax:.6g} m = {gsd.dmax:.3g} m x {z.factor:g}); "
                    f"need >= {min_particles_across:g}"
                )
            if i == 0 and r0 > cr and across < min_particles_across:
                problems.append(
                    f"zone 0: {thick:.6g} m between cone (r {cr:.6g} m) and outer radius "
                    f"{r0:.6g} m holds {across:.3g} of its largest grains (dmax {dmax:.6g} m); "
                    f"need >= {min_particles_across:g}"
                )
        if chamber_radius is not None:
            R = _finite(chamber_radius, "chamber_radius")
            rl = self.zones[-1].outer_radius
            if abs(rl - R) > 1e-9 * max(1.0, R):
                problems.append(
                    f"zone {self.n_zones - 1}: outer_radius {rl:.6g} m differs from "
                    f"chamber_radius {R:.6g} m"
                )
        if problems:
            raise ValueError("infeasible zones: " + "; ".join(problems))
        return rows


def _finite(v, name: str) -> float:
    try:
        f = float(v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {v!r}: must be a number") from None
    if not math.isfinite(f):
        raise ValueError(f"{name} = {v!r}: must be finite")
    return f


# --- specimen sampling --------------------------------------------------------------------
@dataclass(frozen=True)
class ZoneSummary:
    """What sample_specimen_radii put in one zone."""

    zone: int
    inner_radius: float  # [m]
    outer_radius: float  # [m]
    factor: float  # [-]
    count: int  # particles
    target_solid_volume: float  # [m^3] annulus volume x (1 - porosity)
    solid_volume: float  # [m^3] sum of the sampled sphere volumes
    mean_radius: float  # [m] number mean


@dataclass(frozen=True)
class SpecimenSample:
    """Radii and zone tags of a multi-scale specimen. Unpacks as (radii, zone, summary)."""

    radii: np.ndarray  # [m] float64, per particle
    zone: np.ndarray  # int32 zone index per particle
    summary: tuple[ZoneSummary, ...] = field(default=())

    def __iter__(self):
        return iter((self.radii, self.zone, self.summary))


def sample_specimen_radii(
    gsd: GrainSizeDistribution,
    zones: MultiScaleZones,
    chamber_height: float,
    porosity,
    rng=None,
) -> SpecimenSample:
    """Particle radii per zone so each zone's solid volume is annulus x (1 - porosity).

    gsd: unscaled GSD (diameters [m]); zone i uses gsd.scaled(zones.zones[i].factor)
    chamber_height: float  # [m] height of the specimen
    porosity: float or sequence per zone  # [-] target porosity n, 0 <= n < 1
    rng: numpy Generator, seed or None
    The cone volume is not subtracted (it starts above the specimen). Positions are not
    made here; particles come out grouped by zone, inner zone first.
    """
    h = _finite(chamber_height, "chamber_height")
    if not h > 0.0:
        raise ValueError(f"chamber_height = {chamber_height!r}: must be > 0 [m]")
    n_arr = np.broadcast_to(np.asarray(porosity, dtype=np.float64), (zones.n_zones,))
    if np.ndim(porosity) and np.size(porosity) != zones.n_zones:
        raise ValueError(
            f"porosity = {porosity!r}: give one value or {zones.n_zones} (one per zone)"
        )
    for i, n in enumerate(n_arr):
        if not (math.isfinite(n) and 0.0 <= n < 1.0):
            raise ValueError(f"porosity[{i}] = {n!r}: must be within [0, 1)")
    gen = _as_rng(rng)
    radii, tags, summary = [], [], []
    for i, z in enumerate(zones.zones):
        target = zones.annulus_volume(i, h) * (1.0 - n_arr[i])
        d = gsd.scaled(z.factor).sample_to_volume(target, gen)
        r = 0.5 * d  # diameter -> radius
        radii.append(r)
        tags.append(np.full(r.size, i, dtype=np.int32))
        summary.append(
            ZoneSummary(
                zone=i,
                inner_radius=float(zones.inner_radii[i]),
                outer_radius=z.outer_radius,
                factor=z.factor,
                count=int(r.size),
                target_solid_volume=float(target),
                solid_volume=float(np.sum(4.0 / 3.0 * math.pi * r**3)),
                mean_radius=float(r.mean()) if r.size else float("nan"),
            )
        )
    return SpecimenSample(
        radii=np.concatenate(radii), zone=np.concatenate(tags), summary=tuple(summary)
    )


# --- graded interfaces ---------------------------------------------------------------------
@dataclass(frozen=True)
class GradedZones:
    """Zones with every large factor step split into small ones (graded_zones).

    zones: MultiScaleZones   # the sub-zones, inner -> outer (the job's zones and the transitions)
    parent: tuple[int, ...]  # per sub-zone: the index of the zone it lies in
    """

    zones: MultiScaleZones
    parent: tuple

    def parent_of(self, tags) -> np.ndarray:
        """Zone index (of the zones graded) of sub-zone tags `tags` (int array)."""
        return np.asarray(self.parent, dtype=np.int32)[np.asarray(tags, dtype=np.int64)]


def graded_zones(
    zones: MultiScaleZones,
    d50: float,
    max_ratio: float | None,
    width: float = 1.0,
    max_fraction: float = 0.5,
) -> GradedZones:
    """Split every factor step larger than `max_ratio` into steps of equal ratio <= `max_ratio`.

    At an interface where the factor changes by f_coarse / f_fine = R > max_ratio, m = ceil(ln R /
    ln max_ratio) steps of ratio q = R^(1/m) are made with m - 1 transition sub-zones on the COARSE side
    (the fine zone keeps its factor up to the interface): factors f_fine q^j, j = 1 .. m - 1, counted from
    the interface, each `width` x its own scaled D50 (`d50` x factor) thick. Where the band would take
    more than `max_fraction` of the coarse zone's thickness, its widths are scaled down to fit.

    Why: a sharp step of the grain size is a stratified packing; the fine grains fill the coarse grains'
    wall-layer voids and the coarse grains' first layer against them stays ordered, so the transition
    layer packs denser than either side, the more so the larger the step (measured in vcc's chamber
    specimens after consolidation at n0 = 0.375: one mean diameter outside a x2 step 0.336-0.340, a x1.29
    step 0.372; tests/chamber/test_dense_target.py). Steps of x1.26 keep it within the shells' noise.
    max_ratio None (or >= every step): the zones as they are (parent = identity).
    d50 [m]: the unscaled GSD's D50; width, max_fraction [-].
    """
    d = _finite(d50, "d50")
    if not d > 0.0:
        raise ValueError(f"d50 = {d50!r}: must be > 0 [m]")
    w = _finite(width, "width")
    if not w > 0.0:
        raise ValueError(f"width = {width!r}: must be > 0 [-]")
    mf = _finite(max_fraction, "max_fraction")
    if not 0.0 < mf <= 1.0:
        raise ValueError(f"max_fraction = {max_fraction!r}: must lie in (0, 1]")
    if max_ratio is not None:
        q_max = _finite(max_ratio, "max_ratio")
        if not q_max > 1.0:
            raise ValueError(f"max_ratio = {max_ratio!r}: must be > 1 (or None: no grading)")
    zs = zones.zones
    inner = zones.inner_radii
    # per zone: the (outer radius [m], factor) of its transition sub-zones next to its inner interface
    # (``low``) and next to its outer one (``high``, then its own part ends at ``own_outer``)
    low = [[] for _ in zs]
    high = [[] for _ in zs]
    own_outer = [z.outer_radius for z in zs]
    for k in range(len(zs) - 1):
        fa, fb = zs[k].factor, zs[k + 1].factor
        ratio = max(fa, fb) / min(fa, fb)
        if max_ratio is None or ratio <= q_max * (1.0 + 1e-9):
            continue
        m = int(math.ceil(math.log(ratio) / math.log(q_max) - 1e-9))
        q = ratio ** (1.0 / m)
        f_fine = min(fa, fb)
        factors = [f_fine * q**j for j in range(1, m)]     # from the interface into the coarse zone
        widths = np.array([w * d * f for f in factors])
        coarse = k + 1 if fb > fa else k
        thick = zs[coarse].outer_radius - inner[coarse]
        if widths.sum() > mf * thick:
            widths *= mf * thick / widths.sum()
        cum = np.cumsum(widths)
        R = zs[k].outer_radius
        if coarse == k + 1:
            low[coarse] = [(float(R + c), f) for c, f in zip(cum, factors)]
        else:
            # inside the (coarse) inner zone, ending at the interface, the finest outermost
            outs = R - np.concatenate(([0.0], cum[:-1]))
            high[coarse] = sorted((float(o), f) for o, f in zip(outs, factors))
            own_outer[coarse] = float(R - cum[-1])
    out, parent = [], []
    for k, z in enumerate(zs):
        for r, f in low[k] + [(own_outer[k], z.factor)] + high[k]:
            out.append(ScaleZone(r, f))
            parent.append(k)
    return GradedZones(MultiScaleZones(tuple(out), zones.centre), tuple(parent))


# --- porosity measurement -----------------------------------------------------------------
# Volume of a sphere inside the cylinder r < R and a z slab: slice the sphere in z; each
# slice is a disc whose overlap with the circle r < R is the analytic lens area, so only a
# 1-D integral is left. With z - zc = a sin(theta) the integrand is smooth except where the
# disc becomes tangent to the circle (s = |R - rho| and s = R + rho); splitting theta there
# leaves only mild (s - s0)^(3/2) end behaviour, so 12 Gauss-Legendre nodes per piece give
# ~1e-6 relative error (checked against 200 nodes and the on-axis closed form).
_GL_NODES = 12


def _lens_area(d, r1, r2):
    """Area [m^2] of the overlap of circles of radii r1, r2 with centres `d` apart."""
    d, r1, r2 = np.broadcast_arrays(
        np.asarray(d, float), np.asarray(r1, float), np.asarray(r2, float)
    )
    out = np.zeros(d.shape)
    inside = d <= np.abs(r1 - r2)
    out[inside] = math.pi * np.minimum(r1, r2)[inside] ** 2
    lens = (~inside) & (d < r1 + r2)
    if np.any(lens):
        dd, a, b = d[lens], r1[lens], r2[lens]
        c1 = np.clip((dd * dd + a * a - b * b) / (2.0 * dd * a), -1.0, 1.0)
        c2 = np.clip((dd * dd + b * b - a * a) / (2.0 * dd * b), -1.0, 1.0)
        k = (-dd + a + b) * (dd + a - b) * (dd - a + b) * (dd + a + b)
        out[lens] = a * a * np.arccos(c1) + b * b * np.arccos(c2) - 0.5 * np.sqrt(
            np.maximum(k, 0.0)
        )
    return out


def _slab_volume(a, t0, t1):
    """Volume [m^3] of a sphere of radius a between heights t0 < t1 from its centre."""
    t0 = np.clip(t0, -a, a)
    t1 = np.clip(t1, -a, a)
    f = lambda t: math.pi * (a * a * t - t**3 / 3.0)  # noqa: E731
    return np.maximum(f(t1) - f(t0), 0.0)


def sphere_volume_in_cylinder(rho, a, R, t0, t1) -> np.ndarray:
    """Volume [m^3] of spheres inside the cylinder r < R and the slab t0 < z - zc < t1.

    rho: array  # [m] cylindrical distance of each sphere centre from the axis
    a: array    # [m] sphere radius
    R: float    # [m] cylinder radius
    t0, t1: arrays  # [m] slab limits relative to each sphere centre
    Exact for spheres wholly inside/outside the cylinder; Gauss-Legendre on analytic
    pieces (relative error < ~1e-5) for those crossing its surface.
    """
    rho, a, t0, t1 = (np.asarray(v, dtype=np.float64) for v in (rho, a, t0, t1))
    rho, a, t0, t1 = np.broadcast_arrays(rho, a, t0, t1)
    R = float(R)
    vol = np.zeros(rho.shape)
    full = rho + a <= R
    vol[full] = _slab_volume(a[full], t0[full], t1[full])
    cut = (~full) & (rho - a < R) & (R > 0.0)
    if not np.any(cut):
        return vol
    p, s, u0, u1 = rho[cut], a[cut], t0[cut], t1[cut]
    th0 = np.arcsin(np.clip(u0 / s, -1.0, 1.0))
    th1 = np.arcsin(np.clip(u1 / s, -1.0, 1.0))
    th1 = np.maximum(th1, th0)
    # tangency angles: s cos(theta) = |R - rho| and = R + rho
    k1 = np.arccos(np.clip(np.abs(R - p) / s, 0.0, 1.0))
    k2 = np.arccos(np.clip((R + p) / s, 0.0, 1.0))
    br = np.stack([th0, -k1, k1, -k2, k2, th1], axis=1)
    br = np.sort(np.clip(br, th0[:, None], th1[:, None]), axis=1)
    lo, hi = br[:, :-1], br[:, 1:]  # 5 sub-intervals per sphere
    x, w = np.polynomial.legendre.leggauss(_GL_NODES)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    th = mid[..., None] + half[..., None] * x  # (m, 5, q)
    disc = s[:, None, None] * np.cos(th)  # slice radius
    area = _lens_area(p[:, None, None], disc, R)
    integrand = area * disc  # dz = s cos(theta) dtheta = disc dtheta
    vol[cut] = np.sum(integrand * w * half[..., None], axis=(1, 2))
    return vol


@dataclass(frozen=True)
class InterfaceProfile:
    """Porosity in thin cylindrical shells straddling the interface at `radius`."""

    interface: int  # between zone `interface` and `interface + 1`
    radius: float  # [m]
    edges: np.ndarray  # [m] shell edge radii, increasing
    centres: np.ndarray  # [m] shell mid radii
    porosity: np.ndarray  # [-] per shell


@dataclass(frozen=True)
class ZonePorosity:
    """Result of porosity_by_zone."""

    porosity: np.ndarray  # [-] per zone
    solid_volume: np.ndarray  # [m^3] per zone (sphere parts inside it)
    volume: np.ndarray  # [m^3] per zone (annulus x z range)
    interfaces: tuple[InterfaceProfile, ...]


def porosity_by_zone(
    x,
    radius,
    zones: MultiScaleZones,
    z_range: tuple[float, float],
    n_shells: int = 2,
    shell_width: float | None = None,
) -> ZonePorosity:
    """Porosity per zone and in shells either side of each interface.

    x: (N, 3) array       # [m] sphere centres
    radius: (N,) array    # [m] sphere radii
    z_range: (z0, z1)     # [m] height window; sphere parts outside it are ignored
    n_shells: int         # shells on EACH side of every interface
    shell_width: float    # [m] default: mean diameter of the particles whose centres lie
                          #     in the two zones next to the interface
    Solid volume per region counts only the part of each sphere inside it (exact in z,
    quadrature across cylinder walls; see sphere_volume_in_cylinder).
    """
    xa = np.asarray(x, dtype=np.float64)
    ra = np.asarray(radius, dtype=np.float64)
    if xa.ndim != 2 or xa.shape[1] != 3:
        raise ValueError(f"x: got shape {xa.shape}; need (N, 3) positions [m]")
    if ra.shape != (xa.shape[0],):
        raise ValueError(f"radius: got shape {ra.shape}; need ({xa.shape[0]},) radii [m]")
    if np.any(~(ra > 0.0)):
        raise ValueError("radius: all radii must be > 0 [m]")
    z0, z1 = (float(v) for v in z_range)
    if not z1 > z0:
        raise ValueError(f"z_range = {z_range!r}: need z0 < z1 [m]")
    if isinstance(n_shells, bool) or int(n_shells) != n_shells or n_shells < 0:
        raise ValueError(f"n_shells = {n_shells!r}: must be an integer >= 0")
    if shell_width is not None and not (math.isfinite(shell_width) and shell_width > 0.0):
        raise ValueError(f"shell_width = {shell_width!r}: must be > 0 [m]")

    rho = zones.radial_distance(xa)
    zc = xa[:, 2]
    # only spheres touching the window matter
    keep = (zc + ra > z0) & (zc - ra < z1)
    rho, ra, zc = rho[keep], ra[keep], zc[keep]
    t0, t1 = z0 - zc, z1 - zc
    height = z1 - z0
    cache: dict[float, float] = {}

    def solid_inside(R: float) -> float:
        if R not in cache:
            cache[R] = float(np.sum(sphere_volume_in_cylinder(rho, ra, R, t0, t1)))
        return cache[R]

    outer = zones.outer_radii
    inner = zones.inner_radii
    solid = np.array([solid_inside(ro) - solid_inside(ri) for ri, ro in zip(inner, outer)])
    vol = math.pi * (outer**2 - inner**2) * height
    por = 1.0 - solid / vol

    profiles = []
    if n_shells > 0:
        tag = zones.zone_of(rho, clip=True)
        for k in range(zones.n_zones - 1):
            Ri = outer[k]
            w = shell_width
            if w is None:
                near = (tag == k) | (tag == k + 1)
                w = 2.0 * float(ra[near].mean()) if np.any(near) else 2.0 * float(ra.mean())
            edges = Ri + w * np.arange(-n_shells, n_shells + 1, dtype=np.float64)
            edges = np.clip(edges, 0.0, outer[-1])
            edges = np.unique(edges)
            sol = np.array([solid_inside(float(e)) for e in edges])
            shell_vol = math.pi * np.diff(edges**2) * height
            profiles.append(
                InterfaceProfile(
                    interface=k,
                    radius=float(Ri),
                    edges=edges,
                    centres=0.5 * (edges[1:] + edges[:-1]),
                    porosity=1.0 - np.diff(sol) / shell_vol,
                )
            )
    return ZonePorosity(porosity=por, solid_volume=solid, volume=vol, interfaces=tuple(profiles))
