"""Tabular successor representations on gridworlds (notebook 01, sections 1-7).

Gridworlds from ASCII maps (``#`` wall, ``.`` free, ``S`` start, ``G`` desired goal);
the successor representation M_pi of Sec. III-B in closed form, learned by TD(0) and
estimated by Monte Carlo; successor features psi (Eq. 1); goal-reaching successor values
Q(s, a, g). The tabular exploration experiment built on them is ``esm_lite.exploration``.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np


ACTIONS = np.array([(-1, 0), (1, 0), (0, -1), (0, 1)])
"""The four moves (row, col): up, down, left, right."""

ACTION_NAMES = ("up", "down", "left", "right")

FOUR_ROOMS = """
#############
#S....#.....#
#.....#.....#
#...........#
#.....#.....#
#.....#.....#
##.####.....#
#.....###.###
#.....#.....#
#.....#.....#
#...........#
#.....#....G#
#############
"""

U_MAZE = """
###############
#S............#
#############.#
#G............#
###############
"""

MAPS = {"four_rooms": FOUR_ROOMS, "u_maze": U_MAZE}
"""The named maps: four-rooms (Sutton et al. 1999) and the far-goal U-shaped hallway."""


@dataclass(frozen=True)
class GridWorld:
    """A gridworld parsed from an ASCII map; states are the free cells in reading order."""

    rows: tuple[str, ...]
    """The map, one string per row."""
    cells: np.ndarray
    """(S, 2) row and column of each state."""
    start: int
    """The start state (``S``)."""
    goal: int
    """The desired goal state (``G``)."""
    next_state: np.ndarray
    """(S, A) the state each action leads to; moves into walls stay put."""
    P: np.ndarray
    """(S, A, S) transition probabilities with the slip."""
    slip: float
    """Probability that the action is replaced by a uniformly random one."""

    @property
    def n_states(self) -> int:
        """Number of states S."""
        return len(self.cells)

    @property
    def n_actions(self) -> int:
        """Number of actions A."""
        return len(ACTIONS)

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) of the map."""
        return len(self.rows), len(self.rows[0])

    def to_grid(self, values) -> np.ndarray:
        """A per-state vector drawn on the map: (height, width) with NaN on walls."""
        values = np.asarray(values, dtype=float)
        if values.shape != (self.n_states,):
            raise ValueError(f"values must have shape ({self.n_states},), one per state, got {values.shape}")
        grid = np.full(self.shape, np.nan)
        grid[self.cells[:, 0], self.cells[:, 1]] = values
        return grid

    def shortest_path_lengths(self, source: int) -> np.ndarray:
        """Number of moves from ``source`` to every state (breadth-first search; -1 if unreachable)."""
        dist = np.full(self.n_states, -1)
        dist[source] = 0
        queue = deque([source])
        while queue:
            s = queue.popleft()
            for s_next in self.next_state[s]:
                if dist[s_next] < 0:
                    dist[s_next] = dist[s] + 1
                    queue.append(s_next)
        return dist


def _map_rows(ascii_map: str) -> tuple[str, ...]:
    """Non-empty rows of the map, checked to be rectangular and made of known characters."""
    rows = tuple(line.rstrip("\n") for line in ascii_map.strip("\n").splitlines())
    if not rows or not rows[0]:
        raise ValueError("the map is empty; give rows of '#', '.', 'S' and 'G'")
    ragged = [i for i, row in enumerate(rows) if len(row) != len(rows[0])]
    if ragged:
        raise ValueError(f"ragged map: row {ragged[0]} has {len(rows[ragged[0]])} characters but row 0 has "
                         f"{len(rows[0])}; pad every row to the same width with '#'")
    unknown = sorted(set("".join(rows)) - set("#.SG"))
    if unknown:
        raise ValueError(f"unknown map characters {unknown}; use '#' wall, '.' free, 'S' start, 'G' goal")
    return rows


def _marker(rows: tuple[str, ...], char: str, name: str) -> tuple[int, int]:
    """The (row, col) of the single ``char`` in the map."""
    found = [(i, j) for i, row in enumerate(rows) for j, c in enumerate(row) if c == char]
    if len(found) != 1:
        raise ValueError(f"the map must have exactly one {name} '{char}', found {len(found)}; "
                         f"mark one free cell with '{char}'")
    return found[0]


