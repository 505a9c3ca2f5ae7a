"""The proxies' point grids answer what scipy's k-d tree answers: the twins' pairs (the nearest of the eight nearest
target points within the reach whose normal faces the moved point's way), and which points have another within a
reach (``PointGrid.within``)."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from usdanim.proxies.facing_pairs import NEIGHBOURS, FacingGrid
from usdanim.proxies.point_grid import PointGrid


def _kd_pairs(moved, moved_normals, target_normals, tree, reach):
    distance, j = tree.query(moved, k=NEIGHBOURS, distance_upper_bound=reach)
    found = np.isfinite(distance)
    j = np.where(found, j, 0)
    agree = found & (np.einsum("nc,nkc->nk", moved_normals, target_normals[j]) > 0.5)
    first = np.argmax(agree, axis=1)
    rows = np.arange(len(moved))
    return agree[rows, first], j[rows, first]


def _surface(rng, n):
    """Points 2 cm apart or so on a box's faces (a chair-sized one), with their outward normals."""
    axis = rng.integers(0, 3, n)
    side = rng.choice([-1.0, 1.0], n)
    points = rng.uniform(-0.25, 0.25, (n, 3)) * np.array([1.0, 2.0, 1.0])
    half = np.array([0.25, 0.5, 0.25])
    points[np.arange(n), axis] = side * half[axis]
    normals = np.zeros((n, 3))
    normals[np.arange(n), axis] = side
    return points + np.array([1.0, 0.5, -2.0]), normals


@pytest.mark.parametrize("reach", [0.05, 0.03, 0.02])
def test_grid_pairs_equal_the_kd_trees(reach):
    rng = np.random.default_rng(7)
    target, target_normals = _surface(rng, 2500)
    grid = FacingGrid(target, target_normals, 0.05)
    tree = cKDTree(target)
    for _ in range(5):
        moved, moved_normals = _surface(rng, 2000)
        moved = moved + rng.normal(0.0, 0.02, moved.shape)  # some within reach, some far, some facing away
        moved_normals = moved_normals * rng.choice([1.0, -1.0], (len(moved), 1), p=[0.8, 0.2])
        ok, j = grid.pairs(moved, moved_normals, reach)
        want_ok, want_j = _kd_pairs(moved, moved_normals, target_normals, tree, reach)
        assert 0.2 < want_ok.mean() < 0.95  # the case is a mix
        nearest = tree.query(moved)[1]
        assert (want_ok & (want_j != nearest)).any()  # some pair past a nearest that faces away
        np.testing.assert_array_equal(ok, want_ok)
        np.testing.assert_array_equal(j[ok], want_j[want_ok])
        assert (j[~ok] == 0).all()


def test_points_outside_the_grid_and_too_wide_a_reach():
    target, normals = _surface(np.random.default_rng(1), 300)
    grid = FacingGrid(target, normals, 0.05)
    ok, _ = grid.pairs(target + np.array([0.0, 3.0, 0.0]), normals, 0.05)  # far above it
    assert not ok.any()
    ok, j = grid.pairs(target, normals, 0.02)  # on it: each point's own
    assert ok.all() and (j == np.arange(len(target))).all()
    ok, j = FacingGrid(np.zeros((0, 3)), np.zeros((0, 3)), 0.05).pairs(target, normals, 0.05)  # no surface
    assert not ok.any() and (j == 0).all() and len(ok) == len(target)
    with pytest.raises(ValueError, match="wider"):
        grid.pairs(target, normals, 0.06)


@pytest.mark.parametrize(("cell", "reach"), [(0.05, 0.05), (0.05, 0.02), (0.02, 0.02)])
def test_within_a_reach_is_the_kd_trees_distance_under_it(cell, reach):
    """On query points scattered round a box's surface, some in reach and some not, and some just off a
    cell's edge: the grid's answer is the k-d tree's ``distance < reach``, point for point, including queries
    outside the grid's box and a grid of no points."""
    rng = np.random.default_rng(3)
    target, _ = _surface(rng, 4000)
    grid, tree = PointGrid(target, cell), cKDTree(target)
    queries = np.vstack([_surface(rng, 3000)[0] + rng.normal(0.0, 0.03, (3000, 3)),
                         target[:200] + np.array([0.0, 1.2, 0.0])])  # fmt: skip
    got = grid.within(queries, reach)
    want = tree.query(queries, distance_upper_bound=reach)[0] < reach
    assert 0.2 < want.mean() < 0.9
    np.testing.assert_array_equal(got, want)
    assert not PointGrid(np.zeros((0, 3)), cell).within(queries, reach).any()
    with pytest.raises(ValueError, match="wider"):
        grid.within(queries, cell + 0.01)
