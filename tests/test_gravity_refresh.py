"""fix gravity/tree keyword tol: the error-controlled refresh of the field.

Between evaluations the stored field is carried along with the group's best-fitting rigid
motion, particles that moved off it (movers) are summed afresh and corrected as sources, and
the field is recomputed when the estimate says so. Each test compares the field the fix applies
with a fresh evaluation at the same positions (keyword check, vector entries 16-17) in mode
direct, where the only differences are those the scheme makes, or checks the refresh count.
"""

from __future__ import annotations

import numpy as np
import pytest

from conftest import lammps_error, run_lammps
from rubble.io import read_thermo_yaml, write_data

pytestmark = pytest.mark.lammps

# vector entries of fix gravity/tree (1-based, as in the deck)
EVALS, MOVERS, ESTIMATE, SINCE, CHECK_RMS, CHECK_MAX = 4, 13, 14, 15, 16, 17

HEAD = """
units si
atom_style sphere
atom_modify map array
boundary m m m
region box block -3000 3000 -3000 3000 -3000 3000
create_box 1 box
region ball sphere 0 0 0 150
create_atoms 1 random 300 1234 ball overlap 12 maxtry 1000
"""

THERMO = """
thermo_style custom step f_grav[4] f_grav[13] f_grav[14] f_grav[15] f_grav[16] f_grav[17]
thermo_modify line yaml format float %.17g
thermo 10
"""


def _thermo(tmp_path):
    run = read_thermo_yaml(tmp_path / "log.lammps")[-1]
    return {k: np.asarray(run[f"f_grav[{k}]"]) for k in
            (EVALS, MOVERS, ESTIMATE, SINCE, CHECK_RMS, CHECK_MAX)}


def test_rigid_turn_reuses_the_turned_field_exactly(tmp_path):
    """A ball turned rigidly by half a revolution about a tilted axis (fix move) keeps one
    evaluation: the stored field turned by the fitted rotation equals a fresh exact sum to
    round-off, and the error estimate stays at round-off."""
    run_lammps(HEAD + """
set group all diameter 20 density 3000
fix grav all gravity/tree mode direct tol 1e-4 check 10
fix mv all move rotate 5 -3 2 0.3 0.4 0.87 200
timestep 1
""" + THERMO + "run 100\n", tmp_path)
    t = _thermo(tmp_path)
    assert t[EVALS][-1] == 1
    assert t[SINCE][-1] == 100
    assert t[ESTIMATE][1:].max() < 1e-12
    assert t[CHECK_RMS][1:].max() < 1e-12 and t[CHECK_MAX][1:].max() < 1e-11


@pytest.mark.parametrize("nprocs", [1, 2])
def test_debris_is_summed_alone_and_does_not_force_a_refresh(tmp_path, nprocs):
    """Two particles leaving a resting ball at 3 m/s are re-evaluated alone every step and
    corrected as sources for everybody else: one evaluation in 200 steps, and the applied field
    equals a fresh exact sum to round-off, on 1 and 2 ranks (movers 0.01 allows 3 of 302; the
    default 0.005 would refresh every step, which the last check shows)."""
    run_lammps(HEAD + """
create_atoms 1 single 200 0 0
create_atoms 1 single 0 220 0
set group all diameter 20 density 3000
group deb id 301 302
fix grav all gravity/tree mode direct tol 1e-4 movers 0.01 check 10
fix mv deb move linear 3 1 0
timestep 1
""" + THERMO + "run 200\n", tmp_path, nprocs=nprocs)
    t = _thermo(tmp_path)
    assert t[EVALS][-1] == 1
    assert np.all(t[MOVERS][1:] == 2)
    assert t[CHECK_RMS][1:].max() < 1e-12 and t[CHECK_MAX][1:].max() < 1e-11
    (tmp_path / "cap").mkdir()
    run_lammps((tmp_path / "in.test").read_text().replace(" movers 0.01", ""), tmp_path / "cap",
               nprocs=nprocs)
    assert _thermo(tmp_path / "cap")[EVALS][-1] == 201


