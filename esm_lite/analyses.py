"""Analyses of stored runs beyond a figure, as text tables: one function each, in ``ANALYSES``.

    python -m esm_lite report data/fig2/point-smaze --analysis methods    # the Fig. 2 table per method
    python -m esm_lite report data/fig2/point-smaze --analysis collapse   # where ESM's behaviour goals lay
    python -m esm_lite report data/fig2/point-smaze --analysis psi        # psi's spread (needs checkpoints)
    python -m esm_lite report data/fig2/point-smaze --analysis where-u    # where Alg. 2's pieces lie (checkpoints)
    python -m esm_lite report data/fig2/point-smaze --analysis greedy     # does a push straight at the goal solve the maze
    python -m esm_lite report data/fig2/fetch-push --analysis moved --methods successor-her successor-omega
    python -m esm_lite report data/fig2/point-smaze-heldout --analysis heldout  # the committed held-out rule
    python -m esm_lite report RUN --analysis where-test                  # where a maze run's test episodes end (checkpoint)

Each takes a folder of ``METHOD/seedK/`` run folders (the runs of one task: Fig. 2's
``data/fig2/TASK/``), and ``methods``, the METHOD folders to read (each analysis has its default).
The notebooks and results pages call the functions; the command prints what they return.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from .figures import behaviour_goal_stats, curves_on_step_grid, fig2_budget, moved_by_window, steps_to
from .methods import style
from .runs import read_progress
from .utils import unknown_name


def task_of(folder: str | Path) -> str:
    """The task of the runs under ``folder`` (their config.json)."""
    config = next(Path(folder).glob("**/seed*/config.json"), None)
    if config is None:
        raise FileNotFoundError(f"no runs under {folder} (no METHOD/seedK/config.json)")
    return json.loads(config.read_text())["settings"]["task"]


def _progress(folder: Path, method: str) -> list[list[dict]]:
    return [rows for p in sorted((folder / method).glob("seed*/progress.csv")) if (rows := read_progress(p))]


def rollout_success(folder: Path, method: str) -> list[float]:
    """Per seed: the share of training rollouts after the warm-up that reached their behaviour goal."""
    out = []
    for path in sorted((folder / method).glob("seed*/rollouts.csv")):
        warmup = json.loads((path.parent / "config.json").read_text())["settings"]["selector_warmup"]
        with open(path, newline="") as fh:
            reached = [int(r["reached"]) for r in csv.DictReader(fh) if int(r["episode"]) >= warmup]
        out.append(float(np.mean(reached)) if reached else float("nan"))
    return out


def test_at(runs: list[list[dict]], mark: float) -> tuple[float, int, int] | None:
    """(median, seeds read, seeds) of each seed's last evaluation at or before ``mark`` env steps,
    over the seeds that ran that far; None when none did."""
    values = [[r for r in rows if r["env_steps"] <= mark][-1]["test_success"]
              for rows in runs if rows[0]["env_steps"] <= mark <= rows[-1]["env_steps"]]
    return (float(np.median(values)), len(values), len(runs)) if values else None


def method_table(folder: str | Path, methods=None) -> str:
    """Per method: median test success at a quarter, half, three quarters and all of the budget,
    env steps to 0.5 and 0.9 median success, behaviour-goal success (final, and over all
    rollouts after the warm-up), wall-clock per run, and each seed's last test success."""
    folder = Path(folder)
    test = curves_on_step_grid(folder, "test_success")
    behavior = curves_on_step_grid(folder, "behavior_success")
    planned = fig2_budget(folder)
    marks = [planned * f for f in (0.25, 0.5, 0.75, 1.0)]
    lines = [f"{folder}: budget {planned:,} env steps per run; median over seeds, each read at its last evaluation at "
             "or before the mark, over the seeds that ran that far ('(n/N)' where fewer than all did)",
             f"{'method':22s} seeds  reached " + " ".join(f"test@{m / 1e3:.0f}k" for m in marks)
             + "   to 0.5   to 0.9  behav(final) behav(all)  wall/run"]
    for method, (steps, values, n) in test.items():
        if methods is not None and method not in methods:
            continue
        runs = _progress(folder, method)
        at = [("       -" if x is None else f"{x[0]:8.2f}" if x[1] == x[2] else f"{x[0]:.2f}({x[1]}/{x[2]})".rjust(8))
              for x in (test_at(runs, m) for m in marks)]
        reach = [steps_to(steps, values, level) for level in (0.5, 0.9)]
        ever = sum(max(r["test_success"] for r in rows) >= 0.5 for rows in runs)
        lines.append(f"{style(method)['label']:22s} {n:5d} {steps[-1]:8,.0f} " + " ".join(at)
                     + "  " + "  ".join(f"{r:7,.0f}" if r else "  never" for r in reach)
                     + f"  {np.median(behavior[method][1][:, -1]):11.2f} {np.median(rollout_success(folder, method)):10.2f}"
                     + f"  {np.median([rows[-1]['wall_s'] for rows in runs]) / 60:6.1f} min  ever>=0.5 {ever}/{len(runs)}; "
                     + "last test per seed: " + " ".join(f"{rows[-1]['test_success']:.1f}" for rows in runs))
    return "\n".join(lines)


