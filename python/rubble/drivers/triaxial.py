"""Drained triaxial tests: prepare specimens, run the deck, turn the runs into E, nu, phi and C.

Data flow: :func:`prepare` (the preparation of Zhang et al. 2018: power-law cloud, gravitational collapse in
``inputs/triaxial/in.prepare``, box carved from the interior, frictionless wall compaction in
``inputs/triaxial/in.compact``) -> ``specimen_<preset>.in`` ->
:func:`run_test` (``inputs/triaxial/in.triaxial`` with ``fix wall/triaxial``) -> YAML thermo ->
:class:`rubble.analysis.triaxial.TriaxialTest` -> :func:`strength` over three confining
pressures -> :class:`rubble.analysis.strength.DruckerPragerFit`.

Command line (``rubble triaxial --help``, defined in :mod:`rubble.cli`)::

    rubble triaxial prepare --preset small --outdir runs
    rubble triaxial run --preset small --outdir runs --mu-s 0.5 --beta 0.5 --sigma3 1e5
    rubble triaxial strength --preset small --outdir runs --mu-s 0.5 --beta 0.5 -np 2
"""

from __future__ import annotations

import json
import math
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, Optional, Sequence

import numpy as np

from ..bodies import powerlaw_radii, random_cloud
from ..io import write_data
from ..runtime import deck_path

RHO_P = 3000.0         # particle density (kg/m^3), 3.0 g/cc
KN_PAPER = 5.1e6       # N/m
DT_PAPER = 3.6e-6      # s
PRESSURES = (50e3, 100e3, 200e3)
# sliding friction of the contacts during the wall compaction: the study's specimen (packing ~0.62
# over the paper box) is reached with 0.15 (0.622 measured; docs/calibration.md); 0 gives the
# dense, frictionless preparation (0.643 on the paper box)
MU_PREP = 0.15
# the first DENSE_STRAIN of axial strain (after the platen ramp) is sampled every DENSE_EVERY
# steps, so that E and nu can be taken over the first percent of the deviator rise
DENSE_STRAIN = 2e-3
DENSE_EVERY = 10


@dataclass(frozen=True)
class Preset:
    """A specimen size. Radii follow dN/dr ~ r^-3 between r_min and r_max = 3 r_min."""

    box: tuple          # specimen edges (m): x, y, z (z is the axial direction)
    r_min: float = 0.006
    r_max: float = 0.018
    collapse_steps: int = 15000
    # surface gravity of the collapsing cloud (m/s^2): impacts grow as sqrt(g R_cloud), so a
    # larger cloud gets a weaker field (g R_cloud ~ 5 m^2/s^2 for every preset) and more steps
    g_surface: float = 20.0


PRESETS: Dict[str, Preset] = {
    # the paper's specimen: 340 x 340 x 720 mm, ~14,000 particles after carving
    "paper": Preset((0.34, 0.34, 0.72), collapse_steps=40000, g_surface=8.0),
    # ~1,600 particles: half the paper's edges
    "small": Preset((0.17, 0.17, 0.36), collapse_steps=18000),
    # ~550 particles: the test suite's specimen (same grains, fewer of them)
    "tiny": Preset((0.12, 0.12, 0.24), collapse_steps=15000),
}

DECK_DIR = deck_path("triaxial", "")   # the decks of this study: in.prepare, in.compact, in.triaxial
TITLE = "USER-RUBBLE triaxial specimen (rubble.drivers.triaxial)"


def _preset(name: str) -> Preset:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r} (known: {', '.join(PRESETS)})") from None


# --------------------------------------------------------------------------- stage 1: the cloud


def _wall_box_line(walls) -> str:
    """The include line that hands the six wall positions (xlo xhi ylo yhi zlo zhi) to a deck."""
    return f"variable wall_box string \"{' '.join(f'{v:.17g}' for v in walls)}\"\n"


