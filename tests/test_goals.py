"""Behaviour-goal selectors (esm_lite.goals): shapes and provenance of the goals, Eq. (6)
by brute force, OMEGA's pick and mixture, and the scope of the settings."""
import csv
import itertools
import re

import numpy as np
import pytest

from esm_lite import goals
from esm_lite.agent import DDPG
from esm_lite.buffer import EpisodeBuffer
from esm_lite.config import TrainConfig
from esm_lite.train import train

OBS_DIM, GOAL_DIM, ACT_DIM, T = 4, 2, 2, 12


def make_config(**kw):
    settings = dict(hidden=16, layers=1, successor_dim=8, n=16, k=4, n_g=6, k_g=2, selector_warmup=3,
                    updates_per_step=0.0, eval_every=0)
    return TrainConfig.for_task("point-umaze", **{**settings, **kw})


def filled_buffer(episodes=8, seed=0):
    """Random episodes: obs[t] = (ag[t], noise), ag a random walk from (0, 0)."""
    rng = np.random.default_rng(seed)
    buffer = EpisodeBuffer(episodes, T, OBS_DIM, GOAL_DIM, ACT_DIM)
    for _ in range(episodes):
        L = int(rng.integers(4, T + 1))
        ag = np.cumsum(rng.normal(size=(L + 1, GOAL_DIM)), axis=0).astype(np.float32)
        ag[0] = 0.0
        obs = np.concatenate([ag, rng.normal(size=(L + 1, OBS_DIM - GOAL_DIM))], axis=1)
        actions = rng.uniform(-1, 1, size=(L, ACT_DIM))
        buffer.store_episode(obs, ag, actions, ag[-1], np.array([5.0, 5.0]), bool(rng.random() < 0.5))
    return buffer


def make_agent(config, buffer):
    agent = DDPG(OBS_DIM, GOAL_DIM, ACT_DIM, config)
    for i in range(len(buffer)):
        L = buffer.length[i]
        agent.obs_norm.update(buffer.obs[i, : L + 1])
        agent.goal_norm.update(buffer.ag[i, : L + 1])
    return agent


def achieved_set(buffer):
    """Every stored achieved goal of a next state, as a set of tuples."""
    return {tuple(buffer.ag[i, t]) for i in range(len(buffer)) for t in range(1, buffer.length[i] + 1)}


DESIRED = np.array([[5.0, 5.0], [5.0, 5.0], [5.0, 5.0]], dtype=np.float32)


@pytest.mark.parametrize("name, critic", [("her", "uvfa"), ("achieved", "uvfa"), ("omega", "uvfa"),
                                          ("omega", "successor"), ("esm", "successor")])
def test_goals_have_the_goal_shape_and_come_from_the_buffer(name, critic):
    config = make_config(goals=name, critic=critic)
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    selector = goals.make_selector(name, config)
    out = selector.behavior_goals(DESIRED, buffer, agent, np.random.default_rng(1))
    assert out.shape == DESIRED.shape and out.dtype == np.float32
    if name == "her":
        np.testing.assert_array_equal(out, DESIRED)
        return
    achieved = achieved_set(buffer)
    for goal, desired in zip(out, DESIRED):
        from_buffer = tuple(goal) in achieved
        mixture_desired = name == "omega" and np.array_equal(goal, desired)  # OMEGA's alpha branch
        assert from_buffer or mixture_desired, f"{name} returned {goal}, neither achieved nor desired"


@pytest.mark.parametrize("name, critic", [("achieved", "uvfa"), ("omega", "uvfa"), ("esm", "successor")])
def test_desired_goals_until_the_buffer_holds_the_warmup_episodes(name, critic):
    config = make_config(goals=name, critic=critic, selector_warmup=9)
    buffer = filled_buffer(episodes=8)
    out = goals.make_selector(name, config).behavior_goals(DESIRED, buffer, make_agent(config, buffer),
                                                           np.random.default_rng(0))
    np.testing.assert_array_equal(out, DESIRED)


def test_esm_returns_the_maximisers_of_eq6_by_brute_force():
    config = make_config(critic="successor", goals="esm")
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    result = goals.successor_matching(buffer, agent, np.random.default_rng(3), n=16, k=4, n_g=6, k_g=2)
    ep, t, U = result["ep"][result["U"]], result["t"][result["U"]], result["U"]
    obs, action = buffer.obs[ep, t], buffer.actions[ep, t]

    def eq6(G):  # sum over g in G and i in U of Q(s_i, g, a_i) = psi(s_i, a_i)^T phi(s_i, g)
        return sum(agent.q_value(obs, np.repeat(result["candidates"][[j]], len(U), 0), action).sum() for j in G)

    best = max(itertools.combinations(range(6), 2), key=eq6)
    assert set(result["chosen"]) == set(best)
    np.testing.assert_allclose(result["scores"].sum(), eq6(range(6)), rtol=1e-5)
    np.testing.assert_array_equal(U, goals.matching.select_diverse(result["F"], 4))


