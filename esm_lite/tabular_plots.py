"""Figures of notebook 01, one function per figure, each returning the matplotlib Figure."""
from __future__ import annotations

import matplotlib.patheffects as path_effects
import matplotlib.pyplot as plt
import numpy as np

from esm_lite.methods import style
from esm_lite.exploration import METHODS, VARIANTS, curve_summary
from esm_lite.tabular import GridWorld

METHOD_COLORS = {**{m: style(m)["color"] for m in METHODS}, "esm-first": "tab:brown"}
"""One colour per behaviour-goal selector: the registry's (esm_lite.methods), as in every figure."""
METHOD_MARKERS = dict(zip(METHODS + VARIANTS, "osD^v"))
"""A marker per selector, so that curves lying on top of each other stay visible."""
WALL = "#8c8c8c"
"""Walls are mid grey with hatching: distinct from the low end of every colour map used here."""
OUTLINE = [path_effects.withStroke(linewidth=2.5, foreground="black")]
"""White text with a black outline reads on any cell colour."""


def _draw_grid(ax, env: GridWorld, values, title: str, cmap: str = "viridis", colorbar: bool = True,
               label: str = ""):
    """A per-state vector on the map (walls grey and hatched), with the start and goal marked,
    and a colour bar (titled ``label``) unless ``colorbar`` is False."""
    colormap = plt.get_cmap(cmap).copy()
    colormap.set_bad(WALL)
    grid = env.to_grid(values)
    image = ax.imshow(np.ma.masked_invalid(grid), cmap=colormap)
    walls = np.argwhere(~np.isfinite(grid))
    for row, col in walls:
        ax.add_patch(plt.Rectangle((col - 0.5, row - 0.5), 1, 1, facecolor=WALL, edgecolor="0.3", hatch="///", lw=0))
    for state, letter in ((env.start, "S"), (env.goal, "G")):
        row, col = env.cells[state]
        ax.text(col, row, letter, ha="center", va="center", color="white", fontweight="bold", path_effects=OUTLINE,
                zorder=5)
    if colorbar:
        ax.figure.colorbar(image, ax=ax, fraction=0.046, pad=0.03, label=label)
    ax.set_title(title, fontsize=9)
    ax.set_xticks([])
    ax.set_yticks([])
    return image


def plot_td_error(n_updates, errors, gamma: float):
    """Max-abs error of the TD-learned M against the closed form, against the number of updates."""
    fig, ax = plt.subplots(figsize=(4.5, 3.2))
    ax.loglog(n_updates, errors, marker="o")
    ax.set_xlabel("TD(0) updates")
    ax.set_ylabel(r"$\max |M_{TD} - (I-\gamma P_\pi)^{-1}|$")
    ax.set_title(f"TD(0) estimate of the SR, constant step size, gamma = {gamma}", fontsize=9)
    fig.tight_layout()
    return fig


def plot_sr_rows(env: GridWorld, M, states, labels=None):
    """Rows M(s, .) drawn on the grid, one panel per state in ``states`` (at most two), on one
    shared colour scale; the start state s of each row is outlined in cyan."""
    states = list(states)
    if not 1 <= len(states) <= 2:
        raise ValueError(f"one or two rows, got {len(states)}")
    labels = labels or [f"M(s={s}, .), s outlined" for s in states]
    fig, axes = plt.subplots(1, len(states), figsize=(3.4 * len(states), 3.0), squeeze=False, layout="constrained")
    vmax = max(float(M[s].max()) for s in states)
    for ax, s, label in zip(axes[0], states, labels):
        image = _draw_grid(ax, env, M[s], label, cmap="magma", colorbar=False)
        image.set_clim(0.0, vmax)
        row, col = env.cells[s]
        ax.add_patch(plt.Rectangle((col - 0.5, row - 0.5), 1, 1, fill=False, edgecolor="cyan", lw=2.5, zorder=6))
    fig.colorbar(image, ax=list(axes[0]), fraction=0.046, pad=0.03, label="discounted visits (shared scale)")
    return fig


def plot_eigenvectors(env: GridWorld, eigvals, eigvecs, first: int = 1):
    """Eigenvectors of the SR on the grid (at most two, the columns of ``eigvecs``, numbered from
    ``first`` in order of eigenvalue), on one colour scale; their sign changes fall on bottlenecks."""
    n = eigvecs.shape[1]
    if not 1 <= n <= 2:
        raise ValueError(f"one or two eigenvectors, got {n}")
    fig, axes = plt.subplots(1, n, figsize=(3.4 * n, 3.0), squeeze=False, layout="constrained")
    limit = np.abs(eigvecs).max()
    for i, ax in enumerate(axes[0]):
        image = _draw_grid(ax, env, eigvecs[:, i], f"eigenvector {first + i} (eigenvalue {eigvals[i]:.1f})",
                           cmap="coolwarm", colorbar=False)
        image.set_clim(-limit, limit)
    fig.colorbar(image, ax=list(axes[0]), fraction=0.046, pad=0.03, label="entry (shared scale)")
    return fig


