"""`rubble demo`: the small default scene, run with the plugin, and its result.

Until the spin-up driver lands this is a self-gravitating cloud of 400 boulders collapsing into
a rubble pile (pair rubble + fix gravity/tree), summarised from its YAML thermo output.
"""

from __future__ import annotations

import math
import textwrap
import time
from pathlib import Path

import numpy as np

from . import io, runtime

DECK = """
units si
atom_style sphere
atom_modify map array
boundary m m m
newton off
comm_modify vel yes
region box block -400 400 -400 400 -400 400
create_box 1 box
region cloud sphere 0 0 0 150
create_atoms 1 random 400 7345 cloud overlap 22 maxtry 1000
set group all diameter 20
set group all density 3300
velocity all set 0 0 0
pair_style rubble
pair_coeff * * kn 4e7 mu_s 0.5 beta 0.5 c 0 eps_n 0.3 eps_s 0.3
fix grav all gravity/tree theta 0.5
fix_modify grav energy yes
neighbor 4 bin
timestep 0.025
fix nve all nve/sphere
compute cc all rubble/contacts
compute n all reduce sum c_cc
compute rg all gyration
variable cn equal c_n/count(all)
thermo_style custom step time ke pe c_rg v_cn
thermo_modify line yaml format float %.8g norm no
thermo 10000
run 240000
write_dump all custom demo.dump id x y z vx vy vz radius modify format float %.8g
"""


def main(outdir: str = "demo-output", nprocs: int = 1) -> int:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    deck = out / "in.demo"
    deck.write_text(textwrap.dedent(DECK))
    print(f"rubble demo: 400 boulders (r = 10 m) collapsing under self-gravity, in {out}/")
    t0 = time.time()
    runtime.run_deck(deck, nprocs=nprocs, cwd=out)
    wall = time.time() - t0
    th = io.read_thermo_yaml(out / "log.lammps")[-1]
    rg = th["c_rg"]
    cn = th["v_cn"]
    print(f"  wall time             : {wall:.1f} s on {nprocs} rank(s)")
    print(f"  radius of gyration    : {rg[0]:.1f} m -> {rg[-1]:.1f} m")
    print(f"  contacts per particle : {cn[0]:.2f} -> {cn[-1]:.2f}")
    print(f"  kinetic energy        : max {th['KinEng'].max():.3e} J, final {th['KinEng'][-1]:.3e} J")
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(9, 3.5))
        ax[0].plot(th["Time"], rg)
        ax[0].set_xlabel("time (s)")
        ax[0].set_ylabel("radius of gyration (m)")
        ax[1].plot(th["Time"], cn)
        ax[1].set_xlabel("time (s)")
        ax[1].set_ylabel("contacts per particle")
        fig.tight_layout()
        fig.savefig(out / "demo.png", dpi=120)
        print(f"  plot                  : {out / 'demo.png'}")
    except ImportError:
        pass
    return 0
