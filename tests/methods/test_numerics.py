"""The rank rule of methods.numerics against matrices with known singular values and null spaces.

Every matrix is built as U diag(s) V^T from seeded random orthogonal factors, so its rank,
range and null space are known in closed form; the shared-unknowns test builds systems whose
undetermined directions are chosen, and checks them against scipy's null space of the whole
system as well.
"""

import numpy as np
import pytest
import scipy.linalg
from scipy.stats import ortho_group

from methods.numerics import (RANK_RTOL, min_norm_solve, null_space, numerical_rank, positive_definite_on,
                              range_basis, shared_null_directions)


def orthogonal(n, seed):
    return ortho_group.rvs(n, random_state=seed)


def with_singular_values(s, m, n, seed=0):
    """U[:, :k] diag(s) V[:, :k]^T with random orthogonal U (m, m), V (n, n); returns M, U, V."""
    U, V = orthogonal(m, seed), orthogonal(n, seed + 1)
    k = len(s)
    return U[:, :k] @ np.diag(s) @ V[:, :k].T, U, V


def same_subspace(A, B, atol):
    """Orthonormal A and B span the same subspace: equal orthogonal projectors."""
    assert A.shape == B.shape
    np.testing.assert_allclose(A @ A.T, B @ B.T, atol=atol)


# ------------------------------------------------------------------ the rule itself
@pytest.mark.parametrize("scale", [1e-8, 1.0, 1e8])
def test_rank_null_space_and_range_follow_the_relative_rule(scale):
    # sigma_max = 10: the threshold is 1e-8; 1e-7 counts, 5e-11 and 0 do not
    s = scale * np.array([10.0, 3.0, 1.0, 1e-7, 5e-11, 0.0])
    M, U, V = with_singular_values(s, 8, 6)
    assert numerical_rank(M) == 4
    # the null space is spanned by the last two right singular vectors (gap 1e-7 over round-off 1e-15)
    same_subspace(null_space(M), V[:, 4:], atol=1e-6)
    same_subspace(range_basis(M), U[:, :4], atol=1e-6)


def test_threshold_is_tau_times_the_largest_singular_value():
    s = np.array([1.0, 1.01 * RANK_RTOL, 0.99 * RANK_RTOL])
    M, _, _ = with_singular_values(s, 5, 4, seed=3)
    assert numerical_rank(M) == 2
    assert numerical_rank(M, rtol=1e-12) == 3
    assert numerical_rank(M, rtol=0.5) == 1


def test_a_reference_makes_a_small_part_of_a_system_zero():
    """Relative to itself the part has full rank; relative to the system it belongs to, not."""
    M, _, V = with_singular_values(np.array([1e-3, 1e-7]), 4, 2, seed=5)
    assert numerical_rank(M) == 2
    assert numerical_rank(M, reference=1e3) == 1          # 1e-7 <= 1e-9 * 1e3
    same_subspace(null_space(M, reference=1e3), V[:, 1:], atol=1e-9)


def test_zero_and_empty_matrices():
    Z = np.zeros((3, 4))
    assert numerical_rank(Z) == 0
    np.testing.assert_array_equal(null_space(Z), np.eye(4))
    assert range_basis(Z).shape == (3, 0)
    np.testing.assert_array_equal(null_space(np.zeros((0, 3))), np.eye(3))
    assert numerical_rank(np.zeros((0, 3))) == 0


def test_wide_matrix_has_the_directions_beyond_its_rows_in_its_null_space():
    M, _, V = with_singular_values(np.array([2.0, 1.0]), 2, 5, seed=7)
    same_subspace(null_space(M), V[:, 2:], atol=1e-12)


def test_min_norm_solution_matches_the_closed_form_and_scipy():
    s = np.array([5.0, 2.0, 1e-12])
    M, U, V = with_singular_values(s, 6, 3, seed=11)
    b = np.random.default_rng(0).standard_normal(6)
    # closed form over the singular values that count: 1e-12 <= 1e-9 * 5 is cut
    expected = V[:, :2] @ ((U[:, :2].T @ b) / s[:2])
    np.testing.assert_allclose(min_norm_solve(M, b), expected, rtol=1e-10, atol=1e-12)
    # of full rank, it is the least-squares solution (scipy's LAPACK gelsd)
    M_full, _, _ = with_singular_values(np.array([5.0, 2.0, 0.5]), 6, 3, seed=12)
    np.testing.assert_allclose(min_norm_solve(M_full, b), scipy.linalg.lstsq(M_full, b)[0], rtol=1e-12)
    # several right-hand sides at once
    B = np.random.default_rng(1).standard_normal((6, 2))
    np.testing.assert_allclose(min_norm_solve(M, B), np.column_stack([min_norm_solve(M, c) for c in B.T]))


