"""Pure-Python parts of the benchmarks' models, against closed forms (the benchmarks themselves
print figures and assert nothing)."""

from __future__ import annotations

import sys

import pytest

from conftest import REPO


@pytest.mark.unit
def test_scaling_model_counts_owned_and_ghost_atoms_by_geometry():
    """bench/spinup_scaling.py's decompositions on a uniform cube of points, against closed
    forms: the surface-minimising grid of a cube is the most cubic one; a brick cut owns N/P
    each; a slab of half-width c about each cut holds N (2c / L) per cut as ghosts (both sides);
    an RCB of an ellipsoid owns N/P each to one point, and the brick grid over it does not."""
    sys.path.insert(0, str(REPO / "bench"))
    import numpy as np
    from spinup_scaling import decompose, decompose_rcb, ellipsoid_cloud, proc_grid

    box = np.array([1.0, 1.0, 1.0])
    assert proc_grid(8, box) == (2, 2, 2) and proc_grid(4, box) in {(2, 2, 1), (2, 1, 2),
                                                                     (1, 2, 2)}
    assert proc_grid(2, np.array([1.0, 3.0, 1.0])) == (1, 2, 1)    # cut across the long side
    rng = np.random.default_rng(3)
    n, cut = 200_000, 0.02
    x = rng.uniform(0.0, 1.0, size=(n, 3))
    own, gh = decompose(x, 2, cut)
    assert abs(own[0] - n / 2) < 4 * np.sqrt(n)
    # each half sees the other's atoms within `cut` of the cut plane
    assert np.allclose(gh, n * cut, rtol=0.03)
    own8, gh8 = decompose(x, 8, cut)
    assert np.allclose(own8, n / 8, rtol=0.02)
    # 2x2x2: three internal faces per octant (each n/4 * cut ghosts), plus edges and a corner
    assert np.allclose(gh8, 3 * n * cut / 4, rtol=0.05)
    e = ellipsoid_cloud(50_000, 530.0, 0.9)
    own_r, _ = decompose_rcb(e, 64, 30.0)
    own_b, _ = decompose(e, 64, 30.0)
    assert own_r.max() - own_r.min() <= 1 and own_b.max() / own_b.mean() > 1.5