def plot_goal_values(env: GridWorld, value_maps, titles):
    """One or two value maps V = M r on the grid side by side (e.g. one per goal, same M), on one
    shared colour scale."""
    if not 1 <= len(value_maps) <= 2:
        raise ValueError(f"one or two value maps, got {len(value_maps)}")
    fig, axes = plt.subplots(1, len(value_maps), figsize=(3.4 * len(value_maps), 3.0), squeeze=False,
                             layout="constrained")
    vmin, vmax = min(float(np.min(V)) for V in value_maps), max(float(np.max(V)) for V in value_maps)
    for ax, V, title in zip(axes[0], value_maps, titles):
        image = _draw_grid(ax, env, V, title, colorbar=False)
        image.set_clim(vmin, vmax)
    fig.colorbar(image, ax=list(axes[0]), fraction=0.046, pad=0.03, label="value (shared scale)")
    return fig


def plot_similarity(F, U, order=None, groups=None, group_name: str = "room", outline_columns: bool = True):
    """F as a heatmap; the rows (and, with ``outline_columns``, the columns) of U outlined in red and
    ticked U1, U2, ... in selection order. ``order`` sorts the transitions (e.g. by room, then by position) so that the blocks
    show; ``groups`` (one integer label per transition, in the original order) draws a white line
    between consecutive groups and names each block "{group_name} {label + 1}" on the top axis."""
    F = np.asarray(F)
    order = np.arange(len(F)) if order is None else np.asarray(order)
    where = np.argsort(order)  # original index -> position in the sorted picture
    fig, ax = plt.subplots(figsize=(5.2, 4.6))
    image = ax.imshow(F[np.ix_(order, order)], cmap="viridis", vmin=min(0.0, F.min()), vmax=1.0)
    U = np.asarray(U)
    for u in U:
        ax.add_patch(plt.Rectangle((-0.5, where[u] - 0.5), len(F), 1, fill=False, edgecolor="red", lw=1.0))
        if outline_columns:
            ax.add_patch(plt.Rectangle((where[u] - 0.5, -0.5), 1, len(F), fill=False, edgecolor="red", lw=1.0))
    ticks = np.argsort(where[U])
    ax.set_yticks(where[U][ticks], [f"U{i + 1}" for i in ticks], fontsize=7, color="red")
    ax.set_xticks([])
    if groups is not None:
        sorted_groups = np.asarray(groups)[order]
        edges = np.flatnonzero(sorted_groups[1:] != sorted_groups[:-1]) + 0.5
        for edge in edges:
            ax.axhline(edge, color="white", lw=1.5)
            ax.axvline(edge, color="white", lw=1.5)
        bounds = np.concatenate([[-0.5], edges, [len(F) - 0.5]])
        top = ax.secondary_xaxis("top")
        top.set_xticks((bounds[:-1] + bounds[1:]) / 2,
                       [f"{group_name} {int(sorted_groups[int(np.ceil(b))]) + 1}" for b in bounds[:-1]], fontsize=8)
        top.tick_params(length=0)
    sorted_by = "" if groups is None else f", sorted by {group_name}"
    ax.set_title(f"F = normalised $\\Psi\\Psi^T$ (n = {len(F)}){sorted_by}; U outlined in red", fontsize=8)
    ax.set_xlabel("transition j (same order)")
    ax.set_ylabel("transition i (ticks: the members of U)")
    fig.colorbar(image, ax=ax, fraction=0.046, label="cosine similarity $F_{ij}$")
    fig.tight_layout()
    return fig


def four_rooms_of(env: GridWorld) -> np.ndarray:
    """The room (0-3: upper left, upper right, lower left, lower right) of each state of the
    ``four_rooms`` map. The doorways in the middle wall (column 6) count to the right rooms; the
    horizontal walls are at row 6 on the left and row 7 on the right."""
    rows, cols = env.cells.T
    right = cols >= 6
    bottom = np.where(right, rows >= 7, rows >= 6)
    return 2 * bottom + right


def plot_similarity_by_room(env: GridWorld, F, U, states):
    """``plot_similarity`` for transitions sampled on ``four_rooms``: ``states`` (one per row of F) are
    sorted by room, then by index, a white line separates the rooms, and only U's rows are outlined.
    Returns the figure and the room (0-3) of each transition."""
    room = four_rooms_of(env)[np.asarray(states)]
    fig = plot_similarity(F, U, order=np.lexsort((states, room)), groups=room, outline_columns=False)
    return fig, room


def plot_selection(env: GridWorld, sampled_states, U_states, goal_states, scores,
                   title: str = "Eq. (6) score of each goal; U numbered; goals starred"):
    """The n sampled states, the diverse set U (numbered in selection order) and the top k_g goals by Eq. (6)."""
    return plot_selections(env, sampled_states, U_states, [(goal_states, scores, title)])


