"""Many runs from one command, on a local process pool or on Ray, and their report.

    python -m esm_lite sweep --task point-umaze --steps 40000 --seeds 0 1 2 \\
        --grid polyak=0.99,0.995 --grid hidden=64,256 --out runs/umaze-sweep
    python -m esm_lite report runs/umaze-sweep

Every combination of the grid values, times every seed, is one ordinary run folder
(``esm_lite.runs``) at ``OUT/SETTING/seedK``, where SETTING reads as the critic, the
selector, and every setting the command gave (grid or fixed, but for ``--steps``), e.g.
``uvfa-her_hidden=256_polyak=0.99``. A job whose
folder holds a finished run of that budget is skipped, an interrupted one is continued
from its checkpoint (as ``train --resume``), a missing one is started; so the same
command run again does no finished work again, and a larger ``--steps`` extends them where their
``checkpoint.pt`` is there (checkpoints are not committed: a clone's stored runs are read and drawn,
and the plan refuses to continue them, naming the folders to delete and run again). An
interrupted run that already holds more env steps than ``--steps`` (a staged campaign stopped
past a stage) is left as it is: a run is never cut back.

Every setting is checked before any work starts: an unknown grid key or an impossible
value is refused with the known keys or the allowed range named.
"""
from __future__ import annotations

import itertools
import os
import signal
import statistics
from collections import defaultdict
from dataclasses import dataclass, field, fields
from pathlib import Path

from .config import TrainConfig
from .runs import Run, invocation

LEVELS = (0.5, 0.9)  # the test-success levels a report times
IDENTITY = ("task", "critic", "goals")  # the SETTING prefix, not repeated as key=value


@dataclass(frozen=True)
class Job:
    """One run of a sweep: its settings and its folder."""

    config: TrainConfig
    out: Path

    @property
    def action(self) -> str:
        """``start``, ``resume`` or ``skip`` (finished at this budget, or stopped past it: a
        staged campaign interrupted beyond a stage; a run is never cut back)."""
        run = Run(self.out)
        if not run.exists():
            return "start"
        return "skip" if run.is_finished(self.config.steps) or self.past_budget else "resume"

    @property
    def past_budget(self) -> bool:
        """An unfinished run that already holds this job's budget of env steps, or more (continued
        without its checkpoint, it would start again)."""
        run = Run(self.out)
        return run.exists() and not run.is_finished(self.config.steps) and run.steps_done() >= self.config.steps


def parse_grid(items: list[str] | None) -> dict[str, list]:
    """``["polyak=0.99,0.995", "hidden=64"]`` -> ``{"polyak": [0.99, 0.995], "hidden": [64]}``,
    each value converted to its TrainConfig field's type; bad keys and values are refused."""
    known = {f.name: f for f in fields(TrainConfig)}
    grid: dict[str, list] = {}
    for item in items or []:
        key, sep, values = item.partition("=")
        key = key.strip().replace("-", "_")
        if not sep or not values.strip():
            raise ValueError(f"--grid {item!r}: write KEY=V1,V2 (for example --grid polyak=0.99,0.995)")
        if key == "seed":
            raise ValueError("--grid seed=...: give the seeds with --seeds")
        if key not in known:
            raise ValueError(f"--grid: unknown setting {key!r}; known: {', '.join(n for n in known if n != 'seed')}")
        if key in grid:
            raise ValueError(f"--grid: {key!r} is given twice; put all its values in one --grid {key}=V1,V2")
        kind = known[key].type if not isinstance(known[key].type, str) else {"int": int, "float": float, "str": str}[known[key].type]
        parsed = []
        for raw in values.split(","):
            try:
                value = kind(raw.strip())
            except ValueError:
                raise ValueError(f"--grid {key}: {raw.strip()!r} is not a{'n' if kind is int else ''} "
                                 f"{kind.__name__}") from None
            if value in parsed:
                raise ValueError(f"--grid {key}: the value {value!r} is given twice")
            parsed.append(value)
        grid[key] = parsed
    return grid


def setting_name(config: TrainConfig, keys) -> str:
    """The folder name of one grid point: ``[TASK_]CRITIC-GOALS[_KEY=VALUE...]`` with a
    KEY=VALUE for each of ``keys`` (the grid keys and the settings given on the command
    line, but for the budget)."""
    parts = ([config.task] if "task" in keys else []) + [f"{config.critic}-{config.goals}"]
    parts += [f"{k}={getattr(config, k)}" for k in sorted(keys) if k not in (*IDENTITY, "steps")]
    return "_".join(parts)


