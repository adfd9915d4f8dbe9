"""Benchmarks of the DDPG+HER foundation; prints measured figures (not a test).

    python benchmarks/foundation.py reach        # fetch-reach, UVFA, seeds 0-2, 5,000 steps
    python benchmarks/foundation.py umaze        # point-umaze, UVFA, seeds 0-4, 40,000 steps, the maze defaults
    python benchmarks/foundation.py umaze --critic successor   # the same with the successor Q-net
    python benchmarks/foundation.py push         # fetch-push, 300,000 steps, 1 seed (long: run with nohup)
    python benchmarks/foundation.py push-large   # fetch-push at the published result's scale, 3 seeds (for a GPU machine)
    python benchmarks/foundation.py throughput   # training env steps/s against env and update costs: --num-envs 1, 2, 2 with --overlap 1
    python benchmarks/foundation.py race         # fetch-reach: wall-clock to 0.9, esm_lite beside SB3 TD3+HER
    python benchmarks/foundation.py costs        # seconds per 1,000 env steps of training, per task and critic

reach, umaze and push are sweep declarations (``esm_lite.sweep.Sweep``): each prints the
``python -m esm_lite sweep`` command it equals, runs what is not finished into
data/benchmarks/TASK/CRITIC-her/seedK/ (umaze: CRITIC-her_noise_beta=1.0, the default of now named, beside the
stored white-noise runs in CRITIC-her_n_step=16 and 1-step runs in CRITIC-her_n_step=1; continuing interrupted
runs), then prints the
``python -m esm_lite report`` table of that folder.
"""
from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np
import torch

from esm_lite.config import TrainConfig
from esm_lite.sweep import Sweep
from esm_lite.tasks import get_task
from esm_lite.train import make_agent, read_progress, train

DATA = Path(__file__).resolve().parents[1] / "data" / "benchmarks"
REPORT_SEEDS = (0, 1, 2, 3, 4)  # the maze defaults were tuned on seeds 100-102, never on these


# fetch-push at the scale of the published single-machine result (spitis/mrl: about 0.85 test success at 250k
# env steps), as far as esm_lite's settings can state it: 8 environments in subprocesses stepping while the
# updates run, batch 2000 every 2 env steps, 3x512 critic with LayerNorm, action L2 0.01 on the -1/0 scale (0.0002
# on returns in [0, 1]), 20 % random actions, 10k random initial steps, targets at 0.05 every 10 updates (about
# 0.995 per update), half future and 30 % buffer-wide achieved goals in the relabelling mix. About 40 times the
# gradient compute per env step of the defaults: some 10 hours per run on this 2-core CPU (not run here), minutes
# of updates on a GPU (--device auto picks it).
PUSH_LARGE = dict(episodes_per_cycle=8, num_envs=8, overlap=1, updates_per_step=0.5, batch_size=2000, hidden=512,
                  layer_norm=1, action_l2=0.0002, random_eps=0.2, random_steps=10_000, polyak=0.995,
                  relabel_prob=0.5, relabel_other=0.3, eval_every=5000)


def sweeps(critic: str = "uvfa") -> dict[str, Sweep]:
    """The benchmarks as sweep declarations (each one ``python -m esm_lite sweep`` command)."""
    return {
        "push-large": Sweep(str(DATA / "fetch-push" / "large-scale"),
                            dict(task="fetch-push", critic=critic, steps=300_000, **PUSH_LARGE), seeds=(0, 1, 2)),
        "reach": Sweep(str(DATA / "fetch-reach"), dict(task="fetch-reach", critic=critic, steps=5000)),
        "umaze": Sweep(str(DATA / "point-umaze"), dict(task="point-umaze", critic=critic, steps=40_000, noise_beta=1.0),
                       seeds=REPORT_SEEDS),
        "push": Sweep(str(DATA / "fetch-push"), dict(task="fetch-push", critic=critic, steps=300_000), seeds=(0,)),
    }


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
                "reward": (rng.random(B) < 0.3).astype(np.float32),
                **({"n_obs": rng.normal(size=(B, od)), "n_len": np.full(B, config.n_step),  # the n-step target's inputs
                    "n_rewards": (rng.random((B, config.n_step)) < 0.05).astype(np.float32)} if config.n_step > 1 else {})}

    batches = [[batch() for _ in range(agent.batches_per_update)] for _ in range(n)]
    for b in batches[:10]:
        agent.update(*b)
    start = time.perf_counter()
    for b in batches:
        agent.update(*b)
    return (time.perf_counter() - start) / n


