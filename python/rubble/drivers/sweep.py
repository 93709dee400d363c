"""Parameter sweeps: the SPEC section 9 grids (or any grid in a file), run locally or on a cluster.

A sweep is a list of *cases*. A case is one run of one driver: a triaxial test at one confining
pressure, or a critical-spin search at one bulk density, for one contact-parameter set. Cases are
independent, so they run several at a time (each with its own MPI ranks) or as a SLURM job array.

Every finished case writes ``<outdir>/cases/<case-id>/result.json`` atomically (write to a
temporary file, then rename), so an interrupted sweep restarted with the same command skips the
finished cases and redoes only the rest. ``rubble sweep collect`` aggregates the results into CSV
and Markdown tables shaped like the two grids, fits Drucker-Prager lines per parameter set, and
draws the figures.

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

import argparse
import concurrent.futures as cf
import csv
import importlib
import itertools
import json
import math
import os
import re
import shlex
import sys
import tempfile
import time
import traceback

import numpy as np
from pathlib import Path
from typing import Callable, Dict, Iterable, List, Optional, Sequence

RUNNERS = {
    "triaxial": "rubble.drivers.sweep:triaxial_case",
    "spinup": "rubble.drivers.sweep:spinup_case",
}

PRESETS = ("test", "low", "paper")

# ----------------------------------------------------------------------------- the SPEC 9 grids

TRIAXIAL_PRESSURES = (50e3, 100e3, 200e3)
SPINUP_DENSITIES = (1800.0, 2400.0, 3000.0)


# grid keys passed to the spin-up deck as they are: the gravity solver of fix gravity/tree
SPINUP_SOLVER_KEYS = ("grav_mode", "theta", "grav_every")


def triaxial_parameter_sets() -> List[dict]:
    """SPEC 9, triaxial: mu_S x beta with c = 0, then the cohesion series at mu_S = beta = 0.5."""
    sets = [dict(mu_s=m, beta=b, c=0.0) for m in (0.3, 0.5, 1.0) for b in (0.3, 0.5, 0.7, 1.0)]
    sets += [dict(mu_s=0.5, beta=0.5, c=c) for c in (31.4e3, 94.2e3, 156.8e3, 219.5e3, 313.8e3)]
    return sets


def spinup_parameter_sets() -> List[dict]:
    """SPEC 9, spin-up: mu_S x beta with c = 0, then the cohesion series at mu_S = beta = 0.5."""
    sets = [dict(mu_s=m, beta=b, c=0.0) for m in (0.5, 1.0) for b in (0.3, 0.5, 0.7)]
    sets += [dict(mu_s=0.5, beta=0.5, c=c) for c in (100.0, 200.0, 400.0, 800.0, 1600.0)]
    return sets


def spec_cases(kind: str) -> List[dict]:
    """All cases of one SPEC 9 grid (parameter sets x pressures or densities)."""
    if kind == "triaxial":
        return [dict(p, sigma3=s) for p in triaxial_parameter_sets() for s in TRIAXIAL_PRESSURES]
    if kind == "spinup":
        return [dict(p, rho_bulk=r) for p in spinup_parameter_sets() for r in SPINUP_DENSITIES]
    raise ValueError(f"unknown grid kind {kind!r} (expected triaxial or spinup)")


def load_grid(path: os.PathLike | str) -> dict:
    """Read a grid file (JSON).

    Either an explicit list, ``{"kind": "triaxial", "cases": [{...}, ...]}``, or a Cartesian
    product, ``{"kind": "spinup", "grid": {"mu_s": [0.5, 1.0], "beta": [0.5], "c": [0],
    "rho_bulk": [2400]}}``. An optional ``"runner": "module:function"`` overrides the kind's.
    """
    spec = json.loads(Path(path).read_text())
    if "kind" not in spec:
        raise ValueError(f"{path}: grid file needs a 'kind'")
    if "cases" in spec:
        cases = [dict(c) for c in spec["cases"]]
    elif "grid" in spec:
        keys = list(spec["grid"])
        cases = [dict(zip(keys, vals)) for vals in itertools.product(*(spec["grid"][k] for k in keys))]
    else:
        raise ValueError(f"{path}: grid file needs 'cases' or 'grid'")
    if not cases:
        raise ValueError(f"{path}: the grid has no cases")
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


# ----------------------------------------------------------------------------- running cases


def resolve_runner(spec: str) -> Callable:
    mod, _, fn = spec.partition(":")
    if not fn:
        raise ValueError(f"runner {spec!r} must be 'module:function'")
    return getattr(importlib.import_module(mod), fn)


def write_json_atomic(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
    with os.fdopen(fd, "w") as fh:
        json.dump(data, fh, indent=1, sort_keys=True)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def result_path(outdir: Path, params: dict) -> Path:
    return outdir / "cases" / case_id(params) / "result.json"


def run_case(runner: str, params: dict, preset: str, outdir: Path, nprocs: int) -> dict:
    """Run one case unless its result exists; returns the result (with timing)."""
    rp = result_path(outdir, params)
    if rp.exists():
        return json.loads(rp.read_text())
    work = rp.parent
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    res = resolve_runner(runner)(dict(params), preset, work, nprocs)
    out = dict(params=params, preset=preset, result=res, wall_seconds=time.time() - t0,
               nprocs=nprocs)
    write_json_atomic(rp, out)
    return out


class Progress:
    """A plain progress bar on stderr (no dependency): done/total, elapsed, ETA."""

    def __init__(self, total: int, label: str = "sweep", stream=sys.stderr):
        self.total, self.label, self.stream = total, label, stream
        self.done = 0
        self.t0 = time.time()

    def step(self, n: int = 1, note: str = "") -> None:
        self.done += n
        el = time.time() - self.t0
        eta = el / self.done * (self.total - self.done) if self.done else float("nan")
        width = 30
        fill = int(width * self.done / max(self.total, 1))
        bar = "#" * fill + "." * (width - fill)
        self.stream.write(f"\r{self.label} [{bar}] {self.done}/{self.total} "
                          f"{el:6.0f} s elapsed, ETA {eta:6.0f} s {note[:40]:<40}")
        if self.done >= self.total:
            self.stream.write("\n")
        self.stream.flush()


def run_sweep(kind: str, cases: Sequence[dict], outdir: Path, preset: str = "test",
              jobs: int = 1, nprocs: int = 1, runner: Optional[str] = None,
              progress: bool = True) -> List[dict]:
    """Run every case not yet finished, ``jobs`` at a time, each on ``nprocs`` MPI ranks.

    Returns the results of all cases (finished earlier or now). A failing case is reported and
    recorded in ``<case>/error.txt``; the others go on, and the sweep raises at the end.
    """
    runner = runner or RUNNERS.get(kind)
    if runner is None:
        raise ValueError(f"no runner for kind {kind!r}; give one with --runner module:function")
    if preset not in PRESETS:
        raise ValueError(f"preset must be one of {PRESETS}, got {preset!r}")
    outdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(outdir / "sweep.json", dict(kind=kind, runner=runner, preset=preset,
                                                  cases=list(cases)))
    todo = [c for c in cases if not result_path(outdir, c).exists()]
    bar = Progress(len(cases), label=f"{kind} sweep") if progress else None
    if bar:
        bar.step(len(cases) - len(todo), "(finished earlier)")
    failures = []
    with cf.ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        futs = {pool.submit(run_case, runner, c, preset, outdir, nprocs): c for c in todo}
        for fut in cf.as_completed(futs):
            c = futs[fut]
            try:
                fut.result()
                note = case_id(c)
            except Exception as e:  # noqa: BLE001 - recorded per case, re-raised below
                err = result_path(outdir, c).parent / "error.txt"
                err.write_text("".join(traceback.format_exception(e)))
                failures.append((c, e))
                note = f"FAILED {case_id(c)}"
            if bar:
                bar.step(1, note)
    if failures:
        names = ", ".join(case_id(c) for c, _ in failures)
        raise RuntimeError(f"{len(failures)} case(s) failed (see their error.txt): {names}")
    return [json.loads(result_path(outdir, c).read_text()) for c in cases]


# ----------------------------------------------------------------------------- SLURM


def write_slurm(kind: str, cases: Sequence[dict], outdir: Path, preset: str, nprocs: int,
                runner: Optional[str] = None, time_limit: str = "24:00:00",
                extra: Sequence[str] = ()) -> Path:
    """Write ``sweep.sbatch``: one array task a case, each on ``nprocs`` tasks.

    The tasks run ``rubble sweep case`` with the same decks as a local sweep. LAMMPS is started
    as ``$RUBBLE_MPIRUN $RUBBLE_LMP`` (defaults ``srun`` and ``lmp``: the site LAMMPS with the
    plugin on ``LAMMPS_PLUGIN_PATH``).
    """
    runner = runner or RUNNERS[kind]
    outdir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(outdir / "sweep.json", dict(kind=kind, runner=runner, preset=preset,
                                                  cases=list(cases)))
    lines = [
        "#!/bin/bash",
        f"#SBATCH --job-name=rubble-{kind}",
        f"#SBATCH --array=0-{len(cases) - 1}",
        f"#SBATCH --ntasks={nprocs}",
        f"#SBATCH --time={time_limit}",
        f"#SBATCH --output={outdir}/slurm-%A_%a.out",
        *[f"#SBATCH {e}" for e in extra],
        "",
        "# finished cases are skipped, so the array can be resubmitted as it is",
        'export RUBBLE_MPIRUN="${RUBBLE_MPIRUN:-srun}"',
        'export RUBBLE_LMP="${RUBBLE_LMP:-lmp}"',
        f"rubble sweep case --sweep {shlex.quote(str(outdir / 'sweep.json'))} "
        f"--index $SLURM_ARRAY_TASK_ID -np {nprocs}",
        "",
    ]
    path = outdir / "sweep.sbatch"
    path.write_text("\n".join(lines))
    return path


# ----------------------------------------------------------------------------- aggregation

def _group(results: Iterable[dict], inner: str) -> Dict[tuple, List[dict]]:
    groups: Dict[tuple, List[dict]] = {}
    for r in results:
        p = dict(r["params"])
        p.pop(inner, None)
        key = tuple(sorted(p.items()))
        groups.setdefault(key, []).append(r)
    return groups


def _fit(points: List[dict]):
    from ..analysis.strength import DruckerPragerFit

    pts = [p for p in points if np.isfinite(p["result"].get("I1", np.nan))
           and np.isfinite(p["result"].get("sqrtJ2", np.nan))]
    i1 = [p["result"]["I1"] for p in pts]
    sj = [p["result"]["sqrtJ2"] for p in pts]
    if len(pts) < 3:
        return None
    return DruckerPragerFit(0.90).compute(i1, sj)


def _fmt(x, spec=".3g"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return format(x, spec)


def finished_results(outdir: Path):
    """The sweep's metadata (sweep.json) and the results of its finished cases, in grid order."""
    outdir = Path(outdir)
    meta = json.loads((outdir / "sweep.json").read_text())
    return meta, [json.loads(result_path(outdir, c).read_text()) for c in meta["cases"]
                  if result_path(outdir, c).exists()]


