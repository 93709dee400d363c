"""pair_style rubble against analytic contact mechanics (docs/model.md eqs. 1-11; Zhang et al.
2018, ApJ 857, 15, Sect. 2).

Each case is a tiny system whose answer is known in closed form: the damped linear oscillator
for impacts, the Coulomb cap for sliding, the spring-slider laws for rolling and twisting, the
pull-off force for cohesion, rigid-body invariance, energy balance, and agreement between MPI
decompositions and across restarts.
"""

from __future__ import annotations

import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from conftest import lammps_error, needs_lammps, run_lammps
from rubble.analysis.contacts import CONTACT_COLUMNS, contact_dump_commands
from rubble.io import read_dump, read_thermo_yaml

pytestmark = pytest.mark.lammps

RHO = 3000.0
CONTACT_COLS = CONTACT_COLUMNS


def contact_dump_lines(every: int, fname: str = "contacts.dump") -> str:
    """Deck lines that dump every contact of pair rubble with named columns."""
    return contact_dump_commands(every, fname, fmt="%.17g")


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
        def cross(i0, d=d):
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


# --------------------------------------------------------------------------- 2-4. caps, stiffness

def kinematic_pair(tmp_path, r, delta, kn, mu_s, beta, vel=(0, 0, 0), omega=(0, 0, 0),
                   nsteps=2000, dt=1e-6, every=10, extra_coeff="", slip="truncate"):
    """Two spheres held at a fixed overlap along x (no integrator), sphere 2 given a
    prescribed velocity and spin; returns the contact records over time. The sliding rule is
    the truncated spring of eq. (4a), whose force on the cap has a closed form."""
    script = header(box=1.0) + f"""
create_atoms 1 single {-r} 0 0
create_atoms 1 single {r - delta} 0 0
set group all diameter {2 * r} density {RHO}
set atom 2 vx {vel[0]} vy {vel[1]} vz {vel[2]} omega {omega[0]} {omega[1]} {omega[2]}
pair_style rubble dt_stop 0 dt_warn 0 slip {slip}
pair_coeff * * kn {kn} mu_s {mu_s} beta {beta} c 0 {extra_coeff}
neighbor {0.2 * r} bin
timestep {dt}
{contact_dump_lines(every)}
run {nsteps}
"""
    run_lammps(script, tmp_path)
    frames = read_dump(tmp_path / "contacts.dump")
    t = np.array([f.timestep for f in frames]) * dt
    return t, {c: np.array([f[c][0] for f in frames]) for c in CONTACT_COLS}


def test_sliding_cap_and_spring(tmp_path):
    r, delta, kn, mu = 0.01, 1e-4, 1e6, 0.4
    ks = 2.0 / 7.0 * kn
    v0 = 0.1
    t, c = kinematic_pair(tmp_path, r, delta, kn, mu, 0.0, vel=(0, v0, 0), nsteps=3000)
    fn = c["fn"]
    assert np.allclose(fn, kn * delta, rtol=1e-12)
    ft = np.hypot(c["fty"], c["ftz"])
    cap = mu * kn * delta
    # sticking: spring force grows as k_S v0 t (plus the constant dashpot term)
    stick = ft < 0.9 * cap
    slope = np.polyfit(t[stick][2:], ft[stick][2:], 1)[0]
    assert slope == pytest.approx(ks * v0, rel=1e-6)
    # sliding: capped at mu_S |F_N|, flagged
    slide = c["slide"] > 0
    assert slide.sum() > 10
    assert np.allclose(ft[slide], cap, rtol=5e-3)
    assert np.all(ft <= cap * (1 + 1e-12))
    # the tangential force on sphere 1 points along the motion of sphere 2
    assert np.all(c["fty"][1:] > 0)


def test_rolling_stiffness_and_cap(tmp_path):
    r, delta, kn, mu, beta = 0.01, 1e-4, 1e6, 0.5, 0.5
    R = r / 2
    kr = kn * (beta * R) ** 2
    w0 = 50.0
    t, c = kinematic_pair(tmp_path, r, delta, kn, mu, beta, omega=(0, 0, w0), nsteps=4000,
                          extra_coeff="mu_s 1e6")
    m = c["mrz"]
    assert np.allclose(c["mrx"], 0, atol=1e-14) and np.allclose(c["mry"], 0, atol=1e-14)
    cap = 1.3 * beta * R * kn * delta
    stick = np.abs(m) < 0.9 * cap
    slope = np.polyfit(t[stick][2:], m[stick][2:], 1)[0]
    assert slope == pytest.approx(kr * w0, rel=1e-6)
    roll = c["roll"] > 0
    assert roll.sum() > 10
    assert np.allclose(np.abs(m[roll]), cap, rtol=1e-9)
    # below the cap the dashpot C_R w_R adds to the spring; the spring itself never exceeds it
    le = math.log(0.55)
    cr = -2 * le * math.sqrt(mass(r) / 2 * kn / (math.pi**2 + le * le)) * (beta * R) ** 2
    assert np.all(np.abs(m) - cr * w0 <= cap * (1 + 1e-9))


def test_twisting_stiffness_and_cap(tmp_path):
    r, delta, kn, mu, beta = 0.01, 1e-4, 1e6, 0.5, 0.5
    R = r / 2
    ks = 2.0 / 7.0 * kn
    kt = 2 * ks * (beta * R) ** 2
    w0 = 50.0
    t, c = kinematic_pair(tmp_path, r, delta, kn, mu, beta, omega=(w0, 0, 0), nsteps=4000)
    m = c["mtx"]
    cap = 1.05 * beta * R * mu * kn * delta
    stick = np.abs(m) < 0.9 * cap
    slope = np.polyfit(t[stick][2:], m[stick][2:], 1)[0]
    assert slope == pytest.approx(kt * w0, rel=1e-6)
    tw = c["twist"] > 0
    assert tw.sum() > 10
    assert np.allclose(np.abs(m[tw]), cap, rtol=1e-9)
    # spinning about n loads neither the sliding nor the rolling spring
    assert np.allclose(c["mrx"], 0, atol=1e-15) and np.allclose(c["fty"], 0, atol=1e-15)


