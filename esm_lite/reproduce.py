"""One command per figure: re-run the runs behind it, then draw it and compare its numbers.

    python -m esm_lite reproduce --list                         # every name, what it re-runs, its costs
    python -m esm_lite reproduce fig3-matched --scale quick --plan   # the runs and their cost; starts nothing
    python -m esm_lite reproduce fig3-matched --scale quick --workers 2
    python -m esm_lite reproduce fig2 --scale full --backend ray --workers 8

``--scale full`` re-runs the stored runs of the figure: every run folder ``data/FOLDER/seedK``
that the figure draws is run again into ``OUT/FOLDER/seedK`` with the settings, seed and budget
its config.json records (the budget: its ``--steps`` if it finished, else the env steps it had
when it was stopped). ``--scale quick`` runs a cut of them (fewer seeds, a shorter budget, or
fewer settings: ``Scale``) that shows the figure's main effect in at most 30 minutes on the
2-core machine, and the figure says so in a line under it. ``--seeds`` adds seeds to every setting.

The runs go through the sweep machinery (``esm_lite.sweep.run_sweep``: a local process pool or
Ray), seed-major, so an interrupted reproduction leaves complete comparisons, and the same
command again continues it: finished runs are skipped, interrupted ones continue from their
checkpoints. At the end the figure is drawn from ``OUT`` (``esm_lite.figures.FIGURES``) into
``OUT/NAME-SCALE.png``, and the key numbers of every setting are printed beside those of the
stored runs read the same way (the same seeds, each read up to the reproduction's budget):
seeds reaching the level, the median first env step at it and the final test success, each
median with a bootstrap interval (``esm_lite.stats``). The same seed gives the same rows
(``esm_lite.train``) with the same code on the same machine; across the commits since a run was
stored the floats may move a little (checked on fetch-reach, seed 0, 1,000 env steps, on both
critics: the same test successes, critic losses within 4 %), and over long runs such differences can grow.

The cost (``--plan``, ``--list``) is the stored runs' own: each job's env steps times the
wall-clock per env step its setting's stored runs took (config.json and progress.csv: training
and evaluation, as they ran, often two or three to the 2 cores), or, for a setting not stored,
the median of the stored runs of its task and critic. Wall-clock: the jobs, in order, on
``min(workers, cores)`` slots.
"""
from __future__ import annotations

import os
import statistics
from dataclasses import dataclass, field, replace
from functools import lru_cache
from pathlib import Path

from .config import TrainConfig
from .runs import Run, read_progress
from .sweep import Job, check_jobs, run_sweep
from .utils import unknown_name

DATA = Path(__file__).resolve().parents[1] / "data"
OUT = Path("runs") / "reproduce"
"""Where a reproduction goes by default: ``runs/reproduce/NAME-SCALE/`` (never data/ unless asked)."""
QUICK_WALL_S = 30 * 60  # the quick scale's bound, on this 2-core machine with 2 workers
CORES = 2  # the machine the quick scales are sized for


@dataclass(frozen=True)
class Scale:
    """A cut of a reproduction's stored runs: what ``--scale quick`` (or a test) runs."""

    seeds: tuple | None = None
    """Seeds run for every setting (None: each setting's stored seeds)."""
    steps: int | None = None
    """Env steps per run, at most (None: each stored run's budget)."""
    folders: tuple | None = None
    """Only the setting folders matching these patterns (None: every folder of the reproduction)."""
    figure: dict = field(default_factory=dict)
    """Keyword arguments of the figure function at this scale (e.g. a budget to draw to)."""
    note: str = ""
    """How this scale differs from the stored figure, written under the figure."""


FULL = Scale(note="")


@dataclass(frozen=True)
class Reproduction:
    """A figure (or the tabular comparison) and the runs behind it."""

    name: str
    """The figure's name in esm_lite.figures.FIGURES, or 'tabular'."""
    what: str
    """One line: what it re-runs."""
    folders: tuple = ()
    """Glob patterns, under the data folder, of the setting folders whose seed*/ runs the figure draws."""
    quick: Scale = Scale()
    """The quick scale: fewer seeds, a shorter budget or fewer settings, at most 30 minutes here."""
    level: float = 0.5
    """The test success whose seeds and first env steps the comparison counts."""
    figure: dict = field(default_factory=dict)
    """Keyword arguments of the figure function at every scale."""
    runs_of: str | None = None
    """Another name whose runs this figure draws (its default --out is that name's)."""


