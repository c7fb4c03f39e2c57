"""What the rigid-box and the periodic-cell triaxial tests share: the grading, the lattice the grains start on,
the contact model of each stage, the prepared sample (:class:`Prepared`), the rolling friction of the rotation
cases, and the sum over ranks of the per-grain rotation increments."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from scaling import ticino_ts4
from vcc.analysis.shape import MU_R_SINGLE_HIGH, MU_R_SINGLE_LOW, RollingFrictionLaw, expected_mu_r, rotation_preset
from vcc.engine.contact import ContactModel, LinearSpring, RollingResistance
from vcc.element.spec import TriaxialSpec
from vcc.lab.measure import max_overlap_ratio

__all__ = ["Prepared", "mass_median_diameter"]


def _diameters(spec: TriaxialSpec, rng) -> np.ndarray:
    if spec.gsd is None:
        return rng.uniform(spec.d_min, spec.d_max, spec.n_particles)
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


def _contact(spec: TriaxialSpec, friction: float, rolling: bool) -> ContactModel:
    return ContactModel(LinearSpring(E_mod=spec.E_mod, k_ratio=spec.k_ratio), friction=friction,
                        rolling=RollingResistance(kr_factor=spec.kr_factor) if rolling else None)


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


# the single-value series are the mean mu_r of these sphericity presets (vcc.analysis.shape): used when a, b differ
# from the default law
_SINGLE_SOURCE = {"single_low": ("caicos", MU_R_SINGLE_LOW), "single_high": ("hostun", MU_R_SINGLE_HIGH)}
_DEFAULT_LAW = RollingFrictionLaw()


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


def _sum_ranks(domain, a: np.ndarray) -> np.ndarray:
    if domain.size == 1:
        return a.copy()
    return np.sum(domain.allgather(a), axis=0)


def expand_radii(sim, radii: np.ndarray, shrink: float) -> None:
    """Grow the grains of ``sim`` (put in at ``radii`` [m] x ``shrink``) back to ``radii``: radius expansion as
    vcc.chamber.specimen.generate does it, fast while apart, by small steps once overlaps grow (at most 0.5 % of
    a radius), then the exact final radii (by global id: radii[gid - 1])."""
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
    sim.scale_radii(radii[s.gid[:n] - 1] / s.radius[:n])


def sample_grains(spec: TriaxialSpec):
    """What both preparations (rigid box, periodic cell) start from, drawn from ``spec.seed``: diameters d [m],
    radii [m], the mass-median diameter d50 [m], the shrunk lattice (x [m], shrink [-], lo, hi [m]), the
    preparation contact model (prep_friction, no rolling), the time step dt [s] = dt_safety x its critical step
    on the lightest grain, and the skin [m] (0.2 x the smallest radius)."""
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
    return d, radii, d50, (x, shrink, lo, hi), model, dt, 0.2 * r_min
