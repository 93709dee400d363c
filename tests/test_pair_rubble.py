"""pair_style rubble against analytic contact mechanics (SPEC section 2).

Each case is a tiny system whose answer is known in closed form: the damped linear oscillator
for impacts, the Coulomb cap for sliding, the spring-slider laws for rolling and twisting, the
pull-off force for cohesion, rigid-body invariance, energy balance, and agreement between MPI
decompositions and across restarts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from conftest import lammps_error, run_lammps
from rubble.io import read_dump, read_thermo_yaml

RHO = 3000.0
CONTACT_COLS = ("id1 id2 cx cy cz nx ny nz overlap fn fn_tot ftx fty ftz mrx mry mrz "
                "mtx mty mtz area sn slide roll twist fx fy fz").split()


def contact_dump_lines(every: int, fname: str = "contacts.dump") -> str:
    """Deck lines that dump every contact of pair rubble with named columns."""
    idx = " ".join(f"c_cc[{k + 1}]" for k in range(len(CONTACT_COLS)))
    return (f"compute cc all rubble/contacts\n"
            f"dump dc all local {every} {fname} {idx}\n"
            f"dump_modify dc colname {' '.join(f'{k + 1} {c}' for k, c in enumerate(CONTACT_COLS))}\n"
            f"dump_modify dc format float %.17g\n")


def header(box=1.0, ntypes=1, extra=""):
    return f"""
units si
atom_style sphere
atom_modify map array
boundary f f f
newton off
comm_modify vel yes
region box block {-box} {box} {-box} {box} {-box} {box}
create_box {ntypes} box
{extra}
"""


def mass(r):
    return RHO * 4.0 / 3.0 * math.pi * r**3


def tau_of(mstar, kn, eps):
    le = math.log(eps)
    return math.pi * math.sqrt(mstar / kn * (1.0 + le * le / math.pi**2))


# --------------------------------------------------------------------------- 1. head-on impact


@pytest.mark.parametrize("r1,r2", [(0.01, 0.01), (0.01, 0.02)])
def test_head_on_restitution_and_duration(tmp_path, r1, r2):
    kn, eps = 1.0e6, 0.55
    m1, m2 = mass(r1), mass(r2)
    mstar = m1 * m2 / (m1 + m2)
    tau = tau_of(mstar, kn, eps)
    dt = tau / 2000.0
    for vrel in (0.02, 0.2, 2.0):
        gap = 0.05 * vrel * tau
        # equal and opposite momenta, so the centre of mass stays at rest
        v1 = vrel * m2 / (m1 + m2)
        v2 = -vrel * m1 / (m1 + m2)
        nsteps = int(1.6 * tau / dt)
        script = header(box=1.0) + f"""
create_atoms 1 single {-r1 - gap / 2} 0 0
create_atoms 1 single {r2 + gap / 2} 0 0
set atom 1 diameter {2 * r1} density {RHO}
set atom 2 diameter {2 * r2} density {RHO}
set atom 1 vx {v1}
set atom 2 vx {v2}
pair_style rubble
pair_coeff * * kn {kn} mu_s 0.5 beta 0.5 c 0 eps_n {eps}
neighbor {0.2 * r1} bin
timestep {dt}
fix 1 all nve/sphere
variable x1 equal x[1]
variable x2 equal x[2]
variable u1 equal vx[1]
variable u2 equal vx[2]
thermo_style custom step v_x1 v_x2 v_u1 v_u2
thermo_modify line yaml format float %.17g
thermo 1
run {nsteps}
"""
        run_lammps(script, tmp_path)
        th = read_thermo_yaml(tmp_path / "log.lammps")[-1]
        d = th["v_x2"] - th["v_x1"]
        touching = d < r1 + r2
        k = np.nonzero(touching)[0]
        assert len(k) > 100, "the spheres never touched"
        assert k[-1] < len(d) - 1, "the contact did not end within the run"
        # sub-step crossing times by linear interpolation of the centre distance
        def cross(i0):
            s = (r1 + r2 - d[i0]) / (d[i0 + 1] - d[i0])
            return (i0 + s) * dt
        t_in = cross(k[0] - 1)
        t_out = cross(k[-1])
        u_before = th["v_u2"][0] - th["v_u1"][0]
        u_after = th["v_u2"][-1] - th["v_u1"][-1]
        e = -u_after / u_before
        print(f"r2={r2} vrel={vrel} e={e:.6f} dur/tau={(t_out - t_in) / tau:.6f}")
        assert e == pytest.approx(eps, rel=5e-3), f"restitution at vrel={vrel}"
        assert t_out - t_in == pytest.approx(tau, rel=1e-2), f"duration at vrel={vrel}"
