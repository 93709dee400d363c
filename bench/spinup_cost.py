#!/usr/bin/env python3
"""What a spin-up path costs on a prepared body, and how large its contact overlaps are.

The body is held at its start period in the rotating frame of fix spinup (inputs/spinup/in.spinup
with its defaults: gravity tree with the error-controlled refresh, tol 1e-4) for ``--settle``
seconds on ``-np`` ranks, then, from the state it settled into, for ``--steps`` steps once on
1 rank and once on 2 ranks. The script prints:

- the largest overlap of any contact over the smallest radius of the body, per dump frame of the
  settling run (every 1,000 steps), and what k_N would put the largest overlap of the settled
  body at 1% of r_min (the springs are linear, so at rest the overlaps scale as 1/k_N), with
  the collision time and step count that k_N gives;
- the LAMMPS timing breakdown of the quiet segment on 1 and 2 ranks (Pair, Neigh, Comm,
  Modify = gravity + spin-up + integrator, Output, Other), ms per step, and gravity evaluations;
- the projected wall time of one spin-up path at the sweep's rate for the preset, and a model
  t(P) = a/P + b through the 1- and 2-rank times (a: the part that divides among ranks, b: the
  part that does not) for the 33-case grid on 64 ranks.

    python bench/spinup_cost.py --preset paper --bodies bodies -np 2
    python bench/spinup_cost.py --quick                                     # tiny body, ~30 s
    python bench/spinup_cost.py --preset demo --settle 3000 --steps 2000    # a few minutes
    python bench/spinup_cost.py --preset paper --bodies bodies --kn-scale 0.5
    python bench/spinup_cost.py --preset high --bodies bodies --workdir W --reuse-settle \
        --var grav_cut=0     # the timed segments again from W's settled state, another setting

``--kn-scale f`` runs with k_N = f times the rule of params.in (to check a changed rule).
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
sys.path.insert(0, str(Path(__file__).resolve().parent))
from gravity_refresh import HOLD  # noqa: E402
from rubble import bodies, physics  # noqa: E402
from rubble.drivers import spinup as S  # noqa: E402
from rubble.drivers.sweep.cases import SPINUP_PRESETS  # noqa: E402
from rubble.io import iter_dump  # noqa: E402
from rubble.runtime import run_deck  # noqa: E402

SECTIONS = ("Pair", "Neigh", "Comm", "Modify", "Output", "Other")


def breakdown(log: Path, all_runs: bool = False) -> dict:
    """Seconds per section of the MPI task timing breakdown (average over ranks), loop time and
    steps: of the log's last run, or summed over all its runs."""
    blocks = log.read_text().split("Loop time of ")[1:]
    out = dict(loop=0.0, steps=0, **{s: 0.0 for s in SECTIONS})
    for block in blocks if all_runs else blocks[-1:]:
        m = re.match(r"([\d.eE+-]+) on \d+ procs for (\d+) steps", block)
        out["loop"] += float(m.group(1))
        out["steps"] += int(m.group(2))
        for s in SECTIONS:
            k = re.search(rf"^{s}\s+\|\s+[\d.eE+-]+\s+\|\s+([\d.eE+-]+)", block, re.M)
            out[s] += float(k.group(1)) if k else 0.0
    return out