# measured (docs/results/fig2.md): this cut does not separate the methods; no cut within 30 min does
FIG2_QUICK = Scale(seeds=(0, 1, 2), steps=15_000, folders=("fig2/point-smaze/uvfa-*", "fig2/point-smaze/successor-esm"),
                   note="quick: the paper's comparison, seeds 0-2 of 0-9, 15,000 of 30,000 env steps per run; "
                   "too few seeds and steps to separate the methods")
# OMEGA's rollouts move the block more than HER's from 10,000 env steps on (seed 0: 26 % against 1 % in 10-20k)
PUSH_QUICK = Scale(seeds=(0,), steps=18_000, folders=("fig2/fetch-push/successor-her", "fig2/fetch-push/successor-omega"),
                   note="quick: HER and OMEGA on the successor critic, seed 0 of 0-2, 18,000 env steps per run")
REPRODUCTIONS = {r.name: r for r in (
    Reproduction("fig2", "Fig. 2: HER, ACHIEVED, OMEGA on UVFA and ESM on the successor critic, point-smaze",
                 ("fig2/point-smaze/*",),
                 FIG2_QUICK),
    Reproduction("fig4", "Fig. 4: the Fig. 2 runs, behaviour-goal success", ("fig2/point-smaze/*",), FIG2_QUICK,
                 runs_of="fig2"),
    Reproduction("fig2-explore", "Exploration behind Fig. 2: the farthest maze cell reached, the Fig. 2 runs",
                 ("fig2/point-smaze/*",), FIG2_QUICK, runs_of="fig2"),
    Reproduction("fig2-heldout", "Fig. 2's headline on held-out seeds 10-19: HER and ESM, both on the successor critic, point-smaze",
                 ("fig2/point-smaze-heldout/*",),
                 # HER's seeds 11 and 13 first reach 0.9 at 2,400 and 6,000 env steps
                 Scale(seeds=(10, 11, 12, 13), steps=10_000,
                       note="quick: seeds 10-13 of 10-19, 10,000 of 30,000 env steps per run; the held-out rule "
                            "gives its verdict only on all 20 runs at 30,000")),
    Reproduction("fig3", "Fig. 3: successor Q-net (two minibatches) against UVFA, HER, fetch-push and pick-place",
                 ("fig3/fetch-push/*", "fig3/fetch-pick-place/*"),
                 Scale(seeds=(0, 1), folders=("fig3/fetch-push/*",), steps=20_000,
                       note="quick: fetch-push only, seeds 0-1 of 0-2")),
    Reproduction("fig3-matched", "Fig. 3, matched: the same gradient bound and samples per update for both critics",
                 ("fig3-matched/fetch-push/*", "fig3-matched/fetch-pick-place/*"),
                 # seed 0's successor run first reaches 0.5 at 71,000 steps; no shorter cut shows the effect
                 Scale(seeds=(0,), folders=("fig3-matched/fetch-push/*",), steps=75_000,
                       note="quick: fetch-push only, seed 0 of 0-2, 75,000 of 150,000 env steps per run")),
    Reproduction("fig3-factors", "The factors of the matched Fig. 3: one change per variant of each critic, fetch-push",
                 ("fig3-factors/fetch-push/*",),
                 # seed 1 with one optimiser step first reaches 0.5 at 65,000 env steps; raw heads break down by 30,000
                 Scale(seeds=(1,), steps=70_000, folders=("fig3-factors/fetch-push/successor-*",),
                       note="quick: the successor critic's two variants, seed 1, 70,000 of 150,000 env steps")),
    Reproduction("psi-rank", "The effective rank of Psi: Fig. 2's ESM runs and the psi-collapse sweep",
                 ("fig2/point-smaze/successor-esm", "sweeps/psi-collapse/*"),
                 Scale(seeds=(0, 1, 100, 101), steps=6_000,
                       note="quick: 2 of 10 (Fig. 2) and 2 of 3 seeds (sweep), 6,000 env steps per run")),
    Reproduction("maze-defaults", "HER on point-umaze at each stage of the maze defaults, both critics",
                 ("benchmarks/point-umaze/before-stable-defaults/uvfa-her",
                  "benchmarks/point-umaze/before-stable-defaults/successor-her",
                  "benchmarks/point-umaze/*-her_n_step=1", "benchmarks/point-umaze/*-her_n_step=16",
                  "benchmarks/point-umaze/*-her_noise_beta=1.0"),
                 Scale(seeds=(0, 1), steps=20_000, folders=("benchmarks/point-umaze/before-stable-defaults/uvfa-her",
                                                            "benchmarks/point-umaze/uvfa-her_*"),
                       figure={"budget": 20_000}, note="quick: UVFA only, seeds 0-1, 20,000 of 40,000 env steps"),
                 figure={"budget": 40_000}),
    Reproduction("fetch-explore", "How often each selector's rollouts moved the block, fetch-push (the Fig. 2 runs there)",
                 ("fig2/fetch-push/*",), PUSH_QUICK),
    Reproduction("selection-lite", "Notebook 03's figure: the Fig. 2 runs of the paper's comparison, Fig. 2 and Fig. 4",
                 ("fig2/point-smaze/uvfa-*", "fig2/point-smaze/successor-esm"), FIG2_QUICK, runs_of="fig2"),
    Reproduction("push-exploration", "Notebook 04's figure: every selector on the successor critic, block moved, fetch-push",
                 ("fig2/fetch-push/successor-her", "fig2/fetch-push/successor-achieved",
                  "fig2/fetch-push/successor-omega", "fig2/fetch-push/successor-esm"),
                 replace(PUSH_QUICK, figure={"until": 18_000}), runs_of="fetch-explore"),
    Reproduction("precision", "--precision bf16 on the default's settings and seeds 0-2: fetch-push (successor; to the 101,000-102,000 "
                 "env steps where the stored runs were stopped) and point-smaze (ESM)",
                 ("benchmarks/speed/bf16/*/*",),
                 Scale(seeds=(0,), steps=10_000, folders=("benchmarks/speed/bf16/point-smaze/*",),
                       note="quick: point-smaze only, seed 0 of 0-2, 10,000 of 30,000 env steps")),
    Reproduction("blas", "--blas avx512 (MKL's AVX-512 kernels) on the default's settings: fetch-push (successor, seeds "
                 "0-5), point-smaze (ESM on the successor critic, HER on UVFA, seeds 0-9)",
                 ("benchmarks/speed/blas/*/*",),
                 Scale(seeds=(0,), steps=10_000, folders=("benchmarks/speed/blas/point-smaze/*",),
                       note="quick: point-smaze only, seed 0 of 0-9, 10,000 of 30,000 env steps")),
    Reproduction("critics", "The critic benchmark: UVFA and the successor critic's readings of phi, fetch-reach and push",
                 ("benchmarks/critics/fetch-reach/*", "benchmarks/critics/fetch-push/*"),
                 Scale(folders=("benchmarks/critics/fetch-reach/*",), note="quick: fetch-reach only"), level=0.9),
    Reproduction("raw-heads", "The successor critic with raw against unit heads, fetch-reach",
                 ("benchmarks/critics/fetch-reach/successor-her_unit_features=*",), Scale(note="quick: as stored"),
                 level=0.9, runs_of="critics"),
    Reproduction("push-levers", "fetch-push on UVFA: the levers screened on tuning seeds and the candidate default",
                 ("sweeps/fetch-push-screens/round2/uvfa-her_moved_weight=10.0_random_steps=*",
                  "sweeps/fetch-push-screens/round3/uvfa-omega_moved_weight=10.0_random_steps=10000",
                  "sweeps/fetch-push-candidate/uvfa-her_moved_weight=10.0_random_steps=10000",
                  "benchmarks/fetch-push/uvfa-her"),
                 Scale(steps=60_000,
                       folders=("sweeps/fetch-push-screens/round2/uvfa-her_moved_weight=10.0_random_steps=10000",
                                "benchmarks/fetch-push/uvfa-her"),
                       note="quick: HER with both levers (seed 100) and the defaults (seed 0), 60,000 of 300,000 env "
                            "steps (the levers' run first reached 0.5 at 224,000)")),
    Reproduction("maze-n-step", "HER on UVFA with the 1-step and the 16-step TD target, three mazes",
                 ("benchmarks/point-umaze/uvfa-her_n_step=*", "benchmarks/point-medium/uvfa-her_n_step=*",
                  "benchmarks/point-smaze/uvfa-her_n_step=*"),
                 Scale(seeds=(0, 1, 2), steps=20_000, figure={"tasks": ("point-umaze",), "budget": 20_000},
                       folders=("benchmarks/point-umaze/uvfa-her_n_step=*",),
                       note="quick: point-umaze only, seeds 0-2 of 0-9, 20,000 of 40,000 env steps"),
                 figure={"budget": 40_000}),
    Reproduction("maze-noise", "HER with white against pink exploration noise, three mazes (and the successor critic on point-umaze)",
                 ("benchmarks/point-*/uvfa-her_n_step=16", "benchmarks/point-*/uvfa-her_noise_beta=1.0",
                  "benchmarks/point-umaze/successor-her_n_step=16", "benchmarks/point-umaze/successor-her_noise_beta=1.0"),
                 Scale(seeds=(0, 1, 2), steps=20_000, figure={"tasks": ("point-umaze",), "budget": 20_000},
                       folders=("benchmarks/point-umaze/*-her_n_step=16", "benchmarks/point-umaze/*-her_noise_beta=1.0"),
                       note="quick: point-umaze only, seeds 0-2 of 0-9, 20,000 of 40,000 env steps"),
                 figure={"budget": 40_000}),
    Reproduction("tabular", "Notebook 01's optional experiment in miniature: HER, ACHIEVED, OMEGA and ESM on the tabular U-maze (esm_lite.exploration)",
                 quick=Scale(seeds=(0, 1, 2), note="quick: seeds 0-2 of 0-9"), level=0.9),
)}
OVER_QUICK_BOUND = {
    "fig3-matched": "the effect is the successor critic learning to push, and seed 0's run, the first to reach 0.5 "
                    "(at 71,000 env steps), takes about 40 minutes to get there at the stored rate",
}
"""Quick scales that take longer than QUICK_WALL_S here, and why none shorter shows the effect."""
TABULAR_SEEDS = tuple(range(10))  # the tabular comparison's seeds (notebook 01, the experiment in miniature)
TABULAR_S_PER_RUN = 1.0  # measured here: 0.7 s (HER, ACHIEVED, OMEGA) and 1.9 s (ESM) per run of 300 episodes


