"""The goal tasks by short name, with the paper's sparse 0/1 reward (Sec. III-A).

    r = 1  if ||phi_o(s') - g||_2 <= delta_g,  else 0

gymnasium-robotics Fetch tasks give -1/0 and the mazes give 0/1; here every task
uses 0/1 from one vectorised function, ``Task.compute_reward``, which is also what
HER relabelling calls. A rollout ends when its goal is reached on the tasks marked
``end_on_success`` (the mazes: the long-horizon setting of the paper); the Fetch
tasks run their fixed 50 steps.
"""
from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, field

import gymnasium as gym
import numpy as np

from .utils import unknown_name

R, G = "r", "g"  # start and goal cells in a gymnasium-robotics maze map

U_MAZE = [
    [1, 1, 1, 1, 1],
    [1, G, 0, 0, 1],
    [1, 1, 1, 0, 1],
    [1, R, 0, 0, 1],
    [1, 1, 1, 1, 1],
]
MEDIUM_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 0, 0, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, G, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]
S_MAZE = [  # an S-shaped corridor of this repository's own: never used to tune the defaults
    [1, 1, 1, 1, 1],
    [1, R, 0, 0, 1],
    [1, 1, 1, 0, 1],
    [1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1],
    [1, 0, 0, G, 1],
    [1, 1, 1, 1, 1],
]
LARGE_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, R, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
    [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1, 0, 0, G, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]


