"""The tabular multi-goal exploration experiment (notebook 01, section 8).

Goal-conditioned Q-learning with HER on a gridworld of ``esm_lite.tabular``, whose
behaviour goals come from HER, ACHIEVED, OMEGA or ESM (Alg. 2 and 3): its settings, replay
buffer, rollouts, selectors and the comparison over seeds.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from esm_lite import matching
from esm_lite.tabular import (MAPS, GridWorld, _check_gamma, goal_features, greedy_policy, gridworld,
                              policy_transition_matrix)

METHODS = ("her", "achieved", "omega", "esm")
"""The behaviour-goal selectors of Sec. V-B, in the order the figures use."""
VARIANTS = ("esm-first",)
"""Selectors outside the paper's comparison: ``esm-first`` is ESM with Eq. (6) scored by the
first-reach goal value (notebook 01, Exercise 3) instead of the every-visit occupancy psi."""


@dataclass(frozen=True)
class ExplorationSettings:
    """Settings of the tabular multi-goal exploration experiment (HER relabelling for every method)."""

    maze: str = "u_maze"
    """Name of the map in ``MAPS``; its ``G`` is the desired goal."""
    slip: float = 0.1
    """Probability that an action is replaced by a uniformly random one."""
    episodes: int = 300
    """Training episodes per run."""
    horizon: int = 50
    """Steps per episode (no early stop)."""
    gamma: float = 0.95
    """Discount of the goal-conditioned Q-learning."""
    alpha: float = 0.25
    """Step size of the tabular Q-learning update."""
    epsilon: float = 0.1
    """Random-action probability while pursuing the behaviour goal."""
    explore_after_goal: bool = True
    """After reaching the behaviour goal, act uniformly at random for the rest of the episode."""
    her_future_p: float = 0.8
    """Probability of relabelling a replayed transition with a future achieved goal (HER "future")."""
    batch_size: int = 256
    """Transitions per Q-learning (and SR) minibatch."""
    updates_per_episode: int = 12
    """Minibatch updates after each episode."""
    eval_every: int = 10
    """Episodes between two evaluations of the test success."""
    n: int = 64
    """ESM: transitions sampled to build F (Alg. 2 line 1)."""
    k: int = 8
    """ESM: size of the diverse subset U (Alg. 2 line 6)."""
    n_g: int = 64
    """ESM and OMEGA: achieved goals sampled as candidates (Alg. 2 line 7)."""
    k_g: int = 4
    """ESM: behaviour goals kept (Alg. 2 line 8); each episode pursues one of them."""
    select_every: int = 1
    """ESM: episodes between two runs of Alg. 2."""
    sr_gamma: float = 0.9
    """ESM: discount of the successor features psi learned by TD on the replay buffer."""
    sr_alpha: float = 0.2
    """ESM: TD step size of psi."""
    omega_cutoff: float = 0.0
    """OMEGA: a candidate is achievable when max_a Q(start, g, a) exceeds this."""
    omega_b: float = -3.0
    """OMEGA: bias b in the desired-goal probability 1 / max(b + KL(p_dg || p_ag), 1)."""

    def __post_init__(self):
        """Refuse settings the experiment cannot run with."""
        for name in ("episodes", "horizon", "batch_size", "updates_per_episode", "eval_every",
                     "n", "k", "n_g", "k_g", "select_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be a positive integer, got {getattr(self, name)}")
        if self.k > self.n:
            raise ValueError(f"k = {self.k} must not exceed n = {self.n}; lower k or raise n")
        if self.k_g > self.n_g:
            raise ValueError(f"k_g = {self.k_g} must not exceed n_g = {self.n_g}; lower k_g or raise n_g")
        for name in ("slip", "epsilon", "her_future_p"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {getattr(self, name)}")
        for name in ("gamma", "sr_gamma"):
            _check_gamma(getattr(self, name))
        for name in ("alpha", "sr_alpha"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must be a step size in (0, 1], got {getattr(self, name)}")
        if self.maze not in MAPS:
            raise ValueError(f"unknown maze {self.maze!r}; choose one of {sorted(MAPS)}")


@dataclass
class ExplorationResult:
    """One run: curves per evaluation and what the selectors did."""

    method: str
    """Behaviour-goal selector."""
    seed: int
    """Seed of the run's numpy Generator."""
    steps: np.ndarray
    """Environment steps at each evaluation."""
    test_success: np.ndarray
    """Probability that the greedy policy reaches the desired goal within the horizon."""
    behavior_success: np.ndarray
    """Fraction of the training episodes since the last evaluation that reached their behaviour goal."""
    behavior_goals: np.ndarray
    """The behaviour goal of each training episode."""
    visits: np.ndarray
    """(S,) visit counts of every state in the replay buffer at the end."""
    Q: np.ndarray = field(repr=False)
    """(S, G, A) the final goal-conditioned Q-values."""
    psi: np.ndarray | None = field(default=None, repr=False)
    """(S, A, S) ESM's final successor features, None for the other methods."""
    U_states: np.ndarray | None = None
    """ESM: the states of U at the last run of Alg. 2, None for the other methods."""


