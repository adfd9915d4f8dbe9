"""Run every missing Fig. 3 (lite) run, resuming incomplete ones; safe to re-run across sessions.

    nice -n 10 nohup python benchmarks/fig3.py [--steps 30000] [--stage 10000] [--seeds 3] &

Fig. 3 of the paper: the successor Q-net (Eq. (2)) against the UVFA critic, both with HER
and desired behaviour goals, on FetchPush and FetchPickAndPlace. Runs go to
``data/fig3/TASK/CRITIC/seedK/`` in the run format of ``esm_lite.train``; every setting
other than the critic is the task default (``TrainConfig.for_task``).

Runs are brought forward in stages of ``--stage`` env steps, all runs to one stage before
any goes to the next, so that an interrupted campaign leaves comparable curves (a resumed
run gives the same rows as an uninterrupted one). Budget estimate on this 2-core machine:
a fetch-push epoch (1,000 env steps, 400 updates) costs about 5 s of one core with UVFA
and about 1.5x that with the successor critic, so 30,000 steps x 3 seeds x 2 critics x 2
tasks is about 40 min of one free core.
"""
from __future__ import annotations

import argparse
from pathlib import Path

from esm_lite.config import TrainConfig
from esm_lite.train import Run, read_progress, train

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("fetch-push", "fetch-pick-place")
CRITICS = ("uvfa", "successor")


def steps_done(out: Path) -> int:
    """Env steps a run folder has recorded (0 if it holds none)."""
    path = Run(out).progress_path
    rows = read_progress(path) if path.exists() else []
    return int(rows[-1]["env_steps"]) if rows else 0


def ensure_run(config: TrainConfig, out: Path) -> str:
    """Train ``config`` into ``out`` up to ``config.steps``: start it, resume it, or leave it
    if it already has that many steps. Returns what was done."""
    done = steps_done(out)
    if done >= config.steps:
        return f"kept    {out} ({done} steps)"
    resume = Run(out).exists()
    run = train(config, out, resume=resume, progress_bar=False)
    return f"{'resumed' if resume else 'trained'} {out} -> {steps_done(run.dir)} steps"


def stages(steps: int, stage: int) -> list[int]:
    """The stage budgets stage, 2 stage, ..., ending exactly at ``steps``."""
    if steps < 1 or stage < 1:
        raise ValueError(f"--steps ({steps}) and --stage ({stage}) must be positive")
    return sorted({min(s, steps) for s in range(stage, steps + stage, stage)})


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=30_000, help="env steps per run (the Fig. 3 lite budget)")
    parser.add_argument("--stage", type=int, default=10_000, help="env steps per stage (all runs reach one before the next)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. seeds-1 per task and critic")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), help="tasks to run")
    parser.add_argument("--data", type=Path, default=ROOT / "data", help="data folder (default: the repository's)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be positive, got {args.seeds}")
    for budget in stages(args.steps, args.stage):
        for task in args.tasks:
            for critic in CRITICS:
                for seed in range(args.seeds):
                    config = TrainConfig.for_task(task, critic=critic, goals="her", steps=budget, seed=seed)
                    print(ensure_run(config, args.data / "fig3" / task / critic / f"seed{seed}"), flush=True)


if __name__ == "__main__":
    main()