@dataclass(frozen=True)
class Task:
    """One goal task: how to make its environment and how to score a goal."""

    name: str
    env_id: str
    distance_threshold: float  # delta_g of Sec. III-A
    end_on_success: bool  # a rollout ends when its goal is reached
    description: str
    env_kwargs: dict = field(default_factory=dict)
    train_defaults: dict = field(default_factory=dict)  # per-task overrides of TrainConfig
    critic_defaults: dict = field(default_factory=dict)  # critic -> overrides that hold with that critic only
    goal_blocks: int = 1  # the goal is this many equal parts (blocks), each to be within delta_g

    def make_env(self) -> gym.Env:
        """A fresh environment. Mazes are made continuing, so that this package, not the
        environment, decides when a rollout towards a *behaviour* goal has ended."""
        with contextlib.redirect_stderr(io.StringIO()):  # its import prints a notice about the Adroit hand tasks
            import gymnasium_robotics

        gym.register_envs(gymnasium_robotics)
        if self.env_id.startswith("ESMLite/"):
            from . import fetch_envs

            fetch_envs.register()
        return gym.make(self.env_id, **self.env_kwargs)

    @property
    def maze_scale(self) -> float:
        """Metres per maze cell (gymnasium-robotics' maze_size_scaling: 4 for the ant, 1 for the point)."""
        return 4.0 if self.env_id.startswith("AntMaze") else 1.0

    def cell_xy(self, cell: str) -> np.ndarray:
        """The x-y centre of the maze's start (``"r"``) or goal (``"g"``) cell, in the
        environment's coordinates (the map centred on the origin; resets add up to a quarter
        cell of noise)."""
        maze_map = self._maze_map()
        rows, cols, scale = len(maze_map), len(maze_map[0]), self.maze_scale
        for i, row in enumerate(maze_map):
            for j, value in enumerate(row):
                if value == cell:
                    return np.array([(j + 0.5) * scale - cols * scale / 2, rows * scale / 2 - (i + 0.5) * scale])
        raise ValueError(f"the map of {self.name!r} has no cell {cell!r}; use 'r' (start) or 'g' (goal)")

    def maze_cells(self, xy) -> np.ndarray:
        """The (row, column) of the map cell that holds each x-y point, (B, 2) -> (B, 2) ints,
        clipped to the map (the inverse of ``cell_xy``)."""
        maze_map = self._maze_map()
        rows, cols, scale = len(maze_map), len(maze_map[0]), self.maze_scale
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        j = np.clip(np.floor((xy[:, 0] + cols * scale / 2) / scale), 0, cols - 1)
        i = np.clip(np.floor((rows * scale / 2 - xy[:, 1]) / scale), 0, rows - 1)
        return np.stack([i, j], axis=1).astype(int)

    def steps_from_start(self) -> np.ndarray:
        """(rows, cols) shortest path length in cells from the start cell to every free cell of
        the map (moves between neighbouring cells), -1 on walls and unreachable cells."""
        maze_map = self._maze_map()
        free = np.array([[v != 1 for v in row] for row in maze_map])
        (start,) = [(i, j) for i, row in enumerate(maze_map) for j, v in enumerate(row) if v == R]
        distance = np.full(free.shape, -1)
        distance[start], frontier = 0, [start]
        while frontier:
            nxt = []
            for i, j in frontier:
                for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1)):
                    if 0 <= a < free.shape[0] and 0 <= b < free.shape[1] and free[a, b] and distance[a, b] < 0:
                        distance[a, b] = distance[i, j] + 1
                        nxt.append((a, b))
            frontier = nxt
        return distance

    def _maze_map(self):
        maze_map = self.env_kwargs.get("maze_map")
        if maze_map is None:
            raise ValueError(f"task {self.name!r} has no maze map; choose a maze task")
        return maze_map

    def compute_reward(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """Sparse reward of Sec. III-A, batch in, batch out: (B, goal_dim) x2 -> (B,) of 0/1."""
        achieved, desired = np.asarray(achieved), np.asarray(desired)
        if achieved.shape != desired.shape or achieved.ndim < 1:
            raise ValueError(
                f"achieved {achieved.shape} and desired {desired.shape} goals must have the "
                "same shape (..., goal_dim)"
            )
        if achieved.shape[-1] % self.goal_blocks:
            raise ValueError(f"a goal of {self.name!r} has {self.goal_blocks} equal parts; got goal_dim {achieved.shape[-1]}")
        parts = (achieved - desired).reshape(*achieved.shape[:-1], self.goal_blocks, -1)
        distance = np.linalg.norm(parts, axis=-1)  # one distance per block
        return (distance <= self.distance_threshold).all(axis=-1).astype(np.float32)

    def success(self, achieved: np.ndarray, desired: np.ndarray) -> np.ndarray:
        """The success flag: the goal is within delta_g (the reward, as booleans)."""
        return self.compute_reward(achieved, desired) > 0.5


def _maze(env_id: str, maze_map, description: str, **train_defaults) -> dict:
    return dict(
        env_id=env_id,
        distance_threshold=0.45,
        end_on_success=True,
        description=description,
        env_kwargs=dict(maze_map=maze_map, continuing_task=True, reset_target=False),
        train_defaults=train_defaults,
    )


def _fetch(env_id: str, description: str, goal_blocks: int = 1, critic_defaults: dict | None = None,
           **train_defaults) -> dict:
    return dict(
        env_id=env_id,
        distance_threshold=0.05,
        end_on_success=False,
        description=description,
        train_defaults=train_defaults,
        critic_defaults=critic_defaults or {},
        goal_blocks=goal_blocks,
    )


# The maze defaults, chosen by sweeps on point-umaze with HER and the UVFA critic on tuning
# seeds 100-102 (data/sweeps/point-umaze-tuning/, data/RESULTS.md), never on the seeds
# that report them:
# - gamma 0.99: paths of 100-300 steps; with 0.98 the return at the start is ~0.98^200 (on its
#   own no better than 0.98 on the tuning seeds; not compared again once twin_q was on).
# - twin_q (TD3's clipped double Q): without it, policies fell back into pushing against the
#   wall between start and goal, and test success jumped between 0 and 1.
# - actor_lr 3e-4 and polyak 0.98: a slower actor and targets held what was learnt (with
#   1e-3 one tuning seed's actions shrank to ~0.02 and it never left the start corridor).
# - updates_per_step 0.5: updates in proportion to env steps, the same for every selector
#   (200 updates per cycle gave selectors with short rollouts many more updates per step).
# - action_l2 0.01: with 1 the point mass barely moves, with 0.001 or 0.05 tuning seeds failed.
# - eval_every 1000: an evaluation every 1,000 env steps for every selector (the tuning runs
#   evaluated every 5 cycles; when evaluations happen does not change training).
# - n_step 16: the TD target over 16 env steps (rounds 11-12: it held point-umaze on every tuning
#   seed with UVFA, reached point-large where 1-step never did, and took the successor critic to 0.9
#   on 2 of 3 tuning seeds against 1 of 3); runs stored before it have n_step 1 in their config.
# - noise_beta 1: pink exploration noise, correlated along the episode (round 13: on the tuning maze
#   point-large 2 of 3 seeds ended at 1.0 against 1 of 3 with white noise; red noise, 2, did not hold;
#   then on seeds never tuned on, point-umaze 10 of 10 seeds ended >= 0.9 against 7 of 10); runs stored
#   before it have no noise_beta in their config (white noise, 0). ant-umaze takes it too, unmeasured there.
_MAZE_DEFAULTS = dict(episodes_per_cycle=2, cycles_per_epoch=5, eval_every=1000, updates_per_step=0.5, hidden=64,
                      action_l2=0.01, gamma=0.99, twin_q=1, actor_lr=3e-4, polyak=0.98, n_step=16, noise_beta=1.0)

TASKS: dict[str, Task] = {
    name: Task(name=name, **spec)
    for name, spec in {
        "point-umaze": _maze(
            "PointMaze_UMaze-v3", U_MAZE,
            "point mass, U-maze: fixed start, goal on the far side of the barrier",
            **_MAZE_DEFAULTS,
        ),
        "point-medium": _maze(
            "PointMaze_Medium-v3", MEDIUM_MAZE,
            "point mass, 8x8 maze: fixed start and goal in opposite corners",
            **_MAZE_DEFAULTS,
        ),
        "point-smaze": _maze(
            "PointMaze_Medium-v3", S_MAZE,
            "point mass, S-shaped corridor (5x7): fixed start and goal at its two ends (600-step episodes)",
            **_MAZE_DEFAULTS,
        ),
        "point-large": _maze(
            "PointMaze_Large-v3", LARGE_MAZE,
            "point mass, 9x12 maze: fixed start and goal in opposite corners",
            **_MAZE_DEFAULTS,
        ),
        "ant-umaze": _maze(
            "AntMaze_UMaze-v5", U_MAZE,
            "quadruped ant, U-maze: fixed start, goal at the far end of the U",
            **_MAZE_DEFAULTS,
        ),
        "fetch-reach": _fetch(
            "FetchReach-v4", "Fetch arm: move the gripper to a goal position",
            hidden=64, cycles_per_epoch=5, updates_per_cycle=80, action_l2=1.0,  # 1.0: faster than 0.1 here
        ),
        # The successor critic with one minibatch per update (the matched Fig. 3 setting): the push
        # default since round 16's held-out check, stated before its results (data/RESULTS.md): it
        # reached test success 0.9 by 150,000 steps on 3 of 3 held-out seeds (5 of 6 with seeds 0-2),
        # the matched UVFA critic on none. Runs stored before it took the UVFA critic by default.
        "fetch-push": _fetch(
            "FetchPush-v4", "Fetch arm: push a block to a goal on the table",
            critic="successor", critic_defaults={"successor": {"successor_batches": 1}},
        ),
        "fetch-pick-place": _fetch(
            "FetchPickAndPlace-v4", "Fetch arm: pick a block and place it at a goal, maybe in the air",
        ),
        "fetch-pick-place-air": _fetch(
            "ESMLite/FetchPickAndPlaceAir-v0",
            "Fetch arm: pick a block and hold it at a goal 0.2-0.45 m above the table (esm_lite.fetch_envs)",
        ),
        "fetch-stack2": _fetch(
            "ESMLite/FetchStack2-v0",
            "Fetch arm: two blocks, one on a table target and the other on top of it (esm_lite.fetch_envs)",
            goal_blocks=2,
        ),
    }.items()
}


def make_task_env(name: str) -> gym.Env:
    """A fresh environment of the task ``name``: a module-level function, so that a
    subprocess (gymnasium's AsyncVectorEnv) can make it from its name alone."""
    return get_task(name).make_env()


def get_task(name: str) -> Task:
    """The task of this short name; an unknown name is an error listing the known ones."""
    if name not in TASKS:
        raise ValueError(unknown_name("task", name, TASKS))
    return TASKS[name]


class MazeCoverage:
    """How far training has explored a maze: the map cells that any achieved goal of a
    training rollout has entered so far. ``farthest_cell``: the largest path distance from
    the start cell among them (in cells; the goal cell's is ``goal_distance``);
    ``cells_visited``: their share of the free cells."""

    def __init__(self, task: Task):
        self.task, self.distance = task, task.steps_from_start()
        self.visited = np.zeros(self.distance.shape, bool)
        self.goal_distance = int(self.distance[tuple(task.maze_cells(task.cell_xy("g"))[0])])

    def add(self, achieved_goals: np.ndarray) -> None:
        cells = self.task.maze_cells(achieved_goals)
        self.visited[cells[:, 0], cells[:, 1]] = True

    def row(self) -> dict:
        reached = self.visited & (self.distance >= 0)
        return {"farthest_cell": int(self.distance[reached].max()) if reached.any() else 0,
                "cells_visited": round(float(reached.sum() / (self.distance >= 0).sum()), 4)}
