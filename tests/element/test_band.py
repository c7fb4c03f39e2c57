"""Shear-band detection (vcc.element.band) on synthetic displacement fields through the real local-strain fit:
a planar band of known orientation and thickness is recovered (inclination within 4 deg, thickness within
1.5 d50), in a bounded sample and in a periodic cell; a homogeneous field with noise gives no band."""
import math

import numpy as np
import pytest

from vcc.element.band import find_shear_band
from vcc.element.kinematics import local_deviatoric_strain

D50 = 1.0e-3


def _points(lengths, seed=3):
    rng = np.random.default_rng(seed)
    n = int(1.15 * np.prod(np.asarray(lengths) / D50))   # ~ grain centres per d50^3 at porosity 0.4
    return rng.random((n, 3)) * np.asarray(lengths)[None, :], rng


def _band_field(x, normal, centre, thickness, gamma, rng, copies=(0.0,), spacing=0.0):
    """Simple shear gamma inside slabs |x.n - centre - m spacing| < thickness/2 (slip along the in-plane
    direction in the n-z plane), a small homogeneous compression, and 0.01 d50 noise."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    t = np.cross(np.cross(n, [0.0, 0.0, 1.0]), n)
    t /= np.linalg.norm(t)
    s = x @ n
    slip = sum(np.clip((s - centre - m * spacing) / thickness + 0.5, 0.0, 1.0) for m in copies)
    u = gamma * thickness * slip[:, None] * t[None, :]
    u += x * np.array([0.005, 0.005, -0.01])[None, :]
    return x + u + 0.01 * D50 * rng.standard_normal(x.shape)


@pytest.mark.parametrize("incl_deg, thick_d50", [(55.0, 5.0), (62.0, 7.0)])
def test_band_in_a_bounded_sample_is_recovered(incl_deg, thick_d50):
    lengths = np.array([18.0, 18.0, 18.0]) * D50
    x0, rng = _points(lengths)
    a = math.radians(incl_deg)
    normal = np.array([math.sin(a) * math.cos(0.3), math.sin(a) * math.sin(0.3), math.cos(a)])
    x1 = _band_field(x0, normal, float(lengths.mean() / 2 * normal.sum()), thick_d50 * D50, 0.5, rng)
    eq, _ = local_deviatoric_strain(x0, x1, 2.0 * D50)
    band = find_shear_band(x0, eq, D50)
    assert band.found, band.describe()
    assert abs(band.inclination_deg - incl_deg) < 4.0, band.describe()
    assert abs(np.dot(band.normal, normal)) > math.cos(math.radians(4.0))
    assert abs(band.thickness_d50 - thick_d50) < 1.5, band.describe()
    assert band.contrast > 2.0
    # the grains flagged are those within the band's slab (the synthetic truth), mostly
    s = x0 @ normal - float(lengths.mean() / 2 * normal.sum())
    truth = np.abs(s) < 0.5 * thick_d50 * D50
    assert (band.in_band & truth).sum() > 0.8 * truth.sum()


def test_band_across_periodic_faces_is_recovered():
    """A (1, 0, 1) lattice band of a periodic cell: the planes x/Lx + z/Lz = const mod 1, unwrapped positions in
    one cell (two copies of the band cross it), the band straddling the cell's faces."""
    lengths = np.array([16.0, 14.0, 18.0]) * D50
    x0, rng = _points(lengths, seed=5)
    g = np.array([1.0 / lengths[0], 0.0, 1.0 / lengths[2]])
    spacing = 1.0 / np.linalg.norm(g)
    normal = g * spacing
    x1 = _band_field(x0, normal, 0.05 * spacing, 4.0 * D50, 0.5, rng, copies=(-1.0, 0.0, 1.0, 2.0),
                     spacing=spacing)
    eq, _ = local_deviatoric_strain(x0, x1, 2.0 * D50)
    band = find_shear_band(x0, eq, D50, lengths=lengths)
    assert band.found, band.describe()
    assert band.lattice_index in ((1, 0, 1), (-1, 0, -1)), band.lattice_index
    expected = math.degrees(math.acos(normal[2]))
    assert abs(band.inclination_deg - expected) < 1e-9
    assert abs(band.thickness_d50 - 4.0) < 1.5, band.describe()


@pytest.mark.parametrize("lengths", [None, np.array([12.0, 12.0, 12.0]) * D50])
def test_homogeneous_field_has_no_band(lengths):
    box = np.array([12.0, 12.0, 12.0]) * D50
    x0, rng = _points(box, seed=7)
    x1 = x0 + x0 * np.array([0.03, 0.03, -0.06])[None, :] + 0.02 * D50 * rng.standard_normal(x0.shape)
    eq, _ = local_deviatoric_strain(x0, x1, 2.0 * D50)
    band = find_shear_band(x0, eq, D50, lengths=lengths)
    assert not band.found, band.describe()
    assert not band.in_band.any()
    assert math.isnan(band.inclination_deg) and math.isnan(band.thickness_d50)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="x0"):
        find_shear_band(np.zeros((5, 2)), np.zeros(5), D50)
    with pytest.raises(ValueError, match="d50"):
        find_shear_band(np.zeros((5, 3)), np.zeros(5), 0.0)
