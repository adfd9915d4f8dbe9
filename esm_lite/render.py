"""Frames of the tasks, rendered offscreen with MuJoCo (notebook 04 shows the stored PNGs).

Rendering needs an OpenGL backend without a display: ``MUJOCO_GL=osmesa`` (Debian:
``apt-get install libosmesa6``; measured here) or ``MUJOCO_GL=egl`` where a GPU driver
provides EGL. The tests never need one; ``benchmarks/renders.py`` writes the PNGs of
``data/renders/`` for machines without one.

- ``frame``   one RGB image of an environment's current state: the task's own camera, or
              straight down onto a maze
- ``episode`` the frames of one episode under a policy (a trained agent, or any function)
- ``strip``   frames side by side in one figure
"""
from __future__ import annotations

import os

import numpy as np

from .tasks import get_task


def _renderer(model, width: int, height: int):
    import mujoco

    if "MUJOCO_GL" not in os.environ:
        raise RuntimeError("rendering needs an offscreen OpenGL backend: set MUJOCO_GL=osmesa (apt-get install "
                           "libosmesa6) or MUJOCO_GL=egl before importing mujoco; the PNGs in data/renders/ need none")
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    return mujoco.Renderer(model, height, width)


def frame(env, task: str, width: int = 320, height: int = 240, renderer=None, distance: float = 1.4) -> np.ndarray:
    """(height, width, 3) uint8 image of ``env`` (a task's environment) as it is now: mazes
    straight from above over the whole map, the Fetch tasks from the front and above, from
    ``distance`` metres (1.4: the whole table and arm; 1.0: closer on the block, as the push strip)."""
    import mujoco

    t, inner = get_task(task), env.unwrapped
    model, data = inner.model, inner.data
    if renderer is None:  # a renderer of its own, closed again (its GL context freed)
        with _renderer(model, width, height) as own:
            return frame(env, task, width, height, own, distance)
    camera = mujoco.MjvCamera()
    maze_map = t.env_kwargs.get("maze_map")
    if maze_map is not None:  # the whole maze from above
        extent = max(len(maze_map), len(maze_map[0])) * t.maze_scale
        camera.lookat[:] = (0.0, 0.0, 0.0)
        camera.distance, camera.elevation, camera.azimuth = 1.25 * extent, -90.0, 90.0
    else:  # the Fetch table, from the front and above
        camera.lookat[:] = (1.3, 0.75, 0.45)
        camera.distance, camera.elevation, camera.azimuth = distance, -45.0, 135.0
        if hasattr(inner, "_render_callback"):
            inner._render_callback()  # moves the red target site to the desired goal, as env.render() does
    renderer.update_scene(data, camera=camera)
    return renderer.render().copy()


def episode(task: str, policy, seed: int = 0, every: int = 10, width: int = 320, height: int = 240,
            distance: float = 1.4) -> list:
    """Frames of one episode of ``task`` from reset ``seed``, every ``every`` steps and the last;
    ``policy(obs_dict) -> action``; ``distance``: as in ``frame``. Returns [(step, image, whether
    the goal is reached at that step)]."""
    t = get_task(task)
    env = t.make_env()
    obs, _ = env.reset(seed=seed)
    with _renderer(env.unwrapped.model, width, height) as renderer:
        frames = [(0, frame(env, task, width, height, renderer, distance), False)]
        T = env.spec.max_episode_steps
        for step in range(1, T + 1):
            obs, *_ = env.step(policy(obs))
            done = bool(t.success(obs["achieved_goal"], obs["desired_goal"]))
            if step % every == 0 or step == T or (done and t.end_on_success):
                frames.append((step, frame(env, task, width, height, renderer, distance), done))
            if done and t.end_on_success:
                break
    env.close()
    return frames


def strip(frames, title: str = "", columns: int = 6):
    """The frames of ``episode`` side by side (at most ``columns`` of them, evenly chosen)."""
    import matplotlib.pyplot as plt

    pick = np.unique(np.linspace(0, len(frames) - 1, min(columns, len(frames))).round().astype(int))
    fig, axes = plt.subplots(1, len(pick), figsize=(2.6 * len(pick), 2.3), squeeze=False)
    for ax, i in zip(axes[0], pick):
        step, image, done = frames[i]
        ax.imshow(image)
        ax.set_title(f"step {step}" + (" (goal reached)" if done else ""), fontsize=8)
        ax.axis("off")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    return fig
