"""Every exercise check passes for the notebook's written-out solution (taken from the source
notebook's ``exercise`` cell) and fails for plausible wrong answers."""
import re
from unittest.mock import MagicMock

import nbformat
import numpy as np
import pytest
import torch

from esm_lite import editions, exercises, goals
from esm_lite.buffer import EpisodeBuffer
from esm_lite.config import TrainConfig
from esm_lite.tasks import get_task
from esm_lite.train import make_agent


def solution(notebook: str, name: str):
    """The function ``name`` as the source notebook's exercise cell writes it out."""
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    cells = [c for c in nbformat.read(path, as_version=4).cells if "exercise" in editions.tags(c)]
    cell = next(c for c in cells if f"def {name}(" in c.source)
    namespace = {"np": np, "torch": torch}
    exec(cell.source, namespace)
    return namespace[name]


def stub(notebook: str, name: str):
    """The same function as the student edition has it."""
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    cell = next(c for c in editions.student(nbformat.read(path, as_version=4)).cells if f"def {name}(" in c.source)
    namespace = {"np": np, "torch": torch}
    exec(cell.source, namespace)
    return namespace[name]


def fails(check, wrong, *args):
    with pytest.raises(AssertionError):
        check(wrong, *args)


# ----- notebook 01 -----------------------------------------------------------------

def test_td_sr_update_check():
    exercises.check_td_sr_update(solution("01", "my_td_sr_update"))

    def no_discount(M, s, s_next, gamma, alpha):
        target = M[s_next].copy()
        target[s] += 1.0
        M[s] += alpha * (target - M[s])

    def sign_error(M, s, s_next, gamma, alpha):
        target = gamma * M[s_next]
        target[s] += 1.0
        M[s] -= alpha * (target - M[s])

    def onehot_of_next_state(M, s, s_next, gamma, alpha):
        target = gamma * M[s_next]
        target[s_next] += 1.0
        M[s] += alpha * (target - M[s])

    def not_in_place(M, s, s_next, gamma, alpha):
        M = M.copy()
        exercises.tabular.td_sr_update(M, s, s_next, gamma, alpha)
        return M

    for wrong in (no_discount, sign_error, onehot_of_next_state, not_in_place):
        fails(exercises.check_td_sr_update, wrong)


def test_select_diverse_check():
    exercises.check_select_diverse(solution("01", "my_select_diverse"))

    def nearest_first(F, k, first):  # Dijkstra's / Prim's rule: add the nearest row
        chosen, closest = [first], np.array(F[first], float)
        closest[first] = -np.inf
        for _ in range(k - 1):
            nxt = int(np.argmax(closest))
            chosen.append(nxt)
            closest = np.maximum(closest, F[nxt])
            closest[chosen] = -np.inf
        return np.array(chosen)

    def mean_not_max(F, k, first):
        chosen = [first]
        for _ in range(k - 1):
            score = F[:, chosen].mean(axis=1)
            score[chosen] = np.inf
            chosen.append(int(np.argmin(score)))
        return np.array(chosen)

    def one_too_few(F, k, first):
        return solution("01", "my_select_diverse")(F, k - 1, first)

    def min_not_max(F, k, first):  # each row's SMALLEST similarity to U, not its largest
        chosen, closest = [first], np.array(F[first], float)
        closest[first] = np.inf
        for _ in range(k - 1):
            nxt = int(np.argmin(closest))
            chosen.append(nxt)
            closest = np.minimum(closest, F[nxt])
            closest[chosen] = np.inf
        return np.array(chosen)

    def ignores_first(F, k, first):
        return solution("01", "my_select_diverse")(F, k, 0)

    for wrong in (nearest_first, mean_not_max, one_too_few, min_not_max, ignores_first):
        fails(exercises.check_select_diverse, wrong)
    with pytest.raises(AssertionError) as hint:  # the hint shows the data where the orders part, not the rule
        exercises.check_select_diverse(mean_not_max)
    assert "similarities" in str(hint.value) and not re.search(r"largest|smallest|max|min", str(hint.value), re.I)


