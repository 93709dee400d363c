"""The runners of one sweep case: a triaxial test at one confining pressure on the preset's
shared specimen, or a spin-up path and the creep-stability holds that bracket T_c, with the RVE
stresses of the last stable hold. Each takes ``(params, preset, workdir, nprocs)`` and returns
a JSON-able dict."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .grid import SPINUP_SOLVER_KEYS, TRIAXIAL_DECK_KEYS, case_id

__all__ = ["TRIAXIAL_PRESETS", "SPINUP_PRESETS", "triaxial_case", "spinup_case",
           "failure_point"]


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
    from .. import triaxial as T

    spec_preset, rate, strain = TRIAXIAL_PRESETS[preset]
    rate = float(params.get("rate", rate))
    shared = Path(workdir).parents[1] / "specimens"
    spec = shared / f"specimen_{spec_preset}.in"
    with _FileLock(shared / ".lock"):
        if not spec.is_file():
            T.prepare(spec_preset, shared, seed=1, nprocs=nprocs)
    # optional grid keys that are deck variables (pair_style rubble slip rule, overlap_stop)
    extra = {k: params[k] for k in TRIAXIAL_DECK_KEYS if k in params}
    r = T.run_test(spec, mu_s=params["mu_s"], beta=params["beta"], c=params["c"],
                   sigma3=params["sigma3"], rate=rate, strain_max=strain, nprocs=nprocs,
                   out=case_id(params), extra=extra)
    i1, sj = r.test.failure_invariants
    pk = r.test.peak
    return dict(E=float(r.test.E), nu=float(r.test.nu), q_peak=float(pk["q"]),
                sigma1_peak=float(pk["sigma1"]), sigma3=float(params["sigma3"]), I1=float(i1),
                sqrtJ2=float(sj), rate=rate, specimen=spec_preset)


def spinup_case(params: dict, preset: str, workdir: Path, nprocs: int) -> dict:
    """Spin one body up until it disrupts, find T_c by creep-stability holds restarted from the
    path, and measure the RVE stresses of the last stable hold (docs/model.md eq. (14) and (20))."""
    from ...analysis.critical import CriticalPeriod
    from .. import spinup as S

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

    # the stable end of the bracket: the longest period with a restart file on the path
    T_stable = S.longest_restart_period(Path(workdir) / "path")
    cp = CriticalPeriod(tol=tol, check_bracket=False).compute(creeps, T_d, T_stable)
    out = dict(T_c=cp.T_c / 3600.0, T_c_s=cp.T_c, T_disruption_h=T_d / 3600.0,
               bracket=[float(x) for x in cp.bracket], ladder=[list(x) for x in cp.ladder],
               body=body_preset)
    stable = [T for T, c in holds.items() if not c]
    if stable:
        out.update(failure_point(Path(workdir) / "path" / f"hold_{min(stable):.1f}"))
    return out


def failure_point(rundir: Path) -> dict:
    """RVE invariants of the last frame of a run, and the cohesionless failure RVE (docs/model.md
    eq. (18) and (20))."""
    from ...analysis.packing import voronoi_volumes
    from ...analysis.rve import RVEStress, select_failure_rve
    from ...analysis.strength import stress_invariants
    from ...io import read_dump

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