def test_tree_debris_field_is_the_walk_of_the_stored_tree(tmp_path):
    """The same scene in mode tree: the movers' fields come from a walk of the stored tree, so
    the applied field differs from a fresh tree evaluation only by the tree's own error."""
    run_lammps(HEAD + """
create_atoms 1 single 200 0 0
set group all diameter 20 density 3000
group deb id 301
fix grav all gravity/tree mode tree tol 1e-4 check 10
fix mv deb move linear 3 1 0
timestep 1
""" + THERMO + "run 100\n", tmp_path)
    t = _thermo(tmp_path)
    assert t[EVALS][-1] == 1
    assert t[CHECK_RMS][1:].max() < 3e-3


@pytest.mark.parametrize("tol", [1e-5, 1e-3])
def test_collapsing_cloud_error_follows_the_tolerance(tmp_path, tol):
    """A cloud in free fall, where every particle moves: the refreshes adapt so that the RMS
    error of the applied field stays within a few tol (measured 1.0 tol at 1e-5, 1.1 tol at
    1e-3 on 2,000 particles), and a looser tol evaluates less often."""
    run_lammps(HEAD.replace("300 1234 ball overlap 12", "500 99 ball overlap 12") + f"""
set group all diameter 20 density 3000
fix grav all gravity/tree mode direct soft 10 tol {tol} check 5
fix nve all nve
timestep 2
variable err equal f_grav[16]
fix av all ave/time 5 60 300 v_err
""" + THERMO + "run 300\nprint \"MEAN_ERR $(f_av:%.6e)\"\n", tmp_path)
    t = _thermo(tmp_path)
    text = (tmp_path / "log.lammps").read_text()
    mean_err = float(text.split("MEAN_ERR ")[-1].split()[0])
    assert 0.0 < mean_err < 3.0 * tol
    if tol == 1e-3:
        assert t[EVALS][-1] < 250
    else:
        assert t[EVALS][-1] > 200


RESTART = """
units si
atom_style sphere
boundary m m m
region box block -600 600 -600 600 -600 600
create_box 1 box
region ball sphere 0 0 0 300 side in
create_atoms 1 random 300 777 ball overlap 12 maxtry 1000
set group all diameter 10 density 3000
pair_style zero 20
pair_coeff * *
fix grav all gravity/tree mode tree soft 5 tol 3e-4 G 6.674e-7
fix move all nve/sphere
timestep 1.0
"""


def test_restart_continues_with_the_stored_tree(tmp_path):
    """A run split by write_restart/read_restart in mode tol: the restarted run rebuilds the
    stored tree from the restart file and continues the same trajectory (the refreshes fall on
    the same steps, so positions agree to round-off)."""
    first = run_lammps(RESTART + "run 40\nwrite_restart mid.restart\nrun 40\n"
               "print \"EVALS $(f_grav[4])\"\n"
               "write_dump all custom end.dump id x y z modify sort id format float %.17g\n",
               tmp_path, name="in.a")
    run_lammps("read_restart mid.restart\npair_style zero 20\npair_coeff * *\n"
               "fix grav all gravity/tree mode tree soft 5 tol 3e-4 G 6.674e-7\n"
               "fix move all nve/sphere\nrun 40\n"
               "write_dump all custom end2.dump id x y z modify sort id format float %.17g\n",
               tmp_path, name="in.b")
    a = np.loadtxt(tmp_path / "end.dump", skiprows=9)
    b = np.loadtxt(tmp_path / "end2.dump", skiprows=9)
    assert a.shape == (300, 4)
    assert np.abs(a - b).max() < 1e-9 * 300
    # the field was both reused and refreshed on the way (a real test of the schedule)
    evals = float(first.output.split("EVALS ")[-1].split()[0])
    assert 2 < evals < 80    # 81 would be every step


