"""Fetch tasks of the paper that gymnasium-robotics does not register, built on its own
Fetch model and classes (no new physics):

- ``FetchPickAndPlaceAirEnv`` (``ESMLite/FetchPickAndPlaceAir-v0``): FetchPickAndPlace with
  every desired goal 0.2-0.45 m above the table, the hard variant of the OMEGA paper (Pitis
  et al. 2020); gymnasium-robotics puts half of its goals on the table and the rest 0-0.45 m
  above it.
- ``FetchStack2Env`` (``ESMLite/FetchStack2-v0``): two blocks on the pick-and-place table; the
  desired goal (6-D) puts block 0 on the table and block 1 ``STACK_HEIGHT`` above it, and
  success is both blocks within delta_g of their targets. Its model is gymnasium-robotics'
  pick_and_place.xml with a second block and a second target site (same meshes, same robot).
"""
from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

AIR_HEIGHT = (0.2, 0.45)  # metres above the table, the range of every desired goal
AIR_ID = "ESMLite/FetchPickAndPlaceAir-v0"
STACK_ID = "ESMLite/FetchStack2-v0"
STACK_HEIGHT = 0.05  # block 1's target above block 0's: one block's height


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


def _stack2_xml() -> str:
    """pick_and_place.xml with a second block (object1) and target (target1), its includes,
    meshes and textures pointed at gymnasium-robotics' assets; written once to a temp file."""
    import gymnasium_robotics

    assets = Path(gymnasium_robotics.__file__).parent / "envs" / "assets"
    xml = (assets / "fetch" / "pick_and_place.xml").read_text()
    xml = xml.replace('meshdir="../stls/fetch"', f'meshdir="{assets / "stls" / "fetch"}"')
    xml = xml.replace('texturedir="../textures"', f'texturedir="{assets / "textures"}"')
    for name in ("shared.xml", "robot.xml"):
        xml = xml.replace(f'<include file="{name}">', f'<include file="{assets / "fetch" / name}">')
    second = """
		<body name="object1" pos="0.025 0.025 0.025">
			<joint name="object1:joint" type="free" damping="0.01"></joint>
			<geom size="0.025 0.025 0.025" type="box" condim="3" name="object1" rgba="0.2 0.4 0.9 1" mass="2"></geom>
			<site name="object1" pos="0 0 0" size="0.02 0.02 0.02" rgba="0 0 1 1" type="sphere"></site>
		</body>
		<body name="floor1" pos="0.8 0.75 0">
			<site name="target1" pos="0 0 0.5" size="0.02 0.02 0.02" rgba="0 0 1 1" type="sphere"></site>
		</body>
"""
    xml = xml.replace("\t\t<light ", second + "\t\t<light ", 1)
    if "object1:joint" not in xml or str(assets) not in xml:
        raise RuntimeError("gymnasium-robotics' pick_and_place.xml has changed; fetch-stack2 cannot be built from it")
    digest = hashlib.sha1(xml.encode()).hexdigest()[:12]  # a file per content: never rewritten under a reader
    path = Path(tempfile.gettempdir()) / f"esm_lite_fetch_stack2_{digest}.xml"
    if not path.exists():
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".xml")
        with os.fdopen(fd, "w") as fh:
            fh.write(xml)
        os.replace(tmp, path)  # atomic: workers starting together see the whole file or none
    return str(path)


def _fetch_class():
    from gymnasium_robotics.envs.fetch.fetch_env import MujocoFetchEnv

    return MujocoFetchEnv


