"""Spin-up study driver: prepare bodies, run the spin-up deck, find T_c by creep holds.

Subcommands (``rubble spinup --help``)::

    rubble spinup prepare --preset demo --bodies bodies -np 2
    rubble spinup run --preset demo --outdir runs/demo -v rate 0.2 -v c 0 -np 2
    rubble spinup critical --outdir runs/demo --T-creep 9000 --T-stable 11000 --tol 120 -np 2

``run`` prepares the body first when ``bodies/<preset>`` does not hold one yet, runs
``inputs/spinup/in.spinup`` in ``--outdir`` and prints the period at global disruption.
``critical`` holds the body at a ladder of periods, each hold restarting from the restart file
saved on that run's path at the nearest longer period (spin down to the trial period at the path's
rate, then hold), and bisects between "creeps" and "stable" (:mod:`rubble.analysis.critical`).
"""

from __future__ import annotations

import json
import re
import time
from pathlib import Path
from typing import Dict, Mapping, Optional

import numpy as np

from .. import bodies
from ..io import ThermoRun, concat_thermo, read_thermo_yaml
from ..runtime import repo_root, run_deck

__all__ = ["deck_path", "ensure_body", "run_spinup", "read_path", "summary", "restart_steps",
           "hold", "register"]

# the fix vector as in.spinup's thermo_style writes it
FIX_COLUMNS = ("t T Omega a1 a2 a3 alpha1 alpha2 released phase nbody Lz Izz T_release "
               "alpha1_0 tilt").split()


def deck_path(name: str = "in.spinup") -> Path:
    return repo_root() / "inputs" / "spinup" / name


def ensure_body(preset: str, bodies_dir: Path, nprocs: int = 1, seed: int = 1,
                force: bool = False, log=print) -> dict:
    """Prepare the body of ``preset`` unless ``bodies_dir/<preset>`` already holds one."""
    rep = None if force else bodies.load_report(bodies_dir, preset)
    if rep is not None and rep.get("seed", seed) == seed:
        log(f"[spinup] using the cached body {bodies_dir / preset} ({rep['n']} particles, "
            f"eta_B {rep['eta_B']:.3f}, CN {rep['cn']:.2f})")
        return rep
    return bodies.prepare(preset, bodies_dir, seed=seed, nprocs=nprocs, log=log)


def run_spinup(outdir: Path, preset: str = "demo", bodies_dir: Optional[Path] = None,
               variables: Optional[Mapping[str, object]] = None, nprocs: int = 1,
               screen: bool = False, log=print) -> dict:
    """Prepare (or load) the body and run ``in.spinup`` in ``outdir``; return :func:`summary`."""
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    bodies_dir = Path(bodies_dir) if bodies_dir else outdir.parent / "bodies"
    ensure_body(preset, bodies_dir, nprocs=nprocs, log=log)
    v = dict(body=str((bodies_dir / preset / "body.data").resolve()),
             params=str((bodies_dir / preset / "params.in").resolve()))
    v.update({k: str(x) for k, x in (variables or {}).items()})
    log(f"[spinup] running {deck_path()} in {outdir} on {nprocs} rank(s)")
    t0 = time.time()
    run_deck(deck_path(), v, nprocs=nprocs, cwd=outdir, log="log.lammps", screen=screen)
    wall = time.time() - t0
    s = summary(outdir)
    s["wall_time_s"] = wall
    s["variables"] = v
    (outdir / "summary.json").write_text(json.dumps(s, indent=2))
    return s


def read_path(rundir: Path, log: str = "log.lammps") -> ThermoRun:
    """The whole YAML thermo record of a run, with the fix columns renamed (t, T, alpha1, ...)."""
    runs = read_thermo_yaml(Path(rundir) / log)
    if not runs:
        raise ValueError(f"no YAML thermo output in {Path(rundir) / log}")
    th = concat_thermo(runs)
    keys = []
    for k in th.keywords:
        m = re.fullmatch(r"f_spin\[(\d+)\]", k)
        keys.append(FIX_COLUMNS[int(m.group(1)) - 1] if m else k)
    return ThermoRun(keys, th.data)


