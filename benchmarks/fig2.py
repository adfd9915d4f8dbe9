"""Fig. 2 / Fig. 4 runs on a long-horizon maze: every method, every seed; prints the figures.

    python benchmarks/fig2.py estimate                  # cost of the plan, from measured update times
    python benchmarks/fig2.py run                       # the stored Fig. 2: point-smaze, 30,000 steps, seeds 0-9
    python benchmarks/fig2.py run --noise-beta 0        # the same with white noise (data/before-pink-noise/ holds them)
    python benchmarks/fig2.py run --successor-baselines # also HER/ACHIEVED/OMEGA on psi^T phi
    python benchmarks/fig2.py run --variants            # also this repository's esm-relative
    python benchmarks/fig2.py run --task point-medium --steps 20000   # the earlier lite figure's maze
    python benchmarks/fig2.py report                    # the benchmark table (from data/ only)
    python benchmarks/fig2.py moved --task fetch-push   # how often each method's rollouts moved the block
    python benchmarks/fig2.py collapse                  # where ESM's behaviour goals lie, per seed
    python benchmarks/fig2.py psi                       # how much psi varies at the end of each ESM run
    python benchmarks/fig2.py where-u                   # where U, the candidates and the goals lie, per seed
    python benchmarks/fig2.py greedy                    # which mazes a push straight at the goal solves

Runs go to data/fig2/TASK/CRITIC-GOALS/seedK/ with the task's training defaults
(esm_lite.tasks) and differ only in --goals and --critic (with --noise-beta B every folder name
ends in _noise_beta=B): the baselines on the UVFA critic
(uvfa-her, uvfa-achieved, uvfa-omega), ESM on the successor critic (successor-esm), and
with --successor-baselines the baselines on the successor critic too (successor-her, ...).
They are sweep declarations (the ``python -m esm_lite sweep`` commands are printed), run
seed-major (every method for seed 0, then seed 1, ...) on a pool of --workers processes,
so an interrupted session leaves complete comparisons; re-running continues where it
stopped, and a larger --steps extends finished runs where their checkpoint.pt is there
(checkpoints are not committed; in a fresh clone the plan names the runs to delete and run again).
On fetch-push the ESM runs of 30,000 steps stored before the one-minibatch default are
successor-esm_successor_batches=2, drawn beside any successor-esm run as their own line.
"""
from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from esm_lite.buffer import EpisodeBuffer
from esm_lite.config import TrainConfig
from esm_lite.figures import behaviour_goal_stats, curves_on_step_grid, fig2_budget, moved_by_window, steps_to
from esm_lite.methods import style
from esm_lite.sweep import Sweep, run_sweep
from esm_lite.tasks import get_task
from esm_lite.runs import read_progress
from esm_lite.train import make_agent

DATA = Path(__file__).resolve().parents[1] / "data" / "fig2"
BASELINES = ("her", "achieved", "omega")


def sweeps(task: str, steps: int, seeds, successor_baselines: bool, data: Path | None = None,
           variants: bool = False, settings: dict | None = None) -> list[Sweep]:
    """The runs as sweep declarations: the baselines on UVFA (``--grid goals=her,achieved,omega``),
    ESM on the successor critic, with ``variants`` this repository's esm-relative beside it,
    and with ``successor_baselines`` the baselines on the successor critic too; ``settings``
    (e.g. ``{"noise_beta": 1.0}``) are fixed for every run, and named in its folder."""
    out, seeds, fixed = str((data or DATA) / task), tuple(seeds), dict(settings or {})
    esm = ["esm", "esm-relative"] if variants else ["esm"]
    plan = [Sweep(out, dict(task=task, critic="uvfa", steps=steps, **fixed), {"goals": list(BASELINES)}, seeds),
            Sweep(out, dict(task=task, critic="successor", steps=steps, **fixed), {"goals": esm}, seeds)]
    if successor_baselines:
        plan.append(Sweep(out, dict(task=task, critic="successor", steps=steps, **fixed), {"goals": list(BASELINES)},
                          seeds))
    return plan


def method_name(sweep: Sweep, goals: str) -> str:
    """``CRITIC-GOALS``: a method of the plan, as its folder names begin."""
    return f"{sweep.settings['critic']}-{goals}"


