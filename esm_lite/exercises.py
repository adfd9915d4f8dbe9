"""The notebooks' exercise checks, one per exercise, each against the package's reference.

A check takes the learner's function, runs it on cases it builds and compares with the
reference; a wrong answer raises AssertionError with a hint. ``tests/test_exercises.py``
shows that each check passes for the notebook's written-out solution and fails for
plausible wrong answers (a sign error, a missing discount, an off-by-one).

    attempt(name, check, solution, reference, *args)

runs one check in a notebook: it prints "correct" and returns ``solution`` when the check
passes, prints "not attempted" and returns ``reference`` when the stub still raises
NotImplementedError (the student edition, `python -m esm_lite notebooks`), and lets the
AssertionError through when the answer is wrong, so that "run all" stops there.

| notebook | exercise | check | reference |
|---|---|---|---|
| 01 | TD(0) update of the SR | ``check_td_sr_update`` | ``tabular.td_sr_update`` |
| 01 | greedy diverse set U (Alg. 2 line 6) | ``check_select_diverse`` | ``matching.select_diverse`` |
| 01 | Eq. (6) scores | ``check_goal_scores`` | ``matching.goal_scores`` |
| 02 | Eq. (2) forward pass | ``check_successor_q`` | ``SuccessorCritic.forward`` |
| 02 | Eq. (3) bootstrap target | ``check_bootstrap_target`` | ``DDPG.td_target`` |
| 02 | one constrained block step | ``check_block_step`` | ``DDPG.block_step`` |
| 03 | Eq. (6) on the deep critic | ``check_eq6_goals`` | ``eq6_goals`` (``goals.eq6_scores``, ``matching.select_goals``) |
| 03 | OMEGA's low-density pick | ``check_lowest_density_achievable`` | ``goals.lowest_density_achievable`` |
| 04 | did the block move? | ``check_goal_moved`` | ``buffer.goal_moved`` |
| 04 | HER's future step | ``check_future_steps`` | ``EpisodeBuffer.future_steps`` |
"""
from __future__ import annotations

import contextlib
import importlib
from unittest import mock

import numpy as np
import torch

from . import buffer as replay
from . import goals, matching, tabular


@contextlib.contextmanager
def _without(*targets: str):
    """While the learner's function runs, the package's own answers (dotted names) raise: a
    stub that only calls the reference is told to write the body instead."""
    with contextlib.ExitStack() as stack:
        for target in targets:
            module_name, _, attr = target.rpartition(".")
            try:
                owner = importlib.import_module(module_name)
            except ModuleNotFoundError:  # a class attribute: module.Class.method
                module_name, _, cls = module_name.rpartition(".")
                owner = getattr(importlib.import_module(module_name), cls)

            def refuse(*args, _name=target, **kwargs):
                raise AssertionError(f"your function called {_name}, the package's own answer, which the check "
                                     "switches off while it runs yours: write the body out")
            stack.enter_context(mock.patch.object(owner, attr, refuse))
        yield


def eq6_goals(agent, phi_states, psi_U, candidates, k_g: int):
    """Notebook 03's exercise 1, the package's way: Eq. (6) scores of the candidates
    (``goals.eq6_scores``) and the indices of the k_g highest, best first (``matching.select_goals``)."""
    scores = goals.eq6_scores(agent, phi_states, psi_U, candidates)
    return scores, matching.select_goals(scores, k_g)


def attempt(name: str, check, solution, reference, *args):
    """Run ``check(solution, *args)``; return the function the rest of the notebook uses."""
    try:
        check(solution, *args)
    except NotImplementedError as err:
        print(f"{name}: not attempted ({err}); the rest of the notebook uses the reference solution")
        return reference
    print(f"{name}: correct")
    return solution


def _same(yours, want, what: str, atol: float = 1e-6) -> None:
    """AssertionError unless ``yours`` has ``want``'s shape and values."""
    yours, want = np.asarray(yours), np.asarray(want)
    assert yours.shape == want.shape, f"{what}: shape {yours.shape}, expected {want.shape}"
    assert np.allclose(yours, want, atol=atol), f"{what}: values differ (largest gap {np.abs(yours - want).max():.3g})"