BAD = [
    ("fix grav all gravity/tree tol 1", "tol must be in [0, 1)"),
    ("fix grav all gravity/tree tol -1e-4", "tol must be in [0, 1)"),
    ("fix grav all gravity/tree every 4 tol 1e-4", "exclude each other"),
    ("fix grav all gravity/tree tol 1e-4 movers 2", "movers must be in [0, 1]"),
    ("fix grav all gravity/tree tol 1e-4 every_max 0", "every_max must be >= 1"),
    ("fix grav all gravity/tree check -1", "check must be >= 0"),
    ("fix grav all gravity/tree tol 1e-4 mover_cut 2", "mover_cut must be in [0, 1]"),
]


def _many(path) -> str:
    """A ball of 2,000 spheres at rest (a data file, the same atoms on any number of ranks) with
    five rattlers creeping through it."""
    rng = np.random.default_rng(99)
    x = rng.uniform(-1.0, 1.0, size=(8000, 3))
    x = 200.0 * x[(x ** 2).sum(axis=1) < 1.0][:2000]
    write_data(path / "ball.data", x, np.full(2000, 5.0), density=3000.0,
               box=np.array([[-3000.0, 3000.0]] * 3))
    return """
units si
atom_style sphere
atom_modify map array
boundary m m m
read_data ball.data
group rattlers id 11 444 901 1500 1777
fix mv rattlers move linear 0.005 -0.003 0.002
timestep 1
"""


@pytest.mark.parametrize("nprocs", [1, 2])
def test_movers_corrections_left_out_by_the_cut_stay_within_its_bound(tmp_path, nprocs):
    """Keyword mover_cut: five rattlers creeping through a ball of 2,000 (tol 1e-3) are movers
    on every step after the first ~30; with mover_cut 1 their corrections of far fields are
    left out (each bounded below tol G M / L^2 / 5), which moves the applied field against a
    fresh exact sum (check) by less than that bound over the RMS field and not by zero; mover_cut
    0 (every correction) and 1 take the same evaluations, and 2 ranks give what 1 gives."""
    fields = {}
    for cut, n in ((0, nprocs), (1, nprocs)) + ((("1 ", 1),) if nprocs == 2 else ()):
        d = tmp_path / f"cut{cut}{n}".replace(" ", "")
        d.mkdir(exist_ok=True)
        run_lammps(_many(d) + f"""
fix grav all gravity/tree mode direct tol 1e-3 mover_cut {cut} check 10
""" + THERMO + "run 200\n", d, nprocs=n)
        fields[cut] = _thermo(d)
    a, b = fields[0], fields[1]
    assert np.all(a[EVALS] == b[EVALS]) and a[EVALS][-1] == 1
    assert np.all(a[MOVERS][5:] == 5) and np.all(b[MOVERS] == a[MOVERS])
    # the bound over the RMS field: tol G M / L^2 over the RMS field of a uniform ball
    # (G M / R^2 sqrt(3/5) with L = R): 1e-3 / sqrt(3/5)
    late = slice(5, None)
    assert np.all(np.abs(b[CHECK_MAX][late] - a[CHECK_MAX][late]) < 1e-3 / np.sqrt(0.6))
    assert np.abs(b[CHECK_RMS][late] - a[CHECK_RMS][late]).max() > 0.0
    # the same decisions and fields on 1 and 2 ranks
    if nprocs == 1:
        return
    assert np.allclose(fields["1 "][CHECK_RMS], b[CHECK_RMS], rtol=1e-9, atol=1e-15)
    assert np.all(fields["1 "][MOVERS] == b[MOVERS])


@pytest.mark.parametrize("fixcmd,message", BAD, ids=[b[1] for b in BAD])
def test_bad_refresh_settings_stop_with_a_clear_message(tmp_path, fixcmd, message):
    proc = run_lammps(f"""
units si
atom_style sphere
boundary f f f
region box block -10 10 -10 10 -10 10
create_box 1 box
create_atoms 1 single 0 0 0
create_atoms 1 single 3 0 0
{fixcmd}
run 0
""", tmp_path, check=False)
    assert proc.returncode != 0
    assert message in lammps_error(proc), lammps_error(proc)