def test_esm_selector_pursues_the_chosen_goals():
    config = make_config(critic="successor", goals="esm")
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    chosen = goals.successor_matching(buffer, agent, np.random.default_rng(5), 16, 4, 6, 2)["goals"]
    out = goals.make_selector("esm", config).behavior_goals(DESIRED, buffer, agent, np.random.default_rng(5))
    assert {tuple(g) for g in out} <= {tuple(g) for g in chosen}


def test_esm_relative_scores_subtract_the_value_from_the_start():
    config = make_config(critic="successor", goals="esm-relative")
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    start = buffer.obs[2, :1]
    plain = goals.successor_matching(buffer, agent, np.random.default_rng(3), n=16, k=4, n_g=6, k_g=2)
    relative = goals.successor_matching(buffer, agent, np.random.default_rng(3), n=16, k=4, n_g=6, k_g=2,
                                        start_obs=start)
    q_start = agent.q_value(np.repeat(start, 6, 0), plain["candidates"])
    np.testing.assert_allclose(relative["scores"], plain["scores"] - 4 * q_start, rtol=1e-5, atol=1e-6)
    out = goals.make_selector("esm-relative", config).behavior_goals(DESIRED, buffer, agent, np.random.default_rng(3),
                                                                      start_obs=np.repeat(start, 3, 0))
    assert {tuple(g) for g in out} <= {tuple(g) for g in relative["candidates"]}
    with pytest.raises(ValueError, match="use it with --critic successor"):
        make_config(critic="uvfa", goals="esm-relative")


def test_esm_refuses_the_uvfa_critic():
    with pytest.raises(ValueError, match=re.escape("use it with --critic successor")):
        make_config(critic="uvfa", goals="esm")
    config = make_config(critic="uvfa")
    buffer = filled_buffer()
    with pytest.raises(ValueError, match="needs the successor critic"):
        goals.successor_matching(buffer, make_agent(config, buffer), np.random.default_rng(0), 16, 4, 6, 2)


def test_lowest_density_achievable_candidate():
    log_density = np.array([-1.0, -5.0, -3.0, -4.0])
    q = np.array([0.9, 0.1, 0.8, 0.6])
    assert goals.lowest_density_achievable(log_density, q, cutoff=0.5) == 3  # -5 is not achievable
    assert goals.lowest_density_achievable(log_density, q, cutoff=0.0) == 1
    assert goals.lowest_density_achievable(log_density, q, cutoff=0.95) == 0  # none clears: highest Q
    with pytest.raises(ValueError, match="equal non-empty 1-D"):
        goals.lowest_density_achievable(log_density, q[:3], 0.5)


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
def test_omega_picks_the_lowest_density_achievable_candidate(critic):
    config = make_config(goals="omega", critic=critic, n_g=40)
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    selector = goals.make_selector("omega", config)
    selector.cutoff = 0.0  # every candidate with Q >= 0 is achievable
    info = selector.inspect(DESIRED, buffer, agent, np.random.default_rng(2))
    start = buffer.obs[len(buffer) - 1, 0]
    for i, cands in enumerate(info["candidates"]):
        q = agent.q_value(np.repeat(start[None], len(cands), 0), cands)
        log_p = info["density"].log_density(cands)
        viable = np.flatnonzero(q >= selector.cutoff)
        expected = viable[np.argmin(log_p[viable])] if viable.size else np.argmax(q)
        assert info["picks"][i] == expected
        if not info["pursue_desired"][i]:
            np.testing.assert_array_equal(info["goals"][i], cands[expected])


def test_omega_cutoff_reads_q_from_each_rollouts_own_start():
    config = make_config(goals="omega", n_g=40)
    buffer = filled_buffer()
    agent = make_agent(config, buffer)
    selector = goals.make_selector("omega", config)
    selector.cutoff = 0.0
    starts = np.stack([buffer.obs[0, 0], buffer.obs[3, 5], buffer.obs[5, 2]])  # three different starts
    info = selector.inspect(DESIRED, buffer, agent, np.random.default_rng(2), start_obs=starts)
    for i, cands in enumerate(info["candidates"]):
        np.testing.assert_allclose(info["q"][i], agent.q_value(np.repeat(starts[i : i + 1], len(cands), 0), cands),
                                   rtol=1e-5)
    stored_start = buffer.obs[len(buffer) - 1, 0]  # without start_obs: the start of the latest episode
    other = goals.make_selector("omega", config).inspect(DESIRED, buffer, agent, np.random.default_rng(2))
    assert not np.allclose(info["q"][1], agent.q_value(np.repeat(stored_start[None], 40, 0), info["candidates"][1]))
    assert other["q"].shape == info["q"].shape
    with pytest.raises(ValueError, match=r"start_obs must be \(E, obs_dim\)"):
        selector.inspect(DESIRED, buffer, agent, np.random.default_rng(2), start_obs=starts[:2])


def test_omega_refuses_the_next_state_reading():
    config = make_config(goals="omega", critic="successor", phi_state="next", n_step=1)
    buffer = filled_buffer()
    with pytest.raises(ValueError, match="use --phi-state current"):
        goals.make_selector("omega", config).inspect(DESIRED, buffer, make_agent(config, buffer),
                                                      np.random.default_rng(0))


