"""Frames of the tasks as PNGs in data/renders/, for machines without an OpenGL backend.

    MUJOCO_GL=osmesa python benchmarks/renders.py      # Debian: apt-get install libosmesa6

Writes data/renders/tasks.png (each task at reset seed 0: the Fetch scene from the front
and above, the mazes straight from above), data/renders/fetch-reach-trained.png (a strip of
one deterministic episode, from reset seed 10,000, of a UVFA+HER agent trained here for 5,000 env steps, seed 0) and
data/renders/provenance.json (command, commit, machine, backend, wall-clock).
"""
from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from esm_lite import render
from esm_lite.config import TrainConfig
from esm_lite.runs import git_commit, invocation, machine_info
from esm_lite.successor import load_run
from esm_lite.tasks import get_task
from esm_lite.train import train

OUT = Path(__file__).resolve().parents[1] / "data" / "renders"
TASKS = ("fetch-push", "fetch-pick-place-air", "fetch-stack2", "point-smaze", "ant-umaze")


def main() -> int:
    if "MUJOCO_GL" not in os.environ:
        sys.exit("set MUJOCO_GL=osmesa (apt-get install libosmesa6) or MUJOCO_GL=egl")
    start = time.perf_counter()
    OUT.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(TASKS), figsize=(3.2 * len(TASKS), 2.8))
    for ax, name in zip(axes, TASKS):
        env = get_task(name).make_env()
        env.reset(seed=0)
        ax.imshow(render.frame(env, name))
        ax.set_title(f"{name} (reset seed 0)", fontsize=9)
        ax.axis("off")
        env.close()
    fig.tight_layout()
    fig.savefig(OUT / "tasks.png", dpi=100)
    plt.close(fig)

    run_dir = Path(tempfile.mkdtemp(prefix="esm-render-")) / "reach"
    train(TrainConfig.for_task("fetch-reach", steps=5000, seed=0), run_dir, progress_bar=False)
    _, agent, _ = load_run(run_dir)
    policy = lambda obs: agent.act(obs["observation"][None], obs["desired_goal"][None])[0]  # noqa: E731
    frames = render.episode("fetch-reach", policy, seed=10_000, every=5)
    fig = render.strip(frames, "fetch-reach: a UVFA+HER agent trained here for 5,000 env steps (seed 0), "
                               "one deterministic episode from reset seed 10,000; red: the desired goal")
    fig.savefig(OUT / "fetch-reach-trained.png", dpi=100)
    plt.close(fig)
    record = {"command": invocation(), "commit": git_commit(), "machine": machine_info(),
              "MUJOCO_GL": os.environ["MUJOCO_GL"], "wall_s": round(time.perf_counter() - start, 1),
              "files": ["tasks.png", "fetch-reach-trained.png"],
              "reached": [bool(done) for _, _, done in frames][-1]}
    (OUT / "provenance.json").write_text(json.dumps(record, indent=2))
    print(f"wrote {OUT}/tasks.png and fetch-reach-trained.png in {record['wall_s']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
