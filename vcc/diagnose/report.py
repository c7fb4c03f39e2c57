"""The report of a diagnosis: ``diagnosis.md`` with PNG figures, ``diagnosis.json`` and the extended model as a job
file (``extended_job.toml``)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from vcc.diagnose.candidates import candidate
from vcc.diagnose.diagnosis import Diagnosis
from vcc.diagnose.models import OBSERVABLES
from vcc.schema import dumps_toml

__all__ = ["write_job", "write_report"]


def write_job(diag: Diagnosis, model, path, name: str | None = None) -> Path | None:
    """The extended model (baseline job + the fitted parameter) as a TOML job file; None without a fit."""
    if diag.extended_params is None:
        return None
    f = diag.fitted
    nm = name or f"{model.name}_extended"
    parts = [f] + ([f["second"]] if "second" in f else [])
    desc = (f"{model.name} extended by vcc diagnose ({diag.verdict}): " +
            "; ".join(f"{x['candidate']} ({x.get('role', '')}) {x['parameter']} = {x['value']:.6g} "
                      f"(was {x['baseline_value']:.6g})" for x in parts) + f"; confidence {diag.confidence:.2f}")
    text = dumps_toml(model.job_dict(diag.extended_params, nm, desc),
                      header="written by vcc diagnose; run it with the model it came from")
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(text, encoding="utf-8")
    return p


def _plots(diag: Diagnosis, model, out: Path) -> list[Path]:
    try:      # matplotlib only for the figures (an optional, heavy dependency)
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    paths = []
    for t in diag.tests:
        comp = diag.comparisons[t.name]
        curves = [c for c in comp.channels if not c.scalar]
        scal = [c for c in comp.channels if c.scalar]
        ncol = len(curves) + (1 if scal else 0)
        fig, axes = plt.subplots(2, ncol, figsize=(4.2 * ncol, 6.5), squeeze=False)
        base = diag.observed["baseline"][t.name]
        ext = diag.observed["extended"].get(t.name)
        for j, ch in enumerate(curves):
            lab, unit, f = OBSERVABLES.get(ch.name, (ch.name, "", 1.0))
            ax = axes[0, j]
            ax.fill_between(ch.x, (ch.measured - ch.sd) * f, (ch.measured + ch.sd) * f, color="0.85",
                            label="measured +- noise")
            ax.plot(ch.x, ch.measured * f, "k.", ms=3, label="measured")
            vb = comp.values(base)[comp.channels.index(ch)]
            ax.plot(ch.x, vb * f, "C0-", label="baseline")
            if ext is not None:
                ax.plot(ch.x, comp.values(ext)[comp.channels.index(ch)] * f, "C3-", label="extended")
            ax.set_xlabel(f"{model.x_name} [{model.x_unit}]")
            ax.set_ylabel(f"{lab} [{unit}]")
            ax.legend(fontsize=7)
            ax2 = axes[1, j]
            ax2.axhline(0, color="k", lw=0.5)
            ax2.plot(ch.x, (vb - ch.measured) / ch.sd, "C0-", label="baseline")
            if ext is not None:
                ax2.plot(ch.x, (comp.values(ext)[comp.channels.index(ch)] - ch.measured) / ch.sd, "C3-",
                         label="extended")
            ax2.set_xlabel(f"{model.x_name} [{model.x_unit}]")
            ax2.set_ylabel(f"(sim - meas) / noise, {lab}")
            ax2.legend(fontsize=7)
        if scal:
            ax = axes[0, -1]
            labels = [OBSERVABLES.get(c.name, (c.name,))[0] for c in scal]
            xm = np.arange(len(scal))
            ax.errorbar(xm - 0.15, [c.measured[0] for c in scal], yerr=[c.sd[0] for c in scal], fmt="ko",
                        label="measured")
            ax.plot(xm, [base.scalars.get(c.name, np.nan) for c in scal], "C0s", label="baseline")
            if ext is not None:
                ax.plot(xm + 0.15, [ext.scalars.get(c.name, np.nan) for c in scal], "C3^", label="extended")
            ax.set_xticks(xm, labels, fontsize=7)
            ax.legend(fontsize=7)
            axes[1, -1].axis("off")
        fig.suptitle(f"{t.name} ({t.role}): misfit {t.misfit_before:.2f}"
                     + (f" -> {t.misfit_after:.2f}" if t.misfit_after is not None else "") + " x noise")
        fig.tight_layout()
        p = out / f"fit_{_safe(t.name)}.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if diag.ranking:
        fig, ax = plt.subplots(figsize=(6, 3.2))
        names = [r.name for r in diag.ranking]
        ax.barh(np.arange(len(names)) + 0.2, [r.predicted for r in diag.ranking], height=0.4, color="C0",
                label="predicted (sensitivity runs)")
        ax.barh(np.arange(len(names)) - 0.2, [r.fitted if r.fitted is not None else 0 for r in diag.ranking],
                height=0.4, color="C2", label="fitted (by simulation)")
        ax.set_yticks(np.arange(len(names)), names)
        ax.invert_yaxis()
        ax.set_xlim(0, 1)
        ax.legend(fontsize=7)
        ax.set_xlabel("fraction of the misfit norm^2 explained")
        ax.set_title(f"causes, verdict: {diag.verdict}")
        fig.tight_layout()
        p = out / "ranking.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    if diag.fit_history and diag.fitted:
        fig, ax = plt.subplots(figsize=(5, 3.2))
        h = diag.fit_history
        ax.plot([x["value"] for x in h], [x["misfit"] for x in h], "o")
        for i, x in enumerate(h):
            ax.annotate(str(i), (x["value"], x["misfit"]), fontsize=7)
        ax.set_xlabel(f"{diag.fitted['parameter']} [{diag.fitted['unit']}]")
        ax.set_ylabel("misfit [x noise]")
        if candidate(diag.fitted["candidate"]).scale == "log":
            ax.set_xscale("log")
        fig.tight_layout()
        p = out / "fit_history.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _safe(s: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_." else "_" for ch in s)


def _conditions_md(diag: Diagnosis) -> list[str]:
    if not diag.conditions and not diag.screened:
        return []
    md = ["## Conditions of the tests (put into the model first)", "",
          "| test | condition | stated | model | status | differs | note |", "|---|---|---|---|---|---|---|"]
    for t, notes in diag.conditions.items():
        for n in notes:
            st, mv = n["stated"], n["model"]
            fmt = lambda v: f"{v:.4g}" if isinstance(v, float) else str(v)   # noqa: E731
            md.append(f"| {t} | {n['name']} | {fmt(st)} | {'' if mv is None else fmt(mv)} | {n['status']} | "
                      f"{'' if n.get('differs') is None else ('yes' if n['differs'] else 'no')} | "
                      f"{n['reason']} |")
    md.append("")
    if diag.screened:
        md += ["Candidates screened by the stated conditions:", ""]
        for x in diag.screened:
            md.append(f"- **{x['candidate']}**: {x['action']} -- {x['reason']}")
        md.append("")
    return md


def _adequacy_md(diag: Diagnosis) -> list[str]:
    a = diag.adequacy
    if not a:
        return []
    what = diag.cause or (diag.best_fit or {}).get("candidate", "")
    md = ["## Absolute test: is what the fit leaves at the noise level?", "",
          f"Fit tested: {what}. Combined p = {a['p']:.3g} ({'adequate' if a['adequate'] else 'NOT adequate'} at "
          f"alpha_fit; Bonferroni over the checks). Confidence parts: " +
          ", ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}"
                    for k, v in diag.confidence_parts.items()), "",
          "| check | misfit [x noise] | nu1 | nu2 | p |", "|---|---|---|---|---|"]
    for c in a["checks"]:
        md.append(f"| {c['what']} | {c['misfit']:.2f} | {c['nu1']:.1f} | {c['nu2']:.1f} | {c['p']:.2g} |")
    md += ["", "Left after the fit: " + ", ".join(
        f"{k} not produced by the fitted run" if v.get("missing") else
        f"{k} {v['percent']:.2g} % RMS ({v['noise_units']:.2f} x noise)" for k, v in a["remaining"].items()) + ".", ""]
    return md


def write_report(diag: Diagnosis, model, out) -> dict:
    """diagnosis.md, diagnosis.json, PNGs and extended_job.toml in ``out``; returns their paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    pngs = _plots(diag, model, out)
    job = write_job(diag, model, out / "extended_job.toml")
    d = diag.to_dict()
    d["extended_job"] = str(job) if job else None
    (out / "diagnosis.json").write_text(json.dumps(d, indent=2) + "\n", encoding="utf-8")
    md = [f"# vcc diagnose: {model.name} ({diag.kind})", "", "## Verdict", "", f"**{diag.verdict}**" +
          (f": {diag.cause}, confidence {diag.confidence:.2f}" if diag.cause else ""), "",
          "```", diag.summary, "```", ""]
    md += _conditions_md(diag)
    md += _adequacy_md(diag)
    md += ["## Misfit per test", "", "| test | role | misfit before | misfit after | p (baseline) |",
           "|---|---|---|---|---|"]
    for t in diag.tests:
        md.append(f"| {t.name} | {t.role} | {t.misfit_before:.2f} | "
                  f"{'' if t.misfit_after is None else f'{t.misfit_after:.2f}'} | {t.p_value:.2g} |")
    md.append("")
    for t in diag.tests:
        md += [f"### {t.name}", "", "Baseline: " + "; ".join(t.words_before) + "."]
        if t.words_after:
            md.append("Extended: " + "; ".join(t.words_after) + ".")
        md += ["", "| observable | misfit before | after |", "|---|---|---|"]
        for k, v in t.channel_misfit_before.items():
            a = (t.channel_misfit_after or {}).get(k)
            md.append(f"| {k} | {v:.2f} | {'' if a is None else f'{a:.2f}'} |")
        md += ["", f"![{t.name}](fit_{_safe(t.name)}.png)", ""]
    if diag.ranking:
        md += ["## Candidate causes (measured by sensitivity runs, the contenders by fitting)", "",
               "Extensions (a mechanism the baseline lacks), recalibrations (a parameter it has) and test "
               "conditions / stand-ins are listed apart; within each, in the order of the ranking.", ""]
        for kind, title in (("extension", "Extensions"), ("recalibration", "Recalibrations"),
                            ("condition", "Conditions of the test"), ("stand-in", "Stand-ins")):
            rows = [r for r in diag.ranking if r.role == kind]
            if not rows:
                continue
            md += [f"### {title}", "",
                   "| candidate | parameter | baseline | sensitivity runs at | predicted | best value (predicted) | "
                   "fitted | fitted value | step effect [x noise] |",
                   "|---|---|---|---|---|---|---|---|---|"]
            for r in rows:
                fv = "" if r.fitted is None else f"{r.fitted:.2f}"
                fval = "" if r.fitted_value is None else f"{r.fitted_value:.4g}"
                md.append(f"| {r.name} | {r.parameter} | {r.baseline_value:.4g} | "
                          f"{', '.join(f'{v:.4g}' for v in r.step_values)} | {r.predicted:.2f} | "
                          f"{r.implied_value:.4g} | {fv} | {fval} | {r.step_effect:.2f} |")
            md.append("")
            for r in rows:
                if r.label:
                    md.append(f"- **{r.name}** is offered only as a stand-in: {r.label}.")
            md.append("")
        md += ["![ranking](ranking.png)", ""]
        for r in diag.ranking:
            md.append(f"- **{r.name}** ({r.role}): {r.rationale}")
        md.append("")
    if diag.pair:
        pr = diag.pair
        a, b = pr["candidates"]
        md += ["## Two causes at once", "",
               f"The best single cause failed the absolute test, so a second was fitted jointly with it: "
               f"{a} = {pr['values'][0]:.4g} + {b} = {pr['values'][1]:.4g} explain {100 * pr['explained']:.0f} % "
               f"of the misfit ({a} alone {100 * pr['alone'][a]:.0f} %, {b} alone {100 * pr['alone'][b]:.0f} %; "
               f"gain of {a} on top of {b} {100 * pr['gain'][a]:.0f} %, of {b} on top of {a} "
               f"{100 * pr['gain'][b]:.0f} %) and leave {pr['misfit_after']:.2f} x noise (adequacy p = "
               f"{pr['adequacy']['p']:.2g}); {'named' if pr.get('chosen') else 'not named'}.", ""]
        for o in pr.get("others", []):
            md.append(f"- also fitted: {' + '.join(o['candidates'])} = "
                      f"{', '.join(f'{v:.4g}' for v in o['values'])}: explains {100 * o['explained']:.0f} %, "
                      f"leaves {o['misfit_after']:.2f} x noise (p = {o['adequacy_p']:.2g})")
        md.append("")
    if diag.fitted:
        md += ["## The extended model", ""]
        f = diag.fitted
        for x in [f] + ([f["second"]] if "second" in f else []):
            unit = "" if x["unit"] == "-" else f" {x['unit']}"
            md += [f"- {x['candidate']} ({x.get('role', '')}): {x['parameter']} = {x['value']:.4g}{unit} "
                   f"(baseline {x['baseline_value']:.4g}; {x['fit_runs']} fit runs). {x.get('note', '')}"]
        md += ["", f"Job file: `{job.name if job else ''}`", ""]
        if diag.fit_history and "second" not in f:
            md += ["![fit history](fit_history.png)", ""]
    md += ["## Method", "", f"{diag.runs} simulations ({diag.run_seconds:.1f} s). Noise: sample-to-sample "
           "(repeat baseline with another seed), measured-curve roughness and the file's uncertainties; "
           f"degrees of freedom nu1 = {diag.nu[0]:.1f}, nu2 = {diag.nu[1]:.1f}. See vcc/diagnose/diagnosis.py.", ""]
    (out / "diagnosis.md").write_text("\n".join(md), encoding="utf-8")
    return {"markdown": out / "diagnosis.md", "json": out / "diagnosis.json", "job": job, "png": pngs}
