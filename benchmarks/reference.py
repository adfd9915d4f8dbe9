"""A well-known library on the same tasks: stable-baselines3 DDPG/TD3 + HER; prints measured figures.

    python benchmarks/reference.py reach     # TD3+HER, SB3 defaults, normalised obs, 3 seeds, 5,000 steps
    python benchmarks/reference.py push      # DDPG+HER, the DDPG+HER baseline's settings, 1 seed, 300,000 steps

What it is for: telling a bug of esm_lite from what single-worker DDPG+HER does on these
gymnasium-robotics tasks (FetchReach-v4, FetchPush-v4, mujoco 3.11). The settings:
- reach: SB3's TD3 defaults but 3x256 networks (one update per env step, batch 256, tau 0.005, gamma 0.99),
  HER `future` with 4 sampled goals (relabel probability 0.8), observations and goals
  normalised by VecNormalize (clip 5).
- push: DDPG with 3x256 networks, lr 1e-3, batch 256, gamma 0.98, tau 0.05, Gaussian
  noise 0.2, 40 updates after every 2 episodes (0.4 updates per env step, as the
  DDPG+HER baseline with one worker), HER `future` 4, VecNormalize. SB3 has no
  random-action probability; it updates its targets after every gradient step.

Evaluation: 10 deterministic episodes every ``--eval-every`` env steps, on fixed reset seeds
(the same every time). ``wall_s`` includes evaluation, as esm_lite's does. Each run is
written, row by row, to data/benchmarks/reference/TASK/ALGO/seedK/progress.csv with a
config.json (settings, versions, commit, machine, command). A run is not resumable: a
finished one is reported, an unfinished one is started again.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from esm_lite.tasks import get_task
from esm_lite.train import git_commit, invocation, machine_info, read_progress

DATA = Path(__file__).resolve().parents[1] / "data" / "benchmarks" / "reference"
SETTINGS = {
    "reach": dict(task="fetch-reach", algo="td3", steps=5000, eval_every=500, seeds=(0, 1, 2),
                  kwargs=dict(learning_rate=1e-3, batch_size=256, tau=0.005, gamma=0.99, train_freq=1,
                              gradient_steps=1, learning_starts=100, net_arch=[256, 256, 256])),
    "push": dict(task="fetch-push", algo="ddpg", steps=300_000, eval_every=5000, seeds=(0,),
                 kwargs=dict(learning_rate=1e-3, batch_size=256, tau=0.05, gamma=0.98, train_freq=2,
                             gradient_steps=40, learning_starts=100, net_arch=[256, 256, 256], noise=0.2)),
}


def reference_run(task_name: str, algo: str, seed: int, steps: int, eval_every: int, kwargs: dict, out: Path):
    """Train one SB3 agent, writing ``out/progress.csv`` (env_steps, test_success, wall_s) as it goes."""
    try:
        import stable_baselines3 as sb3
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.noise import NormalActionNoise
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize
    except ImportError:
        sys.exit("this benchmark needs stable-baselines3: python -m pip install -r environment.txt")
    torch.set_num_threads(1)
    task = get_task(task_name)
    env = VecNormalize(DummyVecEnv([task.make_env]), norm_obs=True, norm_reward=False, clip_obs=5.0,
                       norm_obs_keys=["observation", "desired_goal", "achieved_goal"])
    env.seed(seed)
    test_env = task.make_env()
    kw = dict(kwargs)
    net_arch, noise, train_freq = kw.pop("net_arch"), kw.pop("noise", None), kw.pop("train_freq")
    act_dim = env.action_space.shape[0]
    model = {"td3": sb3.TD3, "ddpg": sb3.DDPG}[algo](
        "MultiInputPolicy", env, buffer_size=1_000_000, seed=seed, verbose=0,
        train_freq=(train_freq, "episode") if train_freq > 1 else 1,
        action_noise=NormalActionNoise(np.zeros(act_dim), noise * np.ones(act_dim)) if noise else None,
        replay_buffer_class=sb3.HerReplayBuffer,
        replay_buffer_kwargs=dict(n_sampled_goal=4, goal_selection_strategy="future"),
        policy_kwargs=dict(net_arch=net_arch), **kw)
    out.mkdir(parents=True, exist_ok=True)
    record = {"settings": dict(task=task_name, algo=algo, seed=seed, steps=steps, eval_every=eval_every, **kwargs),
              "stable_baselines3": sb3.__version__, "command": invocation(), "commit": git_commit(),
              "machine": machine_info(), "started": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "status": "running"}
    (out / "config.json").write_text(json.dumps(record, indent=2))
    start = time.perf_counter()
    fh = open(out / "progress.csv", "w", newline="")
    writer = csv.writer(fh)
    writer.writerow(["env_steps", "test_success", "wall_s"])

    class Evaluate(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                successes = []
                for i in range(10):
                    obs, _ = test_env.reset(seed=10_000 + i)
                    for _ in range(test_env.spec.max_episode_steps):
                        batch = env.normalize_obs({k: v[None] for k, v in obs.items()})
                        action, _ = model.predict(batch, deterministic=True)
                        obs, _, _, _, info = test_env.step(action[0])
                    successes.append(float(info["is_success"]))
                writer.writerow([self.num_timesteps, np.mean(successes), round(time.perf_counter() - start, 2)])
                fh.flush()
            return True

    model.learn(steps, callback=Evaluate())
    fh.close()
    record.update(status="finished", wall_s=round(time.perf_counter() - start, 2))
    (out / "config.json").write_text(json.dumps(record, indent=2))


def main(which: str, steps: int | None) -> None:
    s = SETTINGS[which]
    steps = steps or s["steps"]
    for seed in s["seeds"]:
        out = DATA / s["task"] / s["algo"] / f"seed{seed}"
        record = json.loads((out / "config.json").read_text()) if (out / "config.json").exists() else {}
        if not (record.get("status") == "finished" and record["settings"]["steps"] >= steps):
            reference_run(s["task"], s["algo"], seed, steps, s["eval_every"], s["kwargs"], out)
        rows = read_progress(out / "progress.csv")
        hit = next((r for r in rows if r["test_success"] >= 0.9), None)
        print(f"{s['task']} SB3 {s['algo'].upper()}+HER seed {seed}: "
              + (f">=0.9 first at {hit['env_steps']:,.0f} steps, {hit['wall_s']:.1f} s" if hit else "never >=0.9")
              + f"; best {max(r['test_success'] for r in rows):.2f}, final {rows[-1]['test_success']:.2f} "
              f"at {rows[-1]['env_steps']:,.0f} steps ({rows[-1]['wall_s']:.0f} s)")


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("which", choices=sorted(SETTINGS))
    parser.add_argument("--steps", type=int, default=None, help="env steps per run (default: the benchmark's)")
    args = parser.parse_args()
    main(args.which, args.steps)
