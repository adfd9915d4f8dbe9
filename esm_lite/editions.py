"""The editions of the notebooks, built from the one source in ``notebooks/``.

    python -m esm_lite notebooks student     # notebooks/student/NN_*.ipynb: exercises as stubs
    python -m esm_lite notebooks executed    # notebooks/executed/NN_*.ipynb: run at teaching scale
    python -m esm_lite notebooks check       # both editions in step with their sources?

Cells are marked by cell tags (nbgrader's convention for the markers):
- ``exercise``: a code cell holding the reference solution between ``### BEGIN SOLUTION`` and
  ``### END SOLUTION``; the student edition replaces those lines by a ``raise NotImplementedError``;
- ``check``: the check of the exercise above (``esm_lite.exercises.attempt``), which in the student
  edition reports "not attempted" and hands the reference to the later cells;
- ``edition``: one line saying which edition this is (``note``);
- ``timings``: the compute time measured at teaching scale (below), shown in the source and the executed
  edition; the student edition leaves this cell out and gives the total in its ``edition`` line.

The executed edition runs every cell of its source at teaching scale (``ESM_QUICK`` unset) with
nbclient, keeps the outputs and figures, and records each cell's start and end (nbclient's
timing), from which ``section_times`` gives the minutes per section; those times are written
into the markdown cell tagged ``timings`` of the source (and so of the executed edition, and of
the student edition's ``edition`` line).
"""
from __future__ import annotations

import copy
import os
import re
import time
from datetime import datetime
from pathlib import Path

import nbformat

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
EDITIONS = ("student", "executed")
BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
NOTES = {  # what the cell tagged ``edition`` says in each edition (the source keeps its own text): one line
    "student": ("**Student edition:** replace each `raise NotImplementedError` by your code, then run the check cell below "
                "it; a wrong answer stops there with a hint (to go on without it, put the `raise` back: the notebook then "
                "uses the reference)."),
    "executed": ("**Reading edition:** this notebook run at teaching scale, with its outputs and the exercises' "
                 "written-out solutions; students work in `notebooks/student/`."),
}
_COMPUTE = re.compile(r"about (\d+(?:\.\d+)?) min on (an? [\w-]+ CPU)")  # in the text of ``timings_markdown``
STUB = 'raise NotImplementedError("Exercise: write this part, then run the check cell below")'


def sources(folder: Path = NOTEBOOKS) -> list[Path]:
    """The source notebooks, NN_*.ipynb, in order."""
    found = sorted(folder.glob("[0-9][0-9]_*.ipynb"))
    if not found:
        raise FileNotFoundError(f"no NN_*.ipynb notebooks in {folder}")
    return found


def tags(cell) -> list[str]:
    return list(cell.get("metadata", {}).get("tags", []))


def stub_solution(source: str, where: str = "cell") -> str:
    """``source`` with every BEGIN/END SOLUTION block replaced by a NotImplementedError stub at
    the block's indentation; a ValueError names ``where`` when the markers do not pair up."""
    lines, out, inside = source.split("\n"), [], None
    for n, line in enumerate(lines, 1):
        stripped = line.strip()
        if stripped == BEGIN:
            if inside is not None:
                raise ValueError(f"{where}, line {n}: {BEGIN} inside another solution block")
            inside = line[: len(line) - len(line.lstrip())]
            out.append(inside + STUB)
        elif stripped == END:
            if inside is None:
                raise ValueError(f"{where}, line {n}: {END} without {BEGIN}")
            inside = None
        elif inside is None:
            out.append(line)
    if inside is not None:
        raise ValueError(f"{where}: {BEGIN} without {END}")
    return "\n".join(out)


_LINK = re.compile(r"(\]\(|<img [^>]*src=\"|<a [^>]*href=\")([^)\"\s]+)")


def relink(markdown: str) -> str:
    """A source's markdown as seen from an edition one folder down (``notebooks/student/``):
    each relative link or image gets a ``../`` in front, except a sibling notebook
    (``02_successor_q_net.ipynb``), whose edition sits beside it. URLs and anchors stay."""
    def fix(m):
        target = m.group(2)
        if re.match(r"^([a-z]+:|#|/)", target) or re.match(r"^\d\d_[^/]*\.ipynb(#.*)?$", target):
            return m.group(0)
        return m.group(1) + "../" + target
    return _LINK.sub(fix, markdown)


