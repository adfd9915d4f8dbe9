"""Successor matching on arrays (Sec. IV-B, Alg. 2): the one copy used by every notebook.

All functions are pure numpy functions of arrays, so a torch caller passes
``tensor.detach().cpu().numpy()``.

- ``normalize_rows``     psi rows to unit L2 norm (zero rows stay zero)
- ``similarity_matrix``  F = Psi Psi^T of the normalised rows (cosine similarities)
- ``select_diverse``     the greedy diverse subset U of k of the n rows (Alg. 2 line 6)
- ``goal_scores``        Eq. (6) per candidate goal: sum_i psi_i^T phi(s'_i, g_j)
- ``select_goals``       the top k_g candidate goals (Alg. 2 line 8)
- ``effective_rank``     how many directions rows of psi use (1: all one way)
- ``spread``             percentiles of the off-diagonal F and the effective rank of Psi
"""
from __future__ import annotations

import numpy as np


def _as_matrix(x, name: str) -> np.ndarray:
    """``x`` as a 2-D float array, or a ValueError naming the expected shape."""
    x = np.asarray(x, dtype=float)
    if x.ndim != 2:
        raise ValueError(f"{name} must be a 2-D array of shape (n, d), got shape {x.shape}")
    return x


def _check_count(value, name: str, upper: int, upper_name: str) -> int:
    """``value`` as an int in [1, upper], or a ValueError naming the bound."""
    if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if not 1 <= value <= upper:
        raise ValueError(f"{name} must satisfy 1 <= {name} <= {upper_name} = {upper}, got {name} = {value}")
    return int(value)


def normalize_rows(psi) -> np.ndarray:
    """Each row psi_i / ||psi_i||_2, the normalisation before F in Sec. IV-B; zero rows stay zero."""
    psi = _as_matrix(psi, "psi")
    norms = np.linalg.norm(psi, axis=1, keepdims=True)
    return np.divide(psi, norms, out=np.zeros_like(psi), where=norms > 0)


def similarity_matrix(psi) -> np.ndarray:
    """F with F_ij = psi_i^T psi_j of the normalised rows (Sec. IV-B), shape (n, n)."""
    unit = normalize_rows(psi)
    return unit @ unit.T


def first_pick(F) -> int:
    """The default first row of U: the lowest mean similarity to the other rows (ties: lower index).

    The paper leaves the start of its greedy search open; this rule is
    deterministic and starts U at the most atypical transition.
    """
    F = _check_similarity(F)
    n = F.shape[0]
    if n == 1:
        return 0
    mean_to_others = (F.sum(axis=1) - np.diag(F)) / (n - 1)
    return int(np.argmin(mean_to_others))


def _check_similarity(F) -> np.ndarray:
    """F as a square float array, or a ValueError naming the expected shape."""
    F = np.asarray(F, dtype=float)
    if F.ndim != 2 or F.shape[0] != F.shape[1] or F.shape[0] == 0:
        raise ValueError(f"F must be a non-empty square (n, n) array, got shape {F.shape}; "
                         "build it with similarity_matrix(psi)")
    return F


def select_diverse(F, k: int, first: int | None = None) -> np.ndarray:
    """The k indices of U in selection order, greedy max-min on F (Alg. 2 line 6).

    Starting from ``first`` (default: ``first_pick(F)``), each step adds the row
    whose largest similarity to the rows already chosen is smallest (ties: lower
    index). With the distance 1 - F this is the farthest-point (k-center) greedy: our
    reading of the paper's "shortest paths search with Dijkstra", whose loop it shares
    but not its rule (Dijkstra and Prim add the nearest vertex; this adds the farthest).
    """
    F = _check_similarity(F)
    n = F.shape[0]
    k = _check_count(k, "k", n, "n (the number of rows of F)")
    if first is None:
        first = first_pick(F)
    elif not isinstance(first, (int, np.integer)) or not 0 <= first < n:
        raise ValueError(f"first must be a row index in [0, {n}), got {first!r}")
    chosen = [int(first)]
    closest = F[first].copy()
    closest[first] = np.inf
    for _ in range(k - 1):
        nxt = int(np.argmin(closest))
        chosen.append(nxt)
        closest = np.maximum(closest, F[nxt])
        closest[chosen] = np.inf
    return np.array(chosen, dtype=int)


