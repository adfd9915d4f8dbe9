"""Gridworlds and successor representations (esm_lite.tabular)."""
import numpy as np
import pytest

from esm_lite import tabular

SMALL = """
#####
#S..#
#..G#
#####
"""

@pytest.fixture(scope="module")
def four_rooms():
    return tabular.gridworld("four_rooms", slip=0.1)


def _random_policy(env, rng):
    return rng.dirichlet(np.ones(env.n_actions), size=env.n_states)


@pytest.mark.parametrize("seed", range(5))
def test_closed_form_sr_inverts_i_minus_gamma_p(four_rooms, seed):
    rng = np.random.default_rng(seed)
    P_pi = tabular.policy_transition_matrix(four_rooms, _random_policy(four_rooms, rng))
    np.testing.assert_allclose(P_pi.sum(axis=1), 1.0)
    M = tabular.successor_representation(P_pi, 0.9)
    np.testing.assert_allclose((np.eye(len(M)) - 0.9 * P_pi) @ M, np.eye(len(M)), atol=1e-9)
    np.testing.assert_allclose(M.sum(axis=1), 1.0 / (1.0 - 0.9))


def test_td_learned_sr_is_close_to_closed_form():
    env = tabular.parse_map(SMALL)
    pi = tabular.uniform_policy(env)
    M = tabular.successor_representation(tabular.policy_transition_matrix(env, pi), 0.8)
    s, s_next = tabular.sample_transitions(env, pi, 40_000, np.random.default_rng(0))
    M_td, errors = tabular.td_successor_representation(s, s_next, env.n_states, 0.8, 0.01,
                                                       checkpoints=[100, 40_000], M_true=M)
    assert np.abs(M_td - M).max() < 0.2  # about 10% of the largest entry of M (2.2)
    assert errors[-1] < errors[0]


def test_state_action_sr_averages_to_state_sr_and_gives_successor_features(four_rooms):
    rng = np.random.default_rng(1)
    pi = _random_policy(four_rooms, rng)
    M = tabular.successor_representation(tabular.policy_transition_matrix(four_rooms, pi), 0.9)
    M_sa = tabular.state_action_sr(four_rooms, pi, 0.9)
    np.testing.assert_allclose(np.einsum("sa,sat->st", pi, M_sa), M, atol=1e-9)
    phi = rng.normal(size=(four_rooms.n_states, 3))
    psi = tabular.successor_features(M, phi)
    P_pi = tabular.policy_transition_matrix(four_rooms, pi)
    np.testing.assert_allclose(psi, phi + 0.9 * P_pi @ psi, atol=1e-9)  # Eq. (1) as a Bellman equation


def test_values_and_goal_q_values_satisfy_bellman(four_rooms):
    pi = tabular.uniform_policy(four_rooms)
    M_sa = tabular.state_action_sr(four_rooms, pi, 0.9)
    M = tabular.successor_representation(tabular.policy_transition_matrix(four_rooms, pi), 0.9)
    for goal in (four_rooms.goal, 7):
        r = tabular.goal_features(four_rooms.n_states, goal)[0]
        V = tabular.values(M, r)
        Q = tabular.goal_q_values(M_sa, goal)
        np.testing.assert_allclose(Q, r[:, None] + 0.9 * four_rooms.P @ V, atol=1e-9)
        np.testing.assert_allclose((pi * Q).sum(axis=1), V, atol=1e-9)


def test_greedy_policy_splits_ties_and_mixes_epsilon():
    pi = tabular.greedy_policy(np.array([[1.0, 1.0, 0.0, 0.0], [0.0, 2.0, 0.0, 0.0]]), epsilon=0.2)
    np.testing.assert_allclose(pi, [[0.45, 0.45, 0.05, 0.05], [0.05, 0.85, 0.05, 0.05]])


def test_leading_sr_eigenvector_is_constant_for_the_random_walk(four_rooms):
    pi = tabular.uniform_policy(four_rooms)
    M = tabular.successor_representation(tabular.policy_transition_matrix(four_rooms, pi), 0.9)
    eigvals, eigvecs = tabular.sr_eigenvectors(M, 3)
    assert eigvals[0] == pytest.approx(10.0)
    assert np.ptp(np.abs(eigvecs[:, 0])) < 1e-9
    assert eigvals[0] >= eigvals[1] >= eigvals[2]


@pytest.mark.parametrize("ascii_map, message", [
    ("#####\n#..G#\n#####", "exactly one start"),
    ("#####\n#S..#\n#####", "exactly one goal"),
    ("#####\n#SS.G#\n#####", "ragged"),
    ("######\n#SS.G#\n######", "exactly one start"),
    ("#####\n#S#G#\n#####", "cannot be reached"),
    ("#####\n#S.x#\n#G..#\n#####", "unknown map characters"),
    ("\n\n", "empty"),
])
def test_malformed_maps_are_refused(ascii_map, message):
    with pytest.raises(ValueError, match=message):
        tabular.parse_map(ascii_map)


def test_map_states_and_shortest_path():
    env = tabular.parse_map(SMALL)
    assert env.n_states == 6 and env.shape == (4, 5)
    assert env.shortest_path_lengths(env.start)[env.goal] == 3
    np.testing.assert_allclose(env.P.sum(axis=2), 1.0)
    assert np.isnan(env.to_grid(np.arange(6))[0, 0])