def test_stick_oscillation_frequency(tmp_path):
    """Sphere 2 pressed on a frozen sphere 1 and nudged sideways oscillates at
    omega^2 = k_S (1/m + l^2/I) while it sticks (rolling and twisting off)."""
    r, kn = 0.01, 1e6
    ks = 2.0 / 7.0 * kn
    m = mass(r)
    I = 0.4 * m * r * r
    F = 2.0
    delta = F / kn
    l = r - delta / 2
    w_expect = math.sqrt(ks * (1.0 / m + l * l / I))
    period = 2 * math.pi / w_expect
    dt = period / 400
    script = header(box=1.0) + f"""
create_atoms 1 single {-r} 0 0
create_atoms 1 single {r - delta} 0 0
set group all diameter {2 * r} density {RHO}
set atom 2 vy 1e-4
group one id 1
group two id 2
pair_style rubble
pair_coeff * * kn {kn} mu_s 10 beta 0 c 0 eps_n 0.3 eps_s 1.0
neighbor {0.2 * r} bin
timestep {dt}
fix push two addforce {-F} 0 0
fix f1 one freeze
fix 1 two nve/sphere
{contact_dump_lines(1)}
run {int(6 * period / dt)}
"""
    run_lammps(script, tmp_path)
    frames = read_dump(tmp_path / "contacts.dump")
    fty = np.array([f["fty"][0] for f in frames])
    tt = np.array([f.timestep for f in frames]) * dt
    s = np.sign(fty)
    idx = np.nonzero(s[1:] * s[:-1] < 0)[0]
    tc = tt[idx] - fty[idx] * (tt[idx + 1] - tt[idx]) / (fty[idx + 1] - fty[idx])
    measured = 2 * np.mean(np.diff(tc))
    assert measured == pytest.approx(period, rel=5e-3)


# --------------------------------------------------------------------------- 5. cohesion

def test_cohesion_pull_off_and_recontact(tmp_path):
    r, kn, beta, coh = 0.01, 1e6, 0.5, 1.0e5
    R = r / 2
    area = 4 * (beta * R) ** 2
    fc = coh * area
    m = mass(r)
    tau = tau_of(m / 2, kn, 0.55)
    dt = tau / 50
    t_ramp = 600 * tau
    rate = 1.25 * fc / t_ramp
    n1 = int(t_ramp / dt)
    d0 = fc / kn
    script = header(box=1.0) + f"""
create_atoms 1 single {-r + d0 / 2} 0 0
create_atoms 1 single {r - d0 / 2} 0 0
set group all diameter {2 * r} density {RHO}
group one id 1
group two id 2
pair_style rubble
pair_coeff * * kn {kn} mu_s 0.5 beta {beta} c {coh}
neighbor {0.5 * r} bin
timestep {dt}
fix 1 all nve/sphere
variable F equal {rate}*elapsed*dt
variable mF equal -v_F
fix pull2 two addforce v_F 0 0
fix pull1 one addforce v_mF 0 0
variable x1 equal x[1]
variable x2 equal x[2]
thermo_style custom step v_x1 v_x2 v_F
thermo_modify line yaml format float %.17g
thermo 5
{contact_dump_lines(5)}
run {n1}
# push them back together: cohesion must act again on re-contact
unfix pull1
unfix pull2
velocity all set 0 0 0
fix push2 two addforce {-0.2 * fc} 0 0
fix push1 one addforce {0.2 * fc} 0 0
run {int(4000 * tau / dt)}
"""
    run_lammps(script, tmp_path, timeout=900)
    th = read_thermo_yaml(tmp_path / "log.lammps")
    first = th[0]
    d = first["v_x2"] - first["v_x1"]
    apart = np.nonzero(d > 2 * r)[0]
    assert len(apart), "the spheres never separated"
    k = apart[0]
    assert np.all(d[k:] > 2 * r), "separated spheres touched again while pulled apart"
    f_sep = first["v_F"][k]
    assert f_sep == pytest.approx(fc, rel=1e-2)
    frames = read_dump(tmp_path / "contacts.dump")
    during = [f for f in frames if f.timestep <= first["Step"][k - 1] and len(f)]
    sn = np.array([f["sn"][0] for f in during])
    assert sn.min() == pytest.approx(-coh, rel=1e-2)
    coh_part = np.array([f["fn"][0] - f["fn_tot"][0] for f in during])
    assert np.allclose(coh_part, fc, rtol=1e-12)
    # after separation: no contact records until they are pushed back
    step_apart = first["Step"][k]
    between = [f for f in frames if step_apart < f.timestep <= first["Step"][-1]]
    assert all(len(f) == 0 for f in between)
    # re-contact under a push of 0.2 F_C: cohesion present again, and the pair ends bonded
    second = th[1]
    d2 = second["v_x2"] - second["v_x1"]
    assert d2[-1] < 2 * r
    later = [f for f in frames if f.timestep > second["Step"][0] and len(f)]
    assert later, "no contact after pushing the spheres together again"
    assert np.allclose([f["fn"][0] - f["fn_tot"][0] for f in later], fc, rtol=1e-12)
    # at rest the spring carries cohesion plus push: k_N delta = 1.2 F_C
    assert later[-1]["overlap"][0] * kn == pytest.approx(1.2 * fc, rel=2e-2)


# --------------------------------------------------------------------------- 6. objectivity

