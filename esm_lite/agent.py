"""DDPG for goal-conditioned tasks, with the UVFA critic of Fig. 1(a).

Actor pi(s, g) and critic Q(s, g, a) read normalised observations and goals. The TD
target treats reaching the goal as the end of the (relabelled) episode,

    y = r + gamma * (1 - r) * Q'(s', g, pi'(s', g)),

so every return lies in [0, 1] (the reward is 1 once, at the step the goal is reached,
Sec. III-A) and the target is clipped to that reachable range. Target networks follow
the online ones by Polyak averaging after every update.
"""
from __future__ import annotations

import numpy as np
import torch
from torch import nn

from .normalizer import Normalizer


def mlp(n_in: int, n_out: int, hidden: int, layers: int) -> nn.Sequential:
    """``layers`` hidden ReLU layers of width ``hidden``, then a linear output."""
    mods, d = [], n_in
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.ReLU()]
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
        return self.max_action * torch.tanh(self.net(torch.cat([obs, goal], dim=-1)))


class UVFACritic(nn.Module):
    """Fig. 1(a): one monolithic network Q(s, g, a)."""

    def __init__(self, obs_dim, goal_dim, act_dim, hidden, layers, max_action=1.0):
        super().__init__()
        self.net = mlp(obs_dim + goal_dim + act_dim, 1, hidden, layers)
        self.max_action = max_action

    def forward(self, obs, goal, action):
        x = torch.cat([obs, goal, action / self.max_action], dim=-1)
        return self.net(x).squeeze(-1)


class DDPG:
    """Actor, critic, their targets, optimisers and the observation/goal normalisers."""

    def __init__(self, obs_dim: int, goal_dim: int, act_dim: int, settings, max_action: float = 1.0):
        """``settings``: a TrainConfig (hidden, layers, learning rates, gamma, polyak,
        action_l2, noise_eps, random_eps are read from it)."""
        s = self.settings = settings
        self.act_dim, self.max_action = act_dim, max_action
        self.obs_norm, self.goal_norm = Normalizer(obs_dim), Normalizer(goal_dim)
        self.actor = Actor(obs_dim, goal_dim, act_dim, s.hidden, s.layers, max_action)
        self.critic = self.make_critic(obs_dim, goal_dim, act_dim)
        self.actor_target = Actor(obs_dim, goal_dim, act_dim, s.hidden, s.layers, max_action)
        self.critic_target = self.make_critic(obs_dim, goal_dim, act_dim)
        self.actor_target.load_state_dict(self.actor.state_dict())
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=s.actor_lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=s.critic_lr)

    def make_critic(self, obs_dim, goal_dim, act_dim) -> nn.Module:
        s = self.settings
        return UVFACritic(obs_dim, goal_dim, act_dim, s.hidden, s.layers, self.max_action)

    # ----- acting -----------------------------------------------------------------
    def inputs(self, obs, goal):
        """Normalised torch tensors of observations and goals."""
        return (torch.as_tensor(self.obs_norm.normalize(obs)),
                torch.as_tensor(self.goal_norm.normalize(goal)))

    def act(self, obs, goal, rng: np.random.Generator | None = None) -> np.ndarray:
        """pi(s, g) for a batch; with ``rng``, the exploration of Table II: Gaussian noise,
        and with probability ``random_eps`` a uniformly random action instead."""
        with torch.no_grad():
            action = self.actor(*self.inputs(obs, goal)).numpy()
        if rng is None:
            return action
        s, m = self.settings, self.max_action
        action = np.clip(action + s.noise_eps * m * rng.standard_normal(action.shape), -m, m)
        random_action = rng.uniform(-m, m, size=action.shape)
        use_random = rng.random(action.shape[0]) < s.random_eps
        return np.where(use_random[:, None], random_action, action).astype(np.float32)

    def q_value(self, obs, goal, action=None) -> np.ndarray:
        """Q(s, g, a), with a = pi(s, g) when no action is given."""
        with torch.no_grad():
            o, g = self.inputs(obs, goal)
            a = self.actor(o, g) if action is None else torch.as_tensor(action, dtype=torch.float32)
            return self.critic(o, g, a).numpy()

    # ----- learning ---------------------------------------------------------------
    def td_target(self, batch: dict) -> torch.Tensor:
        """y = r + gamma (1 - r) Q'(s', g, pi'(s', g)), clipped to the return range [0, 1]."""
        with torch.no_grad():
            o2, g = self.inputs(batch["next_obs"], batch["goal"])
            q_next = self.critic_target(o2, g, self.actor_target(o2, g))
            r = torch.as_tensor(batch["reward"])
            return (r + self.settings.gamma * (1.0 - r) * q_next).clamp(0.0, 1.0)

    def critic_loss(self, batch: dict) -> torch.Tensor:
        o, g = self.inputs(batch["obs"], batch["goal"])
        q = self.critic(o, g, torch.as_tensor(batch["action"]))
        return ((q - self.td_target(batch)) ** 2).mean()

    def actor_loss(self, batch: dict) -> torch.Tensor:
        """-Q(s, g, pi(s, g)) plus the action L2 penalty (Eq. (5) for either critic)."""
        o, g = self.inputs(batch["obs"], batch["goal"])
        action = self.actor(o, g)
        penalty = self.settings.action_l2 * ((action / self.max_action) ** 2).mean()
        return -self.critic(o, g, action).mean() + penalty

    def update(self, batch: dict) -> dict:
        """One critic step and one actor step on a minibatch, then the target update."""
        critic_loss = self.critic_loss(batch)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = self.actor_loss(batch)
        self.actor_opt.zero_grad()
        actor_loss.backward()
        self.actor_opt.step()
        self.update_targets()
        return {"critic_loss": critic_loss.item(), "actor_loss": actor_loss.item()}

    def update_targets(self) -> None:
        """Polyak averaging: target <- polyak * target + (1 - polyak) * online."""
        with torch.no_grad():
            for net, target in ((self.actor, self.actor_target), (self.critic, self.critic_target)):
                t_params, params = list(target.parameters()), list(net.parameters())
                torch._foreach_lerp_(t_params, params, 1.0 - self.settings.polyak)

    # ----- checkpoints ------------------------------------------------------------
    def state_dict(self) -> dict:
        names = ("actor", "critic", "actor_target", "critic_target", "actor_opt", "critic_opt")
        state = {k: getattr(self, k).state_dict() for k in names}
        state.update(obs_norm=self.obs_norm.state_dict(), goal_norm=self.goal_norm.state_dict())
        return state

    def load_state_dict(self, state: dict) -> None:
        for k, v in state.items():
            getattr(self, k).load_state_dict(v)
