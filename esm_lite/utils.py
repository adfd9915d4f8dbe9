"""Seeding, the repository's one quick switch, and the error for an unknown name."""
from __future__ import annotations

import difflib
import os
import random

import numpy as np


def quick_mode() -> bool:
    """True when the environment variable ``ESM_QUICK=1`` asks for CI-sized runs.

    Every notebook reads it once in its parameters cell and shrinks steps, seeds
    and grid sizes; without it the notebooks run at teaching scale.
    """
    return os.environ.get("ESM_QUICK", "0").strip() not in ("", "0", "false", "False")


def set_seed(seed: int) -> np.random.Generator:
    """Seed ``random``, ``numpy`` and ``torch`` (if installed); return a numpy Generator."""
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    random.seed(int(seed))
    np.random.seed(int(seed) % 2**32)
    try:
        import torch
        torch.manual_seed(int(seed))
    except ImportError:
        pass
    return np.random.default_rng(int(seed))


def unknown_name(kind: str, name, known) -> str:
    """The message for an unknown ``name`` of ``kind``: the closest known names first, then every one."""
    known = [str(k) for k in known]
    close = difflib.get_close_matches(str(name), known, n=2, cutoff=0.6)
    hint = f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""
    return f"unknown {kind} {name!r}{hint}; choose one of: {', '.join(known)}"
