#!/usr/bin/env python3
"""Benchmark: cost of pair_style rubble against stock LAMMPS granular pair styles.

One dense polydisperse packing (radii from a -3 power law over r_min..3 r_min, compressed until
every particle has a few contacts) is run side by side, same positions and steps, with

  * pair rubble, all five parts on (normal, sliding, rolling, twisting, cohesion)
  * pair rubble with beta = 0 and c = 0 (normal + sliding only: the kernel skips the rest)
  * pair granular: hooke + damping coeff_restitution + tangential linear_history
    + rolling sds + twisting sds (the equivalent sub-models)
  * pair gran/hooke/history

and prints nanoseconds per atom-step of the pair computation (LAMMPS' own timer breakdown) and
of the whole step, the ratios from this one run (rubble and gran/hooke/history also on 2 ranks;
`--repeat R` interleaves R rounds of all the runs and prints medians), and the bytes
of contact history per contact. This is a benchmark that prints figures, not a test.

    python bench/pair_rubble.py            # 20,000 particles
    python bench/pair_rubble.py --quick    # 5,000 particles, fewer steps
    python bench/pair_rubble.py --baseline other/build/rubbleplugin.so
        # also rubble (all five parts) with another build of the plugin, interleaved in the
        # same rounds: a change's effect measured side by side
"""

from __future__ import annotations

import argparse
import math
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "python"))
from rubble import runtime  # noqa: E402

RHO = 2600.0
RMIN = 0.001
KN = 1.0e4


def run(deck: str, workdir: Path, nprocs: int = 1, name: str = "in.bench",
        plugin: str | None = None) -> str:
    p = workdir / name
    p.write_text(deck)
    cmd = runtime.lmp_command(nprocs) + ["-in", str(p), "-log", "none", "-nocite"]
    env = runtime.lmp_environment()
    if plugin:    # another build of the plugin (--baseline)
        env["LAMMPS_PLUGIN_PATH"] = str(Path(plugin).resolve().parent)
    proc = subprocess.run(cmd, cwd=workdir, env=env, text=True, capture_output=True)
    if proc.returncode != 0:
        raise RuntimeError(proc.stdout[-3000:] + proc.stderr[-2000:])
    return proc.stdout


def common(newton="off"):
    return f"""
units si
atom_style sphere
boundary p p p
newton {newton}
comm_modify vel yes
"""


def make_packing(n: int, workdir: Path) -> Path:
    """Random loose gas, then shrunk with fix deform under frictionless damped contacts."""
    data = workdir / f"pack{n}.data"
    if data.exists():
        return data
    # <r^3> of dN/dr ~ r^-3 on [a, 3a] is 4.5 a^3
    # size the box for a loose 4% volume fraction, so that random insertion succeeds
    mean_r3 = (2 * RMIN**2 * (3 * RMIN) ** 2 / ((3 * RMIN) ** 2 - RMIN**2)) * (3 * RMIN - RMIN)
    vol = n * 4 / 3 * math.pi * mean_r3 / 0.04
    L = vol ** (1 / 3)
    target = (n * 4 / 3 * math.pi * mean_r3 / 0.69) ** (1 / 3)
    mass = RHO * 4 / 3 * math.pi * RMIN**3
    tau = math.pi * math.sqrt(mass / 2 / KN)
    dt = tau / 40
    deck = common() + f"""
region box block 0 {L} 0 {L} 0 {L}
create_box 1 box
create_atoms 1 random {n} 12345 box overlap {6 * RMIN} maxtry 1000
# radii from dN/dr ~ r^-3 on [r_min, 3 r_min] by inverse transform sampling of a per-id hash
variable u atom (sin(id*12.9898)*43758.5453)-floor(sin(id*12.9898)*43758.5453)
variable r atom {RMIN}/sqrt(1-v_u*(1-1/9))
variable d atom 2*v_r
set group all diameter v_d
set group all density {RHO}
pair_style rubble overlap_stop 0.5 overlap_warn 0.5
pair_coeff * * kn {KN} mu_s 0 beta 0 c 0 eps_n 0.2 eps_s 0.2
neighbor {0.3 * RMIN} bin
timestep {dt}
fix 1 all nve/sphere
fix 2 all viscous {1e-3 * mass / dt}
fix 3 all deform 1 x final 0 {target} y final 0 {target} z final 0 {target} remap x
thermo 2000
run 30000
unfix 3
run 2000
write_data {data}
"""
    run(deck, workdir, name="in.pack")
    return data


