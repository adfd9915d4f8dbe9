"""The notebooks themselves: committed without outputs, each with a parameters cell that
reads the repository's one quick switch. (nbmake executes them; see pyproject.toml.)"""
import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def test_there_are_notebooks():
    assert NOTEBOOKS, "notebooks/ holds no notebook"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_committed_without_outputs(path):
    cells = json.loads(path.read_text())["cells"]
    dirty = [i for i, c in enumerate(cells) if c["cell_type"] == "code" and (c.get("outputs") or c.get("execution_count"))]
    assert not dirty, f"{path.name}: clear the outputs of cells {dirty} (jupyter nbconvert --clear-output --inplace)"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.name)
def test_parameters_cell_reads_the_quick_switch(path):
    code = [("".join(c["source"])) for c in json.loads(path.read_text())["cells"] if c["cell_type"] == "code"]
    assert any("quick_mode()" in src for src in code[:4]), f"{path.name}: read ESM_QUICK via quick_mode() near the top"


def colab_cells(path) -> list[str]:
    return ["".join(c["source"]) for c in json.loads(path.read_text())["cells"]
            if "colab" in c.get("metadata", {}).get("tags", [])]


def test_every_notebook_opens_with_the_same_colab_cell():
    first = colab_cells(NOTEBOOKS[0])
    assert len(first) == 1 and 'pip install --quiet -e "/content/esm-lite[colab]"' in first[0]
    for path in NOTEBOOKS:
        cells = json.loads(path.read_text())["cells"]
        code = [c for c in cells if c["cell_type"] == "code"]
        assert colab_cells(path) == first, f"{path.name}: its Colab cell differs from {NOTEBOOKS[0].name}'s"
        assert "colab" in code[0]["metadata"].get("tags", []), f"{path.name}: the Colab cell must be its first code cell"


def test_the_colab_extra_pins_what_environment_txt_pins():
    tomllib = pytest.importorskip("tomllib")  # Python 3.11+

    root = Path(__file__).resolve().parents[1]
    extra = tomllib.loads((root / "pyproject.toml").read_text())["project"]["optional-dependencies"]["colab"]
    pins = dict(line.split("==") for line in (root / "environment.txt").read_text().splitlines()
                if "==" in line and not line.startswith("#"))
    pins = {k.lower(): v for k, v in pins.items()}
    for requirement in extra:
        spec, _, marker = requirement.partition(";")
        name, version = spec.strip().split("==")
        if "< '3.11'" not in marker:  # the 3.10 alternatives are not in environment.txt (tested on 3.11)
            assert pins.get(name.lower()) == version, f"[colab] pins {name}=={version}, environment.txt {pins.get(name.lower())}"
    names = {r.split("==")[0] for r in extra}
    assert {"gymnasium", "gymnasium-robotics", "mujoco"} <= names and "torch" not in names  # the host's torch stays