def test_a_far_desired_goal_reaches_the_goal_normaliser(tmp_path):
    config = TrainConfig.for_task("point-umaze", updates_per_step=0.0, eval_every=0, goals="achieved", steps=1500, cycles_per_epoch=1,
                                  updates_per_cycle=2, batch_size=16, hidden=16, layers=1, selector_warmup=2)
    from esm_lite.runs import Run
    from esm_lite.successor import load_run
    train(config, tmp_path / "run", progress_bar=False)
    _, agent, buffer = load_run(Run(tmp_path / "run").dir)
    n_goal_rows = int(sum(buffer.length[: len(buffer)] + 1)) + len(buffer)  # achieved goals + behaviour goals
    extra = int(sum(not np.array_equal(buffer.behavior_goal[i], buffer.desired_goal[i]) for i in range(len(buffer))))
    assert extra > 0 and agent.goal_norm.count == n_goal_rows + extra


def test_mixture_probability_stays_in_0_1():
    rng = np.random.default_rng(0)
    for scale in (0.0, 1.0, 10.0, 1e3):
        for _ in range(50):
            alpha = goals.mixture_alpha(rng.normal(size=20) * scale, rng.normal(size=20) * scale)
            assert 0.0 <= alpha <= 1.0
    assert goals.mixture_alpha(np.zeros(5), np.zeros(5)) == 1.0  # p_ag covers p_dg: pursue the desired goal
    assert goals.mixture_alpha(np.zeros(5), np.full(5, -103.0)) == pytest.approx(0.01)


def test_omega_cutoff_moves_with_behaviour_success():
    config = make_config(goals="omega")
    selector, buffer = goals.make_selector("omega", config), filled_buffer(episodes=10)
    start = selector.cutoff
    assert start == pytest.approx(1 - 3 * (1 - config.gamma))  # mrl's -3 in 0/1 returns
    buffer.behavior_success[:] = True
    selector.adapt_cutoff(buffer, np.zeros(3))
    assert selector.cutoff == pytest.approx(start - (1 - config.gamma))
    selector.adapt_cutoff(buffer, np.zeros(3))  # no new rollouts since: unchanged
    assert selector.cutoff == pytest.approx(start - (1 - config.gamma))
    state = selector.state_dict()
    other = goals.make_selector("omega", config)
    other.load_state_dict(state)
    assert other.state_dict() == state


def test_mrl_values_map_to_unit_returns():
    gamma, steps = 0.98, 7
    v_mrl = -(1 - gamma ** steps) / (1 - gamma)
    assert goals.to_unit_return(v_mrl, gamma) == pytest.approx(gamma ** steps)


@pytest.mark.parametrize("overrides, message", [
    (dict(k=32, n=16), "--k (32) must not exceed --n (16)"),
    (dict(k_g=8, n_g=4), "--k-g (8) must not exceed --n-g (4)"),
    (dict(n=0), "--n must be >= 1"),
    (dict(k=0), "--k must be >= 1"),
    (dict(k_g=-1), "--k-g must be >= 1"),
    (dict(n_g=0), "--n-g must be >= 1"),
    (dict(goals="mega"), "unknown --goals 'mega'"),
])
def test_settings_outside_their_scope_are_refused(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        make_config(**overrides)


def test_unknown_selector_name():
    with pytest.raises(ValueError, match="choose one of: her, achieved, omega, esm"):
        goals.make_selector("random")


@pytest.mark.parametrize("name, critic", [("omega", "uvfa"), ("esm", "successor")])
def test_training_records_the_behaviour_goals(tmp_path, name, critic):
    config = TrainConfig.for_task("point-umaze", updates_per_step=0.0, eval_every=0, critic=critic, goals=name, steps=1200, cycles_per_epoch=2,
                                  updates_per_cycle=2, batch_size=16, hidden=16, layers=1, n=16, k=4,
                                  n_g=8, k_g=2, selector_warmup=2)
    run = train(config, tmp_path / name, progress_bar=False)
    with open(run.rollouts_path) as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["episode"]) for r in rows] == list(range(len(rows)))
    later = [r for r in rows if int(r["episode"]) >= 2]
    assert any((r["bg_0"], r["bg_1"]) != (r["dg_0"], r["dg_1"]) for r in later)


@pytest.mark.parametrize("name, critic", [("omega", "uvfa"), ("esm", "successor")])
def test_resumed_selector_run_equals_uninterrupted(tmp_path, interrupted_run, name, critic):
    from esm_lite.train import read_progress
    config = TrainConfig.for_task("point-umaze", updates_per_step=0.0, eval_every=0, critic=critic, goals=name, steps=1500, cycles_per_epoch=1,
                                  updates_per_cycle=2, batch_size=16, hidden=16, layers=1, n=16, k=4,
                                  n_g=8, k_g=2, selector_warmup=2)
    full = train(config, tmp_path / "full", progress_bar=False)
    interrupted_run(config, tmp_path / "cut")
    resumed = train(config, tmp_path / "cut", resume=True, progress_bar=False)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(read_progress(resumed.progress_path)) == strip(read_progress(full.progress_path))
    assert resumed.rollouts_path.read_text() == full.rollouts_path.read_text()
