"""Command line: ``python -m esm_lite train | sweep | report | evaluate | figure | reproduce | notebooks | site``."""
from __future__ import annotations

import argparse
import sys

from . import blas
from .config import TrainConfig, _flag
from .figures import DATA, FIGURES, save
from .train import config_fields, train
from .utils import unknown_name

# the settings no task sets a default for (a task may set the critic: fetch-push takes the successor critic)
NOT_TASK_SET = ("task", "goals", "steps", "seed")


def _add_settings(parser: argparse.ArgumentParser, exclude=()) -> None:
    """One option per TrainConfig field (its help text from the field)."""
    for f in config_fields():
        if f.name in exclude:
            continue
        kind = {"int": int, "float": float, "str": str}[f.type if isinstance(f.type, str) else f.type.__name__]
        default = f" (default: {f.default})"
        if f.name not in NOT_TASK_SET:
            default = f" (default: {f.default}, unless the task sets its own)"
        parser.add_argument(f"--{_flag(f.name)}", dest=f.name, type=kind, default=None,
                            choices=f.metadata.get("choices"), help=f.metadata["help"] + default)


def _add_train_options(parser: argparse.ArgumentParser) -> None:
    _add_settings(parser)
    parser.add_argument("--out", default=None,
                        help="run folder (default: runs/TASK/CRITIC-GOALS/seedSEED)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the interrupted run in --out from its last checkpoint")
    parser.add_argument("--no-progress", action="store_true", help="hide the progress bar")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m esm_lite", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    _add_train_options(sub.add_parser("train", help="train one agent (Alg. 1) into a run folder"))
    sweep = sub.add_parser("sweep", help="many runs: every --grid combination times every seed, "
                           "on a local process pool or on Ray")
    _add_settings(sweep, exclude=("seed",))
    sweep.add_argument("--seeds", type=int, nargs="+", default=[0], help="seeds of every grid point (default: 0)")
    sweep.add_argument("--grid", action="append", metavar="KEY=V1,V2",
                       help="a setting and its values (any TrainConfig field; repeat for more keys)")
    sweep.add_argument("--out", required=True, help="sweep folder: one run folder OUT/SETTING/seedK per job")
    sweep.add_argument("--backend", choices=("local", "ray"), default="local",
                       help="local: a pool of worker processes (default); ray: Ray tasks")
    sweep.add_argument("--workers", type=int, default=None, help="parallel runs (default: the number of cores)")
    sweep.add_argument("--address", default=None, help="with --backend ray: an existing Ray cluster "
                       "(default: start one on this machine)")
    sweep.add_argument("--dry-run", action="store_true", help="list the jobs and what each would do, run none")
    sweep.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    rep = sub.add_parser("report", help="a table per setting of the runs in a sweep folder; writes DIR/summary.csv")
    rep.add_argument("folder", nargs="+", help="the --out folder of a sweep (or any folder of run folders); "
                     "with --interval, several")
    rep.add_argument("--until", type=int, default=None,
                     help="read every run only up to this many env steps (compare different budgets at one)")
    rep.add_argument("--interval", action="store_true", help="a results page's tables instead: medians over seeds "
                     "with a bootstrap 95%% interval, and the setup (esm_lite.stats); writes nothing")
    rep.add_argument("--wall", type=float, default=None, metavar="LEVEL", help="with --interval: instead, the "
                     "wall-clock of each run to its first test success >= LEVEL, and its env steps per second")
    rep.add_argument("--final", nargs="+", default=None, metavar="COLUMN", help="with --interval: instead, the "
                     "median over seeds of each run's last value of these progress.csv columns (e.g. farthest_cell)")
    rep.add_argument("--pool", action="store_true", help="with --interval: one row for the runs of equal settings "
                     "(but seed and budget) across the folders")
    rep.add_argument("--fisher", action="store_true", help="with --interval, for exactly two settings: Fisher's "
                     "exact test of the seeds each has reaching each level (read both to one budget with --until)")
    rep.add_argument("--analysis", default=None, help="instead, an analysis of the METHOD/seedK runs in the folder "
                     "(esm_lite.analyses): methods, moved, collapse, psi, where-u, greedy, where-test")
    rep.add_argument("--methods", nargs="+", default=None, help="with --analysis: the METHOD folders to read")
    rep.add_argument("--window", type=int, default=20_000, help="with --analysis moved: env steps per window")
    ev = sub.add_parser("evaluate", help="test the last checkpoint of runs from fresh resets (more of them, and "
                        "never used in training or its evaluations); writes RUN/final_test.json, which report reads")
    ev.add_argument("folders", nargs="+", help="run folders, or sweep folders (every run under them)")
    ev.add_argument("--episodes", type=int, default=100, help="test episodes per run (default: 100)")
    fig = sub.add_parser("figure", help="draw a figure of the paper from the runs stored in data/")
    fig.add_argument("name", help="which figure: " + ", ".join(FIGURES))
    fig.add_argument("--task", default=None, help="the task, for figures drawn per task")
    fig.add_argument("--data", default=str(DATA), help="folder of stored runs (default: the repository's data/)")
    fig.add_argument("--out", default=None, help="PNG path (default: figures/NAME[-TASK].png)")
    rpr = sub.add_parser("reproduce", help="re-run the runs behind a figure, then draw it and compare its key "
                         "numbers with the stored ones (esm_lite.reproduce); --plan gives the cost first")
    rpr.add_argument("name", nargs="?", help="a figure (python -m esm_lite reproduce --list names them) or tabular")
    rpr.add_argument("--list", action="store_true", help="every name, what it re-runs, its quick and full cost")
    rpr.add_argument("--rates", action="store_true", help="what 1,000 env steps took per task and critic, as the "
                     "stored runs measured it (the throughput the costs are estimated from)")
    rpr.add_argument("--scale", choices=("full", "quick"), default="full",
                     help="full: the stored runs' settings, seeds and budgets; quick: a cut that shows the main "
                     "effect in at most 30 minutes on 2 cores (default: full)")
    rpr.add_argument("--plan", action="store_true", help="print the runs and their estimated cost; start nothing")
    rpr.add_argument("--out", default=None, help="folder of the runs and the figure (default: runs/reproduce/NAME-SCALE)")
    rpr.add_argument("--data", default=str(DATA), help="folder of the stored runs (default: the repository's data/)")
    rpr.add_argument("--seeds", type=int, nargs="+", default=[], help="more seeds, beside the scale's")
    rpr.add_argument("--workers", type=int, default=None, help="parallel runs (default: the number of cores)")
    rpr.add_argument("--backend", choices=("local", "ray"), default="local", help="local process pool or Ray tasks")
    rpr.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    nbs = sub.add_parser("notebooks", help="build the student or the executed edition of the notebooks, "
                         "or check that both are in step with notebooks/NN_*.ipynb")
    nbs.add_argument("action", choices=("student", "executed", "check"),
                     help="student: exercises as stubs (notebooks/student/); executed: run at teaching scale "
                     "with outputs (notebooks/executed/, minutes); check: both editions in step with their sources")
    nbs.add_argument("--only", nargs="+", default=None, help="only the notebooks whose names start so, e.g. 01 03")
    site = sub.add_parser("site", help="the reading site: README, results pages and executed notebooks as static "
                          "HTML, every internal link checked")
    site.add_argument("--out", default="site", help="site folder, emptied first (default: site/); open OUT/index.html")
    return parser