def run_all(task: str, steps: int, seeds, successor_baselines: bool, methods=None, workers=None,
            variants: bool = False, settings: dict | None = None) -> None:
    """Train every missing run and continue every incomplete one, seed-major (every method
    for seed 0, then seed 1, ...); ``methods`` restricts the plan to those folder names."""
    declared = sweeps(task, steps, seeds, successor_baselines, variants=variants, settings=settings)
    if methods:  # a method is CRITIC-GOALS, its folder name without the fixed settings
        known = {method_name(s, g) for s in declared for g in s.grid["goals"]}
        if set(methods) - known:
            raise ValueError(f"--methods {' '.join(sorted(set(methods) - known))}: not in this plan, whose "
                             f"methods are {', '.join(sorted(known))}")
        # restricted before planning, so the other methods' stored folders are not checked
        declared = [replace(s, grid={"goals": [g for g in s.grid["goals"] if method_name(s, g) in methods]})
                    for s in declared]
        declared = [s for s in declared if s.grid["goals"]]
    for s in declared:
        print(s.command(), flush=True)
    jobs = sorted((j for s in declared for j in s.jobs()), key=lambda j: j.config.seed)
    failed = run_sweep(jobs, workers=workers, progress_bar=sys.stderr.isatty())
    if failed:
        raise RuntimeError("; ".join(f"{job.out}: {error}" for job, error in failed))


def update_ms(task: str, critic: str, repeats: int = 30) -> float:
    """Measured milliseconds per update of this task's default agent (random transitions)."""
    config = TrainConfig.for_task(task, critic=critic)
    torch.set_num_threads(config.torch_threads)
    t = get_task(task)
    env = t.make_env()
    agent = make_agent(config, env)
    space, T = env.observation_space, env.spec.max_episode_steps
    g = space["desired_goal"].shape[0]
    buffer = EpisodeBuffer(4, T, space["observation"].shape[0], g, agent.act_dim)
    rng = np.random.default_rng(0)
    for _ in range(4):
        obs = rng.normal(size=(T + 1, space["observation"].shape[0]))
        buffer.store_episode(obs, obs[:, :g], rng.uniform(-1, 1, (T, agent.act_dim)), obs[-1, :g], obs[-1, :g], False)
    batches = lambda: [buffer.sample(config.batch_size, rng, config.relabel_prob, t, n_step=config.n_step)  # noqa: E731
                       for _ in range(agent.batches_per_update)]
    agent.update(*batches())
    start = time.perf_counter()
    for _ in range(repeats):
        agent.update(*batches())
    return (time.perf_counter() - start) / repeats * 1e3


def estimate(task: str, steps: int, seeds, successor_baselines: bool) -> None:
    """Cost of the plan: cycles x updates per cycle x measured update time, for full-length
    rollouts (HER) and for short behaviour-goal rollouts (the other selectors end early on the mazes)."""
    config = TrainConfig.for_task(task)
    t = get_task(task)
    T = t.make_env().spec.max_episode_steps
    ms = {c: update_ms(task, c) for c in ("uvfa", "successor")}
    print(f"{task}: {config.updates_per_cycle} updates per cycle of {config.episodes_per_cycle} rollouts "
          f"(<= {T} steps each); update {ms['uvfa']:.1f} ms (UVFA), {ms['successor']:.1f} ms (successor) now")
    total = 0.0
    # the methods of the plan, named without checking the stored folders (an estimate starts nothing)
    for method, goals, critic in [(method_name(s, goals), goals, s.settings["critic"])
                                  for s in sweeps(task, steps, [0], successor_baselines) for goals in s.grid["goals"]]:
        # assumed mean rollout length: a behaviour-goal rollout ends at its goal only where the task ends on success
        length = T if goals == "her" or not t.end_on_success else T / 6
        cycles = steps / (config.episodes_per_cycle * length)
        seconds = cycles * config.updates_per_cycle * ms[critic] / 1e3
        total += seconds * len(seeds)
        print(f"  {method:20s} ~{seconds / 60:5.1f} min per run (mean rollout {length:.0f} steps assumed)")
    print(f"  total for {len(seeds)} seeds: ~{total / 60:.0f} min on one core")


def wall_clock(task: str, method: str) -> list[float]:
    """Training wall-clock per seed so far (the last progress row; resumed sessions add up)."""
    return [read_progress(p)[-1]["wall_s"] for p in sorted((DATA / task / method).glob("seed*/progress.csv"))]


