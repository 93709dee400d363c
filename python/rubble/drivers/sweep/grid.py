"""Sweep grids: the two grids of the paper (Zhang et al. 2018: the triaxial calibration and the
spin-up study), grid files, case names, and the check of a grid before any work starts."""

from __future__ import annotations

import itertools
import json
import math
import os
import re
from pathlib import Path
from typing import Dict, List, Optional, Sequence

__all__ = ["TRIAXIAL_PRESSURES", "SPINUP_DENSITIES", "SPINUP_SOLVER_KEYS",
           "STUDY_RHO_P_PER_RHO_B", "study_particle_density",
           "TRIAXIAL_DECK_KEYS", "SLIP_RULES",
           "REQUIRED_KEYS", "OPTIONAL_KEYS", "triaxial_parameter_sets", "spinup_parameter_sets",
           "spec_cases", "load_grid", "validate_cases", "case_id"]


TRIAXIAL_PRESSURES = (50e3, 100e3, 200e3)
SPINUP_DENSITIES = (1800.0, 2400.0, 3000.0)

# grid keys passed to the spin-up deck as they are: the gravity solver of fix gravity/tree
SPINUP_SOLVER_KEYS = ("grav_mode", "theta", "grav_every", "grav_tol")

# the keys every case of a kind needs (numbers), and the ones it may have, for the kinds'
# own runners (a --runner of the user's takes whatever keys it likes)
REQUIRED_KEYS: Dict[str, tuple] = {"triaxial": ("mu_s", "beta", "c", "sigma3"),
                                   "spinup": ("mu_s", "beta", "c", "rho_bulk")}
# optional keys of a triaxial case that are in.triaxial variables: the slip rule of pair_style
# rubble (a word: truncate or reset), the overlap at which the run stops, and the contact
# stiffness k_N (N/m; the case's dt follows it, rubble.drivers.triaxial.scaled_dt)
TRIAXIAL_DECK_KEYS = ("slip", "overlap_stop", "kn")
SLIP_RULES = ("truncate", "reset")
OPTIONAL_KEYS: Dict[str, tuple] = {"triaxial": ("rate",) + TRIAXIAL_DECK_KEYS,
                                   "spinup": ("rate", "rho_p", "body_seed") + SPINUP_SOLVER_KEYS}
# keys that must be > 0 (the others >= 0, except the solver's mode)
POSITIVE_KEYS = ("sigma3", "rho_bulk", "rho_p", "rate", "theta", "grav_every", "overlap_stop",
                 "body_seed", "kn")

# the study's particle density for its nominal bulk density: 3.3 g/cc for 2.4 g/cc (Z18 Sect. 4),
# the same ratio for 1.8 and 3.0 g/cc (2.475 and 4.125 g/cc); docs/model.md eq. (19)
STUDY_RHO_P_PER_RHO_B = 3300.0 / 2400.0


def study_particle_density(rho_bulk: float) -> float:
    """The particle density the study gives its body of nominal bulk density ``rho_bulk``."""
    return rho_bulk * STUDY_RHO_P_PER_RHO_B


def triaxial_parameter_sets() -> List[dict]:
    """The triaxial grid: mu_S x beta with c = 0, then the cohesion series at mu_S = beta = 0.5."""
    sets = [dict(mu_s=m, beta=b, c=0.0) for m in (0.3, 0.5, 1.0) for b in (0.3, 0.5, 0.7, 1.0)]
    sets += [dict(mu_s=0.5, beta=0.5, c=c) for c in (31.4e3, 94.2e3, 156.8e3, 219.5e3, 313.8e3)]
    return sets


def spinup_parameter_sets() -> List[dict]:
    """The spin-up grid: mu_S x beta with c = 0, then the cohesion series at mu_S = beta = 0.5."""
    sets = [dict(mu_s=m, beta=b, c=0.0) for m in (0.5, 1.0) for b in (0.3, 0.5, 0.7)]
    sets += [dict(mu_s=0.5, beta=0.5, c=c) for c in (100.0, 200.0, 400.0, 800.0, 1600.0)]
    return sets


def spec_cases(kind: str) -> List[dict]:
    """All cases of one of the paper's grids (parameter sets x pressures or densities)."""
    if kind == "triaxial":
        return [dict(p, sigma3=s) for p in triaxial_parameter_sets() for s in TRIAXIAL_PRESSURES]
    if kind == "spinup":
        # the study's convention: each case carries the particle density the study states
        return [dict(p, rho_bulk=r, rho_p=study_particle_density(r))
                for p in spinup_parameter_sets() for r in SPINUP_DENSITIES]
    raise ValueError(f"unknown grid kind {kind!r} (expected triaxial or spinup)")


