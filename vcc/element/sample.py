"""The triaxial sample: grains on a lattice in a box of six plane walls, grown to size and compressed isotropically
to p0 by six stress servos (:func:`prepare`, step 1 of :mod:`vcc.element.run`); and the box's strains and stresses."""
from __future__ import annotations

import math
import time

import numpy as np

from vcc.engine.neighbor import pair_keys
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.engine.walls import PlaneWall
from vcc.lab.measure import unbalanced_ratio
from vcc.lab.servo import StressServo
from vcc.element.grains import (Prepared, _contact, _diameters, _lattice, _rolling_friction, _sum_ranks,  # noqa: F401
                                 expand_radii, sample_grains,
                                 mass_median_diameter)
from vcc.element.periodic import prepare_periodic
from vcc.element.spec import TriaxialSpec

__all__ = ["Prepared", "prepare", "box_strains", "wall_stresses", "principal_stresses", "mass_median_diameter",
           "WALL_NAMES"]

WALL_NAMES = ("x-", "x+", "y-", "y+", "bottom", "top")


# =========================================================================================================
# the box: strains and stresses
# =========================================================================================================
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
# the sample
# =========================================================================================================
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


def _attach_servos(walls, names, target: float, max_speed: float, gain: float, integral: float = 0.0) -> dict:
    """A lab stress servo (PFC gain ``gain``, integral action ``integral`` per step) on each wall of ``names``."""
    out = {}
    for wall in walls:
        if wall.name in names:
            wall.controller = StressServo(target, area_fn=_area_fn(walls, wall.name), gain_factor=gain,
                                          max_speed=max_speed, approach_speed=max_speed, tolerance=0.01,
                                          integral=integral)
            wall.normal_speed = 0.0
            out[wall.name] = wall.controller
    return out


_CACHE: dict = {}
_CACHE_SIZE = 8


def prepare(spec: TriaxialSpec, domain=None, progress=None, use_cache: bool = True) -> Prepared:
    """Make the sample and compress it isotropically to p0 (module docstring, step 1); cached by
    :meth:`TriaxialSpec.prep_key` (the shear parameters do not matter)."""
    key = spec.prep_key()
    if use_cache and (domain is None or domain.size == 1) and key in _CACHE:
        return _CACHE[key]
    if spec.boundary == "periodic":
        prep = prepare_periodic(spec, domain, progress)
        if use_cache and (domain is None or domain.size == 1):
            _remember(key, prep)
        return prep
    t0 = time.perf_counter()
    d, radii, d50, (x, shrink, lo, hi), model, dt, skin = sample_grains(spec)
    settings = RunSettings(dt=dt, rotation="free", local_damping=spec.local_damping, skin=skin,
                           density_scale=spec.density_scale)
    walls = _box_walls(lo, hi, spec.wall_friction)
    sim = Simulation(Particles(x=x, radius=radii * shrink, density=spec.density), model, settings, walls=walls,
                     domain=domain, verbose=False, failure_path=None)
    expand_radii(sim, radii, shrink)
    s = sim.state
    # isotropic compression by six servos with the preparation friction
    max_speed = 1e-4 * d50 / dt                                # 1e-4 d50 per step [m/s]
    servos = _attach_servos(walls, WALL_NAMES, spec.confining_stress, max_speed, spec.servo_gain)
    steps, ok, check = 0, 0, 500
    while ok < 3:
        sim.run(check)
        steps += check
        errors = [c.error() for c in servos.values()]
        on = all(e is not None and abs(e) <= spec.stress_tolerance for e in errors)
        ok = ok + 1 if (on and unbalanced_ratio(sim) <= spec.unbalanced_limit) else 0
        if progress:
            progress("prepare", steps, spec.max_prep_steps)
        if steps >= spec.max_prep_steps:
            err = {k: round(c.error(), 4) if c.error() is not None else None for k, c in servos.items()}
            raise RuntimeError(f"triaxial sample: not at p0 = {spec.confining_stress} Pa after {steps} steps "
                               f"(wall errors {err}, unbalanced ratio {unbalanced_ratio(sim):.2e}); raise "
                               "TriaxialSpec.max_prep_steps or stress_tolerance / unbalanced_limit")
    lo, hi = _box_corners(walls)
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * s.radius[: s.n_local] ** 3)
    keys = pair_keys(sim.pair_p, sim.pair_q, sim.n_pairs, s.gid, sim.copy_index(), sim.order)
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
        _remember(key, prep)
    return prep


def _remember(key, prep) -> None:
    while len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = prep
