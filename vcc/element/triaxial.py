"""The drained triaxial test of a DEM element (the seeds' calibration test): its public names in one place, its job
files (vcc.element.job; its command line: vcc.cli.triaxial).

The test lives in these modules (each says what it does): :mod:`vcc.element.spec` (TriaxialSpec),
:mod:`vcc.element.sample` (lattice, box walls, isotropic preparation), :mod:`vcc.element.run` (the model switch and
the drained compression; the test's conventions in its docstring), :mod:`vcc.element.kinematics` (grain rotations,
local strain, the shear band), :mod:`vcc.element.result` (TriaxialResult, CSV/HDF5/PNG), :mod:`vcc.element.series`
(the rotation series).
"""
from __future__ import annotations

from vcc.element.job import JOB_KEYS, TriaxialJob, TriaxialJobError, job_from_dict, load_job, loads_job
from vcc.element.kinematics import (accumulate_rotation, compose_rotation, homogeneous_gradient,
                                    local_deviatoric_strain, rotation_angle)
from vcc.element.result import TriaxialResult
from vcc.element.run import build_simulation, run_triaxial
from vcc.element.sample import (Prepared, box_strains, mass_median_diameter, prepare,
                                principal_stresses, wall_stresses)
from vcc.element.series import plot_series, run_series, series_table
from vcc.element.spec import SERIES, TriaxialSpec

__all__ = ["TriaxialSpec", "TriaxialResult", "Prepared", "prepare", "build_simulation", "run_triaxial", "run_series",
           "series_table", "plot_series", "TriaxialJob", "TriaxialJobError", "load_job", "loads_job", "job_from_dict",
           "JOB_KEYS", "box_strains", "wall_stresses", "principal_stresses",
           "mass_median_diameter", "local_deviatoric_strain", "homogeneous_gradient", "accumulate_rotation",
           "compose_rotation", "rotation_angle", "SERIES"]
