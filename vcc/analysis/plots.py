"""Figures of a cone penetration run: qc / fs profiles, stress maps around the cone, specimen slices, series.

matplotlib through its Agg canvas only (the global backend is never touched, so this works headless and
inside other programs). Every function writes a PNG and returns the matplotlib Figure (tests read its line
data). Inputs in SI units; axes show MPa / kPa / mm where that reads better, and say so.
"""
from __future__ import annotations

import math
import os

import numpy as np

from cone.measure import friction_ratio, moving_average

from vcc.io.vtk import pyvista_module
from vcc.units import FIELD_UNITS as UNITS

MPA = 1e6   # [Pa]
KPA = 1e3   # [Pa]


def _figure(width: float, height: float, dpi: int = 110):
    # matplotlib on first use: a heavy optional dependency (the [viz] extra)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path) -> None:
    path = os.fspath(path)
    if not path.lower().endswith(".png"):
        raise ValueError(f"path = {path!r} is not allowed: a .png file name")
    fig.savefig(path)


def _vector(name, a, n=None):
    a = np.asarray(a, float)
    if a.ndim != 1 or (n is not None and len(a) != n):
        raise ValueError(f"{name} has shape {a.shape}, which is not allowed: a 1-D array"
                         + (f" of length {n}" if n is not None else ""))
    return a


def _correlations(correlation) -> list:
    """[(label, value or (lo, hi)) ...] [Pa] from a float, a (lo, hi) pair or a dict of those."""
    if correlation is None:
        return []
    items = correlation.items() if isinstance(correlation, dict) else [("correlation", correlation)]
    out = []
    for label, v in items:
        if np.ndim(v) == 0:
            v = float(v)
            ok = math.isfinite(v) and v > 0
        else:
            v = tuple(float(c) for c in v)
            ok = len(v) == 2 and all(math.isfinite(c) and c > 0 for c in v) and v[0] <= v[1]
        if not ok:
            raise ValueError(f"correlation[{label!r}] = {v!r} is not allowed: a cone resistance > 0 [Pa] or a "
                             "(low, high) band [Pa]")
        out.append((str(label), v))
    return out


