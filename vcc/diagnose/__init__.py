"""``vcc diagnose``: what the simulation gets wrong against measured data, why, and what an extension gains.

The method is told in :mod:`vcc.diagnose.diagnosis`. Modules, bottom up: ``candidates`` (the causes: extensions,
recalibrations, conditions), ``conditions`` (a test's stated conditions into the model; the candidates they rule
out), ``settings`` (the method's numbers), ``statistics`` (noise, significance), ``models`` (the Model protocol, the triaxial and CPT
models, the run cache, job files in), ``compare`` (measured vs simulated on one grid), ``words`` (the misfit in
words), ``diagnosis`` (ranking, fitting, verdict), ``report`` (markdown, JSON, PNG, the extended job). The command
line is :mod:`vcc.cli.diagnose`. The public names are importable from here.
"""
from vcc.diagnose.candidates import CANDIDATES, Candidate, candidate
from vcc.diagnose.compare import Comparison, build_comparison
from vcc.diagnose.conditions import ConditionNote, screen
from vcc.diagnose.diagnosis import Diagnosis, diagnose, precompute
from vcc.diagnose.models import CPTModel, CPTSimulator, Model, Observed, RunCache, TriaxialModel, load_model
from vcc.diagnose.report import write_job, write_report
from vcc.diagnose.settings import DiagnoseSettings
from vcc.diagnose.statistics import f_survival, roughness_sd

__all__ = ["Candidate", "CANDIDATES", "candidate", "ConditionNote", "screen", "DiagnoseSettings", "Model", "CPTSimulator", "Observed",
           "TriaxialModel", "CPTModel", "RunCache", "Comparison", "build_comparison", "Diagnosis", "diagnose",
           "precompute", "load_model", "write_job", "write_report", "f_survival", "roughness_sd"]
