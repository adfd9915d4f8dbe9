"""The notebooks' exercise checks, one per exercise, each against the package's reference.

A check takes the learner's function, runs it on cases it builds and compares with the
reference; a wrong answer raises AssertionError with a hint. ``tests/test_exercises.py``
shows that each check passes for the notebook's written-out solution and fails for
plausible wrong answers (a sign error, a missing discount, an off-by-one).

    attempt(name, check, solution, reference, *args)

runs one check in a notebook (``reference`` left out: the one the check ``falls_back_to``, so
that the check cell does not name the function that solves the exercise): it prints "correct" and returns ``solution`` when the check
passes, prints "not attempted" and returns ``reference`` when the stub still raises
NotImplementedError (the student edition, `python -m esm_lite notebooks`), and lets the
AssertionError through when the answer is wrong, so that "run all" stops there.

| notebook | exercise | check | reference |
|---|---|---|---|
| 01 | TD(0) update of the SR | ``check_td_sr_update`` | ``tabular.td_sr_update`` |
| 01 | greedy diverse set U (Alg. 2 line 6) | ``check_select_diverse`` | ``matching.select_diverse`` |
| 01 | Eq. (6) with the first-reach value | ``check_first_reach_scores`` | ``tabular.first_reach_scores`` |
| 02 | Eq. (3) bootstrap target | ``check_bootstrap_target`` | ``DDPG.td_target`` |
| 02 | the alternating, bounded critic update | ``check_alternating_update`` | ``successor.alternating_update`` |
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


def falls_back_to(reference):
    """Mark a check with the function the rest of its notebook uses while the exercise is not
    attempted, so that the check cell need not name it (the student edition does not show it)."""
    def mark(check):
        check.fallback = reference
        return check
    return mark


def attempt(name: str, check, solution, reference=None, *args):
    """Run ``check(solution, *args)``; return the function the rest of the notebook uses
    (``reference``, by default the one the check ``falls_back_to``)."""
    if reference is None:
        reference = getattr(check, "fallback", None)
        if reference is None:
            raise ValueError(f"{name}: the check names no fallback (@falls_back_to); pass the reference")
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

@falls_back_to(tabular.td_sr_update)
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


@falls_back_to(matching.select_diverse)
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


@falls_back_to(tabular.first_reach_scores)
def check_first_reach_scores(score) -> None:
    """``score(M_sa, M, s_U, a_U, candidates, gamma)`` is Eq. (6) with the first-reach goal value:
    score_j = sum_i Q(s_i, a_i, g_j), (n_g,), checked against Q solved goal by goal (a first-passage
    equation that never uses M), on U that holds candidate goals themselves."""
    rng = np.random.default_rng(7)
    four_rooms, corridor = tabular.gridworld("four_rooms"), tabular.parse_map("#######\n#S...G#\n#.#####\n#######", slip=0.2)
    for env, gamma in ((four_rooms, 0.9), (corridor, 0.5), (four_rooms, 0.7)):
        pi = rng.dirichlet(np.ones(env.n_actions), size=env.n_states)  # a random stochastic policy
        M = tabular.successor_representation(tabular.policy_transition_matrix(env, pi), gamma)
        M_sa = tabular.state_action_sr(env, pi, gamma)
        k = min(8, env.n_states)
        s_U, a_U = rng.choice(env.n_states, k, replace=False), rng.integers(env.n_actions, size=k)
        candidates = np.unique(np.concatenate([s_U[: k // 2], rng.choice(env.n_states, 5)]))  # some g_j = s_i
        want = np.array([tabular.first_reach_q(env, pi, g, gamma)[s_U, a_U].sum() for g in candidates])
        with _without("esm_lite.tabular.first_reach_q", "esm_lite.tabular.first_reach_from_sr",
                      "esm_lite.tabular.first_reach_scores"):
            yours = score(M_sa, M, s_U, a_U, candidates, gamma)
        _same(yours, want, f"scores of {len(candidates)} candidate goals (gamma {gamma}): the sum over U of the "
                           "first-reach value Q(s_i, a_i, g_j); M(s, a, g) counts every visit to g, the one at "
                           "time 0 when s = g included, and each return to g again", atol=1e-8)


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


def _bootstrap_reference(agent, batch, phi_state):
    from . import successor
    return successor.bootstrap_target(agent, batch, phi_state)


@falls_back_to(_bootstrap_reference)
def check_bootstrap_target(target_fn, obs_dim: int = 10, goal_dim: int = 3, act_dim: int = 4) -> None:
    """``target_fn(agent, batch, phi_state)`` is the agent's own Eq. (3) target for both readings of phi."""
    for phi_state in ("current", "next"):
        for seed in (2, 5):
            agent, batch = toy_agent(obs_dim, goal_dim, act_dim, phi_state=phi_state), random_batch(seed, obs_dim, goal_dim, act_dim)
            want = agent.td_target(batch).numpy()
            with torch.no_grad(), _without("esm_lite.successor.bootstrap_target", "esm_lite.agent.DDPG.td_target",
                                           "esm_lite.agent.DDPG.target_q"):
                yours = torch.as_tensor(target_fn(agent, batch, phi_state)).numpy()
            _same(yours, want,
                  f"target ({phi_state} reading): r + gamma (1 - r) psi'(s', a')^T phi'(x, g) with the TARGET nets, "
                  "a' = pi'(s', g), clipped to [0, 1]", atol=1e-5)


