"""The notebooks' exercise checks, one per exercise, each against the package's reference.

A check takes the learner's function, runs it on cases it builds and compares with the
reference; a wrong answer raises AssertionError with a hint. ``tests/test_exercises.py``
shows that each check passes for the notebook's written-out solution and fails for
plausible wrong answers (a sign error, a missing discount, an off-by-one).

    attempt(name, check, solution, *args, reference=None)

runs one check in a notebook, ``args`` being what the check needs besides the learner's function
(``reference`` left out: the one the check ``falls_back_to``, so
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
| 02 | the free scale of Eq. (2): the TD gradients of both heads | ``check_td_head_gradients`` | ``td_head_gradients`` (torch autograd) |
| 02 | what is wrong with the next-state target (one letter) | ``check_next_target_choice`` | ``_next_target_choice`` |
| 03 | Eq. (6) from the deep critic's two heads: phi at the state the agent's ``phi_state`` names | ``check_eq6_goals`` | ``eq6_goals`` (``phi_pairs``, ``matching.goal_scores``, ``matching.select_goals``) |
| 03 | what decides the top k_g goals when phi ignores the state (one letter) | ``check_phi_goal_choice`` | ``phi_goal_choice`` |
| 03 (optional) | OMEGA's achievable low-density pick | ``check_omega_pick`` | ``omega_pick`` (``DDPG.q_value``, ``goals.lowest_density_achievable``) |
| 04 | HER's future relabelling and its rewards | ``check_her_relabel`` | ``her_relabel`` (``EpisodeBuffer.future_steps``) |
| (04) | the minibatch share of moved episodes (no exercise cell; the measurement after exercise 2 uses it) | ``check_moved_probabilities`` | ``moved_probabilities`` (``EpisodeBuffer.sample``) |
| 04 | derive, then measure: rewarded goals away from the block's start under ``moved_weight`` w, from the w = 1 draws | ``check_moved_share`` | ``moved_share`` (measured: ``moved_shares``) |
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


def eq6_goals(agent, buffer, ep, t, psi_U, candidates, k_g: int):
    """Notebook 03's exercise 1, the package's way: phi(s_i, g_j) of the successor critic at the
    state phi reads (s_i, or s'_i with ``phi_state`` next: ``phi_pairs``), Eq. (6)'s scores
    sum_{i in U} psi_i^T phi(s_i, g_j) (``matching.goal_scores``), and the indices of the k_g
    highest, best first (``matching.select_goals``)."""
    scores = matching.goal_scores(psi_U, phi_pairs(agent, buffer, ep, t, candidates))
    return scores, matching.select_goals(scores, k_g)


def phi_pairs(agent, buffer, ep, t, candidates) -> np.ndarray:
    """phi(s_i, g_j) of the successor critic for every pair of a transition (ep[i], t[i]) of
    ``buffer`` and a candidate goal, shape (k, n_g, d): the phi head on normalised inputs, reading
    s_i or s'_i as the agent's ``phi_state`` says (the state Alg. 2's ``goals.eq6_scores`` gives it)."""
    ep, t, candidates = np.asarray(ep), np.asarray(t), np.asarray(candidates)
    obs = buffer.obs[ep, t + 1] if agent.settings.phi_state == "next" else buffer.obs[ep, t]
    k, n_g = len(ep), len(candidates)
    with torch.no_grad():
        phi = agent.critic.phi(*agent.inputs(np.repeat(obs, n_g, axis=0), np.tile(candidates, (k, 1))))
    return phi.cpu().numpy().reshape(k, n_g, -1)


def falls_back_to(reference):
    """Mark a check with the function the rest of its notebook uses while the exercise is not
    attempted, so that the check cell need not name it (the student edition does not show it)."""
    def mark(check):
        check.fallback = reference
        return check
    return mark


def attempt(name: str, check, solution, *args, reference=None):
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
                               "only row s moves, towards what the Bellman identity's row s says with the sampled s'")


@falls_back_to(matching.select_diverse)
def check_select_diverse(select) -> None:
    """``select(F, k, first)`` is line 6 of Alg. 2: U in selection order, from ``first``, compared with the
    package's selection on random similarity matrices, some with equal rows."""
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
        if not np.array_equal(yours, want):
            raise AssertionError(_diverse_hint(F, yours, want))


def _diverse_hint(F, yours, want) -> str:
    """Where two selection orders first part, with the similarities of both picks to the members
    chosen so far: data to reason from, not the rule."""
    at = int(np.flatnonzero(yours != want)[0])
    head = f"U = {yours.tolist()}, expected {want.tolist()}"
    if at == 0:
        return f"{head}: U starts with the row `first` given to the function"
    members, mine, theirs = want[:at], int(yours[at]), int(want[at])
    if mine in members:
        return f"{head}: row {mine} is picked a second time, but it is already a member of U"
    return (f"{head}: as member {at + 1} you added row {mine}, whose similarities to the members so far "
            f"{members.tolist()} are {np.round(F[mine, members], 2).tolist()}; the expected row {theirs} has "
            f"{np.round(F[theirs, members], 2).tolist()}. Which one number per row ranks row {theirs} before row {mine}?")


@falls_back_to(tabular.first_reach_scores)
def check_first_reach_scores(score) -> None:
    """``score(M_sa, M, s_U, a_U, candidates, gamma)`` is Eq. (6) with the first-reach goal value:
    score_j = sum_i Q(s_i, a_i, g_j), (n_g,), checked against Q solved goal by goal (a first-passage
    equation that never uses M), on U that holds candidate goals themselves. Once right, it prints the identity."""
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
                           "first-reach value Q(s_i, a_i, g_j). Solve the identity for Q pair by pair (i, j): whose "
                           "diagonal entry of M divides, and for which pairs is the indicator 1?", atol=1e-8)
    print(FIRST_REACH_IDENTITY)