def plot_selections(env: GridWorld, sampled_states, U_states, panels):
    """``plot_selection`` for one or two scorings of the same U side by side: ``panels`` is a
    list of (goal_states, scores, title), at most two."""
    if not 1 <= len(panels) <= 2:
        raise ValueError(f"one or two panels, got {len(panels)}")
    fig, axes = plt.subplots(1, len(panels), figsize=(4.8 * len(panels), 4.4), squeeze=False)
    sampled = env.cells[np.asarray(sampled_states)]
    for ax, (goal_states, scores, title) in zip(axes[0], panels):
        _draw_grid(ax, env, scores, title, cmap="Greens", label="score")
        ax.plot(sampled[:, 1], sampled[:, 0], "k.", markersize=4, label="sampled states", zorder=2)
        goals = env.cells[np.asarray(goal_states)]  # stars in the lower-right corner of their cells,
        ax.plot(goals[:, 1] + 0.28, goals[:, 0] + 0.28, "*", color="gold", markeredgecolor="k", markersize=9,
                label="behaviour goals", zorder=3)
        for order, s in enumerate(U_states, start=1):  # U's numbers in the upper-left, clear of S, G and the stars
            row, col = env.cells[s]
            ax.text(col - 0.22, row - 0.22, str(order), ha="center", va="center", color="red", fontsize=7,
                    fontweight="bold", path_effects=[path_effects.withStroke(linewidth=2, foreground="white")], zorder=6)
        ax.plot([], [], linestyle="none", marker="$1$", color="red", label="U (red: the order line 6 added it)")
        ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    fig.tight_layout()
    return fig


def plot_curves(results: dict, key: str = "test_success", ylabel: str = "test success (desired goal)",
                title: str | None = None):
    """Fig. 2 (key="test_success") or Fig. 4 (key="behavior_success") style: median and 25th-75th band;
    ``title`` goes above the seeds line."""
    fig, ax = plt.subplots(figsize=(5.2, 3.4))
    for i, method in enumerate([m for m in METHODS + VARIANTS if m in results]):
        summary = curve_summary(results[method], key)
        color = METHOD_COLORS[method]
        # thinner lines and their markers on top: medians that coincide stay visible
        ax.plot(summary["steps"], summary["median"], color=color, label=method.upper(), lw=3.2 - 0.7 * i,
                marker=METHOD_MARKERS[method], markersize=6 - i, markevery=max(1, len(summary["steps"]) // 8), zorder=3 + i)
        ax.fill_between(summary["steps"], summary["q25"], summary["q75"], color=color, alpha=0.15)
    n_seeds = len(next(iter(results.values())))
    ax.set_xlabel("environment steps")
    ax.set_ylabel(ylabel)
    ax.set_ylim(-0.03, 1.03)
    band = f"median and 25th-75th percentile over {n_seeds} seeds"
    ax.set_title(band if title is None else f"{title}\n{band}", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_goal_distance(results: dict, env: GridWorld, window: int = 10):
    """Shortest-path distance from the start to each method's behaviour goals (median over seeds, moving mean)."""
    dist = env.shortest_path_lengths(env.start)
    fig, ax = plt.subplots(figsize=(5.2, 3.2))
    kernel = np.ones(window) / window
    for method in [m for m in METHODS + VARIANTS if m in results]:
        per_seed = np.stack([np.convolve(dist[r.behavior_goals], kernel, mode="valid") for r in results[method]])
        ax.plot(np.arange(window, per_seed.shape[1] + window), np.median(per_seed, axis=0),
                color=METHOD_COLORS[method], label=method.upper(), marker=METHOD_MARKERS[method],
                markevery=max(1, per_seed.shape[1] // 8))
    ax.axhline(dist[env.goal], color="k", ls="--", lw=0.8, label="desired goal")
    ax.set_xlabel("episode")
    ax.set_ylabel("behaviour goal: steps from start")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def plot_coverage(results: dict, env: GridWorld, methods=("omega", "esm")):
    """Fraction of seeds whose replay buffer visited each state, one panel per method in
    ``methods`` (at most two), on one colour scale."""
    methods = [m for m in methods if m in results]
    if not 1 <= len(methods) <= 2:
        raise ValueError(f"one or two methods of {sorted(results)}, got {methods}")
    fig, axes = plt.subplots(1, len(methods), figsize=(4.6 * len(methods), 2.4), squeeze=False, layout="constrained")
    for ax, method in zip(axes[0], methods):
        image = _draw_grid(ax, env, np.mean([r.visits > 0 for r in results[method]], axis=0),
                           f"{method.upper()}: fraction of seeds that visited", cmap="Blues", colorbar=False)
        image.set_clim(0, 1)
    fig.colorbar(image, ax=list(axes[0]), fraction=0.046, pad=0.03, shrink=0.7)
    return fig