def test_u_maze_goal_is_far_from_start():
    env = tabular.gridworld("u_maze")
    assert env.shortest_path_lengths(env.start)[env.goal] >= 20


def test_bad_shapes_are_refused(four_rooms):
    with pytest.raises(ValueError, match="pi must have shape"):
        tabular.policy_transition_matrix(four_rooms, np.ones((3, 4)) / 4)
    with pytest.raises(ValueError, match="phi must have shape"):
        tabular.successor_features(np.eye(four_rooms.n_states), np.ones((3, 2)))
    with pytest.raises(ValueError, match="values must have shape"):
        four_rooms.to_grid(np.ones(3))


def test_monte_carlo_sr_agrees_with_the_closed_form(four_rooms):
    pi = tabular.uniform_policy(four_rooms)
    M_sa = tabular.state_action_sr(four_rooms, pi, 0.8)
    mean, se = tabular.monte_carlo_sr(four_rooms, pi, four_rooms.start, 1, 0.8, 3000, np.random.default_rng(0))
    assert mean.sum() == pytest.approx((1 - 0.8 ** np.ceil(np.log(1e-4) / np.log(0.8))) / 0.2, rel=1e-9)
    assert np.abs(mean - M_sa[four_rooms.start, 1]).max() < 0.05
    visited = M_sa[four_rooms.start, 1] > 0.01  # far states: a handful of walks, a heavy tail
    assert np.mean((np.abs(mean - M_sa[four_rooms.start, 1]) <= 3 * se)[visited]) > 0.9
    wrong = tabular.state_action_sr(four_rooms, pi, 0.7)[four_rooms.start, 1]  # another discount is far off
    assert np.abs(mean - wrong).max() > 0.2


def test_first_reach_q_is_m_over_its_revisit_factor(four_rooms):
    pi = tabular.uniform_policy(four_rooms)
    gamma, goal = 0.9, four_rooms.goal
    M = tabular.successor_representation(tabular.policy_transition_matrix(four_rooms, pi), gamma)
    M_sa = tabular.state_action_sr(four_rooms, pi, gamma)
    Q = tabular.first_reach_q(four_rooms, pi, goal, gamma)
    off = np.arange(four_rooms.n_states) != goal
    assert np.all((Q >= 0) & (Q <= 1))
    np.testing.assert_allclose(M_sa[off, :, goal], gamma * M[goal, goal] * Q[off])
    # one step from the goal with no slip: reached at the first step, Q = gamma^0 = 1
    env = tabular.parse_map(SMALL)
    Q_small = tabular.first_reach_q(env, tabular.greedy_policy(-env.shortest_path_lengths(env.goal)[env.next_state].astype(float)),
                                    env.goal, 0.9)
    neighbour = int(np.flatnonzero(env.shortest_path_lengths(env.goal) == 1)[0])
    assert Q_small[neighbour].max() == pytest.approx(1.0)


def test_first_reach_from_sr_is_first_reach_q_for_every_goal(four_rooms):
    rng = np.random.default_rng(3)
    pi = rng.dirichlet(np.ones(four_rooms.n_actions), size=four_rooms.n_states)
    gamma = 0.8
    M = tabular.successor_representation(tabular.policy_transition_matrix(four_rooms, pi), gamma)
    M_sa = tabular.state_action_sr(four_rooms, pi, gamma)
    Q = tabular.first_reach_from_sr(M_sa, M, gamma)
    for goal in (0, four_rooms.goal, 50):  # the goal's own row included: M(g, a, g) counts the visit at time 0
        np.testing.assert_allclose(Q[:, :, goal], tabular.first_reach_q(four_rooms, pi, goal, gamma), atol=1e-10)
    s_U, a_U, candidates = np.array([0, 5, 50]), np.array([1, 2, 3]), np.array([0, 50, 7])
    np.testing.assert_allclose(tabular.first_reach_scores(M_sa, M, s_U, a_U, candidates, gamma),
                               Q[s_U, a_U][:, candidates].sum(axis=0))
    with pytest.raises(ValueError, match="M_sa must have shape"):
        tabular.first_reach_from_sr(M, M, gamma)


def test_four_rooms_of_gives_each_room_a_label_and_the_figure_outlines_rows_only():
    import matplotlib
    matplotlib.use("Agg")
    from esm_lite import matching, tabular_plots
    env = tabular.gridworld("four_rooms")
    room = tabular_plots.four_rooms_of(env)
    assert room.shape == (env.n_states,) and set(room.tolist()) == {0, 1, 2, 3}
    assert room[env.start] == 0                               # the start is in the upper-left room
    rng = np.random.default_rng(0)
    states = rng.integers(env.n_states, size=20)
    F = matching.similarity_matrix(rng.random((20, 5)))
    U = matching.select_diverse(F, 3, first=0)
    fig, rooms = tabular_plots.plot_similarity_by_room(env, F, U, states)
    assert np.array_equal(rooms, room[states])
    assert len(fig.axes[0].patches) == len(U)                 # U's rows, not its columns