def need_avx512(jobs: list) -> bool:
    """Whether a job still to run asks for MKL's AVX-512 kernels (``--blas avx512``): the command
    must then restart with them before any worker starts (esm_lite.blas)."""
    return any(j.config.blas == "avx512" and j.action != "skip" for j in jobs)


def plan(settings: dict, grid: dict, seeds, out: str | os.PathLike) -> list[Job]:
    """The jobs of a sweep, every one validated, and every existing folder checked to hold
    the same settings, before any work."""
    if not seeds:
        raise ValueError("--seeds: give at least one seed")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds: a seed is given twice ({list(seeds)})")
    for key in grid:
        if settings.get(key) is not None:
            raise ValueError(f"{key} is both a fixed setting (--{key.replace('_', '-')}) and a --grid key; give it once")
    jobs = []
    for seed, combo in itertools.product(seeds, list(itertools.product(*grid.values())) if grid else [()]):
        # seed-major: an interrupted sweep leaves every setting with the same seeds done
        point = {**{k: v for k, v in settings.items() if v is not None}, **dict(zip(grid, combo))}
        task = point.pop("task", TrainConfig.task)
        config = TrainConfig.for_task(task, **{**point, "seed": seed})
        named = set(grid) | {k for k, v in settings.items() if v is not None and k != "task"}
        jobs.append(Job(config, Path(out) / setting_name(config, named) / f"seed{seed}"))
    return check_jobs(jobs)


def check_jobs(jobs: list[Job]) -> list[Job]:
    """``jobs``, once every existing folder among them is checked to hold the same settings and,
    where it is to be continued, its checkpoint (one error names every run that cannot be)."""
    stuck = []
    for job in jobs:
        config = job.config
        if job.action != "start":
            try:  # the same settings, or an error
                Run(job.out).check_can_start(config, resume=True)
            except ValueError as err:  # in a sweep, the flags that error names would rename the folder
                raise ValueError(f"{err}. In a sweep those flags also rename the run folder: to continue this run "
                                 f"alone, use {Run(job.out).resume_command(config.steps)}") from None
            if job.action == "resume":
                try:  # its checkpoint, or one error naming every run that cannot be continued
                    Run(job.out).check_can_continue(config.steps)
                except ValueError:
                    stuck.append(job.out)
    if stuck:
        raise ValueError(f"{len(stuck)} run(s) of this sweep hold progress but no checkpoint.pt (checkpoints are not "
                         "committed), so they cannot be continued: give a --steps they already hold to use them "
                         "as they are, or, to run them again from the start (the same seed gives the same rows), "
                         "move or delete their folders first: " + " ".join(str(p) for p in stuck))
    return jobs


@dataclass(frozen=True)
class Sweep:
    """A declared experiment, as the benchmark scripts keep them: the same as one
    ``python -m esm_lite sweep`` command, which ``command()`` writes out."""

    out: str  # the sweep folder
    settings: dict  # fixed settings (task, critic, goals, steps, ...)
    grid: dict = field(default_factory=dict)  # setting -> values
    seeds: tuple = (0, 1, 2)

    def jobs(self) -> list[Job]:
        return plan(dict(self.settings), self.grid, list(self.seeds), self.out)

    def command(self) -> str:
        """The command line that runs this sweep."""
        parts = ["python -m esm_lite sweep"]
        parts += [f"--{k.replace('_', '-')} {v}" for k, v in self.settings.items()]
        parts += [f"--grid {k}={','.join(map(str, v))}" for k, v in self.grid.items()]
        parts += ["--seeds " + " ".join(map(str, self.seeds)), f"--out {os.path.relpath(self.out)}"]
        return " ".join(parts)

    def run(self, backend: str = "local", workers: int | None = None, progress_bar: bool = True) -> str:
        """Run what is not finished, then return the report table; a failed run is an error."""
        failed = run_sweep(self.jobs(), backend, workers, progress_bar=progress_bar)
        if failed:
            raise RuntimeError("; ".join(f"{job.out}: {error}" for job, error in failed))
        return report(self.out)


def run_job(config: TrainConfig, out: str, command: str) -> dict:
    """Train (or continue) one job in this process, on ``config.torch_threads`` threads. A
    SIGTERM (the pool stopping its workers on Ctrl-C or `kill`) ends it as Ctrl-C would, so
    that config.json says where its checkpoint stands."""
    _limit_threads(config.torch_threads)  # before torch starts in this worker
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        from .train import train

        resume = Run(out).exists()
        train(config, out, resume=resume, progress_bar=False, command=command)
    finally:  # a reused worker (Ray's) gets its own handler back
        signal.signal(signal.SIGTERM, previous)
    return summarize_run(out)


def _limit_threads(threads: int) -> None:
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ[var] = str(threads)