def collect(outdir: Path, write: bool = True) -> dict:
    """Aggregate the finished cases of a sweep into tables (CSV, Markdown) and figures."""
    meta, results = finished_results(outdir)
    kind = meta["kind"]
    inner = "sigma3" if kind == "triaxial" else "rho_bulk"
    if kind == "spinup":
        results = _cohesive_failure_points(results)
    rows = []
    inner_values = sorted({r["params"][inner] for r in results if inner in r["params"]})
    for key, pts in _group(results, inner).items():
        pts = sorted(pts, key=lambda r: r["params"].get(inner, 0))
        row = dict(key)
        for p in pts:
            v = p["params"].get(inner)
            if kind == "triaxial":
                row[f"E@{v / 1e3:g}kPa"] = p["result"].get("E")
                row[f"nu@{v / 1e3:g}kPa"] = p["result"].get("nu")
            else:
                row[f"T_c@{v / 1e3:g}"] = p["result"].get("T_c")
        fit = _fit(pts) if all("I1" in p["result"] for p in pts) else None
        if fit is not None:
            lo, hi = fit.phi_ci
            clo, chi = fit.C_ci
            row.update(phi=fit.phi, phi_lo=lo, phi_hi=hi, C=fit.C, C_lo=clo, C_hi=chi)
        row["cases"] = len(pts)
        row["wall_s"] = sum(p.get("wall_seconds", 0.0) for p in pts)
        rows.append(row)
    rows.sort(key=lambda r: (r.get("c", 0), r.get("mu_s", 0), r.get("beta", 0)))
    out = dict(kind=kind, rows=rows, n_results=len(results), n_cases=len(meta["cases"]),
               inner_values=inner_values)
    if write:
        _write_tables(outdir, out)
        _write_figures(outdir, out)
    return out