class ReplayBuffer:
    """Whole episodes of states, actions and behaviour goals, replayed with HER "future" relabelling."""

    def __init__(self, episodes: int, horizon: int):
        """Room for ``episodes`` episodes of ``horizon`` steps."""
        self.states = np.zeros((episodes, horizon + 1), dtype=int)
        self.actions = np.zeros((episodes, horizon), dtype=int)
        self.goals = np.zeros(episodes, dtype=int)
        self.size = 0

    def add(self, states, actions, goal: int) -> None:
        """Store one episode."""
        self.states[self.size], self.actions[self.size], self.goals[self.size] = states, actions, goal
        self.size += 1

    def sample(self, batch: int, rng: np.random.Generator):
        """(episode, t) index pairs of ``batch`` uniformly sampled transitions."""
        return rng.integers(self.size, size=batch), rng.integers(self.actions.shape[1], size=batch)

    def her_batch(self, batch: int, future_p: float, rng: np.random.Generator):
        """(s, a, s', g, r) with g a future achieved state with probability future_p, else the behaviour goal."""
        e, t = self.sample(batch, rng)
        horizon = self.actions.shape[1]
        t_future = t + 1 + (rng.random(batch) * (horizon - t)).astype(int)
        g = np.where(rng.random(batch) < future_p, self.states[e, t_future], self.goals[e])
        s, a, s_next = self.states[e, t], self.actions[e, t], self.states[e, t + 1]
        return s, a, s_next, g, (s_next == g).astype(float)

    def sr_batch(self, batch: int, rng: np.random.Generator):
        """(s, a, s', a') for TD on psi; a' = -1 at the end of an episode."""
        e, t = self.sample(batch, rng)
        horizon = self.actions.shape[1]
        a_next = np.where(t + 1 < horizon, self.actions[e, np.minimum(t + 1, horizon - 1)], -1)
        return self.states[e, t], self.actions[e, t], self.states[e, t + 1], a_next

    def achieved_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n achieved goals, the next states of n uniformly sampled transitions."""
        e, t = self.sample(n, rng)
        return self.states[e, t + 1]

    def visits(self, n_states: int) -> np.ndarray:
        """Visit counts of every state in the stored episodes."""
        return np.bincount(self.states[:self.size].ravel(), minlength=n_states)


def her_q_update(Q: np.ndarray, batch, gamma: float, alpha: float) -> None:
    """Tabular Q-learning on a HER batch in place; reaching g ends the episode for that goal."""
    s, a, s_next, g, r = batch
    target = r + gamma * (1.0 - r) * Q[s_next, g].max(axis=1)
    Q[s, g, a] += alpha * (target - Q[s, g, a])


def psi_td_update(psi: np.ndarray, batch, gamma: float, alpha: float) -> None:
    """TD(0) on the state-action successor features (Eq. 1, phi one-hot) of the replay policy, in place.

    psi(s, a) <- psi(s, a) + alpha [e_s + gamma psi(s', a') - psi(s, a)], with a' the
    next stored action (the average over actions at the end of an episode).
    """
    s, a, s_next, a_next = batch
    bootstrap = np.where((a_next >= 0)[:, None], psi[s_next, np.maximum(a_next, 0)], psi[s_next].mean(axis=1))
    target = gamma * bootstrap
    target[np.arange(len(s)), s] += 1.0
    psi[s, a] += alpha * (target - psi[s, a])


def success_probability(env: GridWorld, Q_g, goal: int, horizon: int) -> float:
    """Exact probability that the greedy policy of Q_g (S, A) reaches ``goal`` from the start within the horizon."""
    P_pi = policy_transition_matrix(env, greedy_policy(Q_g))
    d = np.zeros(env.n_states)
    d[env.start] = 1.0
    reached = 0.0
    for _ in range(horizon):
        d = d @ P_pi
        reached += d[goal]
        d[goal] = 0.0
    return float(reached)


def esm_behavior_goals(psi: np.ndarray, buffer: ReplayBuffer, settings: ExplorationSettings,
                       rng: np.random.Generator, first_reach: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Alg. 2 on tabular successor features: (the k_g behaviour goals, the states of U).

    phi(s', g) is the one-hot goal feature e_g, so psi_i^T phi(s'_i, g) = psi(s_i, a_i)[g], the
    every-visit occupancy. With ``first_reach`` each score is the first-reach value instead,
    Q(s, a, g) = (psi(s, a, g) - 1(s = g)) / (gamma M(g, g)) (``tabular.first_reach_scores``), with
    M(g, g) the mean of psi(g, ., g) over the actions, at least 1 (the visit at time 0).
    """
    e, t = buffer.sample(settings.n, rng)
    s, a = buffer.states[e, t], buffer.actions[e, t]
    psi_B = psi[s, a]
    U = matching.select_diverse(matching.similarity_matrix(psi_B), settings.k)
    candidates = np.unique(buffer.achieved_goals(settings.n_g, rng))
    scores = matching.goal_scores_from_weights(psi_B[U], goal_features(psi.shape[-1], candidates))
    if first_reach:
        returns = settings.sr_gamma * np.maximum(psi[candidates, :, candidates].mean(axis=1), 1.0)  # gamma M(g, g)
        at_goal = (s[U][:, None] == candidates[None, :]).sum(axis=0)                           # sum_i 1(s_i = g)
        scores = (scores - at_goal) / returns
    chosen = matching.select_goals(scores, min(settings.k_g, len(candidates)))
    return candidates[chosen], s[U]