def moved(folder: str | Path, methods=None, window: int = 20_000, until: int | None = None) -> str:
    """On a Fetch task, per method and window of ``window`` env steps up to ``until`` (default: the
    steps every run of these methods holds): the share of training rollouts that moved the block,
    median over seeds and each seed, with each seed's first test success >= 0.5 and its last 5
    evaluations (figures.moved_by_window)."""
    edges, table = moved_by_window(folder, methods, window, until)
    until = edges[-1]
    lines = [f"{folder}: share of training rollouts that moved the block, per {window:,}-step window up to {until:,} env "
             "steps (median of seeds, then each seed); test success: first evaluation >= 0.5 per seed, mean of the "
             f"last 5 evaluations up to {until:,}",
             f"{'method':28s} seeds " + " ".join(f"{a / 1e3:.0f}-{b / 1e3:.0f}k".rjust(8) for a, b in zip(edges, edges[1:]))]
    for method, seeds in table.items():
        shares = np.array([s["moved"] for s in seeds])
        lines.append(f"{method:28s} {len(seeds):5d} " + " ".join(f"{x:8.1%}" for x in np.median(shares, axis=0)))
        for s in seeds:
            first = "never" if s["first_0.5"] is None else f"{s['first_0.5']:,.0f}"
            lines.append(f"{'':22s} {s['seed']:>11s} " + " ".join(f"{x:8.1%}" for x in s["moved"])
                         + f"   first >= 0.5: {first}; last 5 tests {s['last_5_tests']:.2f}")
    return "\n".join(lines)


def collapse(folder: str | Path, methods=("successor-esm",)) -> str:
    """Per seed, in thirds of its training rollouts after the warm-up: the behaviour goals' mean
    distance from the start cell, the share within delta_g of it, the mean rollout length and the
    share of rollouts that reached their goal (figures.behaviour_goal_stats); a maze task."""
    from .tasks import get_task

    folder, task = Path(folder), task_of(folder)
    t = get_task(task)
    lines = [f"{task}: behaviour goals relative to the start cell {t.cell_xy('r').tolist()} (delta_g "
             f"{t.distance_threshold}); each cell: first / second / last third of the rollouts after the warm-up",
             f"{'method':16s} {'seed':6s} {'distance from start':>22s} {'share within delta_g':>22s} "
             f"{'rollout length':>18s} {'reached':>20s}"]
    for method in methods:
        for run in sorted((folder / method).glob("seed*")):
            stats = behaviour_goal_stats(run, task)
            if stats is None:
                continue

            def cell(name, fmt):
                return " / ".join(fmt.format(x) for x in stats[name])
            lines.append(f"{method:16s} {run.name:6s} {cell('distance', '{:.2f}'):>22s} "
                         f"{cell('near_start', '{:.0%}'):>22s} {cell('length', '{:.0f}'):>18s} "
                         f"{cell('reached', '{:.2f}'):>20s}")
    return "\n".join(lines)


