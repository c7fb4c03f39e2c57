"""VTK output for ParaView (pyvista): grains as points, (r, z) fields as grids, the penetrometer as a surface,
(pictures of the specimen: vcc.analysis.plots).

Files: .vtp (PolyData: grains, cone), .vtr (the (r, z) plane as a rectilinear grid: x = r, z = z, y = 0) and
.vts (the (r, z) fields revolved about the axis into a structured grid). Array names carry their units,
e.g. "sigma_zz [Pa]". Grains are points with a "radius [m]" array: in ParaView use the "Point Gaussian"
representation (scale array radius, Gaussian radius 1) or a sphere glyph scaled by it.
"""
from __future__ import annotations

import math
import os

import numpy as np

from vcc.units import FIELD_UNITS as UNITS


def pyvista_module():
    """pyvista, imported on first use (a heavy optional dependency, the [viz] extra)."""
    import pyvista

    return pyvista


def _path(path, ext):
    path = os.fspath(path)
    if not path.lower().endswith(ext):
        raise ValueError(f"path = {path!r} is not allowed: a {ext} file name")
    return path


def _named(name: str, unit: str | None = None) -> str:
    """Array name with its unit in brackets (kept as is when it has one already)."""
    if "[" in name:
        return name
    return f"{name} [{unit if unit is not None else UNITS.get(name, '-')}]"


# units of the usual per-grain arrays
PARTICLE_UNITS = {"radius": "m", "psi": "-", "mu_r": "-", "zone": "-", "rotation": "rad", "velocity": "m/s",
                  "v": "m/s", "w": "rad/s", "omega": "rad/s", "gid": "-", "contacts": "-", "mass": "kg",
                  "displacement": "m", "force": "N", "stress": "Pa"}


def write_particles_vtk(path, x, radius, **point_arrays) -> str:
    """Grains as a .vtp point cloud: x (N, 3) centres [m], radius (N,) [m], and any per-grain arrays
    (N,) or (N, 3) as point data, e.g. psi=..., mu_r=..., zone=..., rotation=... [rad], velocity=... [m/s].
    Names get their unit (PARTICLE_UNITS, or "-"); a name may carry its own, e.g. **{"sigma_m [Pa]": s}."""
    pv = pyvista_module()
    path = _path(path, ".vtp")
    x = np.asarray(x, float)
    radius = np.asarray(radius, float)
    n = len(radius)
    if x.shape != (n, 3) or radius.ndim != 1:
        raise ValueError(f"x, radius have shapes {x.shape}, {radius.shape}, which is not allowed: "
                         "(N, 3) [m] and (N,) [m]")
    cloud = pv.PolyData(x)
    cloud.point_data[_named("radius", "m")] = radius
    for name, a in point_arrays.items():
        a = np.asarray(a)
        if a.shape[:1] != (n,) or a.ndim > 2:
            raise ValueError(f"point array {name!r} has shape {a.shape}, which is not allowed: ({n},) or ({n}, k)")
        cloud.point_data[_named(name, PARTICLE_UNITS.get(name))] = a
    cloud.save(path, binary=True)
    return path


def _grid_arrays(fields, n_r, n_z):
    out = {}
    for name, a in fields.items():
        a = np.asarray(a, float)
        if a.shape != (n_r, n_z):
            raise ValueError(f"fields[{name!r}] has shape {a.shape}, which is not allowed: ({n_r}, {n_z}) cells")
        out[_named(name)] = a
    return out


def write_grid_vtk(path, r_edges, z_edges, fields: dict, n_theta: int = 32, sector: float = 360.0) -> str:
    """(r, z) cell fields (arrays (n_r, n_z) as vcc.analysis.fields returns) as VTK cell data.

    path ending .vtr: a rectilinear grid in the meridian plane (x = r [m], y = 0, z = z [m]);
    path ending .vts: the fields revolved about the z axis into n_theta sectors spanning ``sector`` [deg]
    (a structured grid of the chamber, every sector carrying the same values).
    """
    pv = pyvista_module()
    path = os.fspath(path)
    r_edges = np.asarray(r_edges, float)
    z_edges = np.asarray(z_edges, float)
    for name, e in (("r_edges", r_edges), ("z_edges", z_edges)):
        if e.ndim != 1 or len(e) < 2 or not np.all(np.diff(e) > 0):
            raise ValueError(f"{name} = {e!r} is not allowed: at least 2 strictly increasing edges [m]")
    n_r, n_z = len(r_edges) - 1, len(z_edges) - 1
    arrays = _grid_arrays(fields, n_r, n_z)
    if path.lower().endswith(".vtr"):
        grid = pv.RectilinearGrid(r_edges, np.zeros(1), z_edges)
        for name, a in arrays.items():
            grid.cell_data[name] = a.ravel(order="F")          # VTK: x (r) fastest, then z
    elif path.lower().endswith(".vts"):
        if not (isinstance(n_theta, int) and n_theta >= 1):
            raise ValueError(f"n_theta = {n_theta!r} is not allowed: an integer >= 1")
        if not (0.0 < sector <= 360.0):
            raise ValueError(f"sector = {sector!r} is not allowed: an angle in (0, 360] [deg]")
        th = np.linspace(0.0, math.radians(sector), n_theta + 1)
        rr, tt, zz = np.meshgrid(r_edges, th, z_edges, indexing="ij")
        grid = pv.StructuredGrid(rr * np.cos(tt), rr * np.sin(tt), zz)
        for name, a in arrays.items():
            grid.cell_data[name] = np.broadcast_to(a[:, None, :], (n_r, n_theta, n_z)).ravel(order="F")
    else:
        raise ValueError(f"path = {path!r} is not allowed: .vtr (meridian plane) or .vts (revolved)")
    grid.save(path, binary=True)
    return path