def summary(rundir: Path) -> dict:
    """Period at disruption and the path's end points, from the thermo of a run."""
    th = read_path(rundir)
    rel = th["released"] > 0.5
    out = dict(steps=int(th["Step"][-1]), t_end_s=float(th["t"][-1]),
               alpha1_initial=float(th["alpha1_0"][-1]), alpha1_end=float(th["alpha1"][-1]),
               released=bool(rel.any()))
    if rel.any():
        k = int(np.argmax(rel))
        out.update(T_disruption_s=float(th["T_release"][k]),
                   T_disruption_h=float(th["T_release"][k]) / 3600.0,
                   t_disruption_s=float(th["t"][k]), step_disruption=int(th["Step"][k]))
    return out


def restart_steps(rundir: Path) -> Dict[int, Path]:
    """Restart files of a run's path, by step."""
    out = {}
    for f in (Path(rundir) / "restart").glob("spin.*.rst"):
        m = re.fullmatch(r"spin\.(\d+)\.rst", f.name)
        if m:
            out[int(m.group(1))] = f
    return dict(sorted(out.items()))


def hold(rundir: Path, T_hold: float, hold_time: float, nprocs: int = 1,
         variables: Optional[Mapping[str, object]] = None, rtol: float = 2e-3,
         log=print) -> bool:
    """One creep-stability hold at ``T_hold``; True when the body creeps.

    Restarts from the path's restart file at the nearest period >= T_hold written before
    disruption, spins down to ``T_hold`` at the path's rate, holds for ``hold_time`` seconds and
    applies :func:`rubble.analysis.critical.creeps` to alpha_1 over the second half of the hold.
    A hold in which the body disrupts creeps.
    """
    from ..analysis.critical import creeps

    rundir = Path(rundir)
    th = read_path(rundir)
    base = json.loads((rundir / "summary.json").read_text())["variables"]
    steps = np.asarray(th["Step"], dtype=int)
    cand = []
    for step, f in restart_steps(rundir).items():
        k = np.nonzero(steps == step)[0]
        if len(k) and th["released"][k[0]] < 0.5 and th["T"][k[0]] >= T_hold:
            cand.append((float(th["T"][k[0]]), step, f))
    if not cand:
        raise ValueError(f"no restart of {rundir} before disruption at a period >= {T_hold} s")
    T_k, step, f = min(cand)
    hdir = rundir / f"hold_{T_hold:.1f}"
    hdir.mkdir(exist_ok=True)
    v = dict(base)
    v.update(restart_from=str(f.resolve()), T_start=f"{T_k:.12g}", settle=0,
             hold=f"{T_hold:.12g}", clock="reset", release=0.5)
    rate = float(v.get("rate", 0.1))
    v["t_max"] = f"{(T_k - T_hold) / rate + hold_time:.6g}"
    v["restart_every"] = 10 ** 9
    v.update({k: str(x) for k, x in (variables or {}).items()})
    log(f"[critical] hold at T = {T_hold:.1f} s from step {step} (T = {T_k:.1f} s) for "
        f"{hold_time:.0f} s")
    run_deck(deck_path(), v, nprocs=nprocs, cwd=hdir, log="log.lammps")
    h = read_path(hdir)
    if (h["released"] > 0.5).any():
        return True
    t_begin = (T_k - T_hold) / rate
    sel = h["t"] >= t_begin
    return creeps(h["t"][sel], {"alpha1": h["alpha1"][sel]}, rtol=rtol, window=0.5)


# ----------------------------------------------------------------------------------- CLI

def _vars(pairs) -> dict:
    return {k: v for k, v in (pairs or [])}


def _cmd_prepare(args) -> int:
    rep = ensure_body(args.preset, Path(args.bodies), nprocs=args.np, seed=args.seed,
                      force=args.force)
    print(json.dumps(rep, indent=2))
    return 0


