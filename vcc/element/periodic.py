"""The triaxial test in a stress-controlled periodic cell (``[sample] boundary = "periodic"``): no walls.

The same test as :mod:`vcc.element.run` (same sample grading, contact laws, model switch, rates, records and
shear-band analysis), with the rigid-wall box replaced by a periodic cell deformed homogeneously
(:mod:`vcc.engine.cell`: lab-frame velocities, images moving with the cell, a change of rate applied to every
grain at once; why that scheme is told there). Axis z is axial.

Stress (compression positive) of the cell, from the contacts (Love-Weber) plus the kinetic part:

    sigma = -(1/V) sum_i s_i + (1/V) sum_i m_i v'_i (x) v'_i       [Pa]

s_i the stress moment of grain i (vcc.analysis.fields: branch to the middle of each overlap, so the sum over
grains is sum_c l_c (x) f_c with the branch through the periodic images), v' = v - D (x - c) the fluctuation
velocity, V = Lx Ly Lz. Every per-grain term is a fixed-point sum and the totals are correctly rounded sums over
all grains (``math.fsum``), so sigma is the same bits on any number of ranks. (The kinetic part is ~I^2 of the
contact part: 1e-7 at I = 5e-4, kept because it is what the mechanics says.)

Control (:class:`CellServo`): each controlled axis d gets the strain rate

    D_d = alpha (sigma_d - target) / (C dt) + integral,   |D_d| <= D_max

(tension-positive D: a stress above the target opens the cell), the PFC wall servo written for a cell: C is the
cell's affine stiffness estimate C = N_c k_n dbar^2 / (5 V) (N_c contacts, k_n of the median grain, dbar the
mean diameter, 1/5 the mean of n_d^4 over isotropic normals), so alpha is the fraction of the error removed per
step if the grains followed the cell affinely; ``integral`` adds ``trim`` x alpha x error / (C dt) each step
(the lab servo's integral action; removes the P-law's steady lag while the sample dilates). Preparation: all
three axes at p0; shearing: D_z = -eps_dot fixed, x and y held at sigma3 = p0.

Conventions of the records as in vcc.element.run: eps_a = 1 - Lz/Lz0, eps_v = 1 - V/V0 (compression positive),
sigma1 = sigma_zz, sigma3 = (sigma_xx + sigma_yy)/2 (the lateral "walls" of the records are the cell's faces).
Local strain and shear band: from the **unwrapped** positions (a grain's continuous trajectory: its wrapped
position plus its lattice index times the current lengths, followed at every record); the neighbourhoods are
taken in the unwrapped start configuration without periodic images, so grains within strain_radius of a face
have fewer neighbours (their fit is one-sided).
"""
from __future__ import annotations

import math
import time

import numpy as np

from cone.measure import shear_inertial_number, shear_rate_for
from domain import Box
from vcc.analysis.fields import contact_sums
from vcc.engine.cell import kinetic_moments
from vcc.engine.neighbor import pair_keys
from vcc.engine.particles import Particles
from vcc.engine.simulation import RunSettings, Simulation
from vcc.io.checkpoint import rebuild_with_history
from vcc.element.band import find_shear_band
from vcc.element.kinematics import accumulate_rotation, compose_rotation, local_deviatoric_strain, rotation_angle
from vcc.element.result import RECORD_COLUMNS, TriaxialResult, assemble_result
from vcc.element.grains import Prepared, _contact, _rolling_friction, _sum_ranks, expand_radii, sample_grains
from vcc.element.spec import TriaxialSpec

__all__ = ["cell_stress", "CellServo", "prepare_periodic", "build_periodic", "run_periodic", "unbalanced_ratio_cell",
           "AXES"]

AXES = ("xx", "yy", "zz")


def _column_sums(domain, a: np.ndarray) -> np.ndarray:
    """Correctly rounded column sums of a per-grain array (n, k) over every rank: the same bits on any split."""
    parts = domain.allgather(np.ascontiguousarray(a, float))
    c = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return np.array([math.fsum(c[:, k].tolist()) for k in range(c.shape[1])])


def cell_stress(sim, kinetic: bool = True) -> np.ndarray:
    """Collective: the cell's stress tensor (3, 3) [Pa], compression positive (module doc), on every rank."""
    s = sim.state
    n = s.n_local
    m = contact_sums(sim).moments.reshape(n, 9)
    if kinetic:
        rate = sim.cell_rate if sim.cell_rate is not None else np.zeros(3)
        centre = (0.5 * (np.asarray(sim.box.lo, float) + np.asarray(sim.box.hi, float)) if sim._cell_centre is None
                  else sim._cell_centre)
        m = np.hstack([m, kinetic_moments(s.mass[:n], s.x[:n], s.v[:n], rate, centre)])
    tot = _column_sums(sim.domain, m)
    sig = -tot[:9].reshape(3, 3)
    if kinetic:
        sig = sig + tot[9:].reshape(3, 3)
    return sig / sim.cell_volume


