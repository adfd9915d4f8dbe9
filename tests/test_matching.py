"""Successor matching on arrays: F, the greedy diverse set U and the Eq. (6) goal choice."""
import itertools

import numpy as np
import pytest

from esm_lite import matching


def _random_psi(rng, n=9, d=5):
    return rng.normal(size=(n, d))


def test_normalize_rows_gives_unit_rows_and_keeps_zero_rows():
    psi = np.array([[3.0, 4.0], [0.0, 0.0], [-1.0, 0.0]])
    unit = matching.normalize_rows(psi)
    np.testing.assert_allclose(unit, [[0.6, 0.8], [0.0, 0.0], [-1.0, 0.0]])


def test_similarity_matrix_is_cosine_similarity():
    psi = _random_psi(np.random.default_rng(0))
    F = matching.similarity_matrix(psi)
    norms = np.linalg.norm(psi, axis=1)
    np.testing.assert_allclose(F, psi @ psi.T / np.outer(norms, norms))
    np.testing.assert_allclose(np.diag(F), 1.0)


def _brute_force_greedy(F, k, first):
    """Step by step: among the rows not chosen, the one whose largest similarity to U is smallest."""
    U = [first]
    while len(U) < k:
        candidates = [j for j in range(len(F)) if j not in U]
        U.append(min(candidates, key=lambda j: (max(F[j, u] for u in U), j)))
    return U


@pytest.mark.parametrize("seed", range(20))
def test_select_diverse_equals_brute_force_max_min(seed):
    rng = np.random.default_rng(seed)
    F = matching.similarity_matrix(_random_psi(rng, n=int(rng.integers(2, 10))))
    n = len(F)
    k = int(rng.integers(1, n + 1))
    first = int(np.argmin([(F[i].sum() - F[i, i]) / max(n - 1, 1) for i in range(n)]))
    np.testing.assert_array_equal(matching.select_diverse(F, k), _brute_force_greedy(F, k, first))
    other = int(rng.integers(n))
    np.testing.assert_array_equal(matching.select_diverse(F, k, first=other), _brute_force_greedy(F, k, other))


@pytest.mark.parametrize("seed", range(10))
def test_select_diverse_is_within_twice_the_best_k_center_radius(seed):
    """With distance ||x_i - x_j|| = sqrt(2 - 2F) the greedy is the farthest-point 2-approximation."""
    rng = np.random.default_rng(100 + seed)
    F = matching.similarity_matrix(_random_psi(rng, n=8, d=3))
    D = np.sqrt(np.maximum(2.0 - 2.0 * F, 0.0))
    k = 3
    radius = lambda U: D[:, list(U)].min(axis=1).max()
    best = min(radius(U) for U in itertools.combinations(range(len(F)), k))
    assert radius(matching.select_diverse(F, k)) <= 2.0 * best + 1e-12


def test_select_diverse_returns_distinct_indices_and_all_rows_for_k_equal_n():
    F = matching.similarity_matrix(_random_psi(np.random.default_rng(3), n=6))
    assert sorted(matching.select_diverse(F, 6)) == list(range(6))


@pytest.mark.parametrize("k", [0, 7, 2.5])
def test_select_diverse_refuses_bad_k(k):
    F = np.eye(6)
    with pytest.raises(ValueError, match="k"):
        matching.select_diverse(F, k)


def test_select_diverse_refuses_non_square_F_and_bad_first():
    with pytest.raises(ValueError, match="square"):
        matching.select_diverse(np.zeros((3, 4)), 2)
    with pytest.raises(ValueError, match="first"):
        matching.select_diverse(np.eye(3), 2, first=5)


def test_goal_scores_is_eq6_sum_over_U():
    rng = np.random.default_rng(4)
    k, n_g, d = 4, 6, 3
    psi_U, phi_UG = rng.normal(size=(k, d)), rng.normal(size=(k, n_g, d))
    expected = [sum(psi_U[i] @ phi_UG[i, j] for i in range(k)) for j in range(n_g)]
    np.testing.assert_allclose(matching.goal_scores(psi_U, phi_UG), expected)


def test_goal_scores_from_weights_matches_broadcast_phi():
    rng = np.random.default_rng(5)
    psi_U, w_G = rng.normal(size=(4, 3)), rng.normal(size=(6, 3))
    phi_UG = np.broadcast_to(w_G, (4, 6, 3))
    np.testing.assert_allclose(matching.goal_scores_from_weights(psi_U, w_G), matching.goal_scores(psi_U, phi_UG))


def test_goal_scores_refuses_mismatched_shapes():
    with pytest.raises(ValueError, match="phi_UG must have shape"):
        matching.goal_scores(np.zeros((4, 3)), np.zeros((5, 6, 3)))
    with pytest.raises(ValueError, match="psi_U must be a 2-D"):
        matching.goal_scores(np.zeros(3), np.zeros((1, 6, 3)))


@pytest.mark.parametrize("seed", range(10))
def test_select_goals_equals_brute_force_eq6(seed):
    rng = np.random.default_rng(200 + seed)
    k, n_g, d, k_g = 3, 7, 4, 3
    psi_U, phi_UG = rng.normal(size=(k, d)), rng.normal(size=(k, n_g, d))
    scores = matching.goal_scores(psi_U, phi_UG)
    objective = lambda G: sum(psi_U[i] @ phi_UG[i, j] for j in G for i in range(k))
    best = max(itertools.combinations(range(n_g), k_g), key=objective)
    assert set(matching.select_goals(scores, k_g)) == set(best)


def test_select_goals_orders_best_first_and_breaks_ties_by_lower_index():
    np.testing.assert_array_equal(matching.select_goals([1.0, 3.0, 3.0, 2.0, 3.0], 3), [1, 2, 4])


@pytest.mark.parametrize("k_g", [0, 6])
def test_select_goals_refuses_bad_k_g(k_g):
    with pytest.raises(ValueError, match="k_g"):
        matching.select_goals(np.zeros(5), k_g)
