#!/usr/bin/env python3
"""A model of a spin-up step's cost on P ranks, built from parts measured on 1 and 2 ranks.

On a prepared body (``--bodies DIR --preset NAME``), held at 4 h in in.spinup's rotating frame
(the deck's defaults: gravity tree theta 0.5 with the error-controlled refresh), the script

1. settles the body for ``--settle`` seconds on 1 rank, then from that state runs ``--steps``
   steps on 1 and on 2 ranks with the defaults, and ``--eval-steps`` steps with the field
   evaluated every step (``grav_every 1 grav_tol 0``), and reads LAMMPS' timing breakdown, its
   ghost-atom counts and fix gravity/tree's own times;
2. runs the settled state for 0 steps on ``--ghost-ranks`` (oversubscribed: counts only, no
   timing) and compares LAMMPS' ghost counts with those of the geometric count below, which is
   what the model uses at other rank counts;
3. splits the step into parts, each with the quantity it scales with:

   - contact work (Pair + Neigh): seconds per owned atom, from 1 rank, and per ghost atom, from
     what 2 ranks spend beyond half of it (newton off: a pair across a cut is computed on both
     sides);
   - ghost exchange (Comm): seconds per ghost atom, from 2 ranks;
   - gravity evaluation: every rank builds the whole tree from the all-gathered particles and
     walks it for its own ones, so one evaluation is b(N) + w(N)/P, with b and w from the
     every-step runs on 1 and 2 ranks (b = 2 e_2 - e_1, w = e_1 - b); it happens once every K
     steps, K measured in the default run;
   - the refresh between evaluations (rigid fit, error estimate, rotation of the stored field)
     and the integrator: seconds per owned atom (Modify minus the evaluations);
   - the all-gather of the particles before each evaluation: 2 (P - 1)/P x 32 N bytes at an
     assumed bandwidth plus log2 P latencies (``--bandwidth``, ``--latency``: a cluster's
     network, not measured here; on one node it is a memory copy);
   - output and the rest (Output + Other): as measured on 1 rank, not divided (rank 0 writes);

   and a step on P ranks costs the slowest rank's share: its owned and ghost atoms from the
   geometric count (LAMMPS' default processor grid over the shrink-wrapped box, the grid that
   minimises the subdomains' surface; ghosts: atoms within the ghost cutoff of a subdomain),
   and beside it the same step with a recursive coordinate bisection (LAMMPS' `balance ... rcb`
   with `comm_style tiled`: every rank owns N/P atoms), a decomposition the decks do not use.
4. projects the step to ``--project-ranks`` for the body itself and, by the same coefficients,
   for bodies of ``--project-n`` particles (a random ellipsoid of the same size at the same
   solid fraction, radii scaled as N^(-1/3); the evaluation scaled as N^1.25, the exponent of
   docs/fix_gravity_tree.md for mode tree at theta 0.5), and says where the replicated part
   of the evaluation (the tree build over all N) becomes half of the step.

This prints figures; nothing is asserted. Two measured rank counts fix the coefficients, so the
model reproduces 1 and 2 ranks by construction (the check is the ghost counts, and the printed
residual of each measured part); beyond 2 ranks it is a model.

    python bench/spinup_scaling.py --bodies bodies --preset low
    python bench/spinup_scaling.py --quick          # tiny body, ~1 minute
"""

from __future__ import annotations

import argparse
import itertools
import math
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from gravity_refresh import HOLD  # noqa: E402
from spinup_cost import breakdown, deck_numbers  # noqa: E402
from rubble import bodies  # noqa: E402
from rubble.drivers import spinup as S  # noqa: E402
from rubble.runtime import run_deck  # noqa: E402

BYTES_PER_PARTICLE = 32        # all-gathered per evaluation: position (3 doubles) and mass


def ghost_stats(log: Path) -> dict:
    """Nlocal and Nghost (ave, max) of the last run in a LAMMPS log."""
    text = log.read_text()
    out = {}
    for key in ("Nlocal", "Nghost"):
        m = re.findall(rf"^{key}:\s+([\d.eE+-]+) ave\s+([\d.eE+-]+) max", text, re.M)
        out[key] = (float(m[-1][0]), float(m[-1][1])) if m else (0.0, 0.0)
    return out