def test_rigid_rotation_loads_no_spring(tmp_path):
    r, kn = 0.01, 1e6
    # a hexagonal cluster: centre plus six neighbours, all overlapping by 0.5%
    s = 2 * r * 0.995
    pos = [(0, 0, 0)] + [(s * math.cos(k * math.pi / 3), s * math.sin(k * math.pi / 3), 0)
                         for k in range(6)]
    atoms = "\n".join(f"create_atoms 1 single {x + 0.013} {y - 0.007} {z + 0.002}"
                      for x, y, z in pos)
    period = 0.01
    dt = period / 20000
    script = header(box=1.0) + atoms + f"""
set group all diameter {2 * r} density {RHO}
pair_style rubble dt_stop 0 dt_warn 0
pair_coeff * * kn {kn} mu_s 0.5 beta 0.7 c 1000
neighbor {0.2 * r} bin
timestep {dt}
fix spin all move rotate 0.004 -0.002 0.001 0.3 -0.5 0.8 {period}
{contact_dump_lines(2000)}
run 20000
"""
    run_lammps(script, tmp_path)
    frames = read_dump(tmp_path / "contacts.dump")
    assert len(frames) == 11 and all(len(f) == 12 for f in frames)
    for f in frames:
        fn = f["fn"]
        ft = np.sqrt(f["ftx"] ** 2 + f["fty"] ** 2 + f["ftz"] ** 2)
        mr = np.sqrt(f["mrx"] ** 2 + f["mry"] ** 2 + f["mrz"] ** 2)
        mt = np.sqrt(f["mtx"] ** 2 + f["mty"] ** 2 + f["mtz"] ** 2)
        lever = 0.7 * r / 2
        assert np.all(ft / fn < 1e-9)
        assert np.all(mr / (lever * fn) < 1e-9)
        assert np.all(mt / (lever * fn) < 1e-9)
        assert np.allclose(fn, kn * 0.01 * r, rtol=1e-6)


def test_rigid_motion_of_unequal_pair_loads_no_spring(tmp_path):
    # radii 3:2: the lever-arm term of the rolling velocity (on by default) is objective too
    r1, r2, kn = 0.012, 0.008, 1e6
    period = 0.01
    script = header(box=1.0) + f"""
create_atoms 1 single 0.013 -0.007 0.002
create_atoms 1 single {0.013 + (r1 + r2) * 0.995} -0.007 0.002
set atom 1 diameter {2 * r1} density {RHO}
set atom 2 diameter {2 * r2} density {RHO}
pair_style rubble dt_stop 0 dt_warn 0
pair_coeff * * kn {kn} mu_s 0.5 beta 0.7 c 1000
neighbor {0.2 * r2} bin
timestep {period / 20000}
fix spin all move rotate 0.004 -0.002 0.001 0.3 -0.5 0.8 {period}
{contact_dump_lines(2000)}
run 20000
"""
    run_lammps(script, tmp_path)
    frames = read_dump(tmp_path / "contacts.dump")
    assert len(frames) == 11 and all(len(f) == 1 for f in frames)
    lever = 0.7 * r1 * r2 / (r1 + r2)
    for f in frames:
        fn = f["fn"]
        for m in (("ftx", "fty", "ftz"), ("mrx", "mry", "mrz"), ("mtx", "mty", "mtz")):
            size = np.sqrt(sum(f[c] ** 2 for c in m))
            assert np.all(size / (fn * (1.0 if m[0] == "ftx" else lever)) < 1e-9), m


def _rotation(axis, angle):
    u = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def test_loaded_springs_turn_with_a_rigidly_rotating_pair(tmp_path):
    # eq. (9): sliding, rolling and twisting springs are loaded (sphere 2 spins in place against
    # sphere 1), then the pair turns rigidly once about an axis oblique to its normal in 20,000
    # steps. In the turning frame every spring must keep its vector. The transport by the
    # minimal rotation n0 -> n and a turn by the mean spin errs by O(dt^2) per turn (~1e-8
    # here); a projection on the new plane with a first-order turn drifts by O(dt) (~5e-4).
    r, kn, period, nturn = 0.01, 1e6, 0.01, 20000
    dt = period / nturn
    x2 = 2 * r * 0.995
    axis = (0.3, -0.5, 0.8)
    script = header(box=1.0) + f"""
create_atoms 1 single 0 0 0
create_atoms 1 single {x2} 0 0
set group all diameter {2 * r} density {RHO}
pair_style rubble dt_stop 0 dt_warn 0
pair_coeff * * kn {kn} mu_s 0.5 beta 0.7 c 0
neighbor {0.2 * r} bin
timestep {dt}
group one id 1
group two id 2
fix hold one move linear 0 0 0
fix spin two move rotate {x2} 0 0 0.3 1 0.5 0.5
run 40
unfix hold
unfix spin
fix turn all move rotate {x2 / 2} 0 0 {axis[0]} {axis[1]} {axis[2]} {period}
{contact_dump_lines(nturn // 4)}
run {nturn}
"""
    run_lammps(script, tmp_path)
    frames = [f for f in read_dump(tmp_path / "contacts.dump") if f.timestep > 40]
    assert [f.timestep for f in frames] == [5000, 10000, 15000, 20000]
    fn = frames[0]["fn"][0]
    assert fn == pytest.approx(kn * 0.005 * 2 * r, rel=1e-6)
    body = []
    for f in frames:
        back = _rotation(axis, -2 * math.pi * (f.timestep - 40) / nturn)
        vecs = [np.array([f[c + "x"][0], f[c + "y"][0], f[c + "z"][0]]) for c in ("n", "ft", "mr", "mt")]
        body.append([back @ v for v in vecs])
    n0, ft0, mr0, mt0 = body[0]
    # all three springs are loaded, below their caps (no dashpot under rigid motion)
    assert np.linalg.norm(ft0) > 1e-3 * fn and np.linalg.norm(mr0) > 1e-3 * fn * 0.7 * r / 2
    assert np.linalg.norm(mt0) > 1e-3 * fn * 0.7 * r / 2
    assert not any(f["slide"][0] or f["roll"][0] or f["twist"][0] for f in frames)
    for n, ft, mr, mt in body[1:]:
        assert np.linalg.norm(n - n0) < 1e-9    # the frame is the pair's
        for v, v0 in ((ft, ft0), (mr, mr0), (mt, mt0)):
            assert np.linalg.norm(v - v0) < 1e-7 * np.linalg.norm(v0)