def omega_behavior_goal(Q: np.ndarray, buffer: ReplayBuffer, env: GridWorld, settings: ExplorationSettings,
                        rng: np.random.Generator) -> int:
    """OMEGA (Pitis et al. 2020), tabular: the least visited achievable candidate, or the desired goal.

    The desired goal is taken with probability 1 / max(b + KL(p_dg || p_ag), 1),
    where KL = -log p_ag(desired goal) for the point-mass desired distribution.
    """
    visits = buffer.visits(env.n_states)
    p_desired = visits[env.goal] / visits.sum()
    if p_desired > 0 and rng.random() < 1.0 / max(settings.omega_b - np.log(p_desired), 1.0):
        return env.goal
    candidates = np.unique(buffer.achieved_goals(settings.n_g, rng))
    achievable = candidates[Q[env.start, candidates].max(axis=1) > settings.omega_cutoff]
    pool = achievable if len(achievable) else candidates
    return int(pool[np.argmin(visits[pool])])


def _act(q: np.ndarray, epsilon: float, rng: np.random.Generator) -> int:
    """Epsilon-greedy action with uniform tie-breaking among the argmax actions."""
    if rng.random() < epsilon:
        return int(rng.integers(len(q)))
    best = np.flatnonzero(q == q.max())
    return int(best[rng.integers(len(best))])


