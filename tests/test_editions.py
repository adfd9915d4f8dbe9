"""The student and executed editions are built from notebooks/ and stay in step with it."""
import os

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_notebook

from esm_lite import editions


def test_committed_editions_are_in_step_with_their_sources():
    problems = editions.out_of_step()
    assert not problems, "; ".join(problems) + " (rebuild: python -m esm_lite notebooks student / executed)"


def test_student_edition_stubs_only_the_solution_lines():
    cell = new_code_cell("def f(x):\n    '''doc'''\n    y = 1\n    ### BEGIN SOLUTION\n    return x + y\n    ### END SOLUTION")
    cell.metadata["tags"] = ["exercise"]
    other = new_code_cell("print(f(1))")
    out = editions.student(new_notebook(cells=[cell, other]))
    assert out.cells[0].source == f"def f(x):\n    '''doc'''\n    y = 1\n    {editions.STUB}"
    assert out.cells[1].source == "print(f(1))"
    namespace = {}
    exec(out.cells[0].source, namespace)
    with pytest.raises(NotImplementedError):
        namespace["f"](1)


@pytest.mark.parametrize("source, tagged, message", [
    ("x = 1\n### BEGIN SOLUTION\nx = 2", True, "without"),
    ("x = 1\n### END SOLUTION", True, "without"),
    ("x = 1", True, "holds no"),
    ("### BEGIN SOLUTION\nx = 2\n### END SOLUTION", False, "not tagged"),
    ("### BEGIN SOLUTION\nx = 2\n### END SOLUTION\ny = x\n### BEGIN SOLUTION\nz = y\n### END SOLUTION", True,
     "more than one"),  # two stubs: filling one and leaving the other's raise would read as "not attempted"
])
def test_bad_markers_are_refused(source, tagged, message):
    cell = new_code_cell(source)
    if tagged:
        cell.metadata["tags"] = ["exercise"]
    with pytest.raises(ValueError, match=message):
        editions.student(new_notebook(cells=[cell]))


def test_every_exercise_cell_of_the_student_editions_raises_once():
    for path in editions.sources():
        cells = editions.student(nbformat.read(path, as_version=4)).cells
        for i, c in enumerate(cells):
            if "exercise" in editions.tags(c):
                assert c.source.count("raise NotImplementedError") == 1, f"{path.name} cell {i}: one stub per exercise"


def test_every_source_notebook_has_tagged_exercises_and_checks():
    for path in editions.sources():
        cells = nbformat.read(path, as_version=4).cells
        exercise = [i for i, c in enumerate(cells) if "exercise" in editions.tags(c)]
        check = [i for i, c in enumerate(cells) if "check" in editions.tags(c)]
        assert exercise and len(exercise) == len(check), f"{path.name}: {len(exercise)} exercise cells, {len(check)} checks"
        assert all(e < c for e, c in zip(exercise, check)), f"{path.name}: each check follows its exercise"
        assert all("exercises.attempt(" in cells[i].source for i in check), f"{path.name}: a check cell calls exercises.attempt"
        assert [c for c in cells if "edition" in editions.tags(c)], f"{path.name}: a cell tagged 'edition' says which edition"
        assert [c for c in cells if "timings" in editions.tags(c)], f"{path.name}: a cell tagged 'timings' holds its times"


def test_each_edition_says_what_it_is_in_one_line():
    path = editions.sources()[0]
    nb = nbformat.read(path, as_version=4)
    for edition, built in (("student", editions.student(nb)), ("executed", editions.with_note(nb, "executed"))):
        notes = [c.source for c in built.cells if "edition" in editions.tags(c)]
        assert notes == [editions.note(nb, edition)] and "\n" not in notes[0]
        assert notes[0].startswith(editions.NOTES[edition][:-1])


def test_the_student_edition_gives_the_compute_time_in_its_note_and_leaves_the_timings_cell_out():
    from nbformat.v4 import new_markdown_cell

    note, timings = new_markdown_cell("source's own text"), new_markdown_cell(
        editions.timings_markdown(new_notebook(cells=[]), 84.0, "a 2-core CPU"))
    note.metadata["tags"], timings.metadata["tags"] = ["edition"], ["timings"]
    nb = new_notebook(cells=[note, timings, new_markdown_cell("## 1. One")])
    built = editions.student(nb)
    assert [c.source for c in built.cells] == [
        editions.NOTES["student"][:-1] + "; running all cells takes about 1.4 min on a 2-core CPU.", "## 1. One"]
    assert len(editions.with_note(nb, "executed").cells) == 3  # the reading edition keeps the timings cell
    nb.cells[1].source = "not measured yet"
    assert editions.student(nb).cells[0].source == editions.NOTES["student"]


def test_section_times_add_up_per_heading():
    from nbformat.v4 import new_markdown_cell

    def timed(cell, start, end):
        cell.metadata["execution"] = {"iopub.execute_input": f"2026-01-01T00:00:{start:02d}.000Z",
                                      "shell.execute_reply": f"2026-01-01T00:00:{end:02d}.000Z"}
        return cell
    nb = new_notebook(cells=[timed(new_code_cell("a"), 0, 2), new_markdown_cell("## 1. One\ntext"),
                             timed(new_code_cell("b"), 3, 10), timed(new_code_cell("c"), 10, 11),
                             new_markdown_cell("## 2. Two"), timed(new_code_cell("d"), 20, 50)])
    assert editions.section_times(nb) == [("(set-up)", 2.0), ("1. One", 8.0), ("2. Two", 30.0)]


def test_timings_cell_gets_the_measured_times():
    from nbformat.v4 import new_markdown_cell

    cell = new_markdown_cell("not measured yet")
    cell.metadata["tags"] = ["timings"]
    run = new_code_cell("x")
    run.metadata["execution"] = {"iopub.execute_input": "2026-01-01T00:00:00.000Z",
                                 "shell.execute_reply": "2026-01-01T00:01:30.000Z"}
    nb = new_notebook(cells=[cell, new_markdown_cell("## 1. Only"), run])
    text = editions.timings_markdown(nb, 95.0, "a test machine")
    assert "about 1.6 min on a test machine" in text and 'more than 0.1 min: Sec. 1 "Only" (1.5 min)' in text
    assert "\n" not in text and "(set-up)" not in text  # one line, only the sections that take time
    assert editions._set_timings(nb, text) and nb.cells[0].source == text
    assert "an upper bound" in editions.timings_markdown(nb, 95.0, "a test machine", " (other work was running: an upper bound)")
    assert not editions._set_timings(new_notebook(cells=[new_code_cell("y")]), text)


def test_edition_links_point_one_folder_up_but_siblings_and_urls_stay():
    from esm_lite.editions import relink

    text = ("[page](../docs/results/fig3.md) ![fig](../data/figures/fig2.png) [next](02_successor_q_net.ipynb#top) "
            "[web](https://example.org/a.md) [here](#section) <img src=\"../data/a.png\">")
    assert relink(text) == ("[page](../../docs/results/fig3.md) ![fig](../../data/figures/fig2.png) "
                            "[next](02_successor_q_net.ipynb#top) [web](https://example.org/a.md) [here](#section) "
                            "<img src=\"../../data/a.png\">")


def test_busy_cores_between_two_readings():
    assert editions.cores_busy_between((100, 1000), (150, 1100)) == pytest.approx(0.5 * (os.cpu_count() or 1))
    assert editions.cores_busy_between(None, (1, 2)) is None and editions.cores_busy_between((1, 2), (1, 2)) is None
    reading = editions.busy_cores()
    assert reading is None or (0 <= reading[0] <= reading[1])
