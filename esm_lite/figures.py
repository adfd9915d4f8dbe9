"""Figures drawn from stored runs under ``data/``, one function per figure.

Runs are stored as ``data/FIGURE/TASK/VARIANT/seedK/progress.csv`` (the run format of
``esm_lite.train``). Curves are drawn as the median over seeds with the 25th-75th
percentile band, as in the paper; no seed is extrapolated past its last row. The
backend is matplotlib's own choice (Agg where there is no display; the tests set
MPLBACKEND=Agg), so figures also show inline in a notebook.
"""
from __future__ import annotations

import contextlib
import csv
import json
import re
import textwrap
import warnings
from functools import partial
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from .methods import CRITICS, method, style
from .runs import Run, read_progress
from .stats import seeds_text as seed_range

DATA = Path(__file__).resolve().parents[1] / "data"
VARIANT_LOOKS = (("-.", "s"), ("--", "^"), ((0, (8, 2, 1, 2)), "D"), ("-", "v"), (":", "x"), ((0, (1, 1)), "*"))
"""Line style and marker for several settings of one method in one panel (the method keeps its colour)."""
EXTRA_LOOKS = tuple((d, mk) for mk in ("o", "P", "h", "+", "1", "p") for d, _ in VARIANT_LOOKS)
"""Further looks, once VARIANT_LOOKS are taken: every dash again with other markers."""


def completed_runs(variant: str | Path, seeds=None, by_seed: bool = False) -> list[list[dict]] | dict[int, list[dict]]:
    """The progress rows of each ``variant/seed*/`` run (only ``seeds``, a collection of seed numbers,
    where given), seed by seed (``by_seed``: as {seed: rows}), less any run still in progress
    (its config.json status "running") that holds fewer env steps than the longest of the others:
    a curve cut to it would show a shorter budget than its finished seeds hold. Each run left out
    is named in a warning; a "running" run as long as the others (one whose process has stopped) stays."""
    paths = sorted(Path(variant).glob("seed*/progress.csv"))
    if seeds is not None:
        wanted = {int(n) for n in seeds}
        paths = [p for p in paths if p.parent.name[4:].isdigit() and int(p.parent.name[4:]) in wanted]
    runs = [read_progress(p) for p in paths]
    def steps(rows):
        return rows[-1]["env_steps"] if rows else 0
    def running(path):
        config = path.parent / "config.json"
        return config.exists() and json.loads(config.read_text()).get("status", "") == "running"
    done = [steps(r) for p, r in zip(paths, runs) if not running(p)]
    longest = max(done, default=max(map(steps, runs), default=0))
    kept = {}
    for path, rows in zip(paths, runs):
        if running(path) and steps(rows) < longest:
            warnings.warn(f"{path.parent}: still running at {steps(rows):,.0f} env steps, left out of the curve "
                          f"(the others hold {longest:,.0f})", stacklevel=2)
            continue
        kept[path] = rows
    if by_seed:
        return {int(p.parent.name[4:]): rows for p, rows in kept.items() if p.parent.name[4:].isdigit()}
    return list(kept.values())


def load_curves(folder: str | Path, column: str = "test_success", seeds=None) -> dict:
    """{variant: (env_steps (T,), values (seeds, T), n_seeds)} from ``folder/VARIANT/seed*/`` (only the
    seed numbers in ``seeds``, where given: a figure that names its seeds stays as it is when runs are added).

    Seeds are lined up epoch by epoch, cut to the shortest run (a run still in progress is left
    out where it is shorter: ``completed_runs``): right for fixed-length
    episodes (the Fetch tasks), where every epoch has the same env steps. For the mazes,
    whose epochs differ in env steps, use ``curves_on_step_grid``."""
    folder = Path(folder)
    curves = {}
    for variant in sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []:
        runs = [r for r in completed_runs(variant, seeds) if r]
        if runs:
            curves[variant.name] = curve_of_runs(runs, column)
    if not curves:
        raise FileNotFoundError(f"no runs under {folder}/VARIANT/seed*/progress.csv; train them first "
                                "(see README.md) or check the path")
    return curves


def curve_of_runs(runs: list[list[dict]], column: str = "test_success") -> tuple:
    """(env_steps (T,), values (seeds, T), n_seeds) of runs' progress rows, lined up epoch by epoch
    and cut to the shortest run."""
    n = min(len(r) for r in runs)
    steps = np.array([row["env_steps"] for row in runs[0][:n]])
    return steps, np.array([[row[column] for row in r[:n]] for r in runs]), len(runs)


MATCHED_POOL = {"fetch-push": {"successor-her_successor_batches=1": "benchmarks/fetch-push/default"}}
"""Runs of the same settings, other seeds, that the matched Fig. 3 pools into a variant: on push the
successor critic's seeds 3-5 (the held-out check of the push default), so that both critics have 6."""


def pooled_curves(data: str | Path, task: str, column: str = "test_success") -> dict:
    """``load_curves`` of data/fig3-matched/TASK with the seeds of MATCHED_POOL added to their variant;
    a ValueError where a pooled run's settings differ from the variant's in more than ``stats.POOL_IGNORES``
    (the seed, the budget, the device), the same rule as ``report --pool``."""
    folder = Path(data) / "fig3-matched" / task
    curves = load_curves(folder, column)
    for variant, extra in MATCHED_POOL.get(task, {}).items():
        if variant not in curves or not (Path(data) / extra).is_dir():
            continue
        def settings(path):  # the rule by which the report pools runs (stats.POOL_IGNORES)
            from .stats import POOL_IGNORES
            found = json.loads(Path(path).read_text()).get("settings", {})
            return {k: v for k, v in found.items() if k not in POOL_IGNORES}
        mine, theirs = sorted((folder / variant).glob("seed*/config.json")), sorted((Path(data) / extra).glob("seed*/config.json"))
        differ = [str(p) for p in theirs if mine and settings(p) != settings(mine[0])]
        if differ:
            raise ValueError(f"{differ[0]}: other settings than {mine[0]}; pool only runs that differ in the seed")
        runs = [r for r in completed_runs(folder / variant) + completed_runs(Path(data) / extra) if r]
        curves[variant] = curve_of_runs(runs, column)
    return curves


def steps_to(steps: np.ndarray, values: np.ndarray, level: float) -> float | None:
    """First env-step count at which the median over seeds reaches ``level`` (None if never)."""
    median = np.median(values, axis=0)
    hit = np.flatnonzero(median >= level)
    return float(steps[hit[0]]) if hit.size else None