def cone_surface(apex=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), tip_angle_deg: float = 60.0,
                 diameter: float = 0.0356, shaft_length: float = 0.1, n: int = 48):
    """Closed triangulated surface (pyvista.PolyData) of the penetrometer: a cone tip of full apex angle
    tip_angle_deg [deg] from ``apex`` [m] along the unit ``axis`` (apex -> body, i.e. up for a cone pushed
    down) to the base of ``diameter`` [m], then a cylindrical shaft of shaft_length [m] closed by a disc;
    n facets around."""
    pv = pyvista_module()
    apex = np.asarray(apex, float)
    e = np.asarray(axis, float)
    if apex.shape != (3,) or e.shape != (3,) or not np.linalg.norm(e) > 0:
        raise ValueError(f"apex, axis = {apex!r}, {e!r} are not allowed: 3-vectors [m], axis non-zero")
    if not (0.0 < tip_angle_deg < 180.0):
        raise ValueError(f"tip_angle_deg = {tip_angle_deg!r} is not allowed: in (0, 180) [deg]")
    if not (diameter > 0 and shaft_length >= 0):
        raise ValueError(f"diameter, shaft_length = {diameter!r}, {shaft_length!r} are not allowed: > 0, >= 0 [m]")
    if not (isinstance(n, int) and n >= 3):
        raise ValueError(f"n = {n!r} is not allowed: an integer >= 3 facets")
    e = e / np.linalg.norm(e)
    u = np.cross(e, [1.0, 0.0, 0.0] if abs(e[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    v = np.cross(e, u)
    rc = 0.5 * diameter
    h = rc / math.tan(math.radians(0.5 * tip_angle_deg))
    phi = 2.0 * math.pi * np.arange(n) / n
    ring = rc * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    base = apex + h * e + ring
    top = base + shaft_length * e
    cap = apex + (h + shaft_length) * e
    points = np.vstack([apex, base, top, cap])
    ib, it, ic = 1, 1 + n, 1 + 2 * n
    faces = []
    for k in range(n):
        k1 = (k + 1) % n
        faces += [3, 0, ib + k1, ib + k]                            # tip
        if shaft_length > 0:
            faces += [4, ib + k, ib + k1, it + k1, it + k]          # shaft
        faces += [3, ic, it + k, it + k1]                           # top disc
    return pv.PolyData(points, np.array(faces, np.int64))


def write_cone_vtk(path, **cone_kwargs) -> str:
    """The penetrometer surface of :func:`cone_surface` (same keyword arguments) as a .vtp file."""
    path = _path(path, ".vtp")
    cone_surface(**cone_kwargs).save(path, binary=True)
    return path


def write_pvd(path, entries) -> str:
    """A ParaView collection (.pvd) that plays ``entries`` [(time, file path)] as a time series; the files are
    referred to relative to the .pvd's folder (the set can be moved together). ``time`` is whatever the series
    runs over (here the cone's depth [m], so the play-back slider reads in metres)."""
    from xml.sax.saxutils import quoteattr

    path = _path(path, ".pvd")
    folder = os.path.dirname(os.path.abspath(path))
    times = [float(t) for t, _ in entries]
    if not entries or any(b < a for a, b in zip(times, times[1:])):
        raise ValueError(f"{path}: the time series needs at least one entry in non-decreasing time, got {times}")
    lines = ['<?xml version="1.0"?>',
             '<VTKFile type="Collection" version="0.1" byte_order="LittleEndian">', "  <Collection>"]
    for t, f in entries:
        rel = os.path.relpath(os.path.abspath(f), folder)
        lines.append(f'    <DataSet timestep="{float(t):.9g}" group="" part="0" file={quoteattr(rel)}/>')
    lines += ["  </Collection>", "</VTKFile>", ""]
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    return path