def get(name: str) -> Reproduction:
    """The reproduction of ``name``; an unknown name is refused with every known one."""
    known = names()
    if name not in known:
        raise ValueError(unknown_name("reproduction", name, known))
    return REPRODUCTIONS[name]


def names() -> list[str]:
    """Every name that can be reproduced: the figures of esm_lite.figures.FIGURES that are declared
    here, then the tabular comparison."""
    from .figures import FIGURES

    return [n for n in FIGURES if n in REPRODUCTIONS] + ["tabular"]


def scale_of(reproduction: Reproduction, scale: str | Scale) -> Scale:
    """``"full"``, ``"quick"`` or a Scale (a test's)."""
    if isinstance(scale, Scale):
        return scale
    if scale not in ("full", "quick"):
        raise ValueError(f"--scale must be full or quick, got {scale!r}")
    return FULL if scale == "full" else reproduction.quick


def default_out(reproduction: Reproduction, scale: str | Scale) -> Path:
    """``runs/reproduce/NAME-SCALE``, NAME the reproduction whose runs these are."""
    label = scale if isinstance(scale, str) else "custom"
    return OUT / f"{reproduction.runs_of or reproduction.name}-{label}"


# ----- the plan ---------------------------------------------------------------------------


def stored_folders(reproduction: Reproduction, data: str | os.PathLike = DATA, scale: Scale = FULL) -> list[str]:
    """The setting folders (relative to ``data``) of the reproduction at ``scale``, each holding
    stored seed*/config.json runs."""
    data = Path(data)
    found = []
    for pattern in reproduction.folders:
        matches = sorted(p for p in data.glob(pattern) if p.is_dir() and any(p.glob("seed*/config.json")))
        found += [str(p.relative_to(data)) for p in matches if str(p.relative_to(data)) not in found]
    if not found:
        raise FileNotFoundError(f"{reproduction.name}: no stored runs under {data} matching "
                                f"{', '.join(reproduction.folders)}: give the --data folder that holds them")
    if scale.folders is not None:
        from fnmatch import fnmatch

        found = [f for f in found if any(fnmatch(f, p) for p in scale.folders)]
        if not found:
            raise ValueError(f"{reproduction.name}: the scale's folders {', '.join(scale.folders)} match none of "
                             "the stored ones")
    return found