# ----- notebook 01 ----------------------------------------------------------------

def check_td_sr_update(update) -> None:
    """``update(M, s, s_next, gamma, alpha)`` changes M in place as M(s) <- M(s) + alpha [e_s + gamma M(s') - M(s)]."""
    rng = np.random.default_rng(1)
    for gamma, alpha in ((0.9, 0.3), (0.5, 1.0), (0.99, 0.05)):
        for s, s_next in ((0, 3), (2, 2), (5, 1)):
            M = rng.random((6, 6))
            yours, want = M.copy(), M.copy()
            tabular.td_sr_update(want, s, s_next, gamma, alpha)
            with _without("esm_lite.tabular.td_sr_update", "esm_lite.tabular.td_successor_representation"):
                update(yours, s, s_next, gamma, alpha)
            assert not np.array_equal(yours, M), "M is unchanged: update the row M[s] in place (M[s] += ...)"
            _same(yours, want, f"M after the update of ({s}, {s_next}), gamma {gamma}, alpha {alpha}: "
                               "the target is e_s + gamma M(s'), and only row s moves")


def check_select_diverse(select) -> None:
    """``select(F, k, first)`` is the greedy max-min order: from ``first``, add argmin_j max_{u in U} F[j, u]."""
    rng = np.random.default_rng(2)
    cases = []
    for _ in range(10):
        cases.append((matching.similarity_matrix(rng.normal(size=(12, 4))), int(rng.integers(2, 8)), int(rng.integers(12))))
    rows = rng.normal(size=(5, 3))
    duplicates = matching.similarity_matrix(rows[[0, 1, 1, 2, 3, 3, 3, 4]])  # equal rows: ties, and F = 1 off the diagonal
    cases += [(duplicates, 8, 0), (duplicates, 8, 5), (duplicates, 4, 2)]
    for F, k, first in cases:
        want = matching.select_diverse(F, k, first=first)
        with _without("esm_lite.matching.select_diverse"):
            yours = np.asarray(select(F, k, first))
        assert yours.shape == (k,), f"U must hold k = {k} indices in selection order, got shape {yours.shape}"
        assert np.array_equal(yours, want), (f"U = {yours.tolist()}, expected {want.tolist()}: each step adds the row "
                                             "whose LARGEST similarity to U is SMALLEST, never one already in U")


def check_goal_scores(score) -> None:
    """``score(psi_U, phi_UG)`` with psi_U (k, d), phi_UG (k, n_g, d) is sum_i psi_i^T phi_ij, shape (n_g,)."""
    rng = np.random.default_rng(3)
    for k, n_g, d in ((4, 7, 3), (1, 5, 2), (6, 1, 4)):
        psi_U, phi_UG = rng.normal(size=(k, d)), rng.normal(size=(k, n_g, d))
        want = matching.goal_scores(psi_U, phi_UG)
        with _without("esm_lite.matching.goal_scores", "esm_lite.matching.goal_scores_from_weights"):
            yours = score(psi_U, phi_UG)
        _same(yours, want,
              f"scores for k = {k}, n_g = {n_g}, d = {d}: sum over i in U and over the d features")


# ----- notebook 02 ----------------------------------------------------------------

def toy_agent(obs_dim: int, goal_dim: int, act_dim: int, **settings):
    """A small successor-critic DDPG with fitted normalisers, its target nets moved away from
    the online ones (so that using one for the other shows)."""
    from .agent import DDPG
    from .config import TrainConfig

    config = TrainConfig.for_task("fetch-reach", critic="successor", hidden=32, layers=2, successor_dim=8, **settings)
    agent = DDPG(obs_dim, goal_dim, act_dim, config)
    agent.obs_norm.update(np.random.default_rng(0).normal(size=(200, obs_dim)))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(200, goal_dim)))
    with torch.no_grad():
        generator = torch.Generator().manual_seed(4)
        for net in (agent.critic_target, agent.actor_target):
            for p in net.parameters():
                p.add_(0.3 * torch.randn(p.shape, generator=generator))
    return agent


