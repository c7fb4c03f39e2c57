"""The seeds' rotation series: one triaxial test per rotation preset on one prepared sample, its table and plot."""
from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np

from vcc.analysis.shape import ROTATION_PRESETS
from vcc.element.run import run_triaxial
from vcc.element.sample import prepare
from vcc.element.spec import SERIES, TriaxialSpec

__all__ = ["run_series", "series_table", "plot_series"]


def run_series(spec: TriaxialSpec, presets=SERIES, domain=None, progress=None) -> dict:
    """One test per rotation preset on the same prepared sample: {preset name: TriaxialResult}.

    'fixed' inhibits rotations (RunSettings(rotation='fixed')); the single/variable series use rolling
    resistance with per-grain mu_r (constant, or a psi^b from the preset's sphericity distribution). mu_r of
    ``spec`` is ignored (each preset sets its own).
    """
    bad = [p for p in presets if p not in ROTATION_PRESETS]
    if bad or not presets:
        raise ValueError(f"run_series presets = {tuple(presets)!r} is not allowed: a non-empty tuple of "
                         f"{list(ROTATION_PRESETS)}")
    prep = prepare(spec, domain, progress)
    out = {}
    for name in presets:
        out[name] = run_triaxial(replace(spec, rotation_preset=name, mu_r=None), domain, progress, prepared=prep)
    return out


def series_table(results: dict) -> str:
    """A text table of the series: peak q/p, max dilation, band fraction and rotations, I."""
    lines = [f"{'case':14s} {'peak q/p':>8s} {'max dil.':>8s} {'band':>6s} {'rot in':>8s} {'rot out':>8s} "
             f"{'I':>9s}",
             f"{'':14s} {'[-]':>8s} {'[-]':>8s} {'[%]':>6s} {'[deg]':>8s} {'[deg]':>8s} {'[-]':>9s}"]
    for name, r in results.items():
        lines.append(f"{name:14s} {r.peak_stress_ratio:8.3f} {r.max_dilation:8.4f} {100 * r.band_fraction:6.1f} "
                     f"{math.degrees(r.mean_rotation_band):8.2f} {math.degrees(r.mean_rotation_outside):8.2f} "
                     f"{r.inertial_number:9.2e}")
    return "\n".join(lines)


def plot_series(results: dict, path_png) -> str:
    """q/p, eps_v and the mean rotation in the band against eps_a for every case, and the peak q/p (PNG)."""
    # matplotlib only when a plot is asked for (an optional, heavy dependency)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(12.0, 8.0), dpi=100)
    FigureCanvasAgg(fig)
    ax = fig.subplots(2, 2)
    names = list(results)
    for name, r in results.items():
        ea = 100 * r.axial_strain
        ax[0, 0].plot(ea, r.stress_ratio, label=name)
        ax[0, 1].plot(ea, 100 * r.volumetric_strain, label=name)
        ax[1, 0].plot(ea, np.degrees(r.rotation_band), label=name)
    ax[0, 0].set_ylabel("q/p [-]")
    ax[0, 1].set_ylabel(r"$\varepsilon_v$ [%] (compression > 0)")
    ax[1, 0].set_ylabel("mean rotation in the band [deg]")
    for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
        a.set_xlabel(r"$\varepsilon_a$ [%]")
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    xs = np.arange(len(names))
    ax[1, 1].bar(xs - 0.2, [results[k].peak_stress_ratio for k in names], 0.4, label="peak q/p [-]")
    ax[1, 1].bar(xs + 0.2, [100 * results[k].max_dilation for k in names], 0.4, label="max dilation [%]")
    ax[1, 1].set_xticks(xs, names, rotation=30, fontsize=8)
    ax[1, 1].legend(fontsize=8)
    first = next(iter(results.values()))
    fig.suptitle(f"rotation series: {first.spec.n_particles} grains, p0 = {first.spec.confining_stress / 1e3:g} kPa, "
                 f"mu = {first.spec.friction:g}, n0 = {first.initial_porosity:.3f}")
    fig.tight_layout()
    path_png = os.fspath(path_png)
    fig.savefig(path_png)
    return path_png
