#!/usr/bin/env python3
"""What preparing a body costs: the first steps of its collapse, timed, and the whole projected.

Builds the cloud of a body preset exactly as ``rubble spinup prepare`` does (stage 1 of
:func:`rubble.bodies.prepare`, :func:`rubble.bodies.collapse_plan`), runs the first ``--steps``
steps of its collapse (``inputs/spinup/in.prepare``) on ``-np`` ranks, and prints LAMMPS' timing
breakdown (Pair, Neigh, Comm, Modify = gravity + integrator), ms per step, and the collapse's
length (2.5 free-fall times and three quenches of 0.3) with its wall time at that rate. The
cloud starts dilute (solid fraction 0.25) and every step evaluates the gravity tree (the
collapse has no refresh: the cloud moves relative to itself all the time); as it collapses the
contacts multiply, so the pair's share grows and the projection is a lower bound for the later
part. The settling hold that follows (4,000 s at 4 h, docs/spinup.md section 1) is not in it.
This is a benchmark that prints figures, not a test.

    python bench/prepare_cost.py --preset high --steps 300 -np 1
    python bench/prepare_cost.py --preset paper --steps 300 -np 2
    python bench/prepare_cost.py --quick          # tiny preset, 200 steps (seconds)
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from rubble import bodies  # noqa: E402
from rubble.io import write_data  # noqa: E402
from rubble.runtime import deck_path, run_deck  # noqa: E402
from spinup_cost import SECTIONS, breakdown  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--preset", default="high", choices=sorted(bodies.PRESETS))
    ap.add_argument("--steps", type=int, default=300, help="steps of the collapse to time")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("-np", type=int, default=1)
    ap.add_argument("--workdir", default=None, help="keep the cloud and the log here")
    ap.add_argument("--quick", action="store_true", help="tiny preset, 200 steps")
    ap.add_argument("--grav-mode", default="tree", choices=("tree", "fmm"))
    ap.add_argument("--theta", type=float, default=0.6)
    ap.add_argument("--grav-tol", type=float, default=0.0,
                    help="error-controlled refresh of the field (0: every step, the default)")
    a = ap.parse_args(argv)
    if a.quick:
        a.preset, a.steps = "tiny", 200
    p = bodies.PRESETS[a.preset]
    work = Path(a.workdir or tempfile.mkdtemp(prefix="rubble-prepcost-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    plan = bodies.collapse_plan(p, a.seed)
    title = f"cloud of preset {p.name}, seed {a.seed} (bench/prepare_cost.py)"
    cloud = work / "cloud.data"
    if not (cloud.is_file() and cloud.read_text().startswith(title)):
        write_data(cloud, plan["x"], plan["radii"], p.rho_p_prep, pad=2 * p.r_max, title=title)
    t_cloud = time.time() - t0
    total = plan["nsteps"] + 3 * plan["nquench"]
    print(f"preset {p.name}: cloud of {plan['n_cloud']} particles (radii {p.r_min:g}-"
          f"{p.r_max:g} m) built in {t_cloud:.0f} s; collapse: free-fall time "
          f"{plan['t_ff']:.0f} s, k_N {plan['kn']:.4g} N/m, dt {plan['dt']:.4g} s, "
          f"{plan['nsteps']} + 3 x {plan['nquench']} = {total} steps")
    run_deck(deck_path("spinup", "in.prepare"),
             dict(cloud=str(work / "cloud.data"), kn=plan["kn"], dt=plan["dt"], nsteps=a.steps,
                  nquench=0, skin=0.5 * p.r_min, out=str(work / "collapsed.dump"),
                  grav_mode=a.grav_mode, theta=a.theta, grav_tol=a.grav_tol),
             nprocs=a.np, cwd=work, log="log.lammps")
    b = breakdown(work / "log.lammps")
    ms = 1e3 * b["loop"] / b["steps"]
    shares = ", ".join(f"{s} {100 * b[s] / b['loop']:.1f}%" for s in SECTIONS)
    print(f"first {b['steps']} steps on {a.np} rank(s), gravity {a.grav_mode} theta "
          f"{a.theta:g} tol {a.grav_tol:g}: {ms:.2f} ms per step ({shares})")
    print(f"whole collapse at that rate: {total * ms / 3.6e6:.2f} h on {a.np} rank(s) (a lower "
          "bound: the contacts multiply as the cloud collapses)")
    print(f"SUMMARY preset={p.name} ranks={a.np} particles={plan['n_cloud']} steps={total} "
          f"ms_per_step={ms:.3f} collapse_h={total * ms / 3.6e6:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
