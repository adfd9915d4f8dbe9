"""Benchmarks of the DDPG+HER foundation; prints measured figures (not a test).

    python benchmarks/foundation.py reach        # fetch-reach, UVFA, 3 seeds, 5,000 steps
    python benchmarks/foundation.py umaze        # point-umaze, UVFA, 100,000 steps
    python benchmarks/foundation.py umaze --critic successor   # the same with the successor Q-net
    python benchmarks/foundation.py push         # fetch-push, 300,000 steps, 1 seed (long: run with nohup)
    python benchmarks/foundation.py throughput   # training env steps/s against env and update costs

Runs are written under data/benchmarks/TASK/uvfa-her/seedK/ (with their config.json
provenance) and resumed if they exist, so an interrupted benchmark continues.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from esm_lite.config import TrainConfig
from esm_lite.figures import steps_to
from esm_lite.tasks import get_task
from esm_lite.train import Run, make_agent, read_progress, train

DATA = Path(__file__).resolve().parents[1] / "data" / "benchmarks"


def run_or_resume(task: str, seed: int, **settings) -> list[dict]:
    """Train (or finish) data/benchmarks/TASK/uvfa-her/seedK and return its rows."""
    config = TrainConfig.for_task(task, seed=seed, **settings)
    out = DATA / task / f"{config.critic}-{config.goals}" / f"seed{seed}"
    run = Run(out)
    done = run.exists() and run.progress_path.exists() and read_progress(run.progress_path) \
        and read_progress(run.progress_path)[-1]["env_steps"] >= config.steps
    if not done:
        train(config, out, resume=run.exists(), progress_bar=sys.stderr.isatty())
    return read_progress(run.progress_path)


def first_reaching(rows: list[dict], level: float):
    hit = [r for r in rows if r["test_success"] >= level]
    return (hit[0]["env_steps"], hit[0]["wall_s"]) if hit else (None, None)


def report_seeds(task: str, rows_by_seed: dict, levels=(0.5, 0.9)) -> None:
    for seed, rows in rows_by_seed.items():
        parts = []
        for level in levels:
            steps, wall = first_reaching(rows, level)
            parts.append(f">={level}: " + (f"{steps:,.0f} steps, {wall:.1f} s" if steps else "not reached"))
        print(f"{task} seed {seed}: " + "; ".join(parts) + f"; final {rows[-1]['test_success']:.2f} "
              f"at {rows[-1]['env_steps']:,.0f} steps, run {rows[-1]['wall_s']:.1f} s")
    n = min(len(r) for r in rows_by_seed.values())
    steps = np.array([r["env_steps"] for r in next(iter(rows_by_seed.values()))[:n]])
    values = np.array([[r["test_success"] for r in rows[:n]] for rows in rows_by_seed.values()])
    for level in levels:
        print(f"{task}: median over {len(rows_by_seed)} seeds reaches {level} at {steps_to(steps, values, level)} steps")


def reach(seeds=(0, 1, 2), critic="uvfa") -> None:
    report_seeds("fetch-reach", {s: run_or_resume("fetch-reach", s, steps=5000, critic=critic) for s in seeds})


def umaze(seeds=(0, 1, 2), critic="uvfa") -> None:
    report_seeds("point-umaze", {s: run_or_resume("point-umaze", s, steps=100_000, critic=critic) for s in seeds})


def push() -> None:
    rows = run_or_resume("fetch-push", 0, steps=300_000)
    for mark in (50_000, 100_000, 150_000, 200_000, 250_000, 300_000):
        row = min(rows, key=lambda r: abs(r["env_steps"] - mark))
        print(f"fetch-push seed 0: test success {row['test_success']:.2f} at {row['env_steps']:,.0f} steps "
              f"({row['wall_s'] / 60:.1f} min)")
    report_seeds("fetch-push", {0: rows}, levels=(0.5, 0.8))


def env_step_rate(task_name: str, seconds: float = 3.0) -> float:
    """Random-action env steps per second of one environment."""
    env = get_task(task_name).make_env()
    env.reset(seed=0)
    env.action_space.seed(0)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        n += 1
        if terminated or truncated:
            env.reset()
    return n / (time.perf_counter() - start)


def update_cost(config: TrainConfig, env, n: int = 200) -> float:
    """Seconds per agent update on random minibatches of the task's shapes."""
    agent = make_agent(config, env)
    space = env.observation_space
    rng = np.random.default_rng(0)
    B, od, gd = config.batch_size, space["observation"].shape[0], space["desired_goal"].shape[0]

    def batch():
        return {"obs": rng.normal(size=(B, od)), "next_obs": rng.normal(size=(B, od)),
                "next2_obs": rng.normal(size=(B, od)), "goal": rng.normal(size=(B, gd)),
                "action": rng.uniform(-1, 1, (B, agent.act_dim)).astype(np.float32),
                "reward": (rng.random(B) < 0.3).astype(np.float32)}

    batches = [[batch() for _ in range(agent.batches_per_update)] for _ in range(n)]
    for b in batches[:10]:
        agent.update(*b)
    start = time.perf_counter()
    for b in batches:
        agent.update(*b)
    return (time.perf_counter() - start) / n


def throughput(task_name: str = "fetch-push", steps: int = 5000) -> None:
    torch.set_num_threads(1)
    config = TrainConfig.for_task(task_name, steps=steps, seed=0)
    env = get_task(task_name).make_env()
    rate = env_step_rate(task_name)
    cost = update_cost(config, env)
    out = Path("/tmp") / f"esm-throughput-{task_name}-{time.time_ns()}"
    rows = read_progress(train(config, out, progress_bar=False).progress_path)
    wall, env_steps, updates = rows[-1]["wall_s"], rows[-1]["env_steps"], rows[-1]["updates"]
    test_steps = len(rows) * config.n_test_episodes * env.spec.max_episode_steps
    floor = env_steps / rate + updates * cost + test_steps / rate
    print(f"{task_name}: random-action env rate {rate:,.0f} steps/s; bare update {cost * 1e3:.2f} ms "
          f"({config.hidden}x{config.layers}, batch {config.batch_size})")
    print(f"{task_name}: training {env_steps:,.0f} env steps + {updates:,.0f} updates + {test_steps:,.0f} "
          f"evaluation steps in {wall:.1f} s = {env_steps / wall:,.0f} env steps/s")
    print(f"{task_name}: the sum of bare costs is {floor:.1f} s; training takes {wall / floor:.2f}x that "
          f"(1.00 = no overhead beyond stepping the env and updating)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("which", choices=["reach", "umaze", "push", "throughput"])
    parser.add_argument("--task", default="fetch-push", help="task of the throughput benchmark")
    parser.add_argument("--critic", default="uvfa", choices=("uvfa", "successor"), help="critic of reach and umaze")
    args = parser.parse_args()
    if args.which == "throughput":
        throughput(args.task)
    elif args.which == "push":
        push()
    else:
        {"reach": reach, "umaze": umaze}[args.which](critic=args.critic)
