"""Where a training run's time goes, and training speed before and after a change; prints figures (not a test).

    python benchmarks/speed.py profile push            # one run under timers: seconds per part of the loop
    python benchmarks/speed.py bound                   # bare env steps/s and one update's cost, per run
    python benchmarks/speed.py compare --before REV    # REV's tree against this one: env steps/s, ratio, rows equal?
    python benchmarks/speed.py compare --before HEAD --after-args="--precision bf16"   # a setting against the default
    python benchmarks/speed.py bound --precision bf16  # one update's cost with a numbers-changing setting
    python benchmarks/speed.py compare --before HEAD --after-args="--blas avx512"   # MKL's AVX-512 kernels
    python benchmarks/speed.py bound --blas avx512     # one update's cost with them
    python benchmarks/speed.py matmul [--blas avx512]  # one thread's 256x256 product: us, GFLOPS
    python benchmarks/speed.py bound --compile         # with each network through torch.compile
    python benchmarks/speed.py compare --before HEAD --after-args="--torch-threads 2"   # both cores for one run
    python benchmarks/speed.py reductions              # which reductions change bits between 1 and 2 threads
    python benchmarks/speed.py twin                    # the maze update with one critic against two (twin Q)

The three runs (``RUNS``): fetch-push with its default (successor) critic, fetch-push with the UVFA critic,
and point-smaze with ESM on the successor critic (Fig. 2's ESM), each a short ``python -m esm_lite train``.

``profile`` wraps the loop's functions in timers that count each second once (a part's own time, less the
parts it calls), so the parts add up to the run's wall-clock; what no timer covers is "the rest of the loop".
``compare`` checks out REV in a git worktree, runs the same command there and here, one after the other
(``--repeat`` times each, alternating), and reports the median env steps per second of each and their ratio,
and whether progress.csv and rollouts.csv are equal row for row (wall_s aside). Run it on an idle machine.
"""
from __future__ import annotations

import argparse
import csv
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

RUNS = {  # name: (train arguments, env steps)
    "push": (["--task", "fetch-push"], 3000),
    "push-uvfa": (["--task", "fetch-push", "--critic", "uvfa"], 3000),
    "smaze-esm": (["--task", "point-smaze", "--critic", "successor", "--goals", "esm"], 6000),
}


class Timers:
    """Exclusive timers: a wrapped call's time, less that of the wrapped calls inside it."""

    def __init__(self):
        self.total, self.calls, self.stack = defaultdict(float), defaultdict(int), []

    def wrap(self, owner, name: str, part: str, inside: dict | None = None) -> None:
        """Time ``owner.name`` as ``part``; ``inside`` {outer part: part}: the part it counts as
        when called within that outer part (e.g. env steps within the evaluation)."""
        inner = getattr(owner, name)

        def timed(*args, **kwargs):
            outer = [p for p, _ in self.stack]
            this = next((v for k, v in (inside or {}).items() if k in outer), part)
            start = time.perf_counter()
            self.stack.append([this, 0.0])
            try:
                return inner(*args, **kwargs)
            finally:
                this, nested = self.stack.pop()
                spent = time.perf_counter() - start
                self.total[this] += spent - nested
                self.calls[this] += 1
                if self.stack:
                    self.stack[-1][1] += spent

        setattr(owner, name, timed)