def run_sweep(jobs: list[Job], backend: str = "local", workers: int | None = None,
              address: str | None = None, progress_bar: bool = True, log=print) -> list[tuple[Job, str]]:
    """Run every job that is not finished; returns the (job, error) pairs of failed jobs.

    ``local``: a pool of ``workers`` processes (default: the number of cores). ``ray``: Ray
    tasks, on a Ray instance started here with ``workers`` CPUs, or on the cluster at
    ``address``. Each job holds ``config.torch_threads`` threads (and as many Ray CPUs)."""
    from tqdm.auto import tqdm

    if backend not in ("local", "ray"):
        raise ValueError(f"--backend must be local or ray, got {backend!r}")
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    todo = [j for j in jobs if j.action != "skip"]
    counts = {a: sum(j.action == a for j in jobs) for a in ("start", "resume", "skip")}
    past = sum(j.past_budget for j in jobs)
    log(f"sweep: {len(jobs)} runs: {counts['start']} to start, {counts['resume']} to continue, "
        f"{counts['skip'] - past} finished already"
        + (f", {past} interrupted past this --steps (left as they are)" if past else ""))
    failed: list[tuple[Job, str]] = []
    if not todo:
        return failed
    command = invocation()
    bar = tqdm(total=len(todo), unit="run", desc=f"sweep ({backend}, {workers} workers)",
               disable=not progress_bar, dynamic_ncols=True)

    def finished(job, error):
        if error:
            failed.append((job, error))
            log(f"FAILED {job.out}: {error}")
        bar.update(1)
        bar.set_postfix_str(f"last: {job.out.parent.name}/{job.out.name}")

    try:
        if backend == "local":
            _run_local(todo, workers, command, finished)
        else:
            _run_ray(todo, workers, address, command, finished)
    finally:
        bar.close()
    return failed


def _run_local(todo, workers, command, finished) -> None:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"))
    previous = signal.signal(signal.SIGTERM, _raise_interrupt)  # `kill` stops the workers too
    try:
        futures = {pool.submit(run_job, j.config, str(j.out), command): j for j in todo}
        for future in as_completed(futures):
            error = future.exception()
            finished(futures[future], None if error is None else f"{type(error).__name__}: {error}")
    except BaseException:
        # stop the running jobs now; each checkpoint holds its last finished epoch, and the
        # same sweep command continues them
        for process in list(getattr(pool, "_processes", {}).values()):
            process.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
    pool.shutdown()


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def _run_ray(todo, workers, address, command, finished) -> None:
    try:
        import ray
    except ImportError:
        raise ValueError("--backend ray needs Ray: python -m pip install -r environment.txt") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        refs = {}
        for job in todo:
            threads = job.config.torch_threads  # a job holds as many Ray CPUs as torch threads
            task = ray.remote(num_cpus=threads)(run_job)
            refs[task.remote(job.config, str(job.out.resolve()), command)] = job
        while refs:
            done, _ = ray.wait(list(refs), num_returns=1)
            job = refs.pop(done[0])
            try:
                ray.get(done[0])
                finished(job, None)
            except Exception as err:  # noqa: BLE001 - a failed run is reported, the others go on
                finished(job, f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}")
    finally:
        if started_here:
            ray.shutdown()


# ----- report ---------------------------------------------------------------------


def first_reach(rows: list[dict], level: float) -> float | None:
    """Env steps at the first evaluation with test success >= ``level`` (None if never)."""
    return next((r["env_steps"] for r in rows if r["test_success"] >= level), None)


def held_share(rows: list[dict], level: float = 0.9) -> float | None:
    """Share of the evaluations after the first one at >= ``level`` that are >= ``level``
    too (None if it was never reached or nothing followed)."""
    first = next((i for i, r in enumerate(rows) if r["test_success"] >= level), None)
    later = rows[first + 1:] if first is not None else []
    return sum(r["test_success"] >= level for r in later) / len(later) if later else None


def summarize_run(run_dir: str | os.PathLike, until: int | None = None) -> dict:
    """One row of summary.csv: the run's settings and how its test success went (with
    ``until``, over its evaluations at or before that many env steps only)."""
    run = Run(run_dir)
    record, rows = run.record(), run.rows()
    if until is not None:
        rows = [r for r in rows if r["env_steps"] <= until]
    settings = record.get("settings", {})
    last = rows[-1] if rows else {}
    summary = {"run": str(Path(run_dir)), "seed": record.get("seed"), "status": record.get("status", "").split(";")[0],
               "env_steps": int(last.get("env_steps", 0))}
    for level in LEVELS:
        summary[f"steps_to_{level}"] = first_reach(rows, level)
    summary["held_0.9"] = held_share(rows, 0.9)
    summary["final_test"] = last.get("test_success")
    summary["final_behavior"] = last.get("behavior_success")
    fresh = run.final_test(int(last["env_steps"])) if last else None  # python -m esm_lite evaluate, at the last row read
    summary["final_fresh"] = fresh["success"] if fresh else None
    summary["final_fresh_episodes"] = fresh["episodes"] if fresh else None
    summary["evaluations"] = len(rows)
    summary["wall_s"] = last.get("wall_s")
    summary.update({f"setting.{k}": v for k, v in settings.items()})
    return summary


