"""The factor settings of the matched Fig. 3 (docs/results/fig3.md): each changes one thing of
one critic, and its default leaves the critic as it was."""
import copy

import numpy as np
import pytest
import torch

from esm_lite.agent import DDPG
from esm_lite.config import TrainConfig
from test_successor import make_batch as batch, params  # the same random minibatch and parameter copies

OBS, GOAL, ACT = 10, 3, 4


def agent_for(**kw) -> DDPG:
    torch.manual_seed(0)
    settings = TrainConfig.for_task("fetch-reach", hidden=16, layers=3, successor_dim=8, **kw)
    agent = DDPG(OBS, GOAL, ACT, settings)
    agent.obs_norm.update(np.random.default_rng(0).normal(size=(100, OBS)))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(100, GOAL)))
    return agent


def count(module) -> int:
    return sum(p.numel() for p in module.parameters())


def test_critic_hidden_widens_the_critic_only():
    wide, plain = agent_for(critic="uvfa", critic_hidden=40), agent_for(critic="uvfa")
    assert count(wide.critic) > count(plain.critic)
    assert count(wide.actor) == count(plain.actor)
    # 386 wide, the UVFA critic on fetch-push (25 + 3 + 4 inputs) has the successor critic's size within 0.3 %
    push = lambda **kw: DDPG(25, 3, 4, TrainConfig.for_task("fetch-push", **kw)).critic  # noqa: E731
    assert abs(count(push(critic="uvfa", critic_hidden=386)) / count(push(critic="successor")) - 1) < 0.003


def test_sigmoid_output_bounds_q_to_the_return_range():
    agent = agent_for(critic="uvfa", uvfa_output="sigmoid")
    with torch.no_grad():
        for layer in agent.critic.net:
            if isinstance(layer, torch.nn.Linear):
                layer.weight.mul_(50.0)  # push the logits far out
        b = batch(0)
        q = agent.critic(*agent.inputs(b["obs"], b["goal"]), agent.tensor(b["action"]))
    assert float(q.min()) >= 0.0 and float(q.max()) <= 1.0
    assert float(q.max()) > 0.99 or float(q.min()) < 0.01  # saturated, not squashed into the middle
    assert agent_for(critic="uvfa").critic.bound is None  # the default: unbounded, as the stored runs


def test_two_uvfa_groups_step_in_turn_each_bounded():
    agent = agent_for(critic="uvfa", uvfa_groups=2, grad_clip=1e-3)
    lower, upper = agent.groups["lower"], agent.groups["upper"]
    assert {id(p) for p in lower}.isdisjoint(id(p) for p in upper)
    assert len(lower) + len(upper) == len(list(agent.critic.parameters()))
    reference = copy.deepcopy(agent)
    b = batch(0)
    y = reference.td_target(b)
    norms = {}
    for block in ("lower", "upper"):
        params_before = params(reference.critic)
        reference.block_step(block, b, y)
        moved = [not torch.equal(a, p) for a, p in zip(params_before, reference.critic.parameters())]
        own = {id(p) for p in reference.groups[block]}
        assert moved == [id(p) in own for p in reference.critic.parameters()]  # only its own half moves
        norms[block] = float(torch.norm(torch.stack([p.grad.norm() for p in reference.groups[block]])))
    assert all(n <= 1e-3 * (1 + 1e-5) for n in norms.values())
    agent.update(b)
    assert all(torch.equal(a, p) for a, p in zip(params(agent.critic), reference.critic.parameters()))


def test_a_joint_successor_step_is_one_bounded_step_of_both_blocks():
    agent = agent_for(critic="successor", successor_batches=1, successor_joint=1, grad_clip=1e-3)
    assert agent.optimizer_names == ("critic_opt",)
    reference = copy.deepcopy(agent)
    b = batch(0)
    loss = reference.critic_loss(b)
    reference.critic_opt.zero_grad()
    loss.backward()
    total = float(torch.norm(torch.stack([p.grad.norm() for p in reference.critic.parameters()])))
    assert total > 1e-3  # so the bound acts
    torch.nn.utils.clip_grad_norm_(list(reference.critic.parameters()), 1e-3)
    reference.critic_opt.step()
    agent.update(b)
    assert all(torch.equal(a, p) for a, p in zip(params(agent.critic), reference.critic.parameters()))
    # and it is not the alternating update
    alternating = agent_for(critic="successor", successor_batches=1, grad_clip=1e-3)
    alternating.update(b)
    assert not all(torch.equal(a, p) for a, p in zip(params(agent.critic), alternating.critic.parameters()))


@pytest.mark.parametrize("kw", [dict(critic="uvfa", uvfa_groups=2), dict(critic="successor", successor_batches=1, successor_joint=1),
                                dict(critic="uvfa", uvfa_output="sigmoid")])
def test_factor_checkpoints_round_trip(kw):
    agent = agent_for(**kw)
    agent.update(batch(0))
    other = agent_for(**kw)
    other.load_state_dict(copy.deepcopy(agent.state_dict()))
    agent.update(batch(1))
    other.update(batch(1))
    assert all(torch.equal(a, p) for a, p in zip(params(agent.critic), other.critic.parameters()))


@pytest.mark.parametrize("kw, match", [
    (dict(critic="successor", uvfa_output="sigmoid"), "shape the UVFA critic"),
    (dict(critic="successor", uvfa_groups=2), "shape the UVFA critic"),
    (dict(critic="uvfa", uvfa_output="sigmoid", terminal_on_success=0), "terminal-on-success 1"),
    (dict(critic="uvfa", uvfa_groups=2, twin_q=1), "twin-q 0"),
    (dict(critic="successor", successor_joint=1), "successor-batches 1"),
    (dict(critic="uvfa", successor_joint=1), "critic successor"),
])
def test_impossible_factor_settings_are_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        TrainConfig.for_task("fetch-reach", **kw)


@pytest.mark.parametrize("critic", ["uvfa", "successor"])
def test_bf16_precision_changes_the_numbers_a_little_and_keeps_the_weights_float32(critic):
    """--precision bf16 (a speed setting, docs/results/speed.md): the update runs under autocast, so its
    numbers differ from fp32's, but only by bfloat16's rounding; the default is fp32."""
    assert TrainConfig.for_task("fetch-push").precision == "fp32"
    fp32, bf16 = agent_for(critic=critic), agent_for(critic=critic, precision="bf16")
    b = [batch(i) for i in range(fp32.batches_per_update)]
    loss32 = fp32.critic_loss(b[0]).item()
    with torch.autocast("cpu", dtype=torch.bfloat16):  # what the update computes with bf16: the same loss, rounded
        assert abs(bf16.critic_loss(b[0]).item() - loss32) <= 0.01 * loss32
    out32, out16 = fp32.update(*b), bf16.update(*b)
    assert out16["critic_loss"] != out32["critic_loss"]  # the update itself runs in bfloat16
    assert all(p.dtype == torch.float32 and torch.isfinite(p).all() for p in bf16.critic.parameters())
    with pytest.raises(ValueError, match="precision"):
        TrainConfig.for_task("fetch-push", precision="fp16")
