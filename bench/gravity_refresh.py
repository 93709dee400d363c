#!/usr/bin/env python3
"""Error against cost of the error-controlled gravity refresh (fix gravity/tree keyword tol).

A prepared body is held at its start period in the rotating frame of fix spinup (the deck
inputs/spinup/in.spinup, no spin-up): first ``--settle`` seconds with the field recomputed every
step (the body settles into the frame), then, from that state, ``--t-max`` seconds once with
the field recomputed every step (the reference) and once per tolerance. For each run the script
prints, side by side:

- evaluations per 1000 steps and the mean number of particles re-evaluated alone (movers);
- the field error of the steps that reused the field: every ``--check`` steps the applied
  field is compared with a fresh evaluation at the same positions (keyword check; RMS of the
  difference over the RMS field, averaged over the run), against the tree's own error;
- the wall time of the run and the share of the step in fixes (gravity + spin-up) from the
  LAMMPS timing breakdown, and ms per step;
- the state after the run against the reference: RMS and largest position difference in units
  of the smallest radius, and alpha_1.

    python bench/gravity_refresh.py --quick                   # tiny body, ~1 min
    python bench/gravity_refresh.py --preset demo --t-max 20000 -np 2
    python bench/gravity_refresh.py --preset low --t-max 20000 -np 2 --grav-mode fmm

``--body DIR`` uses an already prepared body (``DIR/body.data``, ``DIR/params.in``).
``--cuts`` adds runs at ``--cut-tol`` with other values of the keyword mover_cut (the far
corrections of the movers left out), from a settled state given by ``--restart``:

    python bench/gravity_refresh.py --body bodies/high --restart W/settle/restart/spin.final.rst \
        --settle 3000 --t-max 300 --tols --cuts 0 0.01 0.1 1 --no-reference --check 50
"""

from __future__ import annotations

import argparse
import re
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
from rubble import bodies  # noqa: E402
from rubble.drivers import spinup as S  # noqa: E402
from rubble.io import read_dump  # noqa: E402

HOLD = dict(mu_S=0.5, beta=0.5, c=0, rho_B=2400, settle=1e12, rate=0.1, thermo_every=100,
            restart_every=10**9, t_after=0)


def timing(log: Path):
    """Summed loop time, time in fixes (Modify) and steps over every run of a LAMMPS log."""
    text = log.read_text()
    loop = [(float(a), int(b)) for a, b in
            re.findall(r"Loop time of ([\d.eE+-]+) on \d+ procs for (\d+) steps", text)]
    mod = [float(m) for m in re.findall(r"^Modify\s+\|\s+[\d.eE+-]+\s+\|\s+([\d.eE+-]+)", text,
                                         re.M)]
    pair = [float(m) for m in re.findall(r"^Pair\s+\|\s+[\d.eE+-]+\s+\|\s+([\d.eE+-]+)", text,
                                          re.M)]
    return sum(t for t, _ in loop), sum(mod), sum(pair), sum(n for _, n in loop)