def random_batch(seed: int, obs_dim: int, goal_dim: int, act_dim: int, B: int = 32) -> dict:
    """A minibatch of random transitions with 0/1 rewards, in the buffer's keys."""
    r = np.random.default_rng(seed)
    f = lambda *shape: r.normal(size=shape).astype(np.float32)  # noqa: E731
    return {"obs": f(B, obs_dim), "next_obs": f(B, obs_dim), "next2_obs": f(B, obs_dim), "goal": f(B, goal_dim),
            "action": np.clip(f(B, act_dim), -1, 1), "reward": (r.random(B) < 0.3).astype(np.float32)}


def check_successor_q(q_fn, obs_dim: int = 10, goal_dim: int = 3, act_dim: int = 4) -> None:
    """``q_fn(critic, obs, goal, action, phi_obs)`` equals the critic's Eq. (2), with and without unit heads."""
    from .agent import SuccessorCritic

    torch.manual_seed(1)
    for unit in (True, False):
        critic = SuccessorCritic(obs_dim, goal_dim, act_dim, 32, 2, 8, unit_features=unit)
        args = torch.randn(7, obs_dim), torch.randn(7, goal_dim), torch.rand(7, act_dim), torch.randn(7, obs_dim)
        with torch.no_grad():
            want = critic(*args)
            with _without("esm_lite.successor.successor_q", "esm_lite.agent.SuccessorCritic.forward"):
                yours = q_fn(critic, *args)
        _same(torch.as_tensor(yours).detach().numpy(), want.numpy(),
              f"Q with unit_features={unit}: use critic.psi(obs, action) and critic.phi(phi_obs, goal), one Q per row")


def check_bootstrap_target(target_fn, obs_dim: int = 10, goal_dim: int = 3, act_dim: int = 4) -> None:
    """``target_fn(agent, batch, phi_state)`` is the agent's own Eq. (3) target for both readings of phi."""
    for phi_state in ("current", "next"):
        for seed in (2, 5):
            agent, batch = toy_agent(obs_dim, goal_dim, act_dim, phi_state=phi_state), random_batch(seed, obs_dim, goal_dim, act_dim)
            want = agent.td_target(batch).numpy()
            with torch.no_grad(), _without("esm_lite.successor.bootstrap_target", "esm_lite.agent.DDPG.td_target"):
                yours = torch.as_tensor(target_fn(agent, batch, phi_state)).numpy()
            _same(yours, want,
                  f"target ({phi_state} reading): r + gamma (1 - r) psi'(s', a')^T phi'(x, g) with the TARGET nets, "
                  "a' = pi'(s', g), clipped to [0, 1]", atol=1e-5)


def check_block_step(step_fn, obs_dim: int = 10, goal_dim: int = 3, act_dim: int = 4) -> None:
    """Two calls of ``step_fn(agent, block, batch)`` move ``block`` as ``DDPG.block_step`` does, and only it."""
    for block, other in (("psi", "phi"), ("phi", "psi")):
        yours, ref = toy_agent(obs_dim, goal_dim, act_dim, grad_clip=0.05), toy_agent(obs_dim, goal_dim, act_dim, grad_clip=0.05)
        ref.load_state_dict(yours.state_dict())
        nets = lambda agent: {"psi": agent.critic.psi_net, "phi": agent.critic.phi_net}  # noqa: E731
        before = [p.clone() for p in nets(yours)[other].parameters()]
        opt = yours.psi_opt if block == "psi" else yours.phi_opt
        norms, real_step = [], opt.step

        def measured_step(*args, **kwargs):  # the gradient norm as the optimiser sees it
            norms.append(float(torch.norm(torch.stack([p.grad.norm() for p in nets(yours)[block].parameters()
                                                        if p.grad is not None]))))
            return real_step(*args, **kwargs)
        for seed in (3, 6):  # two steps: gradients left from the first must not leak into the second
            ref.block_step(block, random_batch(seed, obs_dim, goal_dim, act_dim))
            with mock.patch.object(opt, "step", measured_step), _without("esm_lite.agent.DDPG.block_step"):
                step_fn(yours, block, random_batch(seed, obs_dim, goal_dim, act_dim))
        for p, q in zip(nets(yours)[block].parameters(), nets(ref)[block].parameters()):
            assert torch.allclose(p, q, atol=1e-6), (f"{block}: parameters differ from DDPG.block_step: clear the "
                                                     "gradients, back-propagate, clip this block's norm, step its optimiser")
        assert all(torch.equal(p, b) for p, b in zip(nets(yours)[other].parameters(), before)), \
            f"the {block} step moved {other}: step only the {block} block's optimiser"
        assert len(norms) == 2, f"each call must step the {block} block's optimiser once; it stepped {len(norms)} times in 2 calls"
        assert max(norms) <= 0.05 * (1 + 1e-5), f"gradient norm {max(norms):.3f} exceeds the bound grad_clip = 0.05"