def first_reach_variant(indicator=True, discount=True, own_diagonal=False, raw_m=False, mean=False):
    def score(M_sa, M, s_U, a_U, candidates, gamma):
        M_UG = M_sa[s_U, a_U][:, candidates]
        if raw_m:
            return M_UG.sum(axis=0)
        at_goal = (s_U[:, None] == candidates[None, :]) if indicator else 0.0
        diagonal = M[s_U, s_U][:, None] if own_diagonal else M[candidates, candidates][None, :]
        Q_UG = (M_UG - at_goal) / ((gamma if discount else 1.0) * diagonal)
        return Q_UG.mean(axis=0) if mean else Q_UG.sum(axis=0)
    return score


def test_first_reach_scores_check(capsys):
    exercises.check_first_reach_scores(solution("01", "my_first_reach_scores"))
    assert capsys.readouterr().out.strip() == exercises.FIRST_REACH_IDENTITY  # right scores get the identity
    exercises.check_first_reach_scores(first_reach_variant())  # the variant machinery itself is right
    for wrong in (dict(indicator=False), dict(discount=False), dict(own_diagonal=True), dict(raw_m=True), dict(mean=True)):
        fails(exercises.check_first_reach_scores, first_reach_variant(**wrong))


# ----- notebook 02 -----------------------------------------------------------------

def bootstrap_variant(online=False, no_alive=False, no_clip=False, swap_states=False, online_actor=False):
    def target(agent, batch, phi_state):
        key = "next_obs" if (phi_state == "current") != swap_states else "next2_obs"
        with torch.no_grad():
            o2, g = agent.inputs(batch["next_obs"], batch["goal"])
            x = agent.tensor(agent.obs_norm.normalize(batch[key]))
            actor, critic = (agent.actor, agent.critic) if online else (agent.actor_target, agent.critic_target)
            actor = agent.actor if online_actor else actor
            q = (critic.psi(o2, actor(o2, g)) * critic.phi(x, g)).sum(-1)
            r = agent.tensor(batch["reward"])
            y = r + agent.settings.gamma * (1.0 if no_alive else 1.0 - r) * q
            return y if no_clip else y.clamp(0.0, 1.0)
    return target


def test_bootstrap_target_check():
    exercises.check_bootstrap_target(solution("02", "my_bootstrap_target"))
    exercises.check_bootstrap_target(bootstrap_variant())  # the variant machinery itself is right
    for wrong in (dict(online=True), dict(no_alive=True), dict(no_clip=True), dict(swap_states=True),
                  dict(online_actor=True)):
        fails(exercises.check_bootstrap_target, bootstrap_variant(**wrong))


def head_gradients_variant(sign=-2.0, mean=True, swapped=False, residual=True, transposed=False):
    """The TD gradients of both heads, (dL/dpsi, dL/dphi), with one mistake at a time."""
    def gradients(psi, phi, y):
        r = (y - (psi * phi).sum(axis=-1)) if residual else np.ones(len(y))
        factor = sign * r[:, None] / (len(y) if mean else 1.0)
        g_psi, g_phi = (factor * psi, factor * phi) if swapped else (factor * phi, factor * psi)
        return (g_phi, g_psi) if transposed else (g_psi, g_phi)
    return gradients


def test_td_head_gradients_check():
    exercises.check_td_head_gradients(solution("02", "my_td_head_gradients"))
    exercises.check_td_head_gradients(head_gradients_variant())  # the variant machinery itself is right
    for wrong in (dict(sign=2.0), dict(sign=-1.0), dict(mean=False), dict(swapped=True), dict(residual=False),
                  dict(transposed=True)):
        fails(exercises.check_td_head_gradients, head_gradients_variant(**wrong))
    fails(exercises.check_td_head_gradients, lambda psi, phi, y: head_gradients_variant()(psi, phi, y)[0])  # one array
    fails(exercises.check_td_head_gradients,  # the batch summed: one (d,) gradient per head
          lambda psi, phi, y: tuple(g.sum(axis=0) for g in head_gradients_variant()(psi, phi, y)))


