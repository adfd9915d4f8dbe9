"""Intervals for the results pages (docs/results/): a bootstrap interval of the median over seeds,
and a page's results and setup tables made from stored run folders.

    python -m esm_lite report FOLDER [FOLDER ...] --interval [--until N]

prints both tables. The per-run numbers come from ``esm_lite.sweep.summarize_run`` (first env step
at a level, final test success, fresh-reset success from final_test.json); this module only groups
runs and adds the intervals.
"""
from __future__ import annotations

import math
import os
import statistics
import warnings
from collections import defaultdict
from pathlib import Path

import numpy as np

from .runs import Run
from .sweep import LEVELS, find_runs, summarize_run

NEVER = 1e12  # a run that never reached a level: past any budget (a censored value, shown as "> budget")


def median_interval(values, level: float = 0.95, seed: int = 0, method: str = "percentile",
                    resamples: int = 9999) -> tuple[float, float, float]:
    """(median, low, high): the median of ``values`` and a bootstrap interval of it at ``level``
    (``scipy.stats.bootstrap``, ``method`` "percentile" or "BCa", ``resamples`` resamples from a
    generator seeded with ``seed``). With all values equal the interval is that value. With 3
    values the interval is close to their range: few seeds, wide intervals."""
    from scipy.stats import bootstrap

    data = np.asarray(list(values), dtype=float)
    if data.ndim != 1 or data.size < 2:
        raise ValueError(f"median_interval needs at least 2 values, got {data.size}: "
                         "one seed gives no interval")
    if not np.all(np.isfinite(data)):
        raise ValueError("median_interval needs finite values (give a run that never reached a level "
                         "a value past its budget, e.g. esm_lite.stats.NEVER)")
    if not 0 < level < 1:
        raise ValueError(f"level {level}: give a confidence level between 0 and 1, e.g. 0.95")
    median = float(np.median(data))
    if np.all(data == data[0]):
        return median, median, median
    with warnings.catch_warnings():  # a resample distribution with ties warns; the interval stands
        warnings.simplefilter("ignore")
        result = bootstrap((data,), np.median, confidence_level=level, n_resamples=resamples,
                           method=method, random_state=np.random.default_rng(seed), vectorized=True)
    low, high = float(result.confidence_interval.low), float(result.confidence_interval.high)
    if math.isnan(low) or math.isnan(high):  # BCa on a degenerate resample distribution
        raise ValueError(f"the {method} interval is undefined for {data.tolist()}; use method='percentile'")
    return median, min(low, median), max(high, median)


def _steps(x: float, budget: float) -> str:
    return f"> {budget:,.0f}" if x > budget else f"{x:,.0f}"


def steps_cell(values, budget: float, level: float = 0.95) -> str:
    """'median [low, high]' of first env steps over seeds, a run that never reached counting
    as past the budget (``None`` in ``values``); any bound past the budget shown as '> budget'."""
    keyed = [NEVER if v is None else float(v) for v in values]
    if len(keyed) < 2:
        return _steps(keyed[0], budget) + " (1 seed)" if keyed else "-"
    m, low, high = median_interval(keyed, level)
    if low > budget:
        return _steps(m, budget)  # no seed's median run reached it, nor any resample's
    return f"{_steps(m, budget)} [{_steps(low, budget)}, {_steps(high, budget)}]"


def value_cell(values, level: float = 0.95) -> str:
    """'median [low, high]' of values in [0, 1] (test success) over seeds."""
    values = [float(v) for v in values if v is not None]
    if not values:
        return "-"
    if len(values) < 2:
        return f"{values[0]:.2f} (1 seed)"
    m, low, high = median_interval(values, level)
    return f"{m:.2f} [{low:.2f}, {high:.2f}]"


POOL_IGNORES = ("seed", "steps", "device", "torch_threads")  # settings that do not make runs differ for pooling