def deck_numbers(log: Path) -> dict:
    """k_N, tau and dt that in.spinup printed."""
    m = re.search(r"spinup: k_N = ([\d.eE+-]+) N/m, tau = ([\d.eE+-]+) s, dt = ([\d.eE+-]+) s",
                  log.read_text())
    return dict(kn=float(m.group(1)), tau=float(m.group(2)), dt=float(m.group(3)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="tiny body, short runs (~30 s)")
    ap.add_argument("--preset", default=None, help="body preset (default demo, quick: tiny)")
    ap.add_argument("--bodies", default=None, help="directory of prepared bodies")
    ap.add_argument("--settle", type=float, default=6000.0, help="settling hold (s)")
    ap.add_argument("--steps", type=int, default=3000, help="steps of the timed segment")
    ap.add_argument("--kn-scale", type=float, default=1.0, help="k_N = this x the rule")
    ap.add_argument("--T-end", type=float, default=7200.0,
                    help="period where the projected path ends (s; default 2 h)")
    ap.add_argument("--holds", type=int, default=6, help="holds per T_c search (projection)")
    ap.add_argument("--rate", type=float, default=None,
                    help="path rate of the projection (s/s; default the sweep preset's)")
    ap.add_argument("--var", action="append", default=[], metavar="NAME=VALUE",
                    help="an in.spinup variable for every run (repeatable), e.g. grav_cut=0")
    ap.add_argument("--reuse-settle", action="store_true",
                    help="time from the settled state a run before left in --workdir (the same "
                         "body, k_N and --settle): runs of other --var settings side by side")
    ap.add_argument("-np", type=int, default=2, help="ranks of the settling run")
    ap.add_argument("--workdir", default=None)
    a = ap.parse_args(argv)
    if a.quick:
        a.settle, a.steps = min(a.settle, 2000.0), min(a.steps, 500)
    a.preset = a.preset or ("tiny" if a.quick else "demo")
    work = Path(a.workdir or tempfile.mkdtemp(prefix="spinup_cost_"))
    work.mkdir(parents=True, exist_ok=True)
    bodies_dir = Path(a.bodies) if a.bodies else work / "bodies"
    S.ensure_body(a.preset, bodies_dir, nprocs=a.np, log=lambda *x: None)
    bdir = bodies_dir / a.preset
    radius = bodies.read_data(bdir / "body.data")["radius"]
    r_min = float(radius.min())
    common = dict(HOLD, body=str((bdir / "body.data").resolve()),
                  params=str((bdir / "params.in").resolve()), chunk=1000, dump_every=1000)
    for kv in a.var:
        if "=" not in kv:
            ap.error(f"--var {kv}: give NAME=VALUE")
        k, val = kv.split("=", 1)
        common[k] = val
    print(f"body {bdir}: {len(radius)} particles, r_min {r_min:g} m; settle {a.settle:g} s "
          f"on {a.np} rank(s), then {a.steps} steps on 1 and on 2 ranks")

    # the settling run; k_N from the rule (times kn-scale)
    settle = work / "settle"
    settle.mkdir(exist_ok=True)
    v = dict(common, t_max=a.settle)
    if a.kn_scale != 1.0:
        par = dict(re.findall(r"^variable (\w+) index (\S+)", (bdir / "params.in").read_text(),
                              re.M))
        v["kn"] = a.kn_scale * physics.contact_stiffness(float(HOLD["rho_B"]),
                                                         float(par["a_body"]), r_min)
    t0 = time.time()
    if not (a.reuse_settle and (settle / "restart" / "spin.final.rst").is_file()):
        run_deck(S.deck_path(), v, nprocs=a.np, cwd=settle, log="log.lammps")
    wall_settle = time.time() - t0
    deck = deck_numbers(settle / "log.lammps")
    print(f"k_N {deck['kn']:.4g} N/m, tau {deck['tau']:.4g} s, dt {deck['dt']:.4g} s; "
          f"settling run {wall_settle:.0f} s wall")

    print("\n| t (s) | step | largest overlap / r_min | 99.9th percentile | mean | contacts |")
    print("|---:|---:|---:|---:|---:|---:|")
    series = []
    for fr in iter_dump(settle / "contacts.dump", sort=False):
        ov = np.asarray(fr["overlap"]) / r_min
        ov = ov[ov > 0]
        if not len(ov):
            continue
        series.append((fr.timestep, ov.max()))
        print(f"| {fr.timestep * deck['dt']:.0f} | {fr.timestep} | {100 * ov.max():.3f}% "
              f"| {100 * np.percentile(ov, 99.9):.3f}% | {100 * ov.mean():.3f}% | {len(ov)} |")
    late = [m for s, m in series if s >= series[-1][0] / 2]
    settled = max(late)
    kn_1 = deck["kn"] * settled / 0.01
    print(f"\nsettled body (second half of the hold): largest overlap {100 * settled:.3f}% of "
          f"r_min at k_N {deck['kn']:.4g} N/m; k_N for 1%: {kn_1:.4g} N/m "
          f"({kn_1 / deck['kn']:.3f} x), tau x {np.sqrt(deck['kn'] / kn_1):.3f}, steps x "
          f"{np.sqrt(kn_1 / deck['kn']):.3f}")

    # the quiet segment on 1 and 2 ranks, from the settled state
    rst = settle / "restart" / "spin.final.rst"
    rows = {}
    for n in (1, 2):
        d = work / f"np{n}"
        d.mkdir(exist_ok=True)
        v = dict(common, restart_from=str(rst.resolve()),
                 t_max=a.settle + a.steps * deck["dt"] * 0.999999)
        if a.kn_scale != 1.0:
            v["kn"] = deck["kn"]
        run_deck(S.deck_path(), v, nprocs=n, cwd=d, log="log.lammps")
        b = breakdown(d / "log.lammps")
        th = S.read_path(d)
        b["evals"] = float(th["grav_evals"][-1] - th["grav_evals"][0])
        # seconds per step in the fix over the thermo span (every run of the segment), against
        # the loop time per step of the last run
        span = float(th["Step"][-1] - th["Step"][0])
        b["gravity"] = float(th["grav_time"][-1] - th["grav_time"][0]) / span * b["steps"]
        rows[n] = b
    print(f"\n| ranks | ms / step | {' | '.join(SECTIONS)} | gravity (in Modify; rank 0) "
          "| gravity evaluations / 1000 steps |")
    print("|---:|---:|" + "---:|" * len(SECTIONS) + "---:|---:|")
    for n, b in rows.items():
        shares = " | ".join(f"{100 * b[s] / b['loop']:.1f}%" for s in SECTIONS)
        print(f"| {n} | {1e3 * b['loop'] / b['steps']:.2f} | {shares} "
              f"| {100 * b['gravity'] / b['loop']:.1f}% | {1e3 * b['evals'] / b['steps']:.2f} |")

    # projections, at the sweep preset of the same body (test for the others)
    sp = SPINUP_PRESETS[a.preset if a.preset in ("low", "paper", "high") else "test"]
    rate, hold_time = (a.rate or sp.rate), sp.hold_time
    t1, t2 = (rows[n]["loop"] / rows[n]["steps"] for n in (1, 2))
    b_fix = max(2.0 * t2 - t1, 0.0)
    a_div = t1 - b_fix
    path_time = HOLD["t_after"] + 1800.0 + (14400.0 - a.T_end) / rate
    path_steps = path_time / deck["dt"]
    case_steps = path_steps + a.holds * (hold_time + 1800.0) / deck["dt"]
    t64 = a_div / 64 + b_fix
    if t2 >= t1:
        print("\n(2 ranks are not faster than 1 on this body: the model below is meaningless)")
    print(f"\none path (settle 1,800 s, 4 h -> {a.T_end / 3600:g} h at {rate:g} s/s): "
          f"{path_steps:.3g} steps; at the quiet-segment cost {t1 * path_steps / 3600:.1f} h "
          f"on 1 rank, {t2 * path_steps / 3600:.1f} h on 2 ranks")
    print(f"model t(P) = a/P + b: a = {1e3 * a_div:.2f} ms, b = {1e3 * b_fix:.2f} ms per step; "
          f"64 ranks {1e3 * t64:.3f} ms/step; one case (path + {a.holds} holds of "
          f"{hold_time:g} s) {case_steps:.3g} steps = {t64 * case_steps / 3600:.1f} h on 64 "
          f"ranks; the 33-case grid, one case at a time on 64 ranks: "
          f"{33 * t64 * case_steps / 3600:.0f} h")
    # one line per rank count, the same fields every time, for tracking the figures over time
    print()
    for n, b in rows.items():
        ms = 1e3 * b["loop"] / b["steps"]
        print(f"SUMMARY preset={a.preset} ranks={n} ms_per_step={ms:.3f} "
              f"gravity_share={b['gravity'] / b['loop']:.4f} "
              f"evaluations_per_1000_steps={1e3 * b['evals'] / b['steps']:.2f} "
              f"hours_per_path={ms * 1e-3 * path_steps / 3600:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
