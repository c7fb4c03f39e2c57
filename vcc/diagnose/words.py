"""What a simulation gets wrong against a measured test, in words and numbers (peak q/p, stiffness, dilation,
rotations; qc, fs)."""
from __future__ import annotations

import math

import numpy as np

from vcc.diagnose.compare import Comparison
from vcc.diagnose.models import Observed

__all__ = ["describe"]


def _rel(a, b) -> float:
    return (a - b) / abs(b) if b != 0 else math.inf


def _pct(x: float) -> str:
    return f"{100 * abs(x):.0f} %"


def _features_tx(e, sr, ev, e_max=None):
    """Summary numbers of a triaxial curve from its records (up to ``e_max``): peak q/p (of a 3-point running
    mean, so one stick-slip spike does not make the peak), strain at peak, mean q/p over the second half,
    strain to half the peak and the secant slope of q/p there (initial stiffness), final eps_v and the dilatancy
    rate -d eps_v / d eps_a over the last 30 % of the strain."""
    e, sr, ev = (np.asarray(a, dtype=float) for a in (e, sr, ev))
    keep = np.isfinite(e) & np.isfinite(sr) & np.isfinite(ev)
    if e_max is not None:
        keep &= e <= e_max * (1 + 1e-9)
    e, sr, ev = e[keep], sr[keep], ev[keep]
    sm = np.convolve(sr, np.ones(3) / 3.0, mode="same") if sr.size >= 5 else sr
    if sr.size >= 5:
        sm[0], sm[-1] = sr[0], sr[-1]
    i = int(np.argmax(sm))
    half = 0.5 * sm[i]
    j = int(np.argmax(sr >= half))
    if j > 0:
        e50 = e[j - 1] + (half - sr[j - 1]) * (e[j] - e[j - 1]) / (sr[j] - sr[j - 1])
    else:
        e50 = e[0] if e[0] > 0 else math.nan
    late = e >= e[0] + 0.7 * (e[-1] - e[0])
    slope = np.polyfit(e[late], ev[late], 1)[0] if late.sum() >= 2 else math.nan
    second = e >= 0.5 * (e[0] + e[-1])
    return {"peak_stress_ratio": float(sm[i]), "strain_at_peak": float(e[i]),
            "residual_stress_ratio": float(np.mean(sr[second])), "strain_to_half_peak": float(e50),
            "secant_slope_half_peak": float(half / e50) if e50 > 0 else math.nan,
            "final_volumetric_strain": float(ev[-1]), "dilatancy_rate": float(-slope)}


