"""Strain rate as an accuracy knob of the triaxial test (docs/model.md eqs. (16)-(18), docs/accuracy.md).

On one small specimen, runs the shear stage at a ladder of axial strain rates, prints for each
the inertial number I = rate d sqrt(rho/p), the peak deviator, the friction angle phi (the
cohesionless Drucker-Prager line through the origin and the failure point), the run time, and
the difference in phi from the slowest rate. Then names the fastest rate within 0.5 degree of
the slowest and what a paper-scale test (~14,000 particles, 10% axial strain) would cost at that
rate and at 3% per minute, scaling the measured cost per particle-step.

    python bench/triaxial_rate.py            # preset small, rates 2 .. 0.05 /s
    python bench/triaxial_rate.py --quick    # preset tiny, three rates (CI, under ~2 min)
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from rubble.analysis.strength import friction_angle
from rubble.drivers import triaxial as T


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--preset", default=None)
    ap.add_argument("--rates", type=float, nargs="+", default=None)
    ap.add_argument("--sigma3", type=float, default=100e3)
    ap.add_argument("--mu-s", type=float, default=0.5, help="interparticle friction (default 0.5)")
    ap.add_argument("--beta", type=float, default=0.5, help="shape parameter (default 0.5)")
    ap.add_argument("--strain-max", type=float, default=None)
    ap.add_argument("-np", type=int, default=2)
    ap.add_argument("--outdir", default=None)
    ap.add_argument("--json", default=None, help="also write the rows (error_vs_runtime format)")
    a = ap.parse_args()
    preset = a.preset or ("tiny" if a.quick else "small")
    rates = a.rates or ([2.0, 0.5, 0.1] if a.quick else [2.0, 1.0, 0.5, 0.2, 0.1, 0.05])
    strain = a.strain_max or (0.04 if a.quick else 0.06)
    out = Path(a.outdir or tempfile.mkdtemp(prefix="triax-rate-"))

    t0 = time.time()
    spec = out / f"specimen_{preset}.in"
    if not spec.is_file():
        info = T.prepare(preset, out, nprocs=a.np)
        print(f"specimen {preset}: {info['n']} particles, packing {info['packing']:.3f}, "
              f"prepared in {info['seconds']:.0f} s")
    rows = []
    for rate in sorted(rates, reverse=True):
        # samples a fixed strain apart at every rate (run_test's thermo_interval)
        r = T.run_test(spec, mu_s=a.mu_s, beta=a.beta, sigma3=a.sigma3, rate=rate,
                       strain_max=strain, nprocs=a.np)
        i1, sj = r.test.failure_invariants
        nsteps = r.shear_final.get("step", 0.0)
        rows.append(dict(rate=rate, I=T.inertial_number(rate, a.sigma3), q=r.test.peak["q"],
                         phi=float(friction_angle(sj / i1)), E=r.test.E, nu=r.test.nu,
                         eps_peak=r.test.peak["eps1"], sec=r.seconds, steps=nsteps))
        print(f"rate {rate:g}/s: q_peak {rows[-1]['q'] / 1e3:.1f} kPa, phi {rows[-1]['phi']:.2f} deg, "
              f"E {r.test.E / 1e6:.1f} MPa, nu {r.test.nu:.3f}, {r.seconds:.0f} s", flush=True)
    ref = rows[-1]
    if a.json:
        import json

        Path(a.json).write_text(json.dumps([
            dict(knob="strain_rate", setting=f"{w['rate']:g}/s", x=w["rate"], inertial=w["I"],
                 phi_err_deg=abs(w["phi"] - ref["phi"]),
                 peak_err=abs(w["q"] - ref["q"]) / ref["q"], wall_s=w["sec"]) for w in rows]))
    print(f"\n{'rate 1/s':>9} {'I':>9} {'q_peak kPa':>11} {'phi deg':>8} {'dphi':>6} "
          f"{'E MPa':>7} {'nu':>6} {'eps_peak':>8} {'run s':>7}")
    for w in rows:
        print(f"{w['rate']:9.3g} {w['I']:9.2e} {w['q'] / 1e3:11.2f} {w['phi']:8.2f} "
              f"{w['phi'] - ref['phi']:6.2f} {w['E'] / 1e6:7.1f} {w['nu']:6.3f} "
              f"{100 * w['eps_peak']:7.2f}% {w['sec']:7.1f}")
    ok = [w for w in rows if abs(w["phi"] - ref["phi"]) < 0.5]
    best = max(ok, key=lambda w: w["rate"])
    # cost per particle-step from the slowest run (its steps dominate its time)
    spec_n = int(next(ln for ln in spec.read_text().splitlines() if "particles" in ln)
                 .split(":")[1].split()[0])
    cost = ref["sec"] / max(ref["steps"], 1.0) / spec_n
    n_paper, strain_paper = 14000, 0.10
    for label, rate in ((f"fastest within 0.5 deg ({best['rate']:g}/s)", best["rate"]),
                        ("3%/min (5e-4/s)", 5e-4)):
        steps = strain_paper / rate / T.DT_PAPER
        print(f"paper-scale test at {label}: {steps:.3g} steps, ~{steps * n_paper * cost / 3600:.3g} "
              f"h on {a.np} rank(s) at {1e9 * cost:.0f} ns per particle-step")
    print(f"\nbench total {time.time() - t0:.0f} s, outputs in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
