"""TrainConfig: every impossible setting refused with a message naming it and its range."""
import re

import pytest

from esm_lite.config import TrainConfig


@pytest.mark.parametrize("overrides, message", [
    (dict(steps=0), "--steps must be >= 1"),
    (dict(steps=-5), "--steps must be >= 1"),
    (dict(relabel_prob=1.5), "--relabel-prob must be <= 1"),
    (dict(gamma=1.0), "--gamma must be < 1"),
    (dict(polyak=1.0), "--polyak must be < 1"),
    (dict(batch_size=0), "--batch-size must be >= 1"),
    (dict(n_test_episodes=3), "--n-test-episodes must be >= 10"),
    (dict(critic="monolith"), "--critic must be one of"),
    (dict(goals="curious"), "unknown --goals 'curious'; choose one of: her"),
    (dict(k=40, n=32), "--k (40) must not exceed --n (32)"),
    (dict(k_g=8, n_g=4), "--k-g (8) must not exceed --n-g (4)"),
    (dict(k=0), "--k must be >= 1"),
    (dict(phi_state="later"), "--phi-state must be one of current, next"),
    (dict(critic="successor", terminal_on_success=0), "use --terminal-on-success 1, or --unit-features 0"),
])
def test_bad_settings_are_refused(overrides, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        TrainConfig.for_task("fetch-reach", **overrides)


def test_unknown_task_is_refused_with_the_closest_names():
    with pytest.raises(ValueError, match=re.escape("unknown task 'fetch' (did you mean 'fetch-push' or 'fetch-reach'?); "
                                                   "choose one of: point-umaze")):
        TrainConfig.for_task("fetch")
    with pytest.raises(ValueError, match=re.escape("unknown task 'cartpole'; choose one of: point-umaze")):
        TrainConfig.for_task("cartpole")  # nothing close: no guess


def test_task_defaults_apply_and_overrides_win():
    maze = TrainConfig.for_task("point-umaze")
    assert maze.twin_q == 1 and maze.gamma == 0.99 and maze.updates_per_step == 0.5  # the maze defaults
    assert TrainConfig.for_task("fetch-reach").twin_q == 0
    assert TrainConfig.for_task("point-umaze", gamma=0.98, twin_q=None).gamma == 0.98  # None: not given
    with pytest.raises(ValueError, match="unknown settings \\['gama'\\]"):
        TrainConfig.for_task("point-umaze", gama=0.9)


def test_critic_defaults_hold_with_their_critic_only():
    push = TrainConfig.for_task("fetch-push")  # the matched successor critic (data/RESULTS.md, round 17)
    assert (push.critic, push.successor_batches) == ("successor", 1)
    uvfa = TrainConfig.for_task("fetch-push", critic="uvfa")  # the successor setting is not carried over
    assert (uvfa.critic, uvfa.successor_batches, uvfa.clip_uvfa) == ("uvfa", 2, 0)
    assert TrainConfig.for_task("fetch-push", successor_batches=2).successor_batches == 2  # an override wins
    assert TrainConfig.for_task("fetch-push", critic="successor").successor_batches == 1
    pick = TrainConfig.for_task("fetch-pick-place")  # only push changed
    assert (pick.critic, pick.successor_batches) == ("uvfa", 2)
    assert TrainConfig.for_task("fetch-pick-place", critic="successor").successor_batches == 2
    with pytest.raises(ValueError, match="--successor-batches sets the successor critic"):
        TrainConfig.for_task("fetch-push", critic="uvfa", successor_batches=1)
