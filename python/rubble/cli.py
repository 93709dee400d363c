"""The ``rubble`` command: one entry point, with subcommands, over plain functions.

Every subcommand's arguments are defined here; the drivers (:mod:`rubble.drivers.spinup`,
:mod:`rubble.drivers.triaxial`, :mod:`rubble.drivers.sweep`) are plain functions that this
module calls and whose results it prints. A user's mistake (a bad argument, a missing file, a
LAMMPS error, an unwritable folder, a failed sweep case) ends in one ``Error: ...`` line on
stderr and exit status 1; ``--debug`` shows the traceback instead.

Example::

    rubble info
    rubble spinup prepare --preset tiny
    rubble run inputs/spinup/in.spinup -v preset tiny -v t_max 3000 -np 2
    rubble demo
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import List, Optional

EXAMPLES = """examples:
  rubble info                                  show the plugin, LAMMPS and MPI in use
  rubble run deck.in -v mu_S 0.5 -v beta 0.5   run a deck with the plugin loaded
  rubble run deck.in -np 2                     the same on 2 MPI ranks
  rubble demo                                  the small default scene, with its result
"""

SWEEP_EXAMPLES = """examples:
  rubble sweep run --grid triaxial --preset test --outdir sweeps/tri -j 2
  rubble sweep run --grid spinup --preset low --outdir sweeps/spin -j 1 -np 2
  rubble sweep run --grid my-grid.json --outdir sweeps/mine
  rubble sweep slurm --grid spinup --preset paper -np 64 --outdir /scratch/me/spin
  rubble sweep status --outdir sweeps/spin                 where each case stands
  rubble sweep collect --outdir sweeps/tri
  rubble sweep compare --outdir sweeps/spin --other sweeps/spin-fmm --tol 0.0833 --plot cmp.png