FIRST_REACH_IDENTITY = ("The identity you solved: M(s, a, g) = 1(s = g) + gamma M(g, g) Q(s, a, g). Your scores equal "
                        "first-reach values solved without M, so the check also confirms it numerically.")
"""What notebook 01's exercise 3 says once the scores are right (the identity the exercise derives)."""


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
                  f"target ({phi_state} reading): which nets does a TD target use, what ends a first-reach episode, what "
                  "range has the value, and which state does phi see one step later?", atol=1e-5)


RAW_HEADS_RUNS = "successor-her_unit_features=0"
"""The stored fetch-reach runs of the successor critic with raw heads (``data/benchmarks/critics/fetch-reach``)."""


def raw_heads_outcome(folder=None) -> dict:
    """What the stored raw-heads runs (3 seeds of 5,000 env steps) show at their last epoch, median
    over seeds: whether Q = psi^T phi leaves [0, 1] (a mean squared TD error above 1 says so, since a
    target y and a Q both in [0, 1] differ by at most 1), whether the critic loss falls below 0.01,
    and whether test success reaches 0.9. Notebook 02 prints it beside the learner's prediction."""
    from .figures import DATA, load_curves

    folder = DATA / "benchmarks" / "critics" / "fetch-reach" if folder is None else folder
    loss = float(np.median(load_curves(folder, "critic_loss")[RAW_HEADS_RUNS][1][:, -1]))
    success = float(np.median(load_curves(folder, "test_success")[RAW_HEADS_RUNS][1][:, -1]))
    return {"Q leaves [0, 1]": loss > 1.0, "critic loss falls below 0.01": loss < 0.01,
            "test success reaches 0.9": success >= 0.9}


def compare_prediction(prediction: dict, outcome: dict) -> None:
    """Print a prediction beside the outcome, key by key (never raises: a prediction is not graded)."""
    for key, value in outcome.items():
        guess = prediction.get(key) if isinstance(prediction, dict) else None
        said = "not recorded" if guess is None else str(bool(guess))
        verdict = "" if guess is None else ("  (as predicted)" if bool(guess) == value else "  (not as predicted)")
        print(f"{key:30s} | you: {said:12s} | stored runs: {value}{verdict}")