def note(nb, edition: str) -> str:
    """The one line that the ``edition`` cell of ``nb``'s edition shows: NOTES, and in the student
    edition also the compute time that the source's ``timings`` cell measured (that cell itself is
    left out of the student edition)."""
    if edition != "student":
        return NOTES[edition]
    measured = [m for c in nb.cells if "timings" in tags(c) for m in [_COMPUTE.search(c.source)] if m]
    if not measured:
        return NOTES[edition]
    minutes, machine = measured[0].groups()
    return f"{NOTES[edition][:-1]}; running all cells takes about {minutes} min on {machine}."


def with_note(nb, edition: str):
    """A copy of ``nb`` whose ``edition`` cell says which edition it is (``note``), with its
    relative links fixed for the edition's folder (``relink``); the student edition has no
    ``timings`` cell (its note gives the compute time in one clause)."""
    nb = copy.deepcopy(nb)
    line = note(nb, edition)
    if edition == "student":
        nb.cells = [c for c in nb.cells if "timings" not in tags(c)]
    for cell in nb.cells:
        if "edition" in tags(cell):
            cell.source = line
        elif cell.cell_type == "markdown":
            cell.source = relink(cell.source)
    return nb


def student(nb):
    """The student edition of a source notebook: each ``exercise`` cell's one solution block is a stub, the
    ``edition`` cell says so in one line with the compute time, the ``timings`` cell is left out;
    every other cell is as in the source. Outputs are cleared."""
    nb = with_note(nb, "student")
    for i, cell in enumerate(nb.cells):
        marked = cell.cell_type == "code" and any(line.strip() in (BEGIN, END) for line in cell.source.split("\n"))
        if "exercise" in tags(cell):
            if cell.cell_type != "code" or not marked:
                raise ValueError(f"cell {i} is tagged 'exercise' but holds no {BEGIN} ... {END} block")
            if cell.source.count(BEGIN) > 1:  # a learner who fills one block and leaves another's raise gets "not attempted"
                raise ValueError(f"cell {i} holds more than one {BEGIN} block: an exercise cell gets one stub")
            cell.source = stub_solution(cell.source, f"cell {i}")
        elif marked:
            raise ValueError(f"cell {i} holds a solution block but is not tagged 'exercise'")
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
    return nb


def executed(nb, cwd: Path = NOTEBOOKS, timeout: int = 3600):
    """The reading edition: the source run top to bottom at teaching scale (ESM_QUICK unset),
    with its outputs; each cell's metadata holds nbclient's start and end times."""
    from nbclient import NotebookClient

    nb = with_note(nb, "executed")
    saved = os.environ.pop("ESM_QUICK", None)
    try:
        NotebookClient(nb, timeout=timeout, kernel_name="python3", record_timing=True,
                       resources={"metadata": {"path": str(cwd)}}).execute()
    finally:
        if saved is not None:
            os.environ["ESM_QUICK"] = saved
    return nb


def section_times(nb) -> list[tuple[str, float]]:
    """(heading, seconds) per ``## `` section of an executed notebook, from the cells' timing
    (the cells before the first heading count to the first section)."""
    sections: list[list] = [["(set-up)", 0.0]]
    for cell in nb.cells:
        if cell.cell_type == "markdown":
            heading = re.match(r"^##\s+(.+)$", cell.source.strip().split("\n")[0])
            if heading:
                sections.append([heading.group(1).strip(), 0.0])
        timing = cell.get("metadata", {}).get("execution", {})
        start, end = timing.get("iopub.execute_input"), timing.get("shell.execute_reply")
        if start and end:
            sections[-1][1] += (_time(end) - _time(start)).total_seconds()
    return [(h, s) for h, s in sections if s > 0 or h != "(set-up)"]


def _time(stamp: str) -> datetime:
    return datetime.fromisoformat(stamp.replace("Z", "+00:00"))


def _section_name(heading: str) -> str:
    """A heading as the timings line names it: 'Sec. 7 "The exploration experiment"' for "7. The
    exploration experiment" (not a list number), the heading in quotes where it has no number."""
    numbered = re.match(r"^(\d+)\.\s+(.+)$", heading)
    return f'Sec. {numbered.group(1)} "{numbered.group(2)}"' if numbered else f'"{heading}"'


def timings_markdown(nb, seconds: float, machine: str, busy: str = "") -> str:
    """The text of a notebook's ``timings`` cell, one or two lines: its measured compute time at
    teaching scale on ``machine`` and the sections that take more than 0.1 min of it; ``busy``
    says what else ran on the machine (the times are then an upper bound)."""
    slow = [f"{_section_name(heading)} ({s / 60:.1f} min)" for heading, s in section_times(nb) if round(s / 60, 1) > 0.1]
    where = (f"the sections that take more than 0.1 min: {'; '.join(slow)}" if slow
             else "no section takes more than 0.1 min")
    return f"**Compute at teaching scale:** about {seconds / 60:.1f} min on {machine}{busy}; {where}."