def rollout(env: GridWorld, Q: np.ndarray, goal: int, settings: ExplorationSettings,
            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, bool]:
    """One training episode pursuing ``goal``: (states (T+1,), actions (T,), whether it reached the goal)."""
    states = np.empty(settings.horizon + 1, dtype=int)
    actions = np.empty(settings.horizon, dtype=int)
    states[0] = s = env.start
    reached = False
    for t in range(settings.horizon):
        explore = reached and settings.explore_after_goal
        a = int(rng.integers(env.n_actions)) if explore else _act(Q[s, goal], settings.epsilon, rng)
        if rng.random() < env.slip:
            s = env.next_state[s, rng.integers(env.n_actions)]
        else:
            s = env.next_state[s, a]
        actions[t], states[t + 1] = a, s
        reached = reached or s == goal
    return states, actions, reached


def run_exploration(settings: ExplorationSettings, method: str, seed: int) -> ExplorationResult:
    """One run of goal-conditioned Q-learning with HER whose behaviour goals come from ``method``."""
    if method not in METHODS + VARIANTS:
        raise ValueError(f"unknown method {method!r}; choose one of {METHODS + VARIANTS}")
    rng = np.random.default_rng(seed)
    env = gridworld(settings.maze, settings.slip)
    S, A = env.n_states, env.n_actions
    Q = np.zeros((S, S, A))
    esm = method in ("esm", "esm-first")
    psi = np.zeros((S, A, S)) if esm else None
    buffer = ReplayBuffer(settings.episodes, settings.horizon)
    behavior_goals, U_states = np.full(settings.k_g, env.goal), None
    goals_log, reached_log, steps, test, behavior = [], [], [], [], []
    for episode in range(settings.episodes):
        if esm and buffer.size * settings.horizon >= settings.n and episode % settings.select_every == 0:
            behavior_goals, U_states = esm_behavior_goals(psi, buffer, settings, rng, method == "esm-first")
        if method == "her" or buffer.size == 0:
            goal = env.goal
        elif method == "achieved":
            goal = int(buffer.achieved_goals(1, rng)[0])
        elif method == "omega":
            goal = omega_behavior_goal(Q, buffer, env, settings, rng)
        else:
            goal = int(behavior_goals[rng.integers(len(behavior_goals))])
        states, actions, reached = rollout(env, Q, goal, settings, rng)
        buffer.add(states, actions, goal)
        goals_log.append(goal)
        reached_log.append(reached)
        for _ in range(settings.updates_per_episode):
            her_q_update(Q, buffer.her_batch(settings.batch_size, settings.her_future_p, rng),
                         settings.gamma, settings.alpha)
            if psi is not None:
                psi_td_update(psi, buffer.sr_batch(settings.batch_size, rng), settings.sr_gamma, settings.sr_alpha)
        if (episode + 1) % settings.eval_every == 0:
            steps.append((episode + 1) * settings.horizon)
            test.append(success_probability(env, Q[:, env.goal], env.goal, settings.horizon))
            behavior.append(np.mean(reached_log[-settings.eval_every:]))
    return ExplorationResult(method, seed, np.array(steps), np.array(test), np.array(behavior),
                             np.array(goals_log), buffer.visits(S), Q, psi, U_states)


def run_comparison(settings: ExplorationSettings, methods=METHODS, seeds=range(10)) -> dict:
    """Every method on every seed: {method: [ExplorationResult per seed]}."""
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds must name at least one seed")
    return {method: [run_exploration(settings, method, seed) for seed in seeds] for method in methods}


def curve_summary(results, key: str = "test_success") -> dict:
    """Median and 25th-75th percentile over seeds of one curve (Fig. 2 and 4 style)."""
    curves = np.stack([getattr(r, key) for r in results])
    q25, median, q75 = np.percentile(curves, [25, 50, 75], axis=0)
    return {"steps": results[0].steps, "median": median, "q25": q25, "q75": q75}


def steps_to_success(results, threshold: float = 0.9):
    """Environment steps at which the median test success first reaches ``threshold``, or None."""
    summary = curve_summary(results)
    hit = np.flatnonzero(summary["median"] >= threshold)
    return int(summary["steps"][hit[0]]) if hit.size else None