def parse_map(ascii_map: str, slip: float = 0.0) -> GridWorld:
    """A GridWorld from an ASCII map; refuses ragged rows, a missing start or goal, or an unreachable goal."""
    if not 0.0 <= slip <= 1.0:
        raise ValueError(f"slip must be a probability in [0, 1], got {slip}")
    rows = _map_rows(ascii_map)
    start_cell, goal_cell = _marker(rows, "S", "start"), _marker(rows, "G", "goal")
    cells = np.array([(i, j) for i, row in enumerate(rows) for j, c in enumerate(row) if c != "#"])
    index = {tuple(c): s for s, c in enumerate(cells)}
    next_state = np.array([[index.get((i + di, j + dj), s) for di, dj in ACTIONS]
                           for s, (i, j) in enumerate(cells)])
    n_states, n_actions = len(cells), len(ACTIONS)
    P = np.zeros((n_states, n_actions, n_states))
    for s in range(n_states):
        for a in range(n_actions):
            P[s, a, next_state[s, a]] += 1.0 - slip
            for b in range(n_actions):
                P[s, a, next_state[s, b]] += slip / n_actions
    env = GridWorld(rows, cells, index[start_cell], index[goal_cell], next_state, P, float(slip))
    if env.shortest_path_lengths(env.start)[env.goal] < 0:
        raise ValueError("the goal 'G' cannot be reached from the start 'S'; open a path between them")
    return env


def gridworld(name: str, slip: float = 0.0) -> GridWorld:
    """One of the named maps in ``MAPS``."""
    if name not in MAPS:
        raise ValueError(f"unknown map {name!r}; choose one of {sorted(MAPS)} or call parse_map")
    return parse_map(MAPS[name], slip)


def uniform_policy(env: GridWorld) -> np.ndarray:
    """pi(a|s) = 1/A, shape (S, A)."""
    return np.full((env.n_states, env.n_actions), 1.0 / env.n_actions)


def greedy_policy(Q, epsilon: float = 0.0) -> np.ndarray:
    """The epsilon-greedy policy of Q-values (S, A): uniform over the argmax actions, shape (S, A)."""
    Q = np.asarray(Q, dtype=float)
    if Q.ndim != 2:
        raise ValueError(f"Q must have shape (S, A), got {Q.shape}")
    best = np.isclose(Q, Q.max(axis=1, keepdims=True), rtol=0.0, atol=1e-12)
    greedy = best / best.sum(axis=1, keepdims=True)
    return (1.0 - epsilon) * greedy + epsilon / Q.shape[1]


def _check_policy(env: GridWorld, pi) -> np.ndarray:
    """pi as an (S, A) array of distributions."""
    pi = np.asarray(pi, dtype=float)
    if pi.shape != (env.n_states, env.n_actions):
        raise ValueError(f"pi must have shape (S, A) = ({env.n_states}, {env.n_actions}), got {pi.shape}")
    if np.any(pi < 0) or not np.allclose(pi.sum(axis=1), 1.0):
        raise ValueError("each row of pi must be a probability distribution over actions")
    return pi


def _check_gamma(gamma: float) -> float:
    """gamma in [0, 1)."""
    if not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be in [0, 1) for the successor representation to exist, got {gamma}")
    return float(gamma)


def policy_transition_matrix(env: GridWorld, pi) -> np.ndarray:
    """P_pi(s, s') = sum_a pi(a|s) P(s'|s, a), shape (S, S)."""
    return np.einsum("sa,sat->st", _check_policy(env, pi), env.P)


def successor_representation(P_pi, gamma: float) -> np.ndarray:
    """Closed form M_pi = sum_t gamma^t P_pi^t = (I - gamma P_pi)^-1 (Sec. III-B), shape (S, S)."""
    P_pi = np.asarray(P_pi, dtype=float)
    if P_pi.ndim != 2 or P_pi.shape[0] != P_pi.shape[1]:
        raise ValueError(f"P_pi must be a square (S, S) matrix, got shape {P_pi.shape}")
    n = P_pi.shape[0]
    return np.linalg.solve(np.eye(n) - _check_gamma(gamma) * P_pi, np.eye(n))