def plot_median_band(ax, curves: dict, ylabel: str, notes: dict | None = None, ylim=(-0.02, 1.02),
                     labels: dict | None = None) -> None:
    """Median line and 25th-75th percentile band of every variant on one axis, each in the
    colour and line style of its method (esm_lite.methods); where no method has two settings
    (``_KEY=VALUE``) in the panel, a setting keeps its critic's line style; where the curves end more than 5 % apart, each
    label gives its last step; ``notes`` adds text to a label; ``labels`` replaces a method's label (a
    plain name for a folder's ``_KEY=VALUE`` settings);
    the y axis spans ``ylim`` (success rates: 0 to 1, a little below 0 so that a curve at 0 shows); when every
    median and quartile is 0, the panel says so."""
    used = set()
    bases = [(m.goals, m.critic) for m in map(method, curves) if m is not None]
    one_each = len(bases) == len(set(bases))  # no method in the panel with two settings
    unequal = ends_apart(curves)
    for i, (name, (steps, values, n_seeds)) in enumerate(curves.items()):
        median = np.median(values, axis=0)
        lo, hi = np.percentile(values, [25, 75], axis=0)
        look = style(name, i)
        look["label"] = (labels or {}).get(name, look["label"])
        m = method(name)
        if one_each and m is not None and m.variant and m.critic:
            look["linestyle"] = CRITICS[m.critic][1]  # the only setting of its method here: its critic's line style
        marker = None
        if (look["color"], look["linestyle"], None) in used:  # settings of one method: same colour, another look
            look["linestyle"], marker = next((d, mk) for d, mk in VARIANT_LOOKS + EXTRA_LOOKS
                                             if (look["color"], d, mk) not in used and (look["color"], d, None) not in used)
        used.add((look["color"], look["linestyle"], marker))
        label = (f"{look['label']}{(notes or {}).get(name, '')} ({n_seeds} seed{'s' if n_seeds != 1 else ''}"
                 + (f", to {int(steps[-1]):,} steps)" if unequal else ")"))
        ax.plot(steps, median, linestyle=look["linestyle"], color=look["color"], lw=2, label=label,
                marker=marker, markevery=max(1, len(steps) // 8), markersize=5)
        ax.fill_between(steps, lo, hi, color=look["color"], alpha=0.2)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.set_xlim(left=0)
    ax.set_ylim(*ylim)
    same = coinciding_medians(curves)
    if same:
        names = "; ".join(" = ".join(style(m)["label"] for m in group) for group in same)
        ax.text(0.01, 0.98, names + (":\n" if len(names) > 30 else ": ") + "the same median at every evaluation "
                "(drawn over each other)",
                transform=ax.transAxes, ha="left", va="top", fontsize=7, color="0.25")
    if curves and all(not np.percentile(v, 75, axis=0).any() for _, v, _ in curves.values()):
        ax.text(0.5, 0.5, "every median and 25th-75th percentile is 0 at every evaluation",
                transform=ax.transAxes, ha="center", va="center", fontsize=9, color="0.3")
    ax.grid(alpha=0.3)
    longest = max((len(t) for t in ax.get_legend_handles_labels()[1]), default=0)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=1 if longest > 34 else 2,
              fontsize=8)  # below the axis label: covers no curve


def coinciding_medians(curves: dict) -> list[list[str]]:
    """Groups of two or more curves whose medians are equal at every point of the same steps
    (on a figure they lie on top of each other)."""
    groups: dict = {}
    for name, (steps, values, _) in curves.items():
        key = (np.asarray(steps).tobytes(), np.median(values, axis=0).tobytes())
        groups.setdefault(key, []).append(name)
    return [names for names in groups.values() if len(names) > 1]


def seeds_text(curves: dict) -> str:
    """How many seeds stand behind the curves of a panel: "10 seeds", or "3 or 10 seeds"."""
    return " or ".join(map(str, sorted({n for _, _, n in curves.values()}))) + " seeds"


def budget(curves: dict) -> int:
    return int(max(steps[-1] for steps, _, _ in curves.values()))


def budget_text(curves: dict) -> str:
    """The last step of a panel's curves: "150,000", or "100,000-117,000" where they end more than 5 % apart."""
    ends = sorted(int(steps[-1]) for steps, _, _ in curves.values())
    return f"{ends[0]:,}-{ends[-1]:,}" if ends_apart(curves) else f"{ends[-1]:,}"


def ends_apart(curves: dict) -> bool:
    """Whether a panel's curves end more than 5 % apart in env steps (not the few steps by
    which the step grids of maze runs differ)."""
    ends = [int(steps[-1]) for steps, _, _ in curves.values()]
    return bool(ends) and min(ends) < 0.95 * max(ends)


def fig3(data: str | Path = DATA, tasks=("fetch-push", "fetch-pick-place"), matched: bool = False):
    """Fig. 3, lite: test success of the successor Q-net against the UVFA critic, both with
    HER and desired behaviour goals, from ``data/fig3/TASK/CRITIC/seedK/``; with ``matched``,
    the runs with the same gradient bound and samples per update for both critics, from
    ``data/fig3-matched/`` (python -m esm_lite reproduce fig3-matched), pooled with the held-out seeds
    of the same settings (``MATCHED_POOL``)."""
    folder = Path(data) / ("fig3-matched" if matched else "fig3")
    present = [t for t in tasks if (folder / t).is_dir()]
    if not present:
        raise FileNotFoundError(f"no Fig. 3 runs under {folder}; python -m esm_lite reproduce fig3"
                                f"{'-matched' if matched else ''} --plan gives the runs that make them")
    fig, axes = plt.subplots(1, len(present), figsize=(5.5 * len(present), 4), squeeze=False)
    for ax, task in zip(axes[0], present):
        curves = pooled_curves(data, task) if matched else load_curves(folder / task)
        plot_median_band(ax, curves, "test success rate", labels=FACTOR_LABELS if matched else None)
        ax.set_title(f"{task}: median, 25-75th pct; budget {budget_text(curves)} steps\n"
                     f"{compute_text(folder / task)}", fontsize=10)
    fig.suptitle("Fig. 3 (lite): successor Q-net vs UVFA critic, HER"
                 + ("; the same gradient bound and samples per update" if matched else ""))
    fig.tight_layout()
    return fig


FACTOR_LABELS = {"uvfa-her_clip_uvfa=1": "UVFA critic (matched)",
                 "uvfa-her_clip_uvfa=1_critic_hidden=386": "UVFA, the successor's capacity",
                 "uvfa-her_clip_uvfa=1_uvfa_output=sigmoid": "UVFA, Q bounded to [0, 1]",
                 "uvfa-her_clip_uvfa=1_uvfa_groups=2": "UVFA, the successor's two-step optimiser",
                 "successor-her_successor_batches=1": "successor critic (matched)",
                 "successor-her_unit_features=0": "successor, raw heads",
                 "successor-her_successor_joint=1": "successor, one optimiser step"}
"""Plain names of the matched critics and of their one-change variants (docs/results/fig3-factors-rule.md)."""


def fig3_factors(data: str | Path = DATA, task: str = "fetch-push"):
    """The factors of the matched Fig. 3: test success (median, 25th-75th percentile over seeds) of
    each one-change variant of ``data/fig3-factors/TASK/``, UVFA's left and the successor critic's
    right, each panel with its matched critic on the same seeds 0-2 (``data/fig3-matched/TASK/``,
    where present). A variant whose seeds hold different budgets (a screen to 100,000 env steps) is
    drawn to the shortest."""
    from .successor import plot_runs

    folder = Path(data) / "fig3-factors" / task
    if not folder.is_dir():
        raise FileNotFoundError(f"no factor runs under {folder}; docs/results/fig3-factors-rule.md gives the sweeps "
                                "(python -m esm_lite reproduce fig3-factors --plan)")
    curves = load_curves(folder)
    matched = Path(data) / "fig3-matched" / task
    if matched.is_dir():
        curves |= {m: c for m, c in load_curves(matched, seeds=range(3)).items() if m in FACTOR_LABELS}
    colors = ["0.2", "tab:orange", "tab:green", "tab:purple"]
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.4), sharey=True)
    for ax, critic in zip(axes, ("uvfa", "successor")):
        names = [m for m in FACTOR_LABELS if m.startswith(critic + "-") and m in curves]
        names += sorted(m for m in curves if m.startswith(critic + "-") and m not in FACTOR_LABELS)
        if not names:
            ax.set_axis_off()
            continue
        plot_runs(ax, curves, {m: FACTOR_LABELS.get(m, m) for m in names}, "test success rate",
                  {m: colors[i % len(colors)] for i, m in enumerate(names)}, ylim=(-0.02, 1.02))
        ax.set_title(f"{task}, HER: the {'UVFA' if critic == 'uvfa' else 'successor'} critic, one change at a time",
                     fontsize=10)
    fig.suptitle("What makes the successor critic learn push: 3x256 networks, batch 256, 0.4 updates per env step",
                 fontsize=10)
    fig.tight_layout()
    return fig


def critics(data: str | Path = DATA, tasks=("fetch-reach", "fetch-push"), folder: str | Path | None = None):
    """The critic benchmark: test success of UVFA and of the successor critic (both readings
    of phi, and raw or unit heads where stored) with HER, per task, from
    ``data/benchmarks/critics/TASK/VARIANT/seedK/`` (python -m esm_lite reproduce critics), or ``folder/TASK/...``."""
    folder = Path(folder) if folder is not None else Path(data) / "benchmarks" / "critics"
    present = [t for t in tasks if (folder / t).is_dir()]
    if not present:
        raise FileNotFoundError(f"no critic benchmark runs under {folder}; python -m esm_lite reproduce critics "
                                "--plan gives the runs that make them")
    fig, axes = plt.subplots(1, len(present), figsize=(5.5 * len(present), 4.2), squeeze=False)
    for ax, task in zip(axes[0], present):
        curves = load_curves(folder / task)
        plot_median_band(ax, curves, "test success rate")
        ax.set_title(f"{task}: median, 25-75th pct; budget {budget(curves):,} steps", fontsize=9)
    fig.suptitle("Critic benchmark: UVFA and the successor Q-net, HER")
    fig.tight_layout()
    return fig


def raw_heads(data: str | Path = DATA, task: str = "fetch-reach"):
    """Why the successor critic's heads sit on the unit sphere: the critic loss (log scale)
    and test success of psi^T phi with raw heads (unit_features=0) and with unit heads (1),
    HER, from ``data/benchmarks/critics/TASK/successor-her_unit_features=*/``."""
    folder = Path(data) / "benchmarks" / "critics" / task
    names = sorted(p.name for p in folder.glob("successor-her_unit_features=*") if p.is_dir())
    if not names:
        raise FileNotFoundError(f"no successor-her_unit_features=* runs under {folder}; "
                                "python -m esm_lite sweep --task fetch-reach --critic successor --goals her "
                                f"--grid unit_features=0,1 --seeds 0 1 2 --out {folder}")
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    for ax, column, label in ((axes[0], "critic_loss", "critic loss (squared TD error, per epoch)"),
                              (axes[1], "test_success", "test success rate")):
        curves = {n: c for n, c in load_curves(folder, column).items() if n in names}
        top = max(float(np.max(v)) for _, v, _ in curves.values())
        plot_median_band(ax, curves, label, ylim=(1e-4, 2 * top) if column == "critic_loss" else (-0.02, 1.02))
        if column == "critic_loss":
            ax.set_yscale("log")
        ax.set_title(f"{task}: median, 25-75th pct; {seeds_text(curves)}; budget {budget(curves):,} steps", fontsize=9)
    fig.suptitle("psi^T phi with raw heads against unit heads (unit_features), successor critic, HER")
    fig.tight_layout()
    return fig


def draw_maze(ax, task: str) -> None:
    """The walls (grey), start cell (S) and goal cell (G) of a maze task's map, drawn in the
    environment's x-y coordinates (gymnasium-robotics centres the map on the origin)."""
    from .tasks import get_task

    t = get_task(task)
    maze_map = t.env_kwargs.get("maze_map")
    if maze_map is None:
        raise ValueError(f"task {task!r} has no maze map; choose a maze task (point-umaze, point-medium, ...)")
    scale = t.maze_scale
    rows, cols = len(maze_map), len(maze_map[0])
    walls = np.array([[cell == 1 for cell in row] for row in maze_map], float)
    half_w, half_h = cols * scale / 2, rows * scale / 2
    ax.imshow(walls, cmap="Greys", vmin=0, vmax=1.6, origin="upper", extent=(-half_w, half_w, -half_h, half_h))
    for i, row in enumerate(maze_map):
        for j, cell in enumerate(row):
            if cell in ("r", "g"):
                x, y = (j + 0.5) * scale - half_w, half_h - (i + 0.5) * scale
                ax.text(x, y, "S" if cell == "r" else "G", ha="center", va="center", fontsize=12,
                        color="tab:green" if cell == "r" else "tab:red", weight="bold")
    ax.set_xticks([])
    ax.set_yticks([])