def _cmd_run(args) -> int:
    s = run_spinup(Path(args.outdir), args.preset, Path(args.bodies) if args.bodies else None,
                   _vars(args.var), nprocs=args.np, screen=not args.quiet)
    if s.get("released"):
        print(f"global disruption at T = {s['T_disruption_s']:.1f} s = "
              f"{s['T_disruption_h']:.4f} h (t = {s['t_disruption_s']:.0f} s)")
    else:
        print(f"no disruption by t = {s['t_end_s']:.0f} s (alpha1 {s['alpha1_end']:.4f})")
    print(f"outputs in {args.outdir}")
    return 0


def _cmd_critical(args) -> int:
    from ..analysis.critical import CriticalPeriod

    cp = CriticalPeriod(tol=args.tol, check_bracket=not args.no_check).compute(
        lambda T: hold(Path(args.outdir), T, args.hold_time, nprocs=args.np, rtol=args.rtol),
        args.T_creep, args.T_stable)
    out = dict(T_c_s=cp.T_c, T_c_h=cp.T_c / 3600.0, bracket=cp.bracket, ladder=cp.ladder)
    (Path(args.outdir) / "critical.json").write_text(json.dumps(out, indent=2))
    print(f"T_c = {cp.T_c:.1f} s = {cp.T_c / 3600:.4f} h, bracket {cp.bracket}")
    return 0


def register(subparsers) -> None:
    """Add ``rubble spinup {prepare,run,critical}``."""
    p = subparsers.add_parser(
        "spinup", help="rubble-pile spin-up: prepare bodies, run the path, find T_c",
        epilog="example: rubble spinup run --preset demo --outdir runs/demo -v rate 0.2 -np 2")
    sub = p.add_subparsers(dest="spinup_command", metavar="STEP", required=True)

    s = sub.add_parser("prepare", help="prepare (or show the cached) body of a preset",
                       epilog="example: rubble spinup prepare --preset low -np 2")
    s.add_argument("--preset", default="demo", choices=sorted(bodies.PRESETS))
    s.add_argument("--bodies", default="bodies", help="directory of prepared bodies")
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--force", action="store_true", help="prepare again even if cached")
    s.add_argument("-np", type=int, default=1, help="MPI ranks")
    s.set_defaults(func=_cmd_prepare)

    s = sub.add_parser("run", help="spin a body up until it disrupts (inputs/spinup/in.spinup)",
                       epilog="example: rubble spinup run --preset demo --outdir runs/d -v c 100")
    s.add_argument("--preset", default="demo", choices=sorted(bodies.PRESETS))
    s.add_argument("--outdir", required=True)
    s.add_argument("--bodies", default=None, help="bodies directory (default OUTDIR/../bodies)")
    s.add_argument("-v", "--var", nargs=2, action="append", metavar=("NAME", "VALUE"),
                   help="deck variable: mu_S beta c rho_B rate T_start settle hold ...")
    s.add_argument("-np", type=int, default=1, help="MPI ranks")
    s.add_argument("--quiet", action="store_true", help="do not stream LAMMPS output")
    s.set_defaults(func=_cmd_run)

    s = sub.add_parser("critical", help="T_c by creep-stability holds restarted from a run",
                       epilog="example: rubble spinup critical --outdir runs/d --T-creep 9000 "
                              "--T-stable 11000 --tol 120")
    s.add_argument("--outdir", required=True, help="directory of a finished `spinup run`")
    s.add_argument("--T-creep", type=float, required=True, help="a period that creeps (s)")
    s.add_argument("--T-stable", type=float, required=True, help="a period that is stable (s)")
    s.add_argument("--tol", type=float, default=120.0, help="bracket width to stop at (s)")
    s.add_argument("--hold-time", type=float, default=20000.0, help="hold duration (s)")
    s.add_argument("--rtol", type=float, default=2e-3, help="relative alpha_1 creep threshold")
    s.add_argument("--no-check", action="store_true", help="trust the bracket ends")
    s.add_argument("-np", type=int, default=1, help="MPI ranks")
    s.set_defaults(func=_cmd_critical)
