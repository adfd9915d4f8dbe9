"""Running mean/std normalisation of observations and goals, with clipping."""
from __future__ import annotations

import numpy as np


class Normalizer:
    """Keeps running sums of x and x^2 (float64) and maps x to clip((x - mean) / std).

    ``clip_range`` bounds the normalised value; ``eps`` keeps std away from zero.
    """

    def __init__(self, size: int, clip_range: float = 5.0, eps: float = 1e-2):
        if size <= 0 or clip_range <= 0 or eps <= 0:
            raise ValueError("Normalizer needs size > 0, clip_range > 0 and eps > 0")
        self.size, self.clip_range, self.eps = size, clip_range, eps
        self.sum = np.zeros(size)
        self.sumsq = np.zeros(size)
        self.count = 0

    def update(self, x: np.ndarray) -> None:
        """Add a batch of shape (..., size) to the statistics."""
        x = np.asarray(x, dtype=np.float64).reshape(-1, self.size)
        self.sum += x.sum(axis=0)
        self.sumsq += (x**2).sum(axis=0)
        self.count += x.shape[0]

    @property
    def mean(self) -> np.ndarray:
        return self.sum / max(self.count, 1)

    @property
    def std(self) -> np.ndarray:
        var = self.sumsq / max(self.count, 1) - self.mean**2
        return np.sqrt(np.maximum(self.eps**2, var))

    def normalize(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        if x.shape[-1] != self.size:
            raise ValueError(f"expected last dimension {self.size}, got shape {x.shape}")
        return np.clip((x - self.mean) / self.std, -self.clip_range, self.clip_range).astype(np.float32)

    def state_dict(self) -> dict:
        return {"sum": self.sum.copy(), "sumsq": self.sumsq.copy(), "count": self.count}

    def load_state_dict(self, state: dict) -> None:
        self.sum, self.sumsq, self.count = state["sum"].copy(), state["sumsq"].copy(), int(state["count"])