def profile(name: str, steps: int | None = None) -> None:
    """Train run ``name`` for ``steps`` env steps under ``Timers``; print the parts."""
    import torch

    from esm_lite import agent as agent_mod, goals, runs, train as train_mod
    from esm_lite.buffer import EpisodeBuffer
    from esm_lite.cli import main as cli_main

    args, default_steps = RUNS[name]
    steps = steps or default_steps
    t = Timers()
    ev = {"evaluation episodes": "evaluation episodes"}
    t.wrap(train_mod, "evaluate", "evaluation episodes")
    t.wrap(train_mod.EnvPool, "step_wait", "env steps", ev)
    t.wrap(train_mod.EnvPool, "reset", "env steps", ev)
    t.wrap(agent_mod.DDPG, "act", "actor forward passes in rollouts", ev)
    t.wrap(EpisodeBuffer, "sample", "buffer sampling and relabelling")
    t.wrap(EpisodeBuffer, "store_episode", "storing episodes, normaliser updates")
    t.wrap(agent_mod.Normalizer, "update", "storing episodes, normaliser updates")
    t.wrap(agent_mod.DDPG, "td_target", "target computation")
    t.wrap(agent_mod.DDPG, "critic_loss", "critic forward passes")
    t.wrap(agent_mod.DDPG, "actor_loss", "actor step forward passes (actor and critic)")
    t.wrap(torch.autograd, "grad", "backward passes")
    t.wrap(torch.Tensor, "backward", "backward passes")
    t.wrap(torch.nn.utils, "clip_grad_norm_", "gradient clipping")
    t.wrap(torch.optim.Adam, "step", "optimiser steps")
    t.wrap(agent_mod.DDPG, "update_targets", "target updates")
    t.wrap(agent_mod.DDPG, "update", "update: the rest (zero_grad, tensors, Python)")
    t.wrap(train_mod, "psi_spread", "the psi spread measurement")
    for obj in vars(goals).values():
        if isinstance(obj, type) and "behavior_goals" in vars(obj):
            t.wrap(obj, "behavior_goals", "goal selection")
    for method in ("save_checkpoint", "write_progress", "append_rollouts", "write_config"):
        t.wrap(runs.Run, method, "writing rows and checkpoints")
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        cli_main(["train", *args, "--steps", str(steps), "--out", out, "--no-progress"])
        wall = time.perf_counter() - start
    covered = sum(t.total.values())
    print(f"{name}: python -m esm_lite train {' '.join(args)} --steps {steps}: {wall:.1f} s wall, "
          f"{steps / wall:.0f} env steps/s")
    print("| part | s | % of wall | calls |\n|---|---|---|---|")
    for part, s in sorted(t.total.items(), key=lambda kv: -kv[1]):
        print(f"| {part} | {s:.2f} | {100 * s / wall:.1f} | {t.calls[part]:,} |")
    print(f"| the rest of the loop | {wall - covered:.2f} | {100 * (wall - covered) / wall:.1f} | |")


def bound(name: str, precision: str = "fp32", blas: str = "default", compiled: bool = False) -> None:
    """Bare env steps/s of the task (random actions), one update's cost at the run's defaults, and the
    run's lower bound per 1,000 env steps (env steps, evaluation steps and updates, nothing else).
    ``compiled``: each network's layers (every ``nn.Sequential``) through ``torch.compile`` first (not a
    training setting: a check of what compiled kernels would win; the first updates compile them)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import torch
    import foundation
    from foundation import env_step_rate, update_cost

    if compiled:
        make = foundation.__dict__.setdefault("eager_make_agent", foundation.make_agent)  # patched once

        def make_compiled(config, env):
            agent = make(config, env)
            for net in (agent.actor, agent.actor_target, *agent.critics, agent.critic_target,
                        *([agent.critic2_target] if config.twin_q else [])):
                for part in ("net", "psi_net", "phi_net"):
                    if hasattr(net, part):
                        setattr(net, part, torch.compile(getattr(net, part), dynamic=False))
            return agent

        foundation.make_agent = make_compiled
        torch._dynamo.config.recompile_limit = 64  # each network is called with and without a graph

    from esm_lite.config import TrainConfig
    from esm_lite.tasks import get_task

    args, _ = RUNS[name]
    kv = dict(zip(args[::2], args[1::2]))
    config = TrainConfig.for_task(kv["--task"], critic=kv.get("--critic"), goals=kv.get("--goals"), precision=precision,
                                 blas=blas)
    torch.set_num_threads(config.torch_threads)
    env = get_task(config.task).make_env()
    rate = env_step_rate(config.task)
    update = update_cost(config, env)
    T = env.spec.max_episode_steps
    if config.updates_per_step > 0:
        updates = config.updates_per_step * 1000
    else:
        updates = config.updates_per_cycle * 1000 / (config.episodes_per_cycle * T)
    if config.eval_every > 0:
        evals = config.n_test_episodes * T * 1000 / config.eval_every
    else:
        evals = config.n_test_episodes * T * 1000 / (config.cycles_per_epoch * config.episodes_per_cycle * T)
    per_1k = (1000 + evals) / rate + updates * update
    print(f"{name}: bare env {rate:,.0f} steps/s; one {config.critic} update ({precision}, blas {blas}{', compiled' if compiled else ''}) {1000 * update:.2f} ms "
          f"({config.layers}x{config.critic_hidden or config.hidden}, batch {config.batch_size}); per 1,000 env steps "
          f"{updates:.0f} updates and up to {evals:.0f} evaluation steps: bound {per_1k:.2f} s = "
          f"{1000 / per_1k:.0f} env steps/s")


def matmul(n: int = 256, repeat: int = 500) -> None:
    """One thread's float32 product of two n x n matrices: microseconds and GFLOPS (the kernels --blas picks)."""
    import torch

    from esm_lite import blas

    torch.set_num_threads(1)
    x, w = torch.randn(n, n), torch.randn(n, n)
    for _ in range(50):
        x @ w
    start = time.perf_counter()
    for _ in range(repeat):
        x @ w
    spent = (time.perf_counter() - start) / repeat
    print(f"{n}x{n} by {n}x{n} float32 product, one thread, MKL's {'AVX-512' if blas.forced() else 'own'} kernels: "
          f"{1e6 * spent:.0f} us, {2 * n ** 3 / spent / 1e9:.0f} GFLOPS")