def _alternating_reference(agent, batch_1, batch_2):
    from . import successor
    return successor.alternating_update(agent, batch_1, batch_2)


@falls_back_to(_alternating_reference)
def check_alternating_update(update_fn, obs_dim: int = 10, goal_dim: int = 3, act_dim: int = 4) -> None:
    """Two calls of ``update_fn(agent, batch_1, batch_2)`` move psi and phi as Alg. 1 lines 12-17
    do: a bounded psi step on batch_1, then a bounded phi step on batch_2 (whose Q sees the moved
    psi), each on the squared TD error against the fixed target; nothing else moves."""
    grad_clip = 0.05
    yours, ref = (toy_agent(obs_dim, goal_dim, act_dim, grad_clip=grad_clip) for _ in range(2))
    ref.load_state_dict(yours.state_dict())
    blocks = lambda agent: {"psi": agent.critic.psi_net, "phi": agent.critic.phi_net}  # noqa: E731

    def record(agent, log):  # (block, gradient norm) at each optimiser step, as the optimiser sees it
        patches = []
        for block, opt in (("psi", agent.psi_opt), ("phi", agent.phi_opt)):
            def step(*args, _block=block, _real=opt.step, **kwargs):
                grads = [p.grad.norm() for p in blocks(agent)[_block].parameters() if p.grad is not None]
                log.append((_block, float(torch.norm(torch.stack(grads))) if grads else 0.0))
                return _real(*args, **kwargs)
            patches.append(mock.patch.object(opt, "step", step))
        return patches

    fixed = [net for net in (yours.actor, yours.actor_target, yours.critic_target)]
    before = [[p.clone() for p in net.parameters()] for net in fixed]
    for seeds in ((3, 4), (6, 7)):  # two updates: a gradient left over from the first must not leak into the second
        b1, b2 = (random_batch(s, obs_dim, goal_dim, act_dim) for s in seeds)
        want_log, your_log = [], []
        with contextlib.ExitStack() as stack:
            for patch in record(ref, want_log):
                stack.enter_context(patch)
            _alternating_reference(ref, b1, b2)
        with contextlib.ExitStack() as stack:
            for patch in record(yours, your_log):
                stack.enter_context(patch)
            stack.enter_context(_without("esm_lite.agent.DDPG.block_step", "esm_lite.agent.DDPG.update",
                                         "esm_lite.agent.DDPG.critic_loss", "esm_lite.successor.alternating_update"))
            update_fn(yours, b1, b2)
        order = [block for block, _ in your_log]
        assert order == ["psi", "phi"], (f"the optimisers stepped as {order}: one step of psi's optimiser, then one "
                                         "of phi's, per update")
        for (block, mine), (_, theirs) in zip(your_log, want_log):
            assert abs(mine - theirs) <= 1e-5 * max(1.0, theirs), (
                f"the {block} step saw a gradient of norm {mine:.4g}, expected {theirs:.4g} (at most grad_clip = "
                f"{grad_clip}): the gradient of THIS block only, of this step's loss only, its norm bounded on its own")
        for block in ("psi", "phi"):
            for p, q in zip(blocks(yours)[block].parameters(), blocks(ref)[block].parameters()):
                assert torch.allclose(p, q, atol=1e-6), (
                    f"{block} differs from Alg. 1's update: psi steps on batch_1, then phi on batch_2 with the "
                    "moved psi, each on mean (Q - y)^2 with y the fixed TD target of the target networks")
    assert all(torch.equal(p, b) for net, saved in zip(fixed, before) for p, b in zip(net.parameters(), saved)), \
        "the actor or a target network moved: the critic update steps psi and phi only"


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
