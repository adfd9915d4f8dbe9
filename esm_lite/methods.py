"""One registry of methods: a behaviour-goal selector on a critic, with the label, colour
and line style that every figure and notebook uses.

A method's name is the folder name its runs get from the sweep command, ``CRITIC-GOALS``
(``uvfa-her``, ``successor-esm``, ...), optionally followed by ``_KEY=VALUE`` settings.
The colour follows the selector and the line style the critic, so HER is the same blue on
either critic and in the tabular experiment, and the successor critic is always dashed.
"""
from __future__ import annotations

from dataclasses import dataclass

SELECTORS = {  # goals -> (label, colour)
    "her": ("HER", "tab:blue"),
    "achieved": ("ACHIEVED", "tab:orange"),
    "omega": ("OMEGA", "tab:green"),
    "esm": ("ESM", "tab:red"),
    "esm-relative": ("ESM-relative (this repo's variant)", "tab:purple"),
}
CRITICS = {  # critic -> (label, line style)
    "uvfa": ("UVFA", "-"),
    "successor": ("successor", "--"),
}
OTHER_COLORS = ("tab:purple", "tab:brown", "tab:pink", "tab:gray", "tab:olive", "tab:cyan")


@dataclass(frozen=True)
class Method:
    """A selector (``goals``) on a critic (None where there is none, as in the tabular
    experiment), and how figures draw it."""

    goals: str
    critic: str | None = None
    variant: str = ""  # the _KEY=VALUE part of a folder name, if any

    @property
    def name(self) -> str:
        base = self.goals if self.critic is None else f"{self.critic}-{self.goals}"
        return base + (f"_{self.variant}" if self.variant else "")

    @property
    def label(self) -> str:
        text = SELECTORS[self.goals][0]
        if self.critic is not None:
            text += f" ({CRITICS[self.critic][0]})"
        return text + (f" [{self.variant}]" if self.variant else "")

    @property
    def color(self) -> str:
        return SELECTORS[self.goals][1]

    @property
    def linestyle(self) -> str:
        """The critic's line style; dotted for a run with settings of its own (a variant), except
        in a panel where no method has two settings (esm_lite.figures.plot_median_band)."""
        if self.variant:
            return ":"
        return "-" if self.critic is None else CRITICS[self.critic][1]


def method(name: str) -> Method | None:
    """The Method of a folder name (``uvfa-her``, ``successor-esm_k=8``) or of a bare
    selector (``her``); None for a name that is neither."""
    base, _, variant = name.partition("_")
    critic, sep, goals = base.partition("-")
    if sep and critic in CRITICS and goals in SELECTORS:
        return Method(goals, critic, variant)
    if not sep and base in SELECTORS:
        return Method(base, None, variant)
    return None


def style(name: str, index: int = 0) -> dict:
    """matplotlib keywords (label, color, linestyle) for a curve of this name; a name outside
    the registry gets a colour of its own by ``index``, and its name as its label."""
    m = method(name)
    if m is None:
        return {"label": name, "color": OTHER_COLORS[index % len(OTHER_COLORS)], "linestyle": "-"}
    return {"label": m.label, "color": m.color, "linestyle": m.linestyle}
