"""The runners of one sweep case: a triaxial test at one confining pressure on the preset's
shared specimen, or a spin-up path and the creep-stability holds that bracket T_c, with the RVE
stresses of the last stable hold. Each takes ``(params, preset, workdir, nprocs)`` and returns
a JSON-able dict."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from ...bodies import density_report
from .grid import SPINUP_SOLVER_KEYS, TRIAXIAL_DECK_KEYS, case_id

__all__ = ["TriaxialSweepPreset", "SpinupSweepPreset", "TRIAXIAL_PRESETS", "SPINUP_PRESETS", "PRESETS", "triaxial_case", "spinup_case",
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


# the shear stage's curves of a triaxial case, in its directory (rubble.drivers.triaxial.write_curve)
CURVE_FILE = "curve.csv.gz"

@dataclass(frozen=True)
class TriaxialSweepPreset:
    """What a triaxial sweep case runs at one sweep preset."""

    specimen: str       # specimen preset (rubble.drivers.triaxial.PRESETS)
    rate: float         # axial strain rate (1/s): quasi-static by docs/calibration.md's ladder
    strain_max: float   # axial strain at which the shear stage ends


@dataclass(frozen=True)
class SpinupSweepPreset:
    """What a spin-up sweep case runs at one sweep preset."""

    body: str           # body preset (rubble.bodies.PRESETS)
    rate: float         # spin-up rate of the path (s/s)
    tol: float          # T_c bisection tolerance (s)
    hold_time: float    # length of a creep-stability hold (s)
    segment: int        # steps per resumable piece of a path or hold (rubble.drivers.spinup)
    # deck output intervals (steps; None: in.spinup's defaults, 10,000 and 2,000): a paper
    # path is ~7 million steps of 18,000 particles (12 MB a restart file, 10 MB a dump frame)
    restart_every: Optional[int] = None
    dump_every: Optional[int] = None

    def deck_variables(self) -> dict:
        """The deck's output intervals that this preset sets."""
        return {k: getattr(self, k) for k in ("restart_every", "dump_every")
                if getattr(self, k) is not None}


TRIAXIAL_PRESETS = {"test": TriaxialSweepPreset("tiny", 0.1, 0.04),
                    "low": TriaxialSweepPreset("small", 0.1, 0.06),
                    # (0.1/s on the paper specimen too: within 0.2 degree in phi and 1.5% in the
                    # peak of 0.05/s for its strongest set at 50 kPa, docs/accuracy.md)
                    "paper": TriaxialSweepPreset("paper", 0.1, 0.10),
                    # the study has one triaxial resolution (~14,000 grains): the high
                    # spin-up preset's material is calibrated on the paper specimen
                    "high": TriaxialSweepPreset("paper", 0.1, 0.10)}
SPINUP_PRESETS = {
    "test": SpinupSweepPreset("tiny", 0.3, 300.0, 2000.0, segment=4_000),
    "low": SpinupSweepPreset("low", 0.1, 120.0, 4000.0, segment=50_000, dump_every=10_000),
    "paper": SpinupSweepPreset("paper", 0.01, 60.0, 8000.0, segment=200_000,
                               restart_every=50_000, dump_every=100_000),
    # the study's higher resolution (~60,700 particles; 62,312 in the body of seed 1): the
    # paper preset's holds and tolerance, the path at 0.03 s/s, the slowest rate of the rate
    # study (docs/accuracy.md: T_c by holds did not move from 0.03 to 0.3 s/s), so that a case
    # takes about 12 h on 2 cores (8.2 ms a quiet step, 3.8 million steps of path; at 0.01 s/s
    # the path alone would take 26 h; docs/spinup.md section 1). A restart file is 43 MB.
    "high": SpinupSweepPreset("high", 0.03, 60.0, 8000.0, segment=100_000,
                              restart_every=50_000, dump_every=100_000),
}
# the sweep's resolution presets: one name per row of both tables
PRESETS = tuple(TRIAXIAL_PRESETS)
if set(PRESETS) != set(SPINUP_PRESETS):
    raise ImportError("the triaxial and spin-up sweep presets must have the same names")


def unpack_specimen(spec: Path) -> bool:
    """True when the specimen ``specimen_<preset>.in`` is ready to run: its ``.data`` is there,
    or is restored from the ``.data.gz`` a published record carries (rubble sweep publish)."""
    from ...io import gunzip_file

    spec = Path(spec)
    data = spec.with_suffix(".data")
    packed = Path(f"{data}.gz")
    if spec.is_file() and not data.is_file() and packed.is_file():
        gunzip_file(packed, data)
    return spec.is_file() and data.is_file()


