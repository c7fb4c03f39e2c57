"""HDF5 state files: the last state of a failed run, checkpoints and results (units as attributes)."""
from __future__ import annotations

import json
import os

import h5py
import numpy as np

UNITS = {"x": "m", "v": "m/s", "w": "rad/s", "radius": "m", "mass": "kg", "inertia": "kg m^2", "mu_r": "1",
         "psi": "1", "zone": "1", "gid": "1"}


def write_state(path: str, sim, reason: str = "") -> str:
    """Write the owned particles of rank r to ``path`` (``.rank{r}`` appended in parallel) and return it."""
    if sim.domain.size > 1:
        root, ext = os.path.splitext(path)
        path = f"{root}.rank{sim.domain.rank}{ext}"
    s = sim.state
    n = s.n_local
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "vcc-state"
        f.attrs["step"] = sim.step_count
        f.attrs["time"] = sim.time
        f.attrs["time_unit"] = "s"
        f.attrs["reason"] = reason
        f.attrs["settings"] = json.dumps({k: getattr(sim.settings, k) for k in sim.settings.__dataclass_fields__},
                                         default=str)
        g = f.create_group("particles")
        for name, unit in UNITS.items():
            d = g.create_dataset(name, data=np.asarray(getattr(s, name)[:n]))
            d.attrs["unit"] = unit
    return path