def test_the_free_scale_is_what_the_gradients_show():
    rng = np.random.default_rng(0)
    psi, phi, y = rng.normal(size=(20, 4)), rng.normal(size=(20, 4)), (rng.random(20) < 0.5).astype(float)
    g_psi, g_phi = exercises.td_head_gradients(psi, phi, y)
    g_psi_c, g_phi_c = exercises.td_head_gradients(10 * psi, phi / 10, y)
    assert np.allclose(g_psi_c, g_psi / 10) and np.allclose(g_phi_c, 10 * g_phi)
    assert abs((g_psi * psi).sum() - (g_phi * phi).sum()) < 1e-12  # no component along the rescaling (psi, -phi)


def test_raw_heads_prediction_is_printed_not_graded(capsys):
    truth = exercises.raw_heads_outcome()
    assert truth == {"Q leaves [0, 1]": True, "critic loss falls below 0.01": False, "test success reaches 0.9": False}
    exercises.compare_prediction({"Q leaves [0, 1]": False, "critic loss falls below 0.01": None}, truth)
    out = capsys.readouterr().out
    assert "not as predicted" in out and "not recorded" in out and out.count("\n") == 3
    assert "| you: False" in out and "| stored runs: True" in out  # the prediction and the outcome apart


def test_next_target_choice_check(capsys):
    exercises.check_next_target_choice(solution("02", "my_next_target_choice"))
    assert capsys.readouterr().out.strip() == exercises.NEXT_TARGET_WHY  # the right letter gets the reason
    for same in ("B", "(b)", " b "):
        exercises.check_next_target_choice(lambda: same)
    assert exercises.check_next_target_choice.fallback is exercises._next_target_choice
    with pytest.raises(AssertionError, match="switches off"):  # the package's own answer is not the student's
        exercises.check_next_target_choice(exercises._next_target_choice)
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_next_target_choice(lambda: exercises._next_target_choice())
    hints = set()
    for letter in ("a", "c", "d"):  # each wrong choice gets its own hint, which does not name the answer
        hint = exercises.NEXT_TARGET_HINTS[letter]
        assert "(b)" not in hint and "behaviour" not in hint
        hints.add(hint)
        with pytest.raises(AssertionError, match=re.escape(hint[:30])):
            exercises.check_next_target_choice(lambda: letter)
    assert len(hints) == 3
    for wrong in (lambda: "e", lambda: "bc", lambda: 2, lambda: None):
        fails(exercises.check_next_target_choice, wrong)


FALLBACKS_01_02 = {"check_td_sr_update": "td_sr_update", "check_select_diverse": "select_diverse",
                   "check_first_reach_scores": "first_reach_scores", "check_bootstrap_target": "bootstrap_target",
                   "check_td_head_gradients": "td_head_gradients", "check_next_target_choice": "_next_target_choice"}


def test_a_stub_gets_the_checks_fallback_and_no_check_cell_of_01_02_names_it():
    def stub_fn(*args):
        raise NotImplementedError("stub")
    for name in FALLBACKS_01_02:
        check = getattr(exercises, name)
        assert exercises.attempt("Exercise", check, stub_fn) is check.fallback
    solvers = set(FALLBACKS_01_02.values()) | {"block_step", "td_target", "first_reach_q", "first_reach_from_sr", "update"}
    for notebook in ("01", "02"):
        path = next(p for p in editions.sources() if p.name.startswith(notebook))
        checks = [c.source for c in editions.student(nbformat.read(path, as_version=4)).cells if "check" in editions.tags(c)]
        assert len(checks) >= 2, f"{path.name}: at least two checked exercises"
        for source in checks:
            assert any(f"exercises.{n}," in source for n in FALLBACKS_01_02), source
            named = solvers & set(re.findall(r"\w+", source))
            assert not named, f"{path.name}: the check cell {source!r} names {named}"


# ----- notebook 03 -----------------------------------------------------------------