def _thirds(x, r):
    n = len(r)
    k = max(1, n // 3)
    parts = [slice(0, k), slice(k, 2 * k), slice(2 * k, n)]
    return [float(np.nanmean(r[p])) for p in parts], [(float(x[p][0]), float(x[p][-1])) for p in parts]


def _along(x, rel, where_name: str, unit: str) -> str:
    """'at every depth' / 'mainly at small strain (< 0.02)' from the relative residual along the grid."""
    m, spans = _thirds(x, rel)
    if all(np.sign(v) == np.sign(m[0]) for v in m) and max(abs(v) for v in m) <= 2.0 * min(abs(v) for v in m) + 0.02:
        return f"at every {where_name}"
    k = int(np.argmax(np.abs(m)))
    lo, hi = spans[k]
    names = ({"strain": ("at small strain", "around mid strain", "at large strain"),
              "depth": ("near the top", "at mid depth", "in the deepest third")})[where_name]
    return f"mainly {names[k]} ({lo:.3g}-{hi:.3g}{' ' + unit if unit else ''})"


def _describe_relative(label: str, rel: float, thr: float, along: str) -> str:
    if abs(rel) <= thr:
        return f"{label} right ({100 * rel:+.0f} %)"
    return " ".join(x for x in (label, _pct(rel), "low" if rel < 0 else "high", along) if x)


def describe(comp: Comparison, obs: Observed, feature_noise: dict | None = None) -> tuple[list[str], dict]:
    """Words and numbers on what ``obs`` gets wrong against the measured test (simulated vs measured)."""
    feature_noise = feature_noise or {}
    vals = comp.values(obs)
    words, nums = [], {}
    by = {ch.name: (ch, v) for ch, v in zip(comp.channels, vals)}

    def thr_for(name, meas):
        sd = feature_noise.get(name, 0.0)
        return max(0.03, 2.0 * sd / abs(meas)) if meas else 0.03

    if comp.model.kind == "cpt":
        for name in ("qc", "fs"):
            if name not in by:
                continue
            ch, v = by[name]
            ok = np.isfinite(v)
            rel = (v[ok] - ch.measured[ok]) / np.abs(ch.measured[ok])
            mean_rel = float(np.mean(rel))
            noise_rel = float(np.mean(ch.sd[ok] / np.abs(ch.measured[ok])))
            nums[f"{name}_relative_error"] = mean_rel
            words.append(_describe_relative(name, mean_rel, max(0.03, 2 * noise_rel),
                                            _along(ch.x[ok], rel, "depth", "m")))
        if "fs" in by and "qc" in by:
            (cq, vq), (cf, vf) = by["qc"], by["fs"]
            ok = np.isfinite(vq) & np.isfinite(vf)
            rs, rm = vf[ok] / vq[ok], cf.measured[ok] / cq.measured[ok]
            rel = float(np.mean((rs - rm) / np.abs(rm)))
            nums["friction_ratio_relative_error"] = rel
            words.append(_describe_relative("fs/qc", rel, 0.05, ""))
        return [w.strip() for w in words], nums
    # triaxial
    t = comp.test
    e_grid = comp.grid
    chs, chv = by.get("stress_ratio"), by.get("volumetric_strain")
    if chs is not None and chv is not None:
        ok = np.isfinite(chs[1]) & np.isfinite(chv[1])
        e_max = min(float(t.axial_strain[-1]), float(obs.x[-1]))
        fm = _features_tx(t.axial_strain, t.stress_ratio, t.volumetric_strain, e_max)
        fs_ = _features_tx(obs.x, obs.curves["stress_ratio"], obs.curves["volumetric_strain"], e_max)
        nums["measured"] = fm
        nums["simulated"] = fs_
        rel_peak = _rel(fs_["peak_stress_ratio"], fm["peak_stress_ratio"])
        nums["peak_stress_ratio_relative_error"] = rel_peak
        words.append(_describe_relative("peak q/p", rel_peak, thr_for("peak_stress_ratio",
                                        fm["peak_stress_ratio"]), "") +
                     f" ({fs_['peak_stress_ratio']:.3f} vs {fm['peak_stress_ratio']:.3f})")
        rel_k = _rel(fs_["secant_slope_half_peak"], fm["secant_slope_half_peak"])
        nums["stiffness_relative_error"] = rel_k
        thr = thr_for("secant_slope_half_peak", fm["secant_slope_half_peak"])
        # the strain to half the peak is resolved to about one record spacing
        de = float(np.median(np.diff(t.axial_strain)))
        res = de / fm["strain_to_half_peak"] if fm["strain_to_half_peak"] > 0 else math.inf
        if res > 0.5:
            words.append(f"initial stiffness not resolved (half the peak q/p within "
                         f"{fm['strain_to_half_peak']:.2g} strain, records every {de:.2g})")
        elif abs(rel_k) <= max(thr, 0.1, res):
            words.append(f"initial stiffness right (secant of q/p to half its peak {100 * rel_k:+.0f} %)")
        else:
            ratio = (1.0 + rel_k) if rel_k > 0 else 1.0 / (1.0 + rel_k)
            words.append(f"initial stiffness {ratio:.1f}x too {'high' if rel_k > 0 else 'low'} (strain to half "
                         f"the peak q/p {fs_['strain_to_half_peak']:.2g} vs {fm['strain_to_half_peak']:.2g})")
        rel_r = _rel(fs_["residual_stress_ratio"], fm["residual_stress_ratio"])
        nums["residual_stress_ratio_relative_error"] = rel_r
        dm, ds = fm["dilatancy_rate"], fs_["dilatancy_rate"]
        nums["dilatancy_rate"] = {"measured": dm, "simulated": ds}
        thr = max(2.0 * feature_noise.get("dilatancy_rate", 0.0), 0.05 * abs(dm), 0.02)
        if abs(ds - dm) <= thr:
            words.append(f"dilation right (rate {ds:.3f} vs {dm:.3f})")
        else:
            words.append(f"dilation too {'large' if ds > dm else 'small'} (rate -d eps_v/d eps_a {ds:.3f} vs "
                         f"{dm:.3f})")
        rel_sr = (chs[1][ok] - chs[0].measured[ok]) / np.abs(chs[0].measured[ok])
        nums["stress_ratio_along"] = _along(e_grid[ok], rel_sr, "strain", "")
        if abs(rel_peak) > thr_for("peak_stress_ratio", fm["peak_stress_ratio"]):
            words[0] = words[0] + f", {nums['stress_ratio_along']}"
    if "mean_rotation_band" in by:
        ch, v = by["mean_rotation_band"]
        rs, rm = float(v[0]), float(ch.measured[0])
        nums["mean_rotation_band"] = {"measured": rm, "simulated": rs}
        ratio = rs / rm if rm > 0 else math.inf
        thr = max(2.0 * ch.sd[0] / rm, 0.1) if rm > 0 else 0.1
        if abs(ratio - 1.0) <= thr:
            words.append(f"rotations in the band right ({rs:.3g} vs {rm:.3g} rad)")
        elif ratio > 1:
            words.append(f"rotations in the band {ratio:.1f}x too large ({rs:.3g} vs {rm:.3g} rad)")
        else:
            words.append(f"rotations in the band {1 / ratio:.1f}x too small ({rs:.3g} vs {rm:.3g} rad)")
    return words, nums