def psi(folder: str | Path, methods=("successor-esm",)) -> str:
    """Per seed with a checkpoint on this machine: how much psi varies over its final buffer
    (successor.psi_spread: percentiles of F over 256 transitions, effective rank of Psi)."""
    from .successor import load_run, psi_spread

    folder = Path(folder)
    lines = [f"{folder}: psi at the end of each run, 256 transitions from its buffer (F off the diagonal)",
             f"{'method':16s} {'seed':6s} {'F 5%':>6s} {'F 50%':>6s} {'F 95%':>6s} {'eff. rank':>9s}"]
    for method, run in _runs_with_checkpoints(folder, methods, lines):
        _, agent, buffer = load_run(run)
        x = psi_spread(agent, buffer)
        lines.append(f"{method:16s} {run.name:6s} {x['F_p05']:6.2f} {x['F_p50']:6.2f} {x['F_p95']:6.2f} "
                     f"{x['effective_rank']:9.2f}")
    return "\n".join(lines)


def _runs_with_checkpoints(folder: Path, methods, lines: list):
    """(method, run folder) for every seed under ``folder/METHOD/`` with a checkpoint here; a
    line in ``lines`` for each one without (checkpoints are not committed)."""
    for method in methods:
        for run in sorted((folder / method).glob("seed*")):
            if (run / "checkpoint.pt").exists():
                yield method, run
            else:
                lines.append(f"{method:16s} {run.name:6s} (no checkpoint here: checkpoints are not committed)")


def where_u(folder: str | Path, methods=("successor-esm",), draws: int = 5) -> str:
    """Per seed with a checkpoint here: where Alg. 2's pieces lie on its final buffer, in map cells
    from the start along the maze (the goal cell is MazeCoverage.goal_distance away): the n
    sampled transitions, the diverse set U, the n_g candidates and the k_g chosen goals; medians
    over ``draws`` selections, and the share of U in the start cell."""
    from .goals import successor_matching
    from .successor import load_run
    from .tasks import MazeCoverage, get_task

    folder = Path(folder)
    t = get_task(task_of(folder))
    coverage = MazeCoverage(t)
    cells = lambda xy: coverage.distance[tuple(t.maze_cells(xy).T)]  # noqa: E731
    lines = [f"{task_of(folder)}: map cells from the start (goal cell: "
             f"{coverage.goal_distance}); medians over {draws} selections on each run's final buffer",
             f"{'method':16s} {'seed':6s} {'sampled':>8s} {'U':>6s} {'U at start':>10s} {'candidates':>10s} {'chosen':>7s}"]
    for method, run in _runs_with_checkpoints(folder, methods, lines):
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
        lines.append(f"{method:16s} {run.name:6s} {med['sampled']:8.0f} {med['U']:6.0f} {at_start:10.0%} "
                     f"{med['candidates']:10.0f} {med['chosen']:7.0f}")
    return "\n".join(lines)


def greedy(folder: str | Path | None = None, tasks=None, episodes: int = 10) -> str:
    """How often a scripted controller that always pushes straight at the desired goal (full force,
    no learning) reaches it, on the maze of the runs under ``folder`` (or on ``tasks``): a maze it
    solves needs no exploration."""
    from .tasks import get_task

    tasks = tasks or [task_of(folder)]
    lines = []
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
        lines.append(f"{name:13s} push straight at the goal: reached in {hits}/{episodes} resets"
                     + (f" (median {np.median(steps):.0f} steps)" if steps else ""))
    return "\n".join(lines)


