#!/usr/bin/env python3
"""The spin-up path to disruption on several MPI rank counts, against 1 rank.

The tiny body (164 particles, prepared once on 1 rank), mu_S = beta = 0.5, cohesionless,
2.4 g/cc, spun up at 0.3 s/s from a start period close to its failure (2.6 h after a 200-s
settle: the path is the same physics on every rank count, and it is short enough for 8 ranks on
a laptop), run on each rank count to disruption. Prints, against 1 rank: the disruption period,
alpha_1 along the path (RMS over the samples before either run releases the body; the
prescribed period is the same function of the step on every rank count), and the wall time. What may
differ is the order of the contact force sums (tests/test_ranks.py); over a whole path that
round-off grows where the body slides, so the figures measure how far it carries. Nothing is
asserted; docs/accuracy.md ("MPI ranks") holds the figures.

    python bench/spinup_ranks.py --ranks 1 2 3 4 8 --workdir /tmp/ranks
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
from rubble.drivers import spinup  # noqa: E402

PATH = dict(mu_S=0.5, beta=0.5, c=0, rho_B=2400, rate=0.3, T_start=2.6 * 3600, settle=200,
            thermo_every=100, dump_every=10**6, restart_every=10**6)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ranks", type=int, nargs="+", default=[1, 2, 3, 4, 8])
    ap.add_argument("--workdir", default=None, help="keep the runs here (default: temp dir)")
    a = ap.parse_args()
    work = Path(a.workdir or tempfile.mkdtemp(prefix="rubble-ranks-"))
    ranks = sorted(set([1] + a.ranks))
    rows = {}
    for p in ranks:
        t0 = time.time()
        s = spinup.run_spinup(work / f"np{p}", "tiny", work / "bodies", PATH, nprocs=p,
                              log=lambda *x, **k: None)
        th = spinup.read_path(work / f"np{p}")
        rows[p] = dict(T_d=s["T_disruption_s"], steps=s["steps"], step=np.asarray(th["Step"]),
                       released=np.asarray(th["released"]), a1=np.asarray(th["alpha1"]),
                       wall=time.time() - t0)
        print(f"{p} ranks: disruption at {rows[p]['T_d']:.1f} s after {rows[p]['steps']} steps "
              f"({rows[p]['wall']:.0f} s)", flush=True)
    ref = rows[1]
    print("\n| ranks | disruption period (s) | against 1 rank | alpha_1 RMS against 1 rank "
          "| largest alpha_1 difference | steps | wall (s) |\n|---:|---:|---:|---:|---:|---:|---:|")
    for p in ranks:
        r = rows[p]
        # alpha_1 at the same steps (the prescribed period is the same function of the step on
        # every rank count) while neither run has released the body
        n = min(len(r["step"]), len(ref["step"]))
        assert np.array_equal(r["step"][:n], ref["step"][:n])
        held = (r["released"][:n] < 0.5) & (ref["released"][:n] < 0.5)
        d = r["a1"][:n][held] - ref["a1"][:n][held]
        print(f"| {p} | {r['T_d']:.1f} | {r['T_d'] - ref['T_d']:+.1f} s "
              f"({(r['T_d'] - ref['T_d']) / ref['T_d']:+.2%}) | {np.sqrt(np.mean(d ** 2)):.1e} "
              f"| {np.abs(d).max():.1e} | {r['steps']} | {r['wall']:.0f} |")
    print(f"\nruns in {work}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