@pytest.fixture(scope="module")
def maze_agent_and_buffer():
    config = TrainConfig.for_task("point-smaze", critic="successor", goals="esm", hidden=16, layers=1, successor_dim=8)
    env = get_task("point-smaze").make_env()
    agent = make_agent(config, env)
    space, T, rng = env.observation_space, 20, np.random.default_rng(0)
    obs_dim = space["observation"].shape[0]
    buffer = EpisodeBuffer(6, T, obs_dim, 2, agent.act_dim)
    for _ in range(6):
        obs = rng.normal(size=(T + 1, obs_dim)).astype(np.float32)
        buffer.store_episode(obs, obs[:, :2], rng.uniform(-1, 1, (T, agent.act_dim)), obs[-1, :2], obs[-1, :2], False)
    agent.obs_norm.update(buffer.obs[:6].reshape(-1, obs_dim))
    agent.goal_norm.update(rng.normal(size=(100, 2)) * 3)
    env.close()
    return agent, buffer


def test_eq6_goals_check(maze_agent_and_buffer):
    agent, buffer = maze_agent_and_buffer
    exercises.check_eq6_goals(solution("03", "my_eq6_goals"), agent, buffer)
    next_reader = exercises._reading(agent, "next")
    exercises.check_eq6_goals(solution("03", "my_eq6_goals"), next_reader, buffer)
    with pytest.raises(AssertionError, match="switches off"):  # handing back the package's answer is no answer
        exercises.check_eq6_goals(exercises.eq6_goals, agent, buffer)
    with pytest.raises(AssertionError, match="switches off"):  # so is the package's phi_pairs
        exercises.check_eq6_goals(lambda a, b, ep, t, psi, c, kg: exercises.phi_pairs(a, b, ep, t, c), agent, buffer)
    assert exercises.check_eq6_goals.fallback is exercises.eq6_goals

    def heads(agent, buffer, ep, t, candidates, state="agent", normalise=True):
        reads = agent.settings.phi_state if state == "agent" else state
        obs = buffer.obs[ep, t + 1] if reads == "next" else buffer.obs[ep, t]
        k, n_g = len(ep), len(candidates)
        obs, goal = np.repeat(obs, n_g, axis=0), np.tile(candidates, (k, 1))
        with torch.no_grad():
            o, g = agent.inputs(obs, goal) if normalise else (agent.tensor(obs), agent.tensor(goal))
            return agent.critic.phi(o, g).cpu().numpy().reshape(k, n_g, -1)

    def scored(rule, **how):
        def eq6(agent, buffer, ep, t, psi_U, candidates, k_g):
            scores = rule(np.asarray(psi_U), heads(agent, buffer, ep, t, candidates, **how))
            return scores, np.argsort(-scores, kind="stable")[:k_g]
        return eq6

    def summed(psi, phi):
        return np.einsum("id,ijd->j", psi, phi)

    def lowest_first(agent, buffer, ep, t, psi_U, candidates, k_g):
        scores = summed(psi_U, heads(agent, buffer, ep, t, candidates))
        return scores, np.argsort(scores, kind="stable")[:k_g]

    def one_short(agent, buffer, ep, t, psi_U, candidates, k_g):
        scores = summed(psi_U, heads(agent, buffer, ep, t, candidates))
        return scores, np.argsort(-scores, kind="stable")[: k_g - 1]

    def scores_only(agent, buffer, ep, t, psi_U, candidates, k_g):
        return summed(psi_U, heads(agent, buffer, ep, t, candidates))

    for reader in (agent, next_reader):
        for wrong in (lowest_first, one_short, scores_only,
                      scored(summed, state="current"),                                     # always s_i
                      scored(summed, state="next"),                                        # always s'_i
                      scored(summed, normalise=False),                                     # raw observations
                      scored(lambda psi, phi: summed(psi, phi) / len(psi)),                # the mean over U
                      scored(lambda psi, phi: np.einsum("id,ijd->ij", psi, phi).max(axis=0)),  # the best member of U
                      scored(lambda psi, phi: phi[0] @ psi.sum(axis=0)),                   # phi of U's first state only
                      scored(lambda psi, phi: np.einsum("id,kjd->j", psi, phi)),           # every psi with every phi
                      scored(lambda psi, phi: summed(psi / np.linalg.norm(psi, axis=1, keepdims=True), phi))):  # as F
            fails(exercises.check_eq6_goals, wrong, reader, buffer)
    with pytest.raises(AssertionError, match="other state"):  # a fixed choice of state is told which state phi reads
        exercises.check_eq6_goals(scored(summed, state="current"), next_reader, buffer)