def td_head_gradients(psi, phi, y):
    """Notebook 02's exercise 1, by torch's autograd (not by the formula the learner derives): the
    gradients of the squared TD error L = mean_b (y_b - psi_b^T phi_b)^2 (Eq. (2), (3) with y fixed)
    with respect to the two heads' outputs psi (B, d) and phi (B, d), as two (B, d) arrays."""
    psi_t = torch.tensor(np.asarray(psi, dtype=np.float64), requires_grad=True)
    phi_t = torch.tensor(np.asarray(phi, dtype=np.float64), requires_grad=True)
    y_t = torch.as_tensor(np.asarray(y, dtype=np.float64))
    loss = ((y_t - (psi_t * phi_t).sum(dim=-1)) ** 2).mean()
    grad_psi, grad_phi = torch.autograd.grad(loss, (psi_t, phi_t))
    return grad_psi.numpy(), grad_phi.numpy()


@falls_back_to(td_head_gradients)
def check_td_head_gradients(gradients) -> None:
    """``gradients(psi, phi, y)`` returns (dL/dpsi, dL/dphi), (B, d) each, for L = mean_b (y_b -
    psi_b^T phi_b)^2; checked against autograd on random heads of several batch sizes, widths and
    scales, with targets above and below Q."""
    rng = np.random.default_rng(5)
    for B, d, scale in ((1, 3, 1.0), (5, 1, 0.5), (32, 8, 2.0), (16, 4, 0.1)):
        psi, phi = scale * rng.normal(size=(B, d)), rng.normal(size=(B, d)) / scale
        y = (rng.random(B) < 0.5).astype(float)
        want = td_head_gradients(psi, phi, y)
        with _without("esm_lite.exercises.td_head_gradients"):
            out = gradients(psi.copy(), phi.copy(), y.copy())
        assert isinstance(out, tuple) and len(out) == 2, "return two arrays: the gradient with respect to psi, then phi"
        for head, yours, ref in zip(("psi", "phi"), out, want):
            yours = yours.detach().cpu().numpy() if torch.is_tensor(yours) else np.asarray(yours, dtype=float)
            _same(yours, ref, f"dL/d{head} (B = {B}, d = {d}): one row per transition. Which head multiplies the "
                              "residual y - Q in row b, with which sign and factor, and what does the mean over the "
                              "batch add?", atol=1e-8)


NEXT_TARGET_HINTS = {
    "a": "in the buffer, which action led from s' to the state stored after it, and which action is a' in the target?",
    "c": "both readings put every state through the same observation normaliser: look at where the state came from, "
         "not at how it is scaled",
    "d": "the target bootstraps one step, from s' and a' = pi_bar(s', g), under both readings: how many steps of "
         "discount lie between Q(s, g, a) and that bootstrap, whichever state phi sees?",
}
"""What notebook 02's exercise 3 says back to each wrong choice."""

NEXT_TARGET_WHY = ("Why (b): under 'current' phi sees x' = s', the next state of the stored transition. Under 'next' it "
                   "needs the state after s', and the buffer has only the stored s'', which followed the behaviour action "
                   "taken at s', not a' = pi_bar(s', g): the target scores pi_bar's action with a state that another "
                   "action produced, an off-policy bias that 'current' does not have. At an episode's end the package "
                   "uses s' again.")
"""What notebook 02's exercise 3 says once the right letter is in (the lesson of the exercise)."""


def _next_target_choice() -> str:
    """Notebook 02's exercise 3, the answer: under the next-state reading the target's phi sees the
    stored state after s', which followed the behaviour action taken in s', not a' = pi_bar(s', g):
    an off-policy bias that the current-state reading does not have (choice b)."""
    return "b"