# ----- notebook 03 ----------------------------------------------------------------

def check_eq6_goals(solution, agent, buffer, k: int = 8, k_g: int = 5, seed: int = 1) -> None:
    """``solution(agent, phi_states, psi_U, candidates, k_g)`` returns Eq. (6)'s scores (n_g,) and
    the indices of the k_g highest, best first, on states and candidates from ``buffer``."""
    rng = np.random.default_rng(seed)
    ep, t = buffer.sample_transitions(k, rng)
    phi_states = buffer.obs[ep, t + 1] if agent.settings.phi_state == "next" else buffer.obs[ep, t]
    with torch.no_grad():
        o = agent.tensor(agent.obs_norm.normalize(buffer.obs[ep, t]))
        psi_U = agent.critic.psi(o, agent.tensor(buffer.actions[ep, t])).cpu().numpy()
    for n_g, kg in ((40, k_g), (12, 3), (8, 8)):
        candidates = buffer.sample_achieved_goals(n_g, rng)
        want, want_chosen = eq6_goals(agent, phi_states, psi_U, candidates, kg)
        with _without("esm_lite.goals.eq6_scores", "esm_lite.goals.successor_matching", "esm_lite.exercises.eq6_goals",
                      "esm_lite.matching.goal_scores"):
            scores, chosen = solution(agent, phi_states, psi_U, candidates, kg)
        _same(scores, want, f"Eq. (6) scores of {n_g} candidates: sum over i in U of psi_i . phi(s_i, g_j), "
                            "phi on normalised inputs", atol=1e-4)
        assert np.array_equal(np.asarray(chosen), want_chosen), \
            f"goals {np.asarray(chosen).tolist()}, expected {want_chosen.tolist()}: the k_g HIGHEST scores, best first"


def check_lowest_density_achievable(pick, extra_cases=()) -> None:
    """``pick(log_density, q, cutoff)``: the lowest-density candidate with q >= cutoff, else the highest-q one.
    ``extra_cases``: more (log_density, q, cutoff) triples, e.g. the notebook's own snapshot."""
    rng = np.random.default_rng(2)
    cases = list(extra_cases)
    cases += [(rng.normal(size=30), rng.random(30), c) for c in (0.0, 0.5, 0.99, 1.5)]
    q, log_density = rng.random(30), rng.normal(size=30)
    log_density[np.argsort(q)[-3]] = log_density.min() - 1.0  # the rarest candidate sits exactly at the cutoff:
    cases.append((log_density, q, float(np.sort(q)[-3])))      # q >= cutoff keeps it
    for log_density, q_values, cutoff in cases:
        want = goals.lowest_density_achievable(log_density, q_values, cutoff)
        with _without("esm_lite.goals.lowest_density_achievable"):
            yours = pick(log_density, q_values, cutoff)
        assert yours == want, (f"at cutoff {cutoff:.3f} you picked {yours}, expected {want}: the LOWEST density among "
                               "q >= cutoff; when none clears it, the highest q")


