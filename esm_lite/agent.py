"""DDPG for goal-conditioned tasks, with the UVFA critic of Fig. 1(a) or the
goal-reaching successor critic of Fig. 1(c), Q(s, g, a) = psi(s, a)^T phi(., g) (Eq. (2)).

Actor pi(s, g) and critic Q(s, g, a) read normalised observations and goals. The TD
target treats reaching the goal as the end of the (relabelled) episode,

    y = r + gamma * (1 - r) * Q'(s', g, pi'(s', g)),

so every return lies in [0, 1] (the reward is 1 once, at the step the goal is reached,
Sec. III-A) and the target is clipped to that reachable range. Target networks follow
the online ones by Polyak averaging, after every update or, with ``target_update=cycle``,
once after each cycle's updates (the DDPG+HER baseline's schedule).

Two options from TD3 (Fujimoto et al. 2018), off by default and on in the maze defaults
(``twin_q``): clipped double Q, two critics whose smaller target Q is the bootstrap (the
actor follows the first), and target policy smoothing (``target_noise``).

The successor critic is trained as Alg. 1 lines 12-17: theta_1 (psi) and theta_2 (phi)
take turns, each on its own minibatch, each step's gradient bounded in norm by
``grad_clip`` (the paper's "constrained update"); the actor follows Eq. (5).

Which state phi sees (``phi_state``): Eq. (2) writes phi(s', g) with s' the next state, and
the text also writes phi(s, g); the paper notes that with s' "we can not directly apply
Eq.(2) online". Both readings are implemented:
- ``current``: Q(s, g, a) = psi(s, a)^T phi(s, g), computable anywhere, like a bilinear
  value network; the bootstrap Q(s', g, a') uses phi(s', g).
- ``goal`` (this repository's variant, not the paper's): Q(s, g, a) = psi(s, a)^T phi(g), the
  successor-feature form in which all that depends on the state and action is in psi, so
  psi cannot collapse onto one direction while phi carries the state (as measured with
  ``current`` on the mazes: data/RESULTS.md).
- ``next``: Q(s, g, a) = psi(s, a)^T phi(s', g), the paper's notation, computable only on
  stored transitions (s, a, s'); the bootstrap Q(s', g, a') needs the state after s', and
  uses the *stored* one, s'' (s' itself at the end of an episode). That s'' follows the
  behaviour action taken at s', not a' = pi'(s', g): an off-policy bias the current-state
  reading does not have. Acting never needs Q, so the rollout policy is unaffected.

The default is ``current``, from the measurement of `python -m esm_lite reproduce critics` (fetch-reach,
HER, 5,000 env steps, seeds 0-2): the current-state reading reached test success 0.9 in
every seed, the next-state reading stayed at 0-0.1. A likely reason: with phi(s', g) of the
stored s', the actor's gradient of Eq. (5) flows only through psi(s, a) and ignores that
the action is what produces s'.
"""
from __future__ import annotations

import copy
from functools import partial

import colorednoise
import numpy as np
import torch
from torch import nn

from .matching import spread
from .normalizer import Normalizer


def scaled(x: torch.Tensor, factor: float) -> torch.Tensor:
    """x * factor; x itself when factor is 1 (exactly the same numbers, one operation fewer)."""
    return x if factor == 1.0 else x * factor


def unscaled(x: torch.Tensor, factor: float) -> torch.Tensor:
    """x / factor; x itself when factor is 1 (exactly the same numbers, one operation fewer)."""
    return x if factor == 1.0 else x / factor


def mlp(n_in: int, n_out: int, hidden: int, layers: int, layer_norm: bool = False) -> nn.Sequential:
    """``layers`` hidden ReLU layers of width ``hidden`` (each with a LayerNorm before its
    ReLU when ``layer_norm``), then a linear output."""
    mods, d = [], n_in
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), *([nn.LayerNorm(hidden)] if layer_norm else []), nn.ReLU()]
        d = hidden
    mods.append(nn.Linear(d, n_out))
    return nn.Sequential(*mods)