def goal_scores(psi_U, phi_UG) -> np.ndarray:
    """Eq. (6) per candidate goal: score_j = sum_i psi_i^T phi(s'_i, g_j), shape (n_g,).

    ``psi_U`` has shape (k, d), the successor features of U; ``phi_UG`` has
    shape (k, n_g, d) and holds phi(s'_i, g_j).
    """
    psi_U = _as_matrix(psi_U, "psi_U")
    phi_UG = np.asarray(phi_UG, dtype=float)
    if phi_UG.ndim != 3 or phi_UG.shape[0] != psi_U.shape[0] or phi_UG.shape[2] != psi_U.shape[1]:
        raise ValueError(f"phi_UG must have shape (k, n_g, d) = ({psi_U.shape[0]}, n_g, {psi_U.shape[1]}) "
                         f"to match psi_U of shape {psi_U.shape}, got {phi_UG.shape}")
    return np.einsum("kd,kgd->g", psi_U, phi_UG)


def goal_scores_from_weights(psi_U, w_G) -> np.ndarray:
    """Eq. (6) when phi(s', g) = w_g does not depend on s': score_j = (sum_i psi_i)^T w_j, shape (n_g,).

    ``psi_U`` has shape (k, d) and ``w_G`` shape (n_g, d); the tabular case,
    where w_g is the one-hot goal feature, is of this form.
    """
    psi_U = _as_matrix(psi_U, "psi_U")
    w_G = _as_matrix(w_G, "w_G")
    if w_G.shape[1] != psi_U.shape[1]:
        raise ValueError(f"w_G must have shape (n_g, {psi_U.shape[1]}) to match psi_U, got {w_G.shape}")
    return w_G @ psi_U.sum(axis=0)


def select_goals(scores, k_g: int) -> np.ndarray:
    """Indices of the k_g highest Eq. (6) scores, best first (ties: lower index), Alg. 2 line 8.

    The sum in Eq. (6) separates over goals, so maximising it under |G| <= k_g
    is taking the top k_g.
    """
    scores = np.asarray(scores, dtype=float)
    if scores.ndim != 1 or scores.size == 0:
        raise ValueError(f"scores must be a non-empty 1-D array of shape (n_g,), got shape {scores.shape}")
    k_g = _check_count(k_g, "k_g", scores.size, "n_g (the number of scored goals)")
    return np.argsort(-scores, kind="stable")[:k_g]


def effective_rank(matrix) -> float:
    """exp(entropy) of the normalised singular values of ``matrix`` (Roy and Vetterli 2007):
    1 when every row points the same way, up to min(B, d) when the rows use every direction."""
    singular = np.linalg.svd(_as_matrix(matrix, "matrix"), compute_uv=False)
    p = singular / singular.sum()
    p = p[p > 0]
    return float(np.exp(-(p * np.log(p)).sum()))


def spread(psi) -> dict:
    """How much the rows of ``psi`` (n, d) vary, as Alg. 2 sees them: the 5th, 50th and 95th
    percentiles of the off-diagonal F_ij = cos(psi_i, psi_j), and the effective rank of the
    unit rows (near 1: psi points one way, and the diverse set U is close to arbitrary)."""
    unit = normalize_rows(_as_matrix(psi, "psi"))
    if len(unit) < 2:
        raise ValueError(f"spread needs at least 2 rows of psi, got {len(unit)}")
    F = unit @ unit.T
    q05, q50, q95 = np.percentile(F[~np.eye(len(unit), dtype=bool)], [5, 50, 95])
    return {"F_p05": float(q05), "F_p50": float(q50), "F_p95": float(q95), "effective_rank": effective_rank(unit)}
