"""Input particles: plain arrays, validated before any work starts."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _bad(field, index, value, allowed):
    return ValueError(f"Particles.{field}[{index}] = {value!r} is not allowed: {allowed}")


@dataclass(frozen=True)
class Particles:
    """Spheres to simulate. Scalars broadcast to every particle."""

    x: np.ndarray                     # positions [m], (N, 3)
    radius: np.ndarray                # [m], (N,)
    density: np.ndarray | float       # [kg/m^3]
    v: np.ndarray | None = None       # velocities [m/s], (N, 3)
    w: np.ndarray | None = None       # angular velocities [rad/s], (N, 3)
    mu_r: np.ndarray | float = 0.0    # rolling-friction coefficient [-]
    psi: np.ndarray | float = 1.0     # true sphericity in (0, 1] [-]
    zone: np.ndarray | int = 0        # zone tag [-]
    gid: np.ndarray | None = None     # global ids [-], unique; default 1..N

    def __post_init__(self):
        x = np.ascontiguousarray(self.x, float)
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(f"Particles.x has shape {x.shape} which is not allowed: (N, 3) positions [m]")
        n = len(x)
        object.__setattr__(self, "x", x)

        def per_particle(name, value, dtype, width=None):
            shape = (n,) if width is None else (n, width)
            a = np.broadcast_to(np.asarray(value, dtype), shape).copy() if value is not None else np.zeros(shape, dtype)
            object.__setattr__(self, name, a)
            return a

        r = per_particle("radius", self.radius, float)
        rho = per_particle("density", self.density, float)
        per_particle("v", self.v, float, 3)
        per_particle("w", self.w, float, 3)
        mur = per_particle("mu_r", self.mu_r, float)
        psi = per_particle("psi", self.psi, float)
        per_particle("zone", self.zone, np.int32)
        gid = per_particle("gid", np.arange(1, n + 1) if self.gid is None else self.gid, np.int64)
        for name, a in (("x", x), ("v", self.v), ("w", self.w)):
            bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
            if len(bad):
                raise _bad(name, bad[0], a[bad[0]], "finite numbers")
        for name, a, allowed, ok in (
            ("radius", r, "must be a finite radius > 0 [m]", np.isfinite(r) & (r > 0)),
            ("density", rho, "must be a finite density > 0 [kg/m^3]", np.isfinite(rho) & (rho > 0)),
            ("mu_r", mur, "rolling friction must be >= 0 (inf means no rolling)", (mur >= 0)),
            ("psi", psi, "sphericity must lie in (0, 1]", (psi > 0) & (psi <= 1)),
            ("gid", gid, "global ids must be >= 0 and < 2**31", (gid >= 0) & (gid < 2**31)),
        ):
            bad = np.flatnonzero(~ok)
            if len(bad):
                raise _bad(name, bad[0], a[bad[0]], allowed)
        if len(np.unique(gid)) != n:
            u, c = np.unique(gid, return_counts=True)
            raise ValueError(f"Particles.gid = {u[c > 1][0]} is not allowed: global ids must be unique")

    def __len__(self):
        return len(self.x)