def _label(run_dir: Path, folder: Path, settings: dict) -> str:
    """A run's setting: the path from ``folder`` to the folder of its seedK folder (the sweep's
    CRITIC-GOALS[_KEY=VALUE] name, as ``sweep.report`` names it); runs directly under ``folder``, or
    in a folder not named CRITIC-GOALS (e.g. data/benchmarks/fetch-push/default), get CRITIC-GOALS
    before that name."""
    relative = run_dir.parent.relative_to(folder) if run_dir.parent != folder else Path(folder.name)
    name, prefix = str(relative), f"{settings.get('critic')}-{settings.get('goals')}"
    if "critic" not in settings:  # a run of other code (benchmarks/reference.py: stable-baselines3)
        return name
    return name if relative.name.startswith(prefix) else f"{prefix} ({name})"


def group_runs(folders, until: int | None = None, pool: bool = False) -> dict[str, list[dict]]:
    """{setting: [summarize_run row per run]} over the runs under ``folders``. A run's setting is
    named by ``_label``, so the same setting in two folders (more seeds run elsewhere) is one group; with ``pool``, runs whose
    stored settings are equal but for ``POOL_IGNORES`` are one group, named after the first folder.
    Where the runs are of more than one task, each name starts with its task."""
    if isinstance(folders, (str, os.PathLike)):
        folders = [folders]
    found = [(run_dir, Path(folder), Run(run_dir).record().get("settings", {}))
             for folder in folders for run_dir in find_runs(folder)]
    several_tasks = len({settings.get("task") for *_, settings in found}) > 1
    groups: dict[str, list[dict]] = defaultdict(list)
    names: dict[tuple, str] = {}
    for run_dir, folder, settings in found:
        summary = summarize_run(run_dir, until)
        summary["folder"] = str(Path(run_dir).parent)
        if summary["seed"] is None:  # runs written by other code (benchmarks/reference.py) keep it in their settings
            summary["seed"] = settings.get("seed")
        label = _label(Path(run_dir), folder, settings)
        if several_tasks and not label.startswith(f"{settings.get('task')}/"):
            label = f"{settings.get('task')}: {label}"
        if pool:
            key = tuple(sorted((k, str(v)) for k, v in settings.items() if k not in POOL_IGNORES))
            label = names.setdefault(key, label)
        groups[label].append(summary)
    for runs in groups.values():
        runs.sort(key=lambda r: r["seed"] if r["seed"] is not None else -1)
    return dict(sorted(groups.items()))


def seeds_text(seeds) -> str:
    """'0-2' for consecutive seeds, '0, 3, 7' otherwise."""
    seeds = sorted(s for s in seeds if s is not None)
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"{seeds[0]}-{seeds[-1]}"
    return ", ".join(map(str, seeds))


