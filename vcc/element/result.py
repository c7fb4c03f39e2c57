"""The result of a triaxial test (:class:`TriaxialResult`): records along the shearing, scalars, per-grain fields;
CSV, HDF5 and PNG."""
from __future__ import annotations

import ast
import csv
import json
import os
from dataclasses import dataclass, fields

import h5py
import numpy as np

from vcc.element.spec import TriaxialSpec
from vcc.io import csvmeta

__all__ = ["TriaxialResult", "RECORD_COLUMNS"]


RECORD_COLUMNS = (
    # name, unit, description
    ("axial_strain", "-", "eps_a = (H0 - H)/H0, compression positive"),
    ("volumetric_strain", "-", "eps_v = (V0 - V)/V0, compression positive (dilation < 0)"),
    ("sigma1", "Pa", "axial stress: mean of the plates' normal force / area (periodic cell: sigma_zz of the contacts)"),
    ("sigma3", "Pa", "lateral stress: mean over the four lateral walls (periodic cell: (sigma_xx + sigma_yy)/2)"),
    ("q", "Pa", "deviator stress sigma1 - sigma3"),
    ("p", "Pa", "mean stress (sigma1 + 2 sigma3)/3"),
    ("stress_ratio", "-", "q/p"),
    ("inertial_number", "-", "I = eps_dot d50 / sqrt(p/rho), rho after density scaling"),
    ("coordination", "-", "grain-grain contacts per grain"),
    ("porosity", "-", "1 - solid volume / box volume"),
    ("time", "s", "since the start of shearing"),
    ("rotation_band", "rad", "mean net rotation of the grains of the final shear band"),
    ("rotation_outside", "rad", "mean net rotation of the other grains"),
    ("rotation_mean", "rad", "mean net rotation of all grains"),
)
_HISTORY_NAMES = {"inertial_number": "inertial_number_history"}