FIG2_TASK = "point-smaze"
"""The lite Fig. 2's maze: an S-shaped corridor that a push straight at the goal never
solves and on which HER's median test success stays at 0 (data/RESULTS.md)."""


def curves_on_step_grid(folder: str | Path, column: str = "test_success", points: int = 60, seeds=None) -> dict:
    """{method: (env_steps (points,), values (seeds, points), n_seeds)} from
    ``folder/METHOD/seed*/progress.csv``, every seed read on one env-step grid.

    On the mazes an epoch has as many env steps as its rollouts took (a rollout ends at its
    behaviour goal), so rows of different seeds or methods are at different step counts.
    Each seed's value at step x is its last evaluation at or before x; a method's grid runs
    from the latest first evaluation to the earliest last one of its seeds, so no seed is
    extrapolated (and a method whose runs stopped early ends early). ``seeds``: only these seed numbers.
    """
    folder = Path(folder)
    runs = {}
    for variant in sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []:
        rows = [r for r in completed_runs(variant, seeds) if r and column in r[0]]  # e.g. psi_rank: successor runs only
        if rows:
            runs[variant.name] = [(np.array([x["env_steps"] for x in r]), np.array([x[column] for x in r]))
                                 for r in rows]
    if not runs:
        raise FileNotFoundError(f"no runs with a {column} column under {folder}/METHOD/seed*/progress.csv; "
                                "train them first (python -m esm_lite reproduce fig2 --plan) or check the path")
    curves = {}
    for name, seeds in runs.items():
        grid = np.linspace(max(x[0] for x, _ in seeds), min(x[-1] for x, _ in seeds), points)
        curves[name] = (grid, np.array([v[np.searchsorted(x, grid, side="right") - 1] for x, v in seeds]), len(seeds))
    return curves


def moved_by_window(folder: str | Path, methods=None, window: int = 20_000, until: int | None = None):
    """How often each method's training rollouts moved the block (progress.csv ``goal_moved``,
    on Fetch), per window of ``window`` env steps up to ``until`` (default: the steps every run
    of ``methods``, the METHOD folders under ``folder``, holds; all of them by default), so that
    runs of different lengths are compared over the same steps. Returns (window edges,
    {method: [{"seed", "moved" (one share per window: the mean over its epochs), "first_0.5" (env
    steps of the first evaluation at test success >= 0.5, None if none), "last_5_tests" (mean test
    success of the last 5 evaluations)}, ...]}), each read up to ``until``."""
    folder = Path(folder)
    folders = sorted(p for p in folder.iterdir() if p.is_dir()) if folder.is_dir() else []
    if methods is not None:
        if set(methods) - {p.name for p in folders}:
            raise ValueError(f"methods {', '.join(sorted(set(methods) - {p.name for p in folders}))}: no such folder "
                             f"under {folder} (it has {', '.join(p.name for p in folders) or 'none'})")
        folders = [p for p in folders if p.name in methods]
    runs = {f.name: [(p.parent.name, rows) for p in sorted(f.glob("seed*/progress.csv"))
                     if (rows := read_progress(p)) and "goal_moved" in rows[0]] for f in folders}
    if methods is not None and [m for m, seeds in runs.items() if not seeds]:
        raise ValueError(f"methods {', '.join(m for m, seeds in runs.items() if not seeds)}: no runs with a goal_moved "
                         "column (a Fetch task's progress.csv) there")
    runs = {m: seeds for m, seeds in runs.items() if seeds}
    if not runs:
        raise FileNotFoundError(f"no runs with a goal_moved column under {folder}/METHOD/seed*/progress.csv")
    until = until if until is not None else int(min(rows[-1]["env_steps"] for seeds in runs.values() for _, rows in seeds))
    if until <= 0 or window <= 0:
        raise ValueError(f"until {until} and window {window}: give positive env-step counts")
    edges = list(range(0, until, window)) + [until]
    table = {}
    for m, seeds in runs.items():
        table[m] = []
        for seed, rows in seeds:
            rows = [r for r in rows if r["env_steps"] <= until]
            table[m].append({"seed": seed,
                             "moved": [float(np.mean([r["goal_moved"] for r in rows if a < r["env_steps"] <= b] or [np.nan]))
                                       for a, b in zip(edges, edges[1:])],
                             "first_0.5": next((int(r["env_steps"]) for r in rows if r["test_success"] >= 0.5), None),
                             "last_5_tests": float(np.mean([r["test_success"] for r in rows[-5:]]))})
    return edges, table


def fig2_budget(folder: str | Path) -> int:
    """The largest env-step budget (``--steps``) among the runs under ``folder/METHOD/seed*/``
    (their config.json), else the most steps any of them trained."""
    configs = list(Path(folder).glob("*/seed*/config.json"))
    if configs:
        return max(json.loads(p.read_text())["settings"]["steps"] for p in configs)
    return int(max(read_progress(p)[-1]["env_steps"] for p in Path(folder).glob("*/seed*/progress.csv")))


NOISE_NAMES = {0.0: "white", 1.0: "pink", 2.0: "red"}
"""The names of the exploration-noise colours (--noise-beta) the stored runs use."""


def exploration_noise(folder: str | Path, methods=None) -> str:
    """The exploration noise of the runs under ``folder/METHOD/seed*/`` (their config.json; a
    run stored before --noise-beta existed had white noise), for a figure's title: e.g.
    "pink exploration noise", or each colour with its run count where the runs differ;
    ``methods``: only those METHOD folders (a panel's), else all."""
    folder = Path(folder)
    paths = sorted(folder.glob("*/seed*/config.json")) if methods is None else \
        sorted(p for m in methods for p in (folder / m).glob("seed*/config.json"))
    betas = [float(json.loads(p.read_text())["settings"].get("noise_beta", 0.0)) for p in paths]
    if not betas:
        return "exploration noise not recorded"
    names = [NOISE_NAMES.get(b, f"beta={b:g}") for b in betas]
    if len(set(names)) == 1:
        return f"{names[0]} exploration noise"
    counts = {n: names.count(n) for n in sorted(set(names))}
    return "exploration noise: " + ", ".join(f"{n} ({k} run{'s' * (k > 1)})" for n, k in counts.items())


def compute_text(folder: str | Path) -> str:
    """The compute of the runs under ``folder/METHOD/seed*/`` that the curves draw (those with
    progress rows; settings from config.json, a setting added since at its default), for a
    figure's title: e.g. "3x256, batch 256, 40 updates per 2 rollouts", or each setting with
    its run count where the runs differ."""
    texts = []
    for path in sorted(Path(folder).glob("*/seed*/config.json")):
        run = Run(path.parent)
        if not run.rows():
            continue
        s = run.stored_settings()
        rate = (f"{s['updates_per_step']:g} updates per env step" if s.get("updates_per_step", 0) > 0
                else f"{s['updates_per_cycle']} updates per {s['episodes_per_cycle']} rollouts")
        texts.append(f"{s['layers']}x{s['hidden']}, batch {s['batch_size']}, {rate}")
    if not texts:
        return "compute not recorded"
    counts = {t: texts.count(t) for t in sorted(set(texts))}
    return texts[0] if len(counts) == 1 else "; ".join(f"{t} ({k} runs)" for t, k in counts.items())