def rollout_success(task: str, method: str) -> list[float]:
    """Per seed: the fraction of training rollouts after the warm-up that reached their behaviour goal."""
    out = []
    for path in sorted((DATA / task / method).glob("seed*/rollouts.csv")):
        warmup = json.loads((path.parent / "config.json").read_text())["settings"]["selector_warmup"]
        with open(path, newline="") as fh:
            reached = [int(r["reached"]) for r in csv.DictReader(fh) if int(r["episode"]) >= warmup]
        out.append(float(np.mean(reached)) if reached else float("nan"))
    return out


def last_test(task: str, method: str) -> list[float]:
    """Per seed: the test success of its last evaluation."""
    return [read_progress(p)[-1]["test_success"] for p in sorted((DATA / task / method).glob("seed*/progress.csv"))]


def test_at(task: str, method: str, mark: float) -> tuple[float, int, int] | None:
    """(median, seeds read, seeds) of each seed's last evaluation at or before ``mark`` env
    steps, over the seeds that ran that far; None when none did."""
    runs = [r for r in (read_progress(p) for p in sorted((DATA / task / method).glob("seed*/progress.csv"))) if r]
    values = [[r for r in rows if r["env_steps"] <= mark][-1]["test_success"]
              for rows in runs if rows[0]["env_steps"] <= mark <= rows[-1]["env_steps"]]
    return (float(np.median(values)), len(values), len(runs)) if values else None


def seeds_ever(task: str, method: str, level: float = 0.5) -> str:
    """How many seeds had a test success >= level at some evaluation, as 'hits/seeds'."""
    runs = [r for r in (read_progress(p) for p in sorted((DATA / task / method).glob("seed*/progress.csv"))) if r]
    return f"{sum(max(r['test_success'] for r in rows) >= level for rows in runs)}/{len(runs)}"


def report(task: str) -> None:
    """Per method: median test success at fixed step counts, steps to 0.5 and 0.9 median
    success, behaviour-goal success and wall-clock per run."""
    test = curves_on_step_grid(DATA / task, "test_success")
    planned = fig2_budget(DATA / task)
    marks = [planned * f for f in (0.25, 0.5, 0.75, 1.0)]
    print(f"{task}: budget {planned:,} env steps per run; median over seeds, each read at its last "
          "evaluation at or before the mark, over the seeds that ran that far ('(n/N)' where fewer than all did)")
    print(f"{'method':22s} seeds  reached " + " ".join(f"test@{m / 1e3:.0f}k" for m in marks)
          + "   to 0.5   to 0.9  behav(final) behav(all)  wall/run")
    behavior = curves_on_step_grid(DATA / task, "behavior_success")
    for method, (steps, values, n) in test.items():
        at = [("       -" if x is None else f"{x[0]:8.2f}" if x[1] == x[2] else f"{x[0]:.2f}({x[1]}/{x[2]})".rjust(8))
              for x in (test_at(task, method, m) for m in marks)]
        reach = [steps_to(steps, values, level) for level in (0.5, 0.9)]
        final_b = np.median(behavior[method][1][:, -1])
        all_b = np.median(rollout_success(task, method))
        wall = np.median(wall_clock(task, method))
        print(f"{style(method)['label']:22s} {n:5d} {steps[-1]:8,.0f} " + " ".join(at)
              + "  " + "  ".join(f"{r:7,.0f}" if r else "  never" for r in reach)
              + f"  {final_b:11.2f} {all_b:10.2f}  {wall / 60:6.1f} min  ever>=0.5 {seeds_ever(task, method)}; last test per seed: "
              + " ".join(f"{x:.1f}" for x in last_test(task, method)))