@falls_back_to(_next_target_choice)
def check_next_target_choice(choose) -> None:
    """``choose()`` returns one letter, the choice of notebook 02's exercise 3 ("what is wrong with
    the next-state target?"); "B", "(b)" and " b " count as "b". Once right, it prints why."""
    assert choose is not _next_target_choice, ("you passed the package's own answer, "
                                              "which the check switches off while it runs yours: return your letter")
    with _without("esm_lite.exercises._next_target_choice"):
        answer = choose()
    letter = str(answer).strip().strip("()").strip().lower()
    assert letter in ("a", "b", "c", "d"), f"return one of the letters 'a', 'b', 'c', 'd', got {answer!r}"
    assert letter == _next_target_choice(), f"({letter}) is not it. Hint: {NEXT_TARGET_HINTS[letter]}"
    print(NEXT_TARGET_WHY)


# ----- notebook 03 ----------------------------------------------------------------

@falls_back_to(eq6_goals)
def check_eq6_goals(solution, agent, buffer, k: int = 8, k_g: int = 5, seed: int = 1) -> None:
    """``solution(agent, buffer, ep, t, psi_U, candidates, k_g)`` builds phi(s_i, g_j) from the
    critic's phi head at the state phi reads (``agent.settings.phi_state``: s_i, or s'_i when it is
    "next"), and returns Eq. (6)'s scores (n_g,) and the indices of the k_g highest, best first:
    on transitions and candidates of ``buffer``, with ``agent`` as it is and with a copy of it that
    reads s'_i (or s_i, when ``agent`` reads s'_i), so that a fixed choice of state fails."""
    rng = np.random.default_rng(seed)
    flip = {"current": "next", "next": "current"}
    other = _reading(agent, flip.get(agent.settings.phi_state, "next"))
    cases = []
    for who in (agent, other):
        ep, t = buffer.sample_transitions(k, rng)
        with torch.no_grad():
            o = who.tensor(who.obs_norm.normalize(buffer.obs[ep, t]))
            psi_U = who.critic.psi(o, who.tensor(buffer.actions[ep, t])).cpu().numpy()
        if who is other:  # rows of other lengths than the unit heads' (psi_U is what the score uses, as given)
            psi_U = psi_U * rng.uniform(0.5, 2.0, size=(k, 1))
        for n_g, kg in ((40, k_g), (12, 3), (8, 8)):
            cases.append((who, ep, t, psi_U, buffer.sample_achieved_goals(n_g, rng), kg))
    for who, ep, t, psi, candidates, kg in cases:
        want, want_chosen = eq6_goals(who, buffer, ep, t, psi, candidates, kg)
        with _without("esm_lite.goals.eq6_scores", "esm_lite.goals.successor_matching", "esm_lite.exercises.eq6_goals",
                      "esm_lite.exercises.phi_pairs", "esm_lite.matching.goal_scores",
                      "esm_lite.matching.select_goals"):
            out = solution(who, buffer, ep.copy(), t.copy(), psi.copy(), candidates.copy(), kg)
        assert isinstance(out, tuple) and len(out) == 2, "return two arrays: the scores and the indices of the chosen goals"
        scores, chosen = out
        scores = np.asarray(scores)
        reads = who.settings.phi_state
        if scores.shape == want.shape and reads in flip:
            wrong_state = matching.goal_scores(psi, phi_pairs(_reading(who, flip[reads]), buffer, ep, t, candidates))
            assert not np.allclose(scores, wrong_state, atol=1e-4) or np.allclose(wrong_state, want, atol=1e-4), \
                (f"your scores are those of phi at the other state: this agent's phi_state is {reads!r}, so phi reads "
                 f"{'s_i, buffer.obs[ep, t]' if reads == 'current' else 'the next state, buffer.obs[ep, t + 1]'}")
        _same(scores, want, f"Eq. (6) scores of {len(candidates)} candidates (k = {len(psi)}, phi_state {reads!r}). "
                            "Hint: which state does phi read for U's i-th transition (agent.settings.phi_state)? "
                            "Q(s_i, g_j, a_i) is psi_i . phi(s_i, g_j): does Eq. (6) add up, average or take the best "
                            "of U's values?", atol=1e-4)
        assert np.array_equal(np.asarray(chosen), want_chosen), \
            f"goals {np.asarray(chosen).tolist()}, expected {want_chosen.tolist()}: the k_g HIGHEST scores, best first"


