"""The ``blas`` setting: MKL's AVX-512 kernels forced by a preloaded library (esm_lite.blas)."""
import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from esm_lite import blas
from esm_lite.config import TrainConfig

ROOT = Path(__file__).resolve().parents[1]


def test_default_runs_here_and_avx512_needs_a_restart():
    assert not blas.forced()  # pytest was not started with the library
    blas.require("default")
    with pytest.raises(ValueError, match="LD_PRELOAD"):
        blas.require("avx512")
    with pytest.raises(ValueError, match="default, avx512"):
        blas.require("avx2")


def test_unknown_value_is_refused_by_the_config():
    with pytest.raises(ValueError, match="--blas must be one of default, avx512"):
        TrainConfig.for_task("point-umaze", blas="fast")


def test_no_mkl_names_the_fix(monkeypatch):
    monkeypatch.setattr(torch.__config__, "show", lambda: "BLAS_INFO=open")
    assert "not MKL" in blas.unavailable()
    with pytest.raises(ValueError, match="use --blas default"):
        blas.restart_with_avx512()


def test_no_avx512_names_the_fix(monkeypatch):
    monkeypatch.setattr(torch.backends.cpu, "get_cpu_capability", lambda: "AVX2")
    if "BLAS_INFO=mkl" in torch.__config__.show():
        assert "no AVX-512" in blas.unavailable()


def _train(out: Path, *extra: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", blas.RESTARTED)}
    env["ESM_LITE_CACHE"] = str(out.parent / "cache")
    return subprocess.run([sys.executable, "-m", "esm_lite", "train", "--task", "point-umaze", "--steps", "600",
                           "--out", str(out), "--no-progress", *extra], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)


def _rows(path: Path) -> list:
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


@pytest.mark.skipif(blas.unavailable() is not None, reason=f"--blas avx512 cannot run here: {blas.unavailable()}")
def test_train_restarts_with_the_kernels_and_the_same_seed_gives_the_same_rows(tmp_path):
    first, second = _train(tmp_path / "a", "--blas", "avx512"), _train(tmp_path / "b", "--blas", "avx512")
    assert first.returncode == 0, first.stderr
    assert second.returncode == 0, second.stderr
    assert (tmp_path / "cache" / blas.library_path().name).exists()  # built once, in ESM_LITE_CACHE
    config = json.loads((tmp_path / "a" / "config.json").read_text())
    assert config["settings"]["blas"] == "avx512"
    assert "--blas avx512" in config["sessions"][0]["command"]
    assert _rows(tmp_path / "a" / "progress.csv") == _rows(tmp_path / "b" / "progress.csv")
    assert (tmp_path / "a" / "rollouts.csv").read_text() == (tmp_path / "b" / "rollouts.csv").read_text()
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", blas.RESTARTED)}
    tested = subprocess.run([sys.executable, "-m", "esm_lite", "evaluate", str(tmp_path / "a"), "--episodes", "2"],
                            cwd=ROOT, env=dict(env, ESM_LITE_CACHE=str(tmp_path / "cache")), capture_output=True,
                            text=True, timeout=600)
    assert tested.returncode == 0, tested.stderr  # tested with the kernels it was trained with
    assert (tmp_path / "a" / "final_test.json").exists()


@pytest.mark.skipif(blas.unavailable() is not None, reason=f"--blas avx512 cannot run here: {blas.unavailable()}")
def test_a_process_with_the_kernels_refuses_a_default_run(tmp_path):
    os.environ["ESM_LITE_CACHE"] = str(tmp_path)
    try:
        lib = blas.build_library()
    finally:
        del os.environ["ESM_LITE_CACHE"]
    env = dict(os.environ, LD_PRELOAD=str(lib))
    code = "from esm_lite import blas; assert blas.forced(); blas.require('default')"
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode != 0
    assert "a command of their own" in done.stderr


@pytest.mark.skipif(blas.unavailable() is not None, reason=f"--blas avx512 cannot run here: {blas.unavailable()}")
def test_a_local_sweep_restarts_before_its_workers_start(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("LD_PRELOAD", blas.RESTARTED)}
    done = subprocess.run([sys.executable, "-m", "esm_lite", "sweep", "--task", "point-umaze", "--steps", "600",
                           "--blas", "avx512", "--seeds", "0", "--out", str(tmp_path / "sweep"), "--workers", "1",
                           "--no-progress"], cwd=ROOT, env=dict(env, ESM_LITE_CACHE=str(tmp_path / "cache")),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("sweep: 1 runs") == 1  # the plan is printed once, by the restarted command
    config = json.loads(next((tmp_path / "sweep").glob("*/seed0/config.json")).read_text())
    assert config["settings"]["blas"] == "avx512" and config["status"] == "finished"