def stored_budget(run: Run) -> int:
    """What a stored run was run to: its --steps if it finished, else the env steps it had when stopped."""
    steps = int(run.record()["settings"]["steps"])
    return steps if run.record().get("status") == "finished" else min(steps, run.steps_done())


def jobs(reproduction: Reproduction, scale: str | Scale = "full", out: str | os.PathLike | None = None,
         data: str | os.PathLike = DATA, seeds=()) -> list[Job]:
    """The reproduction's runs as sweep jobs, seed-major, each with the settings and seed of a
    stored run (``seeds``: more seeds, each with its setting's settings and largest budget)."""
    scale = scale_of(reproduction, scale)
    out = Path(out) if out is not None else default_out(reproduction, "custom")
    data = Path(data)
    planned = []
    for folder in stored_folders(reproduction, data, scale):
        stored = {int(p.parent.name[4:]): Run(p.parent) for p in (data / folder).glob("seed*/config.json")
                  if p.parent.name[4:].isdigit()}
        # the scale's seeds among the stored ones, and the added ones
        wanted = sorted((set(stored) if scale.seeds is None else set(scale.seeds) & set(stored)) | set(seeds))
        model = stored[min(stored)]
        for seed in wanted:
            source = stored.get(seed, model)
            budget = stored_budget(source) if seed in stored else max(stored_budget(r) for r in stored.values())
            budget = min(budget, scale.steps) if scale.steps else budget
            config = TrainConfig.for_task(**{**source.stored_settings(), "seed": seed, "steps": budget})
            planned.append(Job(config, out / folder / f"seed{seed}"))
    return sorted(planned, key=lambda j: j.config.seed)