def reductions(draws: int = 200) -> None:
    """Which reductions of a 256x256 float32 tensor (a 3x256 network's hidden weight) change their last bits
    between one and two torch threads: why ``--torch-threads 2`` gives equal rows on the runs of ``RUNS``
    (measured there, not guaranteed for every setting)."""
    import torch

    ops = {"x.sum()": torch.sum, "linalg.vector_norm(x)": torch.linalg.vector_norm,
           "_foreach_norm([x]) (clip_grad_norm_)": lambda x: torch._foreach_norm([x])[0],
           "x.sum(0) (a bias gradient)": lambda x: x.sum(0), "x @ x (MKL)": lambda x: x @ x}
    differ = dict.fromkeys(ops, 0)
    for seed in range(draws):
        x = torch.randn(256, 256, generator=torch.Generator().manual_seed(seed))
        for name, op in ops.items():
            torch.set_num_threads(1)
            one = op(x)
            torch.set_num_threads(2)
            differ[name] += not torch.equal(one, op(x))
    for name, n in differ.items():
        print(f"{name}: differs between 1 and 2 threads in {n} of {draws} random 256x256 tensors")


def twin(repeat: int = 5, n: int = 100) -> None:
    """One point-smaze ESM update (its defaults: twin Q) against the same update with one critic (``twin_q`` 0),
    ``repeat`` times each, alternating, ``n`` updates per measurement, 1 thread. Two critics batched into one
    network would still do at least one critic's work, so the one-critic update bounds what batching could save
    (the rows of twin Q stay those of two critics only if the batched kernels give the same bits)."""
    sys.path.insert(0, str(ROOT / "benchmarks"))
    import torch
    from foundation import update_cost

    from esm_lite.config import TrainConfig
    from esm_lite.tasks import get_task

    torch.set_num_threads(1)
    env = get_task("point-smaze").make_env()
    configs = {k: TrainConfig.for_task("point-smaze", critic="successor", goals="esm", twin_q=k) for k in (1, 0)}
    costs = {k: [] for k in configs}
    for _ in range(repeat):
        for k, config in configs.items():
            costs[k].append(1000 * update_cost(config, env, n))
    for k, ms in costs.items():
        print(f"point-smaze ESM, twin_q {k}: one update {statistics.median(ms):.2f} ms (median of {repeat} x {n} "
              f"updates; each {', '.join(f'{x:.2f}' for x in ms)})")
    print(f"two critics / one: {statistics.median(costs[1]) / statistics.median(costs[0]):.2f}")


def _run(tree: Path, args: list, steps: int, out: Path) -> float:
    """Train in ``tree``'s code into ``out``; return env steps per second of its training (progress.csv wall_s)."""
    env = dict(os.environ, PYTHONPATH=str(tree), OMP_NUM_THREADS="1")
    subprocess.run([sys.executable, "-m", "esm_lite", "train", *args, "--steps", str(steps), "--out", str(out),
                    "--no-progress"], cwd=tree, env=env, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    with open(out / "progress.csv") as f:
        rows = list(csv.DictReader(f))
    return float(rows[-1]["env_steps"]) / float(rows[-1]["wall_s"])


def _rows(path: Path) -> list:
    with open(path) as f:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in csv.DictReader(f)]