@dataclass(eq=False)
class TriaxialResult:
    """A triaxial test: records along the shearing (arrays), scalars, and per-grain fields (by global id)."""

    spec: TriaxialSpec
    axial_strain: np.ndarray               # eps_a [-], compression positive
    volumetric_strain: np.ndarray          # eps_v [-], compression positive (dilation < 0)
    sigma1: np.ndarray                     # [Pa]
    sigma3: np.ndarray                     # [Pa]
    q: np.ndarray                          # [Pa]
    p: np.ndarray                          # [Pa]
    stress_ratio: np.ndarray               # q/p [-]
    inertial_number_history: np.ndarray    # I at each record [-]
    coordination: np.ndarray               # grain-grain contacts per grain [-]
    porosity: np.ndarray                   # [-]
    time: np.ndarray                       # since the start of shearing [s]
    rotation_band: np.ndarray              # mean net rotation of the (final) band's grains at each record [rad]
    rotation_outside: np.ndarray           # ... of the other grains [rad]
    rotation_mean: np.ndarray              # ... of all grains [rad]
    # scalars
    inertial_number: float                 # mean I over the shearing [-]
    strain_rate: float                     # initial axial strain rate [1/s]
    d50: float                             # mass-median diameter [m]
    dt: float                              # time step [s]
    initial_porosity: float                # at the start of shearing [-]
    mean_rotation_band: float              # mean net rotation in the band at the end [rad] (nan: no band)
    mean_rotation_outside: float           # ... outside it [rad] (nan: every grain in the band)
    band_fraction: float                   # fraction of grains in the band [-]
    steps: int = 0                         # shearing steps [-]
    prep_steps: int = 0                    # preparation steps [-]
    seconds: float = 0.0                   # wall-clock time of this run (preparation excluded) [s]
    label: str = ""                        # rotation case
    # the shear band found from the local strain field (vcc.element.band); NaN when none formed
    band_found: bool = False               # a localised band exists (contrast and R^2 criteria) [-]
    band_inclination_deg: float = float("nan")   # band plane to the plane normal to the axial direction [deg]
    band_thickness_d50: float = float("nan")     # full width at half maximum of the eps_q profile [d50]
    band_contrast: float = float("nan")          # mean eps_q inside / outside the band [-]
    band_rotation_in: float = float("nan")       # mean net rotation of the band's grains at the end [rad]
    band_rotation_out: float = float("nan")      # ... of the other grains [rad]
    # per grain, ordered by gid (None after from_csv)
    rotation: np.ndarray | None = None             # net rotation angle in [0, pi] [rad]
    rotation_path: np.ndarray | None = None        # int |w| dt [rad]
    deviatoric_strain: np.ndarray | None = None    # local eps_q over the shearing [-]
    in_band: np.ndarray | None = None              # eps_q > band_threshold
    mu_r: np.ndarray | None = None                 # rolling friction [-]
    x_start: np.ndarray | None = None              # positions at the start of shearing [m]
    x_end: np.ndarray | None = None                # ... at the end [m]
    radius: np.ndarray | None = None               # [m]

    # ------------------------------------------------------------------ derived numbers
    @property
    def peak_stress_ratio(self) -> float:
        """max q/p [-]."""
        return float(np.nanmax(self.stress_ratio))

    @property
    def max_dilation(self) -> float:
        """Largest dilation -eps_v [-] (> 0 when the sample has expanded past its initial volume)."""
        return float(np.nanmax(-self.volumetric_strain))

    @property
    def dilatancy_rate(self) -> float:
        """-d eps_v / d eps_a over the last third of the test [-] (> 0: dilating)."""
        k = max(2, len(self.axial_strain) // 3)
        a, v = self.axial_strain[-k:], self.volumetric_strain[-k:]
        return float(-np.polyfit(a, v, 1)[0])

    def summary(self) -> str:
        band = (f"shear band {self.band_inclination_deg:.0f} deg, {self.band_thickness_d50:.1f} d50 thick, rotation "
                f"in / out {self.band_rotation_in:.4f} / {self.band_rotation_out:.4f} rad" if self.band_found
                else "no shear band (diffuse strain)")
        return (f"{self.label}: peak q/p {self.peak_stress_ratio:.3f}, max dilation {self.max_dilation:.4f}, "
                f"final eps_v {self.volumetric_strain[-1]:+.4f} at eps_a {self.axial_strain[-1]:.3f}; band "
                f"{100 * self.band_fraction:.0f} % of the grains, mean rotation in / out "
                f"{self.mean_rotation_band:.4f} / {self.mean_rotation_outside:.4f} rad; I = "
                f"{self.inertial_number:.2e}; porosity {self.initial_porosity:.4f}; {self.steps} steps, "
                f"{self.seconds:.1f} s; {band}")

    # ------------------------------------------------------------------ I/O
    def _columns(self):
        return [(name, getattr(self, _HISTORY_NAMES.get(name, name)), unit) for name, unit, _ in RECORD_COLUMNS]

    def _metadata(self) -> dict:
        meta = {"label": self.label}
        for k in ("inertial_number", "strain_rate", "d50", "dt", "initial_porosity", "mean_rotation_band",
                  "mean_rotation_outside", "band_fraction", "steps", "prep_steps", "seconds", "band_found",
                  "band_inclination_deg", "band_thickness_d50", "band_contrast", "band_rotation_in",
                  "band_rotation_out"):
            meta[k] = getattr(self, k)
        for f in fields(TriaxialSpec):
            meta[f"spec.{f.name}"] = getattr(self.spec, f.name)
        return meta

    def to_csv(self, path) -> str:
        """Records as CSV, the scalars and the spec as ``# key = value`` lines before the header."""
        path = os.fspath(path)
        cols = self._columns()
        with open(path, "w", newline="", encoding="utf-8") as fh:
            fh.write("# vcc triaxial test (vcc.element.triaxial); compression positive; units: "
                     + ", ".join(f"{n} [{u}]" for n, _, u in cols) + "\n")
            for k, v in self._metadata().items():
                fh.write(f"# {k} = {v!r}\n")
            w = csv.writer(fh)
            w.writerow([n for n, _, _ in cols])
            for row in zip(*[c for _, c, _ in cols]):
                w.writerow([repr(float(v)) for v in row])
        return path

    @classmethod
    def from_csv(cls, path) -> "TriaxialResult":
        """Read back :meth:`to_csv` (per-grain fields are not in the CSV: None)."""
        path = os.fspath(path)
        t = csvmeta.read(path, strict_meta=False)      # the one '# key = value' CSV reader
        meta = {k: _literal(e.text) for k, e in t.meta.items()}
        header = [c.text for c in t.header]
        rows = []
        for lineno, cells in t.rows:
            if len(cells) != len(header):
                raise ValueError(f"{path} line {lineno}: {len(cells)} values, the header has {len(header)}")
            rows.append([csvmeta.number(c, path, lineno, j + 1, header[j], allow_nan=True) for j, c in enumerate(cells)])
        data = np.array(rows, float).reshape(-1, len(header))
        missing = [n for n, _, _ in RECORD_COLUMNS if n not in header]
        if missing:
            raise ValueError(f"{path}: header {header} lacks the columns {missing}")
        arrays = {_HISTORY_NAMES.get(n, n): data[:, header.index(n)] for n, _, _ in RECORD_COLUMNS}
        spec_kw = {k[5:]: v for k, v in meta.items() if k.startswith("spec.")}
        known = {f.name for f in fields(TriaxialSpec)}
        spec = TriaxialSpec(**{k: v for k, v in spec_kw.items() if k in known})
        scal = {k: meta.get(k, float("nan")) for k in ("inertial_number", "strain_rate", "d50", "dt",
                                                        "initial_porosity", "mean_rotation_band",
                                                        "mean_rotation_outside", "band_fraction")}
        ints = {k: int(meta.get(k, 0)) for k in ("steps", "prep_steps")}
        band = {k: float(meta.get(k, float("nan"))) for k in ("band_inclination_deg", "band_thickness_d50",
                                                               "band_contrast", "band_rotation_in",
                                                               "band_rotation_out")}
        band["band_found"] = bool(meta.get("band_found", False))
        return cls(spec=spec, **arrays, **{k: float(v) for k, v in scal.items()}, **ints, **band,
                   seconds=float(meta.get("seconds", 0.0)), label=str(meta.get("label", spec.label)))

    def to_hdf5(self, path) -> str:
        """Records, per-grain fields and scalars in HDF5; each dataset has a ``unit`` attribute; /spec echoes
        the specification as attributes."""
        path = os.fspath(path)
        with h5py.File(path, "w") as f:
            g = f.create_group("records")
            for name, values, unit in self._columns():
                ds = g.create_dataset(name, data=np.asarray(values, float))
                ds.attrs["unit"] = unit
                ds.attrs["description"] = next(d for n, _, d in RECORD_COLUMNS if n == name)
            grains = f.create_group("grains")
            for name, unit in (("rotation", "rad"), ("rotation_path", "rad"), ("deviatoric_strain", "-"),
                               ("in_band", "-"), ("mu_r", "-"), ("x_start", "m"), ("x_end", "m"), ("radius", "m")):
                v = getattr(self, name)
                if v is not None:
                    ds = grains.create_dataset(name, data=np.asarray(v))
                    ds.attrs["unit"] = unit
            for k, v in self._metadata().items():
                if k.startswith("spec."):
                    continue
                f.attrs[k] = v
            scalar_units = {"inertial_number": "-", "strain_rate": "1/s", "d50": "m", "dt": "s",
                            "initial_porosity": "-", "mean_rotation_band": "rad", "mean_rotation_outside": "rad",
                            "band_fraction": "-", "seconds": "s"}
            f.attrs["units"] = json.dumps(scalar_units)
            sg = f.create_group("spec")
            for fl in fields(TriaxialSpec):
                v = getattr(self.spec, fl.name)
                sg.attrs[fl.name] = "None" if v is None else v
        return path

    def plot(self, path_png) -> str:
        """q/p, eps_v and q against eps_a, and the rotations inside / outside the band (PNG, Agg)."""
        # matplotlib only when a plot is asked for (an optional, heavy dependency)
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
        fig = Figure(figsize=(11.0, 8.0), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.subplots(2, 2)
        ea = 100 * self.axial_strain
        ax[0, 0].plot(ea, self.stress_ratio)
        ax[0, 0].set_ylabel("q/p [-]")
        ax[0, 1].plot(ea, 100 * self.volumetric_strain)
        ax[0, 1].set_ylabel(r"$\varepsilon_v$ [%] (compression > 0)")
        ax[1, 0].plot(ea, self.q / 1e3)
        ax[1, 0].set_ylabel("q [kPa]")
        for a in (ax[0, 0], ax[0, 1], ax[1, 0]):
            a.set_xlabel(r"$\varepsilon_a$ [%]")
            a.grid(alpha=0.3)
        a = ax[1, 1]
        if self.rotation is not None and self.in_band is not None:
            r = np.degrees(self.rotation)
            top = max(float(r.max()), 1e-6)
            bins = np.linspace(0.0, top, 40)
            for sel, what in ((self.in_band, "in band"), (~self.in_band, "outside")):
                if sel.any():        # an empty group has no density
                    a.hist(r[sel], bins=bins, alpha=0.6, label=f"{what} ({int(sel.sum())})", density=True)
            a.set_xlabel("net grain rotation [deg]")
            a.set_ylabel("density [1/deg]")
            a.legend()
        else:
            a.plot(ea, np.degrees(self.rotation_band), label="in band")
            a.plot(ea, np.degrees(self.rotation_outside), label="outside")
            a.set_xlabel(r"$\varepsilon_a$ [%]")
            a.set_ylabel("mean rotation [deg]")
            a.legend()
        fig.suptitle(f"triaxial {self.label}: p0 = {self.spec.confining_stress / 1e3:g} kPa, mu = "
                     f"{self.spec.friction:g}, I = {self.inertial_number:.1e}, n0 = {self.initial_porosity:.3f}")
        fig.tight_layout()
        path_png = os.fspath(path_png)
        fig.savefig(path_png)
        return path_png


def _literal(text: str):
    """A metadata value as to_csv wrote it (repr of a number, string, None...); 'nan'/'inf' as floats."""
    v = text.strip()
    try:
        return ast.literal_eval(v)
    except (ValueError, SyntaxError):
        return float(v) if v in ("nan", "inf", "-inf") else v


def assemble_result(spec, rec: dict, snaps, in_band, rotation, path, eq, mu_r, x_start, x_end, prep, rate: float,
                    dt: float, steps: int, seconds: float, band_kw: dict) -> TriaxialResult:
    """The TriaxialResult of a shearing stage, rigid box or periodic cell: the recorded histories ``rec``, the
    rotation snapshots (per record, per grain [rad]) split in and outside the band mask ``in_band``, and the
    run's figures (strain rate [1/s], dt [s], steps, seconds [s]); band_kw: the shear-band fields."""
    snaps = np.array(snaps)
    rec["rotation_band"] = snaps[:, in_band].mean(axis=1) if in_band.any() else np.full(len(snaps), np.nan)
    rec["rotation_outside"] = snaps[:, ~in_band].mean(axis=1) if (~in_band).any() else np.full(len(snaps), np.nan)
    rec["rotation_mean"] = snaps.mean(axis=1)
    arrays = {_HISTORY_NAMES.get(k, k): np.asarray(v, float) for k, v in rec.items()}
    shear_i = arrays["inertial_number_history"][1:]
    return TriaxialResult(
        spec=spec, **arrays,
        inertial_number=float(np.nanmean(shear_i)) if len(shear_i) else float("nan"),
        strain_rate=float(rate), d50=prep.d50, dt=float(dt), initial_porosity=float(arrays["porosity"][0]),
        mean_rotation_band=float(rotation[in_band].mean()) if in_band.any() else float("nan"),
        mean_rotation_outside=float(rotation[~in_band].mean()) if (~in_band).any() else float("nan"),
        band_fraction=float(in_band.mean()), steps=steps, prep_steps=prep.steps,
        seconds=seconds, label=spec.label, rotation=rotation, rotation_path=path,
        deviatoric_strain=eq, in_band=in_band, mu_r=np.asarray(mu_r, float), x_start=x_start, x_end=x_end,
        radius=prep.radius.copy(), **band_kw)
