"""The goal-reaching successor critic (Eq. (2), (3), (5)), its alternating constrained update,
the notebook-02 helpers and the Fig. 3 figure."""
import copy

import numpy as np
import pytest
import torch

from esm_lite import successor
from esm_lite.agent import DDPG, SuccessorCritic
from esm_lite.config import TrainConfig
from esm_lite.tasks import get_task
from esm_lite.train import read_progress, train

OBS, GOAL, ACT, B = 10, 3, 4, 32
TINY = dict(steps=300, cycles_per_epoch=1, updates_per_cycle=5, batch_size=32, hidden=16, layers=1)


def make_agent(**kw) -> DDPG:
    settings = TrainConfig.for_task("fetch-reach", critic="successor", hidden=16, layers=1, successor_dim=8, **kw)
    agent = DDPG(OBS, GOAL, ACT, settings)
    agent.obs_norm.update(np.random.default_rng(0).normal(size=(100, OBS)))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(100, GOAL)))
    return agent


def make_batch(seed: int) -> dict:
    rng = np.random.default_rng(seed)
    f = lambda *shape: rng.normal(size=shape).astype(np.float32)  # noqa: E731
    return {"obs": f(B, OBS), "next_obs": f(B, OBS), "next2_obs": f(B, OBS), "goal": f(B, GOAL),
            "action": np.clip(f(B, ACT), -1, 1), "reward": (rng.random(B) < 0.3).astype(np.float32)}


def params(module) -> list:
    return [p.detach().clone() for p in module.parameters()]


def same(a, b) -> bool:
    return all(torch.equal(x, y) for x, y in zip(a, b))


@pytest.mark.parametrize("unit", [True, False])
def test_q_is_the_inner_product_of_the_two_heads(unit):
    torch.manual_seed(0)
    critic = SuccessorCritic(OBS, GOAL, ACT, hidden=16, layers=2, dim=8, unit_features=unit)
    o, s_phi, g, a = torch.randn(B, OBS), torch.randn(B, OBS), torch.randn(B, GOAL), torch.rand(B, ACT)
    psi, phi = critic.psi(o, a), critic.phi(s_phi, g)
    assert psi.shape == phi.shape == (B, 8)
    expected = torch.einsum("bd,bd->b", psi, phi)
    torch.testing.assert_close(critic(o, g, a, s_phi), expected)
    torch.testing.assert_close(successor.successor_q(critic, o, g, a, s_phi), expected)
    if unit:
        torch.testing.assert_close(psi.norm(dim=-1), torch.ones(B))
        assert critic(o, g, a, s_phi).abs().max() <= 1 + 1e-6


@pytest.mark.parametrize("block, other", [("psi", "phi"), ("phi", "psi")])
def test_an_alternating_step_changes_only_its_block(block, other):
    agent = make_agent()
    nets = {"psi": agent.critic.psi_net, "phi": agent.critic.phi_net}
    before = {name: params(m) for name, m in {**nets, "actor": agent.actor, "actor_target": agent.actor_target,
                                             "critic_target": agent.critic_target}.items()}
    agent.block_step(block, make_batch(0))
    assert not same(before[block], params(nets[block]))
    assert same(before[other], params(nets[other]))
    for name in ("actor", "actor_target", "critic_target"):
        assert same(before[name], params(getattr(agent, name))), f"{block} step moved {name}"


def test_a_full_update_alternates_blocks_on_separate_minibatches():
    agent = make_agent()
    batches = make_batch(0), make_batch(1)
    reference = copy.deepcopy(agent)
    reference.block_step("psi", batches[0])
    reference.block_step("phi", batches[1])
    agent.update(*batches)
    assert same(params(reference.critic), params(agent.critic))
    with pytest.raises(ValueError, match="this critic updates on 2 minibatches, got 1"):
        agent.update(batches[0])


@pytest.mark.parametrize("block", ["psi", "phi"])
def test_the_per_block_gradient_bound_holds(block):
    bound = 1e-3
    loose, tight = make_agent(grad_clip=1e6), make_agent(grad_clip=bound)
    net = lambda a: a.critic.psi_net if block == "psi" else a.critic.phi_net  # noqa: E731
    grad_norm = lambda a: torch.norm(torch.stack([p.grad.norm() for p in net(a).parameters()]))  # noqa: E731
    loose.block_step(block, make_batch(0))
    tight.block_step(block, make_batch(0))
    assert grad_norm(loose) > 10 * bound  # the bound is active in this test
    assert grad_norm(tight) <= bound * (1 + 1e-5)