@pytest.mark.parametrize("lever_term", ["yes", "no"])
def test_rolling_velocity_lever_arm_term(tmp_path, lever_term):
    # sphere 2 (radius 2/3 of sphere 1) slides past sphere 1 without spin, both moved by fix
    # move: the rolling velocity is (l_1 - l_2)/(2 l_1 l_2) n x u_S alone, so after one step the
    # rolling moment on 1 is k_R w_R dt + C_R w_R (closed form from the dumped geometry); with
    # roll_lever no it is zero
    r1, r2, kn, beta, eps, dt, v = 0.012, 0.008, 1e5, 0.5, 0.55, 1e-7, 0.3
    m1, m2 = mass(r1), mass(r2)
    script = header(box=1.0) + f"""
create_atoms 1 single 0 0 0
create_atoms 1 single {r1 + r2 - 1e-4} 0 0
set atom 1 diameter {2 * r1} density {RHO}
set atom 2 diameter {2 * r2} density {RHO}
pair_style rubble dt_stop 0 dt_warn 0 roll_lever {lever_term}
pair_coeff * * kn {kn} mu_s 1.0 beta {beta} c 0 eps_n {eps} mu_r 100
neighbor {0.2 * r2} bin
timestep {dt}
group one id 1
group two id 2
fix m1 one move linear 0 0 0
fix m2 two move linear 0 {v} 0
{contact_dump_lines(1)}
run 1
"""
    run_lammps(script, tmp_path)
    f = read_dump(tmp_path / "contacts.dump")[-1]
    assert f.timestep == 1 and len(f) == 1
    n = np.array([f["nx"][0], f["ny"][0], f["nz"][0]])
    d = r1 + r2 - f["overlap"][0]
    l1 = (r1 * r1 - r2 * r2 + d * d) / (2 * d)
    l2 = d - l1
    u = np.array([0.0, v, 0.0])
    us = u - u.dot(n) * n
    w = (l1 - l2) / (2 * l1 * l2) * np.cross(n, us)
    br = beta * r1 * r2 / (r1 + r2)
    le = math.log(eps)
    cn = -2 * le * math.sqrt(m1 * m2 / (m1 + m2) * kn / (math.pi**2 + le * le))
    expect = kn * br**2 * w * dt + cn * br**2 * w
    mr = np.array([f["mrx"][0], f["mry"][0], f["mrz"][0]])
    if lever_term == "yes":
        assert np.linalg.norm(w) > 0
        assert np.allclose(mr, expect, rtol=1e-9, atol=1e-12 * np.linalg.norm(expect))
    else:
        assert np.all(mr == 0.0)


