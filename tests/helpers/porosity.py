"""An independent measure of a chamber specimen's porosity (voxels), for tests that check the code's own
(vcc.chamber.density: exact sphere parts by quadrature). The measured volume is vcc.chamber.density's
definition: the chamber less MARGIN_DIAMETERS outer-zone mean diameters along every wall."""
import numpy as np

from vcc.chamber.density import MARGIN_DIAMETERS      # the measured volume's definition (not its measure)

VOXEL = 0.5e-3                          # [m] (grains here are 6-30 mm across: 12-60 voxels per diameter)


def voxel_porosity(x, r, r_wall, z0, z1, zones, margin=None):
    """Independent measure: porosity of the measured volume and of its zones and interface shells, by voxels.
    margin [m]: default MARGIN_DIAMETERS mean diameters of the grains whose centres lie in the outer half of the
    outer zone (the grains along the lateral wall)."""
    rho = np.hypot(x[:, 0], x[:, 1])
    if margin is None:
        margin = MARGIN_DIAMETERS * 2.0 * r[rho >= 0.5 * (zones.inner_radii[-1] + zones.outer_radii[-1])].mean()
    R, za, zb = r_wall - margin, z0 + margin, z1 - margin
    g = np.arange(-R + 0.5 * VOXEL, R, VOXEL)
    gz = np.arange(za + 0.5 * VOXEL, zb, VOXEL)
    solid = np.zeros((len(g), len(g), len(gz)), bool)
    for c, a in zip(x, r):
        i = slice(max(int((c[0] - a + R) / VOXEL), 0), int((c[0] + a + R) / VOXEL) + 2)
        j = slice(max(int((c[1] - a + R) / VOXEL), 0), int((c[1] + a + R) / VOXEL) + 2)
        k = slice(max(int((c[2] - a - za) / VOXEL), 0), int((c[2] + a - za) / VOXEL) + 2)
        X, Y, Z = np.meshgrid(g[i], g[j], gz[k], indexing="ij")
        solid[i, j, k] |= (X - c[0]) ** 2 + (Y - c[1]) ** 2 + (Z - c[2]) ** 2 < a * a
    X, Y = np.meshgrid(g, g, indexing="ij")
    rv = np.hypot(X, Y)[:, :, None] * np.ones(len(gz))[None, None, :]

    def n_of(lo, hi):
        m = (rv >= lo) & (rv < hi)
        return 1.0 - solid[m].mean()

    bounds = [0.0] + [float(v) for v in zones.outer_radii[:-1]] + [R]
    out = {"overall": n_of(0.0, R), "zones": [n_of(a, b) for a, b in zip(bounds[:-1], bounds[1:])],
           "interfaces": []}
    # shells of one mean diameter (of the grains of both zones next to the interface) either side of it
    for k, ri in enumerate(bounds[1:-1]):
        near = (rho >= bounds[k]) & (rho < bounds[k + 2])
        w = 2.0 * r[near].mean()
        edges = np.clip(ri + w * np.arange(-2, 3), 0.0, R)
        out["interfaces"].append([n_of(a, b) for a, b in zip(edges[:-1], edges[1:]) if b > a])
    return out