def busy_cores() -> tuple[int, int] | None:
    """This machine's CPU time since boot from /proc/stat, as (busy jiffies, all jiffies) over all
    cores; None where there is no /proc/stat. Two readings give the mean busy cores between them
    (``cores_busy_between``)."""
    try:
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:]]
    except (OSError, ValueError):
        return None
    idle = fields[3] + (fields[4] if len(fields) > 4 else 0)  # idle and iowait
    return sum(fields) - idle, sum(fields)


def cores_busy_between(before, after) -> float | None:
    """The mean number of busy cores between two ``busy_cores`` readings; None if either is missing."""
    if before is None or after is None or after[1] <= before[1]:
        return None
    return (after[0] - before[0]) / (after[1] - before[1]) * (os.cpu_count() or 1)


def _set_timings(nb, text: str) -> bool:
    """Put ``text`` into the cell tagged ``timings``; False when the notebook has none."""
    cells = [c for c in nb.cells if "timings" in tags(c)]
    for cell in cells:
        cell.source = text
    return bool(cells)


def edition_path(source: Path, edition: str) -> Path:
    if edition not in EDITIONS:
        raise ValueError(f"unknown edition {edition!r}; choose one of {', '.join(EDITIONS)}")
    return source.parent / edition / source.name


def build(edition: str, only=None, folder: Path = NOTEBOOKS) -> list[Path]:
    """Write the ``edition`` of every source notebook (or of those whose names start with one
    of ``only``, e.g. ["02"]); returns the paths written."""
    written = []
    for src in sources(folder):
        if only and not any(src.name.startswith(o) for o in only):
            continue
        nb = nbformat.read(src, as_version=4)
        cpu_before = busy_cores()
        start = time.perf_counter()
        out_nb = student(nb) if edition == "student" else executed(nb, cwd=src.parent)
        took = time.perf_counter() - start
        cores = cores_busy_between(cpu_before, busy_cores())
        if cores is None:  # no /proc/stat: the load average as the notebook ends
            cores = os.getloadavg()[0]
        other = cores - 1  # the notebook's kernel keeps about one core busy
        if edition == "executed":  # the measured times go into the source's timings cell, and so into every edition
            from .runs import machine_info

            m = machine_info()
            busy = " (other work was running: an upper bound)" if other > 0.5 else ""
            text = timings_markdown(out_nb, took, f"a {m['cpus']}-core CPU", busy)
            if _set_timings(out_nb, text) and _set_timings(nb, text):
                nbformat.write(nb, src)
                student_path = edition_path(src, "student")
                student_path.parent.mkdir(exist_ok=True)
                nbformat.write(student(nb), student_path)
        path = edition_path(src, edition)
        path.parent.mkdir(exist_ok=True)
        nbformat.write(out_nb, path)
        written.append(path)
        print(f"wrote {path.relative_to(folder.parent)}" + (f" in {took:.0f} s" if edition == "executed" else ""))
    return written


def out_of_step(folder: Path = NOTEBOOKS, which=EDITIONS) -> list[str]:
    """What differs between the committed editions and their sources (empty: in step). The
    student edition must equal ``student(source)`` cell by cell; the executed edition must have
    the source's cells (type, source, tags) in order, every code cell run."""
    problems = []
    for src in sources(folder):
        nb = nbformat.read(src, as_version=4)
        for edition in which:
            path = edition_path(src, edition)
            if not path.exists():
                problems.append(f"{path.relative_to(folder.parent)} is missing")
                continue
            have = nbformat.read(path, as_version=4)
            want = student(nb) if edition == "student" else with_note(nb, "executed")
            if len(have.cells) != len(want.cells):
                problems.append(f"{path.name} ({edition}): {len(have.cells)} cells, its source has {len(want.cells)}")
                continue
            for i, (a, b) in enumerate(zip(have.cells, want.cells)):
                if (a.cell_type, a.source, tags(a)) != (b.cell_type, b.source, tags(b)):
                    problems.append(f"{path.name} ({edition}): cell {i} differs from its source")
                    break
                if edition == "executed" and a.cell_type == "code" and a.source.strip() and a.execution_count is None:
                    problems.append(f"{path.name} (executed): cell {i} was not run")
                    break
                if edition == "student" and a.cell_type == "code" and (a.outputs or a.execution_count):
                    problems.append(f"{path.name} (student): cell {i} has outputs")
                    break
    return problems
