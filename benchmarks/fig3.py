"""Fig. 3 (lite) runs, declared as sweeps; safe to re-run: finished runs are skipped.

    nice -n 10 nohup python benchmarks/fig3.py [--steps 20000] [--stage 10000] [--seeds 3] [--matched --steps 150000] &

Fig. 3 of the paper: the successor Q-net (Eq. (2)) against the UVFA critic, both with HER
and desired behaviour goals, on FetchPush and FetchPickAndPlace. Each task and critic is one
sweep, ``python -m esm_lite sweep --task TASK --critic CRITIC --goals her [--successor-batches 2]``,
into ``data/fig3/TASK/uvfa-her/seedK/`` and ``data/fig3/TASK/successor-her_successor_batches=2/seedK/``;
every other setting is the task default.

``--matched``: the comparison with the same gradient bound and the same samples per update for
both critics (``--clip-uvfa 1 --successor-batches 1``: the UVFA critic's step bounded by
``--grad-clip`` as each successor block's is, and both successor blocks stepping on the one
minibatch a UVFA update sees), into ``data/fig3-matched/TASK/``; drawn by
``python -m esm_lite figure fig3-matched``. Without it the stored setting: only the successor
critic clipped, on two minibatches per update (Alg. 1).

Runs are brought forward in stages of ``--stage`` env steps: every run of every task to
one stage before any goes to the next (a larger ``--steps`` extends a finished run where its
``checkpoint.pt`` is there; checkpoints are not committed, so in a fresh clone the plan names the
runs to delete and run again), so an interrupted campaign leaves comparable curves. Budget estimate on this 2-core machine:
a fetch-push epoch (1,000 env steps, 400 updates) costs about 5 s of one core with UVFA
and about 1.5x that with the successor critic.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from esm_lite.config import MATCHED
from esm_lite.sweep import Sweep

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("fetch-push", "fetch-pick-place")
# the stored setting: only the successor critic clipped, on two minibatches per update (Alg. 1), given
# explicitly since fetch-push's successor default is one minibatch (esm_lite.tasks)
UNMATCHED = {"uvfa": {}, "successor": {"successor_batches": 2}}


def sweeps(task: str, steps: int, seeds: int, data: Path = ROOT / "data", matched: bool = False) -> list[Sweep]:
    """The runs of one task: one sweep over both critics, or with ``matched`` one per critic
    (each with its matching setting, which names its folder)."""
    seeds = tuple(range(seeds))
    folder, setting = (data / "fig3-matched", MATCHED) if matched else (data / "fig3", UNMATCHED)
    return [Sweep(str(folder / task), dict(task=task, critic=critic, goals="her", steps=steps, **extra),
                  seeds=seeds) for critic, extra in setting.items()]


def stages(steps: int, stage: int) -> list[int]:
    """The stage budgets stage, 2 stage, ..., ending exactly at ``steps``."""
    if steps < 1 or stage < 1:
        raise ValueError(f"--steps ({steps}) and --stage ({stage}) must be positive")
    return sorted({min(s, steps) for s in range(stage, steps + stage, stage)})


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20_000,
                        help="env steps per run (default: the stored setting's budget; the matched runs took 150000)")
    parser.add_argument("--stage", type=int, default=10_000, help="env steps per stage (all runs reach one before the next)")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. seeds-1 per task and critic")
    parser.add_argument("--tasks", nargs="+", default=list(TASKS), help="tasks to run")
    parser.add_argument("--workers", type=int, default=None, help="parallel runs (default: the number of cores)")
    parser.add_argument("--data", type=Path, default=ROOT / "data", help="data folder (default: the repository's)")
    parser.add_argument("--matched", action="store_true",
                        help="the same gradient bound and samples per update for both critics (data/fig3-matched/)")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be positive, got {args.seeds}")
    for budget in stages(args.steps, args.stage):
        for task in args.tasks:
            for s in sweeps(task, budget, args.seeds, args.data, args.matched):
                print(f"stage {budget:,}: {s.command()}", flush=True)
                print(s.run(workers=args.workers, progress_bar=sys.stderr.isatty()), flush=True)


if __name__ == "__main__":
    main()
