"""The front door: README.md stays short, its links and figures exist, and CI runs the set-up and
test commands it gives."""
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def test_readme_is_at_most_12000_characters():
    assert len(README) <= 12_000, f"README.md is {len(README):,} characters; results belong on docs/results/"


def test_every_relative_link_and_figure_of_the_readme_exists():
    targets = re.findall(r"\]\(([^)\s]+)\)", README)
    local = [t.split("#")[0] for t in targets if not re.match(r"^([a-z]+:|#)", t)]
    assert local, "README.md links nothing"
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README.md links to missing files: {missing}"


def test_ci_runs_the_readme_set_up_and_test_commands():
    block = README.split("## Set up and test", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    commands = [line.split("#")[0].strip() for line in block.splitlines()]
    ci = (ROOT / ".ci/run").read_text()
    for command in ("python -m pip install -r environment.txt", "python -m pytest"):
        assert command in commands, f"README.md's set-up block lost {command!r}"
        assert re.search(rf"^{re.escape(command)}$", ci, re.M), f".ci/run does not run {command!r}"


def test_the_student_table_gives_each_notebooks_own_time_and_compute():
    """The lab table's times are those the notebooks state (the total in cell 0, the compute in the
    executed edition's timings cell), so the front door cannot go stale when a notebook changes."""
    import json

    for path in sorted((ROOT / "notebooks").glob("0*.ipynb")):
        row = next((line for line in README.splitlines() if line.startswith("| ") and f"`{path.stem}`" in line), None)
        assert row is not None, f"README.md's student table has no row for {path.stem}"
        cells = json.loads(path.read_text())["cells"]
        total = re.search(r"about (\d+) minutes", "".join(cells[0]["source"]))
        assert total, f"{path.name}: cell 0 states no 'about N minutes'"
        executed = json.loads((ROOT / "notebooks" / "executed" / path.name).read_text())["cells"]
        timings = next("".join(c["source"]) for c in executed if "timings" in c.get("metadata", {}).get("tags", []))
        compute = re.search(r"about ([\d.]+) min", timings).group(1)
        assert f"| {total.group(1)} min |" in row, f"README.md gives {path.stem} another time than its cell 0 ({total.group(1)} min)"
        assert row.rstrip().endswith(f"| {compute} min |"), (f"README.md gives {path.stem} another compute time than "
                                                               f"its timings cell ({compute} min)")