def _cohesive_failure_points(results: List[dict]) -> List[dict]:
    """SPEC 7: for a cohesive body the failure RVE is the one with the largest intercept
    sqrt(J2) - s I1, with s the Drucker-Prager slope of the cohesionless body with the same
    mu_S and beta (fitted here over its bulk densities)."""
    from ..analysis.rve import select_failure_rve

    slopes = {}
    for key, pts in _group([r for r in results if r["params"].get("c", 0) == 0],
                           "rho_bulk").items():
        if all("I1" in p["result"] for p in pts) and len(pts) >= 3:
            p = dict(key)
            slopes[(p["mu_s"], p["beta"])] = _fit(pts).s
    out = []
    for r in results:
        res = r["result"]
        s = slopes.get((r["params"]["mu_s"], r["params"]["beta"]))
        if r["params"].get("c", 0) > 0 and s is not None and "rve_I1" in res:
            k = select_failure_rve(res["rve_I1"], res["rve_sqrtJ2"], s)
            res = dict(res, I1=res["rve_I1"][k], sqrtJ2=res["rve_sqrtJ2"][k])
            r = dict(r, result=res)
        out.append(r)
    return out


def _columns(rows: List[dict]) -> List[str]:
    cols: List[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    return cols


def _write_tables(outdir: Path, agg: dict) -> None:
    rows = agg["rows"]
    cols = _columns(rows)
    with open(outdir / f"{agg['kind']}_table.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    # Markdown: parameters, then per-pressure/density values, then phi and C with 90% CIs
    base = [c for c in ("mu_s", "beta", "c") if c in cols]
    inner_cols = [c for c in cols if "@" in c]
    head = base + inner_cols + (["phi (deg) [90% CI]", "C (Pa) [90% CI]"] if "phi" in cols else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = [_fmt(r.get(c)) for c in base + inner_cols]
        if "phi" in cols:
            cells.append(f"{_fmt(r.get('phi'), '.1f')} [{_fmt(r.get('phi_lo'), '.1f')}, "
                         f"{_fmt(r.get('phi_hi'), '.1f')}]")
            cells.append(f"{_fmt(r.get('C'))} [{_fmt(r.get('C_lo'))}, {_fmt(r.get('C_hi'))}]")
        lines.append("| " + " | ".join(cells) + " |")
    unit = "E in Pa; nu dimensionless" if agg["kind"] == "triaxial" else "T_c in hours; @ bulk density in g/cc"
    lines.append("")
    lines.append(f"{agg['n_results']} of {agg['n_cases']} cases finished; {unit}.")
    (outdir / f"{agg['kind']}_table.md").write_text("\n".join(lines) + "\n")


def _write_figures(outdir: Path, agg: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    rows = [r for r in agg["rows"] if r.get("phi") is not None]
    if not rows:
        return
    fig = Figure(figsize=(5, 3.6))
    ax = fig.subplots()
    fric = [r for r in rows if r.get("c", 0) == 0]
    for mu in sorted({r["mu_s"] for r in fric}):
        sel = sorted((r for r in fric if r["mu_s"] == mu), key=lambda r: r["beta"])
        b = [r["beta"] for r in sel]
        phi = [r["phi"] for r in sel]
        err = [[r["phi"] - r["phi_lo"] for r in sel], [r["phi_hi"] - r["phi"] for r in sel]]
        ax.errorbar(b, phi, yerr=err, marker="o", capsize=3, label=f"mu_S = {mu:g}")
    ax.set_xlabel("shape parameter beta")
    ax.set_ylabel("friction angle phi (deg)")
    ax.set_title(f"{agg['kind']}: friction angle, 90% CI")
    if fric:
        ax.legend()
    fig.tight_layout()
    fig.savefig(outdir / f"{agg['kind']}_phi.png", dpi=130)

    coh = sorted((r for r in rows if r.get("c", 0) > 0), key=lambda r: r["c"])
    if coh:
        fig = Figure(figsize=(5, 3.6))
        ax = fig.subplots()
        cc = [r["c"] for r in coh]
        C = [r["C"] for r in coh]
        err = [[r["C"] - r["C_lo"] for r in coh], [r["C_hi"] - r["C"] for r in coh]]
        ax.errorbar(cc, C, yerr=err, marker="s", capsize=3)
        ax.set_xlabel("interparticle cohesion c (Pa)")
        ax.set_ylabel("bulk cohesion C (Pa)")
        ax.set_title(f"{agg['kind']}: bulk cohesion, 90% CI")
        fig.tight_layout()
        fig.savefig(outdir / f"{agg['kind']}_cohesion.png", dpi=130)


# ----------------------------------------------------------------------------- theory

def theory_figure(spin_dir: Path, tri_dir: Path, path: Path, a: float = 500.0,
                  c_over_a: float = 0.9) -> Path:
    """Measured critical spins against Holsapple's Drucker-Prager spin limit (SPEC 8).

    Each cohesionless spin-up parameter set gives one point per bulk density: the normalised
    spin Omega_hat = w_c / sqrt(4 pi G rho / 3) at T_c, at the friction angle phi measured for
    the same (mu_S, beta) in the triaxial sweep (with its 90% interval). The curves are the
    upper spin limits of an oblate ellipsoid of the bodies' shape for several bulk cohesions.
    """
    import matplotlib

    matplotlib.use("Agg")
    from .. import theory

    tri = {(r["mu_s"], r["beta"]): r for r in collect(tri_dir, write=False)["rows"]
           if r.get("c", 0) == 0 and r.get("phi") is not None}
    meta, results = finished_results(spin_dir)
    measured = []
    for r in results:
        c = r["params"]
        t = tri.get((c["mu_s"], c["beta"]))
        if c.get("c", 0) != 0 or t is None:
            continue
        w = 2 * math.pi / r["result"]["T_c_s"]
        measured.append(dict(phi=t["phi"], phi_err=(t["phi"] - t["phi_lo"], t["phi_hi"] - t["phi"]),
                             omega_hat=float(theory.omega_hat(w, c["rho_bulk"]))))
    if measured:
        measured[0]["label"] = f"measured T_c, c = 0 ({meta['preset']} preset)"
    fig = theory.plot_spin_limit_curves(a, a, c_over_a * a, 2400.0, measured=measured)
    ax = fig.axes[0]
    ax.legend(fontsize=7, loc="upper right")
    path = Path(path)
    fig.savefig(path, dpi=130)
    return path


# ----------------------------------------------------------------------------- two sweeps

def compare(outdir: Path, other: Path, quantity: Optional[str] = None, tol: float = 0.0,
            ignore: Sequence[str] = SPINUP_SOLVER_KEYS, plot: Optional[Path] = None,
            labels: Optional[Sequence[str]] = None) -> dict:
    """Case-by-case differences of one result between two sweeps of the same grid.

    Cases are matched on their parameters without the keys in ``ignore`` (by default the
    gravity-solver keys, so a tree-mode sweep pairs with its fmm twin); ``quantity`` is a
    numeric entry of result.json (default ``T_c`` for spin-up, ``q_peak`` for triaxial).
    Returns the pairs and a summary: mean and RMS of (other - outdir), median |difference|
    and, with ``tol`` > 0, how many pairs differ by no more than ``tol``. ``plot`` draws other
    against outdir with the line of equality and the +-tol band; ``labels`` name the two sweeps
    on its axes (default: their directory names).
    """
    meta, a = finished_results(outdir)
    _, b = finished_results(other)
    q = quantity or ("T_c" if meta["kind"] == "spinup" else "q_peak")

    def key(r):
        return tuple(sorted((k, v) for k, v in r["params"].items() if k not in ignore))

    bmap = {key(r): r for r in b}
    pairs = []
    for r in a:
        s = bmap.get(key(r))
        if s is None or q not in r["result"] or q not in s["result"]:
            continue
        x, y = float(r["result"][q]), float(s["result"][q])
        if math.isfinite(x) and math.isfinite(y):
            pairs.append(dict(params=dict(key(r)), a=x, b=y, diff=y - x))
    if not pairs:
        raise ValueError(f"no case of {other} matches one of {outdir} with a finite {q!r}")
    d = np.array([p["diff"] for p in pairs])
    out = dict(quantity=q, n=len(pairs), mean=float(d.mean()), rms=float(np.sqrt(np.mean(d**2))),
               median_abs=float(np.median(np.abs(d))), max_abs=float(np.abs(d).max()),
               pairs=pairs)
    if tol > 0:
        out.update(tol=tol, within=int(np.sum(np.abs(d) <= tol)))
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        x = np.array([p["a"] for p in pairs])
        y = np.array([p["b"] for p in pairs])
        fig, ax = plt.subplots(figsize=(4.8, 4.4))
        lo, hi = min(x.min(), y.min()), max(x.max(), y.max())
        pad = 0.05 * (hi - lo or 1.0)
        t = np.linspace(lo - pad, hi + pad, 2)
        ax.plot(t, t, "k-", lw=0.8, label="equal")
        if tol > 0:
            ax.fill_between(t, t - tol, t + tol, color="0.85", label=f"+-{tol:g}")
        ax.plot(x, y, "o", ms=4)
        la, lb = labels or (Path(outdir).name, Path(other).name)
        ax.set_xlabel(f"{q}: {la}")
        ax.set_ylabel(f"{q}: {lb}")
        ax.set_title(f"{len(pairs)} cases: within {out.get('within', '-')}, "
                     f"median |diff| {out['median_abs']:.3g}", fontsize=9)
        ax.legend(fontsize=8, loc="upper left")
        fig.tight_layout()
        fig.savefig(plot, dpi=120)
        plt.close(fig)
    return out


# ----------------------------------------------------------------------------- command line

EXAMPLES = """examples:
  rubble sweep run --grid triaxial --preset test --outdir sweeps/tri -j 2
  rubble sweep run --grid spinup --preset low --outdir sweeps/spin -j 1 -np 2
  rubble sweep run --grid my-grid.json --outdir sweeps/mine
  rubble sweep slurm --grid spinup --preset paper -np 64 --outdir /scratch/me/spin
  rubble sweep collect --outdir sweeps/tri
  rubble sweep compare --outdir sweeps/spin --other sweeps/spin-fmm --tol 0.0833 --plot cmp.png
"""


def _cases_from_args(args):
    if args.grid in ("triaxial", "spinup"):
        return args.grid, spec_cases(args.grid), args.runner
    g = load_grid(args.grid)
    return g["kind"], g["cases"], args.runner or g["runner"]


def _cmd_run(args) -> int:
    kind, cases, runner = _cases_from_args(args)
    out = Path(args.outdir)
    run_sweep(kind, cases, out, preset=args.preset, jobs=args.jobs, nprocs=args.np,
              runner=runner, progress=not args.quiet)
    agg = collect(out)
    print(f"{agg['n_results']} cases done; tables: {out}/{kind}_table.md, {out}/{kind}_table.csv")
    return 0


def _cmd_slurm(args) -> int:
    kind, cases, runner = _cases_from_args(args)
    path = write_slurm(kind, cases, Path(args.outdir), args.preset, args.np, runner=runner,
                       time_limit=args.time, extra=args.sbatch or ())
    print(f"wrote {path} ({len(cases)} array tasks); submit with: sbatch {path}")
    return 0


def _cmd_case(args) -> int:
    meta = json.loads(Path(args.sweep).read_text())
    c = meta["cases"][args.index]
    run_case(meta["runner"], c, meta["preset"], Path(args.sweep).parent, args.np)
    return 0


def _cmd_collect(args) -> int:
    out = Path(args.outdir)
    agg = collect(out)
    print((out / f"{agg['kind']}_table.md").read_text())
    return 0


def _cmd_compare(args) -> int:
    c = compare(Path(args.outdir), Path(args.other), args.quantity, args.tol,
                plot=Path(args.plot) if args.plot else None, labels=args.labels)
    print(f"| case | {c['quantity']} ({Path(args.outdir).name}) | ({Path(args.other).name}) "
          f"| difference |\n|---|---:|---:|---:|")
    for p in c["pairs"]:
        name = ", ".join(f"{k} {v:g}" if isinstance(v, (int, float)) else f"{k} {v}"
                         for k, v in p["params"].items())
        print(f"| {name} | {p['a']:.4g} | {p['b']:.4g} | {p['diff']:+.3g} |")
    line = (f"\n{c['n']} matched cases: mean difference {c['mean']:+.3g}, RMS {c['rms']:.3g}, "
            f"median |difference| {c['median_abs']:.3g}, largest {c['max_abs']:.3g}")
    if "within" in c:
        line += f"; {c['within']} of {c['n']} within +-{c['tol']:g}"
    print(line)
    if args.plot:
        print(f"wrote {args.plot}")
    return 0


def _cmd_theory(args) -> int:
    p = theory_figure(Path(args.spinup), Path(args.triaxial), Path(args.out))
    print(f"wrote {p}")
    return 0


def register(sub) -> None:
    p = sub.add_parser("sweep", help="parameter sweeps (local or SLURM) and their tables",
                       epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    s = p.add_subparsers(dest="sweep_command", metavar="ACTION", required=True)

    def common(q):
        q.add_argument("--grid", required=True,
                       help="'triaxial' or 'spinup' (the SPEC 9 grids) or a grid JSON file")
        q.add_argument("--preset", default="test", choices=PRESETS, help="resolution preset")
        q.add_argument("--outdir", required=True, help="sweep directory (resumable)")
        q.add_argument("-np", type=int, default=1, help="MPI ranks per case")
        q.add_argument("--runner", default=None, help="module:function running one case")

    q = s.add_parser("run", help="run the cases not yet finished, then collect")
    common(q)
    q.add_argument("-j", "--jobs", type=int, default=1, help="cases at a time")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=_cmd_run)

    q = s.add_parser("slurm", help="write a SLURM job array for the sweep")
    common(q)
    q.add_argument("--time", default="24:00:00", help="time limit per case")
    q.add_argument("--sbatch", action="append", help="extra #SBATCH line (repeatable)")
    q.set_defaults(func=_cmd_slurm)

    q = s.add_parser("case", help="run one case of a sweep (used by the SLURM array)")
    q.add_argument("--sweep", required=True, help="sweep.json written by 'run' or 'slurm'")
    q.add_argument("--index", type=int, required=True)
    q.add_argument("-np", type=int, default=1)
    q.set_defaults(func=_cmd_case)

    q = s.add_parser("theory", help="measured critical spins against the continuum spin limit")
    q.add_argument("--spinup", required=True, help="a spin-up sweep directory")
    q.add_argument("--triaxial", required=True, help="a triaxial sweep directory (for phi)")
    q.add_argument("--out", default="spin_vs_theory.png")
    q.set_defaults(func=_cmd_theory)

    q = s.add_parser("compare", help="case-by-case differences of one result between two sweeps")
    q.add_argument("--outdir", required=True, help="the reference sweep directory")
    q.add_argument("--other", required=True, help="the sweep to compare with it")
    q.add_argument("--quantity", default=None,
                   help="result entry (default T_c for spin-up, q_peak for triaxial)")
    q.add_argument("--tol", type=float, default=0.0, help="count the pairs within +-tol")
    q.add_argument("--plot", default=None, help="scatter plot of the pairs (PNG)")
    q.add_argument("--labels", nargs=2, metavar=("REF", "OTHER"), default=None,
                   help="axis labels of the plot (default: the directory names)")
    q.set_defaults(func=_cmd_compare)

    q = s.add_parser("collect", help="aggregate finished cases into tables and figures")
    q.add_argument("--outdir", required=True)
    q.set_defaults(func=_cmd_collect)


# ----------------------------------------------------------------------------- case runners

class _FileLock:
    """An exclusive lock on a file (also across SLURM array tasks on one file system)."""

    def __init__(self, path: Path):
        self.path = Path(path)

    def __enter__(self):
        import fcntl

        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.fh = open(self.path, "w")
        fcntl.flock(self.fh, fcntl.LOCK_EX)
        return self

    def __exit__(self, *exc):
        import fcntl

        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()


# sweep preset -> (triaxial specimen preset, axial strain rate 1/s, axial strain to reach)
TRIAXIAL_PRESETS = {"test": ("tiny", 0.1, 0.04), "low": ("small", 0.1, 0.06),
                    "paper": ("paper", 0.05, 0.10)}
# sweep preset -> (body preset, spin-up rate s/s, T_c tolerance s, hold time s)
SPINUP_PRESETS = {"test": ("tiny", 0.3, 300.0, 2000.0), "low": ("low", 0.1, 120.0, 4000.0),
                  "paper": ("paper", 0.01, 60.0, 8000.0)}


def triaxial_case(params: dict, preset: str, workdir: Path, nprocs: int) -> dict:
    """One drained triaxial test (one confining pressure) on the preset's shared specimen."""
    from . import triaxial as T

    spec_preset, rate, strain = TRIAXIAL_PRESETS[preset]
    rate = float(params.get("rate", rate))
    shared = Path(workdir).parents[1] / "specimens"
    spec = shared / f"specimen_{spec_preset}.in"
    with _FileLock(shared / ".lock"):
        if not spec.is_file():
            T.prepare(spec_preset, shared, seed=1, nprocs=nprocs)
    r = T.run_test(spec, mu_s=params["mu_s"], beta=params["beta"], c=params["c"],
                   sigma3=params["sigma3"], rate=rate, strain_max=strain, nprocs=nprocs,
                   out=case_id(params))
    i1, sj = r.test.failure_invariants
    pk = r.test.peak
    return dict(E=float(r.test.E), nu=float(r.test.nu), q_peak=float(pk["q"]),
                sigma1_peak=float(pk["sigma1"]), sigma3=float(params["sigma3"]), I1=float(i1),
                sqrtJ2=float(sj), rate=rate, specimen=spec_preset)


def spinup_case(params: dict, preset: str, workdir: Path, nprocs: int) -> dict:
    """Spin one body up until it disrupts, find T_c by creep-stability holds restarted from the
    path, and measure the RVE stresses of the last stable hold (SPEC sections 4 and 7)."""
    from ..analysis.critical import CriticalPeriod
    from . import spinup as S

    body_preset, rate, tol, hold_time = SPINUP_PRESETS[preset]
    bodies_dir = Path(workdir).parents[1] / "bodies"
    with _FileLock(bodies_dir / ".lock"):
        S.ensure_body(body_preset, bodies_dir, nprocs=nprocs)
    v = dict(mu_S=params["mu_s"], beta=params["beta"], c=params["c"], rho_B=params["rho_bulk"],
             rate=params.get("rate", rate))
    # optional grid keys for the gravity solver (inputs/spinup/in.spinup variables)
    v.update({k: params[k] for k in SPINUP_SOLVER_KEYS if k in params})
    path = S.run_spinup(Path(workdir) / "path", body_preset, bodies_dir, v, nprocs=nprocs)
    if not path.get("released"):
        raise RuntimeError(f"the body did not disrupt on the path (alpha1 {path['alpha1_end']})")
    T_d = path["T_disruption_s"]
    holds = {}

    def creeps(T):
        holds[T] = S.hold(Path(workdir) / "path", T, hold_time, nprocs=nprocs)
        return holds[T]

    th = S.read_path(Path(workdir) / "path")
    # the stable end of the bracket: the longest period with a restart file on the path (holds
    # restart from the path and can only shorten the period from there)
    steps = np.asarray(th["Step"], dtype=int)
    periods = [float(th["T"][np.nonzero(steps == st)[0][0]])
               for st in S.restart_steps(Path(workdir) / "path") if (steps == st).any()]
    T_stable = max(periods) if periods else float(th["T"][0])
    cp = CriticalPeriod(tol=tol, check_bracket=False).compute(creeps, T_d, T_stable)
    out = dict(T_c=cp.T_c / 3600.0, T_c_s=cp.T_c, T_disruption_h=T_d / 3600.0,
               ladder=[list(x) for x in cp.ladder], body=body_preset)
    stable = [T for T, c in holds.items() if not c]
    if stable:
        out.update(failure_point(Path(workdir) / "path" / f"hold_{min(stable):.1f}"))
    return out


def failure_point(rundir: Path) -> dict:
    """RVE invariants of the last frame of a run, and the SPEC 7 cohesionless failure RVE."""
    from ..analysis.packing import voronoi_volumes
    from ..analysis.rve import RVEStress, select_failure_rve
    from ..analysis.strength import stress_invariants
    from ..io import read_dump

    atoms = read_dump(rundir / "atoms.dump")[-1]
    contacts = {f.timestep: f for f in read_dump(rundir / "contacts.dump")}[atoms.timestep]
    x = atoms.columns_of("x", "y", "z")
    r = np.asarray(atoms["radius"])
    m = np.asarray(atoms["mass"])
    com = np.average(x, axis=0, weights=m)
    d = np.linalg.norm(x - com, axis=1)
    body = d < 1.2 * np.percentile(d, 95)
    vol = np.zeros(len(x))
    vol[body] = voronoi_volumes(x[body], r[body])
    rv = RVEStress().compute(contacts, atoms, vol, members=body)
    i1, sj = stress_invariants(rv.stress)
    out = dict(rve_I1=[float(v) for v in i1], rve_sqrtJ2=[float(v) for v in sj])
    try:
        k = select_failure_rve(i1, sj)
        out.update(I1=float(i1[k]), sqrtJ2=float(sj[k]))
    except ValueError:
        # no RVE in net compression (a cohesive body held in tension): the cohesive rule,
        # applied in collect() with the cohesionless slope, still picks one
        out.update(I1=float("nan"), sqrtJ2=float("nan"))
    return out