def moved(task: str, methods=None, window: int = 20_000, until: int | None = None) -> None:
    """On a Fetch task, per method and window of ``window`` env steps up to ``until`` (default:
    the steps every run of these methods holds): the share of training rollouts that moved the
    block, median over seeds and each seed, with each seed's first test success >= 0.5 and its
    last 5 evaluations (figures.moved_by_window)."""
    edges, table = moved_by_window(DATA / task, methods, window, until)
    until = edges[-1]
    print(f"{task}: share of training rollouts that moved the block, per {window:,}-step window up to {until:,} env "
          "steps (median of seeds, then each seed); test success: first evaluation >= 0.5 per seed, mean of the last 5 "
          f"evaluations up to {until:,}")
    print(f"{'method':28s} seeds " + " ".join(f"{a / 1e3:.0f}-{b / 1e3:.0f}k".rjust(8) for a, b in zip(edges, edges[1:])))
    for method, seeds in table.items():
        shares = np.array([s["moved"] for s in seeds])
        print(f"{method:28s} {len(seeds):5d} " + " ".join(f"{x:8.1%}" for x in np.median(shares, axis=0)))
        for s in seeds:
            first = "never" if s["first_0.5"] is None else f"{s['first_0.5']:,.0f}"
            print(f"{'':22s} {s['seed']:>11s} " + " ".join(f"{x:8.1%}" for x in s["moved"])
                  + f"   first >= 0.5: {first}; last 5 tests {s['last_5_tests']:.2f}")


def collapse(task: str, methods=("successor-esm",)) -> None:
    """Per seed, in thirds of its training rollouts after the warm-up: the behaviour goals'
    mean distance from the start cell, the share within delta_g of it, the mean rollout
    length and the share of rollouts that reached their goal (figures.behaviour_goal_stats)."""
    t = get_task(task)
    print(f"{task}: behaviour goals relative to the start cell {t.cell_xy('r').tolist()} (delta_g "
          f"{t.distance_threshold}); each cell: first / second / last third of the rollouts after the warm-up")
    print(f"{'method':16s} {'seed':6s} {'distance from start':>22s} {'share within delta_g':>22s} "
          f"{'rollout length':>18s} {'reached':>20s}")
    for method in methods:
        for run in sorted((DATA / task / method).glob("seed*")):
            stats = behaviour_goal_stats(run, task)
            if stats is None:
                continue

            def cell(name, fmt):
                return " / ".join(fmt.format(x) for x in stats[name])
            print(f"{method:16s} {run.name:6s} {cell('distance', '{:.2f}'):>22s} {cell('near_start', '{:.0%}'):>22s} "
                  f"{cell('length', '{:.0f}'):>18s} {cell('reached', '{:.2f}'):>20s}")


def psi(task: str, methods=("successor-esm",)) -> None:
    """Per seed with a checkpoint on this machine: how much psi varies over its final buffer
    (successor.psi_spread: percentiles of F over 256 transitions, effective rank of Psi)."""
    from esm_lite.successor import load_run, psi_spread

    print(f"{task}: psi at the end of each run, 256 transitions from its buffer (F off the diagonal)")
    print(f"{'method':16s} {'seed':6s} {'F 5%':>6s} {'F 50%':>6s} {'F 95%':>6s} {'eff. rank':>9s}")
    for method in methods:
        for run in sorted((DATA / task / method).glob("seed*")):
            if not (run / "checkpoint.pt").exists():
                print(f"{method:16s} {run.name:6s} (no checkpoint here: checkpoints are not committed)")
                continue
            _, agent, buffer = load_run(run)
            x = psi_spread(agent, buffer)
            print(f"{method:16s} {run.name:6s} {x['F_p05']:6.2f} {x['F_p50']:6.2f} {x['F_p95']:6.2f} "
                  f"{x['effective_rank']:9.2f}")