def site_command(args) -> int:
    from . import site

    try:
        pages = site.build(args.out)
    except ValueError as error:
        print(error, file=sys.stderr)
        return 1
    print(f"wrote {len(pages)} pages and files into {args.out}/; open {args.out}/index.html")
    return 0


def reproduce_command(args) -> int:
    from . import reproduce
    from .sweep import need_avx512

    try:
        if args.list:
            print(reproduce.list_text(args.data, args.workers))
            return 0
        if args.rates:
            print(reproduce.rates_text(args.data))
            return 0
        if not args.name:
            raise ValueError("give a name, or --list; choose one of: " + ", ".join(reproduce.names()))
        if args.plan:
            print(reproduce.plan_text(args.name, args.scale, args.out, args.data, args.seeds, args.workers))
            return 0
        planned = [] if args.name == "tabular" else reproduce.jobs(reproduce.get(args.name), args.scale, args.out,
                                                                     args.data, args.seeds)
        if args.backend == "local" and need_avx512(planned):
            blas.restart_with_avx512()  # before the plan is printed: the restarted command prints it
        print(reproduce.plan_text(args.name, args.scale, args.out, args.data, args.seeds, args.workers,
                                  ending="starting what is left"), flush=True)
        print(reproduce.reproduce(args.name, args.scale, args.out, args.data, args.seeds, args.workers, args.backend,
                                  progress_bar=not args.no_progress))
    except (FileNotFoundError, ValueError, RuntimeError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: every run keeps its last finished epoch; the same command continues them", file=sys.stderr)
        return 130
    return 0


def notebooks_command(args) -> int:
    from . import editions

    if args.action == "check":
        problems = editions.out_of_step()
        for p in problems:
            print(f"out of step: {p}", file=sys.stderr)
        if problems:
            print("rebuild: python -m esm_lite notebooks student; python -m esm_lite notebooks executed", file=sys.stderr)
            return 1
        print("both editions are in step with notebooks/NN_*.ipynb")
        return 0
    editions.build(args.action, only=args.only)
    return 0


def draw_figure(args) -> int:
    if args.name not in FIGURES:
        print(f"error: {unknown_name('figure', args.name, FIGURES)}", file=sys.stderr)
        return 2
    kwargs = {"data": args.data}
    if args.task:
        per_tasks = args.name.startswith("fig3")  # Fig. 3 draws a panel per task of a tuple
        kwargs["tasks" if per_tasks else "task"] = (args.task,) if per_tasks else args.task
    try:
        figure = FIGURES[args.name](**kwargs)
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    out = args.out or f"figures/{args.name}{'-' + args.task if args.task else ''}.png"
    print(f"figure written to {save(figure, out)}")
    return 0


def sweep_command(args) -> int:
    from .sweep import need_avx512, parse_grid, plan, run_sweep

    settings = {f.name: getattr(args, f.name) for f in config_fields() if f.name != "seed"}
    try:
        jobs = plan(settings, parse_grid(args.grid), args.seeds, args.out)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.backend == "local" and need_avx512(jobs):
        try:  # before any worker starts: they inherit the kernels (esm_lite.blas)
            blas.restart_with_avx512()
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
    if args.dry_run:
        for job in jobs:
            print(f"{job.action:6s} {job.out}")
        return 0
    try:
        failed = run_sweep(jobs, args.backend, args.workers, args.address, progress_bar=not args.no_progress)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted: every run keeps its last finished epoch; the same command continues them",
              file=sys.stderr)
        return 130
    for job, error in failed:
        print(f"error: {job.out}: {error}", file=sys.stderr)
    past = sum(job.past_budget for job in jobs)  # skipped, not finished: they hold more than this --steps
    print(f"{len(jobs) - len(failed) - past} of {len(jobs)} runs finished in {args.out}"
          + (f" ({past} left interrupted past this --steps)" if past else "")
          + f"; summary: python -m esm_lite report {args.out}")
    return 1 if failed else 0