def throughput(task_name: str = "fetch-push", steps: int = 5000, num_envs=(1, 2), overlap: bool = True) -> None:
    """Training env steps per second against the bare costs (env step, update), for each
    --num-envs (1: in this process; N: N environments in subprocesses), and for each N > 1
    also with --overlap 1 (the next cycle's rollouts stepping while this cycle's updates run)."""
    torch.set_num_threads(1)
    env = get_task(task_name).make_env()
    rate = env_step_rate(task_name)
    per_cycle = TrainConfig.for_task(task_name).episodes_per_cycle  # --overlap needs all of a cycle's rollouts at once
    variants = [(n, 0) for n in num_envs] + [(n, 1) for n in num_envs if overlap and 1 < n == per_cycle]
    for n_envs, lap in variants:
        config = TrainConfig.for_task(task_name, steps=steps, seed=0, num_envs=n_envs, overlap=lap)
        cost = update_cost(config, env)
        out = Path("/tmp") / f"esm-throughput-{task_name}-{time.time_ns()}"
        rows = read_progress(train(config, out, progress_bar=False).progress_path)
        wall, env_steps, updates = rows[-1]["wall_s"], rows[-1]["env_steps"], rows[-1]["updates"]
        test_steps = len(rows) * config.n_test_episodes * env.spec.max_episode_steps
        floor = env_steps / rate + updates * cost + test_steps / rate
        print(f"{task_name} --num-envs {n_envs}{' --overlap 1' if lap else ''}: random-action env rate {rate:,.0f} steps/s (one env); bare update "
              f"{cost * 1e3:.2f} ms ({config.hidden}x{config.layers}, batch {config.batch_size})")
        print(f"  training {env_steps:,.0f} env steps + {updates:,.0f} updates + {test_steps:,.0f} "
              f"evaluation steps in {wall:.1f} s = {env_steps / wall:,.0f} env steps/s")
        print(f"  the sum of bare costs (one env, stepped in turn, then the updates: no overlap) is {floor:.1f} s; "
              f"training takes {wall / floor:.2f}x that")


def costs(tasks=("point-smaze", "ant-umaze", "fetch-reach", "fetch-push", "fetch-pick-place", "fetch-pick-place-air",
                 "fetch-stack2"),
          critics=("uvfa", "successor")) -> None:
    """What 1,000 env steps of training cost per task at its defaults: env steps (random
    actions, one env) plus the updates the defaults make per 1,000 steps (full-length rollouts)."""
    torch.set_num_threads(1)
    print("task                  critic     env steps/s  update ms  updates/1k steps  s per 1k steps")
    for name in tasks:
        env = get_task(name).make_env()
        rate = env_step_rate(name, seconds=2.0)
        for critic in critics:
            config = TrainConfig.for_task(name, critic=critic)
            per_1k = (1000 * config.updates_per_step if config.updates_per_step > 0 else
                      1000 * config.updates_per_cycle / (config.episodes_per_cycle * env.spec.max_episode_steps))
            cost = update_cost(config, env, n=50)
            print(f"{name:21s} {critic:10s} {rate:11,.0f} {cost * 1e3:10.2f} {per_1k:17,.0f} "
                  f"{1000 / rate + per_1k * cost:15.1f}")
        env.close()


def race(seeds=(0, 1, 2), num_envs=(1, 2)) -> None:
    """Wall-clock to test success 0.9 on fetch-reach: esm_lite (UVFA, HER, task defaults) for
    each --num-envs beside stable-baselines3's TD3+HER (benchmarks/reference.py reach), run
    now, one after another on this machine; runs go to data/benchmarks/speed/."""
    import reference  # benchmarks/reference.py, beside this script

    out = DATA / "speed" / "fetch-reach"
    results = {}
    for n_envs in num_envs:
        sweep = Sweep(str(out), dict(task="fetch-reach", critic="uvfa", steps=5000, num_envs=n_envs), seeds=tuple(seeds))
        for job in sweep.jobs():
            if job.out.exists():
                shutil.rmtree(job.out)  # a race is run again, never read from an earlier session
        print(sweep.command(), flush=True)
        sweep.run(workers=1, progress_bar=False)
        results[f"esm_lite --num-envs {n_envs}"] = [read_progress(j.out / "progress.csv") for j in sweep.jobs()]
    s = reference.SETTINGS["reach"]
    sb3_runs = []
    for seed in seeds:
        run = out / "sb3-td3" / f"seed{seed}"
        reference.reference_run(s["task"], s["algo"], seed, s["steps"], s["eval_every"], s["kwargs"], run)
        sb3_runs.append(read_progress(run / "progress.csv"))
    results["stable-baselines3 TD3+HER"] = sb3_runs
    print(f"fetch-reach, seeds {list(seeds)}: wall-clock (training and evaluation) to the first test success >= 0.9")
    for name, runs in results.items():
        times = [next((r["wall_s"] for r in rows if r["test_success"] >= 0.9), None) for rows in runs]
        hit = [t for t in times if t is not None]
        print(f"  {name:28s} " + " ".join("never" if t is None else f"{t:5.1f} s" for t in times)
              + (f"   median {np.median(hit):.1f} s ({len(hit)}/{len(times)} seeds)" if hit else ""))


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("which", choices=["reach", "umaze", "push", "push-large", "throughput", "race", "costs"])
    parser.add_argument("--task", default="fetch-push", help="task of the throughput benchmark")
    parser.add_argument("--critic", default="uvfa", choices=("uvfa", "successor"), help="critic of reach, umaze and push")
    parser.add_argument("--workers", type=int, default=None, help="parallel runs (default: the number of cores)")
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 2], help="throughput and race: --num-envs values")
    parser.add_argument("--no-overlap", action="store_true", help="throughput: leave out the --overlap 1 runs")
    args = parser.parse_args()
    if args.which == "throughput":
        throughput(args.task, num_envs=args.num_envs, overlap=not args.no_overlap)
    elif args.which == "race":
        race(num_envs=args.num_envs)
    elif args.which == "costs":
        costs()
    else:
        sweep = sweeps(args.critic)[args.which]
        print(f"the same as: {sweep.command()}")
        print(sweep.run(workers=args.workers, progress_bar=sys.stderr.isatty()))
