"""The step loop: kernels over plain arrays, orchestrated from Python once per step (never per particle)."""
from __future__ import annotations

import dataclasses
import hashlib
import math
import time
from dataclasses import dataclass

import numpy as np

from domain import Box, SerialDomain
from domain.rotation import COPY_SHIFT, KEY_GID_MASK, check_order

from vcc.engine.cell import cell_ghosts, cell_lengths_after, image_index, kick_cell, remap_velocity, wrap_cell
from vcc.engine.contact import ContactModel, LinearSpring, RollingResistance, ViscousDamping
from vcc.engine.crushing import (AREA_MODES, FILL, GID_LIMIT, N_FRAGMENTS, CrushingModel, broken, fragments,
                                 pair_stress, split_rows, wall_stress)
from vcc.engine.energy import EnergyBalance, EnergyLedger
from vcc.engine.errors import SimulationError
from vcc.engine.failure import write_state
from vcc.engine.forces import (E_SIZE, ENERGY_FIXED_POINT_BITS, FIXED_POINT_BITS, W_VR, W_VX, W_VZ,
                               WALL_FIXED_POINT_BITS, contact_counts, pair_energy, pair_forces, pair_rolling_energy,
                               wall_candidates, wall_energy, wall_forces, wall_motion)
from vcc.engine.integrate import ROT_FIXED, ROT_FREE, ROT_RESISTED, bad_particles, drift, kick, kick_work
from vcc.engine.neighbor import build_pairs, carry_history, contact_history, owned_first, spatial_order
from vcc.engine.particles import Particles
from vcc.engine.state import ParticleState, sphere_mass_inertia
from vcc.engine.timestep import critical_time_step
from vcc.engine.walls import CylinderWall, PlaneWall, Wall, WallReading

# the rotation modes, the one table (vcc.analysis.shape and the chamber job check names against it)
ROTATION_MODES = {"free": ROT_FREE, "fixed": ROT_FIXED, "resisted": ROT_RESISTED}
_NO_COPY = np.zeros(1, np.int64)   # the copy index without rotational periodicity (not read)
_NO_RATE = np.zeros(3)     # the velocity gradient of a box that does not deform [1/s]
_NO_ENERGY = np.zeros(E_SIZE, np.int64)     # what the force kernels add to when the ledger is off (nothing)
_NO_WALL_ENERGY = np.zeros((1, E_SIZE), np.int64)
PHASES = ("integrate", "halo", "neighbor", "pairs", "walls", "crushing")


@dataclass(frozen=True)
class RunSettings:
    """How to integrate. Every field is checked before any particle is made."""

    dt: float                                  # time step [s]
    gravity: tuple = (0.0, 0.0, 0.0)           # [m/s^2]
    rotation: str = "free"                     # "free", "resisted" (rolling resistance) or "fixed"
    local_damping: float = 0.0                 # PFC local damping alpha in [0, 1) [-]
    skin: float | None = None                  # neighbour skin [m]; default 0.1 x smallest diameter
    density_scale: float = 1.0                 # multiply masses and inertias (larger stable dt) [-]
    max_initial_overlap: float = 0.05          # largest overlap / smaller radius allowed at start [-]
    v_limit: float | None = None               # runaway speed [m/s]; default 1 radius per 2 steps
    class_ratio: float = 2.0                   # radius ratio within one neighbour size class [-]
    sort_every: int = 20                       # spatially sort particles every this many rebuilds [-]
    sort_min_particles: int = 4096             # ...when a rank owns at least this many (smaller ones fit cache)

    def __post_init__(self):
        def fail(field, allowed):
            raise ValueError(f"RunSettings.{field} = {getattr(self, field)!r} is not allowed: {allowed}")
        if not (isinstance(self.dt, (int, float)) and math.isfinite(self.dt) and self.dt > 0):
            fail("dt", "must be a time step > 0 [s]")
        if self.rotation not in ROTATION_MODES:
            fail("rotation", f"one of {sorted(ROTATION_MODES)}")
        if not (0.0 <= self.local_damping < 1.0):
            fail("local_damping", "must lie in [0, 1)")
        if self.skin is not None and not (self.skin > 0):
            fail("skin", "must be > 0 [m]")
        if not (self.density_scale > 0):
            fail("density_scale", "must be > 0")
        if not (self.max_initial_overlap > 0):
            fail("max_initial_overlap", "must be > 0")
        if self.class_ratio < 1.2:
            fail("class_ratio", "must be >= 1.2")
        if len(tuple(self.gravity)) != 3:
            fail("gravity", "three components [m/s^2]")


