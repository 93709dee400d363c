"""Rubble-pile bodies for the spin-up study (Zhang et al. 2018: the spin-up
bodies), prepared in two stages.

1. A cloud: radii from a power law dN/dr ~ r^-3 between r_min and r_max = 3 r_min, placed at random
   without overlap in a sphere (random sequential addition, largest first), which collapses under
   its own gravity (`inputs/spinup/in.prepare`: frictionless, cohesionless, highly inelastic
   contacts, eps_n = 0.1, no rolling or twisting resistance; real G, since a collapse with scaled G
   needs a proportionally stiffer spring and gains no steps). Then the collapsed ball is quenched
   (velocities zeroed a few times) to take out the last rattling.
2. An oblate ellipsoid (semi-axes a, a, c with c/a ~ 0.9) is carved from the interior of the ball
   about its centre of mass: a particle is kept when its whole sphere lies inside. The body is
   then rotated so that its principal axis of maximum inertia is z (and of minimum inertia x).

Particle density follows the target bulk density: rho_p = rho_B / eta_B, with eta_B the radical-
Voronoi packing efficiency of the interior (:mod:`rubble.analysis.packing`, docs/model.md
eq. (19)). Everything is deterministic for a given seed. The result is a LAMMPS data file plus a
``params.in`` of deck variables (eta_B, r_min, a, ..., and the k_N and collision-time rules of
:mod:`rubble.physics`) and a ``report.json`` with eta_B, CN and fabric anisotropy.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Dict, Optional, Tuple

import numpy as np
from scipy.spatial import cKDTree

from .io import read_data, write_data
from .physics import KN_OVERLAP, G, collision_time, contact_stiffness, lammps_rules

__all__ = ["BodyPreset", "PRESETS", "powerlaw_radii", "SphereGrid", "random_cloud", "write_data",
           "read_data", "contact_pairs", "principal_rotation", "carve_ellipsoid", "body_report",
           "contact_stiffness", "collision_time", "prepare", "measure_stiffness", "settled_overlap",
           "morton_order",
           "lattice_ball",
           "write_params", "volume_report", "density_report",
           "params_current", "G"]


@dataclass(frozen=True)
class BodyPreset:
    """One body resolution.

    Attributes
    ----------
    name : str
    r_min : float
        Smallest particle radius (m); r_max = 3 r_min.
    a : float
        Largest semi-axis of the carved ellipsoid (m); the body is 2 a across.
    c_over_a : float
        a_3 / a_1 of the carved ellipsoid (a_2 = a_1).
    rho_p_prep : float
        Particle density used during the collapse (kg/m^3; only the geometry is kept).
    prep_segment : int
        > 0: the collapse and the settling hold run in pieces of this many steps, each ending
        in a restart file, so that a preparation killed part-way continues from its last piece
        when it is run again (:func:`rubble.drivers.spinup.run_segments`); 0: one run each.
    collapse_gravity : (mode, theta, tol)
        fix gravity/tree's mode, opening angle and error-controlled refresh during the collapse
        (``in.prepare``; the default: the tree at 0.6 with a fresh field every step).
    """

    name: str
    r_min: float
    a: float = 500.0
    c_over_a: float = 0.9
    rho_p_prep: float = 3300.0
    prep_segment: int = 0
    collapse_gravity: Tuple[str, float, float] = ("tree", 0.6, 0.0)

    @property
    def r_max(self) -> float:
        return 3.0 * self.r_min


PRESETS: Dict[str, BodyPreset] = {
    # the paper's body: ~18,000 particles of 10-30 m, ~1 km across, a3/a1 ~ 0.9. The count, the
    # radii and the packing fix the volume: the carved body holds N = eta_B V / <4/3 pi r^3>, and
    # with the packing this collapse gives (eta_B ~ 0.60, spheres wholly inside) a = 500 m kept
    # 15,152 particles (seed 1), so a = 500 (18,000 / 15,152)^(1/3) = 530 m (1.06 km across).
    # (39 min on 2 ranks: prepared in pieces of 10,000 steps, resumable)
    "paper": BodyPreset("paper", r_min=10.0, a=530.0, prep_segment=10_000),
    # the study's higher resolution (its footnote 12: ~60,700 particles): the same body, the
    # radii scaled by (18,274 / 60,700)^(1/3) = 0.670 from the paper preset's, so that the count
    # scales as (a / r)^3 with the packing of the same collapse
    # (a collapse of 79,447 particles over 56,121 steps, in pieces of 5,000 steps: at least
    # 4.9 h on one rank with the default field, ~1.4 h with the fmm at theta 0.8 and the
    # error-controlled refresh at 1e-3, which is this preset's collapse field. The collapse
    # only makes a random packing: count, eta_B, CN and alpha_1 of the low bodies it made agree
    # with the default's within two seeds' spread; their settled overlap, an extreme that only
    # sets k_N, was at the top of the default's spread or above it, which errs on the stiff
    # side. docs/spinup.md section 1)
    "high": BodyPreset("high", r_min=6.7, a=530.0, prep_segment=5_000,
                       collapse_gravity=("fmm", 0.8, 1e-3)),
    # lower resolution of the same body (~5,000 particles; the study's ~5,400)
    "low": BodyPreset("low", r_min=15.0, a=530.0),
    # the demo body (~800 particles), same size and shape
    "demo": BodyPreset("demo", r_min=26.0),
    # tests: a few hundred particles
    "tiny": BodyPreset("tiny", r_min=40.0),
}


def powerlaw_radii(n: int, r_min: float, r_max: float, index: float = -3.0,
                   rng: Optional[np.random.Generator] = None) -> np.ndarray:
    """``n`` radii with dN/dr ~ r^index on [r_min, r_max] (inverse-CDF sampling), descending."""
    rng = np.random.default_rng(0) if rng is None else rng
    u = rng.random(n)
    k = index + 1.0
    if abs(k) < 1e-12:
        r = r_min * (r_max / r_min) ** u
    else:
        r = (r_min ** k + u * (r_max ** k - r_min ** k)) ** (1.0 / k)
    return np.sort(r)[::-1]


class SphereGrid:
    """Spheres placed so far, binned in cubic cells of edge ``h`` >= the largest diameter, so
    that a new sphere can only overlap spheres in the 27 cells around its centre."""

    def __init__(self, h: float):
        self.h = h
        self.cells: Dict[Tuple[int, int, int], list] = {}

    def _cell(self, p: np.ndarray) -> Tuple[int, int, int]:
        return tuple(np.floor(p / self.h).astype(int))

    def free(self, p: np.ndarray, radius: float) -> bool:
        """True when a sphere of ``radius`` at ``p`` overlaps none of the placed spheres."""
        c = self._cell(p)
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                for dz in (-1, 0, 1):
                    for q, rq in self.cells.get((c[0] + dx, c[1] + dy, c[2] + dz), ()):
                        d = p - q
                        if d @ d < (radius + rq) ** 2:
                            return False
        return True

    def add(self, p: np.ndarray, radius: float) -> None:
        self.cells.setdefault(self._cell(p), []).append((p, radius))


def random_cloud(radii: np.ndarray, packing: float = 0.25,
                 rng: Optional[np.random.Generator] = None, max_tries: int = 20000,
                 radius: Optional[float] = None, drop: bool = False, sample: str = "unit"
                 ) -> Tuple[np.ndarray, np.ndarray, float]:
    """Place spheres at random without overlap inside a ball (random sequential addition,
    largest first): the one cloud builder of the package (bodies and triaxial specimens).

    Parameters
    ----------
    radii : ndarray
        Radii (placed largest first).
    packing : float
        Solid fraction of the cloud; sets the cloud radius unless ``radius`` is given.
    rng : numpy Generator, optional
    max_tries : int
        Attempts per sphere.
    radius : float, optional
        Cloud radius (m).
    drop : bool
        A sphere that finds no place in ``max_tries`` attempts is left out (True), or the
        placement fails with RuntimeError (False).
    sample : {"unit", "box"}
        How a trial centre is drawn: in [-1, 1]^3 scaled by R - r ("unit", the bodies) or in
        [-(R - r), R - r]^3 directly ("box", the triaxial specimens). Both are uniform; they
        differ in rounding only, and each keeps its callers' clouds the same to the bit for the
        same seed.

    Returns
    -------
    positions : ndarray, shape (M, 3)
    radii : ndarray, shape (M,)
        Radii of the placed spheres, in placement order.
    R : float
        Cloud radius (m).
    """
    rng = np.random.default_rng(0) if rng is None else rng
    r = np.sort(np.asarray(radii, dtype=float))[::-1]
    R = (np.sum(r ** 3) / packing) ** (1.0 / 3.0) if radius is None else float(radius)
    grid = SphereGrid(2.0 * r.max())
    pos, keep = [], []
    for i, ri in enumerate(r):
        lim = R - ri
        lim2 = lim ** 2 if sample == "unit" else lim * lim
        for _ in range(max_tries):
            p = rng.uniform(-1.0, 1.0, 3) * lim if sample == "unit" else rng.uniform(-lim, lim, 3)
            if p @ p > lim2:
                continue
            if grid.free(p, ri):
                grid.add(p, ri)
                pos.append(p)
                keep.append(i)
                break
        else:
            if not drop:
                raise RuntimeError(f"could not place particle {i} of {len(r)} in the cloud "
                                   f"(packing {packing} too high)")
    return np.array(pos).reshape(-1, 3), r[keep], R


def contact_pairs(x: np.ndarray, r: np.ndarray, tol: float = 0.0) -> np.ndarray:
    """Pairs (i < j) with |x_i - x_j| < (r_i + r_j)(1 + tol), shape (m, 2)."""
    tree = cKDTree(x)
    cand = tree.query_pairs(2.0 * r.max() * (1.0 + tol), output_type="ndarray")
    if len(cand) == 0:
        return cand.reshape(0, 2)
    d = np.linalg.norm(x[cand[:, 0]] - x[cand[:, 1]], axis=1)
    return cand[d < (r[cand[:, 0]] + r[cand[:, 1]]) * (1.0 + tol)]


def principal_rotation(x: np.ndarray, m: np.ndarray, r: Optional[np.ndarray] = None
                       ) -> Tuple[np.ndarray, np.ndarray]:
    """Rotation R (rows = new axes) that puts the axis of maximum inertia on z, minimum on x.

    Returns ``(R, com)``; new positions are ``(x - com) @ R.T``.
    """
    com = np.average(x, axis=0, weights=m)
    d = x - com
    I = np.eye(3) * np.sum(m * np.sum(d * d, axis=1)) - (d * m[:, None]).T @ d
    if r is not None:
        I += np.eye(3) * np.sum(0.4 * m * r * r)
    w, v = np.linalg.eigh(I)                  # ascending: min inertia first
    R = v.T.copy()
    if np.linalg.det(R) < 0:
        R[1] *= -1.0
    return R, com


def carve_ellipsoid(x: np.ndarray, r: np.ndarray, a: float, b: float, c: float,
                    centre: Optional[np.ndarray] = None) -> np.ndarray:
    """Mask of spheres lying wholly inside the ellipsoid (semi-axes a, b, c along x, y, z).

    The test is on the centre against the ellipsoid shrunk by the particle radius along each
    axis, which is exact on the axes and conservative elsewhere.
    """
    centre = np.zeros(3) if centre is None else centre
    d = x - centre
    q = ((d[:, 0] / (a - r)) ** 2 + (d[:, 1] / (b - r)) ** 2 + (d[:, 2] / (c - r)) ** 2)
    return q <= 1.0


def shape_extents(x: np.ndarray, r: np.ndarray, m: np.ndarray) -> np.ndarray:
    """a_1 >= a_2 >= a_3: extensions along the principal axes, radii included (docs/model.md
    eq. (15))."""
    R, com = principal_rotation(x, m, r)
    p = (x - com) @ R.T
    ext = (p + r[:, None]).max(axis=0) - (p - r[:, None]).min(axis=0)
    return np.sort(ext)[::-1]


def body_report(x: np.ndarray, r: np.ndarray, m: np.ndarray, tol: float = 1e-9,
                voronoi: bool = True) -> dict:
    """eta_B (radical Voronoi, interior rule of :mod:`rubble.analysis.packing`), CN, fabric.

    Contacts are geometric overlaps (centre distance below the sum of radii times 1 + tol).
    """
    from .analysis.contacts import fabric_anisotropy, fabric_tensor

    pairs = contact_pairs(x, r, tol)
    counts = np.bincount(pairs.ravel(), minlength=len(r)) if len(pairs) else np.zeros(len(r))
    keep = counts >= 2
    cn = float(counts[keep].mean()) if keep.any() else 0.0
    if len(pairs):
        nrm = x[pairs[:, 1]] - x[pairs[:, 0]]
        aniso = fabric_anisotropy(fabric_tensor(nrm))
    else:
        aniso = float("nan")
    ext = shape_extents(x, r, m)
    out = dict(n=int(len(r)), cn=cn, n_contacts=int(len(pairs)), n_rattlers=int((~keep).sum()),
               fabric_anisotropy=aniso, a1=float(ext[0]), a2=float(ext[1]), a3=float(ext[2]),
               alpha1=float(ext[2] / ext[0]), alpha2=float(ext[1] / ext[0]),
               r_min=float(r.min()), r_max=float(r.max()))
    if voronoi:
        from .analysis.packing import PackingEfficiency

        pe = PackingEfficiency().compute(x, r)
        out.update(eta_B=pe.eta, eta_B_std=pe.eta_std, n_interior=pe.n_interior)
    return out


def _sphere_directions(n: int = 200) -> np.ndarray:
    """``n`` nearly uniform unit vectors (a Fibonacci lattice on the sphere)."""
    k = np.arange(n) + 0.5
    z = 1.0 - 2.0 * k / n
    phi = math.pi * (1.0 + math.sqrt(5.0)) * k
    s = np.sqrt(1.0 - z * z)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def volume_report(x: np.ndarray, r: np.ndarray, m: np.ndarray) -> dict:
    """The volumes a body's bulk density can be taken over, and its solid fractions.

    ``volume_hull``: the convex hull of the particles' surfaces (each sphere sampled at 200
    points of a Fibonacci lattice, so the hull is a polytope inscribed in the true one; for the
    paper body the shortfall is ~1e-4 of the volume). ``volume_ellipsoid``: the ellipsoid whose
    axes are the body's principal extensions a_1, a_2, a_3 (docs/model.md eq. (15)), pi a_1 a_2
    a_3 / 6, the shape the continuum theory takes. ``solid_fraction_hull`` and
    ``solid_fraction_ellipsoid``: the spheres' volume over each; the true bulk density is the
    particle density times one of them.
    """
    from scipy.spatial import ConvexHull

    pts = (x[:, None, :] + r[:, None, None] * _sphere_directions()[None, :, :]).reshape(-1, 3)
    hull = ConvexHull(pts)
    ext = shape_extents(x, r, m)
    solid = float((4.0 / 3.0 * math.pi * r ** 3).sum())
    v_ell = math.pi / 6.0 * float(ext[0] * ext[1] * ext[2])
    return dict(volume_solid=solid, volume_hull=float(hull.volume), volume_ellipsoid=v_ell,
                solid_fraction_hull=solid / float(hull.volume),
                solid_fraction_ellipsoid=solid / v_ell)


DENSITY_KEYS = ("volume_hull", "volume_ellipsoid", "solid_fraction_hull",
                "solid_fraction_ellipsoid", "eta_B_standard")


def density_report(bdir: os.PathLike | str) -> dict:
    """The body's report with the items that turn a particle density into a bulk density:
    :func:`volume_report` and eta_B by the standard Voronoi tessellation (``eta_B_standard``,
    beside the radical ``eta_B``), computed from ``body.data`` once and kept in ``report.json``."""
    bdir = Path(bdir)
    rep = json.loads((bdir / "report.json").read_text())
    if all(k in rep for k in DENSITY_KEYS):
        return rep
    from .analysis.packing import PackingEfficiency

    d = read_data(bdir / "body.data")
    x, r = d["x"], d["radius"]
    m = r ** 3          # the geometry's mass weights (uniform density)
    rep.update(volume_report(x, r, m))
    rep["eta_B_standard"] = PackingEfficiency(radical=False).compute(x, r).eta
    tmp = bdir / ".report.json.tmp"
    tmp.write_text(json.dumps(rep, indent=2))
    os.replace(tmp, bdir / "report.json")
    return rep


def lattice_ball(radius: float, r: float, overlap: float = 0.0, c_over_a: float = 1.0
                 ) -> np.ndarray:
    """Centres of an fcc lattice of spheres of radius ``r`` inside an ellipsoid (a, a, c).

    Neighbours overlap by ``overlap`` (m); used for stiff test bodies.
    """
    d = 2.0 * r - overlap                       # nearest-neighbour distance
    L = d * math.sqrt(2.0)                      # cubic cell
    n = int(math.ceil(radius / L)) + 1
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    g = np.arange(-n, n + 1)
    cells = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    pts = (cells[:, None, :] + base[None, :, :]).reshape(-1, 3) * L
    c = radius * c_over_a
    q = (pts[:, 0] ** 2 + pts[:, 1] ** 2) / (radius - r) ** 2 + pts[:, 2] ** 2 / (c - r) ** 2
    return pts[q <= 1.0 + 1e-12]


# --------------------------------------------------------------------------------- the procedure

def _collapse_gravity_variables(p: BodyPreset) -> dict:
    """in.prepare's gravity variables for a preset: none for the default (the deck's own)."""
    if p.collapse_gravity == BodyPreset.collapse_gravity:
        return {}
    mode, theta, tol = p.collapse_gravity
    return dict(grav_mode=mode, theta=theta, grav_tol=tol)


def collapse_plan(p: BodyPreset, seed: int = 1, packing: float = 0.25) -> dict:
    """Stage 1 of :func:`prepare` before it runs: the cloud (``x``, ``radii``: radii from the
    power law, placed at random at solid fraction ``packing``; ``n_cloud`` particles, enough
    that the ellipsoid fits inside the collapsed ball with a margin) and the collapse's contact
    model and length: ``kn`` for ~1% overlap at rest (impacts overlap more, briefly), ``dt`` =
    tau / 30, the free-fall time ``t_ff`` of the cloud, ``nsteps`` for 2.5 t_ff and
    ``nquench`` for each of the three quenches of 0.3 t_ff."""
    rng = np.random.default_rng(seed)
    eta_guess = 0.58
    R_ball = p.a + 2.0 * p.r_max
    mean_r3 = _powerlaw_moment(p.r_min, p.r_max, 3)
    n_cloud = int(math.ceil(eta_guess * R_ball ** 3 / mean_r3))
    radii = powerlaw_radii(n_cloud, p.r_min, p.r_max, rng=rng)
    x, radii, _R_cloud = random_cloud(radii, packing, rng)
    kn = contact_stiffness(p.rho_p_prep * eta_guess, R_ball, p.r_min)
    dt = collision_time(kn, p.r_min, p.rho_p_prep, eps_n=0.1) / 30.0
    t_ff = math.sqrt(3.0 * math.pi / (32.0 * G * p.rho_p_prep * packing))
    return dict(x=x, radii=radii, n_cloud=n_cloud, kn=kn, dt=dt, t_ff=t_ff,
                nsteps=int(math.ceil(2.5 * t_ff / dt)), nquench=int(math.ceil(0.3 * t_ff / dt)))


def prepare(preset: str | BodyPreset = "demo", outdir: os.PathLike | str = "bodies",
            seed: int = 1, nprocs: int = 1, packing: float = 0.25, log=print,
            keep_files: bool = False, measure: bool = True) -> dict:
    """Run both stages for a preset and write ``body.data``, ``params.in``, ``report.json``.

    Parameters
    ----------
    preset : str or BodyPreset
        One of :data:`PRESETS` or a custom preset.
    outdir : path
        Directory for the body (created); files go to ``outdir/<name>/``.
    seed : int
        Seed of the radii and positions: the same seed gives the same body.
    nprocs : int
        MPI ranks for the collapse.
    packing : float
        Solid fraction of the initial cloud.
    measure : bool
        Measure the settled overlap and the k_N factor (:func:`measure_stiffness`); False
        leaves kn_factor unset (1 in params.in), for uses that need the geometry only.

    Returns
    -------
    dict
        The report (also in ``report.json``).
    """
    from .drivers.spinup import run_segments
    from .io import read_dump
    from .runtime import deck_path

    p = PRESETS[preset] if isinstance(preset, str) else preset
    out = Path(outdir) / p.name
    out.mkdir(parents=True, exist_ok=True)
    # killed after the carving (in the settling hold, or before its first piece ended): the
    # body is kept, the hold goes on from its last piece (or starts)
    if measure and (out / "body.data").is_file() and (out / "report.json").is_file():
        rep = json.loads((out / "report.json").read_text())
        field = rep.get("collapse_gravity", list(BodyPreset.collapse_gravity))
        if "kn_factor" not in rep and (rep.get("preset"), rep.get("seed"),
                                       rep.get("prep_segment", 0), tuple(field)) == (
                p.name, seed, p.prep_segment, tuple(p.collapse_gravity)):
            return measure_stiffness(out, nprocs=nprocs, log=log, keep_files=keep_files)
    # stage 1: the cloud and the collapse's contact model and steps
    plan = collapse_plan(p, seed, packing)
    log(f"[prepare {p.name}] stage 1: {plan['n_cloud']} particles, radii {p.r_min:g}-"
        f"{p.r_max:g} m, random cloud at solid fraction {packing}")
    write_data(out / "cloud.data", plan["x"], plan["radii"], p.rho_p_prep, pad=2 * p.r_max,
               title=f"USER-RUBBLE cloud, preset {p.name}, seed {seed}")
    n_cloud, kn, dt = plan["n_cloud"], plan["kn"], plan["dt"]
    nsteps, nquench = plan["nsteps"], plan["nquench"]
    log(f"[prepare {p.name}] collapse: free-fall time {plan['t_ff']:.0f} s, k_N {kn:.3g} N/m, "
        f"dt {dt:.3g} s, {nsteps} + 3 x {nquench} steps on {nprocs} rank(s)")
    # in pieces of prep_segment steps (one piece for 0): run again after a kill, the collapse
    # continues from the last restart file of out/collapse and computes the same steps
    # (paths relative to out/collapse, where the deck runs: a parked folder resumes anywhere)
    run_segments(out / "collapse",
                 dict(cloud="../cloud.data", kn=kn, dt=dt, nsteps=nsteps, nquench=nquench,
                      skin=0.5 * p.r_min, out="../collapsed.dump", seed=seed,
                      **_collapse_gravity_variables(p)),
                 nprocs=nprocs, segment=p.prep_segment, log=log,
                 deck=deck_path("spinup", "in.prepare"), prefix="prepare", stale="restart")
    fr = read_dump(out / "collapsed.dump")[-1]
    xc = fr.columns_of("x", "y", "z")
    rc = np.asarray(fr["radius"])
    mc = np.asarray(fr["mass"])

    # stage 2: carve the ellipsoid about the ball's centre of mass and align principal axes
    com = np.average(xc, axis=0, weights=mc)
    keep = carve_ellipsoid(xc, rc, p.a, p.a, p.a * p.c_over_a, com)
    xb, rb, mb = xc[keep], rc[keep], mc[keep]
    Rot, cb = principal_rotation(xb, mb, rb)
    xb = (xb - cb) @ Rot.T
    # atom ids in space-filling-curve order: neighbours in space are neighbours in memory, so
    # the contact loop reads its partners from cache (the random order of the cloud made the
    # pair 1.35x slower on the paper body; LAMMPS sorts atoms only when it rebuilds neighbour
    # lists, which a settled body rarely does)
    o = morton_order(xb)
    xb, rb, mb = xb[o], rb[o], mb[o]
    rep = body_report(xb, rb, mb)
    rep.update(preset=p.name, seed=seed, n_cloud=n_cloud, semi_axis_a=p.a,
               c_over_a=p.c_over_a, kn_collapse=kn, dt_collapse=dt)
    if p.collapse_gravity != BodyPreset.collapse_gravity:
        rep["collapse_gravity"] = list(p.collapse_gravity)
    if p.prep_segment:
        rep["prep_segment"] = p.prep_segment    # the settling hold runs in pieces too
    log(f"[prepare {p.name}] stage 2: {rep['n']} particles carved, eta_B {rep['eta_B']:.3f} "
        f"({rep['n_interior']} interior), CN {rep['cn']:.2f}, fabric anisotropy "
        f"{rep['fabric_anisotropy']:.3f}, alpha1 {rep['alpha1']:.3f}")
    # density is set by the spin-up deck from the bulk density; store the geometry at rho_p = 1
    write_data(out / "body.data", xb, rb, 1.0, pad=2 * p.r_max,
               title=f"USER-RUBBLE body, preset {p.name}, seed {seed} (density set by the deck)")
    write_params(out / "params.in", rep)
    with open(out / "report.json", "w") as fh:
        json.dump(rep, fh, indent=2)
    if not keep_files:
        (out / "cloud.data").unlink(missing_ok=True)
        shutil.rmtree(out / "collapse", ignore_errors=True)
    if not measure:
        return rep
    return measure_stiffness(out, nprocs=nprocs, log=log, keep_files=keep_files)


# the settling hold of measure_stiffness: the grids' middle material and density, at 4 h, for
# 1.6 dynamical times 1/sqrt(G rho_B) (~2,500 s): the carved body rings at about that period,
# and the first ~1,000 s of the hold still carry that transient (on the paper body the largest
# overlap of 650 s of hold was 8% above the settled one)
SETTLE_MATERIAL = dict(mu_S=0.5, beta=0.5, c=0, rho_B=2400, T_start=14400)
SETTLE_TIME = 4000.0


def measure_stiffness(bdir: os.PathLike | str, nprocs: int = 1, log=print,
                      duration: float = SETTLE_TIME, keep_files: bool = False) -> dict:
    """Measure the largest contact overlap of the settled body and set its k_N factor.

    The body is held at T = 4 h in the frame of fix spinup (``inputs/spinup/in.spinup``, mu_S =
    beta = 0.5, c = 0, rho_B = 2,400 kg/m^3) for ``duration`` seconds at the k_N of the rule's
    scale (:func:`rubble.physics.contact_stiffness`), its largest overlap recorded every 500 steps. The
    largest overlap of the frames of the second half (the median over the frames of each
    frame's largest overlap), delta_max / r_min, sets ``kn_factor =
    delta_max / (0.01 r_min)``: the springs are linear and the settled forces do not depend on k_N, so
    ``kn_factor`` times the scale puts the largest overlap of the settled body at 1% of r_min
    (docs/model.md eq. (10)). The forces scale as rho_B^2 like the rule, so the factor holds for
    every bulk density. ``report.json`` and ``params.in`` get ``kn_factor``, ``settled_overlap``
    (delta_max / r_min at the scale) and ``settle_steps``.
    """
    bdir = Path(bdir)
    rep = json.loads((bdir / "report.json").read_text())
    rep.pop("kn_factor", None)
    write_params(bdir / "params.in", rep)    # the scale alone (kn_factor 1)
    rho_b = float(SETTLE_MATERIAL["rho_B"])
    kn = contact_stiffness(rho_b, rep["semi_axis_a"], rep["r_min"])
    log(f"[prepare {rep['preset']}] settling {duration:g} s at 4 h to measure the largest "
        f"overlap (k_N scale {kn:.4g} N/m)")
    if (bdir / "settle" / "segments.json").is_file():
        log(f"[prepare {rep['preset']}] the body is carved; resuming its settling hold")
    delta, steps = settled_overlap(bdir, rho_b, kn=kn, duration=duration, nprocs=nprocs,
                                   keep_files=keep_files, log=log)
    rep.update(kn_factor=delta / KN_OVERLAP, settled_overlap=delta, settle_steps=steps)
    write_params(bdir / "params.in", rep)
    with open(bdir / "report.json", "w") as fh:
        json.dump(rep, fh, indent=2)
    log(f"[prepare {rep['preset']}] settled body: largest overlap {100 * delta:.2f}% of r_min "
        f"at the k_N scale; kn_factor {rep['kn_factor']:.3f} (largest overlap 1% of r_min)")
    return rep


def settled_overlap(bdir: os.PathLike | str, rho_b: float, kn: Optional[float] = None,
                    duration: float = SETTLE_TIME, nprocs: int = 1, workdir: Optional[Path] = None,
                    keep_files: bool = False, log=None) -> Tuple[float, int]:
    """The settling hold of :func:`measure_stiffness`: the body of ``bdir`` held at 4 h (material
    of SETTLE_MATERIAL, bulk density ``rho_b``) for ``duration`` seconds at ``kn`` (None: the rule
    of its params.in), its largest overlap recorded every 500 steps. Returns the largest over the
    frames of the second half (the median over the frames of each frame's largest), over r_min,
    and the number of steps."""
    from .drivers.spinup import read_path, run_segments

    bdir = Path(bdir)
    rep = json.loads((bdir / "report.json").read_text())
    kn_dt = kn if kn is not None else (
        rep.get("kn_factor", 1.0) * contact_stiffness(rho_b, rep["semi_axis_a"], rep["r_min"]))
    dt = collision_time(kn_dt, rep["r_min"], rho_b, eta=rep["eta_B"]) / 30.0
    steps = int(math.ceil(duration / dt))
    work = (Path(workdir) if workdir else bdir / "settle").resolve()
    work.mkdir(parents=True, exist_ok=True)
    # the largest overlap of each 500th step as a thermo column (overlap_thermo), not a dump of
    # every contact (10 MB a frame at paper scale); the paths relative to the run's folder, so
    # that a folder moved with its body (a parked preparation) resumes where it is
    v = dict(SETTLE_MATERIAL, rho_B=rho_b, body=os.path.relpath(bdir / "body.data", work),
             params=os.path.relpath(bdir / "params.in", work), settle=1e12,
             t_max=(steps + 0.5) * dt, t_after=0, chunk=1000, thermo_every=500,
             dump_every=10 ** 9, overlap_thermo=1, restart_every=10 ** 9)
    if kn is not None:
        v["kn"] = kn
    # in pieces of the preparation's prep_segment (one run without): resumed after a kill
    run_segments(work, v, nprocs=nprocs, segment=int(rep.get("prep_segment", 0)),
                 log=log or (lambda msg: None), stale="restart")
    th = read_path(work)
    by_step = dict(zip(th["Step"].astype(int), th["c_cc[2]"]))    # (run ends repeat a step)
    late = [float(o) for st, o in sorted(by_step.items()) if st >= steps // 2 and o > 0.0]
    if not late:
        raise RuntimeError(f"{work}: no contact overlap recorded in the second half of the "
                           "settling hold")
    if not keep_files:
        shutil.rmtree(work, ignore_errors=True)
    # the static network's largest overlap: the median over the frames of each frame's largest,
    # not their maximum, which a rare impact of a loose surface grain sets (on the tiny body with
    # slip reset, two frames of 15 reached 1.25% and 1.50% of r_min where all others held
    # 0.60-0.62%; such impacts are what the pair style's overlap checks watch during a run)
    return float(np.median(late)) / rep["r_min"], steps


def morton_order(x: np.ndarray, bits: int = 10) -> np.ndarray:
    """Indices that put points ``x`` (n x 3) in Morton (Z-curve) order on a 2^bits grid over
    their bounding cube (stable: ties keep their order)."""
    lo = x.min(axis=0)
    span = float((x.max(axis=0) - lo).max()) or 1.0
    top = (1 << bits) - 1
    q = np.minimum(((x - lo) / span * top).astype(np.int64), top)
    code = np.zeros(len(x), dtype=np.int64)
    for b in range(bits):
        for d in range(3):
            code |= ((q[:, d] >> b) & 1) << (3 * b + d)
    return np.argsort(code, kind="stable")


def write_params(path: os.PathLike | str, rep: dict) -> None:
    """The body's ``params.in``: its deck variables and the rules of :mod:`rubble.physics`.

    ``rep`` is the body's report (``report.json``): preset, seed, eta_B, r_min, r_max,
    semi_axis_a, n.
    """
    with open(path, "w") as fh:
        fh.write(f"# body parameters written by rubble.bodies.prepare (preset {rep['preset']}, "
                 f"seed {rep['seed']})\n")
        fh.write(f"variable eta_B index {rep['eta_B']:.6f}\n")
        fh.write(f"variable r_min index {rep['r_min']:.9g}\n")
        fh.write(f"variable r_max index {rep['r_max']:.9g}\n")
        fh.write(f"variable a_body index {rep['semi_axis_a']:.9g}\n")
        fh.write(f"variable n_body index {rep['n']}\n")
        # measured by measure_stiffness (1: the scale of the k_N rule alone, not yet measured)
        fh.write(f"variable kn_factor index {rep.get('kn_factor', 1.0)!r}\n")
        fh.write(lammps_rules())


def params_current(path: os.PathLike | str) -> bool:
    """True when a ``params.in`` carries the rules of this version of :mod:`rubble.physics`."""
    try:
        text = Path(path).read_text()
    except FileNotFoundError:
        return False
    return lammps_rules() in text


def _powerlaw_moment(r_min: float, r_max: float, k: int, index: float = -3.0) -> float:
    """<r^k> of dN/dr ~ r^index on [r_min, r_max]."""
    def integral(e):
        e1 = e + 1.0
        return (math.log(r_max / r_min) if abs(e1) < 1e-12
                else (r_max ** e1 - r_min ** e1) / e1)
    return integral(index + k) / integral(index)


def load_report(outdir: os.PathLike | str, preset: str) -> Optional[dict]:
    """The report of a prepared body, or None when it has not been prepared.

    A folder with ``body.data.gz`` instead of ``body.data`` (a published record) has its body
    decompressed in place first.

    A ``params.in`` without the rules of this version of :mod:`rubble.physics` (written by an
    older rubble) is rewritten from the report; the body itself is unchanged.
    """
    d = Path(outdir) / preset
    f = d / "report.json"
    packed = d / "body.data.gz"
    if f.is_file() and not (d / "body.data").is_file() and packed.is_file():
        # a published record (rubble sweep publish) carries its body compressed
        from .io import gunzip_file

        gunzip_file(packed, d / "body.data")
    if not f.is_file() or not (d / "body.data").is_file():
        return None
    rep = json.loads(f.read_text())
    if not params_current(d / "params.in"):
        write_params(d / "params.in", rep)
    return rep


def preset_dict(name: str) -> dict:
    p = PRESETS[name]
    return dict(asdict(p), r_max=p.r_max)