def compare(before: str, names: list, repeat: int, after_args: list = ()) -> None:
    """``before``'s tree against this one, the same command (plus ``after_args`` for this tree's runs:
    a setting measured against the default), one run at a time."""
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), before], check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            head = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"], capture_output=True,
                                  text=True).stdout.strip()
            dirty = subprocess.run(["git", "-C", str(ROOT), "status", "--porcelain", "esm_lite"], capture_output=True,
                                   text=True).stdout.strip()
            print(f"before: {before}; after: this tree ({head}{' + uncommitted changes' if dirty else ''})"
                  + (f" with {' '.join(after_args)}" if after_args else "") + "; "
                  f"{repeat} run(s) of each, alternating; {os.cpu_count()} CPUs")
            print("| run | env steps | before: env steps/s | after: env steps/s | ratio | progress.csv, rollouts.csv equal "
                  "| each run, before / after |")
            print("|---|---|---|---|---|---|---|")
            for name in names:
                args, steps = RUNS[name]
                rates = {"before": [], "after": []}
                for i in range(repeat):
                    for label, tree, extra in (("before", base, []), ("after", ROOT, list(after_args))):
                        rates[label].append(_run(tree, args + extra, steps, Path(tmp) / f"{name}-{label}-{i}"))
                equal = all(_rows(Path(tmp) / f"{name}-before-{i}" / f) == _rows(Path(tmp) / f"{name}-after-{i}" / f)
                            for i in range(repeat) for f in ("progress.csv", "rollouts.csv"))
                b, a = statistics.median(rates["before"]), statistics.median(rates["after"])
                print(f"| {name} | {steps:,} | {b:.1f} | {a:.1f} | {a / b:.2f} | {'yes' if equal else 'NO'} | "
                      f"{', '.join(f'{r:.1f}' for r in rates['before'])} / {', '.join(f'{r:.1f}' for r in rates['after'])} |",
                      flush=True)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=False)


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("profile", help="seconds per part of the training loop")
    p.add_argument("runs", nargs="*", help=f"of {list(RUNS)} (default: all)")
    p.add_argument("--steps", type=int, default=None, help="env steps (default: the run's own)")
    b = sub.add_parser("bound", help="bare env steps/s and one update's cost")
    b.add_argument("runs", nargs="*", help=f"of {list(RUNS)} (default: all)")
    b.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="the update's arithmetic (--precision)")
    b.add_argument("--compile", action="store_true", help="each network through torch.compile (a check, not a setting)")
    b.add_argument("--blas", choices=("default", "avx512"), default="default",
                   help="MKL's matrix-product kernels (--blas; avx512 restarts this command with them)")
    m = sub.add_parser("matmul", help="one thread's 256x256 product: us and GFLOPS")
    m.add_argument("--blas", choices=("default", "avx512"), default="default", help="MKL's kernels (--blas)")
    sub.add_parser("reductions", help="which reductions change their bits between 1 and 2 threads")
    sub.add_parser("twin", help="the maze ESM update with one critic against two (twin Q)")
    c = sub.add_parser("compare", help="the commit before a change against this tree")
    c.add_argument("--before", required=True, help="a git revision (commit, tag, branch)")
    c.add_argument("runs", nargs="*", help=f"of {list(RUNS)} (default: all)")
    c.add_argument("--repeat", type=int, default=1, help="runs of each tree per run name (the median is reported)")
    c.add_argument("--after-args", default="", help="train arguments added to this tree's runs only, e.g. "
                   "--after-args=\"--precision bf16\" (rows then differ by design)")
    a = parser.parse_args(argv)
    if a.command == "matmul":
        from esm_lite import blas
        if a.blas == "avx512":
            blas.restart_with_avx512()
        return matmul()
    if a.command == "reductions":
        return reductions()
    if a.command == "twin":
        return twin()
    a.runs = a.runs or list(RUNS)
    unknown = [r for r in a.runs if r not in RUNS]
    if unknown:
        parser.error(f"unknown run(s) {unknown}: choose from {list(RUNS)}")
    if a.command == "profile":
        for name in a.runs:
            profile(name, a.steps)
    elif a.command == "bound":
        from esm_lite import blas
        if a.blas == "avx512":
            blas.restart_with_avx512()
        blas.require(a.blas)
        for name in a.runs:
            bound(name, a.precision, a.blas, a.compile)
    else:
        compare(a.before, a.runs, a.repeat, a.after_args.split())


if __name__ == "__main__":
    main()
