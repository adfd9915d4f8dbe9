"""Runs on disk: the run folder, its progress rows, and the provenance it records.

A run lives in one folder: ``config.json`` (settings, seed, status, wall-clock, and one
session per invocation with the command, commit and machine), ``progress.csv`` (a row
per epoch, written as it ends), ``rollouts.csv`` (a row per training rollout, for
Fig. 4) and ``checkpoint.pt`` (everything needed to continue). Reading a run needs
neither torch nor an environment, so figures and reports are drawn from CSV files alone.
"""
from __future__ import annotations

import csv
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from dataclasses import fields
from pathlib import Path

from .config import TrainConfig

# settings a continued run may change: the budget, when evaluations happen, and where the
# networks live (the training is the same)
RESUMABLE_CHANGES = ("steps", "eval_every", "cycles_per_epoch", "device")
COLUMNS = ["epoch", "env_steps", "episodes", "updates", "test_success", "behavior_success",
           "critic_loss", "actor_loss", "wall_s"]
SUCCESSOR_COLUMNS = ["psi_F_p50", "psi_rank"]  # successor runs only: median F and effective rank of Psi
MAZE_COLUMNS = ["farthest_cell", "cells_visited"]  # mazes only: exploration so far (esm_lite.tasks.MazeCoverage)
# Fetch only: the share of the epoch's training rollouts whose achieved goal left delta_g of where
# it started (on the block tasks, rollouts that moved a block; on fetch-reach the gripper, nearly 1)
FETCH_COLUMNS = ["goal_moved"]


def invocation() -> str:
    """The command line that started this process, as one would type it again."""
    argv = list(sys.argv)
    if argv and Path(argv[0]).name == "__main__.py" and Path(argv[0]).parent.name == "esm_lite":
        argv = ["python", "-m", "esm_lite", *argv[1:]]
    elif argv and argv[0].endswith(".py"):
        argv = ["python", *argv]
    return " ".join(shlex.quote(a) for a in argv)


def machine_info() -> dict:
    return {"node": platform.node(), "platform": platform.platform(), "processor": platform.processor(),
            "cpus": os.cpu_count(), "python": platform.python_version(), "torch": _torch_version()}


def _torch_version() -> str:
    try:
        from importlib.metadata import version
        return version("torch")
    except Exception:  # noqa: BLE001 - provenance only
        return "unknown"