def where_test(folder: str | Path, methods=None) -> str:
    """Per maze run with a checkpoint (``folder`` itself, or each METHOD/seedK under it): its last
    checkpoint's deterministic test episodes (the resets of progress.csv's test success): how many
    reach the goal, the cell each ends in with its distance in cells from the start, and the mean size
    of the actions (|a| / max action; 1 is pushing flat out). A policy that sits at the start with small
    actions and one that pushes flat out into a wall both score 0.0 in progress.csv; this tells them apart."""
    from .successor import load_run_counters
    from .tasks import get_task
    from .train import TEST_STREAM, EnvPool, reset_seed, rollout

    folder = Path(folder)
    runs = [folder] if (folder / "config.json").exists() else sorted(
        p.parent for m in (methods or [d.name for d in sorted(folder.iterdir()) if d.is_dir()])
        for p in (folder / m).glob("seed*/config.json"))
    lines = []
    for run_dir in runs:
        if not (run_dir / "checkpoint.pt").exists():
            lines.append(f"{run_dir}  (no checkpoint here: checkpoints are not committed)")
            continue
        config, agent, _, counters = load_run_counters(run_dir)
        task = get_task(config.task)
        distance = task.steps_from_start()
        pool = EnvPool(task, config.n_test_episodes)
        try:
            seeds = [reset_seed(config.seed, TEST_STREAM, i) for i in range(pool.size)]
            ep = rollout(pool, task, agent, seeds, lambda desired, first_obs: desired)
        finally:
            pool.close()
        rows = np.arange(pool.size)
        cells = task.maze_cells(ep["ag"][rows, ep["length"]])
        size = [np.abs(ep["actions"][i, :ep["length"][i]]).mean() / agent.max_action for i in rows]
        ends = " ".join(f"({i},{j}):{distance[i, j]}" for i, j in cells.tolist())
        goal = distance[tuple(task.maze_cells(task.cell_xy("g"))[0])]
        lines.append(f"{run_dir}  ({counters['env_steps']:,} env steps)  test success {ep['success'].mean():.1f}  "
                     f"mean |a| {np.mean(size):.2f}\n    end cell (row,col):cells from the start (the goal is {goal})  {ends}")
    return "\n".join(lines)


def seeds(folder: str | Path, methods=None) -> str:
    """Per method and seed: the env steps run (and whether the run finished, is running or stopped), the
    best test success, the first env step at test success 0.5 and at 0.9, and the success from fresh
    resets where ``python -m esm_lite evaluate`` wrote one (final_test.json): each seed of a sweep,
    for a comparison judged seed by seed (docs/results/fig3-factors-rule.md)."""
    folder = Path(folder)
    methods = methods or sorted(p.name for p in folder.iterdir() if p.is_dir() and any(p.glob("seed*/progress.csv")))
    lines = ["| method | seed | env steps | best test success | first step at 0.5 | first step at 0.9 | fresh resets |",
             "|---|---|---|---|---|---|---|"]
    for method in methods:
        for run in sorted((folder / method).glob("seed*"), key=lambda p: int(p.name[4:]) if p.name[4:].isdigit() else 0):
            rows = read_progress(run / "progress.csv") if (run / "progress.csv").exists() else []
            if not rows:
                continue
            status = json.loads((run / "config.json").read_text()).get("status", "")
            state = "" if status == "finished" else " (running)" if status == "running" else " (stopped)"
            first = {level: next((f"{int(r['env_steps']):,}" for r in rows if r["test_success"] >= level), "-")
                     for level in (0.5, 0.9)}
            fresh = run / "final_test.json"
            fresh = f"{json.loads(fresh.read_text())['success']:.2f}" if fresh.exists() else "-"
            lines.append(f"| {method} | {run.name[4:]} | {int(rows[-1]['env_steps']):,}{state} | "
                         f"{max(r['test_success'] for r in rows):.1f} | {first[0.5]} | {first[0.9]} | {fresh} |")
    return "\n".join(lines)


HELDOUT_RULE = "docs/results/fig2.md, plan part 3"
"""Where the rule of ``heldout_verdict`` was written, and committed (2026-12-22), before its runs started."""


