import numpy as np
import pytest

from esm_lite.tasks import TASKS, get_task


def test_unknown_task_lists_known_names():
    with pytest.raises(ValueError, match="fetch-reach.*point-umaze|point-umaze.*fetch-reach"):
        get_task("fetch-rech")


@pytest.mark.parametrize("name", sorted(TASKS))
def test_reward_matches_environment(name):
    """The 0/1 reward equals the environment's own compute_reward (Fetch: -1/0 shifted by 1)."""
    task = get_task(name)
    env = task.make_env()
    obs, _ = env.reset(seed=3)
    rng = np.random.default_rng(0)
    spread = 2 * task.distance_threshold if task.goal_blocks == 1 else 0.6 * task.distance_threshold  # every block near
    achieved = obs["desired_goal"] + rng.normal(scale=spread, size=(64, obs["achieved_goal"].size))
    desired = np.repeat(obs["desired_goal"][None], 64, axis=0)
    ours = task.compute_reward(achieved, desired)
    theirs = np.asarray(env.unwrapped.compute_reward(achieved, desired, {}), dtype=np.float32)
    if name.startswith("fetch"):
        theirs = theirs + 1.0
    assert ours.shape == (64,) and set(np.unique(ours)) <= {0.0, 1.0}
    np.testing.assert_array_equal(ours, theirs)
    assert 0 < ours.sum() < 64  # both outcomes occur, so the comparison means something
    env.close()


@pytest.mark.parametrize("name", ["point-umaze", "point-medium", "point-smaze", "point-large", "ant-umaze"])
def test_mazes_have_fixed_start_and_far_goal(name):
    task = get_task(name)
    env = task.make_env()
    starts, goals = [], []
    for seed in range(5):
        obs, _ = env.reset(seed=seed)
        starts.append(obs["achieved_goal"])
        goals.append(obs["desired_goal"])
    starts, goals = np.array(starts), np.array(goals)
    spread = env.unwrapped.maze.maze_size_scaling  # reset noise stays within a cell
    assert np.ptp(starts, axis=0).max() < spread and np.ptp(goals, axis=0).max() < spread
    assert np.linalg.norm(starts.mean(0) - goals.mean(0)) > 2 * spread
    # the map's S and G cells are where resets put the start and the goal
    assert np.linalg.norm(starts.mean(0) - task.cell_xy("r")) < spread / 2
    assert np.linalg.norm(goals.mean(0) - task.cell_xy("g")) < spread / 2
    env.close()


def test_reward_shape_mismatch_is_refused():
    with pytest.raises(ValueError, match="same shape"):
        get_task("fetch-reach").compute_reward(np.zeros((4, 3)), np.zeros((4, 2)))


def test_pick_place_air_goals_are_in_the_air_and_resets_are_seeded():
    from gymnasium.utils.env_checker import check_env

    from esm_lite.fetch_envs import AIR_HEIGHT

    task = get_task("fetch-pick-place-air")
    env = task.make_env()
    check_env(env.unwrapped, skip_render_check=True)
    heights = []
    for seed in range(20):
        first, _ = env.reset(seed=seed)
        again, _ = env.reset(seed=seed)
        for key in first:
            np.testing.assert_array_equal(first[key], again[key])
        heights.append(first["desired_goal"][2] - env.unwrapped.height_offset)
    assert AIR_HEIGHT[0] <= min(heights) and max(heights) <= AIR_HEIGHT[1] and np.ptp(heights) > 0.1
    # success as the environment scores it: is_success agrees with the task's 0/1 reward
    env.reset(seed=0)
    for _ in range(5):
        obs, _, _, _, info = env.step(env.action_space.sample())
        assert bool(info["is_success"]) == bool(task.success(obs["achieved_goal"], obs["desired_goal"]))
    env.close()


def test_pick_place_air_trains_end_to_end(tmp_path):
    from esm_lite.config import TrainConfig
    from esm_lite.runs import read_progress
    from esm_lite.train import train

    config = TrainConfig.for_task("fetch-pick-place-air", steps=200, cycles_per_epoch=1, updates_per_cycle=5,
                                  batch_size=32, hidden=16, layers=1)
    rows = read_progress(train(config, tmp_path / "run", progress_bar=False).progress_path)
    assert [r["env_steps"] for r in rows] == [100, 200] and all(0 <= r["test_success"] <= 1 for r in rows)


def test_stack2_goal_stacks_the_blocks_and_success_needs_both():
    from gymnasium.utils.env_checker import check_env

    from esm_lite.fetch_envs import STACK_HEIGHT

    task = get_task("fetch-stack2")
    env = task.make_env()
    check_env(env.unwrapped, skip_render_check=True)
    for seed in range(10):
        obs, _ = env.reset(seed=seed)
        again, _ = env.reset(seed=seed)
        for key in obs:
            np.testing.assert_array_equal(obs[key], again[key])
        lower, upper = obs["desired_goal"][:3], obs["desired_goal"][3:]
        np.testing.assert_allclose(upper - lower, [0, 0, STACK_HEIGHT], atol=1e-9)
        blocks = obs["achieved_goal"].reshape(2, 3)
        assert np.linalg.norm(blocks[0, :2] - blocks[1, :2]) >= 0.1  # the blocks start apart
    goal = obs["desired_goal"]
    one_placed = np.concatenate([goal[:3], goal[3:] + [0.2, 0, 0]])
    assert task.compute_reward(goal[None], goal[None])[0] == 1.0
    assert task.compute_reward(one_placed[None], goal[None])[0] == 0.0  # one block at its target is not success
    assert env.unwrapped.compute_reward(one_placed[None], goal[None], {})[0] == -1.0
    env.close()


def test_stack2_trains_end_to_end(tmp_path):
    from esm_lite.config import TrainConfig
    from esm_lite.runs import read_progress
    from esm_lite.train import train

    config = TrainConfig.for_task("fetch-stack2", steps=200, cycles_per_epoch=1, updates_per_cycle=5,
                                  batch_size=32, hidden=16, layers=1)
    rows = read_progress(train(config, tmp_path / "run", progress_bar=False).progress_path)
    assert [r["env_steps"] for r in rows] == [100, 200]