def state_action_sr(env: GridWorld, pi, gamma: float) -> np.ndarray:
    """M_pi(s, a, s') of Sec. III-B: 1(s = s') + gamma sum_x P(x|s, a) M_pi(x, s'), shape (S, A, S)."""
    M = successor_representation(policy_transition_matrix(env, pi), gamma)
    return np.eye(env.n_states)[:, None, :] + gamma * env.P @ M


def monte_carlo_sr(env: GridWorld, pi, s: int, a: int, gamma: float, episodes: int,
                   rng: np.random.Generator, tol: float = 1e-4) -> tuple[np.ndarray, np.ndarray]:
    """Monte Carlo estimate of M_pi(s, a, .) = E[sum_t gamma^t e_{s_t}] with s_0 = s, a_0 = a and
    pi afterwards, from ``episodes`` sampled walks, each cut once gamma^t < ``tol``: the mean
    (S,) and its standard error (S,). Independent of the Bellman equation that defines M."""
    if episodes < 2:
        raise ValueError(f"episodes must be at least 2 for a standard error, got {episodes}")
    pi, S = _check_policy(env, pi), env.n_states
    P_pi, horizon = policy_transition_matrix(env, pi), int(np.ceil(np.log(tol) / np.log(_check_gamma(gamma))))
    visits = np.zeros((episodes, S))
    state = np.full(episodes, s)
    rows = np.arange(episodes)
    for t in range(horizon):
        visits[rows, state] += gamma ** t
        probs = env.P[s, a][None].repeat(episodes, 0) if t == 0 else P_pi[state]
        state = np.minimum((np.cumsum(probs, axis=1) < rng.random((episodes, 1))).sum(axis=1), S - 1)
    return visits.mean(axis=0), visits.std(axis=0, ddof=1) / np.sqrt(episodes)


def first_reach_q(env: GridWorld, pi, goal: int, gamma: float) -> np.ndarray:
    """The first-reach goal value that notebooks 02 and 03 learn, with termination:
    Q(s, a, g) = E[gamma^(tau - 1)], tau >= 1 the first step with s_tau = g (reward 1 there,
    then the episode ends), in closed form; shape (S, A), every entry in [0, 1].

    It is not M(s, a, g), which counts every (discounted) visit to g: for s != g,
    M(s, a, g) = gamma M(g, g) Q(s, a, g), and the factor gamma M(g, g) >= gamma differs
    from goal to goal (largest where the policy keeps returning to g)."""
    P_pi, S = policy_transition_matrix(env, pi), env.n_states
    others = np.arange(S) != goal
    # h(x) = E[gamma^sigma] for sigma the first time at g from x: h(g) = 1, h(x) = gamma sum_x' P_pi(x, x') h(x')
    A = np.eye(int(others.sum())) - gamma * P_pi[np.ix_(others, others)]
    h = np.ones(S)
    h[others] = np.linalg.solve(A, gamma * P_pi[others, goal])
    return env.P @ h


def first_reach_from_sr(M_sa, M, gamma: float) -> np.ndarray:
    """``first_reach_q`` for every goal at once, from the SR: splitting M at the first visit to g
    (M(x, g) = M(g, g) E[gamma^sigma], sigma the first time at g from x) gives
    M(s, a, g) = 1(s = g) + gamma M(g, g) Q(s, a, g); shape (S, A, S), last axis the goal."""
    M_sa, M = np.asarray(M_sa, dtype=float), np.asarray(M, dtype=float)
    S = M.shape[0]
    if M_sa.ndim != 3 or M_sa.shape[0] != S or M_sa.shape[2] != S:
        raise ValueError(f"M_sa must have shape (S, A, S) with S = {S}, got {M_sa.shape}")
    return (M_sa - np.eye(S)[:, None, :]) / (_check_gamma(gamma) * np.diag(M))[None, None, :]


def first_reach_scores(M_sa, M, states, actions, candidates, gamma: float) -> np.ndarray:
    """Eq. (6) with the first-reach goal value instead of M: score_j = sum_i Q(s_i, a_i, g_j)
    over the transitions (s_i, a_i) of U, for the candidate goals g_j; shape (n_g,)."""
    Q = first_reach_from_sr(M_sa, M, gamma)
    states, actions = np.asarray(states, dtype=int), np.asarray(actions, dtype=int)
    return Q[states, actions][:, np.asarray(candidates, dtype=int)].sum(axis=0)


