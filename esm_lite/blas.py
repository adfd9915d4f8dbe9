"""Which matrix-product kernels torch's BLAS runs: the ``blas`` setting (docs/results/speed.md).

torch's CPU build does its float32 matrix products (every ``nn.Linear``) with Intel's MKL. MKL picks
its kernels by the CPU it detects, and on the development machine, an AMD EPYC with AVX-512, it
answers its CPU query with 0 and takes a path that multiplied two 256x256 matrices in 413 us on one
thread (about 80 GFLOPS), against 185-203 us with its AVX-512 kernels (an AMD CPU is not an Intel one
to MKL's dispatch; on Intel CPUs with AVX-512 MKL is expected to pick those kernels by itself). ``--blas avx512``
makes MKL take its AVX-512 kernels: a one-line C library, ``int mkl_serv_cpu_detect(void) { return
7; }``, built here with the system C compiler and loaded before MKL with ``LD_PRELOAD``, answers
MKL's CPU query with the code of its AVX-512 path (7; found by trying the codes). The library has to
be there when the process starts, so the command restarts itself with it (``restart_with_avx512``).

The products stay float32, but the kernels add in another order, so the numbers differ in their last
bits and a run's curve is another sample, not the same one: ``default`` keeps every stored run's rows.
"""
from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
from pathlib import Path

CHOICES = ("default", "avx512")
AVX512_CODE = 7  # MKL's CPU code of its AVX-512 kernels (0 on the development machine's AMD EPYC)
SOURCE = f"int mkl_serv_cpu_detect(void) {{ return {AVX512_CODE}; }}\n"
RESTARTED = "ESM_LITE_BLAS_RESTARTED"  # set in the restarted process, so it never restarts twice


def library_path() -> Path:
    """Where the preloaded library is built (``ESM_LITE_CACHE`` or ~/.cache/esm_lite)."""
    root = Path(os.environ.get("ESM_LITE_CACHE") or Path.home() / ".cache" / "esm_lite")
    return root / f"mkl_cpu{AVX512_CODE}.so"


def forced() -> bool:
    """Whether this process answers MKL's CPU query with the AVX-512 code (the library is preloaded)."""
    try:
        detect = getattr(ctypes.CDLL(None), "mkl_serv_cpu_detect", None)  # only a preloaded one is global
    except (OSError, TypeError):  # no process-wide symbol table (Windows): nothing preloaded
        return False
    return detect is not None and detect() == AVX512_CODE


def unavailable() -> str | None:
    """Why ``--blas avx512`` cannot run here (None when it can)."""
    import torch

    if not sys.platform.startswith("linux"):
        return "it preloads a library with LD_PRELOAD, which needs Linux: use --blas default"
    if "BLAS_INFO=mkl" not in torch.__config__.show():
        return "torch's BLAS here is not MKL, so there is nothing to force: use --blas default"
    if torch.backends.cpu.get_cpu_capability() != "AVX512":
        return (f"this CPU has no AVX-512 (torch sees {torch.backends.cpu.get_cpu_capability()}): "
                "use --blas default")
    if not library_path().exists() and not (shutil.which("cc") or shutil.which("gcc")):
        return "building the preloaded library needs a C compiler (cc or gcc; Debian: apt install gcc)"
    return None


def build_library() -> Path:
    """The preloaded library, compiled once (about a second)."""
    path = library_path()
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        src = path.with_suffix(".c")
        src.write_text(SOURCE)
        compiler = shutil.which("cc") or shutil.which("gcc")
        tmp = path.with_suffix(f".{os.getpid()}.so")
        subprocess.run([compiler, "-shared", "-fPIC", "-o", str(tmp), str(src)], check=True)
        os.replace(tmp, path)  # atomic: a sweep's processes may build it at once
    return path


def restart_with_avx512() -> None:
    """Restart this command (the same ``sys.orig_argv``) with the library preloaded, unless it is
    already; a ValueError where it cannot be (no MKL, no AVX-512, no compiler)."""
    if forced():
        return
    problem = unavailable()
    if problem:
        raise ValueError(f"--blas avx512: {problem}")
    if os.environ.get(RESTARTED):
        raise RuntimeError(f"--blas avx512: restarted with LD_PRELOAD={os.environ.get('LD_PRELOAD')}, but MKL's "
                           "CPU query is still not answered by it: use --blas default")
    lib = str(build_library())
    preload = " ".join(p for p in (lib, os.environ.get("LD_PRELOAD", "")) if p)
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], dict(os.environ, LD_PRELOAD=preload, **{RESTARTED: "1"}))


def require(setting: str) -> None:
    """Refuse to train with ``blas`` ``setting`` in a process whose kernels are the other ones."""
    if setting not in CHOICES:
        raise ValueError(f"--blas must be one of {', '.join(CHOICES)}, got {setting!r}")
    if setting == "avx512" and not forced():
        raise ValueError("--blas avx512 needs MKL's AVX-512 kernels from the start of the process: `python -m esm_lite "
                         "train/sweep/reproduce` restart themselves with them; in a notebook or a script of your own, "
                         f"start Python with LD_PRELOAD={library_path()} (esm_lite.blas.build_library() builds it)")
    if setting == "default" and forced():
        raise ValueError("this process forces MKL's AVX-512 kernels (LD_PRELOAD holds "
                         f"{os.environ.get('LD_PRELOAD')}), which change a --blas default run's numbers: "
                         "pass --blas avx512, or start Python without that LD_PRELOAD")