def plot_profile(path, depth, qc, fs=None, steady=None, correlation=None, title: str | None = None,
                 window: float | None = None):
    """Tip resistance qc (and sleeve friction fs and friction ratio Rf = 100 fs/qc) against depth.

    depth: (n,) penetration depth of the cone tip [m], positive down (drawn downwards);
    qc, fs: (n,) [Pa] (fs None: qc only); window: moving-average depth window [m] (default 1/20 of the
    depth range); steady: a cone.SteadyState (band depth_from..depth_to, its mean +- std drawn on qc) or a
    (depth_from, depth_to) pair [m]; correlation: the expected qc [Pa] (e.g. vcc.analysis.ticino.expected_chamber_qc),
    a (low, high) band [Pa], or a dict label -> either, drawn as vertical lines / bands on the qc panel
    (line gid "correlation:<label>", x data in MPa).
    """
    depth = _vector("depth", depth)
    qc = _vector("qc", qc, len(depth))
    fs = None if fs is None else _vector("fs", fs, len(depth))
    order = np.argsort(depth, kind="stable")
    depth, qc = depth[order], qc[order]
    fs = None if fs is None else fs[order]
    span = float(depth[-1] - depth[0]) if len(depth) > 1 else 0.0
    if window is None:
        window = span / 20.0 if span > 0 else 1.0
    if not (isinstance(window, (int, float)) and window > 0):
        raise ValueError(f"window = {window!r} is not allowed: a depth window > 0 [m]")
    band = None
    if steady is not None:
        band = (float(steady.depth_from), float(steady.depth_to)) if hasattr(steady, "depth_from") \
            else tuple(float(v) for v in steady)
        if len(band) != 2 or not band[0] <= band[1]:
            raise ValueError(f"steady = {steady!r} is not allowed: a cone.SteadyState or (depth_from, depth_to) [m]")
    corr = _correlations(correlation)

    n_panels = 1 if fs is None else 3
    fig = _figure(3.2 * n_panels + 0.8, 6.0)
    axes = fig.subplots(1, n_panels, sharey=True, squeeze=False)[0]
    panels = [(axes[0], qc / MPA, "qc [MPa]", "tab:blue")]
    if fs is not None:
        panels.append((axes[1], fs / KPA, "fs [kPa]", "tab:green"))
        panels.append((axes[2], friction_ratio(fs, qc), "Rf = 100 fs/qc [%]", "tab:purple"))
    for ax, values, label, colour in panels:
        ax.plot(values, depth, color=colour, lw=0.6, alpha=0.45, gid="raw")
        good = np.isfinite(values)
        if good.sum() > 1:
            ax.plot(moving_average(depth[good], values[good], window), depth[good], color=colour, lw=1.8,
                    gid="moving_average", label=f"moving average ({window * 1e3:.3g} mm)")
        if band is not None:
            ax.axhspan(band[0], band[1], color="0.85", zorder=0, gid="steady_band")
        ax.set_xlabel(label)
        ax.grid(alpha=0.3)
    ax = axes[0]
    if band is not None and hasattr(steady, "mean"):
        m, s = steady.mean / MPA, steady.std / MPA
        ax.plot([m, m], band, color="k", lw=1.5, gid="steady_mean", label=f"steady qc {m:.3g} MPa")
        ax.fill_betweenx(band, m - s, m + s, color="k", alpha=0.12, lw=0)
    colours = ["tab:red", "tab:orange", "tab:brown", "tab:pink", "tab:olive"]
    for k, (label, v) in enumerate(corr):
        c = colours[k % len(colours)]
        if isinstance(v, tuple):
            ax.axvspan(v[0] / MPA, v[1] / MPA, color=c, alpha=0.2, gid=f"correlation:{label}",
                       label=f"{label} {v[0] / MPA:.3g}-{v[1] / MPA:.3g} MPa")
        else:
            ax.axvline(v / MPA, color=c, ls="--", lw=1.5, gid=f"correlation:{label}",
                       label=f"{label} {v / MPA:.3g} MPa")
    axes[0].set_ylabel("depth of the cone tip [m]")
    axes[0].invert_yaxis()
    axes[0].legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_profile_groups(path, groups: dict, title: str | None = None):
    """The qc and fs profiles of several runs, one row of axes (qc, fs) per group.

    groups: {group label: [(run label, depth [m], qc [Pa], fs [Pa]), ...]}; depth positive down (drawn
    downwards). One line per run (gid "qc:<run>" / "fs:<run>", x data in MPa / kPa)."""
    if not groups:
        raise ValueError("groups = {} is not allowed: at least one group of runs")
    fig = _figure(9.0, 3.6 * len(groups) + 0.6)
    axes = fig.subplots(len(groups), 2, squeeze=False, sharey="row")
    for (label, runs), (aq, af) in zip(groups.items(), axes):
        for name, depth, qc, fs in runs:
            depth = _vector("depth", depth)
            aq.plot(_vector("qc", qc, len(depth)) / MPA, depth, lw=1.0, gid=f"qc:{name}", label=name)
            af.plot(_vector("fs", fs, len(depth)) / KPA, depth, lw=1.0, gid=f"fs:{name}", label=name)
        for ax, xl in ((aq, "qc [MPa]"), (af, "fs [kPa]")):
            ax.set_xlabel(xl)
            ax.grid(alpha=0.3)
        aq.invert_yaxis()          # shared with fs: once per row
        aq.set_ylabel(f"{label}: tip depth [m]")
        aq.legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_case_values(path, labels, values, errors=None, bands=None, marks=None, title: str | None = None,
                     xlabel: str = "steady qc [MPa]", scale: float = MPA, marks_label: str = "correlation"):
    """One value per case with its error bar, beside the case's reference band where it has one.

    labels: case names; values, errors: [Pa] (NaN: not run yet, drawn as nothing); bands: per case a
    (low, high) pair [Pa] or (NaN, NaN) for none, drawn as a shaded bar (gid "band:<case>"); marks: per case
    one more value [Pa] drawn as a cross (e.g. the Ticino correlation; NaN: none)."""
    n = len(labels)
    values = _vector("values", values, n)
    errors = np.zeros(n) if errors is None else np.nan_to_num(_vector("errors", errors, n))
    fig = _figure(7.0, 0.45 * n + 1.6)
    ax = fig.subplots()
    y = np.arange(n)
    first = True
    finite = [float(v) for v in values if math.isfinite(v)] + [float(b) for bd in (bands or []) for b in bd
                                                               if math.isfinite(float(b))]
    reach = 1.3 * max(finite) if finite else 1.0      # where a one-sided band is drawn to
    for k, band in enumerate(bands or []):
        lo, hi = (float(b) for b in band)
        if not (math.isfinite(lo) or math.isfinite(hi)):
            continue
        one_sided = not (math.isfinite(lo) and math.isfinite(hi))
        lo, hi = (lo if math.isfinite(lo) else 0.0), (hi if math.isfinite(hi) else reach)
        ax.fill_betweenx([k - 0.35, k + 0.35], lo / scale, hi / scale, color="tab:orange", alpha=0.35, lw=0,
                         hatch="//" if one_sided else None, gid=f"band:{labels[k]}",
                         label="reference band (hatched: one-sided)" if first else None)
        first = False
    if marks is not None:
        m = _vector("marks", marks, n)
        ok = np.isfinite(m)
        if ok.any():
            ax.plot(m[ok] / scale, y[ok], "x", color="tab:red", gid="marks", label=marks_label)
    ok = np.isfinite(values)
    ax.errorbar(values[ok] / scale, y[ok], xerr=errors[ok] / scale, fmt="o", color="tab:blue", capsize=3,
                gid="values", label="vcc (steady mean +- standard error)")
    ax.set_yticks(y)
    ax.set_yticklabels(labels, fontsize=8)
    ax.invert_yaxis()
    ax.set_xlabel(xlabel)
    ax.grid(alpha=0.3, axis="x")
    ax.legend(fontsize=7, loc="best")
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_stress_maps(path, r_edges, z_edges, fields: dict, cone=None, extra=(), title: str | None = None,
                     cmap: str = "viridis"):
    """Maps in the (r, z) plane of sigma_zz and sigma_rr [kPa] (compression positive) and of the ``extra``
    fields named (e.g. "porosity", "coordination", "sigma_tt"), with the cone outline.

    r_edges, z_edges: cell edges [m]; fields: (n_r, n_z) arrays as vcc.analysis.fields.axisymmetric_fields returns;
    cone: (apex_z [m], cone.Penetrometer) of the penetrometer (apex down; its outline from
    Penetrometer.outline), or None.
    """
    r_edges = _vector("r_edges", r_edges)
    z_edges = _vector("z_edges", z_edges)
    names = ["sigma_zz", "sigma_rr"] + [e for e in extra]
    for name in names:
        if name not in fields:
            raise ValueError(f"fields has no {name!r}: it holds {sorted(fields)}")
        if np.shape(fields[name]) != (len(r_edges) - 1, len(z_edges) - 1):
            raise ValueError(f"fields[{name!r}] has shape {np.shape(fields[name])}, which is not allowed: "
                             f"({len(r_edges) - 1}, {len(z_edges) - 1}) cells")
    fig = _figure(3.0 * len(names) + 1.0, 5.5)
    axes = fig.subplots(1, len(names), sharey=True, squeeze=False)[0]
    for ax, name in zip(axes, names):
        unit = UNITS.get(name, "-")
        scale, shown = (KPA, "kPa") if unit == "Pa" else (1.0, unit)
        data = np.asarray(fields[name], float) / scale
        mesh = ax.pcolormesh(r_edges, z_edges, np.ma.masked_invalid(data).T, cmap=cmap, shading="flat")
        fig.colorbar(mesh, ax=ax, label=f"{name} [{shown}]", shrink=0.85)
        if cone is not None:
            apex_z, pen = cone
            rr, zz = pen.outline(float(apex_z), float(z_edges[-1]))
            ax.fill(rr, zz, color="0.5", ec="k", lw=1.0, gid="cone")
        ax.set_xlabel("r [m]")
        ax.set_aspect("equal")
        # few r ticks: a narrow panel's last tick label ran into its colour bar (matplotlib on first use: a
        # heavy optional dependency)
        from matplotlib.ticker import MaxNLocator

        ax.xaxis.set_major_locator(MaxNLocator(3))
        ax.set_xlim(r_edges[0], r_edges[-1])
        ax.set_ylim(z_edges[0], z_edges[-1])
    axes[0].set_ylabel("z [m]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    return fig


def category_colours(n: int):
    """n distinct RGB colours (tab10, then tab20) for categorical values such as zones."""
    from matplotlib import colormaps  # here: a heavy optional dependency (the [viz] extra)

    cm = colormaps["tab10" if n <= 10 else "tab20"]
    return [tuple(float(c) for c in cm(k % cm.N)[:3]) for k in range(n)]


def plot_specimen_slice(path, x, radius, values=None, slice_width: float | None = None, axis_point=(0.0, 0.0),
                        cmap: str = "viridis", title: str | None = None, label: str = "", size=(6.0, 6.0),
                        categories: dict | None = None):
    """Meridian slice of the specimen: grains whose centre lies within slice_width [m] of the plane y = y0
    through the axis, drawn as their circles of intersection with that plane (true size), coloured by
    ``values`` (e.g. zone or mu_r; None: one colour).

    x: (N, 3) centres [m]; radius: (N,) [m]; slice_width: half-width of the slab [m] (default the largest
    radius); axis_point: (x0, y0) of the chamber axis [m]; categories: {value: legend text} for a categorical
    ``values`` (e.g. zones): one colour per category and a legend instead of a colour bar.
    """
    # matplotlib on first use: a heavy optional dependency (the [viz] extra)
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    x = np.asarray(x, float)
    radius = _vector("radius", radius)
    if x.ndim != 2 or x.shape != (len(radius), 3):
        raise ValueError(f"x has shape {x.shape}, which is not allowed: ({len(radius)}, 3) centres [m]")
    w = float(radius.max()) if slice_width is None else float(slice_width)
    if not w > 0:
        raise ValueError(f"slice_width = {slice_width!r} is not allowed: a half-width > 0 [m]")
    dy = x[:, 1] - float(axis_point[1])
    sel = np.flatnonzero((np.abs(dy) < w) & (np.abs(dy) < radius))
    cut = np.sqrt(radius[sel] ** 2 - dy[sel] ** 2)       # radius of the section by the plane
    fig = _figure(*size)
    ax = fig.subplots()
    patches = [Circle((x[i, 0] - float(axis_point[0]), x[i, 2]), c) for i, c in zip(sel, cut)]
    coll = PatchCollection(patches, cmap=cmap, lw=0, gid="grains")
    if values is not None and categories:
        from matplotlib.patches import Patch  # here: a heavy optional dependency (the [viz] extra)

        v = _vector("values", values, len(radius))
        keys = sorted(categories)
        colours = category_colours(len(keys))
        index = {k: i for i, k in enumerate(keys)}
        coll.set_facecolor([colours[index.get(val, 0)] for val in v[sel]])
        ax.legend(handles=[Patch(color=c, label=categories[k]) for k, c in zip(keys, colours)], fontsize=8,
                  loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=min(3, len(keys)), title=label or None)
    elif values is not None:
        v = _vector("values", values, len(radius))
        coll.set_array(v[sel])
        fig.colorbar(coll, ax=ax, label=label, shrink=0.8)
    else:
        coll.set_facecolor("tab:olive")
    ax.add_collection(coll)
    if len(sel):
        lo = (x[sel, 0] - float(axis_point[0]) - cut).min(), (x[sel, 2] - cut).min()
        hi = (x[sel, 0] - float(axis_point[0]) + cut).max(), (x[sel, 2] + cut).max()
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal")
    ax.set_xlabel("x - x_axis [m]")
    ax.set_ylabel("z [m]")
    ax.set_title(title or f"meridian slice |y| < {w * 1e3:.3g} mm ({len(sel)} grains)", fontsize=9)
    fig.tight_layout()
    _save(fig, path)
    return fig


def plot_series(path, t, columns: dict, title: str | None = None, xlabel: str = "t [s]"):
    """Time series, one panel each: columns maps a name to (values (n,), unit), e.g.
    {"top plate": (sigma_top, "Pa"), "kinetic energy": (ek, "J")}; t: (n,) [s] (or steps, with xlabel)."""
    t = _vector("t", t)
    if not columns:
        raise ValueError("columns = {} is not allowed: at least one series name -> (values, unit)")
    fig = _figure(7.0, 1.8 * len(columns) + 0.8)
    axes = fig.subplots(len(columns), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (name, spec) in zip(axes, columns.items()):
        if not (isinstance(spec, tuple) and len(spec) == 2):
            raise ValueError(f"columns[{name!r}] = {spec!r} is not allowed: a pair (values, unit)")
        values, unit = spec
        ax.plot(t, _vector(f"columns[{name!r}]", values, len(t)), lw=1.0, gid=name)
        ax.set_ylabel(f"{name} [{unit}]", fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel(xlabel)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    return fig


def _half(x, axis_point, cut):
    if cut == "half":
        return x[:, 1] - float(axis_point[1]) <= 0.0
    if cut in (None, "none"):
        return np.ones(len(x), bool)
    raise ValueError(f"cut = {cut!r} is not allowed: 'half' (grains with y <= y_axis) or 'none'")


def render_specimen_png(path, x, radius, colour_by=None, title: str | None = None, cmap: str = "viridis",
                        cut: str = "half", backend: str = "auto", window_size=(1000, 800), label: str = "",
                        axis_point=(0.0, 0.0), max_glyphs: int = 200_000, categories: dict | None = None) -> str:
    """A picture of the specimen coloured by ``colour_by`` (per grain, e.g. zone or mu_r), returns the
    backend that drew it: "pyvista" (an off-screen 3-D render of spheres, cut="half" keeping the grains
    behind the meridian plane y = y_axis so that its section shows) or, where rendering is unavailable or
    backend="matplotlib", "matplotlib" (a meridian slice, vcc.analysis.plots.plot_specimen_slice).

    x: (N, 3) [m]; radius: (N,) [m]; window_size: (width, height) [pixels]; more than max_glyphs grains are
    drawn as points instead of spheres. categories: {value: legend text} for a categorical ``colour_by`` (zones):
    one colour per category and a legend (a colour bar would read as a continuous quantity).
    """
    path = os.fspath(path)
    if not path.lower().endswith(".png"):
        raise ValueError(f"path = {path!r} is not allowed: a .png file name")
    if backend not in ("auto", "pyvista", "matplotlib"):
        raise ValueError(f"backend = {backend!r} is not allowed: 'auto', 'pyvista' or 'matplotlib'")
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    if x.shape != (len(radius), 3):
        raise ValueError(f"x has shape {x.shape}, which is not allowed: ({len(radius)}, 3) centres [m]")
    values = None if colour_by is None else np.asarray(colour_by, float)
    if values is not None and values.shape != radius.shape:
        raise ValueError(f"colour_by has shape {values.shape}, which is not allowed: {radius.shape}")
    keep = _half(x, axis_point, cut)
    if backend in ("auto", "pyvista"):
        try:
            _render_pyvista(path, x[keep], radius[keep], None if values is None else values[keep], title, cmap,
                            window_size, label, max_glyphs, categories)
            return "pyvista"
        except Exception:   # noqa: BLE001 - no OpenGL / no display: the matplotlib picture instead
            if backend == "pyvista":
                raise
    dpi = 110
    plot_specimen_slice(path, x, radius, values, axis_point=axis_point, cmap=cmap, title=title, label=label,
                        size=(window_size[0] / dpi, window_size[1] / dpi), categories=categories)
    return "matplotlib"


def _render_pyvista(path, x, radius, values, title, cmap, window_size, label, max_glyphs, categories=None):
    pv = pyvista_module()
    cloud = pv.PolyData(x)
    cloud.point_data["radius"] = radius
    scalars = None
    rgb = False
    legend = None
    if values is not None and categories:
        keys = sorted(categories)
        colours = category_colours(len(keys))
        index = {k: i for i, k in enumerate(keys)}
        cloud.point_data["colour"] = np.array([colours[index.get(v, 0)] for v in values], float)
        scalars, rgb = "colour", True
        legend = [[categories[k], c] for k, c in zip(keys, colours)]
    elif values is not None:
        cloud.point_data[label or "value"] = values
        scalars = label or "value"
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size))
    bar = dict(title=label or "value") if scalars is not None and not rgb else None
    try:
        if len(x) <= max_glyphs:
            sphere = pv.Sphere(radius=1.0, theta_resolution=10, phi_resolution=8)
            mesh = cloud.glyph(scale="radius", geom=sphere, orient=False)
            plotter.add_mesh(mesh, scalars=scalars, cmap=None if rgb else cmap, rgb=rgb,
                             show_scalar_bar=bar is not None, scalar_bar_args=bar)
        else:
            plotter.add_mesh(cloud, scalars=scalars, cmap=None if rgb else cmap, rgb=rgb, render_points_as_spheres=True,
                             point_size=3, show_scalar_bar=bar is not None, scalar_bar_args=bar)
        if legend:
            # one coloured line of text per category, bottom left, at a fixed font size: vtk's legend box
            # scales its text to the box and clips long entries
            plotter.add_text((label or "category") + ":", position=(12, 14 + 24 * len(legend)), font_size=10,
                             color="black")
            for k, (text, colour) in enumerate(reversed(legend)):
                plotter.add_text(text, position=(12, 14 + 24 * k), font_size=10, color=colour)
        if title:
            plotter.add_text(title, font_size=10)
        plotter.view_xz(negative=True)   # from +y: onto the section y = y_axis of the half kept
        plotter.screenshot(path)
    finally:
        plotter.close()
