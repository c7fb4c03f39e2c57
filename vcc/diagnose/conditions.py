"""Conditions first: what a measured file states about its test, what the model makes of it, and which candidates
a stated condition rules out.

Every condition a measured file states is put into the model before anything is compared
(``Model.apply_conditions(test) -> (params, notes)``). Each :class:`ConditionNote` says what the file states,
what the model runs with and whether the model honours it:

* ``'applied'``: the model runs at the stated value (sigma3, sigma_v, sigma_h, BC, a platen friction, ...);
* ``'not honoured'``: the model cannot run at it (a chamber diameter or a strain rate whose run would cost more
  than the model allows, a relative density the model has no e_min / e_max for, the absolute size of an
  element test): the note says why and with what the model runs instead. The report lists these first: a
  misfit may come from them. Where the model's value measurably differs from the stated one (``differs``: a
  chamber or a rate not run; a stated porosity the baseline's sample misses by more than its sample-to-sample
  scatter, checked after the baseline run by :func:`check_porosity`; a strain rate whose model inertial number
  is above the quasi-static 1e-3), no cause can be told from that difference, so the confidence of any cause
  is capped (``DiagnoseSettings.condition_cap``) and the verdict says why. An element test's absolute size is
  taken not to matter (a representative volume: ``differs`` False); a Dr without a porosity is unknown (None).

:func:`screen` then removes a candidate whose parameter *is* a stated condition (``Candidate.condition``):

* stated and applied -> the value is known; fitting it would contradict the file: not offered;
* stated and not honoured -> offered only between the model's value and the stated one (moving the model
  towards the test, never past it); a candidate left with no sensitivity step there is not offered;
* a candidate that contradicts an applied condition is offered only as a named *stand-in* for another stated
  condition that is not honoured (``Candidate.stands_in_for``: BC3 as a stand-in for the stated larger
  chamber), and is reported and scored as that stand-in, never as the contradicted condition.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

__all__ = ["ConditionNote", "screen", "check_porosity"]


@dataclass(frozen=True)
class ConditionNote:
    """One stated condition of a measured test and what the model does with it."""

    name: str                 # the measured-file key ('bc', 'chamber_diameter', 'strain_rate', ...)
    stated: object            # the file's value (SI)
    model: object             # the value the model runs with (SI; the same when applied)
    status: str               # 'applied' | 'not honoured'
    reason: str = ""          # why it is not honoured / how it is applied
    parameter_value: object = None   # the stated value in the candidate parameter's units (where they differ)
    model_parameter_value: object = None  # the model's value in those units
    differs: bool | None = None      # not honoured and measurably different from the model's (None: unknown);
    #                                  a True one caps the confidence (DiagnoseSettings.condition_cap)

    def __post_init__(self):
        if self.status not in ("applied", "not honoured"):
            raise ValueError(f"ConditionNote.status = {self.status!r}: allowed 'applied', 'not honoured'")

    def words(self) -> str:
        s = f"{self.name} = {_fmt(self.stated)}"
        if self.status == "applied":
            return s + " applied" + (f" ({self.reason})" if self.reason else "")
        return s + f" NOT honoured: the model runs with {_fmt(self.model)}" + (f" ({self.reason})"
                                                                           if self.reason else "")

    def to_dict(self) -> dict:
        return {"name": self.name, "stated": self.stated, "model": self.model, "status": self.status,
                "reason": self.reason, "differs": self.differs}


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def screen(cands: dict, notes: dict, model, params) -> tuple[dict, list[dict]]:
    """The candidates a test's stated conditions leave (module doc) and what happened to each one screened.

    ``cands``: name -> Candidate; ``notes``: condition name -> ConditionNote of the fit test; ``model``,
    ``params``: the model and its parameters at the fit test's conditions (for the candidates' values).
    Returns (kept: name -> Candidate, possibly with narrowed bounds or a stand-in label in
    ``stand_in_words``; screened: [{'candidate', 'action', 'reason'}])."""
    kept, log = {}, []
    for n, c in cands.items():
        stated = [notes[k] for k in c.condition if k in notes]
        if not stated:
            kept[n] = c
            continue
        applied = [s for s in stated if s.status == "applied"]
        if applied:
            s = applied[0]
            sub = [notes[k] for k in c.stands_in_for if k in notes and notes[k].status == "not honoured"]
            if sub:
                t = sub[0]
                label = (f"{c.stand_in_words or c.name + ' as a stand-in'} (the file states {t.name} = "
                         f"{_fmt(t.stated)}, the model runs with {_fmt(t.model)}; it contradicts the stated "
                         f"{s.name} = {_fmt(s.stated)})")
                kept[n] = replace(c, stand_in_words=label)
                log.append({"candidate": n, "action": "stand-in", "reason": label})
            else:
                log.append({"candidate": n, "action": "not offered",
                            "reason": f"the file states {s.name} = {_fmt(s.stated)} and the model runs with it: "
                                      f"fitting {c.parameter} would contradict the test"})
            continue
        # stated but not honoured: only between the model's value and the stated one
        s = stated[0]
        target = s.parameter_value if s.parameter_value is not None else s.stated
        try:
            v0 = model.get(params, n)
            if target != target:      # NaN: the stated value has no counterpart in the parameter's units
                raise ValueError
            lo, hi = sorted((float(v0), float(target)))
        except (TypeError, ValueError):
            log.append({"candidate": n, "action": "not offered",
                        "reason": f"the file states {s.name} = {_fmt(s.stated)} (not honoured by the model); "
                                  f"{c.parameter} cannot be moved towards it"})
            continue
        if c.scale == "discrete" or not hi > lo:
            log.append({"candidate": n, "action": "not offered",
                        "reason": f"the file states {s.name} = {_fmt(s.stated)}; the model is at it already "
                                  "or the parameter is a switch"})
            continue
        c2 = replace(c, lower=max(c.lower, lo), upper=min(c.upper, hi))
        steps = c2.sensitivity_values(v0) if c2.lower < c2.upper else []
        if c.scale == "ratio" and steps and all(v < v0 for v in steps):
            log.append({"candidate": n, "action": "not offered",
                        "reason": f"the file states {s.name} = {_fmt(s.stated)} (not honoured: {s.reason}); a "
                                  f"faster {c.parameter} would contradict it and a slower one costs "
                                  f"{v0 / min(steps):.3g}x the baseline's steps"})
            continue
        if not steps:
            log.append({"candidate": n, "action": "not offered",
                        "reason": f"the file states {s.name} = {_fmt(s.stated)} (not honoured: {s.reason}); "
                                  f"{c.parameter} may only move from {v0:.4g} towards {target:.4g}, and no "
                                  "sensitivity step fits there"})
            continue
        kept[n] = c2
        log.append({"candidate": n, "action": "narrowed",
                    "reason": f"the file states {s.name} = {_fmt(s.stated)} (not honoured: {s.reason}); "
                              f"{c.parameter} only between the model's {v0:.4g} and {target:.4g}"})
    return kept, log


def check_porosity(note: ConditionNote, base, repeats, tol: float = 0.003) -> ConditionNote:
    """The stated porosity against the baseline sample's (``base.scalars['initial_porosity']``): ``differs``
    when they are more than max(tol, 3 x the repeats' scatter) apart; the note says by how much."""
    n_model = base.scalars.get("initial_porosity") if base is not None else None
    if n_model is None:
        return note
    d = [r.scalars["initial_porosity"] - n_model for r in repeats if "initial_porosity" in r.scalars]
    scatter = float((sum(x * x for x in d) / len(d)) ** 0.5) if d else 0.0
    lim = max(tol, 3.0 * scatter)
    diff = float(note.stated) - float(n_model)
    differs = abs(diff) > lim
    words = (f"the baseline's sample has n = {n_model:.4f}, {'' if differs else 'within '}{abs(diff):.4f} "
             f"{'from' if differs else 'of'} the stated (limit {lim:.4f}: {tol:g} or 3 x the seeds' scatter)")
    return replace(note, model=float(n_model), differs=differs, reason=note.reason + "; " + words)