def _reading(agent, phi_state: str):
    """A shallow copy of ``agent`` whose settings name ``phi_state`` (the same networks)."""
    import copy
    import dataclasses

    twin = copy.copy(agent)
    twin.settings = dataclasses.replace(agent.settings, phi_state=phi_state)
    return twin


PHI_GOAL_HINTS = {
    "a": "psi(s_i, a_i) still multiplies phi(g) in every term: change the psi rows of U and the scores change",
    "c": "write your exercise-1 score with phi(s_i, g) = phi(g): does it keep the best member of U, or combine them all?",
    "d": "with phi(g), phi reads no state: what is left of member i in its term, and can the terms be regrouped?",
}
"""What notebook 03's exercise 2 says back to each wrong choice."""


def phi_goal_choice() -> str:
    """Notebook 03's exercise 2, the answer: with phi(g) Eq. (6)'s score is
    sum_i psi_i^T phi(g) = (sum_i psi_i)^T phi(g), so U enters only through the sum of its
    psi rows (choice b): two sets U with the same sum give the same goals."""
    return "b"


@falls_back_to(phi_goal_choice)
def check_phi_goal_choice(choose) -> None:
    """``choose()`` returns a letter, the choice of notebook 03's exercise 2 ("what decides the
    top k_g goals when phi ignores the state?"), and a one-line reason, ``("b", "because ...")``;
    the reason is not graded, only asked for; "B", "(b)" and " b " count as "b"."""
    assert choose is not phi_goal_choice, ("you passed exercises.phi_goal_choice, the package's own answer, which the "
                                           "check switches off while it runs yours: return your letter")
    with _without("esm_lite.exercises.phi_goal_choice"):
        answer = choose()
    assert isinstance(answer, tuple) and len(answer) == 2, \
        f"return your letter and a one-line reason, e.g. (\"a\", \"because ...\"): got {answer!r}"
    answer, why = answer
    assert isinstance(why, str) and why.strip(), "write your one-line reason first (it is not graded)"
    letter = str(answer).strip().strip("()").strip().lower()
    assert letter in ("a", "b", "c", "d"), f"return one of the letters 'a', 'b', 'c', 'd', got {answer!r}"
    assert letter == phi_goal_choice(), f"({letter}) is not it. Hint: {PHI_GOAL_HINTS[letter]}"


def omega_pick(agent, start_obs, candidates, log_density, cutoff: float):
    """Notebook 03's exercise 3 (optional), the package's way: Q(s_0, g, pi(s_0, g)) of every candidate
    from the start state (``DDPG.q_value``) and OMEGA's pick among them
    (``goals.lowest_density_achievable``)."""
    q = agent.q_value(np.repeat(np.asarray(start_obs)[None], len(candidates), axis=0), candidates)
    return q, goals.lowest_density_achievable(log_density, q, cutoff)


@falls_back_to(omega_pick)
def check_omega_pick(solution, agent, buffer, seed: int = 3) -> None:
    """``solution(agent, start_obs, candidates, log_density, cutoff)`` returns the candidates' Q
    from the start state under the agent's own policy, (n_g,), and OMEGA's pick: the lowest-density
    candidate whose Q clears the cutoff, else the highest-Q one; on start states and achieved goals
    of ``buffer``, with cutoffs that keep some, none, or one candidate exactly at the cutoff."""
    rng = np.random.default_rng(seed)
    for case in range(5):
        start_obs = buffer.obs[int(rng.integers(len(buffer))), 0]
        candidates = buffer.sample_achieved_goals(30, rng)
        log_density = rng.normal(size=30)
        q = agent.q_value(np.repeat(start_obs[None], 30, axis=0), candidates)
        if case == 3:  # the rarest candidate sits exactly at the cutoff: q >= cutoff keeps it
            cutoff = float(np.sort(q)[-3])
            log_density[np.argsort(q)[-3]] = log_density.min() - 1.0
        else:
            cutoff = float(np.quantile(q, (0.3, 0.6, 0.9, None, 0.0)[case])) if case != 4 else float(q.max()) + 1.0
        want_q, want = omega_pick(agent, start_obs, candidates, log_density, cutoff)
        with torch.no_grad(), _without("esm_lite.agent.DDPG.q_value", "esm_lite.goals.lowest_density_achievable",
                                       "esm_lite.goals.OMEGASelector.inspect", "esm_lite.exercises.omega_pick"):
            yours_q, yours = solution(agent, start_obs.copy(), candidates.copy(), log_density.copy(), cutoff)
        _same(torch.as_tensor(yours_q).detach().cpu().numpy(), want_q,
              "Q of the candidates from the start state: the online critic at (s_0, g, pi(s_0, g)), the actor's "
              "action, both networks on normalised inputs", atol=1e-5)
        assert int(yours) == int(want), (f"at cutoff {cutoff:.4f} you picked {int(yours)}, expected {int(want)}: the "
                                         "LOWEST density among the candidates with Q >= cutoff; when none clears it, "
                                         "the highest Q")