def rotation_matrix(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def test_same_contact_in_rotated_translated_frame(tmp_path):
    """Two copies of one sliding, rolling, twisting contact, the second rotated and translated:
    after 400 steps of motion their forces and torques agree after rotating back."""
    r1, r2, kn = 0.01, 0.015, 1e6
    Q = rotation_matrix((0.3, -0.7, 0.5), 1.234)
    shift = np.array([0.4, -0.3, 0.25])
    xa = np.array([[0.0, 0.0, 0.0], [r1 + r2 - 2e-4, 3e-4, -2e-4]])
    va = np.array([[0.01, -0.02, 0.005], [-0.03, 0.02, 0.01]])
    wa = np.array([[3.0, -1.0, 2.0], [-2.0, 4.0, 1.0]])
    lines = []
    for copy in range(2):
        for k in range(2):
            x = xa[k] if copy == 0 else Q @ xa[k] + shift
            v = va[k] if copy == 0 else Q @ va[k]
            w = wa[k] if copy == 0 else Q @ wa[k]
            aid = 2 * copy + k + 1
            lines.append(f"create_atoms 1 single {x[0]:.17g} {x[1]:.17g} {x[2]:.17g}")
            lines.append(f"set atom {aid} diameter {2 * (r1 if k == 0 else r2)} density {RHO}")
            lines.append(f"set atom {aid} vx {v[0]:.17g} vy {v[1]:.17g} vz {v[2]:.17g} "
                         f"omega {w[0]:.17g} {w[1]:.17g} {w[2]:.17g}")
    script = header(box=1.0) + "\n".join(lines) + f"""
pair_style rubble
pair_coeff * * kn {kn} mu_s 0.3 beta 0.6 c 2000
neighbor 0.002 bin
timestep 2e-7
fix 1 all nve/sphere
dump d all custom 400 atoms.dump id x y z fx fy fz tqx tqy tqz
dump_modify d format float %.17g
run 400
"""
    run_lammps(script, tmp_path)
    f = read_dump(tmp_path / "atoms.dump")[-1]
    F = f.columns_of("fx", "fy", "fz")
    T = f.columns_of("tqx", "tqy", "tqz")
    assert np.linalg.norm(F[0]) > 0
    for k in range(2):
        assert np.allclose(Q @ F[k], F[2 + k], rtol=0, atol=1e-9 * np.abs(F).max())
        assert np.allclose(Q @ T[k], T[2 + k], rtol=0, atol=1e-9 * np.abs(T).max())


# --------------------------------------------------------------------------- 7. energy

def gas_script(eps, mu, nsteps, seed=4321, steps_per_tau=100, every=50):
    r, kn = 0.01, 1e4
    m = mass(r)
    tau = tau_of(m / 2, kn, eps)
    dt = tau / steps_per_tau
    return f"""
units si
atom_style sphere
boundary p p p
newton off
comm_modify vel yes
region box block 0 0.12 0 0.12 0 0.12
create_box 1 box
create_atoms 1 random 40 {seed} box overlap {2.05 * r} maxtry 1000
set group all diameter {2 * r} density {RHO}
velocity all create 1.0 {seed} loop geom
variable vx atom 0.1*sin(id*12.9898)
variable vy atom 0.1*cos(id*78.233)
variable vz atom 0.1*sin(id*37.719+1.0)
variable wz atom 5.0*cos(id*3.3)
set group all vx v_vx vy v_vy vz v_vz omega 0 0 v_wz
pair_style rubble
pair_coeff * * kn {kn} mu_s {mu} beta 0.5 c 0 eps_n {eps} eps_s {eps} mu_r {mu} mu_t {mu}
neighbor 0.004 bin
timestep {dt}
fix 1 all nve/sphere
compute rot all erotate/sphere
{contact_dump_lines(every)}
variable etot equal ke+c_rot+pe
thermo_style custom step ke c_rot pe v_etot c_cc
thermo_modify line yaml format float %.17g norm no
thermo {every}
run {nsteps}
"""


def test_energy_conserved_without_damping(tmp_path):
    """With eps = 1 and no cap reached the springs are conservative; the only loss is the
    spring energy the model erases when a contact ends, which the pair tallies (c_cc)."""
    # the residual is first order in dt (5.3e-4 at tau/100, 7.1e-5 at tau/800)
    run_lammps(gas_script(1.0, 1e6, 320000, steps_per_tau=800, every=400), tmp_path)
    th = read_thermo_yaml(tmp_path / "log.lammps")[-1]
    e = th["v_etot"] + th["c_cc"]
    assert np.max(np.abs(e - e[0])) / e[0] < 1e-4
    # the erased part is real, and small against the kinetic energy
    assert 0 < th["c_cc"][-1] < 0.5 * e[0]
    # many collisions, with springs loaded
    frames = read_dump(tmp_path / "contacts.dump")
    pairs = {(int(a), int(b)) for f in frames for a, b in zip(f["id1"], f["id2"])}
    assert len(pairs) > 40
    assert np.max(th["PotEng"]) > 0


def test_energy_never_increases_with_damping(tmp_path):
    run_lammps(gas_script(0.55, 0.5, 40000), tmp_path)
    th = read_thermo_yaml(tmp_path / "log.lammps")[-1]
    e = th["v_etot"]
    assert e[-1] < 0.9 * e[0]
    # between contacts (no spring loaded anywhere) the energy can only have gone down
    free = th["PotEng"] == 0
    assert free.sum() > 50
    assert np.all(np.diff(e[free]) <= 1e-12 * e[0])


# --------------------------------------------------------------------------- 8. MPI, restart

def packing_script(nsteps, newton="off", tail=""):
    """500 polydisperse spheres on a slightly compressed fcc lattice, all touching, with
    deterministic per-id velocities and spins, run with cohesion, rolling and twisting on."""
    return f"""
units si
atom_style sphere
atom_modify map array
boundary f f f
newton {newton}
comm_modify vel yes
lattice fcc 0.0283 origin 0.25 0.25 0.25
region box block -1 6 -1 6 -1 6
create_box 1 box
region pack block 0 5 0 5 0 5
create_atoms 1 region pack
variable d atom 0.02*(1.0+0.04*sin(id*12.9898))
set group all diameter v_d
set group all density {RHO}
variable vx atom 0.02*sin(id*1.7)
variable vy atom 0.02*cos(id*2.3)
variable vz atom 0.02*sin(id*0.7+0.3)
variable wx atom 3.0*cos(id*0.9)
set group all vx v_vx vy v_vy vz v_vz omega v_wx 0 0
pair_style rubble
pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000
neighbor 0.004 bin
timestep 2e-6
fix 1 all nve/sphere
thermo 100
run {nsteps}
{tail}
"""


def final_dump(tmp_path, name):
    f = read_dump(tmp_path / name)[-1]
    return f.columns_of("x", "y", "z"), f.columns_of("fx", "fy", "fz", "tqx", "tqy", "tqz")


DUMP_LAST = ("write_dump all custom {name} id x y z fx fy fz tqx tqy tqz "
             "modify format float %.17g")


def test_one_and_two_ranks_agree(tmp_path):
    # atom ids from create_atoms depend on the decomposition: make the packing once, on 1 rank
    run_lammps(packing_script(0, tail=f"write_data {tmp_path / 'pack.data'}"), tmp_path)
    out = {}
    for np_ in (1, 2):
        d = tmp_path / f"np{np_}"
        d.mkdir()
        script = packing_script(1000, tail=DUMP_LAST.format(name="last.dump"))
        start = script.index("lattice fcc")
        stop = script.index("set group all density")
        script = script[:start] + f"read_data {tmp_path / 'pack.data'}\n" + script[stop:]
        proc = run_lammps(script, d, nprocs=np_)
        assert f"on {np_} procs" in proc.output
        out[np_] = final_dump(d, "last.dump")
    x1, f1 = out[1]
    x2, f2 = out[2]
    assert np.abs(f1).max() > 0
    assert np.max(np.abs(f1 - f2)) <= 1e-10 * np.abs(f1).max()
    assert np.max(np.abs(x1 - x2)) <= 1e-12 * np.abs(x1).max()


@pytest.mark.parametrize("style", ["pair_style rubble", "pair_style rubble roll_lever no"])
def test_restart_continues_exactly(tmp_path, style):
    # the restart file carries the pair settings: roll_lever no survives it (the radii differ by
    # a few percent, so the lever-arm term changes the forces)
    def deck(*args, **kw):
        return packing_script(*args, **kw).replace("pair_style rubble\n", style + "\n")

    run_lammps(deck(1000, tail=DUMP_LAST.format(name="straight.dump")), tmp_path)
    straight = final_dump(tmp_path, "straight.dump")
    run_lammps(deck(500, tail="write_restart half.restart"), tmp_path, name="in.a")
    resume = f"""
newton off
read_restart half.restart
comm_modify vel yes
neighbor 0.004 bin
fix 1 all nve/sphere
thermo 100
run 500
{DUMP_LAST.format(name="resumed.dump")}
"""
    run_lammps(resume, tmp_path, name="in.b")
    resumed = final_dump(tmp_path, "resumed.dump")
    assert np.max(np.abs(straight[1] - resumed[1])) <= 1e-12 * np.abs(straight[1]).max()
    assert np.max(np.abs(straight[0] - resumed[0])) <= 1e-12 * np.abs(straight[0]).max()


def test_restart_file_without_stored_normals_reads(tmp_path):
    # tests/data/legacy_history: a restart file of the earlier history layout (7 values per
    # contact, no normal), written with loaded springs at rest. It must read, give the forces
    # it was written with, keep them while the pair stays at rest (the first step projects and
    # rescales, later steps rotate from the stored normal), and write the current layout.
    needs_lammps(20250722, "the stored restart file was written by LAMMPS 22 Jul 2025, and a "
                           "LAMMPS reads only restart files of its own release or older ones")
    data = Path(__file__).parent / "data" / "legacy_history"
    written = read_dump(data / "legacy.dump")[0]
    cols = ("fn", "ftx", "fty", "ftz", "mrx", "mry", "mrz", "mtx", "mty", "mtz")
    dump = ("compute cc all rubble/contacts " + " ".join(cols) + "\n"
            "dump dc all local {every} {name} c_cc[*]\n"
            "dump_modify dc format float %.17g "
            + " ".join(f"colname {k + 1} {c}" for k, c in enumerate(cols)))
    shutil.copy(data / "legacy_history.restart", tmp_path)
    run_lammps(f"""
newton off
read_restart legacy_history.restart
comm_modify vel yes
neighbor 0.002 bin
{dump.format(every=500, name="after.dump")}
dump_modify dc first yes
run 1000
write_restart current.restart
""", tmp_path, name="in.a")
    run_lammps(f"""
newton off
read_restart current.restart
comm_modify vel yes
neighbor 0.002 bin
{dump.format(every=1, name="again.dump")}
run 0
""", tmp_path, name="in.b")
    frames = read_dump(tmp_path / "after.dump") + read_dump(tmp_path / "again.dump")
    assert [f.timestep for f in frames] == [40, 500, 1000, 1040]
    scale = written["fn"][0]
    assert np.linalg.norm([written[c][0] for c in cols[1:4]]) > 1e-3 * scale
    for f in frames:
        for c in cols:
            assert f[c][0] == pytest.approx(written[c][0], abs=1e-12 * scale), (f.timestep, c)


@pytest.mark.parametrize("spin", [3.0, 30000.0])
def test_scalar_and_batched_kernels_agree(tmp_path, spin):
    # the plain contact loop (kernel scalar) and the batched one (the default) compute the same
    # forces, torques and contact records; at 30000 rad/s the springs turn by ~0.06 rad per
    # step, far beyond the series of the batched kernel: they go through its exact path (the
    # test fails if that path is skipped)
    out = {}
    for kernel in ("batch", "scalar"):
        d = tmp_path / kernel
        d.mkdir()
        script = packing_script(200, tail=DUMP_LAST.format(name="last.dump"))
        script = script.replace("pair_style rubble\n", f"pair_style rubble kernel {kernel}\n")
        script = script.replace("variable wx atom 3.0*cos", f"variable wx atom {spin}*cos")
        script = script.replace("thermo 100\n", "thermo 100\n" + contact_dump_lines(200))
        run_lammps(script, d)
        frame = read_dump(d / "contacts.dump")[-1]
        rec = {c: frame[c] for c in CONTACT_COLS}
        order = np.lexsort((rec["id2"], rec["id1"]))
        out[kernel] = final_dump(d, "last.dump")[1], {c: v[order] for c, v in rec.items()}
    (fb, cb), (fs, cs) = out["batch"], out["scalar"]
    assert np.abs(fb).max() > 0
    assert np.max(np.abs(fb - fs)) <= 1e-11 * np.abs(fb).max()
    assert len(cb["id1"]) > 500 and np.array_equal(cb["id1"], cs["id1"])
    for c in CONTACT_COLS:
        scale = max(np.abs(cb[c]).max(), 1e-300)
        assert np.max(np.abs(cb[c] - cs[c])) <= 1e-10 * scale, c
    assert cb["slide"].sum() > 0


def test_contact_columns_selected_by_name(tmp_path):
    # a compute with some columns, in another order, gives the columns of the same names of the
    # default (all-column) compute; the dump names them from the same list
    cols = ["fn", "id2", "sn", "slide", "nz", "id1", "mtx"]
    script = packing_script(20).replace("thermo 100\n", "thermo 100\n" + contact_dump_lines(10) +
                                        contact_dump_commands(10, "some.dump", cols, compute="cs",
                                                              dump="ds", fmt="%.17g"))
    run_lammps(script, tmp_path)
    full, some = read_dump(tmp_path / "contacts.dump"), read_dump(tmp_path / "some.dump")
    assert len(full) == len(some) == 3
    for f, g in zip(full, some):
        assert g.columns == cols and len(f) == len(g) > 100
        for c in cols:
            assert np.array_equal(f[c], g[c]), c
    assert full[0].columns == CONTACT_COLS


@pytest.mark.parametrize("nprocs", [1, 2])
def test_contact_count_and_largest_overlap_vector(tmp_path, nprocs):
    # the compute's global vector (number of contacts listed, largest overlap) equals the row
    # count and the largest overlap of its own local dump on the same step, for the whole
    # packing and for a group (a contact listed when either atom is in it), on one rank and
    # summed / maximised over two
    lines = ("group half id <= 250\n" + contact_dump_lines(10)
             + contact_dump_commands(10, "half.dump", ["id1", "id2", "overlap"], compute="ch",
                                     dump="dh", group="half", fmt="%.17g")
             + "thermo 10\nthermo_style custom step c_cc[1] c_cc[2] c_ch[1] c_ch[2]\n"
             "thermo_modify line yaml format float %.17g\n")
    run_lammps(packing_script(30).replace("thermo 100\n", lines), tmp_path, nprocs=nprocs)
    th = read_thermo_yaml(tmp_path / "log.lammps")[-1]
    for dump, c in (("contacts.dump", "cc"), ("half.dump", "ch")):
        frames = {f.timestep: f for f in read_dump(tmp_path / dump)}
        assert sorted(frames) == [0, 10, 20, 30]
        for step, n, ov in zip(th["Step"], th[f"c_{c}[1]"], th[f"c_{c}[2]"]):
            f = frames[int(step)]
            assert len(f) > 100 and n == len(f), (dump, step)
            assert ov == np.max(f["overlap"]) > 0, (dump, step)
    half = read_dump(tmp_path / "half.dump")[0]
    assert len(half) < len(read_dump(tmp_path / "contacts.dump")[0])
    assert np.all(np.minimum(half["id1"], half["id2"]) <= 250)


@pytest.mark.parametrize("args,message", [
    ("id1 bogus", "unknown column bogus (the columns are: id1 id2 cx"),
    ("fn id1 fn", "column fn given twice"),
])
def test_contact_column_errors(tmp_path, args, message):
    script = packing_script(5).replace("thermo 100\n",
                                       f"thermo 100\ncompute cc all rubble/contacts {args}\n")
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    assert message in lammps_error(proc)


@pytest.mark.parametrize("kernel", ["batch", "scalar"])
def test_a_sphere_touching_its_own_image_stops(tmp_path, kernel):
    # a periodic box shorter than the sphere's diameter: the sphere overlaps its own image, a
    # contact the model cannot hold (both ends are the same atom). Both loops stop with a
    # message naming the atom (the batched one reads it from the entry's orientation flags,
    # set at re-neighbouring)
    proc = run_lammps(f"""
units si
atom_style sphere
atom_modify map array
boundary p p p
newton off
comm_modify vel yes
region box block 0 0.018 0 0.05 0 0.05
create_box 1 box
create_atoms 1 single 0.009 0.025 0.025
set group all diameter 0.02 density 3000
pair_style rubble kernel {kernel}
pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0
neighbor 0.002 bin
timestep 1e-6
fix 1 all nve/sphere
run 10
""", tmp_path, check=False)
    assert proc.returncode != 0
    assert "atom 1 touches its own periodic image" in lammps_error(proc)


@pytest.mark.parametrize("flags", ["on", "on off"])
def test_newton_on_is_refused(tmp_path, flags):
    # `newton on off` sets newton on for pairs (the first flag): refused, and the message
    # advises what works
    proc = run_lammps(packing_script(10, newton=flags), tmp_path, check=False)
    assert proc.returncode != 0
    err = lammps_error(proc)
    assert "requires newton_pair off" in err and "`newton off`" in err
    assert "newton off on" in err and "newton on off" not in err


def test_newton_off_on_is_accepted(tmp_path):
    # the advice of the message works: pair off, bond on
    proc = run_lammps(packing_script(10, newton="off on"), tmp_path)
    assert "ERROR" not in proc.output


# --------------------------------------------------------------------------- 9. bad input

BAD = [
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn -1 mu_s 0.5 beta 0.5 c 0",
     "", "kn must be > 0"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn 1e5 mu_s 0.5 beta 1.5 c 0",
     "", "beta must be in (0, 1]"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 eps_n 0", "", "eps_n must be in (0, 1]"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 eps_s 1.2", "", "eps_s must be in (0, 1]"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c -3",
     "", "cohesion c must be >= 0"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn 1e5 mu_s -1 beta 0.5 c 0",
     "", "mu_s must be >= 0"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 mu_r -1", "", "mu_r must be >= 0"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 stiff 3", "", "unknown keyword stiff"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn 1e5 beta 0.5 c 0",
     "", "missing required keyword mu_s"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000", "pair_coeff * * kn 1e5 mu_s 0.5 beta 0 c 10",
     "", "needs beta > 0"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 ks 3e4 ks_ratio 0.3", "",
     "ks (30000) and ks_ratio (0.3) both given"),
    ("pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 2000",
     "pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0 ks_ratio 0.3 ks 3e4", "",
     "ks (30000) and ks_ratio (0.3) both given"),
    ("pair_style rubble", "pair_style rubble overlap_stop", "", "needs a value"),
    ("pair_style rubble", "pair_style rubble kernel simd", "", "kernel must be batch or scalar"),
    ("pair_style rubble", "pair_style rubble wobble 3", "", "unknown keyword wobble"),
    ("comm_modify vel yes", "", "", "comm_modify vel yes"),
    ("timestep 2e-6", "timestep 2e-4", "", "use dt <= "),
]


