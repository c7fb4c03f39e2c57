"""The last state of a failed run as HDF5 (the owned particles, every restart field of vcc.engine.state, units as
attributes)."""
from __future__ import annotations

import json
import os

import h5py
import numpy as np

from vcc.engine.state import RESTART, units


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
        for name, unit in units(RESTART).items():   # everything a restart would need, to look at
            d = g.create_dataset(name, data=np.asarray(getattr(s, name)[:n]))
            d.attrs["unit"] = unit
    return path