# ----- notebook 04 ----------------------------------------------------------------

def check_goal_moved(moved) -> None:
    """``moved(ag, length, threshold)`` (E, T + 1, d), (E,) -> (E,) bool: the achieved goal left
    its start by more than ``threshold`` at some step up to the episode's length."""
    rng = np.random.default_rng(5)
    E, T, d = 13, 12, 3
    ag = np.repeat(rng.uniform(1.0, 1.5, (E, 1, d)), T + 1, axis=1)
    length = np.array([12, 12, 12, 12, 6, 6, 12, 3, 12, 12, 12, 12, 12])
    ag[9, 1:] += np.arange(1, T + 1)[:, None] * [0.01, 0.0, 0.0]  # a slow drift, 0.01 a step: moved by step 7
    ag[10, 3:] += [0.05, 0.05, 0.0]              # diagonal: 0.071 in all, no coordinate over 0.0625: moved
    ag[11, 3:] += [0.03, 0.03, 0.03]             # 0.052 in all (0.09 summed over coordinates): not moved
    ag[12, 3:] += [0.0, 0.0, 0.1]                # straight up: moved
    ag[1, 5] += [0.2, 0.0, 0.0]                  # moved away and came back: moved
    ag[2, 8:] += [0.0, 0.08, 0.0]                # moved and stayed
    ag[3] = 1.0
    ag[3, 4:, 2] += 0.0625                       # exactly the threshold (exact in binary): not farther than it
    ag[4, 7:] += [0.3, 0.0, 0.0]                 # past its length (padding): not moved
    ag[5, 6] += [0.0, 0.07, 0.0]                 # at its last step: moved
    ag[6, 1:] += rng.normal(scale=0.001, size=(T, d))  # jitter: not moved
    ag[7, 4:] = 0.0                              # zero padding past a short episode: not read
    for threshold in (0.0625,):
        want = replay.goal_moved(ag, length, threshold)
        with _without("esm_lite.buffer.goal_moved", "esm_lite.buffer.EpisodeBuffer.goal_moved"):
            yours = np.asarray(moved(ag.copy(), length.copy(), threshold))
        assert yours.shape == want.shape, f"one answer per episode: shape {yours.shape}, expected {want.shape}"
        wrong = np.flatnonzero(yours.astype(bool) != want)
        assert not wrong.size, (f"episodes {wrong.tolist()} differ (expected {want.astype(int).tolist()}): moved means "
                                "farther than the threshold (straight-line distance) from step 0 at ANY step 1 .. length, "
                                "and nothing past it")


def check_future_steps(future, draws: int = 4000) -> None:
    """``future(t, length, rng)`` (B,), (B,) -> (B,) ints: HER's future step, uniform in [t + 1, length]."""
    rng = np.random.default_rng(6)
    t = np.array([0, 3, 9, 4, 0])
    length = np.array([5, 6, 10, 5, 1])
    with _without("esm_lite.buffer.EpisodeBuffer.future_steps"):
        j = np.stack([np.asarray(future(t, length, rng)) for _ in range(draws)])  # (draws, B)
    assert j.shape == (draws, len(t)), f"one future step per transition: shape {j.shape[1:]}, expected ({len(t)},)"
    assert np.issubdtype(j.dtype, np.integer), f"steps are integers, got {j.dtype}"
    low, high = t + 1, length
    outside = (j < low) | (j > high)
    assert not outside.any(), ("a future step lies outside [t + 1, length]: t itself is not in the future, "
                               "and the achieved goal after the last action, ag[length], is")
    for b in range(len(t)):
        counts = np.bincount(j[:, b] - low[b], minlength=high[b] - low[b] + 1)
        expected = draws / len(counts)
        assert counts.min() > 0.8 * expected and counts.max() < 1.2 * expected, \
            f"transition t={t[b]}, length {length[b]}: steps {low[b]}..{high[b]} drawn {counts.tolist()} times, not uniformly"
