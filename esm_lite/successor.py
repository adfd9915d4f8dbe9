"""The goal-reaching successor Q-net up close (notebook 02): exercise reference solutions
and helpers to look inside a trained critic.

- ``successor_q``       Eq. (2) from the two heads: Q = psi(s, a)^T phi(s_phi, g)
- ``bootstrap_target``  the TD target of Eq. (3) for either reading of phi, from the heads
- ``alternating_update`` Alg. 1 lines 12-17: a bounded psi step on one minibatch, then a bounded phi step
- ``plot_runs``         median and 25th-75th band of stored runs, one colour and a plain label per curve
- ``load_run``          config, agent and replay buffer of a stored run (its checkpoint)
- ``psi_similarity``    cosine similarities of psi over a batch of transitions (Sec. IV-B)
- ``psi_spread``        how much psi varies over the buffer: quantiles of F, effective rank of Psi
- ``goal_grid``         goals on a square grid in a horizontal plane
- ``phi_over_goals``    phi(s, g) for one state and many goals

The agent's own versions (``SuccessorCritic.forward``, ``DDPG.td_target``,
``DDPG.block_step``) are what training uses; the notebook checks these against them.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from .agent import psi_spread  # noqa: F401 (re-exported for the notebooks)
from .buffer import EpisodeBuffer
from .config import TrainConfig
from .matching import effective_rank, similarity_matrix  # noqa: F401
from .tasks import get_task
from .train import Run, make_agent


def successor_q(critic, obs, goal, action, phi_obs) -> torch.Tensor:
    """Eq. (2): Q(s, g, a) = sum_k psi_k(s, a) phi_k(s_phi, g), shape (B,)."""
    return (critic.psi(obs, action) * critic.phi(phi_obs, goal)).sum(dim=-1)


def bootstrap_target(agent, batch: dict, phi_state: str) -> torch.Tensor:
    """Eq. (3)'s target y = r + gamma (1 - r) psi_targ(s', a')^T phi_targ(x', g), a' = pi_targ(s', g)
    (the target networks), clipped to [0, 1]; x' = s' for the current-state reading, x' = s'' (stored) for
    the next-state one. One step and one critic: it matches ``DDPG.td_target`` of agents with
    ``n_step`` 1 and no ``twin_q`` (the fetch-reach agents of notebook 02), not the maze defaults
    (16 steps, two critics)."""
    if phi_state not in ("current", "next"):
        raise ValueError(f"phi_state must be 'current' or 'next', got {phi_state!r}")
    x_key = "next_obs" if phi_state == "current" else "next2_obs"
    with torch.no_grad():
        o2, g = agent.inputs(batch["next_obs"], batch["goal"])
        x = agent.tensor(agent.obs_norm.normalize(batch[x_key]))
        q_next = successor_q(agent.critic_target, o2, g, agent.actor_target(o2, g), x)
        r = agent.tensor(batch["reward"])
        return (r + agent.settings.gamma * (1.0 - r) * q_next).clamp(0.0, 1.0)


def alternating_update(agent, batch_1: dict, batch_2: dict) -> None:
    """The critic part of Alg. 1 (lines 12-17): one step of theta_1 (psi) on ``batch_1``, then one
    of theta_2 (phi) on ``batch_2``, each on Eq. (3)'s squared TD error against the target
    networks' fixed target, each step's gradient norm bounded by ``grad_clip`` (``DDPG.block_step``).
    The phi step's Q sees the moved psi. ``DDPG.update`` does this, then the actor and the targets."""
    agent.block_step("psi", batch_1)
    agent.block_step("phi", batch_2)


CURVE_COLORS = ("tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange", "tab:brown", "tab:gray")
"""Distinct colours for the curves of one panel, in the order ``plot_runs`` is given them."""