def pair_block(kind: str) -> str:
    if kind in ("rubble", "rubble-baseline"):
        return ("pair_style rubble dt_warn 0 overlap_stop 0.3 overlap_warn 0.3\n"
                f"pair_coeff * * kn {KN} mu_s 0.5 beta 0.5 c 50")
    if kind == "rubble-lean":
        return ("pair_style rubble dt_warn 0 overlap_stop 0.3 overlap_warn 0.3\n"
                f"pair_coeff * * kn {KN} mu_s 0.5 beta 0 c 0")
    if kind == "granular":
        kt = 2 / 7 * KN
        return ("pair_style granular\n"
                f"pair_coeff * * hooke {KN} 0.55 damping coeff_restitution "
                f"tangential linear_history {kt} 1.0 0.5 "
                f"rolling sds {KN * 1e-7} 0.0 1.3 twisting sds {kt * 1e-7} 0.0 0.5")
    if kind == "gran/hooke/history":
        return f"pair_style gran/hooke/history {KN} {2 / 7 * KN} 10.0 5.0 0.5 1\npair_coeff * *"
    raise ValueError(kind)


def timing(out: str):
    loop = re.search(r"Loop time of ([\d.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", out)
    pair = re.search(r"^Pair\s+\|\s+([\d.eE+-]+)\s+\|\s+([\d.eE+-]+)", out, re.M)
    cpu = re.search(r"^([\d.]+)% CPU use", out, re.M)
    t, steps, atoms = float(loop[1]), int(loop[3]), int(loop[4])
    tp = float(pair[2]) if pair else float("nan")
    return t, tp, steps, atoms, float(cpu[1]) / 100 if cpu else float("nan")


# tau/50 of the lightest pair
DT = math.pi * math.sqrt(RHO * 4 / 3 * math.pi * RMIN**3 / 2 / KN) / 50


def scene(kind, data):
    """The benchmark scene with one pair style: same packing, neighbour settings and step."""
    return common() + f"""
read_data {data}
{pair_block(kind)}
neighbor {0.3 * RMIN} bin
timestep {DT}
fix 1 all nve/sphere
"""


def bench(kind, data, steps, workdir, nprocs=1, baseline=None):
    deck = scene(kind, data) + f"""
compute n all contact/atom
compute nc all reduce sum c_n
thermo_style custom step c_nc
thermo {steps}
run 200
run {steps}
"""
    out = run(deck, workdir, nprocs=nprocs, name=f"in.{kind.replace('/', '_')}",
              plugin=baseline if kind == "rubble-baseline" else None)
    t, tp, st, atoms, cpu = timing(out[out.rfind("Loop time"):])    # the timed (second) run
    m = re.findall(r"^\s+\d+\s+([\d.eE+-]+)\s*$", out, re.M)
    contacts = float(m[-1]) / 2 if m else float("nan")
    return {"kind": kind, "nprocs": nprocs, "loop": t, "pair": tp, "steps": st, "atoms": atoms,
            "cpu": cpu, "contacts_per_atom": 2 * contacts / atoms}


PAIR_CLASS = {"rubble": "PairRubble", "rubble-lean": "PairRubble", "granular": "PairGranular",
              "gran/hooke/history": "PairGranHookeHistory"}