# ----- notebook 04 ----------------------------------------------------------------

def her_relabel(ag, length, ep, t, rng, threshold: float):
    """Notebook 04's exercise 1, the package's way: HER ``future`` goals of the transitions
    (ep, t) (``EpisodeBuffer.future_steps``: ag[ep, j], j uniform in t+1 .. length) and their 0/1
    rewards on the next achieved goal, 1[|ag[ep, t+1] - goal| <= threshold]."""
    ag, length = np.asarray(ag), np.asarray(length)
    b = replay.EpisodeBuffer(len(ag), ag.shape[1] - 1, 1, ag.shape[-1], 1)
    b.length[:] = length
    j = b.future_steps(np.asarray(ep), np.asarray(t), rng)
    goal = ag[ep, j]
    reward = (np.linalg.norm(ag[ep, np.asarray(t) + 1] - goal, axis=-1) <= threshold).astype(np.float32)
    return goal, reward


@falls_back_to(her_relabel)
def check_her_relabel(relabel, draws: int = 3000) -> None:
    """``relabel(ag, length, ep, t, rng, threshold)`` returns HER's future goals (B, d) and their
    rewards (B,): each goal the achieved goal of a step uniform in t+1 .. length of the same
    episode, rewarded 1 when the next achieved goal lies within the threshold of it."""
    E, T, step = 4, 8, 0.0625  # achieved goals (episode, step * 0.0625, 0): each goal names its step exactly
    ag = np.zeros((E, T + 1, 3))
    ag[:, :, 0] = np.arange(E)[:, None]
    ag[:, :, 1] = np.arange(T + 1)[None] * step
    length = np.array([8, 5, 1, 8])
    ep, t = np.array([0, 0, 1, 2, 3, 3, 0]), np.array([0, 5, 2, 0, 7, 3, 7])
    rng = np.random.default_rng(7)
    steps, rewards = [], []
    with _without("esm_lite.buffer.EpisodeBuffer.future_steps", "esm_lite.buffer.EpisodeBuffer.sample",
                  "esm_lite.exercises.her_relabel"):
        for _ in range(draws):
            try:
                out = relabel(ag.copy(), length.copy(), ep.copy(), t.copy(), rng, step)
            except ValueError as err:  # rng.integers(low, high) with low >= high: an empty range of steps
                if "low >= high" not in str(err):
                    raise
                raise AssertionError(
                    f"rng.integers(low, high) found an empty range ({err}): high is one past the last step it may "
                    "draw. For the episode's last transition, which achieved goals come after step t, and is the "
                    "one after the episode's last action among them?") from err
            assert isinstance(out, tuple) and len(out) == 2, "return two arrays: the relabelled goals and their rewards"
            goal, reward = np.asarray(out[0], dtype=float), np.asarray(out[1], dtype=float)
            assert goal.shape == (len(ep), 3) and reward.shape == (len(ep),), \
                f"one goal (goal_dim = 3) and one reward per transition: shapes {goal.shape}, {reward.shape}"
            assert np.array_equal(goal[:, 0], ep), "a relabelled goal is an achieved goal of the transition's OWN episode"
            steps.append(np.rint(goal[:, 1] / step).astype(int))
            rewards.append(reward)
    j, r = np.stack(steps), np.stack(rewards)
    assert ((j >= t + 1) & (j <= length[ep])).all(), \
        ("some goals come from steps that are not 'later': which achieved goals come after step t, and is the last "
         "one, after the episode's last action, among them?")
    want = (np.abs(j - (t + 1)) * step <= step).astype(float)  # the next achieved goal is ag[t + 1]
    assert np.array_equal(r, want), ("rewards differ: the reward judges the state the action led to: which achieved "
                                     "goal is that? And does a goal exactly at the threshold count as achieved?")
    for b in range(len(ep)):
        counts = np.bincount(j[:, b] - t[b] - 1, minlength=length[ep[b]] - t[b])
        expected = draws / len(counts)
        assert counts.min() > 0.8 * expected and counts.max() < 1.2 * expected, \
            f"transition t={t[b]} of an episode of length {length[ep[b]]}: its future steps are not drawn uniformly"


