import numpy as np
import pytest

from esm_lite.buffer import EpisodeBuffer
from esm_lite.normalizer import Normalizer
from esm_lite.tasks import get_task


def fill(buffer, n_episodes, rng, lengths=None):
    for k in range(n_episodes):
        L = buffer.max_steps if lengths is None else lengths[k % len(lengths)]
        ag = np.cumsum(rng.normal(scale=0.03, size=(L + 1, 3)), axis=0).astype(np.float32)
        obs = np.concatenate([ag, np.full((L + 1, 1), k, np.float32)], axis=1)  # last column: episode id
        buffer.store_episode(obs, ag, rng.uniform(-1, 1, (L, 2)), ag[-1] + 0.01, ag[-1], False)


def test_relabelled_rewards_equal_environment_reward():
    task = get_task("fetch-reach")
    env = task.make_env()
    rng = np.random.default_rng(0)
    buffer = EpisodeBuffer(20, 10, 4, 3, 2)
    fill(buffer, 20, rng)
    batch = buffer.sample(512, rng, relabel_prob=0.8, task=task)
    env_reward = env.unwrapped.compute_reward(batch["ag_next"], batch["goal"], {}) + 1.0
    np.testing.assert_array_equal(batch["reward"], env_reward.astype(np.float32))
    assert 0 < batch["reward"].mean() < 1


def test_future_goals_come_from_same_episode_same_or_later_step():
    rng = np.random.default_rng(1)
    buffer = EpisodeBuffer(8, 12, 4, 3, 2)
    fill(buffer, 8, rng, lengths=[3, 12, 7])
    ep, t = buffer.sample_transitions(2000, rng)
    future = buffer.future_steps(ep, t, rng)
    assert np.all(future >= t + 1) and np.all(future <= buffer.length[ep])
    # every allowed offset occurs, the last step included
    assert (future == buffer.length[ep]).any() and (future == t + 1).any()
    batch = buffer.sample(2000, rng, relabel_prob=1.0, task=get_task("fetch-reach"))
    for e, step, goal in zip(batch["ep"], batch["t"], batch["goal"]):
        matches = np.flatnonzero((buffer.ag[e, : buffer.length[e] + 1] == goal).all(axis=1))
        assert matches.size and matches.max() >= step + 1


def test_no_relabelling_keeps_behaviour_goal():
    rng = np.random.default_rng(2)
    buffer = EpisodeBuffer(4, 5, 4, 3, 2)
    fill(buffer, 4, rng)
    batch = buffer.sample(100, rng, relabel_prob=0.0, task=get_task("fetch-reach"))
    np.testing.assert_array_equal(batch["goal"], buffer.behavior_goal[batch["ep"]])


def test_relabel_other_draws_goals_achieved_anywhere_in_the_buffer():
    rng = np.random.default_rng(4)
    buffer = EpisodeBuffer(6, 5, 4, 3, 2)
    fill(buffer, 6, rng)
    stored = {tuple(g) for e in range(6) for g in buffer.ag[e, 1 : buffer.length[e] + 1]}
    batch = buffer.sample(600, rng, relabel_prob=0.0, task=get_task("fetch-reach"), relabel_other=1.0)
    assert all(tuple(g) in stored for g in batch["goal"])
    own = [any((buffer.ag[e, : buffer.length[e] + 1] == g).all(axis=1)) for e, g in zip(batch["ep"], batch["goal"])]
    assert 0.05 < np.mean(own) < 0.5  # mostly another episode's goal, and rewarded as such
    mixed = buffer.sample(3000, rng, relabel_prob=0.5, task=get_task("fetch-reach"), relabel_other=0.3)
    kept = (mixed["goal"] == buffer.behavior_goal[mixed["ep"]]).all(axis=1).mean()
    assert abs(kept - 0.2) < 0.04
    with pytest.raises(ValueError, match="summing to at most 1"):
        buffer.sample(10, rng, relabel_prob=0.8, task=get_task("fetch-reach"), relabel_other=0.3)


def test_without_relabel_other_a_sample_draws_what_it_always_drew():
    # the draws of the runs stored before relabel_other existed: transitions, future steps, one
    # uniform per goal; nothing more, so that those runs reproduce
    buffer = EpisodeBuffer(6, 5, 4, 3, 2)
    fill(buffer, 6, np.random.default_rng(5))
    rng, expected = np.random.default_rng(6), np.random.default_rng(6)
    buffer.sample(50, rng, 0.8, get_task("fetch-reach"))
    ep, t = buffer.sample_transitions(50, expected)
    buffer.future_steps(ep, t, expected)
    expected.random(50)
    assert rng.bit_generator.state == expected.bit_generator.state


def test_moved_weight_draws_episodes_that_moved_their_goal_that_much_more_often():
    task = get_task("fetch-push")  # delta_g 0.05
    buffer = EpisodeBuffer(4, 5, 4, 3, 2)
    rng = np.random.default_rng(7)
    for e in range(6):  # 6 episodes into 4 slots: the first two are overwritten
        ag = np.zeros((6, 3), np.float32)
        ag[3:, 0] = 0.1 if e in (1, 4) else 0.01  # episodes 1 and 4 move their goal 10 cm, the others 1 cm
        buffer.store_episode(rng.normal(size=(6, 4)), ag, rng.normal(size=(5, 2)), np.zeros(3), np.zeros(3), False)
        if e == 2:  # measured before the wrap: slot 1 (episode 1) moved, and is overwritten later
            assert buffer.moved(0.05).tolist() == [False, True, False]
    slot_of_4 = 4 % 4
    np.testing.assert_array_equal(buffer.moved(0.05), np.arange(4) == slot_of_4)  # episode 1 was overwritten
    batch = buffer.sample(8000, rng, 0.8, task, moved_weight=9.0)
    share = np.mean(batch["ep"] == slot_of_4)
    assert abs(share - 9 / 12) < 0.03  # weights 9, 1, 1, 1 over episodes of equal length
    uniform = buffer.sample(8000, rng, 0.8, task)
    assert abs(np.mean(uniform["ep"] == slot_of_4) - 0.25) < 0.03
    ag = np.zeros((6, 3), np.float32)
    ag[3:, 0] = 0.2
    buffer.store_episode(rng.normal(size=(6, 4)), ag, rng.normal(size=(5, 2)), np.zeros(3), np.zeros(3), False)
    assert buffer.moved(0.05).tolist() == [True, False, True, False]  # the seventh episode went to slot 6 % 4
    with pytest.raises(ValueError, match="moved_weight must be positive"):
        buffer.sample(10, rng, 0.8, task, moved_weight=0.0)


