"""VTK output for ParaView (pyvista): grains as points, (r, z) fields as grids, the penetrometer as a surface,
(pictures of the specimen: vcc.analysis.plots).

Files: .vtp (PolyData: grains, cone), .vtr (the (r, z) plane as a rectilinear grid: x = r, z = z, y = 0) and
.vts (the (r, z) fields revolved about the axis into a structured grid). Array names carry their units,
e.g. "sigma_zz [Pa]". Grains are points with a "radius [m]" array: in ParaView use the "Point Gaussian"
representation (scale array radius, Gaussian radius 1) or a sphere glyph scaled by it.
"""
from __future__ import annotations

import os
from xml.sax.saxutils import quoteattr

import numpy as np

from cone import FULL_CIRCLE

from vcc.engine.state import units
from vcc.units import FIELD_UNITS as UNITS


def pyvista_module():
    """pyvista, imported on first use (a heavy optional dependency, the [viz] extra)."""
    import pyvista  # here, not at the top: a heavy optional dependency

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


# units of the usual per-grain arrays: the particle fields of the one schema (dimensionless shown as "-"),
# and arrays derived from them
PARTICLE_UNITS = {name: ("-" if unit == "1" else unit) for name, unit in units().items()}
PARTICLE_UNITS.update({"velocity": "m/s", "omega": "rad/s", "contacts": "-", "displacement": "m", "force": "N",
                       "stress": "Pa"})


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


def write_grid_vtk(path, r_edges, z_edges, fields: dict, n_theta: int = 32, sector: float = FULL_CIRCLE) -> str:
    """(r, z) cell fields (arrays (n_r, n_z) as vcc.analysis.fields returns) as VTK cell data.

    path ending .vtr: a rectilinear grid in the meridian plane (x = r [m], y = 0, z = z [m]);
    path ending .vts: the fields revolved about the z axis into n_theta sectors spanning ``sector`` [rad]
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
        if not (0.0 < sector <= FULL_CIRCLE):
            raise ValueError(f"sector = {sector!r} is not allowed: an angle in (0, 2 pi] [rad]")
        th = np.linspace(0.0, sector, n_theta + 1)
        rr, tt, zz = np.meshgrid(r_edges, th, z_edges, indexing="ij")
        grid = pv.StructuredGrid(rr * np.cos(tt), rr * np.sin(tt), zz)
        for name, a in arrays.items():
            grid.cell_data[name] = np.broadcast_to(a[:, None, :], (n_r, n_theta, n_z)).ravel(order="F")
    else:
        raise ValueError(f"path = {path!r} is not allowed: .vtr (meridian plane) or .vts (revolved)")
    grid.save(path, binary=True)
    return path


def cone_surface(pen, apex=(0.0, 0.0, 0.0), axis=(0.0, 0.0, 1.0), n: int = 48, shaft_length=None):
    """Closed triangulated surface (pyvista.PolyData) of the penetrometer ``pen`` (cone.Penetrometer): its
    mesh, :meth:`cone.Penetrometer.surface_mesh` (the same arguments)."""
    pv = pyvista_module()
    points, faces = pen.surface_mesh(apex, axis, n, shaft_length)
    return pv.PolyData(points, faces)


def write_cone_vtk(path, pen, **mesh_kwargs) -> str:
    """The penetrometer surface of :func:`cone_surface` (same arguments) as a .vtp file."""
    path = _path(path, ".vtp")
    cone_surface(pen, **mesh_kwargs).save(path, binary=True)
    return path


def write_walls_vtk(path, walls, extent: float = 1.0, n: int = 48) -> str:
    """The walls' surfaces (each kind's mesh(), infinite ones cut at ``extent`` [m]) as one .vtp file, with a
    cell array "wall [-]" giving each face's wall index."""
    pv = pyvista_module()
    path = _path(path, ".vtp")
    all_points, all_faces, owner, offset = [], [], [], 0
    for k, wall in enumerate(walls):
        points, faces = wall.mesh(extent, n)
        faces = np.asarray(faces, np.int64).copy()
        j = 0
        while j < len(faces):          # VTK's flat layout: a count, then that many point indices
            c = int(faces[j])
            faces[j + 1:j + 1 + c] += offset
            owner.append(k)
            j += c + 1
        all_points.append(np.asarray(points, float))
        all_faces.append(faces)
        offset += len(points)
    if not all_points:
        raise ValueError("walls = [] is not allowed: at least one wall to write")
    out = pv.PolyData(np.vstack(all_points), np.concatenate(all_faces))
    out.cell_data["wall [-]"] = np.array(owner, np.int64)
    out.save(path, binary=True)
    return path


def write_pvd(path, entries) -> str:
    """A ParaView collection (.pvd) that plays ``entries`` [(time, file path)] as a time series; the files are
    referred to relative to the .pvd's folder (the set can be moved together). ``time`` is whatever the series
    runs over (here the cone's depth [m], so the play-back slider reads in metres)."""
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