def test_eq6_goals_is_alg2s_scoring(maze_agent_and_buffer):
    agent, buffer = maze_agent_and_buffer
    esm = goals.successor_matching(buffer, agent, np.random.default_rng(0), 32, 6, 20, 3)
    U = esm["U"]
    phi_UG = exercises.phi_pairs(agent, buffer, esm["ep"][U], esm["t"][U], esm["candidates"])
    assert phi_UG.shape == (6, 20, agent.settings.successor_dim)
    scores, chosen = exercises.eq6_goals(agent, buffer, esm["ep"][U], esm["t"][U], esm["psi"][U], esm["candidates"], 3)
    assert np.allclose(scores, esm["scores"], atol=1e-5) and np.array_equal(chosen, esm["chosen"])


@pytest.fixture(scope="module")
def uvfa_maze_agent(maze_agent_and_buffer):
    _, buffer = maze_agent_and_buffer
    config = TrainConfig.for_task("point-smaze", critic="uvfa", goals="omega", hidden=16, layers=1)
    env = get_task("point-smaze").make_env()
    agent = make_agent(config, env)
    env.close()
    agent.obs_norm.update(buffer.obs[: len(buffer)].reshape(-1, buffer.obs.shape[-1]))
    agent.goal_norm.update(np.random.default_rng(1).normal(size=(100, 2)) * 3)
    with torch.no_grad():  # the target nets moved away from the online ones (so that using one for the other shows)
        generator = torch.Generator().manual_seed(4)
        for net in (agent.critic_target, agent.actor_target):
            for p in net.parameters():
                p.add_(0.3 * torch.randn(p.shape, generator=generator))
    return agent


def omega_variant(action="actor", normalised=True, target=False, rule="lowest"):
    def pick(agent, start_obs, candidates, log_density, cutoff):
        obs = np.repeat(start_obs[None], len(candidates), axis=0)
        with torch.no_grad():
            o, g = agent.inputs(obs, candidates) if normalised else (agent.tensor(obs), agent.tensor(candidates))
            actor, critic = (agent.actor_target, agent.critic_target) if target else (agent.actor, agent.critic)
            a = actor(o, g) if action == "actor" else torch.zeros(len(candidates), agent.act_dim)
            q = critic(o, g, a, o).numpy()
        viable = q > cutoff if rule == "strict" else q >= cutoff
        if rule == "ignores cutoff":
            return q, int(np.argmin(log_density))
        if not viable.any():
            return q, int(np.argmin(log_density)) if rule == "wrong fallback" else int(np.argmax(q))
        masked = np.where(viable, log_density, -np.inf if rule == "highest" else np.inf)
        return q, int(np.argmax(masked) if rule == "highest" else np.argmin(masked))
    return pick


def test_omega_pick_check(maze_agent_and_buffer, uvfa_maze_agent):
    successor_agent, buffer = maze_agent_and_buffer
    for agent in (uvfa_maze_agent, successor_agent):
        exercises.check_omega_pick(solution("03", "my_omega_pick"), agent, buffer)
        exercises.check_omega_pick(omega_variant(), agent, buffer)
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_omega_pick(exercises.omega_pick, uvfa_maze_agent, buffer)
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_omega_pick(lambda agent, s0, c, ld, cut: (omega_variant()(agent, s0, c, ld, cut)[0],
                                                                  goals.lowest_density_achievable(ld, omega_variant()(
                                                                      agent, s0, c, ld, cut)[0], cut)),
                                   uvfa_maze_agent, buffer)
    for wrong in (omega_variant(action="zero"), omega_variant(normalised=False), omega_variant(target=True),
                  omega_variant(rule="strict"), omega_variant(rule="highest"), omega_variant(rule="ignores cutoff"),
                  omega_variant(rule="wrong fallback")):
        fails(exercises.check_omega_pick, wrong, uvfa_maze_agent, buffer)


