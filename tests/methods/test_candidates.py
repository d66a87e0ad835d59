"""Candidate constraint sets from data (P1 §2.2, chapter III addendum): tight, containing, typed errors."""

import numpy as np
import pytest

from ioc_envs import ConfigError
from ioc_envs.core.constraints import EllipsoidConstraint
from methods.candidates import build_candidates

RNG = np.random.default_rng(0)
POINTS = RNG.standard_normal((60, 3)) * [1.0, 2.0, 0.5]          # rows [x0, x1, u0]


@pytest.mark.parametrize("kind", ["input-bounds", "box", "convex-hull", "ellipsoid"])
def test_candidates_contain_the_data_and_are_tight(kind):
    cands = build_candidates(kind, POINTS, 2, 1)
    values = cands.values(POINTS)
    assert values.shape == (60, cands.n_rows) and len(cands.labels) == cands.n_rows
    assert values.max() <= 1e-9                                   # (P1-9d): the data are feasible
    np.testing.assert_allclose(values.max(axis=0), 0.0, atol=1e-7)  # every candidate touches the data


def test_convex_hull_is_the_set_of_convex_combinations():
    """(P1-9d)'s candidate set is conv(data): a point q satisfies every row iff some lambda >= 0 with
    sum lambda = 1 has Z' lambda = q (a feasibility LP solved by scipy/HiGHS, not by Qhull); the box
    holds q iff min(Z) <= q <= max(Z) per coordinate."""
    from scipy.optimize import linprog

    hull, box = build_candidates("convex-hull", POINTS, 2, 1), build_candidates("box", POINTS, 2, 1)
    rng = np.random.default_rng(1)
    queries = rng.standard_normal((200, 3)) * [1.0, 2.0, 0.5] * 1.5
    inside = 0
    for q in queries:
        margin = hull.values(q[None, :]).max()
        if abs(margin) < 1e-6:          # on a facet to round-off: membership undecided by either side
            continue
        lp = linprog(np.zeros(len(POINTS)), A_eq=np.vstack([POINTS.T, np.ones(len(POINTS))]), b_eq=np.r_[q, 1.0],
                     bounds=(0, None), method="highs")
        assert (margin < 0) == (lp.status == 0), q
        inside += int(margin < 0)
        in_box = bool(np.all((POINTS.min(axis=0) <= q) & (q <= POINTS.max(axis=0))))
        assert (box.values(q[None, :]).max() <= 0) == in_box
    assert 20 < inside < 180            # both answers occur among the queries


@pytest.mark.parametrize("kind", ["box", "convex-hull", "ellipsoid"])
def test_the_rows_as_stage_constraints(kind):
    """What a fitted result reports (FittedResult.identified_constraints) evaluates like the candidate rows."""
    cands = build_candidates(kind, POINTS, 2, 1)
    constraints = cands.constraints()
    assert tuple(c.label for c in constraints) == cands.labels
    assert sum(isinstance(c, EllipsoidConstraint) for c in constraints) == (kind == "ellipsoid")
    values = np.column_stack([c.values(POINTS[:, :2], POINTS[:, 2:]) for c in constraints])
    np.testing.assert_allclose(values, cands.values(POINTS), atol=1e-12)


def test_input_bounds_are_p1_13():
    cands = build_candidates("input-bounds", POINTS, 2, 1)
    g_u, g_l = POINTS[:, 2].max(), (-POINTS[:, 2]).max()
    assert cands.labels == (f"u0 <= {g_u:.6g}", f"u0 >= {-g_l:.6g}")
    np.testing.assert_allclose(cands.gradients(POINTS[:2]), [[[0, 0, 1], [0, 0, -1]]] * 2)
    assert build_candidates("box", POINTS, 2, 1).n_rows == 6


def test_convex_hull_merges_coplanar_facets_and_handles_flat_data():
    cube = np.array([[a, b, c] for a in (0, 1) for b in (0, 1) for c in (0, 2)], dtype=float)
    hull = build_candidates("convex-hull", cube, 2, 1)
    assert hull.n_rows == 6 and "u0 <= 2" in hull.labels and "x0 >= 0" in hull.labels
    flat = np.column_stack([RNG.standard_normal((30, 2)), np.full(30, 5.0)])   # constant input
    cands = build_candidates("convex-hull", flat, 2, 1)
    assert {"u0 <= 5", "u0 >= 5"} <= set(cands.labels)
    assert cands.values(flat).max() <= 1e-9


def test_ellipsoid_is_the_minimum_volume_one():
    angles = np.linspace(0, 2 * np.pi, 40, endpoint=False)
    circle = np.column_stack([3 + 2 * np.cos(angles), 1 + 2 * np.sin(angles)])
    cands = build_candidates("ellipsoid", circle, 1, 1)
    # {z : ||A z + b|| <= 1} is the circle itself: A = I / 2 up to rotation, centre (3, 1)
    np.testing.assert_allclose(cands.A.T @ cands.A, np.eye(2) / 4, atol=1e-6)
    np.testing.assert_allclose(np.linalg.solve(cands.A, -cands.b), [3, 1], atol=1e-6)
    assert cands.labels == ("ellipsoid(x, u) <= 1",)


def test_candidate_errors():
    with pytest.raises(ConfigError, match="unknown candidate"):
        build_candidates("polytope", POINTS, 2, 1)
    with pytest.raises(ConfigError, match="max_candidates"):
        build_candidates("convex-hull", POINTS, 2, 1, max_rows=10)
    assert build_candidates("none", POINTS, 2, 1).n_rows == 0


def test_grouped_candidates_are_built_per_group_and_embedded():
    rng = np.random.default_rng(0)
    Z = rng.standard_normal((40, 5))
    box = build_candidates("box", Z, 3, 2, groups=((0, 2), (4,)))
    assert box.labels == tuple(f"{n} {op} {v:.6g}" for n, col in (("x0", 0), ("x2", 2), ("u1", 4))
                               for op, v in (("<=", Z[:, col].max()), (">=", Z[:, col].min())))
    assert np.all(box.P[:, [1, 3]] == 0)                                   # no candidate on other columns
    hull = build_candidates("convex-hull", Z, 3, 2, groups=((0, 1, 2),))
    # the hull of the group's columns, embedded: every point inside, columns 3 and 4 untouched
    assert np.all(hull.P[:, 3:] == 0) and (hull.values(Z) <= 1e-9).all()
    assert np.isclose(hull.values(Z).max(axis=0), 0.0, atol=1e-9).all()  # each facet tight at a point
    with pytest.raises(ConfigError):
        build_candidates("ellipsoid", Z, 3, 2, groups=((0, 1),))
    with pytest.raises(ConfigError):
        build_candidates("box", Z, 3, 2, groups=((0, 7),))