def sample_transitions(env: GridWorld, pi, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """n transitions (s, s'), s uniform over states and s' ~ P_pi(s, .), for learning M by TD."""
    if n < 1:
        raise ValueError(f"n must be a positive number of transitions, got {n}")
    P_pi = policy_transition_matrix(env, pi)
    s = rng.integers(env.n_states, size=n)
    cdf = np.cumsum(P_pi[s], axis=1)
    s_next = np.minimum((cdf < rng.random((n, 1))).sum(axis=1), env.n_states - 1)
    return s, s_next


def td_sr_update(M: np.ndarray, s: int, s_next: int, gamma: float, alpha: float) -> None:
    """One TD(0) step on M in place: M(s) <- M(s) + alpha [e_s + gamma M(s') - M(s)]."""
    target = gamma * M[s_next]
    target[s] += 1.0
    M[s] += alpha * (target - M[s])


def td_successor_representation(s, s_next, n_states: int, gamma: float, alpha: float,
                                M=None, checkpoints=None, M_true=None, update=td_sr_update):
    """M learned by TD(0) from the transitions (s, s') in order (Sec. III-B), each step by
    ``update(M, s, s_next, gamma, alpha)`` (default ``td_sr_update``; notebook 01 passes its own).

    Returns M; with ``checkpoints`` (numbers of updates) and ``M_true`` it also
    returns the max-abs error to ``M_true`` after each checkpoint.
    """
    _check_gamma(gamma)
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must be a step size in (0, 1], got {alpha}")
    M = np.zeros((n_states, n_states)) if M is None else np.array(M, dtype=float)
    marks = set() if checkpoints is None else {int(c) for c in checkpoints}
    errors = []
    for i, (si, sj) in enumerate(zip(s, s_next), start=1):
        update(M, si, sj, gamma, alpha)
        if i in marks:
            errors.append(np.abs(M - M_true).max())
    return M if checkpoints is None else (M, np.array(errors))


def successor_features(M, phi) -> np.ndarray:
    """psi = M phi (Eq. 1 with the tabular M): psi(s) = E[sum_t gamma^t phi(s_t)], last axis d."""
    M, phi = np.asarray(M, dtype=float), np.asarray(phi, dtype=float)
    if phi.ndim != 2 or phi.shape[0] != M.shape[-1]:
        raise ValueError(f"phi must have shape (S, d) with S = {M.shape[-1]}, got {phi.shape}")
    return M @ phi


def values(M, r) -> np.ndarray:
    """V = M r: the value of reward r(s) under the policy of M (Sec. III-B)."""
    return np.asarray(M, dtype=float) @ np.asarray(r, dtype=float)


def q_values(psi, w) -> np.ndarray:
    """Q = psi^T w (Sec. III-B): Q(s, a) = psi(s, a)^T w for reward r(s) = phi(s)^T w."""
    return np.asarray(psi, dtype=float) @ np.asarray(w, dtype=float)


def goal_features(n_states: int, goals) -> np.ndarray:
    """The one-hot goal features w_g = e_g, shape (n_g, S): r_g(s) = 1(s = g) = phi(s)^T w_g."""
    goals = np.atleast_1d(np.asarray(goals, dtype=int))
    if np.any((goals < 0) | (goals >= n_states)):
        raise ValueError(f"goals must be states in [0, {n_states}), got {goals}")
    return np.eye(n_states)[goals]


def goal_q_values(M_sa, goal: int) -> np.ndarray:
    """Q(s, a, g) = psi(s, a)^T e_g = M(s, a, g) (Eq. 2, tabular): any goal from one M, shape (S, A).

    This is the discounted time spent in g when following pi; no relearning per goal.
    """
    M_sa = np.asarray(M_sa, dtype=float)
    return q_values(M_sa, goal_features(M_sa.shape[-1], goal)[0])


def sr_eigenvectors(M, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The n leading eigenvalues and eigenvectors (columns) of the symmetrised SR (M + M^T)/2."""
    M = np.asarray(M, dtype=float)
    eigvals, eigvecs = np.linalg.eigh((M + M.T) / 2)
    order = np.argsort(eigvals)[::-1][:n]
    return eigvals[order], eigvecs[:, order]