def ms_per_step(folder: Path) -> float | None:
    """Median wall-clock per env step (ms) of the stored runs in a setting folder, None if none."""
    rates = [rows[-1]["wall_s"] / rows[-1]["env_steps"] * 1e3 for p in folder.glob("seed*/progress.csv")
             if (rows := read_progress(p)) and rows[-1]["env_steps"] > 0]
    return statistics.median(rates) if rates else None


@lru_cache(maxsize=4)
def stored_rates(data: str) -> dict:
    """{(task, critic): [ms per env step of each stored run]} over every run under ``data``
    (training and evaluation wall-clock at its last row, over its env steps)."""
    rates: dict = {}
    for path in sorted(Path(data).rglob("seed*/config.json")):
        settings = Run(path.parent).record().get("settings", {})
        rows = read_progress(path.parent / "progress.csv") if (path.parent / "progress.csv").exists() else []
        if "critic" in settings and rows and rows[-1]["env_steps"] > 0:
            rates.setdefault((settings["task"], settings["critic"]), []).append(rows[-1]["wall_s"] / rows[-1]["env_steps"] * 1e3)
    return rates


def _task_rates(data: str) -> dict:
    """{(task, critic): median ms per env step} over every stored run under ``data``."""
    return {k: statistics.median(v) for k, v in stored_rates(data).items()}


def rates_text(data=DATA) -> str:
    """What 1,000 env steps of training (with its evaluations) took per task and critic, as the
    stored runs measured it (``reproduce --rates``): the median and range over the runs."""
    lines = ["| task | critic | stored runs | s per 1,000 env steps: median | range |", "|---|---|---|---|---|"]
    for (task, critic), rates in sorted(stored_rates(str(data)).items()):
        lines.append(f"| {task} | {critic} | {len(rates)} | {statistics.median(rates):.1f} | "
                     f"{min(rates):.1f}-{max(rates):.1f} |")
    return "\n".join(lines) + ("\n\nfrom each run's config.json and progress.csv (its last row's wall-clock over its env "
                               "steps); the runs often shared the 2 cores two or three at a time, and the selectors "
                               "differ (ESM and OMEGA select goals, maze rollouts end at their goals)")


def job_rate(job: Job, out: Path, data: Path) -> float:
    """The measured ms per env step for a job: its setting's stored runs, else its task and critic's."""
    rate = ms_per_step(data / job.out.parent.relative_to(out))
    if rate is None:
        rate = _task_rates(str(data)).get((job.config.task, job.config.critic))
    if rate is None:
        raise ValueError(f"no stored run of {job.config.task} with the {job.config.critic} critic under {data} "
                         "to measure the cost of a run by")
    return rate


def wall_clock(seconds: list[float], slots: int) -> float:
    """Seconds until the jobs, in order, are done on ``slots`` parallel slots (each to the first free one)."""
    free = [0.0] * max(1, slots)
    for s in seconds:
        free[free.index(min(free))] += s
    return max(free)


@dataclass
class Cost:
    """What the jobs still to run cost, from measured throughput."""

    runs: int
    todo: int
    env_steps: int
    core_s: float
    wall_s: float


def cost(planned: list[Job], out: Path, data: Path, workers: int | None = None) -> tuple[Cost, list[float]]:
    """The cost of the unfinished part of ``planned`` (and each job's seconds), on ``workers`` slots."""
    seconds, steps = [], 0
    for job in planned:
        left = 0 if job.action == "skip" else max(0, job.config.steps - Run(job.out).steps_done())
        steps += left
        seconds.append(left * job_rate(job, out, data) / 1e3 * job.config.torch_threads)
    slots = min(workers or CORES, os.cpu_count() or CORES)
    return Cost(len(planned), sum(s > 0 for s in seconds), steps, sum(seconds),
                wall_clock([s for s in seconds if s > 0], slots)), seconds