def moved_probabilities(length, moved, moved_weight: float) -> np.ndarray:
    """Notebook 04's exercise 2, the package's way: the probability that a minibatch transition
    comes from each episode when the episodes that moved the block weigh ``moved_weight``
    (``EpisodeBuffer.sample_transitions`` with the episode weights of ``EpisodeBuffer.sample``)."""
    mass = _episode_mass(length, moved, moved_weight)
    return mass / mass.sum()


def _episode_mass(length, moved, moved_weight: float) -> np.ndarray:
    """Each episode's transitions times their weight, as ``EpisodeBuffer.sample`` weighs them."""
    return np.asarray(length, dtype=float) * np.where(np.asarray(moved, bool), moved_weight, 1.0)


@falls_back_to(moved_probabilities)
def check_moved_probabilities(probabilities) -> None:
    """``probabilities(length, moved, moved_weight)`` (E,), (E,), float -> (E,): the chance that a
    minibatch transition comes from each episode, every transition of a moved episode weighing
    ``moved_weight`` and every other transition 1."""
    cases = [(np.array([50, 50, 50, 50]), np.array([True, False, False, False]), 10.0),
             (np.array([50, 3, 20, 50, 1]), np.array([False, True, False, True, False]), 4.0),
             (np.array([7, 30, 2]), np.array([False, False, False]), 10.0),
             (np.array([7, 30, 2]), np.array([True, True, False]), 1.0),
             (np.array([10, 40, 5, 25]), np.array([True, False, True, False]), 0.5)]
    for length, moved, w in cases:
        want = moved_probabilities(length, moved, w)
        with _without("esm_lite.buffer.EpisodeBuffer.sample_transitions", "esm_lite.exercises._episode_mass"):
            yours = np.asarray(probabilities(length.copy(), moved.copy(), w), dtype=float)
        assert yours.shape == want.shape, f"one probability per episode: shape {yours.shape}, expected {want.shape}"
        assert np.isclose(yours.sum(), 1.0), f"the probabilities sum to {yours.sum():.3f}, not 1"
        _same(yours, want, f"lengths {length.tolist()}, moved {moved.astype(int).tolist()}, moved_weight {w}: a minibatch "
                           "draws TRANSITIONS, so a long episode is drawn more often than a short one, and each transition "
                           "of a moved episode weighs moved_weight")


MOVED_WEIGHTS = (10, 30)
"""The default ``moved_weight`` settings of ``moved_shares`` (w = 1 is plain HER)."""