def triaxial_case(params: dict, preset: str, workdir: Path, nprocs: int) -> dict:
    """One drained triaxial test (one confining pressure) on the preset's shared specimen."""
    from .. import triaxial as T

    tp = TRIAXIAL_PRESETS[preset]
    spec_preset, strain = tp.specimen, tp.strain_max
    rate = float(params.get("rate", tp.rate))
    shared = Path(workdir).parents[1] / "specimens"
    spec = shared / f"specimen_{spec_preset}.in"
    with _FileLock(shared / ".lock"):
        if not unpack_specimen(spec):
            T.prepare(spec_preset, shared, seed=1, nprocs=nprocs)
    rep = T.specimen_report(spec)
    if rep is None or rep.get("mu_prep") != T.MU_PREP:
        how = ("before the preparation was recorded" if rep is None
               else f"with contact friction {rep.get('mu_prep')}")
        raise RuntimeError(f"{spec} was prepared {how}, not by the production preparation "
                           f"(mu_prep {T.MU_PREP:g}): remove {shared} so that the sweep "
                           f"prepares it again, or run the sweep in a new outdir")
    # optional grid keys that are deck variables (pair_style rubble slip rule, overlap_stop)
    extra = {k: params[k] for k in TRIAXIAL_DECK_KEYS if k in params}
    if "kn" in extra:       # the paper's steps per collision at another stiffness
        extra["dt"] = T.scaled_dt(float(extra["kn"]))
    r = T.run_test(spec, mu_s=params["mu_s"], beta=params["beta"], c=params["c"],
                   sigma3=params["sigma3"], rate=rate, strain_max=strain, nprocs=nprocs,
                   out=case_id(params), extra=extra)
    i1, sj = r.test.failure_invariants
    pk = r.test.peak
    # the shear stage's curves beside the result (figures, and E by any window later)
    T.write_curve(Path(workdir) / CURVE_FILE, r.shear)
    # E and nu by the study's definition: the initial slopes at 3%/min from the same
    # consolidated state; the tangent over the first 30% of the rise at the sweep's rate beside
    el = T.initial_moduli(spec, spec.parent / f"{case_id(params)}.iso.restart", params["mu_s"],
                          params["beta"], params["c"], params["sigma3"], nprocs=nprocs,
                          tag=f"{case_id(params)}_initial", extra=extra)
    return dict(E=float(el["E"]), nu=float(el["nu"]), E_initial_windows=el["windows"],
                E_initial_rate=el["rate"], E_tangent30=float(r.test.E),
                nu_tangent30=float(r.test.nu), q_peak=float(pk["q"]),
                sigma1_peak=float(pk["sigma1"]), sigma3=float(params["sigma3"]), I1=float(i1),
                sqrtJ2=float(sj), eps1_peak=float(pk["eps1"]), rate=rate, specimen=spec_preset,
                packing=rep["packing"], cn_prep=rep["cn"], mu_prep=rep["mu_prep"],
                slip=params.get("slip", T.SLIP_DEFAULT), curve=CURVE_FILE)