@pytest.mark.parametrize("old,new,extra,message", BAD, ids=[b[3][:24] for b in BAD])
def test_bad_input_is_refused(tmp_path, old, new, extra, message):
    script = packing_script(5)
    assert old in script
    script = script.replace(old, new, 1)
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    err = lammps_error(proc)
    import re
    assert re.search(message.replace("(", r"\(").replace(")", r"\)").replace("*", r"\*"),
                     err) or any(m in err for m in message.split("|")), err


def test_missing_atom_attributes_are_named(tmp_path):
    script = packing_script(5).replace("atom_style sphere", "atom_style atomic")
    script = script.replace("set group all diameter v_d", "mass 1 1.0")
    script = script.replace("set group all density 3000.0", "")
    script = script.replace("omega v_wx 0 0", "").replace("fix 1 all nve/sphere", "fix 1 all nve")
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    assert "requires atom attributes radius, rmass, omega and torque" in lammps_error(proc)


def test_overlapping_start_stops_with_the_fix_named(tmp_path):
    script = packing_script(5).replace("lattice fcc 0.0283", "lattice fcc 0.024")
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    err = lammps_error(proc)
    assert "overlap reached" in err and "k_N =" in err and "dt <=" in err


# --------------------------------------------------------------------------- 10. cohesion bound
# Cohesion pulls touching spheres together with the constant force F_C = c 4 (beta R)^2, so a
# contact at rest holds an overlap of at least F_C / k_N. pair_coeff refuses a c for which that
# overlap, on the largest spheres of the type pair, exceeds overlap_stop x the smaller radius
# (docs/pair_rubble.md, "Cohesion bound").

