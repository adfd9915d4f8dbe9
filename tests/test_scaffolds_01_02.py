"""The exercise cells of notebooks 01 and 02 that hand the learner a scaffold (the loop of Alg. 2's
line 6, the target networks' outputs of Eq. (3)) and ask for the one idea: with their solution lines
replaced by a typical wrong answer, the check fails; with the written-out solution, it passes."""
import nbformat
import numpy as np
import pytest
import torch

from esm_lite import editions, exercises


def exercise_cell(notebook: str, name: str) -> str:
    path = next(p for p in editions.sources() if p.name.startswith(notebook))
    cells = [c for c in nbformat.read(path, as_version=4).cells if "exercise" in editions.tags(c)]
    return next(c.source for c in cells if f"def {name}(" in c.source)


def filled(notebook: str, name: str, answer: str | None = None):
    """The exercise's function with its solution block as written (``answer`` None) or replaced by
    ``answer`` (lines at the block's indentation), as a learner would fill the student edition's stub."""
    source = exercise_cell(notebook, name)
    if answer is not None:
        lines, out, inside = source.split("\n"), [], False
        for line in lines:
            if line.strip() == editions.BEGIN:
                indent = line[: len(line) - len(line.lstrip())]
                out += [indent + a for a in answer.strip("\n").split("\n")]
                inside = True
            elif line.strip() == editions.END:
                inside = False
            elif not inside:
                out.append(line)
        source = "\n".join(out)
    namespace = {"np": np, "torch": torch}
    exec(source, namespace)
    return namespace[name]


def test_the_scaffolds_leave_the_learner_only_the_idea():
    for notebook, name, most in (("01", "my_select_diverse", 1), ("02", "my_bootstrap_target", 2)):
        source = exercise_cell(notebook, name)
        block = source.split(editions.BEGIN)[1].split(editions.END)[0]
        code = [line for line in block.split("\n") if line.strip()]
        assert len(code) <= most, f"{name}: the solution block should be the idea alone, not {len(code)} lines"


def test_select_diverse_scaffold():
    exercises.check_select_diverse(filled("01", "my_select_diverse"))
    exercises.check_select_diverse(filled("01", "my_select_diverse", "to_U = F[U].max(axis=0)"))  # F is symmetric
    wrong = ("to_U = F[:, U].min(axis=1)",          # the literal reading: least similar to SOME member
             "to_U = F[:, U].mean(axis=1)",         # the mean similarity to U
             "to_U = F[:, U[-1]].copy()",           # the last member only
             "to_U = -F[:, U].max(axis=1)")         # the nearest row first (Prim's order)
    for answer in wrong:
        with pytest.raises(AssertionError):
            exercises.check_select_diverse(filled("01", "my_select_diverse", answer))


def test_bootstrap_target_scaffold():
    exercises.check_bootstrap_target(filled("02", "my_bootstrap_target"))
    key = 'phi_next["next_obs" if phi_state == "current" else "next2_obs"]'
    swapped = 'phi_next["next2_obs" if phi_state == "current" else "next_obs"]'
    wrong = (f"phi = {swapped}\nreturn (r + gamma * (1.0 - r) * (psi_next * phi).sum(dim=-1)).clamp(0.0, 1.0)",
             'phi = phi_next["next_obs"]\nreturn (r + gamma * (1.0 - r) * (psi_next * phi).sum(dim=-1)).clamp(0.0, 1.0)',
             f"phi = {key}\nreturn (r + gamma * (psi_next * phi).sum(dim=-1)).clamp(0.0, 1.0)",     # no end at success
             f"phi = {key}\nreturn r + gamma * (1.0 - r) * (psi_next * phi).sum(dim=-1)",           # not clipped
             f"phi = {key}\nreturn (r + gamma * (1.0 - r) * (psi_next * phi).mean(dim=-1)).clamp(0.0, 1.0)",
             f"phi = {key}\nreturn (r + (1.0 - r) * (psi_next * phi).sum(dim=-1)).clamp(0.0, 1.0)")  # no discount
    for answer in wrong:
        with pytest.raises(AssertionError):
            exercises.check_bootstrap_target(filled("02", "my_bootstrap_target", answer))