def proc_grid(P: int, box: np.ndarray) -> tuple:
    """px, py, pz with px py pz = P minimising the surface of one subdomain (LAMMPS' default
    for a brick decomposition)."""
    best, grid = math.inf, (P, 1, 1)
    for px in range(1, P + 1):
        if P % px:
            continue
        for py in range(1, P // px + 1):
            if (P // px) % py:
                continue
            pz = P // px // py
            lx, ly, lz = box / np.array([px, py, pz])
            area = lx * ly + ly * lz + lx * lz
            if area < best * (1 - 1e-12):
                best, grid = area, (px, py, pz)
    return grid


def decompose(x: np.ndarray, P: int, cut: float) -> tuple:
    """(owned, ghosts) per subdomain of the brick decomposition of the atoms' bounding box."""
    lo, hi = x.min(axis=0), x.max(axis=0)
    box = hi - lo
    grid = np.array(proc_grid(P, box))
    edges = [np.linspace(lo[d], hi[d], grid[d] + 1) for d in range(3)]
    cell = np.stack([np.clip(np.searchsorted(edges[d], x[:, d], side="right") - 1, 0,
                             grid[d] - 1) for d in range(3)], axis=1)
    boxes = []
    for idx in itertools.product(*(range(g) for g in grid)):
        lo_i = np.array([edges[d][idx[d]] for d in range(3)])
        hi_i = np.array([edges[d][idx[d] + 1] for d in range(3)])
        boxes.append((np.all(cell == idx, axis=1), lo_i, hi_i))
    return _owned_and_ghosts(x, boxes, cut)


def _owned_and_ghosts(x: np.ndarray, boxes, cut: float) -> tuple:
    """(owned, ghosts) per subdomain, each given as (mask of its atoms, lo, hi): its ghosts are
    the other atoms within ``cut`` of its box."""
    owned, ghosts = [], []
    for mine, lo, hi in boxes:
        near = np.all((x >= lo - cut) & (x <= hi + cut), axis=1)
        owned.append(int(mine.sum()))
        ghosts.append(int((near & ~mine).sum()))
    return np.array(owned), np.array(ghosts)


def decompose_rcb(x: np.ndarray, P: int, cut: float) -> tuple:
    """(owned, ghosts) per subdomain of a recursive coordinate bisection (what LAMMPS' `balance
    ... rcb` with `comm_style tiled` does): each cell cut across its longest side where the
    atoms divide in proportion to the ranks on either side."""
    cells = []

    def split(idx, lo, hi, p):
        if p == 1:
            cells.append((idx, lo, hi))
            return
        d = int(np.argmax(hi - lo))
        p1 = p // 2
        at = np.quantile(x[idx, d], p1 / p)
        left = idx[x[idx, d] < at]
        right = idx[x[idx, d] >= at]
        hi1, lo2 = hi.copy(), lo.copy()
        hi1[d] = lo2[d] = at
        split(left, lo, hi1, p1)
        split(right, lo2, hi, p - p1)

    split(np.arange(len(x)), x.min(axis=0), x.max(axis=0), P)
    boxes = []
    for idx, lo, hi in cells:
        mine = np.zeros(len(x), dtype=bool)
        mine[idx] = True
        boxes.append((mine, lo, hi))
    return _owned_and_ghosts(x, boxes, cut)


def ellipsoid_cloud(n: int, a: float, c_over_a: float, seed: int = 1) -> np.ndarray:
    """n points uniform in the ellipsoid (a, a, c_over_a a)."""
    rng = np.random.default_rng(seed)
    pts = []
    while sum(len(p) for p in pts) < n:
        u = rng.uniform(-1, 1, size=(2 * n, 3))
        pts.append(u[np.einsum("ij,ij->i", u, u) <= 1.0])
    return np.concatenate(pts)[:n] * np.array([a, a, c_over_a * a])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny body, short runs")
    ap.add_argument("--preset", default=None, help="body preset (default low; quick: tiny)")
    ap.add_argument("--bodies", default=None, help="directory of prepared bodies")
    ap.add_argument("--settle", type=float, default=2000.0, help="settling time at 4 h (s)")
    ap.add_argument("--steps", type=int, default=3000, help="steps of the default runs")
    ap.add_argument("--eval-steps", type=int, default=60,
                    help="steps of the runs that evaluate the field every step")
    ap.add_argument("--ghost-ranks", type=int, nargs="*", default=[2, 3, 4, 8])
    ap.add_argument("--project-ranks", type=int, nargs="*",
                    default=[1, 2, 4, 8, 16, 32, 64, 128, 256])
    ap.add_argument("--project-n", type=int, nargs="*", default=[18000, 60700])
    ap.add_argument("--bandwidth", type=float, default=5e9, help="bytes/s (assumed network)")
    ap.add_argument("--latency", type=float, default=2e-6, help="s per message (assumed)")
    ap.add_argument("--workdir", default=None)
    ap.add_argument("--reuse-runs", action="store_true",
                    help="use the runs already in --workdir (redo only the model)")
    a = ap.parse_args(argv)
    if a.quick:
        a.settle, a.steps, a.eval_steps = min(a.settle, 1000.0), min(a.steps, 1000), 30
    a.preset = a.preset or ("tiny" if a.quick else "low")
    work = Path(a.workdir or tempfile.mkdtemp(prefix="spinup_scaling_"))
    work.mkdir(parents=True, exist_ok=True)
    bodies_dir = Path(a.bodies) if a.bodies else work / "bodies"
    S.ensure_body(a.preset, bodies_dir, nprocs=1, log=lambda *x: None)
    bdir = bodies_dir / a.preset
    body = bodies.read_data(bdir / "body.data")
    rep = bodies.load_report(bodies_dir, a.preset)
    N = len(body["radius"])
    r_min, r_max = float(body["radius"].min()), float(body["radius"].max())
    common = dict(HOLD, body=str((bdir / "body.data").resolve()),
                  params=str((bdir / "params.in").resolve()), chunk=500, dump_every=10**9,
                  thermo_every=100)
    settle = work / "settle"
    settle.mkdir(exist_ok=True)
    def have(d):
        return a.reuse_runs and (d / "log.lammps").is_file() and \
            "Loop time" in (d / "log.lammps").read_text()

    if not have(settle):
        run_deck(S.deck_path(), dict(common, t_max=a.settle), nprocs=1, cwd=settle,
                 log="log.lammps")
    dt = deck_numbers(settle / "log.lammps")["dt"]
    rst = str((settle / "restart" / "spin.final.rst").resolve())

    def run(n, steps, tag, **extra):
        d = work / f"{tag}_np{n}"
        d.mkdir(exist_ok=True)
        v = dict(common, restart_from=rst, t_max=a.settle + steps * dt * 0.999999, **extra)
        if not have(d):
            run_deck(S.deck_path(), v, nprocs=n, cwd=d, log="log.lammps")
        b = breakdown(d / "log.lammps", all_runs=True)
        b.update(ghost_stats(d / "log.lammps"))
        th = S.read_path(d)
        span = float(th["Step"][-1] - th["Step"][0])
        b["evals"] = float(th["grav_evals"][-1] - th["grav_evals"][0]) / span
        b["grav"] = float(th["grav_time"][-1] - th["grav_time"][0]) / span
        return b

    dflt = {n: run(n, a.steps, "default") for n in (1, 2)}
    every = {n: run(n, a.eval_steps, "every", grav_every=1, grav_tol=0) for n in (1, 2)}

    # the ghost cutoff LAMMPS uses: the largest contact distance plus the skin of in.spinup
    cut = 2 * r_max + 0.3 * r_min
    # the settled state's positions (the end frame the deck dumps whatever dump_every)
    from rubble.io import read_dump

    x = read_dump(settle / "atoms.dump")[-1].columns_of("x", "y", "z")
    print(f"body {bdir}: {N} particles, radii {r_min:.3g}-{r_max:.3g} m, ghost cutoff "
          f"{cut:.3g} m; dt {dt:.4g} s; {a.steps} steps (default refresh), {a.eval_steps} "
          "steps (every step), from a settled state")
    print("\nghost atoms, LAMMPS against the geometric count (max over ranks; 0-step runs, "
          "oversubscribed):\n")
    print("| ranks | grid | LAMMPS Nghost ave / max | geometric ave / max | owned max / ave |")
    print("|---:|---|---:|---:|---:|")
    for n in a.ghost_ranks:
        d = work / f"ghost_np{n}"
        d.mkdir(exist_ok=True)
        if not have(d):
            run_deck(S.deck_path(), dict(common, restart_from=rst, t_max=a.settle), nprocs=n,
                     cwd=d, log="log.lammps")
        g = ghost_stats(d / "log.lammps")
        own, gh = decompose(x, n, cut)
        print(f"| {n} | {'x'.join(map(str, proc_grid(n, np.ptp(x, axis=0))))} | "
              f"{g['Nghost'][0]:.0f} / {g['Nghost'][1]:.0f} | {gh.mean():.0f} / {gh.max()} | "
              f"{own.max() / own.mean():.2f} |")

    # coefficients
    d1 = dflt[1]
    own2, gh2 = decompose(x, 2, cut)
    per_step = {n: {k: v / dflt[n]["steps"] for k, v in dflt[n].items()
                    if k in ("loop", "Pair", "Neigh", "Comm", "Modify", "Output", "Other")}
                for n in (1, 2)}
    c_own = (per_step[1]["Pair"] + per_step[1]["Neigh"]) / N
    c_ghost = max((per_step[2]["Pair"] + per_step[2]["Neigh"] - c_own * own2.max())
                  / max(gh2.max(), 1), 0.0)
    c_comm = per_step[2]["Comm"] / max(gh2.max(), 1)
    e1 = every[1]["grav"]          # fix time per step when it evaluates every step
    e2 = every[2]["grav"]
    b_rep = max(2 * e2 - e1, 0.0)
    w_div = e1 - b_rep
    K = 1.0 / max(d1["evals"], 1e-9)
    reuse1 = max(d1["grav"] - e1 / K, 0.0)       # the fix's time per step between evaluations
    c_mod = (per_step[1]["Modify"] - d1["grav"] + reuse1) / N
    t_out = per_step[1]["Output"] + per_step[1]["Other"]

    def step_cost(n_atoms, P, own, gh, scale_eval=1.0, K_=K):
        contact = c_own * own.max() + c_ghost * gh.max()
        comm = c_comm * gh.max() if P > 1 else 0.0
        ev_rep = scale_eval * b_rep / K_
        ev_div = scale_eval * w_div * own.max() / n_atoms / K_
        gather = ((2 * (P - 1) / P * BYTES_PER_PARTICLE * n_atoms / a.bandwidth
                   + math.log2(P) * a.latency) / K_) if P > 1 else 0.0
        modify = c_mod * own.max()
        parts = dict(contact=contact, comm=comm, tree_build=ev_rep, tree_walk=ev_div,
                     gather=gather, refresh=modify, output=t_out)
        return sum(parts.values()), parts

    print(f"\nmeasured parts (ms per step unless stated): 1 rank {1e3 * per_step[1]['loop']:.3f}, "
          f"2 ranks {1e3 * per_step[2]['loop']:.3f} ({per_step[1]['loop'] / per_step[2]['loop']:.2f}x)")
    print(f"- contact work {1e9 * c_own:.0f} ns per owned atom, {1e9 * c_ghost:.0f} ns per ghost "
          f"atom; ghost exchange {1e9 * c_comm:.0f} ns per ghost atom")
    print(f"- one evaluation: {1e3 * e1:.2f} ms on 1 rank, {1e3 * e2:.2f} ms on 2: replicated "
          f"b = {1e3 * b_rep:.2f} ms, divided w = {1e3 * w_div:.2f} ms; one every K = {K:.0f} "
          "steps")
    print(f"- refresh + integrator {1e9 * c_mod:.0f} ns per owned atom; output and the rest "
          f"{1e3 * t_out:.3f} ms (not divided)")
    print(f"- all-gather: {BYTES_PER_PARTICLE} bytes per particle at {a.bandwidth:.2g} B/s and "
          f"{a.latency:.2g} s per message (assumed)")
    for n in (1, 2):
        own, gh = decompose(x, n, cut)
        t, _ = step_cost(N, n, own, gh)
        print(f"  model at {n} rank(s): {1e3 * t:.3f} ms against {1e3 * per_step[n]['loop']:.3f} "
              "measured")

    scenes = [("this body", N, x, 1.0, cut)]
    a_body = float(rep.get("semi_axis_a", np.ptp(x[:, 0]) / 2))
    c_over_a = float(rep.get("c_over_a", 0.9))
    for n_new in a.project_n:
        s = (N / n_new) ** (1.0 / 3.0)
        scenes.append((f"{n_new:,} particles", n_new, ellipsoid_cloud(n_new, a_body, c_over_a),
                       (n_new / N) ** 1.25, cut * s))
    for name, n_atoms, pts, sc, cu in scenes:
        print(f"\nprojection, {name} (N = {n_atoms:,}; evaluation x {sc:.2f}):\n")
        print("| ranks | grid | owned max / ave | ms / step | speed-up | efficiency | contact "
              "| comm | tree build (replicated) | tree walk | all-gather | refresh | output "
              "| with RCB balance: ms / step, efficiency, tree build |")
        print("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
        t_1 = None
        half = None
        for P in a.project_ranks:
            own, gh = decompose(pts, P, cu)
            t, parts = step_cost(n_atoms, P, own, gh, sc)
            tb, pb = step_cost(n_atoms, P, *decompose_rcb(pts, P, cu), sc)
            t_1 = t if t_1 is None else t_1
            share = {k: 100 * v / t for k, v in parts.items()}
            if half is None and 100 * pb["tree_build"] / tb >= 50:
                half = P
            print(f"| {P} | {'x'.join(map(str, proc_grid(P, np.ptp(pts, axis=0))))} | "
                  f"{own.max() / own.mean():.2f} | {1e3 * t:.3f} | {t_1 / t:.1f} | {100 * t_1 / t / P:.0f}% | "
                  + " | ".join(f"{share[k]:.0f}%" for k in ("contact", "comm", "tree_build",
                                                           "tree_walk", "gather", "refresh",
                                                           "output"))
                  + f" | {1e3 * tb:.3f}, {100 * t_1 / tb / P:.0f}%, "
                    f"{100 * pb['tree_build'] / tb:.0f}% |")
        print(f"\nwith RCB balance, the replicated tree build is half of the step from "
              f"{half if half else 'beyond ' + str(max(a.project_ranks))} ranks on")
    return 0


if __name__ == "__main__":
    sys.exit(main())