def uvfa_agent(**kw) -> DDPG:
    agent = DDPG(OBS, GOAL, ACT, TrainConfig.for_task("fetch-reach", hidden=16, layers=1, **kw))
    agent.obs_norm.update(np.random.default_rng(0).normal(size=(100, OBS)))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(100, GOAL)))
    return agent


@pytest.mark.parametrize("twin_q", [0, 1])
def test_clip_uvfa_bounds_the_uvfa_critic_step_as_a_successor_block_step(twin_q):
    bound = 1e-3
    seen = {}
    for clip in (0, 1):
        agent = uvfa_agent(grad_clip=bound, clip_uvfa=clip, twin_q=twin_q)
        step = agent.critic_opt.step
        def spy(*args, _agent=agent, _clip=clip, _step=step, **kw):
            grads = [p.grad.norm() for c in _agent.critics for p in c.parameters()]
            seen[_clip] = float(torch.norm(torch.stack(grads)))
            return _step(*args, **kw)
        agent.critic_opt.step = spy
        agent.update(make_batch(0))
    assert seen[0] > 10 * bound  # unbounded by default (DDPG+HER, the stored runs)
    assert seen[1] <= bound * (1 + 1e-5)


def test_one_successor_minibatch_steps_both_blocks_on_it():
    agent = make_agent(successor_batches=1)
    reference = copy.deepcopy(agent)
    assert agent.batches_per_update == 1
    batch = make_batch(0)
    reference.block_step("psi", batch)
    reference.block_step("phi", batch)
    agent.update(batch)
    assert same(params(reference.critic), params(agent.critic))
    with pytest.raises(ValueError, match="this critic updates on 1 minibatches, got 2"):
        agent.update(batch, make_batch(1))


@pytest.mark.parametrize("kw", [dict(critic="successor", successor_batches=1), dict(critic="successor", successor_batches=1, twin_q=1, n_step=3),
                                dict(critic="uvfa"), dict(critic="uvfa", twin_q=1, clip_uvfa=1, n_step=3)])
def test_an_update_is_its_steps_written_out_and_the_actor_step_adds_no_critic_gradient(kw):
    settings = TrainConfig.for_task("fetch-reach", hidden=16, layers=1, successor_dim=8, **kw)
    torch.manual_seed(0)
    agent = DDPG(OBS, GOAL, ACT, settings)
    agent.obs_norm.update(np.random.default_rng(0).normal(size=(100, OBS)))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(100, GOAL)))
    reference = copy.deepcopy(agent)
    rng = np.random.default_rng(7)
    batch = make_batch(0) | {"n_obs": rng.normal(size=(B, OBS)).astype(np.float32),
                             "n_rewards": (rng.random((B, 3)) < 0.3).astype(np.float32), "n_len": rng.integers(1, 4, B)}
    if agent.successor:  # Alg. 1 lines 12-17: a psi step, then a phi step, each computing its own TD target
        reference.block_step("psi", batch)
        reference.block_step("phi", batch)
    else:
        loss = reference.critic_loss(batch)
        reference.critic_opt.zero_grad()
        loss.backward()
        if settings.clip_uvfa:
            torch.nn.utils.clip_grad_norm_([p for c in reference.critics for p in c.parameters()], settings.grad_clip)
        reference.critic_opt.step()
    critic_grads = [None if p.grad is None else p.grad.clone() for c in reference.critics for p in c.parameters()]
    loss = reference.actor_loss(batch)  # Eq. (5), back-propagated through everything
    reference.actor_opt.zero_grad()
    loss.backward()
    reference.actor_opt.step()
    agent.update(batch)
    for mine, theirs in ((agent.actor, reference.actor), *zip(agent.critics, reference.critics)):
        assert same(params(mine), params(theirs))  # bitwise
    # the critics hold the gradients of their own steps only: the actor step computed none for them
    grads = [p.grad for c in agent.critics for p in c.parameters()]
    assert [g is None for g in grads] == [g is None for g in critic_grads]
    assert same([g for g in grads if g is not None], [g for g in critic_grads if g is not None])


class Constant(torch.nn.Module):
    def __init__(self, value):
        super().__init__()
        self.value = value

    def forward(self, obs, goal, action, phi_obs=None):
        return torch.full((obs.shape[0],), self.value)


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
@pytest.mark.parametrize("q_next", [-5.0, 0.5, 5.0])
def test_targets_are_clipped_to_the_return_range(critic, q_next):
    agent = DDPG(OBS, GOAL, ACT, TrainConfig.for_task("fetch-reach", critic=critic, hidden=16, layers=1))
    agent.critic_target = Constant(q_next)
    batch = make_batch(0)
    y = agent.td_target(batch).numpy()
    r = batch["reward"]
    np.testing.assert_allclose(y, np.clip(r + agent.settings.gamma * (1 - r) * q_next, 0, 1), rtol=1e-6)
    assert y.min() >= 0 and y.max() <= 1
    np.testing.assert_array_equal(y[r == 1], 1.0)