class Simulation:
    """A DEM run: particles, contact model, walls, box, and the step loop."""

    def __init__(self, particles: Particles, contact: ContactModel, settings: RunSettings,
                 walls: tuple[Wall, ...] = (), box: Box | None = None, wall_contact: ContactModel | None = None,
                 domain=None, verbose: bool = True, failure_path: str | None = "vcc_failure.h5",
                 distributed: bool = False, crushing: CrushingModel | None = None, energy: bool = False,
                 rotational_order: int = 1):
        """``particles``: every particle, the same on every rank; or, with ``distributed``, this rank's disjoint
        part of them (a restart reading its slice of a checkpoint: memory O(N/P)), the global figures (sizes,
        masses, count) then coming from reductions over the ranks. ``crushing``: grain crushing
        (vcc.engine.crushing; off by default, see set_crushing). ``energy``: keep the energy ledger from the
        start (vcc.engine.energy; off by default: it costs time, see start_energy_accounting).
        ``rotational_order`` n (1, 2, 4): the particles fill the wedge of 2 pi / n about the z axis, periodic
        under turns of 2 pi / n (domain.rotation; a chamber sector without symmetry planes)."""
        self.settings = settings
        self.contact = contact
        self.walls = list(walls)
        self.box = box
        self.domain = domain if domain is not None else SerialDomain(box)
        self.order = check_order(rotational_order)
        if self.order > 1 and box is not None and any(box.periodic):
            raise ValueError(f"rotational_order = {rotational_order} is not allowed with a periodic box: a wedge "
                             "is periodic about the z axis only")
        self.domain.set_rotation(self.order)
        self.verbose = verbose and self.domain.rank == 0
        self.failure_path = failure_path
        rot = ROTATION_MODES[settings.rotation]
        if rot == ROT_RESISTED and contact.rolling is None:
            raise ValueError("RunSettings.rotation = 'resisted' is not allowed without ContactModel.rolling: "
                             "give a RollingResistance, or choose rotation 'free' or 'fixed'")
        if rot != ROT_RESISTED and contact.rolling is not None:
            raise ValueError(f"RunSettings.rotation = {settings.rotation!r} is not allowed with "
                             "ContactModel.rolling set: rolling resistance needs rotation 'resisted'")
        self.rotation = rot
        self.params = contact.pack()
        wc = wall_contact if wall_contact is not None else contact
        self.wall_params = np.zeros((max(len(self.walls), 1), self.params.size))
        self.wall_contact = wc
        for k, wall in enumerate(self.walls):
            self.wall_params[k] = self._wall_model(wall).pack()

        # --- state ---
        n = len(particles)
        s = ParticleState(int(n * 1.15) + 16, n_walls=len(self.walls))
        s.n_local = n
        mass, inertia = sphere_mass_inertia(particles.radius, particles.density)
        for name, value in (("gid", particles.gid), ("x", particles.x), ("v", particles.v), ("w", particles.w),
                            ("radius", particles.radius), ("mass", mass * settings.density_scale),
                            ("inertia", inertia * settings.density_scale), ("mu_r", particles.mu_r),
                            ("psi", particles.psi), ("zone", particles.zone)):
            getattr(s, name)[:n] = value
        if rot == ROT_FIXED:
            s.w[:n] = 0.0
        self.state = s
        # every rank is handed the same particles: global figures come from the full set (or, distributed,
        # from reductions of each rank's part: min as -max of -x, exact)
        def low(a):
            v = float(a.min()) if len(a) else math.inf
            return -self.domain.max(-v) if distributed else v

        def high(a):
            v = float(a.max()) if len(a) else -math.inf
            return self.domain.max(v) if distributed else v

        n_global = int(self.domain.sum_int(np.array([n], np.int64))[0]) if distributed else n
        if n_global == 0:
            raise ValueError("Particles has no particle: at least one is needed")
        if self.order > 1 and high(particles.gid) > KEY_GID_MASK:
            raise ValueError(f"Particles.gid up to {int(high(particles.gid))} is not allowed with rotational_order "
                             f"{self.order}: global ids must stay below 2^{COPY_SHIFT} (contact-history keys)")
        r_min, r_max = low(particles.radius), high(particles.radius)
        self.skin = settings.skin if settings.skin is not None else 0.2 * r_min
        self._size_dependent(r_min, r_max)
        self.n_global = n_global
        self.inv_q = np.zeros(0)
        self.trow = np.zeros(0, np.int32)
        # time step
        m_min = low(mass * settings.density_scale)
        i_min = low(inertia * settings.density_scale)
        self.mass_min, self.inertia_min = m_min, i_min   # [kg], [kg m^2]: critical time steps of added walls
        rho_min = low(particles.density * settings.density_scale)
        self.rho_min = rho_min
        self.dt_critical, governed, _ = self._critical(self.walls)
        self.dt = settings.dt
        if self.dt > self.dt_critical:
            raise ValueError(f"RunSettings.dt = {self.dt:.4g} s is not allowed: above the critical time step "
                             f"{self.dt_critical:.4g} s of this packing and contact model ({governed}; use <= "
                             f"{0.2 * self.dt_critical:.3g} s, i.e. a safety factor 0.2)")
        self.v_limit = settings.v_limit if settings.v_limit is not None else 0.5 * self.r_min / self.dt
        self.gravity = np.asarray(settings.gravity, float)
        if self.verbose:
            print(f"vcc: {n_global} particles, radius {self.r_min:.4g}-{self.r_max:.4g} m, "
                  f"{len(self.class_rmax)} size class(es); dt = {self.dt:.4g} s = "
                  f"{self.dt / self.dt_critical:.3f} x critical {self.dt_critical:.4g} s")
        # contacts
        self.pair_p = np.zeros(0, np.int32)
        self.pair_q = np.zeros(0, np.int32)
        self.ht = np.zeros((0, 3))
        self.hr = np.zeros((0, 3))
        self.n_pairs = 0
        self.n_owned_pairs = 0
        self.n_contacts = 0
        self.step_count = 0
        self.time = 0.0
        self.rebuilds = 0
        self.wall_acc = np.zeros((max(len(self.walls), 1), 5), np.int64)
        self.wall_n = np.zeros(max(len(self.walls), 1), np.int64)
        # particle-wall candidates (vcc.engine.forces.wall_candidates), rebuilt with the pair list and whenever a
        # wall has moved half a skin since the last build: the wall loop costs the grains near walls only
        self.wall_cand_i = np.zeros(0, np.int32)
        self.wall_cand_w = np.zeros(0, np.int32)
        self.n_wall_candidates = 0
        self.wall_list_builds = 0
        self.wall_reach = 1.5        # [skins] the candidates' gap bound (see _build_wall_candidates); inf: all pairs
        self._wall_table0 = None
        self.phase_seconds = dict.fromkeys(PHASES, 0.0)
        self._force_failure = []
        self.energy = None           # the energy ledger (vcc.engine.energy) while accounting runs
        # the deforming periodic cell (vcc.engine.cell), off until set_strain_rate: its diagonal velocity
        # gradient [1/s], centre [m], the lengths [m] at the last neighbour build, the ghosts' lattice indices
        self.cell_rate = None
        self._cell_centre = None
        self._cell_build_length = None
        self._cell_image = np.zeros((0, 3), np.int64)
        # grain crushing (vcc.engine.crushing), off unless set_crushing: grains broken so far and the checks
        # that broke some, as (step, count)
        self.crushing = None
        self.crushed = 0
        self.crush_events = []
        if self.domain.size > 1:
            self._warm_compile_rank0_first()
        self.domain.setup(s, self.interaction_range, distributed=distributed)
        self._rebuild(first=True)
        self._check_initial_overlap()
        # forces of the initial state; dt = 0 so that no contact history advances before time does
        self._compute_forces(dt=0.0)
        self._check_force_failure()
        if crushing is not None:
            self.set_crushing(crushing)
        if energy:
            self.start_energy_accounting()

    def _wall_model(self, wall):
        m = wall.contact if wall.contact is not None else self.wall_contact
        return m if wall.friction is None else m.with_friction(wall.friction)

    def _force_scale(self, radius):
        """Force [N] at 5 % overlap of a grain of ``radius`` [m]: the largest over the grain law and the walls
        with a contact model of their own (a stiff penetrometer), so the fixed-point range covers both."""
        scale = self.contact.force_scale(radius)
        for wall in self.walls:
            if wall.contact is not None:
                scale = np.maximum(scale, wall.contact.force_scale(radius))
        return scale

    def critical_time_step(self, extra_walls=()) -> float:
        """Critical time step [s] of the current packing (sizes change in radius expansion) and contact models,
        the walls' own included (and those of ``extra_walls``, about to be added): vcc.engine.timestep."""
        return self._critical(list(self.walls) + list(extra_walls))[0]

    def _critical(self, walls):
        contacts = {"grain contact": self.contact}
        for wall in walls:
            contacts[f"wall {wall.name}"] = self._wall_model(wall)
        inertia = None if self.rotation == ROT_FIXED else self.inertia_min
        return critical_time_step(contacts, self.mass_min, self.r_min, self.r_max, inertia, self.rho_min)

    def set_time_step(self, dt: float) -> None:
        """Change the time step [s] between steps (after radius expansion the grains are heavier and the
        stable step longer); refused above the critical time step."""
        crit = self.critical_time_step()
        if not (math.isfinite(dt) and 0 < dt <= crit):
            raise ValueError(f"time step = {dt!r} s is not allowed: must lie in (0, {crit:.4g}] s, the critical "
                             "time step of the current packing")
        self.dt_critical = crit
        self.dt = float(dt)
        self.settings = dataclasses.replace(self.settings, dt=self.dt)   # what a checkpoint saves
        if self.settings.v_limit is None:
            self.v_limit = 0.5 * self.r_min / self.dt

    def add_walls(self, walls) -> None:
        """Add walls to a running simulation (the penetrometer after consolidation). They act from the next
        force evaluation on; their contact model (``wall.contact`` or the simulation's wall contact) must keep
        the time step below its critical value."""
        walls = list(walls)
        if not walls:
            return
        s = self.state
        crit, label, _ = self._critical(walls)
        if self.dt > crit:
            raise ValueError(f"{label!r}: the time step {self.dt:.4g} s is above the critical time step "
                             f"{crit:.4g} s of its contacts with the lightest grain: lower dt or the wall's "
                             "stiffness (give the wall's contact model to the time step: vcc.engine.timestep)")
        n_old = len(self.walls)
        self.walls.extend(walls)
        n_new = len(self.walls)
        params = np.zeros((n_new, self.params.size))
        params[:n_old] = self.wall_params[:n_old]
        for k, wall in enumerate(walls):
            params[n_old + k] = self._wall_model(wall).pack()
        self.wall_params = params
        s.add_walls(n_new)
        if self.energy is not None:
            self.energy.add_walls(n_new - n_old)   # no contacts yet: their last reading is zero
        self.wall_acc = np.zeros((n_new, 5), np.int64)
        self.wall_n = np.zeros(n_new, np.int64)
        self._wall_table0 = None
        # the new walls may widen the fixed-point range: re-express the last forces in the new quanta
        inv_q = 2.0**FIXED_POINT_BITS / self._force_scale(s.radius[: s.n_local])
        if not np.array_equal(inv_q, self.inv_q):
            ratio = (inv_q / self.inv_q)[:, None]
            s.f_int[: s.n_local] = np.rint(s.f_int[: s.n_local] * ratio).astype(np.int64)
            s.t_int[: s.n_local] = np.rint(s.t_int[: s.n_local] * ratio).astype(np.int64)
            self._set_quanta(inv_q)
        self._size_dependent(self.r_min, self.r_max)

    def _size_dependent(self, r_min: float, r_max: float) -> None:
        """Everything derived from the global radius range [m]: size classes, ranges, wall quanta."""
        self.r_min, self.r_max = r_min, r_max
        self.interaction_range = 2.0 * r_max + self.skin
        if self.box is not None:
            self.box.check_interaction_range(self.interaction_range)
        ratio = self.settings.class_ratio
        n_cls = int(math.floor(math.log(r_max / r_min) / math.log(ratio) + 1e-12)) + 1
        self.class_rmax = np.minimum(r_min * ratio ** np.arange(1, n_cls + 1), r_max)
        # fixed-point quanta of the wall sums (particles have their own, see forces.py)
        f_scale = self._force_scale(r_max)
        self.q_wall = f_scale * 2.0**-WALL_FIXED_POINT_BITS                  # [N]
        self.q_stiff = f_scale / (0.05 * r_max) * 2.0**-WALL_FIXED_POINT_BITS  # [N/m]

    # ------------------------------------------------------------------ scheduled changes between steps
    def scale_radii(self, factor) -> None:
        """Multiply every owned radius by ``factor`` [-] (scalar or one per owned row), at constant density.

        Radius expansion for specimen generation. Collective; call between steps. The neighbour list is
        rebuilt and the forces re-evaluated without advancing contact history.
        """
        s = self.state
        n = s.n_local
        f = np.broadcast_to(np.asarray(factor, float), (n,))
        if not np.all(f > 0):
            raise ValueError(f"scale_radii factor = {factor!r} is not allowed: must be > 0")
        before = self._total_energy() if self.energy is not None else 0.0
        s.radius[:n] *= f
        s.mass[:n] *= f**3
        s.inertia[:n] *= f**5
        lo_hi = self.domain.max_array(np.array([-s.radius[:n].min(initial=np.inf), s.radius[:n].max(initial=0.0),
                                                -s.mass[:n].min(initial=np.inf), -s.inertia[:n].min(initial=np.inf)]))
        self.mass_min, self.inertia_min = -float(lo_hi[2]), -float(lo_hi[3])
        self._size_dependent(-float(lo_hi[0]), float(lo_hi[1]))
        self._rebuild()
        self._compute_forces(dt=0.0)
        self._check_force_failure()
        if self.energy is not None:   # energy put in by growing the grains, not by any force: a work-in term
            self.energy.add_jump("radius_change", self._total_energy() - before)

    def map_positions(self, stretch, origin) -> None:
        """Move every owned grain affinely, x <- origin + stretch * (x - origin) (``stretch`` [-]: three
        factors, one per axis; ``origin`` [m]), velocities, spins and contact histories kept.

        A homogeneous compression of a walled specimen (vcc.chamber.specimen: the walls move by the same map):
        every grain moves with the strain field instead of waiting for the walls' push to travel through a
        loose packing, which compacts it from its boundaries inwards and leaves the middle loose. Collective;
        call between steps; not for a periodic box (its cell deforms with set_strain_rate). The neighbour list
        is rebuilt and the forces re-evaluated without advancing contact history; the energy ledger books the
        change as a work-in term ('affine_map')."""
        stretch = np.asarray(stretch, float)
        origin = np.asarray(origin, float)
        if stretch.shape != (3,) or not np.all(np.isfinite(stretch)) or not np.all(stretch > 0):
            raise ValueError(f"map_positions stretch = {stretch!r} is not allowed: three finite factors > 0 [-]")
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise ValueError(f"map_positions origin = {origin!r} is not allowed: a finite point [m]")
        if self.box is not None and any(self.box.periodic):
            raise ValueError("map_positions: this simulation has a periodic box; deform it with set_strain_rate")
        s = self.state
        n = s.n_local
        before = self._total_energy() if self.energy is not None else 0.0
        s.x[:n] = origin + stretch * (s.x[:n] - origin)
        self._rebuild()
        self._compute_forces(dt=0.0)
        self._check_force_failure()
        if self.energy is not None:
            self.energy.add_jump("affine_map", self._total_energy() - before)

    # ------------------------------------------------------------------ deforming periodic cell
    def set_strain_rate(self, rate) -> None:
        """Deform the periodic box homogeneously at the diagonal velocity gradient ``rate`` = (D_x, D_y, D_z) [1/s]
        (tension positive: dL/dt = D L), from the next step on, about the box's centre (vcc.engine.cell: grains
        keep lab-frame velocities; images move with the cell; a change of rate is applied to every grain's
        velocity at once, v += (D' - D)(x - c)). A non-zero rate needs a periodic axis. Collective: every rank
        passes the same values; call between steps. Once called the box is the cell's (``sim.box`` follows it)
        until the end of the run; a rate of zero holds it still."""
        rate = np.asarray(rate, float)
        if rate.shape != (3,) or not np.all(np.isfinite(rate)):
            raise ValueError(f"strain rate = {rate!r} is not allowed: three finite numbers (D_x, D_y, D_z) [1/s]")
        if self.box is None:
            raise ValueError("set_strain_rate needs a periodic box (Simulation(box=Box(..., periodic=...))): "
                             "this simulation has none")
        bad = [("xyz"[d], float(rate[d])) for d in range(3) if rate[d] != 0.0 and not self.box.periodic[d]]
        if bad:
            raise ValueError(f"strain rate along {bad} is not allowed: the box is not periodic on that axis "
                             f"(periodic = {tuple(self.box.periodic)}); walls confine it")
        if self.walls:
            raise ValueError("set_strain_rate is not allowed with walls: a deforming periodic cell has none "
                             f"({[w.name for w in self.walls]})")
        if self.energy is not None:
            raise ValueError("set_strain_rate is not allowed while the energy ledger runs: the work a deforming "
                             "cell does through its faces is not accounted (stop_energy_accounting first)")
        s = self.state
        if self.cell_rate is None:       # the cell takes over the box: its ghosts' lattice indices
            lo, hi = np.asarray(self.box.lo, float), np.asarray(self.box.hi, float)
            self._cell_centre = 0.5 * (lo + hi)
            self.cell_rate = np.zeros(3)
            self._cell_build_length = self.box.length
            self._cell_image = np.zeros((s.n_ghost, 3), np.int64)
            image_index(s.n_local, s.n_ghost, s.shift, self._cell_build_length, self._cell_image)
        remap_velocity(s.n_local, s.x, s.v, rate - self.cell_rate, self._cell_centre)
        self.cell_rate = rate.copy()

    def _advance_cell(self) -> float:
        """One step of the cell's lengths; returns how far [m] an image's shift has moved since the last build."""
        length = cell_lengths_after(self.box.length, self.cell_rate, self.dt)
        c = self._cell_centre
        box = Box(tuple(c - 0.5 * length), tuple(c + 0.5 * length), tuple(self.box.periodic))
        box.check_interaction_range(self.interaction_range)
        self.box = box
        self.domain.set_box(box)
        return float(np.sqrt(np.sum((box.length - self._cell_build_length) ** 2)))

    @property
    def cell_volume(self) -> float:
        """Volume of the box [m^3] (the deforming cell's current one)."""
        if self.box is None:
            raise ValueError("cell_volume: this simulation has no box")
        return float(np.prod(self.box.length))

    def set_friction(self, mu: float) -> None:
        """Change the particle-particle sliding friction [-] (e.g. reduced while a specimen is made)."""
        self.contact = self.contact.with_friction(mu)
        self.params = self.contact.pack()

    # ------------------------------------------------------------------ grain crushing
    def fragment_time_step(self, model: CrushingModel, extra_walls=()) -> float:
        """Critical time step [s] once grains break under ``model``: the current packing's, and that of the
        smallest fragment it can make (CrushingModel.smallest_fragment_radius, at the lightest density over
        the fragments' fill, vcc.engine.crushing: a lower bound of every fragment's mass), against the walls and
        ``extra_walls`` (about to be added: the penetrometer)."""
        r_f = min(model.smallest_fragment_radius(self.r_min, self.r_max), self.r_min)
        if r_f <= 0.0:
            return 0.0
        m_f = 4.0 / 3.0 * math.pi * r_f**3 * self.rho_min / FILL
        contacts = {"grain contact": self.contact}
        for wall in list(self.walls) + list(extra_walls):
            contacts[f"wall {wall.name}"] = self._wall_model(wall)
        inertia = None if self.rotation == ROT_FIXED else min(self.inertia_min, 0.4 * m_f * r_f**2)
        return critical_time_step(contacts, min(self.mass_min, m_f), r_f, self.r_max, inertia, self.rho_min)[0]

    def set_crushing(self, model: CrushingModel | None) -> None:
        """Switch grain crushing on (a vcc.engine.crushing.CrushingModel) or off (None) from the next step.

        Every ``model.check_every`` steps and at every neighbour rebuild, a grain whose largest contact stress
        reaches its Weibull strength is split into 14 fragments (vcc.engine.crushing). Refused when the time
        step is above the critical one of the smallest fragment the model can make (fragment_time_step):
        lower it first (set_time_step) or raise the model's limit_diameter. Collective; between steps."""
        if model is None:
            self.crushing = None
            return
        if not isinstance(model, CrushingModel):
            raise ValueError(f"crushing = {model!r} is not allowed: a vcc.engine.crushing.CrushingModel or None")
        model.e_star(self.contact)          # refused here (not at the first check) when it has none
        crit = self.fragment_time_step(model)
        if self.dt > crit:
            raise ValueError(f"CrushingModel.limit_diameter = {model.limit_diameter!r} m is not allowed with the "
                             f"time step {self.dt:.4g} s: fragments down to radius "
                             f"{model.smallest_fragment_radius(self.r_min, self.r_max):.4g} m need <= {crit:.4g} s "
                             "(lower the time step, sim.set_time_step, or raise the limit diameter; 0 lets grains "
                             "break without end)")
        self.crushing = model

    def grain_stress(self, model: CrushingModel | None = None) -> np.ndarray:
        """Characteristic stress [Pa] of each owned grain, the largest F_n / A over its grain and wall contacts
        (vcc.engine.crushing eq. 1, with ``model``'s area measure; default the simulation's crushing model) at the
        positions of the last halo refresh (after a step: the current ones)."""
        m = model if model is not None else self.crushing
        if m is None:
            raise ValueError("grain_stress: no CrushingModel given and crushing is off (set_crushing)")
        e_star = m.e_star(self.contact)
        s = self.state
        sigma = np.zeros(s.n_local)
        mode = AREA_MODES[m.area]
        pair_stress(self.pair_p, self.pair_q, self.n_pairs, s.x, s.shift, s.radius, self.trow, self.params, mode,
                    e_star, sigma)
        if self.walls:
            table = np.array([w.pack() for w in self.walls])
            t0w = self._wall_table0
            if t0w is None or t0w.shape != table.shape or wall_motion(table, t0w) > 0.5 * self.skin:
                self._build_wall_candidates(table)
            wall_stress(self.n_wall_candidates, self.wall_cand_i, self.wall_cand_w, s.x, s.radius, table,
                        self.wall_params, mode, e_star, sigma)
        return sigma

    def _crush(self) -> bool:
        """Collective crushing check (vcc.engine.crushing): the owned grains whose characteristic stress reaches
        their strength are split on their rank, new ids are given in the order of the parents' ids over all
        ranks, and the neighbour list is rebuilt without the parents' contact histories. Returns whether any
        grain broke (then the caller evaluates the forces)."""
        s = self.state
        m = self.crushing
        t0 = time.perf_counter()
        # ghosts at this step's positions (a check between rebuilds comes before the step's halo refresh)
        self.domain.refresh_halo(s)
        if self.cell_rate is not None:
            cell_ghosts(s.n_local, s.n_ghost, self._cell_image, self.box.length, s.shift)
        sigma = self.grain_stress(m)
        n = s.n_local
        rows = broken(m, n, s.gid, s.radius, s.zone, sigma)
        parents = np.sort(np.concatenate(self.domain.allgather(s.gid[rows].astype(np.int64))))
        if len(parents) == 0:
            self.phase_seconds["crushing"] += time.perf_counter() - t0
            return False
        before = self._total_energy() if self.energy is not None else 0.0
        top = int(self.domain.max(float(s.gid[:n].max(initial=0))))
        if top + 1 + N_FRAGMENTS * len(parents) >= GID_LIMIT:
            raise SimulationError(f"step {self.step_count}: crushing {len(parents)} grains would need global ids "
                                  f"beyond {GID_LIMIT - 1}", self.step_count, list(parents[:20]), None)
        first = top + 1 + N_FRAGMENTS * np.searchsorted(parents, s.gid[rows]).astype(np.int64)
        history = contact_history(self.pair_p, self.pair_q, self.n_pairs, s.gid, self.copy_index(), self.order,
                                      self.ht, self.hr)
        split_rows(s, rows, first, m.seed)
        n = s.n_local
        ext = self.domain.max_array(np.array([-s.radius[:n].min(initial=np.inf), s.radius[:n].max(initial=0.0),
                                              -s.mass[:n].min(initial=np.inf), -s.inertia[:n].min(initial=np.inf)]))
        self.mass_min, self.inertia_min = -float(ext[2]), -float(ext[3])
        self._size_dependent(-float(ext[0]), float(ext[1]))
        self.n_global += (N_FRAGMENTS - 1) * len(parents)
        crit = self.critical_time_step()
        if self.dt > crit:
            raise SimulationError(f"step {self.step_count}: fragments made the critical time step {crit:.4g} s, "
                                  f"below the time step {self.dt:.4g} s", self.step_count, list(parents[:20]), None)
        self.dt_critical = crit
        self.phase_seconds["crushing"] += time.perf_counter() - t0
        self._rebuild(history=history)
        if self.energy is not None:   # the split's change of kinetic + elastic energy (dropped springs, spin, ...)
            self.energy.add_jump("crushing", self._total_energy() - before)
        self.crushed += len(parents)
        self.crush_events.append((self.step_count, len(parents)))
        return True

    # ------------------------------------------------------------------ neighbour list
    def _rebuild(self, first: bool = False, wrap_positions: bool = True, history=None) -> None:
        """Neighbour build. history: (keys, ht, hr) to carry over instead of the current pair table's
        (a restart hands over the checkpointed contacts)."""
        s = self.state
        t0 = time.perf_counter()
        if self.energy is not None:
            self.energy.prev_valid = False    # rows may move: the kept half-step velocities no longer match
        if history is None:
            # only the pairs in contact carry history: the rest start from zero in any case
            history = contact_history(self.pair_p, self.pair_q, self.n_pairs, s.gid, self.copy_index(), self.order,
                                      self.ht, self.hr)
        self.ht = self.hr = None   # peak memory is at rebuilds: drop what is no longer needed as early as possible
        # rows are permuted for memory locality: address particles by global id (sim.ordered), not by row
        if self.settings.sort_every and s.n_local >= self.settings.sort_min_particles \
                and (first or self.rebuilds % self.settings.sort_every == 0):
            s.permute_local(spatial_order(s.x, s.n_local, 2.0 * self.r_min + self.skin))
        t1 = time.perf_counter()
        if self.cell_rate is not None and wrap_positions:
            # a grain re-entering through the opposite face takes the image's velocity (vcc.engine.cell)
            wrap_cell(s.n_local, s.x, s.v, np.asarray(self.box.lo, float), np.asarray(self.box.hi, float),
                      np.asarray(self.box.periodic, np.bool_), self.cell_rate)
        history = self.domain.rebuild_halo(s, self.r_max, self.skin, history,
                                           work=None if first else self._work, wrap_positions=wrap_positions)
        if self.cell_rate is not None:
            self._cell_build_length = self.box.length
            self._cell_image = np.zeros((s.n_ghost, 3), np.int64)
            image_index(s.n_local, s.n_ghost, s.shift, self._cell_build_length, self._cell_image)
            cell_ghosts(s.n_local, s.n_ghost, self._cell_image, self._cell_build_length, s.shift)
        old_keys, old_ht, old_hr = history
        ghost_owner = self.domain.ghost_owner
        t2 = time.perf_counter()
        cls_all = size_classes_of(s.radius[: s.n_total], self.r_min, self.settings.class_ratio,
                                  len(self.class_rmax))
        # capacity: the last count and a margin (the first build guesses 8 per particle); too small only
        # costs a second build, never a pair
        cap = int(1.1 * self.n_pairs) + 1024 if self.n_pairs else 8 * s.n_local + 64
        self.pair_p = self.pair_q = None
        while True:
            pp = np.empty(cap, np.int32)
            pq = np.empty(cap, np.int32)
            count = build_pairs(s.x, s.shift, s.radius, s.gid, cls_all, self.class_rmax, s.n_local, s.n_total,
                                ghost_owner, self.skin, pp, pq)
            if count <= cap:
                break
            cap = int(count * 1.15) + 64   # grow and build again: no pair is dropped
        if cap > int(1.3 * count) + 2048:   # the first guess: keep a margin, return the rest
            keep = int(1.1 * count) + 1024
            pp, pq = pp[:keep].copy(), pq[:keep].copy()
        # pairs among owned particles first: they can be evaluated while the halo is in flight
        self.n_owned_pairs = owned_first(pp, pq, count, s.n_local)
        ht = np.empty((count, 3))
        hr = np.empty((count, 3))
        carry_history(old_keys, old_ht, old_hr, pp, pq, count, s.gid, self.copy_index(), self.order, ht, hr)
        del history, old_keys, old_ht, old_hr
        self.pair_p, self.pair_q, self.ht, self.hr, self.n_pairs = pp, pq, ht, hr, count
        if wrap_positions:
            s.x0[: s.n_local] = s.x[: s.n_local]
        # the row that keeps the sums of each particle row: itself, the imaged row, or -1 (another rank's)
        self.trow = np.concatenate([np.arange(s.n_local, dtype=np.int32), ghost_owner[: s.n_ghost].astype(np.int32)])
        self._set_quanta(2.0**FIXED_POINT_BITS / self._force_scale(s.radius[: s.n_local]))
        self.rebuilds += 0 if first else 1
        self._wall_table0 = None     # rows moved and particles may have migrated: the wall list is rebuilt
        t3 = time.perf_counter()
        self.phase_seconds["halo"] += t2 - t1
        self.phase_seconds["neighbor"] += (t1 - t0) + (t3 - t2)

    def copy_index(self) -> np.ndarray:
        """The copy of its grain each row stands for (domain.rotation): its turn count, plus a rotational
        image's steps; a one-element zero without rotational periodicity (the kernels do not read it then)."""
        s = self.state
        if self.order == 1:
            return _NO_COPY
        c = s.turns[: s.n_total].astype(np.int64)
        c[s.n_local:] += self.domain.ghost_turn[: s.n_ghost]
        return c % self.order

    def _set_quanta(self, inv_q: np.ndarray) -> None:
        """Inverse force quanta [1/N] of the owned particles, and their inverse torque quanta [1/(N m)]
        (inv_q / radius, divided once here instead of once per contact)."""
        self.inv_q = inv_q
        self.inv_qt = inv_q / self.state.radius[: self.state.n_local]

    def _work(self) -> np.ndarray:
        """Estimated work of each owned particle: 1 + its candidate pairs (for load balancing)."""
        n = self.state.n_local
        p, q = self.pair_p[: self.n_pairs], self.pair_q[: self.n_pairs]
        w = 1.0 + np.bincount(p[p < n], minlength=n)[:n] + np.bincount(q[q < n], minlength=n)[:n]
        return w.astype(float)

    def _warm_compile_rank0_first(self) -> None:
        """Let rank 0 fill numba's cache before the other ranks compile, so ranks never race on it."""
        if self.domain.rank == 0:
            warm_compile()
        self.domain.barrier()

    def _check_initial_overlap(self) -> None:
        s = self.state
        # in slices of the list: whole-list temporaries (n_pairs x 3 each) were the peak of memory at start
        n_bad, worst, worst_k = 0, -np.inf, -1
        step = 1 << 16
        for k0 in range(0, self.n_pairs, step):
            p = self.pair_p[k0: min(k0 + step, self.n_pairs)]
            q = self.pair_q[k0: min(k0 + step, self.n_pairs)]
            d = (s.x[q] - s.x[p]) + (s.shift[q] - s.shift[p])
            dist = np.sqrt((d * d).sum(axis=1))
            ratio = (s.radius[p] + s.radius[q] - dist) / np.minimum(s.radius[p], s.radius[q])
            bad = ratio > self.settings.max_initial_overlap
            if bad.any():
                n_bad += int(bad.sum())
                k = int(np.argmax(np.where(bad, ratio, -np.inf)))
                if ratio[k] > worst:
                    worst, worst_k = float(ratio[k]), k0 + k
        msg = None
        if n_bad:
            gi, gj = s.gid[self.pair_p[worst_k]], s.gid[self.pair_q[worst_k]]
            msg = (
                f"initial overlap of particles {gi} and {gj} is {worst:.3g} x the smaller "
                f"radius, which is not allowed: RunSettings.max_initial_overlap = "
                f"{self.settings.max_initial_overlap} ({n_bad} pair(s) exceed it on this rank)")
        msgs = [m for m in self.domain.allgather(msg) if m]
        if msgs:
            raise ValueError(msgs[0])

    # ------------------------------------------------------------------ forces
    def _compute_forces(self, dt: float | None = None, overlap_halo: bool = False) -> None:
        s = self.state
        dt = self.dt if dt is None else dt
        n = s.n_local
        t0 = time.perf_counter()
        s.f_int[:n] = 0
        s.t_int[:n] = 0
        args = (s.x, s.shift, s.v, s.w, s.radius, s.mass, s.mu_r, self.trow, self.params,
                self.ht, self.hr, dt, s.f_int, s.t_int, self.inv_q, self.inv_qt)
        # the pairs among owned particles come first (zero shifts): evaluated while the halo is in flight
        split = self.n_owned_pairs
        rate = self.cell_rate if self.cell_rate is not None else _NO_RATE
        led = self.energy
        energy = led is not None and dt > 0.0
        e_pairs = np.zeros(E_SIZE, np.int64) if energy else _NO_ENERGY
        inv_qe = led.inv_q if energy else 0.0
        nc, bad = pair_forces(self.pair_p, self.pair_q, 0, split, *args, False, rate, energy, e_pairs, inv_qe)
        if overlap_halo:
            th = time.perf_counter()
            self.domain.finish_refresh(s)
            self.phase_seconds["halo"] += time.perf_counter() - th
            t0 += time.perf_counter() - th
        nc2, bad2 = pair_forces(self.pair_p, self.pair_q, split, self.n_pairs, *args, True, rate, energy, e_pairs,
                                inv_qe)
        self.n_contacts = nc + nc2
        bad = bad if bad >= 0 else bad2
        t1 = time.perf_counter()
        wbad = -1
        if self.walls:
            table = np.array([w.pack() for w in self.walls])
            t0w = self._wall_table0
            if t0w is None or t0w.shape != table.shape or wall_motion(table, t0w) > 0.5 * self.skin:
                self._build_wall_candidates(table)
            self.wall_acc[:] = 0
            self.wall_n[:] = 0
            e_walls = np.zeros((len(self.walls), E_SIZE), np.int64) if energy else _NO_WALL_ENERGY
            wbad = wall_forces(self.n_wall_candidates, self.wall_cand_i, self.wall_cand_w, s.x, s.v, s.w,
                               s.radius, s.mass, s.mu_r, table, self.wall_params,
                               s.wall_ht, s.wall_hr, dt, s.f_int, s.t_int, self.inv_q, self.wall_acc,
                               self.wall_n, 1.0 / self.q_wall, 1.0 / self.q_stiff, energy, e_walls, inv_qe)
            acc = self.domain.sum_int(self.wall_acc)
            counts = self.domain.sum_int(self.wall_n)
            for k, wall in enumerate(self.walls):
                wall.reading = WallReading(force=acc[k, :3] * self.q_wall, stiffness=float(acc[k, 4]) * self.q_stiff,
                                           contacts=int(counts[k]), normal_force=float(acc[k, 3]) * self.q_wall)
            if led is not None:
                forces = acc[: len(self.walls), :3] * self.q_wall
                normals = acc[: len(self.walls), 3] * self.q_wall
                if energy:
                    led.add_contacts(e_pairs, e_walls)
                    led.add_wall_work(dt, table, forces, normals, (W_VX, W_VZ, W_VR))
                led.prev_force, led.prev_normal = forces, normals
        elif energy:
            led.add_contacts(e_pairs, np.zeros((0, E_SIZE), np.int64))
        self.phase_seconds["pairs"] += t1 - t0
        self.phase_seconds["walls"] += time.perf_counter() - t1
        # reported at the next step's collective (or by run()), so a healthy step costs no extra reduction
        self._force_failure = [r for r in (bad, wbad) if r >= 0]

    def _build_wall_candidates(self, table: np.ndarray) -> None:
        """The particle-wall pairs whose gap is below 1.5 skins: until the next build a particle moves at most a
        skin from here (half a skin from its position at the last pair build, which triggers this build too,
        on either side) and a wall half a skin (the motion trigger), so no pair off the list can touch."""
        s = self.state
        n = s.n_local
        cap = max(int(1.2 * self.n_wall_candidates) + 64, self.wall_cand_i.shape[0])
        while True:
            if self.wall_cand_i.shape[0] < cap:
                self.wall_cand_i = np.empty(cap, np.int32)
                self.wall_cand_w = np.empty(cap, np.int32)
            count = wall_candidates(n, s.x, s.radius, table, self.wall_reach * self.skin, self.wall_cand_i,
                                    self.wall_cand_w)
            if count <= self.wall_cand_i.shape[0]:
                break
            cap = int(1.2 * count) + 64        # grow and build again: no candidate is dropped
        self.n_wall_candidates = count
        self._wall_table0 = table.copy()
        self.wall_list_builds += 1

    def _check_force_failure(self) -> None:
        """Collective: stop every rank if any found a force runaway in the last evaluation."""
        if self.domain.any(bool(self._force_failure)):
            self._fail("a contact force left the fixed-point range (runaway overlap)", self._force_failure)

    # ------------------------------------------------------------------ step loop
    def step(self) -> None:
        s = self.state
        n = s.n_local
        half = 0.5 * self.dt
        g = self.gravity
        a = self.settings.local_damping
        fixed = self.rotation == ROT_FIXED
        cell = self.cell_rate is not None
        led = self.energy
        t0 = time.perf_counter()
        if led is not None:
            v0, w0 = s.v[:n].copy(), s.w[:n].copy()
        self._kick(n, half, a, g, fixed, cell)
        if led is not None:
            # v(t - dt/2) from the last step's second half kick; none (a first step, rows moved): v(t)
            vp, wp = (led.v_prev, led.w_prev) if led.prev_valid else (v0, w0)
            damp, grav = kick_work(n, vp, v0, s.v, wp, w0, s.w, s.f_int, s.t_int, self.inv_q, s.radius, s.mass,
                                   s.inertia, self.dt, a, g[0], g[1], g[2], fixed, led.inv_q)
            led.damping += int(damp)
            led.gravity += int(grav)
        disp2, bad = drift(n, s.x, s.v, s.x0, self.dt, self.v_limit, s.w, s.rotation)
        self.phase_seconds["integrate"] += time.perf_counter() - t0
        self.step_count += 1
        self.time += self.dt
        # one collective per step: the largest displacement and any failure flag (a force runaway found in
        # the last force evaluation, or a bad position/velocity now)
        disp2, failed = self.domain.max_array(np.array([disp2, float(bad >= 0 or bool(self._force_failure))]))
        if failed:   # every rank is here
            if self.domain.any(bool(self._force_failure)):
                self._fail("a contact force left the fixed-point range (runaway overlap)", self._force_failure)
            self._fail("a particle's position or velocity is not finite or exceeds the runaway speed "
                       f"{self.v_limit:.3g} m/s")
        for wall in self.walls:
            if wall.controller is not None:
                wall.normal_speed = float(wall.controller(wall, wall.reading, self.dt))
            wall.advance(self.dt)
        due = disp2 > (0.5 * self.skin) ** 2
        if cell:
            # an image moves by its owner's displacement plus the change of its shift: rebuild when the two
            # together may exceed skin / 2
            grown = self._advance_cell()
            due = math.sqrt(disp2) + grown > 0.5 * self.skin
        if due:
            self._rebuild()
        if self.crushing is not None and (due or self.step_count % self.crushing.check_every == 0) \
                and self._crush():
            due = True      # split and rebuilt
        if due:
            self._compute_forces()
        elif cell:
            t1 = time.perf_counter()
            self.domain.refresh_halo(s)
            cell_ghosts(s.n_local, s.n_ghost, self._cell_image, self.box.length, s.shift)
            self.phase_seconds["halo"] += time.perf_counter() - t1
            self._compute_forces()
        else:
            # overlap: ghost messages travel while the pairs among owned particles are evaluated
            t1 = time.perf_counter()
            self.domain.start_refresh(s)
            self.phase_seconds["halo"] += time.perf_counter() - t1
            self._compute_forces(overlap_halo=True)
        t2 = time.perf_counter()
        n = s.n_local   # migration may have changed it
        if led is not None:
            led.v_prev, led.w_prev = s.v[:n].copy(), s.w[:n].copy()
            led.prev_valid = True
        self._kick(n, half, a, g, fixed, cell)
        self.phase_seconds["integrate"] += time.perf_counter() - t2

    def _kick(self, n, half, alpha, g, fixed, cell) -> None:
        """Half-step velocity update of the first n rows (in a deforming cell, with the flow's acceleration)."""
        s = self.state
        if cell:
            kick_cell(n, s.x, s.v, s.w, s.f_int, s.t_int, self.inv_q, s.radius, s.mass, s.inertia, half, alpha,
                      g[0], g[1], g[2], fixed, self.cell_rate, self._cell_centre)
        else:
            kick(n, s.v, s.w, s.f_int, s.t_int, self.inv_q, s.radius, s.mass, s.inertia, half, alpha,
                 g[0], g[1], g[2], fixed)

    def run(self, steps: int, callback=None, every: int = 0) -> None:
        """Advance ``steps`` steps; call ``callback(sim)`` every ``every`` steps (a scheduled output step)."""
        for k in range(int(steps)):
            self.step()
            if callback is not None and every and self.step_count % every == 0:
                callback(self)
        self._check_force_failure()

    # ------------------------------------------------------------------ diagnostics
    def forces(self) -> np.ndarray:
        """Contact force on each owned particle [N] (without gravity)."""
        s = self.state
        return s.f_int[: s.n_local] / self.inv_q[:, None]

    def torques(self) -> np.ndarray:
        s = self.state
        return s.t_int[: s.n_local] * (s.radius[: s.n_local] / self.inv_q)[:, None]

    def kinetic_energy(self) -> float:
        """Translational + rotational kinetic energy [J], summed exactly (the same on any rank count)."""
        s = self.state
        n = s.n_local
        e = 0.5 * s.mass[:n] * (s.v[:n] ** 2).sum(axis=1) + 0.5 * s.inertia[:n] * (s.w[:n] ** 2).sum(axis=1)
        return self.domain.sum_exact(e)

    def elastic_energy(self) -> float:
        """Energy stored in the particle-pair springs [J], summed exactly."""
        s = self.state
        e = np.zeros(self.n_pairs)
        pair_energy(self.pair_p, self.pair_q, self.n_pairs, s.x, s.shift, s.radius, s.gid, s.n_local,
                    self.domain.ghost_owner, self.params, self.ht, e)
        return self.domain.sum_exact(e)

    def stored_energy(self) -> dict:
        """Elastic energy [J] in every contact's springs, summed exactly (the same on any rank count): 'pairs'
        (normal and tangential springs of particle pairs, = elastic_energy()), 'walls' (those of particle-wall
        contacts), 'rolling' (the rolling springs of pairs and walls). Collective."""
        s = self.state
        e = np.zeros(self.n_pairs)
        pair_rolling_energy(self.pair_p, self.pair_q, self.n_pairs, s.x, s.shift, s.radius, s.n_local,
                            self.domain.ghost_owner, self.params, self.hr, e)
        if self.walls:
            table = np.array([w.pack() for w in self.walls])
            if self._wall_table0 is None or self._wall_table0.shape != table.shape:
                self._build_wall_candidates(table)     # rows moved since the list was built (a rebuild)
        ew = np.zeros((self.n_wall_candidates, 2))
        if self.walls and self.n_wall_candidates:
            wall_energy(self.n_wall_candidates, self.wall_cand_i, self.wall_cand_w, s.x, s.radius, table,
                        self.wall_params, s.wall_ht, s.wall_hr, ew)
        return {"pairs": self.elastic_energy(), "walls": self.domain.sum_exact(ew[:, 0]),
                "rolling": self.domain.sum_exact(np.concatenate([e, ew[:, 1]]))}

    def _total_energy(self) -> float:
        return self.kinetic_energy() + math.fsum(self.stored_energy().values())

    # ------------------------------------------------------------------ energy ledger
    def start_energy_accounting(self) -> None:
        """Start (or restart from zero) the energy ledger (vcc.engine.energy): from the next step on, the walls'
        work, gravity's, and the energy dissipated by sliding, rolling, dashpots and local damping are summed;
        the kinetic and stored energy of now are the balance's reference. Collective; call between steps.

        It costs time (the contact kernels evaluate each contact's dissipation too, the kicks the damping's):
        `vcc bench --energy` ran at ~0.7x the particle-steps/s of `vcc bench` (2.9-3.0 M against 4.2-4.5 M,
        best runs on a loaded 2-core machine, 2026-12-22), the tiny chamber's penetration 1.4-1.5x. The
        trajectory is bitwise the one without it."""
        if self.cell_rate is not None:
            raise ValueError("the energy ledger is not allowed in a deforming periodic cell: the work the cell "
                             "does through its faces is not accounted")
        scale = float(self._force_scale(self.r_max)) * 0.05 * self.r_max   # [J] ~ a 5 % overlap's energy
        led = EnergyLedger(scale * 2.0**-ENERGY_FIXED_POINT_BITS, len(self.walls), self.step_count,
                           self.kinetic_energy(), self.stored_energy())
        self._take_readings(led)
        self.energy = led

    def stop_energy_accounting(self) -> None:
        """Drop the energy ledger (the default path again)."""
        self.energy = None

    def _take_readings(self, led) -> None:
        n = len(self.walls)
        led.prev_force = np.array([w.reading.force if w.reading is not None else np.zeros(3) for w in self.walls],
                                  float).reshape(n, 3)
        led.prev_normal = np.array([w.reading.normal_force if w.reading is not None else 0.0 for w in self.walls],
                                   float).reshape(n)

    def energy_balance(self) -> EnergyBalance:
        """The energy balance since the ledger started (vcc.engine.energy.EnergyBalance, joules); the same on
        every rank and on any rank count. Collective."""
        if self.energy is None:
            raise ValueError("energy_balance: the energy ledger is off (Simulation(energy=True) or "
                             "start_energy_accounting())")
        return self.energy.balance(self.domain, [w.name for w in self.walls], self.step_count,
                                   self.kinetic_energy(), self.stored_energy())

    def energy_state(self) -> dict | None:
        """The ledger's totals as a JSON-serialisable dict for a checkpoint's stage record (None when off);
        restore_energy_state puts it back on any rank count. Collective."""
        return None if self.energy is None else self.energy.state(self.domain)

    def restore_energy_state(self, state: dict | None) -> None:
        """Continue the ledger saved by energy_state (None: the ledger stays off). The first step after it
        takes v(t - dt/2) as v(t) (one step's damping work, approximately)."""
        if state is None:
            self.energy = None
            return
        if self.cell_rate is not None:
            raise ValueError("the energy ledger is not allowed in a deforming periodic cell")
        self.energy = EnergyLedger.from_state(state, self.domain.rank, len(self.walls))

    def coordination(self) -> np.ndarray:
        """Number of touching particle partners of each owned particle."""
        s = self.state
        counts = np.zeros(s.n_local, np.int64)
        contact_counts(self.pair_p, self.pair_q, self.n_pairs, s.x, s.shift, s.radius, s.n_local,
                       self.domain.ghost_owner, counts)
        return counts

    def contacts_per_particle(self) -> float:
        """Mean number of touching particle partners per particle (walls excluded)."""
        total = self.domain.sum_int(np.array([self.coordination().sum(), self.state.n_local], np.int64))
        return float(total[0]) / max(1, int(total[1]))

    def ordered(self, name: str) -> np.ndarray:
        """An owned field ordered by global id (gathered on rank 0 in parallel)."""
        return self.domain.gather_by_gid(self.state, name)

    def checksum(self) -> str:
        """SHA-256 (first 16 hex digits) of gid, x, v, w of all particles ordered by global id."""
        parts = [self.ordered(k) for k in ("gid", "x", "v", "w")]
        if parts[0] is None:
            return ""
        h = hashlib.sha256()
        for p in parts:
            h.update(np.ascontiguousarray(p).tobytes())
        return h.hexdigest()[:16]

    # ------------------------------------------------------------------ failure
    def _fail(self, reason: str, rows=()) -> None:
        s = self.state
        n = s.n_local
        bad = sorted(set(bad_particles(n, s.x, s.v, self.v_limit)) | set(int(r) for r in rows))
        gids = sorted(g for part in self.domain.allgather([int(s.gid[i]) for i in bad[:20]]) for g in part)[:20]
        path = None
        if self.failure_path:
            path = write_state(self.failure_path, self, reason=reason)
        msg = (f"step {self.step_count}: {reason}; particles (global ids) {gids if gids else 'none flagged'}"
               + (f"; last state written to {path}" if path else ""))
        raise SimulationError(msg, self.step_count, gids, path)