def unbalanced_ratio_cell(sim, sigma: np.ndarray, d_mean: float) -> float:
    """Mean |net force| on a grain over the mean contact force [-], the latter from the stress: N_c fbar dbar = 3 p V
    (N_c grain contacts, dbar the mean diameter [m]); inf without contacts."""
    s = sim.state
    n = s.n_local
    f = sim.forces()
    net = sim.domain.sum_exact(np.sqrt((f * f).sum(axis=1)))
    tot = sim.domain.sum_int(np.array([sim.coordination().sum(), n], np.int64))
    n_contacts = 0.5 * float(tot[0])
    pm = float(np.trace(sigma)) / 3.0
    if n_contacts == 0 or pm <= 0:
        return math.inf
    f_mean = 3.0 * pm * sim.cell_volume / (n_contacts * d_mean)
    return (net / float(tot[1])) / f_mean


class CellServo:
    """Strain-rate servo of a periodic cell's axes (module doc, "Control"). ``targets``: {axis index: stress [Pa]}
    of the controlled axes; the other axes keep the rates in ``fixed`` [1/s]."""

    def __init__(self, sim, targets: dict, alpha: float, max_rate: float, d_mean: float, k_n: float,
                 trim: float = 0.0, fixed=(0.0, 0.0, 0.0)):
        self.sim = sim
        self.targets = dict(targets)
        self.alpha = float(alpha)
        self.max_rate = float(max_rate)
        self.d_mean = float(d_mean)
        self.k_n = float(k_n)
        self.trim = float(trim)
        self.rate = np.asarray(fixed, float).copy()
        self.integral = np.zeros(3)
        self.stiffness = None
        self.sigma = None
        self._age = 0

    def modulus(self) -> float:
        """C = N_c k_n dbar^2 / (5 V) [Pa] (collective; refreshed every 100 updates)."""
        if self.stiffness is None or self._age % 100 == 0:
            sim = self.sim
            tot = sim.domain.sum_int(np.array([sim.coordination().sum()], np.int64))
            n_c = max(0.5 * float(tot[0]), 1.0)
            self.stiffness = n_c * self.k_n * self.d_mean**2 / (5.0 * sim.cell_volume)
        return self.stiffness

    def update(self) -> np.ndarray:
        """Measure the stress, set the new rates on the simulation; returns the stress (3, 3) [Pa]."""
        sim = self.sim
        sig = cell_stress(sim)
        self.sigma = sig
        c = self.modulus()
        self._age += 1
        gain = self.alpha / (c * sim.dt)
        for d, target in self.targets.items():
            err = sig[d, d] - target
            self.integral[d] += self.trim * gain * err
            lim = self.max_rate
            self.integral[d] = min(max(self.integral[d], -lim), lim)
            self.rate[d] = min(max(gain * err + self.integral[d], -lim), lim)
        sim.set_strain_rate(self.rate)
        return sig

    def errors(self) -> dict:
        """Relative error of each controlled axis at the last update [-]."""
        if self.sigma is None:
            return {d: None for d in self.targets}
        return {d: float(self.sigma[d, d] / t - 1.0) for d, t in self.targets.items()}


def _settings(spec, dt, skin, rotation):
    return RunSettings(dt=dt, rotation=rotation, local_damping=spec.local_damping, skin=skin,
                       density_scale=spec.density_scale)


def _k_n(model, r50: float) -> float:
    # a pair of median grains: half the stiffness of one against a wall (force_scale is at 5 % overlap)
    return 0.5 * float(model.force_scale(r50)) / (0.05 * r50)