def hours(seconds: float) -> str:
    return f"{seconds / 60:.0f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


def settings_text(config: TrainConfig) -> str:
    """The settings of a run that differ from its task's defaults for its critic (but seed and budget)."""
    defaults = TrainConfig.for_task(config.task, critic=config.critic).to_dict()
    changed = [f"{k}={v}" for k, v in config.to_dict().items() if k not in ("seed", "steps", "task", "critic", "goals",
                                                                           "device") and v != defaults[k]]
    return ", ".join(changed) or "the task defaults"


def plan_text(name: str, scale: str | Scale = "full", out=None, data=DATA, seeds=(), workers: int | None = None,
              ending: str = "nothing started (--plan)") -> str:
    """What ``reproduce NAME --plan`` prints: every setting's runs, what is left of them and its cost
    (``ending``: its last words)."""
    reproduction = get(name)
    label = scale if isinstance(scale, str) else "custom"
    out = Path(out) if out is not None else default_out(reproduction, label)
    if name == "tabular":
        return tabular_plan(reproduction, scale_of(reproduction, scale), out, seeds, ending)
    planned = jobs(reproduction, scale, out, data, seeds)
    total, seconds = cost(planned, out, Path(data), workers)
    note = scale_of(reproduction, scale).note
    lines = [f"reproduce {name} --scale {label}: {reproduction.what}" + (f"\n  {note}" if note else ""),
             f"into {out}; settings, seeds and budgets from the stored runs under {data}", "",
             "| setting folder | task, critic, goals | seeds | env steps per run | to do | measured ms per env step "
             "| core-hours left | settings other than the task's defaults |", "|---|---|---|---|---|---|---|---|"]
    by_folder: dict = {}
    for job, s in zip(planned, seconds):
        by_folder.setdefault(str(job.out.parent.relative_to(out)), []).append((job, s))
    for folder, group in by_folder.items():
        config = group[0][0].config
        budgets = sorted({j.config.steps for j, _ in group})
        actions = {a: sum(j.action == a for j, _ in group) for a in ("start", "resume", "skip")}
        todo = ", ".join(f"{n} {a}" for a, n in actions.items() if n) if actions["skip"] < len(group) else "finished"
        lines.append(f"| {folder} | {config.task}, {config.critic}, {config.goals} "
                     f"| {' '.join(str(j.config.seed) for j, _ in group)} "
                     f"| {'-'.join(f'{b:,}' for b in (budgets[0], budgets[-1]) if b) if len(budgets) > 1 else f'{budgets[0]:,}'} "
                     f"| {todo} | {job_rate(group[0][0], out, Path(data)):.1f} | {sum(s for _, s in group) / 3600:.2f} "
                     f"| {settings_text(config)} |")
    slots = min(workers or CORES, os.cpu_count() or CORES)
    lines += ["", f"total: {total.runs} runs ({total.todo} to run), {total.env_steps:,} env steps left, "
              f"~{total.core_s / 3600:.2f} core-hours; ~{hours(total.wall_s)} wall-clock on {slots} workers "
              f"(this machine: {os.cpu_count()} cores); {ending}"]
    return "\n".join(lines)


# ----- the run, the figure and the numbers ------------------------------------------------


def reproduce(name: str, scale: str | Scale = "full", out=None, data=DATA, seeds=(), workers: int | None = None,
              backend: str = "local", progress_bar: bool = True, log=print):
    """Run what is not finished of the reproduction, draw its figure from ``out`` into
    ``out/NAME-SCALE.png`` and return the comparison table (reproduced beside stored)."""
    reproduction = get(name)
    label = scale if isinstance(scale, str) else "custom"
    the_scale = scale_of(reproduction, scale)
    out = Path(out) if out is not None else default_out(reproduction, label)
    if name == "tabular":
        return reproduce_tabular(reproduction, the_scale, out, seeds, label, log)
    planned = jobs(reproduction, scale, out, data, seeds)
    check_jobs(planned)
    failed = run_sweep(planned, backend, workers, progress_bar=progress_bar, log=log)
    if failed:
        raise RuntimeError("; ".join(f"{job.out}: {error}" for job, error in failed))
    path = draw(reproduction, the_scale, out, label)
    log(f"figure written to {path}")
    return compare(planned, out, Path(data), reproduction.level)


