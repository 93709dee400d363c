"""Parameter sweeps: the grids of the paper (Zhang et al. 2018) or any grid in a file, run
locally or on a cluster.

A sweep is a list of *cases*. A case is one run of one driver: a triaxial test at one confining
pressure, or a critical-spin search at one bulk density, for one contact-parameter set. Cases are
independent, so they run several at a time (each with its own MPI ranks) or as a SLURM job array.

Every finished case writes ``<outdir>/cases/<case-id>/result.json`` atomically (write to a
temporary file, then rename), so an interrupted sweep restarted with the same command skips the
finished cases and redoes only the rest. ``rubble sweep collect`` aggregates the results into CSV
and Markdown tables shaped like the two grids, fits Drucker-Prager lines per parameter set, and
draws the figures.

The package is split by stage, and every public name is importable from here as well:

- :mod:`.grid`: the paper's grids, grid files, case names, the check of a grid before any work;
- :mod:`.run`: running the cases (several at a time, resumable) and the SLURM job array;
- :mod:`.cases`: the runners of one triaxial or spin-up case;
- :mod:`.collect`: tables, figures, the comparison of two sweeps, the theory figure;
- :mod:`.status`: where each case of a sweep or record stands, without running anything;
- :mod:`.park`: an unfinished spin-up case or body preparation packed to go on elsewhere.

The command line (``rubble sweep ...``) is in :mod:`rubble.cli`.

Case kinds and what runs them (a ``module:function`` taking ``(params, preset, workdir, nprocs)``
and returning a JSON-able dict):

- ``triaxial``: params ``mu_s, beta, c, sigma3``; returns at least ``E, nu, sigma1_peak,
  sigma3, I1, sqrtJ2`` (the failure point).
- ``spinup``: params ``mu_s, beta, c, rho_bulk`` and optionally the gravity solver
  ``grav_mode, theta, grav_every`` (passed to inputs/spinup/in.spinup as they are); returns at
  least ``T_c`` (hours) and the failure point ``I1, sqrtJ2`` of the critical RVE.
- any ``module:function`` given with ``--runner`` (used by the tests with a synthetic model).
"""

from __future__ import annotations


from .cases import (PRESETS, SPINUP_PRESETS, TRIAXIAL_PRESETS, failure_point, spinup_case,
                    triaxial_case, unpack_specimen)
from .collect import (body_semi_axes, collect, compare, finished_results, publish,
                      theory_figure)
from .grid import (OPTIONAL_KEYS, REQUIRED_KEYS, SLIP_RULES, SPINUP_DENSITIES,
                   SPINUP_SOLVER_KEYS, TRIAXIAL_DECK_KEYS,
                   TRIAXIAL_PRESSURES, case_id, load_grid, spec_cases, spinup_parameter_sets,
                   triaxial_parameter_sets, validate_cases)
from .status import format_status, last_thermo_row, sweep_status
from .run import (RUNNERS, Progress, check_sweep, resolve_runner, result_path, run_case,
                  run_sweep, write_json_atomic, write_slurm)

__all__ = ["SPINUP_PRESETS", "TRIAXIAL_PRESETS", "failure_point", "spinup_case", "triaxial_case",
           "unpack_specimen",
           "body_semi_axes", "collect", "compare", "finished_results", "publish",
           "theory_figure",
           "OPTIONAL_KEYS", "PRESETS",
           "REQUIRED_KEYS", "SLIP_RULES", "SPINUP_DENSITIES", "SPINUP_SOLVER_KEYS",
           "TRIAXIAL_DECK_KEYS", "TRIAXIAL_PRESSURES",
           "case_id", "load_grid", "spec_cases", "spinup_parameter_sets",
           "triaxial_parameter_sets", "validate_cases", "RUNNERS", "Progress", "check_sweep",
           "resolve_runner", "result_path", "run_case", "run_sweep", "write_json_atomic",
           "write_slurm", "sweep_status", "format_status", "last_thermo_row"]