def trailing_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Each seed's (row's) mean over the last ``window`` points up to each point (fewer at the
    start), leaving out missing values (NaN: e.g. rows written before a column existed);
    ``window`` 1 returns the values unchanged."""
    values = np.asarray(values, dtype=float)
    if window <= 1:
        return values
    known = ~np.isnan(values)
    sums = np.cumsum(np.pad(np.where(known, values, 0.0), ((0, 0), (1, 0))), axis=1)
    counts = np.cumsum(np.pad(known, ((0, 0), (1, 0))), axis=1)
    ends = np.arange(1, values.shape[1] + 1)
    starts = np.maximum(ends - window, 0)
    n = counts[:, ends] - counts[:, starts]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (sums[:, ends] - sums[:, starts]) / n, np.nan)


def _method_panel(data, task: str, column: str, ylabel: str, title: str, scale: float = 1.0, window_steps: int = 0,
                  ylim=(-0.02, 1.02)):
    """Median and 25-75th percentile band per method, from data/fig2/TASK/: the paper's
    comparison (baselines on UVFA, ESM on the successor critic), and, when those runs exist,
    a second panel with every selector on the successor critic (the critic held fixed; ESM runs
    named only by other minibatches, fetch-push's before its one-minibatch default, are left panel only).
    Values are divided by ``scale`` and, with ``window_steps``, each seed's averaged over the
    last ``window_steps`` env steps (``trailing_mean`` on the step grid)."""
    folder = Path(data) / "fig2" / task
    curves = {}
    for m, (x, v, n) in curves_on_step_grid(folder, column).items():
        window = max(1, round(window_steps / (x[1] - x[0]))) if window_steps and x[-1] > x[0] else 1
        curves[m] = (x, trailing_mean(v / scale, window), n)
    planned = fig2_budget(folder)
    def is_esm(m):  # the paper's ESM: no variant, or only the successor critic's minibatches named (fetch-push's
        # stored runs from before its one-minibatch default, successor-esm_successor_batches=2)
        return (method(m) is not None and (method(m).critic, method(m).goals) == ("successor", "esm")
                and (method(m).variant == "" or re.fullmatch(r"successor_batches=\d", method(m).variant) is not None))
    panels = [("the paper's comparison: baselines on UVFA, ESM on the successor critic",
               [m for m in curves if m.startswith("uvfa-") or is_esm(m)]),
              # ESM's earlier runs with other minibatches (fetch-push) stay in the left panel only
              ("on the successor critic" + " (with this repository's ESM variant)" * any("esm-relative" in m for m in curves),
               [m for m in curves if m.startswith("successor-") and not (is_esm(m) and method(m).variant)])]
    panels = [(name, methods) for name, methods in panels if methods and (name == panels[0][0] or len(methods) > 1)]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 5.0), squeeze=False, sharey=True)
    for ax, (name, methods) in zip(axes[0], panels):
        budgets = {m: max((json.loads(c.read_text())["settings"]["steps"] for c in (folder / m).glob("seed*/config.json")),
                          default=planned) for m in methods}  # each method's own --steps
        notes = {m: f", to {curves[m][0][-1] / 1e3:.1f}k: a seed stopped there" for m in methods
                 if curves[m][0][-1] < 0.98 * budgets[m]}
        low, high = min(budgets.values()), max(budgets.values())
        budget = f"{high:,}" if low == high else f"{low:,}-{high:,}"
        plot_median_band(ax, {m: curves[m] for m in methods}, ylabel, notes, ylim)
        ax.set_xlabel("environment steps (from the first evaluation every seed has)")
        ax.set_title(name + "\n" + textwrap.fill(
            f"{task}: median, 25-75th pct; {seeds_text({m: curves[m] for m in methods})} per method; "
            f"budget {budget} steps per run; {exploration_noise(folder, methods)}", 80), fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def fig2(data: str | Path = DATA, task: str = FIG2_TASK):
    """Fig. 2, lite: test success (desired goals) of HER, ACHIEVED, OMEGA and ESM against
    environment steps on a long-horizon maze, from ``data/fig2/TASK/METHOD/seedK/``."""
    return _method_panel(data, task, "test_success", "test success rate (desired goal)",
                         "Fig. 2 (lite): behaviour-goal selection, test success")


def fig4(data: str | Path = DATA, task: str = FIG2_TASK):
    """Fig. 4, lite: success of the training rollouts at reaching their own behaviour goals,
    from the same runs as Fig. 2 (progress.csv, behavior_success per epoch)."""
    return _method_panel(data, task, "behavior_success", "behaviour-goal success rate",
                         "Fig. 4 (lite): reaching the selected behaviour goals")


def fig2_explore(data: str | Path = DATA, task: str = FIG2_TASK):
    """Exploration behind Fig. 2, lite: how far along the maze the training rollouts have
    been, as the farthest map cell any achieved goal entered (its path distance from the start
    cell, as a share of the goal cell's: 1 = the goal's cell was reached), from the same runs
    (progress.csv, farthest_cell)."""
    from .tasks import MazeCoverage, get_task

    goal_distance = MazeCoverage(get_task(task)).goal_distance
    return _method_panel(data, task, "farthest_cell", "farthest cell reached, share of the path to G",
                         f"Exploration (lite): how far along the maze the training rollouts got "
                         f"(1 = the goal's cell, {goal_distance} cells from the start)", scale=goal_distance)


def fig2_heldout(data: str | Path = DATA, task: str = FIG2_TASK):
    """Fig. 2's headline on held-out seeds: HER and ESM, both on the successor critic, on seeds no
    default was chosen on (``data/fig2/TASK-heldout/``), with the committed rule's count and verdict
    (``esm_lite.analyses.heldout_verdict``) in the title."""
    from .analyses import heldout_verdict

    folder = Path(data) / "fig2" / f"{task}-heldout"
    curves = curves_on_step_grid(folder, "test_success")
    verdict = heldout_verdict(folder)
    fig, ax = plt.subplots(figsize=(7.0, 5.0))
    plot_median_band(ax, curves, "test success rate (desired goal)")
    ax.set_xlabel("environment steps (from the first evaluation every seed has)")
    seeds = sorted(set().union(*(verdict[m]["seeds"] for m in verdict["methods"])))
    counts = ", ".join(f"{style(m)['label']} {verdict[m]['success']}/{len(verdict[m]['last'])}" for m in verdict["methods"])
    result = (f"verdict: the paper's claim {verdict['verdict']}" if verdict["verdict"] and "separated" not in verdict["verdict"]
              else f"verdict: {verdict['verdict']}" if verdict["verdict"]
              else "no verdict: the rule needs every seed of both at 30,000 steps")
    ax.set_title(textwrap.fill(f"{task}, held-out seeds {seeds[0]}-{seeds[-1]}: median, 25-75th pct; budget "
                               f"{fig2_budget(folder):,} steps per run; {exploration_noise(folder)}", 80)
                 + "\n" + textwrap.fill(f"seeds whose last evaluation is >= {verdict['level']}: {counts}; Fisher "
                                        f"p = {verdict['p']:.2g}; {result}", 80), fontsize=9)
    fig.suptitle("Fig. 2 (lite) on held-out seeds: HER against ESM, one critic")
    fig.tight_layout()
    return fig


PRECISION_RUNS = (  # (task, the default's runs (fp32), the seeds of them compared, the bf16 runs), under data/
    ("fetch-push", "fig3-matched/fetch-push/successor-her_successor_batches=1", (0, 1, 2),
     "benchmarks/speed/bf16/fetch-push/successor-her_precision=bf16"),
    ("point-smaze", "fig2/point-smaze/successor-esm", (0, 1, 2),
     "benchmarks/speed/bf16/point-smaze/successor-esm_precision=bf16"),
)
BLAS_RUNS = (  # (task, the default's runs (MKL's own kernels), the seeds compared, the --blas avx512 runs), under data/;
    # the default's runs of push are in two folders, seeds 0-2 and 3-5: a tuple of (folder, its seeds)
    ("fetch-push", (("fig3-matched/fetch-push/successor-her_successor_batches=1", (0, 1, 2)),
                    ("benchmarks/fetch-push/default", (3, 4, 5))), (0, 1, 2, 3, 4, 5),
     "benchmarks/speed/blas/fetch-push/successor-her_blas=avx512"),
    ("point-smaze", "fig2/point-smaze/successor-esm", tuple(range(10)),
     "benchmarks/speed/blas/point-smaze/successor-esm_blas=avx512"),
    ("point-smaze", "fig2/point-smaze/uvfa-her", tuple(range(10)),
     "benchmarks/speed/blas/point-smaze/uvfa-her_blas=avx512"),
)


def _against_default(data, runs, key: str, values: tuple, title: str, reproduction: str):
    """Test success (median, 25th-75th percentile over seeds) of the default's stored runs and of the
    same settings and seeds with ``key`` = ``values[1]``, one panel per entry of ``runs`` whose runs
    with it exist, each read to the env steps both hold (the precision and blas figures)."""
    panels = [(task, base, seeds, Path(data) / other) for task, base, seeds, other in runs
              if (Path(data) / other).is_dir()]
    if not panels:
        raise FileNotFoundError(f"no --{key} {values[1]} runs under {Path(data)}; "
                                f"python -m esm_lite reproduce {reproduction} --plan lists them")
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 5.0), squeeze=False, sharey=True)
    for ax, (task, base, seeds, other) in zip(axes[0], panels):
        read = curves_on_step_grid if task.startswith("point-") else load_curves  # maze epochs differ in steps
        name = other.name.split("_")[0]
        pairs = [(base, seeds)] if isinstance(base, str) else base  # the default's runs: one folder, or (folder, seeds) pairs
        parts = [(Path(data) / f, s) for f, s in pairs]
        defaults = [read(f.parent, seeds=s)[f.name] for f, s in parts if f.is_dir()]
        curves = {}
        if defaults:  # a reproduction re-runs only the runs with the setting
            end = min(x[-1] for x, _, _ in defaults)
            cut = [(x[x <= end], v[:, x <= end], n) for x, v, n in defaults]
            if any(len(x) != len(cut[0][0]) or (x != cut[0][0]).any() for x, _, _ in cut):
                raise ValueError(f"{task}: the default's runs in {[str(f) for f, _ in parts]} are not on one env-step grid")
            curves[f"{name}_{key}={values[0]}"] = (cut[0][0], np.vstack([v for _, v, _ in cut]), sum(n for *_, n in cut))
        curves[f"{name}_{key}={values[1]}"] = read(other.parent, seeds=seeds)[other.name]
        end = min(steps[-1] for steps, _, _ in curves.values())  # both read to the budget both hold
        curves = {m: (x[x <= end], v[:, x <= end], n) for m, (x, v, n) in curves.items()}
        plot_median_band(ax, curves, "test success rate (desired goal)")
        run = next(other.glob("seed*/"))
        st, last = json.loads((run / "config.json").read_text())["settings"], read_progress(run / "progress.csv")[-1]
        ax.set_title(textwrap.fill(f"{task}: median, 25-75th pct; seeds {min(seeds)}-{max(seeds)}; read to "
                                   f"{budget_text(curves)} env steps; {last['updates'] / last['env_steps']:.2f} "
                                   "updates per env step, "
                                   f"batch {st['batch_size']}, {st['layers']}x{st['hidden']}", 75), fontsize=9)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def precision(data: str | Path = DATA):
    """What ``--precision bf16`` (docs/results/speed.md) does to the curves: the default's stored fp32
    runs against the same settings and seeds with bf16 (``PRECISION_RUNS``)."""
    return _against_default(data, PRECISION_RUNS, "precision", ("fp32", "bf16"),
                            "--precision bf16 against the default fp32: the same settings and seeds", "precision")


def blas_kernels(data: str | Path = DATA):
    """What ``--blas avx512`` (MKL's AVX-512 kernels, docs/results/speed.md) does to the curves: the
    default's stored runs against the same settings and seeds with those kernels (``BLAS_RUNS``)."""
    return _against_default(data, BLAS_RUNS, "blas", ("default", "avx512"),
                            "--blas avx512 against the default kernels: the same settings and seeds", "blas")


def fetch_explore(data: str | Path = DATA, task: str = "fetch-push"):
    """Exploration on Fetch: the share of training rollouts whose achieved goal (the block)
    moved farther than delta_g from where it started (progress.csv, goal_moved), per
    selector, each seed averaged over the last 5,000 env steps (100 rollouts at the Fetch
    defaults), from ``data/fig2/TASK/`` (python -m esm_lite reproduce fetch-explore)."""
    curves = curves_on_step_grid(Path(data) / "fig2" / task, "goal_moved")
    top = max(0.1, 1.15 * max(float(np.nanmax(np.nanpercentile(v, 75, axis=0))) for _, v, _ in curves.values()))
    return _method_panel(data, task, "goal_moved", "rollouts that moved the block\n(each seed: last 5,000 steps)",
                         f"Exploration on {task}: the share of training rollouts that moved the block more than δ_g",
                         window_steps=5000, ylim=(-0.005, top))


SELECTOR_ORDER = ("her", "achieved", "omega", "esm")
"""The order of the selectors in notebook 03's and 04's figures: the paper's baselines, then ESM."""


def _by_selector(names) -> list[str]:
    """Method names in SELECTOR_ORDER (names of other selectors after them, in their own order)."""
    rank = {g: i for i, g in enumerate(SELECTOR_ORDER)}
    return sorted(names, key=lambda m: rank.get(method(m).goals if method(m) else "", len(rank)))


FIG2_COMPARISON = ("uvfa-her", "uvfa-achieved", "uvfa-omega", "successor-esm")  # the paper's Fig. 2 methods
PUSH_SELECTORS = ("successor-her", "successor-achieved", "successor-omega", "successor-esm")  # notebook 04's


def _method_grids(folder: str | Path, methods, column: str, points: int = 60) -> dict:
    """``curves_on_step_grid`` of the named METHOD folders only (those that exist, in the order
    given): other methods' folders, finished or still training, are not read."""
    folder = Path(folder)
    curves = {}
    for m in methods:
        if not (folder / m).is_dir():
            continue
        rows = [r for r in completed_runs(folder / m) if r and column in r[0]]
        if rows:
            seeds = [(np.array([x["env_steps"] for x in r]), np.array([x[column] for x in r])) for r in rows]
            grid = np.linspace(max(x[0] for x, _ in seeds), min(x[-1] for x, _ in seeds), points)
            curves[m] = (grid, np.array([v[np.searchsorted(x, grid, side="right") - 1] for x, v in seeds]), len(seeds))
    if not curves:
        raise FileNotFoundError(f"no runs of {', '.join(methods)} with a {column} column under {folder}/METHOD/seed*/")
    return curves


def fig2_final_tests(data: str | Path = DATA, task: str = FIG2_TASK, methods=FIG2_COMPARISON) -> dict:
    """{method: {seed: (env steps, final test success)}} of the named methods under data/fig2/TASK/:
    the last evaluation of each run, runs still in progress left out as in ``completed_runs``."""
    folder = Path(data) / "fig2" / task
    out = {}
    for m in methods:
        runs = completed_runs(folder / m, by_seed=True) if (folder / m).is_dir() else {}
        runs = {seed: (int(rows[-1]["env_steps"]), rows[-1]["test_success"]) for seed, rows in sorted(runs.items()) if rows}
        if runs:
            out[m] = runs
    return out


def selection_lite(data: str | Path = DATA, task: str = FIG2_TASK, methods=FIG2_COMPARISON):
    """Notebook 03's one figure of the stored runs, two panels: test success on the desired goal
    (left, Fig. 2) and success at reaching the rollouts' own behaviour goals (right, Fig. 4), each
    with the median over seeds of ``methods`` (by default the paper's comparison: baselines on UVFA,
    ESM on the successor critic; no other folder is read) in the registry's colours, each method
    with its own line style and marker so that
    overlapping medians stay apart (ESM on top with hollow markers: in Fig. 4 it lies on OMEGA's);
    the 25th-75th percentile band of each under its median, from data/fig2/TASK/ (``curves_on_step_grid``);
    the seeds and the budget are on the figure."""
    folder = Path(data) / "fig2" / task
    panels = (("test_success", "Fig. 2: test success (the desired goal)"),
              ("behavior_success", "Fig. 4: rollouts reaching their own behaviour goal"))
    grids = {column: _method_grids(folder, methods, column) for column, _ in panels}
    methods = _by_selector(grids["test_success"])
    looks = [("-", "o"), ("--", "s"), ("-.", "^"), (":", "D")]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.9), sharey=True)
    for ax, (column, title) in zip(axes, panels):
        for i, m in enumerate(methods):
            (x, v, n), look = grids[column][m], style(m)
            linestyle, marker = looks[i % len(looks)]
            every = max(1, len(x) // 8)
            # ESM's median lies on OMEGA's in Fig. 4: ESM on top, hollow larger markers half a step apart
            on_top = dict(zorder=3, markerfacecolor="none", markeredgewidth=1.5, markersize=8,
                          markevery=(every // 2, every)) if m == "successor-esm" else dict(markersize=5, markevery=every)
            ax.plot(x, np.median(v, axis=0), color=look["color"], lw=2, linestyle=linestyle, marker=marker,
                    label=f"{look['label']} ({n} seeds)", **on_top)
            lo, hi = np.percentile(v, [25, 75], axis=0)
            ax.fill_between(x, lo, hi, color=look["color"], alpha=0.15, lw=0)
        ax.set_ylim(-0.03, 1.03)
        ax.set_xlim(left=0)
        ax.grid(alpha=0.3)
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("env steps", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("test success (median over seeds)", fontsize=9)
    axes[1].set_ylabel("share of rollouts reaching their own\nbehaviour goal (median)", fontsize=9)
    axes[1].yaxis.set_tick_params(labelleft=True)
    axes[0].legend(fontsize=7, loc="upper left")
    finals = fig2_final_tests(data, task, methods)
    seeds = " or ".join(sorted({seed_range(runs) for runs in finals.values()}))
    ends = [steps for runs in finals.values() for steps, _ in runs.values()]
    fig.text(0.5, 0.005, f"{task}: median over seeds {seeds} (ESM drawn on top, hollow markers), shaded 25th-75th "
             f"percentile; {min(ends):,}-{max(ends):,} env steps per run", ha="center", va="bottom",
             fontsize=8, color="0.3")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def _push_curves(data, task: str, until: int, methods=PUSH_SELECTORS) -> dict:
    """{method: (steps, per-seed trailing means over 5,000 env steps, seeds)} of the share of training
    rollouts that moved the block (progress.csv goal_moved), up to ``until`` env steps."""
    try:
        grid = _method_grids(Path(data) / "fig2" / task, methods, "goal_moved")
    except FileNotFoundError:
        grid = {}
    curves = {}
    for m in methods:
        if m in grid:
            x, v, n = grid[m]
            window = max(1, round(5000 / (x[1] - x[0]))) if x[-1] > x[0] else 1
            keep = x <= until
            curves[m] = (x[keep], trailing_mean(v, window)[:, keep], n)
    if not curves:
        raise FileNotFoundError(f"no successor-critic runs with a goal_moved column under {Path(data) / 'fig2' / task}")
    return curves


def push_exploration(data: str | Path = DATA, task: str = "fetch-push", until: int = 80_000):
    """Notebook 04's figure of exploration on push: every selector on the successor critic (the
    critic held fixed), the share of training rollouts that moved the block more than delta_g
    (progress.csv goal_moved, each seed averaged over its last 5,000 env steps), up to ``until``
    env steps, the budget every one of these runs holds."""
    curves = _push_curves(data, task, until)
    fig, ax = plt.subplots(figsize=(6.5, 4.8))
    for m, (x, v, n) in curves.items():  # solid medians over bands: HER, ACHIEVED and ESM overlap
        look = style(m)
        ax.fill_between(x, *np.percentile(v, [25, 75], axis=0), color=look["color"], alpha=0.2, lw=0)
        ax.plot(x, np.median(v, axis=0), color=look["color"], lw=2, linestyle="-", label=f"{look['label']} ({n} seeds)")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("share of training rollouts that moved the block\n(mean of the last 5,000 steps)")
    ax.set_ylim(-0.02, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_xlim(0, until)
    ax.set_title(f"{task}, every selector on the successor critic: median and 25-75th percentile", fontsize=9)
    fig.tight_layout()
    return fig


def push_above_from(a: str = "successor-esm", b: str = "successor-her", data: str | Path = DATA,
                    task: str = "fetch-push", until: int = 80_000) -> float | None:
    """The first env-step count of ``push_exploration``'s curve of ``a`` from which its median stays
    above ``b``'s (``b``'s median interpolated at ``a``'s steps) up to ``until``; None if it ends at or below."""
    curves = _push_curves(data, task, until, methods=(a, b))
    (xa, va, _), (xb, vb, _) = curves[a], curves[b]
    above = np.median(va, axis=0) > np.interp(xa, xb, np.median(vb, axis=0))
    if not above.size or not above[-1]:
        return None
    below = np.flatnonzero(~above)
    return float(xa[below[-1] + 1] if below.size else xa[0])


def omega_selection(info: dict, task: str, start, margin: float = 0.3, run: str = ""):
    """Notebook 03's picture of one OMEGA selection (``OMEGASelector.inspect``'s ``info``): the
    maze zoomed to the achieved-goal candidates and the start ``start`` (x, y), axes in the maze's
    units, the log density of the achieved goals as a few shaded levels behind them, the candidates
    whose Q from the start clears the cutoff (achievable) or not, and OMEGA's pick. ``run``: which run
    and budget, for the title."""
    cands, q, pick = info["candidates"][0], info["q"][0], info["picks"][0]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    draw_maze(ax, task)
    pts = np.vstack([cands, np.asarray(start)[None]])
    low, high = pts.min(axis=0) - margin, pts.max(axis=0) + margin
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    for label in ax.texts:
        label.set_clip_on(True)  # G outside the zoomed view is not drawn
    xs, ys = np.meshgrid(np.linspace(*ax.get_xlim(), 120), np.linspace(*ax.get_ylim(), 120))
    log_p = info["density"].log_density(np.stack([xs.ravel(), ys.ravel()], 1)).reshape(xs.shape)
    log_p = np.ma.masked_less(log_p, log_p.max() - 12)  # far from every achieved goal the density plunges: not drawn
    cs = ax.contourf(xs, ys, log_p, levels=5, cmap="Purples", alpha=0.6)
    fig.colorbar(cs, ax=ax, fraction=0.046, label="log density of achieved goals")
    ok = q >= info["cutoff"]
    ax.scatter(*cands[~ok].T, s=9, c="0.45", label="Q below the cutoff")
    ax.scatter(*cands[ok].T, s=9, c="tab:orange", label="achievable (Q at or above it)")
    ax.scatter(*cands[pick], s=170, marker="*", c="tab:green", edgecolors="k", label="OMEGA's pick", zorder=4)
    ax.scatter(*np.asarray(start), s=90, marker="P", c="w", edgecolors="k", label="start S", zorder=4)
    ax.set_xticks(np.arange(np.ceil(2 * low[0]) / 2, high[0], 0.5))
    ax.set_yticks(np.arange(np.ceil(2 * low[1]) / 2, high[1], 0.5))
    ax.set(xlabel="x (maze units; a corridor cell is 1 wide)", ylabel="y")
    ax.legend(loc="upper left", bbox_to_anchor=(-0.02, -0.16), ncol=2, fontsize=7, frameon=False)
    ax.set_title(f"one OMEGA selection{f' ({run})' if run else ''}: {ok.sum()} of {len(q)} candidates achievable",
                 fontsize=9)
    fig.tight_layout()
    return fig


def _rollout_shares(path: Path, warmup: int, until: int) -> tuple[float, float] | None:
    """(reached, below the table) over the rollouts of one rollouts.csv after ``warmup`` episodes
    that end within ``until`` env steps; None when there are none."""
    rows = list(csv.DictReader(open(path)))
    steps = np.cumsum([int(r["length"]) for r in rows])
    rows = [r for r, s in zip(rows, steps) if int(r["episode"]) >= warmup and s <= until]
    if not rows:
        return None
    return (float(np.mean([float(r["reached"]) for r in rows])), float(np.mean([float(r["bg_2"]) < 0.40 for r in rows])))


def push_goal_shares(data: str | Path = DATA, task: str = "fetch-push", warmup: int = 10, until: int = 80_000):
    """Notebook 04's look at where the selectors' goals lie on push (``data/fig2/TASK/successor-*``,
    every selector on the successor critic): per selector, the share of its behaviour goals
    (rollouts.csv, after ``warmup`` episodes) that its rollout reached, and the share that lie below
    the table (z < 0.40 m: a block knocked to the floor), over the rollouts that end within the
    first ``until`` env steps (the budget every run holds; the HER runs go on to 150,000); bars
    the median over seeds, dots the seeds. Returns the figure and {method: [(reached, below) per seed]}."""
    folder = Path(data) / "fig2" / task
    shares = {}
    for m in ("successor-her", "successor-achieved", "successor-omega", "successor-esm"):
        per_seed = [v for v in (_rollout_shares(p, warmup, until) for p in sorted((folder / m).glob("seed*/rollouts.csv")))
                    if v is not None]
        if per_seed:
            shares[m] = per_seed
    if not shares:
        raise FileNotFoundError(f"no successor-critic runs with a rollouts.csv under {folder}")
    fig, ax = plt.subplots(figsize=(6.2, 3.8))
    for i, (m, per_seed) in enumerate(shares.items()):
        look = style(m)
        for j, offset in enumerate((-0.18, 0.18)):
            values = [s[j] for s in per_seed]
            ax.bar(i + offset, np.median(values), width=0.34, color=look["color"], alpha=0.9 if j == 0 else 0.45,
                   edgecolor="k", hatch=None if j == 0 else "//")
            ax.scatter(np.full(len(values), i + offset), values, s=10, c="k", zorder=3)
            if np.median(values) == 0:  # a zero bar is invisible: say so
                ax.text(i + offset, 0.01, "0 %", ha="center", va="bottom", fontsize=7)
    ax.set_xticks(range(len(shares)), [style(m)["label"].replace(" (successor)", "") for m in shares], fontsize=8)
    from matplotlib.patches import Patch
    ax.legend(handles=[Patch(facecolor="0.6", edgecolor="k", label="reached by its rollout"),
                       Patch(facecolor="0.6", alpha=0.45, hatch="//", edgecolor="k",
                             label="below the table (block on the floor)")], fontsize=7, loc="upper left")
    ax.set(ylabel="share of behaviour goals\n(bar: median of seeds; dots: seeds)", ylim=(0, 1))
    ax.set_title(f"{task}, every selector on the successor critic: behaviour goals after the warm-up,\n"
                 f"first {until:,} env steps, {seeds_text({m: (None, None, len(v)) for m, v in shares.items()})} each",
                 fontsize=9)
    fig.tight_layout()
    return fig, shares


def push_psi_rank(data: str | Path = DATA, task: str = "fetch-push", until: int = 80_000):
    """Notebook 04's look at ESM's psi on push (``data/fig2/TASK/successor-esm``): the effective
    rank of Psi over 256 buffer transitions (progress.csv psi_rank; 1 = every row one direction)
    against env steps up to ``until``, one line per seed, each in ESM's colour with its own dash (the
    colours of the other methods stay theirs)."""
    seeds = sorted((Path(data) / "fig2" / task / "successor-esm").glob("seed*/progress.csv"))
    if not seeds:
        raise FileNotFoundError(f"no ESM runs under {Path(data) / 'fig2' / task / 'successor-esm'}")
    fig, ax = plt.subplots(figsize=(6.2, 3.6))
    for n, path in enumerate(seeds):
        rows = [r for r in read_progress(path) if r["env_steps"] <= until]
        dash = ("-", "--", ":", "-.")[n % 4]
        ax.plot([r["env_steps"] for r in rows], [r["psi_rank"] for r in rows], color=style("successor-esm")["color"],
                linestyle=dash, lw=1.5, label=path.parent.name.replace("seed", "seed "))
    ax.axhline(1, color="k", ls=":", lw=0.8)
    ax.text(0.01 * until, 0.95, "1: every row of \u03a8 one direction", ha="left", va="top", fontsize=7, color="0.3")
    ax.set(xlabel="env steps", ylabel="effective rank of \u03a8 (of 64 dimensions)", xlim=(0, until))
    ax.set_ylim(bottom=0)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    ax.set_title(f"ESM on {task}, successor critic: how many directions psi spreads over", fontsize=9)
    fig.tight_layout()
    return fig


def live_push_goals(runs: dict):
    """Notebook 04's picture of the optional live runs, one panel per selector (``runs``: {name:
    run folder}): the block positions the run's buffer holds (grey) and the behaviour goals after
    the warm-up (rollouts.csv), seen from above; goals at the same block position (to 1 cm) are
    drawn once, the marker's area growing with their number, so that no goal hides another."""
    from .runs import read_rollouts
    from .successor import load_run

    fig, axes = plt.subplots(1, len(runs), figsize=(3.1 * len(runs), 3.6), sharex=True, sharey=True, squeeze=False)
    budgets = set()  # (seed, env steps) of each run, for the caption
    for ax, (name, run_dir) in zip(axes[0], runs.items()):
        config, _, buffer = load_run(run_dir)
        budgets.add((config.seed, buffer.n_transitions))
        look = style(f"{config.critic}-{name}")
        rows = [r for r in read_rollouts(Path(run_dir) / "rollouts.csv") if r["episode"] >= config.selector_warmup]
        ag = np.concatenate([buffer.ag[i, : buffer.length[i] + 1] for i in range(len(buffer))])
        ax.scatter(ag[:, 0], ag[:, 1], s=2, c="0.8")
        bg = np.array([[r["bg_0"], r["bg_1"]] for r in rows]).reshape(-1, 2)
        where, counts = np.unique(np.round(bg, 2), axis=0, return_counts=True)
        ax.scatter(*where.T, s=14 * counts, color=look["color"], alpha=0.75, edgecolors="k", linewidths=0.4)
        for (x, y), k in zip(where, counts):
            if k > 1:
                ax.annotate(str(k), (x, y), xytext=(5, 4), textcoords="offset points", fontsize=7)
        ax.set_title(f"{look['label']}:\n{len(bg)} goals at {len(where)} positions", fontsize=8)
        ax.set_xlabel("x (m)", fontsize=8)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    axes[0, 0].set_ylabel("y (m)", fontsize=8)
    runs_text = "; ".join(f"seed {seed}, {steps:,} env steps" for seed, steps in sorted(budgets))
    fig.text(0.5, 0.0, f"one run per selector ({runs_text}{' each' if len(budgets) == 1 else ''}). grey: block positions "
             "in the buffer; coloured: behaviour goals after the warm-up (numbers: goals at one position)",
             ha="center", va="bottom", fontsize=7, color="0.3")
    fig.tight_layout(rect=(0, 0.09, 1, 1))
    return fig


def eq6_on_maze(selections: dict, task: str, start):
    """Notebook 03's picture of Alg. 2 on stored agents, one panel per agent (``selections``:
    {name: (esm, buffer)}, ``esm`` as ``goals.successor_matching`` returns it): the candidate goals
    coloured by their Eq. (6) score (one colour range for every panel), the x-y states of U (black
    circles) and the chosen goals (red stars, numbered best first; the numbers sit on the far side
    of the stars from ``start``, since the stars overlap); the S and G labels on a white ground."""
    every = np.concatenate([esm["scores"] for esm, _ in selections.values()])
    norm = plt.Normalize(every.min(), every.max())
    fig, axes = plt.subplots(1, len(selections), figsize=(5.0 * len(selections) + 0.8, 4.6), squeeze=False)
    for ax, (name, (esm, buffer)) in zip(axes[0], selections.items()):
        draw_maze(ax, task)
        for label in ax.texts:  # S and G above the points, legible on any colour
            label.set_zorder(6)
            label.set_bbox(dict(boxstyle="round,pad=0.12", fc="w", ec="none", alpha=0.9))
        order = np.argsort(esm["scores"])  # the highest scores drawn last, on top
        sc = ax.scatter(*esm["candidates"][order].T, s=12, c=esm["scores"][order], cmap="viridis", norm=norm)
        k, k_g = len(esm["U"]), len(esm["goals"])
        states = buffer.obs[esm["ep"][esm["U"]], esm["t"][esm["U"]], :2]  # x-y: the first two observation entries
        ax.scatter(*states.T, s=40, facecolors="none", edgecolors="k", label=f"U, k = {k}")
        ax.scatter(*esm["goals"].T, s=160, marker="*", c="tab:red", edgecolors="w", zorder=4,
                   label=f"chosen, k_g = {k_g} (numbered)")
        away = esm["goals"].mean(axis=0) - np.asarray(start)
        away = away / max(np.linalg.norm(away), 1e-9)
        side = np.array([-away[1], away[0]])
        for rank, (x, y) in enumerate(esm["goals"], 1):
            dx, dy = 40 * away + 24 * (rank - (k_g + 1) / 2) * side  # 24 points apart: the circles never touch
            ax.annotate(str(rank), (x, y), xytext=(dx, dy), textcoords="offset points", fontsize=8, color="tab:red",
                        weight="bold", ha="center", va="center", zorder=7,
                        bbox=dict(boxstyle="circle,pad=0.15", fc="w", ec="tab:red", lw=0.6),
                        arrowprops=dict(arrowstyle="-", color="tab:red", lw=0.6))
        ax.set_title(f"psi {name}: {len(esm['scores'])} candidate goals by score", fontsize=9)
        ax.legend(loc="lower left", fontsize=7)
    fig.colorbar(sc, ax=axes[0], fraction=0.03, label="Eq. (6) score (one range for every panel)")
    return fig


def psi_rank(data: str | Path = DATA, task: str = FIG2_TASK, sweep: str = "psi-collapse"):
    """How much psi varies over training: the effective rank of Psi over 256 buffer
    transitions at each evaluation (progress.csv, psi_rank), for the successor-critic runs of
    Fig. 2 (left) and, where it exists, the sweep ``data/sweeps/SWEEP/`` over the unit heads and
    the reading of phi (right). 1: every psi points the same way."""
    panels = [("Fig. 2 runs on the successor critic", Path(data) / "fig2" / task)]
    if (Path(data) / "sweeps" / sweep).is_dir():
        panels.append((f"data/sweeps/{sweep}: HER, unit heads and reading of phi", Path(data) / "sweeps" / sweep))
    fig, axes = plt.subplots(1, len(panels), figsize=(6.5 * len(panels), 4.2), squeeze=False, sharey=True)
    for ax, (name, folder) in zip(axes[0], panels):
        curves = {m: c for m, c in curves_on_step_grid(folder, "psi_rank").items() if m.startswith("successor-")}
        top = max(float(np.max(v)) for _, v, _ in curves.values())
        plot_median_band(ax, curves, "effective rank of Psi (256 transitions)", ylim=(0, max(2.0, 1.1 * top)))
        ax.axhline(1.0, color="k", lw=0.8, ls=":")
        ax.set_title(f"{name}\n{task}: median, 25-75th pct; {seeds_text(curves)}; "
                     f"budget {fig2_budget(folder):,} steps", fontsize=9)
    fig.suptitle("How much psi varies over training (dotted: one direction)")
    fig.tight_layout()
    return fig


MAZE_DEFAULT_STAGES = (  # (panel title, folder under data/benchmarks/TASK/, its two method folders)
    ("before: the old maze defaults", "before-stable-defaults", ("uvfa-her", "successor-her")),
    ("the stable defaults, 1-step TD target (tuning rounds 1-10)", "", ("uvfa-her_n_step=1", "successor-her_n_step=1")),
    ("16-step TD target, white noise (rounds 11-12)", "", ("uvfa-her_n_step=16", "successor-her_n_step=16")),
    ("now: 16-step target, pink noise (round 13; esm_lite.tasks)", "",
     ("uvfa-her_noise_beta=1.0", "successor-her_noise_beta=1.0")),
)


def maze_defaults(data: str | Path = DATA, task: str = "point-umaze", budget: int = 40_000):
    """The maze defaults at each stage of the tuning (``MAZE_DEFAULT_STAGES``, a panel each): test
    success of HER on each critic, from ``data/benchmarks/TASK/.../CRITIC-her[_SETTING]/``, read up
    to ``budget`` steps."""
    folder = Path(data) / "benchmarks" / task
    fig, axes = plt.subplots(1, len(MAZE_DEFAULT_STAGES), figsize=(5 * len(MAZE_DEFAULT_STAGES), 4.4), sharey=True)
    for ax, (title, sub, wanted) in zip(axes, MAZE_DEFAULT_STAGES):
        names = [n for n in wanted if (folder / sub / n).is_dir()]
        if not names:
            raise FileNotFoundError(f"no runs under {folder / sub}/{{{','.join(wanted)}}}/; "
                                    "see data/RESULTS.md for the commands")
        curves = {}
        for name, (steps, values, n) in curves_on_step_grid(folder / sub, "test_success", points=80).items():
            if name in names:  # drawn as the bare method (the panel names the stage): UVFA solid, successor dashed
                keep = steps <= budget
                curves[name.partition("_")[0]] = (steps[keep], values[:, keep], n)
        plot_median_band(ax, curves, "test success rate (desired goal)")
        ax.set_xlim(0, budget)
        ax.set_title(f"{title}\n{task}: median, 25-75th pct; to {budget:,} env steps", fontsize=9)
    fig.suptitle("A learner that keeps what it learns: HER on the maze at each stage of the defaults "
                 "(seeds never tuned on)")
    fig.tight_layout()
    return fig


MAZE_N_STEP = {  # folder under data/benchmarks/TASK/ -> (curve name, text its label adds)
    "uvfa-her_n_step=1": ("uvfa-her_n_step=1", ""),  # Eq. (3)'s 1-step target
    "uvfa-her_n_step=16": ("uvfa-her_n_step=16", ""),  # 16 steps, a maze default since round 12
}
MAZE_NOISE = {  # the 16-step runs with Table II's white noise (solid), and with pink noise (round 13)
    critic: {f"{critic}-her_n_step=16": (f"{critic}-her", ": white noise (Table II)"),
             f"{critic}-her_noise_beta=1.0": (f"{critic}-her_pink noise", "")}
    for critic in ("uvfa", "successor")
}
MAZE_TASKS = ("point-umaze", "point-medium", "point-smaze")


def maze_settings(data: str | Path = DATA, panels=tuple((t, MAZE_N_STEP) for t in MAZE_TASKS), budget: int = 40_000,
                  title: str = "HER on the mazes"):
    """HER runs of a few settings, a panel per ``(task, names)`` of ``panels``: test success up to
    ``budget`` env steps of each folder of ``names`` (folder -> (curve name, label text)) that
    ``data/benchmarks/TASK/`` holds, seeds never tuned on."""
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4.4), sharey=True)
    for ax, (task, names) in zip(np.atleast_1d(axes), panels):
        folder = Path(data) / "benchmarks" / task
        curves, missing = {}, FileNotFoundError(f"no runs under {folder}/{{{','.join(names)}}}/; "
                                                 "see data/RESULTS.md for the commands")
        try:
            grid = curves_on_step_grid(folder, "test_success", points=80)
        except FileNotFoundError:
            raise missing from None
        for name, (curve, _) in names.items():
            if name in grid:
                steps, values, n = grid[name]
                keep = steps <= budget
                curves[curve] = (steps[keep], values[:, keep], n)
        if not curves:
            raise missing
        plot_median_band(ax, curves, "test success rate (desired goal)", notes=dict(names.values()))
        ax.set_xlim(0, budget)
        critic = next(iter(names)).partition("-")[0]
        ax.set_title(f"{task}, {CRITICS[critic][0] if critic in CRITICS else critic} critic: median, 25-75th pct; to {budget:,} env steps",
                     fontsize=9)
    fig.suptitle(f"{title} (0.5 updates per env step, batch 256, 3x64), seeds never tuned on", fontsize=10)
    fig.tight_layout()
    return fig


def maze_n_step(data: str | Path = DATA, tasks=MAZE_TASKS, budget: int = 40_000):
    """HER on the UVFA critic with the 1-step TD target against the 16-step one, a panel per maze
    (``data/benchmarks/TASK/uvfa-her_n_step={1,16}/seedK/``)."""
    return maze_settings(data, tuple((t, MAZE_N_STEP) for t in tasks), budget,
                         "n-step TD targets on the mazes: HER, UVFA, white noise (Table II), the maze defaults otherwise")


def maze_noise(data: str | Path = DATA, tasks=MAZE_TASKS, budget: int = 40_000):
    """HER with Table II's white exploration noise against pink noise (``--noise-beta 1``), both with
    the 16-step target: a panel per maze for the UVFA critic, and the successor critic's on
    ``point-umaze`` (``data/benchmarks/TASK/CRITIC-her_{n_step=16,noise_beta=1.0}/seedK/``)."""
    panels = [(t, MAZE_NOISE["uvfa"]) for t in tasks]
    if "point-umaze" in tasks:
        panels.insert(list(tasks).index("point-umaze") + 1, ("point-umaze", MAZE_NOISE["successor"]))
    return maze_settings(data, tuple(panels), budget,
                         "Exploration noise on the mazes: white (Table II) against pink (--noise-beta 1), 16-step TD target")


PUSH_SCREENS = (  # (method, label, run folder under data/): the fetch-push screens on tuning seeds
    ("uvfa-her", "random steps 10k + moved x10; seed 100",
     "sweeps/fetch-push-screens/round2/uvfa-her_moved_weight=10.0_random_steps=10000"),
    ("uvfa-her", "moved x10 alone; seed 100", "sweeps/fetch-push-screens/round2/uvfa-her_moved_weight=10.0_random_steps=0"),
    ("uvfa-omega", "random steps 10k + moved x10; seeds 101, 102",
     "sweeps/fetch-push-screens/round3/uvfa-omega_moved_weight=10.0_random_steps=10000"),
)
PUSH_DEFAULTS = (  # (method, label, folder of seed*/ runs under data/): on seeds never tuned on
    ("uvfa-her", "random steps 10k + moved x10; seeds 0-2",
     "sweeps/fetch-push-candidate/uvfa-her_moved_weight=10.0_random_steps=10000"),
    ("uvfa-her", "the defaults; seed 0", "benchmarks/fetch-push/uvfa-her"),
)


def push_levers(data: str | Path = DATA, window: int = 10):
    """fetch-push on the UVFA critic: the screens for a default that learns on tuning seeds (left;
    ``PUSH_SCREENS``: HER with the levers together and apart on seed 100, OMEGA's behaviour goals
    with them on seeds 101-102), and the candidate on seeds never tuned on against the defaults
    (right; ``PUSH_DEFAULTS``). Test success, each
    seed's mean over its last ``window`` evaluations (one per 1,000 env steps): a single
    evaluation is 10 test goals, too coarse to read one seed by."""
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.4), sharey=True)
    for ax, (title, runs) in zip(axes, (("screens on tuning seeds", PUSH_SCREENS),
                                        ("on seeds never tuned on", PUSH_DEFAULTS))):
        curves = {}
        for name, label, sub in runs:  # a folder not (yet) there is left out; its label names its seeds
            folder = Path(data) / sub
            loaded = load_curves(folder.parent).get(folder.name) if folder.is_dir() else None
            if loaded is not None:
                steps, values, n = loaded
                curves[f"{name}_{label}"] = (steps, trailing_mean(values, window), n)
        if not curves:
            raise FileNotFoundError(f"no runs under {Path(data)}/{runs[0][2]} or the other folders of "
                                    "esm_lite.figures.PUSH_SCREENS / PUSH_DEFAULTS (data/RESULTS.md has the commands)")
        plot_median_band(ax, curves, f"test success\n(each seed: mean of its last {window} evaluations)")
        ax.set_title(f"{title}\nmedian, 25-75th pct; to {budget(curves):,} env steps", fontsize=9)
    axes[1].set_ylabel("")
    fig.suptitle("fetch-push on the UVFA critic, one worker (2 rollouts and 40 updates of batch 256 per cycle, "
                 "3x256 networks): which levers let DDPG+HER learn to push", fontsize=10)
    fig.tight_layout()
    return fig


def behaviour_goal_stats(run_dir: str | Path, task: str, parts: int = 3) -> dict | None:
    """Where a run's behaviour goals lay, per part of its training rollouts after the warm-up
    (thirds by default), from its rollouts.csv: ``distance`` (mean distance of the goals from
    the maze's start cell), ``near_start`` (share within delta_g of it), ``length`` (mean
    rollout length) and ``reached`` (share of rollouts that reached their goal); each an array
    of ``parts`` values. None when fewer than ``parts`` rollouts followed the warm-up."""
    from .runs import read_rollouts
    from .tasks import get_task

    run_dir, t = Path(run_dir), get_task(task)
    warmup = json.loads((run_dir / "config.json").read_text())["settings"]["selector_warmup"]
    rows = [r for r in read_rollouts(run_dir / "rollouts.csv") if r["episode"] >= warmup]
    if len(rows) < parts:
        return None
    goals = np.array([[r[k] for k in r if k.startswith("bg_")] for r in rows])
    distance = np.linalg.norm(goals - t.cell_xy("r"), axis=1)
    columns = {"distance": distance, "near_start": distance <= t.distance_threshold,
               "length": np.array([r["length"] for r in rows]), "reached": np.array([r["reached"] for r in rows])}
    split = np.array_split(np.arange(len(rows)), parts)
    return {name: np.array([values[i].mean() for i in split]) for name, values in columns.items()}


FIGURES = {"fig3": fig3, "fig3-matched": partial(fig3, matched=True), "fig3-factors": fig3_factors, "fig2": fig2, "fig2-heldout": fig2_heldout, "fig4": fig4, "fig2-explore": fig2_explore, "psi-rank": psi_rank,
           "maze-defaults": maze_defaults, "fetch-explore": fetch_explore, "critics": critics, "raw-heads": raw_heads,
           "push-levers": push_levers, "precision": precision, "blas": blas_kernels, "selection-lite": selection_lite, "push-exploration": push_exploration, "maze-n-step": maze_n_step, "maze-noise": maze_noise}


def save(fig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def provenance(run_dir: str | Path) -> dict:
    """The settings and sessions (command, commit, machine) stored with a run."""
    return json.loads((Path(run_dir) / "config.json").read_text())


@contextlib.contextmanager
def text_progress_bars(live: bool | None = None):
    """While open, each of ``train``'s progress bars ends as one plain-text line, its final state,
    not a notebook widget nor a trail of redrawn lines: a saved notebook then shows where each run
    ended, once (a widget saves only its first state, 0 %; a redrawn text bar saves every redraw).
    ``live`` (by default: inside a Jupyter kernel) draws the bar as one display that is updated in
    place while the run goes on, at most once a second, and whose last update is the final line,
    the only state a saved notebook keeps; otherwise the bar is drawn into a discarded buffer and its
    final line printed on stdout when it closes. A run whose last epoch overruns its budget ends its
    bar at 100 % of the steps it ran. Notebooks 03 and 04 wrap their live runs in it."""
    import functools
    import io
    import sys
    from unittest import mock

    from tqdm import std

    from . import train as training

    if live is None:
        try:
            from IPython import get_ipython
            live = getattr(get_ipython(), "kernel", None) is not None
        except ImportError:
            live = False

    class Bar(std.tqdm):
        """A bar whose total is the budget, raised to the steps actually run when the last epoch
        overruns it (an epoch ends after whole rollouts), so that it ends at 100 %; live, one display
        updated in place; else drawn into a discarded buffer, its final line printed when it closes."""
        _handle = None

        def update(self, n=1):
            if self.total is not None and self.n + n > self.total:
                self.total = self.n + n
            return super().update(n)

        def display(self, msg=None, pos=None):
            if live and not self.disable:
                self._show(str(self))
            return super().display(msg, pos)

        def _show(self, line):
            from IPython.display import display
            if self._handle is None:
                self._handle = display({"text/plain": line}, raw=True, display_id=True)
            else:
                self._handle.update({"text/plain": line}, raw=True)

        def close(self):
            shown = not self.disable and not getattr(self, "_closed", False)
            line = str(self) if shown else ""
            super().close()
            self._closed = True
            if shown and live:
                self._show(line)
            elif shown:
                print(line, file=sys.stdout, flush=True)

    with mock.patch.object(training, "tqdm", functools.partial(Bar, file=io.StringIO(), mininterval=1.0)):
        yield