def moved_shares(ag, length, moved, threshold: float, draws: int = 20_000, seed: int = 0,
                 weights=MOVED_WEIGHTS) -> dict:
    """{w: share} for w in ``weights``: of the minibatch transitions that HER's ``future``
    relabelling rewards, the share whose goal lies farther than ``threshold`` from where the block
    started, when the episodes that moved it weigh ``w`` (``moved_probabilities``, ``her_relabel``)."""
    ag, length, moved = np.asarray(ag), np.asarray(length), np.asarray(moved, bool)
    E = len(length)
    out = {}
    for w in weights:
        rng = np.random.default_rng(seed)
        ep = rng.choice(E, size=draws, p=moved_probabilities(length, moved, w))
        t = np.floor(rng.random(draws) * length[ep]).astype(np.int64)
        goal, reward = her_relabel(ag, length, ep, t, rng, threshold)
        away = np.linalg.norm(goal - ag[ep, 0], axis=-1) > threshold
        out[w] = float(away[reward == 1].mean()) if (reward == 1).any() else 0.0
    return out


def moved_share(rewarded, away, in_moved, w: float) -> float:
    """Notebook 04's exercise 2, the package's way: from draws made at ``moved_weight`` 1 (three
    boolean arrays, one entry per drawn transition), the share of the rewarded ones whose goal lies
    away from the block's start when every transition of a moved episode is drawn ``w`` times as
    often: each draw of a moved episode stands for w draws, every other for one (importance weights)."""
    rewarded, away, in_moved = (np.asarray(x, bool) for x in (rewarded, away, in_moved))
    weight = _draw_weights(in_moved, w)
    total = (weight * rewarded).sum()
    return float((weight * (rewarded & away)).sum() / total) if total > 0 else 0.0


def _draw_weights(in_moved, w: float) -> np.ndarray:
    """How many draws at ``moved_weight`` w each draw at w = 1 stands for: w from a moved episode, else 1."""
    return np.where(np.asarray(in_moved, bool), float(w), 1.0)


def _made_up_draws(B: int, moved_share_of_draws: float, away_given_moved: float, reward_rate: float, seed: int):
    """Draws at w = 1 as section 3 of notebook 04 keeps them: a goal away from the block's start only
    in an episode that moved it (``goal_moved``), rewards at the start in every episode."""
    rng = np.random.default_rng(seed)
    in_moved = rng.random(B) < moved_share_of_draws
    away = in_moved & (rng.random(B) < away_given_moved)
    rewarded = np.where(away, rng.random(B) < 0.3, rng.random(B) < reward_rate)
    return dict(rewarded=rewarded, away=away, in_moved=in_moved)


@falls_back_to(moved_share)
def check_moved_share(solution) -> None:
    """``solution(rewarded, away, in_moved, w)`` returns the share, at ``moved_weight`` w, of the
    rewarded relabelled transitions whose goal lies away from the block's start, derived from w = 1
    draws; checked on made-up draws (moved episodes common or rare, with many or few goals away),
    each weight exactly."""
    cases = [(_made_up_draws(2000, 0.1, 0.3, 0.9, seed=0), (1, 3, 10, 30)),
             (_made_up_draws(500, 0.4, 0.6, 0.5, seed=1), (2, 10)),
             (_made_up_draws(800, 0.05, 0.9, 0.95, seed=2), (10, 0.5))]
    for draws, weights in cases:
        for w in weights:
            want = moved_share(**draws, w=w)
            with _without("esm_lite.exercises._draw_weights", "esm_lite.exercises.moved_shares"):
                yours = solution(*(draws[key].copy() for key in ("rewarded", "away", "in_moved")), w)
            one_number = isinstance(yours, (int, float, np.number)) or (isinstance(yours, np.ndarray) and yours.ndim == 0)
            assert one_number, f"return one number, the share at moved_weight {w}: got {yours!r}"
            assert 0.0 <= float(yours) <= 1.0, f"moved_weight {w}: {float(yours)!r} is not a share between 0 and 1 " \
                                               "(write 30 % as 0.3)"
            assert abs(float(yours) - want) <= 1e-6, (
                f"moved_weight {w}, on made-up draws ({draws['in_moved'].mean():.0%} of them from moved episodes): "
                f"{float(yours):.4f}, expected {want:.4f}. Hint: the weight changes how often each transition is "
                "drawn, not its goal or its reward: how many draws does one draw from a moved episode now stand "
                "for?")