@pytest.mark.parametrize("check, reference", [
    (exercises.check_td_sr_update, lambda *a: exercises.tabular.td_sr_update(*a)),
    (exercises.check_select_diverse, lambda F, k, first: exercises.matching.select_diverse(F, k, first=first)),
    (exercises.check_first_reach_scores, lambda *a: exercises.tabular.first_reach_scores(*a)),
    (exercises.check_bootstrap_target, lambda agent, batch, phi_state: agent.td_target(batch)),
    (exercises.check_td_head_gradients, lambda psi, phi, y: exercises.td_head_gradients(psi, phi, y)),
], ids=["td", "select", "first-reach", "target", "head-gradients"])
def test_a_stub_that_calls_the_package_is_refused(check, reference):
    with pytest.raises(AssertionError, match="switches off"):
        check(reference)


def test_select_diverse_check_catches_members_picked_again():
    def never_excludes(F, k, first):
        chosen, closest = [first], np.array(F[first], float)
        for _ in range(k - 1):
            nxt = int(np.argmin(closest))
            chosen.append(nxt)
            closest = np.maximum(closest, F[nxt])
        return np.array(chosen)
    fails(exercises.check_select_diverse, never_excludes)


# ----- notebook 04 -----------------------------------------------------------------

def relabel_variant(low=1, high=0, reward_at=1, strict=False, other_episode=False):
    """HER future relabelling with a mistake: steps from t + low to length + high, rewards on
    ag[t + reward_at], < for <=, or a goal from another episode."""
    def relabel(ag, length, ep, t, rng, threshold):
        lo, hi = t + low, length[ep] + high
        j = lo + np.floor(rng.random(len(t)) * (hi - lo + 1)).astype(int)
        goal_ep = (ep + 1) % len(ag) if other_episode else ep
        goal = ag[goal_ep, j]
        d = np.linalg.norm(ag[ep, t + reward_at] - goal, axis=-1)
        return goal, (d < threshold if strict else d <= threshold).astype(np.float32)
    return relabel


def test_her_relabel_check():
    exercises.check_her_relabel(solution("04", "my_her_relabel"))
    exercises.check_her_relabel(relabel_variant())
    assert exercises.check_her_relabel.fallback is exercises.her_relabel
    for wrong in (relabel_variant(low=0), relabel_variant(high=-1), relabel_variant(reward_at=0),
                  relabel_variant(strict=True), relabel_variant(other_episode=True),
                  lambda ag, length, ep, t, rng, thr: (ag[ep, length[ep]], np.ones(len(ep))),  # "final", not "future"
                  lambda ag, length, ep, t, rng, thr: relabel_variant()(ag, length, ep, t, rng, thr)[0],
                  exercises.her_relabel):                                   # the package's own answer, handed back
        fails(exercises.check_her_relabel, wrong)


def test_her_relabel_check_turns_an_empty_range_into_a_hint():
    def high_is_length(ag, length, ep, t, rng, threshold):  # high = L: no step for the episode's last transition
        L = length[ep]
        goal = ag[ep, rng.integers(t + 1, L)]
        return goal, (np.linalg.norm(ag[ep, t + 1] - goal, axis=-1) <= threshold).astype(np.float32)
    with pytest.raises(AssertionError, match="empty range"):
        exercises.check_her_relabel(high_is_length)