def git_commit() -> str:
    """HEAD of the repository this package lives in, with ``-dirty`` for uncommitted changes."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True,
                                text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


class Run:
    """One run folder: config.json, progress.csv, rollouts.csv, checkpoint.pt, and after
    ``python -m esm_lite evaluate`` final_test.json."""

    def __init__(self, out: str | os.PathLike):
        self.dir = Path(out)
        self.config_path = self.dir / "config.json"
        self.progress_path = self.dir / "progress.csv"
        self.checkpoint_path = self.dir / "checkpoint.pt"
        self.rollouts_path = self.dir / "rollouts.csv"
        self.final_test_path = self.dir / "final_test.json"

    def exists(self) -> bool:
        return self.config_path.exists()

    def record(self) -> dict:
        """The parsed config.json ({} if there is none)."""
        return json.loads(self.config_path.read_text()) if self.exists() else {}

    def rows(self) -> list[dict]:
        """The progress rows ([] if there are none)."""
        return read_progress(self.progress_path) if self.progress_path.exists() else []

    def steps_done(self) -> int:
        """Env steps of the last finished epoch (0 if none)."""
        rows = self.rows()
        return int(rows[-1]["env_steps"]) if rows else 0

    def is_finished(self, steps: int) -> bool:
        """True when the run ended normally with at least ``steps`` env steps."""
        return self.record().get("status") == "finished" and self.steps_done() >= steps

    def stored_settings(self) -> dict:
        """The settings in config.json, with every setting added since the run was made at its
        dataclass default (what the code did before the setting existed; not the task's default of now)."""
        stored = json.loads(self.config_path.read_text())["settings"]
        return {**{f.name: f.default for f in fields(TrainConfig)}, **stored}

    def stored_config(self) -> TrainConfig:
        """The run's TrainConfig, from ``stored_settings``."""
        return TrainConfig.for_task(**self.stored_settings())

    def check_can_start(self, config: TrainConfig, resume: bool) -> None:
        """Refuse, before any work, a run folder that would be overwritten or mixed."""
        if self.exists() and not resume:
            raise ValueError(f"run folder {self.dir} already holds a run: pass --resume to continue "
                             "it, or choose another --out")
        if resume and not self.exists():
            raise ValueError(f"--resume: no run in {self.dir} (no config.json); drop --resume to start one")
        if resume:
            stored = self.stored_settings()
            differ = [f"{k}: {stored[k]!r} -> {v!r}" for k, v in config.to_dict().items()
                      if k not in RESUMABLE_CHANGES and stored[k] != v]
            if differ:
                flags = " ".join(f"--{k.replace('_', '-')} {stored[k]}" for k, v in config.to_dict().items()
                                 if k not in RESUMABLE_CHANGES and stored[k] != v)
                raise ValueError(f"the run in {self.dir} was made with other settings ({'; '.join(differ)}); "
                                 "only --steps may change on resume (and the evaluation schedule: --eval-every, --cycles-per-epoch): "
                                 f"to continue it, give its settings ({flags}), or choose another --out")

    def resume_command(self, steps: int) -> str:
        """The ``train --resume`` command that continues this run alone to ``steps``, with every
        stored setting that differs from its task's default for its critic (a sweep's flags would rename its folder)."""
        stored = self.stored_settings()
        defaults = TrainConfig.for_task(stored["task"], critic=stored["critic"]).to_dict()
        flags = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in stored.items()
                         if k not in ("steps", "device", "critic") and k in defaults and v != defaults[k])
        return (f"python -m esm_lite train --resume --out {shlex.quote(str(self.dir))} --task {stored['task']} "
                f"--critic {stored['critic']} {flags} --steps {steps}")

    def check_can_continue(self, steps: int) -> None:
        """Refuse to continue to ``steps`` a run whose progress has no checkpoint.pt (checkpoints
        stay out of git, so a clone or another machine has only the curves): continuing would
        silently start it again and overwrite its stored rows."""
        done = self.steps_done()
        if 0 < done < steps and not self.checkpoint_path.exists():
            raise ValueError(f"the run in {self.dir} holds {done:,} env steps but no checkpoint.pt (checkpoints "
                             "are not committed), so it cannot be continued to "
                             f"{steps:,}: to run it again from the start (the same seed gives the same rows), "
                             f"move or delete that folder first (rm -r {self.dir})")

    def write_config(self, config: TrainConfig, wall_s: float, status: str, command: str | None = None) -> None:
        """config.json: settings and provenance; every invocation appends a session (its
        ``command``: by default the command line of this process)."""
        record = json.loads(self.config_path.read_text()) if self.exists() else {"sessions": []}
        session = {"command": command or invocation(), "commit": git_commit(), "machine": machine_info(),
                   "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        if status == "running":
            record["sessions"].append(session)
        record.update(settings=config.to_dict(), seed=config.seed, status=status, wall_s=round(wall_s, 2))
        self.dir.mkdir(parents=True, exist_ok=True)
        _atomic_write_text(self.config_path, json.dumps(record, indent=2))

    def final_test(self, env_steps: int | None = None) -> dict | None:
        """final_test.json if it tests the run at ``env_steps`` (default: as it is now, its last
        epoch), else None: a run continued after its final test needs testing again."""
        if not self.final_test_path.exists():
            return None
        record = json.loads(self.final_test_path.read_text())
        return record if record.get("env_steps") == (self.steps_done() if env_steps is None else env_steps) else None

    def write_final_test(self, record: dict) -> None:
        _atomic_write_text(self.final_test_path, json.dumps(record, indent=2))

    def write_progress(self, rows: list[dict]) -> None:
        tmp = self.progress_path.with_suffix(".csv.tmp")
        with open(tmp, "w", newline="") as fh:
            extra = [c for c in SUCCESSOR_COLUMNS + MAZE_COLUMNS + FETCH_COLUMNS if any(c in row for row in rows)]
            writer = csv.DictWriter(fh, fieldnames=COLUMNS + extra, restval="nan")
            writer.writeheader()
            writer.writerows(rows)
        os.replace(tmp, self.progress_path)

    def append_rollouts(self, rows: list[dict]) -> None:
        """Add rows to rollouts.csv (header first if new)."""
        new = not self.rollouts_path.exists()
        with open(self.rollouts_path, "a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            if new:
                writer.writeheader()
            writer.writerows(rows)

    def truncate_rollouts(self, n_episodes: int) -> None:
        """Keep the rows of the first ``n_episodes`` rollouts (those the checkpoint holds)."""
        if not self.rollouts_path.exists():
            return
        with open(self.rollouts_path, newline="") as fh:
            rows = [r for r in csv.DictReader(fh) if int(r["episode"]) < n_episodes]
        self.rollouts_path.unlink()
        if rows:
            self.append_rollouts(rows)

    def save_checkpoint(self, state: dict) -> None:
        import torch

        tmp = self.checkpoint_path.with_suffix(".pt.tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.checkpoint_path)

    def load_checkpoint(self) -> dict | None:
        if not self.checkpoint_path.exists():
            return None
        import torch

        return torch.load(self.checkpoint_path, weights_only=False, map_location="cpu")


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def read_rollouts(path: str | os.PathLike) -> list[dict]:
    """The rows of a rollouts.csv: episode, epoch, length, reached (ints), bg_*, dg_* (floats)."""
    ints = ("episode", "epoch", "length", "reached")
    with open(path, newline="") as fh:
        return [{k: int(v) if k in ints else float(v) for k, v in row.items()} for row in csv.DictReader(fh)]


def read_progress(path: str | os.PathLike) -> list[dict]:
    """The rows of a progress.csv as dicts of floats."""
    with open(path, newline="") as fh:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(fh)]
