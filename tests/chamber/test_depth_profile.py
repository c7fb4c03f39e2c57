"""vcc.chamber.density.depth_profile_of_arrays: porosity by depth layer and zone against exact sphere volumes.

Spheres of radius 10 mm are laid wholly inside one layer and one zone (their solid volume there is 4/3 pi a^3
each), plus one sphere centred on the boundary between two layers (half its volume in each): the measured
porosity of every layer and zone must be 1 - (solid volume) / (the region's volume x the sector's fraction)
to round-off, and a profile whose layers differ must say so in its range.
"""
import math

import numpy as np
import pytest

from scaling import MultiScaleZones, ScaleZone
from vcc.chamber.density import depth_profile_of_arrays, describe_depth

A = 0.01                                   # [m] sphere radius
ZONES = MultiScaleZones((ScaleZone(0.1, 25.0), ScaleZone(0.3, 50.0)))


def _spheres_in(rng, n, r_lo, r_hi, z_lo, z_hi, sector):
    """n non-overlapping spheres of radius A with centres keeping A inside r_lo < r < r_hi, z_lo < z < z_hi,
    0 < angle < sector."""
    out = []
    while len(out) < n:
        r = math.sqrt(rng.uniform((r_lo + A) ** 2, (r_hi - A) ** 2))
        phi = rng.uniform(0.0, sector)
        p = np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(z_lo + A, z_hi - A)])
        if sector < 2 * math.pi and (p[0] < A or p[1] < A) and sector <= 0.5 * math.pi + 1e-9:
            continue
        if all(np.linalg.norm(p - q) >= 2 * A for q in out):
            out.append(p)
    return out


@pytest.mark.parametrize("sector", [2 * math.pi, 0.5 * math.pi])
def test_layers_and_zones_are_the_exact_solid_volume(sector):
    rng = np.random.default_rng(3)
    counts = {(0, 0): 30, (0, 1): 60, (1, 0): 10, (1, 1): 90}      # (layer from the top, zone): spheres
    bounds = {0: (0.0, 0.1), 1: (0.1, 0.3)}
    layers = {0: (0.5, 1.0), 1: (0.0, 0.5)}
    x = []
    for (layer, zone), n in counts.items():
        x += _spheres_in(rng, n, *bounds[zone], *layers[layer], sector)
    # one sphere on the layer boundary, in zone 1 well away from the others' exclusion (checked below)
    mid = np.array([0.2 * math.cos(0.3 * sector), 0.2 * math.sin(0.3 * sector), 0.5])
    keep = [p for p in x if np.linalg.norm(p - mid) >= 2 * A]
    x = np.array(keep + [mid])
    counts = {(la, zo): sum(1 for p in keep if (p[2] < 0.5) == (la == 1) and (math.hypot(p[0], p[1]) > 0.1) == (zo == 1))
              for la in (0, 1) for zo in (0, 1)}
    radius = np.full(len(x), A)
    prof = depth_profile_of_arrays(x, radius, ZONES, 0.3, 0.0, 1.0, sector, margin=0.0, layers=2)
    frac = sector / (2 * math.pi)
    v = 4.0 / 3.0 * math.pi * A**3
    for layer in (0, 1):
        for zone in (0, 1):
            r0, r1 = bounds[zone]
            solid = counts[(layer, zone)] * v + (0.5 * v if zone == 1 else 0.0)
            expect = 1.0 - solid / (math.pi * (r1**2 - r0**2) * 0.5 * frac)
            assert prof.zones[layer][zone] == pytest.approx(expect, abs=1e-9)
        total = sum(counts[(layer, z)] for z in (0, 1)) * v + 0.5 * v
        assert prof.overall[layer] == pytest.approx(1.0 - total / (math.pi * 0.09 * 0.5 * frac), abs=1e-9)
    assert prof.depth == pytest.approx((0.25, 0.75))
    assert prof.thickness == pytest.approx(0.5)
    # grains counted by centre: the boundary sphere's centre sits on z = 0.5, the upper layer's lower edge
    assert sum(sum(g) for g in prof.grains) == len(x)
    # zone 0 holds 30 spheres on top and 10 below: its range is their porosity difference, not zero
    assert prof.range(0) == pytest.approx(20 * v / (math.pi * 0.01 * 0.5 * frac), rel=1e-9)
    assert "range" in describe_depth(prof)
    d = prof.to_dict()
    assert d["zone0_range"] == prof.range(0) and len(d["zone_porosity"]) == 2


def test_margin_trims_the_plates_and_the_wall():
    # one sphere in the trimmed band along the top plate: not in the measured volume
    x = np.array([[0.05, 0.0, 0.995], [0.05, 0.0, 0.5]])
    prof = depth_profile_of_arrays(x, np.full(2, 0.004), ZONES, 0.3, 0.0, 1.0, margin=0.01, layers=1)
    v = 4.0 / 3.0 * math.pi * 0.004**3
    assert prof.zones[0][0] == pytest.approx(1.0 - v / (math.pi * 0.01 * 0.98), abs=1e-12)
    with pytest.raises(ValueError, match="layers"):
        depth_profile_of_arrays(x, np.full(2, 0.004), ZONES, 0.3, 0.0, 1.0, margin=0.01, layers=0)