def test_moved_probabilities_check():
    exercises.check_moved_probabilities(lambda length, moved, w: (m := np.asarray(length, float) * np.where(moved, w, 1.0)) / m.sum())
    mass = lambda length, moved, w: length * np.where(moved, w, 1.0)  # noqa: E731
    for wrong in (lambda length, moved, w: np.where(moved, w, 1.0) / np.where(moved, w, 1.0).sum(),  # per episode
                  lambda length, moved, w: mass(length, moved, w),                                    # not normalised
                  lambda length, moved, w: (m := length * np.where(moved, 1.0, w)) / m.sum(),         # weights swapped
                  lambda length, moved, w: (m := length * (1.0 + w * moved)) / m.sum(),               # added, not times
                  lambda length, moved, w: (m := length * np.where(moved, w, 0.0)) / max(m.sum(), 1), # moved only
                  exercises.moved_probabilities):
        fails(exercises.check_moved_probabilities, wrong)


def test_moved_share_check():
    exercises.check_moved_share(solution("04", "my_moved_share"))
    assert exercises.check_moved_share.fallback is exercises.moved_share
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_moved_share(exercises.moved_share)

    def share(top, bottom, on_moved=True):
        """A share from weighted sums: ``top`` and ``bottom`` pick the draws counted (r, a, m: rewarded,
        away, in_moved); each draw weighs w where it came from a moved episode (else where not)."""
        def fn(rewarded, away, in_moved, w):
            r, a, m = (np.asarray(x, bool) for x in (rewarded, away, in_moved))
            x = np.where(m == on_moved, w, 1.0)
            return float((x * top(r, a, m)).sum() / (x * bottom(r, a, m)).sum())
        return fn

    right = share(lambda r, a, m: r & a, lambda r, a, m: r)
    for wrong in (lambda *args: 100 * right(*args),                                   # a percentage
                  lambda r, a, m, w: right(r, a, m, 1),                               # the weighting changes nothing
                  lambda r, a, m, w: min(1.0, w * right(r, a, m, 1)),                 # w times the share
                  lambda r, a, m, w: (w * (r & a).sum()) / (w * (r & a).sum() + (r & ~a).sum()),  # w times the odds: as if
                                                                                      # every reward of a moved episode lay away
                  lambda r, a, m, w: float(w * (r & a).sum() / r.sum()),              # only the numerator weighed
                  share(lambda r, a, m: a, lambda r, a, m: np.ones_like(r)),          # every draw, not the rewarded ones
                  share(lambda r, a, m: r & a, lambda r, a, m: r, on_moved=False),    # the other episodes weighed
                  share(lambda r, a, m: r & ~a, lambda r, a, m: r),                   # the share AT the start
                  lambda r, a, m, w: {w: right(r, a, m, w)}):                         # not one number
        fails(exercises.check_moved_share, wrong)


def test_moved_shares_measures_what_moved_share_derives():
    rng = np.random.default_rng(0)  # a push-like buffer: the block sits still except in every 8th episode
    E, T = 40, 50
    ag = np.tile(rng.uniform(1.2, 1.4, (E, 1, 3)), (1, T + 1, 1))
    for e in range(0, E, 8):
        hit = int(rng.integers(5, T - 10))
        ag[e, hit:, 0] += np.linspace(0, 0.2, T + 1 - hit)
    length, moved = np.full(E, T), np.arange(E) % 8 == 0
    measured = exercises.moved_shares(ag, length, moved, 0.05, draws=40_000, weights=(1, 10, 30))
    draw = np.random.default_rng(1)
    ep = draw.choice(E, size=40_000, p=exercises.moved_probabilities(length, moved, 1))
    t = np.floor(draw.random(40_000) * length[ep]).astype(np.int64)
    goal, reward = exercises.her_relabel(ag, length, ep, t, draw, 0.05)
    away = np.linalg.norm(goal - ag[ep, 0], axis=-1) > 0.05
    assert 0 < measured[1] < measured[10] < measured[30] < 1
    for w, value in measured.items():
        assert abs(exercises.moved_share(reward == 1, away, moved[ep], w) - value) < 0.03


