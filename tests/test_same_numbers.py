"""The update's engineering (docs/results/speed.md) changes no number: a short run of each critic gives
the same progress.csv and rollouts.csv (wall_s aside) as the plain update it replaced, in which every
loss runs the whole critic forward from the raw minibatch, Adam and the gradient bound loop over the
tensors one by one, and nothing is shared between the steps of an update."""
import csv

import pytest
import torch

from esm_lite import train as train_mod
from esm_lite.agent import DDPG, Minibatch
from esm_lite.config import TrainConfig


class PlainDDPG(DDPG):
    """DDPG as it was before the speed work: no shared minibatch tensors, no reused heads, the
    per-tensor optimiser and gradient bound."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        for name in ("actor_opt",) + self.optimizer_names:
            for group in getattr(self, name).param_groups:
                group["foreach"] = False

    def minibatch(self, batch):
        return Minibatch(self, batch)  # made anew at every use

    def critic_loss(self, batch, y=None, block=None):
        return super().critic_loss(batch, y)  # the whole critic's forward pass, for either block

    def actor_loss(self, batch):
        o, g = self.inputs(batch["obs"], batch["goal"])
        action = self.actor(o, g)
        penalty = self.settings.action_l2 * ((action / self.max_action) ** 2).mean()
        return -self.critic(o, g, action, self.phi_inputs(batch)[0]).mean() + penalty


def rows(path):
    with open(path) as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


RUNS = {  # short runs of each critic and each way its update goes
    "uvfa": dict(task="fetch-reach", critic="uvfa"),
    "successor, one minibatch": dict(task="fetch-reach", critic="successor", successor_batches=1),
    "successor, two minibatches": dict(task="fetch-reach", critic="successor", successor_batches=2),
    "successor, next-state phi": dict(task="fetch-reach", critic="successor", phi_state="next"),
    "maze defaults (twin Q, 16-step target), successor": dict(task="point-umaze", critic="successor", steps=1200),
    "maze defaults, uvfa": dict(task="point-umaze", critic="uvfa", steps=1200),
}


@pytest.mark.parametrize("name", list(RUNS))
def test_the_update_gives_the_rows_of_the_plain_update(name, tmp_path, monkeypatch):
    settings = dict({"steps": 600, **RUNS[name]}, hidden=32, batch_size=64, cycles_per_epoch=1, n_test_episodes=10,
                    eval_every=0, updates_per_cycle=10, updates_per_step=0.0, seed=3)
    train_mod.train(TrainConfig.for_task(**settings), tmp_path / "now", progress_bar=False)
    clip = torch.nn.utils.clip_grad_norm_
    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", lambda p, c, foreach=None: clip(p, c, foreach=False))
    monkeypatch.setattr(train_mod, "make_agent", lambda config, env: PlainDDPG(
        env.observation_space["observation"].shape[0], env.observation_space["desired_goal"].shape[0],
        env.action_space.shape[0], config, float(env.action_space.high[0])))
    train_mod.train(TrainConfig.for_task(**settings), tmp_path / "plain", progress_bar=False)
    for f in ("progress.csv", "rollouts.csv"):
        now, plain = rows(tmp_path / "now" / f), rows(tmp_path / "plain" / f)
        assert len(now) > 1 and now == plain, f"{name}: {f} differs from the plain update's"


def test_the_plain_update_is_a_different_code_path():
    """So that the test above compares two computations, not one: the plain agent's optimiser loops
    over tensors and its steps share nothing."""
    settings = TrainConfig.for_task("fetch-reach", critic="successor", successor_batches=1, hidden=16)
    plain, now = PlainDDPG(10, 3, 4, settings), DDPG(10, 3, 4, settings)
    assert plain.psi_opt.param_groups[0]["foreach"] is False and now.psi_opt.param_groups[0]["foreach"] is True
    batch = {"obs": torch.zeros(2, 10).numpy()}
    assert now.minibatch(batch) is not now.minibatch(batch)  # outside update nothing is kept


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
def test_two_threads_give_the_rows_of_one(critic, tmp_path):
    """``--torch-threads 2`` (both cores for a run alone, docs/results/speed.md) splits the 3x256 products and
    the elementwise work of an update between the threads, and no reduction these shapes run sums a whole
    tensor of more than 32,768 elements (the one kind whose bits change with the thread count: ``python
    benchmarks/speed.py reductions``), so the rows are those of one thread. Shown at the default width and
    batch, where the work is large enough to be split."""
    before = torch.get_num_threads()
    settings = dict(task="fetch-reach", critic=critic, steps=600, cycles_per_epoch=2, n_test_episodes=10,
                    eval_every=0, updates_per_cycle=10, updates_per_step=0.0, seed=4)
    try:
        for threads in (1, 2):
            train_mod.train(TrainConfig.for_task(**settings, torch_threads=threads), tmp_path / str(threads),
                            progress_bar=False)
            assert torch.get_num_threads() == threads
    finally:
        torch.set_num_threads(before)
    for f in ("progress.csv", "rollouts.csv"):
        one, two = rows(tmp_path / "1" / f), rows(tmp_path / "2" / f)
        assert len(one) > 1 and one == two, f"{critic}: {f} differs between 1 and 2 threads"
