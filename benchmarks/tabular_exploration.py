"""Run the tabular multi-goal exploration comparison (notebook 01, Sec. 8) and print the measured figures.

    python benchmarks/tabular_exploration.py [--seeds 10] [--episodes 300]

Prints, per method, the environment steps at which the median test success first
reaches 0.9 (or the final median and 25th-75th percentile where it never does),
the number of seeds whose buffer ever visited the desired goal, and the run time.
"""
from __future__ import annotations

import argparse
import platform
import time
from dataclasses import asdict, replace

import numpy as np

from esm_lite import exploration, tabular


def main(argv=None) -> None:
    """Parse the arguments, run every method on every seed, print one line per method."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="number of seeds per method (0 .. seeds-1)")
    parser.add_argument("--episodes", type=int, default=exploration.ExplorationSettings().episodes,
                        help="training episodes per run")
    args = parser.parse_args(argv)
    if args.seeds < 1:
        raise ValueError(f"--seeds must be positive, got {args.seeds}")
    settings = replace(exploration.ExplorationSettings(), episodes=args.episodes)
    env = tabular.gridworld(settings.maze, settings.slip)
    print(f"settings: {asdict(settings)}")
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    total = time.perf_counter()
    for method in exploration.METHODS:
        start = time.perf_counter()
        runs = exploration.run_comparison(settings, methods=(method,), seeds=range(args.seeds))[method]
        seconds = time.perf_counter() - start
        summary = exploration.curve_summary(runs)
        reached = exploration.steps_to_success(runs)
        found = sum(int(r.visits[env.goal] > 0) for r in runs)
        behavior = np.median([r.behavior_success.mean() for r in runs])
        outcome = (f"median success >= 0.9 at {reached} steps" if reached is not None else
                   f"final success median {summary['median'][-1]:.2f} "
                   f"[{summary['q25'][-1]:.2f}, {summary['q75'][-1]:.2f}]")
        print(f"{method.upper():9s} {outcome:45s} visited G: {found}/{args.seeds}  "
              f"mean behaviour-goal success: {behavior:.2f}  ({seconds:.1f} s)")
    print(f"total: {time.perf_counter() - total:.1f} s for {len(exploration.METHODS)} methods x {args.seeds} seeds "
          f"x {settings.episodes * settings.horizon} steps")


if __name__ == "__main__":
    main()