def validate_cases(kind: str, cases: Sequence[dict], runner: Optional[str] = None,
                   where: str = "the grid") -> None:
    """Refuse a grid that its runner could not run, before any case starts.

    For the kinds' own runners every case needs the keys of :data:`REQUIRED_KEYS` (numbers,
    sigma3 and rho_bulk > 0, mu_s, beta, c >= 0) and may have those of :data:`OPTIONAL_KEYS`;
    another key is a misspelling. A runner given as ``module:function`` is the user's: only the
    kind must be known to it, so nothing is checked but that every case is a mapping.
    """
    if not cases:
        raise ValueError(f"{where} has no cases")
    for k, c in enumerate(cases):
        if not isinstance(c, dict):
            raise ValueError(f"{where}: case {k} is not a mapping of parameters: {c!r}")
    if runner is not None or kind not in REQUIRED_KEYS:
        if runner is None:
            raise ValueError(f"{where}: no runner for kind {kind!r}; give one with --runner "
                             f"module:function (or kind triaxial or spinup)")
        return
    need, may = REQUIRED_KEYS[kind], OPTIONAL_KEYS[kind]
    for k, c in enumerate(cases):
        missing = [key for key in need if key not in c]
        if missing:
            raise ValueError(f"{where}: case {k} ({c}) lacks {', '.join(missing)} "
                             f"(a {kind} case needs {', '.join(need)})")
        unknown = [key for key in c if key not in need + may]
        if unknown:
            raise ValueError(f"{where}: case {k} has unknown key(s) {', '.join(unknown)} "
                             f"(a {kind} case takes {', '.join(need + may)})")
        for key, v in c.items():
            if key == "grav_mode":     # a mode of fix gravity/tree; LAMMPS checks the name
                if not isinstance(v, str) or not re.fullmatch(r"\w+", v):
                    raise ValueError(f"{where}: case {k}: grav_mode must be a word such as tree "
                                     f"or fmm, got {v!r}")
                continue
            if key == "slip":
                if v not in SLIP_RULES:
                    raise ValueError(f"{where}: case {k}: slip must be one of "
                                     f"{', '.join(SLIP_RULES)}, got {v!r}")
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{where}: case {k}: {key} must be a finite number, got {v!r}")
            if key == "body_seed" and v != int(v):
                raise ValueError(f"{where}: case {k}: body_seed must be a whole number, got {v!r}")
            if v < 0 or (v == 0 and key in POSITIVE_KEYS):
                raise ValueError(f"{where}: case {k}: {key} must be "
                                 f"{'> 0' if key in POSITIVE_KEYS else '>= 0'}, got {v!r}")


def load_grid(path: os.PathLike | str) -> dict:
    """Read and check a grid file (JSON).

    Either an explicit list, ``{"kind": "triaxial", "cases": [{...}, ...]}``, or a Cartesian
    product, ``{"kind": "spinup", "grid": {"mu_s": [0.5, 1.0], "beta": [0.5], "c": [0],
    "rho_bulk": [2400]}}``. An optional ``"runner": "module:function"`` overrides the kind's.
    The cases are checked with :func:`validate_cases`.
    """
    try:
        spec = json.loads(Path(path).read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not a JSON grid file ({e})") from None
    if not isinstance(spec, dict) or "kind" not in spec:
        raise ValueError(f"{path}: grid file needs a 'kind'")
    if "cases" in spec:
        cases = [dict(c) if isinstance(c, dict) else c for c in spec["cases"]]
    elif "grid" in spec:
        g = spec["grid"]
        if not isinstance(g, dict) or not all(isinstance(v, list) for v in g.values()):
            raise ValueError(f"{path}: 'grid' must map each key to a list of values")
        keys = list(g)
        cases = [dict(zip(keys, vals)) for vals in itertools.product(*(g[k] for k in keys))]
    else:
        raise ValueError(f"{path}: grid file needs 'cases' or 'grid'")
    if not cases:
        raise ValueError(f"{path}: the grid has no cases")
    validate_cases(spec["kind"], cases, spec.get("runner"), where=str(path))
    return dict(kind=spec["kind"], cases=cases, runner=spec.get("runner"))


def case_id(params: dict) -> str:
    """A stable, readable directory name for a case: keys sorted, values in %g.

    Only letters, digits, '.', '_', '+' and '-': the name ends up in LAMMPS variables and paths,
    where '=' or spaces would break an ``if`` test.
    """
    parts = []
    for k in sorted(params):
        v = params[k]
        parts.append(f"{k}{v:g}" if isinstance(v, (int, float)) else f"{k}-{v}")
    return re.sub(r"[^A-Za-z0-9._+-]", "-", "_".join(parts))