def figure(reproduction: Reproduction, scale: Scale, out: Path, label: str):
    """The figure drawn from the runs in ``out``, with a line under it saying where from and the scale's note."""
    from .figures import FIGURES

    fig = FIGURES[reproduction.name](data=out, **{**reproduction.figure, **scale.figure})
    fig.text(0.5, 0.0, f"reproduced ({label} scale) into {out}" + (f"; {scale.note}" if scale.note else ""),
             ha="center", va="top", fontsize=9, color="tab:red")
    return fig


def draw(reproduction: Reproduction, scale: Scale, out: Path, label: str) -> Path:
    """``figure`` saved as ``out/NAME-SCALE.png``."""
    from .figures import save

    return save(figure(reproduction, scale, out, label), out / f"{reproduction.name}-{label}.png")


def read_to(rows: list[dict], budget: int) -> list[dict]:
    """The rows a run of ``budget`` env steps holds: up to the first at or past it (an epoch ends there)."""
    end = next((i for i, r in enumerate(rows) if r["env_steps"] >= budget), len(rows) - 1)
    return rows[:end + 1]


def numbers(run_dirs: list[Path], budgets: list[int], level: float) -> dict | None:
    """Key numbers of one setting's runs, each read up to its budget: seeds reaching ``level``,
    the first env step at it and the final test success (the last evaluation) per seed."""
    firsts, finals, seeds = [], [], []
    for run_dir, budget in zip(run_dirs, budgets):
        rows = read_to(read_progress(run_dir / "progress.csv"), budget) if (run_dir / "progress.csv").exists() else []
        if not rows:
            continue
        firsts.append(next((r["env_steps"] for r in rows if r["test_success"] >= level), None))
        finals.append(rows[-1]["test_success"])
        seeds.append(run_dir.name[4:])
    if not seeds:
        return None
    return {"seeds": seeds, "firsts": firsts, "finals": finals, "budget": max(budgets)}


def numbers_cells(x: dict | None) -> list[str]:
    """Seeds reaching, first step, final test: the cells of one side of the comparison."""
    from .stats import steps_cell, value_cell

    if x is None:
        return ["-", "-", "-"]
    reached = f"{sum(f is not None for f in x['firsts'])}/{len(x['seeds'])}"
    return [reached, steps_cell(x["firsts"], x["budget"]), value_cell(x["finals"])]