def plot_runs(ax, curves: dict, labels: dict, ylabel: str, colors=None, log: bool = False, ylim=None) -> None:
    """Median and 25th-75th percentile band over seeds of the runs ``labels`` names, in its order:
    ``curves`` as ``figures.load_curves`` gives them ({variant: (steps, values, n_seeds)}),
    ``labels`` {variant: plain label}, ``colors`` {variant: colour} (default CURVE_COLORS in turn);
    the legend gives each label and its number of seeds; ``ylim`` fixes the y range (e.g. (0, 1)
    for success rates, so that panels side by side share it)."""
    missing = [name for name in labels if name not in curves]
    if missing:
        raise KeyError(f"no runs named {missing}; there are {sorted(curves)}")
    for i, (name, label) in enumerate(labels.items()):
        steps, values, n = curves[name]
        color = (colors or {}).get(name, CURVE_COLORS[i % len(CURVE_COLORS)])
        lo, hi = np.percentile(values, [25, 75], axis=0)
        ax.plot(steps, np.median(values, axis=0), color=color, lw=2, label=f"{label} ({n} seed{'s' * (n != 1)})")
        ax.fill_between(steps, lo, hi, color=color, alpha=0.2)
    if log:
        ax.set_yscale("log")
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.set_xlim(left=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)


def load_run(run_dir: str | Path):
    """(config, agent, buffer) of the run in ``run_dir``, as its last checkpoint left them."""
    return load_run_counters(run_dir)[:3]


def load_run_counters(run_dir: str | Path):
    """(config, agent, buffer, counters) as ``load_run``, with the checkpoint's counters (its
    epoch, env_steps, episodes, updates): what the loaded agent was trained for."""
    run = Run(run_dir)
    state = run.load_checkpoint()
    if state is None:
        raise ValueError(f"no checkpoint.pt in {run.dir}: train the run first (checkpoints are not committed)")
    config = run.stored_config()
    env = get_task(config.task).make_env()
    agent = make_agent(config, env)
    agent.load_state_dict(state["agent"])
    space = env.observation_space
    buffer = EpisodeBuffer(state["buffer"]["n_stored"], env.spec.max_episode_steps,
                           space["observation"].shape[0], space["desired_goal"].shape[0], agent.act_dim)
    buffer.load_state_dict(state["buffer"])
    env.close()
    return config, agent, buffer, dict(state["counters"])


def psi_similarity(agent, batch: dict) -> np.ndarray:
    """F_ij = cosine(psi(s_i, a_i), psi(s_j, a_j)) over the batch's transitions, (B, B) (Sec. IV-B)."""
    with torch.no_grad():
        o = agent.tensor(agent.obs_norm.normalize(batch["obs"]))
        psi = agent.critic.psi(o, agent.tensor(batch["action"])).cpu().numpy()
    return similarity_matrix(psi)


def goal_grid(center, half_width: float, n: int) -> np.ndarray:
    """n x n goals on a square of side 2 half_width around ``center`` (x, y), at its height z; (n*n, 3)."""
    center = np.asarray(center, dtype=np.float32)
    if center.shape != (3,) or n < 2 or half_width <= 0:
        raise ValueError(f"goal_grid needs a 3-D center, n >= 2 and half_width > 0; got {center.shape}, {n}, {half_width}")
    axis = np.linspace(-half_width, half_width, n, dtype=np.float32)
    xs, ys = np.meshgrid(center[0] + axis, center[1] + axis, indexing="xy")
    return np.stack([xs.ravel(), ys.ravel(), np.full(n * n, center[2], np.float32)], axis=1)


def phi_over_goals(agent, obs, goals) -> np.ndarray:
    """phi(s, g_j) for one state ``obs`` (obs_dim,) and goals (n_g, goal_dim): (n_g, d)."""
    goals = np.asarray(goals, dtype=np.float32)
    obs = np.repeat(np.asarray(obs, dtype=np.float32)[None], len(goals), axis=0)
    with torch.no_grad():
        return agent.critic.phi(*agent.inputs(obs, goals)).cpu().numpy()