class Actor(nn.Module):
    """pi(s, g) = max_action * tanh(MLP([s, g]))."""

    def __init__(self, obs_dim, goal_dim, act_dim, hidden, layers, max_action=1.0):
        super().__init__()
        self.net = mlp(obs_dim + goal_dim, act_dim, hidden, layers)
        self.max_action = max_action

    def forward(self, obs, goal):
        return scaled(torch.tanh(self.net(torch.cat([obs, goal], dim=-1))), self.max_action)


class UVFACritic(nn.Module):
    """Fig. 1(a): one monolithic network Q(s, g, a)."""

    def __init__(self, obs_dim, goal_dim, act_dim, hidden, layers, max_action=1.0, layer_norm=False,
                 bound: float | None = None):
        """``bound``: None, an unbounded linear output (DDPG+HER); a number B, Q = B * sigmoid(.)
        in [0, B], bounded as the successor critic's cosine is (the ``uvfa_output`` setting)."""
        super().__init__()
        self.net = mlp(obs_dim + goal_dim + act_dim, 1, hidden, layers, layer_norm)
        self.max_action, self.bound = max_action, bound

    def forward(self, obs, goal, action, phi_obs=None):
        """Q(s, g, a); ``phi_obs`` is ignored (it exists for the successor critic)."""
        x = torch.cat([obs, goal, unscaled(action, self.max_action)], dim=-1)
        q = self.net(x).squeeze(-1)
        return q if self.bound is None else self.bound * torch.sigmoid(q)

    def halves(self) -> tuple[list, list]:
        """The parameters of the lower and the upper half of the network's linear layers (for
        ``uvfa_groups`` 2: two blocks stepped in turn, as psi and phi)."""
        linears = [m for m in self.net if isinstance(m, nn.Linear)]
        cut = len(linears) // 2
        lower = {id(p) for m in linears[:cut] for p in m.parameters()}
        params = list(self.net.parameters())
        return [p for p in params if id(p) in lower], [p for p in params if id(p) not in lower]


class SuccessorCritic(nn.Module):
    """Fig. 1(c), Eq. (2): Q(s, g, a) = psi(s, a)^T phi(s_phi, g).

    ``psi_net`` (theta_1) maps (s, a) to the d-dimensional successor feature psi(s, a);
    ``phi_net`` (theta_2) maps (s_phi, g) to the d-dimensional goal-reaching feature. Which
    state s_phi is, the current or the next one, is the ``phi_state`` setting (DDPG).

    The decomposition is not unique (psi * c, phi / c give the same Q; Sec. V-B), and the
    raw inner product diverged under TD here (fetch-reach, lr 1e-3: the critic loss grew to
    10-50 within 1,500 updates, with or without gradient clipping; the cause is not
    established: a plausible one is that a step of one head moves Q in proportion to the other
    head's norm, which grows). With ``unit_features`` (this package's addition, not the
    paper's) both heads are projected onto the unit sphere, so Q is a cosine in [-1, 1].
    """

    def __init__(self, obs_dim, goal_dim, act_dim, hidden, layers, dim, max_action=1.0,
                 unit_features=True, layer_norm=False, phi_sees_state=True):
        super().__init__()
        self.psi_net = mlp(obs_dim + act_dim, dim, hidden, layers, layer_norm)
        self.phi_net = mlp((obs_dim if phi_sees_state else 0) + goal_dim, dim, hidden, layers, layer_norm)
        self.max_action, self.unit_features, self.phi_sees_state = max_action, unit_features, phi_sees_state

    def _head(self, x):
        return nn.functional.normalize(x, dim=-1) if self.unit_features else x

    def psi(self, obs, action):
        """The successor feature psi(s, a) of Eq. (1), shape (B, d)."""
        return self._head(self.psi_net(torch.cat([obs, unscaled(action, self.max_action)], dim=-1)))

    def phi(self, obs, goal):
        """The goal-reaching feature phi(s, g), shape (B, d); phi(g) when it sees no state."""
        return self._head(self.phi_net(torch.cat([obs, goal], dim=-1) if self.phi_sees_state else goal))

    def forward(self, obs, goal, action, phi_obs):
        """Q(s, g, a) = psi(s, a)^T phi(phi_obs, g), shape (B,)."""
        return (self.psi(obs, action) * self.phi(phi_obs, goal)).sum(-1)