def compare(planned: list[Job], out: Path, data: Path, level: float) -> str:
    """Per setting: the reproduced key numbers beside the stored runs' (the same seeds, each read to the same budget)."""
    groups: dict = {}
    for job in planned:
        groups.setdefault(job.out.parent.relative_to(out), []).append(job)
    head = ["setting folder", "seeds", f"reaching {level}: reproduced", "stored",
            f"first step at {level}: median [95%]: reproduced", "stored", "final test: median [95%]: reproduced", "stored"]
    lines = [f"key numbers, reproduced ({out}) beside stored ({data}; the same seeds, each read to the same budget)",
             "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for folder, group in groups.items():
        budgets = [j.config.steps for j in group]
        ours = numbers([j.out for j in group], budgets, level)
        theirs = numbers([data / folder / j.out.name for j in group], budgets, level)
        a, b = numbers_cells(ours), numbers_cells(theirs)
        seeds = " ".join(ours["seeds"]) if ours else "-"
        lines.append(f"| {folder} | {seeds} | {a[0]} | {b[0]} | {a[1]} | {b[1]} | {a[2]} | {b[2]} |")
    return "\n".join(lines)


# ----- the tabular comparison (esm_lite.exploration: seconds per run, in this process) -------


def tabular_seeds(scale: Scale, seeds=()) -> list[int]:
    return sorted(set(scale.seeds if scale.seeds is not None else TABULAR_SEEDS) | set(seeds))


def tabular_plan(reproduction: Reproduction, scale: Scale, out: Path, seeds=(), ending: str = "") -> str:
    from .exploration import METHODS

    wanted = tabular_seeds(scale, seeds)
    todo = [(m, s) for m in METHODS for s in wanted if not (out / "tabular" / m / f"seed{s}.npz").exists()]
    return (f"reproduce tabular: {reproduction.what}" + (f"\n  {scale.note}" if scale.note else "")
            + f"\ninto {out}/tabular/METHOD/seedK.npz; {len(METHODS)} methods x seeds {' '.join(map(str, wanted))}: "
            f"{len(todo)} runs to do, ~{len(todo) * TABULAR_S_PER_RUN / 60:.1f} min on one core (measured: "
            f"0.7-1.9 s per run); {ending}")


def reproduce_tabular(reproduction: Reproduction, scale: Scale, out: Path, seeds, label: str, log=print) -> str:
    """Every method on every seed not yet stored in ``out/tabular/``, the curves figure and the numbers."""
    import numpy as np

    from .exploration import METHODS, ExplorationResult, ExplorationSettings, run_exploration, steps_to_success
    from .figures import save
    from .tabular_plots import plot_curves

    settings, wanted, results = ExplorationSettings(), tabular_seeds(scale, seeds), {}
    done = 0
    for method in METHODS:
        results[method] = []
        for seed in wanted:
            path = out / "tabular" / method / f"seed{seed}.npz"
            if not path.exists():
                r = run_exploration(settings, method, seed)
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savez(path, steps=r.steps, test_success=r.test_success, behavior_success=r.behavior_success,
                         visits=r.visits)
                done += 1
            stored = np.load(path)
            results[method].append(ExplorationResult(method, seed, stored["steps"], stored["test_success"],
                                                     stored["behavior_success"], np.array([]), stored["visits"], None))
    log(f"tabular: {done} runs made, {len(METHODS) * len(wanted) - done} found in {out / 'tabular'}")
    fig = plot_curves(results)
    fig.text(0.5, 0.0, f"reproduced ({label} scale) into {out}" + (f"; {scale.note}" if scale.note else ""),
             ha="center", va="top", fontsize=8, color="tab:red")
    log(f"figure written to {save(fig, out / f'tabular-{label}.png')}")
    from .stats import steps_cell, value_cell
    from .tabular import gridworld

    env = gridworld(settings.maze, settings.slip)
    budget = settings.episodes * settings.horizon
    lines = [f"key numbers, reproduced ({out}); no stored runs to compare (notebook 01's experiment in miniature draws them live)", "",
             f"| method | seeds | median curve at {reproduction.level}: first step | seeds reaching {reproduction.level} "
             f"| first step at {reproduction.level}: median [95%] | final test: median [95%] | seeds whose buffer visited G |",
             "|---|---|---|---|---|---|---|"]
    for method, runs in results.items():
        firsts = [next((int(s) for s, v in zip(r.steps, r.test_success) if v >= reproduction.level), None) for r in runs]
        curve = steps_to_success(runs, reproduction.level)
        lines.append(f"| {method} | {len(runs)} | {'never' if curve is None else f'{curve:,}'} "
                     f"| {sum(f is not None for f in firsts)}/{len(runs)} | {steps_cell(firsts, budget)} "
                     f"| {value_cell([r.test_success[-1] for r in runs])} "
                     f"| {sum(int(r.visits[env.goal] > 0) for r in runs)}/{len(runs)} |")
    return "\n".join(lines)


# ----- the list -------------------------------------------------------------------------------


def list_text(data=DATA, workers: int | None = None) -> str:
    """Every name, what it re-runs and the cost of its quick and its full scale (from nothing done)."""
    lines = ["| name | re-runs | quick: runs, core-hours, wall-clock | full: runs, core-hours, wall-clock |",
             "|---|---|---|---|"]
    for name in names():
        reproduction = REPRODUCTIONS[name]
        cells = []
        for scale in ("quick", "full"):
            if name == "tabular":
                from .exploration import METHODS

                n = len(METHODS) * len(tabular_seeds(scale_of(reproduction, scale)))
                core_s = n * TABULAR_S_PER_RUN
                cells.append(f"{n} runs, {core_s / 3600:.2f} core-h, ~{core_s:.0f} s on one core")
                continue
            try:
                nowhere = Path("/nonexistent")  # from nothing done
                total, _ = cost(jobs(reproduction, scale, nowhere, data), nowhere, Path(data), workers)
                cells.append(f"{total.runs} run{'s' * (total.runs != 1)}, {total.core_s / 3600:.2f} core-h, ~{hours(total.wall_s)}")
            except (FileNotFoundError, ValueError) as err:
                cells.append(f"- ({err})")
        note = reproduction.quick.note.removeprefix("quick: ")
        lines.append(f"| {name} | {reproduction.what}{f' (quick: {note})' if note else ''} | {cells[0]} | {cells[1]} |")
    slots = min(workers or CORES, os.cpu_count() or CORES)
    return "\n".join(lines) + (f"\n\ncosts from the stored runs' wall-clock per env step; wall-clock on {slots} workers; "
                               "`--plan` gives a name's runs, and what is left of them in its --out")