# ------------------------------------------------------------------ shared unknowns
def system_with_undetermined(D, m, r, seed):
    """(M_s, M_o, W): M_s D = -M_o (-W) lies in range(M_o), and M_s is injective on D^⊥ modulo it.

    M_s = P G (I - D D^T) + M_o W D^T with P the projector onto range(M_o)^⊥, so the shared
    directions the own unknowns compensate are exactly span(D), with own move w = -W c for d = D c.
    """
    rng = np.random.default_rng(seed)
    q, k = D.shape
    M_o = rng.standard_normal((m, r))
    Q = np.linalg.qr(M_o)[0]
    G = rng.standard_normal((m, q))
    W = rng.standard_normal((r, k))
    M_s = (G - Q @ (Q.T @ G)) @ (np.eye(q) - D @ D.T) + M_o @ W @ D.T
    return M_s, M_o, W


def test_shared_null_directions_of_one_block_are_the_chosen_ones():
    q = 5
    D = orthogonal(q, 20)[:, :2]
    M_s, M_o, W = system_with_undetermined(D, m=12, r=3, seed=21)
    directions, moves = shared_null_directions([(M_s, M_o)])
    same_subspace(directions, D, atol=1e-9)
    # the own unknowns move as constructed: w = -W D^T d, so that M_s d + M_o w = 0
    np.testing.assert_allclose(moves[0], -W @ D.T @ directions, atol=1e-9)
    np.testing.assert_allclose(M_s @ directions + M_o @ moves[0], 0.0, atol=1e-9)
    # independent check: the shared part of scipy's null space of the whole system
    full = scipy.linalg.null_space(np.hstack([M_s, M_o]))
    same_subspace(directions, np.linalg.qr(full[:q])[0][:, :2], atol=1e-9)


def test_shared_null_directions_of_several_blocks_intersect():
    """Block 1 leaves span(a, b) open, block 2 span(a, c): together only a."""
    a, b, c = orthogonal(4, 30)[:, :3].T
    blocks, Ws = [], []
    for pair, seed in (((a, b), 31), ((a, c), 32)):
        M_s, M_o, W = system_with_undetermined(np.column_stack(pair), m=9, r=2, seed=seed)
        blocks.append((M_s, M_o))
        Ws.append(W)
    directions, moves = shared_null_directions(blocks)
    same_subspace(directions, a[:, None], atol=1e-9)
    for (M_s, M_o), w in zip(blocks, moves):
        np.testing.assert_allclose(M_s @ directions + M_o @ w, 0.0, atol=1e-9)


def test_shared_null_directions_do_not_depend_on_units():
    """Rescaling the shared unknowns by S maps the undetermined directions by S^-1."""
    D = np.array([[1.0], [1.0], [0.0]]) / np.sqrt(2.0)
    M_s, M_o, _ = system_with_undetermined(D, m=8, r=2, seed=41)
    S = np.diag([1e6, 1.0, 1e-6])   # unscaled, the last column would count as zero
    directions, _ = shared_null_directions([(M_s @ S, 1e5 * M_o)])
    expected = np.linalg.solve(S, D)
    same_subspace(directions, expected / np.linalg.norm(expected), atol=1e-9)


def test_identified_shared_unknowns_and_blocks_without_own_unknowns():
    rng = np.random.default_rng(50)
    M_s, M_o = rng.standard_normal((10, 3)), rng.standard_normal((10, 4))
    directions, moves = shared_null_directions([(M_s, M_o), (rng.standard_normal((5, 3)), np.zeros((5, 0)))])
    assert directions.shape == (3, 0) and [m.shape for m in moves] == [(4, 0), (0, 0)]
    # a zero column is an undetermined parameter
    M_s[:, 1] = 0.0
    directions, _ = shared_null_directions([(M_s, M_o)])
    same_subspace(directions, np.eye(3)[:, [1]], atol=1e-12)


# ------------------------------------------------------------------ definiteness on a subspace
def test_positive_definite_on_a_subspace():
    Q = orthogonal(4, 60)
    H = Q @ np.diag([4.0, 1.0, 1e-12, -2.0]) @ Q.T
    assert positive_definite_on(H, Q[:, :2])
    assert not positive_definite_on(H, Q[:, :3])           # 1e-12 <= 1e-9 * 4: no curvature
    assert positive_definite_on(H, Q[:, :3], rtol=1e-14)
    assert not positive_definite_on(H, Q[:, [0, 3]])       # negative curvature
    assert not positive_definite_on(H)
    assert positive_definite_on(H, np.zeros((4, 0)))       # a trivial subspace
