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
