"""Behaviour-goal selectors: which goal each rollout pursues (Alg. 1 line 3, Alg. 3).

Every selector has one method, ``behavior_goals(desired_goals, buffer, agent, rng)``,
called once per cycle with the desired goals of that cycle's rollouts (E, goal_dim); it
returns the E behaviour goals they pursue.
"""
from __future__ import annotations

import numpy as np


class HERSelector:
    """HER: every rollout pursues its own desired goal (Sec. V-B)."""

    name = "her"

    def behavior_goals(self, desired_goals: np.ndarray, buffer, agent, rng) -> np.ndarray:
        return np.array(desired_goals, dtype=np.float32, copy=True)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


SELECTORS = {"her": HERSelector}


def make_selector(name: str, config=None):
    """The selector registered under ``name`` (``--goals``)."""
    if name not in SELECTORS:
        raise ValueError(f"unknown goal selector {name!r}; choose one of: {', '.join(SELECTORS)}")
    return SELECTORS[name]()