def size_classes_of(radius, r_min, class_ratio, n_cls):
    cls = np.floor(np.log(radius / r_min) / math.log(class_ratio) + 1e-12).astype(np.int32)
    return np.clip(cls, 0, n_cls - 1)


# --------------------------------------------------------------------------------------------- warm-up
_warmups: list = []      # extra warm-up functions of the layers above (e.g. vcc.analysis.fields)
_compiled = False


def register_warmup(fn) -> None:
    """Add ``fn(sim)`` to what :func:`warm_compile` runs on its tiny simulations (kernels of upper layers)."""
    if fn not in _warmups:
        _warmups.append(fn)


def warm_compile() -> None:
    """Run every kernel once on two tiny packings, one periodic, one between a floor and a cylinder wall
    (fills numba's cache; cheap once cached). Done once per process; later calls return at once."""
    global _compiled
    if _compiled:
        return
    model = ContactModel(LinearSpring(kn=1.0e5, ks=2.0e4), friction=0.5,
                         damping=ViscousDamping(normal_rate=2.0e5, shear_rate=1.0e5),
                         rolling=RollingResistance(kr_factor=1.0, gamma_r=0.05))
    g = np.stack(np.meshgrid(*[np.arange(4)] * 3, indexing="ij"), -1).reshape(-1, 3) * 1.0e-3 + 5e-4
    r = np.full(len(g), 0.5e-3)
    v = 0.01 * (np.random.default_rng(4321).random((len(r), 3)) - 0.5)
    settings = RunSettings(dt=2.5e-7, rotation="resisted", skin=1.0e-4, max_initial_overlap=0.2)
    periodic = Simulation(Particles(x=g, radius=r, density=2650.0, v=v, mu_r=0.1), model, settings,
                          box=Box((0.0,) * 3, (4e-3,) * 3, (True, True, True)), verbose=False, failure_path=None)
    periodic.run(3)
    periodic._rebuild()       # a neighbour rebuild with the spatial sort (not reached in 3 steps)
    periodic.run(1)
    periodic.contacts_per_particle()
    periodic.checksum()
    walls = (PlaneWall(point=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0)),
             CylinderWall(point=(2e-3, 2e-3, 0.0), radius=2.6e-3))
    walled = Simulation(Particles(x=g, radius=r * 0.9, density=2650.0, v=v, mu_r=0.1), model,
                        dataclasses.replace(settings, gravity=(0.0, 0.0, -9.81)), walls=walls,
                        wall_contact=model, verbose=False, failure_path=None)
    walled.run(3)
    crush = CrushingModel(sigma_0=1.0e6, d_0=1.0e-3)      # the crushing kernels (criterion, strengths, split)
    for sim in (periodic, walled):
        st = sim.state
        broken(crush, st.n_local, st.gid, st.radius, st.zone, sim.grain_stress(crush))
    fragments(crush.seed, 1, np.zeros(3), np.zeros(3), np.zeros(3), 1.0e-3, 1.0, 0.4e-6)
    walled.start_energy_accounting()    # the ledger's kernels (vcc.engine.energy)
    walled.run(2)
    walled.energy_balance()
    for fn in _warmups:
        fn(periodic)
    _compiled = True
