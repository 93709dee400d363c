"""Collecting a sweep: tables (CSV, Markdown) shaped like the grids, Drucker-Prager fits per
parameter set (docs/model.md eq. (18)), figures, the comparison of two sweeps case by case, and
the measured critical spins against the continuum spin limit (docs/model.md eq. (21))."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence

import numpy as np

from ...analysis.published import PRESSURES as PUBLISHED_PRESSURES
from ...analysis.published import lookup
from .cases import SPINUP_PRESETS
from .grid import OPTIONAL_KEYS, SPINUP_SOLVER_KEYS, case_id
from .run import result_path, write_json_atomic

__all__ = ["finished_results", "collect", "publish", "body_semi_axes", "theory_figure",
           "compare"]


# keys that follow the inner key of a spin-up row (the particle density goes with the bulk
# density it is given for), so that they do not split a parameter set's row
TIED_KEYS = {"rho_bulk": ("rho_p",)}


def _group(results: Iterable[dict], inner: str) -> Dict[tuple, List[dict]]:
    groups: Dict[tuple, List[dict]] = {}
    for r in results:
        p = dict(r["params"])
        for k in (inner,) + TIED_KEYS.get(inner, ()):
            p.pop(k, None)
        key = tuple(sorted(p.items()))
        groups.setdefault(key, []).append(r)
    return groups


def _fit(points: List[dict]):
    from ...analysis.strength import DruckerPragerFit

    pts = [p for p in points if np.isfinite(p["result"].get("I1", np.nan))
           and np.isfinite(p["result"].get("sqrtJ2", np.nan))]
    i1 = [p["result"]["I1"] for p in pts]
    sj = [p["result"]["sqrtJ2"] for p in pts]
    if len(pts) < 3:
        return None
    return DruckerPragerFit(0.90).compute(i1, sj)


def _table1(row: dict) -> dict:
    """Zhang et al. (2018) Table 1's values for the row's (mu_S, beta, c), if it publishes them
    (rubble.analysis.published: sets 1, 6, 12 and 17 only); an empty dict otherwise."""
    if not all(k in row for k in ("mu_s", "beta", "c")):
        return {}
    try:
        hit = lookup(float(row["mu_s"]), float(row["beta"]), float(row["c"]))
    except (TypeError, ValueError):   # a user runner's non-numeric parameters
        return {}
    if hit is None:
        return {}
    k, s = hit
    out = dict(table1_set=k, table1_phi=s.phi, table1_phi_half=s.phi_half, table1_nu=s.nu)
    out.update({f"table1_E_{p / 1e3:g}kPa": e for p, e in zip(PUBLISHED_PRESSURES, s.E)})
    if s.C is not None:
        out.update(table1_C=s.C[0], table1_C_half=s.C[1])
    return out


def _fmt(x, spec=".3g"):
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    if isinstance(x, str):
        return x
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
                # E and nu by the study's definition (the initial slopes at 3%/min); the tangent
                # over the first 30% of the rise at the sweep's rate beside, where recorded
                row[f"E@{v / 1e3:g}kPa"] = p["result"].get("E")
                row[f"nu@{v / 1e3:g}kPa"] = p["result"].get("nu")
                if "E_tangent30" in p["result"]:
                    row[f"E30@{v / 1e3:g}kPa"] = p["result"]["E_tangent30"]
            else:
                row[f"T_c@{v / 1e3:g}"] = p["result"].get("T_c")
                row[f"T_d@{v / 1e3:g}"] = p["result"].get("T_disruption_h")
        fit = _fit(pts) if all("I1" in p["result"] for p in pts) else None
        if fit is not None:
            lo, hi = fit.phi_ci
            clo, chi = fit.C_ci
            row.update(phi=fit.phi, phi_lo=lo, phi_hi=hi, C=fit.C, C_lo=clo, C_hi=chi)
            # the normal-quantile interval next to the Student-t one (analysis/strength.py)
            zlo, zhi = fit.phi_ci_normal
            czlo, czhi = fit.C_ci_normal
            row.update(phi_lo_normal=zlo, phi_hi_normal=zhi, C_lo_normal=czlo, C_hi_normal=czhi)
        row["cases"] = len(pts)
        row["wall_s"] = sum(p.get("wall_seconds", 0.0) for p in pts)
        if kind == "triaxial":
            row.update(_table1(row))
        rows.append(row)
    if kind == "spinup":
        _holsapple_periods(outdir, rows, results)
    rows.sort(key=lambda r: (r.get("c", 0), r.get("mu_s", 0), r.get("beta", 0))
              + tuple(_sort_value(r.get(k, "")) for k in OPTIONAL_KEYS.get(kind, ())))
    out = dict(kind=kind, rows=rows, n_results=len(results), n_cases=len(meta["cases"]),
               inner_values=inner_values)
    out["preset"] = meta.get("preset", "")
    if write:
        _write_tables(outdir, out)
        if kind == "spinup":
            _write_spinup_cases(outdir, results, len(meta["cases"]))
            _write_spinup_figures(outdir, results)
        else:
            _write_triaxial_figures(outdir, out, results)
        _write_figures(outdir, out)
    return out


# the columns of a triaxial case's curve kept in a published record (the figures, E by any
# window) and the most rows kept outside the dense start of the shear stage
PUBLISHED_CURVE_COLUMNS = ("step", "eps1", "eps_v", "sigma1", "sigma2", "sigma3", "cn")
PUBLISHED_CURVE_ROWS = 800


def merged_grid(src: Path, dest: Path) -> dict:
    """The grid a record keeps when a sweep is published into it: the sweep's own, or, when the
    record already holds a grid of the same kind, preset and runner, the record's cases followed
    by the sweep's cases it lacks. A sweep run over part of a record's grid (a subset grid in
    the record's outdir, such as inputs/sweeps/triaxial_table1.json in the paper triaxial
    record's) then leaves the record's grid whole instead of shrinking it to the part."""
    new = json.loads(Path(src).read_text())
    if not Path(dest).is_file():
        return new
    old = json.loads(Path(dest).read_text())
    if any(old.get(k) != new.get(k) for k in ("kind", "preset", "runner")):
        return new
    have = {case_id(c) for c in old["cases"]}
    return dict(new, cases=list(old["cases"]) + [c for c in new["cases"]
                                                 if case_id(c) not in have])


def publish(outdir: Path, dest: Path, keep_restarts: int = 4) -> dict:
    """Copy a sweep's record into ``dest`` (a folder of docs/results) and collect it there.

    The record is what a reader needs to rebuild the tables and figures and what the same sweep
    needs to resume: ``sweep.json``, each finished case's ``result.json``, its curve (for a
    triaxial case: the columns of :data:`PUBLISHED_CURVE_COLUMNS`, every sample of the dense
    start of the shear stage and at most :data:`PUBLISHED_CURVE_ROWS` of the rest, 8 digits), the
    prepared bodies' and specimens' reports (their statistics; the theory figure takes the body's
    shape from its report), each body's ``body.data`` as ``body.data.gz`` and each triaxial
    specimen as ``specimen_<preset>.in`` and ``.data.gz`` (the same body or specimen for a
    resumed record: their preparation is chaotic), an unfinished body preparation as
    ``bodies/<preset>/prep.tar.gz`` (:func:`.park.park_preparation`), and for each unfinished spin-up case that has started its path, its
    resume state as ``cases/<id>/parked.tar.gz`` (:mod:`.park`: at most ``keep_restarts`` of the
    path's restart files; removed once the case has finished). Returns :func:`collect` of
    ``dest``.
    """
    import io
    import shutil

    from ...io import gzip_file, gzip_writer
    from ..triaxial import DENSE_EVERY, read_curve

    outdir, dest = Path(outdir), Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    write_json_atomic(dest / "sweep.json", merged_grid(outdir / "sweep.json",
                                                       dest / "sweep.json"))
    meta, results = finished_results(outdir)
    for r in results:
        src = result_path(outdir, r["params"])
        out = result_path(dest, r["params"])
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(src, out)
        name = r["result"].get("curve")
        if name and (src.parent / name).is_file():
            th = read_curve(src.parent / name)
            step = th["step"]
            gap = np.diff(step, prepend=step[0] - DENSE_EVERY)
            dense = gap <= DENSE_EVERY
            rest = np.nonzero(~dense)[0]
            keep = dense.copy()
            keep[rest[:: max(1, int(math.ceil(len(rest) / PUBLISHED_CURVE_ROWS)))]] = True
            keep[-1] = True
            cols = [c for c in PUBLISHED_CURVE_COLUMNS if c in th]
            data = np.column_stack([th[c][keep] for c in cols])
            # mtime 0 and no file name in the header: the same case publishes to the same bytes
            with gzip_writer(out.parent / name) as gz, io.TextIOWrapper(gz) as fh:
                fh.write(",".join(cols) + "\n")
                np.savetxt(fh, data, delimiter=",", fmt="%.8g")
    # the unfinished spin-up cases that have started, to go on elsewhere (sweep run unparks)
    from .park import PARKED, park

    for c in meta["cases"] if meta.get("kind") == "spinup" else []:
        out = result_path(dest, c).parent / PARKED
        if result_path(outdir, c).exists():
            out.unlink(missing_ok=True)
            continue
        preset = SPINUP_PRESETS.get(meta.get("preset"))
        if preset is not None:
            park(result_path(outdir, c).parent, out, tol=preset.tol, keep=keep_restarts)
    # a body preparation that has not finished (the high body takes many hours): its resume
    # state as bodies/<preset>/prep.tar.gz (removed once the body is finished)
    from .park import PREP_PARKED, PREP_STAGES, park_preparation

    broot = outdir / "bodies"
    started = {m.parent.parent for m in broot.rglob("segments.json")
               if m.parent.name in PREP_STAGES} if broot.is_dir() else set()
    carved = {r.parent for r in broot.rglob("report.json")} if broot.is_dir() else set()
    for bdir in sorted(started | carved):
        target = dest / "bodies" / bdir.relative_to(broot) / PREP_PARKED
        if park_preparation(bdir, target) is None:
            target.unlink(missing_ok=True)
    # the prepared bodies themselves (hours at the paper preset), so that a record resumed on
    # another machine runs on the same body; bodies.load_report decompresses them
    for f in sorted(broot.rglob("body.data")) if broot.is_dir() else []:
        if f.parent.name in PREP_STAGES:
            continue
        target = dest / "bodies" / f.parent.relative_to(broot) / "body.data.gz"
        target.parent.mkdir(parents=True, exist_ok=True)
        gzip_file(f, target)
    # the triaxial specimens likewise (the collapse that makes one is chaotic: another machine
    # prepares another specimen of the same statistics), as specimen_<preset>.in and .data.gz
    for f in sorted((outdir / "specimens").glob("specimen_*.data")) \
            if (outdir / "specimens").is_dir() else []:
        (dest / "specimens").mkdir(parents=True, exist_ok=True)
        gzip_file(f, dest / "specimens" / f"{f.name}.gz")
        if f.with_suffix(".in").is_file():
            shutil.copy(f.with_suffix(".in"), dest / "specimens" / f.with_suffix(".in").name)
    for sub in ("bodies", "specimens"):
        for f in sorted((outdir / sub).rglob("*.json")) if (outdir / sub).is_dir() else []:
            if set(f.relative_to(outdir / sub).parts) & set(PREP_STAGES):
                continue    # (a preparation's stage folders travel in prep.tar.gz)
            target = dest / sub / f.relative_to(outdir / sub)
            target.parent.mkdir(parents=True, exist_ok=True)
            rep = json.loads(f.read_text())
            # a record names its files inside itself, not where the sweep ran
            paths = {k: Path(v) for k, v in rep.items() if isinstance(v, str) and Path(v).is_absolute()}
            if not paths:
                shutil.copy(f, target)
                continue
            for k, p in paths.items():
                rep[k] = str(p.relative_to(outdir)) if p.is_relative_to(outdir) else p.name
            target.write_text(json.dumps(rep, indent=1) + "\n")
    return collect(dest)


def _bracket(res: dict) -> str:
    """The bisection's final bracket (creeps, stable] in seconds: stored by spinup_case; for
    older results, the longest hold below T_c that crept, or else the path's disruption period
    (the path disrupted there, and the bisection starts from it without holding it)."""
    if res.get("bracket"):
        lo, hi = res["bracket"]
        return f"({lo:.0f}, {hi:.0f}]"
    t_c = res.get("T_c_s")
    if not t_c:
        return "-"
    below = [t for t, creeps in res.get("ladder", []) if creeps and t < t_c]
    if below:
        return f"({max(below):.0f}, {t_c:.0f}]"
    if res.get("T_disruption_h"):
        return f"({3600.0 * res['T_disruption_h']:.0f}, {t_c:.0f}]"
    return "-"


def _sort_value(v) -> tuple:
    """A sort key that orders numbers as numbers and puts words after them."""
    return (0, v, "") if isinstance(v, (int, float)) else (1, 0, str(v))


def _write_spinup_cases(outdir: Path, results: List[dict], n_cases: int) -> None:
    """One row per finished spin-up case (spinup_cases.md): T_c by holds, the disruption period
    of the path, the failure RVE's invariants and the friction angle of that single point (the
    Drucker-Prager line through the origin, docs/model.md eq. (18)), and the wall time; a column
    for each optional grid key the sweep sets (rate, gravity solver; '-' where a case left it
    to the preset or deck default) and the bisection's final bracket."""
    from ...analysis.strength import friction_angle

    # optional grid keys that the sweep sets (rate, gravity solver) get a column each
    opt = [k for k in OPTIONAL_KEYS["spinup"] if any(k in r["params"] for r in results)]
    head = (["mu_s", "beta", "c (Pa)", "rho_B (g/cc)"] + opt
            + ["T_c (h)", "T_c (s)", "bracket (s)", "holds", "disruption (h)",
               "true rho_B (g/cc)", "eta_B radical / standard", "largest fragment",
               "fragments >= 10", "I1 (Pa)", "sqrt(J2) (Pa)", "phi of the point (deg)",
               "wall (s)", "ranks"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for r in sorted(results, key=lambda r: (r["params"].get("c", 0), r["params"]["mu_s"],
                                            r["params"]["beta"], r["params"]["rho_bulk"])
                    + tuple(_sort_value(r["params"].get(k, "")) for k in opt)):
        p, res = r["params"], r["result"]
        i1, sj = res.get("I1"), res.get("sqrtJ2")
        phi = (friction_angle(sj / i1) if i1 and sj is not None and p.get("c", 0) == 0
               else None)
        bracket = _bracket(res)
        cells = [_fmt(p["mu_s"]), _fmt(p["beta"]), _fmt(p.get("c", 0)),
                 _fmt(p["rho_bulk"] / 1e3)] + [_fmt(p.get(k, "-")) for k in opt] + [
                 _fmt(res.get("T_c"), ".3f"),
                 _fmt(res.get("T_c_s"), ".0f"), bracket, str(len(res.get("ladder", []))),
                 _fmt(res.get("T_disruption_h"), ".3f"),
                 _fmt(res["rho_bulk_hull"] / 1e3 if "rho_bulk_hull" in res else None, ".3f"),
                 (f"{res['eta_B_radical']:.3f} / {res['eta_B_standard']:.3f}"
                  if "eta_B_standard" in res else "-"),
                 _fmt(res.get("largest_fragment_fraction"), ".3f"),
                 _fmt(res.get("n_fragments_10"), "d"), _fmt(i1), _fmt(sj), _fmt(phi, ".1f"),
                 _fmt(r.get("wall_seconds"), ".0f"), str(r.get("nprocs", ""))]
        lines.append("| " + " | ".join(cells) + " |")
    lines += ["", f"{len(results)} of {n_cases} cases finished. T_c: the critical period found "
              "by creep-stability holds restarted from the path; bracket: the bisection's final bracket "
              "(creeps, stable]; its lower end may be the path's disruption period, not a hold; "
              "'-' under an optional key: the preset's or deck's default; disruption: the period "
              "at which "
              "alpha_1 fell to half its initial value on the path; true rho_B: the body's "
              "mass over the convex hull of its particles' surfaces (rho_B is the grid's "
              "label: with rho_p given, the study's convention, the particle density is "
              "rho_p, not rho_B / eta_B); eta_B by the radical and the standard Voronoi "
              "tessellation (docs/model.md eq. (19)); largest fragment: its mass fraction, "
              "friends-of-friends, t_after after disruption; fragments >= 10: those of ten "
              "particles or more; I1, sqrt(J2): the failure RVE "
              "of the last stable hold (for c = 0 the RVE with the largest sqrt(J2)/I1); phi of "
              "the point: s = sqrt(J2)/I1 read as a Drucker-Prager slope through the origin."]
    lines += _body_scatter(results)
    (outdir / "spinup_cases.md").write_text("\n".join(lines) + "\n")


def body_scatter(results: List[dict]) -> List[dict]:
    """The scatter of T_c between bodies prepared from different seeds: for each set of cases
    that differ only in ``body_seed`` (at least two seeds, T_c found), the seeds, each body's
    statistics, and the mean, sample standard deviation and range of T_c and of the disruption
    period (h)."""
    groups: Dict[tuple, List[dict]] = {}
    for r in results:
        if r["result"].get("T_c") is None:
            continue
        key = tuple(sorted((k, v) for k, v in r["params"].items() if k != "body_seed"))
        groups.setdefault(key, []).append(r)
    out = []
    for key, rs in groups.items():
        seeds = [int(r["params"].get("body_seed", 1)) for r in rs]
        if len(set(seeds)) < 2:
            continue
        rs = [r for _, r in sorted(zip(seeds, rs), key=lambda t: t[0])]
        g = dict(params=dict(key), seeds=sorted(seeds), bodies=[], n=len(rs))
        for name, field in (("T_c", "T_c"), ("T_d", "T_disruption_h")):
            v = np.array([r["result"][field] for r in rs if r["result"].get(field) is not None])
            if len(v):
                g[name] = dict(mean=float(v.mean()), std=float(v.std(ddof=1)) if len(v) > 1
                               else float("nan"), min=float(v.min()), max=float(v.max()))
        for r in rs:
            res = r["result"]
            g["bodies"].append(dict(seed=int(r["params"].get("body_seed", 1)),
                                    n=res.get("body_n"), eta_B=res.get("eta_B_radical"),
                                    cn=res.get("body_cn"), alpha1=res.get("body_alpha1"),
                                    anisotropy=res.get("body_fabric_anisotropy"),
                                    T_c=res["T_c"], T_d=res.get("T_disruption_h")))
        out.append(g)
    return out


def _body_scatter(results: List[dict]) -> List[str]:
    """spinup_cases.md's section on the scatter between bodies (:func:`body_scatter`)."""
    lines = []
    for g in body_scatter(results):
        p = g["params"]
        lines += ["", f"## Scatter between bodies: mu_S {p['mu_s']:g}, beta {p['beta']:g}, "
                  f"c {p.get('c', 0):g} Pa, rho_B {p['rho_bulk'] / 1e3:g} g/cc",
                  "", "| body seed | particles | eta_B (radical) | CN | alpha_1 | fabric "
                  "anisotropy | T_c (h) | disruption (h) |", "|" + "---:|" * 8]
        for b in g["bodies"]:
            lines.append("| " + " | ".join([str(b["seed"]), _fmt(b["n"], "d"),
                                            _fmt(b["eta_B"], ".3f"), _fmt(b["cn"], ".2f"),
                                            _fmt(b["alpha1"], ".3f"), _fmt(b["anisotropy"], ".3f"),
                                            _fmt(b["T_c"], ".3f"), _fmt(b["T_d"], ".3f")]) + " |")
        for name, label in (("T_c", "T_c"), ("T_d", "disruption period")):
            if name in g:
                st = g[name]
                lines.append(f"\n{label} over {g['n']} bodies: mean {st['mean']:.3f} h, "
                             f"sample standard deviation {st['std']:.3f} h "
                             f"({100 * st['std'] / st['mean']:.1f}%), range "
                             f"{st['min']:.3f}-{st['max']:.3f} h.")
    return lines


def _true_density(r: dict) -> float:
    """The body's mass over its hull volume (kg/m^3), or the grid's bulk density for a result
    from before it was recorded."""
    return float(r["result"].get("rho_bulk_hull", r["params"]["rho_bulk"]))


def _holsapple_periods(outdir: Path, rows: List[dict], results: List[dict]) -> None:
    """For each spin-up row with a Drucker-Prager fit: the period of Holsapple's upper spin
    limit (docs/model.md eq. (21)) for that phi and C, at each density's true bulk density, for
    the ellipsoid of the body's principal extensions (``T_H@<rho>`` in hours)."""
    from ... import theory

    shape = body_semi_axes(outdir)
    if shape is None:
        return
    true = {}
    for r in results:
        true.setdefault(r["params"]["rho_bulk"], _true_density(r))
    for row in rows:
        if row.get("phi") is None:
            continue
        for rho, rt in true.items():
            w = theory.max_spin(*shape, rt, row["phi"], max(row["C"], 0.0))
            row[f"T_H@{rho / 1e3:g}"] = (theory.period_from_spin(w) / 3600.0
                                         if math.isfinite(w) and w > 0 else float("nan"))


def _write_spinup_figures(outdir: Path, results: List[dict]) -> None:
    """The spin-up study's figures: T_c (with its bisection bracket) and the disruption period
    against cohesion (left) and T_c against beta for each mu_S (right), one series per bulk
    density (``spinup_Tc_cohesion.png``); and T_c sqrt(rho_B) (rho_B the true bulk density, in
    g/cc) against the same parameters (``spinup_density_scaling.png``):
    the critical spin of a cohesionless body scales as sqrt(G rho_B), so its points collapse,
    and cohesion, whose strength does not scale with density, pulls them apart."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    done = [r for r in results if r["result"].get("T_c") is not None]
    if not done:
        return
    dens = sorted({r["params"]["rho_bulk"] for r in done})

    def err(r):
        b = r["result"].get("bracket")
        return (r["result"]["T_c"] - b[0] / 3600.0) if b else 0.0

    coh = [r for r in done if r["params"]["mu_s"] == 0.5 and r["params"]["beta"] == 0.5]
    for name, scaled in (("spinup_Tc_cohesion.png", False), ("spinup_density_scaling.png", True)):
        fig = Figure(figsize=(9.6, 3.8))
        ax1, ax2 = fig.subplots(1, 2)
        # one colour per bulk density in both panels; T_c solid, the disruption dashed;
        # mu_S by marker and line style
        for j, rho in enumerate(dens):
            col = f"C{j}"
            sel = sorted((r for r in coh if r["params"]["rho_bulk"] == rho),
                         key=lambda r: r["params"]["c"])
            f = [math.sqrt(_true_density(r) / 1e3) if scaled else 1.0 for r in sel]
            if sel:
                ax1.errorbar([r["params"]["c"] for r in sel],
                             [r["result"]["T_c"] * k for r, k in zip(sel, f)],
                             yerr=[[err(r) * k for r, k in zip(sel, f)], [0] * len(sel)],
                             marker="o", color=col, capsize=3,
                             label=f"T_c, rho_B {rho / 1e3:g} g/cc")
                ax1.plot([r["params"]["c"] for r in sel],
                         [r["result"].get("T_disruption_h", np.nan) * k for r, k in zip(sel, f)],
                         "x--", color=col, lw=0.8, label=f"disruption, {rho / 1e3:g} g/cc")
            fric = sorted((r for r in done if r["params"]["rho_bulk"] == rho
                           and r["params"].get("c", 0) == 0), key=lambda r: r["params"]["beta"])
            for mu in sorted({r["params"]["mu_s"] for r in fric}):
                sm = [r for r in fric if r["params"]["mu_s"] == mu]
                g = [math.sqrt(_true_density(r) / 1e3) if scaled else 1.0 for r in sm]
                ax2.errorbar([r["params"]["beta"] for r in sm],
                             [r["result"]["T_c"] * k for r, k in zip(sm, g)],
                             yerr=[[err(r) * k for r, k in zip(sm, g)], [0] * len(sm)],
                             marker="os"[int(mu > 0.5)], ls="-" if mu <= 0.5 else "--",
                             color=col, capsize=3, label=f"mu_S {mu:g}, {rho / 1e3:g} g/cc")
        unit = "T_c sqrt(rho_B / (g/cc)) (h)" if scaled else "period (h)"
        ax1.set_xlabel("interparticle cohesion c (Pa)")
        ax1.set_ylabel(unit)
        ax1.set_title("mu_S = beta = 0.5", fontsize=9)
        ax2.set_xlabel("shape parameter beta")
        ax2.set_ylabel(unit)
        ax2.set_title("c = 0", fontsize=9)
        for ax in (ax1, ax2):
            if ax.has_data():
                ax.legend(fontsize=6)
        fig.suptitle("critical period T_c by creep holds (bar: the bisection's bracket)"
                     + (", scaled by the square root of the true bulk density" if scaled else ""),
                     fontsize=9)
        fig.tight_layout()
        fig.savefig(outdir / name, dpi=120)
    _write_fragment_figure(outdir, coh)


def _write_fragment_figure(outdir: Path, cases: List[dict]) -> None:
    """How the bodies came apart (``spinup_fragments.png``): for each case of the cohesion series
    (mu_S = beta = 0.5), the cumulative distribution of its fragments' masses after disruption,
    N(>= m) against m / M (friends-of-friends, the path's last frame; the case's
    ``fragment_mass_fractions``), one curve per cohesion, one panel per bulk density. A body
    that sheds has one fragment near m / M = 1 and a tail of small ones; one that splits has
    several of comparable mass."""
    from matplotlib.figure import Figure

    cases = [r for r in cases if r["result"].get("fragment_mass_fractions")]
    if not cases:
        return
    dens = sorted({r["params"]["rho_bulk"] for r in cases})
    fig = Figure(figsize=(max(5.6, 4.4 * len(dens)), 4.0))
    axes = np.atleast_1d(fig.subplots(1, len(dens)))
    for ax, rho in zip(axes, dens):
        for r in sorted((r for r in cases if r["params"]["rho_bulk"] == rho),
                        key=lambda r: r["params"]["c"]):
            m = np.sort(np.asarray(r["result"]["fragment_mass_fractions"], float))[::-1]
            ax.step(m, np.arange(1, len(m) + 1), where="post",
                    label=f"c = {r['params']['c']:g} Pa ({len(m)} fragments)")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("fragment mass / body mass m / M")
        ax.set_ylabel("number of fragments of mass >= m")
        ax.set_title(f"mu_S = beta = 0.5, rho_B {rho / 1e3:g} g/cc", fontsize=9)
        ax.legend(fontsize=6)
    fig.suptitle("fragments after disruption (friends-of-friends, last frame of the path)",
                 fontsize=8)
    fig.tight_layout()
    fig.savefig(outdir / "spinup_fragments.png", dpi=120)


def _cohesive_failure_points(results: List[dict]) -> List[dict]:
    """For a cohesive body the failure RVE is the one with the largest intercept
    sqrt(J2) - s I1, with s the Drucker-Prager slope of the cohesionless body with the same
    mu_S and beta (fitted here over its bulk densities); docs/model.md eq. (18) and (20)."""
    from ...analysis.rve import select_failure_rve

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
    # Markdown: parameters, then per-pressure/density values, then phi and C with both 90%
    # intervals: t90 (Student-t, n - 2 degrees of freedom) and z90 (normal quantile)
    # an optional grid key (slip rule, solver setting, rate) that a sweep varies gives a row per
    # value, so the table names it
    base = [c for c in ("mu_s", "beta", "c") + OPTIONAL_KEYS.get(agg["kind"], ())
            if c in cols and c not in TIED_KEYS.get("rho_bulk", ())]
    inner_cols = [c for c in cols if "@" in c]
    head = base + inner_cols + (["phi (deg)", "phi t90", "phi z90", "C (Pa)", "C t90", "C z90"]
                                if "phi" in cols else [])
    # the published calibration, for the sets Table 1 gives (blank for the others)
    table1 = "table1_phi" in cols
    if table1:
        kpa = "/".join(f"{p / 1e3:g}" for p in PUBLISHED_PRESSURES)
        head += ["Table 1 set", "Table 1 phi (deg)", "Table 1 C (kPa)",
                 f"Table 1 E at {kpa} kPa (MPa)", "Table 1 nu (100 kPa)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]

    def interval(r, lo, hi, spec=".3g"):
        return f"[{_fmt(r.get(lo), spec)}, {_fmt(r.get(hi), spec)}]"

    for r in rows:
        cells = [_fmt(r.get(c)) for c in base + inner_cols]
        if "phi" in cols:
            cells += [_fmt(r.get("phi"), ".1f"), interval(r, "phi_lo", "phi_hi", ".1f"),
                      interval(r, "phi_lo_normal", "phi_hi_normal", ".1f"), _fmt(r.get("C")),
                      interval(r, "C_lo", "C_hi"), interval(r, "C_lo_normal", "C_hi_normal")]
        if table1:
            cells += _table1_cells(r)
        lines.append("| " + " | ".join(cells) + " |")
    unit = ("E in Pa (E: the initial slope at 3%/min over the first 5e-5 of axial strain, the "
            "study's definition; E30: the tangent over the first 30% of the deviator rise at the "
            "sweep's rate); nu dimensionless" if agg["kind"] == "triaxial"
            else "T_c and T_d (the path's disruption period) and T_H (Holsapple's limit for the "
                 "row's fit, at the body's true bulk density) in hours; @ bulk density in g/cc")
    lines.append("")
    lines.append(f"{agg['n_results']} of {agg['n_cases']} cases finished; {unit}. Intervals at "
                 "90%: t90 with Student's t (n - 2 degrees of freedom, n failure points per "
                 "fit), z90 with the normal quantile 1.645 (narrower; it describes the scatter "
                 "of the fit, see rubble.analysis.strength)." + (
                     " Table 1: the published calibration (Zhang et al. 2018, ApJ 857:15, measured "
                     "on the study's ~14,000-particle specimen), shown for the sets it is quoted "
                     "for here (rubble.analysis.published), whatever this sweep's preset."
                     if table1 else ""))
    (outdir / f"{agg['kind']}_table.md").write_text("\n".join(lines) + "\n")


def _table1_cells(r: dict) -> List[str]:
    if "table1_phi" not in r:
        return ["-"] * 5
    c = (f"{r['table1_C'] / 1e3:.1f} +- {r['table1_C_half'] / 1e3:.1f}" if "table1_C" in r
         else "-")
    e = " / ".join(f"{r[f'table1_E_{p / 1e3:g}kPa'] / 1e6:.1f}" for p in PUBLISHED_PRESSURES)
    return [str(r["table1_set"]), f"{r['table1_phi']:.1f} +- {r['table1_phi_half']:.1f}", c, e,
            f"{r['table1_nu']:.3f}"]


def _case_curves(outdir: Path, results: List[dict]) -> List[tuple]:
    """(params, shear-stage series) of the finished triaxial cases that kept their curves."""
    from ..triaxial import read_curve

    out = []
    for r in results:
        name = r["result"].get("curve")
        f = result_path(outdir, r["params"]).parent / name if name else None
        if f is not None and f.is_file():
            out.append((r["params"], read_curve(f)))
    return out


def _write_triaxial_figures(outdir: Path, agg: dict, results: List[dict]) -> None:
    """The study's Fig. 5 and 6 for a triaxial sweep: deviator and volumetric strain against
    axial strain, one figure per friction coefficient (a column per confining pressure, a curve
    per beta) and one for the cohesion series (``triaxial_curves_*.png``); and the failure
    points with their Drucker-Prager lines in the I_1 - sqrt(J_2) plane
    (``triaxial_envelopes.png``)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    curves = _case_curves(outdir, results)
    pressures = sorted({p["sigma3"] for p, _ in curves})
    groups = {}
    for p, th in curves:
        name = f"mu{p['mu_s']:g}" if p.get("c", 0) == 0 else "cohesion"
        groups.setdefault(name, []).append((p, th))
    for name, items in sorted(groups.items()):
        fig = Figure(figsize=(3.3 * len(pressures), 5.6))
        axes = fig.subplots(2, len(pressures), squeeze=False, sharex=True)
        label_of = (lambda p: f"beta = {p['beta']:g}") if name != "cohesion" else (
            lambda p: f"c = {p['c'] / 1e3:g} kPa")
        for p, th in sorted(items, key=lambda it: (it[0].get("c", 0), it[0]["beta"])):
            k = pressures.index(p["sigma3"])
            q = th["sigma1"] - th["sigma3"]
            axes[0][k].plot(100 * th["eps1"], q / 1e3, lw=1, label=label_of(p))
            axes[1][k].plot(100 * th["eps1"], 100 * th["eps_v"], lw=1, label=label_of(p))
        for k, s3 in enumerate(pressures):
            axes[0][k].set_title(f"sigma_3 = {s3 / 1e3:g} kPa", fontsize=9)
            axes[1][k].set_xlabel("axial strain eps_1 (%)")
        axes[0][0].set_ylabel("q = sigma_1 - sigma_3 (kPa)")
        axes[1][0].set_ylabel("eps_v (%, contraction > 0)")
        axes[0][0].legend(fontsize=7)
        what = ("mu_S = " + name[2:]) if name != "cohesion" else "mu_S = beta = 0.5, cohesion"
        fig.suptitle(f"triaxial tests, {what} ({agg.get('preset', '')} preset)", fontsize=10)
        fig.tight_layout()
        fig.savefig(outdir / f"triaxial_curves_{name}.png", dpi=120)

    rows = [r for r in agg["rows"] if r.get("phi") is not None]
    if not rows:
        return
    by = {}
    for r in results:
        p = r["params"]
        key = (p["mu_s"], p["beta"], p.get("c", 0.0))
        by.setdefault(key, []).append((r["result"]["I1"], r["result"]["sqrtJ2"]))
    panels = sorted({r["mu_s"] for r in rows if r.get("c", 0) == 0})
    has_coh = any(r.get("c", 0) > 0 for r in rows)
    n = len(panels) + (1 if has_coh else 0)
    fig = Figure(figsize=(3.6 * n, 3.6))
    axes = fig.subplots(1, n, squeeze=False)[0]
    for r in rows:
        coh = r.get("c", 0) > 0
        ax = axes[-1] if coh else axes[panels.index(r["mu_s"])]
        pts = np.array(sorted(by.get((r["mu_s"], r["beta"], r.get("c", 0.0)), [])))
        if not len(pts):
            continue
        lab = f"c = {r['c'] / 1e3:g} kPa" if coh else f"beta = {r['beta']:g}"
        line = ax.plot(pts[:, 0] / 1e3, pts[:, 1] / 1e3, "o", ms=4, label=lab)[0]
        x = np.linspace(0.0, 1.05 * pts[:, 0].max(), 2)
        s_dp = 2 * math.sin(math.radians(r["phi"])) / (math.sqrt(3) * (3 - math.sin(
            math.radians(r["phi"]))))
        ax.plot(x / 1e3, (r["C"] + s_dp * x) / 1e3, "-", lw=0.8, color=line.get_color())
    for k, ax in enumerate(axes):
        title = f"mu_S = {panels[k]:g}, c = 0" if k < len(panels) else "mu_S = beta = 0.5"
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("I_1 (kPa)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("sqrt(J_2) (kPa)")
    fig.suptitle("failure points (peak deviator) and Drucker-Prager lines", fontsize=10)
    fig.tight_layout()
    fig.savefig(outdir / "triaxial_envelopes.png", dpi=120)


def _write_figures(outdir: Path, agg: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    rows = [r for r in agg["rows"] if r.get("phi") is not None]
    if not rows:
        return
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    fric = [r for r in rows if r.get("c", 0) == 0]
    opt = [k for k in OPTIONAL_KEYS.get(agg["kind"], ()) if any(k in r for r in fric)]

    def series(r):
        return (r["mu_s"],) + tuple(str(r.get(k, "-")) for k in opt)

    for key in sorted({series(r) for r in fric}):
        sel = sorted((r for r in fric if series(r) == key), key=lambda r: r["beta"])
        b = [r["beta"] for r in sel]
        phi = [r["phi"] for r in sel]
        err = [[r["phi"] - r["phi_lo"] for r in sel], [r["phi_hi"] - r["phi"] for r in sel]]
        label = ", ".join([f"mu_S = {key[0]:g}"] + [f"{k} {v}" for k, v in zip(opt, key[1:])])
        ax.errorbar(b, phi, yerr=err, marker="o", capsize=3, label=label)
    # Table 1's values for the cohesionless sets it publishes (sets 1, 6, 12), once each
    pub = {(r["beta"], r["table1_phi"], r["table1_phi_half"], r["table1_set"], r["mu_s"])
           for r in fric if "table1_phi" in r}
    if pub:
        b, phi, half, sets, mus = zip(*sorted(pub))
        ax.errorbar(b, phi, yerr=half, fmt="k*", ms=9, mfc="none", capsize=3,
                    label="Zhang et al. (2018) Table 1")
        for x, y, k, m in zip(b, phi, sets, mus):
            ax.annotate(f"set {k} (mu_S = {m:g})", (x, y), textcoords="offset points",
                        xytext=(0, -14), ha="center", fontsize=7)
        ax.margins(x=0.2, y=0.1)
    ax.set_xlabel("shape parameter beta")
    ax.set_ylabel("friction angle phi (deg)")
    ax.set_title(f"{agg['kind']}: friction angle, 90% CI")
    if fric:
        ax.legend(fontsize=7, loc="best", framealpha=0.7)
    fig.tight_layout()
    fig.savefig(outdir / f"{agg['kind']}_phi.png", dpi=130)

    coh = sorted((r for r in rows if r.get("c", 0) > 0), key=lambda r: r["c"])
    if coh:
        fig = Figure(figsize=(5, 3.6))
        ax = fig.subplots()
        cc = [r["c"] for r in coh]
        C = [r["C"] for r in coh]
        err = [[r["C"] - r["C_lo"] for r in coh], [r["C_hi"] - r["C"] for r in coh]]
        ax.errorbar(cc, C, yerr=err, marker="s", capsize=3, label="this sweep")
        pub = {(r["c"], r["table1_C"], r["table1_C_half"]) for r in coh if "table1_C" in r}
        if pub:
            c1, C1, half = zip(*sorted(pub))
            ax.errorbar(c1, C1, yerr=half, fmt="k*", ms=9, mfc="none", capsize=3,
                        label="Zhang et al. (2018) Table 1")
            ax.legend()
        ax.set_xlabel("interparticle cohesion c (Pa)")
        ax.set_ylabel("bulk cohesion C (Pa)")
        ax.set_title(f"{agg['kind']}: bulk cohesion, 90% CI")
        fig.tight_layout()
        fig.savefig(outdir / f"{agg['kind']}_cohesion.png", dpi=130)


# ----------------------------------------------------------------------------- theory

def body_semi_axes(spin_dir: Path) -> Optional[tuple]:
    """Semi-axes (a, b, c) in m of the body a spin-up sweep ran on: half the principal
    extensions a_1 >= a_2 >= a_3 (docs/model.md eq. (15)) from the prepared body's report, or
    None when the sweep directory holds no prepared body."""
    spin_dir = Path(spin_dir)
    try:
        preset = json.loads((spin_dir / "sweep.json").read_text())["preset"]
        body = SPINUP_PRESETS[preset].body
        rep = json.loads((spin_dir / "bodies" / body / "report.json").read_text())
        return (0.5 * rep["a1"], 0.5 * rep["a2"], 0.5 * rep["a3"])
    except (FileNotFoundError, KeyError, ValueError):
        return None


def theory_figure(spin_dir: Path, tri_dir: Path, path: Path,
                  shape: Optional[Sequence[float]] = None) -> Path:
    """Measured critical spins against Holsapple's Drucker-Prager spin limit (docs/model.md eq. (21)).

    Each cohesionless spin-up parameter set gives one point per bulk density: the normalised
    spin Omega_hat = w_c / sqrt(4 pi G rho / 3) at T_c, at the friction angle phi measured for
    the same (mu_S, beta) in the triaxial sweep (with its 90% interval). The curves are the
    upper spin limits of an ellipsoid of the bodies' shape for several bulk cohesions: the
    semi-axes ``shape`` = (a, b, c) in m, by default those of the body the sweep ran on
    (:func:`body_semi_axes`; the cohesionless curve depends only on b/a and c/a, the cohesive
    ones also on the size).
    """
    import matplotlib

    matplotlib.use("Agg")
    from ... import theory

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
        # normalised by the body's true bulk density (its mass over its hull volume)
        measured.append(dict(phi=t["phi"], phi_err=(t["phi"] - t["phi_lo"], t["phi_hi"] - t["phi"]),
                             omega_hat=float(theory.omega_hat(w, _true_density(r)))))
    if measured:
        measured[0]["label"] = f"measured T_c, c = 0 ({meta['preset']} preset)"
    if shape is None:
        shape = body_semi_axes(spin_dir)
    if shape is None:
        raise ValueError(f"{spin_dir} holds no prepared body (bodies/<preset>/report.json); "
                         "give the body's semi-axes (shape=(a, b, c) in m)")
    a, b, c = (float(v) for v in shape)
    # the curves for the sweep's middle true bulk density (the cohesive ones depend on it)
    dens = sorted(_true_density(r) for r in results) or [2400.0]
    fig = theory.plot_spin_limit_curves(a, b, c, dens[len(dens) // 2], measured=measured)
    ax = fig.axes[0]
    ax.set_title(f"{ax.get_title()}\nbody semi-axes {a:.0f} x {b:.0f} x {c:.0f} m", fontsize=8)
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
