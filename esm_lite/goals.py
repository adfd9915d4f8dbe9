"""Behaviour-goal selectors: which goal each rollout pursues (Alg. 1 line 3, Alg. 3).

Every selector has one method, ``behavior_goals(desired_goals, buffer, agent, rng,
start_obs=None)``, called once per cycle with the desired goals of that cycle's rollouts
(E, goal_dim) and their first observations (E, obs_dim); it returns the E behaviour goals
they pursue. Anything random draws from ``rng``, and
whatever a selector carries from one cycle to the next is in ``state_dict()``, so a
resumed run equals an uninterrupted one.

- ``her``       the desired goal (Sec. V-B)
- ``achieved``  achieved goals drawn uniformly from the buffer (ACHIEVED, Sec. V-B)
- ``omega``     the lowest-density achievable achieved goal, mixed with the desired goal
                (OMEGA, Pitis et al. 2020, "Maximum Entropy Gain Exploration")
- ``esm``       successor matching, Alg. 2 inside Alg. 3 (Sec. IV-B), as written
- ``esm-relative`` this repository's variant of ESM, not the paper's: Eq. (6) minus the
                value the start already has (see ESMRelativeSelector)

The three selectors other than ``her`` pursue desired goals until the buffer holds
``selector_warmup`` episodes (Alg. 3 line 4), then re-select every cycle (line 6).
"""
from __future__ import annotations

import numpy as np
import torch
from sklearn.neighbors import KernelDensity

from . import matching
from .utils import unknown_name


class GoalSelector:
    """The interface every behaviour-goal selector implements (Alg. 1 line 3).

    ``behavior_goals`` returns the goals of one cycle's rollouts; ``state_dict`` and
    ``load_state_dict`` carry whatever the selector keeps between cycles, so that a resumed
    run equals an uninterrupted one. To add a selector: subclass this (or ``WarmupSelector``),
    give it a ``name``, register it in ``SELECTORS`` and in ``esm_lite.methods.SELECTORS``.
    """

    name = ""

    def __init__(self, config=None):
        self.config = _settings(config)

    def behavior_goals(self, desired_goals: np.ndarray, buffer, agent, rng, start_obs=None) -> np.ndarray:
        """(E, goal_dim) behaviour goals for rollouts with these desired goals and first observations."""
        raise NotImplementedError

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class HERSelector(GoalSelector):
    """HER: every rollout pursues its own desired goal (Sec. V-B)."""

    name = "her"

    def behavior_goals(self, desired_goals: np.ndarray, buffer, agent, rng, start_obs=None) -> np.ndarray:
        return np.array(desired_goals, dtype=np.float32, copy=True)