class FetchStack2Env(_fetch_class()):
    """Two blocks to stack: block 0 onto a target on the table, block 1 onto block 0's target
    raised by STACK_HEIGHT. Observation: the pick-and-place observation of block 0, then block
    1's position, position relative to the gripper, rotation and velocities; achieved goal:
    both blocks' positions (6-D)."""

    def __init__(self, reward_type: str = "sparse", **kwargs):
        from gymnasium.utils.ezpickle import EzPickle

        initial_qpos = {"robot0:slide0": 0.405, "robot0:slide1": 0.48, "robot0:slide2": 0.0,
                        "object0:joint": [1.25, 0.53, 0.4, 1.0, 0.0, 0.0, 0.0],
                        "object1:joint": [1.25, 0.93, 0.4, 1.0, 0.0, 0.0, 0.0]}
        super().__init__(model_path=_stack2_xml(), has_object=True, block_gripper=False, n_substeps=20,
                         gripper_extra_height=0.2, target_in_the_air=False, target_offset=0.0, obj_range=0.15,
                         target_range=0.15, distance_threshold=0.05, initial_qpos=initial_qpos,
                         reward_type=reward_type, **kwargs)
        EzPickle.__init__(self, reward_type=reward_type, **kwargs)

    def _block(self, name: str, grip_pos, grip_velp, dt):
        from gymnasium_robotics.utils import rotations

        pos = self._utils.get_site_xpos(self.model, self.data, name)
        rot = rotations.mat2euler(self._utils.get_site_xmat(self.model, self.data, name))
        velp = self._utils.get_site_xvelp(self.model, self.data, name) * dt - grip_velp
        velr = self._utils.get_site_xvelr(self.model, self.data, name) * dt
        return pos.copy(), np.concatenate([pos, pos - grip_pos, rot, velp, velr])

    def _get_obs(self):
        base = super()._get_obs()  # block 0 as in pick-and-place
        dt = self.n_substeps * self.model.opt.timestep
        grip_pos = self._utils.get_site_xpos(self.model, self.data, "robot0:grip")
        grip_velp = self._utils.get_site_xvelp(self.model, self.data, "robot0:grip") * dt
        pos1, extra = self._block("object1", grip_pos, grip_velp, dt)
        return {"observation": np.concatenate([base["observation"], extra]).copy(),
                "achieved_goal": np.concatenate([base["achieved_goal"], pos1]).copy(),
                "desired_goal": self.goal.copy()}

    def _reset_sim(self):
        super()._reset_sim()  # the robot, and block 0 at least 0.1 from the gripper
        start = self.initial_gripper_xpos[:2]
        pos0 = self._utils.get_joint_qpos(self.model, self.data, "object0:joint")[:2].copy()
        xy = start
        while np.linalg.norm(xy - start) < 0.1 or np.linalg.norm(xy - pos0) < 0.1:
            xy = start + self.np_random.uniform(-self.obj_range, self.obj_range, size=2)
        qpos = self._utils.get_joint_qpos(self.model, self.data, "object1:joint")
        qpos[:2] = xy
        self._utils.set_joint_qpos(self.model, self.data, "object1:joint", qpos)
        self._mujoco.mj_forward(self.model, self.data)
        return True

    def _sample_goal(self):
        lower = self.initial_gripper_xpos[:3].copy()
        lower[:2] += self.np_random.uniform(-self.target_range, self.target_range, size=2)
        lower[2] = self.height_offset
        return np.concatenate([lower, lower + [0.0, 0.0, STACK_HEIGHT]])

    def _render_callback(self):
        sites_offset = (self.data.site_xpos - self.model.site_pos).copy()
        for i, name in enumerate(("target0", "target1")):
            site_id = self._mujoco.mj_name2id(self.model, self._mujoco.mjtObj.mjOBJ_SITE, name)
            self.model.site_pos[site_id] = self.goal[3 * i : 3 * i + 3] - sites_offset[site_id]
        self._mujoco.mj_forward(self.model, self.data)

    def _blocks_placed(self, achieved_goal, goal):
        a, g = np.asarray(achieved_goal), np.asarray(goal)
        d = np.linalg.norm((a - g).reshape(*a.shape[:-1], 2, 3), axis=-1)
        return (d <= self.distance_threshold).all(axis=-1)

    def compute_reward(self, achieved_goal, goal, info):
        placed = self._blocks_placed(achieved_goal, goal)
        if self.reward_type == "sparse":
            return -(~placed).astype(np.float32)
        return -np.linalg.norm(np.asarray(achieved_goal) - np.asarray(goal), axis=-1)

    def _is_success(self, achieved_goal, desired_goal):
        return self._blocks_placed(achieved_goal, desired_goal).astype(np.float32)


def register() -> None:
    """Register this module's environments with gymnasium (again is harmless)."""
    if AIR_ID not in gym.registry:
        gym.register(AIR_ID, entry_point=f"{__name__}:FetchPickAndPlaceAirEnv", max_episode_steps=50,
                     kwargs={"reward_type": "sparse"})
    if STACK_ID not in gym.registry:
        gym.register(STACK_ID, entry_point=f"{__name__}:FetchStack2Env", max_episode_steps=50,
                     kwargs={"reward_type": "sparse"})