def prepare_periodic(spec: TriaxialSpec, domain=None, progress=None) -> Prepared:
    """The isotropic sample at p0 in a periodic cell (vcc.element.run step 1 without walls): the same jittered
    lattice and radius expansion, then the cell servo on all three axes with ``prep_friction`` until every
    normal stress is within ``stress_tolerance`` of p0 and the unbalanced ratio is below its limit (three
    checks in a row, 500 steps apart)."""
    t0 = time.perf_counter()
    d, radii, d50, (x, shrink, lo, hi), model, dt, skin = sample_grains(spec)
    box = Box(tuple(lo), tuple(hi), (True, True, True))
    if domain is not None:
        domain.set_box(box)      # the domain images and wraps with the cell's box
    sim = Simulation(Particles(x=x, radius=radii * shrink, density=spec.density), model,
                     _settings(spec, dt, skin, "free"), box=box, domain=domain, verbose=False, failure_path=None)
    expand_radii(sim, radii, shrink)
    s = sim.state
    p0 = spec.confining_stress
    d_mean = float(d.mean())
    max_rate = 1e-4 * d50 / dt / float(np.min(box.length))    # the walls' 1e-4 d50 per step, as a strain rate
    servo = CellServo(sim, {0: p0, 1: p0, 2: p0}, spec.servo_gain, max_rate, d_mean, _k_n(model, 0.5 * d50))
    steps, ok, check = 0, 0, 500
    while ok < 3:
        for _ in range(check):
            servo.update()
            sim.step()
        steps += check
        sig = servo.update()
        errs = servo.errors()
        on = all(abs(e) <= spec.stress_tolerance for e in errs.values())
        ok = ok + 1 if (on and unbalanced_ratio_cell(sim, sig, d_mean) <= spec.unbalanced_limit) else 0
        if progress:
            progress("prepare", steps, spec.max_prep_steps)
        if steps >= spec.max_prep_steps:
            raise RuntimeError(f"triaxial sample (periodic cell): not at p0 = {p0} Pa after {steps} steps "
                               f"(axis errors { {AXES[k]: round(v, 4) for k, v in errs.items()} }, unbalanced ratio "
                               f"{unbalanced_ratio_cell(sim, sig, d_mean):.2e}); raise TriaxialSpec.max_prep_steps "
                               "or stress_tolerance / unbalanced_limit")
    sim.set_strain_rate(np.zeros(3))          # the cell at rest: velocities back to the fluctuations
    sig = cell_stress(sim)
    lo, hi = np.asarray(sim.box.lo, float), np.asarray(sim.box.hi, float)
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * s.radius[: s.n_local] ** 3)
    keys = pair_keys(sim.pair_p, sim.pair_q, sim.n_pairs, s.gid, sim.copy_index(), sim.order)
    touching = np.any(sim.ht[: sim.n_pairs] != 0.0, axis=1)
    parts = sim.domain.allgather((keys[touching], sim.ht[: sim.n_pairs][touching]))
    keys = np.concatenate([p[0] for p in parts])
    ht = np.concatenate([p[1] for p in parts]) if len(keys) else np.zeros((0, 3))
    keys, first = np.unique(keys, return_index=True)
    ordered = [sim.ordered(k) for k in ("gid", "x", "v", "w", "radius")]
    if ordered[0] is None or len(ordered[0]) != spec.n_particles:
        ordered = sim.domain.allgather(ordered)[0]
    return Prepared(gid=ordered[0], x=ordered[1], v=ordered[2], w=ordered[3], radius=ordered[4], lo=lo, hi=hi,
                    keys=keys, ht=ht[first], dt=dt, skin=skin, d50=d50,
                    porosity=1.0 - solid / float(np.prod(hi - lo)), coordination=sim.contacts_per_particle(),
                    steps=steps, seconds=time.perf_counter() - t0,
                    stresses={a: float(sig[k, k]) for k, a in enumerate(AXES)})


def build_periodic(spec: TriaxialSpec, prep: Prepared, mu_r, psi, domain=None):
    """The shearing stage's simulation in the cell (as vcc.element.run.build_simulation, no walls)."""
    mode = spec.rotation_mode
    contact = _contact(spec, spec.friction, rolling=(mode == "resisted"))
    box = Box(tuple(prep.lo), tuple(prep.hi), (True, True, True))
    if domain is not None:
        domain.set_box(box)
    parts = Particles(x=prep.x, radius=prep.radius, density=spec.density, v=prep.v,
                      w=np.zeros_like(prep.w) if mode == "fixed" else prep.w, mu_r=mu_r,
                      psi=1.0 if psi is None else psi, gid=prep.gid)
    sim = Simulation(parts, contact, _settings(spec, prep.dt, prep.skin, mode),
                     box=box, domain=domain, verbose=False,
                     failure_path=None)
    s = sim.state
    mine = np.isin(prep.keys >> 32, s.gid[: s.n_local]) | np.isin(prep.keys & 0xFFFFFFFF, s.gid[: s.n_local])
    rebuild_with_history(sim, prep.keys[mine], prep.ht[mine], np.zeros_like(prep.ht[mine]))
    sim.scale_radii(1.0)
    sim.set_strain_rate(np.zeros(3))
    return sim


def _unwrap(x_wrapped, x_prev_unwrapped, length):
    """The continuous positions [m]: the wrapped ones plus the lattice vector that puts each nearest its last
    unwrapped position (grains move far less than half a cell between records)."""
    k = np.rint((x_prev_unwrapped - x_wrapped) / length[None, :])
    return x_wrapped + k * length[None, :]