def cohesion_bound(kn, beta, ra, rb, overlap_stop=0.1):
    """Largest accepted c: F_C / k_N = overlap_stop min(ra, rb), F_C = c 4 (beta R)^2."""
    R = ra * rb / (ra + rb)
    return overlap_stop * min(ra, rb) * kn / (4.0 * (beta * R) ** 2)


def two_spheres(ra, rb, box=1.0):
    return header(box=box, ntypes=2) + f"""
create_atoms 1 single 0 0 0
create_atoms 2 single {ra + rb} 0 0
set type 1 diameter {2 * ra} density {RHO}
set type 2 diameter {2 * rb} density {RHO}
"""


def test_hostile_cohesion_stops_at_pair_coeff_naming_c_and_the_bound(tmp_path):
    ra, rb, kn, beta = 0.01, 0.02, 1e5, 0.5
    bound = cohesion_bound(kn, beta, ra, rb)
    script = two_spheres(ra, rb) + """
pair_style rubble
pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 0
pair_coeff 1 2 kn 1e5 mu_s 0.5 beta 0.5 c 1e300
"""
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    err = lammps_error(proc)
    assert "cohesion c = 1e+300 Pa of types 1 2 exceeds its bound" in err, err
    assert f"c <= {bound:.4g} Pa" in err, err
    assert "past overlap_stop 0.1" in err, err
    # the command LAMMPS names as the failing one ("Last command:" before 22 Jul 2025)
    assert re.search(r"Last (input line|command): pair_coeff 1 2 kn 1e5 mu_s 0.5 beta 0.5 c 1e300",
                     proc.output), proc.output


