"""Frames of the tasks as PNGs in data/renders/, for machines without an OpenGL backend.

    MUJOCO_GL=osmesa python benchmarks/renders.py      # Debian: apt-get install libosmesa6
    MUJOCO_GL=osmesa python benchmarks/renders.py --push RUN_DIR   # only the trained fetch-push strip

Writes data/renders/tasks.png (each task at reset seed 0: the Fetch scene from the front
and above, the mazes straight from above), data/renders/fetch-reach-trained.png (a strip of
one deterministic episode, from reset seed 10,000, of a UVFA+HER agent trained here for 5,000 env steps, seed 0) and
data/renders/provenance.json (command, commit, machine, backend, wall-clock, per file).

``--push RUN_DIR`` instead writes data/renders/fetch-push-trained.png from a fetch-push run's
checkpoint (checkpoints are not committed: the run must have been trained on this machine):
the deterministic policy is first tested from 20 reset seeds (10,000-10,019), and the strip
shows the success whose block started farthest from its goal (the longest push), with the
count on the figure.
"""
from __future__ import annotations

import argparse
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
from esm_lite.train import read_progress, train

OUT = Path(__file__).resolve().parents[1] / "data" / "renders"
TASKS = ("fetch-push", "fetch-pick-place-air", "fetch-stack2", "point-smaze", "ant-umaze")


def greedy_policy(agent):
    """obs dict -> the actor's deterministic action."""
    return lambda obs: agent.act(obs["observation"][None], obs["desired_goal"][None])[0]


def push_strip(run_dir: Path, tests: int = 20) -> dict:
    """data/renders/fetch-push-trained.png from the fetch-push run in ``run_dir``; its provenance."""
    config, agent, _ = load_run(run_dir)
    if config.task != "fetch-push":
        sys.exit(f"--push: {run_dir} is a {config.task} run; give a fetch-push run folder")
    rows = read_progress(Path(run_dir) / "progress.csv")
    task = get_task("fetch-push")
    reached, start_cm = [], []
    for k in range(tests):  # the deterministic policy from 20 fresh resets, judged at the last step as in training
        env = task.make_env()
        obs, _ = env.reset(seed=10_000 + k)
        start_cm.append(100 * float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"])))
        for _ in range(env.spec.max_episode_steps):
            obs, *_ = env.step(greedy_policy(agent)(obs))
        reached.append(bool(task.success(obs["achieved_goal"], obs["desired_goal"])))
        env.close()
    # shown: the success whose block started farthest from its goal (the longest push), else the first reset
    k = max((i for i in range(tests) if reached[i]), key=lambda i: start_cm[i], default=0)
    seed = 10_000 + k
    frames = render.episode("fetch-push", greedy_policy(agent), seed=seed, every=5, distance=1.0)
    critic = "UVFA" if config.critic == "uvfa" else "successor"
    fig = render.strip(frames, f"fetch-push: a {critic}+HER agent trained here for {int(rows[-1]['env_steps']):,} env steps "
                               f"(seed {config.seed}) succeeds from {sum(reached)} of {tests} test resets; shown: "
                               f"reset seed {seed}, block {start_cm[k]:.0f} cm from the goal (red) at the start")
    fig.savefig(OUT / "fetch-push-trained.png", dpi=100)
    plt.close(fig)
    return {"run": os.path.relpath(run_dir, OUT.parents[1]), "env_steps": int(rows[-1]["env_steps"]),
            "run_final_test_success": rows[-1]["test_success"], "test_resets": [10_000, 10_000 + tests - 1],
            "succeeded": sum(reached), "shown_reset_seed": seed,
            "block_to_goal_cm_at_start": [round(c, 1) for c in start_cm]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--push", type=Path, help="a fetch-push run folder with a checkpoint: render only its strip")
    args = parser.parse_args()
    if "MUJOCO_GL" not in os.environ:
        sys.exit("set MUJOCO_GL=osmesa (apt-get install libosmesa6) or MUJOCO_GL=egl")
    start = time.perf_counter()
    OUT.mkdir(parents=True, exist_ok=True)
    provenance = OUT / "provenance.json"
    records = json.loads(provenance.read_text()) if provenance.exists() else {}
    if "files" in records:  # the older single-record layout: one record for both files
        records = {name: {k: v for k, v in records.items() if k not in ("files", "reached") or
                          (k == "reached" and name == "fetch-reach-trained.png")} for name in records["files"]}
    base = {"command": invocation(), "commit": git_commit(), "machine": machine_info(),
            "MUJOCO_GL": os.environ["MUJOCO_GL"]}
    if args.push is not None:
        record = push_strip(args.push)
        records["fetch-push-trained.png"] = {**base, **record, "wall_s": round(time.perf_counter() - start, 1)}
        provenance.write_text(json.dumps(records, indent=2))
        print(f"wrote {OUT}/fetch-push-trained.png in {records['fetch-push-trained.png']['wall_s']} s: "
              f"{record['succeeded']} of {record['test_resets'][1] - record['test_resets'][0] + 1} test resets succeed")
        return 0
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
    frames = render.episode("fetch-reach", greedy_policy(agent), seed=10_000, every=5)
    fig = render.strip(frames, "fetch-reach: a UVFA+HER agent trained here for 5,000 env steps (seed 0), "
                               "one deterministic episode from reset seed 10,000; red: the desired goal")
    fig.savefig(OUT / "fetch-reach-trained.png", dpi=100)
    plt.close(fig)
    wall = round(time.perf_counter() - start, 1)
    records["tasks.png"] = {**base, "wall_s": wall}
    records["fetch-reach-trained.png"] = {**base, "wall_s": wall, "reached": [bool(done) for _, _, done in frames][-1]}
    provenance.write_text(json.dumps(records, indent=2))
    print(f"wrote {OUT}/tasks.png and fetch-reach-trained.png in {wall} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