@pytest.mark.parametrize("phi_state", ["current", "next"])
def test_bootstrap_reference_matches_the_agent(phi_state):
    agent = make_agent(phi_state=phi_state)
    batch = make_batch(0)
    torch.testing.assert_close(successor.bootstrap_target(agent, batch, phi_state), agent.td_target(batch))
    other = {"current": "next", "next": "current"}[phi_state]
    assert not torch.allclose(successor.bootstrap_target(agent, batch, other), agent.td_target(batch))
    with pytest.raises(ValueError, match="phi_state must be 'current' or 'next'"):
        successor.bootstrap_target(agent, batch, "later")


@pytest.mark.parametrize("phi_state", ["current", "next", "goal"])
def test_both_phi_readings_run_end_to_end(tmp_path, phi_state):
    config = TrainConfig.for_task("fetch-reach", critic="successor", phi_state=phi_state, **TINY)
    run = train(config, tmp_path / phi_state, progress_bar=False)
    rows = read_progress(run.progress_path)
    assert [r["env_steps"] for r in rows] == [100, 200, 300]
    assert all(np.isfinite(r["critic_loss"]) and 0 <= r["test_success"] <= 1 for r in rows)
    _, agent, buffer = successor.load_run(run.dir)
    assert agent.settings.phi_state == phi_state and len(buffer) == 6
    batch = buffer.sample(16, np.random.default_rng(0), 0.8, get_task("fetch-reach"))
    F = successor.psi_similarity(agent, batch)
    assert F.shape == (16, 16)
    np.testing.assert_allclose(np.diag(F), 1.0, atol=1e-5)
    np.testing.assert_allclose(F, F.T, atol=1e-6)
    goals = successor.goal_grid(batch["ag_next"][0], 0.1, 5)
    phi = successor.phi_over_goals(agent, batch["obs"][0], goals)
    assert goals.shape == (25, 3) and phi.shape == (25, agent.settings.successor_dim)


def test_load_run_and_goal_grid_refuse_bad_input(tmp_path):
    with pytest.raises(ValueError, match="no checkpoint.pt"):
        successor.load_run(tmp_path)
    with pytest.raises(ValueError, match="n >= 2"):
        successor.goal_grid([0.0, 0.0, 0.0], 0.1, 1)


def test_effective_rank_counts_directions():
    from esm_lite.successor import effective_rank
    rng = np.random.default_rng(0)
    one_direction = np.outer(rng.random(50) + 0.5, rng.normal(size=8))
    assert effective_rank(one_direction) == pytest.approx(1.0, abs=1e-6)
    assert effective_rank(np.eye(8)) == pytest.approx(8.0)
    assert 1.0 < effective_rank(rng.normal(size=(50, 8))) <= 8.0


def test_the_goal_reading_of_phi_ignores_the_state():
    agent = make_agent(phi_state="goal")
    batch = make_batch(0)
    o, g = agent.inputs(batch["obs"], batch["goal"])
    other = agent.tensor(np.random.default_rng(9).normal(size=batch["obs"].shape))
    assert torch.equal(agent.critic.phi(o, g), agent.critic.phi(other, g))
    assert agent.critic.phi_net[0].in_features == batch["goal"].shape[1]


def test_alternating_update_is_the_critic_part_of_a_full_update():
    agent = make_agent()
    reference = copy.deepcopy(agent)
    b1, b2 = make_batch(0), make_batch(1)
    successor.alternating_update(agent, b1, b2)
    reference.update(b1, b2)
    assert same(params(reference.critic), params(agent.critic))


def test_plot_runs_draws_one_colour_and_a_plain_label_per_curve():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(1, 6) * 500.0
    curves = {"a_x=1": (steps, np.zeros((3, 5)), 3), "b": (steps, np.ones((2, 5)), 2)}
    fig, ax = plt.subplots()
    successor.plot_runs(ax, curves, {"a_x=1": "first", "b": "second"}, "y")
    lines = ax.get_lines()
    assert [line.get_label() for line in lines] == ["first (3 seeds)", "second (2 seeds)"]
    assert len({line.get_color() for line in lines}) == 2
    with pytest.raises(KeyError, match="no runs named"):
        successor.plot_runs(ax, curves, {"c": "third"}, "y")
    plt.close(fig)
