"""The tabular exploration experiment (esm_lite.exploration)."""
from dataclasses import replace

import numpy as np
import pytest

from esm_lite import exploration, tabular

SMALL = """
#####
#S..#
#..G#
#####
"""

TINY_SETTINGS = exploration.ExplorationSettings(episodes=30, eval_every=10, n=16, k=4, n_g=16, k_g=2)


def test_success_probability_of_a_perfect_policy_is_one():
    env = tabular.parse_map(SMALL)
    dist = env.shortest_path_lengths(env.goal)
    Q_g = -dist[env.next_state].astype(float)  # move to the neighbour closest to the goal
    assert exploration.success_probability(env, Q_g, env.goal, horizon=3) == pytest.approx(1.0)
    assert exploration.success_probability(env, Q_g, env.goal, horizon=2) == pytest.approx(0.0)


@pytest.mark.parametrize("method", exploration.METHODS)
def test_same_seed_gives_the_same_curve(method):
    first = exploration.run_exploration(TINY_SETTINGS, method, seed=3)
    again = exploration.run_exploration(TINY_SETTINGS, method, seed=3)
    np.testing.assert_array_equal(first.test_success, again.test_success)
    np.testing.assert_array_equal(first.behavior_success, again.behavior_success)
    np.testing.assert_array_equal(first.behavior_goals, again.behavior_goals)
    assert first.steps.tolist() == [500, 1000, 1500]
    assert np.all((0 <= first.test_success) & (first.test_success <= 1 + 1e-9))


def test_her_pursues_the_desired_goal_and_esm_selects_achieved_goals():
    env = tabular.gridworld(TINY_SETTINGS.maze)
    her = exploration.run_exploration(TINY_SETTINGS, "her", seed=0)
    esm = exploration.run_exploration(TINY_SETTINGS, "esm", seed=0)
    assert np.all(her.behavior_goals == env.goal)
    assert np.all(esm.visits[esm.behavior_goals[1:]] > 0)
    assert len(esm.U_states) == TINY_SETTINGS.k


def test_comparison_summary_and_steps_to_success():
    results = exploration.run_comparison(TINY_SETTINGS, methods=("her",), seeds=[0, 1])
    summary = exploration.curve_summary(results["her"])
    assert summary["median"].shape == summary["q25"].shape == (3,)
    assert exploration.steps_to_success(results["her"]) is None


@pytest.mark.parametrize("change, message", [
    (dict(k=70), "k = 70 must not exceed n"),
    (dict(k_g=80), "k_g = 80 must not exceed n_g"),
    (dict(episodes=0), "episodes must be a positive"),
    (dict(horizon=-1), "horizon must be a positive"),
    (dict(gamma=1.0), "gamma must be in"),
    (dict(maze="nowhere"), "unknown maze"),
])
def test_bad_settings_are_refused(change, message):
    with pytest.raises(ValueError, match=message):
        replace(exploration.ExplorationSettings(), **change)


def test_unknown_method_is_refused():
    with pytest.raises(ValueError, match="unknown method"):
        exploration.run_exploration(TINY_SETTINGS, "random", seed=0)


def test_esm_first_scores_goals_by_the_first_reach_value():
    """ESM-FIRST's Eq. (6) is tabular.first_reach_scores where psi is the exact SR of a uniform policy."""
    settings = replace(TINY_SETTINGS, sr_gamma=0.8)
    env = tabular.gridworld(settings.maze)
    pi = tabular.uniform_policy(env)
    psi = tabular.state_action_sr(env, pi, settings.sr_gamma)
    M = tabular.successor_representation(tabular.policy_transition_matrix(env, pi), settings.sr_gamma)
    buffer = exploration.ReplayBuffer(4, settings.horizon)
    walk = np.random.default_rng(0)
    for _ in range(4):
        states, actions, _ = exploration.rollout(env, np.zeros((env.n_states, env.n_states, 4)), env.goal,
                                                 replace(settings, epsilon=1.0), walk)
        buffer.add(states, actions, env.goal)
    for first_reach in (False, True):
        goals, U_states = exploration.esm_behavior_goals(psi, buffer, settings, np.random.default_rng(5), first_reach)
        rng = np.random.default_rng(5)  # the same draws again, by hand
        e, t = buffer.sample(settings.n, rng)
        s, a = buffer.states[e, t], buffer.actions[e, t]
        from esm_lite import matching
        U = matching.select_diverse(matching.similarity_matrix(psi[s, a]), settings.k)
        candidates = np.unique(buffer.achieved_goals(settings.n_g, rng))
        scores = (tabular.first_reach_scores(psi, M, s[U], a[U], candidates, settings.sr_gamma) if first_reach
                  else psi[s[U], a[U]][:, candidates].sum(axis=0))
        np.testing.assert_array_equal(U_states, s[U])
        np.testing.assert_array_equal(goals, candidates[matching.select_goals(scores, settings.k_g)])
    first = exploration.run_exploration(TINY_SETTINGS, "esm-first", seed=3)
    assert len(first.U_states) == TINY_SETTINGS.k and first.psi is not None