def last_frame(d: Path):
    fr = read_dump(d / "atoms.dump")[-1]
    order = np.argsort(fr["id"])
    return fr.columns_of("x", "y", "z")[order]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny body, short hold")
    ap.add_argument("--preset", default=None, help="body preset (default demo, quick: tiny)")
    ap.add_argument("--body", default=None, help="directory of a prepared body")
    ap.add_argument("--settle", type=float, default=None, help="settling hold before (s)")
    ap.add_argument("--t-max", type=float, default=None, help="measured hold time (s)")
    ap.add_argument("--tols", type=float, nargs="*", default=[1e-5, 3e-5, 1e-4, 3e-4, 1e-3])
    ap.add_argument("--cuts", type=float, nargs="*", default=[],
                    help="also runs at tol --cut-tol with these mover_cut values (in.spinup "
                         "grav_cut; the other runs use the deck's default, 0.1)")
    ap.add_argument("--cut-tol", type=float, default=1e-4)
    ap.add_argument("--restart", default=None,
                    help="start every run from this settled restart file (no settling run)")
    ap.add_argument("--no-reference", action="store_true",
                    help="leave out the every-step run (the first run is the reference)")
    ap.add_argument("--check", type=int, default=100, help="steps between field checks")
    ap.add_argument("--grav-mode", default="tree")
    ap.add_argument("-np", type=int, default=1)
    ap.add_argument("--workdir", default=None)
    a = ap.parse_args(argv)
    preset = a.preset or ("tiny" if a.quick else "demo")
    t_max = a.t_max or (2000.0 if a.quick else 10000.0)
    settle = a.settle if a.settle is not None else (3000.0 if a.quick else 6000.0)
    work = Path(a.workdir or tempfile.mkdtemp(prefix="grav_refresh_"))
    work.mkdir(parents=True, exist_ok=True)
    if a.body:
        bdir = Path(a.body)
    else:
        S.ensure_body(preset, work / "bodies", nprocs=a.np, log=lambda *x: None)
        bdir = work / "bodies" / preset
    r_min = bodies.read_data(bdir / "body.data")["radius"].min()
    print(f"body {bdir} ({preset}), settle {settle:g} s, then hold {t_max:g} s at 4 h, mode "
          f"{a.grav_mode}, {a.np} rank(s), check every {a.check} steps")
    from rubble.runtime import run_deck

    common = dict(HOLD, body=str((bdir / "body.data").resolve()),
                  params=str((bdir / "params.in").resolve()), grav_mode=a.grav_mode,
                  chunk=1000, dump_every=1000)
    if a.restart:
        rst = Path(a.restart)
    else:
        start = work / "settle"
        start.mkdir(exist_ok=True)
        run_deck(S.deck_path(), dict(common, t_max=settle), nprocs=a.np, cwd=start,
                 log="log.lammps")
        rst = start / "restart" / "spin.final.rst"

    rows = []
    ref = None
    runs = ([] if a.no_reference else [(0.0, None)]) + [(t, None) for t in a.tols] + \
        [(a.cut_tol, c) for c in a.cuts]
    for tol, cut in runs:
        name = "every_step" if tol == 0 else f"tol_{tol:g}" + (
            "" if cut is None else f"_cut_{cut:g}")
        d = work / name
        d.mkdir(exist_ok=True)
        # the runs end at the hold's end: settle + t_max of the time kept in the restart file
        v = dict(common, restart_from=str(rst.resolve()), t_max=settle + t_max, grav_tol=tol,
                 grav_check=a.check if tol else 0)
        if cut is not None:
            v["grav_cut"] = cut
        t0 = time.time()
        run_deck(S.deck_path(), v, nprocs=a.np, cwd=d, log="log.lammps")
        wall = time.time() - t0
        loop, modify, pair, steps = timing(d / "log.lammps")
        th = S.read_path(d)
        x = last_frame(d)  # the deck dumps every chunk: the runs end on the same step
        row = dict(tol=tol, cut=cut, steps=steps, evals=float(th["grav_evals"][-1] - th["grav_evals"][0]), wall=wall,
                   loop=loop, modify=modify, pair=pair,
                   movers=float(np.mean(th["grav_movers"])),
                   err=float(np.mean(th["grav_err"][th["grav_err"] > 0]))
                   if tol and (th["grav_err"] > 0).any() else 0.0,
                   alpha1=float(th["alpha1"][-1]))
        if ref is None:
            ref = x
            row.update(dx_rms=0.0, dx_max=0.0)
        else:
            dx = np.linalg.norm(x - ref, axis=1) / r_min
            row.update(dx_rms=float(np.sqrt(np.mean(dx ** 2))), dx_max=float(dx.max()))
        rows.append(row)
        print(f"  {name}: {steps} steps, {row['evals']:.0f} evaluations, {wall:.1f} s")

    base = rows[0]
    print("\n| tol | mover_cut | evaluations / 1000 steps | movers | field error (RMS) | ms / step "
          "| fixes share | speed-up | RMS / max position diff (r_min) | alpha_1 |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        ms = 1e3 * r["loop"] / r["steps"]
        cut = "0.1 (default)" if r["cut"] is None and r["tol"] else (
            "" if r["cut"] is None else f"{r['cut']:g}")
        print(f"| {r['tol']:g} | {cut} | {1e3 * r['evals'] / r['steps']:.1f} | {r['movers']:.1f} "
              f"| {r['err']:.2e} | {ms:.2f} | {100 * r['modify'] / r['loop']:.0f}% "
              f"| {base['loop'] / base['steps'] / (r['loop'] / r['steps']):.2f}x "
              f"| {r['dx_rms']:.2e} / {r['dx_max']:.2e} | {r['alpha1']:.5f} |")
    print(f"\n(reference, the first row: {1e3 * base['loop'] / base['steps']:.2f} ms/step, pair "
          f"{1e3 * base['pair'] / base['steps']:.2f} ms/step; work files in {work})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