def where_u(task: str, methods=("successor-esm",), draws: int = 5) -> None:
    """Per seed with a checkpoint here: where Alg. 2's pieces lie on its final buffer, in map
    cells from the start along the maze (the goal cell is MazeCoverage.goal_distance away):
    the n sampled transitions, the diverse set U, the n_g candidates and the k_g chosen goals;
    medians over ``draws`` selections, and the share of U in the start cell."""
    from esm_lite.goals import successor_matching
    from esm_lite.successor import load_run
    from esm_lite.tasks import MazeCoverage

    t = get_task(task)
    coverage = MazeCoverage(t)
    cells = lambda xy: coverage.distance[tuple(t.maze_cells(xy).T)]  # noqa: E731
    print(f"{task}: map cells from the start (goal cell: {coverage.goal_distance}); medians over {draws} selections "
          "on each run's final buffer")
    print(f"{'method':16s} {'seed':6s} {'sampled':>8s} {'U':>6s} {'U at start':>10s} {'candidates':>10s} {'chosen':>7s}")
    for method in methods:
        for run in sorted((DATA / task / method).glob("seed*")):
            if not (run / "checkpoint.pt").exists():
                continue
            config, agent, buffer = load_run(run)
            parts = {"sampled": [], "U": [], "candidates": [], "chosen": []}
            for d in range(draws):
                x = successor_matching(buffer, agent, np.random.default_rng(d), config.n, config.k, config.n_g, config.k_g)
                states = buffer.ag[x["ep"], x["t"]]
                parts["sampled"].append(cells(states))
                parts["U"].append(cells(states[x["U"]]))
                parts["candidates"].append(cells(x["candidates"]))
                parts["chosen"].append(cells(x["goals"]))
            med = {k: float(np.median(np.concatenate(v))) for k, v in parts.items()}
            at_start = float(np.mean(np.concatenate(parts["U"]) == 0))
            print(f"{method:16s} {run.name:6s} {med['sampled']:8.0f} {med['U']:6.0f} {at_start:10.0%} "
                  f"{med['candidates']:10.0f} {med['chosen']:7.0f}")


def greedy(tasks=("point-umaze", "point-smaze", "point-medium", "point-large"), episodes: int = 10) -> None:
    """How often a scripted controller that always pushes straight at the desired goal (full
    force, no learning) reaches it, per maze: a maze it solves needs no exploration."""
    for name in tasks:
        t = get_task(name)
        env, hits, steps = t.make_env(), 0, []
        for seed in range(episodes):
            obs, _ = env.reset(seed=seed)
            for step in range(env.spec.max_episode_steps):
                direction = obs["desired_goal"] - obs["achieved_goal"]
                obs, *_ = env.step(np.clip(direction / np.linalg.norm(direction), -1, 1))
                if t.success(obs["achieved_goal"][None], obs["desired_goal"][None])[0]:
                    hits, steps = hits + 1, steps + [step + 1]
                    break
        env.close()
        print(f"{name:13s} push straight at the goal: reached in {hits}/{episodes} resets"
              + (f" (median {np.median(steps):.0f} steps)" if steps else ""))


def main(argv=None) -> int:
    global DATA
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("command", choices=("estimate", "run", "report", "moved", "collapse", "psi", "where-u", "greedy"))
    parser.add_argument("--window", type=int, default=20_000, help="moved: env steps per window")
    parser.add_argument("--until", type=int, default=None,
                        help="moved: up to this many env steps (default: what every run of --methods holds)")
    parser.add_argument("--task", default="point-smaze")
    parser.add_argument("--steps", type=int, default=30_000, help="budget of environment steps per run")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(range(10)))
    parser.add_argument("--successor-baselines", action="store_true",
                        help="also the baselines with the successor critic")
    parser.add_argument("--variants", action="store_true",
                        help="also this repository's esm-relative (Eq. (6) scored relative to the start)")
    parser.add_argument("--methods", nargs="+", default=None,
                        help="only these methods (folder names, e.g. her esm omega-successor)")
    parser.add_argument("--workers", type=int, default=None, help="parallel runs (default: the number of cores)")
    parser.add_argument("--noise-beta", type=float, default=None,
                        help="run with this --noise-beta (named in the folders; default: the task's)")
    parser.add_argument("--data", type=Path, default=DATA,
                        help="folder of TASK/METHOD/seedK runs to report on (default: data/fig2)")
    args = parser.parse_args(argv)
    DATA = args.data
    if args.command == "estimate":
        estimate(args.task, args.steps, args.seeds, args.successor_baselines)
    elif args.command == "run":
        run_all(args.task, args.steps, args.seeds, args.successor_baselines, args.methods, args.workers,
                args.variants, None if args.noise_beta is None else {"noise_beta": args.noise_beta})
        report(args.task)
    elif args.command == "moved":
        moved(args.task, args.methods, args.window, args.until)
    elif args.command == "greedy":
        greedy()
    elif args.command == "psi":
        psi(args.task, args.methods or ("successor-esm",))
    elif args.command == "where-u":
        where_u(args.task, args.methods or ("successor-esm",))
    elif args.command == "collapse":
        collapse(args.task, args.methods or ("successor-esm",))
    else:
        report(args.task)
    return 0


if __name__ == "__main__":
    sys.exit(main())
