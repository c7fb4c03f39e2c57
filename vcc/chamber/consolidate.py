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
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from vcc.chamber.job import BOUNDARY_CONDITIONS
from vcc.chamber.walls import FULL_CIRCLE, STRAIN, attach_boundary, chamber_volume
from vcc.lab.measure import unbalanced_ratio
from vcc.engine.walls import CylinderWall, PlaneWall
from vcc.lab.servo import FixedWall, StressServo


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

    def summary(self) -> str:
        lines = [f"consolidation {self.bc}: {'converged' if self.converged else 'NOT converged'} after "
                 f"{self.steps} steps ({self.seconds:.1f} s)"]
        for name, s in self.wall_stress.items():
            t = self.target.get(name)
            lines.append(f"  {name:8s} {s / 1e3:9.2f} kPa" + (f"  (target {t / 1e3:.2f}, {100 * (s / t - 1):+.2f} %)"
                                                              if t else "  (zero strain)"))
        lines.append(f"  porosity {self.porosity:.4f}, e = {self.void_ratio:.4f}, Dr = {100 * self.relative_density:.1f} %,"
                     f" coordination {self.coordination:.2f}, unbalanced-force ratio {self.unbalanced_ratio:.2e}")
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
                bottom_surcharge: float = 0.0) -> ConsolidationReport:
    """Run until the stress targets and the unbalanced-force ratio hold; see the module docstring.

    stop: optional collective callable checked after each check interval (e.g. a signal flag agreed by all
    ranks); when it returns True the run stops early and the report says it did not converge.
    on_check(sim, state): called after each check interval with the loop's state (JSON-able: what
    ``resume`` takes), e.g. to write a checkpoint on schedule. resume: that state, to continue a run
    restarted from such a checkpoint: the walls keep the controllers (and servo state) the restart gave
    them instead of new ones. bottom_surcharge [Pa]: added to the bottom plate's target (under gravity the
    base carries sigma_v plus the specimen's weight over its area; the top plate gets sigma_v).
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
    targets = {name: c.target_stress for name, c in ctl.items() if isinstance(c, StressServo)}
    solid = sim.domain.sum_exact(4.0 / 3.0 * math.pi * sim.state.radius[: sim.state.n_local] ** 3)
    steps = 0
    ok_in_row = 0
    history = []
    ratio = math.inf
    if resume is not None:
        steps, ok_in_row, ratio = int(resume["steps"]), int(resume["ok_in_row"]), float(resume["ratio"])
        history = [tuple(h) for h in resume["history"]]
    # a checkpoint taken as the run converged leaves nothing to run
    while steps < max_steps and ok_in_row < hold_checks:
        sim.run(check_every)
        steps += check_every
        stress = {name: c.measured_stress for name, c in ctl.items() if getattr(c, "measured_stress", None) is not None}
        ratio = unbalanced_ratio(sim)
        history.append((sim.step_count, dict(stress), ratio))
        on_target = all(name in stress and abs(stress[name] / t - 1.0) <= tolerance for name, t in targets.items())
        ok_in_row = ok_in_row + 1 if (on_target and ratio <= unbalanced) else 0
        if progress:
            progress("consolidate", steps, max_steps, stress, ratio)
        if on_check is not None:
            on_check(sim, {"steps": steps, "ok_in_row": ok_in_row, "ratio": ratio,
                           "history": [list(h) for h in history]})
        if ok_in_row >= hold_checks or (stop is not None and stop()):
            break
    porosity = 1.0 - solid / chamber_volume(sim.walls, sector)
    e = porosity / (1.0 - porosity)
    stress = {name: c.measured_stress for name, c in ctl.items() if getattr(c, "measured_stress", None) is not None}
    return ConsolidationReport(bc, steps, ok_in_row >= hold_checks, stress, targets, porosity, e,
                               (emax - e) / (emax - emin), sim.contacts_per_particle(), ratio,
                               time.perf_counter() - t0, history)