class WarmupSelector(GoalSelector):
    """Alg. 3: desired goals while the buffer holds fewer than ``selector_warmup`` episodes,
    then ``select`` every cycle."""

    def behavior_goals(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        desired_goals = np.asarray(desired_goals, dtype=np.float32)
        if len(buffer) < max(self.config.selector_warmup, 1):
            return desired_goals.copy()
        return self.select(desired_goals, buffer, agent, rng, start_obs).astype(np.float32)

    def select(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        raise NotImplementedError


class AchievedSelector(WarmupSelector):
    """ACHIEVED: each rollout pursues an achieved goal drawn uniformly from the buffer (Sec. V-B)."""

    name = "achieved"

    def select(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        return buffer.sample_achieved_goals(len(desired_goals), rng)


# ----- ESM -----------------------------------------------------------------------


def successor_matching(buffer, agent, rng, n: int, k: int, n_g: int, k_g: int, start_obs=None) -> dict:
    """Alg. 2 on the successor critic; returns every intermediate, for inspection.

    Lines 1-4: n transitions (s_i, a_i) and psi(s_i, a_i); line 5: F; line 6: U, the k
    indices of the greedy diverse subset; line 7: n_g achieved goals; line 8: their Eq. (6)
    scores sum_{i in U} psi(s_i, a_i)^T phi(s_phi_i, g_j) and the top k_g of them.
    phi sees the state the critic's reading gives it (``phi_state``): s_i ("current") or
    s'_i ("next", the s'_i of Eq. (6)), so each term is the critic's own Q(s_i, g_j, a_i).
    """
    if not agent.successor:
        raise ValueError("ESM scores goals with psi and phi: it needs the successor critic (--critic successor)")
    ep, t = buffer.sample_transitions(n, rng)
    obs, action = buffer.obs[ep, t], buffer.actions[ep, t]
    phi_obs = buffer.obs[ep, t + 1] if agent.settings.phi_state == "next" else obs
    psi = _psi(agent, obs, action)
    F = matching.similarity_matrix(psi)
    U = matching.select_diverse(F, k)
    candidates = buffer.sample_achieved_goals(n_g, rng)
    scores = eq6_scores(agent, phi_obs[U], psi[U], candidates)
    if start_obs is not None:  # esm-relative (this repository's variant): minus |U| Q(s_0, g_j)
        q_start = np.mean([agent.q_value(np.repeat(s0[None], n_g, axis=0), candidates) for s0 in start_obs], axis=0)
        scores = scores - len(U) * q_start
    chosen = matching.select_goals(scores, k_g)
    return dict(ep=ep, t=t, psi=psi, F=F, U=U, candidates=candidates, scores=scores, chosen=chosen,
                goals=candidates[chosen])


def eq6_scores(agent, phi_states, psi_U, candidates) -> np.ndarray:
    """Eq. (6) per candidate goal on the deep critic: score_j = sum_{i in U} psi_i^T phi(s_i, g_j),
    with phi(s_i, g_j) from the critic's phi head for every pair of a state phi sees for U
    (``phi_states``, k x obs_dim) and a candidate (``candidates``, n_g x goal_dim); (n_g,)."""
    k, n_g = len(psi_U), len(candidates)
    phi_UG = _phi(agent, np.repeat(phi_states, n_g, axis=0), np.tile(candidates, (k, 1)))  # pair (i, j): row i n_g + j
    return matching.goal_scores(psi_U, phi_UG.reshape(k, n_g, -1))


def _psi(agent, obs, action) -> np.ndarray:
    """psi(s, a) of the successor critic for raw observations and actions, shape (B, d)."""
    with torch.no_grad():
        o = agent.tensor(agent.obs_norm.normalize(obs))
        return agent.critic.psi(o, agent.tensor(action)).cpu().numpy()


def _phi(agent, obs, goal) -> np.ndarray:
    """phi(s, g) of the successor critic for raw observations and goals, shape (B, d)."""
    with torch.no_grad():
        return agent.critic.phi(*agent.inputs(obs, goal)).cpu().numpy()


class ESMSelector(WarmupSelector):
    """ESM (Alg. 3): every cycle, the k_g goals of Alg. 2; each rollout pursues one of them,
    drawn uniformly (without replacement while there are enough)."""

    name = "esm"

    def select(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        c = self.config
        G = successor_matching(buffer, agent, rng, c.n, c.k, c.n_g, c.k_g)["goals"]
        E = len(desired_goals)
        return G[rng.choice(len(G), size=E, replace=E > len(G))]


# ----- OMEGA ---------------------------------------------------------------------
# Constants of the reference implementation of OMEGA, spitis/mrl (Pitis et al. 2020):
# mrl/modules/density.py (RawKernelDensity), mrl/modules/curiosity.py
# (AchievedGoalCuriosity, CuriosityAlphaMixtureModule), mrl/configs/continuous_off_policy.py.
KDE_KERNEL = "gaussian"        # RawKernelDensity(kernel='gaussian')
KDE_BANDWIDTH = 0.1            # RawKernelDensity(bandwidth=0.1), on goals standardised by the KDE samples
KDE_SAMPLES = 10_000           # RawKernelDensity(samples=10000): achieved goals per refit
KDE_STD_EPS = 1e-4             # RawKernelDensity: std + 1e-4 in the standardisation
KDE_RTOL = 1e-3                # ours: scikit-learn's relative tolerance, 6x faster, log-density error < 1e-3
DG_SAMPLES = 1000              # CuriosityAlphaMixtureModule: desired goals in the p_dg fit
MIXTURE_BETA = -3.0            # curiosity_beta = -3: alpha = 1 / max(beta + KL(p_dg || p_ag), 1)
CUTOFF_INITIAL = -3.0          # initial_cutoff = -3 (initial and highest cutoff), in mrl's -1/0 returns
CUTOFF_STEP = 1.0              # the cutoff moves by 1 per adjustment, in mrl's -1/0 returns
CUTOFF_WINDOW = 10             # successes_deque(maxlen=10): rollouts behind one adjustment
CUTOFF_SUCCESS = (0.3, 0.7)    # cutoff_success_threshold: raise it at <= 0.3, lower it at >= 0.7
CUTOFF_FLOOR_HORIZON = 0.8     # min_min_cutoff: the value of a goal 0.8 * max_steps away


def to_unit_return(value: float, gamma: float) -> float:
    """An mrl value (reward -1 per step, V = -(1 - gamma^T) / (1 - gamma)) in this package's
    0/1 returns (V = gamma^T): the map is affine, V = 1 + (1 - gamma) * V_mrl."""
    return 1.0 + (1.0 - gamma) * value


def mixture_alpha(log_p_dg: np.ndarray, log_p_ag: np.ndarray, beta: float = MIXTURE_BETA) -> float:
    """OMEGA's probability of pursuing the desired goal, alpha = 1 / max(beta + KL, 1) in (0, 1],
    with KL(p_dg || p_ag) estimated as mean(log p_dg - log p_ag) over desired-goal samples."""
    kl = float(np.mean(log_p_dg) - np.mean(log_p_ag))
    return 1.0 / max(beta + kl, 1.0)


def lowest_density_achievable(log_density: np.ndarray, q: np.ndarray, cutoff: float) -> int:
    """OMEGA's pick: the lowest-density candidate among those with Q >= cutoff; when none
    clears the cutoff, the candidate with the highest Q (mrl scores those by -1e-8 * Q)."""
    log_density, q = np.asarray(log_density, float), np.asarray(q, float)
    if log_density.shape != q.shape or log_density.ndim != 1 or log_density.size == 0:
        raise ValueError(f"log_density {log_density.shape} and q {q.shape} must be equal non-empty 1-D arrays")
    viable = q >= cutoff
    if not viable.any():
        return int(np.argmax(q))
    return int(np.argmin(np.where(viable, log_density, np.inf)))


class GoalDensity:
    """A kernel density model (scikit-learn's KernelDensity) of goals in a standardised goal
    space: by default the mean and std of the goals it is fitted on (mrl's RawKernelDensity),
    or those of ``frame``, another GoalDensity (for p_dg in the space of p_ag)."""

    def __init__(self, goals: np.ndarray, frame: "GoalDensity | None" = None):
        goals = np.asarray(goals, dtype=float)
        if goals.ndim != 2 or len(goals) == 0:
            raise ValueError(f"goals must be a non-empty (B, goal_dim) array, got shape {goals.shape}")
        self.mean = goals.mean(axis=0) if frame is None else frame.mean
        self.std = goals.std(axis=0) + KDE_STD_EPS if frame is None else frame.std
        self.kde = KernelDensity(kernel=KDE_KERNEL, bandwidth=KDE_BANDWIDTH, rtol=KDE_RTOL)
        self.kde.fit(self.standardise(goals))

    def standardise(self, goals) -> np.ndarray:
        return (np.asarray(goals, dtype=float) - self.mean) / self.std

    def log_density(self, goals) -> np.ndarray:
        """log p(g) in the standardised goal space, shape (B,)."""
        return self.kde.score_samples(self.standardise(goals))


class OMEGASelector(WarmupSelector):
    """OMEGA (Pitis et al. 2020): each rollout pursues, with probability ``alpha``, its
    desired goal (if that clears the achievability cutoff), and otherwise the lowest-density
    achievable goal among n_g achieved goals sampled from the buffer.

    Every cycle the achieved-goal KDE is refitted on the buffer. Achievability is
    Q(s_0, g, pi(s_0, g)) >= cutoff from the first observation s_0 of the rollout that will
    pursue g (as mrl does; it matters where the start is random, as on Fetch), or, when no
    ``start_obs`` is given, from the start of the latest stored episode. The cutoff adapts to the
    behaviour-goal success of the last ``CUTOFF_WINDOW`` rollouts as in mrl, the constants
    translated to 0/1 returns by ``to_unit_return``.
    """

    name = "omega"

    def __init__(self, config=None):
        super().__init__(config)
        self.cutoff = self.highest_cutoff
        self.lowest_seen = self.highest_cutoff  # mrl's min_cutoff: the lowest Q seen, floored
        self.adjusted_at = 0  # episodes in the buffer when the cutoff last moved

    @property
    def highest_cutoff(self) -> float:
        return to_unit_return(CUTOFF_INITIAL, self.config.gamma)

    @property
    def step(self) -> float:
        """CUTOFF_STEP in 0/1 returns: (1 - gamma) * CUTOFF_STEP."""
        return (1.0 - self.config.gamma) * CUTOFF_STEP

    def floor(self, max_steps: int) -> float:
        """mrl's min_min_cutoff in 0/1 returns: gamma ** (0.8 * max_steps)."""
        return self.config.gamma ** (CUTOFF_FLOOR_HORIZON * max_steps)

    def adapt_cutoff(self, buffer, q: np.ndarray) -> None:
        """mrl's dynamic cutoff: after CUTOFF_WINDOW new rollouts, lower it by one step if
        their behaviour success is >= 0.7, raise it (at most to the initial value) if <= 0.3."""
        floor = self.floor(buffer.max_steps)
        self.lowest_seen = max(floor, min(float(np.min(q)), self.lowest_seen))
        if buffer.n_added - self.adjusted_at < CUTOFF_WINDOW:
            return
        last = (buffer.n_added - 1 - np.arange(CUTOFF_WINDOW)) % buffer.capacity
        rate = float(buffer.behavior_success[last].mean())
        if rate >= CUTOFF_SUCCESS[1]:
            self.cutoff, self.adjusted_at = max(self.lowest_seen, self.cutoff - self.step), buffer.n_added
        elif rate <= CUTOFF_SUCCESS[0]:
            self.cutoff = max(min(self.highest_cutoff, self.cutoff + self.step), floor)
            self.adjusted_at = buffer.n_added

    def inspect(self, desired_goals, buffer, agent, rng, start_obs=None) -> dict:
        """One OMEGA selection with every intermediate: the KDE, the candidates per rollout
        (E, n_g, goal_dim), their log densities and Q-values, alpha, the picks and goals."""
        E, n_g = len(desired_goals), self.config.n_g
        density = GoalDensity(buffer.sample_achieved_goals(KDE_SAMPLES, rng))
        dg = buffer.desired_goal[rng.integers(len(buffer), size=DG_SAMPLES)]
        alpha = mixture_alpha(GoalDensity(dg, frame=density).log_density(dg), density.log_density(dg))
        candidates = buffer.sample_achieved_goals(E * n_g, rng)
        if agent.successor and agent.settings.phi_state == "next":
            raise ValueError("OMEGA's cutoff reads Q(s_0, g, pi(s_0, g)) before the rollout's first step, which "
                             "the next-state reading of phi cannot compute: use --phi-state current with --goals omega")
        if start_obs is None:
            start_obs = buffer.obs[(buffer.n_added - 1) % buffer.capacity, 0][None].repeat(E, axis=0)
        start_obs = np.asarray(start_obs, dtype=np.float32)
        if start_obs.shape != (E, buffer.obs.shape[-1]):
            raise ValueError(f"start_obs must be (E, obs_dim) = ({E}, {buffer.obs.shape[-1]}), got {start_obs.shape}")
        q = agent.q_value(np.repeat(start_obs, n_g, axis=0), candidates)
        q_desired = agent.q_value(start_obs, desired_goals)
        self.adapt_cutoff(buffer, q)
        log_density = density.log_density(candidates).reshape(E, n_g)
        candidates, q = candidates.reshape(E, n_g, -1), q.reshape(E, n_g)
        picks = np.array([lowest_density_achievable(log_density[i], q[i], self.cutoff) for i in range(E)])
        pursue_desired = (rng.random(E) < alpha) & (q_desired >= self.cutoff)
        goals = np.where(pursue_desired[:, None], desired_goals, candidates[np.arange(E), picks])
        return dict(density=density, candidates=candidates, log_density=log_density, q=q, alpha=alpha,
                    cutoff=self.cutoff, picks=picks, pursue_desired=pursue_desired, goals=goals)

    def select(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        return self.inspect(desired_goals, buffer, agent, rng, start_obs)["goals"]

    def state_dict(self) -> dict:
        return {"cutoff": self.cutoff, "lowest_seen": self.lowest_seen, "adjusted_at": self.adjusted_at}

    def load_state_dict(self, state: dict) -> None:
        self.cutoff, self.lowest_seen, self.adjusted_at = state["cutoff"], state["lowest_seen"], state["adjusted_at"]


class ESMRelativeSelector(ESMSelector):
    """esm-relative: THIS REPOSITORY'S VARIANT, NOT THE PAPER'S METHOD. Eq. (6) scores each
    candidate by the Q summed over U, which favours goals reachable from everywhere, the start
    included; this variant scores sum_{i in U} Q(s_i, g) - |U| Q(s_0, g), the value from U
    beyond what the start already has, so goals the agent already reaches from its own start
    (s_0: the rollouts' first observations) score low and goals at the frontier high."""

    name = "esm-relative"

    def select(self, desired_goals, buffer, agent, rng, start_obs=None) -> np.ndarray:
        c = self.config
        if start_obs is None:
            start_obs = buffer.obs[(buffer.n_added - 1) % buffer.capacity, :1]
        G = successor_matching(buffer, agent, rng, c.n, c.k, c.n_g, c.k_g, start_obs=np.asarray(start_obs))["goals"]
        E = len(desired_goals)
        return G[rng.choice(len(G), size=E, replace=E > len(G))]


SELECTORS = {"her": HERSelector, "achieved": AchievedSelector, "omega": OMEGASelector, "esm": ESMSelector,
             "esm-relative": ESMRelativeSelector}


def _settings(config):
    """``config``, or the TrainConfig defaults when none is given."""
    if config is None:
        from .config import TrainConfig

        return TrainConfig()
    return config


def make_selector(name: str, config=None):
    """The selector registered under ``name`` (``--goals``), with the settings of ``config``
    (n, k, k_g, n_g, selector_warmup, gamma; the TrainConfig defaults when None)."""
    if name not in SELECTORS:
        raise ValueError(unknown_name("goal selector", name, SELECTORS))
    return SELECTORS[name](config)
