"""The same answer on many MPI ranks: the spin-up path of the tiny body on 3, 4 and 8 ranks and
the triaxial test of the tiny specimen on 3 and 8, against 1 rank (oversubscribed on a 2-core
machine: this is about correctness, not speed).

What may differ between rank counts is the order in which the contact forces on an atom are
summed (its neighbours come in another order when the box is cut differently); gravity is summed
in atom-ID order on every rank count (docs/fix_gravity_tree.md), and the reductions of
fix spinup and fix wall/triaxial are over a handful of sums. So a short run must agree to
round-off amplified by the packing's sensitivity over its steps, and a wrong ghost, a history
lost at a subdomain boundary, a force counted twice across a cut or a reduction over one rank only
would show as a difference many orders of magnitude larger from the first steps on. The
tolerances below sit between the two, from measured differences (printed by each test; the
triaxial test's docstring gives the specimen's own sensitivity). The statistical agreement of
whole paths on many ranks (the disruption period, alpha_1 along T) is in docs/accuracy.md
("MPI ranks").
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rubble.drivers import spinup
from rubble.drivers import triaxial as T
from rubble.io import read_dump

pytestmark = [pytest.mark.lammps, pytest.mark.slow]

RANKS = (3, 4, 8)
# the triaxial test on a 1-D (3 x 1 x 1) and a 3-D (2 x 2 x 2) cut only: each run of the tiny
# specimen on 4 oversubscribed ranks costs ~2 minutes of the suite, and the spin-up test above
# covers the 2-D cut
TRIAXIAL_RANKS = (3, 8)
PATH_VARS = dict(rate=0.3, t_max=600, thermo_every=100, dump_every=500, restart_every=10**6)
BALANCED = "2balanced"


def _quiet(*a, **k):
    pass


def _frames(path: Path):
    return [dict(step=fr.timestep, x=fr.columns_of("x", "y", "z"),
                 v=fr.columns_of("vx", "vy", "vz"), cc=np.asarray(fr["c_cc"]))
            for fr in read_dump(path)]


@pytest.fixture(scope="module")
def tiny_paths(tmp_path_factory):
    """The in.spinup path of the tiny body (prepared once on 1 rank) for 2,000 steps: settle at
    4 h, then spin up at 0.3 s/s; on 1 rank, on each of RANKS, and on 2 ranks with the cut
    load-balanced (BALANCED)."""
    base = tmp_path_factory.mktemp("ranks_spinup")
    out = {}
    # BALANCED: 2 ranks whose cut fix balance moves (checked every 20 steps, threshold 1.0: at
    # any imbalance): the atoms, their contact histories and stored fields change ranks
    for p, name, extra in [(p, p, {}) for p in (1,) + RANKS] + [
            (2, BALANCED, dict(balance=20, balance_thresh=1.0))]:
        s = spinup.run_spinup(base / f"np{name}", "tiny", base / "bodies",
                              dict(PATH_VARS, **extra), nprocs=p, log=_quiet)
        out[name] = dict(summary=s, path=spinup.read_path(base / f"np{name}"),
                         frames=_frames(base / f"np{name}" / "atoms.dump"))
    return out


@pytest.mark.parametrize("nprocs", RANKS + (BALANCED,))
def test_spinup_path_on_many_ranks_agrees_with_one(tiny_paths, nprocs):
    ref, got = tiny_paths[1], tiny_paths[nprocs]
    a, b = ref["path"], got["path"]
    assert list(a["Step"]) == list(b["Step"]) and int(a["Step"][-1]) >= 2000
    # the prescribed path (time, period, frame angle) is the same arithmetic on every rank count
    for k in ("t", "T", "phase"):
        np.testing.assert_allclose(b[k], a[k], rtol=1e-13, atol=0)
    # the body's response: shape, angular momentum, gravitational energy, kinetic energy
    for k, rtol in (("alpha1", 1e-9), ("a1", 1e-9), ("Lz", 1e-8), ("f_grav", 1e-10),
                    ("c_ke", 1e-6)):
        np.testing.assert_allclose(b[k], a[k], rtol=rtol, err_msg=k)
    assert np.all(np.asarray(b["nbody"]) == np.asarray(a["nbody"]))
    # every particle at every frame: positions, velocities, contact counts
    fa, fb = ref["frames"], got["frames"]
    assert [f["step"] for f in fa] == [f["step"] for f in fb] and len(fa) >= 4
    size = np.ptp(fa[0]["x"], axis=0).max()
    vmax = max(np.abs(f["v"]).max() for f in fa)
    dx = max(np.abs(g["x"] - f["x"]).max() for f, g in zip(fa, fb)) / size
    dv = max(np.abs(g["v"] - f["v"]).max() for f, g in zip(fa, fb)) / vmax
    print(f"{nprocs} ranks: |dx|/size {dx:.1e}, |dv|/v_max {dv:.1e}")
    # (the deck dumps 6 significant digits: positions agree to their last digit, velocities,
    # near zero in the frame, to ~1e-11 of the largest; the thermo series above carry all)
    assert dx < 2e-6 and dv < 1e-6
    # the contact count of every particle (a contact lost or doubled at a cut would show here)
    assert all(np.array_equal(f["cc"], g["cc"]) for f, g in zip(fa, fb))
    # and the path did move the body (a real comparison, not of a body at rest)
    assert np.abs(fa[-1]["x"] - fa[0]["x"]).max() > 1e-4 * size
    if nprocs == BALANCED:
        # fix balance ran: it found the even cut unbalanced (f_bal[3], the imbalance before the
        # last rebalance, > 1) and moved it to a better split (f_bal, after it)
        before, after = np.asarray(b["f_bal[3]"]), np.asarray(b["f_bal"])
        assert before.max() > 1.0 and after.min() < before.max()
        assert np.all(after <= before + 1e-12)


@pytest.fixture(scope="module")
def tiny_triaxial(tmp_path_factory):
    """A short drained test of the tiny specimen (prepared once on 1 rank): consolidation at
    100 kPa and shear to 0.5% axial strain at 0.5/s, mu_S = beta = 0.5, c = 1 kPa (every part of
    the contact law on), on 1 rank and on each of TRIAXIAL_RANKS; the thermo blocks of each
    log."""
    from rubble.io import read_thermo_yaml

    out = tmp_path_factory.mktemp("ranks_triaxial")
    spec = T.prepare("tiny", out, seed=1, nprocs=1)["specimen"]
    runs = {}
    for p in (1,) + TRIAXIAL_RANKS:
        T.run_test(spec, mu_s=0.5, beta=0.5, c=1e3, sigma3=100e3, rate=0.5, strain_max=0.005,
                   nprocs=p, out=f"np{p}", thermo_every=20)
        runs[p] = read_thermo_yaml(Path(spec).parent / f"log.np{p}")
    return runs


def _rel(a, b, key):
    x, y = np.asarray(a[key], float), np.asarray(b[key], float)
    return np.abs(y - x) / np.abs(x).max()


@pytest.mark.parametrize("nprocs", TRIAXIAL_RANKS)
def test_triaxial_on_many_ranks_agrees_with_one(tiny_triaxial, nprocs):
    """The compaction and consolidation to round-off, the start of the shear to round-off
    amplified, the whole shear to the specimen's own sensitivity.

    Measured on this specimen (the study's preparation, compacted with contact friction) on
    1 rank: the test repeated with the strain rate changed by 1e-7 (the size of the differences
    the consolidation leaves between rank counts) differs in the deviator by ~1e-7 of its
    largest value over the first tenth of the shear, 1e-5 to 1e-3 in the middle and up to 1.8e-2
    at the end, the mean deviator over the shear by 1e-3: one contact on the verge of slipping
    (slip reset clears its spring) or of opening goes the other way, and the next ones follow.
    The rank counts show the same growth (3 and 4 ranks: 2e-7 over the first tenth, 1.3e-2 at
    most, the mean 1.1e-3; 8 ranks: 8e-6, 2.0e-2, 7e-4). So the first tenth of the shear
    is held to 1e-4, every point to 5e-2 and the mean to 1e-2; a force lost or doubled at a cut
    or a reduction over one rank would already show in the compaction and the consolidation,
    held to 1e-9 and 1e-5."""
    ref, got = tiny_triaxial[1], tiny_triaxial[nprocs]
    assert len(ref) == len(got) == 3            # compaction, consolidation, shear
    for k, tol in ((0, 1e-9), (1, 1e-5)):
        assert np.array_equal(ref[k]["Step"], got[k]["Step"])
        for key in ("v_sigma1", "v_sigma2", "v_sigma3", "v_eps_v"):
            assert _rel(ref[k], got[k], key).max() < tol, (k, key)
    a, b = ref[2], got[2]
    assert np.array_equal(a["Step"], b["Step"]) and len(a["Step"]) > 50
    q_a = np.asarray(a["v_sigma1"]) - np.asarray(a["v_sigma3"])
    q_b = np.asarray(b["v_sigma1"]) - np.asarray(b["v_sigma3"])
    scale = np.abs(q_a).max()
    assert scale > 1e4       # the deviator rose (a real shear, not a specimen at rest)
    dq = np.abs(q_b - q_a) / scale
    tenth = len(dq) // 10
    mean = abs(q_b.mean() - q_a.mean()) / q_a.mean()
    print(f"{nprocs} ranks: |dq|/q_max {dq[:tenth].max():.1e} (first tenth of the shear), "
          f"{dq.max():.1e} (whole); mean deviator {mean:.1e}")
    assert dq[:tenth].max() < 1e-4 and dq.max() < 5e-2 and mean < 1e-2
    np.testing.assert_allclose(b["v_eps1"], a["v_eps1"], rtol=0,
                               atol=1e-12 * np.abs(a["v_eps1"]).max())
