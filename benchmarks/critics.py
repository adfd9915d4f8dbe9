"""The critic benchmark: UVFA against the successor Q-net, and the two readings of phi.

    python benchmarks/critics.py run      # train every missing run (resumes incomplete ones)
    python benchmarks/critics.py report   # print the figures and draw figures/benchmark-critics.png

Runs, all HER with desired behaviour goals, task defaults otherwise, ``--steps`` env steps
(default 5,000), seeds 0 .. ``--seeds``-1, under ``data/benchmarks/critics/TASK/VARIANT/seedK/``:

- fetch-reach: ``uvfa-her``, ``successor-her_phi_state=current`` and ``successor-her_phi_state=next``;
- fetch-push:  ``successor-her_action_l2=1.0_phi_state=current_successor_batches=2`` and ``..._phi_state=next_successor_batches=2``
  (the settings of fetch-push when they were measured: action L2 1.0, two successor minibatches);
- fetch-reach, the pair matched as in ``benchmarks/fig3.py --matched`` (the same gradient bound and
  samples per update for both critics): ``uvfa-her_clip_uvfa=1`` and ``successor-her_successor_batches=1``.

They are sweep declarations (``esm_lite.sweep.Sweep``); ``run`` prints the
``python -m esm_lite sweep`` command of each and its ``report`` table.

The report gives, per run, the env steps at which test success first reaches 0.8 and 0.9,
the final and best success, the last critic loss and the run's wall-clock (training and evaluation);
per variant, the median curve with its 25th-75th percentiles and whether every seed reached
0.9 within the budget.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from esm_lite.figures import critics, load_curves, save
from esm_lite.runs import read_progress
from esm_lite.config import MATCHED
from esm_lite.sweep import Sweep, first_reach

ROOT = Path(__file__).resolve().parents[1]
TASKS = ("fetch-reach", "fetch-push")
LEVELS = (0.8, 0.9)


def sweeps(folder: Path, steps: int, seeds: int) -> list[Sweep]:
    """The benchmark as sweep declarations: UVFA on fetch-reach, and on both tasks the
    successor critic with each reading of phi (``--grid phi_state=current,next``)."""
    seeds = tuple(range(seeds))
    out = [Sweep(str(folder / "fetch-reach"), dict(task="fetch-reach", critic="uvfa", goals="her", steps=steps),
                 seeds=seeds)]
    # fetch-push ran with action_l2 1.0 and two successor minibatches, the task defaults when it was measured
    fixed = {"fetch-reach": {}, "fetch-push": {"action_l2": 1.0, "successor_batches": 2}}
    out += [Sweep(str(folder / task), dict(task=task, critic="successor", goals="her", steps=steps, **fixed[task]),
                  grid={"phi_state": ["current", "next"]}, seeds=seeds) for task in TASKS]
    # the matched pair of Fig. 3 (benchmarks/fig3.py --matched): the same gradient bound and samples per update
    out += [Sweep(str(folder / "fetch-reach"), dict(task="fetch-reach", critic=critic, goals="her", steps=steps, **extra),
                  seeds=seeds) for critic, extra in MATCHED.items()]
    return out


def run_all(folder: Path, steps: int, seeds: int) -> None:
    """Train (or resume) every run of the benchmark."""
    for s in sweeps(folder, steps, seeds):
        print(s.command(), flush=True)
        print(s.run(progress_bar=sys.stderr.isatty()), flush=True)


def report(folder: Path, steps: int) -> None:
    """Print the per-run table, the median curves and the pass/fail line; draw the curves."""
    print(f"# critic benchmark from {folder} (budget {steps:,} env steps)")
    print("task variant seed steps_to_0.8 steps_to_0.9 final best last_critic_loss wall_s")
    for task in TASKS:
        for variant in sorted(p.name for p in (folder / task).iterdir() if p.is_dir()):
            reached = []
            for run in sorted((folder / task / variant).glob("seed*")):
                rows = read_progress(run / "progress.csv")
                if not rows:
                    continue
                hit = [first_reach(rows, level) for level in LEVELS]
                reached.append(hit[1] is not None and hit[1] <= steps)
                status = json.loads((run / "config.json").read_text())["status"]
                print(task, variant, run.name, *[h if h is not None else "never" for h in hit],
                      f"{rows[-1]['test_success']:.2f}", f"{max(r['test_success'] for r in rows):.2f}",
                      f"{rows[-1]['critic_loss']:.2e}", f"{rows[-1]['wall_s']:.0f}",
                      "" if status == "finished" else f"({status}, {int(rows[-1]['env_steps'])} steps so far)")
            if reached:
                print(f"  -> {task} {variant}: {sum(reached)}/{len(reached)} seeds reach 0.9 within {steps:,} steps")
    print("\n# median test success [25th, 75th percentile] per epoch")
    curves = {task: load_curves(folder / task) for task in TASKS if (folder / task).is_dir()}
    for task in curves:
        for variant, (x, values, n) in curves[task].items():
            lo, med, hi = np.percentile(values, [25, 50, 75], axis=0)
            cells = " ".join(f"{int(s)}:{m:.2f}[{a:.2f},{b:.2f}]" for s, m, a, b in zip(x, med, lo, hi))
            print(f"{task} {variant} ({n} seeds) {cells}")
    print(f"\nfigure written to {save(critics(folder=folder), ROOT / 'figures' / 'benchmark-critics.png')}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("action", choices=("run", "report"))
    parser.add_argument("--steps", type=int, default=5_000, help="env steps per run")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0 .. seeds-1 per variant")
    parser.add_argument("--data", type=Path, default=ROOT / "data" / "benchmarks" / "critics",
                        help="folder of the benchmark runs")
    args = parser.parse_args(argv)
    if args.steps < 1 or args.seeds < 1:
        raise ValueError(f"--steps ({args.steps}) and --seeds ({args.seeds}) must be positive")
    if args.action == "run":
        run_all(args.data, args.steps, args.seeds)
    else:
        report(args.data, args.steps)


if __name__ == "__main__":
    main()