def prepare(preset: str = "small", outdir: str | Path = ".", seed: int = 1, nprocs: int = 1,
            steps: Optional[int] = None, g_surface: Optional[float] = None, soften: float = 25.0,
            sigma_prep: float = 50e3, mu_prep: float = MU_PREP, verbose: bool = False) -> dict:
    """Prepare a triaxial specimen with the two-stage procedure of the paper
    (Zhang et al. 2018; packing fraction as in docs/model.md eq. (19)).

    1. Radii from dN/dr ~ r^-3 (6-18 mm), placed at random in a spherical cloud at ~30% solid
       fraction, collapsed under self-gravity with frictionless, cohesionless contacts of
       restitution 0.1 (``in.prepare``). G is scaled so that the cloud's surface gravity is
       ``g_surface`` (m/s^2; default: the preset's, 20 for the tiny and small clouds of radius
       0.23 and 0.32 m, 8 for the paper's of 0.59 m, which keeps g R_cloud, the square of the
       infall speed, at ~5-6 m^2/s^2: a collapse in 0.1-0.3 s model time; at 20 m/s^2 the paper
       cloud's impacts exceed the overlap stop limit of the softened springs). Only the final
       geometry matters. For the same reason the collapse uses a
       softer spring, k_N / ``soften``, with the time step sqrt(soften) times the paper's (the
       same steps per collision); the static overlaps at the end (self-weight of a few kPa) stay
       far below 1% of r_min, and the triaxial deck consolidates at the paper's k_N.
    2. The box of the preset, centred on the cloud's centre of mass, is carved from the interior:
       the particles whose centres lie inside it are kept. They hold the cloud's interior solid
       fraction over the nominal box (the spheres sticking out of a face balance, on average,
       the parts of the removed ones that stuck in), but the faces are rough and full of gaps.
    3. Six walls start at the outermost sphere surfaces and close in, servo-controlled to
       ``sigma_prep``, on frictionless contacts at the paper's k_N and dt (``in.compact``): the
       particles of the rough layer slide into the gaps, so the specimen packs like the cloud
       interior except for the thin layer that any flat wall loosens. (Keeping only the spheres
       entirely inside the box instead leaves a layer about half a grain thick along every face:
       0.39 in the tiny box, 0.46 in the small one.) The contacts have the sliding friction
       ``mu_prep`` during the compaction (no rolling resistance; default 0.15), which leaves the
       specimen at the study's packing: 0.622 over the paper box against Z18's ~0.62
       (docs/calibration.md); ``mu_prep = 0`` gives the dense, frictionless preparation (0.643).

    Returns
    -------
    dict
        ``n`` (particles kept), ``packing`` (solid fraction of the wall box after compaction),
        ``packing_carved`` (solid fraction of the carved particles over the nominal box),
        ``settled`` (the compaction walls held sigma_prep before the step budget ran out),
        ``walls`` (the six final wall positions, m), ``anisotropy`` (fabric anisotropy of the
        specimen's contacts after compaction, 0 = isotropic; see ``rubble.analysis.contacts``),
        ``n_contacts``, ``cn`` (mechanical coordination number after compaction: contacts per
        particle with at least two, as in.triaxial reports it), ``mu_prep``, ``seed``, ``G``,
        ``specimen`` (the include file for ``in.triaxial``), ``seconds``. The same record is
        written beside the specimen as ``specimen_<preset>.json``.
    """
    from .. import runtime
    from ..analysis.contacts import ContactOrientation
    from ..io import read_dump

    p = _preset(preset)
    out = Path(outdir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    t0 = time.time()

    # Dense radius that holds the box plus a surface layer of one largest diameter.
    box = np.asarray(p.box)
    r_dense = 0.5 * math.sqrt(float(box @ box)) + 2.0 * p.r_max
    eta_dense, eta_cloud = 0.60, 0.30
    mean_vol = 4.0 / 3.0 * math.pi * 4.5 * p.r_min**3   # <r^3> = 4.5 r_min^3 for this law
    n = int(eta_dense * 4.0 / 3.0 * math.pi * r_dense**3 / mean_vol)
    radius_cloud = r_dense * (eta_dense / eta_cloud) ** (1.0 / 3.0)
    x, r, _ = random_cloud(powerlaw_radii(n, p.r_min, p.r_max, rng=rng), rng=rng,
                           radius=radius_cloud, max_tries=2000, drop=True, sample="box")
    mass = RHO_P * 4.0 / 3.0 * math.pi * r**3
    G = (g_surface or p.g_surface) * radius_cloud**2 / mass.sum()
    lim = 1.3 * radius_cloud
    write_data(out / f"cloud_{preset}.data", x, r, RHO_P, box=np.array([[-lim, lim]] * 3),
               title=TITLE)
    if verbose:
        print(f"cloud: {len(r)} spheres in R = {radius_cloud:.3f} m, G = {G:.4g} (scaled)")

    tag = f"collapsed_{preset}"
    runtime.run_deck(deck_path("triaxial", "in.prepare"),
                     dict(cloud=f"cloud_{preset}.data", G=G, kn=KN_PAPER / soften,
                          dt=DT_PAPER * math.sqrt(soften), drag=0.05,
                          steps=steps or p.collapse_steps, out=tag),
                     nprocs=nprocs, cwd=out, log=f"log.prepare_{preset}", screen=verbose)
    atoms = read_dump(out / f"{tag}.atoms.dump")[-1]
    xs = atoms.columns_of("x", "y", "z")
    rs = np.asarray(atoms["radius"])
    com = (xs * rs[:, None] ** 3).sum(0) / (rs**3).sum()
    inside = np.all((xs >= com - box / 2) & (xs <= com + box / 2), axis=1)
    # shift so the specimen box is centred on the origin
    xk = xs[inside] - com
    rk = rs[inside]
    solid = float((4.0 / 3.0 * math.pi * rk**3).sum())
    packing_carved = solid / float(np.prod(box))

    # simulation box with room for the lateral walls to move out (dilation) and a margin
    sim = np.column_stack([-0.75 * box, 0.75 * box])
    sim[2] = [-0.6 * box[2], 0.6 * box[2]]
    carved = f"carved_{preset}"
    write_data(out / f"{carved}.data", xk, rk, RHO_P, box=sim, title=TITLE)
    start = np.column_stack([(xk - rk[:, None]).min(0), (xk + rk[:, None]).max(0)]).ravel()
    (out / f"{carved}.in").write_text(
        f"read_data {carved}.data\n"
        + _wall_box_line(start))

    spec = f"specimen_{preset}"
    log = f"log.compact_{preset}"
    runtime.run_deck(deck_path("triaxial", "in.compact"),
                     dict(specimen=f"{carved}.in", sigma_prep=sigma_prep, kn=KN_PAPER,
                          dt=DT_PAPER, out=spec, mu_prep=mu_prep),
                     nprocs=nprocs, cwd=out, log=log, screen=verbose)
    line = [ln for ln in (out / log).read_text().splitlines() if ln.startswith("COMPACT")][-1]
    words = line.split()
    settled = float(words[words.index("done") + 1]) == 1.0
    if not settled:
        # The specimen is still usable (the triaxial deck consolidates it again, with friction,
        # to its own sigma_3); say so rather than throw away the run.
        warnings.warn(f"specimen {preset}: the compaction walls did not hold sigma_prep = "
                      f"{sigma_prep:g} Pa within 0.2% for 400 steps within the step budget; "
                      f"the specimen is written from the last state ({line})")
    walls = np.array([float(w) for w in words[words.index("walls") + 1:]])
    packing = solid / float(np.prod(walls[1::2] - walls[0::2]))

    # fabric of the specimen's particle-particle contacts
    contacts = read_dump(out / f"{spec}.contacts.dump")[-1]
    normals = contacts.columns_of("nx", "ny", "nz")
    n_contacts = len(normals)
    aniso = float(ContactOrientation().compute(normals=normals).anisotropy) if n_contacts \
        else float("nan")
    cn = mechanical_cn(np.asarray(contacts["id1"], int), np.asarray(contacts["id2"], int))

    inc = out / f"{spec}.in"
    inc.write_text(
        f"# specimen {preset}: {int(inside.sum())} particles carved from a collapsed cloud of "
        f"{len(rs)} (seed {seed}), compacted by frictionless walls at {sigma_prep:g} Pa"
        f"{f' with contact friction {mu_prep:g}' if mu_prep else ' on frictionless contacts'}"
        f"{'' if settled else ' (not settled within the step budget)'}\n"
        f"# packing fraction {packing:.4f} over the wall box (carved, over the nominal box: "
        f"{packing_carved:.4f}), coordination number {cn:.3f}, fabric anisotropy {aniso:.4f}\n"
        f"read_data {spec}.data\n"
        + _wall_box_line(walls))
    rep = dict(preset=preset, seed=seed, mu_prep=float(mu_prep), sigma_prep=float(sigma_prep),
               n=int(inside.sum()), n_cloud=int(len(rs)), packing=packing,
               packing_carved=packing_carved, cn=cn, settled=settled, walls=walls.tolist(),
               anisotropy=aniso, n_contacts=n_contacts, G=G, specimen=str(inc),
               seconds=time.time() - t0)
    (out / f"{spec}.json").write_text(json.dumps(rep, indent=1))
    return rep


def mechanical_cn(id1: np.ndarray, id2: np.ndarray) -> float:
    """Mechanical coordination number of a contact list: the mean number of contacts of the
    particles that have at least two (rattlers excluded), the rule of in.triaxial's ``cn``."""
    ids, counts = np.unique(np.concatenate([id1, id2]), return_counts=True)
    kept = counts[counts >= 2]
    return float(kept.mean()) if kept.size else 0.0


def specimen_report(specimen: str | Path) -> Optional[dict]:
    """The preparation record written beside ``specimen_<preset>.in`` (None for a specimen
    prepared before the record existed)."""
    p = Path(specimen).with_suffix(".json")
    return json.loads(p.read_text()) if p.is_file() else None


# --------------------------------------------------------------------------- one test


@dataclass
class TriaxialRun:
    """Result of one deck run: the iso and shear thermo series and their analysis."""

    iso: Dict[str, np.ndarray]
    shear: Dict[str, np.ndarray]
    iso_final: Dict[str, float]     # state printed after each stage ended (step, done, ...)
    shear_final: Dict[str, float]
    test: object           # rubble.analysis.triaxial.TriaxialTest
    seconds: float
    params: dict
    initial: Optional[dict] = None   # E and nu by the study's definition (initial_moduli)


# thermo keywords of LAMMPS itself, by the names the analysis uses; the deck's own columns are
# named by in.triaxial (variable sigma1 equal f_walls[1], ...) and arrive as v_<name>
THERMO_NAMES = {"Step": "step", "Time": "time", "KinEng": "ke"}


def _named(run) -> Dict[str, np.ndarray]:
    """The columns of one thermo block by name: ``v_sigma1`` -> ``sigma1``, ``Step`` -> ``step``."""
    out = {}
    for j, k in enumerate(run.keywords):
        if k.startswith("f_walls["):
            raise ValueError("thermo written by an older in.triaxial (unnamed f_walls[i] "
                             "columns): run it again with the current deck")
        out[THERMO_NAMES.get(k, k[2:] if k.startswith("v_") else k)] = run.data[:, j]
    return out


def run_test(specimen: str | Path, mu_s: float = 0.5, beta: float = 0.5, c: float = 0.0,
             sigma3: float = 100e3, rate: float = 0.5, strain_max: float = 0.06,
             nprocs: int = 1, out: Optional[str] = None, thermo_every: Optional[int] = None,
             extra: Optional[dict] = None, window=(0.0, 0.3)) -> TriaxialRun:
    """Run ``in.triaxial`` on a prepared specimen and analyse it.

    Parameters
    ----------
    specimen : path
        ``specimen_<preset>.in`` written by :func:`prepare`; the run happens in its directory.
    mu_s, beta, c : float
        Contact parameters (c in Pa).
    sigma3 : float
        Confining stress (Pa).
    rate : float
        Axial strain rate (1/s).
    strain_max : float
        Axial strain at which the shear stage stops.
    thermo_every : int, optional
        Output interval (steps). Default: one sample per 3.6e-5 of axial strain at any rate
        (:func:`thermo_interval`; 100 steps at 0.1/s), at least 10 steps, so that the E and nu
        window holds ~10 samples even for the weakest set at 50 kPa. The first
        :data:`DENSE_STRAIN` of axial strain (:func:`dense_steps`) is sampled every
        :data:`DENSE_EVERY` steps besides, for E over the first percent of the deviator rise.
    window : (lo, hi)
        Fitting window for E and nu (fractions of the deviator rise; see TriaxialTest).
    """
    from .. import runtime
    from ..analysis.triaxial import TriaxialTest
    from ..io import concat_thermo, read_thermo_yaml

    spec = Path(specimen).resolve()
    if not spec.is_file():
        raise FileNotFoundError(f"{spec} not found: run `rubble triaxial prepare` first")
    tag = out or f"triax_mu{mu_s:g}_b{beta:g}_c{c:g}_s{sigma3:g}_r{rate:g}"
    if out is None and (extra or {}).get("slip", SLIP_DEFAULT) != SLIP_DEFAULT:
        tag += f"_{extra['slip']}"      # the runs of the two slip rules keep their own files
    dt = float((extra or {}).get("dt", DT_PAPER))
    if thermo_every is None:
        thermo_every = thermo_interval(rate, dt)
    var = dict(specimen=spec.name, mu_S=mu_s, beta=beta, c=c, sigma_3=sigma3, rate=rate,
               strain_max=strain_max, thermo_every=thermo_every, out=tag,
               dense_steps=dense_steps(rate, dt, int((extra or {}).get("ramp", RAMP))),
               dense_every=DENSE_EVERY)
    var.update(extra or {})
    t0 = time.time()
    runtime.run_deck(deck_path("triaxial", "in.triaxial"), var, nprocs=nprocs, cwd=spec.parent,
                     log=f"log.{tag}")
    seconds = time.time() - t0
    runs = read_thermo_yaml(spec.parent / f"log.{tag}")
    if len(runs) < 2:
        raise RuntimeError(f"log.{tag}: expected iso and shear thermo blocks, got {len(runs)}")
    # the shear stage is one thermo block, or two with the dense start (in.triaxial dense_steps)
    iso, shear = _named(runs[0]), _named(concat_thermo(runs[1:]))
    t = TriaxialTest(lo=window[0], hi=window[1]).compute(
        shear["eps1"], shear["sigma1"], shear["sigma3"], shear["eps_v"], cn=shear["cn"],
        sigma2=shear["sigma2"], time=shear["time"])
    final = {}
    for line in (spec.parent / f"log.{tag}").read_text().splitlines():
        w = line.split()
        if len(w) > 2 and w[0] == "TRIAXIAL" and w[1] in ("iso", "shear"):
            final[w[1]] = {w[k]: float(w[k + 1]) for k in range(2, len(w) - 1, 2)}
    return TriaxialRun(iso, shear, final.get("iso", {}), final.get("shear", {}), t, seconds, var)


CURVE_COLUMNS = ("step", "time", "eps1", "eps2", "eps3", "eps_v", "sigma1", "sigma2", "sigma3",
                 "cn", "packing")


def write_curve(path: str | Path, shear: Dict[str, np.ndarray]) -> Path:
    """The shear stage's series as a gzipped CSV (one row per thermo sample, the columns of
    :data:`CURVE_COLUMNS`, 10 significant digits): what a table, a figure or another E window
    needs, ~100 kB for a paper-preset test."""
    import gzip

    cols = [c for c in CURVE_COLUMNS if c in shear]
    data = np.column_stack([np.asarray(shear[c], float) for c in cols])
    path = Path(path)
    with gzip.open(path, "wt") as fh:
        fh.write(",".join(cols) + "\n")
        np.savetxt(fh, data, delimiter=",", fmt="%.10g")
    return path


def read_curve(path: str | Path) -> Dict[str, np.ndarray]:
    """The series written by :func:`write_curve`, by column name."""
    import gzip

    with gzip.open(path, "rt") as fh:
        cols = fh.readline().strip().split(",")
        data = np.loadtxt(fh, delimiter=",", ndmin=2)
    return {c: data[:, k] for k, c in enumerate(cols)}


# E and nu by the study's definition, "the initial slopes in the linear-elastic regime" of the
# stress-strain and volumetric curves (Z18 Sect. 3): the consolidated state sheared at the
# study's own rate, 3%/min, where the platens' inertia is negligible, and the tangents taken over
# the first INITIAL_WINDOW of axial strain, inside the range where the curve is straight
# (docs/calibration.md, "E by the study's definition"); INITIAL_STRAINS are kept beside it
INITIAL_RATE = 5e-4
INITIAL_WINDOW = 5e-5
INITIAL_STRAINS = (1e-5, 2e-5, 5e-5, 1e-4)


def initial_moduli(specimen: str | Path, iso_restart: str | Path, mu_s: float = 0.5,
                   beta: float = 0.5, c: float = 0.0, sigma3: float = 100e3,
                   rate: float = INITIAL_RATE, nprocs: int = 1, tag: str = "initial",
                   extra: Optional[dict] = None) -> dict:
    """E and nu by the study's definition from a consolidated state (a shear run's
    ``<out>.iso.restart``): sheared at ``rate`` (3%/min) to the largest of
    :data:`INITIAL_STRAINS`, sampled every 2e-7 of axial strain, the tangents over each window
    (:func:`rubble.analysis.triaxial.window_moduli`). Returns ``E`` and ``nu`` over
    :data:`INITIAL_WINDOW`, the ``windows`` and the run's ``seconds``; ~6% of the cost of a
    paper-preset test at its 0.1/s."""
    from ..analysis.triaxial import window_moduli

    dt = float((extra or {}).get("dt", DT_PAPER))
    r = run_test(specimen, mu_s, beta, c, sigma3=sigma3, rate=rate,
                 strain_max=max(INITIAL_STRAINS), nprocs=nprocs, out=tag,
                 thermo_every=max(10, int(round(2e-7 / (rate * dt)))),
                 extra=dict(extra or {}, restart_from=str(Path(iso_restart).resolve()),
                            dense_steps=0))
    sh = r.shear
    win = window_moduli(sh["eps1"], sh["sigma1"], sh["sigma3"], sh["eps_v"], INITIAL_STRAINS,
                        by="strain")
    pick = next(w for w in win if w["hi"] == INITIAL_WINDOW)
    return dict(E=pick["E"], nu=pick["nu"], rate=rate, window=INITIAL_WINDOW, windows=win,
                seconds=r.seconds)


def scaled_dt(kn: float) -> float:
    """The time step for contact stiffness ``kn`` that keeps the paper's steps per collision:
    dt = 3.6e-6 s sqrt(5.1e6 N/m / kn) (the collision time goes as 1/sqrt(k_N), docs/model.md
    eq. (10))."""
    return DT_PAPER * math.sqrt(KN_PAPER / kn)


def calibrate_kn(specimen: str | Path, E_target: float, mu_s: float = 0.5, beta: float = 0.5,
                 c: float = 0.0, sigma3: float = 100e3, kn0: float = KN_PAPER,
                 rtol: float = 0.02, max_runs: int = 6, nprocs: int = 1,
                 extra: Optional[dict] = None, log=print) -> dict:
    """The contact stiffness k_N at which E by the study's definition (:func:`initial_moduli`)
    is ``E_target`` for one parameter set and confining pressure: the calibration Zhang et al.
    (2018) describe ("k_N chosen to reproduce the desired elastic property").

    Each trial consolidates the specimen at its k_N (dt scaled to keep the steps per collision,
    :func:`scaled_dt`) and measures E; the next k_N is the secant in log k_N - log E through the
    last two trials (the first step assumes E proportional to k_N), until E is within ``rtol``
    of the target. Returns ``kn``, ``dt``, ``E``, ``nu`` of the last trial and ``runs``, every
    trial's (kn, dt, E, nu, seconds); raises RuntimeError when ``max_runs`` trials do not get
    there.
    """
    spec = Path(specimen).resolve()
    runs = []
    kn = float(kn0)
    for k in range(max_runs):
        dt = scaled_dt(kn)
        tag = f"calkn_mu{mu_s:g}_b{beta:g}_c{c:g}_s{sigma3:g}_kn{kn:.6g}"
        ex = dict(extra or {}, kn=f"{kn:.10g}", dt=f"{dt:.10g}")
        t0 = time.time()
        # the consolidation at this k_N (a shear of 1e-5, only for the deck's iso restart)
        run_test(spec, mu_s, beta, c, sigma3=sigma3, rate=0.05, strain_max=1e-5,
                 nprocs=nprocs, out=tag, extra=dict(ex, dense_steps=0))
        el = initial_moduli(spec, spec.parent / f"{tag}.iso.restart", mu_s, beta, c, sigma3,
                            nprocs=nprocs, tag=f"{tag}_initial", extra=ex)
        runs.append(dict(kn=kn, dt=dt, E=el["E"], nu=el["nu"], seconds=time.time() - t0))
        log(f"[calibrate-kn] trial {k + 1}: k_N {kn:.4g} N/m, dt {dt:.4g} s -> E "
            f"{el['E'] / 1e6:.2f} MPa (target {E_target / 1e6:.2f}), nu {el['nu']:.3f}")
        if abs(el["E"] / E_target - 1.0) <= rtol:
            return dict(kn=kn, dt=dt, E=el["E"], nu=el["nu"], E_target=E_target, mu_s=mu_s,
                        beta=beta, c=c, sigma3=sigma3, runs=runs)
        if len(runs) >= 2 and runs[-1]["E"] != runs[-2]["E"]:
            a = (math.log(runs[-1]["E"] / runs[-2]["E"])
                 / math.log(runs[-1]["kn"] / runs[-2]["kn"]))
            a = min(max(a, 0.2), 2.0)      # a sane exponent even from two noisy trials
        else:
            a = 1.0
        kn = kn * (E_target / el["E"]) ** (1.0 / a)
    raise RuntimeError(f"calibrate-kn: E not within {rtol:g} of {E_target:g} Pa after "
                       f"{max_runs} trials: {runs}")


def _restart_deck(specimen: Path, iso_restart: Path, mode: str, var: dict, nprocs: int,
                  tag: str) -> list:
    """Run in.triaxial in ``mode`` from a consolidated state; returns its thermo blocks."""
    from .. import runtime
    from ..io import read_thermo_yaml

    spec = Path(specimen).resolve()
    v = dict(mode=mode, restart_from=str(Path(iso_restart).resolve()), out=tag)
    v.update(var)
    runtime.run_deck(deck_path("triaxial", "in.triaxial"), v, nprocs=nprocs, cwd=spec.parent,
                     log=f"log.{tag}")
    return read_thermo_yaml(spec.parent / f"log.{tag}")


def run_cycle(specimen: str | Path, iso_restart: str | Path, q_turn: float, q_low: float,
              q_end: float, mu_s: float = 0.5, beta: float = 0.5, c: float = 0.0,
              rate: float = 0.01, ramp: int = 500, nprocs: int = 1, tag: str = "cycle",
              extra: Optional[dict] = None) -> dict:
    """An unload-reload cycle (in.triaxial mode cycle) from the consolidated state of a shear
    run (its ``<out>.iso.restart``): load at ``rate`` to the deviator ``q_turn``, unload to
    ``q_low``, reload to ``q_end`` (Pa), the platens turning over ``ramp`` steps. Returns
    :func:`rubble.analysis.triaxial.unload_reload_moduli` and the curves (``curve``)."""
    from ..analysis.triaxial import unload_reload_moduli
    from ..io import concat_thermo

    var = dict(mu_S=mu_s, beta=beta, c=c, rate=rate, ramp=ramp, q_turn=q_turn, q_low=q_low,
               q_end=q_end, dense_every=DENSE_EVERY)
    var.update(extra or {})
    th = _named(concat_thermo(_restart_deck(Path(specimen), Path(iso_restart), "cycle", var,
                                            nprocs, tag)))
    out = unload_reload_moduli(th["eps1"], th["sigma1"], th["sigma3"])
    out["curve"] = th
    return out


def run_pwave(specimen: str | Path, iso_restart: str | Path, mu_s: float = 0.5,
              beta: float = 0.5, c: float = 0.0, v0: float = 2e-3, layer: float = 0.036,
              slice_width: float = 0.036, every: int = 5, steps: int = 3000, base: int = 200,
              nprocs: int = 1, tag: str = "pwave", extra: Optional[dict] = None) -> dict:
    """The time of flight of a compression front through the consolidated specimen
    (in.triaxial mode pwave). After ``base`` steps the grains within ``layer`` of the top wall
    get -``v0`` along z; the front is followed in the slices' mass-weighted mean velocity
    (summed momentum over summed mass, its mean before the kick subtracted) from one slice below
    the kicked layer to two slices above the bottom wall, and its arrival times give the
    P-wave speed (:func:`rubble.analysis.triaxial.pwave_speed`). Also returned: the arrival of
    the front at the bottom wall (``t_bottom``: its stress rising above its noise, s after
    the kick, and ``speed_bottom``, the distance from the kicked layer to the wall over it), the
    bulk density between the walls (``rho_bulk``, kg/m^3), and the series."""
    from ..analysis.triaxial import front_arrivals, pwave_speed, read_chunk_profile
    from ..io import concat_thermo

    spec = Path(specimen).resolve()
    prof = f"{tag}.profile"
    var = dict(mu_S=mu_s, beta=beta, c=c, pw_v=v0, pw_layer=layer, pw_bin=slice_width,
               pw_every=every, pw_steps=steps, pw_base=base, pw_file=prof)
    var.update(extra or {})
    th = _named(concat_thermo(_restart_deck(spec, Path(iso_restart), "pwave", var, nprocs, tag)))
    text = (spec.parent / f"log.{tag}").read_text().splitlines()
    kick = int([ln.split() for ln in text if ln.startswith("TRIAXIAL kick")][-1][3])
    end = [ln.split() for ln in text if ln.startswith("TRIAXIAL pwave")][-1]
    zlo, zhi = (float(end[end.index(k) + 1]) for k in ("wall_zlo", "wall_zhi"))
    st, z, vals = read_chunk_profile(spec.parent / prof)
    vz = vals[:, :, 0] / np.where(vals[:, :, 1] > 0, vals[:, :, 1], np.inf)
    dt = float(var.get("dt", DT_PAPER))
    t = (st - kick) * dt
    res = pwave_speed(t, z, vz, z_from=zhi - layer - slice_width, z_to=zlo + 2 * slice_width,
                      baseline=st <= kick, sign=-1.0)
    # the bottom wall: the first rise of its stress above the noise before the kick
    tw = (th["step"] - kick) * dt
    t_bottom = float(front_arrivals(tw, th["s_zlo"], tw <= 0, sign=1.0)[0])
    res.update(t_bottom=t_bottom, speed_bottom=(zhi - layer - zlo) / t_bottom,
               rho_bulk=float(th["packing"][0]) * RHO_P, height=zhi - zlo, t=t, z_slices=z,
               vz=vz, kicked=kick)
    return res


STRAIN_PER_SAMPLE = 3.6e-5   # axial strain between thermo samples (100 steps at 0.1/s)
RAMP = 2000                  # platen start-up of in.triaxial (steps), its default
SLIP_DEFAULT = "reset"       # pair_style rubble's sliding rule by default (in.triaxial's slip)


def dense_steps(rate: float, dt: float = DT_PAPER, ramp: int = RAMP,
                strain: float = DENSE_STRAIN) -> int:
    """Steps from the start of shear until the axial strain reaches ``strain``: the platen
    ramp (over which the platens cover half the strain of full speed) and the rest at ``rate``.
    12,000 steps at 0.05/s, 6,600 at the presets' 0.1/s."""
    per_step = rate * dt
    return int(ramp + math.ceil(max(0.0, strain - 0.5 * ramp * per_step) / per_step))


def thermo_interval(rate: float, dt: float = DT_PAPER) -> int:
    """Thermo interval (steps) that samples the shear stage every STRAIN_PER_SAMPLE of strain.

    At least 10 steps; 100 at the sweeps' 0.1/s, 20 at 0.5/s, 2e4 at 3%/min (5e-4/s).
    """
    return max(10, int(round(STRAIN_PER_SAMPLE / (rate * dt))))


def inertial_number(rate: float, sigma3: float, d: float = 0.024, rho: float = RHO_P) -> float:
    """I = strain_rate d sqrt(rho / p) (docs/model.md eq. (16)); d defaults to the mean diameter."""
    return rate * d * math.sqrt(rho / sigma3)


def strength(specimen: str | Path, mu_s: float, beta: float, c: float = 0.0,
             pressures: Sequence[float] = PRESSURES, initial: bool = True, **kw):
    """Three confining pressures -> failure points -> Drucker-Prager fit.

    Returns ``(fit, runs)`` with ``fit`` a :class:`DruckerPragerFit` and ``runs`` the
    :class:`TriaxialRun` per pressure; with ``initial`` each run's ``initial`` holds E and nu by
    the study's definition (:func:`initial_moduli`, from the run's consolidated state).
    """
    from ..analysis.strength import DruckerPragerFit

    runs = [run_test(specimen, mu_s, beta, c, sigma3=s, **kw) for s in pressures]
    if initial:
        spec = Path(specimen).resolve()
        for r in runs:
            tag = r.params["out"]
            r.initial = initial_moduli(spec, spec.parent / f"{tag}.iso.restart", mu_s, beta, c,
                                       float(r.params["sigma_3"]), nprocs=kw.get("nprocs", 1),
                                       tag=f"{tag}_initial", extra=kw.get("extra"))
    i1 = [r.test.failure_invariants[0] for r in runs]
    sj = [r.test.failure_invariants[1] for r in runs]
    return DruckerPragerFit(0.90).compute(i1, sj), runs


def format_row(mu_s, beta, c, fit, runs) -> str:
    """The table row: parameters, E and nu per pressure, phi and C with both 90% intervals.

    ``t90[...]`` is the Student-t interval (n - 2 degrees of freedom), ``z90[...]`` the one with
    the normal quantile 1.645 (see rubble.analysis.strength).
    """
    parts = [f"mu_S={mu_s:g} beta={beta:g} c={c / 1e3:g}kPa"]
    for r in runs:
        el = (f"E={r.initial['E'] / 1e6:.1f}MPa nu={r.initial['nu']:.3f} (initial, "
              f"{r.initial['rate']:g}/s) E30={r.test.E / 1e6:.1f}MPa" if r.initial else
              f"E={r.test.E / 1e6:.1f}MPa nu={r.test.nu:.3f}")
        parts.append(f"[s3={float(r.params['sigma_3']) / 1e3:g}kPa {el} "
                     f"q_pk={r.test.peak['q'] / 1e3:.1f}kPa]")
    parts.append(fit.format_intervals())
    return " ".join(parts)