def results_table(groups: dict[str, list[dict]], levels=LEVELS, level: float = 0.95) -> str:
    """A page's results table: per setting the seeds, how many reached each test-success level,
    the median first env step at each level and the median final test success with a bootstrap
    ``level`` interval (``median_interval``), the fresh-reset success (final_test.json, 100 resets
    that training and its evaluations never use) where a run has one for its last row read, and the
    success of the last epoch's training rollouts at their own behaviour goals (Fig. 4)."""
    pct = f"{level:.0%}"
    head = (["setting", "seeds", "env steps"] + [f"seeds reaching {x}" for x in levels]
            + [f"first step at {x}: median [{pct}]" for x in levels]
            + [f"final test: median [{pct}]", f"fresh resets: median [{pct}]",
               f"final behaviour-goal success: median [{pct}]"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for setting, runs in groups.items():
        budget = min(r["env_steps"] for r in runs)  # a level not reached by then may be reached later
        steps = sorted({r["env_steps"] for r in runs})
        reached = [f"{sum(r[f'steps_to_{x}'] is not None for r in runs)}/{len(runs)}" for x in levels]
        firsts = [steps_cell([r[f"steps_to_{x}"] for r in runs], budget, level) for x in levels]
        fresh = [r["final_fresh"] for r in runs if r["final_fresh"] is not None]
        fresh_cell = value_cell(fresh, level) if len(fresh) == len(runs) else (
            f"{value_cell(fresh, level)}, {len(fresh)} of {len(runs)} runs" if fresh else "-")
        span = f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}"
        cells = ([setting, f"{len(runs)} ({seeds_text(r['seed'] for r in runs)})", span] + reached
                 + firsts + [value_cell([r["final_test"] for r in runs], level), fresh_cell,
                             value_cell([r["final_behavior"] for r in runs], level)])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fisher_lines(groups: dict[str, list[dict]], levels=LEVELS) -> str:
    """For exactly two settings: per test-success level, the seeds of each that reached it (as in
    ``results_table``) and Fisher's exact test, two-sided, of that 2x2 table (``scipy.stats.fisher_exact``).
    Read the runs to one budget first (``group_runs(..., until=N)``): a count at unequal budgets is not a comparison."""
    from scipy.stats import fisher_exact

    if len(groups) != 2:
        raise ValueError(f"Fisher's test compares two settings, got {len(groups)}: {', '.join(groups) or 'none'}; "
                         "give the folders of two settings (or --pool runs of equal settings into one)")
    (name_a, runs_a), (name_b, runs_b) = groups.items()
    budgets = sorted({r["env_steps"] for r in runs_a + runs_b})
    read = (f"{budgets[0]:,} env steps" if len(budgets) == 1
            else f"{budgets[0]:,}-{budgets[-1]:,} env steps: unequal budgets, not a comparison")
    lines = [f"Fisher's exact test, two-sided, seeds reaching each level ({name_a} against {name_b}; runs read to {read}):"]
    for x in levels:
        a = sum(r[f"steps_to_{x}"] is not None for r in runs_a)
        b = sum(r[f"steps_to_{x}"] is not None for r in runs_b)
        p = fisher_exact([[a, len(runs_a) - a], [b, len(runs_b) - b]])[1]
        lines.append(f"- {x}: {a}/{len(runs_a)} against {b}/{len(runs_b)}, p = {p:.3g}")
    return "\n".join(lines)


def _width(settings: dict) -> str:
    """Layers x width of the networks; a critic of its own width (``critic_hidden``) is named apart."""
    width = f"{settings.get('layers', '?')}x{settings.get('hidden', '?')}"
    if settings.get("critic_hidden"):
        width += f" (critic {settings.get('layers', '?')}x{settings['critic_hidden']})"
    return width


def setup_table(groups: dict[str, list[dict]]) -> str:
    """A page's setup table, from each run's config.json and progress.csv: task, critic, behaviour
    goals, env steps, updates per env step (measured: updates over env steps at the last row),
    batch, width, n-step target, exploration noise, seeds, and the wall-clock per run (as stored:
    runs often shared the 2 cores, so it bounds the cost from above)."""
    head = ["setting", "task", "critic", "goals", "env steps", "updates per env step", "batch", "width",
            "n-step", "noise", "seeds", "wall-clock per run, s (median, range)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for setting, runs in groups.items():
        settings = [Run(Path(r["run"])).record().get("settings", {}) for r in runs]
        rows = [Run(Path(r["run"])).rows() for r in runs]
        ratios = [rs[-1]["updates"] / rs[-1]["env_steps"] for rs in rows if rs and rs[-1]["env_steps"]]

        def one(key, fmt=str):
            values = sorted({fmt(s.get(key)) for s in settings}, key=str)
            return " / ".join(values)

        noise = one("noise_beta", lambda b: {None: "white", 0.0: "white", 1.0: "pink", 2.0: "red"}.get(b, f"beta {b}"))
        walls = [r["wall_s"] for r in runs if r["wall_s"] is not None]
        wall = (f"{statistics.median(walls):,.0f} ({min(walls):,.0f}-{max(walls):,.0f})" if walls else "-")
        steps = sorted({r["env_steps"] for r in runs})
        cells = [setting, one("task"), one("critic"), one("goals"),
                 f"{steps[0]:,}" if len(steps) == 1 else f"{steps[0]:,}-{steps[-1]:,}",
                 (f"{min(ratios):.2f}" if max(ratios) - min(ratios) < 0.005 else f"{min(ratios):.2f}-{max(ratios):.2f}")
                 if ratios else "-",
                 one("batch_size"), " / ".join(sorted({_width(s) for s in settings})),
                 one("n_step", lambda n: str(n or 1)), noise, seeds_text(r["seed"] for r in runs), wall]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def wall_table(groups: dict[str, list[dict]], level: float = 0.9, confidence: float = 0.95) -> str:
    """Wall-clock per setting: seconds from the start of each run to its first evaluation with test
    success >= ``level`` (progress.csv's wall_s), per seed and as a median with a bootstrap interval,
    and the env steps per second over the whole run. Wall-clock is not deterministic: it depends on
    what else shared the machine."""
    head = ["setting", "seeds", f"s to test success >= {level} per seed", f"median [{confidence:.0%}]",
            "env steps per s over the run (median)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for setting, runs in groups.items():
        times, rates = [], []
        for r in runs:
            rows = Run(Path(r["run"])).rows()
            times.append(next((row["wall_s"] for row in rows if row["test_success"] >= level), None))
            if rows and rows[-1].get("wall_s"):
                rates.append(rows[-1]["env_steps"] / rows[-1]["wall_s"])
        per_seed = " / ".join("never" if t is None else f"{t:.1f}" for t in times)
        cell = "-"  # a seed that never reached the level leaves the median's time unknown
        if None not in times and len(times) > 1:
            m, low, high = median_interval(times, confidence)
            cell = f"{m:.1f} [{low:.1f}, {high:.1f}]"
        rate = f"{statistics.median(rates):.0f}" if rates else "-"
        lines.append(f"| {setting} | {len(runs)} ({seeds_text(r['seed'] for r in runs)}) | {per_seed} | {cell} | {rate} |")
    return "\n".join(lines)


def final_table(groups: dict[str, list[dict]], columns, confidence: float = 0.95) -> str:
    """Per setting, the median over seeds of each run's last value (at its last row read) of each
    progress.csv column of ``columns`` (e.g. farthest_cell, goal_moved, psi_rank), with a bootstrap
    interval."""
    head = ["setting", "seeds"] + [f"final {c}: median [{confidence:.0%}]" for c in columns]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for setting, runs in groups.items():
        cells = []
        for column in columns:
            last = []
            for r in runs:
                rows = [row for row in Run(Path(r["run"])).rows() if row["env_steps"] <= r["env_steps"]]
                value = rows[-1].get(column) if rows else None
                if isinstance(value, (int, float)) and not math.isnan(value):
                    last.append(value)
            cells.append(value_cell(last, confidence) if last else "-")
        lines.append(f"| {setting} | {len(runs)} ({seeds_text(r['seed'] for r in runs)}) | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def interval_report(folders, until: int | None = None, level: float = 0.95, pool: bool = False,
                    wall: float | None = None, final=None, fisher: bool = False) -> str:
    """Both tables of a results page for the runs under ``folders`` (read up to ``until`` env steps;
    ``pool``: see ``group_runs``), and which folders each setting's runs came from; with ``wall``,
    the wall-clock table (``wall_table``) at that test-success level instead; with ``final``, the
    last values of those progress.csv columns instead (``final_table``)."""
    groups = group_runs(folders, until, pool)
    if wall is not None:
        return wall_table(groups, wall, level)
    if final:
        return final_table(groups, final, level)
    sources = "\n".join(f"- {s}: " + ", ".join(sorted({r['folder'] for r in runs})) for s, runs in groups.items())
    note = f" (every run read up to {until:,} env steps)" if until else ""
    return (f"Results{note}; intervals: bootstrap {level:.0%} interval of the median over seeds "
            f"(esm_lite.stats.median_interval); a run that never reached a level counts as past the budget.\n\n"
            f"{results_table(groups, level=level)}\n\nSetup (config.json, progress.csv):\n\n{setup_table(groups)}\n\n"
            f"Runs:\n{sources}" + (f"\n\n{fisher_lines(groups)}" if fisher else ""))