class Minibatch:
    """A minibatch's tensors, each made once: its states normalised by the agent's observation
    normaliser, its goals by the goal normaliser, the rest (actions, rewards) as they are. Within
    ``DDPG.update`` one Minibatch per minibatch is shared by the target, the critic steps and the
    actor step, which all see the same normalisers; it also keeps phi(s, g) from a psi step for the
    phi step on the same minibatch (``DDPG.critic_loss``), which the psi step does not change."""

    STATES = ("obs", "next_obs", "next2_obs", "n_obs")

    def __init__(self, agent: "DDPG", batch: dict):
        self.agent, self.batch, self.made, self.phi = agent, batch, {}, {}

    def __getitem__(self, key: str) -> torch.Tensor:
        if key not in self.made:
            x = self.batch[key]
            if key in self.STATES:
                x = self.agent.obs_norm.normalize(x)
            elif key == "goal":
                x = self.agent.goal_norm.normalize(x)
            self.made[key] = self.agent.tensor(x)
        return self.made[key]


def resolve_device(device: str) -> str:
    """``auto``: cuda where torch sees a GPU, else cpu; ``cuda`` where there is none is an error."""
    if device not in ("auto", "cpu", "cuda"):
        raise ValueError(f"--device must be auto, cpu or cuda, got {device!r}")
    if device == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda: torch sees no CUDA GPU here (no GPU, or a CPU build of torch); "
                         "use --device cpu or --device auto")
    return device


def explore(action: np.ndarray, rng: np.random.Generator, noise_eps: float, random_eps: float,
            max_action: float = 1.0, noise: np.ndarray | None = None) -> np.ndarray:
    """Table II's exploration around a batch of policy actions (n, act_dim): Gaussian noise of std
    ``noise_eps`` (a fraction of the action range), clipped to it, and with probability
    ``random_eps`` a uniformly random action instead. ``noise``: this step's standard-normal
    draws, one per action entry (a row of ``exploration_noise``, coloured along the episode);
    default fresh white draws from ``rng``."""
    m = max_action
    if noise is None:
        noise = rng.standard_normal(action.shape)
    elif noise.shape != action.shape:
        raise ValueError(f"noise has shape {noise.shape}, the actions {action.shape}: one draw per action entry")
    action = np.clip(action + noise_eps * m * noise, -m, m)
    random_action = rng.uniform(-m, m, size=action.shape)
    use_random = rng.random(action.shape[0]) < random_eps
    return np.where(use_random[:, None], random_action, action).astype(np.float32)


def exploration_noise(beta: float, episodes: int, steps: int, act_dim: int, rng: np.random.Generator) -> np.ndarray:
    """Standard-normal exploration noise of shape (steps, episodes, act_dim), coloured along the
    steps: its power spectrum falls as 1/f^beta (Eberhard et al., "Pink noise is all you need",
    ICLR 2023; drawn by the ``colorednoise`` package). beta 0 is white noise, independent per
    step (Table II's); 1 pink; 2 red, whose steps add up to a random walk, so that a policy
    that barely moves still wanders far from its start. Each series has unit variance about its
    own mean along the episode (colorednoise's convention, as the pink-noise paper's); the mean is
    a random offset per episode, so the per-step std across episodes is a little above 1 (about
    1.04 pink, 1.15 red at 600 steps). ``explore`` scales it by noise_eps."""
    if beta < 0:
        raise ValueError(f"noise beta {beta} < 0: use 0 (white), 1 (pink) or 2 (red)")
    noise = colorednoise.powerlaw_psd_gaussian(beta, (episodes, act_dim, steps), random_state=rng)
    return np.ascontiguousarray(noise.transpose(2, 0, 1))


