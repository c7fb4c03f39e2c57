"""VTK files (vcc.io.vtk) read back and checked against the arrays and closed-form geometry; PNG figures
(vcc.analysis.plots, vcc.analysis.plots.render_specimen_png) written, sized and their drawn data checked. Units SI."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest

pv = pytest.importorskip("pyvista")
pytest.importorskip("matplotlib")

from cone import Penetrometer  # noqa: E402
from cone.measure import moving_average, steady_state  # noqa: E402
from vcc.analysis.plots import plot_profile, plot_series, plot_specimen_slice, plot_stress_maps  # noqa: E402
from vcc.analysis.plots import render_specimen_png  # noqa: E402
from vcc.engine.walls import ConeTipWall, CylinderWall, PlaneWall, ShaftWall  # noqa: E402
from vcc.io.vtk import (cone_surface, write_cone_vtk, write_grid_vtk,  # noqa: E402
                        write_particles_vtk, write_walls_vtk)


def _png_size(path):
    """(width, height) [pixels] from the PNG header, and the file size [bytes]."""
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = struct.unpack(">II", head[16:24])
    return w, h, path.stat().st_size


def _specimen(n=2000, seed=0):
    """Grains (r = 3 mm) in a cylinder R = 50 mm, H = 100 mm; zone 0 inside r = 25 mm, 1 outside."""
    rng = np.random.default_rng(seed)
    rho = np.sqrt(rng.uniform(0, 1, n)) * 0.05
    th = rng.uniform(0, 2 * math.pi, n)
    x = np.stack([rho * np.cos(th), rho * np.sin(th), rng.uniform(0, 0.1, n)], 1)
    return x, np.full(n, 3e-3), (rho > 0.025).astype(float)


# ======================================================================================================
# VTK
# ======================================================================================================
def test_particles_vtp_round_trip(tmp_path):
    # 50 grains with scalar and vector arrays: read back, the same points and values, names with units.
    x, r, zone = _specimen(50)
    v = np.random.default_rng(1).normal(size=(50, 3))
    path = write_particles_vtk(tmp_path / "grains.vtp", x, r, zone=zone, mu_r=0.2 + 0 * r, velocity=v,
                               **{"sigma_m [Pa]": 1e4 + r})
    m = pv.read(path)
    assert m.n_points == 50
    np.testing.assert_array_equal(m.points, x)
    assert set(m.point_data.keys()) == {"radius [m]", "zone [-]", "mu_r [-]", "velocity [m/s]", "sigma_m [Pa]"}
    np.testing.assert_array_equal(m.point_data["radius [m]"], r)
    np.testing.assert_array_equal(m.point_data["velocity [m/s]"], v)
    with pytest.raises(ValueError, match="point array 'zone'"):
        write_particles_vtk(tmp_path / "bad.vtp", x, r, zone=zone[:10])
    with pytest.raises(ValueError, match=".vtp"):
        write_particles_vtk(tmp_path / "bad.vtk", x, r)


def test_grid_vtr_and_revolved_vts(tmp_path):
    # Fields on 4 x 3 (r, z) cells, r in [0, 0.6] m, z in [0, 1] m. .vtr: 12 cells, each cell's value found
    # at its centre (r, z). .vts over a 90 deg sector in 16 sectors: 4 x 16 x 3 cells, every value at its
    # cell's (r, z), and the volume of the grid is the 16-facet polygonal sector, 16/2 sin(pi/32) R^2 H
    # (exact to 1e-9; the smooth sector pi R^2 H / 4 is 0.16 % more).
    r_e = np.array([0.0, 0.1, 0.3, 0.45, 0.6])
    z_e = np.array([0.0, 0.2, 0.7, 1.0])
    val = np.arange(12.0).reshape(4, 3) * 1e3
    fields = {"sigma_zz": val, "porosity": 0.4 + 0 * val}
    g = pv.read(write_grid_vtk(tmp_path / "f.vtr", r_e, z_e, fields))
    assert g.n_cells == 12 and "sigma_zz [Pa]" in g.cell_data and "porosity [-]" in g.cell_data
    c = g.cell_centers().points
    ir = np.searchsorted(r_e, c[:, 0]) - 1
    iz = np.searchsorted(z_e, c[:, 2]) - 1
    np.testing.assert_array_equal(g.cell_data["sigma_zz [Pa]"], val[ir, iz])
    s = pv.read(write_grid_vtk(tmp_path / "f.vts", r_e, z_e, fields, n_theta=16, sector=math.radians(90.0)))
    assert s.n_cells == 4 * 16 * 3
    c = s.cell_centers().points
    rho = np.hypot(c[:, 0], c[:, 1])
    assert np.all(np.arctan2(c[:, 1], c[:, 0]) > 0) and np.all(np.arctan2(c[:, 1], c[:, 0]) < math.pi / 2)
    ir = np.searchsorted(r_e, rho) - 1
    iz = np.searchsorted(z_e, c[:, 2]) - 1
    np.testing.assert_array_equal(s.cell_data["sigma_zz [Pa]"], val[ir, iz])
    vol = s.compute_cell_sizes(length=False, area=False, volume=True).cell_data["Volume"].sum()
    assert vol == pytest.approx(16 * 0.5 * math.sin(math.pi / 32) * 0.6**2 * 1.0, rel=1e-9)
    assert vol == pytest.approx(math.pi * 0.6**2 / 4, rel=2e-3)
    with pytest.raises(ValueError, match="sigma_zz"):
        write_grid_vtk(tmp_path / "g.vtr", r_e, z_e, {"sigma_zz": val[:3]})
    with pytest.raises(ValueError, match=".vtr"):
        write_grid_vtk(tmp_path / "g.vtk", r_e, z_e, fields)


def test_cone_surface_geometry(tmp_path):
    # 60 deg tip, d = 35.6 mm, shaft 0.1 m, 48 facets, apex at (0.1, 0.2, 0.3) pointing down (axis +z):
    # tip height h = R / tan 30 deg = 30.83 mm; closed surface of the 48-facet solid with area
    # 48 [R sin(pi/48) sqrt(h^2 + R^2 cos^2(pi/48))] + 48 2 R sin(pi/48) L + 24 R^2 sin(pi/24) and volume
    # A_poly (h/3 + L), exact to 1e-9 (the smooth cone and cylinder differ by 0.3 %); the top at apex +
    # (h + L). A tilted axis moves the solid rigidly: the same area and volume.
    rc, L, n = 0.0178, 0.1, 48
    h = rc / math.tan(math.radians(30.0))
    apex = np.array([0.1, 0.2, 0.3])
    pen = Penetrometer(diameter=2 * rc, apex_angle=math.radians(60.0))
    m = cone_surface(pen, apex, (0, 0, 1), n, shaft_length=L)
    s, c = math.sin(math.pi / n), math.cos(math.pi / n)
    a_poly = 0.5 * n * rc**2 * math.sin(2 * math.pi / n)
    area = n * rc * s * math.sqrt(h * h + (rc * c) ** 2) + n * 2 * rc * s * L + a_poly
    assert m.area == pytest.approx(area, rel=1e-9)
    assert m.volume == pytest.approx(a_poly * (h / 3 + L), rel=1e-9)
    assert m.area == pytest.approx(math.pi * rc * math.hypot(rc, h) + 2 * math.pi * rc * L + math.pi * rc**2,
                                   rel=0.01)
    b = m.bounds
    assert b[4] == pytest.approx(apex[2]) and b[5] == pytest.approx(apex[2] + h + L)
    assert b[1] - b[0] == pytest.approx(2 * rc, rel=1e-3)
    tilted = cone_surface(pen, apex, (1, 1, 0.5), n, shaft_length=L)
    assert tilted.area == pytest.approx(area, rel=1e-9) and tilted.volume == pytest.approx(m.volume, rel=1e-9)
    back = pv.read(write_cone_vtk(tmp_path / "cone.vtp", pen, apex=apex, shaft_length=L))
    assert back.area == pytest.approx(area, rel=1e-9)
    with pytest.raises(ValueError, match="apex_angle"):
        cone_surface(Penetrometer(apex_angle=math.pi))


def test_wall_meshes_of_every_kind(tmp_path):
    # Each wall kind's mesh, written together: a plate with a 5 mm opening cut at 0.3 m (the 48-gon annulus,
    # 24 sin(pi/24) (R^2 - r^2)), a ring of span [0, 0.2) m (48 2 R sin(pi/48) h), the cone tip (the tip
    # part of the closed cone above, closed by its base: 48 [R sin(pi/48) sqrt(h^2 + R^2 cos^2(pi/48))] + the
    # 48-gon) and a sleeve over [h, h + 0.05) m; exact to 1e-9. The "wall" cell array tells them apart.
    n, rc = 48, 0.0178
    h = rc / math.tan(math.radians(30.0))
    s, c = math.sin(math.pi / n), math.cos(math.pi / n)
    poly = 0.5 * n * math.sin(2 * math.pi / n)
    walls = [PlaneWall(point=(0, 0, 0.3), normal=(0, 0, -1), hole_radius=0.005),
             CylinderWall(radius=0.15, span=(0.0, 0.2)),
             ConeTipWall(point=(0, 0, 0.1), axis=(0, 0, 1), half_angle=math.radians(30.0), radius=rc),
             ShaftWall(point=(0, 0, 0.1), radius=rc, span=(h, h + 0.05))]
    expect = [poly * (0.3**2 - 0.005**2), n * 2 * 0.15 * s * 0.2,
              n * rc * s * math.sqrt(h * h + (rc * c) ** 2) + poly * rc**2, n * 2 * rc * s * 0.05]
    for wall, a in zip(walls, expect):
        points, faces = wall.mesh(0.3, n)
        assert pv.PolyData(points, faces).area == pytest.approx(a, rel=1e-9), type(wall).__name__
    back = pv.read(write_walls_vtk(tmp_path / "walls.vtp", walls, extent=0.3, n=n))
    assert back.area == pytest.approx(sum(expect), rel=1e-9)
    ids = np.asarray(back.cell_data["wall [-]"])
    assert sorted(set(ids.tolist())) == [0, 1, 2, 3]
    one = back.extract_cells(np.flatnonzero(ids == 1))
    assert one.area == pytest.approx(expect[1], rel=1e-9)


def _yellow_fraction(img, cols):
    """Share of the non-white pixels in the column range that are yellow (the outer zone in viridis)."""
    a = img[:, cols[0]:cols[1], :3]
    ink = a.sum(axis=2) < 2.7
    yellow = (a[..., 0] > 0.6) & (a[..., 1] > 0.6) & (a[..., 2] < 0.4)
    return (yellow & ink).sum() / max(ink.sum(), 1)


@pytest.mark.parametrize("backend", ["matplotlib", "auto"])
def test_render_specimen_png(tmp_path, backend):
    # 2000 grains, inner zone 0 (dark) / outer zone 1 (yellow): an 800 x 600 PNG (> 20 kB) is written by
    # either backend; on the section through the axis (the pyvista half-cut seen from +y, or the matplotlib
    # meridian slice) the middle fifth of the picture is mostly the inner zone and a band at 1/4 width
    # mostly the outer one.
    import matplotlib.image as mpimg

    x, r, zone = _specimen()
    path = tmp_path / f"specimen_{backend}.png"
    used = render_specimen_png(path, x, r, zone, title="zones", label="zone", backend=backend,
                               window_size=(800, 600))
    assert used in ("matplotlib", "pyvista") and (backend == "auto" or used == backend)
    w, h, size = _png_size(path)
    assert (w, h) == (800, 600) and size > 20_000
    img = mpimg.imread(path)
    mid = _yellow_fraction(img, (int(0.45 * w), int(0.55 * w)))
    side = _yellow_fraction(img, (int(0.26 * w), int(0.32 * w)))
    print(f"\n{used}: yellow share middle {mid:.2f}, side {side:.2f}")
    assert mid < 0.3 < side


# ======================================================================================================
# plots
# ======================================================================================================
def _profile(n=400, seed=2):
    rng = np.random.default_rng(seed)
    depth = np.linspace(0.0, 0.4, n)                                   # [m]
    qc = 15e6 * (1 - np.exp(-depth / 0.05)) * (1 + 0.1 * rng.normal(size=n))   # [Pa]
    fs = 0.01 * qc * (1 + 0.2 * rng.normal(size=n))
    return depth, qc, fs


def test_profile_plot_lines(tmp_path):
    # qc / fs / Rf against depth: the correlation line sits at the given 12.5 MPa, a band spans 10-14 MPa,
    # the steady-state mean line at the SteadyState's mean over its depth range, and the moving average is
    # cone.measure.moving_average of qc in MPa; the PNG is written.
    depth, qc, fs = _profile()
    st = steady_state(depth, qc, 0.02, 0.2)
    fig = plot_profile(tmp_path / "profile.png", depth, qc, fs, steady=st,
                       correlation={"Jamiolkowski 2003": 12.5e6, "Baldi 1986": (10e6, 14e6)}, title="test",
                       window=0.02)
    assert (tmp_path / "profile.png").stat().st_size > 20_000
    ax = fig.axes[0]
    lines = {ln.get_gid(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(lines["correlation:Jamiolkowski 2003"].get_xdata(), [12.5, 12.5])
    band = next(p for p in ax.patches if p.get_gid() == "correlation:Baldi 1986")
    if hasattr(band, "get_width"):        # a Rectangle (matplotlib >= 3.9) ...
        xs = np.array([band.get_x(), band.get_x() + band.get_width()])
    else:                                 # ... or a Polygon
        xs = np.asarray(band.get_xy())[:, 0]
    assert xs.min() == pytest.approx(10.0) and xs.max() == pytest.approx(14.0)
    np.testing.assert_allclose(lines["steady_mean"].get_xdata(), [st.mean / 1e6] * 2)
    np.testing.assert_allclose(lines["steady_mean"].get_ydata(), [st.depth_from, st.depth_to])
    np.testing.assert_allclose(lines["moving_average"].get_xdata(), moving_average(depth, qc / 1e6, 0.02))
    assert ax.yaxis_inverted()
    assert len(fig.axes) >= 3           # qc, fs, Rf
    # qc only, one correlation value, a (from, to) steady band
    fig = plot_profile(tmp_path / "qc.png", depth, qc, steady=(0.2, 0.4), correlation=9e6)
    lines = {ln.get_gid(): ln for ln in fig.axes[0].get_lines()}
    np.testing.assert_allclose(lines["correlation:correlation"].get_xdata(), [9.0, 9.0])
    with pytest.raises(ValueError, match="correlation"):
        plot_profile(tmp_path / "bad.png", depth, qc, correlation=-1.0)
    with pytest.raises(ValueError, match="qc"):
        plot_profile(tmp_path / "bad.png", depth, qc[:10])


def test_stress_maps_slice_and_series(tmp_path):
    # Stress maps: the sigma_zz panel shows the field in kPa cell by cell, the cone outline has its apex at
    # tip_z and its base radius d/2 at tip_z + (d/2)/tan 30 deg. The meridian slice draws the grains cut by
    # y = 0 with their section radii sqrt(r^2 - y^2). The series panels carry the given data.
    r_e = np.linspace(0, 0.3, 7)
    z_e = np.linspace(0, 0.5, 6)
    rr, zz = np.meshgrid(0.5 * (r_e[1:] + r_e[:-1]), 0.5 * (z_e[1:] + z_e[:-1]), indexing="ij")
    fields = {"sigma_zz": 1e5 + 1e5 * zz, "sigma_rr": 5e4 + 0 * rr, "porosity": 0.4 + 0.01 * rr}
    fig = plot_stress_maps(tmp_path / "maps.png", r_e, z_e, fields, cone=(0.2, Penetrometer(diameter=0.0356)),
                           extra=("porosity",))
    assert (tmp_path / "maps.png").stat().st_size > 10_000
    quad = fig.axes[0].collections[0]
    np.testing.assert_allclose(np.asarray(quad.get_array()).reshape(5, 6), fields["sigma_zz"].T / 1e3)
    cone = next(p for p in fig.axes[0].patches if p.get_gid() == "cone")
    xy = cone.get_xy()
    assert xy[0].tolist() == pytest.approx([0.0, 0.2])
    assert xy[1].tolist() == pytest.approx([0.0178, 0.2 + 0.0178 / math.tan(math.pi / 6)])
    with pytest.raises(ValueError, match="coordination"):
        plot_stress_maps(tmp_path / "m2.png", r_e, z_e, fields, extra=("coordination",))

    x = np.array([[0.0, 0.0, 0.0], [0.01, 0.0006, 0.0], [0.02, 0.002, 0.0]])
    r = np.array([1e-3, 1e-3, 1e-3])
    fig = plot_specimen_slice(tmp_path / "slice.png", x, r, values=[0.0, 1.0, 2.0], slice_width=1.5e-3)
    coll = next(c for c in fig.axes[0].collections if c.get_gid() == "grains")
    assert len(coll.get_paths()) == 2          # the third grain does not reach y = 0
    half = sorted(0.5 * np.ptp(q.vertices[:, 0]) for q in coll.get_paths())
    assert half == pytest.approx([math.sqrt(1e-6 - 0.36e-6), 1e-3], rel=1e-6)
    assert (tmp_path / "slice.png").stat().st_size > 5_000

    t = np.linspace(0, 1e-3, 50)
    fig = plot_series(tmp_path / "series.png", t, {"top plate": (1e5 + t, "Pa"), "kinetic energy": (t**2, "J")})
    assert [ln.get_gid() for a in fig.axes for ln in a.get_lines()] == ["top plate", "kinetic energy"]
    np.testing.assert_allclose(fig.axes[1].get_lines()[0].get_ydata(), t**2)
    assert fig.axes[0].get_ylabel() == "top plate [Pa]"
    with pytest.raises(ValueError, match="columns"):
        plot_series(tmp_path / "s.png", t, {})


def test_study_profiles_one_row_per_group_one_line_per_run(tmp_path):
    from vcc.analysis.plots import plot_profile_groups
    d = np.linspace(0.0, 0.1, 50)
    groups = {"BC1": [("a", d, 1e6 * (1 + d), 1e3 * d), ("b", d, 2e6 * (1 + d), 2e3 * d)],
              "BC3": [("c", d, 3e6 * np.ones_like(d), 3e3 * np.ones_like(d))]}
    fig = plot_profile_groups(tmp_path / "p.png", groups)
    axes = fig.axes
    assert len(axes) == 4 and (tmp_path / "p.png").stat().st_size > 5000
    lines = {ln.get_gid(): ln for ax in axes for ln in ax.lines}
    assert set(lines) == {"qc:a", "qc:b", "qc:c", "fs:a", "fs:b", "fs:c"}
    np.testing.assert_allclose(lines["qc:b"].get_xdata(), 2 * (1 + d))          # MPa
    np.testing.assert_allclose(lines["fs:c"].get_xdata(), 3.0)                  # kPa
    assert lines["qc:c"] in axes[2].lines and axes[0].yaxis_inverted()         # BC3 is the second row
    with pytest.raises(ValueError, match="at least one group"):
        plot_profile_groups(tmp_path / "q.png", {})


def test_case_values_beside_two_and_one_sided_bands(tmp_path):
    from vcc.analysis.plots import plot_case_values
    fig = plot_case_values(tmp_path / "v.png", ["a", "b", "c"], [20e6, 35e6, math.nan], [1e6, 2e6, math.nan],
                           bands=[(19e6, 21e6), (32e6, math.nan), (math.nan, math.nan)],
                           marks=[21.2e6, math.nan, math.nan])
    ax = fig.axes[0]
    bands = {c.get_gid(): c for c in ax.collections if (c.get_gid() or "").startswith("band:")}
    assert set(bands) == {"band:a", "band:b"}                    # c has none; NaN values are not drawn
    xa = bands["band:a"].get_paths()[0].vertices[:, 0]
    assert xa.min() == pytest.approx(19.0) and xa.max() == pytest.approx(21.0)
    xb = bands["band:b"].get_paths()[0].vertices[:, 0]
    assert xb.min() == pytest.approx(32.0) and xb.max() > 35.0   # one-sided: from 32 MPa beyond the values
    marks = [ln for ln in ax.lines if ln.get_gid() == "marks"][0]
    assert list(marks.get_xdata()) == [pytest.approx(21.2)]