@pytest.mark.parametrize("mode", ["tree", "fmm"])
def test_reused_field_keeps_no_net_force_or_torque(tmp_path, mode):
    """With momentum yes (the default) the field applied on reuse steps, turned and corrected
    for a mover, also has its net force and torque about the centre of mass taken out."""
    run_lammps(HEAD + f"""
create_atoms 1 single 200 0 0
set group all diameter 20 density 3000
group deb id 301
pair_style zero 20
pair_coeff * *
fix grav all gravity/tree mode {mode} tol 1e-4 movers 0.01
fix mv deb move linear 3 1 0
fix rot all move rotate 0 0 0 0 0 1 5000
timestep 1
run 30
write_dump all custom f.dump id mass x y z fx fy fz modify sort id format float %.17g
print "EVALS $(f_grav[4])"
""", tmp_path)
    d = np.loadtxt(tmp_path / "f.dump", skiprows=9)
    m, x, f = d[:, 1], d[:, 2:5], d[:, 5:8]
    com = (m[:, None] * x).sum(axis=0) / m.sum()
    scale = np.abs(f).sum()
    net = np.abs(f.sum(axis=0)).max() / scale
    torque = np.abs(np.cross(x - com, f).sum(axis=0)).max() / (
        np.abs(np.cross(x - com, f)).sum())
    assert net < 1e-13 and torque < 1e-13, (net, torque)
    assert "EVALS 1" in (tmp_path / "log.lammps").read_text()


QUIET = HEAD + """
set group all diameter 20 density 3000
pair_style zero 20
pair_coeff * *
fix grav all gravity/tree mode ${mode} tol 1e-3 momentum ${momentum} check 1
timestep 1
""" + THERMO + """
run 0
displace_atoms all random 0.02 0.02 0.02 4321
displace_atoms all rotate 0 0 0 0.3 0.4 0.87 40
run 0
write_dump all custom f.dump id mass x y z fx fy fz modify sort id format float %.17g
"""


@pytest.mark.parametrize("nprocs", [1, 2])
@pytest.mark.parametrize("mode", ["tree", "fmm"])
def test_quiet_step_turns_and_balances_the_stored_field(tmp_path, mode, nprocs):
    """The common step of a body at rest in its frame: every particle off the rigid motion by
    less than the tolerance (random offsets up to 0.02 m in a 150-m ball, tol 1e-3), so nobody
    is summed afresh. The stored field, turned by the fitted 40-degree rotation, agrees with a
    fresh tree evaluation at the new positions to the tree's error (a wrong turn would be off
    by O(1)); with momentum yes its net force and torque about the centre of mass vanish to
    round-off, while without the balance the offsets leave a torque far above round-off."""
    out = {}
    for mom in ("yes", "no"):
        d = tmp_path / mom
        d.mkdir()
        run_lammps(QUIET, d, variables={"mode": mode, "momentum": mom}, nprocs=nprocs)
        t = _thermo(d)
        assert t[EVALS][-1] == 1 and t[MOVERS][-1] == 0
        assert 0 < t[ESTIMATE][-1] < 1e-3
        assert t[CHECK_RMS][-1] < 3e-3, t[CHECK_RMS][-1]
        dmp = np.loadtxt(d / "f.dump", skiprows=9)
        m, x, f = dmp[:, 1], dmp[:, 2:5], dmp[:, 5:8]
        com = (m[:, None] * x).sum(axis=0) / m.sum()
        tq = np.cross(x - com, f)
        out[mom] = (np.abs(f.sum(axis=0)).max() / np.abs(f).sum(),
                    np.abs(tq.sum(axis=0)).max() / np.abs(tq).sum())
    assert max(out["yes"]) < 1e-13, out
    assert out["no"][1] > 1e-9, out