def test_phi_goal_choice_check():
    exercises.check_phi_goal_choice(solution("03", "my_phi_goal_choice"))
    for same in ("B", "(b)", " b "):
        exercises.check_phi_goal_choice(lambda: (same, "the terms regroup"))
    for unreasoned in (lambda: "b", lambda: ("b", ""), lambda: ("b", None)):  # the reason is asked for, not graded
        with pytest.raises(AssertionError, match="reason"):
            exercises.check_phi_goal_choice(unreasoned)
    assert exercises.check_phi_goal_choice.fallback is exercises.phi_goal_choice
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_phi_goal_choice(exercises.phi_goal_choice)
    with pytest.raises(AssertionError, match="switches off"):
        exercises.check_phi_goal_choice(lambda: exercises.phi_goal_choice())
    for letter in ("a", "c", "d"):  # each wrong choice gets its own hint
        with pytest.raises(AssertionError, match=re.escape(exercises.PHI_GOAL_HINTS[letter][:30])):
            exercises.check_phi_goal_choice(lambda: (letter, "a guess"))
    for wrong in (lambda: ("e", "x"), lambda: ("bc", "x"), lambda: (2, "x"), lambda: None):
        fails(exercises.check_phi_goal_choice, wrong)


FALLBACKS_03_04 = {"check_eq6_goals": "eq6_goals", "check_phi_goal_choice": "phi_goal_choice", "check_omega_pick": "omega_pick",
                   "check_her_relabel": "her_relabel", "check_moved_probabilities": "moved_probabilities",
                   "check_moved_share": "moved_share"}


def test_no_check_cell_of_03_04_names_the_function_that_solves_its_exercise():
    for name, fallback in FALLBACKS_03_04.items():
        assert getattr(exercises, name).fallback is getattr(exercises, fallback)
    solvers = set(FALLBACKS_03_04.values()) | {"eq6_scores", "successor_matching", "goal_scores", "select_goals", "moved_shares",
                                               "q_value", "lowest_density_achievable", "inspect", "future_steps",
                                               "sample_transitions", "sample"}
    for notebook in ("03", "04"):
        path = next(p for p in editions.sources() if p.name.startswith(notebook))
        checks = [c.source for c in editions.student(nbformat.read(path, as_version=4)).cells if "check" in editions.tags(c)]
        assert len(checks) >= 2, f"{path.name}: at least two checked exercises"
        for source in checks:
            target, _, call = source.partition("=")  # the name the notebook gives the result may be the solver's
            assert any(f"exercises.{n}," in call for n in FALLBACKS_03_04), source
            named = solvers & set(re.findall(r"\w+", call))
            assert not named, f"{path.name}: the check cell {source!r} names {named}"


# ----- the student edition's stubs ---------------------------------------------------

@pytest.mark.parametrize("notebook, name", [("01", "my_td_sr_update"), ("01", "my_select_diverse"),
                                            ("01", "my_first_reach_scores"),
                                            ("02", "my_bootstrap_target"), ("02", "my_td_head_gradients"), ("02", "my_next_target_choice"),
                                            ("03", "my_eq6_goals"), ("03", "my_phi_goal_choice"), ("03", "my_omega_pick"),
                                            ("04", "my_her_relabel"), ("04", "my_moved_share")])
def test_student_stub_raises_and_the_reference_takes_over(notebook, name, capsys):
    fn = stub(notebook, name)
    assert editions.BEGIN not in inspect_source(notebook, name, student=True)
    args = [MagicMock() for _ in range(fn.__code__.co_argcount)]  # any argument: the stub raises first
    with pytest.raises(NotImplementedError):
        fn(*args)
    reference = object()
    assert exercises.attempt("Exercise", lambda f: f(*args), fn, reference=reference) is reference
    assert "not attempted" in capsys.readouterr().out


def inspect_source(notebook, name, student=False):
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    nb = nbformat.read(path, as_version=4)
    nb = editions.student(nb) if student else nb
    return next(c.source for c in nb.cells if f"def {name}(" in c.source)
