"""The critic benchmark: UVFA against the successor Q-net, and the two readings of phi.

    python benchmarks/critics.py run      # train every missing run (resumes incomplete ones)
    python benchmarks/critics.py report   # print the figures and draw figures/benchmark-critics.png

Runs, all HER with desired behaviour goals, task defaults otherwise, ``--steps`` env steps
(default 5,000), seeds 0 .. ``--seeds``-1, under ``data/benchmarks/critics/TASK/VARIANT/seedK/``:

- fetch-reach: ``uvfa``, ``successor-current`` and ``successor-next``;
- fetch-push:  ``successor-current`` and ``successor-next``.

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

from esm_lite.config import TrainConfig
from esm_lite.figures import load_curves, plot_median_band, plt, save
from esm_lite.train import read_progress

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fig3 import ROOT, ensure_run  # noqa: E402

VARIANTS = {
    "fetch-reach": ("uvfa", "successor-current", "successor-next"),
    "fetch-push": ("successor-current", "successor-next"),
}
LEVELS = (0.8, 0.9)


def variant_settings(variant: str) -> dict:
    """TrainConfig overrides of a variant name: ``uvfa`` or ``successor-PHI_STATE``."""
    if variant == "uvfa":
        return {"critic": "uvfa"}
    critic, phi_state = variant.split("-")
    return {"critic": critic, "phi_state": phi_state}


def run_all(folder: Path, steps: int, seeds: int) -> None:
    """Train (or resume) every run of the benchmark, one after the other."""
    for task, variants in VARIANTS.items():
        for variant in variants:
            for seed in range(seeds):
                config = TrainConfig.for_task(task, goals="her", steps=steps, seed=seed, **variant_settings(variant))
                print(ensure_run(config, folder / task / variant / f"seed{seed}"), flush=True)


def first_reach(rows: list[dict], level: float):
    """Env steps of the first epoch with test success >= level, or None."""
    return next((int(r["env_steps"]) for r in rows if r["test_success"] >= level), None)


def report(folder: Path, steps: int) -> None:
    """Print the per-run table, the median curves and the pass/fail line; draw the curves."""
    print(f"# critic benchmark from {folder} (budget {steps:,} env steps)")
    print("task variant seed steps_to_0.8 steps_to_0.9 final best last_critic_loss wall_s")
    for task, variants in VARIANTS.items():
        for variant in variants:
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
    curves = {task: load_curves(folder / task) for task in VARIANTS if (folder / task).is_dir()}
    for task in curves:
        for variant, (x, values, n) in curves[task].items():
            lo, med, hi = np.percentile(values, [25, 50, 75], axis=0)
            cells = " ".join(f"{int(s)}:{m:.2f}[{a:.2f},{b:.2f}]" for s, m, a, b in zip(x, med, lo, hi))
            print(f"{task} {variant} ({n} seeds) {cells}")
    fig, axes = plt.subplots(1, len(curves), figsize=(5.5 * len(curves), 4), squeeze=False)
    for ax, task in zip(axes[0], curves):
        plot_median_band(ax, curves[task], "test success rate")
        ax.set_title(f"{task}: median, 25-75th pct")
    fig.suptitle(f"critic benchmark, HER, {steps:,} env steps per run")
    fig.tight_layout()
    print(f"\nfigure written to {save(fig, ROOT / 'figures' / 'benchmark-critics.png')}")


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
