"""An episode replay buffer with HER relabelling (the ``future`` strategy).

Episode ``i`` of length ``L`` is stored as observations ``obs[i, 0..L]``, achieved goals
``ag[i, 0..L]`` (``ag[i, t]`` is phi_o(s_t)), actions ``actions[i, 0..L-1]`` and the
behaviour goal that its rollout pursued. Transition ``t`` goes from ``obs[i, t]`` to
``obs[i, t+1]`` and is rewarded on ``ag[i, t+1]`` (Sec. III-A). The buffer is FIFO over
episodes: when it is full the oldest episode is overwritten.
"""
from __future__ import annotations

import numpy as np


class EpisodeBuffer:
    """Fixed-capacity store of episodes of at most ``max_steps`` transitions."""

    def __init__(self, capacity: int, max_steps: int, obs_dim: int, goal_dim: int, act_dim: int):
        if capacity <= 0 or max_steps <= 0:
            raise ValueError(f"capacity ({capacity}) and max_steps ({max_steps}) must be positive")
        self.capacity, self.max_steps = capacity, max_steps
        self.obs = np.zeros((capacity, max_steps + 1, obs_dim), np.float32)
        self.ag = np.zeros((capacity, max_steps + 1, goal_dim), np.float32)
        self.actions = np.zeros((capacity, max_steps, act_dim), np.float32)
        self.behavior_goal = np.zeros((capacity, goal_dim), np.float32)
        self.desired_goal = np.zeros((capacity, goal_dim), np.float32)
        self.behavior_success = np.zeros(capacity, bool)
        self.length = np.zeros(capacity, np.int64)
        self.n_stored = 0  # episodes held now (<= capacity)
        self.n_added = 0  # episodes ever added; the next one goes to n_added % capacity
        self._moved = None  # (threshold, n_added when measured, per-slot flags): see moved()

    def __len__(self) -> int:
        return self.n_stored

    @property
    def n_transitions(self) -> int:
        return int(self.length[: self.n_stored].sum())

    def store_episode(self, obs, ag, actions, behavior_goal, desired_goal, behavior_success: bool) -> None:
        """Add one episode: obs (L+1, obs_dim), ag (L+1, goal_dim), actions (L, act_dim)."""
        obs, ag, actions = np.asarray(obs), np.asarray(ag), np.asarray(actions)
        L = actions.shape[0]
        if not 1 <= L <= self.max_steps or obs.shape[0] != L + 1 or ag.shape[0] != L + 1:
            raise ValueError(
                f"an episode needs 1..{self.max_steps} actions and one more observation and "
                f"achieved goal; got obs {obs.shape}, ag {ag.shape}, actions {actions.shape}"
            )
        i = self.n_added % self.capacity
        self.obs[i, : L + 1], self.ag[i, : L + 1], self.actions[i, :L] = obs, ag, actions
        self.behavior_goal[i], self.desired_goal[i] = behavior_goal, desired_goal
        self.behavior_success[i], self.length[i] = behavior_success, L
        self.n_added += 1
        self.n_stored = min(self.n_stored + 1, self.capacity)

    def sample_transitions(self, batch_size: int, rng: np.random.Generator, episode_weights=None):
        """Uniform over stored transitions (or, with ``episode_weights`` (n_stored,), each
        episode's transitions weighted by its weight): episode indices and time steps, each (B,)."""
        if self.n_stored == 0:
            raise ValueError("the buffer is empty: store an episode before sampling")
        lengths = self.length[: self.n_stored]
        mass = lengths if episode_weights is None else lengths * episode_weights
        ep = rng.choice(self.n_stored, size=batch_size, p=mass / mass.sum())
        t = np.floor(rng.random(batch_size) * lengths[ep]).astype(np.int64)
        return ep, t

    def future_steps(self, ep: np.ndarray, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """HER ``future``: for transition t, a step j uniform in [t+1, L], so ag[j] is the goal
        achieved by this transition's next state or by a later one of the same episode."""
        span = self.length[ep] - t
        return t + 1 + np.floor(rng.random(len(t)) * span).astype(np.int64)

    def sample(self, batch_size: int, rng: np.random.Generator, relabel_prob: float, task,
               relabel_other: float = 0.0, moved_weight: float = 1.0, n_step: int = 1) -> dict:
        """A minibatch with goals relabelled by ``future`` with probability ``relabel_prob``,
        with probability ``relabel_other`` by the achieved goal of a transition drawn from the
        whole buffer (spitis/mrl's ``achieved`` mix: mostly a goal this episode never reached),
        else kept as the behaviour goal; rewarded by ``task.compute_reward`` on the goals.
        Episodes whose achieved goal moved farther than ``task.distance_threshold`` (on Fetch,
        those that moved a block) are drawn ``moved_weight`` times as often as the others (a
        simple form of Zhao and Tresp's energy-based prioritisation; 1: uniform, as HER).
        With ``n_step`` > 1 the batch also holds, for the n-step TD target, ``n_rewards`` (B, n): the
        rewards of steps t+1..t+n on the batch's goal (0 past the episode's end), ``n_len`` (B,): how
        many of them lie within the episode, and ``n_obs``: the state after them (s_{t+n_len})."""
        if not (0.0 <= relabel_prob <= 1.0 and 0.0 <= relabel_other <= 1.0 - relabel_prob + 1e-12):
            raise ValueError(f"relabel_prob ({relabel_prob}) and relabel_other ({relabel_other}) must be "
                             "probabilities summing to at most 1")
        if moved_weight <= 0:
            raise ValueError(f"moved_weight must be positive, got {moved_weight}")
        weights = None
        if moved_weight != 1.0:  # (no other draws otherwise: runs without it are unchanged)
            weights = np.where(self.moved(task.distance_threshold, task.goal_blocks), moved_weight, 1.0)
        ep, t = self.sample_transitions(batch_size, rng, weights)
        future = self.future_steps(ep, t, rng)
        u = rng.random(batch_size)
        goal = np.where((u < relabel_prob)[:, None], self.ag[ep, future], self.behavior_goal[ep])
        if relabel_other > 0:  # (no extra draws otherwise: runs without it are unchanged)
            other = (u >= relabel_prob) & (u < relabel_prob + relabel_other)
            other_ep, other_t = self.sample_transitions(batch_size, rng)
            goal = np.where(other[:, None], self.ag[other_ep, other_t + 1], goal)
        ag_next = self.ag[ep, t + 1]
        extra = {}
        if n_step > 1:  # (no draws: the minibatch is the same as with n_step 1)
            n_len = np.minimum(n_step, self.length[ep] - t)
            k = np.arange(1, n_step + 1)
            steps = np.minimum(t[:, None] + k, self.length[ep][:, None])  # (B, n), repeating the last state
            ags = self.ag[ep[:, None], steps]
            rewards = task.compute_reward(ags, np.broadcast_to(goal[:, None], ags.shape))
            extra = {"n_rewards": np.where(k <= n_len[:, None], rewards, 0.0).astype(np.float32),
                     "n_len": n_len, "n_obs": self.obs[ep, t + n_len]}
        return {**extra,
            "obs": self.obs[ep, t],
            "next_obs": self.obs[ep, t + 1],
            "next2_obs": self.obs[ep, np.minimum(t + 2, self.length[ep])],  # s'', or s' at the end
            "action": self.actions[ep, t],
            "goal": goal,
            "ag_next": ag_next,
            "reward": task.compute_reward(ag_next, goal),
            "ep": ep,
            "t": t,
        }

    def goal_moved(self, threshold: float, blocks: int = 1) -> np.ndarray:
        """Per stored episode: whether its achieved goal ever got farther than ``threshold``
        from where it started (``goal_moved``); on Fetch push, whether the block moved."""
        return goal_moved(self.ag[: self.n_stored], self.length[: self.n_stored], threshold, blocks)

    def moved(self, threshold: float, blocks: int = 1) -> np.ndarray:
        """``goal_moved`` of every stored episode, kept up to date as episodes are added
        (each episode is measured once)."""
        cache = self._moved
        if cache is None or cache[0] != (threshold, blocks):
            cache = ((threshold, blocks), 0, np.zeros(self.capacity, bool))
        _, done, flags = cache
        new = [i % self.capacity for i in range(max(done, self.n_added - self.capacity), self.n_added)]
        if new:
            flags[new] = goal_moved(self.ag[new], self.length[new], threshold, blocks)
        self._moved = ((threshold, blocks), self.n_added, flags)
        return flags[: self.n_stored]

    def sample_achieved_goals(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """n achieved goals phi_o(s) drawn uniformly over the stored states (the next state of
        a uniformly drawn transition)."""
        ep, t = self.sample_transitions(n, rng)
        return self.ag[ep, t + 1].copy()

    def state_dict(self) -> dict:
        n = self.n_stored
        keep = ("obs", "ag", "actions", "behavior_goal", "desired_goal", "behavior_success", "length")
        return {"arrays": {k: getattr(self, k)[:n].copy() for k in keep},
                "n_stored": n, "n_added": self.n_added}

    def load_state_dict(self, state: dict) -> None:
        n = state["n_stored"]
        for k, v in state["arrays"].items():
            getattr(self, k)[:n] = v
        self.n_stored, self.n_added = n, state["n_added"]
        self._moved = None  # measured again from the loaded episodes


def goal_moved(ag: np.ndarray, length: np.ndarray, threshold: float, blocks: int = 1) -> np.ndarray:
    """(E,) bool: whether episode i's achieved goals ag[i, 1 .. length[i]] ever lie farther than
    ``threshold`` from ag[i, 0] (rows past an episode's length are padding and are not read);
    ``ag`` is (E, T + 1, goal_dim). With ``blocks`` > 1 the goal is that many equal parts (a
    block each, ``Task.goal_blocks``) and it moved when any one part moved farther than ``threshold``."""
    ag, length = np.asarray(ag, dtype=float), np.asarray(length)
    if ag.ndim != 3 or length.shape != ag.shape[:1] or ag.shape[-1] % blocks:
        raise ValueError(f"ag must be (E, T + 1, goal_dim) with goal_dim a multiple of blocks ({blocks}) and "
                         f"length (E,); got {ag.shape} and {length.shape}")
    parts = (ag - ag[:, :1]).reshape(*ag.shape[:2], blocks, -1)
    distance = np.linalg.norm(parts, axis=-1).max(axis=-1)  # (E, T + 1): the farthest-moved part
    inside = np.arange(ag.shape[1])[None] <= length[:, None]
    return ((distance > threshold) & inside).any(axis=1)