def instructions(kind, data, steps, workdir):
    """Instructions executed inside the pair's compute() (callees included) under callgrind:
    a count that does not depend on what else the machine is doing."""
    import shutil

    if not shutil.which("valgrind"):
        return float("nan")
    deck = scene(kind, data) + f"run {steps}\n"
    name = kind.replace("/", "_")
    p = workdir / f"in.cg.{name}"
    p.write_text(deck)
    out = workdir / f"cg.{name}.out"
    cmd = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
           f"--toggle-collect=LAMMPS_NS::{PAIR_CLASS[kind]}::compute(int, int)"]
    cmd += runtime.lmp_command(1) + ["-in", str(p), "-log", "none"]
    subprocess.run(cmd, cwd=workdir, env=runtime.lmp_environment(), capture_output=True)
    for line in out.read_text().splitlines():
        if line.startswith("summary:") or line.startswith("totals:"):
            return float(line.split()[1])
    return float("nan")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="5,000 particles, 1,000 steps")
    ap.add_argument("-n", type=int, default=None, help="particles (default 20000, quick 5000)")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--repeat", type=int, default=1,
                    help="interleaved rounds of all the runs; medians are printed (default 1)")
    ap.add_argument("--workdir", default=None, help="keep the packing here (default: temp dir)")
    ap.add_argument("--instructions", action="store_true",
                    help="also count instructions per atom-step under callgrind (load-independent)")
    ap.add_argument("--baseline", default=None, metavar="PLUGIN",
                    help="also run rubble (all five parts) with this other rubbleplugin.so, on 1 "
                         "and 2 ranks in every round, and print this build's ratio to it")
    a = ap.parse_args(argv)
    if a.baseline and not Path(a.baseline).is_file():
        ap.error(f"--baseline {a.baseline}: no such file")
    n = a.n or (5000 if a.quick else 20000)
    steps = a.steps or (1000 if a.quick else 2000)
    work = Path(a.workdir or tempfile.mkdtemp(prefix="rubble-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    data = make_packing(n, work)
    print(f"packing of {n} particles ready ({time.time() - t0:.0f} s): {data}")
    # interleaved rounds (each style once per round, 1 rank then 2), medians over the rounds:
    # a load that comes and goes on a shared machine then shows as spread, not as a bias
    plan = [(k, 1) for k in ("rubble", "rubble-lean", "granular", "gran/hooke/history")] + \
        [("rubble", 2), ("gran/hooke/history", 2)]
    if a.baseline:
        plan[1:1] = [("rubble-baseline", 1)]
        plan.insert(plan.index(("rubble", 2)) + 1, ("rubble-baseline", 2))
    runs = {key: [] for key in plan}
    for _ in range(a.repeat):
        for k, p in plan:
            runs[(k, p)].append(bench(k, data, steps, work, nprocs=p, baseline=a.baseline))

    def median_row(key):
        rs = runs[key]
        out = dict(rs[0])
        for f in ("loop", "pair", "cpu"):
            out[f] = float(np.median([r[f] for r in rs]))
        out["pair_all"] = [r["pair"] for r in rs]
        return out

    rows = [median_row(key) for key in plan]
    ref = {r["kind"]: r for r in rows if r["nprocs"] == 1}
    ghh_at = {r["nprocs"]: r for r in rows if r["kind"] == "gran/hooke/history"}
    print(f"\n{n} particles, {steps} steps, contacts per particle "
          f"{ref['rubble']['contacts_per_atom']:.2f}; medians of {a.repeat} interleaved round(s)")
    print(f"{'pair style':<34}{'ranks':>6}{'pair ns/atom-step':>19}{'step ns/atom-step':>19}"
          f"{'pair / granular':>17}{'x CPU use':>11}{'/ g/h/h':>9}{'/ g/h/h each round':>24}")
    for r in rows:
        ns_pair = r["pair"] / (r["atoms"] * r["steps"]) * 1e9 * r["nprocs"]
        ns_step = r["loop"] / (r["atoms"] * r["steps"]) * 1e9
        ratio = r["pair"] * r["nprocs"] / ref["granular"]["pair"]
        # on a shared machine: the pair time scaled by the loop's CPU share (LAMMPS' "% CPU
        # use"), and its ratio to gran/hooke/history's on as many ranks, both less sensitive
        # to other jobs
        ns_cpu = ns_pair * r["cpu"]
        ghh = ghh_at[r["nprocs"]]
        ghh_cpu = ghh["pair"] * ghh["nprocs"] * ghh["cpu"] / (ghh["atoms"] * ghh["steps"]) * 1e9
        each = " ".join(f"{x / y:.2f}" for x, y in zip(r["pair_all"], ghh["pair_all"]))
        label = {"rubble": "rubble (all five parts)", "rubble-lean": "rubble beta=0 c=0",
                 "granular": "granular hooke/linear_history/sds/sds",
                 "gran/hooke/history": "gran/hooke/history",
                 "rubble-baseline": "rubble (all five), --baseline"}[r["kind"]]
        print(f"{label:<34}{r['nprocs']:>6}{ns_pair:>19.1f}{ns_step:>19.1f}{ratio:>17.2f}"
              f"{ns_cpu:>11.1f}{ns_cpu / ghh_cpu:>9.2f}{each:>24}")
    r1 = ref["rubble"]
    r2 = [r for r in rows if r["nprocs"] == 2 and r["kind"] == "rubble"][0]
    print(f"\nrubble speed-up 2 ranks over 1 (loop time): {r1['loop'] / r2['loop']:.2f}x")
    print(f"rubble lean kernel / full kernel (pair time): {ref['rubble-lean']['pair'] / r1['pair']:.2f}")
    if a.baseline:
        for p in (1, 2):
            new, base = runs[("rubble", p)], runs[("rubble-baseline", p)]
            each = " ".join(f"{x['pair'] / y['pair']:.3f}" for x, y in zip(new, base))
            med = np.median([x["pair"] for x in new]) / np.median([y["pair"] for y in base])
            print(f"rubble, this build / --baseline build, {p} rank(s) (pair time): "
                  f"{med:.3f} (each round {each})")
    # each contact is stored by both of its atoms: partner id (tagint, 4 bytes with
    # LAMMPS_SMALLBIG) plus 10 doubles (sliding 3, rolling 3, twisting 1, normal 3)
    print("history per contact: 2 copies x (4 + 10 x 8) bytes = 168 bytes "
          "(plus per-atom capacity slack, grown by 1.5x when an atom needs more)")
    print("(pair ns/atom-step for 2 ranks is rank-seconds: pair time x ranks; 'x CPU use' is that\n"
          " times the run's CPU share, and '/ g/h/h' its ratio to gran/hooke/history's on as many\n"
          " ranks; the last column the plain pair-time ratio of each round)")
    if a.instructions:
        nsteps = 50
        print(f"\ninstructions per atom-step in the pair compute (callgrind, {nsteps} steps):")
        counts = {k: instructions(k, data, nsteps, work) for k in
                  ("rubble", "rubble-lean", "granular", "gran/hooke/history")}
        for k, c in counts.items():
            per = c / (n * (nsteps + 1))
            print(f"  {k:<22}{per:>10.0f}   ratio to granular {c / counts['granular']:.2f}")


if __name__ == "__main__":
    main()