def test_goal_moved_per_block_of_a_two_block_goal():
    from esm_lite.buffer import goal_moved
    ag = np.zeros((2, 3, 6))
    ag[0, 2, [0, 3]] = 0.04  # both blocks 4 cm: together farther than 5 cm, but neither block is
    ag[1, 2, 4] = 0.06  # the upper block 6 cm
    np.testing.assert_array_equal(goal_moved(ag, np.array([2, 2]), 0.05, blocks=2), [False, True])
    np.testing.assert_array_equal(goal_moved(ag, np.array([2, 2]), 0.05), [True, True])  # one 6-D goal
    with pytest.raises(ValueError, match="multiple of blocks"):
        goal_moved(ag[..., :5], np.array([2, 2]), 0.05, blocks=2)


def test_wrap_around_overwrites_oldest_episode():
    rng = np.random.default_rng(3)
    buffer = EpisodeBuffer(3, 4, 4, 3, 2)
    fill(buffer, 5, rng)  # episodes 0..4; 0 and 1 overwritten by 3 and 4
    assert len(buffer) == 3 and buffer.n_added == 5
    assert sorted(buffer.obs[:, 0, 3]) == [2.0, 3.0, 4.0]
    ep, _ = buffer.sample_transitions(300, rng)
    assert set(buffer.obs[ep, 0, 3]) == {2.0, 3.0, 4.0}


def test_episodes_of_wrong_shape_are_refused():
    buffer = EpisodeBuffer(2, 4, 4, 3, 2)
    with pytest.raises(ValueError, match="one more observation"):
        buffer.store_episode(np.zeros((4, 4)), np.zeros((4, 3)), np.zeros((4, 2)), np.zeros(3), np.zeros(3), False)
    with pytest.raises(ValueError, match="empty"):
        buffer.sample(4, np.random.default_rng(0), 0.8, get_task("fetch-reach"))


def test_normalizer_matches_numpy():
    rng = np.random.default_rng(4)
    x = rng.normal(loc=3.0, scale=[0.5, 2.0, 10.0], size=(1000, 3))
    norm = Normalizer(3, clip_range=5.0, eps=1e-2)
    for chunk in np.array_split(x, 7):
        norm.update(chunk)
    np.testing.assert_allclose(norm.mean, x.mean(0), rtol=1e-10)
    np.testing.assert_allclose(norm.std, x.std(0), rtol=1e-8)
    expected = np.clip((x - x.mean(0)) / x.std(0), -5, 5)
    np.testing.assert_allclose(norm.normalize(x), expected, atol=1e-5)
    assert np.abs(norm.normalize(x * 100)).max() == pytest.approx(5.0)


def test_goal_moved_reads_each_episode_up_to_its_length():
    from esm_lite.buffer import EpisodeBuffer

    buffer = EpisodeBuffer(3, 4, 2, 2, 1)
    still = np.zeros((5, 2))
    moved = still.copy()
    moved[2] = [0.3, 0.0]
    short = np.zeros((3, 2))
    for ag, L in ((still, 4), (moved, 4), (short, 2)):
        buffer.store_episode(np.zeros((L + 1, 2)), ag[: L + 1], np.zeros((L, 1)), ag[-1], ag[-1], False)
    assert buffer.goal_moved(0.1).tolist() == [False, True, False]


def test_n_step_rewards_follow_the_episode_and_stop_at_its_end():
    task = get_task("point-umaze")  # success within 0.45
    buffer = EpisodeBuffer(2, 6, 3, 2, 2)
    ag = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0], [4, 0]], np.float32)  # one unit per step
    obs = np.concatenate([ag, np.arange(5, dtype=np.float32)[:, None]], axis=1)  # last column: the step
    buffer.store_episode(obs, ag, np.zeros((4, 2)), ag[-1], ag[-1], False)
    rng = np.random.default_rng(0)
    one = buffer.sample(256, rng, relabel_prob=0.8, task=task)
    batch = buffer.sample(256, np.random.default_rng(0), relabel_prob=0.8, task=task, n_step=3)
    for key in one:  # n-step adds to the minibatch, draws nothing more
        np.testing.assert_array_equal(batch[key], one[key])
    t, goal_x = batch["t"], batch["goal"][:, 0]
    np.testing.assert_array_equal(batch["n_len"], np.minimum(3, 4 - t))
    np.testing.assert_array_equal(batch["n_obs"][:, -1], t + batch["n_len"])  # the state after those steps
    for k in range(3):  # step t+k+1 reached the goal, within the episode
        expected = ((t + k + 1 == goal_x) & (k < batch["n_len"])).astype(np.float32)
        np.testing.assert_array_equal(batch["n_rewards"][:, k], expected)
    np.testing.assert_array_equal(batch["n_rewards"][:, 0], batch["reward"])