def report_command(args) -> int:
    from .stats import interval_report
    from .sweep import report

    if not args.interval and len(args.folder) > 1:
        print("error: give one folder (several only with --interval)", file=sys.stderr)
        return 2
    if args.analysis:
        from .analyses import analyse

        try:
            print(analyse(args.analysis, args.folder[0], args.methods,
                          **({"window": args.window, "until": args.until} if args.analysis == "moved" else {})))
        except (FileNotFoundError, ValueError) as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        return 0
    try:
        print(interval_report(args.folder, until=args.until, pool=args.pool, wall=args.wall,
                              final=args.final, fisher=args.fisher) if args.interval
              else report(args.folder[0], until=args.until))
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if not args.interval:
        print(f"one row per run: {args.folder[0]}/summary.csv")
    return 0


def evaluate_command(args) -> int:
    import json
    import os
    import time
    from pathlib import Path

    from .runs import Run, git_commit, invocation, machine_info
    from .successor import load_run_counters
    from .sweep import find_runs
    from .tasks import get_task
    from .train import FINAL_STREAM, final_test

    try:
        found = [r for f in args.folders for r in ([Path(f)] if (Path(f) / "config.json").exists() else find_runs(f))]
        runs = list(dict.fromkeys(p.resolve() for p in found))  # each run once
        if args.episodes < 1:
            raise ValueError(f"--episodes {args.episodes}: give at least 1")
        kernels = {json.loads((r / "config.json").read_text()).get("settings", {}).get("blas", "default")
                   for r in runs}
        if "avx512" in kernels:  # a run trained with MKL's AVX-512 kernels is tested with them (esm_lite.blas)
            blas.restart_with_avx512()
    except (FileNotFoundError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    failed = 0
    for run_dir in runs:
        start = time.perf_counter()
        try:  # one run that cannot be tested (no checkpoint: they are not committed) leaves the others to test
            config, agent, _, counters = load_run_counters(run_dir)
            blas.require(config.blas)
            success = final_test(get_task(config.task), agent, config.seed, args.episodes)
        except Exception as err:  # noqa: BLE001 (reported, counted, and the next run tested)
            print(f"error: {run_dir}: {err}", file=sys.stderr)
            failed += 1
            continue
        run = Run(run_dir)
        # the checkpoint's env steps: a run still training may have written a later epoch meanwhile
        record = {"env_steps": int(counters["env_steps"]), "episodes": len(success), "success": float(success.mean()),
                  "per_episode": success.astype(int).tolist(), "reset_stream": FINAL_STREAM,
                  "command": invocation(), "commit": git_commit(), "machine": machine_info(),
                  "wall_s": round(time.perf_counter() - start, 1)}
        run.write_final_test(record)
        print(f"{os.path.relpath(run_dir)}: test success {record['success']:.2f} from {len(success)} fresh resets at "
              f"{record['env_steps']:,} env steps ({record['wall_s']} s) -> {run.final_test_path}")
    return 1 if failed else 0


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.command == "evaluate":
        return evaluate_command(args)
    if args.command == "figure":
        return draw_figure(args)
    if args.command == "sweep":
        return sweep_command(args)
    if args.command == "report":
        return report_command(args)
    if args.command == "reproduce":
        return reproduce_command(args)
    if args.command == "site":
        return site_command(args)
    if args.command == "notebooks":
        return notebooks_command(args)
    if args.command == "train":
        settings = {f.name: getattr(args, f.name) for f in config_fields()}
        task = settings.pop("task") or TrainConfig.task
        try:
            config = TrainConfig.for_task(task, **settings)
            if config.blas == "avx512":
                blas.restart_with_avx512()  # MKL's AVX-512 kernels need the process started with them
            out = args.out or f"runs/{config.task}/{config.critic}-{config.goals}/seed{config.seed}"
            changed = {k: v for k, v in config.to_dict().items() if v != getattr(TrainConfig, k) and k != "task"}
            print(f"{config.task}: settings other than the --help defaults: "
                  + ", ".join(f"{k}={v}" for k, v in changed.items()))
            run = train(config, out, resume=args.resume, progress_bar=not args.no_progress)
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        rows = run.progress_path.read_text().strip().splitlines()
        done = run.steps_done()
        print(f"finished: {len(rows) - 1} epochs, {done:,} env steps"
              + (f" (--steps {config.steps:,}: the last epoch ran to its end)" if done > config.steps else "")
              + f"; last row: {rows[-1]}")
        print(f"results in {run.dir}/ (config.json, progress.csv, rollouts.csv, checkpoint.pt)")
    return 0
