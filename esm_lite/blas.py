"""Which matrix-product kernels torch's BLAS runs: the ``blas`` setting (docs/results/speed.md).

torch's CPU build does its float32 matrix products (every ``nn.Linear``) with Intel's MKL. MKL picks
its kernels by the CPU it detects, and on the development machine, an AMD EPYC with AVX-512, its CPU
query answers 0 and it takes a path that multiplied two 256x256 matrices in 393-399 us on one thread
(about 85 GFLOPS), against 179-218 us with its AVX-512 kernels (``python benchmarks/speed.py matmul
[--blas avx512]``). ``--blas avx512`` gets those: a one-line C library, ``int mkl_serv_cpu_detect(void)
{ return 7; }``, built here with the system C compiler and loaded before MKL with ``LD_PRELOAD``,
answers MKL's CPU query with 7, the code of its AVX-512 path in the MKL of the pinned torch 2.13.0
(found by trying the codes; another MKL may number its paths otherwise). The library has to be there
when the process starts, so the commands restart themselves with it (``restart_with_avx512``).

The products stay float32, but the kernels add in another order, so the numbers differ from their
last bits on, and a seed's curve is another sample, not the stored one (the same one each time it is
run with the setting). ``default`` keeps every stored run's rows.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

CHOICES = ("default", "avx512")
LIBRARY = "esm_lite_mkl_cpu7.so"
SOURCE = "int mkl_serv_cpu_detect(void) { return 7; }\n"  # 7: MKL's AVX-512 path (0 on the AMD EPYC here)
RESTARTED = "ESM_LITE_BLAS_RESTARTED"  # set in the restarted process, so it never restarts twice


def library_path() -> Path:
    """Where the preloaded library is built (``ESM_LITE_CACHE`` or ~/.cache/esm_lite)."""
    return Path(os.environ.get("ESM_LITE_CACHE") or Path.home() / ".cache" / "esm_lite") / LIBRARY


def forced() -> bool:
    """Whether the library is loaded in this process (it was preloaded: MKL takes its AVX-512 kernels)."""
    try:
        with open("/proc/self/maps") as maps:
            return any(line.rstrip().endswith("/" + LIBRARY) for line in maps)
    except OSError:  # no /proc (not Linux): nothing preloaded
        return False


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
    if any(c in str(library_path()) for c in " :"):
        return f"LD_PRELOAD cannot hold the path {library_path()} (a space or colon): set ESM_LITE_CACHE to another folder"
    if not library_path().exists() and not (shutil.which("cc") or shutil.which("gcc")):
        return "building the preloaded library needs a C compiler (cc or gcc; Debian: apt install gcc)"
    return None


def build_library() -> Path:
    """The preloaded library, compiled once (about a second); atomic, as a sweep's commands may build it at once."""
    path = library_path()
    if not path.exists():
        path.parent.mkdir(parents=True, exist_ok=True)
        src, tmp = path.with_suffix(f".{os.getpid()}.c"), path.with_suffix(f".{os.getpid()}.so")
        src.write_text(SOURCE)
        try:
            subprocess.run([shutil.which("cc") or shutil.which("gcc"), "-shared", "-fPIC", "-o", str(tmp), str(src)],
                           check=True)
            os.replace(tmp, path)
        finally:
            src.unlink(missing_ok=True)
    return path


def restart_with_avx512() -> None:
    """Restart this command (the same ``sys.orig_argv``) with the library preloaded, unless it is
    already; a ValueError where it cannot be (not Linux, no MKL, no AVX-512, no compiler)."""
    if forced():
        return
    problem = unavailable()
    if problem:
        raise ValueError(f"--blas avx512: {problem}")
    if os.environ.get(RESTARTED):
        raise ValueError(f"--blas avx512: restarted with LD_PRELOAD={os.environ.get('LD_PRELOAD')}, but the library "
                         f"is not loaded: delete {library_path()} (it is rebuilt), or use --blas default")
    lib = str(build_library())
    preload = " ".join(p for p in (lib, os.environ.get("LD_PRELOAD", "")) if p)
    sys.stdout.flush()
    sys.stderr.flush()
    env = dict(os.environ, LD_PRELOAD=preload, **{RESTARTED: "1"})
    os.execve(sys.executable, [sys.executable, *sys.orig_argv[1:]], env)


def require(setting: str) -> None:
    """Refuse to train or test with ``blas`` ``setting`` in a process whose kernels are the other ones."""
    if setting not in CHOICES:
        raise ValueError(f"--blas must be one of {', '.join(CHOICES)}, got {setting!r}")
    if setting == "avx512" and not forced():
        raise ValueError("a --blas avx512 run needs MKL's AVX-512 kernels from the start of the process: `python -m "
                         "esm_lite train`, `evaluate`, `reproduce` and `sweep` (with --backend local) restart themselves "
                         "with them; in a notebook, a script or a Ray worker, start Python with "
                         f"LD_PRELOAD={library_path()} (esm_lite.blas.build_library() builds it)")
    if setting == "default" and forced():
        raise ValueError(f"this process runs MKL's AVX-512 kernels ({LIBRARY} is preloaded), which change a --blas "
                         "default run's numbers: run the --blas default runs in a command of their own, without that "
                         "LD_PRELOAD")