"""


class UserError(Exception):
    """A mistake on the command line or in an input; reported as 'Error: ...', exit 1."""


class Parser(argparse.ArgumentParser):
    """argparse, but a bad command line ends like every other mistake: 'Error: ...' first on
    stderr, exit status 1 (with the usage line after it)."""

    def error(self, message):
        self.exit(1, f"Error: {message}\n{self.format_usage()}")


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1 (MPI ranks, cases at a time)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {n}")
    return n


def _vars(pairs) -> dict:
    return {k: v for k, v in (pairs or [])}


def _np(s, default: int = 1, help: str = "MPI ranks (default 1)") -> None:
    s.add_argument("-np", type=positive_int, default=default, help=help)


# ----------------------------------------------------------------------------- info, run, demo

def cmd_info(args) -> int:
    from . import runtime

    print(f"rubble (python) : {__import__('rubble').__version__}")
    print(f"lammps wheel    : {runtime.lammps_version()}")
    print(f"plugin          : {runtime.find_plugin()}")
    bundled = runtime.bundled_mpi()
    if bundled is not None:    # the 2023 and 2024 wheels: LAMMPS runs on its own copy
        print(f"MPI library     : {bundled} (the lammps wheel's own)")
    else:
        print(f"MPI library     : {runtime.mpi_library()}")
    print(f"lmp command     : {' '.join(runtime.lmp_command(1))}")
    return 0


def cmd_run(args) -> int:
    from . import runtime

    cwd = Path(args.cwd) if args.cwd else Path.cwd()
    cwd.mkdir(parents=True, exist_ok=True)
    runtime.run_deck(args.deck, _vars(args.var), nprocs=args.np, screen=True, cwd=cwd,
                     log=args.log)
    return 0


def cmd_demo(args) -> int:
    from . import demo

    return demo.main(outdir=args.outdir, nprocs=args.np)


# ----------------------------------------------------------------------------- spinup

def cmd_spinup_prepare(args) -> int:
    from .drivers import spinup

    rep = spinup.ensure_body(args.preset, Path(args.bodies), nprocs=args.np, seed=args.seed,
                             force=args.force, prep_segment=args.prep_segment,
                             collapse_gravity=args.collapse_gravity)
    print(json.dumps(rep, indent=2))
    return 0


def cmd_spinup_park(args) -> int:
    from .drivers.sweep.park import PREP_PARKED, park_preparation

    src = Path(args.bodies) / args.preset
    dest = Path(args.to) / args.preset / PREP_PARKED
    info = park_preparation(src, dest)
    if info is None:
        raise UserError(f"{src} holds no unfinished preparation (finished, or not started)")
    print(f"parked {', '.join(info['packed'])} into {dest} ({info['bytes'] / 1e6:.1f} MB); "
          f"to go on: copy it to <bodies>/{args.preset}/ and run `rubble spinup prepare "
          f"--preset {args.preset} --bodies <bodies>` with the same -np and --prep-segment")
    return 0


def cmd_spinup_run(args) -> int:
    from .drivers import spinup

    s = spinup.run_spinup(Path(args.outdir), args.preset,
                          Path(args.bodies) if args.bodies else None, _vars(args.var),
                          nprocs=args.np, screen=not args.quiet)
    if s.get("released"):
        print(f"global disruption at T = {s['T_disruption_s']:.1f} s = "
              f"{s['T_disruption_h']:.4f} h (t = {s['t_disruption_s']:.0f} s)")
    else:
        print(f"no disruption by t = {s['t_end_s']:.0f} s (alpha1 {s['alpha1_end']:.4f})")
    if args.figures:
        for f in spinup.failure_figures(Path(args.outdir), s):
            print(f"figure: {f}")
    print(f"outputs in {args.outdir}")
    return 0


def cmd_spinup_critical(args) -> int:
    from .analysis.critical import CriticalPeriod
    from .drivers import spinup

    out_dir = Path(args.outdir)
    if not (out_dir / "summary.json").is_file():
        raise UserError(f"{out_dir} holds no finished `rubble spinup run` (summary.json)")
    cp = CriticalPeriod(tol=args.tol, check_bracket=not args.no_check).compute(
        lambda T: spinup.hold(out_dir, T, args.hold_time, nprocs=args.np, rtol=args.rtol),
        args.T_creep, args.T_stable)
    out = dict(T_c_s=cp.T_c, T_c_h=cp.T_c / 3600.0, bracket=cp.bracket, ladder=cp.ladder)
    (out_dir / "critical.json").write_text(json.dumps(out, indent=2))
    print(f"T_c = {cp.T_c:.1f} s = {cp.T_c / 3600:.4f} h, bracket {cp.bracket}")
    return 0


def add_spinup(sub) -> None:
    from .bodies import PRESETS

    p = sub.add_parser(
        "spinup", help="rubble-pile spin-up: prepare bodies, run the path, find T_c",
        epilog="example: rubble spinup run --preset demo --outdir runs/demo -v rate 0.2 -np 2")
    s = p.add_subparsers(dest="spinup_command", metavar="STEP", required=True)

    q = s.add_parser("prepare", help="prepare (or show the cached) body of a preset",
                     epilog="example: rubble spinup prepare --preset low -np 2")
    q.add_argument("--preset", default="demo", choices=sorted(PRESETS))
    q.add_argument("--bodies", default="bodies", help="directory of prepared bodies")
    q.add_argument("--seed", type=int, default=1)
    q.add_argument("--force", action="store_true", help="prepare again even if cached")
    q.add_argument("--prep-segment", type=int, default=None, metavar="N",
                   help="steps per piece of the collapse and of the settling hold (default: "
                        "the preset's; 0: one run each). A preparation killed part-way goes on "
                        "from its last piece when the same command runs again")
    q.add_argument("--collapse-gravity", nargs=3, default=None, metavar=("MODE", "THETA", "TOL"),
                   help="fix gravity/tree's mode (tree, fmm), opening angle and refresh "
                        "tolerance during the collapse (default: the preset's: tree 0.6 0, "
                        "the high preset fmm 0.8 1e-3)")
    _np(q)
    q.set_defaults(func=cmd_spinup_prepare)

    q = s.add_parser("park", help="pack an unfinished body preparation to go on elsewhere",
                     epilog="example: rubble spinup park --preset high --bodies bodies "
                            "--to records/bodies")
    q.add_argument("--preset", required=True, choices=sorted(PRESETS))
    q.add_argument("--bodies", default="bodies", help="directory of prepared bodies")
    q.add_argument("--to", required=True,
                   help="folder to write <preset>/prep.tar.gz into (e.g. a record's bodies/)")
    q.set_defaults(func=cmd_spinup_park)

    q = s.add_parser("run", help="spin a body up until it disrupts (inputs/spinup/in.spinup)",
                     epilog="example: rubble spinup run --preset demo --outdir runs/d -v c 100")
    q.add_argument("--preset", default="demo", choices=sorted(PRESETS))
    q.add_argument("--outdir", required=True)
    q.add_argument("--bodies", default=None, help="bodies directory (default OUTDIR/../bodies)")
    q.add_argument("-v", "--var", nargs=2, action="append", metavar=("NAME", "VALUE"),
                   help="deck variable: mu_S beta c rho_B rate T_start settle hold ...")
    _np(q)
    q.add_argument("--quiet", action="store_true", help="do not stream LAMMPS output")
    q.add_argument("--figures", action="store_true",
                   help="after the run: the body in its last frame coloured by speed "
                        "(after_failure.png) and its fragments' cumulative mass distribution "
                        "(fragments.png)")
    q.set_defaults(func=cmd_spinup_run)

    q = s.add_parser("critical", help="T_c by creep-stability holds restarted from a run",
                     epilog="example: rubble spinup critical --outdir runs/d --T-creep 9000 "
                            "--T-stable 11000 --tol 120")
    q.add_argument("--outdir", required=True, help="directory of a finished `spinup run`")
    q.add_argument("--T-creep", type=float, required=True, help="a period that creeps (s)")
    q.add_argument("--T-stable", type=float, required=True, help="a period that is stable (s)")
    q.add_argument("--tol", type=float, default=120.0, help="bracket width to stop at (s)")
    q.add_argument("--hold-time", type=float, default=20000.0, help="hold duration (s)")
    q.add_argument("--rtol", type=float, default=2e-3, help="relative alpha_1 creep threshold")
    q.add_argument("--no-check", action="store_true", help="trust the bracket ends")
    _np(q)
    q.set_defaults(func=cmd_spinup_critical)


# ----------------------------------------------------------------------------- triaxial

def cmd_triaxial_prepare(args) -> int:
    from .drivers import triaxial

    res = triaxial.prepare(args.preset, args.outdir, seed=args.seed, nprocs=args.np,
                           steps=args.steps, sigma_prep=args.sigma_prep, mu_prep=args.mu_prep,
                           verbose=True)
    print(f"specimen {args.preset}: {res['n']} particles (from a cloud of {res['n_cloud']}), "
          f"compacted with contact friction {res['mu_prep']:g}: packing fraction "
          f"{res['packing']:.4f} over the wall box (carved box {res['packing_carved']:.4f}), "
          f"coordination number {res['cn']:.2f}, fabric anisotropy {res['anisotropy']:.4f} "
          f"over {res['n_contacts']} contacts, G = {res['G']:.4g} (scaled), "
          f"{res['seconds']:.0f} s -> {res['specimen']}")
    return 0


def _specimen(args) -> Path:
    return Path(args.outdir) / f"specimen_{args.preset}.in"


def cmd_triaxial_run(args) -> int:
    import numpy as np

    from .analysis import plots
    from .drivers import triaxial

    r = triaxial.run_test(_specimen(args), args.mu_s, args.beta, args.c, args.sigma3, args.rate,
                          args.strain_max, nprocs=args.np)
    t = r.test
    s3 = r.shear["sigma3"]
    print(f"iso: sigma1..3 = {r.iso['sigma1'][-1]:.1f} {r.iso['sigma2'][-1]:.1f} "
          f"{r.iso['sigma3'][-1]:.1f} Pa, packing {r.iso['packing'][-1]:.4f}, "
          f"CN {r.iso['cn'][-1]:.2f}")
    print(f"shear: E30 = {t.E / 1e6:.2f} MPa, nu30 = {t.nu:.3f} (tangents over the first 30% of "
          f"the deviator rise), peak q = {t.peak['q'] / 1e3:.2f} kPa "
          f"at eps1 = {100 * t.peak['eps1']:.2f}%, sigma3 within "
          f"{100 * np.max(np.abs(s3 - args.sigma3)) / args.sigma3:.2f}%, "
          f"I = {triaxial.inertial_number(args.rate, args.sigma3):.2e}, {r.seconds:.0f} s")
    if t.window_extended:
        print(f"note: the E/nu window was extended to {len(t.window)} samples (the first 30% of "
              "the deviator rise held fewer); E and nu reach a little past it")
    spec = _specimen(args)
    el = triaxial.initial_moduli(spec, spec.parent / f"{r.params['out']}.iso.restart", args.mu_s,
                                 args.beta, args.c, args.sigma3, nprocs=args.np,
                                 tag=f"{r.params['out']}_initial")
    print(f"E and nu by the study's definition (initial slopes at {el['rate']:g}/s over the "
          f"first {el['window']:g} of axial strain): E = {el['E'] / 1e6:.2f} MPa, "
          f"nu = {el['nu']:.3f} ({el['seconds']:.0f} s)")
    fig = Path(args.outdir) / f"{r.params['out']}.png"
    plots.triaxial_curves([t], [f"sigma3 = {args.sigma3 / 1e3:g} kPa"], path=str(fig))
    print(f"figure: {fig}")
    return 0


def cmd_triaxial_strength(args) -> int:
    from .analysis import plots
    from .drivers import triaxial

    fit, runs = triaxial.strength(_specimen(args), args.mu_s, args.beta, args.c,
                                  pressures=args.pressures, rate=args.rate,
                                  strain_max=args.strain_max, nprocs=args.np)
    print(triaxial.format_row(args.mu_s, args.beta, args.c, fit, runs))
    base = Path(args.outdir) / f"strength_mu{args.mu_s:g}_b{args.beta:g}_c{args.c:g}"
    plots.triaxial_curves([r.test for r in runs],
                          [f"sigma3 = {p / 1e3:g} kPa" for p in args.pressures],
                          path=f"{base}_curves.png")
    plots.dp_plane(fit, path=f"{base}_dp.png",
                   label=f"mu_S={args.mu_s:g} beta={args.beta:g}")
    print(f"figures: {base}_curves.png {base}_dp.png")
    return 0


def cmd_triaxial_calibrate_kn(args) -> int:
    from .drivers import triaxial

    res = triaxial.calibrate_kn(_specimen(args), args.E_target, args.mu_s, args.beta, args.c,
                                args.sigma3, kn0=args.kn0, rtol=args.rtol, nprocs=args.np)
    out = Path(args.outdir) / (f"calibrate_kn_mu{args.mu_s:g}_b{args.beta:g}_c{args.c:g}_"
                               f"s{args.sigma3:g}.json")
    out.write_text(json.dumps(res, indent=1))
    print(f"k_N = {res['kn']:.6g} N/m (dt = {res['dt']:.6g} s) gives E = {res['E'] / 1e6:.2f} MPa, "
          f"nu = {res['nu']:.3f} for mu_S {args.mu_s:g}, beta {args.beta:g}, c {args.c:g} Pa at "
          f"{args.sigma3 / 1e3:g} kPa ({len(res['runs'])} trials, recorded in {out})")
    print(f"pass it to the decks: rubble run inputs/triaxial/in.triaxial -v kn {res['kn']:.6g} "
          f"-v dt {res['dt']:.6g} ..., or the grid key \"kn\": {res['kn']:.6g} of a triaxial "
          f"sweep (dt follows it); the defaults stay the stated k_N = 5.1e6 N/m")
    return 0


def add_triaxial(sub) -> None:
    from .drivers.triaxial import MU_PREP, PRESETS, PRESSURES

    top = sub.add_parser(
        "triaxial", help="drained triaxial tests (prepare, run, strength)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
               "  rubble triaxial prepare --preset small --outdir runs\n"
               "  rubble triaxial run --preset small --outdir runs --sigma3 1e5\n"
               "  rubble triaxial strength --preset small --outdir runs --mu-s 0.5 -np 2\n")
    s = top.add_subparsers(dest="triaxial_command", metavar="STEP", required=True)

    def common(q):
        q.add_argument("--preset", default="small", choices=sorted(PRESETS))
        q.add_argument("--outdir", default="triaxial-runs", help="specimen and run directory")
        _np(q)
        q.add_argument("--mu-s", type=float, default=0.5)
        q.add_argument("--beta", type=float, default=0.5)
        q.add_argument("--c", type=float, default=0.0, help="cohesion (Pa)")
        q.add_argument("--rate", type=float, default=0.5,
                       help="axial strain rate (1/s; 3%%/min = 5e-4; see bench/triaxial_rate.py)")
        q.add_argument("--strain-max", type=float, default=0.06)

    q = s.add_parser("prepare", help="make a specimen (cloud collapse, carve the box, compact)",
                     epilog="example: rubble triaxial prepare --preset tiny --outdir runs")
    q.add_argument("--preset", default="small", choices=sorted(PRESETS))
    q.add_argument("--outdir", default="triaxial-runs")
    q.add_argument("--seed", type=int, default=1)
    q.add_argument("--steps", type=int, default=None, help="collapse steps (preset default)")
    q.add_argument("--sigma-prep", type=float, default=50e3,
                   help="stress of the wall compaction (Pa, default 50e3)")
    q.add_argument("--mu-prep", type=float, default=MU_PREP,
                   help=f"sliding friction of the contacts during the compaction (default "
                        f"{MU_PREP:g}: the study's packing, ~0.62 over the paper box; 0: the "
                        f"dense frictionless preparation)")
    _np(q)
    q.set_defaults(func=cmd_triaxial_prepare)

    q = s.add_parser("run", help="one test at one confining pressure",
                     epilog="example: rubble triaxial run --preset small --sigma3 1e5")
    common(q)
    q.add_argument("--sigma3", type=float, default=100e3, help="confining stress (Pa)")
    q.set_defaults(func=cmd_triaxial_run)

    q = s.add_parser("strength", help="three pressures -> E, nu per pressure, phi and C",
                     epilog="example: rubble triaxial strength --mu-s 1.0 --beta 0.3 -np 2")
    common(q)
    q.add_argument("--pressures", type=float, nargs="+", default=list(PRESSURES),
                   help="confining stresses (Pa), default 50e3 100e3 200e3")
    q.set_defaults(func=cmd_triaxial_strength)

    q = s.add_parser("calibrate-kn",
                     help="the k_N that gives a target E (the study's definition) for one set "
                          "and pressure",
                     epilog="example: rubble triaxial calibrate-kn --preset paper --outdir runs "
                            "--mu-s 0.5 --beta 0.5 --sigma3 1e5 --E-target 121.9e6")
    common(q)
    q.add_argument("--sigma3", type=float, default=100e3, help="confining stress (Pa)")
    q.add_argument("--E-target", type=float, required=True, help="the E to reproduce (Pa)")
    q.add_argument("--kn0", type=float, default=5.1e6, help="first trial's k_N (N/m)")
    q.add_argument("--rtol", type=float, default=0.02, help="relative tolerance on E")
    q.set_defaults(func=cmd_triaxial_calibrate_kn)


# ----------------------------------------------------------------------------- sweep

def _cases(args):
    from .drivers import sweep

    if args.grid in ("triaxial", "spinup"):
        return args.grid, sweep.spec_cases(args.grid), args.runner
    g = sweep.load_grid(args.grid)
    return g["kind"], g["cases"], args.runner or g["runner"]


def cmd_sweep_run(args) -> int:
    from .drivers import sweep

    kind, cases, runner = _cases(args)
    out = Path(args.outdir)
    sweep.run_sweep(kind, cases, out, preset=args.preset, jobs=args.jobs, nprocs=args.np,
                    runner=runner, progress=not args.quiet)
    agg = sweep.collect(out)
    print(f"{agg['n_results']} cases done; tables: {out}/{kind}_table.md, {out}/{kind}_table.csv")
    return 0


def cmd_sweep_slurm(args) -> int:
    from .drivers import sweep

    kind, cases, runner = _cases(args)
    path = sweep.write_slurm(kind, cases, Path(args.outdir), args.preset, args.np, runner=runner,
                             time_limit=args.time, extra=args.sbatch or ())
    print(f"wrote {path} ({len(cases)} array tasks); submit with: sbatch {path}")
    return 0


def cmd_sweep_case(args) -> int:
    from .drivers import sweep

    meta = json.loads(Path(args.sweep).read_text())
    if not 0 <= args.index < len(meta["cases"]):
        raise UserError(f"--index {args.index}: {args.sweep} has cases 0-{len(meta['cases']) - 1}")
    c = meta["cases"][args.index]
    sweep.run_case(meta["runner"], c, meta["preset"], Path(args.sweep).parent, args.np)
    return 0


def cmd_sweep_collect(args) -> int:
    from .drivers import sweep

    out = Path(args.outdir)
    agg = sweep.collect(out)
    print((out / f"{agg['kind']}_table.md").read_text())
    return 0


def cmd_sweep_publish(args) -> int:
    from .drivers import sweep

    if args.keep_restarts < 1:
        raise UserError(f"--keep-restarts {args.keep_restarts}: give at least 1")
    agg = sweep.publish(Path(args.outdir), Path(args.to), keep_restarts=args.keep_restarts)
    print(f"{agg['n_results']} of {agg['n_cases']} cases copied to {args.to} and collected "
          f"there ({agg['kind']}_table.md, {agg['kind']}_table.csv, figures)")
    for f in sorted(Path(args.to).glob("cases/*/parked.tar.gz")):
        print(f"parked (unfinished, resumes from it): {f} ({f.stat().st_size / 1e6:.1f} MB)")
    return 0


def cmd_sweep_status(args) -> int:
    from .drivers import sweep

    out = Path(args.outdir)
    try:
        st = sweep.sweep_status(out)
    except FileNotFoundError as e:
        raise UserError(str(e)) from None
    print(sweep.format_status(st, args.outdir))
    return 0


def cmd_sweep_compare(args) -> int:
    from .drivers import sweep

    c = sweep.compare(Path(args.outdir), Path(args.other), args.quantity, args.tol,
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


def cmd_sweep_theory(args) -> int:
    from .drivers import sweep

    p = sweep.theory_figure(Path(args.spinup), Path(args.triaxial), Path(args.out))
    print(f"wrote {p}")
    return 0


def add_sweep(sub) -> None:
    from .drivers.sweep.cases import PRESETS

    p = sub.add_parser("sweep", help="parameter sweeps (local or SLURM) and their tables",
                       epilog=SWEEP_EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    s = p.add_subparsers(dest="sweep_command", metavar="ACTION", required=True)

    def common(q):
        q.add_argument("--grid", required=True,
                       help="'triaxial' or 'spinup' (the paper's grids) or a grid JSON file")
        q.add_argument("--preset", default="test", choices=PRESETS, help="resolution preset")
        q.add_argument("--outdir", required=True, help="sweep directory (resumable)")
        _np(q, help="MPI ranks per case (default 1)")
        q.add_argument("--runner", default=None, help="module:function running one case")

    q = s.add_parser("run", help="run the cases not yet finished, then collect")
    common(q)
    q.add_argument("-j", "--jobs", type=positive_int, default=1, help="cases at a time")
    q.add_argument("--quiet", action="store_true", help="no progress bar")
    q.set_defaults(func=cmd_sweep_run)

    q = s.add_parser("slurm", help="write a SLURM job array for the sweep")
    common(q)
    q.add_argument("--time", default="24:00:00", help="time limit per case")
    q.add_argument("--sbatch", action="append", help="extra #SBATCH line (repeatable)")
    q.set_defaults(func=cmd_sweep_slurm)

    q = s.add_parser("case", help="run one case of a sweep (used by the SLURM array)")
    q.add_argument("--sweep", required=True, help="sweep.json written by 'run' or 'slurm'")
    q.add_argument("--index", type=int, required=True)
    _np(q)
    q.set_defaults(func=cmd_sweep_case)

    q = s.add_parser("theory", help="measured critical spins against the continuum spin limit")
    q.add_argument("--spinup", required=True, help="a spin-up sweep directory")
    q.add_argument("--triaxial", required=True, help="a triaxial sweep directory (for phi)")
    q.add_argument("--out", default="spin_vs_theory.png")
    q.set_defaults(func=cmd_sweep_theory)

    q = s.add_parser("compare", help="case-by-case differences of one result between two sweeps")
    q.add_argument("--outdir", required=True, help="the reference sweep directory")
    q.add_argument("--other", required=True, help="the sweep to compare with it")
    q.add_argument("--quantity", default=None,
                   help="result entry (default T_c for spin-up, q_peak for triaxial)")
    q.add_argument("--tol", type=float, default=0.0, help="count the pairs within +-tol")
    q.add_argument("--plot", default=None, help="scatter plot of the pairs (PNG)")
    q.add_argument("--labels", nargs=2, metavar=("REF", "OTHER"), default=None,
                   help="axis labels of the plot (default: the directory names)")
    q.set_defaults(func=cmd_sweep_compare)

    q = s.add_parser("status", help="where each case of a sweep or record stands (runs nothing)",
                     epilog="example: rubble sweep status --outdir docs/results/paper_spinup_study")
    q.add_argument("--outdir", required=True, help="a sweep's directory or a published record")
    q.set_defaults(func=cmd_sweep_status)

    q = s.add_parser("collect", help="aggregate finished cases into tables and figures")
    q.add_argument("--outdir", required=True)
    q.set_defaults(func=cmd_sweep_collect)

    q = s.add_parser("publish", help="copy a sweep's record (results, curves, reports) to a "
                                     "folder such as docs/results/NAME and collect it there",
                     epilog="example: rubble sweep publish --outdir sweeps/tri_paper "
                            "--to docs/results/paper_triaxial_study")
    q.add_argument("--outdir", required=True, help="the sweep's directory")
    q.add_argument("--to", required=True, help="the record's folder (created)")
    q.add_argument("--keep-restarts", type=int, default=4, metavar="K",
                   help="an unfinished spin-up case is parked in the record with at most K of "
                        "its path's restart files, those its remaining holds can start from "
                        "(default 4; docs/spinup.md section 3c)")
    q.set_defaults(func=cmd_sweep_publish)


# ----------------------------------------------------------------------------- the parser

def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="rubble",
        description="USER-RUBBLE: SSDEM of rubble-pile asteroids in LAMMPS.",
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks instead of 'Error: ...'")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser("info", help="show the plugin, LAMMPS and MPI in use")
    s.set_defaults(func=cmd_info)

    s = sub.add_parser("run", help="run a LAMMPS deck with the plugin loaded",
                       formatter_class=argparse.RawDescriptionHelpFormatter,
                       epilog="example (a prepared tiny body, then a short spin-up path):\n"
                              "  rubble spinup prepare --preset tiny\n"
                              "  rubble run inputs/spinup/in.spinup -v preset tiny "
                              "-v t_max 3000 -np 2")
    s.add_argument("deck")
    s.add_argument("-v", "--var", nargs=2, action="append", metavar=("NAME", "VALUE"),
                   help="index variable for the deck (repeatable)")
    _np(s)
    s.add_argument("--cwd", default=None,
                   help="working directory, created if needed (default: the current one)")
    s.add_argument("--log", default="log.lammps", help="log file (default log.lammps)")
    s.set_defaults(func=cmd_run)

    s = sub.add_parser("demo", help="run the small default scene and show its result",
                       epilog="example: rubble demo --outdir demo-output")
    s.add_argument("--outdir", default="demo-output", help="where outputs go")
    _np(s)
    s.set_defaults(func=cmd_demo)

    add_triaxial(sub)
    add_spinup(sub)
    add_sweep(sub)
    return p


def main(argv: Optional[List[str]] = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 1
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print("Error: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # noqa: BLE001 - every failure of a command ends in one line
        if args.debug:
            raise
        print(f"Error: {_message(e)}", file=sys.stderr)
        return 1


def _message(e: BaseException) -> str:
    """One line for a failed command: the message of the errors users cause, and the type too
    for anything else (with a pointer to --debug)."""
    from .runtime import LammpsError

    if isinstance(e, LammpsError):
        return e.message
    if isinstance(e, (UserError, FileNotFoundError, ValueError)):
        return str(e)
    if isinstance(e, PermissionError):
        return f"permission denied: {e.filename}" if e.filename else f"permission denied ({e})"
    if isinstance(e, OSError):
        return f"{e.strerror or e}{f': {e.filename}' if e.filename else ''}"
    if isinstance(e, RuntimeError):
        return str(e)
    return f"{type(e).__name__}: {e} (rerun with --debug for the traceback)"


if __name__ == "__main__":
    raise SystemExit(main())