class DDPG:
    """Actor, critic, their targets, optimisers and the observation/goal normalisers."""

    def __init__(self, obs_dim: int, goal_dim: int, act_dim: int, settings, max_action: float = 1.0):
        """``settings``: a TrainConfig (hidden, layers, learning rates, gamma, polyak,
        action_l2, noise_eps, random_eps are read from it)."""
        s = self.settings = settings
        self.act_dim, self.max_action = act_dim, max_action
        self.device = torch.device(resolve_device(getattr(s, "device", "cpu")))
        self.obs_norm, self.goal_norm = Normalizer(obs_dim), Normalizer(goal_dim)
        self.actor = Actor(obs_dim, goal_dim, act_dim, s.hidden, s.layers, max_action)
        self.critic = self.make_critic(obs_dim, goal_dim, act_dim)
        self.actor_target = Actor(obs_dim, goal_dim, act_dim, s.hidden, s.layers, max_action)
        self.critic_target = self.make_critic(obs_dim, goal_dim, act_dim)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        critics = [self.critic]
        if s.twin_q:  # TD3's clipped double Q: a second critic, the target is the smaller of the two
            self.critic2 = self.make_critic(obs_dim, goal_dim, act_dim)
            self.critic2_target = self.make_critic(obs_dim, goal_dim, act_dim)
            self.critic2_target.load_state_dict(self.critic2.state_dict())
            critics.append(self.critic2)
        self.critics = critics
        for net in [self.actor, self.actor_target, self.critic_target, *critics,
                    *([self.critic2_target] if s.twin_q else [])]:
            net.to(self.device)
        # Adam with its multi-tensor ("foreach") kernels: the same arithmetic as the per-tensor loop,
        # in one call per step instead of one per tensor (torch picks them by itself only on GPUs)
        adam = partial(torch.optim.Adam, foreach=True)
        self.actor_opt = adam(self.actor.parameters(), lr=s.actor_lr)
        if self.successor and getattr(s, "successor_joint", 0):  # both blocks in one step
            self.critic_opt = adam([p for c in critics for p in c.parameters()], lr=s.critic_lr)
        elif self.successor:  # one optimiser per block, so each step moves only its block
            self.psi_opt = adam(self.block_parameters("psi"), lr=s.critic_lr)
            self.phi_opt = adam(self.block_parameters("phi"), lr=s.critic_lr)
        elif getattr(s, "uvfa_groups", 1) == 2:  # the UVFA critic's two halves, as psi and phi
            self.groups = dict(zip(("lower", "upper"), self.critic.halves()))
            self.lower_opt = adam(self.groups["lower"], lr=s.critic_lr)
            self.upper_opt = adam(self.groups["upper"], lr=s.critic_lr)
        else:
            self.critic_opt = adam([p for c in critics for p in c.parameters()], lr=s.critic_lr)
        self.shared: dict = {}  # within update: id of each minibatch -> its Minibatch

    @property
    def optimizer_names(self) -> tuple:
        """The critic's optimisers, by attribute name (for checkpoints)."""
        if self.successor and not getattr(self.settings, "successor_joint", 0):
            return ("psi_opt", "phi_opt")
        if not self.successor and getattr(self.settings, "uvfa_groups", 1) == 2:
            return ("lower_opt", "upper_opt")
        return ("critic_opt",)

    def block_parameters(self, block: str) -> list:
        """The parameters of one successor block (theta_1 "psi" or theta_2 "phi"), of every critic."""
        return [p for c in self.critics for p in getattr(c, f"{block}_net").parameters()]

    def make_critic(self, obs_dim, goal_dim, act_dim) -> nn.Module:
        s = self.settings
        hidden = getattr(s, "critic_hidden", 0) or s.hidden
        if s.critic == "successor":
            return SuccessorCritic(obs_dim, goal_dim, act_dim, hidden, s.layers, s.successor_dim,
                                   self.max_action, bool(s.unit_features), bool(s.layer_norm),
                                   phi_sees_state=s.phi_state != "goal")
        bound = self.max_return if getattr(s, "uvfa_output", "linear") == "sigmoid" else None
        return UVFACritic(obs_dim, goal_dim, act_dim, hidden, s.layers, self.max_action, bool(s.layer_norm), bound)

    @property
    def successor(self) -> bool:
        return self.settings.critic == "successor"

    @property
    def batches_per_update(self) -> int:
        """Minibatches one update takes: UVFA one; the successor critic ``successor_batches``
        (2: its two blocks one each, as Alg. 1; 1: both the same one)."""
        return self.settings.successor_batches if self.successor else 1

    # ----- acting -----------------------------------------------------------------
    def inputs(self, obs, goal):
        """Normalised torch tensors of observations and goals."""
        return self.tensor(self.obs_norm.normalize(obs)), self.tensor(self.goal_norm.normalize(goal))

    def tensor(self, x) -> torch.Tensor:
        """``x`` as a float32 tensor on the agent's device."""
        return torch.as_tensor(x, dtype=torch.float32, device=self.device)

    def act(self, obs, goal, rng: np.random.Generator | None = None, actor: nn.Module | None = None,
            noise: np.ndarray | None = None) -> np.ndarray:
        """pi(s, g) for a batch (of ``actor``, default the agent's own); with ``rng``, the
        exploration of Table II: Gaussian noise, and with probability ``random_eps`` a
        uniformly random action instead. ``noise``: this step's standard-normal draws, one per
        action entry (a row of ``exploration_noise``, coloured along the episode); default
        fresh white draws from ``rng``."""
        with torch.no_grad():
            action = (actor or self.actor)(*self.inputs(obs, goal)).cpu().numpy()
        if rng is None:
            return action
        return explore(action, rng, self.settings.noise_eps, self.settings.random_eps, self.max_action, noise)

    def policy_snapshot(self):
        """``act`` with a copy of the actor as it is now, for rollouts that step while updates
        change the actor (``--overlap``); the normalisers change only when episodes are stored."""
        return partial(self.act, actor=copy.deepcopy(self.actor))

    def q_value(self, obs, goal, action=None, phi_obs=None) -> np.ndarray:
        """Q(s, g, a), with a = pi(s, g) when no action is given. For the successor critic
        ``phi_obs`` is the state phi sees (default: ``obs``, the current-state reading)."""
        with torch.no_grad():
            o, g = self.inputs(obs, goal)
            a = self.actor(o, g) if action is None else self.tensor(action)
            o_phi = o if phi_obs is None else self.tensor(self.obs_norm.normalize(phi_obs))
            return self.critic(o, g, a, o_phi).cpu().numpy()

    # ----- learning ---------------------------------------------------------------
    def minibatch(self, batch: dict) -> Minibatch:
        """``batch``'s tensors: within ``update`` the one Minibatch its steps share, else a new one."""
        return self.shared.get(id(batch)) or Minibatch(self, batch)

    def phi_inputs(self, batch: dict) -> tuple:
        """Normalised states phi sees in Q(s, .) and in the bootstrap Q(s', .), by ``phi_state``."""
        if self.successor and self.settings.phi_state == "next":
            keys = ("next_obs", "next2_obs")
        else:
            keys = ("obs", "next_obs")
        t = self.minibatch(batch)
        return tuple(t[k] for k in keys)

    @property
    def max_return(self) -> float:
        """Top of the reachable return range: 1 when success ends the episode, else 1/(1-gamma)."""
        return 1.0 if self.settings.terminal_on_success else 1.0 / (1.0 - self.settings.gamma)

    def target_action(self, o2, g) -> torch.Tensor:
        """pi'(s', g), with TD3's target policy smoothing when ``target_noise`` > 0: clipped
        Gaussian noise (std ``target_noise``, at most 2.5 std) on the action, as a fraction of
        the action range."""
        action = self.actor_target(o2, g)
        sigma = self.settings.target_noise
        if sigma > 0:
            noise = (torch.randn_like(action) * sigma).clamp(-2.5 * sigma, 2.5 * sigma)
            action = (action + noise * self.max_action).clamp(-self.max_action, self.max_action)
        return action

    def td_target(self, batch: dict) -> torch.Tensor:
        """Eq. (3)'s target, clipped to the reachable return range [0, max_return]:
        y = r + gamma (1 - r) Q'(s', g, pi'(s', g)) when success ends the episode, else
        y = r + gamma Q'(s', g, pi'(s', g)). With ``n_step`` > 1, over the next m <= n steps:
        y = sum_k gamma^(k-1) r_k A_(k-1) + gamma^m A_m Q'(s_(t+m), g, pi'(s_(t+m), g)), where
        A_k = prod_(j<=k) (1 - r_j) when success ends the episode (else 1)."""
        if getattr(self.settings, "n_step", 1) > 1:
            return self.n_step_target(batch)
        with torch.no_grad():
            t = self.minibatch(batch)
            q_next = self.target_q(t["next_obs"], t["goal"], self.phi_inputs(batch)[1])
            r = t["reward"]
            alive = 1.0 - r if self.settings.terminal_on_success else torch.ones_like(r)
            return (r + self.settings.gamma * alive * q_next).clamp(0.0, self.max_return)

    def target_q(self, o2, g, phi_next=None) -> torch.Tensor:
        """Q'(s', g, pi'(s', g)) of the target critic (with ``twin_q``, the smaller of the two),
        from normalised inputs."""
        a2 = self.target_action(o2, g)
        q_next = self.critic_target(o2, g, a2, phi_next)
        if self.settings.twin_q:
            q_next = torch.minimum(q_next, self.critic2_target(o2, g, a2, phi_next))
        return q_next

    def n_step_target(self, batch: dict) -> torch.Tensor:
        """``td_target`` for ``n_step`` > 1, from the minibatch's n_rewards, n_len, n_obs. For the
        successor critic the bootstrap is psi'(s_(t+m), a')^T phi'(s_(t+m), g) (the current-state
        reading; phi'(g) with ``phi_state`` goal): the same scalar target, so psi and phi each
        step on it as on Eq. (3)'s."""
        if self.successor and self.settings.phi_state == "next":
            raise ValueError("the n-step target with --phi-state next would need phi at s_(t+n+1): "
                             "use --phi-state current or goal, or --n-step 1")
        if "n_obs" not in batch:
            raise ValueError(f"this agent's TD target is over n_step = {self.settings.n_step} steps: sample its "
                             "minibatches with buffer.sample(..., n_step=config.n_step)")
        with torch.no_grad():
            t = self.minibatch(batch)
            o_n = t["n_obs"]
            q_next = self.target_q(o_n, t["goal"], o_n)
            r, m = t["n_rewards"], t["n_len"]
            steps = torch.arange(r.shape[1], dtype=r.dtype, device=r.device)
            r = r * (steps < m[:, None])  # the rewards within the episode
            gamma = self.settings.gamma
            if self.settings.terminal_on_success:
                alive = torch.cumprod(1.0 - r, dim=1)  # A_k: no success in steps 1..k
                before = torch.cat([torch.ones_like(r[:, :1]), alive[:, :-1]], dim=1)
                after = alive[:, -1]
            else:
                before, after = torch.ones_like(r), torch.ones_like(m)
            returns = (gamma ** steps * r * before).sum(dim=1)
            return (returns + gamma ** m * after * q_next).clamp(0.0, self.max_return)

    def critic_loss(self, batch: dict, y: torch.Tensor | None = None, block: str | None = None) -> torch.Tensor:
        """Squared TD error of Eq. (3) (with ``twin_q``, the mean over both critics); ``y``: the
        batch's ``td_target`` where it is known already. ``block``: the successor block ("psi" or
        "phi") that this loss steps; the other head is then computed without a gradient, as the
        step leaves it where it is, and a phi step reuses the phi(s, g) of a psi step on the same
        minibatch within ``update`` (the psi step does not move phi). The numbers are those of
        the whole critic's forward pass."""
        t = self.minibatch(batch)
        o, g, a, phi_obs = t["obs"], t["goal"], t["action"], self.phi_inputs(batch)[0]
        y = self.td_target(batch) if y is None else y
        if not self.successor or block not in ("psi", "phi"):
            return sum(((c(o, g, a, phi_obs) - y) ** 2).mean() for c in self.critics) / len(self.critics)
        qs = []
        for i, c in enumerate(self.critics):
            if block == "psi":  # phi with its graph, kept for the phi step on this minibatch
                phi = t.phi[i] = c.phi(phi_obs, g)
                qs.append((c.psi(o, a) * phi.detach()).sum(-1))
            else:
                with torch.no_grad():
                    psi = c.psi(o, a)
                phi = t.phi.pop(i) if i in t.phi else c.phi(phi_obs, g)
                qs.append((psi * phi).sum(-1))
        return sum(((q - y) ** 2).mean() for q in qs) / len(self.critics)

    def actor_loss(self, batch: dict) -> torch.Tensor:
        """-Q(s, g, pi(s, g)) plus the action L2 penalty: Eq. (5) for either critic (for the
        successor critic, phi(s, g), which does not depend on the action, without a gradient)."""
        t = self.minibatch(batch)
        o, g = t["obs"], t["goal"]
        action = self.actor(o, g)
        penalty = self.settings.action_l2 * (unscaled(action, self.max_action) ** 2).mean()
        phi_obs = self.phi_inputs(batch)[0]
        if self.successor:
            with torch.no_grad():
                phi = self.critic.phi(phi_obs, g)
            return -(self.critic.psi(o, action) * phi).sum(-1).mean() + penalty
        return -self.critic(o, g, action, phi_obs).mean() + penalty

    def block_step(self, block: str, batch: dict, y: torch.Tensor | None = None) -> float:
        """One constrained step of one successor block ("psi": theta_1, "phi": theta_2) on the
        TD error of Eq. (3), its gradient clipped to norm ``grad_clip``; returns the loss.
        ``y``: the batch's ``td_target`` where it is known already. With ``uvfa_groups`` 2 the
        blocks are the UVFA critic's halves, "lower" and "upper"."""
        if block in ("lower", "upper"):
            opt, params = getattr(self, f"{block}_opt"), self.groups[block]
        else:
            opt, params = {"psi": self.psi_opt, "phi": self.phi_opt}[block], self.block_parameters(block)
        loss = self.critic_loss(batch, y, block)
        for critic in self.critics:
            critic.zero_grad()
        # the gradient of this block only: the other block's backward pass is never run
        for p, g in zip(params, torch.autograd.grad(loss, params)):
            p.grad = g
        torch.nn.utils.clip_grad_norm_(params, self.settings.grad_clip, foreach=True)
        opt.step()
        return loss.item()

    def update(self, *batches: dict) -> dict:
        """One update, then the target update. UVFA: a critic step (bounded by ``grad_clip``
        with ``clip_uvfa``) and an actor step on one minibatch. Successor (Alg. 1 lines
        11-17): a psi step on the first minibatch, a phi step on the second (on the first
        with ``successor_batches`` 1), then the actor step (Eq. (5)) on the first. The factor
        settings of docs/results/fig3.md: ``uvfa_groups`` 2 steps the UVFA critic's two halves in
        turn (as psi and phi); ``successor_joint`` 1 steps psi and phi together (as UVFA). With
        ``precision`` "bf16" the update runs under ``torch.autocast`` (products in bfloat16, the
        losses and the weights in float32)."""
        if len(batches) != self.batches_per_update:
            raise ValueError(f"this critic updates on {self.batches_per_update} minibatches, got {len(batches)}")
        self.shared = {id(b): Minibatch(self, b) for b in batches}  # each minibatch's tensors, made once
        bf16 = getattr(self.settings, "precision", "fp32") == "bf16"  # the products in bfloat16 (autocast)
        try:
            with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=bf16):
                return self._update(batches)
        finally:
            self.shared = {}

    def _update(self, batches) -> dict:
        """The body of ``update``."""
        joint = self.successor and getattr(self.settings, "successor_joint", 0)
        if not self.successor and getattr(self.settings, "uvfa_groups", 1) == 2:
            y = self.td_target(batches[0]) if self.settings.target_noise == 0 else None
            critic_loss = (self.block_step("lower", batches[0], y) + self.block_step("upper", batches[0], y)) / 2
        elif self.successor and not joint:  # with successor_batches 1, both block steps on the one minibatch
            y = None
            if len(batches) == 1 and self.settings.target_noise == 0:
                y = self.td_target(batches[0])  # the target nets do not move between the two steps
            critic_loss = (self.block_step("psi", batches[0], y) + self.block_step("phi", batches[-1], y)) / 2
        else:
            loss = self.critic_loss(batches[0])
            self.critic_opt.zero_grad()
            loss.backward()
            if self.settings.clip_uvfa or joint:  # the bound each successor block's step has
                torch.nn.utils.clip_grad_norm_([p for c in self.critics for p in c.parameters()],
                                               self.settings.grad_clip, foreach=True)
            self.critic_opt.step()
            critic_loss = loss.item()
        actor_loss = self.actor_loss(batches[0])
        self.actor_opt.zero_grad()
        actor_loss.backward(inputs=list(self.actor.parameters()))  # dQ/da only: no critic weight gradients
        self.actor_opt.step()
        if self.settings.target_update == "update":
            self.update_targets()
        return {"critic_loss": critic_loss, "actor_loss": actor_loss.item()}

    def update_targets(self) -> None:
        """Polyak averaging: target <- polyak * target + (1 - polyak) * online."""
        with torch.no_grad():
            pairs = [(self.actor, self.actor_target), (self.critic, self.critic_target)]
            if self.settings.twin_q:
                pairs.append((self.critic2, self.critic2_target))
            for net, target in pairs:
                t_params, params = list(target.parameters()), list(net.parameters())
                torch._foreach_lerp_(t_params, params, 1.0 - self.settings.polyak)

    # ----- checkpoints ------------------------------------------------------------
    def state_dict(self) -> dict:
        names = ("actor", "critic", "actor_target", "critic_target", "actor_opt") + self.optimizer_names
        names += ("critic2", "critic2_target") if self.settings.twin_q else ()
        state = {k: getattr(self, k).state_dict() for k in names}
        state.update(obs_norm=self.obs_norm.state_dict(), goal_norm=self.goal_norm.state_dict())
        return state

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            getattr(self, k).load_state_dict(v)
        for name in ("actor_opt",) + self.optimizer_names:  # checkpoints from before foreach=True carry None
            for group in getattr(self, name).param_groups:
                group["foreach"] = True


def psi_spread(agent: DDPG, buffer, n: int = 256, rng: np.random.Generator | None = None) -> dict:
    """How much psi(s, a) of ``agent``'s successor critic varies over ``n`` transitions drawn
    from ``buffer`` (default rng: seed 0, so the training stream is untouched):
    ``matching.spread`` of their psi rows (percentiles of F, effective rank of Psi)."""
    if not agent.successor:
        raise ValueError("psi_spread needs the successor critic (--critic successor); the UVFA critic has no psi")
    ep, t = buffer.sample_transitions(n, rng or np.random.default_rng(0))
    with torch.no_grad():
        o = agent.tensor(agent.obs_norm.normalize(buffer.obs[ep, t]))
        psi = agent.critic.psi(o, agent.tensor(buffer.actions[ep, t])).cpu().numpy()
    return spread(psi)
