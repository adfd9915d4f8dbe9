"""Fetch tasks of the paper that gymnasium-robotics does not register, built on its own
Fetch model and classes (no new physics):

- ``FetchPickAndPlaceAirEnv`` (``ESMLite/FetchPickAndPlaceAir-v0``): FetchPickAndPlace with
  every desired goal 0.2-0.45 m above the table, the hard variant of the OMEGA paper (Pitis
  et al. 2020); gymnasium-robotics puts half of its goals on the table and the rest 0-0.45 m
  above it.
"""
from __future__ import annotations

import gymnasium as gym

AIR_HEIGHT = (0.2, 0.45)  # metres above the table, the range of every desired goal
AIR_ID = "ESMLite/FetchPickAndPlaceAir-v0"


def _pick_and_place_class():
    from gymnasium_robotics.envs.fetch.pick_and_place import MujocoFetchPickAndPlaceEnv

    return MujocoFetchPickAndPlaceEnv


class FetchPickAndPlaceAirEnv(_pick_and_place_class()):
    """FetchPickAndPlace-v4 whose desired goal is always in the air, AIR_HEIGHT above the table."""

    def _sample_goal(self):
        goal = self.initial_gripper_xpos[:3] + self.np_random.uniform(-self.target_range, self.target_range, size=3)
        goal += self.target_offset
        goal[2] = self.height_offset + self.np_random.uniform(*AIR_HEIGHT)
        return goal.copy()


def register() -> None:
    """Register this module's environments with gymnasium (again is harmless)."""
    if AIR_ID not in gym.registry:
        gym.register(AIR_ID, entry_point=f"{__name__}:FetchPickAndPlaceAirEnv", max_episode_steps=50,
                     kwargs={"reward_type": "sparse"})
