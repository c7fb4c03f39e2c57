"""Consolidation of a chamber specimen to (sigma_v, sigma_h), then the boundary condition BC1-BC4 of the test.

As in the lab (and jobs/README.md), every job is consolidated with both stresses applied: BC1 servos on the
plates (sigma_v) and on every lateral ring (sigma_h). Only then does :func:`switch_boundary` give the job's
BC for the penetration: a strain-controlled side (BC2: all, BC3: lateral, BC4: plates) is held where the
consolidation left it (zero displacement, FixedWall still reporting its stress), a stress-controlled side
keeps its servo (and the servo's integral state). ``consolidate(sim, bc, ...)`` with bc != "BC1" runs the
servos of that BC only (a wall of a zero-strain side never gets its stress): what a job must not do.

The plates and the lateral rings get their controllers from vcc.chamber.walls (stress servos with
stiffness-adaptive gain, or zero-strain walls; sector [rad]) and the run goes on until every stress-controlled
wall is within the tolerance of its target AND the unbalanced-force ratio (mean |net force| on a grain over the mean wall contact force)
is below its limit, on ``hold_checks`` checks in a row. Reported: wall stresses, porosity (exact, from the
chamber volume), void ratio, relative density (from emin/emax), coordination, unbalanced-force ratio.

Densification to the target porosity (``densify``, what every chamber job does: vcc.chamber.prepare). The
specimen leaves generation a little looser than its target porosity n0 (measured inside the walls' loose
layer, vcc.chamber.density). Then, as in PFC specimen preparation (a reduced "preparation friction" while the
specimen is brought to its stress, the job's friction restored at stress; e.g. mu_prep = 0.01 for dense,
0.3 for loose samples of seed 003; Thornton 2000), every wall is servoed to the MEAN target stress
p0 = (sigma_v + 2 sigma_h) / 3 with the grains' sliding friction lowered stage by stage along
``Densification.frictions``: each stage runs until the packing is at rest at p0 (every wall on p0 and the
unbalanced-force ratio below its limit on ``hold_checks`` checks in a row), then friction drops to the next
value. The packing creeps denser at p0 as friction drops; the check at which the measured porosity first
reaches n0 ends it: the job's friction is restored there, at stress, and the walls get (sigma_v, sigma_h),
carried from then on with the full friction (the consolidation proper, with its convergence criterion).
Isotropic at p0 (not the anisotropic targets) because grains of reduced friction cannot carry a deviatoric
stress (sigma_v / sigma_h = 2.26 needs a mobilised friction angle of ~23 deg): under BC1 targets they would
flow, the plates in and the ring out, and the porosity would be set by that flow instead of by the stress.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from vcc.chamber.density import describe_depth
from vcc.chamber.job import BOUNDARY_CONDITIONS
from vcc.chamber.walls import FULL_CIRCLE, STRAIN, attach_boundary, chamber_volume
from vcc.lab.measure import unbalanced_ratio
from vcc.engine.walls import CylinderWall, PlaneWall
from vcc.lab.servo import FixedWall, StressServo


@dataclass(frozen=True)
class Densification:
    """Bring the specimen to porosity ``target`` [-] at the mean target stress with reduced friction first
    (module docstring). ``measure(sim)`` -> vcc.chamber.density.SpecimenPorosity (collective: the same on
    every rank); ``friction``: the job's grain friction, restored at the target [-]; ``frictions``: the
    preparation frictions tried in turn, decreasing [-]."""

    target: float
    measure: object
    friction: float
    frictions: tuple = (0.3, 0.2, 0.1, 0.05, 0.02, 0.0)

    def __post_init__(self):
        if not (isinstance(self.target, float) and 0.0 < self.target < 1.0):
            raise ValueError(f"Densification.target = {self.target!r} is not allowed: a porosity in (0, 1)")
        if not callable(self.measure):
            raise ValueError(f"Densification.measure = {self.measure!r} is not allowed: a callable(sim)")
        fr = tuple(float(f) for f in self.frictions)
        if not fr or any(f < 0 for f in fr) or any(b >= a for a, b in zip(fr, fr[1:])):
            raise ValueError(f"Densification.frictions = {self.frictions!r} is not allowed: one or more "
                             "frictions >= 0, strictly decreasing")


@dataclass
class ConsolidationReport:
    """The consolidated state. Stresses [Pa]."""

    bc: str
    steps: int
    converged: bool
    wall_stress: dict            # wall name -> measured stress [Pa]
    target: dict                 # wall name -> target stress [Pa] (stress-controlled walls only)
    porosity: float              # [-]
    void_ratio: float            # [-]
    relative_density: float      # [-] (fraction)
    coordination: float          # mean grain-grain contacts per grain [-]
    unbalanced_ratio: float      # [-]
    seconds: float
    history: list = field(default_factory=list)   # (step, {wall: stress}, unbalanced) at each check
    densification: dict | None = None             # the densify stage: target, stages (friction, steps, n), reached
    measured: dict | None = None                  # vcc.chamber.density.SpecimenPorosity.to_dict() at the end
    depth_profile: dict | None = None             # vcc.chamber.density.DepthProfile.to_dict() at the end

    def summary(self) -> str:
        lines = [f"consolidation {self.bc}: {'converged' if self.converged else 'NOT converged'} after "
                 f"{self.steps} steps ({self.seconds:.1f} s)"]
        for name, s in self.wall_stress.items():
            t = self.target.get(name)
            lines.append(f"  {name:8s} {s / 1e3:9.2f} kPa" + (f"  (target {t / 1e3:.2f}, {100 * (s / t - 1):+.2f} %)"
                                                              if t else "  (zero strain)"))
        lines.append(f"  porosity {self.porosity:.4f} (enclosed volume), e = {self.void_ratio:.4f}, "
                     f"Dr = {100 * self.relative_density:.1f} %, coordination {self.coordination:.2f}, "
                     f"unbalanced-force ratio {self.unbalanced_ratio:.2e}")
        if self.densification:
            d = self.densification
            st = ", ".join(f"mu {a['friction']:g}: n {a['porosity']:.4f} after {a['steps']}" for a in d["stages"])
            lines.append(f"  densified to n0 = {d['target']} at p0 = {d['mean_stress_Pa'] / 1e3:.2f} kPa "
                         f"({'reached' if d['reached'] else 'NOT reached'}): {st}")
        if self.measured:
            m = self.measured
            lines.append(f"  measured (chamber less {1e3 * m['margin_m']:.1f} mm along every wall): n {m['porosity']:.4f}"
                         + (f", Dr {100 * m['relative_density']:.1f} %" if 'relative_density' in m else "")
                         + "; zones " + ", ".join(f"{v:.4f}" for v in m["zone_porosity"])
                         + "; interfaces " + "; ".join(", ".join(f"{v:.4f}" for v in i["porosity"])
                                                       for i in m["interfaces"]))
        if self.depth_profile:
            lines.append("  " + describe_depth(self.depth_profile))
        return "\n".join(lines)


def _walls(sim):
    planes = {w.name: w for w in sim.walls if isinstance(w, PlaneWall)}
    rings = [w for w in sim.walls if isinstance(w, CylinderWall)]
    return planes["bottom"], planes["top"], rings


def consolidation_stage_text(bc: str) -> str:
    """How a job with boundary ``bc`` is consolidated (what `vcc check` and the report print)."""
    if bc not in BOUNDARY_CONDITIONS:
        raise ValueError(f"boundary.bc = {bc!r} is not allowed: one of {sorted(BOUNDARY_CONDITIONS)}")
    return "BC1 to sigma_v/sigma_h" + ("" if bc == "BC1" else f", then {bc}")


def switch_boundary(sim, bc: str) -> dict:
    """After a BC1 consolidation: the controllers of boundary ``bc``. Walls of a strain-controlled side
    become FixedWall (zero displacement from here on, reporting their stress on the same area); the
    stress-controlled walls keep their servo and its state. Returns {wall name: controller}."""
    if bc not in BOUNDARY_CONDITIONS:
        raise ValueError(f"boundary.bc = {bc!r} is not allowed: one of {sorted(BOUNDARY_CONDITIONS)}")
    plates, lateral = BOUNDARY_CONDITIONS[bc]
    bottom, top, rings = _walls(sim)
    out = {}
    for walls, mode in (((bottom, top), plates), (rings, lateral)):
        for w in walls:
            c = w.controller
            if mode == STRAIN and not isinstance(c, FixedWall):
                area_fn = getattr(c, "area_fn", None)
                area = getattr(c, "area", None)
                w.controller = FixedWall(area_fn=area_fn) if area_fn is not None else FixedWall(area=area)
                # the stress it carried at the switch, until its first reading
                w.controller.measured_stress = getattr(c, "measured_stress", None)
                w.normal_speed = 0.0
            out[w.name] = w.controller
    return out


def consolidate(sim, bc: str, sigma_v: float | None, sigma_h: float | None, emin: float, emax: float,
                sector: float = FULL_CIRCLE, tolerance: float = 0.01, unbalanced: float = 1e-2, check_every: int = 200,
                max_steps: int = 500_000, hold_checks: int = 3, max_speed: float | None = None,
                progress=None, stop=None, on_check=None, resume: dict | None = None,
                bottom_surcharge: float = 0.0, densify: Densification | None = None) -> ConsolidationReport:
    """Run until the stress targets and the unbalanced-force ratio hold; see the module docstring.

    stop: optional collective callable checked after each check interval (e.g. a signal flag agreed by all
    ranks); when it returns True the run stops early and the report says it did not converge.
    on_check(sim, state): called after each check interval with the loop's state (JSON-able: what
    ``resume`` takes), e.g. to write a checkpoint on schedule. resume: that state, to continue a run
    restarted from such a checkpoint: the walls keep the controllers (and servo state) the restart gave
    them instead of new ones. bottom_surcharge [Pa]: added to the bottom plate's target (under gravity the
    base carries sigma_v plus the specimen's weight over its area; the top plate gets sigma_v).
    densify: first bring the specimen to ``densify.target`` at p0 with reduced friction (module docstring;
    BC1 only). The report's ``measured`` is ``densify.measure`` at the end.
    """
    if bc not in BOUNDARY_CONDITIONS:
        raise ValueError(f"boundary.bc = {bc!r} is not allowed: one of {sorted(BOUNDARY_CONDITIONS)}")
    t0 = time.perf_counter()
    if resume is None:
        ctl = attach_boundary(sim, bc, sigma_v, sigma_h, sector, max_speed, tolerance=tolerance)
        if bottom_surcharge and isinstance(ctl["bottom"], StressServo):
            ctl["bottom"].target_stress += float(bottom_surcharge)
    else:
        bottom, top, rings = _walls(sim)
        ctl = {w.name: w.controller for w in (bottom, top, *rings)}
    final = {name: c.target_stress for name, c in ctl.items() if isinstance(c, StressServo)}
    if resume is None:
        # the targets the job asks for (a resumed densify stage finds its p0 targets in the servos)
        final_targets = dict(final)
    else:
        final_targets = {k: float(v) for k, v in resume.get("final_targets", final).items()}
    if densify is not None and bc != "BC1":
        raise ValueError(f"consolidate: densify needs bc = 'BC1' (both stresses applied), not {bc!r}")
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * sim.state.radius[: sim.state.n_local] ** 3)
    steps = 0
    ok_in_row = 0
    history = []
    ratio = math.inf
    dens = None
    phase = "consolidate"
    if densify is not None:
        p0 = (sigma_v + 2.0 * sigma_h) / 3.0
        dens = {"target": densify.target, "mean_stress_Pa": p0, "frictions": list(densify.frictions),
                "stage": 0, "stages": [], "reached": False, "stage_start": 0}
        phase = "densify"
    if resume is not None:
        steps, ok_in_row, ratio = int(resume["steps"]), int(resume["ok_in_row"]), float(resume["ratio"])
        history = [tuple(h) for h in resume["history"]]
        phase = resume.get("phase", "consolidate")
        if resume.get("densification") is not None:
            dens = dict(resume["densification"])
    if phase == "densify":
        if resume is None:
            for name, c in ctl.items():
                if isinstance(c, StressServo):
                    c.target_stress = p0 + (final_targets[name] - sigma_v if name == "bottom" else 0.0)
        sim.set_friction(densify.frictions[dens["stage"]])

    def targets_now():
        return {name: c.target_stress for name, c in ctl.items() if isinstance(c, StressServo)}

    def restore():
        # the job's friction at stress; the walls from p0 to (sigma_v, sigma_h)
        sim.set_friction(densify.friction)
        for name, c in ctl.items():
            if isinstance(c, StressServo):
                c.target_stress = final_targets[name]
                c.error_sum = 0.0

    # a checkpoint taken as the run converged leaves nothing to run
    while steps < max_steps and (phase == "densify" or ok_in_row < hold_checks):
        sim.run(check_every)
        steps += check_every
        stress = {name: c.measured_stress for name, c in ctl.items() if getattr(c, "measured_stress", None) is not None}
        ratio = unbalanced_ratio(sim)
        history.append((sim.step_count, dict(stress), ratio))
        targets = targets_now()
        on_target = all(name in stress and abs(stress[name] / t - 1.0) <= tolerance for name, t in targets.items())
        ok_in_row = ok_in_row + 1 if (on_target and ratio <= unbalanced) else 0
        if phase == "densify":
            n = densify.measure(sim).overall
            k = dens["stage"]
            if n <= densify.target or ok_in_row >= hold_checks:
                dens["stages"].append({"friction": densify.frictions[k], "steps": steps - dens["stage_start"],
                                       "porosity": n, "at_rest": ok_in_row >= hold_checks})
                dens["stage_start"] = steps
                if n <= densify.target or k + 1 >= len(densify.frictions):
                    # reached (or no lower friction left: the job's friction back where the packing stands)
                    dens["reached"] = n <= densify.target
                    dens["steps"] = steps
                    restore()
                    phase = "consolidate"
                else:
                    dens["stage"] = k + 1
                    sim.set_friction(densify.frictions[k + 1])
                ok_in_row = 0
        if progress:
            progress("consolidate", steps, max_steps, stress, ratio)
        if on_check is not None:
            on_check(sim, {"steps": steps, "ok_in_row": ok_in_row, "ratio": ratio,
                           "history": [list(h) for h in history], "phase": phase, "densification": dens,
                           "final_targets": final_targets})
        if (phase == "consolidate" and ok_in_row >= hold_checks) or (stop is not None and stop()):
            break
    targets = final_targets
    porosity = 1.0 - solid / chamber_volume(sim.walls, sector)
    e = porosity / (1.0 - porosity)
    stress = {name: c.measured_stress for name, c in ctl.items() if getattr(c, "measured_stress", None) is not None}
    measured = None
    if densify is not None:
        measured = densify.measure(sim).to_dict(emin, emax)
    return ConsolidationReport(bc, steps, phase == "consolidate" and ok_in_row >= hold_checks, stress, targets,
                               porosity, e, (emax - e) / (emax - emin), sim.contacts_per_particle(), ratio,
                               time.perf_counter() - t0, history, dens, measured)