def run_periodic(spec: TriaxialSpec, domain=None, progress=None, prepared: Prepared | None = None) -> TriaxialResult:
    """The drained triaxial test of ``spec`` in the periodic cell (module doc)."""
    prep = prepared if prepared is not None else prepare_periodic(spec, domain, progress)
    t0 = time.perf_counter()
    n = len(prep.gid)
    psi, mu_r = _rolling_friction(spec, n, 2.0 * prep.radius)
    sim = build_periodic(spec, prep, mu_r, psi, domain)
    dom = sim.domain
    p0 = spec.confining_stress
    rho = spec.density * spec.density_scale
    dt = sim.dt
    d_mean = float(np.mean(2.0 * prep.radius))
    k_n = _k_n(sim.contact, 0.5 * prep.d50)
    max_rate = 1e-4 * prep.d50 / dt / float(np.min(sim.box.length))
    hold = CellServo(sim, {0: p0, 1: p0, 2: p0}, spec.servo_gain, max_rate, d_mean, k_n)
    for _ in range(spec.hold_steps):
        hold.update()
        sim.step()
    l0 = sim.box.length.copy()
    rate = spec.strain_rate if spec.strain_rate is not None else shear_rate_for(spec.inertial_number, prep.d50, p0, rho)
    servo = CellServo(sim, {0: p0, 1: p0}, spec.servo_gain, max(max_rate, 10.0 * rate), d_mean, k_n,
                      trim=spec.servo_trim, fixed=(hold.rate[0], hold.rate[1], -rate))
    steps = int(math.ceil(-math.log(1.0 - spec.axial_strain_max) / (rate * dt)))
    every = max(1, steps // spec.n_records)
    solid = dom.sum_exact(4.0 / 3.0 * math.pi * sim.state.radius[: sim.state.n_local] ** 3)
    theta = np.zeros((n, 3))
    path = np.zeros(n)
    quat = np.zeros((n, 4))
    quat[:, 0] = 1.0

    def positions():
        xo = sim.ordered("x")
        if xo is None or len(xo) != n:
            xo = dom.allgather(xo)[0]
        return xo

    x_start = positions()
    unwrapped = x_start.copy()
    rec = {k: [] for k, _, _ in RECORD_COLUMNS}
    snaps = []
    lateral_errors = []

    def record(t, sig):
        nonlocal unwrapped
        length = sim.box.length
        ea = float(1.0 - length[2] / l0[2])
        ev = float(1.0 - np.prod(length) / np.prod(l0))
        s1, s3 = float(sig[2, 2]), 0.5 * float(sig[0, 0] + sig[1, 1])
        q, pm = s1 - s3, (s1 + 2.0 * s3) / 3.0
        rec["axial_strain"].append(ea)
        rec["volumetric_strain"].append(ev)
        rec["sigma1"].append(s1)
        rec["sigma3"].append(s3)
        rec["q"].append(q)
        rec["p"].append(pm)
        rec["stress_ratio"].append(q / pm if pm > 0 else np.nan)
        rec["inertial_number"].append(shear_inertial_number(rate, prep.d50, pm, rho) if pm > 0 else np.nan)
        rec["coordination"].append(sim.contacts_per_particle())
        rec["porosity"].append(1.0 - solid / float(np.prod(length)))
        rec["time"].append(t)
        compose_rotation(quat, _sum_ranks(dom, theta))
        theta[:] = 0.0
        snaps.append(rotation_angle(quat))
        unwrapped = _unwrap(positions(), unwrapped, length)

    record(0.0, servo.update())
    s = sim.state
    for k in range(1, steps + 1):
        sim.step()
        accumulate_rotation(s.n_local, s.w, s.gid, dt, theta, path)
        sig = servo.update()
        if k > every:   # the servo's first approach to the new rates is not "during shearing"
            lateral_errors.append(max(abs(e) for e in servo.errors().values()))
        if k % every == 0 or k == steps:
            record(k * dt, sig)
            if progress:
                progress("shear", k, steps)
    sim.run(0)
    path = _sum_ranks(dom, path)
    rotation = snaps[-1]
    x_end = unwrapped
    eq, _ = local_deviatoric_strain(x_start, x_end, spec.strain_radius * prep.d50)
    in_band = np.nan_to_num(eq, nan=0.0) > spec.band_threshold
    band = find_shear_band(x_start, eq, prep.d50, lengths=l0)
    band_kw = band.result_fields(rotation)
    result = assemble_result(spec, rec, snaps, in_band, rotation, path, eq, mu_r, x_start, x_end, prep, rate, dt,
                             steps, time.perf_counter() - t0, band_kw)
    # the lateral servo's largest relative error over the shearing, every step (checked by the tests)
    result.lateral_stress_error = float(max(lateral_errors)) if lateral_errors else float("nan")
    return result