def spinup_case(params: dict, preset: str, workdir: Path, nprocs: int) -> dict:
    """Spin one body up until it disrupts, find T_c by creep-stability holds restarted from the
    path, and measure the RVE stresses of the last stable hold (docs/model.md eq. (14) and (20))."""
    from ...analysis.critical import CriticalPeriod
    from .. import spinup as S

    sp = SPINUP_PRESETS[preset]
    # the body of seed 1 in <outdir>/bodies, another seed's in <outdir>/bodies/seed<k>
    seed = int(params.get("body_seed", 1))
    bodies_dir = Path(workdir).parents[1] / "bodies"
    if seed != 1:
        bodies_dir = bodies_dir / f"seed{seed}"
    with _FileLock(bodies_dir / ".lock"):
        S.ensure_body(sp.body, bodies_dir, nprocs=nprocs, seed=seed)
        rep = density_report(bodies_dir / sp.body)
    v = dict(mu_S=params["mu_s"], beta=params["beta"], c=params["c"], rho_B=params["rho_bulk"],
             rate=params.get("rate", sp.rate), **sp.deck_variables())
    if "rho_p" in params:      # the study's convention: the particle density itself
        v["rho_p"] = params["rho_p"]
    # optional grid keys for the gravity solver (inputs/spinup/in.spinup variables)
    v.update({k: params[k] for k in SPINUP_SOLVER_KEYS if k in params})
    pdir = Path(workdir) / "path"
    # a case parked on another machine (rubble sweep publish) goes on from its packed state
    from .park import unpark

    if unpark(Path(workdir)):
        print(f"[sweep] {workdir}: unpacked the parked state of the case", flush=True)
    path = S.run_spinup(pdir, sp.body, bodies_dir, v, nprocs=nprocs, segment=sp.segment)
    if not path.get("released"):
        raise RuntimeError(f"the body did not disrupt on the path (alpha1 {path['alpha1_end']})")
    T_d = path["T_disruption_s"]
    holds = {}

    def creeps(T):
        holds[T] = S.hold(pdir, T, sp.hold_time, nprocs=nprocs, segment=sp.segment)
        return holds[T]

    # the stable end of the bracket: the longest period with a restart file on the path
    # (recorded by park: thinning the restart files there may have dropped the longest)
    T_stable = path.get("T_stable_s") or S.longest_restart_period(pdir)
    cp = CriticalPeriod(tol=sp.tol, check_bracket=False).compute(creeps, T_d, T_stable)
    out = dict(T_c=cp.T_c / 3600.0, T_c_s=cp.T_c, T_disruption_h=T_d / 3600.0,
               bracket=[float(x) for x in cp.bracket], ladder=[list(x) for x in cp.ladder],
               body=sp.body, body_seed=seed, path_wall_s=path.get("wall_time_s"))
    # the case's cost over every session that ran a piece of it (a resumed case's own call is
    # only the part run last): the path's pieces and each hold's (hold.json)
    hold_walls = [json.loads((S.hold_dir(pdir, T) / "hold.json").read_text()).get("wall_s", 0.0)
                  for T in holds]
    out.update(holds_wall_s=float(sum(hold_walls)),
               wall_total_s=float((path.get("wall_time_s") or 0.0) + sum(hold_walls)))
    out.update(body_density(rep, float(params.get("rho_p", 0.0)) or
                            float(params["rho_bulk"]) / rep["eta_B"]))
    out.update(disruption_outcome(pdir))
    stable = [T for T, c in holds.items() if not c]
    if stable:
        out.update(failure_point(S.hold_dir(pdir, min(stable))))
    return out


def body_density(rep: dict, rho_p: float) -> dict:
    """The densities of a case: the particle density, the body's true bulk density (its mass
    over the convex hull of its particles' surfaces, and over the ellipsoid of its principal
    extensions), and eta_B by the radical and the standard tessellation (docs/model.md eq. (19))."""
    return dict(rho_p=rho_p, rho_bulk_hull=rho_p * rep["solid_fraction_hull"],
                rho_bulk_ellipsoid=rho_p * rep["solid_fraction_ellipsoid"],
                eta_B_radical=rep["eta_B"], eta_B_standard=rep["eta_B_standard"],
                body_n=rep["n"], body_cn=rep["cn"], body_alpha1=rep["alpha1"],
                body_fabric_anisotropy=rep["fabric_anisotropy"])


def disruption_outcome(rundir: Path, min_members: int = 10) -> dict:
    """How the body failed: friends-of-friends fragments of the path's last frame, t_after after
    global disruption (rubble.analysis.fragments): the largest fragment's mass fraction, the
    number of fragments of ``min_members`` particles or more, the cumulative mass distribution
    (every fragment's mass fraction, descending, and its particle count), and for the second to
    the tenth largest their speed relative to the largest and the mutual escape speeds (at the
    current separation, at contact), m/s."""
    from ...analysis.fragments import Fragments
    from ...io import read_dump

    fr = read_dump(Path(rundir) / "atoms.dump")[-1]
    fg = Fragments(n_largest=10).compute(fr.columns_of("x", "y", "z"), np.asarray(fr["radius"]),
                                         np.asarray(fr["mass"]), fr.columns_of("vx", "vy", "vz"))
    mf, _ = fg.cumulative_mass_distribution()
    big = np.asarray(fg.n_particles) >= min_members
    k = min(10, fg.n_fragments)
    # each of the next largest fragments against the largest one: relative speed, and the
    # mutual escape speed at the current separation and at contact
    vs = [[float(fg.relative_speeds[0, j]), float(fg.escape_speeds[0, j]),
           float(fg.escape_speeds_contact[0, j])] for j in range(1, k)]
    return dict(largest_fragment_fraction=float(fg.largest_mass_fraction),
                n_fragments_10=int(big.sum()), n_fragments=int(fg.n_fragments),
                fragment_mass_fractions=[float(f"{x:.4g}") for x in mf],
                fragment_particles=[int(x) for x in fg.n_particles],
                fragment_speeds_vs_largest=vs,
                disruption_frame_step=int(fr.timestep))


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