def heldout_verdict(folder: str | Path, methods=("successor-esm", "successor-her"), level: float = 0.9,
                    budget: int = 30_000) -> dict:
    """The committed rule for Fig. 2's headline on held-out seeds (``HELDOUT_RULE``): a seed succeeds
    when its last evaluation is at least ``level``; Fisher's exact test, two-sided, on the 2x2 table of
    seeds (method x success). The paper's claim (ESM explores better than HER) is *supported* if ESM
    has more successful seeds and p < 0.05, *contradicted* if HER has more and p < 0.05, otherwise *not
    separated*. No verdict until both methods hold the same seeds, each run finished with at least
    ``budget`` env steps.

    Returns {method: {"seeds": [...], "last": [...], "success": n}} over the finished runs (a run
    stopped short of the budget counts here but holds the verdict back), with "p",
    "verdict" (None until complete) and "waiting" (the runs not yet finished at the budget)."""
    from scipy.stats import fisher_exact

    folder = Path(folder)
    esm, her = methods
    out, waiting = {}, []
    for method in methods:
        runs = sorted((folder / method).glob("seed*/progress.csv"), key=lambda p: int(p.parent.name[4:]))
        if not runs:
            raise FileNotFoundError(f"no runs under {folder / method}: train them first (the sweep commands of "
                                    "docs/results/fig2.md, plan part 2)")
        seeds, last = [], []
        for path in runs:
            rows = read_progress(path)
            status = json.loads((path.parent / "config.json").read_text()).get("status")
            if not rows or status != "finished":
                waiting.append(f"{method}/{path.parent.name} (running or stopped)")
                continue
            if rows[-1]["env_steps"] < budget:
                waiting.append(f"{method}/{path.parent.name} (finished short of {budget:,} env steps)")
            seeds.append(int(path.parent.name[4:]))
            last.append(float(rows[-1]["test_success"]))
        out[method] = {"seeds": seeds, "last": last, "success": sum(v >= level for v in last)}
    every = sorted(set().union(*(out[m]["seeds"] for m in methods)))  # both methods on the same seeds
    waiting += [f"{m}/seed{s} (not started)" for m in methods for s in every if s not in out[m]["seeds"]
                and f"{m}/seed{s} (running or stopped)" not in waiting]
    a, b = (out[m]["success"] for m in methods)
    n_a, n_b = (len(out[m]["last"]) for m in methods)
    p = float(fisher_exact([[a, n_a - a], [b, n_b - b]])[1])
    verdict = None
    if not waiting:
        verdict = ("supported" if a > b and p < 0.05 else "contradicted" if b > a and p < 0.05
                   else f"not separated at {min(n_a, n_b)} seeds")
    return out | {"p": p, "verdict": verdict, "waiting": waiting, "level": level, "methods": tuple(methods)}


def heldout(folder: str | Path, methods=("successor-esm", "successor-her")) -> str:
    """The committed rule for Fig. 2's headline on held-out seeds (``heldout_verdict``), as text:
    each seed's last test success, the seeds at or above the level, Fisher's p and the verdict."""
    v = heldout_verdict(folder, methods)
    lines = [f"{folder}: the held-out rule ({HELDOUT_RULE}): a seed succeeds when its last evaluation is "
             f">= {v['level']}; Fisher's exact test, two-sided"]
    for method in methods:
        r = v[method]
        lines.append(f"{style(method)['label']:22s} {r['success']}/{len(r['last'])} seeds succeed; last test per seed "
                     + " ".join(f"{s}:{x:.1f}" for s, x in zip(r["seeds"], r["last"])))
    lines.append(f"p = {v['p']:.3g}; verdict: {v['verdict']}" if v["verdict"] else
                 f"p on the runs so far = {v['p']:.3g}; no verdict yet: waiting for " + ", ".join(v["waiting"]))
    return "\n".join(lines)


ANALYSES = {"seeds": seeds, "methods": method_table, "heldout": heldout, "moved": moved, "collapse": collapse, "psi": psi, "where-u": where_u, "greedy": greedy,
            "where-test": where_test}
"""``python -m esm_lite report FOLDER --analysis NAME``: name -> function(folder, methods=..., ...)."""


def analyse(name: str, folder: str | Path, methods=None, **options) -> str:
    """The analysis ``name`` of the runs under ``folder``; an unknown name is refused with the known ones."""
    if name not in ANALYSES:
        raise ValueError(unknown_name("analysis", name, ANALYSES))
    if not Path(folder).is_dir():
        raise FileNotFoundError(f"no folder {folder}: give a folder of METHOD/seedK runs (e.g. data/fig2/point-smaze)")
    kwargs = {"methods": tuple(methods)} if methods else {}
    if name == "moved":
        kwargs.update(options)
    if name == "greedy":
        return greedy(folder)
    return ANALYSES[name](folder, **kwargs)