def find_runs(folder: str | os.PathLike) -> list[Path]:
    """Every run folder (holding a config.json) under ``folder``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no folder {folder}: give the --out folder of a sweep")
    runs = sorted(p.parent for p in folder.rglob("config.json"))
    if not runs:
        raise FileNotFoundError(f"no runs under {folder} (no */config.json): run a sweep into it first")
    return runs


def _median(values, budget):
    """Median of first-reach steps, a run that never reached counting as past its budget."""
    keyed = [v if v is not None else float("inf") for v in values]
    m = statistics.median(keyed)
    return f">{budget:,.0f}" if m == float("inf") else f"{m:,.0f}"


def _fmt(x, pattern="{:.2f}"):
    return "-" if x is None else pattern.format(x)


def report(folder: str | os.PathLike, write_csv: bool = True, until: int | None = None) -> str:
    """A Markdown table per setting (median over its seeds) of the runs under ``folder``;
    writes ``folder/summary.csv`` with one row per run. "final, fresh resets": the test success
    of ``python -m esm_lite evaluate`` (final_test.json) where a run has one for its last row read. ``until``: read every run only up to
    that many env steps (to compare runs of different budgets at the same one)."""
    import csv

    folder = Path(folder)
    summaries = [summarize_run(p, until) for p in find_runs(folder)]
    groups: dict[str, list[dict]] = defaultdict(list)
    for s in summaries:
        setting = str(Path(s["run"]).relative_to(folder).parent) if Path(s["run"]) != folder else "."
        s["setting"] = setting
        groups[setting].append(s)
    if write_csv:
        keys = list(dict.fromkeys(k for s in summaries for k in ["setting", *s]))
        with open(folder / "summary.csv", "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=keys)
            writer.writeheader()
            writer.writerows(summaries)
    lines = ["| setting | seeds | env steps | steps to 0.5 | steps to 0.9 (reached) | held >= 0.9 after first (min) "
             "| final test (min) | final, fresh resets (min) | final behaviour | wall-clock s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for setting, runs in sorted(groups.items()):
        budget = statistics.median(r["env_steps"] for r in runs)
        held = [r["held_0.9"] for r in runs if r["held_0.9"] is not None]
        finals = [r["final_test"] for r in runs if r["final_test"] is not None]
        behav = [r["final_behavior"] for r in runs if r["final_behavior"] is not None]
        fresh = [r["final_fresh"] for r in runs if r["final_fresh"] is not None]
        episodes = sorted({r["final_fresh_episodes"] for r in runs if r["final_fresh"] is not None})
        fresh_cell = (f"{statistics.median(fresh):.2f} ({min(fresh):.2f}), {len(fresh)} of {len(runs)} runs x "
                      f"{'-'.join(map(str, episodes[::max(1, len(episodes) - 1)]))} episodes" if fresh else "-")
        walls = [r["wall_s"] for r in runs if r["wall_s"] is not None]
        reached = sum(r["steps_to_0.9"] is not None for r in runs)
        seeds = ",".join(str(r["seed"]) for r in sorted(runs, key=lambda r: r["seed"] or 0))
        unfinished = sum(r["status"] != "finished" for r in runs)
        lines.append(
            f"| {setting} | {len(runs)} ({seeds}){f', {unfinished} unfinished' if unfinished else ''} "
            f"| {budget:,.0f} | {_median([r['steps_to_0.5'] for r in runs], budget)} "
            f"| {_median([r['steps_to_0.9'] for r in runs], budget)} ({reached}/{len(runs)}) "
            f"| {_fmt(statistics.median(held) if held else None, '{:.0%}')} ({_fmt(min(held) if held else None, '{:.0%}')}) "
            f"| {_fmt(statistics.median(finals) if finals else None)} ({_fmt(min(finals) if finals else None)}) "
            f"| {fresh_cell} "
            f"| {_fmt(statistics.median(behav) if behav else None)} "
            f"| {_fmt(statistics.median(walls) if walls else None, '{:,.0f}')} |")
    return "\n".join(lines)