@pytest.mark.parametrize("factor, accepted", [(0.99, True), (1.01, False)])
def test_cohesion_bound_is_the_overlap_at_overlap_stop(tmp_path, factor, accepted):
    # the contact of unequal spheres (type pair 1 2), a raised overlap_stop, and the check
    # repeated as the run starts
    ra, rb, kn, beta = 0.01, 0.02, 1e5, 0.5
    c = factor * cohesion_bound(kn, beta, ra, rb, overlap_stop=0.2)
    script = two_spheres(ra, rb) + f"""
pair_style rubble overlap_stop 0.2
pair_coeff * * kn {kn} mu_s 0.5 beta {beta} c 0
pair_coeff 1 2 kn {kn} mu_s 0.5 beta {beta} c {c!r}
neighbor 0.005 bin
timestep 1e-6
run 0
"""
    proc = run_lammps(script, tmp_path, check=False)
    assert (proc.returncode == 0) == accepted, lammps_error(proc)
    if not accepted:
        assert "exceeds its bound" in lammps_error(proc)


def test_cohesion_given_before_the_atoms_is_checked_when_the_run_starts(tmp_path):
    script = header(box=1.0) + """
pair_style rubble
pair_coeff * * kn 1e5 mu_s 0.5 beta 0.5 c 1e300
create_atoms 1 single 0 0 0
create_atoms 1 single 0.02 0 0
set group all diameter 0.02 density 3000
neighbor 0.005 bin
timestep 1e-6
run 0
"""
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode != 0
    err = lammps_error(proc)
    assert "cohesion c = 1e+300 Pa of types 1 1 exceeds its bound" in err, err
    assert "checked as the run starts" in err, err


def test_the_study_grids_cohesion_is_accepted(tmp_path):
    """Every c > 0 of the shipped triaxial and spin-up grids passes pair_coeff on the largest
    spheres it meets: 6-18 mm grains at the triaxial k_N of 5.1e6 N/m, and each spin-up body
    preset's largest boulders (30 m on the paper body) at a k_N below the spin-up rule's (half
    the rule's scale, kn_factor 0.5 under the measured 0.63-2.76, at the lower of rho_B and
    0.55 rho_p). Both at the default overlap_stop 0.1, lower than the grids' own."""
    import json

    from rubble import physics
    from rubble.bodies import PRESETS as BODIES
    from rubble.drivers.triaxial import KN_PAPER, PRESETS as SPECIMENS

    sweeps = Path(__file__).resolve().parents[1] / "inputs" / "sweeps"
    cases = {k: [c for f in sorted(sweeps.glob(f"{k}_*.json"))
                 for c in json.loads(f.read_text())["cases"] if c.get("c", 0) > 0]
             for k in ("triaxial", "spinup")}
    assert max(c["c"] for c in cases["triaxial"]) == 313800.0
    assert max(c["c"] for c in cases["spinup"]) == 1600.0
    r_grain = max(p.r_max for p in SPECIMENS.values())
    lines = [f"set group all diameter {2 * r_grain}"]
    for case in cases["triaxial"]:
        assert case["c"] < cohesion_bound(KN_PAPER, case["beta"], r_grain, r_grain)
        lines.append(f"pair_coeff * * kn {KN_PAPER} mu_s {case['mu_s']} beta {case['beta']} "
                     f"c {case['c']}")
    for body in BODIES.values():
        lines.append(f"set group all diameter {2 * body.r_max}")
        for case in cases["spinup"]:
            rho = min(case.get("rho_bulk", 2400.0), 0.55 * case.get("rho_p", 1e9))
            kn = 0.5 * physics.contact_stiffness(rho, body.a, body.r_min)
            assert case["c"] < cohesion_bound(kn, case["beta"], body.r_max, body.r_max)
            lines.append(f"pair_coeff * * kn {kn!r} mu_s {case['mu_s']} beta {case['beta']} "
                         f"c {case['c']}")
    script = header(box=100.0) + """
create_atoms 1 single 0 0 0
create_atoms 1 single 60 0 0
set group all density 3000
pair_style rubble
""" + "\n".join(lines) + "\n"
    proc = run_lammps(script, tmp_path, check=False)
    assert proc.returncode == 0, lammps_error(proc)
